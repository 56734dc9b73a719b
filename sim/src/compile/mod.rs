//! The model compiler (MuJoCo's user_model / mj_compile, apart from the engine): a URDF and its
//! sidecar into a [`Model`]. URDF links in depth-first joint order become links; every link with
//! mass or geometry is a MuJoCo body; moving joints take the sidecar's parameters in its order;
//! then the geom pairs and the invweights that need the assembled tree.

pub mod pairs;

use crate::model::*;
use crate::sidecar::{GeomSpec, JointSpec, Sidecar};
use crate::SimError;
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::Path;

/// Load `<dir>/<robot>.urdf` with its sidecar `<dir>/<robot>.toml`.
pub fn urdf_file(urdf_path: impl AsRef<Path>) -> Result<Model, SimError> {
    let urdf_path = urdf_path.as_ref();
    // A model file is kilobytes; the bound keeps a path to a device or a runaway file from
    // being read without end.
    const MAX_BYTES: u64 = 64 << 20;
    let read = |path: &Path| {
        use std::io::Read;
        let io = |source| SimError::Io { path: path.display().to_string(), source };
        let mut text = String::new();
        std::fs::File::open(path).map_err(io)?.take(MAX_BYTES + 1).read_to_string(&mut text).map_err(io)?;
        if text.len() as u64 > MAX_BYTES {
            return Err(io(std::io::Error::other(format!("larger than {MAX_BYTES} bytes: not a model file"))));
        }
        Ok(text)
    };
    let urdf_text = read(urdf_path)?;
    let side_text = read(&urdf_path.with_extension("toml"))?;
    urdf_str(&urdf_text, &side_text, &urdf_path.display().to_string())
}

/// Compile URDF text and sidecar text; `origin` names the source in error messages.
pub fn urdf_str(urdf_text: &str, sidecar_text: &str, origin: &str) -> Result<Model, SimError> {
    let robot = urdf_rs::read_from_string(urdf_text).map_err(|e| SimError::Urdf(format!("{origin}: {e}")))?;
    let side: Sidecar =
        toml::from_str(sidecar_text).map_err(|e| SimError::Sidecar(format!("{origin} sidecar: {e}")))?;
    compile(robot, side, origin)
}

/// Compile `robot` with its sidecar `side`; `origin` names the source in error messages.
fn compile(robot: urdf_rs::Robot, side: Sidecar, origin: &str) -> Result<Model, SimError> {
    let at = Origin(origin);
    let opt = options(&side, at)?;
    let tree = Tree::of(&robot, at)?;
    let mut b = Builder::new(&side);
    for (n, &o) in tree.order.iter().enumerate() {
        let ul = &robot.links[o];
        let (parent, pose, joint) = match tree.parent_joint[o] {
            None => (NONE, Isometry3::identity(), NONE),
            Some(ji) => {
                let uj = &robot.joints[ji];
                let parent = tree.new_index[&tree.link_index[uj.parent.link.as_str()]];
                let pose = iso(*uj.origin.xyz, *uj.origin.rpy);
                let joint = match joint_kind(uj, at)? {
                    None => NONE,
                    Some(kind) => b.add_joint(uj, kind, parent, &pose, n, at)?,
                };
                (parent, pose, joint)
            }
        };
        let body = b.add_body(ul, n);
        b.add_geoms(ul, n, body, at)?;
        b.add_link(ul, parent, pose, joint, body);
    }
    if b.joints.len() != side.joint.len() {
        return Err(at.sidecar(format!(
            "the sidecar lists {} joints, the URDF has {}",
            side.joint.len(),
            b.joints.len()
        )));
    }
    b.add_ground(&side);
    b.assign_frame_links(at)?;
    b.link_bodies();
    let dof_parent = b.dof_tree();
    let actuators = actuators(&side, &b.joints, at)?;
    let nv = b.nv;
    let mut model = Model {
        name: robot.name.clone(),
        opt,
        rapier: rapier_defaults(&side, at)?,
        frame_skip: side.option.frame_skip,
        links: b.links,
        bodies: b.bodies,
        joints: b.joints,
        actuators,
        geoms: b.geoms,
        pairs: Vec::new(),
        nq: b.nq,
        nv,
        dof_joint: b.dof_joint,
        dof_link: b.dof_link,
        dof_parent,
        dof_armature: b.dof_armature,
        dof_damping: b.dof_damping,
        dof_invweight0: vec![0.0; nv],
        qpos0: b.qpos0,
    };
    model.pairs = pairs::candidate_pairs(&model);
    crate::setconst::set_invweights(&mut model);
    Ok(model)
}

