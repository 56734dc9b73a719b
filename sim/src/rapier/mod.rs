//! The rapier engine: the robot as one rapier3d multibody ([`bridge`]) advanced by rapier's
//! `PhysicsPipeline::step` (its substepped multibody solver, parry3d's contacts and rapier's
//! contact solver), with MuJoCo's state convention in and out.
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
//! - MuJoCo's soft joint limits and contacts as rapier's soft constraints ([`softness()`]): a
//!   limited joint's own softness from its solref_limit/solimp_limit, and the world's contact
//!   softness from the candidate pairs' solref/solimp (rapier has one per world);
//! - a free root (Ant, Humanoid) is the multibody's free root with its rapier frame at the root's
//!   centre of mass ([`bridge`]); MuJoCo's free-joint velocity (the body origin's,
//!   world axes; angular velocity in body axes) is converted to rapier's (centre of mass, world
//!   axes) and back, and its generalized force is a force at the origin plus a body-axes torque;
//! - MuJoCo's `cfrc_ext` comes from rapier's contact impulses of the step ([`RapierEngine::contact_forces`]).
//!
//! One concern per file: [`bridge`] builds the multibody and its colliders, `softness` maps
//! solref/solimp, `state` converts MuJoCo's qpos/qvel to rapier's and back, `step` applies the
//! generalized forces and runs the pipeline, `rk4` steps MuJoCo's RK4 over one-substep stages
//! ([`Stepping::Rk4`]), `contacts` reads `cfrc_ext` from the impulses.

use crate::model::{JointKind, Model};
use crate::SimError;
use rapier3d_f64::prelude::*;

pub mod bridge;
mod constraints;
mod contacts;
mod rk4;
mod softness;
mod state;
mod step;

pub use bridge::RapierRobot;
pub use constraints::{Constraints, Contacts, Limits};
use softness::contact_softness;
pub use softness::softness;

/// Substeps per timestep when stepping by substeps ([`Stepping::Substeps`]): the model's own
/// (its sidecar's `[rapier]` table, chosen per robot on the replay grid, docs/measurements.md;
/// not where the sidecar steps by RK4), else those that bring rapier's Euler positions
/// closest to the model's integrator on the committed traces: MuJoCo's Euler with implicit
/// damping is one implicit step, which one rapier substep (its damping implicit too) reproduces,
/// and more substeps move towards the continuous solution and away from it; RK4 is near the
/// continuous solution, which more substeps approach.
pub fn default_substeps(model: &Model) -> usize {
    let by_integrator = match model.opt.integrator {
        crate::model::Integrator::Euler => 1,
        crate::model::Integrator::Rk4 => 16,
    };
    match default_stepping(model) {
        // The sidecar's substeps are then its RK4 stages'.
        Stepping::Rk4 => by_integrator,
        Stepping::Substeps => model.rapier.substeps.unwrap_or(by_integrator),
    }
}

/// Gauss-Seidel sweeps over the constraints per substep: the model's own (its sidecar's
/// `[rapier]` table), else rapier's default of one. MuJoCo's rows (`Limits::Mujoco`) couple
/// through the mass matrix, and their impulses reach MuJoCo's only as the sweeps converge.
pub fn default_iterations(model: &Model) -> usize {
    model.rapier.iterations.unwrap_or(1)
}

/// How the multibody integrates its velocity-product forces (Coriolis, centrifugal,
/// gyroscopic): explicitly (vendor patch 0001, `Multibody::set_explicit_coriolis`), as MuJoCo's
/// integrators do, or by rapier's own semi-implicit solve. Explicit is the engine's default:
/// HalfCheetah's constraint-free one-step error falls from 3.4e-3 to 3.5e-11 and a step costs
/// one factorisation instead of two (docs/simulator.md, "The rapier engine").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Coriolis {
    /// The forces at the step's velocities and the plain mass matrix (with armature, `dt`
    /// damping): one factorisation per substep, and MuJoCo's Euler step with one substep.
    #[default]
    Explicit,
    /// rapier's own: the accelerations solved with the mass matrix plus `dt` times the forces'
    /// velocity derivative, falling back to the plain matrix when that adds energy.
    Implicit,
}

named_choices!(Coriolis, "Coriolis integration", { Explicit => "explicit", Implicit => "implicit" });

