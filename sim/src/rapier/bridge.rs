//! The robot as one rapier3d multibody (reduced coordinates): a rigid body per URDF link with the
//! link's mass properties, a multibody joint per URDF joint (revolute, prismatic, fixed, or a free
//! root), and the collision geoms as colliders. Rapier's own defaults that MuJoCo lacks are
//! switched off: the default multibody damping (0.1 on every free angular DoF) is overwritten with
//! MuJoCo's `dof_damping`, armature is MuJoCo's `dof_armature`, and colliders have zero density so
//! the bodies' mass properties are exactly the links' inertials.
//!
//! The MuJoCo-semantics pipeline ([`crate::mujoco::forward()`], [`crate::mujoco::step()`]) integrates with RK4/Euler
//! and MuJoCo's soft constraints, which rapier's solver does not offer; this module provides the
//! rapier scene of the same robot and its forward kinematics, and the tests check that both agree.
//! Contact filtering (MuJoCo's contype/conaffinity and parent-child exclusion, [`Model::pairs`])
//! is not mirrored in this scene; [`crate::rapier`] adds it where it steps the scene.
//!
//! Coordinate conventions (rapier vs MuJoCo):
//! * A rapier revolute/prismatic joint moves about/along the local X axis of its joint frames. Both
//!   frames get the same rotation `R_a` taking X to `joint.axis` (rapier's
//!   `GenericJoint::complete_ang_frame`), the parent frame is `link.origin * R_a` and the child
//!   frame `R_a`, so the link pose relative to its parent is `origin * R_a * Rx(q) * R_a⁻¹ =
//!   origin * R(axis, q)` (hinge) or `origin * T(axis q)` (slide): rapier's joint coordinate is
//!   MuJoCo's `qpos - qpos_ref` with the same sign, no other mapping.
//! * A free joint is the multibody's dynamic root (rapier's free root joint, its coordinates are
//!   the root body's world pose); [`RapierRobot::set_qpos`] writes the pose from `qpos[0..3]` and
//!   the w,x,y,z quaternion `qpos[3..7]` into the root rigid body and lets forward kinematics read
//!   it. Rapier orders the free root's DoFs as 3 linear then 3 angular like MuJoCo.
//! * A free root's rapier body frame sits at the link's centre of mass ([`RapierRobot::frame_shift`]),
//!   not at MuJoCo's body frame: rapier's free root integrates its translation coordinates with
//!   the linear velocity its dynamics treat as the centre of mass's (the root has no lever arm
//!   `shift23`), so a root whose centre of mass is off its frame (Humanoid's torso) would drift
//!   by omega x c dt every step. With the frame at the centre of mass both agree; the rapier engine
//!   converts MuJoCo's free-joint velocity (origin's, world axes; angular in local axes) to it.
//! * Rapier orders DoFs by its own link order (`MultibodyLink::assembly_id`); [`RapierRobot::dof`]
//!   maps each MuJoCo dof to its index in the multibody's generalized vectors.

