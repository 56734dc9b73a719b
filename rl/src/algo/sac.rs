//! Soft actor-critic with automatic entropy tuning (Haarnoja et al. 2018), `--algo sac`, with
//! Stable-Baselines3's defaults (256x256 networks, batch 256, lr 3e-4, tau 0.005, target entropy
//! -dim(A), initial entropy coefficient 1).
//!
//! Each gradient step on a minibatch: a ~ pi(.|s) reparameterised (u = mu + sigma eps);
//! alpha: minimise -log_alpha (log pi(a|s) + H_target); critics regress to
//! y = r + gamma (1 - d) (min_i Q_target_i(s', a') - alpha log pi(a'|s')); actor: minimise
//! alpha log pi(a|s) - min_i Q_i(s, a) through the squashing; targets by Polyak averaging.

use super::{TwinQ, UpdateStats};
use crate::buffer::Batch;
use crate::nn::{Adam, AdamConfig, MlpWorkspace};
use crate::policy::{log1m_tanh2, std_normal, LogStd, PolicyWorkspace, SquashedGaussian};
use rand::Rng;

/// Hyperparameters (SB3 defaults).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    pub gamma: f32,
    pub lr: f32,
    pub batch_size: usize,
    /// Polyak coefficient of the targets (1 - tau).
    pub polyak: f32,
    pub hidden: Vec<usize>,
    /// Initial entropy coefficient alpha.
    pub alpha_init: f32,
    /// Target entropy; None means -dim(A).
    pub target_entropy: Option<f32>,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            gamma: 0.99,
            lr: 3e-4,
            batch_size: 256,
            polyak: 0.995,
            hidden: vec![256, 256],
            alpha_init: 1.0,
            target_entropy: None,
        }
    }
}

/// The learner's state.
pub struct Sac {
    pub cfg: SacConfig,
    pub policy: SquashedGaussian,
    pub critics: TwinQ,
    pub log_alpha: f32,
    alpha_opt: Adam,
    target_entropy: f32,
    pw: PolicyWorkspace,
    qws: MlpWorkspace,
    qws2: MlpWorkspace,
    eps: Vec<f32>,
    act: Vec<f32>,
    logp: Vec<f32>,
    y: Vec<f32>,
    d_out: Vec<f32>,
    d_out2: Vec<f32>,
    q1: Vec<f32>,
    dq_da: Vec<f32>,
}

impl Sac {
    pub fn new(cfg: SacConfig, obs_dim: usize, low: &[f64], high: &[f64], rng: &mut impl Rng) -> Self {
        let act_dim = low.len();
        let policy = SquashedGaussian::new(obs_dim, &cfg.hidden, low, high, LogStd::StateDependent, cfg.lr, rng);
        let critics = TwinQ::new(obs_dim, act_dim, &cfg.hidden, cfg.lr, rng);
        let b = cfg.batch_size;
        Sac {
            log_alpha: cfg.alpha_init.ln(),
            alpha_opt: Adam::new(1, AdamConfig::with_lr(cfg.lr)),
            target_entropy: cfg.target_entropy.unwrap_or(-(act_dim as f32)),
            pw: policy.workspace(b),
            qws: critics.workspace(b, b),
            qws2: critics.workspace(b, b),
            eps: vec![0.0; b * act_dim],
            act: vec![0.0; b * act_dim],
            logp: vec![0.0; b],
            y: vec![0.0; b],
            d_out: vec![0.0; b],
            d_out2: vec![0.0; b],
            q1: vec![0.0; b],
            dq_da: vec![0.0; b * act_dim],
            cfg,
            policy,
            critics,
        }
    }

    /// Reparameterised samples for `obs` into self.act / self.eps / self.logp (mu, sigma in pw).
    fn sample(&mut self, obs: &[f32], rng: &mut impl Rng) {
        let a = self.policy.act_dim;
        let rows = self.policy.dist(&mut self.pw, obs);
        for r in 0..rows {
            for i in 0..a {
                let k = r * a + i;
                self.eps[k] = std_normal(rng);
                let u = self.pw.mu[k] + self.pw.log_sigma[k].exp() * self.eps[k];
                self.act[k] = self.policy.squash(i, u);
            }
            self.logp[r] = self.policy.log_prob(
                &self.pw.mu[r * a..(r + 1) * a],
                &self.pw.log_sigma[r * a..(r + 1) * a],
                &self.eps[r * a..(r + 1) * a],
            );
        }
    }

