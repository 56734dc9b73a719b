//! How each family gathers experience and learns from it ([`Collect`]), one collector per
//! family: [`off_policy`] (replay batches), [`on_policy`] (epochs) and [`path_consistency`]
//! (replayed windows). The run loop around them ([`crate::run::Trainer`]) is the same.

pub mod off_policy;
pub mod on_policy;
pub mod path_consistency;

pub use off_policy::OffPolicyCollector;
pub use on_policy::OnPolicyCollector;
pub use path_consistency::PathConsistencyCollector;

use super::Tally;
use crate::algo::UpdateStats;
use crate::config::TrainConfig;
use crate::format::ExportedPolicy;
use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robots::VecEnv;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// What every collector steps and counts: the run's envs, the generator of the actions taken in
/// them (its own stream of the run's seed), and the run's counters; at step 0 the envs are reset
/// with the run's seed.
pub struct Rollout {
    pub venv: VecEnv,
    pub act_rng: ChaCha8Rng,
    pub tally: Tally,
}

impl Rollout {
    pub fn new(cfg: &TrainConfig) -> Result<Self> {
        let mut venv = VecEnv::new(&cfg.env, &cfg.env_kwargs, cfg.envs)?;
        venv.reset(Some(cfg.seed));
        let act_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::ACT);
        Ok(Rollout { venv, act_rng, tally: Tally::default() })
    }
}

/// What one [`Collect::advance`] did.
pub enum Advance {
    /// The steps were taken; with the statistics of the last update if one was made.
    Stepped(Option<UpdateStats>),
    /// `stop` came mid-way and everything was put back as it was before (an on-policy epoch).
    Abandoned,
}

/// The part of a checkpoint's state.json a collector owns: its generators, normaliser and envs.
pub struct CollectorState {
    pub act_rng: robots::RngState,
    pub upd_rng: Option<robots::RngState>,
    pub normalizer: Option<crate::data::ObsNormalizer>,
    pub venv: robots::VecEnvState,
}

impl CollectorState {
    /// The action and update generators of a replay run (off-policy, path-consistency).
    pub fn replay_rngs(&self, state_path: &Path) -> Result<(rand_chacha::ChaCha8Rng, rand_chacha::ChaCha8Rng)> {
        let rng = |r: &robots::RngState| r.to_rng().map_err(|e| anyhow::anyhow!("{}: {e}", state_path.display()));
        let upd = self.upd_rng.as_ref().ok_or_else(|| anyhow::anyhow!("{}: no upd_rng", state_path.display()))?;
        Ok((rng(&self.act_rng)?, rng(upd)?))
    }
}

/// How a family gathers experience and learns from it; the run loop around it is the same.
pub trait Collect: Send {
    fn tally(&self) -> &Tally;
    fn tally_mut(&mut self) -> &mut Tally;
    /// Advance the run: one vectorised env step and the gradient steps due (off-policy), or one
    /// epoch and its update (on-policy). `on_step` gets the step count after each env step.
    fn advance(&mut self, stop: &AtomicBool, on_step: &mut dyn FnMut(usize)) -> Result<Advance>;
    /// Mean and standard deviation of the return of `eval_episodes` deterministic episodes,
    /// instance i seeded `seed + i`.
    fn evaluate(&mut self, seed: u64) -> Result<(f64, f64)>;
    /// The same evaluation of the running average of the policy (`policy_average`), for a family
    /// whose metrics.csv has its columns (off-policy): NaN there when the run keeps no average.
    /// None for the others.
    fn evaluate_average(&mut self, _seed: u64) -> Result<Option<(f64, f64)>> {
        Ok(None)
    }
    /// The current policy in the export format.
    fn export(&self) -> ExportedPolicy;
    /// The running average of the policy in the export format, where the run keeps one.
    fn export_average(&self) -> Option<ExportedPolicy> {
        None
    }
    /// Memory of the replay buffer per stored transition (0 without one).
    fn bytes_per_transition(&self) -> f64;
    /// Write the learner (and buffer) into checkpoint directory `dir`; the rest of its state.
    fn save(&self, dir: &Path) -> Result<CollectorState>;
    /// The inverse of [`Collect::save`], from `dir` and its `state_path`.
    fn restore(&mut self, dir: &Path, st: &CollectorState, state_path: &Path) -> Result<()>;
}
