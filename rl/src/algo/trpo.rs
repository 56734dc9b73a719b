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

use super::UpdateStats;
use super::ValueFunction;
use crate::data::EpochBatch;
use crate::format::{Checkpointed, TensorStore};
use crate::policy::diag::{kl, log_prob, log_prob_grad, DiagGaussian, GaussianWorkspace};
use rand::Rng;

/// The TRPO learner: the Gaussian policy (no optimiser: the natural-gradient step is computed
/// here), the value function, and full-batch and conjugate-gradient buffers.
pub struct Trpo {
    pub cfg: TrpoConfig,
    pub policy: DiagGaussian,
    pub vf: ValueFunction,
    gw: GaussianWorkspace,
    mu_old: Vec<f32>,
    log_std_old: Vec<f32>,
    logp_old: Vec<f32>,
    d_mu: Vec<f32>,
    d_log_std: Vec<f32>,
    /// theta_old, a trial theta, the surrogate's gradient g, the step direction x ~ H^-1 g and H x.
    theta_old: Vec<f32>,
    theta: Vec<f32>,
    g: Vec<f32>,
    x: Vec<f32>,
    hx: Vec<f32>,
    cg: CgWorkspace,
}

impl Trpo {
    /// Networks for `spec`'s observations and action box, buffers for epochs of up to
    /// `spec.rows` transitions, products on `spec.threads` threads.
    pub fn new(cfg: TrpoConfig, spec: &super::LearnerSpec, rng: &mut impl Rng) -> anyhow::Result<Self> {
        let (obs_dim, low, high, max_rows, threads) = (spec.obs_dim, spec.low, spec.high, spec.rows, spec.threads);
        let policy = DiagGaussian::new(obs_dim, &cfg.hidden, low, high, cfg.log_std_init, rng);
        let vf = ValueFunction::new(obs_dim, &cfg.hidden, cfg.vf_lr, max_rows, threads, rng);
        let (a, np) = (policy.act_dim, policy.n_params());
        Ok(Trpo {
            gw: policy.workspace(max_rows, threads),
            mu_old: vec![0.0; max_rows * a],
            log_std_old: vec![0.0; a],
            logp_old: vec![0.0; max_rows],
            d_mu: vec![0.0; max_rows * a],
            d_log_std: vec![0.0; a],
            theta_old: vec![0.0; np],
            theta: vec![0.0; np],
            g: vec![0.0; np],
            x: vec![0.0; np],
            hx: vec![0.0; np],
            cg: CgWorkspace::new(np),
            policy,
            vf,
            cfg,
        })
    }

    /// H v = (F + damping I) v on the states of the last forward pass at theta_old.
    fn hvp(policy: &mut DiagGaussian, gw: &mut GaussianWorkspace, damping: f32, v: &[f32], out: &mut [f32]) {
        policy.fisher_vector_product(gw, v, out);
        out.iter_mut().zip(v).for_each(|(o, &v)| *o += damping * v);
    }

    /// One policy step (Schulman et al. 2015, Appendix C; Spinning Up's `trpo.update`): the
    /// natural gradient x = H^-1 g by `cg_iters` conjugate-gradient iterations on
    /// Fisher-vector products, the maximal step sqrt(2 delta / x^T H x) x, shrunk by
    /// `backtrack_coeff` until the mean KL(pi_old || pi) <= delta and the surrogate improves
    /// (`backtrack_iters` tries, else theta_old is kept); then `train_v_iters` value steps.
    pub fn update(&mut self, b: &EpochBatch) -> UpdateStats {
        let (n, a, cfg) = (b.n, self.policy.act_dim, &self.cfg);
        // theta_old: mu_old, log pi_old and the gradient g of L = -1/n sum r A at r = 1.
        let mu = self.policy.mean(&mut self.gw, b.obs());
        self.mu_old[..n * a].copy_from_slice(mu);
        self.log_std_old.copy_from_slice(&self.policy.log_std);
        for r in 0..n {
            self.logp_old[r] = log_prob(&mu[r * a..(r + 1) * a], &self.policy.log_std, &b.act()[r * a..]);
        }
        let loss_old =
            surrogate(mu, &self.policy.log_std, b, &self.logp_old[..n], Some((&mut self.d_mu, &mut self.d_log_std)));
        self.policy.backward(&mut self.gw, &self.d_mu, &self.d_log_std);
        self.policy.grads_to(&mut self.g);
        self.policy.params_to(&mut self.theta_old);
        // x = H^-1 g, and the step size that puts the quadratic KL model at delta (Appendix C).
        let (policy, gw) = (&mut self.policy, &mut self.gw);
        let mut hvp = |v: &[f32], out: &mut [f32]| Trpo::hvp(policy, gw, cfg.damping_coeff, v, out);
        conjugate_gradient(&mut hvp, &self.g, cfg.cg_iters, &mut self.x, &mut self.cg);
        hvp(&self.x, &mut self.hx);
        let alpha = (2.0 * cfg.delta as f64 / (dot(&self.x, &self.hx) + 1e-8)).sqrt() as f32;
        // Backtracking line search on theta = theta_old - coeff^j alpha x.
        let (mut pi_loss, mut mean_kl, mut accepted) = (loss_old, 0.0, false);
        for j in 0..cfg.backtrack_iters {
            let step = alpha * cfg.backtrack_coeff.powi(j as i32);
            for ((t, &t0), &x) in self.theta.iter_mut().zip(&self.theta_old).zip(&self.x) {
                *t = t0 - step * x;
            }
            self.policy.set_params(&self.theta);
            let mu = self.policy.mean(&mut self.gw, b.obs());
            pi_loss = surrogate(mu, &self.policy.log_std, b, &self.logp_old[..n], None);
            mean_kl = (0..n)
                .map(|r| {
                    let s = r * a..(r + 1) * a;
                    kl(&self.mu_old[s.clone()], &self.log_std_old, &mu[s], &self.policy.log_std) as f64
                })
                .sum::<f64>() as f32
                / n as f32;
            if mean_kl <= cfg.delta && pi_loss <= loss_old {
                accepted = true;
                break;
            }
        }
        if !accepted {
            self.policy.set_params(&self.theta_old);
        }
        let v_loss = self.vf.fit(b.obs(), b.ret(), cfg.train_v_iters);
        UpdateStats {
            q_loss: v_loss,
            pi_loss,
            scale: mean_kl,
            mean_log_std: self.policy.mean_log_std(),
            mean_q: b.mean_value(),
            diag: Default::default(),
            log_std_low: f32::NAN,
        }
    }
}

