//! Time stepping as MuJoCo's mj_step: a forward pass, then Euler (semi-implicit, with implicit
//! joint damping) or classic RK4 whose every stage is a full forward pass (collisions included).
//! After an RK4 step the derived quantities in `Data` are those of the last stage, as in MuJoCo.

use crate::data::Data;
use crate::model::{Integrator, JointKind, Model};
use crate::mujoco::dynamics::{factor_tree, solve_tree};
use crate::mujoco::forward::forward;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// qpos <- qpos0 integrated with velocity `v` for time `h` (quaternions by the body-frame angular velocity).
pub fn integrate_pos(m: &Model, qpos0: &[f64], v: &[f64], h: f64, out: &mut [f64]) {
    for j in &m.joints {
        let (a, b) = (j.qpos_adr, j.dof_adr);
        match j.kind {
            JointKind::Hinge | JointKind::Slide => out[a] = qpos0[a] + h * v[b],
            JointKind::Free => {
                for k in 0..3 {
                    out[a + k] = qpos0[a + k] + h * v[b + k];
                }
                let q = UnitQuaternion::from_quaternion(Quaternion::new(
                    qpos0[a + 3],
                    qpos0[a + 4],
                    qpos0[a + 5],
                    qpos0[a + 6],
                ));
                let w = Vector3::new(v[b + 3], v[b + 4], v[b + 5]);
                let r = q * UnitQuaternion::from_scaled_axis(w * h);
                out[a + 3] = r.w;
                out[a + 4] = r.i;
                out[a + 5] = r.j;
                out[a + 6] = r.k;
            }
        }
    }
}

/// Advance one physics timestep.
pub fn step(m: &Model, d: &mut Data) {
    match m.opt.integrator {
        Integrator::Euler => euler(m, d),
        Integrator::Rk4 => rk4(m, d),
    }
    d.time += m.opt.timestep;
}

fn euler(m: &Model, d: &mut Data) {
    forward(m, d);
    // mj_advance: the next step's solver starts from this forward pass's acceleration (before
    // the implicit damping, which MuJoCo applies to a copy).
    d.qacc_warmstart.copy_from_slice(&d.qacc);
    let nv = m.nv;
    let h = m.opt.timestep;
    if m.dof_damping.iter().any(|&b| b > 0.0) {
        // qacc = (M + h diag(damping))^-1 (qfrc_smooth + qfrc_constraint).
        let s = &mut d.scratch;
        s.h.copy_from_slice(&d.qm);
        for k in 0..nv {
            s.h[k * nv + k] += h * m.dof_damping[k];
            s.nv_a[k] =
                d.qfrc_applied[k] + d.qfrc_actuator[k] + d.qfrc_passive[k] - d.qfrc_bias[k] + d.qfrc_constraint[k];
        }
        if factor_tree(m, &mut s.h) {
            solve_tree(m, &s.h, &mut s.nv_a);
            d.qacc.copy_from_slice(&s.nv_a);
        }
    }
    for k in 0..nv {
        d.qvel[k] += h * d.qacc[k];
    }
    d.scratch.q0.copy_from_slice(&d.qpos);
    let q0 = std::mem::take(&mut d.scratch.q0);
    integrate_pos(m, &q0, &d.qvel, h, &mut d.qpos);
    d.scratch.q0 = q0;
}

/// RK4 position update: out = q0 + h * sum_j w_j * v_j for hinge, slide and a free joint's
/// position; a free joint's orientation as MuJoCo 4.0.1 integrates it, Runge-Kutta-Munthe-Kaas:
/// out = q0 (x) exp(theta) with theta = h * sum_j w_j * k_j, where k_j, the stage's rotation rate
/// in the exponential's coordinates, is `rkmk_rates` of the stage (measured against mj_RungeKutta
/// on a lone tumbling body: its last stage and its final state to the bit; the stages as plain
/// vectors along qdot = 1/2 q (x) w leave 4e-7 in the last stage, on the rotation manifold with
/// the mean rate 3e-7 in the final state). Only the final update is normalised.
fn rk_positions(
    m: &Model,
    q0: &[f64],
    vs: &[&[f64]],
    ks: &[&[f64]],
    w: &[f64],
    h: f64,
    normalize: bool,
    out: &mut [f64],
) {
    for j in &m.joints {
        let (a, b) = (j.qpos_adr, j.dof_adr);
        let nlin = match j.kind {
            JointKind::Hinge | JointKind::Slide => 1,
            JointKind::Free => 3,
        };
        for k in 0..nlin {
            let mut x = q0[a + k];
            for (v, wt) in vs.iter().zip(w) {
                x += h * wt * v[b + k];
            }
            out[a + k] = x;
        }
        if j.kind == JointKind::Free {
            let mut theta = Vector3::zeros();
            for (kj, wt) in ks.iter().zip(w) {
                theta += Vector3::new(kj[b + 3], kj[b + 4], kj[b + 5]) * (h * wt);
            }
            let q = Quaternion::new(q0[a + 3], q0[a + 4], q0[a + 5], q0[a + 6])
                * UnitQuaternion::from_scaled_axis(theta).into_inner();
            let n = q.norm();
            let q = if !normalize {
                q
            } else if n > 0.0 {
                q / n
            } else {
                Quaternion::new(1.0, 0.0, 0.0, 0.0)
            };
            out[a + 3] = q.w;
            out[a + 4] = q.i;
            out[a + 5] = q.j;
            out[a + 6] = q.k;
        }
    }
}