/// The source's name, put in front of every error.
#[derive(Clone, Copy)]
struct Origin<'a>(&'a str);

impl Origin<'_> {
    fn urdf(self, msg: String) -> SimError {
        SimError::Urdf(format!("{}: {msg}", self.0))
    }
    fn sidecar(self, msg: String) -> SimError {
        SimError::Sidecar(format!("{}: {msg}", self.0))
    }
}

fn iso(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

/// The sidecar's `[option]` table, checked.
fn options(side: &Sidecar, at: Origin) -> Result<Options, SimError> {
    let o = &side.option;
    let integrator = match o.integrator.as_str() {
        "rk4" => Integrator::Rk4,
        "euler" => Integrator::Euler,
        other => return Err(at.sidecar(format!("option.integrator '{other}' not supported (rk4, euler)"))),
    };
    let solver = match o.solver.to_ascii_lowercase().as_str() {
        "newton" => Solver::Newton,
        "pgs" => Solver::Pgs,
        "cg" => Solver::Cg,
        other => return Err(at.sidecar(format!("option.solver '{other}' is not one of MuJoCo's (newton, pgs, cg)"))),
    };
    if o.cone != "pyramidal" {
        return Err(at.sidecar("only pyramidal friction cones are supported".into()));
    }
    if !(o.timestep > 0.0) || o.frame_skip == 0 {
        return Err(at.sidecar("option.timestep and frame_skip must be positive".into()));
    }
    Ok(Options {
        timestep: o.timestep,
        integrator,
        gravity: Vector3::from(o.gravity),
        density: o.density,
        viscosity: o.viscosity,
        wind: Vector3::from(o.wind),
        impratio: o.impratio,
        iterations: o.iterations,
        tolerance: o.tolerance,
        solver,
    })
}

/// The sidecar's `[rapier]` table, checked.
fn rapier_defaults(side: &Sidecar, at: Origin) -> Result<crate::model::RapierDefaults, SimError> {
    let r = &side.rapier;
    if r.substeps == Some(0) {
        return Err(at.sidecar("rapier.substeps must be at least 1".into()));
    }
    if r.iterations == Some(0) {
        return Err(at.sidecar("rapier.iterations must be at least 1".into()));
    }
    let positions = match &r.positions {
        None => None,
        Some(p) => Some(p.parse().map_err(|msg: String| at.sidecar(format!("rapier.positions: {msg}")))?),
    };
    let stepping = match &r.stepping {
        None => None,
        Some(p) => Some(p.parse().map_err(|msg: String| at.sidecar(format!("rapier.stepping: {msg}")))?),
    };
    if stepping == Some(crate::rapier::Stepping::Rk4) && r.substeps.is_some_and(|n| n != 1) {
        return Err(at.sidecar("rapier.substeps must be 1 with stepping = \"rk4\" (one substep per stage)".into()));
    }
    Ok(crate::model::RapierDefaults { substeps: r.substeps, iterations: r.iterations, positions, stepping })
}

/// The URDF's link tree: each link's parent joint, and MuJoCo's body order (world first, then
/// depth-first following joint order, parents before children).
struct Tree<'a> {
    link_index: HashMap<&'a str, usize>,
    parent_joint: Vec<Option<usize>>,
    order: Vec<usize>,
    /// URDF link index -> position in `order`.
    new_index: HashMap<usize, usize>,
}

