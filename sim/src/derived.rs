//! MuJoCo's com-based derived quantities, per MuJoCo body, for observations and rewards:
//! `subtree_com`, `cinert`, `cvel` (mj_comPos / mj_comVel) and `cfrc_ext` of contacts
//! (mj_rnePostConstraint). All are about c = subtree_com\[body_rootid\] in world axes, computed from
//! what `Data` holds: after an RK4 step that is the last Runge-Kutta stage, as in MuJoCo.

use crate::data::Data;
use crate::model::Model;
use nalgebra::Vector3;

/// Per-body derived quantities (index = MuJoCo body id, 0 = world).
#[derive(Debug, Clone, Default)]
pub struct Derived {
    pub subtree_com: Vec<Vector3<f64>>,
    /// [Ixx Iyy Izz Ixy Ixz Iyz, m dx, m dy, m dz, m], d = xipos - c.
    pub cinert: Vec<[f64; 10]>,
    /// [angular velocity; linear velocity of the body-fixed point at c].
    pub cvel: Vec<[f64; 6]>,
    /// [torque about c; force] of the contact forces acting on the body.
    pub cfrc_ext: Vec<[f64; 6]>,
    /// Work buffer: mass of each body's subtree.
    subtree_mass: Vec<f64>,
}

impl Derived {
    pub fn new(m: &Model) -> Self {
        let n = m.bodies.len();
        Derived {
            subtree_com: vec![Vector3::zeros(); n],
            cinert: vec![[0.0; 10]; n],
            cvel: vec![[0.0; 6]; n],
            cfrc_ext: vec![[0.0; 6]; n],
            subtree_mass: vec![0.0; n],
        }
    }
}

/// Subtree centres of mass (mass-weighted xipos of each body's subtree).
pub fn subtree_com(m: &Model, d: &Data, out: &mut Derived) {
    let nb = m.bodies.len();
    let mass = &mut out.subtree_mass;
    for b in 0..nb {
        out.subtree_com[b] = d.xipos[m.bodies[b].link] * m.bodies[b].mass;
        mass[b] = m.bodies[b].mass;
    }
    // Bodies are numbered parents first.
    for b in (1..nb).rev() {
        let p = m.bodies[b].parent;
        let s = out.subtree_com[b];
        out.subtree_com[p] += s;
        mass[p] += mass[b];
    }
    for b in 0..nb {
        out.subtree_com[b] = if mass[b] < 1e-15 { d.xipos[m.bodies[b].link] } else { out.subtree_com[b] / mass[b] };
    }
}

/// cinert and cvel of every body (after `subtree_com`).
pub fn com_inertia_velocity(m: &Model, d: &Data, out: &mut Derived) {
    for b in 1..m.bodies.len() {
        let body = &m.bodies[b];
        let l = body.link;
        let c = out.subtree_com[body.root];
        let r = d.xmat[l];
        let dvec = d.xipos[l] - c;
        let mass = body.mass;
        let i = r * m.links[l].inertia * r.transpose()
            + mass * (nalgebra::Matrix3::identity() * dvec.dot(&dvec) - dvec * dvec.transpose());
        out.cinert[b] = [
            i[(0, 0)],
            i[(1, 1)],
            i[(2, 2)],
            i[(0, 1)],
            i[(0, 2)],
            i[(1, 2)],
            mass * dvec.x,
            mass * dvec.y,
            mass * dvec.z,
            mass,
        ];
        let tw = d.lvel[l];
        let v = tw.point_velocity(&c);
        out.cvel[b] = [tw.w.x, tw.w.y, tw.w.z, v.x, v.y, v.z];
    }
}

/// cfrc_ext of the contacts in `d` (after `subtree_com`): geom2's body gets +F, geom1's body -F.
pub fn contact_forces(m: &Model, d: &Data, out: &mut Derived) {
    for f in out.cfrc_ext.iter_mut() {
        *f = [0.0; 6];
    }
    for con in &d.contacts {
        let f_world = contact_force_world(m, d, con);
        for (g, sign) in [(con.g1, -1.0), (con.g2, 1.0)] {
            let b = m.geoms[g].body;
            if b == 0 {
                continue;
            }
            let c = out.subtree_com[m.bodies[b].root];
            let t = (con.pos - c).cross(&f_world);
            let e = &mut out.cfrc_ext[b];
            for k in 0..3 {
                e[k] += sign * t[k];
                e[3 + k] += sign * f_world[k];
            }
        }
    }
}

/// A contact's force on geom2 in world axes, decoded from its pyramid rows.
pub fn contact_force_world(m: &Model, d: &Data, con: &crate::data::Contact) -> Vector3<f64> {
    let pair = &m.pairs[con.pair];
    let mut local = Vector3::zeros();
    let adr = con.efc_adr;
    if pair.condim == 1 {
        local.x = d.efc.force[adr];
    } else {
        let dims = pair.condim.min(3) - 1;
        for k in 0..dims {
            let (p, q) = (d.efc.force[adr + 2 * k], d.efc.force[adr + 2 * k + 1]);
            local.x += p + q;
            local[1 + k] = (p - q) * pair.friction[k];
        }
    }
    con.frame.transpose() * local
}

/// `cfrc_ext` alone (with the subtree centres it is taken about), as Gymnasium's
/// mj_rnePostConstraint call after a step provides it.
pub fn external_forces(m: &Model, d: &Data, out: &mut Derived) {
    subtree_com(m, d, out);
    contact_forces(m, d, out);
}

/// All derived quantities.
pub fn compute(m: &Model, d: &Data, out: &mut Derived) {
    subtree_com(m, d, out);
    com_inertia_velocity(m, d, out);
    contact_forces(m, d, out);
}