/// TRPO's surrogate loss L = -1/n sum r A, r = pi(a|s) / pi_old(a|s) (Schulman et al. 2015,
/// eq. 14, negated), over the rows of `mu`; with `grads`, dL/dmu and dL/dlog_std (summed).
fn surrogate(
    mu: &[f32],
    log_std: &[f32],
    b: &EpochBatch,
    logp_old: &[f32],
    mut grads: Option<(&mut [f32], &mut [f32])>,
) -> f32 {
    let (n, a) = (logp_old.len(), log_std.len());
    if let Some((_, d_ls)) = grads.as_mut() {
        d_ls.fill(0.0);
    }
    let mut loss = 0.0f64;
    for r in 0..n {
        let (m, x) = (&mu[r * a..(r + 1) * a], &b.act()[r * a..(r + 1) * a]);
        let ratio_adv = (log_prob(m, log_std, x) - logp_old[r]).exp() * b.adv()[r];
        loss -= ratio_adv as f64;
        if let Some((d_mu, d_ls)) = grads.as_mut() {
            log_prob_grad(m, log_std, x, -ratio_adv / n as f32, &mut d_mu[r * a..(r + 1) * a], d_ls);
        }
    }
    (loss / n as f64) as f32
}

/// Buffers of [`conjugate_gradient`]: residual r, direction p, and A p.
pub struct CgWorkspace {
    pub r: Vec<f32>,
    pub p: Vec<f32>,
    pub z: Vec<f32>,
}

impl CgWorkspace {
    pub fn new(n: usize) -> Self {
        CgWorkspace { r: vec![0.0; n], p: vec![0.0; n], z: vec![0.0; n] }
    }
}

fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(&x, &y)| x as f64 * y as f64).sum()
}

/// `iters` conjugate-gradient iterations for A x = b from x = 0 (Hestenes and Stiefel 1952;
/// Spinning Up's `cg`), A symmetric positive definite given by its product `apply(v, out)`.
/// Dot products in f64.
pub fn conjugate_gradient(
    apply: &mut impl FnMut(&[f32], &mut [f32]),
    b: &[f32],
    iters: usize,
    x: &mut [f32],
    ws: &mut CgWorkspace,
) {
    x.fill(0.0);
    ws.r.copy_from_slice(b);
    ws.p.copy_from_slice(b);
    let mut r_dot_old = dot(&ws.r, &ws.r);
    for _ in 0..iters {
        apply(&ws.p, &mut ws.z);
        let alpha = r_dot_old / (dot(&ws.p, &ws.z) + 1e-8);
        for ((x, r), (&p, &z)) in x.iter_mut().zip(ws.r.iter_mut()).zip(ws.p.iter().zip(&ws.z)) {
            *x += (alpha * p as f64) as f32;
            *r -= (alpha * z as f64) as f32;
        }
        let r_dot_new = dot(&ws.r, &ws.r);
        let beta = r_dot_new / r_dot_old;
        for (p, &r) in ws.p.iter_mut().zip(&ws.r) {
            *p = r + (beta * *p as f64) as f32;
        }
        r_dot_old = r_dot_new;
    }
}

impl Checkpointed for Trpo {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        self.policy.save(&format!("{prefix}pi"), store);
        self.vf.save(&format!("{prefix}vf"), store);
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> anyhow::Result<()> {
        self.policy.load(&format!("{prefix}pi"), store)?;
        self.vf.load(&format!("{prefix}vf"), store)
    }
}

impl super::OnPolicy for Trpo {
    fn policy(&self) -> &crate::policy::DiagGaussian {
        &self.policy
    }
    fn value_function(&mut self) -> &mut ValueFunction {
        &mut self.vf
    }
    fn update(&mut self, batch: &EpochBatch) -> UpdateStats {
        Trpo::update(self, batch)
    }
}

impl super::AlgoConfig for TrpoConfig {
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
