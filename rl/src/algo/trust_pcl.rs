//! Trust-PCL (Nachum, Norouzi, Xu, Schuurmans, "Trust-PCL: An Off-Policy Trust Region Method for
//! Continuous Control", ICLR 2018), `--algo trust-pcl`: the paper's third trust-region baseline.
//!
//! A Gaussian policy pi_theta and a state value V_phi are learned together by driving the
//! multi-step path-consistency error of sub-trajectories s_{t:t+d} of the replay buffer to zero:
//! ```text
//! C(s_{t:t+d}) = -V_phi(s_t) + gamma^d V'(s_{t+d})
//!                + sum_{i<d} gamma^i (r_{t+i} - (tau + lambda) log pi_theta(a_{t+i}|s_{t+i})
//!                                              + lambda log pi~(a_{t+i}|s_{t+i}))
//! ```
//! pi~ is the lagged prior policy (the Polyak average of theta, `target_lag`), V' the lagged
//! value (the authors' `use_target_values`); tau is the entropy and lambda the relative-entropy
//! regulariser. The paper's updates are the semi-gradients of C^2 / 2 with (tau + lambda) taken
//! into the policy's step size:
//! ```text
//! d theta ∝  C sum_i gamma^i grad log pi_theta(a_{t+i}|s_{t+i})      d phi ∝ C grad V_phi(s_t)
//! ```
//! as the authors' `objective.py` (class `PCL`) writes them, with C clipped to [-1, 1]
//! (`clip_adv`), one Adam over both networks and a global-norm clip of the gradient.
//!
//! lambda is not a hyperparameter: it is the Lagrange multiplier of the trust region, the lambda
//! at which reweighting the last episodes by exp(R / lambda) moves the episode distribution by
//! KL = epsilon * (mean episode length) ([`lambda_for_epsilon`], the authors'
//! `controller.find_best_eps_lambda`), smoothed over updates.
//!
//! Where this follows the authors' code rather than the paper, or departs from it:
//! - the value network reads [s, s^2] (`baseline.py`; `value_squared_obs`);
//! - an episode cut by the time limit bootstraps V'(s_T) (the authors' code treats the limit as
//!   terminal: every other algorithm here bootstraps truncation, so this one does too);
//! - windows are sampled from the replay buffer's per-env streams with the authors' recency
//!   weighting, rather than as every start position of 64 stored 10-step segments
//!   ([`crate::data::ReplayBuffer::sample_windows`]);
//! - networks are 256x256 ReLU as every method here (the paper's Section V); the authors' tanh
//!   networks with the glorot initialisation are not used.

use super::{Diagnostics, UpdateStats, WindowSettings};
use crate::data::WindowBatch;
use crate::format::{Checkpointed, TensorStore};
use crate::nn::{global_norm, Activation, Adam, AdamConfig, GemmConfig, GradMode, Mlp, MlpWorkspace};
use crate::policy::diag::{entropy, log_prob, log_prob_grad, DiagGaussian, GaussianWorkspace};
use anyhow::Result;
use rand::Rng;
use std::collections::VecDeque;

