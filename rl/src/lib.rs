//! `rl`: the learner of the stack. `nn` is the dense f32 MLP core (forward with cached
//! activations, backward, PyTorch-default initialisation, Adam, Polyak averaging).
pub mod algo;
pub mod buffer;
pub mod checkpoint;
pub mod config;
pub mod export;
pub mod gaussian;
pub mod nn;
pub mod onpolicy;
pub mod plot;
pub mod policy;
pub mod rundir;
pub mod train;
pub mod util;
