//! The learner: Algorithm 1's update (critics, then the policy's score-function step), the
//! closed-form entropy gradient and the KL-bounded step.

use super::{AdvantageQ, Entropy, EntropyEstimator, LrSchedule, OtrConfig};
use crate::algo::{Diagnostics, LearnerSpec, OffPolicy, TwinQ, UpdateStats};
use crate::data::Batch;
use crate::format::{Checkpointed, TensorStore};
use crate::nn::{eval_split, Adam, AdamConfig, MlpWorkspace, QEvalWorkspace};
use crate::policy::{PolicyWorkspace, SquashedGaussian};
use rand::Rng;
use std::collections::VecDeque;

/// The learner's state: networks, optimisers, the C window and work buffers.
pub struct Otr {
    pub cfg: OtrConfig,
    pub policy: SquashedGaussian,
    pub critics: TwinQ,
    /// The last w estimates C_k (eq. 29).
    pub c_window: VecDeque<f32>,
    /// log alpha of `entropy = "auto"` and its optimiser.
    pub log_alpha: f32,
    alpha_opt: Adam,
    target_entropy: f32,
    pw: PolicyWorkspace,
    qws: [MlpWorkspace; 2],
    qeval: QEvalWorkspace,
    q2: Vec<f32>,
    next_act: Vec<f32>,
    y: Vec<f32>,
    d_out: [Vec<f32>; 2],
    eps: Vec<f32>,
    acts: Vec<f32>,
    /// Q(s_b, a_n) over the B*N rows (the min of the twins, or Q_1).
    q1: Vec<f32>,
    logp: Vec<f32>,
    /// The advantages A(s_b, a_n) of eq. (24) (f64: the author's term is ~1e-8 of them).
    adv: Vec<f64>,
    /// |A|/C per row, for its median.
    ratio: Vec<f32>,
    /// pi_old's mu and log sigma on the batch, and its parameters, for the step's KL.
    old_mu: Vec<f32>,
    old_log_sigma: Vec<f32>,
    theta_old: Vec<f32>,
    theta_new: Vec<f32>,
}

/// Halvings of a KL-bounded step before it is dropped.
const BACKTRACK_STEPS: usize = 10;

impl Otr {
    /// Networks for `spec`'s observations and action box from `rng`, buffers for batches of
    /// `cfg.batch_size` with `cfg.n_action_samples` actions each. The B*N-row Q evaluations run
    /// on `spec.threads`; the B-row minibatch passes stay on one thread (at 256 rows, handing
    /// work to a second core costs more than it saves).
    pub fn new(cfg: OtrConfig, spec: &LearnerSpec, rng: &mut impl Rng) -> anyhow::Result<Self> {
        cfg.validate().map_err(anyhow::Error::msg)?;
        let (obs_dim, low, high) = (spec.obs_dim, spec.low, spec.high);
        let act_dim = low.len();
        let policy = SquashedGaussian::new(obs_dim, &cfg.hidden, low, high, cfg.log_std_mode(), cfg.lr_pi, rng)
            .with_log_std_min(cfg.log_std_min)
            .with_head_log_std_init(cfg.log_std_init)
            .with_clamp_passes_inward(cfg.clamp_inward);
        let critics = TwinQ::new(obs_dim, act_dim, &cfg.hidden, cfg.lr_q, rng);
        let (b, n) = (cfg.batch_size, cfg.n_action_samples);
        Ok(Otr {
            pw: policy.workspace(b),
            qws: critics.workspaces(b, b),
            qeval: QEvalWorkspace::new(&critics.q[0], b, n, spec.threads.max(1)),
            q2: vec![0.0; b * n],
            next_act: vec![0.0; b * act_dim],
            y: vec![0.0; b],
            d_out: [vec![0.0; b], vec![0.0; b]],
            eps: vec![0.0; b * n * act_dim],
            acts: vec![0.0; b * n * act_dim],
            q1: vec![0.0; b * n],
            logp: vec![0.0; b * n],
            adv: vec![0.0; b * n],
            ratio: vec![0.0; b * n],
            old_mu: vec![0.0; b * act_dim],
            old_log_sigma: vec![0.0; b * act_dim],
            theta_old: Vec::with_capacity(policy.net.n_params() + act_dim),
            theta_new: Vec::with_capacity(policy.net.n_params() + act_dim),
            c_window: VecDeque::with_capacity(cfg.window + 1),
            log_alpha: cfg.alpha_init.ln(),
            alpha_opt: Adam::new(1, AdamConfig::with_lr(cfg.lr_alpha)),
            target_entropy: cfg.target_entropy_per_dim * act_dim as f32,
            cfg,
            policy,
            critics,
        })
    }