/// How the multibody's mass matrix is assembled and factored each substep: by the
/// composite-rigid-body recursion and a tree-sparse `Lᵀ D L` factorisation (vendor patch 0005,
/// `Multibody::set_tree_mass_matrix`), as the MuJoCo engine does, or by rapier's own dense
/// `Σ Jᵀ M J` quadforms and LU. The two are the same matrix to round-off; the tree path does
/// work of the order of dofs times tree depth per substep and allocates nothing. It needs
/// explicit velocity-product forces ([`Coriolis::Explicit`]); with `Implicit` the dense path runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MassMatrix {
    /// Composite inertias along the tree, factored along the tree.
    #[default]
    Tree,
    /// rapier's own: the dense quadform assembly and a dense LU.
    Dense,
}

named_choices!(MassMatrix, "mass matrix", { Tree => "tree", Dense => "dense" });

/// Where the joint damping acts in a substep: inside the constraints (rapier's own: the free
/// accelerations and every constraint response with the mass matrix plus `dt` damping), or
/// after them (vendor patch 0007, `Multibody::set_damping_after_constraints`: the constraints
/// meet the undamped step and its whole velocity change is then damped implicitly), which is
/// MuJoCo's Euler integrator with its implicit damping. `None` in [`crate::EngineOptions`]
/// takes [`default_damping`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Damping {
    /// `dt` damping in the matrix every solve uses.
    Implicit,
    /// The constrained step undamped, then `v_end = v_start + (M + dt d)⁻¹ M Δv`.
    AfterConstraints,
}

named_choices!(Damping, "damping", { Implicit => "implicit", AfterConstraints => "after-constraints" });

/// The damping that goes with the model's integrator: after the constraints for MuJoCo's Euler
/// (its implicit damping), rapier's own for RK4 (MuJoCo's RK4 takes damping explicitly, and at
/// the RK4 tasks' substeps explicit and implicit damping replay alike: docs/measurements.md,
/// 2026-12-24, sixth session).
pub fn default_damping(model: &Model) -> Damping {
    match model.opt.integrator {
        crate::model::Integrator::Euler => Damping::AfterConstraints,
        crate::model::Integrator::Rk4 => Damping::Implicit,
    }
}

/// How each substep moves the generalized coordinates: with the substep's end velocities
/// (rapier's own, semi-implicit Euler, which is MuJoCo's Euler step) or with the mean of its
/// start and end velocities (vendor patch 0002, `Multibody::set_trapezoid_positions`): second
/// order, so the RK4 tasks reach MuJoCo's positions with far fewer substeps. `None` in
/// [`crate::EngineOptions`] takes [`default_positions`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Positions {
    /// `q += h v_end` per substep.
    Euler,
    /// `q += h (v_start + v_end) / 2` per substep.
    Trapezoid,
}

named_choices!(Positions, "position integration", { Euler => "euler", Trapezoid => "trapezoid" });

/// The position integration that goes with [`default_substeps`]: the model's own (its
/// sidecar's `[rapier]` table), else rapier's, which is MuJoCo's Euler step.
pub fn default_positions(model: &Model) -> Positions {
    model.rapier.positions.unwrap_or(Positions::Euler)
}

/// How a timestep advances: by rapier's substeps (velocities first order per substep, the
/// positions as [`Positions`] says), or by MuJoCo's RK4 tableau with each of its four stages one
/// rapier substep from the stage's state (`rk4`: the stage's velocity change is the constrained
/// acceleration there, joint damping explicit as MuJoCo's RK4 has it). `None` in
/// [`crate::EngineOptions`] takes [`default_stepping`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stepping {
    /// `substeps` rapier substeps per timestep.
    Substeps,
    /// Four stages of one substep each, combined as MuJoCo's RK4.
    Rk4,
}

named_choices!(Stepping, "stepping", { Substeps => "substeps", Rk4 => "rk4" });

/// The stepping the model's sidecar names (its `[rapier]` table), else rapier's substeps.
pub fn default_stepping(model: &Model) -> Stepping {
    model.rapier.stepping.unwrap_or(Stepping::Substeps)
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
    /// MuJoCo geom of each collider (by the collider handle's index).
    collider_geom: Vec<usize>,
    /// Whether the MuJoCo engine's constraint forces act instead of rapier's
    /// ([`Constraints::Mujoco`], a diagnostic).
    mujoco_constraints: bool,
    /// How a timestep advances, and the RK4 step's buffers.
    stepping: Stepping,
    rk4: rk4::Rk4Buffers,
    /// MuJoCo's kinematics at an RK4 stage's state, for the fluid's forces there (Swimmer).
    fluid_data: Option<Box<crate::Data>>,
}

