//! `rl`: the learner of the stack. `nn` is the dense f32 MLP core (forward with cached
//! activations, backward, PyTorch-default initialisation, Adam, Polyak averaging).
pub mod nn;
