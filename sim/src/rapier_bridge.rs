//! The robot as one rapier3d multibody (reduced coordinates): a rigid body per URDF link with the
//! link's mass properties, a multibody joint per URDF joint (revolute, prismatic, fixed, or a free
//! root), and the collision geoms as colliders. Rapier's own defaults that MuJoCo lacks are
//! switched off (the default multibody damping on free angular DoFs).
//!
//! The MuJoCo-semantics pipeline ([`crate::forward`], [`crate::step`]) integrates with RK4/Euler
//! and MuJoCo's soft constraints, which rapier's solver does not offer; this module provides the
//! rapier scene of the same robot and its forward kinematics, and the tests check that both agree.

use crate::model::{JointKind, Model, Shape, NONE};
use crate::Data;
use rapier3d_f64::prelude::*;

/// A robot built as a rapier scene with a single multibody.
pub struct RapierRobot {
    pub bodies: RigidBodySet,
    pub colliders: ColliderSet,
    pub multibodies: MultibodyJointSet,
    pub impulse_joints: ImpulseJointSet,
    /// Rigid body of each link (link 0, the world, is a fixed body).
    pub link_body: Vec<RigidBodyHandle>,
    /// Multibody joint of each link (None for the world).
    pub link_joint: Vec<Option<MultibodyJointHandle>>,
}