impl<'a> Tree<'a> {
    fn of(robot: &'a urdf_rs::Robot, at: Origin) -> Result<Self, SimError> {
        let nl = robot.links.len();
        let link_index: HashMap<&str, usize> =
            robot.links.iter().enumerate().map(|(i, l)| (l.name.as_str(), i)).collect();
        let mut parent_joint: Vec<Option<usize>> = vec![None; nl];
        for (ji, j) in robot.joints.iter().enumerate() {
            let c = *link_index
                .get(j.child.link.as_str())
                .ok_or_else(|| at.urdf(format!("joint '{}': unknown child link '{}'", j.name, j.child.link)))?;
            if !link_index.contains_key(j.parent.link.as_str()) {
                return Err(at.urdf(format!("joint '{}': unknown parent link '{}'", j.name, j.parent.link)));
            }
            if parent_joint[c].is_some() {
                return Err(at.urdf(format!("link '{}' has two parent joints", j.child.link)));
            }
            parent_joint[c] = Some(ji);
        }
        let roots: Vec<usize> = (0..nl).filter(|&i| parent_joint[i].is_none()).collect();
        if roots.len() != 1 || robot.links[roots[0]].name != "world" {
            return Err(at.urdf("the tree must have exactly one root link, named 'world'".into()));
        }
        let mut children: Vec<Vec<usize>> = vec![vec![]; nl];
        for j in &robot.joints {
            children[link_index[j.parent.link.as_str()]].push(link_index[j.child.link.as_str()]);
        }
        let (mut order, mut stack, mut seen) = (Vec::new(), vec![roots[0]], vec![false; nl]);
        seen[roots[0]] = true;
        while let Some(l) = stack.pop() {
            order.push(l);
            for &c in children[l].iter().rev() {
                if seen[c] {
                    return Err(at.urdf("cycle in the link tree".into()));
                }
                seen[c] = true;
                stack.push(c);
            }
        }
        let new_index = order.iter().enumerate().map(|(n, &o)| (o, n)).collect();
        Ok(Tree { link_index, parent_joint, order, new_index })
    }
}

/// The MuJoCo joint of a URDF joint (None for a fixed joint).
fn joint_kind(uj: &urdf_rs::Joint, at: Origin) -> Result<Option<JointKind>, SimError> {
    Ok(match uj.joint_type {
        urdf_rs::JointType::Fixed => None,
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Some(JointKind::Hinge),
        urdf_rs::JointType::Prismatic => Some(JointKind::Slide),
        urdf_rs::JointType::Floating => Some(JointKind::Free),
        ref t => return Err(at.urdf(format!("joint '{}': type {t:?} not supported", uj.name))),
    })
}

/// The model's arrays as the links are visited in body order.
struct Builder<'s> {
    side: &'s Sidecar,
    joint_spec: HashMap<&'s str, usize>,
    geom_specs: HashMap<&'s str, &'s GeomSpec>,
    links: Vec<Link>,
    joints: Vec<Joint>,
    bodies: Vec<Body>,
    geoms: Vec<Geom>,
    nq: usize,
    nv: usize,
    qpos0: Vec<f64>,
    dof_joint: Vec<usize>,
    dof_link: Vec<usize>,
    dof_armature: Vec<f64>,
    dof_damping: Vec<f64>,
}

impl<'s> Builder<'s> {
    fn new(side: &'s Sidecar) -> Self {
        let world = Body {
            name: "world".into(),
            link: 0,
            parent: 0,
            root: 0,
            mass: 0.0,
            principal_inertia: Vector3::zeros(),
            invweight0: [0.0; 2],
        };
        Builder {
            side,
            joint_spec: side.joint.iter().enumerate().map(|(i, j)| (j.name.as_str(), i)).collect(),
            geom_specs: side.geom.iter().map(|g| (g.name.as_str(), g)).collect(),
            links: Vec::new(),
            joints: Vec::new(),
            bodies: vec![world],
            geoms: Vec::new(),
            nq: 0,
            nv: 0,
            qpos0: Vec::new(),
            dof_joint: Vec::new(),
            dof_link: Vec::new(),
            dof_armature: Vec::new(),
            dof_damping: Vec::new(),
        }
    }

