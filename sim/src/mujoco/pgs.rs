//! MuJoCo's projected Gauss-Seidel solver (engine_solver.c, `mj_solPGS`) on the dual of the
//! constrained-acceleration problem, warm-started as `mj_fwdConstraint` does, for models whose
//! option asks for PGS (Humanoid's). PGS stops after its iterations or when a sweep improves the
//! dual cost by less than the tolerance, short of the minimiser [`crate::mujoco::solver`] finds:
//! to give MuJoCo's numbers it has to take MuJoCo's path there, the same start, the same sweep
//! order, the same momentum and the same stopping rule.
//!
//! The dual, over the forces f of the rows: min 1/2 f' AR f + f' b with AR = J M^-1 J' + R and
//! b = J qacc_smooth - aref, every row here (joint limits, pyramid edges) unilateral, f >= 0. The
//! acceleration is then qacc = qacc_smooth + M^-1 J' f.

use crate::data::Data;
use crate::model::Model;
use crate::mujoco::dynamics::solve_tree;
use crate::mujoco::solver::{dot, project_rows};

/// A change of a row's dual cost above this undoes the row's update (MuJoCo's costChange).
const COST_CHANGE_UNDO: f64 = 1e-10;

/// MuJoCo's PCG32 generator, seeded as its PGS seeds it: the sweep order is a fixed pseudo-random
/// sequence of permutations, the same every call.
struct Pcg32 {
    state: u64,
    inc: u64,
}

impl Pcg32 {
    fn mujocos() -> Self {
        let mut rng = Pcg32 { state: 0, inc: 1 };
        rng.next_u32();
        rng
    }

    fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6364136223846793005).wrapping_add(self.inc | 1);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Fisher-Yates from the back, as MuJoCo's shuffle_int.
    fn shuffle(&mut self, a: &mut [usize]) {
        for i in (1..a.len()).rev() {
            let j = (self.next_u32() % (i as u32 + 1)) as usize;
            a.swap(i, j);
        }
    }
}

/// Solve for `d.qacc`, `d.efc.force` and `d.qfrc_constraint` given `d.qacc_smooth`, the factored
/// mass matrix (`d.qld`), the rows and `d.qacc_warmstart` (the last step's acceleration).
pub fn solve(m: &Model, d: &mut Data) {
    let nv = m.nv;
    let nefc = d.efc.n;
    let s = &mut d.scratch;
    let e = &d.efc;
    s.rows_a.resize(nefc, 0.0);
    s.rows_b.resize(nefc, 0.0);
    s.arinv.resize(nefc, 0.0);
    s.force_prev.resize(nefc, 0.0);
    s.force_momentum.resize(nefc, 0.0);
    // AR = J M^-1 J' + R (mj_projectConstraint).
    project_rows(m, &d.qld, e, &mut s.w, &mut s.amat);
    let ar = &mut s.amat;
    for i in 0..nefc {
        ar[i * nefc + i] += e.r[i];
    }
    let b = &mut s.rows_b;
    for i in 0..nefc {
        b[i] = dot(&e.j[i * nv..(i + 1) * nv], &d.qacc_smooth) - e.aref[i];
    }
    // Warm start (mj_fwdConstraint's warmstart): the forces the last step's acceleration implies,
    // or none when those cost more than nothing. A non-finite warm start (after a blow-up the env
    // rolled back) is none, as after mj_resetData.
    let force = &mut s.rows_a;
    force.fill(0.0);
    if d.qacc_warmstart.iter().all(|x| x.is_finite()) {
        for i in 0..nefc {
            let jar = dot(&e.j[i * nv..(i + 1) * nv], &d.qacc_warmstart) - e.aref[i];
            if jar < 0.0 {
                force[i] = -e.d[i] * jar;
            }
        }
        let quad: f64 = (0..nefc).map(|i| force[i] * dot(&ar[i * nefc..(i + 1) * nefc], force)).sum();
        if dot(force, b) + 0.5 * quad > 0.0 {
            force.fill(0.0);
        }
    }
    // The sweeps (solPGS), with Nesterov's momentum and O'Donoghue-Candes restarts.
    for i in 0..nefc {
        s.arinv[i] = 1.0 / ar[i * nefc + i];
    }
    s.active.clear();
    s.active.extend(0..nefc);
    let mut rng = Pcg32::mujocos();
    // The stopping test's scale: MuJoCo 4.0.1 takes the mean of M's diagonal at the current state
    // (measured: its improvements over ours were meaninertia / mean diag M(q) before; the
    // engine_solver.c of 3.12 names stat.meaninertia, qpos0's).
    let mean_diag = (0..nv).map(|i| d.qm[i * nv + i]).sum::<f64>() / nv as f64;
    let scale = 1.0 / (mean_diag * nv.max(1) as f64);
    s.force_prev.copy_from_slice(force);
    let mut momentum_k: i64 = 0;
    for iter in 0..m.opt.iterations {
        let beta = if iter > 0 { (momentum_k - 1) as f64 / (momentum_k + 2) as f64 } else { 0.0 };
        if beta > 0.0 {
            for i in 0..nefc {
                let saved = force[i];
                force[i] = (force[i] + beta * (force[i] - s.force_prev[i])).max(0.0);
                s.force_prev[i] = saved;
            }
        } else {
            s.force_prev.copy_from_slice(force);
        }
        s.force_momentum.copy_from_slice(force);
        let mut improvement = 0.0;
        rng.shuffle(&mut s.active);
        for &i in s.active.iter() {
            let res = b[i] + dot(&ar[i * nefc..(i + 1) * nefc], force);
            let old = force[i];
            force[i] = (force[i] - res * s.arinv[i]).max(0.0);
            let delta = force[i] - old;
            let mut change = 0.5 * delta * delta * (1.0 / s.arinv[i]) + delta * res;
            if change > COST_CHANGE_UNDO {
                force[i] = old;
                change = 0.0;
            }
            improvement -= change;
        }
        improvement *= scale;
        let restart = iter > 0 && {
            let mut c = 0.0;
            for i in 0..nefc {
                c += (force[i] - s.force_momentum[i]) * (s.force_momentum[i] - s.force_prev[i]);
            }
            c < 0.0
        };
        momentum_k = if restart { 0 } else { momentum_k + 1 };
        if improvement < m.opt.tolerance {
            break;
        }
    }
    // Joint space (dualFinish): qfrc_constraint = J' f, qacc = qacc_smooth + M^-1 qfrc_constraint.
    d.qfrc_constraint.iter_mut().for_each(|v| *v = 0.0);
    for i in 0..nefc {
        for k in 0..nv {
            d.qfrc_constraint[k] += e.j[i * nv + k] * force[i];
        }
    }
    d.qacc.copy_from_slice(&d.qfrc_constraint);
    solve_tree(m, &d.qld, &mut d.qacc);
    for k in 0..nv {
        d.qacc[k] += d.qacc_smooth[k];
    }
    d.efc.force[..nefc].copy_from_slice(&force[..nefc]);
}
