//! The paper's off-policy trust-region algorithm (Li, Zhong, He, IJCNN 2023; Algorithm 1), `--algo otr`.
//!
//! Each gradient step, on a minibatch of B transitions from the replay buffer D:
//! 1. Critics (eqs. 25-27): y = r + gamma (1 - d) min_i Q_target_i(s', a'), a' ~ pi_theta(.|s');
//!    both Q_phi_i regress to y; targets move by Polyak averaging with beta (no entropy term).
//! 2. Policy (eqs. 21-24, 28-29): for each state s_b, N actions a_n ~ pi_theta_bar (the target
//!    policy, which is the current one: it is replaced after every step); advantages
//!    A = Q(s_b, a_n) - 1/N sum_n Q(s_b, a_n) (eq. 24); the scale C is the maximum over a sliding
//!    window of w estimates C_k = gamma^2 max|A| / (1 - gamma)^2 (eqs. 28-29); the target ratio
//!    r_hat = exp(A/C) / mean_n exp(A/C) (eq. 22); the gradient (1/B) sum_b sum_n (1 - r_hat)
//!    grad log pi(a_n|s_b) (eq. 21) is applied by Adam (descent on J_pi, eq. 18).
//!
//! log pi(a_n|s_b) comes from mu(s_b), sigma(s_b) in closed form, so the policy network runs on
//! the B states; the B*N rows go through the Q networks, whose first layer splits into a state
//! part computed once per state and an action part per sample.

use super::{TwinQ, UpdateStats};
use crate::buffer::Batch;
use crate::checkpoint::{Checkpointed, TensorStore};
use crate::nn::{eval_split, MlpWorkspace, QEvalWorkspace};
use crate::policy::{LogStd, PolicyWorkspace, SquashedGaussian};
use rand::Rng;
use std::collections::VecDeque;

/// Hyperparameters, with the paper's Table I values as defaults.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OtrConfig {
    /// Discount factor gamma.
    pub gamma: f32,
    /// Learning rate lambda_pi of the policy.
    pub lr_pi: f32,
    /// Learning rate lambda_Q of the Q networks.
    pub lr_q: f32,
    /// Minibatch size B.
    pub batch_size: usize,
    /// Action samples per state N.
    pub n_action_samples: usize,
    /// Polyak coefficient beta of the target Q networks.
    pub polyak: f32,
    /// Sliding window w for the scale C.
    pub window: usize,
    /// Hidden layer sizes of all networks.
    pub hidden: Vec<usize>,
    /// "state" (a log-std head, clamped to [log_std_min, 2]), "vector" (one learned vector, the
    /// author's code) or "fixed" (a constant log_std_init: only the mean learns).
    pub log_std: String,
    /// Initial value of the log-std vector (its constant value when "fixed").
    pub log_std_init: f32,
    /// Floor of the log-std. The paper's update has no entropy term and nothing holds the spread
    /// in place (it collapses on Hopper: see results/README.md); -20 is SAC's clamp, i.e. no floor
    /// in practice. A floor such as -2 keeps exploration noise sigma >= 0.135 before the tanh.
    pub log_std_min: f32,
    /// The author's code adds -log pi * (1 - gamma)^4 to the advantage (an entropy-like counterweight).
    pub logp_advantage_term: bool,
    /// Which critic estimates the advantage of eq. (24): "min" (the smaller of the twins, as in the
    /// target of eq. 27) or "q1" (the paper writes one Q_phi; half the cost of the B*N-row pass).
    pub advantage_q: String,
}

impl Default for OtrConfig {
    fn default() -> Self {
        OtrConfig {
            gamma: 0.99,
            lr_pi: 1e-3,
            lr_q: 1e-3,
            batch_size: 256,
            n_action_samples: 50,
            polyak: 0.995,
            window: 200,
            hidden: vec![256, 256],
            log_std: "state".into(),
            log_std_init: -0.5,
            log_std_min: crate::policy::LOG_STD_MIN,
            logp_advantage_term: false,
            advantage_q: "min".into(),
        }
    }
}

