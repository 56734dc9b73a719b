//! Soft actor-critic with automatic entropy tuning (Haarnoja et al. 2018), `--algo sac`, with
//! Stable-Baselines3's defaults (256x256 networks, batch 256, lr 3e-4, tau 0.005, target entropy
//! -dim(A), initial entropy coefficient 1).
//!
//! Each gradient step on a minibatch: a ~ pi(.|s) reparameterised (u = mu + sigma eps);
//! alpha: minimise -log_alpha (log pi(a|s) + H_target); critics regress to
//! y = r + gamma (1 - d) (min_i Q_target_i(s', a') - alpha log pi(a'|s')); actor: minimise
//! alpha log pi(a|s) - min_i Q_i(s, a) through the squashing; targets by Polyak averaging.

use super::{Diagnostics, TwinQ, UpdateStats};
use crate::data::Batch;
use crate::format::{Checkpointed, TensorStore};
use crate::nn::{Adam, AdamConfig, MlpWorkspace};
use crate::policy::{log1m_tanh2, LogStd, PolicyWorkspace, SquashedGaussian};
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
    pub alpha_opt: Adam,
    target_entropy: f32,
    /// Policy passes on the batch's states (kept for the actor's backward) and next states.
    pw: PolicyWorkspace,
    pw_next: PolicyWorkspace,
    qws: [MlpWorkspace; 2],
    /// Reparameterised samples on the states (eps, actions, log-probs) and on the next states.
    eps: Vec<f32>,
    act: Vec<f32>,
    logp: Vec<f32>,
    next_act: Vec<f32>,
    next_logp: Vec<f32>,
    y: Vec<f32>,
    d_out: [Vec<f32>; 2],
    q_pi: [Vec<f32>; 2],
    dq_da: Vec<f32>,
}

impl Sac {
    pub fn new(cfg: SacConfig, spec: &super::LearnerSpec, rng: &mut impl Rng) -> anyhow::Result<Self> {
        let (obs_dim, low, high) = (spec.obs_dim, spec.low, spec.high);
        let act_dim = low.len();
        let policy = SquashedGaussian::new(obs_dim, &cfg.hidden, low, high, LogStd::StateDependent, cfg.lr, rng);
        let critics = TwinQ::new(obs_dim, act_dim, &cfg.hidden, cfg.lr, rng);
        let b = cfg.batch_size;
        Ok(Sac {
            log_alpha: cfg.alpha_init.ln(),
            alpha_opt: Adam::new(1, AdamConfig::with_lr(cfg.lr)),
            target_entropy: cfg.target_entropy.unwrap_or(-(act_dim as f32)),
            pw: policy.workspace(b),
            pw_next: policy.workspace(b),
            qws: critics.workspaces(b, b),
            eps: vec![0.0; b * act_dim],
            act: vec![0.0; b * act_dim],
            logp: vec![0.0; b],
            next_act: vec![0.0; b * act_dim],
            next_logp: vec![0.0; b],
            y: vec![0.0; b],
            d_out: [vec![0.0; b], vec![0.0; b]],
            q_pi: [vec![0.0; b], vec![0.0; b]],
            dq_da: vec![0.0; b * act_dim],
            cfg,
            policy,
            critics,
        })
    }

