//! `rl`: the learner of the stack.
//!
//! - [`algo`]: one file per algorithm behind the two family traits ([`algo::OffPolicy`],
//!   [`algo::OnPolicy`]) and the registry of `--algo` names ([`algo::Algo`]).
//! - [`run`]: the one training loop (evaluation, metrics, checkpoints, resume, Ctrl-C) with its
//!   two ways of collecting experience.
//! - [`data`]: replay buffer, on-policy epoch, observation normaliser.
//! - [`policy`]: squashed and diagonal Gaussian policies.
//! - [`format`]: checkpoint tensors and the policy export.
//! - [`nn`]: the dense f32 MLP core (GEMM, forward/backward, Adam, Polyak averaging).
//! - [`config`], [`sweep`], [`util`].
//! - With the `report` feature (on by default; the `rl` binary needs it): [`plot`], [`report`],
//!   [`render`], and their drawing dependencies (plotters, gif, image, sim's geoms). The learner
//!   core builds without them: `cargo build -p rl --lib --no-default-features`.
pub mod algo;
pub mod config;
pub mod data;
pub mod format;
pub mod nn;
#[cfg(feature = "report")]
pub mod plot;
pub mod policy;
#[cfg(feature = "report")]
pub mod render;
#[cfg(feature = "report")]
pub mod report;
pub mod run;
pub mod sweep;
pub mod util;
