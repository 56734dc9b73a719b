//! Trust region policy optimisation (Schulman et al. 2015), `--algo trpo`, with OpenAI Spinning
//! Up's defaults.

/// Hyperparameters (Spinning Up's `trpo` defaults; the paper's 256x256 ReLU networks).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrpoConfig {
    pub gamma: f32,
    /// GAE lambda.
    pub lam: f32,
    /// Env steps per epoch, over all vectorised envs together.
    pub steps_per_epoch: usize,
    /// KL bound delta of the trust region.
    pub delta: f32,
    pub vf_lr: f32,
    pub train_v_iters: usize,
    /// Damping added to the Fisher-vector product (F + damping I).
    pub damping_coeff: f32,
    pub cg_iters: usize,
    pub backtrack_iters: usize,
    pub backtrack_coeff: f32,
    pub hidden: Vec<usize>,
    /// Initial value of the state-independent log-std vector.
    pub log_std_init: f32,
    /// Normalise observations by running mean and std (recorded in the export).
    pub normalize_obs: bool,
}

impl Default for TrpoConfig {
    fn default() -> Self {
        TrpoConfig {
            gamma: 0.99,
            lam: 0.97,
            steps_per_epoch: 4000,
            delta: 0.01,
            vf_lr: 1e-3,
            train_v_iters: 80,
            damping_coeff: 0.1,
            cg_iters: 10,
            backtrack_iters: 10,
            backtrack_coeff: 0.8,
            hidden: vec![256, 256],
            log_std_init: -0.5,
            normalize_obs: false,
        }
    }
}