    /// One gradient step on `batch`. Threads: the twin critics' passes run side by side on the
    /// current rayon pool (two threads at most); a 256-row product is not split further.
    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> UpdateStats {
        let b = self.cfg.batch_size;
        let gamma = self.cfg.gamma;
        // a ~ pi(.|s), reparameterised; used by the entropy coefficient and the actor (SB3 order).
        // The policy's passes on the states and on the next states run side by side.
        {
            let (policy, pw, pw_next) = (&self.policy, &mut self.pw, &mut self.pw_next);
            rayon::join(|| policy.dist(pw, &batch.obs), || policy.dist(pw_next, &batch.next_obs));
        }
        self.policy.sample_n(&self.pw, b, 1, rng.random(), &mut self.eps, &mut self.act, &mut self.logp);
        // alpha: this step uses the coefficient before its own update, as SB3 does.
        let alpha = self.log_alpha.exp();
        let mean_logp = self.logp.iter().sum::<f32>() / b as f32;
        let mut la = [self.log_alpha];
        self.alpha_opt.step(&mut la, &[-(mean_logp + self.target_entropy)]);
        self.log_alpha = la[0];

        // Critics: y = r + gamma (1 - d) (min_i Q_target_i(s', a') - alpha log pi(a'|s')).
        let mut scratch = std::mem::take(&mut self.dq_da);
        self.policy.sample_n(&self.pw_next, b, 1, rng.random(), &mut scratch, &mut self.next_act, &mut self.next_logp);
        self.dq_da = scratch;
        self.critics.target_min(&mut self.qws, &batch.next_obs, &self.next_act, &mut self.y);
        for r in 0..b {
            let soft = self.y[r] - alpha * self.next_logp[r];
            self.y[r] = batch.rew[r] + gamma * (1.0 - batch.done[r]) * soft;
        }
        let q_loss = self.critics.regress(&mut self.qws, &batch.obs, &batch.act, &self.y, &mut self.d_out);

        let (pi_loss, mean_q) = self.actor_gradient(&batch.obs, alpha);
        let mean_log_std = self.policy.mean_log_std(&self.pw, b);
        let (log_std_at_max, log_std_at_min) = self.policy.log_std_at_bounds(&self.pw, b);
        let log_std_low = self.pw.log_std_raw_min;
        let diag = Diagnostics {
            log_std_at_max,
            log_std_at_min,
            mu_abs: self.policy.mean_abs_mu(&self.pw, b),
            entropy: -mean_logp,
            alpha,
            ..Default::default()
        };
        self.policy.apply_gradients();
        self.critics.polyak(self.cfg.polyak);
        UpdateStats { q_loss, pi_loss, scale: alpha, mean_log_std, mean_q, diag, log_std_low }
    }
    /// The actor's loss mean_b [alpha log pi(a|s) - min_i Q_i(s, a)] at the samples `eps`/`act`/
    /// `logp` drawn from the last `dist` on `obs`, and its pathwise gradient (eps fixed) into the
    /// policy's gradients; the critics are only read. Returns (loss, mean min Q).
    fn actor_gradient(&mut self, obs: &[f32], alpha: f32) -> (f32, f32) {
        let (b, a) = (self.cfg.batch_size, self.policy.act_dim);
        // Actor through min_i Q_i(s, a(u)) with the updated critics, the twins side by side.
        {
            let ([c0, c1], [w0, w1], [q0, q1]) = (&self.critics.q, &mut self.qws, &mut self.q_pi);
            let act = &self.act;
            rayon::join(
                || q0.copy_from_slice(c0.forward_split(w0, obs, act, 1)),
                || q1.copy_from_slice(c1.forward_split(w1, obs, act, 1)),
            );
        }
        let (mut mean_q, mut pi_loss) = (0.0, 0.0);
        for r in 0..b {
            let (q1, q2) = (self.q_pi[0][r], self.q_pi[1][r]);
            let qmin = q1.min(q2);
            mean_q += qmin / b as f32;
            pi_loss += (alpha * self.logp[r] - qmin) / b as f32;
            // dQmin/dQ1 and dQmin/dQ2 select the smaller critic on each row.
            self.d_out[0][r] = if q1 <= q2 { 1.0 } else { 0.0 };
            self.d_out[1][r] = 1.0 - self.d_out[0][r];
        }
        {
            let ([c0, c1], [w0, w1], [d0, d1]) = (&self.critics.q, &mut self.qws, &self.d_out);
            rayon::join(|| c0.input_grad(w0, &d0[..b]), || c1.input_grad(w1, &d1[..b]));
        }
        let (g1, g2) = (self.qws[0].action_grad(), self.qws[1].action_grad());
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
        self.policy.backward(&mut self.pw, b);
        (pi_loss, mean_q)
    }
}