impl OtrConfig {
    pub fn validate(&self) -> Result<(), String> {
        self.log_std_mode()?;
        if !(self.log_std_min.is_finite() && self.log_std_min < crate::policy::LOG_STD_MAX) {
            return Err(format!(
                "otr.log_std_min must be finite and below {}, not {}",
                crate::policy::LOG_STD_MAX,
                self.log_std_min
            ));
        }
        if self.log_std != "state" && self.log_std_init < self.log_std_min {
            return Err(format!(
                "otr.log_std_init ({}) is below otr.log_std_min ({})",
                self.log_std_init, self.log_std_min
            ));
        }
        if !["min", "q1"].contains(&self.advantage_q.as_str()) {
            return Err(format!("otr.advantage_q must be \"min\" or \"q1\", not \"{}\"", self.advantage_q));
        }
        Ok(())
    }

    pub fn log_std_mode(&self) -> Result<LogStd, String> {
        match self.log_std.as_str() {
            "state" => Ok(LogStd::StateDependent),
            "vector" => Ok(LogStd::StateIndependent { init: self.log_std_init }),
            "fixed" => Ok(LogStd::Fixed { value: self.log_std_init }),
            other => Err(format!("otr.log_std must be \"state\", \"vector\" or \"fixed\", not \"{other}\"")),
        }
    }
}

/// The learner's state: networks, optimisers, the C window and work buffers.
pub struct Otr {
    pub cfg: OtrConfig,
    pub policy: SquashedGaussian,
    pub critics: TwinQ,
    /// The last w estimates C_k (eq. 29).
    pub c_window: VecDeque<f32>,
    pw: PolicyWorkspace,
    qws: [MlpWorkspace; 2],
    qeval: QEvalWorkspace,
    q2: Vec<f32>,
    next_act: Vec<f32>,
    y: Vec<f32>,
    d_out: [Vec<f32>; 2],
    eps: Vec<f32>,
    acts: Vec<f32>,
    qmin: Vec<f32>,
    q1: Vec<f32>,
    logp: Vec<f32>,
}

impl Otr {
    pub fn new(cfg: OtrConfig, obs_dim: usize, low: &[f64], high: &[f64], rng: &mut impl Rng) -> Result<Self, String> {
        let act_dim = low.len();
        let policy = SquashedGaussian::new(obs_dim, &cfg.hidden, low, high, cfg.log_std_mode()?, cfg.lr_pi, rng)
            .with_log_std_min(cfg.log_std_min);
        let critics = TwinQ::new(obs_dim, act_dim, &cfg.hidden, cfg.lr_q, rng);
        let (b, n) = (cfg.batch_size, cfg.n_action_samples);
        Ok(Otr {
            pw: policy.workspace(b),
            qws: critics.workspaces(b, b),
            qeval: QEvalWorkspace::new(&critics.q[0], b, n, 1),
            q2: vec![0.0; b * n],
            next_act: vec![0.0; b * act_dim],
            y: vec![0.0; b],
            d_out: [vec![0.0; b], vec![0.0; b]],
            eps: vec![0.0; b * n * act_dim],
            acts: vec![0.0; b * n * act_dim],
            qmin: vec![0.0; b * n],
            q1: vec![0.0; b * n],
            logp: vec![0.0; b * n],
            c_window: VecDeque::with_capacity(cfg.window + 1),
            cfg,
            policy,
            critics,
        })
    }

    /// Threads for the B*N-row Q evaluations (the B-row minibatch passes stay on one thread: at
    /// 256 rows, handing work to a second core costs more than it saves).
    pub fn set_threads(&mut self, threads: usize) {
        let (b, n) = (self.cfg.batch_size, self.cfg.n_action_samples);
        self.qeval = QEvalWorkspace::new(&self.critics.q[0], b, n, threads.max(1));
    }

