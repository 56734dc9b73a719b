//! `sim`: an articulated-body simulator with MuJoCo's semantics, built from URDF.
//!
//! A robot is a URDF (kinematic tree, MuJoCo's compiled inertials, collision shapes) plus a sidecar
//! TOML with what URDF cannot say ([`sidecar`]). [`Model`] is the compiled model, [`Data`] one
//! simulation's state. The state convention is MuJoCo's (`qpos`/`qvel` in MuJoCo's joint order,
//! `ref` offsets applied, free joints as position + wxyz quaternion and world linear / body angular
//! velocity). Dynamics follow MuJoCo's pipeline: composite-rigid-body mass matrix with armature,
//! recursive Newton-Euler bias forces, passive springs/damping/fluid forces, gear motors, soft
//! joint limits and soft pyramidal-cone contacts solved as MuJoCo's convex problem, and Euler or
//! RK4 integration as mj_step does them.
//!
//! Two engines step the same [`Model`] and [`Data`] ([`engine`] is the seam a task sees): the
//! MuJoCo engine ([`mujoco`], the default, one pipeline stage per file) and the rapier engine
//! ([`rapier`]: each robot built as one rapier3d multibody, stepped by rapier's own pipeline).
//! Shared by both: the compiler ([`compile`], [`sidecar`], [`setconst`]) into [`model`],
//! the state ([`data`]), forward kinematics ([`kinematics`]) and the derived quantities the
//! tasks read ([`derived`]).

/// The names of an enum of choices a keyword parameter takes (`Physics`, the rapier engine's
/// settings): `NAMES` in order, `name()`, and `FromStr`, whose error names the value, says what
/// it was to choose (`$what`) and lists the names.
macro_rules! named_choices {
    ($ty:ident, $what:literal, { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// The names the keyword parameter takes.
            pub const NAMES: [&'static str; [$($name),+].len()] = [$($name),+];

            /// This choice's name.
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name,)+
                }
            }
        }

        impl std::str::FromStr for $ty {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($name => Ok($ty::$variant),)+
                    _ => Err(format!(concat!("unknown ", $what, " '{}' (expected one of {})"), s, $ty::NAMES.join(", "))),
                }
            }
        }
    };
}

pub mod compile;
pub mod data;
pub mod derived;
pub mod engine;
pub mod kinematics;
pub mod model;
pub mod mujoco;
pub mod rapier;
pub mod setconst;
pub mod sidecar;
pub mod spatial;

pub use data::Data;
pub use engine::{Engine, EngineOptions, Physics};
pub use model::Model;
pub use rapier::{Constraints, Coriolis, Damping, Limits, MassMatrix, Positions, Stepping};
/// The rapier3d crate the rapier engine is built on (its types appear in its public fields).
pub use rapier3d_f64 as rapier3d;

/// Errors of model loading and state handling.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("URDF {0}")]
    Urdf(String),
    #[error("sidecar {0}")]
    Sidecar(String),
    #[error("{0}")]
    State(String),
}