/// A stage's rotation rates in the exponential's coordinates (RKMK): for each free joint, with
/// theta = `step` * (the stage before's rates), the stage's rotation from q0, and w its angular
/// velocity (body frame), k = dexp^-1_theta(w) = w + 1/2 theta x w + c theta x (theta x w),
/// c = (1 - (t/2) cot(t/2)) / t^2 (t = |theta|; its limit 1/12 at 0). Only a free joint's
/// angular entries of `out` are written.
fn rkmk_rates(m: &Model, prev: &[f64], step: f64, v: &[f64], out: &mut [f64]) {
    for j in &m.joints {
        if j.kind != JointKind::Free {
            continue;
        }
        let b = j.dof_adr + 3;
        let th = Vector3::new(prev[b], prev[b + 1], prev[b + 2]) * step;
        let w = Vector3::new(v[b], v[b + 1], v[b + 2]);
        let t = th.norm();
        let c = if t > 1e-4 { (1.0 - 0.5 * t / (0.5 * t).tan()) / (t * t) } else { 1.0 / 12.0 + t * t / 720.0 };
        let thw = th.cross(&w);
        let k = w + thw * 0.5 + th.cross(&thw) * c;
        out[b] = k.x;
        out[b + 1] = k.y;
        out[b + 2] = k.z;
    }
}

fn rk4(m: &Model, d: &mut Data) {
    // MuJoCo's tableau: each stage uses only the previous one (A is diagonal below the diagonal).
    const A: [f64; 3] = [0.5, 0.5, 1.0];
    const B: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];
    let nv = m.nv;
    let h = m.opt.timestep;
    forward(m, d);
    let mut s = std::mem::take(&mut d.scratch);
    s.q0.copy_from_slice(&d.qpos);
    s.v0.copy_from_slice(&d.qvel);
    s.qk[0].copy_from_slice(&d.qpos);
    s.vk[0].copy_from_slice(&d.qvel);
    s.ak[0].copy_from_slice(&d.qacc);
    // Stage 0 starts at q0: theta = 0, so its rates are its angular velocity (only a free
    // joint's angular entries of the rates are read).
    s.rk[0].copy_from_slice(&d.qvel);
    for i in 1..4 {
        let a = A[i - 1];
        for k in 0..nv {
            s.vk[i][k] = s.v0[k] + h * a * s.ak[i - 1][k];
        }
        rk_positions(m, &s.q0, &[&s.vk[i - 1]], &[&s.rk[i - 1]], &[a], h, false, &mut s.qk[i]);
        let (done, rest) = s.rk.split_at_mut(i);
        rkmk_rates(m, &done[i - 1], h * a, &s.vk[i], &mut rest[0]);
        d.qpos.copy_from_slice(&s.qk[i]);
        d.qvel.copy_from_slice(&s.vk[i]);
        d.scratch = std::mem::take(&mut s);
        forward(m, d);
        s = std::mem::take(&mut d.scratch);
        s.ak[i].copy_from_slice(&d.qacc);
    }
    for k in 0..nv {
        let abar = B[0] * s.ak[0][k] + B[1] * s.ak[1][k] + B[2] * s.ak[2][k] + B[3] * s.ak[3][k];
        d.qvel[k] = s.v0[k] + h * abar;
    }
    rk_positions(
        m,
        &s.q0,
        &[&s.vk[0], &s.vk[1], &s.vk[2], &s.vk[3]],
        &[&s.rk[0], &s.rk[1], &s.rk[2], &s.rk[3]],
        &B,
        h,
        true,
        &mut d.qpos,
    );
    // mj_advance: the next step's solver starts from the last stage's acceleration.
    d.qacc_warmstart.copy_from_slice(&s.ak[3]);
    d.scratch = s;
}