    /// Set the policy's learning rate for env step `step` of a run of `steps`. A function of the
    /// step count alone, so a resumed run continues the schedule exactly.
    pub fn set_progress(&mut self, step: usize, steps: usize) {
        if self.cfg.lr_schedule == LrSchedule::Linear {
            let end = if self.cfg.lr_decay_steps > 0 { self.cfg.lr_decay_steps } else { steps.max(1) } as f64;
            let hold = self.cfg.lr_hold_fraction as f64 * end;
            let t = ((step as f64 - hold) / (end - hold)).clamp(0.0, 1.0);
            let (from, to) = (self.cfg.lr_pi as f64, self.cfg.lr_pi_final as f64);
            self.policy.set_lr((from + (to - from) * t) as f32);
        }
    }

    /// One gradient step of Algorithm 1 on `batch` (B transitions).
    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> UpdateStats {
        let cfg = &self.cfg;
        let (b, n, a) = (cfg.batch_size, cfg.n_action_samples, self.policy.act_dim);
        let (gamma, window) = (cfg.gamma, cfg.window.max(1));
        let (tuned_entropy, bounded) = (cfg.entropy == Entropy::Auto, cfg.max_kl > 0.0 || cfg.max_kl_spread > 0.0);

        // 1. Critics: target (eqs. 26-27) with a' ~ pi_theta(.|s'), min of the two targets.
        self.policy.act_sample(&mut self.pw, &batch.next_obs, rng, &mut self.next_act);
        self.critics.target_min(&mut self.qws, &batch.next_obs, &self.next_act, &mut self.y);
        for r in 0..b {
            self.y[r] = batch.rew[r] + gamma * (1.0 - batch.done[r]) * self.y[r];
        }
        let q_loss = self.critics.regress(&mut self.qws, &batch.obs, &batch.act, &self.y, &mut self.d_out);
        self.critics.polyak(cfg.polyak);

        // 2. Policy: N samples per state from the target policy (= the current policy).
        self.policy.dist(&mut self.pw, &batch.obs);
        self.old_mu.copy_from_slice(&self.pw.mu[..b * a]);
        self.old_log_sigma.copy_from_slice(&self.pw.log_sigma[..b * a]);
        let seed: u64 = rng.random();
        self.policy.sample_n(&self.pw, b, n, seed, &mut self.eps, &mut self.acts, &mut self.logp);
        // Q(s_b, a_n) over the B*N rows: min of the twin critics.
        eval_split(&self.critics.q[0], &mut self.qeval, &batch.obs, &self.acts, n, &mut self.q1);
        if cfg.advantage_q == AdvantageQ::Min {
            eval_split(&self.critics.q[1], &mut self.qeval, &batch.obs, &self.acts, n, &mut self.q2);
            for k in 0..b * n {
                self.q1[k] = self.q1[k].min(self.q2[k]);
            }
        }
        let mean_q = (self.q1.iter().map(|&q| q as f64).sum::<f64>() / (b * n) as f64) as f32;
        let mean_logp = self.logp.iter().map(|&x| x as f64).sum::<f64>() / (b * n) as f64;
        // Advantages (eq. 24), with -alpha log pi inside the centring when the entropy is tuned
        // and the author's -log pi (1 - gamma)^4 after it.
        let alpha = if tuned_entropy { self.log_alpha.exp() as f64 } else { 0.0 };
        let author = if cfg.logp_advantage_term { ((1.0 - gamma) as f64).powi(4) } else { 0.0 };
        // Closed form: the entropy's advantage is the squash's part of -log pi alone, log pi plus
        // the noise's 1/2 |eps|^2 (the rest of the Gaussian's part is the same for every sample
        // of a state, and the centring removes it).
        let closed = tuned_entropy && cfg.entropy_estimator == EntropyEstimator::Closed;
        let mut max_abs_a = 0.0f64;
        for bi in 0..b {
            let rows = bi * n..(bi + 1) * n;
            let (q, lp, adv) = (&self.q1[rows.clone()], &self.logp[rows.clone()], &mut self.adv[rows]);
            for (ni, ((v, &q), &lp)) in adv.iter_mut().zip(q).zip(lp).enumerate() {
                let noise = if closed {
                    let e = &self.eps[(bi * n + ni) * a..(bi * n + ni + 1) * a];
                    0.5 * e.iter().map(|&x| x as f64 * x as f64).sum::<f64>()
                } else {
                    0.0
                };
                *v = q as f64 - alpha * (lp as f64 + noise);
            }
            let m = adv.iter().sum::<f64>() / n as f64;
            for (v, &lp) in adv.iter_mut().zip(lp) {
                *v = *v - m - author * lp as f64;
                max_abs_a = max_abs_a.max(v.abs());
            }
        }
        // C: sliding-window maximum of C_k = gamma^2 eps / (1 - gamma)^2 (eqs. 28-29); window 1
        // is the author's C of the current batch.
        let c_k = (gamma as f64 * gamma as f64 * max_abs_a / ((1.0 - gamma as f64) * (1.0 - gamma as f64))) as f32;
        self.c_window.push_back(c_k);
        while self.c_window.len() > window {
            self.c_window.pop_front();
        }
        let c = self.c_window.iter().copied().fold(0.0f32, f32::max).max(1e-12);
        let c64 = c as f64;
        let pi_loss = self.score_gradient(c64);
        if closed {
            // The sampled Gaussian part alpha |eps|^2 / 2, centred per state, gives eq. (21)'s
            // sum_n (1 - r_hat_n) (eps_ni^2 - 1) / B an expected -alpha (N - 1) / (C B) per
            // log sigma coordinate (first order in A/C <= 1e-4; Var eps^2 = 2) and 0 per mean
            // coordinate: add that expectation instead.
            let g = (-alpha * (n - 1) as f64 / (c64 * b as f64)) as f32;
            self.pw.d_log_sigma[..b * a].iter_mut().for_each(|x| *x += g);
        }
        let mid = b * n / 2;
        let adv_c_median = *self.ratio.select_nth_unstable_by(mid, |x, y| x.total_cmp(y)).1;
        let mean_log_std = self.policy.mean_log_std(&self.pw, b);
        let (log_std_at_max, log_std_at_min) = self.policy.log_std_at_bounds(&self.pw, b);
        let mu_abs = self.policy.mean_abs_mu(&self.pw, b);
        let log_std_low = self.pw.log_std_raw_min;
        if tuned_entropy {
            // SAC's dual: minimise -log alpha (log pi + H_target); this step used alpha before it.
            let mut la = [self.log_alpha];
            self.alpha_opt.step(&mut la, &[-(mean_logp as f32 + self.target_entropy)]);
            self.log_alpha = la[0];
        }
        if bounded {
            self.policy.params_into(&mut self.theta_old);
        }
        self.policy.backward(&mut self.pw, b);
        self.policy.apply_gradients();
        let (kl, step_frac) = if bounded { self.bound_step(&batch.obs) } else { (self.step_kl(&batch.obs), 1.0) };
        let diag = Diagnostics {
            adv_max: max_abs_a as f32,
            adv_c_median,
            log_std_at_max,
            log_std_at_min,
            mu_abs,
            kl: kl as f32,
            entropy: -mean_logp as f32,
            alpha: if tuned_entropy { alpha as f32 } else { f32::NAN },
            step_frac,
        };
        UpdateStats { q_loss, pi_loss: pi_loss as f32, scale: c, mean_log_std, mean_q, diag, log_std_low }
    }

