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
//! Each robot is also built as one rapier3d multibody ([`rapier_bridge`]), which is the
//! reduced-coordinate articulated model used for its kinematics cross-check and for tools that
//! want rapier's scene (colliders, rigid bodies); [`rapier_engine`] steps that multibody on
//! rapier's own pipeline (the second engine, so far for robots without a free root).

pub mod collision;
pub mod compile;
pub mod constraint;
pub mod data;
pub mod derived;
pub mod dynamics;
pub mod engine;
pub mod fluid;
pub mod forward;
pub mod integrate;
pub mod kinematics;
pub mod model;
pub mod rapier_bridge;
pub mod rapier_engine;
pub mod setconst;
pub mod sidecar;
pub mod solver;
pub mod spatial;

pub use data::Data;
pub use engine::{Engine, EngineOptions, Physics};
pub use forward::forward;
pub use integrate::step;
pub use model::Model;
/// The rapier3d crate the bridge and the rapier engine are built on (its types appear in their
/// public fields).
pub use rapier3d_f64 as rapier;

/// Errors of model loading and state handling.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("cannot read {0}")]
    Io(String),
    #[error("URDF {0}")]
    Urdf(String),
    #[error("sidecar {0}")]
    Sidecar(String),
    #[error("{0}")]
    State(String),
}

/// Set the physical state (MuJoCo's `set_state` followed by `mj_forward`).
pub fn set_state(m: &Model, d: &mut Data, qpos: &[f64], qvel: &[f64]) -> Result<(), SimError> {
    if qpos.len() != m.nq || qvel.len() != m.nv {
        return Err(SimError::State(format!(
            "state sizes qpos {} qvel {}, model needs {} and {}",
            qpos.len(),
            qvel.len(),
            m.nq,
            m.nv
        )));
    }
    if let Some(i) = qpos.iter().chain(qvel).position(|x| !x.is_finite()) {
        return Err(SimError::State(format!("state element {i} is not finite")));
    }
    d.qpos.copy_from_slice(qpos);
    d.qvel.copy_from_slice(qvel);
    forward(m, d);
    Ok(())
}
