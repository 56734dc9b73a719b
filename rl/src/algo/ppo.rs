//! Proximal policy optimisation with the clipped objective (Schulman et al. 2017), `--algo ppo`,
//! with OpenAI Spinning Up's defaults.

/// Hyperparameters (Spinning Up's `ppo` defaults; the paper's 256x256 ReLU networks).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    pub gamma: f32,
    /// GAE lambda.
    pub lam: f32,
    /// Env steps per epoch, over all vectorised envs together.
    pub steps_per_epoch: usize,
    pub clip_ratio: f32,
    pub pi_lr: f32,
    pub vf_lr: f32,
    pub train_pi_iters: usize,
    pub train_v_iters: usize,
    /// Policy iterations stop early once the mean KL exceeds 1.5 * target_kl.
    pub target_kl: f32,
    pub hidden: Vec<usize>,
    /// Initial value of the state-independent log-std vector.
    pub log_std_init: f32,
    /// Normalise observations by running mean and std (recorded in the export).
    pub normalize_obs: bool,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            gamma: 0.99,
            lam: 0.97,
            steps_per_epoch: 4000,
            clip_ratio: 0.2,
            pi_lr: 3e-4,
            vf_lr: 1e-3,
            train_pi_iters: 80,
            train_v_iters: 80,
            target_kl: 0.01,
            hidden: vec![256, 256],
            log_std_init: -0.5,
            normalize_obs: false,
        }
    }
}
