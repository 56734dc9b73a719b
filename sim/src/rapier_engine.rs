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
//! - gravity and the timestep are the model's; `substeps` splits the timestep;
//! - MuJoCo's soft joint limits and contacts as rapier's soft constraints ([`softness`]): a
//!   limited joint's own softness from its solref_limit/solimp_limit, and the world's contact
//!   softness from the candidate pairs' solref/solimp (rapier has one per world).
//!
//! Not yet: free roots (Ant, Humanoid) and the derived quantities from rapier's contact forces:
//! the constructor refuses a model with a free joint.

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

/// Rapier's spring coefficients for a MuJoCo soft constraint. MuJoCo's reference acceleration
/// `-B v - K r` (K, B from solref and solimp's dmax, with the timeconst kept >= 2 timesteps as
/// MuJoCo does) is a spring-damper on the violation r with angular frequency sqrt(K) and damping
/// ratio B / (2 sqrt(K)); rapier's soft constraint is parameterised by exactly those two (in Hz
/// and as a ratio). For solref (tau, zeta) that is 1 / (2 pi dmax tau zeta) Hz and zeta. On the
/// committed traces (2026-12-18) this took Hopper-v4's one-step p95 from 2.6e-2 to 5.4e-3 and
/// Walker2d-v4's from 1.55 to 6.6e-2 (rapier's joint limits default to 1e6 Hz, rigid); halving or
/// doubling the frequency, or a damping ratio of 5, did no better on any task.
pub fn softness(model: &Model, solref: &[f64; 2], solimp: &[f64; 5]) -> SpringCoefficients<f64> {
    let (k, b) = crate::constraint::ref_coefficients(model, solref, solimp);
    let omega = k.sqrt();
    SpringCoefficients { natural_frequency: omega / (2.0 * std::f64::consts::PI), damping_ratio: b / (2.0 * omega) }
}

/// The contact softness of the world: that of the most of MuJoCo's candidate pairs (rapier has
/// one for all contacts; every robot here has one value for all its pairs).
fn contact_softness(model: &Model) -> Option<SpringCoefficients<f64>> {
    let mut counts: Vec<(([f64; 2], [f64; 5]), usize)> = Vec::new();
    for p in &model.pairs {
        match counts.iter_mut().find(|(k, _)| *k == (p.solref, p.solimp)) {
            Some((_, n)) => *n += 1,
            None => counts.push(((p.solref, p.solimp), 1)),
        }
    }
    counts.iter().max_by_key(|(_, n)| *n).map(|((r, i), _)| softness(model, r, i))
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
        for j in model.joints.iter().filter(|j| j.limited) {
            let h = robot.link_joint[j.link].expect("hinge/slide link has a multibody joint");
            let (mb, id) = robot.multibodies.get_mut(h).expect("multibody joint");
            let s = softness(model, &j.solref_limit, &j.solimp_limit);
            mb.link_mut(id).expect("multibody link").joint.data.softness = s;
        }
        let mut params =
            IntegrationParameters { dt: model.opt.timestep, num_solver_iterations: substeps, ..Default::default() };
        if let Some(s) = contact_softness(model) {
            // The robots touch the world's fixed ground: the static softness is the one in use.
            params.contact_softness = s;
            params.static_contact_softness = s;
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A bare model with `timestep` (softness reads only the options).
    fn model(timestep: f64) -> Model {
        let urdf = include_str!("../../assets/urdf/hopper.urdf");
        let side = include_str!("../../assets/urdf/hopper.toml");
        let mut m = Model::from_urdf_str(urdf, side, "assets/urdf/hopper.urdf").expect("hopper compiles");
        m.opt.timestep = timestep;
        m
    }

    #[test]
    fn softness_is_mujocos_spring_damper() {
        let m = model(0.002);
        let imp = [0.9, 0.95, 0.001, 0.5, 2.0];
        let s = softness(&m, &[0.02, 1.0], &imp);
        let hz = 1.0 / (2.0 * std::f64::consts::PI * 0.95 * 0.02);
        assert!((s.natural_frequency - hz).abs() < 1e-9 * hz && (s.damping_ratio - 1.0).abs() < 1e-12, "{s:?}");
        let s = softness(&m, &[0.02, 0.5], &imp);
        assert!((s.damping_ratio - 0.5).abs() < 1e-12 && (s.natural_frequency - 2.0 * hz).abs() < 1e-9 * hz);
        // A timeconst under two timesteps is raised to two, as MuJoCo does.
        let s = softness(&m, &[0.001, 1.0], &imp);
        assert!((s.natural_frequency - 1.0 / (2.0 * std::f64::consts::PI * 0.95 * 0.004)).abs() < 1e-6);
        // Negative solref: (-stiffness, -damping), scaled by dmax as MuJoCo does.
        let s = softness(&m, &[-400.0, -10.0], &imp);
        let (k, b) = (400.0 / (0.95 * 0.95), 10.0 / 0.95);
        assert!((s.natural_frequency - k.sqrt() / (2.0 * std::f64::consts::PI)).abs() < 1e-9);
        assert!((s.damping_ratio - b / (2.0 * k.sqrt())).abs() < 1e-12);
    }
}
