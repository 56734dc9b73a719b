//! The compiled model: what MuJoCo calls `mjModel`, built from a URDF and its sidecar by
//! [`crate::compile`].
//!
//! The kinematic tree is the URDF's link tree. Links that are only joint frames (no mass, no
//! geometry, written by `tools/mjcf_to_urdf.py` for bodies with several joints or with a joint
//! anchor off the body origin) take part in the kinematics but are not MuJoCo bodies; every other
//! link is one MuJoCo body with the link's name. Joint coordinates follow MuJoCo: `qpos` includes
//! the joint's `ref` (URDF positions are displacements from it), joints are in MuJoCo's order.

use nalgebra::{Isometry3, Matrix3, Vector3};

/// Sentinel for "no index".
pub const NONE: usize = usize::MAX;

/// How MuJoCo integrates a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrator {
    /// Semi-implicit Euler with implicit joint damping.
    Euler,
    /// Classic 4th-order Runge-Kutta over qpos/qvel, every stage a full forward pass.
    Rk4,
}

/// The constraint solver MuJoCo's model names. Newton and CG converge to the minimiser of the
/// convex problem, which `solver.rs` finds exactly; PGS stops short of it where its warm start and
/// sweeps put it, so `pgs.rs` takes MuJoCo's path (Humanoid's file asks for PGS).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solver {
    Newton,
    Pgs,
    Cg,
}

/// Physics options (MuJoCo's `mjOption` subset these models use).
#[derive(Debug, Clone)]
pub struct Options {
    pub timestep: f64,
    pub integrator: Integrator,
    pub gravity: Vector3<f64>,
    pub density: f64,
    pub viscosity: f64,
    pub wind: Vector3<f64>,
    pub impratio: f64,
    pub iterations: usize,
    pub tolerance: f64,
    pub solver: Solver,
}

/// How the rapier engine steps this model unless the env's keywords say otherwise (the sidecar's
/// `[rapier]` table); `None`: the integrator's default (`sim::rapier::default_substeps`).
#[derive(Debug, Clone, Copy, Default)]
pub struct RapierDefaults {
    pub substeps: Option<usize>,
    pub iterations: Option<usize>,
    pub positions: Option<crate::rapier::Positions>,
    pub stepping: Option<crate::rapier::Stepping>,
}

/// Joint kinds, as MuJoCo's `mjtJoint` (ball is not used by these robots).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// 7 qpos (x y z qw qx qy qz), 6 qvel (world linear velocity of the body origin, body-frame angular velocity).
    Free,
    /// Rotation about `axis` through the link origin.
    Hinge,
    /// Translation along `axis`.
    Slide,
}

impl JointKind {
    pub fn name(self) -> &'static str {
        match self {
            JointKind::Free => "free",
            JointKind::Hinge => "hinge",
            JointKind::Slide => "slide",
        }
    }
}

/// A joint: moves its link relative to the parent link's frame composed with `origin`.
#[derive(Debug, Clone)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Axis in the joint (= child link) frame, unit length.
    pub axis: Vector3<f64>,
    pub link: usize,
    pub qpos_adr: usize,
    pub dof_adr: usize,
    /// MuJoCo's `qpos0` for hinge and slide: the qpos at which the URDF pose holds.
    pub qpos_ref: f64,
    pub limited: bool,
    pub range: [f64; 2],
    pub stiffness: f64,
    pub springref: f64,
    pub margin: f64,
    pub solref_limit: [f64; 2],
    pub solimp_limit: [f64; 5],
}

/// A link of the kinematic tree.
#[derive(Debug, Clone)]
pub struct Link {
    pub name: String,
    pub parent: usize,
    /// Pose of this link's frame in the parent's frame when its joint is at zero displacement.
    pub origin: Isometry3<f64>,
    /// The joint moving this link (NONE for fixed).
    pub joint: usize,
    pub mass: f64,
    /// Centre of mass in the link frame.
    pub com: Vector3<f64>,
    /// Rotational inertia about the com, link axes.
    pub inertia: Matrix3<f64>,
    /// The MuJoCo body this link is (NONE for frame-only links).
    pub body: usize,
    /// Last dof at or above this link in the tree (NONE if the path to the world has none).
    pub last_dof: usize,
}

/// A MuJoCo body (index 0 is the world).
#[derive(Debug, Clone)]
pub struct Body {
    pub name: String,
    pub link: usize,
    pub parent: usize,
    /// MuJoCo's `body_rootid`: the ancestor that is a child of the world.
    pub root: usize,
    pub mass: f64,
    /// Principal moments of inertia (MuJoCo's `body_inertia`).
    pub principal_inertia: Vector3<f64>,
    /// MuJoCo's `body_invweight0` [translational, rotational], computed at qpos0.
    pub invweight0: [f64; 2],
}

/// A motor actuator.
#[derive(Debug, Clone)]
pub struct Actuator {
    pub name: String,
    pub joint: usize,
    pub dof: usize,
    pub gear: f64,
    pub ctrllimited: bool,
    pub ctrlrange: [f64; 2],
}

/// Collision shapes (MuJoCo geom types these robots use).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Plane,
    Sphere {
        radius: f64,
    },
    /// Along the geom's z axis; `half_length` of the cylindrical part.
    Capsule {
        radius: f64,
        half_length: f64,
    },
    Box {
        half: [f64; 3],
    },
}

/// A collision geom fixed to a link.
#[derive(Debug, Clone)]
pub struct Geom {
    pub name: String,
    pub link: usize,
    pub body: usize,
    pub shape: Shape,
    /// Pose in the link frame.
    pub local: Isometry3<f64>,
    pub friction: [f64; 3],
    pub condim: usize,
    pub margin: f64,
    pub gap: f64,
    pub solref: [f64; 2],
    pub solimp: [f64; 5],
    pub solmix: f64,
    pub priority: i32,
    pub contype: u32,
    pub conaffinity: u32,
    /// Bounding-sphere radius about the geom's centre (infinite for planes).
    pub rbound: f64,
}

/// Contact parameters of a geom pair, mixed as MuJoCo mixes them.
#[derive(Debug, Clone)]
pub struct GeomPair {
    pub g1: usize,
    pub g2: usize,
    pub condim: usize,
    pub friction: [f64; 5],
    pub margin: f64,
    pub gap: f64,
    pub solref: [f64; 2],
    pub solimp: [f64; 5],
}

/// The compiled model.
#[derive(Debug, Clone)]
pub struct Model {
    pub name: String,
    pub opt: Options,
    pub rapier: RapierDefaults,
    /// The env's default number of physics steps per env step.
    pub frame_skip: usize,
    pub links: Vec<Link>,
    pub bodies: Vec<Body>,
    pub joints: Vec<Joint>,
    pub actuators: Vec<Actuator>,
    pub geoms: Vec<Geom>,
    pub pairs: Vec<GeomPair>,
    pub nq: usize,
    pub nv: usize,
    pub dof_joint: Vec<usize>,
    pub dof_link: Vec<usize>,
    /// Previous dof on the path to the world (NONE at the top).
    pub dof_parent: Vec<usize>,
    pub dof_armature: Vec<f64>,
    pub dof_damping: Vec<f64>,
    pub dof_invweight0: Vec<f64>,
    /// MuJoCo's `qpos0`.
    pub qpos0: Vec<f64>,
}

impl Model {
    pub fn body_id(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }
    pub fn joint_id(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
    pub fn nu(&self) -> usize {
        self.actuators.len()
    }
    /// The env's control timestep: timestep * frame_skip.
    pub fn dt(&self) -> f64 {
        self.opt.timestep * self.frame_skip as f64
    }
}
