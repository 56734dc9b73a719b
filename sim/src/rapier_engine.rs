//! The robot stepped by rapier3d's own pipeline (issue 15's second engine, first part): the
//! multibody of [`crate::rapier_bridge`] advanced by `PhysicsPipeline::step` (its substepped
//! multibody solver, parry3d's contacts and rapier's contact solver), with MuJoCo's state
//! convention in and out.
//!
//! What MuJoCo's model says is mapped as follows:
//! - a gear motor is the exact generalized force gear * clamp(ctrl) on its dof, applied as a
//!   wrench pair on the joint's child and parent bodies (hinge: +-tau a; slide: +-f a with the
//!   parent's force at the child's centre of mass, so that no moment leaks into ancestor dofs);
//! - joint springs (HalfCheetah) likewise, -k (q - q_spring); damping and armature are the
//!   multibody's own per-dof vectors (set by the bridge);
//! - colliders filter as contype/conaffinity (rapier's `Or` interaction groups are that rule) and
//!   only MuJoCo's candidate geom pairs may touch (a contact-pair hook); friction pairs combine
//!   by the maximum as MuJoCo's do;
//! - further generalized forces (`qfrc_applied`: MuJoCo's own, and Swimmer's fluid forces that
//!   [`crate::engine::Engine`] computes with MuJoCo's model) likewise;
//! - gravity and the timestep are the model's; `substeps` splits the timestep.
//!
//! Not yet: free roots (Ant, Humanoid), joint-limit softness from solref, contact softness from
//! solref/solimp, and the derived quantities from rapier's contact forces: the constructor
//! refuses a model with a free joint.

use crate::model::{JointKind, Model};
use crate::rapier_bridge::RapierRobot;
use crate::SimError;
use nalgebra::Vector3;
use rapier3d_f64::prelude::*;

/// Substeps per timestep that bring rapier closest to the model's own integrator on the
/// committed traces (`cargo test --release --test rapier_engine -- --nocapture`, 2026-12-18):
/// MuJoCo's Euler with implicit damping is one implicit step, which one rapier substep (its
/// damping implicit too) reproduces, and more substeps move towards the continuous solution and
/// away from it (HalfCheetah-v4, one passive timestep: 1e-4 rad/s at 1 substep, 6e-2 at 32);
/// RK4 is near the continuous solution, which more substeps approach (Hopper-v4's constraint-free
/// lines: 8e-4 at 1, 2e-4 at 4, 5e-5 at 16, 2.5e-5 at 32).
pub fn default_substeps(model: &Model) -> usize {
    match model.opt.integrator {
        crate::model::Integrator::Euler => 1,
        crate::model::Integrator::Rk4 => 16,
    }
}

/// One robot in its own rapier world.
pub struct RapierEngine {
    pub robot: RapierRobot,
    pub params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    ccd: CCDSolver,
    soft_bodies: SoftBodySet,
    gravity: Vector,
    /// Generalized force on each MuJoCo dof of the current step (actuators and springs).
    force: Vec<f64>,
    /// Further generalized forces on the dofs for the next step (MuJoCo's `qfrc_applied`, and
    /// what the caller computes with MuJoCo's models, e.g. the fluid's); kept until changed.
    pub qfrc_applied: Vec<f64>,
    pairs: PairFilter,
}

/// The geom pairs MuJoCo's collision would test ([`Model::pairs`]: contype/conaffinity, the
/// parent-child and same-body exclusions), as the only pairs rapier may bring into contact.
/// Without it rapier collides links MuJoCo never does: bodies joined through frame-only links
/// are not parent and child to rapier, and on Hopper-v4 such contacts moved a passive step by
/// 4e-2 rad/s where MuJoCo had no constraint at all.
#[derive(Clone)]
struct PairFilter {
    allowed: std::collections::HashSet<(ColliderHandle, ColliderHandle)>,
}

/// A copy of the world and its state; rapier's pipeline holds only per-step workspace, so the
/// copy gets a fresh one.
impl Clone for RapierEngine {
    fn clone(&self) -> Self {
        RapierEngine {
            robot: self.robot.clone(),
            params: self.params,
            pipeline: PhysicsPipeline::new(),
            islands: self.islands.clone(),
            broad_phase: self.broad_phase.clone(),
            narrow_phase: self.narrow_phase.clone(),
            ccd: self.ccd.clone(),
            soft_bodies: self.soft_bodies.clone(),
            gravity: self.gravity,
            force: self.force.clone(),
            qfrc_applied: self.qfrc_applied.clone(),
            pairs: self.pairs.clone(),
        }
    }
}

impl PhysicsHooks for PairFilter {
    fn filter_contact_pair(&self, ctx: &PairFilterContext) -> Option<SolverFlags> {
        self.allowed.contains(&(ctx.collider1, ctx.collider2)).then_some(SolverFlags::COMPUTE_RIGID_IMPULSES)
    }
}

