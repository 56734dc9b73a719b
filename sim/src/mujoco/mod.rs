//! The MuJoCo engine: MuJoCo's pipeline reproduced stage for stage, one stage per file in the
//! order a step runs them. [`forward()`] is mj_forward: [`crate::kinematics`] (shared with the
//! rapier engine, whose state it poses), [`dynamics`] (CRBA mass matrix, RNE bias forces,
//! passive forces and actuation), [`fluid`], [`collision`], [`constraint`] (the soft constraint
//! rows) and [`solver`] (MuJoCo's convex problem; [`pgs`], MuJoCo's PGS, where the model asks
//! for it); [`step()`] is mj_step ([`integrate`]: Euler or RK4).

pub mod collision;
pub mod constraint;
pub mod dynamics;
pub mod fluid;
pub mod forward;
pub mod integrate;
pub mod pgs;
pub mod solver;

pub use forward::{forward, set_state};
pub use integrate::step;
