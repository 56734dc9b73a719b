//! The algorithms, one file (or folder) each, behind the trait of their family:
//! - [`OffPolicy`] learns from replay-buffer batches, one gradient step per env step:
//!   [`otr`] (the paper's off-policy trust region), [`sac`], [`td3`], [`ddpg`];
//! - [`OnPolicy`] learns from epochs of fresh experience: [`ppo`], [`trpo`];
//! - [`PathConsistency`] learns from windows of consecutive replayed transitions, one update
//!   per few env steps: [`trust_pcl`].
//!
//! The run loop ([`crate::run`]) knows only these traits; [`registry`] maps each `--algo` name to
//! its family and constructor. Shared pieces: [`TwinQ`] (off-policy critics), [`ValueFunction`]
//! (on-policy baseline), [`UpdateStats`] (what an update reports).

pub mod registry;
pub mod stats;
pub mod twin_q;
pub mod value;

// One module per row of the algorithm table (registry.rs).
use registry::algo_modules;
registry::algorithms!(algo_modules);

#[cfg(test)]
pub(crate) mod testutil;

pub(crate) use registry::algorithms;
pub use registry::{Algo, Family, Learner};
pub use stats::{Diagnostics, UpdateStats};
pub use trust_pcl::TrustPcl;
pub(crate) use twin_q::regress_one;
pub use twin_q::TwinQ;
pub use value::ValueFunction;

use crate::data::{Batch, EpochBatch, WindowBatch};
use crate::format::Checkpointed;
use crate::policy::{DiagGaussian, PolicyWorkspace, SquashedGaussian};
use rand_chacha::ChaCha8Rng;

/// What the rest of the crate asks of an algorithm's configuration section (before its learner
/// exists, or with none at all): the run loop, `rl bench`, resumes. The defaults are those of an
/// algorithm without the feature.
pub trait AlgoConfig {
    /// Rows of one update: the batch (off-policy) or the epoch's env steps (on-policy).
    fn batch_size(&self) -> usize;
    /// The section's own checks beyond its types (by default none); the error names the key.
    fn validate(&self) -> Result<(), String> {
        Ok(())
    }
    /// The preset the section started from, for algorithms that have presets (`SECTION.variant`).
    fn variant(&self) -> Option<&str> {
        None
    }
    /// What a resume with a total of `new_steps` instead of `old_steps` changes beyond the
    /// length, told on stderr (by default nothing).
    fn resume_note(&self, _old_steps: usize, _new_steps: usize) -> Option<String> {
        None
    }
    /// How an on-policy algorithm's epochs are gathered (None off-policy).
    fn epoch(&self) -> Option<EpochSettings> {
        None
    }
    /// How a path-consistency algorithm's windows are replayed (None otherwise).
    fn windows(&self) -> Option<WindowSettings> {
        None
    }
    /// The section's keys of the preset `name` (`SECTION.variant`), for algorithms that have
    /// presets; None (the default) where `variant` is not a key.
    fn preset(_name: &str) -> Option<anyhow::Result<toml::Value>>
    where
        Self: Sized,
    {
        None
    }
    /// A run's curve label from its config.toml's section `table` where it says more than the
    /// algorithm's name (a preset and the keys that depart from it); None (the default): the name.
    fn label(_table: &toml::Value) -> Option<String>
    where
        Self: Sized,
    {
        None
    }
}

/// What a learner is built for: its env's observation size and action box, and what the run
/// gives it. Every algorithm's constructor takes it: `new(config, &LearnerSpec, rng)`.
#[derive(Debug, Clone, Copy)]
pub struct LearnerSpec<'a> {
    pub obs_dim: usize,
    /// The action box, per coordinate.
    pub low: &'a [f64],
    pub high: &'a [f64],
    /// The most rows an on-policy update takes (the epoch's transitions); unused by the others.
    pub rows: usize,
    /// Threads of the matrix products.
    pub threads: usize,
}

/// How a path-consistency algorithm's experience is stored and replayed (its section's keys).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowSettings {
    /// Windows per update.
    pub batch_size: usize,
    /// Transitions per window (d).
    pub rollout: usize,
    /// Env steps (over all envs) between updates.
    pub env_steps_per_update: usize,
    /// Replay capacity in transitions.
    pub buffer_size: usize,
    /// Recency weighting per update of a transition's age.
    pub replay_alpha: f64,
    /// No update before the buffer holds this many transitions.
    pub learning_starts: usize,
}

/// How an on-policy algorithm's epochs are collected and closed (its section's keys).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochSettings {
    pub gamma: f32,
    /// GAE's lambda.
    pub lam: f32,
    /// Env steps per epoch over all envs (rounded down to a multiple of `envs`).
    pub steps_per_epoch: usize,
    pub normalize_obs: bool,
}

/// An algorithm that learns from the replay buffer: the run loop acts with [`OffPolicy::explore`],
/// stores the transitions and calls [`OffPolicy::update`] with sampled batches.
pub trait OffPolicy: Checkpointed + Send {
    /// The policy that is evaluated and exported (its deterministic action is the squashed mean).
    fn policy(&self) -> &SquashedGaussian;
    /// Rows of the batch [`OffPolicy::update`] takes.
    fn batch_size(&self) -> usize;
    /// Actions that explore; by default a sample of the stochastic policy.
    fn explore(&self, pw: &mut PolicyWorkspace, obs: &[f32], rng: &mut ChaCha8Rng, out: &mut [f32]) {
        self.policy().act_sample(pw, obs, rng, out)
    }
    /// Env step `step` of a run of `steps`, told before the updates of each step (learning-rate
    /// schedules); by default ignored.
    fn set_progress(&mut self, _step: usize, _steps: usize) {}
    /// Whether the run feeds the networks normalised observations (running mean and variance of
    /// every observation collected, the replay buffer kept raw and each batch normalised by the
    /// statistics of the moment); by default not.
    fn normalize_obs(&self) -> bool {
        false
    }
    /// One gradient step on `batch`.
    fn update(&mut self, batch: &Batch, rng: &mut ChaCha8Rng) -> UpdateStats;
}

/// An algorithm that learns from windows of consecutive replayed transitions (path consistency):
/// the run loop samples from [`PathConsistency::policy`], stores the transitions, reports every
/// finished episode and calls [`PathConsistency::update`] with sampled windows.
pub trait PathConsistency: Checkpointed + Send {
    /// The policy that acts, is evaluated and exported (deterministic action clip(mu)).
    fn policy(&self) -> &DiagGaussian;
    /// An episode of the behaviour policy ended after `len` steps with return `ret`.
    fn episode_ended(&mut self, ret: f64, len: usize);
    /// One gradient step on `batch`.
    fn update(&mut self, batch: &WindowBatch) -> UpdateStats;
}

/// An algorithm that learns from an epoch of fresh experience: the run loop samples from
/// [`OnPolicy::policy`], closes the epoch with [`OnPolicy::value_function`]'s values (GAE) and
/// calls [`OnPolicy::update`] once per epoch.
pub trait OnPolicy: Checkpointed + Send {
    fn policy(&self) -> &DiagGaussian;
    fn value_function(&mut self) -> &mut ValueFunction;
    /// The policy update and the value regression of one epoch.
    fn update(&mut self, batch: &EpochBatch) -> UpdateStats;
}
