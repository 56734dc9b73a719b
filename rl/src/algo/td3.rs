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

use super::{TwinQ, UpdateStats};
use crate::data::Batch;
use crate::format::{Checkpointed, TensorStore};
use crate::nn::{Mlp, MlpWorkspace};
use crate::policy::{std_normal, LogStd, PolicyWorkspace, SquashedGaussian};
use rand::Rng;

/// The learner's state: the deterministic actor mu(s) (a [`SquashedGaussian`] without spread:
/// a = low + (high - low) (tanh(mu) + 1) / 2, Spinning Up's act_limit * tanh for symmetric bounds),
/// its Polyak target, twin critics with targets, and work buffers.
pub struct Td3 {
    pub cfg: Td3Config,
    pub actor: SquashedGaussian,
    pub actor_target: Mlp,
    pub critics: TwinQ,
    /// Critic updates so far (the actor and the targets move every `policy_delay`-th).
    pub updates: u64,
    /// The last actor step's loss and mean Q (reported between delayed steps too).
    last_actor: (f32, f32),
    pw: PolicyWorkspace,
    tws: MlpWorkspace,
    qws: [MlpWorkspace; 2],
    next_act: Vec<f32>,
    act: Vec<f32>,
    y: Vec<f32>,
    d_out: [Vec<f32>; 2],
}

impl Td3 {
    pub fn new(cfg: Td3Config, spec: &super::LearnerSpec, rng: &mut impl Rng) -> anyhow::Result<Self> {
        let (obs_dim, low, high) = (spec.obs_dim, spec.low, spec.high);
        let act_dim = low.len();
        let actor = SquashedGaussian::new(obs_dim, &cfg.hidden, low, high, LogStd::Deterministic, cfg.pi_lr, rng);
        let critics = TwinQ::new(obs_dim, act_dim, &cfg.hidden, cfg.q_lr, rng);
        let b = cfg.batch_size;
        Ok(Td3 {
            actor_target: actor.net.clone(),
            pw: actor.workspace(b),
            tws: MlpWorkspace::new(&actor.net, b),
            qws: critics.workspaces(b, b),
            next_act: vec![0.0; b * act_dim],
            act: vec![0.0; b * act_dim],
            y: vec![0.0; b],
            d_out: [vec![0.0; b], vec![0.0; b]],
            updates: 0,
            last_actor: (f32::NAN, f32::NAN),
            cfg,
            actor,
            critics,
        })
    }

    /// Exploration: mu(s) + N(0, act_noise^2) per coordinate, clipped to the bounds.
    pub fn explore(&self, pw: &mut PolicyWorkspace, obs: &[f32], rng: &mut impl Rng, out: &mut [f32]) {
        noisy_action(&self.actor, self.cfg.act_noise, pw, obs, rng, out);
    }

    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> UpdateStats {
        let (b, a) = (self.cfg.batch_size, self.actor.act_dim);
        let cfg = &self.cfg;
        // Critics: y = r + gamma (1 - d) min_i Q_target_i(s', clip(mu_target(s') + clip(eps))).
        let mu_t = self.actor_target.forward(&mut self.tws, &batch.next_obs);
        for k in 0..b * a {
            let i = k % a;
            let eps = (std_normal(rng) * cfg.target_noise).clamp(-cfg.noise_clip, cfg.noise_clip);
            let (lo, hi) = (self.actor.low[i], self.actor.high[i]);
            self.next_act[k] = (self.actor.squash(i, mu_t[k]) + eps).clamp(lo, hi);
        }
        self.critics.target_min(&mut self.qws, &batch.next_obs, &self.next_act, &mut self.y);
        for r in 0..b {
            self.y[r] = batch.rew[r] + cfg.gamma * (1.0 - batch.done[r]) * self.y[r];
        }
        let q_loss = self.critics.regress(&mut self.qws, &batch.obs, &batch.act, &self.y, &mut self.d_out);
        self.updates += 1;
        if self.updates.is_multiple_of(cfg.policy_delay as u64) {
            // Actor (delayed): minimise -mean_b Q1(s, mu(s)), then all targets by Polyak averaging.
            self.last_actor = actor_step(
                &mut self.actor,
                &self.critics.q[0],
                &mut self.pw,
                &mut self.qws[0],
                batch,
                &mut self.act,
                &mut self.d_out[0],
            );
            self.critics.polyak(cfg.polyak);
            self.actor_target.polyak_from(&self.actor.net, cfg.polyak);
        }
        let (pi_loss, mean_q) = self.last_actor;
        UpdateStats::deterministic(q_loss, pi_loss, mean_q)
    }
}

/// mu(s) + N(0, noise^2), clipped to the actor's bounds (DDPG's and TD3's exploration).
pub(crate) fn noisy_action(
    actor: &SquashedGaussian,
    noise: f32,
    pw: &mut PolicyWorkspace,
    obs: &[f32],
    rng: &mut impl Rng,
    out: &mut [f32],
) {
    actor.act_deterministic(pw, obs, out);
    let a = actor.act_dim;
    for (k, x) in out.iter_mut().enumerate() {
        let i = k % a;
        *x = (*x + noise * std_normal(rng)).clamp(actor.low[i], actor.high[i]);
    }
}

