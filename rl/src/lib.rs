//! `rl`: the learner of the stack. `nn` is the dense f32 MLP core (forward with cached
//! activations, backward, PyTorch-default initialisation, Adam, Polyak averaging).
pub mod nn;
pub mod buffer;
pub mod policy;
pub mod algo;
pub mod export;
pub mod util;
pub mod config;
pub mod train;
