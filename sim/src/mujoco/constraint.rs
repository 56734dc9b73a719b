//! MuJoCo's soft constraints (engine_core_constraint.c): joint-limit and contact rows
//! (pyramidal friction cones), their impedance, regulariser and reference acceleration
//! (mj_makeImpedance). [`crate::mujoco::solver`] finds the constrained acceleration from them.

use crate::data::{Data, RowKind};
use crate::kinematics::add_point_jacobian;
use crate::model::{JointKind, Model};

/// MuJoCo's mjMINVAL: the floor of divisors and regularisers.
const MINVAL: f64 = 1e-15;
/// MuJoCo's mjMINIMP and mjMAXIMP: the range solimp's d0, dmax and midpoint are clamped to.
const MIN_IMP: f64 = 1e-4;
const MAX_IMP: f64 = 0.9999;

/// A solimp parameter (d0, dmax or the midpoint) in [MIN_IMP, MAX_IMP].
fn clamp_imp(x: f64) -> f64 {
    x.clamp(MIN_IMP, MAX_IMP)
}

/// MuJoCo's impedance d(r) for one row.
pub fn impedance(solimp: &[f64; 5], pos: f64, margin: f64) -> f64 {
    let d0 = clamp_imp(solimp[0]);
    let dmax = clamp_imp(solimp[1]);
    let width = solimp[2].max(0.0);
    let mid = clamp_imp(solimp[3]);
    let power = solimp[4].max(1.0);
    if d0 == dmax || width <= MINVAL {
        return 0.5 * (d0 + dmax);
    }
    let x = (pos - margin).abs() / width;
    if x >= 1.0 {
        return dmax;
    }
    if x <= 0.0 {
        return d0;
    }
    let y = if power == 1.0 {
        x
    } else if x <= mid {
        x.powf(power) / mid.powf(power - 1.0)
    } else {
        1.0 - (1.0 - x).powf(power) / (1.0 - mid).powf(power - 1.0)
    };
    d0 + y * (dmax - d0)
}

/// Stiffness K and damping B of the reference acceleration from solref (and solimp's dmax).
pub fn ref_coefficients(m: &Model, solref: &[f64; 2], solimp: &[f64; 5]) -> (f64, f64) {
    let dmax = clamp_imp(solimp[1]);
    if solref[0] > 0.0 {
        let tc = solref[0].max(2.0 * m.opt.timestep);
        let dr = solref[1];
        (1.0 / (dmax * dmax * tc * tc * dr * dr).max(MINVAL), 2.0 / (dmax * tc).max(MINVAL))
    } else {
        (-solref[0] / (dmax * dmax).max(MINVAL), -solref[1] / dmax.max(MINVAL))
    }
}

fn push_row(d: &mut Data, nv: usize, kind: RowKind) -> usize {
    let e = &mut d.efc;
    let i = e.n;
    e.n += 1;
    if e.kind.len() < e.n {
        e.kind.push(kind);
        for v in [&mut e.pos, &mut e.margin, &mut e.vel, &mut e.aref, &mut e.r, &mut e.d, &mut e.imp, &mut e.force] {
            v.push(0.0);
        }
        e.j.resize(e.n * nv, 0.0);
    }
    e.kind[i] = kind;
    e.j[i * nv..(i + 1) * nv].iter_mut().for_each(|x| *x = 0.0);
    i
}

/// Build all active constraint rows for the current positions, velocities and contacts.
pub fn make_rows(m: &Model, d: &mut Data) {
    let nv = m.nv;
    d.efc.n = 0;
    // Joint limits, lower side first.
    for j in &m.joints {
        if !j.limited || j.kind == JointKind::Free {
            continue;
        }
        let q = d.qpos[j.qpos_adr];
        for (side, dist) in [(-1.0, q - j.range[0]), (1.0, j.range[1] - q)] {
            if dist < j.margin {
                let i = push_row(d, nv, RowKind::Limit);
                d.efc.j[i * nv + j.dof_adr] = -side;
                let imp = impedance(&j.solimp_limit, dist, j.margin);
                let (k, b) = ref_coefficients(m, &j.solref_limit, &j.solimp_limit);
                let vel = -side * d.qvel[j.dof_adr];
                let e = &mut d.efc;
                e.pos[i] = dist;
                e.margin[i] = j.margin;
                e.vel[i] = vel;
                e.imp[i] = imp;
                e.r[i] = ((1.0 - imp) * m.dof_invweight0[j.dof_adr] / imp).max(MINVAL);
                e.aref[i] = -b * vel - k * imp * (dist - j.margin);
            }
        }
    }
    // Contacts.
    // The contact point's relative translational Jacobian, 3 x nv (a buffer of Data's, so any nv).
    let mut jl = std::mem::take(&mut d.scratch.contact_jac);
    jl.resize(3 * nv, 0.0);
    for c in 0..d.contacts.len() {
        let con = d.contacts[c];
        let pair = &m.pairs[con.pair];
        let (b1, b2) = (m.geoms[con.g1].body, m.geoms[con.g2].body);
        let jlin = &mut jl[..];
        jlin.iter_mut().for_each(|x| *x = 0.0);
        add_point_jacobian(m, d, m.geoms[con.g2].link, &con.pos, 1.0, jlin);
        add_point_jacobian(m, d, m.geoms[con.g1].link, &con.pos, -1.0, jlin);
        let fr = con.frame;
        let rowdir =
            |r: usize, k: usize| fr[(r, 0)] * jlin[k] + fr[(r, 1)] * jlin[nv + k] + fr[(r, 2)] * jlin[2 * nv + k];
        let imp = impedance(&pair.solimp, con.dist, con.includemargin);
        let (kk, bb) = ref_coefficients(m, &pair.solref, &pair.solimp);
        let tran = m.bodies[b1].invweight0[0] + m.bodies[b2].invweight0[0];
        let first = d.efc.n;
        d.contacts[c].efc_adr = first;
        if pair.condim == 1 {
            let i = push_row(d, nv, RowKind::Contact);
            for k in 0..nv {
                d.efc.j[i * nv + k] = rowdir(0, k);
            }
            d.efc.r[i] = ((1.0 - imp) * tran / imp).max(MINVAL);
        } else {
            let f0 = pair.friction[0];
            let r0 = ((1.0 - imp) * tran * (1.0 + f0 * f0) / imp).max(MINVAL);
            let rpy = 2.0 * f0 * f0 * r0 / m.opt.impratio.max(MINVAL);
            for t in 1..pair.condim.min(3) {
                let mu = pair.friction[t - 1];
                for s in [1.0, -1.0] {
                    let i = push_row(d, nv, RowKind::Contact);
                    for k in 0..nv {
                        d.efc.j[i * nv + k] = rowdir(0, k) + s * mu * rowdir(t, k);
                    }
                    d.efc.r[i] = rpy;
                }
            }
        }
        for i in first..d.efc.n {
            let mut vel = 0.0;
            for k in 0..nv {
                vel += d.efc.j[i * nv + k] * d.qvel[k];
            }
            let e = &mut d.efc;
            e.pos[i] = con.dist;
            e.margin[i] = con.includemargin;
            e.vel[i] = vel;
            e.imp[i] = imp;
            e.aref[i] = -bb * vel - kk * imp * (con.dist - con.includemargin);
        }
    }
    d.scratch.contact_jac = jl;
    for i in 0..d.efc.n {
        d.efc.d[i] = 1.0 / d.efc.r[i];
    }
}
