//! The physics that advances a [`Data`]: MuJoCo's pipeline ([`crate::mujoco::step`], the default) or
//! rapier3d's ([`RapierEngine`]). Both read and write the same state (MuJoCo's qpos, qvel and
//! ctrl in `Data`) over the same compiled [`Model`], so a task never knows which one steps it.

use crate::data::Data;
use crate::derived::{self, Derived};
use crate::model::Model;
use crate::rapier::{
    default_damping, default_iterations, default_positions, default_stepping, default_substeps, Constraints, Contacts,
    Coriolis, Damping, Limits, MassMatrix, Positions, RapierEngine, Stepping,
};
use crate::SimError;

/// Which engine steps a simulation (the env keyword parameter `physics`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Physics {
    /// MuJoCo's own pipeline, reproduced step for step.
    #[default]
    Mujoco,
    /// rapier3d's `PhysicsPipeline` (multibody solver, parry3d contacts).
    Rapier,
}

named_choices!(Physics, "physics", { Mujoco => "mujoco", Rapier => "rapier" });

/// The engine a simulation is built with: which physics, and rapier's substeps per timestep
/// (`None`: the measured default for the model's integrator, [`default_substeps`]), its
/// integration of the velocity-product forces and of the positions (`None`:
/// [`default_positions`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EngineOptions {
    pub physics: Physics,
    pub rapier_substeps: Option<usize>,
    /// Gauss-Seidel sweeps over the constraints per substep (`None`: the model's,
    /// [`crate::rapier::default_iterations`]).
    pub rapier_iterations: Option<usize>,
    pub rapier_coriolis: Coriolis,
    /// How rapier's mass matrix is assembled and factored.
    pub rapier_mass_matrix: MassMatrix,
    /// Where rapier's joint damping acts (`None`: [`default_damping`]).
    pub rapier_damping: Option<Damping>,
    pub rapier_positions: Option<Positions>,
    /// How rapier advances a timestep (`None`: [`default_stepping`]).
    pub rapier_stepping: Option<Stepping>,
    /// Where rapier's constraint forces come from ([`Constraints::Mujoco`]: a diagnostic).
    pub rapier_constraints: Constraints,
    /// How rapier's joint-limit rows are made.
    pub rapier_limits: Limits,
    /// How rapier's contact rows are made.
    pub rapier_contacts: Contacts,
}

/// The engine of one simulation. Cloning gives an independent copy of its state.
#[derive(Clone)]
pub enum Engine {
    Mujoco,
    /// The world that steps (boxed: a rapier world is large beside the unit variant), and the
    /// options it was built with, from which a reset builds it again.
    Rapier {
        world: Box<RapierEngine>,
        options: EngineOptions,
    },
}

impl Engine {
    /// An engine for `model` as `options` say.
    pub fn new(model: &Model, options: EngineOptions) -> Result<Engine, SimError> {
        Ok(match options.physics {
            Physics::Mujoco => Engine::Mujoco,
            Physics::Rapier => Engine::Rapier { world: Box::new(rapier_world(model, &options)?), options },
        })
    }

    pub fn physics(&self) -> Physics {
        match self {
            Engine::Mujoco => Physics::Mujoco,
            Engine::Rapier { .. } => Physics::Rapier,
        }
    }

    /// Set the state and everything derived from it (MuJoCo's `set_state` + `mj_forward`). A
    /// rapier world is built again first, as the engine was (contact manifolds and their
    /// warm-start impulses, broad-phase pairs, islands, solver caches all new): a state set by
    /// hand is a jump, across which rapier would carry the last state's pairs and points (the
    /// replay of HalfCheetah's and Walker2d's traces met MuJoCo's contact count in a quarter
    /// fewer of the states; see `contact_points_are_mujocos_after_a_set_state`), and the next
    /// step from a state, a reset's included, must not depend on the states before it (an
    /// episode from a seed is the same whatever episodes came before it). Built, not copied from
    /// a kept one: a second world per env would double the engine's memory. The MuJoCo engine
    /// keeps nothing between steps.
    pub fn set_state(&mut self, m: &Model, d: &mut Data, qpos: &[f64], qvel: &[f64]) -> Result<(), SimError> {
        crate::mujoco::set_state(m, d, qpos, qvel)?;
        if let Engine::Rapier { world, options } = self {
            **world = rapier_world(m, options)?;
            world.set_state(m, qpos, qvel);
        }
        Ok(())
    }

    /// MuJoCo's `cfrc_ext` of the last step, with the subtree centres it is taken about (what
    /// Gymnasium's mj_rnePostConstraint after a step gives): from the MuJoCo engine's constraint
    /// forces, or from rapier's contact impulses.
    pub fn external_forces(&self, m: &Model, d: &Data, out: &mut Derived) {
        match self {
            Engine::Mujoco => derived::external_forces(m, d, out),
            Engine::Rapier { world, .. } => {
                derived::subtree_com(m, d, out);
                world.contact_forces(m, d, out);
            }
        }
    }

    /// One physics timestep from `d`'s state with `d.ctrl` and `d.qfrc_applied` (MuJoCo's
    /// `mj_step`). As after mj_step, the poses and velocities derived in `d` are those of the
    /// state the step started from; rapier's step fills the ones the tasks read (body poses,
    /// velocities, actuator forces), not MuJoCo's constraint quantities.
    pub fn step(&mut self, m: &Model, d: &mut Data) {
        match self {
            Engine::Mujoco => crate::mujoco::step(m, d),
            Engine::Rapier { world, .. } => world.step_data(m, d),
        }
    }
}

/// The rapier world of `model` as `options` say.
pub(crate) fn rapier_world(model: &Model, options: &EngineOptions) -> Result<RapierEngine, SimError> {
    let stepping = options.rapier_stepping.unwrap_or_else(|| default_stepping(model));
    if let (Stepping::Rk4, Some(n @ 2..)) = (stepping, options.rapier_substeps) {
        return Err(SimError::State(format!(
            "'rapier_substeps' {n} with rk4 stepping (the model's default or 'rapier_stepping'): rk4 takes one \
             rapier substep per stage; give \"rapier_stepping\": \"substeps\" to substep"
        )));
    }
    let n = options.rapier_substeps.unwrap_or_else(|| match stepping {
        Stepping::Rk4 => 1,
        Stepping::Substeps => default_substeps(model),
    });
    let mut world = RapierEngine::new(model, n)?;
    world.set_iterations(options.rapier_iterations.unwrap_or_else(|| default_iterations(model)));
    world.set_coriolis(options.rapier_coriolis);
    world.set_mass_matrix(options.rapier_mass_matrix);
    world.set_damping(options.rapier_damping.unwrap_or_else(|| default_damping(model)));
    world.set_positions(options.rapier_positions.unwrap_or_else(|| default_positions(model)));
    world.set_limits(model, options.rapier_limits);
    world.set_contacts(model, options.rapier_contacts);
    world.set_constraints(model, options.rapier_constraints);
    world.set_stepping(model, stepping)?;
    Ok(world)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn physics_names_round_trip_and_unknown_names_are_errors() {
        for n in Physics::NAMES {
            assert_eq!(n.parse::<Physics>().unwrap().name(), n);
        }
        let e = "bullet".parse::<Physics>().unwrap_err();
        assert!(e.contains("bullet") && e.contains("mujoco, rapier"), "{e}");
    }
}