impl Checkpointed for Sac {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        self.policy.save(&format!("{prefix}policy"), store);
        self.critics.save(&format!("{prefix}critic"), store);
        store.put(format!("{prefix}log_alpha"), &[self.log_alpha]);
        self.alpha_opt.save(&format!("{prefix}log_alpha.adam"), store);
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> anyhow::Result<()> {
        self.policy.load(&format!("{prefix}policy"), store)?;
        self.critics.load(&format!("{prefix}critic"), store)?;
        self.log_alpha = store.get(&format!("{prefix}log_alpha"), 1)?[0];
        self.alpha_opt.load(&format!("{prefix}log_alpha.adam"), store)
    }
}

impl super::OffPolicy for Sac {
    fn policy(&self) -> &crate::policy::SquashedGaussian {
        &self.policy
    }
    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }
    fn update(&mut self, batch: &Batch, rng: &mut rand_chacha::ChaCha8Rng) -> UpdateStats {
        Sac::update(self, batch, rng)
    }
}

impl super::AlgoConfig for SacConfig {
    fn batch_size(&self) -> usize {
        self.batch_size
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::testutil::{check_policy_gradient, spec};
    use crate::nn::{Mlp, MlpWorkspace};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// min_i Q_i(obs_r, act_r) through the plain forward pass on concatenated rows (not the split
    /// first layer the learner uses).
    fn q_min(critics: &[Mlp; 2], obs: &[f32], act: &[f32], b: usize) -> Vec<f64> {
        let (od, ad) = (obs.len() / b, act.len() / b);
        let rows: Vec<f32> =
            (0..b).flat_map(|r| obs[r * od..(r + 1) * od].iter().chain(&act[r * ad..(r + 1) * ad]).copied()).collect();
        let q: Vec<Vec<f32>> = critics
            .iter()
            .map(|c| {
                let mut ws = MlpWorkspace::new(c, b);
                c.forward(&mut ws, &rows).to_vec()
            })
            .collect();
        (0..b).map(|r| q[0][r].min(q[1][r]) as f64).collect()
    }

    /// The actor's pathwise gradient against central differences of
    /// mean_b [alpha log pi(a(eps)|s) - min_i Q_i(s, a(eps))] with the noise eps fixed.
    #[test]
    fn actor_gradient_matches_finite_differences() {
        let cfg = SacConfig { batch_size: 5, hidden: vec![8], ..SacConfig::default() };
        let (b, od, a) = (5, 3, 2);
        let mut sac = Sac::new(cfg, &spec(od, &[-1.0, -2.0], &[1.0, 0.5]), &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let obs: Vec<f32> = (0..b * od).map(|_| rng.random_range(-1.0..1.0)).collect();
        let alpha = 0.3;
        sac.policy.dist(&mut sac.pw, &obs);
        sac.policy.sample_n(&sac.pw, b, 1, 8, &mut sac.eps, &mut sac.act, &mut sac.logp);
        let (loss, _) = sac.actor_gradient(&obs, alpha);
        let analytic = sac.policy.net.grads().to_vec();
        let (eps, critics) = (sac.eps.clone(), sac.critics.q.clone());
        let mut pw = sac.policy.workspace(b);
        let mut eval = |p: &SquashedGaussian| {
            p.dist(&mut pw, &obs);
            let mut act = vec![0.0f32; b * a];
            let mut logp = vec![0.0f64; b];
            for r in 0..b {
                let k = r * a;
                logp[r] = p.log_prob(&pw.mu[k..k + a], &pw.log_sigma[k..k + a], &eps[k..k + a]) as f64;
                for i in 0..a {
                    act[k + i] = p.squash(i, pw.mu[k + i] + pw.log_sigma[k + i].exp() * eps[k + i]);
                }
            }
            let q = q_min(&critics, &obs, &act, b);
            (0..b).map(|r| (alpha as f64 * logp[r] - q[r]) / b as f64).sum::<f64>()
        };
        assert!((eval(&sac.policy) - loss as f64).abs() < 1e-4, "the loss itself differs");
        check_policy_gradient(&mut sac.policy, &analytic, eval);
    }
}
