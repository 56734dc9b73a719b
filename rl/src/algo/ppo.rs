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

use super::UpdateStats;
use super::ValueFunction;
use crate::data::EpochBatch;
use crate::format::{Checkpointed, TensorStore};
use crate::nn::{Adam, AdamConfig};
use crate::policy::diag::{log_prob, log_prob_grad, DiagGaussian, GaussianWorkspace};
use rand::Rng;

/// The PPO learner: the Gaussian policy with its Adam (one per parameter group, same lr: the
/// same as one Adam over both), the value function, and full-batch buffers.
pub struct Ppo {
    pub cfg: PpoConfig,
    pub policy: DiagGaussian,
    pub vf: ValueFunction,
    pub pi_opt: Adam,
    pub log_std_opt: Adam,
    gw: GaussianWorkspace,
    logp_old: Vec<f32>,
    d_mu: Vec<f32>,
    d_log_std: Vec<f32>,
}

impl Ppo {
    /// Networks for `spec`'s observations and action box, buffers for epochs of up to
    /// `spec.rows` transitions, products on `spec.threads` threads.
    pub fn new(cfg: PpoConfig, spec: &super::LearnerSpec, rng: &mut impl Rng) -> anyhow::Result<Self> {
        let (obs_dim, low, high, max_rows, threads) = (spec.obs_dim, spec.low, spec.high, spec.rows, spec.threads);
        let policy = DiagGaussian::new(obs_dim, &cfg.hidden, low, high, cfg.log_std_init, rng);
        let vf = ValueFunction::new(obs_dim, &cfg.hidden, cfg.vf_lr, max_rows, threads, rng);
        let a = policy.act_dim;
        Ok(Ppo {
            pi_opt: Adam::new(policy.net.n_params(), AdamConfig::with_lr(cfg.pi_lr)),
            log_std_opt: Adam::new(a, AdamConfig::with_lr(cfg.pi_lr)),
            gw: policy.workspace(max_rows, threads),
            logp_old: vec![0.0; max_rows],
            d_mu: vec![0.0; max_rows * a],
            d_log_std: vec![0.0; a],
            policy,
            vf,
            cfg,
        })
    }

    /// One epoch's update (Spinning Up's `ppo.update`): up to `train_pi_iters` full-batch Adam
    /// steps on the clipped surrogate, stopping before the step once the mean approximate KL
    /// exceeds 1.5 target_kl, then `train_v_iters` steps of the value regression.
    pub fn update(&mut self, b: &EpochBatch) -> UpdateStats {
        let (cfg, n, a) = (&self.cfg, b.n, self.policy.act_dim);
        let (mut pi_loss, mut approx_kl) = (0.0, 0.0);
        for it in 0..cfg.train_pi_iters {
            let mu = self.policy.mean(&mut self.gw, b.obs());
            if it == 0 {
                // pi_theta_old: the policy that collected the epoch.
                for r in 0..n {
                    self.logp_old[r] = log_prob(&mu[r * a..(r + 1) * a], &self.policy.log_std, &b.act()[r * a..]);
                }
            }
            (pi_loss, approx_kl) = clipped_surrogate(
                mu,
                &self.policy.log_std,
                b.act(),
                b.adv(),
                &self.logp_old[..n],
                cfg.clip_ratio,
                &mut self.d_mu,
                &mut self.d_log_std,
            );
            if approx_kl > 1.5 * cfg.target_kl {
                break; // early stopping at the KL target
            }
            self.policy.backward(&mut self.gw, &self.d_mu, &self.d_log_std);
            let p = &mut self.policy;
            let (params, grads) = p.net.params_and_grads_mut();
            self.pi_opt.step(params, grads);
            self.log_std_opt.step(&mut p.log_std, &p.log_std_grad);
        }
        let v_loss = self.vf.fit(b.obs(), b.ret(), cfg.train_v_iters);
        UpdateStats {
            q_loss: v_loss,
            pi_loss,
            scale: approx_kl,
            mean_log_std: self.policy.mean_log_std(),
            mean_q: b.mean_value(),
            diag: Default::default(),
            log_std_low: f32::NAN,
        }
    }
}

/// The clipped surrogate loss of Schulman et al. 2017, eq. (7), negated for descent, over `n`
/// states (rows of `mu`, `act`): with r = pi(a|s) / pi_old(a|s),
/// `L = -1/n sum min(r A, clip(r, 1 - eps, 1 + eps) A)`. Writes dL/dmu into `d_mu` and dL/dlog_std
/// (summed) into `d_log_std`; returns (L, mean approximate KL = mean(log pi_old - log pi)). A
/// sample whose ratio is beyond 1 + eps with A > 0 (or below 1 - eps with A < 0) takes the
/// constant clipped branch: zero gradient.
#[allow(clippy::too_many_arguments)]
pub fn clipped_surrogate(
    mu: &[f32],
    log_std: &[f32],
    act: &[f32],
    adv: &[f32],
    logp_old: &[f32],
    clip: f32,
    d_mu: &mut [f32],
    d_log_std: &mut [f32],
) -> (f32, f32) {
    let (n, a) = (logp_old.len(), log_std.len());
    d_log_std.fill(0.0);
    let (mut loss, mut kl) = (0.0f64, 0.0f64);
    for r in 0..n {
        let (m, x) = (&mu[r * a..(r + 1) * a], &act[r * a..(r + 1) * a]);
        let logp = log_prob(m, log_std, x);
        let ratio = (logp - logp_old[r]).exp();
        let clipped = ratio.clamp(1.0 - clip, 1.0 + clip) * adv[r];
        let unclipped = ratio * adv[r];
        loss -= unclipped.min(clipped) as f64;
        kl += (logp_old[r] - logp) as f64;
        // d(-r A)/d logp = -r A where the unclipped term is the minimum, else 0.
        let w = if unclipped <= clipped { -unclipped / n as f32 } else { 0.0 };
        log_prob_grad(m, log_std, x, w, &mut d_mu[r * a..(r + 1) * a], d_log_std);
    }
    ((loss / n as f64) as f32, (kl / n as f64) as f32)
}

impl Checkpointed for Ppo {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        self.policy.save(&format!("{prefix}pi"), store);
        self.pi_opt.save(&format!("{prefix}pi.net.adam"), store);
        self.log_std_opt.save(&format!("{prefix}pi.log_std.adam"), store);
        self.vf.save(&format!("{prefix}vf"), store);
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> anyhow::Result<()> {
        self.policy.load(&format!("{prefix}pi"), store)?;
        self.pi_opt.load(&format!("{prefix}pi.net.adam"), store)?;
        self.log_std_opt.load(&format!("{prefix}pi.log_std.adam"), store)?;
        self.vf.load(&format!("{prefix}vf"), store)
    }
}

impl super::OnPolicy for Ppo {
    fn policy(&self) -> &crate::policy::DiagGaussian {
        &self.policy
    }
    fn value_function(&mut self) -> &mut ValueFunction {
        &mut self.vf
    }
    fn update(&mut self, batch: &EpochBatch) -> UpdateStats {
        Ppo::update(self, batch)
    }
}

impl super::AlgoConfig for PpoConfig {
    fn batch_size(&self) -> usize {
        self.steps_per_epoch
    }
    fn epoch(&self) -> Option<super::EpochSettings> {
        Some(super::EpochSettings {
            gamma: self.gamma,
            lam: self.lam,
            steps_per_epoch: self.steps_per_epoch,
            normalize_obs: self.normalize_obs,
        })
    }
}
