//! Twin delayed DDPG (Fujimoto et al. 2018), `--algo td3`, with OpenAI Spinning Up's defaults.

/// Hyperparameters (Spinning Up's `td3` defaults; the paper's 256x256 networks).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Td3Config {
    pub gamma: f32,
    /// Polyak coefficient of all target networks.
    pub polyak: f32,
    pub pi_lr: f32,
    pub q_lr: f32,
    pub batch_size: usize,
    pub hidden: Vec<usize>,
    /// Std of the Gaussian exploration noise added to the action (absolute units, as Spinning Up).
    pub act_noise: f32,
    /// Std of the target policy smoothing noise, and its clip.
    pub target_noise: f32,
    pub noise_clip: f32,
    /// Critic updates per actor (and target) update.
    pub policy_delay: usize,
}

impl Default for Td3Config {
    fn default() -> Self {
        Td3Config {
            gamma: 0.99,
            polyak: 0.995,
            pi_lr: 1e-3,
            q_lr: 1e-3,
            batch_size: 100,
            hidden: vec![256, 256],
            act_noise: 0.1,
            target_noise: 0.2,
            noise_clip: 0.5,
            policy_delay: 2,
        }
    }
}
