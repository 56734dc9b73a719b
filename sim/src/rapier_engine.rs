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
//! - a free root (Ant, Humanoid) is the multibody's free root with its rapier frame at the root's
//!   centre of mass ([`crate::rapier_bridge`]); MuJoCo's free-joint velocity (the body origin's,
//!   world axes; angular velocity in body axes) is converted to rapier's (centre of mass, world
//!   axes) and back, and its generalized force is a force at the origin plus a body-axes torque;
//! - MuJoCo's `cfrc_ext` comes from rapier's contact impulses of the step ([`RapierEngine::contact_forces`]).

use crate::derived::Derived;
use crate::model::{JointKind, Model};
use crate::rapier_bridge::RapierRobot;
use crate::SimError;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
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
    /// MuJoCo geom of each collider (by the collider handle's index).
    collider_geom: Vec<usize>,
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
            collider_geom: self.collider_geom.clone(),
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
        // with every ankle 0.52 rad past its limit, after 3 timesteps MuJoCo's ankle moves at 9.6
        // rad/s, rapier's at under 0.01 rad/s with the relaxation and 9.8 without (the test
        // `violated_limits_push_with_real_velocity`); one-step next_qvel RMS/std on the
        // committed traces (2026-12-18) went from 0.15 to 0.08 on Hopper-v4, 0.18 to 0.14 on
        // Walker2d-v4 and 0.32 to 0.25 on Ant-v4.
        let mut params = IntegrationParameters {
            dt: model.opt.timestep,
            num_solver_iterations: substeps,
            num_internal_stabilization_iterations: 0,
            ..Default::default()
        };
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
            collider_geom,
        })
    }

    /// The free root's centre-of-mass offset from its origin, world axes, at rotation `rot`.
    fn root_com_offset(&self, link: usize, rot: &UnitQuaternion<f64>) -> Vector3<f64> {
        rot * self.robot.frame_shift[link]
    }

    /// Set the state from MuJoCo's qpos and qvel.
    pub fn set_state(&mut self, model: &Model, qpos: &[f64], qvel: &[f64]) {
        self.robot.set_qpos(model, qpos);
        let mut root = None;
        for j in model.joints.iter().filter(|j| j.kind == JointKind::Free) {
            let (a, v) = (j.qpos_adr, j.dof_adr);
            let rot =
                UnitQuaternion::from_quaternion(Quaternion::new(qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6]));
            let w_world = rot * Vector3::new(qvel[v + 3], qvel[v + 4], qvel[v + 5]);
            let v_com =
                Vector3::new(qvel[v], qvel[v + 1], qvel[v + 2]) + w_world.cross(&self.root_com_offset(j.link, &rot));
            root = Some((v, v_com, w_world));
        }
        let mi = self.robot.multibody.expect("the robot is one multibody");
        let mb = self.robot.multibodies.get_multibody_mut(mi).expect("multibody");
        let mut vel = mb.generalized_velocity_mut();
        for (k, &r) in self.robot.dof.iter().enumerate() {
            vel[r] = qvel[k];
        }
        if let Some((v, v_com, w_world)) = root {
            for k in 0..3 {
                vel[self.robot.dof[v + k]] = v_com[k];
                vel[self.robot.dof[v + 3 + k]] = w_world[k];
            }
        }
    }

    /// MuJoCo's qpos and qvel of the current state.
    pub fn state(&self, model: &Model, qpos: &mut [f64], qvel: &mut [f64]) {
        let mb = self.robot.multibody();
        let v = mb.generalized_velocity();
        for j in &model.joints {
            if j.kind == JointKind::Free {
                self.free_root_state(j, &v, qpos, qvel);
                continue;
            }
            let h = self.robot.link_joint[j.link].expect("hinge/slide link has a multibody joint");
            let (mbj, id) = self.robot.multibodies.get(h).expect("multibody joint");
            let joint = &mbj.link(id).expect("multibody link").joint;
            let c = if j.kind == JointKind::Hinge { 3 } else { 0 };
            qpos[j.qpos_adr] = joint.coords()[c] + j.qpos_ref;
            qvel[j.dof_adr] = v[self.robot.dof[j.dof_adr]];
        }
    }

    /// MuJoCo's qpos and qvel of the free root `j` from its rapier body and velocities `v`. The
    /// quaternion keeps the sign of the one in `qpos` (both are the same rotation; MuJoCo's own
    /// integration never flips it, and observations read its components).
    fn free_root_state(
        &self,
        j: &crate::model::Joint,
        v: &nalgebra::DVectorView<f64>,
        qpos: &mut [f64],
        qvel: &mut [f64],
    ) {
        let (a, d) = (j.qpos_adr, j.dof_adr);
        let pose = self.robot.link_pose(j.link);
        let mut q = *pose.rotation.quaternion();
        let prev = Quaternion::new(qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6]);
        if q.dot(&prev) < 0.0 {
            q = -q;
        }
        qpos[a..a + 3].copy_from_slice(pose.translation.vector.as_slice());
        qpos[a + 3..a + 7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
        let r = |k: usize| v[self.robot.dof[d + k]];
        let (v_com, w_world) = (Vector3::new(r(0), r(1), r(2)), Vector3::new(r(3), r(4), r(5)));
        let v_origin = v_com - w_world.cross(&self.root_com_offset(j.link, &pose.rotation));
        let w_local = pose.rotation.inverse() * w_world;
        qvel[d..d + 3].copy_from_slice(v_origin.as_slice());
        qvel[d + 3..d + 6].copy_from_slice(w_local.as_slice());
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
        for j in model.joints.iter().filter(|j| j.stiffness != 0.0 && j.kind != JointKind::Free) {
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
        for &b in &self.robot.link_body {
            self.robot.bodies[b].reset_forces(false);
            self.robot.bodies[b].reset_torques(false);
        }
        for j in &model.joints {
            if j.kind == JointKind::Free {
                // MuJoCo's free-joint force: a force at the body origin (world axes) and a
                // torque in body axes; the root's parent is the world.
                let f = &self.force[j.dof_adr..j.dof_adr + 6];
                if f.iter().any(|&x| x != 0.0) {
                    let pose = self.robot.link_pose(j.link);
                    let b = &mut self.robot.bodies[self.robot.link_body[j.link]];
                    let torque = pose.rotation * Vector3::new(f[3], f[4], f[5]);
                    let o = pose.translation.vector;
                    b.add_force_at_point(Vector::new(f[0], f[1], f[2]), Vector::new(o.x, o.y, o.z), false);
                    b.add_torque(Vector::new(torque.x, torque.y, torque.z), false);
                }
                continue;
            }
            let f = self.force[j.dof_adr];
            if f == 0.0 {
                continue;
            }
            let (child, parent) = (self.robot.link_body[j.link], self.robot.link_body[model.links[j.link].parent]);
            let rot = self.robot.bodies[child].position().rotation;
            let a: Vector3<f64> = j.axis;
            let axis = rot * Vector::new(a.x, a.y, a.z);
            match j.kind {
                JointKind::Hinge => {
                    self.robot.bodies[child].add_torque(axis * f, false);
                    self.robot.bodies[parent].add_torque(-axis * f, false);
                }
                JointKind::Slide => {
                    let com = self.robot.bodies[child].center_of_mass();
                    self.robot.bodies[child].add_force(axis * f, false);
                    self.robot.bodies[parent].add_force_at_point(-axis * f, com, false);
                }
                JointKind::Free => unreachable!("handled above"),
            }
        }
    }

    /// MuJoCo's `cfrc_ext` (torque about the root's subtree centre of mass, then force, world
    /// axes) of the contacts of the last step, from rapier's total contact impulses over the step
    /// divided by the timestep, at the midpoint of each contact's two points where they were
    /// found: the last timestep's start, whose geom poses `d` holds (a collider's frame is its
    /// geom's) and about which `out.subtree_com` is taken. Call after
    /// [`crate::derived::subtree_com`].
    pub fn contact_forces(&self, model: &Model, d: &crate::Data, out: &mut Derived) {
        for f in out.cfrc_ext.iter_mut() {
            *f = [0.0; 6];
        }
        let dt = model.opt.timestep;
        for pair in self.narrow_phase.contact_pairs() {
            let g1 = self.collider_geom[pair.collider1.into_raw_parts().0 as usize];
            let g2 = self.collider_geom[pair.collider2.into_raw_parts().0 as usize];
            for m in pair.solver_manifolds() {
                // rapier's impulses act on collider 1 along -normal and its friction basis.
                let dir: Vector = -m.data.normal;
                let t1 = rapier3d_f64::utils::OrthonormalBasis::orthonormal_vector(dir);
                let t2 = dir.cross(t1);
                for p in &m.points {
                    let imp = dir * p.data.impulse + t1 * p.data.tangent_impulse.x + t2 * p.data.tangent_impulse.y;
                    if imp == Vector::ZERO {
                        continue;
                    }
                    let on1 = Vector3::new(imp.x, imp.y, imp.z) / dt;
                    let (l1, l2) = (p.local_p1, p.local_p2);
                    let w1 = d.geom_xpos[g1] + d.geom_xmat[g1] * Vector3::new(l1.x, l1.y, l1.z);
                    let w2 = d.geom_xpos[g2] + d.geom_xmat[g2] * Vector3::new(l2.x, l2.y, l2.z);
                    let pos = 0.5 * (w1 + w2);
                    for (g, f) in [(g1, on1), (g2, -on1)] {
                        let b = model.geoms[g].body;
                        if b == 0 {
                            continue;
                        }
                        let t = (pos - out.subtree_com[model.bodies[b].root]).cross(&f);
                        let e = &mut out.cfrc_ext[b];
                        for k in 0..3 {
                            e[k] += t[k];
                            e[3 + k] += f[k];
                        }
                    }
                }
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

    fn robot(name: &str) -> Model {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/urdf/");
        let urdf = std::fs::read_to_string(format!("{dir}{name}.urdf")).expect("urdf");
        let side = std::fs::read_to_string(format!("{dir}{name}.toml")).expect("sidecar");
        Model::from_urdf_str(&urdf, &side, name).expect("robot compiles")
    }

    /// A state of `m` high in the air, every joint inside its range, the root turned and every
    /// dof moving (a deterministic spread of values).
    fn airborne_state(m: &Model) -> (Vec<f64>, Vec<f64>) {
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

    fn engine(m: &Model) -> RapierEngine {
        RapierEngine::new(m, default_substeps(m)).expect("rapier engine")
    }

    /// MuJoCo's free-joint state (origin velocity in world axes, angular velocity in body axes)
    /// survives the conversion to rapier's (centre of mass, world axes) and back.
    #[test]
    fn free_root_state_round_trips() {
        for name in ["ant", "humanoid"] {
            let m = robot(name);
            let (qpos, qvel) = airborne_state(&m);
            let mut r = engine(&m);
            r.set_state(&m, &qpos, &qvel);
            let (mut q, mut v) = (qpos.clone(), qvel.clone());
            q.iter_mut().chain(v.iter_mut()).for_each(|x| *x = 0.0);
            q[3] = 1.0;
            r.state(&m, &mut q, &mut v);
            let err = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            assert!(
                err(&q, &qpos) < 1e-12 && err(&v, &qvel) < 1e-12,
                "{name}: {:e} {:e}",
                err(&q, &qpos),
                err(&v, &qvel)
            );
        }
    }

    /// In free flight without gravity the whole robot's centre of mass moves on a straight line
    /// at constant speed, however its links spin (up to the integrator's error). Humanoid's torso
    /// has its centre of mass off its frame: with rapier's free root at the frame instead of the
    /// centre of mass, the centre of mass wanders off its line (measured 2026-12-18 over 0.3 s:
    /// 3.6e-3 m with the root at its frame, 1.4e-5 m at its centre of mass).
    #[test]
    fn free_flight_keeps_the_centre_of_mass_on_a_line() {
        let mut m = robot("humanoid");
        m.opt.gravity = Vector3::zeros();
        let (qpos, qvel) = airborne_state(&m);
        let mut r = engine(&m);
        r.set_state(&m, &qpos, &qvel);
        let mut d = crate::Data::new(&m);
        let mut der = Derived::new(&m);
        let mut com = |d: &mut crate::Data, q: &[f64]| {
            d.qpos.copy_from_slice(q);
            crate::kinematics::positions(&m, d);
            crate::derived::subtree_com(&m, d, &mut der);
            der.subtree_com[1]
        };
        let (mut q, mut v) = (qpos.clone(), qvel.clone());
        let c0 = com(&mut d, &qpos);
        r.step(&m, &vec![0.0; m.nu()]);
        r.state(&m, &mut q, &mut v);
        let c1 = com(&mut d, &q);
        let velocity = (c1 - c0) / m.opt.timestep;
        let mut worst: f64 = 0.0;
        for n in 2..=100 {
            r.step(&m, &vec![0.0; m.nu()]);
            r.state(&m, &mut q, &mut v);
            let predicted = c0 + velocity * (n as f64 * m.opt.timestep);
            worst = worst.max((com(&mut d, &q) - predicted).norm());
        }
        assert!(worst < 1e-4, "centre of mass off its line by {worst:e} m");
    }

    /// At rest on the floor, the contact forces [`RapierEngine::contact_forces`] reads from rapier's
    /// impulses carry the robot's weight.
    #[test]
    fn contact_forces_carry_the_weight_at_rest() {
        let m = robot("ant");
        let mut r = engine(&m);
        let mut qpos = m.qpos0.clone();
        qpos[2] = 0.6;
        r.set_state(&m, &qpos, &vec![0.0; m.nv]);
        let mut d = crate::Data::new(&m);
        for _ in 0..300 {
            r.step(&m, &vec![0.0; m.nu()]);
        }
        r.state(&m, &mut d.qpos, &mut d.qvel);
        crate::kinematics::positions(&m, &mut d);
        let mut der = Derived::new(&m);
        crate::derived::subtree_com(&m, &d, &mut der);
        r.contact_forces(&m, &d, &mut der);
        let weight = m.links.iter().map(|l| l.mass).sum::<f64>() * -m.opt.gravity.z;
        let f: Vector3<f64> = der.cfrc_ext.iter().map(|f| Vector3::new(f[3], f[4], f[5])).sum();
        let (fz, fxy) = (f.z, f.x.hypot(f.y));
        assert!((fz - weight).abs() < 1e-2 * weight && fxy < 1e-2 * weight, "fz {fz} fxy {fxy} weight {weight}");
        // The feet (the ankles' bodies) carry it, not the torso.
        assert!(der.cfrc_ext[1].iter().all(|&x| x == 0.0), "{:?}", der.cfrc_ext[1]);
    }

    /// A violated joint limit pushes the joint out with real velocity, as MuJoCo's reference
    /// acceleration -B v - K r does (K r / B = 26 r /s for solref (0.02, 1)), not with a
    /// position-only correction: Ant in the air from rest with every ankle at 0, 0.52 rad below
    /// its limit. Measured 2026-12-18 after 3 timesteps: rapier 9.8 rad/s without the
    /// stabilization pass, under 0.01 rad/s with it; the MuJoCo engine 9.6 (printed alongside).
    #[test]
    fn violated_limits_push_with_real_velocity() {
        let mut m = robot("ant");
        m.opt.gravity = Vector3::zeros();
        let mut qpos = m.qpos0.clone();
        qpos[2] += 5.0;
        let j = m.joints.iter().find(|j| j.name == "ankle_1").expect("ankle_1");
        assert!(qpos[j.qpos_adr] < j.range[0] - 0.5);
        let mut r = engine(&m);
        r.set_state(&m, &qpos, &vec![0.0; m.nv]);
        let mut d = crate::Data::new(&m);
        crate::set_state(&m, &mut d, &qpos, &vec![0.0; m.nv]).expect("state");
        let (mut q, mut v) = (qpos.clone(), vec![0.0; m.nv]);
        for _ in 0..3 {
            r.step(&m, &vec![0.0; m.nu()]);
            crate::step(&m, &mut d);
        }
        r.state(&m, &mut q, &mut v);
        let (ours, mujoco) = (v[j.dof_adr], d.qvel[j.dof_adr]);
        eprintln!("ankle_1 after 3 timesteps: rapier {ours:.3} rad/s, MuJoCo engine {mujoco:.3} rad/s");
        assert!(ours > 5.0, "rapier's ankle leaves its violated limit at {ours} rad/s");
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