/// Hyperparameters: the authors' MuJoCo command (pcl_rl README, "Trust-PCL" on MuJoCo) unless
/// said otherwise; the names of their flags in parentheses.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrustPclConfig {
    /// Discount (`gamma=0.995`).
    pub gamma: f32,
    /// Window length d of the consistency error (`rollout=1`; the README tunes it over 1, 5, 10).
    pub rollout: usize,
    /// Entropy regulariser tau (`tau=0.0` for MuJoCo).
    pub tau: f32,
    /// Trust-region size epsilon, a bound on the length-averaged KL per update
    /// (`max_divergence=0.001`; the README tunes it over 0.0005, 0.001, 0.002).
    pub max_divergence: f64,
    /// Finished episodes whose returns and lengths set lambda (controller.py: the last 20).
    pub lambda_episodes: usize,
    /// lambda <- keep * lambda + (1 - keep) * lambda(epsilon) at every update (objective.py: 0.99).
    pub lambda_keep: f64,
    /// Upper end of lambda's bisection, and lambda(epsilon) until more than 8 episodes have ended
    /// (controller.py: [0, 1000] and 500).
    pub lambda_max: f64,
    /// lambda before the first update (`eps_lambda=0.0`).
    pub lambda_init: f64,
    /// Adam's learning rate (`learning_rate=1e-4`) and epsilon (objective.py: 2e-4).
    pub lr: f32,
    pub adam_eps: f32,
    /// Global L2-norm clip of the gradient of both networks (`clip_norm=40`).
    pub clip_norm: f32,
    /// The consistency error that weights the gradients is clipped to [-clip_error, clip_error]
    /// (`clip_adv=1`).
    pub clip_error: f32,
    /// Weight of the value's loss beside the policy's (`critic_weight=1.0`).
    pub critic_weight: f32,
    /// Polyak coefficient of the prior policy and lagged value per update (`target_network_lag=0.99`).
    pub target_lag: f32,
    /// Windows per update: the authors' 64 replayed 10-step segments with a window at every
    /// start position (`replay_batch_size=64`, `max_step=10`).
    pub batch_size: usize,
    /// Env steps (over all envs) between updates (`max_step=10`: one update per 10-step sample).
    pub env_steps_per_update: usize,
    /// Replay capacity in transitions, first in first out (`replay_buffer_size=5000` segments
    /// of 10 steps, `eviction=fifo`).
    pub buffer_size: usize,
    /// Recency weighting of replay: a transition stored k updates ago is sampled with weight
    /// exp(-replay_alpha * k) (`replay_buffer_alpha=0.001`, `prioritize_by=step`).
    pub replay_alpha: f64,
    /// No update before the buffer holds this many transitions (the authors wait for 64 segments).
    pub learning_starts: usize,
    pub hidden: Vec<usize>,
    /// Initial log-std of the state-independent spread (the authors draw it from glorot-uniform,
    /// mean 0).
    pub log_std_init: f32,
    /// The value network reads [s, s^2] (baseline.py) rather than s.
    pub value_squared_obs: bool,
}

impl Default for TrustPclConfig {
    fn default() -> Self {
        TrustPclConfig {
            gamma: 0.995,
            rollout: 1,
            tau: 0.0,
            max_divergence: 0.001,
            lambda_episodes: 20,
            lambda_keep: 0.99,
            lambda_max: 1000.0,
            lambda_init: 0.0,
            lr: 1e-4,
            adam_eps: 2e-4,
            clip_norm: 40.0,
            clip_error: 1.0,
            critic_weight: 1.0,
            target_lag: 0.99,
            batch_size: 640,
            env_steps_per_update: 10,
            buffer_size: 50_000,
            replay_alpha: 0.001,
            learning_starts: 640,
            hidden: vec![256, 256],
            log_std_init: 0.0,
            value_squared_obs: true,
        }
    }
}

impl TrustPclConfig {
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("rollout", self.rollout),
            ("batch_size", self.batch_size),
            ("env_steps_per_update", self.env_steps_per_update),
            ("buffer_size", self.buffer_size),
            ("lambda_episodes", self.lambda_episodes),
        ];
        if let Some((k, _)) = positive.iter().find(|(_, v)| *v == 0) {
            return Err(format!("trust-pcl.{k} must be positive"));
        }
        if !(self.max_divergence > 0.0) || !(self.lambda_max > 0.0) {
            return Err("trust-pcl.max_divergence and trust-pcl.lambda_max must be positive".into());
        }
        if !(0.0..=1.0).contains(&self.lambda_keep) || !(0.0..=1.0).contains(&self.target_lag) {
            return Err("trust-pcl.lambda_keep and trust-pcl.target_lag must lie in [0, 1]".into());
        }
        Ok(())
    }
}

/// Bisection steps of [`lambda_for_epsilon`] (controller.py: max(4, 1 + log2(1000 / 0.1))).
const BISECTION_STEPS: usize = 14;
/// Fewer finished episodes than this give lambda_max / 2 (controller.py: "<= 8 episodes").
const MIN_EPISODES: usize = 9;

/// KL(pi* || pi~) estimated on episodes with returns `returns`: pi* reweights the empirical
/// episode distribution (standing in for samples of the prior) by exp(R / lambda), so
/// KL = sum_k w_k log(N w_k) with w = softmax(R / lambda).
pub fn reweighting_kl(returns: impl Iterator<Item = f64> + Clone, lambda: f64) -> f64 {
    let n = returns.clone().count() as f64;
    let max = returns.clone().fold(f64::NEG_INFINITY, f64::max);
    let z: f64 = returns.clone().map(|r| ((r - max) / lambda).exp()).sum();
    let log_mean_z = z.ln() - n.ln();
    returns.map(|r| ((r - max) / lambda - log_mean_z).exp() / n * ((r - max) / lambda - log_mean_z)).sum()
}