/// The geom pairs MuJoCo's collision would test ([`Model::pairs`]: contype/conaffinity, the
/// parent-child and same-body exclusions), as the only pairs rapier may bring into contact.
/// Without it rapier collides links MuJoCo never does: bodies joined through frame-only links
/// are not parent and child to rapier, and on Hopper-v4 such contacts moved a passive step by
/// 4e-2 rad/s where MuJoCo had no constraint at all.
#[derive(Clone)]
struct PairFilter {
    allowed: std::collections::HashSet<(ColliderHandle, ColliderHandle)>,
    /// `false`: no pair touches ([`Constraints::Mujoco`]).
    enabled: bool,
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
            collider_geom: self.collider_geom.clone(),
            mujoco_constraints: self.mujoco_constraints,
            stepping: self.stepping,
            rk4: self.rk4.clone(),
            fluid_data: self.fluid_data.clone(),
        }
    }
}

impl PhysicsHooks for PairFilter {
    fn filter_contact_pair(&self, ctx: &PairFilterContext) -> Option<SolverFlags> {
        (self.enabled && self.allowed.contains(&(ctx.collider1, ctx.collider2)))
            .then_some(SolverFlags::COMPUTE_RIGID_IMPULSES)
    }
}

impl RapierEngine {
    /// Integrate the robot's velocity-product forces as `coriolis` says (every multibody).
    pub fn set_coriolis(&mut self, coriolis: Coriolis) {
        if let Some(mb) = self.robot.try_multibody_mut() {
            mb.set_explicit_coriolis(coriolis == Coriolis::Explicit);
        }
    }

    /// Assemble and factor the robot's mass matrix as `mass_matrix` says (every multibody).
    pub fn set_mass_matrix(&mut self, mass_matrix: MassMatrix) {
        if let Some(mb) = self.robot.try_multibody_mut() {
            mb.set_tree_mass_matrix(mass_matrix == MassMatrix::Tree);
        }
    }

    /// Apply the robot's joint damping as `damping` says (every multibody).
    pub fn set_damping(&mut self, damping: Damping) {
        if let Some(mb) = self.robot.try_multibody_mut() {
            mb.set_damping_after_constraints(damping == Damping::AfterConstraints);
        }
    }

    /// Sweep the constraints `iterations` times per substep (at least once).
    pub fn set_iterations(&mut self, iterations: usize) {
        self.params.num_internal_pgs_iterations = iterations.max(1);
    }

    /// Move the robot's coordinates as `positions` says (every multibody).
    pub fn set_positions(&mut self, positions: Positions) {
        if let Some(mb) = self.robot.try_multibody_mut() {
            mb.set_trapezoid_positions(positions == Positions::Trapezoid);
        }
    }

    /// Advance each timestep as `stepping` says. RK4 needs one substep per stage (the engine
    /// built with `substeps` = 1): each stage reads an acceleration at its state. Its joint
    /// damping is an explicit force, so the multibody's own is set to zero (and back to the
    /// model's for substeps).
    pub fn set_stepping(&mut self, model: &Model, stepping: Stepping) -> Result<(), SimError> {
        if stepping == Stepping::Rk4 && self.params.num_solver_iterations != 1 {
            return Err(SimError::State(format!(
                "rk4 stepping takes one rapier substep per stage, not {}",
                self.params.num_solver_iterations
            )));
        }
        self.stepping = stepping;
        let ndofs = self.robot.try_multibody_mut().map_or(0, |mb| mb.ndofs());
        self.rk4 = match stepping {
            Stepping::Rk4 => rk4::Rk4Buffers::new(model, ndofs),
            Stepping::Substeps => Default::default(),
        };
        if stepping == Stepping::Rk4 {
            self.set_damping(Damping::Implicit);
        }
        let fluid = model.opt.density > 0.0 || model.opt.viscosity > 0.0;
        self.fluid_data = (fluid && stepping == Stepping::Rk4).then(|| Box::new(crate::Data::new(model)));
        let robot = &mut self.robot;
        if let Some(mb) = robot.multibody.and_then(|i| robot.multibodies.get_multibody_mut(i)) {
            // The stages read velocity changes; the engine writes every stage's coordinates and
            // runs the kinematics itself (vendor patch 0008).
            mb.set_velocity_only_steps(stepping == Stepping::Rk4);
            for (k, &r) in robot.dof.iter().enumerate() {
                mb.damping_mut()[r] = if stepping == Stepping::Rk4 { 0.0 } else { model.dof_damping[k] };
            }
        }
        Ok(())
    }