impl RapierEngine {
    /// The world of `model` with `substeps` solver substeps per timestep.
    pub fn new(model: &Model, substeps: usize) -> Result<RapierEngine, SimError> {
        if let Some(j) = model.joints.iter().find(|j| j.kind == JointKind::Free) {
            return Err(SimError::State(format!(
                "joint '{}' is a free joint: the rapier engine does not step free roots yet",
                j.name
            )));
        }
        if substeps == 0 {
            return Err(SimError::State("the rapier engine needs at least one substep".into()));
        }
        let mut robot = RapierRobot::build(model);
        for (g, (_, c)) in model.geoms.iter().zip(robot.colliders.iter_mut()) {
            let groups = InteractionGroups::new(
                Group::from_bits_truncate(g.contype),
                Group::from_bits_truncate(g.conaffinity),
                InteractionTestMode::Or,
            );
            c.set_collision_groups(groups);
            c.set_friction_combine_rule(CoefficientCombineRule::Max);
            c.set_active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS);
        }
        let handles: Vec<ColliderHandle> = robot.colliders.iter().map(|(h, _)| h).collect();
        let pairs = PairFilter {
            allowed: model
                .pairs
                .iter()
                .flat_map(|p| [(handles[p.g1], handles[p.g2]), (handles[p.g2], handles[p.g1])])
                .collect(),
        };
        for h in robot.link_joint.iter().flatten() {
            if let Some((mb, id)) = robot.multibodies.get_mut(*h) {
                mb.link_mut(id).expect("multibody link").joint.data.set_contacts_enabled(false);
            }
        }
        let params =
            IntegrationParameters { dt: model.opt.timestep, num_solver_iterations: substeps, ..Default::default() };
        let g = model.opt.gravity;
        Ok(RapierEngine {
            robot,
            params,
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            ccd: CCDSolver::new(),
            soft_bodies: SoftBodySet::new(),
            gravity: Vector::new(g.x, g.y, g.z),
            pairs,
            force: vec![0.0; model.nv],
            qfrc_applied: vec![0.0; model.nv],
        })
    }

    /// Set the state from MuJoCo's qpos and qvel.
    pub fn set_state(&mut self, model: &Model, qpos: &[f64], qvel: &[f64]) {
        self.robot.set_qpos(model, qpos);
        let mi = self.robot.multibody.expect("a robot without free root is one multibody");
        let mb = self.robot.multibodies.get_multibody_mut(mi).expect("multibody");
        let mut v = mb.generalized_velocity_mut();
        for (k, &r) in self.robot.dof.iter().enumerate() {
            v[r] = qvel[k];
        }
    }

    /// MuJoCo's qpos and qvel of the current state.
    pub fn state(&self, model: &Model, qpos: &mut [f64], qvel: &mut [f64]) {
        let mb = self.robot.multibody();
        let v = mb.generalized_velocity();
        for j in &model.joints {
            let h = self.robot.link_joint[j.link].expect("hinge/slide link has a multibody joint");
            let (mbj, id) = self.robot.multibodies.get(h).expect("multibody joint");
            let joint = &mbj.link(id).expect("multibody link").joint;
            let c = if j.kind == JointKind::Hinge { 3 } else { 0 };
            qpos[j.qpos_adr] = joint.coords()[c] + j.qpos_ref;
            qvel[j.dof_adr] = v[self.robot.dof[j.dof_adr]];
        }
    }

    /// One timestep with controls `ctrl`.
    pub fn step(&mut self, model: &Model, ctrl: &[f64]) {
        self.generalized_forces(model, ctrl);
        self.apply_forces(model);
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.robot.bodies,
            &mut self.robot.colliders,
            &mut self.robot.impulse_joints,
            &mut self.robot.multibodies,
            &mut self.soft_bodies,
            &mut self.ccd,
            &self.pairs,
            &(),
        );
    }

    /// Actuator forces gear * clamp(ctrl), joint springs and `qfrc_applied` on each dof.
    fn generalized_forces(&mut self, model: &Model, ctrl: &[f64]) {
        self.force.copy_from_slice(&self.qfrc_applied);
        for (a, &u) in model.actuators.iter().zip(ctrl) {
            let u = if a.ctrllimited { u.clamp(a.ctrlrange[0], a.ctrlrange[1]) } else { u };
            self.force[a.dof] += a.gear * u;
        }
        for j in model.joints.iter().filter(|j| j.stiffness != 0.0) {
            let h = self.robot.link_joint[j.link].expect("hinge/slide link has a multibody joint");
            let (mbj, id) = self.robot.multibodies.get(h).expect("multibody joint");
            let c = if j.kind == JointKind::Hinge { 3 } else { 0 };
            let q = mbj.link(id).expect("multibody link").joint.coords()[c] + j.qpos_ref;
            self.force[j.dof_adr] -= j.stiffness * (q - j.springref);
        }
    }

    /// The dofs' generalized forces as wrench pairs on the bodies (reset every step: rapier's user
    /// forces persist).
    fn apply_forces(&mut self, model: &Model) {
        let bodies = &mut self.robot.bodies;
        for &b in &self.robot.link_body {
            bodies[b].reset_forces(false);
            bodies[b].reset_torques(false);
        }
        for j in &model.joints {
            let f = self.force[j.dof_adr];
            if f == 0.0 {
                continue;
            }
            let (child, parent) = (self.robot.link_body[j.link], self.robot.link_body[model.links[j.link].parent]);
            let rot = bodies[child].position().rotation;
            let a: Vector3<f64> = j.axis;
            let axis = rot * Vector::new(a.x, a.y, a.z);
            match j.kind {
                JointKind::Hinge => {
                    bodies[child].add_torque(axis * f, false);
                    bodies[parent].add_torque(-axis * f, false);
                }
                JointKind::Slide => {
                    let com = bodies[child].center_of_mass();
                    bodies[child].add_force(axis * f, false);
                    bodies[parent].add_force_at_point(-axis * f, com, false);
                }
                JointKind::Free => unreachable!("refused in new"),
            }
        }
    }
}