    /// The target ratios (eq. 22) of the advantages in `adv` with scale `c`, and the gradient of
    /// eq. (21) into `pw.d_mu`, `pw.d_log_sigma` for the samples `eps` of the last `dist`; returns
    /// J_pi at theta = theta_k (eq. 18, the mean over the B*N samples; eq. 21 is the gradient of N
    /// times it). Also fills `ratio` with |A|/C.
    fn score_gradient(&mut self, c: f64) -> f64 {
        let (b, n, a) = (self.cfg.batch_size, self.cfg.n_action_samples, self.policy.act_dim);
        self.pw.d_mu[..b * a].iter_mut().for_each(|x| *x = 0.0);
        self.pw.d_log_sigma[..b * a].iter_mut().for_each(|x| *x = 0.0);
        let mut pi_loss = 0.0f64;
        for bi in 0..b {
            let adv = &self.adv[bi * n..(bi + 1) * n];
            // 1 - r_hat = -expm1(x_n - logmeanexp x) with x = A/C ~ 1e-4: as a difference of
            // two numbers near 1 it would keep ~3 digits in f32.
            let top = adv.iter().copied().fold(f64::NEG_INFINITY, f64::max) / c;
            let lme = top + (adv.iter().map(|&x| (x / c - top).exp()).sum::<f64>() / n as f64).ln();
            for ni in 0..n {
                let x = adv[ni] / c;
                self.ratio[bi * n + ni] = x.abs() as f32;
                let one_minus_r = -(x - lme).exp_m1();
                pi_loss += 0.5 * one_minus_r * one_minus_r / (b * n) as f64;
                let w = (one_minus_r / b as f64) as f32;
                for i in 0..a {
                    let e = self.eps[(bi * n + ni) * a + i];
                    let sigma = self.pw.log_sigma[bi * a + i].exp();
                    // d log pi / d mu = eps / sigma, d log pi / d log sigma = eps^2 - 1 (a fixed).
                    self.pw.d_mu[bi * a + i] += w * e / sigma;
                    self.pw.d_log_sigma[bi * a + i] += w * (e * e - 1.0);
                }
            }
        }
        pi_loss
    }

