//! Deep deterministic policy gradient (Lillicrap et al. 2016), `--algo ddpg`, with OpenAI
//! Spinning Up's defaults.

/// Hyperparameters (Spinning Up's `ddpg` defaults; the paper's 256x256 networks).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DdpgConfig {
    pub gamma: f32,
    pub polyak: f32,
    pub pi_lr: f32,
    pub q_lr: f32,
    pub batch_size: usize,
    pub hidden: Vec<usize>,
    /// Std of the Gaussian exploration noise added to the action (absolute units, as Spinning Up).
    pub act_noise: f32,
}

impl Default for DdpgConfig {
    fn default() -> Self {
        DdpgConfig {
            gamma: 0.99,
            polyak: 0.995,
            pi_lr: 1e-3,
            q_lr: 1e-3,
            batch_size: 100,
            hidden: vec![256, 256],
            act_noise: 0.1,
        }
    }
}