    /// The sidecar's entry of URDF joint `uj`, which must come next in its list, with `kind`.
    fn joint_spec(&self, uj: &urdf_rs::Joint, kind: JointKind, at: Origin) -> Result<&'s JointSpec, SimError> {
        let si = *self
            .joint_spec
            .get(uj.name.as_str())
            .ok_or_else(|| at.sidecar(format!("joint '{}' missing from the sidecar's [[joint]] list", uj.name)))?;
        let s = &self.side.joint[si];
        if si != self.joints.len() {
            return Err(at.sidecar(format!(
                "sidecar joint '{}' is at position {si} but the URDF tree puts it at {}",
                s.name,
                self.joints.len()
            )));
        }
        if s.kind != kind.name() {
            return Err(at.sidecar(format!(
                "joint '{}' is {} in the URDF, {} in the sidecar",
                s.name,
                kind.name(),
                s.kind
            )));
        }
        Ok(s)
    }

    /// Joint `uj` of link `n` (below link `parent`, at `pose`) with its dofs; its index.
    fn add_joint(
        &mut self,
        uj: &urdf_rs::Joint,
        kind: JointKind,
        parent: usize,
        pose: &Isometry3<f64>,
        n: usize,
        at: Origin,
    ) -> Result<usize, SimError> {
        let s = self.joint_spec(uj, kind, at)?;
        if kind == JointKind::Free && parent != 0 {
            return Err(at.urdf(format!("free joint '{}' must have the world as parent", uj.name)));
        }
        let axis = if kind == JointKind::Free {
            Vector3::z()
        } else {
            Vector3::from(*uj.axis.xyz)
                .try_normalize(1e-12)
                .ok_or_else(|| at.urdf(format!("joint '{}': zero axis", uj.name)))?
        };
        let (nqj, nvj) = if kind == JointKind::Free { (7, 6) } else { (1, 1) };
        if kind == JointKind::Free {
            let (t, q) = (&pose.translation, pose.rotation.quaternion());
            self.qpos0.extend_from_slice(&[t.x, t.y, t.z, q.w, q.i, q.j, q.k]);
        } else {
            self.qpos0.push(s.r#ref);
        }
        self.joints.push(Joint {
            name: s.name.clone(),
            kind,
            axis,
            link: n,
            qpos_adr: self.nq,
            dof_adr: self.nv,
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
            self.dof_joint.push(self.joints.len() - 1);
            self.dof_link.push(n);
            self.dof_armature.push(s.armature);
            self.dof_damping.push(s.damping);
        }
        self.nq += nqj;
        self.nv += nvj;
        Ok(self.joints.len() - 1)
    }

    /// The MuJoCo body of link `n`: 0 for the world, NONE for a frame-only link (no mass, no
    /// geometry; assigned later), else a new body.
    fn add_body(&mut self, ul: &urdf_rs::Link, n: usize) -> usize {
        let (mass, it) = (ul.inertial.mass.value, &ul.inertial.inertia);
        if n == 0 {
            return 0;
        }
        if mass == 0.0 && ul.collision.is_empty() && ul.visual.is_empty() {
            return NONE;
        }
        // The generator writes principal moments (off-diagonals zero); otherwise diagonalise.
        let eig = if it.ixy == 0.0 && it.ixz == 0.0 && it.iyz == 0.0 {
            vec![it.ixx, it.iyy, it.izz]
        } else {
            local_inertia(it).symmetric_eigenvalues().as_slice().to_vec()
        };
        self.bodies.push(Body {
            name: ul.name.clone(),
            link: n,
            parent: NONE,
            root: NONE,
            mass,
            principal_inertia: Vector3::new(eig[0], eig[1], eig[2]),
            invweight0: [0.0; 2],
        });
        self.bodies.len() - 1
    }

    /// The collision geoms of link `n` (of `body`), with their sidecar entries.
    fn add_geoms(&mut self, ul: &urdf_rs::Link, n: usize, body: usize, at: Origin) -> Result<(), SimError> {
        for c in &ul.collision {
            let name = c.name.clone().ok_or_else(|| {
                at.urdf(format!("link '{}': every <collision> needs a name (the MuJoCo geom name)", ul.name))
            })?;
            let spec = self
                .geom_specs
                .get(name.as_str())
                .ok_or_else(|| at.sidecar(format!("geom '{name}' missing from the sidecar's [[geom]] list")))?;
            let shape = match &c.geometry {
                urdf_rs::Geometry::Capsule { radius, length } => {
                    Shape::Capsule { radius: *radius, half_length: length / 2.0 }
                }
                urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
                urdf_rs::Geometry::Box { size } => Shape::Box { half: [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0] },
                g => return Err(at.urdf(format!("geom '{name}': geometry {g:?} not supported"))),
            };
            self.geoms.push(geom_from_spec(spec, n, body, shape, iso(*c.origin.xyz, *c.origin.rpy)));
        }
        Ok(())
    }

    /// Link `ul` with its inertia rotated into the link frame.
    fn add_link(&mut self, ul: &urdf_rs::Link, parent: usize, origin: Isometry3<f64>, joint: usize, body: usize) {
        let i = &ul.inertial;
        let r =
            UnitQuaternion::from_euler_angles(i.origin.rpy[0], i.origin.rpy[1], i.origin.rpy[2]).to_rotation_matrix();
        self.links.push(Link {
            name: ul.name.clone(),
            parent,
            origin,
            joint,
            mass: i.mass.value,
            com: Vector3::from(*i.origin.xyz),
            inertia: r.matrix() * local_inertia(&i.inertia) * r.matrix().transpose(),
            body,
            last_dof: NONE,
        });
    }

    /// The sidecar's ground planes, geoms of the world.
    fn add_ground(&mut self, side: &Sidecar) {
        for g in &side.ground {
            let q =
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(g.quat[0], g.quat[1], g.quat[2], g.quat[3]));
            let local = Isometry3::from_parts(Translation3::from(Vector3::from(g.pos)), q);
            self.geoms.push(geom_from_spec(g, 0, 0, Shape::Plane, local));
        }
    }

    /// Frame-only links belong to the body of their single descendant body link.
    fn assign_frame_links(&mut self, at: Origin) -> Result<(), SimError> {
        let links = &mut self.links;
        for n in (1..links.len()).rev() {
            if links[n].body == NONE {
                let child = (n + 1..links.len()).find(|&c| links[c].parent == n);
                match child {
                    Some(c) if links[c].body != NONE => links[n].body = links[c].body,
                    _ => return Err(at.urdf(format!("frame-only link '{}' must have a child", links[n].name))),
                }
            }
        }
        Ok(())
    }

    /// Each body's parent body and the root body of its subtree.
    fn link_bodies(&mut self) {
        let (links, bodies) = (&self.links, &mut self.bodies);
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
    }

    /// Each dof's parent dof (MuJoCo's dof_parentid), and each link's last dof on its path.
    fn dof_tree(&mut self) -> Vec<usize> {
        let mut dof_parent = vec![NONE; self.nv];
        let (links, joints) = (&mut self.links, &self.joints);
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
        dof_parent
    }
}