/// The lambda whose reweighting of `episodes` (return, length) has KL = epsilon * mean length:
/// the trust region of size epsilon per step (the authors' find_best_eps_lambda). The KL falls
/// as lambda grows (to 0 as lambda -> inf, to log N as lambda -> 0), so bisection on
/// [0, lambda_max] finds it; lambda_max / 2 with too few episodes to estimate it.
pub fn lambda_for_epsilon(episodes: &[(f64, usize)], epsilon: f64, lambda_max: f64) -> f64 {
    if episodes.len() < MIN_EPISODES {
        return lambda_max / 2.0;
    }
    let returns = episodes.iter().map(|e| e.0);
    let mean_len = episodes.iter().map(|e| e.1 as f64).sum::<f64>() / episodes.len() as f64;
    let target = epsilon * mean_len;
    let (mut lo, mut hi) = (0.0, lambda_max);
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if reweighting_kl(returns.clone(), mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The inputs of the consistency errors of `n` windows.
pub struct Consistency<'a> {
    pub batch: &'a WindowBatch,
    /// V_phi(s_t) per window.
    pub v_start: &'a [f32],
    /// V'(s_{t+L}) per window (multiplied by the window's `live`).
    pub v_boot: &'a [f32],
    /// log pi_theta and log pi~ per row (`n * d` rows; rows past a window's length unused).
    pub logp: &'a [f32],
    pub logp_prior: &'a [f32],
    pub gamma: f32,
    pub tau: f32,
    pub lambda: f32,
}

impl Consistency<'_> {
    /// C of every window into `out` (see the module documentation): a window of L <= d
    /// transitions (cut by its episode's end or the newest stored step) bootstraps
    /// gamma^L live V'(s_{t+L}).
    pub fn errors(&self, out: &mut [f32]) {
        let (b, d) = (self.batch, self.batch.d);
        for (w, c) in out.iter_mut().enumerate().take(b.n) {
            let mut sum = 0.0f32;
            let mut disc = 1.0f32;
            for i in 0..b.len[w] {
                let r = w * d + i;
                sum += disc * (b.rew[r] - (self.tau + self.lambda) * self.logp[r] + self.lambda * self.logp_prior[r]);
                disc *= self.gamma;
            }
            *c = -self.v_start[w] + disc * b.live[w] * self.v_boot[w] + sum;
        }
    }
}

/// The value network's input for the observations `rows`: s, or [s, s^2] (baseline.py).
fn value_features<'a>(rows: impl Iterator<Item = &'a [f32]>, squared: bool, out: &mut Vec<f32>) {
    out.clear();
    for row in rows {
        out.extend_from_slice(row);
        if squared {
            out.extend(row.iter().map(|x| x * x));
        }
    }
}

/// The learner: policy and prior, value and lagged value, their Adams, lambda and the episodes
/// lambda is computed from, and buffers for a batch's passes.
pub struct TrustPcl {
    pub cfg: TrustPclConfig,
    pub policy: DiagGaussian,
    /// pi~, the lagged prior policy.
    pub prior: DiagGaussian,
    pub value: Mlp,
    /// V', the lagged value.
    pub value_lagged: Mlp,
    pi_opt: Adam,
    log_std_opt: Adam,
    v_opt: Adam,
    /// The relative-entropy regulariser as smoothed over updates.
    pub lambda: f64,
    /// (return, length) of the last `lambda_episodes` finished episodes.
    pub episodes: VecDeque<(f64, usize)>,
    obs_dim: usize,
    gw: GaussianWorkspace,
    prior_gw: GaussianWorkspace,
    vws: MlpWorkspace,
    lagged_ws: MlpWorkspace,
    feats: Vec<f32>,
    logp: Vec<f32>,
    logp_prior: Vec<f32>,
    v_start: Vec<f32>,
    v_boot: Vec<f32>,
    err: Vec<f32>,
    d_mu: Vec<f32>,
    d_log_std: Vec<f32>,
    d_v: Vec<f32>,
}