/// One step of the deterministic actor on -mean_b Q(s, mu(s)) through `critic` (its parameters
/// untouched). Returns (loss, mean Q).
pub(crate) fn actor_step(
    actor: &mut SquashedGaussian,
    critic: &Mlp,
    pw: &mut PolicyWorkspace,
    qws: &mut MlpWorkspace,
    batch: &Batch,
    act: &mut [f32],
    d_out: &mut [f32],
) -> (f32, f32) {
    let out = actor_gradient(actor, critic, pw, qws, &batch.obs, act, d_out);
    actor.apply_gradients();
    out
}

/// The deterministic actor's loss -mean_b Q(s, mu(s)) on `obs` and its gradient into the actor's
/// gradients (the deterministic policy gradient, through the tanh squash). Returns (loss, mean Q).
pub(crate) fn actor_gradient(
    actor: &mut SquashedGaussian,
    critic: &Mlp,
    pw: &mut PolicyWorkspace,
    qws: &mut MlpWorkspace,
    obs: &[f32],
    act: &mut [f32],
    d_out: &mut [f32],
) -> (f32, f32) {
    let a = actor.act_dim;
    let b = actor.dist(pw, obs);
    for k in 0..b * a {
        act[k] = actor.squash(k % a, pw.mu[k]);
    }
    let q = critic.forward_split(qws, obs, &act[..b * a], 1);
    let mean_q = q.iter().sum::<f32>() / b as f32;
    d_out[..b].iter_mut().for_each(|d| *d = 1.0);
    critic.input_grad(qws, &d_out[..b]);
    let dq_da = qws.action_grad();
    for k in 0..b * a {
        let i = k % a;
        let t = pw.mu[k].tanh();
        // a = low + (high - low) (tanh(mu) + 1) / 2: da/dmu = (high - low) / 2 (1 - tanh^2 mu).
        let da_dmu = (actor.high[i] - actor.low[i]) * 0.5 * (1.0 - t * t);
        pw.d_mu[k] = -dq_da[k] * da_dmu / b as f32;
        pw.d_log_sigma[k] = 0.0;
    }
    actor.backward(pw, b);
    (-mean_q, mean_q)
}

impl Checkpointed for Td3 {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        self.actor.save(&format!("{prefix}policy"), store);
        self.actor_target.save(&format!("{prefix}policy.target"), store);
        self.critics.save(&format!("{prefix}critic"), store);
        store.put_scalar(format!("{prefix}updates"), self.updates);
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> anyhow::Result<()> {
        self.actor.load(&format!("{prefix}policy"), store)?;
        self.actor_target.load(&format!("{prefix}policy.target"), store)?;
        self.critics.load(&format!("{prefix}critic"), store)?;
        self.updates = store.scalar(&format!("{prefix}updates"))?;
        Ok(())
    }
}

impl super::OffPolicy for Td3 {
    fn policy(&self) -> &crate::policy::SquashedGaussian {
        &self.actor
    }
    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }
    fn explore(&self, pw: &mut PolicyWorkspace, obs: &[f32], rng: &mut rand_chacha::ChaCha8Rng, out: &mut [f32]) {
        Td3::explore(self, pw, obs, rng, out)
    }
    fn update(&mut self, batch: &Batch, rng: &mut rand_chacha::ChaCha8Rng) -> UpdateStats {
        Td3::update(self, batch, rng)
    }
}

impl super::AlgoConfig for Td3Config {
    fn batch_size(&self) -> usize {
        self.batch_size
    }

    fn validate(&self) -> Result<(), String> {
        if self.policy_delay == 0 {
            return Err("td3.policy_delay must be positive".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::testutil::check_policy_gradient;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// The deterministic policy gradient (TD3's and DDPG's actor) against central differences of
    /// -mean_b Q(s, squash(mu(s))), Q through the plain forward pass on concatenated rows.
    #[test]
    fn actor_gradient_matches_finite_differences() {
        let (b, od, a) = (5, 3, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut actor =
            SquashedGaussian::new(od, &[8], &[-1.0, -2.0], &[1.0, 0.5], LogStd::Deterministic, 1e-3, &mut rng);
        let critic = Mlp::new(&[od + a, 8, 1], crate::nn::Activation::Relu, crate::nn::Activation::Identity, &mut rng);
        let obs: Vec<f32> = (0..b * od).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (mut pw, mut qws) = (actor.workspace(b), MlpWorkspace::new_split(&critic, b, b));
        let (mut act, mut d_out) = (vec![0.0; b * a], vec![0.0; b]);
        let (loss, _) = actor_gradient(&mut actor, &critic, &mut pw, &mut qws, &obs, &mut act, &mut d_out);
        let analytic = actor.net.grads().to_vec();
        let mut ws = MlpWorkspace::new(&critic, b);
        let mut pw2 = actor.workspace(b);
        let mut eval = |p: &SquashedGaussian| {
            p.dist(&mut pw2, &obs);
            let rows: Vec<f32> = (0..b)
                .flat_map(|r| {
                    let a_r: Vec<f32> = (0..a).map(|i| p.squash(i, pw2.mu[r * a + i])).collect();
                    obs[r * od..(r + 1) * od].iter().copied().chain(a_r).collect::<Vec<_>>()
                })
                .collect();
            -critic.forward(&mut ws, &rows).iter().map(|&q| q as f64).sum::<f64>() / b as f64
        };
        assert!((eval(&actor) - loss as f64).abs() < 1e-5, "the loss itself differs");
        check_policy_gradient(&mut actor, &analytic, eval);
    }
}
