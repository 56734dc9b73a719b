//! On-policy collection (ppo, trpo; OpenAI Spinning Up's loop over K vectorised envs): epochs of
//! `steps_per_epoch` fresh env steps (steps_per_epoch / K per env) from the diagonal Gaussian
//! policy, GAE-lambda advantages and rewards-to-go ([`crate::data::EpochBatch`]), then one update
//! per epoch. Checkpoints fall on epoch boundaries.
//!
//! Paths and bootstrapping: an episode that terminates gets a final value 0; one cut by the time
//! limit (truncation) or by the epoch's end gets V of its last observation; a transition of an
//! exploded simulation (`info.unstable`) is dropped and its path cut at the observation it
//! started from (counted in `dropped_unstable`). `steps` is rounded up to whole epochs.

use super::{Advance, Collect, CollectorState, Rollout};
use crate::algo::EpochSettings;
use crate::algo::{Learner, OnPolicy, UpdateStats};
use crate::config::TrainConfig;
use crate::data::{normalize, EpochBatch, ObsNormalizer};
use crate::format::ExportedPolicy;
use crate::policy::GaussianWorkspace;
use crate::run::Tally;
use anyhow::{bail, Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

/// The env, learner, epoch buffer, normaliser and action generator of an on-policy run:
/// [`OnPolicyCollector::epoch`] is one rollout and one update (`rl bench update` times it).
pub struct OnPolicyCollector {
    pub cfg: TrainConfig,
    pub rollout: Rollout,
    pub learner: Box<dyn OnPolicy>,
    pub batch: EpochBatch,
    pub norm: Option<ObsNormalizer>,
    epoch: EpochSettings,
    per_env: usize,
    gw: GaussianWorkspace,
    obs32: Vec<f32>,
    next32: Vec<f32>,
    act32: Vec<f32>,
    act64: Vec<f64>,
    eval: crate::run::Evaluation,
    /// The evaluation's policy workspace.
    eval_gw: GaussianWorkspace,
}

impl OnPolicyCollector {
    /// The objects of a run of `cfg` at step 0 (envs reset with `cfg.seed`).
    pub fn new(cfg: &TrainConfig) -> Result<Self> {
        cfg.validate()?;
        let Some(epoch) = cfg.epoch_settings() else { bail!("{} is not an on-policy algorithm", cfg.algo) };
        let k = cfg.envs;
        let per_env = epoch.steps_per_epoch / k;
        if per_env == 0 {
            bail!("{}.steps_per_epoch ({}) must be at least envs ({k})", cfg.algo, epoch.steps_per_epoch);
        }
        let rollout = Rollout::new(cfg)?;
        let venv = &rollout.venv;
        let (od, ad) = (venv.obs_dim(), venv.action_dim());
        let space = venv.action_space().clone();
        let mut init_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::INIT);
        let learner =
            match Learner::new(cfg, &cfg.learner_spec(od, &space.low, &space.high, k * per_env), &mut init_rng)? {
                Learner::OnPolicy(l) => l,
                _ => bail!("{} is not an on-policy algorithm", cfg.algo),
            };
        let gw = learner.policy().workspace(k, 1);
        Ok(OnPolicyCollector {
            batch: EpochBatch::new(k, per_env, od, ad),
            norm: epoch.normalize_obs.then(|| ObsNormalizer::new(od)),
            epoch,
            per_env,
            gw,
            obs32: vec![0.0; k * od],
            next32: vec![0.0; od],
            act32: vec![0.0; k * ad],
            act64: vec![0.0; k * ad],
            eval: crate::run::Evaluation::new(cfg)?,
            eval_gw: learner.policy().workspace(cfg.eval_episodes, 1),
            rollout,
            learner,
            cfg: cfg.clone(),
        })
    }

    /// Env steps of one epoch over all envs (steps_per_epoch rounded down to a multiple of K).
    pub fn steps_per_epoch(&self) -> usize {
        self.per_env * self.cfg.envs
    }

    /// One epoch: the rollout of steps_per_epoch / K steps per env, then the update. `on_step`
    /// gets the step count after each vectorised step. When `stop` is raised during the rollout
    /// the epoch is abandoned and everything put back as it was at its start: `Ok(None)`.
    pub fn epoch(&mut self, stop: &AtomicBool, on_step: &mut dyn FnMut(usize)) -> Result<Option<UpdateStats>> {
        let (k, od, ad) = (self.cfg.envs, self.rollout.venv.obs_dim(), self.rollout.venv.action_dim());
        let start =
            (self.rollout.venv.snapshot(), self.rollout.act_rng.clone(), self.norm.clone(), self.rollout.tally.clone());
        self.batch.clear();
        for _ in 0..self.per_env {
            if stop.load(Ordering::SeqCst) {
                self.rollout.venv.restore(&start.0)?;
                (self.rollout.act_rng, self.norm, self.rollout.tally) = (start.1, start.2, start.3);
                return Ok(None);
            }
            if let Some(n) = &mut self.norm {
                n.update(self.rollout.venv.obs());
            }
            normalize(self.norm.as_ref(), self.rollout.venv.obs(), &mut self.obs32);
            let policy = self.learner.policy();
            policy.sample(&mut self.gw, &self.obs32, &mut self.rollout.act_rng, &mut self.act32, &mut self.act64);
            self.rollout.venv.step(&self.act64)?;
            for i in 0..k {
                let o = &self.obs32[i * od..(i + 1) * od];
                if self.rollout.venv.infos()[i].unstable {
                    // An exploded simulation: drop the transition, cut the path where it started.
                    self.rollout.tally.dropped += 1;
                    self.batch.cut(i, o);
                } else {
                    self.batch.push(i, o, &self.act32[i * ad..(i + 1) * ad], self.rollout.venv.rewards()[i] as f32);
                    if self.rollout.venv.terminated()[i] {
                        self.batch.terminate(i);
                    } else if self.rollout.venv.truncated()[i] {
                        normalize(self.norm.as_ref(), self.rollout.venv.final_obs_row(i), &mut self.next32);
                        self.batch.cut(i, &self.next32);
                    }
                }
                if self.rollout.venv.done(i) {
                    self.rollout.tally.episode_ended(self.rollout.venv.final_returns()[i]);
                }
            }
            self.rollout.tally.step += k;
            on_step(self.rollout.tally.step);
        }
        // The epoch's end cuts the open paths at the current observations.
        normalize(self.norm.as_ref(), self.rollout.venv.obs(), &mut self.obs32);
        for i in 0..k {
            self.batch.cut(i, &self.obs32[i * od..(i + 1) * od]);
        }
        self.batch.finish(self.epoch.gamma, self.epoch.lam, self.learner.value_function());
        if self.batch.n == 0 {
            return Ok(Some(UpdateStats::default()));
        }
        Ok(Some(self.learner.update(&self.batch)))
    }
}