impl TrustPcl {
    /// Networks for `spec`'s observations and action box from `rng`, buffers for
    /// `cfg.batch_size` windows of `cfg.rollout` steps, products on `spec.threads` threads. The
    /// prior and lagged value start equal to the online networks.
    pub fn new(cfg: TrustPclConfig, spec: &super::LearnerSpec, rng: &mut impl Rng) -> anyhow::Result<Self> {
        let (obs_dim, low, high, threads) = (spec.obs_dim, spec.low, spec.high, spec.threads);
        let policy = DiagGaussian::new(obs_dim, &cfg.hidden, low, high, cfg.log_std_init, rng);
        let in_v = if cfg.value_squared_obs { 2 * obs_dim } else { obs_dim };
        let mut sizes = vec![in_v];
        sizes.extend_from_slice(&cfg.hidden);
        sizes.push(1);
        let value = Mlp::new(&sizes, Activation::Relu, Activation::Identity, rng);
        let (n, a) = (cfg.batch_size, policy.act_dim);
        let rows = n * cfg.rollout;
        let adam = AdamConfig { eps: cfg.adam_eps, ..AdamConfig::with_lr(cfg.lr) };
        let gemm = GemmConfig::with_threads(threads.max(1));
        Ok(TrustPcl {
            pi_opt: Adam::new(policy.net.n_params(), adam),
            log_std_opt: Adam::new(a, adam),
            v_opt: Adam::new(value.n_params(), adam),
            gw: policy.workspace(rows, threads),
            prior_gw: policy.workspace(rows, threads),
            vws: MlpWorkspace::new(&value, n).with_gemm(gemm),
            lagged_ws: MlpWorkspace::new(&value, n).with_gemm(gemm),
            feats: Vec::with_capacity(n * in_v),
            logp: vec![0.0; rows],
            logp_prior: vec![0.0; rows],
            v_start: vec![0.0; n],
            v_boot: vec![0.0; n],
            err: vec![0.0; n],
            d_mu: vec![0.0; rows * a],
            d_log_std: vec![0.0; a],
            d_v: vec![0.0; n],
            lambda: cfg.lambda_init,
            episodes: VecDeque::new(),
            obs_dim,
            prior: policy.clone(),
            value_lagged: value.clone(),
            policy,
            value,
            cfg,
        })
    }

    /// An episode of the behaviour policy ended after `len` steps with return `ret`.
    pub fn episode_ended(&mut self, ret: f64, len: usize) {
        self.episodes.push_back((ret, len));
        while self.episodes.len() > self.cfg.lambda_episodes {
            self.episodes.pop_front();
        }
    }

    /// The passes of a batch: log pi and log pi~ of every row, V(s_t) (cached for the backward
    /// pass) and V'(s_{t+L}); then the consistency errors into `self.err`.
    fn forward(&mut self, b: &WindowBatch) {
        let (a, rows, od) = (self.policy.act_dim, b.n * b.d, self.obs_dim);
        let obs = &b.obs[..rows * od];
        for (net, gw, out) in
            [(&self.policy, &mut self.gw, &mut self.logp), (&self.prior, &mut self.prior_gw, &mut self.logp_prior)]
        {
            let mu = net.mean(gw, obs);
            for r in 0..rows {
                out[r] = log_prob(&mu[r * a..(r + 1) * a], &net.log_std, &b.act[r * a..(r + 1) * a]);
            }
        }
        let sq = self.cfg.value_squared_obs;
        value_features(b.last_obs[..b.n * od].chunks_exact(od), sq, &mut self.feats);
        self.v_boot[..b.n].copy_from_slice(self.value_lagged.forward(&mut self.lagged_ws, &self.feats));
        value_features((0..b.n).map(|w| &b.obs[w * b.d * od..(w * b.d + 1) * od]), sq, &mut self.feats);
        self.v_start[..b.n].copy_from_slice(self.value.forward(&mut self.vws, &self.feats));
        let c = Consistency {
            batch: b,
            v_start: &self.v_start,
            v_boot: &self.v_boot,
            logp: &self.logp,
            logp_prior: &self.logp_prior,
            gamma: self.cfg.gamma,
            tau: self.cfg.tau,
            lambda: self.lambda as f32,
        };
        c.errors(&mut self.err);
    }

