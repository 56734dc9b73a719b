//! Smooth dynamics: the joint-space mass matrix (composite rigid body algorithm, MuJoCo's mj_crb
//! plus armature), bias forces (recursive Newton-Euler with gravity, mj_rne), passive forces
//! (springs, damping) and actuation, and the dense Cholesky factorisation used to solve with M.

use crate::data::Data;
use crate::model::{JointKind, Model, NONE};
use crate::spatial::SV;

/// Mass matrix into `d.qm` (needs `positions`).
pub fn mass_matrix(m: &Model, d: &mut Data) {
    let nv = m.nv;
    for n in 0..m.links.len() {
        d.crb[n] = d.linert[n];
    }
    for n in (1..m.links.len()).rev() {
        let c = d.crb[n];
        d.crb[m.links[n].parent].add_assign(&c);
    }
    d.qm.iter_mut().for_each(|x| *x = 0.0);
    for i in 0..nv {
        let f = d.crb[m.dof_link[i]].mul(&d.cdof[i]);
        let mut j = i;
        while j != NONE {
            let v = d.cdof[j].dot(&f);
            d.qm[i * nv + j] = v;
            d.qm[j * nv + i] = v;
            j = m.dof_parent[j];
        }
        d.qm[i * nv + i] += m.dof_armature[i];
    }
}

/// Coriolis, centrifugal and gravity forces into `d.qfrc_bias` (needs `positions` and `velocities`).
pub fn bias_forces(m: &Model, d: &mut Data) {
    let acc = &mut d.scratch.link_acc;
    let f = &mut d.scratch.link_f;
    acc[0] = SV::new(nalgebra::Vector3::zeros(), -m.opt.gravity);
    for n in 1..m.links.len() {
        let l = &m.links[n];
        let mut a = acc[l.parent];
        if l.joint != NONE {
            let j = &m.joints[l.joint];
            let nvj = if j.kind == JointKind::Free { 6 } else { 1 };
            for k in j.dof_adr..j.dof_adr + nvj {
                a += d.cdof_dot[k].scale(d.qvel[k]);
            }
        }
        acc[n] = a;
        let iv = d.linert[n].mul(&d.lvel[n]);
        f[n] = d.linert[n].mul(&a) + d.lvel[n].cross_force(&iv);
    }
    for n in (1..m.links.len()).rev() {
        let l = &m.links[n];
        if l.joint != NONE {
            let j = &m.joints[l.joint];
            let nvj = if j.kind == JointKind::Free { 6 } else { 1 };
            for k in j.dof_adr..j.dof_adr + nvj {
                d.qfrc_bias[k] = d.cdof[k].dot(&f[n]);
            }
        }
        let fc = f[n];
        f[l.parent] += fc;
    }
}

/// Joint springs and damping into `d.qfrc_passive` (fluid forces are added by `fluid`).
pub fn passive_forces(m: &Model, d: &mut Data) {
    for k in 0..m.nv {
        d.qfrc_passive[k] = -m.dof_damping[k] * d.qvel[k];
    }
    for j in &m.joints {
        if j.stiffness != 0.0 && j.kind != JointKind::Free {
            d.qfrc_passive[j.dof_adr] -= j.stiffness * (d.qpos[j.qpos_adr] - j.springref);
        }
    }
}

/// Motor forces gear * clamp(ctrl, ctrlrange) into `d.qfrc_actuator`.
pub fn actuation(m: &Model, d: &mut Data) {
    d.qfrc_actuator.iter_mut().for_each(|x| *x = 0.0);
    for (i, a) in m.actuators.iter().enumerate() {
        let mut u = d.ctrl[i];
        if a.ctrllimited {
            u = u.clamp(a.ctrlrange[0], a.ctrlrange[1]);
        }
        d.qfrc_actuator[a.dof] += a.gear * u;
    }
}

/// In-place dense Cholesky (lower, row-major n x n). Returns false if not positive definite.
pub fn cholesky(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut s = a[j * n + j];
        for k in 0..j {
            s -= a[j * n + k] * a[j * n + k];
        }
        if !(s > 0.0) {
            return false;
        }
        let djj = s.sqrt();
        a[j * n + j] = djj;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / djj;
        }
        for k in j + 1..n {
            a[j * n + k] = 0.0;
        }
    }
    true
}

/// Solve L L^T x = b in place with a factor from `cholesky`.
pub fn cholesky_solve(l: &[f64], n: usize, x: &mut [f64]) {
    for i in 0..n {
        let mut s = x[i];
        for k in 0..i {
            s -= l[i * n + k] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= l[k * n + i] * x[k];
        }
        x[i] = s / l[i * n + i];
    }
}

/// In-place L'DL factorisation of a joint-space matrix with the kinematic tree's sparsity
/// (Featherstone's LTDL, as MuJoCo's mj_factorM): entry (k, i) is non-zero only when dof i is an
/// ancestor of dof k. On return the diagonal holds D and the strict lower part L (unit diagonal
/// implied); entries that are not ancestor pairs are left untouched. Cost O(sum of depth^2).
pub fn factor_tree(m: &Model, h: &mut [f64]) -> bool {
    let n = m.nv;
    for k in (0..n).rev() {
        let hkk = h[k * n + k];
        if !(hkk > 0.0) {
            return false;
        }
        let mut i = m.dof_parent[k];
        while i != NONE {
            let a = h[k * n + i] / hkk;
            let mut j = i;
            while j != NONE {
                h[i * n + j] -= a * h[k * n + j];
                j = m.dof_parent[j];
            }
            h[k * n + i] = a;
            i = m.dof_parent[i];
        }
    }
    true
}

/// Solve M x = b in place with a factor from `factor_tree`.
pub fn solve_tree(m: &Model, h: &[f64], x: &mut [f64]) {
    let n = m.nv;
    for k in (0..n).rev() {
        let xk = x[k];
        let mut i = m.dof_parent[k];
        while i != NONE {
            x[i] -= h[k * n + i] * xk;
            i = m.dof_parent[i];
        }
    }
    for k in 0..n {
        x[k] /= h[k * n + k];
    }
    for k in 0..n {
        let mut i = m.dof_parent[k];
        let mut s = x[k];
        while i != NONE {
            s -= h[k * n + i] * x[i];
            i = m.dof_parent[i];
        }
        x[k] = s;
    }
}
