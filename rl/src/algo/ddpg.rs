//! Deep deterministic policy gradient (Lillicrap et al. 2016), `--algo ddpg`, with OpenAI
//! Spinning Up's defaults.

/// Hyperparameters (Spinning Up's `ddpg` defaults; the paper's 256x256 networks).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DdpgConfig {
    pub gamma: f32,
    pub polyak: f32,
    pub pi_lr: f32,
    pub q_lr: f32,
    pub batch_size: usize,
    pub hidden: Vec<usize>,
    /// Std of the Gaussian exploration noise added to the action (absolute units, as Spinning Up).
    pub act_noise: f32,
}

impl Default for DdpgConfig {
    fn default() -> Self {
        DdpgConfig {
            gamma: 0.99,
            polyak: 0.995,
            pi_lr: 1e-3,
            q_lr: 1e-3,
            batch_size: 100,
            hidden: vec![256, 256],
            act_noise: 0.1,
        }
    }
}

use super::td3::{actor_step, noisy_action};
use super::{regress_one, UpdateStats};
use crate::data::Batch;
use crate::format::{Checkpointed, TensorStore};
use crate::nn::{Activation, Adam, AdamConfig, Mlp, MlpWorkspace};
use crate::policy::{LogStd, PolicyWorkspace, SquashedGaussian};
use rand::Rng;

/// The learner's state: the deterministic actor mu(s) (see [`super::td3::Td3`]) and one critic,
/// each with a Polyak target.
pub struct Ddpg {
    pub cfg: DdpgConfig,
    pub actor: SquashedGaussian,
    pub actor_target: Mlp,
    pub critic: Mlp,
    pub critic_target: Mlp,
    pub critic_opt: Adam,
    pw: PolicyWorkspace,
    tws: MlpWorkspace,
    qws: MlpWorkspace,
    next_act: Vec<f32>,
    act: Vec<f32>,
    y: Vec<f32>,
    d_out: Vec<f32>,
}

impl Ddpg {
    pub fn new(cfg: DdpgConfig, spec: &super::LearnerSpec, rng: &mut impl Rng) -> anyhow::Result<Self> {
        let (obs_dim, low, high) = (spec.obs_dim, spec.low, spec.high);
        let act_dim = low.len();
        let actor = SquashedGaussian::new(obs_dim, &cfg.hidden, low, high, LogStd::Deterministic, cfg.pi_lr, rng);
        let mut sizes = vec![obs_dim + act_dim];
        sizes.extend_from_slice(&cfg.hidden);
        sizes.push(1);
        let critic = Mlp::new(&sizes, Activation::Relu, Activation::Identity, rng);
        let b = cfg.batch_size;
        Ok(Ddpg {
            actor_target: actor.net.clone(),
            critic_target: critic.clone(),
            critic_opt: Adam::new(critic.n_params(), AdamConfig::with_lr(cfg.q_lr)),
            pw: actor.workspace(b),
            tws: MlpWorkspace::new(&actor.net, b),
            qws: MlpWorkspace::new_split(&critic, b, b),
            next_act: vec![0.0; b * act_dim],
            act: vec![0.0; b * act_dim],
            y: vec![0.0; b],
            d_out: vec![0.0; b],
            cfg,
            actor,
            critic,
        })
    }

    /// Exploration: mu(s) + N(0, act_noise^2) per coordinate, clipped to the bounds.
    pub fn explore(&self, pw: &mut PolicyWorkspace, obs: &[f32], rng: &mut impl Rng, out: &mut [f32]) {
        noisy_action(&self.actor, self.cfg.act_noise, pw, obs, rng, out);
    }

    pub fn update(&mut self, batch: &Batch, _rng: &mut impl Rng) -> UpdateStats {
        let (b, a) = (self.cfg.batch_size, self.actor.act_dim);
        let cfg = &self.cfg;
        // Critic: y = r + gamma (1 - d) Q_target(s', mu_target(s')).
        let mu_t = self.actor_target.forward(&mut self.tws, &batch.next_obs);
        for k in 0..b * a {
            self.next_act[k] = self.actor.squash(k % a, mu_t[k]);
        }
        let q_t = self.critic_target.forward_split(&mut self.qws, &batch.next_obs, &self.next_act, 1);
        for r in 0..b {
            self.y[r] = batch.rew[r] + cfg.gamma * (1.0 - batch.done[r]) * q_t[r];
        }
        let q_loss = regress_one(
            &mut self.critic,
            &mut self.critic_opt,
            &mut self.qws,
            &batch.obs,
            &batch.act,
            &self.y,
            &mut self.d_out,
        );
        // Actor: minimise -mean_b Q(s, mu(s)); then both targets by Polyak averaging.
        let (pi_loss, mean_q) = actor_step(
            &mut self.actor,
            &self.critic,
            &mut self.pw,
            &mut self.qws,
            batch,
            &mut self.act,
            &mut self.d_out,
        );
        self.critic_target.polyak_from(&self.critic, cfg.polyak);
        self.actor_target.polyak_from(&self.actor.net, cfg.polyak);
        UpdateStats::deterministic(q_loss, pi_loss, mean_q)
    }
}

impl Checkpointed for Ddpg {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        self.actor.save(&format!("{prefix}policy"), store);
        self.actor_target.save(&format!("{prefix}policy.target"), store);
        self.critic.save(&format!("{prefix}critic"), store);
        self.critic_target.save(&format!("{prefix}critic.target"), store);
        self.critic_opt.save(&format!("{prefix}critic.adam"), store);
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> anyhow::Result<()> {
        self.actor.load(&format!("{prefix}policy"), store)?;
        self.actor_target.load(&format!("{prefix}policy.target"), store)?;
        self.critic.load(&format!("{prefix}critic"), store)?;
        self.critic_target.load(&format!("{prefix}critic.target"), store)?;
        self.critic_opt.load(&format!("{prefix}critic.adam"), store)
    }
}

impl super::OffPolicy for Ddpg {
    fn policy(&self) -> &crate::policy::SquashedGaussian {
        &self.actor
    }
    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }
    fn explore(&self, pw: &mut PolicyWorkspace, obs: &[f32], rng: &mut rand_chacha::ChaCha8Rng, out: &mut [f32]) {
        Ddpg::explore(self, pw, obs, rng, out)
    }
    fn update(&mut self, batch: &Batch, rng: &mut rand_chacha::ChaCha8Rng) -> UpdateStats {
        Ddpg::update(self, batch, rng)
    }
}

impl super::AlgoConfig for DdpgConfig {
    fn batch_size(&self) -> usize {
        self.batch_size
    }
}
