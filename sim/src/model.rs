//! The compiled model: what MuJoCo calls `mjModel`, built from a URDF and its sidecar.
//!
//! The kinematic tree is the URDF's link tree. Links that are only joint frames (no mass, no
//! geometry, written by `tools/mjcf_to_urdf.py` for bodies with several joints or with a joint
//! anchor off the body origin) take part in the kinematics but are not MuJoCo bodies; every other
//! link is one MuJoCo body with the link's name. Joint coordinates follow MuJoCo: `qpos` includes
//! the joint's `ref` (URDF positions are displacements from it), joints are in MuJoCo's order.

use crate::sidecar::{GeomSpec, Sidecar};
use crate::SimError;
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::Path;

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

/// The constraint solver MuJoCo's model names. Ours solves the same convex problem to
/// convergence whichever it is (`constraint.rs`); the choice is kept because MuJoCo's solvers stop
/// at different points (PGS after its iterations, Newton at its tolerance), which is where the
/// remaining differences from MuJoCo come from, and `rl describe` reports it.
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

fn iso(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

impl Model {
    /// Load `<dir>/<robot>.urdf` with its sidecar `<dir>/<robot>.toml`.
    pub fn from_urdf_file(urdf_path: impl AsRef<Path>) -> Result<Self, SimError> {
        let urdf_path = urdf_path.as_ref();
        let urdf_text =
            std::fs::read_to_string(urdf_path).map_err(|e| SimError::Io(format!("{}: {e}", urdf_path.display())))?;
        let side_path = urdf_path.with_extension("toml");
        let side_text =
            std::fs::read_to_string(&side_path).map_err(|e| SimError::Io(format!("{}: {e}", side_path.display())))?;
        Self::from_urdf_str(&urdf_text, &side_text, &urdf_path.display().to_string())
    }

    /// Build from URDF text and sidecar text; `origin` names the source in error messages.
    pub fn from_urdf_str(urdf_text: &str, sidecar_text: &str, origin: &str) -> Result<Self, SimError> {
        let robot = urdf_rs::read_from_string(urdf_text).map_err(|e| SimError::Urdf(format!("{origin}: {e}")))?;
        let side: Sidecar =
            toml::from_str(sidecar_text).map_err(|e| SimError::Sidecar(format!("{origin} sidecar: {e}")))?;
        build(robot, side, origin)
    }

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

fn build(robot: urdf_rs::Robot, side: Sidecar, origin: &str) -> Result<Model, SimError> {
    let err = |m: String| SimError::Urdf(format!("{origin}: {m}"));
    let opt = Options {
        timestep: side.option.timestep,
        integrator: match side.option.integrator.as_str() {
            "rk4" => Integrator::Rk4,
            "euler" => Integrator::Euler,
            other => {
                return Err(SimError::Sidecar(format!(
                    "{origin}: option.integrator '{other}' not supported (rk4, euler)"
                )))
            }
        },
        gravity: Vector3::from(side.option.gravity),
        density: side.option.density,
        viscosity: side.option.viscosity,
        wind: Vector3::from(side.option.wind),
        impratio: side.option.impratio,
        iterations: side.option.iterations,
        tolerance: side.option.tolerance,
        solver: match side.option.solver.to_ascii_lowercase().as_str() {
            "newton" => Solver::Newton,
            "pgs" => Solver::Pgs,
            "cg" => Solver::Cg,
            other => {
                return Err(SimError::Sidecar(format!(
                    "{origin}: option.solver '{other}' is not one of MuJoCo's (newton, pgs, cg)"
                )))
            }
        },
    };
    if side.option.cone != "pyramidal" {
        return Err(SimError::Sidecar(format!("{origin}: only pyramidal friction cones are supported")));
    }
    if !(opt.timestep > 0.0) || side.option.frame_skip == 0 {
        return Err(SimError::Sidecar(format!("{origin}: option.timestep and frame_skip must be positive")));
    }

    // Link tree: world first, then links in the order their joints appear (parents before children).
    let link_index: HashMap<&str, usize> = robot.links.iter().enumerate().map(|(i, l)| (l.name.as_str(), i)).collect();
    let mut parent_joint: Vec<Option<usize>> = vec![None; robot.links.len()];
    for (ji, j) in robot.joints.iter().enumerate() {
        let c = *link_index
            .get(j.child.link.as_str())
            .ok_or_else(|| err(format!("joint '{}': unknown child link '{}'", j.name, j.child.link)))?;
        if !link_index.contains_key(j.parent.link.as_str()) {
            return Err(err(format!("joint '{}': unknown parent link '{}'", j.name, j.parent.link)));
        }
        if parent_joint[c].is_some() {
            return Err(err(format!("link '{}' has two parent joints", j.child.link)));
        }
        parent_joint[c] = Some(ji);
    }
    let roots: Vec<usize> = (0..robot.links.len()).filter(|&i| parent_joint[i].is_none()).collect();
    if roots.len() != 1 || robot.links[roots[0]].name != "world" {
        return Err(err("the tree must have exactly one root link, named 'world'".into()));
    }
    // Depth-first order following joint order (MuJoCo's body order).
    let mut order = vec![roots[0]];
    let mut stack = vec![roots[0]];
    let mut children: Vec<Vec<usize>> = vec![vec![]; robot.links.len()];
    for j in &robot.joints {
        children[link_index[j.parent.link.as_str()]].push(link_index[j.child.link.as_str()]);
    }
    let mut seen = vec![false; robot.links.len()];
    seen[roots[0]] = true;
    order.clear();
    while let Some(l) = stack.pop() {
        order.push(l);
        for &c in children[l].iter().rev() {
            if seen[c] {
                return Err(err("cycle in the link tree".into()));
            }
            seen[c] = true;
            stack.push(c);
        }
    }
    let new_index: HashMap<usize, usize> = order.iter().enumerate().map(|(n, &o)| (o, n)).collect();

    let joint_spec: HashMap<&str, usize> = side.joint.iter().enumerate().map(|(i, j)| (j.name.as_str(), i)).collect();
    let mut links = Vec::new();
    let mut joints: Vec<Joint> = Vec::new();
    let mut bodies = vec![Body {
        name: "world".into(),
        link: 0,
        parent: 0,
        root: 0,
        mass: 0.0,
        principal_inertia: Vector3::zeros(),
        invweight0: [0.0; 2],
    }];
    let mut geoms = Vec::new();
    let mut nq = 0;
    let mut nv = 0;
    let mut qpos0 = Vec::new();
    let mut dof_joint = Vec::new();
    let mut dof_link = Vec::new();
    let mut dof_armature = Vec::new();
    let mut dof_damping = Vec::new();
    let geom_specs: HashMap<&str, &GeomSpec> = side.geom.iter().map(|g| (g.name.as_str(), g)).collect();
    for (n, &o) in order.iter().enumerate() {
        let ul = &robot.links[o];
        let (parent, origin_pose, joint) = match parent_joint[o] {
            None => (NONE, Isometry3::identity(), NONE),
            Some(ji) => {
                let uj = &robot.joints[ji];
                let parent = new_index[&link_index[uj.parent.link.as_str()]];
                let pose = iso(*uj.origin.xyz, *uj.origin.rpy);
                let kind = match uj.joint_type {
                    urdf_rs::JointType::Fixed => None,
                    urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Some(JointKind::Hinge),
                    urdf_rs::JointType::Prismatic => Some(JointKind::Slide),
                    urdf_rs::JointType::Floating => Some(JointKind::Free),
                    ref t => return Err(err(format!("joint '{}': type {t:?} not supported", uj.name))),
                };
                let joint = match kind {
                    None => NONE,
                    Some(kind) => {
                        let si = *joint_spec.get(uj.name.as_str()).ok_or_else(|| {
                            SimError::Sidecar(format!(
                                "{origin}: joint '{}' missing from the sidecar's [[joint]] list",
                                uj.name
                            ))
                        })?;
                        let s = &side.joint[si];
                        if si != joints.len() {
                            return Err(SimError::Sidecar(format!(
                                "{origin}: sidecar joint '{}' is at position {si} but the URDF tree puts it at {}",
                                s.name,
                                joints.len()
                            )));
                        }
                        if s.kind != kind.name() {
                            return Err(SimError::Sidecar(format!(
                                "{origin}: joint '{}' is {} in the URDF, {} in the sidecar",
                                s.name,
                                kind.name(),
                                s.kind
                            )));
                        }
                        if kind == JointKind::Free && parent != 0 {
                            return Err(err(format!("free joint '{}' must have the world as parent", uj.name)));
                        }
                        let axis = Vector3::from(*uj.axis.xyz);
                        let axis = if kind == JointKind::Free {
                            Vector3::z()
                        } else {
                            axis.try_normalize(1e-12).ok_or_else(|| err(format!("joint '{}': zero axis", uj.name)))?
                        };
                        let (nqj, nvj) = if kind == JointKind::Free { (7, 6) } else { (1, 1) };
                        if kind == JointKind::Free {
                            let q = pose.rotation.quaternion();
                            qpos0.extend_from_slice(&[
                                pose.translation.x,
                                pose.translation.y,
                                pose.translation.z,
                                q.w,
                                q.i,
                                q.j,
                                q.k,
                            ]);
                        } else {
                            qpos0.push(s.r#ref);
                        }
                        joints.push(Joint {
                            name: s.name.clone(),
                            kind,
                            axis,
                            link: n,
                            qpos_adr: nq,
                            dof_adr: nv,
                            qpos_ref: s.r#ref,
                            limited: s.limited,
                            range: s.range,
                            stiffness: s.stiffness,
                            springref: s.springref,
                            margin: s.margin,
                            solref_limit: s.solref_limit,
                            solimp_limit: s.solimp_limit,
                        });
                        for _ in 0..nvj {
                            dof_joint.push(joints.len() - 1);
                            dof_link.push(n);
                            dof_armature.push(s.armature);
                            dof_damping.push(s.damping);
                        }
                        nq += nqj;
                        nv += nvj;
                        joints.len() - 1
                    }
                };
                (parent, pose, joint)
            }
        };
        let i = &ul.inertial;
        let mass = i.mass.value;
        let frame_only = n != 0 && mass == 0.0 && ul.collision.is_empty() && ul.visual.is_empty();
        let irot = UnitQuaternion::from_euler_angles(i.origin.rpy[0], i.origin.rpy[1], i.origin.rpy[2]);
        let it = &i.inertia;
        let ilocal = Matrix3::new(it.ixx, it.ixy, it.ixz, it.ixy, it.iyy, it.iyz, it.ixz, it.iyz, it.izz);
        let r = irot.to_rotation_matrix();
        let inertia = r.matrix() * ilocal * r.matrix().transpose();
        let body = if n == 0 {
            0
        } else if frame_only {
            NONE
        } else {
            // The generator writes principal moments (off-diagonals zero); otherwise diagonalise.
            let eig = if it.ixy == 0.0 && it.ixz == 0.0 && it.iyz == 0.0 {
                vec![it.ixx, it.iyy, it.izz]
            } else {
                ilocal.symmetric_eigenvalues().as_slice().to_vec()
            };
            bodies.push(Body {
                name: ul.name.clone(),
                link: n,
                parent: NONE,
                root: NONE,
                mass,
                principal_inertia: Vector3::new(eig[0], eig[1], eig[2]),
                invweight0: [0.0; 2],
            });
            bodies.len() - 1
        };
        for c in &ul.collision {
            let name = c.name.clone().ok_or_else(|| {
                err(format!("link '{}': every <collision> needs a name (the MuJoCo geom name)", ul.name))
            })?;
            let spec = geom_specs.get(name.as_str()).ok_or_else(|| {
                SimError::Sidecar(format!("{origin}: geom '{name}' missing from the sidecar's [[geom]] list"))
            })?;
            let shape = match &c.geometry {
                urdf_rs::Geometry::Capsule { radius, length } => {
                    Shape::Capsule { radius: *radius, half_length: length / 2.0 }
                }
                urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
                urdf_rs::Geometry::Box { size } => Shape::Box { half: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0] },
                g => return Err(err(format!("geom '{name}': geometry {g:?} not supported"))),
            };
            geoms.push(geom_from_spec(spec, n, body, shape, iso(*c.origin.xyz, *c.origin.rpy)));
        }
        links.push(Link {
            name: ul.name.clone(),
            parent,
            origin: origin_pose,
            joint,
            mass,
            com: Vector3::from(*i.origin.xyz),
            inertia,
            body,
            last_dof: NONE,
        });
    }
    if joints.len() != side.joint.len() {
        return Err(SimError::Sidecar(format!(
            "{origin}: the sidecar lists {} joints, the URDF has {}",
            side.joint.len(),
            joints.len()
        )));
    }
    for g in &side.ground {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(g.quat[0], g.quat[1], g.quat[2], g.quat[3]));
        let local = Isometry3::from_parts(Translation3::from(Vector3::from(g.pos)), q);
        geoms.push(geom_from_spec(g, 0, 0, Shape::Plane, local));
    }
    // Frame-only links belong to the body of their single descendant body link.
    for n in (1..links.len()).rev() {
        if links[n].body == NONE {
            let child = (n + 1..links.len()).find(|&c| links[c].parent == n);
            match child {
                Some(c) if links[c].body != NONE => links[n].body = links[c].body,
                _ => return Err(err(format!("frame-only link '{}' must have a child", links[n].name))),
            }
        }
    }
    for b in 1..bodies.len() {
        let mut l = links[bodies[b].link].parent;
        while l != 0 && links[l].body == b {
            l = links[l].parent;
        }
        bodies[b].parent = if l == 0 { 0 } else { links[l].body };
        let mut root = b;
        while bodies[root].parent != 0 {
            root = bodies[root].parent;
        }
        bodies[b].root = root;
    }
    // Dof tree.
    let mut dof_parent = vec![NONE; nv];
    for n in 1..links.len() {
        let above = links[links[n].parent].last_dof;
        links[n].last_dof = above;
        if links[n].joint != NONE {
            let j = &joints[links[n].joint];
            let nvj = if j.kind == JointKind::Free { 6 } else { 1 };
            for k in 0..nvj {
                dof_parent[j.dof_adr + k] = if k == 0 { above } else { j.dof_adr + k - 1 };
            }
            links[n].last_dof = j.dof_adr + nvj - 1;
        }
    }
    let joint_by_name: HashMap<&str, usize> = joints.iter().enumerate().map(|(i, j)| (j.name.as_str(), i)).collect();
    let mut actuators = Vec::new();
    for a in &side.actuator {
        let j = *joint_by_name.get(a.joint.as_str()).ok_or_else(|| {
            SimError::Sidecar(format!("{origin}: actuator '{}' names unknown joint '{}'", a.name, a.joint))
        })?;
        if joints[j].kind == JointKind::Free {
            return Err(SimError::Sidecar(format!("{origin}: actuator '{}' on a free joint", a.name)));
        }
        actuators.push(Actuator {
            name: a.name.clone(),
            joint: j,
            dof: joints[j].dof_adr,
            gear: a.gear,
            ctrllimited: a.ctrllimited,
            ctrlrange: a.ctrlrange,
        });
    }
    let mut model = Model {
        name: robot.name.clone(),
        opt,
        frame_skip: side.option.frame_skip,
        links,
        bodies,
        joints,
        actuators,
        geoms,
        pairs: Vec::new(),
        nq,
        nv,
        dof_joint,
        dof_link,
        dof_parent,
        dof_armature,
        dof_damping,
        dof_invweight0: vec![0.0; nv],
        qpos0,
    };
    model.pairs = crate::collision::candidate_pairs(&model);
    crate::setconst::set_invweights(&mut model);
    Ok(model)
}

fn geom_from_spec(s: &GeomSpec, link: usize, body: usize, shape: Shape, local: Isometry3<f64>) -> Geom {
    Geom {
        name: s.name.clone(),
        link,
        body,
        shape,
        local,
        friction: s.friction,
        condim: s.condim,
        margin: s.margin,
        gap: s.gap,
        solref: s.solref,
        solimp: s.solimp,
        solmix: s.solmix,
        priority: s.priority,
        contype: s.contype,
        conaffinity: s.conaffinity,
        rbound: crate::collision::bound_radius(&shape),
    }
}