impl Collect for OnPolicyCollector {
    fn tally(&self) -> &Tally {
        &self.rollout.tally
    }

    fn tally_mut(&mut self) -> &mut Tally {
        &mut self.rollout.tally
    }

    fn advance(&mut self, stop: &AtomicBool, on_step: &mut dyn FnMut(usize)) -> Result<Advance> {
        Ok(match self.epoch(stop, on_step)? {
            Some(stats) => Advance::Stepped(Some(stats)),
            None => Advance::Abandoned,
        })
    }

    /// Mean and standard deviation of `eval_episodes` deterministic episodes (actions
    /// clip(mu, low, high), the normaliser frozen) on separate envs, instance i seeded `seed + i`.
    fn evaluate(&mut self, seed: u64) -> Result<(f64, f64)> {
        let (policy, gw) = (self.learner.policy(), &mut self.eval_gw);
        self.eval.run(self.norm.as_ref(), seed, |obs, act| policy.act_deterministic(gw, obs, act))
    }

    /// The policy file of the current policy (with the normaliser's statistics when on).
    fn export(&self) -> ExportedPolicy {
        self.learner.policy().export(&self.cfg.env, self.cfg.algo.name(), self.norm.as_ref().map(|n| n.stats()))
    }

    fn bytes_per_transition(&self) -> f64 {
        0.0
    }

    fn save(&self, dir: &Path) -> Result<CollectorState> {
        crate::run::checkpoint::save_learner(dir, self.learner.as_ref())?;
        Ok(CollectorState {
            act_rng: robots::RngState::of(&self.rollout.act_rng),
            upd_rng: None,
            normalizer: self.norm.clone(),
            venv: self.rollout.venv.snapshot(),
        })
    }

    fn restore(&mut self, dir: &Path, st: &CollectorState, state_path: &Path) -> Result<()> {
        crate::run::checkpoint::load_learner(dir, self.learner.as_mut())?;
        self.rollout.venv.restore(&st.venv).with_context(|| state_path.display().to_string())?;
        self.rollout.act_rng = st.act_rng.to_rng().map_err(|e| anyhow::anyhow!("{}: {e}", state_path.display()))?;
        if self.norm.is_some() != st.normalizer.is_some() {
            bail!("{}: the observation normaliser does not match normalize_obs", state_path.display());
        }
        self.norm = st.normalizer.clone().map(ObsNormalizer::refreshed);
        Ok(())
    }
}