use crate::model::{JointKind, Model, Shape, NONE};
use crate::Data;
use nalgebra::{Isometry3, Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use rapier3d_f64::prelude::*;

/// Mass given to frame-only links (no inertial in the URDF) so that rapier accepts them as dynamic
/// multibody links; with the matching tiny inertia they do not change the robot's dynamics.
pub const FRAME_LINK_MASS: f64 = 1e-9;
/// Principal moments given to frame-only links.
pub const FRAME_LINK_INERTIA: f64 = 1e-12;

/// A robot built as a rapier scene with a single multibody.
#[derive(Clone)]
pub struct RapierRobot {
    pub bodies: RigidBodySet,
    pub colliders: ColliderSet,
    pub multibodies: MultibodyJointSet,
    pub impulse_joints: ImpulseJointSet,
    /// Rigid body of each link (link 0, the world, is a fixed body).
    pub link_body: Vec<RigidBodyHandle>,
    /// Multibody joint of each link (None for the world and for a free root, which has no parent
    /// joint: it is the multibody's dynamic root).
    pub link_joint: Vec<Option<MultibodyJointHandle>>,
    /// The multibody holding the robot's links (None only for a robot that is one free body
    /// without children, which rapier keeps as a plain rigid body).
    pub multibody: Option<MultibodyIndex>,
    /// Index of each MuJoCo dof in the multibody's generalized coordinates (`NONE` for the dofs of
    /// a childless free body, which has no multibody).
    pub dof: Vec<usize>,
    /// Where each link's rapier body frame sits in MuJoCo's link frame: the centre of mass for a
    /// free root, zero for every other link (see the module doc).
    pub frame_shift: Vec<Vector3<f64>>,
}

fn to_pose(iso: &Isometry3<f64>) -> Pose {
    Pose::from(*iso)
}

fn to_vec(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

/// Rapier mass properties of a link: mass, com and the principal moments and frame of the
/// rotational inertia (eigen-decomposition of `link.inertia`, a proper rotation).
fn link_mass_properties(mass: f64, com: &Vector3<f64>, inertia: &Matrix3<f64>) -> MassProperties {
    if mass <= 0.0 {
        return MassProperties::with_principal_inertia_frame(
            to_vec(com),
            FRAME_LINK_MASS,
            Vector::splat(FRAME_LINK_INERTIA),
            Rotation::IDENTITY,
        );
    }
    let off_diag = inertia[(0, 1)].abs() + inertia[(0, 2)].abs() + inertia[(1, 2)].abs();
    let (moments, frame) = if off_diag == 0.0 {
        (Vector3::new(inertia[(0, 0)], inertia[(1, 1)], inertia[(2, 2)]), UnitQuaternion::identity())
    } else {
        let eig = inertia.symmetric_eigen();
        let mut v = eig.eigenvectors;
        if v.determinant() < 0.0 {
            v.set_column(2, &(-v.column(2)));
        }
        (eig.eigenvalues, UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(v)))
    };
    MassProperties::with_principal_inertia_frame(to_vec(com), mass, to_vec(&moments), Rotation::from(frame))
}

impl RapierRobot {
    /// Build the rapier scene of `model`, posed at `model.qpos0`.
    pub fn build(model: &Model) -> RapierRobot {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut multibodies = MultibodyJointSet::new();
        let impulse_joints = ImpulseJointSet::new();
        let nl = model.links.len();

        let frame_shift: Vec<Vector3<f64>> = model
            .links
            .iter()
            .map(|l| {
                let free = l.joint != NONE && model.joints[l.joint].kind == JointKind::Free;
                if free && l.mass > 0.0 {
                    l.com
                } else {
                    Vector3::zeros()
                }
            })
            .collect();
        let shift = |n: usize| Isometry3::from_parts(Translation3::from(frame_shift[n]), UnitQuaternion::identity());

        // Rigid bodies at the reference pose (the multibody's forward kinematics re-poses them).
        let mut world_pose = vec![Isometry3::identity(); nl];
        let mut link_body = Vec::with_capacity(nl);
        for (n, l) in model.links.iter().enumerate() {
            let rb = if n == 0 {
                RigidBodyBuilder::fixed().build()
            } else {
                world_pose[n] = world_pose[l.parent] * l.origin;
                RigidBodyBuilder::dynamic()
                    .pose(to_pose(&(world_pose[n] * shift(n))))
                    .additional_mass_properties(link_mass_properties(l.mass, &(l.com - frame_shift[n]), &l.inertia))
                    .linear_damping(0.0)
                    .angular_damping(0.0)
                    // A sleeping link would be a fixed body to contacts, and writing multibody
                    // velocities wakes nothing.
                    .can_sleep(false)
                    .build()
            };
            link_body.push(bodies.insert(rb));
        }

        // One multibody joint per non-world link except a free root.
        let mut link_joint = vec![None; nl];
        for n in 1..nl {
            let l = &model.links[n];
            let origin = to_pose(&(shift(l.parent).inverse() * l.origin));
            let data = if l.joint == NONE {
                GenericJointBuilder::new(JointAxesMask::LOCKED_FIXED_AXES).local_frame1(origin).build()
            } else {
                let j = &model.joints[l.joint];
                let (locked, axis) = match j.kind {
                    JointKind::Free => continue,
                    JointKind::Hinge => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX),
                    JointKind::Slide => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
                };
                let ra = GenericJoint::complete_ang_frame(to_vec(&j.axis));
                let mut b = GenericJointBuilder::new(locked)
                    .local_frame1(origin * Pose::from_rotation(ra))
                    .local_frame2(Pose::from_rotation(ra));
                if j.limited {
                    b = b.limits(axis, [j.range[0] - j.qpos_ref, j.range[1] - j.qpos_ref]);
                }
                b.build()
            };
            let h = multibodies
                .insert(link_body[l.parent], link_body[n], data, true)
                .unwrap_or_else(|| panic!("rapier refused the multibody joint of link '{}'", l.name));
            link_joint[n] = Some(h);
        }

        // Colliders (zero density: the mass properties are the links' own).
        for g in &model.geoms {
            let builder = match g.shape {
                Shape::Plane => ColliderBuilder::halfspace(nalgebra::Unit::new_unchecked(Vector::Z)),
                Shape::Sphere { radius } => ColliderBuilder::ball(radius),
                Shape::Capsule { radius, half_length } => ColliderBuilder::capsule_z(half_length, radius),
                Shape::Box { half } => ColliderBuilder::cuboid(half[0], half[1], half[2]),
            };
            let c = builder
                .position(to_pose(&(shift(g.link).inverse() * g.local)))
                .density(0.0)
                .friction(g.friction[0])
                .build();
            colliders.insert_with_parent(c, link_body[g.link], &mut bodies);
        }

        // Rapier computes a body's mass properties (collider masses + the additional ones) only in
        // the pipeline's step; do it now so they hold from the start (forward kinematics uses the com).
        for &b in &link_body {
            bodies[b].recompute_mass_properties_from_colliders(&colliders);
        }

        // The multibody: the one holding any non-world link.
        let multibody = (1..nl).find_map(|n| multibodies.rigid_body_link(link_body[n]).map(|l| l.multibody));
        let mut robot = RapierRobot {
            bodies,
            colliders,
            multibodies,
            impulse_joints,
            link_body,
            link_joint,
            multibody,
            dof: vec![NONE; model.nv],
            frame_shift,
        };
        // Settle the root type (rapier creates roots as free and fixes them in forward kinematics)
        // before reading DoF indices, then pose at qpos0.
        robot.set_qpos(model, &model.qpos0);

        // MuJoCo dof -> rapier generalized-coordinate index.
        for j in &model.joints {
            let nvj = if j.kind == JointKind::Free { 6 } else { 1 };
            let body = robot.link_body[j.link];
            if let Some(id) = robot.multibodies.rigid_body_link(body) {
                let mb = &robot.multibodies[id.multibody];
                let link = mb.link(id.id).expect("multibody link");
                assert_eq!(link.joint().ndofs(), nvj, "joint '{}': rapier DoF count", j.name);
                for k in 0..nvj {
                    robot.dof[j.dof_adr + k] = link.assembly_id() + k;
                }
            }
        }
        // Damping and armature: overwrite rapier's defaults with MuJoCo's values.
        let mbs: Vec<MultibodyIndex> = robot.multibody_indices();
        for mi in mbs {
            let mb = robot.multibodies.get_multibody_mut(mi).expect("multibody");
            mb.damping_mut().fill(0.0);
            mb.armature_mut().fill(0.0);
            for (k, &r) in robot.dof.iter().enumerate() {
                if r == NONE
                    || robot.multibodies.rigid_body_link(robot.link_body[model.dof_link[k]]).map(|l| l.multibody)
                        != Some(mi)
                {
                    continue;
                }
                let mb = robot.multibodies.get_multibody_mut(mi).expect("multibody");
                mb.damping_mut()[r] = model.dof_damping[k];
                mb.armature_mut()[r] = model.dof_armature[k];
            }
        }
        robot
    }

    /// All multibodies holding links of the robot (one for these robots), in link order.
    fn multibody_indices(&self) -> Vec<MultibodyIndex> {
        let mut out: Vec<MultibodyIndex> = Vec::new();
        for &b in &self.link_body {
            if let Some(l) = self.multibodies.rigid_body_link(b) {
                if !out.contains(&l.multibody) {
                    out.push(l.multibody);
                }
            }
        }
        out
    }

    /// The robot's multibody.
    pub fn multibody(&self) -> &Multibody {
        &self.multibodies[self.multibody.expect("the robot has no multibody")]
    }

    /// The robot's multibody, to change its settings (`None` for a lone free body, which rapier
    /// keeps as a plain rigid body).
    pub fn try_multibody_mut(&mut self) -> Option<&mut Multibody> {
        self.multibody.and_then(|i| self.multibodies.get_multibody_mut(i))
    }

    /// Write MuJoCo joint coordinates into the multibody and run rapier's forward kinematics, so
    /// that every link's rigid body has its pose for `qpos`.
    pub fn set_qpos(&mut self, model: &Model, qpos: &[f64]) {
        assert_eq!(qpos.len(), model.nq, "qpos size");
        for j in &model.joints {
            let a = j.qpos_adr;
            match j.kind {
                JointKind::Free => {
                    // The free root's coordinates are its rigid body's pose, read by the forward
                    // kinematics below (`read_root_pose_from_rigid_body`).
                    let q = UnitQuaternion::from_quaternion(Quaternion::new(
                        qpos[a + 3],
                        qpos[a + 4],
                        qpos[a + 5],
                        qpos[a + 6],
                    ));
                    let pose = Isometry3::from_parts(Translation3::new(qpos[a], qpos[a + 1], qpos[a + 2]), q)
                        * Translation3::from(self.frame_shift[j.link]);
                    self.bodies[self.link_body[j.link]].set_position(to_pose(&pose), false);
                }
                JointKind::Hinge | JointKind::Slide => {
                    // Rapier's coordinate: the angle about / displacement along the joint frame's
                    // X axis (= joint.axis), zero at the URDF pose, i.e. qpos - qpos_ref. It is
                    // only changed by displacements, so apply the difference to the current one.
                    let h = self.link_joint[j.link].expect("hinge/slide link has a multibody joint");
                    let (mb, id) = self.multibodies.get_mut(h).expect("multibody joint");
                    let joint = &mut mb.link_mut(id).expect("multibody link").joint;
                    let c = if j.kind == JointKind::Hinge { 3 } else { 0 };
                    let target = qpos[a] - j.qpos_ref;
                    let disp = target - joint.coords()[c];
                    joint.apply_displacement(&[disp]);
                }
            }
        }
        // The robot's links are one multibody (`multibody`); a set state runs every RK4 stage,
        // so it allocates nothing.
        if let Some(mi) = self.multibody {
            let mb = self.multibodies.get_multibody_mut(mi).expect("multibody");
            mb.forward_kinematics(&self.bodies, true);
            mb.update_rigid_bodies(&mut self.bodies, true);
        }
        self.sync_colliders();
    }

    /// Put every collider at its body's pose. rapier moves a body's colliders with it at the
    /// end of its own steps and when the body's position is set through the body, not when the
    /// multibody's kinematics writes a link's pose: without this, the next step's collision
    /// detection would see the colliders where the last step left them (an RK4 stage from
    /// another state met contacts 3 cm off).
    fn sync_colliders(&mut self) {
        for (_, c) in self.colliders.iter_mut() {
            if let Some(parent) = c.parent() {
                let pose = *self.bodies[parent].position() * *c.position_wrt_parent().expect("attached collider");
                c.set_position(pose);
            }
        }
    }

    /// World pose of `link`'s frame (MuJoCo's body frame: its rigid body's pose less the frame shift).
    pub fn link_pose(&self, link: usize) -> Isometry3<f64> {
        Isometry3::from(*self.bodies[self.link_body[link]].position()) * Translation3::from(-self.frame_shift[link])
    }

    /// Set the poses from a [`Data`]'s `qpos`.
    pub fn set_from_data(&mut self, model: &Model, d: &Data) {
        self.set_qpos(model, &d.qpos);
    }
}