    /// KL(pi_new || pi_old) of the step just taken on `obs`, mean and spread parts.
    fn step_kl_parts(&mut self, obs: &[f32]) -> (f64, f64) {
        let b = self.policy.dist(&mut self.pw, obs);
        self.policy.kl_from(&self.pw, &self.old_mu, &self.old_log_sigma, b)
    }

    fn step_kl(&mut self, obs: &[f32]) -> f64 {
        let (m, s) = self.step_kl_parts(obs);
        m + s
    }

    /// Shorten the step just taken until each part of its KL is within its bound: first to the
    /// length a quadratic KL predicts, then by halves; dropped if ten halvings do not suffice.
    /// Returns the step's KL and the fraction of it kept.
    fn bound_step(&mut self, obs: &[f32]) -> (f64, f32) {
        let bounds = [self.cfg.max_kl as f64, self.cfg.max_kl_spread as f64];
        let within =
            |kl: (f64, f64)| (bounds[0] <= 0.0 || kl.0 <= bounds[0]) && (bounds[1] <= 0.0 || kl.1 <= bounds[1]);
        let kl = self.step_kl_parts(obs);
        if within(kl) {
            return (kl.0 + kl.1, 1.0);
        }
        self.policy.params_into(&mut self.theta_new);
        let ratio = |bound: f64, kl: f64| if bound > 0.0 && kl > bound { (bound / kl).sqrt() } else { 1.0 };
        let mut frac = (ratio(bounds[0], kl.0).min(ratio(bounds[1], kl.1)) * 0.95) as f32;
        for _ in 0..BACKTRACK_STEPS {
            self.policy.set_params_between(&self.theta_old, &self.theta_new, frac);
            let kl = self.step_kl_parts(obs);
            if within(kl) {
                return (kl.0 + kl.1, frac);
            }
            frac *= 0.5;
        }
        self.policy.set_params_between(&self.theta_old, &self.theta_new, 0.0);
        (0.0, 0.0)
    }
}

impl Checkpointed for Otr {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        self.policy.save(&format!("{prefix}policy"), store);
        self.critics.save(&format!("{prefix}critic"), store);
        let window: Vec<f32> = self.c_window.iter().copied().collect();
        store.put(format!("{prefix}c_window"), &window);
        store.put(format!("{prefix}log_alpha"), &[self.log_alpha]);
        self.alpha_opt.save(&format!("{prefix}log_alpha.adam"), store);
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> anyhow::Result<()> {
        self.policy.load(&format!("{prefix}policy"), store)?;
        self.critics.load(&format!("{prefix}critic"), store)?;
        let window = store.get_any(&format!("{prefix}c_window"))?;
        if window.len() > self.cfg.window.max(1) {
            anyhow::bail!("checkpoint C window holds {} estimates, the window is {}", window.len(), self.cfg.window);
        }
        self.c_window = window.iter().copied().collect();
        // Checkpoints from before the entropy option have no alpha: it keeps its initial value.
        if let Ok(la) = store.get(&format!("{prefix}log_alpha"), 1) {
            self.log_alpha = la[0];
            self.alpha_opt.load(&format!("{prefix}log_alpha.adam"), store)?;
        }
        Ok(())
    }
}

impl OffPolicy for Otr {
    fn policy(&self) -> &crate::policy::SquashedGaussian {
        &self.policy
    }
    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }
    fn set_progress(&mut self, step: usize, steps: usize) {
        Otr::set_progress(self, step, steps)
    }
    fn normalize_obs(&self) -> bool {
        self.cfg.normalize_obs
    }
    fn update(&mut self, batch: &Batch, rng: &mut rand_chacha::ChaCha8Rng) -> UpdateStats {
        Otr::update(self, batch, rng)
    }
}

#[cfg(test)]
#[path = "tests.rs"]
mod tests;
