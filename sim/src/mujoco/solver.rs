//! The constrained acceleration (engine_solver.c) as the minimiser of MuJoCo's convex primal
//! problem
//!   min_x 1/2 (x - a0)' M (x - a0) + sum_i s_i(J_i x - aref_i),  s_i(r) = 1/2 D_i min(r, 0)^2,
//! over the rows [`crate::mujoco::constraint`] built, solved with Newton steps and an exact line search.
//! The problem is strictly convex, so its minimiser does not depend on the solver: this is the
//! acceleration MuJoCo's Newton solver converges to.

use crate::data::{Data, Efc};
use crate::model::Model;
use crate::mujoco::dynamics::{cholesky, cholesky_solve, solve_tree};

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
    s.tvec.resize(nefc, 0.0);
    s.gmat.resize(nefc * nefc, 0.0);
    project_rows(m, &d.qld, e, &mut s.w, &mut s.amat);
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
        // Not `sort_by`: past 20 elements the stable sort allocates a scratch buffer per call
        // (Ant and Humanoid have more rows). Equal breakpoints are equal numbers, so both sorts
        // give the same sequence.
        s.breaks.sort_unstable_by(|a, b| a.partial_cmp(b).unwrap());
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

/// The rows projected through the inverse mass matrix: `w` = M^-1 J' (row i of `w` is
/// M^-1 J_i', from the factored `qld`) and `a` = J M^-1 J' (nefc x nefc, symmetric).
pub(crate) fn project_rows(m: &Model, qld: &[f64], e: &Efc, w: &mut Vec<f64>, a: &mut Vec<f64>) {
    let (nv, nefc) = (m.nv, e.n);
    w.resize(nefc * nv, 0.0);
    a.resize(nefc * nefc, 0.0);
    for i in 0..nefc {
        let wi = &mut w[i * nv..(i + 1) * nv];
        wi.copy_from_slice(&e.j[i * nv..(i + 1) * nv]);
        solve_tree(m, qld, wi);
    }
    for i in 0..nefc {
        for j in 0..=i {
            let v = dot(&e.j[i * nv..(i + 1) * nv], &w[j * nv..(j + 1) * nv]);
            a[i * nefc + j] = v;
            a[j * nefc + i] = v;
        }
    }
}

#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