    /// The gradients of one batch (after [`Self::forward`]) into the networks' gradient buffers:
    /// the policy's of -mean_w clip(C_w) sum_i gamma^i log pi(a_i|s_i), the value's of
    /// -critic_weight mean_w clip(C_w) V(s_t), C held fixed. Returns (policy surrogate, value surrogate).
    fn backward(&mut self, b: &WindowBatch) -> (f32, f32) {
        let (a, d, n) = (self.policy.act_dim, b.d, b.n);
        let inv_n = 1.0 / n as f32;
        let clip = self.cfg.clip_error;
        self.d_mu[..n * d * a].fill(0.0);
        self.d_log_std.fill(0.0);
        let (mut pi_loss, mut v_loss) = (0.0f64, 0.0f64);
        // The means of the last forward pass are in the workspace's output.
        let mu = self.gw.ws.output();
        for w in 0..n {
            let adv = self.err[w].clamp(-clip, clip);
            let mut disc = 1.0f32;
            for i in 0..b.len[w] {
                let r = w * d + i;
                let wt = -adv * disc * inv_n;
                pi_loss += (wt * self.logp[r]) as f64;
                let (m, x) = (&mu[r * a..(r + 1) * a], &b.act[r * a..(r + 1) * a]);
                log_prob_grad(m, &self.policy.log_std, x, wt, &mut self.d_mu[r * a..(r + 1) * a], &mut self.d_log_std);
                disc *= self.cfg.gamma;
            }
            self.d_v[w] = -self.cfg.critic_weight * adv * inv_n;
            v_loss += (self.d_v[w] * self.v_start[w]) as f64;
        }
        let rows = n * d;
        // DiagGaussian::backward reads the rows of its last mean pass: the whole batch.
        self.policy.backward(&mut self.gw, &self.d_mu[..rows * a], &self.d_log_std);
        self.value.backward(&mut self.vws, &self.d_v[..n], GradMode::Overwrite);
        (pi_loss as f32, v_loss as f32)
    }

    /// One update on `b`: lambda from the recent episodes, the consistency errors, the gradient
    /// step of both networks (clipped together to `clip_norm`), then the lagged networks.
    pub fn update(&mut self, b: &WindowBatch) -> UpdateStats {
        let cfg = &self.cfg;
        let fresh = lambda_for_epsilon(self.episodes.make_contiguous(), cfg.max_divergence, cfg.lambda_max);
        self.lambda = cfg.lambda_keep * self.lambda + (1.0 - cfg.lambda_keep) * fresh;
        self.forward(b);
        let (pi_loss, _) = self.backward(b);
        let stats = self.stats(b, pi_loss);
        // One global norm over both networks, as the authors' single optimizer clips it.
        let sq = |g: &[f32]| (global_norm(g) as f64).powi(2);
        let norm = (sq(self.policy.net.grads()) + sq(&self.policy.log_std_grad) + sq(self.value.grads())).sqrt();
        let coef = self.cfg.clip_norm as f64 / (norm + 1e-6);
        if coef < 1.0 {
            let c = coef as f32;
            self.policy.net.grads_mut().iter_mut().for_each(|g| *g *= c);
            self.policy.log_std_grad.iter_mut().for_each(|g| *g *= c);
            self.value.grads_mut().iter_mut().for_each(|g| *g *= c);
        }
        let p = &mut self.policy;
        let (params, grads) = p.net.params_and_grads_mut();
        self.pi_opt.step(params, grads);
        self.log_std_opt.step(&mut p.log_std, &p.log_std_grad);
        let (params, grads) = self.value.params_and_grads_mut();
        self.v_opt.step(params, grads);
        let lag = self.cfg.target_lag;
        self.prior.net.polyak_from(&self.policy.net, lag);
        for (t, &s) in self.prior.log_std.iter_mut().zip(&self.policy.log_std) {
            *t = lag * *t + (1.0 - lag) * s;
        }
        self.value_lagged.polyak_from(&self.value, lag);
        stats
    }

    /// What the update reports (before its step): v_loss the mean C^2, lambda, mean V(s_t), and
    /// the mean KL(pi~ || pi) over the windows' first states with the policy's entropy.
    fn stats(&self, b: &WindowBatch, pi_loss: f32) -> UpdateStats {
        let n = b.n;
        let c2 = self.err[..n].iter().map(|c| (c * c) as f64).sum::<f64>() / n as f64;
        let mean_v = self.v_start[..n].iter().map(|&v| v as f64).sum::<f64>() / n as f64;
        let a = self.policy.act_dim;
        let (mu, mu_prior) = (self.gw.ws.output(), self.prior_gw.ws.output());
        let kl = (0..n)
            .map(|w| {
                let r = w * b.d;
                crate::policy::diag::kl(
                    &mu_prior[r * a..(r + 1) * a],
                    &self.prior.log_std,
                    &mu[r * a..(r + 1) * a],
                    &self.policy.log_std,
                ) as f64
            })
            .sum::<f64>()
            / n as f64;
        let mu_abs = (0..n).flat_map(|w| &mu[w * b.d * a..(w * b.d + 1) * a]).map(|m| m.abs() as f64).sum::<f64>()
            / (n * a) as f64;
        UpdateStats {
            q_loss: c2 as f32,
            pi_loss,
            scale: self.lambda as f32,
            mean_log_std: self.policy.mean_log_std(),
            mean_q: mean_v as f32,
            diag: Diagnostics {
                mu_abs: mu_abs as f32,
                kl: kl as f32,
                entropy: entropy(&self.policy.log_std),
                ..Diagnostics::default()
            },
            log_std_low: f32::NAN,
        }
    }
}