/// The inertia matrix of a URDF `<inertia>` (in the inertial frame).
fn local_inertia(it: &urdf_rs::Inertia) -> Matrix3<f64> {
    Matrix3::new(it.ixx, it.ixy, it.ixz, it.ixy, it.iyy, it.iyz, it.ixz, it.iyz, it.izz)
}

/// The sidecar's motors, each on a named hinge or slide joint.
fn actuators(side: &Sidecar, joints: &[Joint], at: Origin) -> Result<Vec<Actuator>, SimError> {
    let joint_by_name: HashMap<&str, usize> = joints.iter().enumerate().map(|(i, j)| (j.name.as_str(), i)).collect();
    side.actuator
        .iter()
        .map(|a| {
            let j = *joint_by_name
                .get(a.joint.as_str())
                .ok_or_else(|| at.sidecar(format!("actuator '{}' names unknown joint '{}'", a.name, a.joint)))?;
            if joints[j].kind == JointKind::Free {
                return Err(at.sidecar(format!("actuator '{}' on a free joint", a.name)));
            }
            Ok(Actuator {
                name: a.name.clone(),
                joint: j,
                dof: joints[j].dof_adr,
                gear: a.gear,
                ctrllimited: a.ctrllimited,
                ctrlrange: a.ctrlrange,
            })
        })
        .collect()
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
        rbound: bound_radius(&shape),
    }
}

/// Radius of the sphere around a geom's centre that contains it (MuJoCo's geom_rbound); planes
/// are unbounded.
fn bound_radius(s: &Shape) -> f64 {
    match *s {
        Shape::Plane => f64::INFINITY,
        Shape::Sphere { radius } => radius,
        Shape::Capsule { radius, half_length } => radius + half_length,
        Shape::Box { half } => (half[0] * half[0] + half[1] * half[1] + half[2] * half[2]).sqrt(),
    }
}
