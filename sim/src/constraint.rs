//! MuJoCo's soft constraints: joint-limit and contact rows (pyramidal friction cones), their
//! impedance, regulariser and reference acceleration (mj_makeImpedance), and the constrained
//! acceleration as the minimiser of MuJoCo's convex primal problem
//!   min_x 1/2 (x - a0)' M (x - a0) + sum_i s_i(J_i x - aref_i),  s_i(r) = 1/2 D_i min(r, 0)^2,
//! solved with Newton steps and an exact line search. The problem is strictly convex, so its
//! minimiser does not depend on the solver: this is the acceleration MuJoCo's Newton solver
//! converges to.

use crate::data::{Data, RowKind};
use crate::dynamics::{cholesky, cholesky_solve, solve_tree};
use crate::kinematics::add_point_jacobian;
use crate::model::{JointKind, Model};

const MINVAL: f64 = 1e-15;

/// MuJoCo's impedance d(r) for one row.
pub fn impedance(solimp: &[f64; 5], pos: f64, margin: f64) -> f64 {
    let d0 = solimp[0].clamp(1e-4, 0.9999);
    let dmax = solimp[1].clamp(1e-4, 0.9999);
    let width = solimp[2].max(0.0);
    let mid = solimp[3].clamp(1e-4, 0.9999);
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
fn ref_coefficients(m: &Model, solref: &[f64; 2], solimp: &[f64; 5]) -> (f64, f64) {
    let dmax = solimp[1].clamp(1e-4, 0.9999);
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
    let mut jl = [0.0f64; 3 * 64];
    for c in 0..d.contacts.len() {
        let con = d.contacts[c];
        let pair = &m.pairs[con.pair];
        let (b1, b2) = (m.geoms[con.g1].body, m.geoms[con.g2].body);
        let jlin = &mut jl[..3 * nv];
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
    for i in 0..d.efc.n {
        d.efc.d[i] = 1.0 / d.efc.r[i];
    }
}

/// Solve for `d.qacc` given `d.qacc_smooth`, the factored mass matrix (`d.qld`) and the rows.
///
/// Newton on the primal: with the active set S = {i : J_i x < aref_i}, the step solves
/// (M + J_S' D_S J_S) p = -g. Through the Woodbury identity that is
/// p = -(u - W_S (D_S^-1 + A_SS)^-1 J_S u), u = M^-1 g = (x - a0) + W_S D_S jar_S, with W = M^-1 J'
/// and A = J W computed once per call: a few tree-sparse solves and an |S| x |S| factorisation
/// instead of a dense nv x nv one per iteration. The line search is exact; when it accepts the
/// step without crossing a breakpoint, the active set is consistent and x is the minimiser.
pub fn solve(m: &Model, d: &mut Data) {
    let nv = m.nv;
    let nefc = d.efc.n;
    d.qacc.copy_from_slice(&d.qacc_smooth);
    if nefc == 0 {
        d.qfrc_constraint.iter_mut().for_each(|x| *x = 0.0);
        return;
    }
    let s = &mut d.scratch;
    let e = &d.efc;
    s.rows_a.resize(nefc, 0.0);
    s.rows_b.resize(nefc, 0.0);
    s.w.resize(nefc * nv, 0.0);
    s.amat.resize(nefc * nefc, 0.0);
    s.tvec.resize(nefc, 0.0);
    s.gmat.resize(nefc * nefc, 0.0);
    for i in 0..nefc {
        let wi = &mut s.w[i * nv..(i + 1) * nv];
        wi.copy_from_slice(&e.j[i * nv..(i + 1) * nv]);
        solve_tree(m, &d.qld, wi);
    }
    for i in 0..nefc {
        for j in 0..=i {
            let v = dot(&e.j[i * nv..(i + 1) * nv], &s.w[j * nv..(j + 1) * nv]);
            s.amat[i * nefc + j] = v;
            s.amat[j * nefc + i] = v;
        }
    }
    let x = &mut d.qacc;
    let a0 = &d.qacc_smooth;
    let jar = &mut s.rows_a;
    let sdir = &mut s.rows_b;
    for _iter in 0..m.opt.iterations.max(1) {
        for i in 0..nefc {
            jar[i] = dot(&e.j[i * nv..(i + 1) * nv], x) - e.aref[i];
        }
        s.active.clear();
        s.active.extend((0..nefc).filter(|&i| jar[i] < 0.0));
        // u = M^-1 g.
        let u = &mut s.nv_a;
        let dx = &mut s.nv_b;
        for k in 0..nv {
            dx[k] = x[k] - a0[k];
            u[k] = dx[k];
        }
        for &i in s.active.iter() {
            let c = e.d[i] * jar[i];
            let wi = &s.w[i * nv..(i + 1) * nv];
            for k in 0..nv {
                u[k] += c * wi[k];
            }
        }
        // p = -(u - W_S (D_S^-1 + A_SS)^-1 J_S u).
        let p = &mut s.nv_c;
        p.copy_from_slice(u);
        let ns = s.active.len();
        if ns > 0 {
            for (a, &i) in s.active.iter().enumerate() {
                s.tvec[a] = dot(&e.j[i * nv..(i + 1) * nv], u);
                for (b, &j) in s.active.iter().enumerate() {
                    s.gmat[a * ns + b] = s.amat[i * nefc + j];
                }
                s.gmat[a * ns + a] += e.r[i];
            }
            if !cholesky(&mut s.gmat[..ns * ns], ns) {
                break;
            }
            cholesky_solve(&s.gmat[..ns * ns], ns, &mut s.tvec[..ns]);
            for (a, &i) in s.active.iter().enumerate() {
                let y = s.tvec[a];
                let wi = &s.w[i * nv..(i + 1) * nv];
                for k in 0..nv {
                    p[k] -= y * wi[k];
                }
            }
        }
        for v in p.iter_mut() {
            *v = -*v;
        }
        // Exact line search on the convex piecewise quadratic along p.
        let mp = &mut s.nv_d;
        for i in 0..nv {
            mp[i] = dot(&d.qm[i * nv..(i + 1) * nv], p);
        }
        let pmp = dot(p, mp);
        if !(pmp > 0.0) {
            // Zero step: x is already the minimiser.
            break;
        }
        let c0 = dot(dx, mp);
        for i in 0..nefc {
            sdir[i] = dot(&e.j[i * nv..(i + 1) * nv], p);
        }
        s.breaks.clear();
        for i in 0..nefc {
            if sdir[i] != 0.0 {
                let a = -jar[i] / sdir[i];
                if a > 0.0 {
                    s.breaks.push(a);
                }
            }
        }
        s.breaks.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let mut lo = 0.0;
        let mut alpha = 0.0;
        let mut found_in = 0;
        let nb = s.breaks.len();
        for seg in 0..=nb {
            let hi = if seg < nb { s.breaks[seg] } else { f64::INFINITY };
            let probe = if hi.is_finite() { 0.5 * (lo + hi) } else { lo + 1.0 };
            let (mut qa, mut qb) = (pmp, c0);
            for i in 0..nefc {
                if jar[i] + probe * sdir[i] < 0.0 {
                    qa += e.d[i] * sdir[i] * sdir[i];
                    qb += e.d[i] * sdir[i] * jar[i];
                }
            }
            let root = if qa > 0.0 { -qb / qa } else { hi };
            if root <= hi {
                alpha = root.max(lo);
                found_in = seg;
                break;
            }
            lo = hi;
        }
        for k in 0..nv {
            x[k] += alpha * p[k];
        }
        if found_in == 0 {
            break;
        }
    }
    // Forces and their joint-space resultant.
    d.qfrc_constraint.iter_mut().for_each(|v| *v = 0.0);
    for i in 0..nefc {
        let r = dot(&e.j[i * nv..(i + 1) * nv], x) - e.aref[i];
        let f = if r < 0.0 { -e.d[i] * r } else { 0.0 };
        s.rows_a[i] = f;
        for k in 0..nv {
            d.qfrc_constraint[k] += e.j[i * nv + k] * f;
        }
    }
    d.efc.force[..nefc].copy_from_slice(&s.rows_a[..nefc]);
}

#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