impl Checkpointed for TrustPcl {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        self.policy.save(&format!("{prefix}pi"), store);
        self.prior.save(&format!("{prefix}pi_prior"), store);
        self.value.save(&format!("{prefix}v"), store);
        self.value_lagged.save(&format!("{prefix}v_lagged"), store);
        self.pi_opt.save(&format!("{prefix}pi.net.adam"), store);
        self.log_std_opt.save(&format!("{prefix}pi.log_std.adam"), store);
        self.v_opt.save(&format!("{prefix}v.adam"), store);
        // f64 as text: Rust's shortest round-trip formatting reads back the same bits.
        store.put_scalar(format!("{prefix}lambda"), self.lambda);
        let eps: Vec<String> = self.episodes.iter().map(|(r, l)| format!("{r}:{l}")).collect();
        store.put_scalar(format!("{prefix}episodes"), eps.join(","));
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> Result<()> {
        self.policy.load(&format!("{prefix}pi"), store)?;
        self.prior.load(&format!("{prefix}pi_prior"), store)?;
        self.value.load(&format!("{prefix}v"), store)?;
        self.value_lagged.load(&format!("{prefix}v_lagged"), store)?;
        self.pi_opt.load(&format!("{prefix}pi.net.adam"), store)?;
        self.log_std_opt.load(&format!("{prefix}pi.log_std.adam"), store)?;
        self.v_opt.load(&format!("{prefix}v.adam"), store)?;
        self.lambda = store.scalar(&format!("{prefix}lambda"))?;
        let text: String = store.scalar(&format!("{prefix}episodes"))?;
        self.episodes.clear();
        for item in text.split(',').filter(|s| !s.is_empty()) {
            let parsed = item.split_once(':').and_then(|(r, l)| Some((r.parse().ok()?, l.parse().ok()?)));
            let e = parsed.ok_or_else(|| anyhow::anyhow!("{prefix}episodes: '{item}' is not RETURN:LENGTH"))?;
            self.episodes.push_back(e);
        }
        Ok(())
    }
}

impl super::PathConsistency for TrustPcl {
    fn policy(&self) -> &DiagGaussian {
        &self.policy
    }
    fn episode_ended(&mut self, ret: f64, len: usize) {
        TrustPcl::episode_ended(self, ret, len)
    }
    fn update(&mut self, batch: &WindowBatch) -> UpdateStats {
        TrustPcl::update(self, batch)
    }
}