    /// One timestep of `d` on rapier's pipeline: the MuJoCo engine's kinematics and actuation
    /// give the poses and actuator forces the tasks read, MuJoCo's fluid forces (Swimmer) act on
    /// rapier's bodies as generalized forces computed at the step's start, and rapier's state
    /// comes back into `d`'s qpos and qvel. With [`Constraints::Mujoco`] the MuJoCo engine's
    /// whole forward pass runs too, and its constraint forces join the generalized forces.
    pub fn step_data(&mut self, m: &Model, d: &mut crate::Data) {
        if self.mujoco_constraints {
            // The whole forward pass: its kinematics and actuation too.
            crate::mujoco::forward(m, d);
        } else {
            crate::kinematics::positions(m, d);
            crate::kinematics::velocities(m, d);
            crate::mujoco::dynamics::actuation(m, d);
        }
        self.qfrc_applied.copy_from_slice(&d.qfrc_applied);
        if self.mujoco_constraints {
            for (f, c) in self.qfrc_applied.iter_mut().zip(&d.qfrc_constraint) {
                *f += c;
            }
        }
        if let Some(mut at) = self.fluid_data.take() {
            // RK4 stepping with a fluid (`set_stepping` keeps `fluid_data` for exactly that):
            // MuJoCo's RK4 takes the fluid's forces at each stage's state.
            let base = std::mem::take(&mut self.qfrc_applied);
            self.step_rk4(m, &d.ctrl, |q, v, f| {
                at.qpos.copy_from_slice(q);
                at.qvel.copy_from_slice(v);
                crate::kinematics::positions(m, &mut at);
                crate::kinematics::velocities(m, &mut at);
                f.copy_from_slice(&base);
                crate::mujoco::fluid::add_fluid_forces_to(m, &at, f);
            });
            self.qfrc_applied = base;
            self.fluid_data = Some(at);
        } else {
            if m.opt.density > 0.0 || m.opt.viscosity > 0.0 {
                crate::mujoco::fluid::add_fluid_forces_to(m, d, &mut self.qfrc_applied);
            }
            self.step(m, &d.ctrl);
        }
        self.state(m, &mut d.qpos, &mut d.qvel);
        d.time += m.opt.timestep;
    }