    /// One gradient step of Algorithm 1 on `batch` (B transitions).
    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> UpdateStats {
        let cfg = &self.cfg;
        let (b, n, a) = (cfg.batch_size, cfg.n_action_samples, self.policy.act_dim);
        let gamma = cfg.gamma;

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
        let seed: u64 = rng.random();
        self.policy.sample_n(&self.pw, b, n, seed, &mut self.eps, &mut self.acts, &mut self.logp);
        // Q(s_b, a_n) over the B*N rows: min of the twin critics.
        eval_split(&self.critics.q[0], &mut self.qeval, &batch.obs, &self.acts, n, &mut self.q1);
        if cfg.advantage_q == "min" {
            eval_split(&self.critics.q[1], &mut self.qeval, &batch.obs, &self.acts, n, &mut self.q2);
            for k in 0..b * n {
                self.q1[k] = self.q1[k].min(self.q2[k]);
            }
        }
        let mut mean_q = 0.0;
        for k in 0..b * n {
            self.qmin[k] = self.q1[k];
            if cfg.logp_advantage_term {
                self.qmin[k] -= self.logp[k] * (1.0 - gamma).powi(4);
            }
            mean_q += self.qmin[k] / (b * n) as f32;
        }
        // Advantages (eq. 24) and their largest magnitude.
        let mut max_abs_a = 0.0f32;
        for bi in 0..b {
            let row = &mut self.qmin[bi * n..(bi + 1) * n];
            let m = row.iter().sum::<f32>() / n as f32;
            for v in row.iter_mut() {
                *v -= m;
                max_abs_a = max_abs_a.max(v.abs());
            }
        }
        // C: sliding-window maximum of C_k = gamma^2 eps / (1 - gamma)^2 (eqs. 28-29).
        let c_k = gamma * gamma * max_abs_a / ((1.0 - gamma) * (1.0 - gamma));
        self.c_window.push_back(c_k);
        while self.c_window.len() > cfg.window.max(1) {
            self.c_window.pop_front();
        }
        let c = self.c_window.iter().copied().fold(0.0f32, f32::max).max(1e-12);
        // Target ratios (eq. 22) and the policy gradient (eq. 21), per state in closed form.
        self.pw.d_mu[..b * a].iter_mut().for_each(|x| *x = 0.0);
        self.pw.d_log_sigma[..b * a].iter_mut().for_each(|x| *x = 0.0);
        let mut pi_loss = 0.0;
        for bi in 0..b {
            let adv = &self.qmin[bi * n..(bi + 1) * n];
            let top = adv.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let z: f32 = adv.iter().map(|&x| ((x - top) / c).exp()).sum::<f32>() / n as f32;
            for ni in 0..n {
                let r_hat = ((adv[ni] - top) / c).exp() / z;
                let w = (1.0 - r_hat) / b as f32;
                // J_pi at theta = theta_k: 1/2 (1 - r_hat)^2 (eq. 18).
                pi_loss += 0.5 * (1.0 - r_hat) * (1.0 - r_hat) / (b * n) as f32;
                for i in 0..a {
                    let e = self.eps[(bi * n + ni) * a + i];
                    let sigma = self.pw.log_sigma[bi * a + i].exp();
                    // d log pi / d mu = eps / sigma, d log pi / d log sigma = eps^2 - 1 (a fixed).
                    self.pw.d_mu[bi * a + i] += w * e / sigma;
                    self.pw.d_log_sigma[bi * a + i] += w * (e * e - 1.0);
                }
            }
        }
        let mean_log_std = self.policy.mean_log_std(&self.pw, b);
        self.policy.backward(&mut self.pw, b);
        self.policy.apply_gradients();
        UpdateStats { q_loss, pi_loss, scale: c, mean_log_std, mean_q }
    }
}

impl Checkpointed for Otr {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        self.policy.save(&format!("{prefix}policy"), store);
        self.critics.save(&format!("{prefix}critic"), store);
        let window: Vec<f32> = self.c_window.iter().copied().collect();
        store.put(format!("{prefix}c_window"), &window);
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> anyhow::Result<()> {
        self.policy.load(&format!("{prefix}policy"), store)?;
        self.critics.load(&format!("{prefix}critic"), store)?;
        let window = store.get_any(&format!("{prefix}c_window"))?;
        if window.len() > self.cfg.window.max(1) {
            anyhow::bail!("checkpoint C window holds {} estimates, the window is {}", window.len(), self.cfg.window);
        }
        self.c_window = window.iter().copied().collect();
        Ok(())
    }
}
