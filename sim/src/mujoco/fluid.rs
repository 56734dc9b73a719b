//! MuJoCo's inertia-box fluid model (used when the model's density or viscosity is positive):
//! each body is replaced by the box with its inertia, and feels viscous (Stokes) and quadratic
//! drag on the velocity of its centre of mass in its inertial frame, minus the wind.

use crate::data::Data;
use crate::model::Model;

const PI: f64 = std::f64::consts::PI;

/// Add fluid forces to `d.qfrc_passive` (needs positions and velocities).
pub fn add_fluid_forces(m: &Model, d: &mut Data) {
    let mut qfrc = std::mem::take(&mut d.qfrc_passive);
    add_fluid_forces_to(m, d, &mut qfrc);
    d.qfrc_passive = qfrc;
}

/// Add the fluid's generalized forces at `d`'s poses and velocities to `qfrc` (nv long): what
/// another engine applies for MuJoCo's fluid.
pub fn add_fluid_forces_to(m: &Model, d: &Data, qfrc: &mut [f64]) {
    let (rho, mu) = (m.opt.density, m.opt.viscosity);
    for b in 1..m.bodies.len() {
        let body = &m.bodies[b];
        if body.mass < 1e-15 {
            continue;
        }
        let l = body.link;
        let link = &m.links[l];
        // Principal frame of the inertia: eigen-decomposition of the link-frame inertia.
        let eig = link.inertia.symmetric_eigen();
        let iv = eig.eigenvalues;
        let mut basis = eig.eigenvectors;
        if basis.determinant() < 0.0 {
            basis.column_mut(2).neg_mut();
        }
        let box_side = |a: usize, b1: usize, c: usize| ((iv[b1] + iv[c] - iv[a]).max(1e-15) / body.mass * 6.0).sqrt();
        let bx = [box_side(0, 1, 2), box_side(1, 2, 0), box_side(2, 0, 1)];
        let rot = d.xmat[l] * basis; // inertial frame in world
        let com = d.xipos[l];
        let tw = d.lvel[l];
        let w_world = tw.w;
        let v_world = tw.point_velocity(&com) - m.opt.wind;
        let w = rot.transpose() * w_world;
        let v = rot.transpose() * v_world;
        let diam = (bx[0] + bx[1] + bx[2]) / 3.0;
        let mut torque = -PI * diam.powi(3) * mu * w;
        let mut force = -3.0 * PI * diam * mu * v;
        for i in 0..3 {
            let (j, k) = ((i + 1) % 3, (i + 2) % 3);
            force[i] -= 0.5 * rho * bx[j] * bx[k] * v[i].abs() * v[i];
            torque[i] -= rho * bx[i] * (bx[j].powi(4) + bx[k].powi(4)) * w[i].abs() * w[i] / 64.0;
        }
        let fw = rot * force;
        let tw_ = rot * torque;
        // Generalized force of a wrench applied at the com: J_p' f + J_r' t.
        let mut k = link.last_dof;
        while k != crate::model::NONE {
            let c = &d.cdof[k];
            qfrc[k] += c.point_velocity(&com).dot(&fw) + c.w.dot(&tw_);
            k = m.dof_parent[k];
        }
    }
}