    /// The world of `model` with `substeps` solver substeps per timestep (the velocity-product
    /// forces as [`Coriolis::default`], the positions as [`default_positions`], the limit rows as
    /// [`Limits::default`]; [`RapierEngine::set_coriolis`], [`RapierEngine::set_positions`] and
    /// [`RapierEngine::set_limits`] change them).
    pub fn new(model: &Model, substeps: usize) -> Result<RapierEngine, SimError> {
        if let Some(j) = model.joints.iter().find(|j| j.kind == JointKind::Free && model.links[j.link].parent != 0) {
            return Err(SimError::State(format!(
                "joint '{}' is a free joint below another body: the rapier engine steps a free joint only as the root",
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
            // MuJoCo's contact margin: a pair's margin is the sum of its geoms', and rapier's
            // skins add likewise; contacts hold the surfaces `margin - gap` apart in both.
            c.set_contact_skin(g.margin - g.gap);
            c.set_active_hooks(ActiveHooks::FILTER_CONTACT_PAIRS);
        }
        let handles: Vec<ColliderHandle> = robot.colliders.iter().map(|(h, _)| h).collect();
        let mut collider_geom =
            vec![usize::MAX; handles.iter().map(|h| h.into_raw_parts().0 as usize + 1).max().unwrap_or(0)];
        for (g, h) in handles.iter().enumerate() {
            collider_geom[h.into_raw_parts().0 as usize] = g;
        }
        let pairs = PairFilter {
            allowed: model
                .pairs
                .iter()
                .flat_map(|p| [(handles[p.g1], handles[p.g2]), (handles[p.g2], handles[p.g1])])
                .collect(),
            enabled: true,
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
        // No stabilization iterations: rapier's default re-solves each substep without the soft
        // constraints' position bias, so that a limit or contact corrects its violation by a
        // pseudo-velocity that leaves no real velocity behind. MuJoCo's reference acceleration
        // -B v - K r is real acceleration (a violated limit flings the joint out at K r / B), and
        // without the relaxation rapier's soft step is the same spring-damper: on Ant-v4 from rest
        // with every ankle past its limit, MuJoCo's ankle moves out fast and rapier's barely with
        // the relaxation, as fast as MuJoCo's without (the test
        // `violated_limits_push_with_real_velocity`); without it the one-step next_qvel error
        // on the committed traces falls on every contact task (docs/measurements.md, "The
        // rapier engine's settings").
        let mut params = IntegrationParameters {
            dt: model.opt.timestep,
            num_solver_iterations: substeps,
            num_internal_stabilization_iterations: 0,
            // No continuous collision detection: MuJoCo has none, and rapier's would run every
            // timestep (it counts each dynamic body without colliders, as the frame-only links
            // are, as moving fast) and allocate its sweep buffers each time.
            max_ccd_substeps: 0,
            ..Default::default()
        };
        if let Some(s) = contact_softness(model) {
            // The robots touch the world's fixed ground: the static softness is the one in use.
            params.contact_softness = s;
            params.static_contact_softness = s;
        }
        let g = model.opt.gravity;
        let mut engine = RapierEngine {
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
            collider_geom,
            mujoco_constraints: false,
            stepping: Stepping::Substeps,
            rk4: Default::default(),
            fluid_data: None,
        };
        engine.set_coriolis(Coriolis::default());
        engine.set_mass_matrix(MassMatrix::default());
        engine.set_positions(default_positions(model));
        engine.set_damping(default_damping(model));
        engine.set_limits(model, Limits::default());
        engine.set_contacts(model, Contacts::default());
        engine.set_iterations(default_iterations(model));
        Ok(engine)
    }
}

/// Robots and states the unit tests of the rapier engine share.
#[cfg(test)]
pub(crate) mod testing {
    use super::*;
    use nalgebra::UnitQuaternion;

    pub(crate) fn robot(name: &str) -> Model {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/urdf/");
        let urdf = std::fs::read_to_string(format!("{dir}{name}.urdf")).expect("urdf");
        let side = std::fs::read_to_string(format!("{dir}{name}.toml")).expect("sidecar");
        crate::compile::urdf_str(&urdf, &side, name).expect("robot compiles")
    }

    /// A state of `m` high in the air, every joint inside its range, the root turned and every
    /// dof moving (a deterministic spread of values).
    pub(crate) fn airborne_state(m: &Model) -> (Vec<f64>, Vec<f64>) {
        let mut qpos = m.qpos0.clone();
        let q = UnitQuaternion::from_euler_angles(0.3, 0.7, 0.2);
        qpos[2] += 5.0;
        qpos[3..7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
        for j in m.joints.iter().filter(|j| j.kind != JointKind::Free) {
            let mid = if j.limited { 0.5 * (j.range[0] + j.range[1]) } else { 0.0 };
            let half = if j.limited { 0.3 * (j.range[1] - j.range[0]) } else { 0.1 };
            qpos[j.qpos_adr] = mid + half * (j.qpos_adr as f64).sin();
        }
        let qvel = (0..m.nv).map(|k| 0.5 * (1.7 * k as f64).cos()).collect();
        (qpos, qvel)
    }

    /// The engine of `m` as an env builds it by default (its stepping, substeps and sweeps).
    pub(crate) fn engine(m: &Model) -> RapierEngine {
        let options = crate::EngineOptions { physics: crate::Physics::Rapier, ..Default::default() };
        crate::engine::rapier_world(m, &options).expect("rapier engine")
    }

    /// The largest |a - b| over two equally long vectors.
    pub(crate) fn max_difference(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
    }

    /// The MuJoCo engine's timestep of `m` from (qpos, qvel) with `ctrl`: the reference the
    /// rapier engine's one-step tests compare against.
    pub(crate) fn mujoco_step(m: &Model, qpos: &[f64], qvel: &[f64], ctrl: &[f64]) -> crate::Data {
        let mut d = crate::Data::new(m);
        crate::mujoco::set_state(m, &mut d, qpos, qvel).expect("state");
        d.ctrl.copy_from_slice(ctrl);
        crate::mujoco::step(m, &mut d);
        d
    }

    /// How far one timestep of `r` from (qpos, qvel) with `ctrl` ends from `d`'s state: the
    /// largest qpos and the largest qvel difference.
    pub(crate) fn step_error(
        r: &mut RapierEngine,
        m: &Model,
        (qpos, qvel): (&[f64], &[f64]),
        ctrl: &[f64],
        d: &crate::Data,
    ) -> (f64, f64) {
        r.set_state(m, qpos, qvel);
        r.step(m, ctrl);
        let (mut q, mut v) = (qpos.to_vec(), qvel.to_vec());
        r.state(m, &mut q, &mut v);
        (max_difference(&q, &d.qpos), max_difference(&v, &d.qvel))
    }
}
