//! Path-consistency collection (trust-pcl): each vectorised env step samples the Gaussian policy
//! (the env gets clip(a), the buffer keeps the unclipped a whose log-probability the consistency
//! error needs), stores the K transitions in the replay buffer and reports finished episodes to
//! the learner (lambda's inputs); every `env_steps_per_update` env steps one update is taken on
//! windows sampled with the recency weighting. No uniform random warm-up: the authors' agent
//! acts with its policy from the first step.

use super::{Advance, Collect, CollectorState, Rollout};
use crate::algo::{Learner, PathConsistency, WindowSettings};
use crate::config::TrainConfig;
use crate::data::{ReplayBuffer, WindowBatch};
use crate::format::ExportedPolicy;
use crate::policy::GaussianWorkspace;
use crate::run::Tally;
use anyhow::{bail, Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// The env, learner, replay buffer and generators of a path-consistency run.
pub struct PathConsistencyCollector {
    cfg: TrainConfig,
    settings: WindowSettings,
    pub rollout: Rollout,
    pub learner: Box<dyn PathConsistency>,
    pub buffer: ReplayBuffer,
    pub batch: WindowBatch,
    upd_rng: ChaCha8Rng,
    gw: GaussianWorkspace,
    prev_obs: Vec<f64>,
    obs32: Vec<f32>,
    act32: Vec<f32>,
    act64: Vec<f64>,
    act_stored: Vec<f64>,
    eval: crate::run::Evaluation,
    /// The evaluation's policy workspace.
    eval_gw: GaussianWorkspace,
}

impl PathConsistencyCollector {
    /// The objects of a run of `cfg` at step 0 (envs reset with `cfg.seed`).
    pub fn new(cfg: &TrainConfig) -> Result<Self> {
        let Some(settings) = cfg.algo.section(cfg).windows() else {
            bail!("{} is not a path-consistency algorithm", cfg.algo)
        };
        let k = cfg.envs;
        if settings.buffer_size < k {
            bail!("{}.buffer_size ({}) must be at least envs ({k})", cfg.algo, settings.buffer_size);
        }
        let rollout = Rollout::new(cfg)?;
        let venv = &rollout.venv;
        let (od, ad) = (venv.obs_dim(), venv.action_dim());
        let space = venv.action_space().clone();
        let mut init_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::INIT);
        let learner = match Learner::new(cfg, &cfg.learner_spec(od, &space.low, &space.high, 0), &mut init_rng)? {
            Learner::PathConsistency(l) => l,
            _ => bail!("{} is not a path-consistency algorithm", cfg.algo),
        };
        Ok(PathConsistencyCollector {
            buffer: ReplayBuffer::new(settings.buffer_size, k, od, ad),
            batch: WindowBatch::new(settings.batch_size, settings.rollout, od, ad),
            upd_rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::UPDATE),
            gw: learner.policy().workspace(k, 1),
            prev_obs: venv.obs().to_vec(),
            obs32: vec![0.0; k * od],
            act32: vec![0.0; k * ad],
            act64: vec![0.0; k * ad],
            act_stored: vec![0.0; k * ad],
            eval: crate::run::Evaluation::new(cfg)?,
            eval_gw: learner.policy().workspace(cfg.eval_episodes, 1),
            learner,
            rollout,
            settings,
            cfg: cfg.clone(),
        })
    }

    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// Recency decay per stored transition of one env's stream: `replay_alpha` per update, one
    /// update per `env_steps_per_update / K` steps of each stream.
    fn decay_per_transition(&self) -> f64 {
        self.settings.replay_alpha * self.cfg.envs as f64 / self.settings.env_steps_per_update as f64
    }

    /// One update on a freshly sampled batch (`rl bench update` times it).
    pub fn update(&mut self) -> crate::algo::UpdateStats {
        let decay = self.decay_per_transition();
        self.buffer.sample_windows(&mut self.upd_rng, decay, &mut self.batch);
        self.learner.update(&self.batch)
    }
}

impl Collect for PathConsistencyCollector {
    fn tally(&self) -> &Tally {
        &self.rollout.tally
    }

    fn tally_mut(&mut self) -> &mut Tally {
        &mut self.rollout.tally
    }

    fn advance(&mut self, _stop: &AtomicBool, on_step: &mut dyn FnMut(usize)) -> Result<Advance> {
        let k = self.cfg.envs;
        for (o, &x) in self.obs32.iter_mut().zip(&self.prev_obs) {
            *o = x as f32;
        }
        let policy = self.learner.policy();
        policy.sample(&mut self.gw, &self.obs32, &mut self.rollout.act_rng, &mut self.act32, &mut self.act64);
        self.rollout.venv.step(&self.act64)?;
        // The buffer keeps the unclipped sample, whose log-probability the consistency error needs.
        for (s, &a) in self.act_stored.iter_mut().zip(&self.act32) {
            *s = a as f64;
        }
        let learner = &mut self.learner;
        super::off_policy::store_step(
            &mut self.buffer,
            &self.rollout.venv,
            &self.prev_obs,
            &self.act_stored,
            &mut self.rollout.tally,
            |r, l| learner.episode_ended(r, l),
        )?;
        self.prev_obs.copy_from_slice(self.rollout.venv.obs());
        let before = self.rollout.tally.step;
        self.rollout.tally.step += k;
        // The updates of the multiples of env_steps_per_update this step passed.
        let every = self.settings.env_steps_per_update;
        let due = self.rollout.tally.step / every - before / every;
        let mut stats = None;
        if self.buffer.len() >= self.settings.learning_starts.max(1) {
            for _ in 0..due {
                stats = Some(self.update());
            }
        }
        on_step(self.rollout.tally.step);
        Ok(Advance::Stepped(stats))
    }

    fn evaluate(&mut self, seed: u64) -> Result<(f64, f64)> {
        let (policy, gw) = (self.learner.policy(), &mut self.eval_gw);
        self.eval.run(None, seed, |obs, act| policy.act_deterministic(gw, obs, act))
    }

    fn export(&self) -> ExportedPolicy {
        self.learner.policy().export(&self.cfg.env, self.cfg.algo.name(), None)
    }

    fn bytes_per_transition(&self) -> f64 {
        self.buffer.bytes_per_transition()
    }

    fn save(&self, dir: &Path) -> Result<CollectorState> {
        crate::run::checkpoint::save_learner(dir, self.learner.as_ref())?;
        crate::util::write_atomic(&dir.join("buffer.bin"), &self.buffer.to_bytes())?;
        Ok(CollectorState {
            act_rng: robots::RngState::of(&self.rollout.act_rng),
            upd_rng: Some(robots::RngState::of(&self.upd_rng)),
            normalizer: None,
            venv: self.rollout.venv.snapshot(),
        })
    }

    fn restore(&mut self, dir: &Path, st: &CollectorState, state_path: &Path) -> Result<()> {
        crate::run::checkpoint::load_learner(dir, self.learner.as_mut())?;
        self.buffer = crate::run::checkpoint::load_buffer(dir, &self.buffer)?;
        self.rollout.venv.restore(&st.venv).with_context(|| state_path.display().to_string())?;
        self.prev_obs.copy_from_slice(self.rollout.venv.obs());
        (self.rollout.act_rng, self.upd_rng) = st.replay_rngs(state_path)?;
        Ok(())
    }
}