    /// Threads for the matrix products. SAC's passes are B = 256 rows, where a second core costs
    /// more than it saves, so they stay on one thread whatever is asked.
    pub fn set_threads(&mut self, _threads: usize) {}

    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> UpdateStats {
        let (b, a) = (self.cfg.batch_size, self.policy.act_dim);
        let gamma = self.cfg.gamma;
        // Entropy coefficient (SB3 order: alpha from the current policy's samples first).
        self.sample(&batch.obs, rng);
        let mean_logp = self.logp.iter().sum::<f32>() / b as f32;
        let g = [-(mean_logp + self.target_entropy)];
        let mut la = [self.log_alpha];
        self.alpha_opt.step(&mut la, &g);
        self.log_alpha = la[0];
        let alpha = self.log_alpha.exp();

        // Critics.
        self.sample(&batch.next_obs, rng);
        self.y.copy_from_slice(self.critics.target[0].forward_split(&mut self.qws, &batch.next_obs, &self.act, 1));
        let qt2 = self.critics.target[1].forward_split(&mut self.qws, &batch.next_obs, &self.act, 1);
        for r in 0..b {
            let soft = self.y[r].min(qt2[r]) - alpha * self.logp[r];
            self.y[r] = batch.rew[r] + gamma * (1.0 - batch.done[r]) * soft;
        }
        let q_loss = self.critics.regress(&mut self.qws, &batch.obs, &batch.act, &self.y, &mut self.d_out);

        // Actor through min_i Q_i(s, a(u)): each critic's forward cache stays in its workspace.
        self.sample(&batch.obs, rng);
        self.q1.copy_from_slice(self.critics.q[0].forward_split(&mut self.qws, &batch.obs, &self.act, 1));
        let q2 = self.critics.q[1].forward_split(&mut self.qws2, &batch.obs, &self.act, 1);
        let (mut mean_q, mut pi_loss) = (0.0, 0.0);
        for r in 0..b {
            let qmin = self.q1[r].min(q2[r]);
            mean_q += qmin / b as f32;
            pi_loss += (alpha * self.logp[r] - qmin) / b as f32;
            // dQmin/dQ1 and dQmin/dQ2 select the smaller critic on each row.
            self.d_out[r] = if self.q1[r] <= q2[r] { 1.0 } else { 0.0 };
            self.d_out2[r] = 1.0 - self.d_out[r];
        }
        self.critics.q[0].input_grad(&mut self.qws, &self.d_out);
        self.critics.q[1].input_grad(&mut self.qws2, &self.d_out2);
        let (g1, g2) = (self.qws.action_grad(), self.qws2.action_grad());
        for k in 0..b * a {
            self.dq_da[k] = g1[k] + g2[k];
        }
        // dL/dmu, dL/dlog sigma of mean_b [alpha log pi - Qmin], pathwise (eps fixed).
        for r in 0..b {
            for i in 0..a {
                let k = r * a + i;
                let sigma = self.pw.log_sigma[k].exp();
                let u = self.pw.mu[k] + sigma * self.eps[k];
                let t = u.tanh();
                let da_du = (self.policy.high[i] - self.policy.low[i]) * 0.5 * log1m_tanh2(u).exp();
                // d log pi / du through -log(1 - tanh^2 u) = 2 tanh u; d log pi / dlog sigma has -1 too.
                let dl_du = alpha * 2.0 * t - self.dq_da[k] * da_du;
                self.pw.d_mu[k] = dl_du / b as f32;
                self.pw.d_log_sigma[k] = (dl_du * sigma * self.eps[k] - alpha) / b as f32;
            }
        }
        let mean_log_std = self.policy.mean_log_std(&self.pw, b);
        self.policy.backward(&mut self.pw, b);
        self.policy.apply_gradients();
        self.critics.polyak(self.cfg.polyak);
        UpdateStats { q_loss, pi_loss, scale: alpha, mean_log_std, mean_q }
    }
}