impl super::AlgoConfig for TrustPclConfig {
    fn batch_size(&self) -> usize {
        self.batch_size
    }
    fn validate(&self) -> Result<(), String> {
        TrustPclConfig::validate(self)
    }
    fn windows(&self) -> Option<WindowSettings> {
        Some(WindowSettings {
            batch_size: self.batch_size,
            rollout: self.rollout,
            env_steps_per_update: self.env_steps_per_update,
            buffer_size: self.buffer_size,
            replay_alpha: self.replay_alpha,
            learning_starts: self.learning_starts,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::testutil::spec;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The KL of the reweighting falls from log N (lambda -> 0, all weight on the best episode)
    /// to 0 (lambda -> inf), and lambda(epsilon) hits KL = epsilon * mean length.
    #[test]
    fn lambda_meets_the_trust_region() {
        let episodes: Vec<(f64, usize)> = (0..20).map(|k| (10.0 * k as f64 + (k * k) as f64, 50 + 5 * k)).collect();
        let returns: Vec<f64> = episodes.iter().map(|e| e.0).collect();
        let mut last = f64::INFINITY;
        for lambda in [3.0, 10.0, 30.0, 100.0, 300.0, 1000.0] {
            let kl = reweighting_kl(returns.iter().copied(), lambda);
            assert!(kl < last && kl >= 0.0, "KL({lambda}) = {kl} after {last}");
            last = kl;
        }
        assert!((reweighting_kl(returns.iter().copied(), 1e-4) - 20f64.ln()).abs() < 1e-9);
        let mean_len = episodes.iter().map(|e| e.1 as f64).sum::<f64>() / 20.0;
        for eps in [5e-4, 1e-3, 2e-3] {
            let lambda = lambda_for_epsilon(&episodes, eps, 1000.0);
            let kl = reweighting_kl(returns.iter().copied(), lambda);
            // 14 halvings of [0, 1000] leave lambda within 0.06 of the root.
            let kl_at = |l: f64| reweighting_kl(returns.iter().copied(), l);
            let (lo, hi) = (kl_at(lambda + 0.07), kl_at(lambda - 0.07));
            assert!(lo <= eps * mean_len && eps * mean_len <= hi, "eps {eps}: lambda {lambda}, KL {kl}");
        }
        // A larger trust region allows a smaller lambda.
        assert!(lambda_for_epsilon(&episodes, 2e-3, 1e3) < lambda_for_epsilon(&episodes, 5e-4, 1e3));
        // Two episodes: KL = sum_k w_k log(2 w_k) in closed form.
        let (r0, r1, lam) = (0.0f64, 3.0f64, 2.0f64);
        let w1 = 1.0 / (1.0 + ((r0 - r1) / lam).exp());
        let w0 = 1.0 - w1;
        let closed = w0 * (2.0 * w0).ln() + w1 * (2.0 * w1).ln();
        assert!((reweighting_kl([r0, r1].into_iter(), lam) - closed).abs() < 1e-12);
        assert_eq!(lambda_for_epsilon(&episodes[..8], 1e-3, 1000.0), 500.0);
    }

    /// A tiny problem: 2-d observations, 1-d actions, 8x8 networks, windows of up to 3 steps
    /// (some cut short, some terminated).
    fn tiny(lambda: f64, tau: f32) -> (TrustPcl, WindowBatch) {
        let cfg = TrustPclConfig {
            hidden: vec![8, 8],
            rollout: 3,
            batch_size: 5,
            tau,
            gamma: 0.9,
            log_std_init: -0.3,
            // Large enough that no error is clipped: the gradients are those of C^2 / 2.
            clip_error: 1e6,
            ..TrustPclConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut l = TrustPcl::new(cfg, &spec(2, &[-1.0], &[1.0]), &mut rng).unwrap();
        l.lambda = lambda;
        // tanh hidden layers: smooth, so central differences are not spoilt by ReLU's kinks.
        l.policy.net = Mlp::new(&[2, 8, 8, 1], Activation::Tanh, Activation::Identity, &mut rng);
        l.value = Mlp::new(&[4, 8, 8, 1], Activation::Tanh, Activation::Identity, &mut rng);
        (l.prior.net, l.value_lagged) = (l.policy.net.clone(), l.value.clone());
        // A prior that differs from the policy, so that log pi~ is not log pi.
        for p in l.prior.net.params_mut() {
            *p += rng.random_range(-0.1..0.1);
        }
        l.prior.log_std[0] = -0.1;
        let mut b = WindowBatch::new(5, 3, 2, 1);
        for x in b.obs.iter_mut().chain(b.last_obs.iter_mut()) {
            *x = rng.random_range(-1.0..1.0);
        }
        for x in b.act.iter_mut() {
            *x = rng.random_range(-1.0..1.0);
        }
        for x in b.rew.iter_mut() {
            *x = rng.random_range(-0.5..0.5);
        }
        b.len.copy_from_slice(&[3, 1, 2, 3, 3]);
        b.live.copy_from_slice(&[1.0, 0.0, 1.0, 0.0, 1.0]);
        (l, b)
    }

    /// sum_w C_w^2 / 2 / n, recomputed from scratch.
    fn half_sq_error(l: &mut TrustPcl, b: &WindowBatch) -> f64 {
        l.forward(b);
        l.err[..b.n].iter().map(|&c| 0.5 * (c as f64).powi(2)).sum::<f64>() / b.n as f64
    }

    /// The value's gradient is that of mean C^2 / 2, and the policy's is that gradient divided by
    /// tau + lambda (the paper's update takes tau + lambda into the step size): checked
    /// against central differences of the loss recomputed through the networks.
    #[test]
    fn consistency_gradients_match_finite_differences() {
        for (lambda, tau) in [(0.7, 0.0), (0.2, 0.3)] {
            let (mut l, b) = tiny(lambda, tau);
            l.forward(&b);
            assert!(l.err[..b.n].iter().all(|c| c.abs() > 1e-3), "errors {:?}", &l.err[..b.n]);
            l.backward(&b);
            let scale = tau as f64 + lambda;
            let value_grad: Vec<f64> = l.value.grads().iter().map(|&g| g as f64).collect();
            let pi_grad: Vec<f64> = l.policy.net.grads().iter().map(|&g| g as f64 * scale).collect();
            let std_grad = l.policy.log_std_grad[0] as f64 * scale;
            let h = 3e-3f32;
            let fd = |l: &mut TrustPcl, get: &dyn Fn(&mut TrustPcl) -> &mut f32| {
                let x0 = *get(l);
                *get(l) = x0 + h;
                let up = half_sq_error(l, &b);
                *get(l) = x0 - h;
                let down = half_sq_error(l, &b);
                *get(l) = x0;
                (up - down) / (2.0 * h as f64)
            };
            let close = |what: &str, analytic: f64, numeric: f64| {
                let tol = 2e-2 * numeric.abs().max(analytic.abs()) + 1e-4;
                assert!((analytic - numeric).abs() <= tol, "{what}: analytic {analytic:.6e}, numeric {numeric:.6e}");
            };
            let mut checked = 0;
            for j in (0..l.value.n_params()).step_by(3) {
                let numeric = fd(&mut l, &|l: &mut TrustPcl| &mut l.value.params_mut()[j]);
                close(&format!("value parameter {j}"), value_grad[j], numeric);
                checked += (numeric.abs() > 1e-4) as usize;
            }
            for j in (0..l.policy.net.n_params()).step_by(3) {
                let numeric = fd(&mut l, &|l: &mut TrustPcl| &mut l.policy.net.params_mut()[j]);
                close(&format!("policy parameter {j}"), pi_grad[j], numeric);
                checked += (numeric.abs() > 1e-4) as usize;
            }
            let numeric = fd(&mut l, &|l: &mut TrustPcl| &mut l.policy.log_std[0]);
            close("log-std", std_grad, numeric);
            assert!(checked > 20, "only {checked} non-zero gradients checked");
        }
    }

    /// C by hand for a window of two steps that bootstraps, and one that terminates.
    #[test]
    fn consistency_error_by_hand() {
        let mut b = WindowBatch::new(2, 2, 1, 1);
        b.rew.copy_from_slice(&[1.0, 2.0, 3.0, 0.0]);
        b.len.copy_from_slice(&[2, 1]);
        b.live.copy_from_slice(&[1.0, 0.0]);
        let (g, tau, lam) = (0.5f32, 0.1f32, 0.2f32);
        let logp = [-1.0, -2.0, -0.5, 0.0];
        let logp_prior = [-1.5, -1.0, -0.25, 0.0];
        let c = Consistency {
            batch: &b,
            v_start: &[4.0, 5.0],
            v_boot: &[6.0, 7.0],
            logp: &logp,
            logp_prior: &logp_prior,
            gamma: g,
            tau,
            lambda: lam,
        };
        let mut out = [0.0; 2];
        c.errors(&mut out);
        let term = |r: f32, lp: f32, lq: f32| r - (tau + lam) * lp + lam * lq;
        let c0 = -4.0 + g * g * 6.0 + term(1.0, -1.0, -1.5) + g * term(2.0, -2.0, -1.0);
        let c1 = -5.0 + term(3.0, -0.5, -0.25);
        assert!((out[0] - c0).abs() < 1e-6 && (out[1] - c1).abs() < 1e-6, "{out:?} vs {c0}, {c1}");
    }

    /// Save and load give back the same learner: a second update from each is identical.
    #[test]
    fn checkpoint_round_trip_is_exact() {
        let (mut l, b) = tiny(0.5, 0.0);
        for k in 0..12 {
            l.episode_ended(10.0 + k as f64 / 3.0, 20 + k);
        }
        l.update(&b);
        let mut store = TensorStore::default();
        l.save("", &mut store);
        let (mut m, _) = tiny(0.0, 0.0);
        m.load("", &TensorStore::from_bytes(&store.to_bytes().unwrap()).unwrap()).unwrap();
        assert_eq!(m.lambda.to_bits(), l.lambda.to_bits());
        assert_eq!(m.episodes, l.episodes);
        let (s1, s2) = (l.update(&b), m.update(&b));
        assert_eq!(s1.q_loss.to_bits(), s2.q_loss.to_bits());
        assert_eq!(l.policy.net.params(), m.policy.net.params());
        assert_eq!(l.value_lagged.params(), m.value_lagged.params());
    }
}
