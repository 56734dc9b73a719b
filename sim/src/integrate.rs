//! Time stepping as MuJoCo's mj_step: a forward pass, then Euler (semi-implicit, with implicit
//! joint damping) or classic RK4 whose every stage is a full forward pass (collisions included).
//! After an RK4 step the derived quantities in `Data` are those of the last stage, as in MuJoCo.

use crate::data::Data;
use crate::dynamics::{cholesky, cholesky_solve};
use crate::forward::forward;
use crate::model::{Integrator, JointKind, Model};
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
                let q = UnitQuaternion::from_quaternion(Quaternion::new(qpos0[a + 3], qpos0[a + 4], qpos0[a + 5], qpos0[a + 6]));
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
    let nv = m.nv;
    let h = m.opt.timestep;
    if m.dof_damping.iter().any(|&b| b > 0.0) {
        // qacc = (M + h diag(damping))^-1 (qfrc_smooth + qfrc_constraint).
        let s = &mut d.scratch;
        s.h.copy_from_slice(&d.qm);
        for k in 0..nv {
            s.h[k * nv + k] += h * m.dof_damping[k];
            s.nv_a[k] = d.qfrc_applied[k] + d.qfrc_actuator[k] + d.qfrc_passive[k] - d.qfrc_bias[k] + d.qfrc_constraint[k];
        }
        if cholesky(&mut s.h, nv) {
            cholesky_solve(&s.h, nv, &mut s.nv_a);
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

fn rk4(m: &Model, d: &mut Data) {
    const A: [f64; 3] = [0.5, 0.5, 1.0];
    const B: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];
    let nv = m.nv;
    let h = m.opt.timestep;
    let mut s = std::mem::take(&mut d.scratch);
    s.q0.copy_from_slice(&d.qpos);
    s.v0.copy_from_slice(&d.qvel);
    d.scratch = std::mem::take(&mut s);
    forward(m, d);
    let mut s = std::mem::take(&mut d.scratch);
    s.vk[0].copy_from_slice(&s.v0);
    s.ak[0].copy_from_slice(&d.qacc);
    for i in 1..4 {
        let a = A[i - 1];
        // Stage i uses only the previous stage (the tableau is diagonal).
        for k in 0..nv {
            s.vk[i][k] = s.v0[k] + h * a * s.ak[i - 1][k];
        }
        integrate_pos(m, &s.q0, &s.vk[i - 1], a * h, &mut d.qpos);
        d.qvel.copy_from_slice(&s.vk[i]);
        d.scratch = std::mem::take(&mut s);
        forward(m, d);
        s = std::mem::take(&mut d.scratch);
        s.ak[i].copy_from_slice(&d.qacc);
    }
    for k in 0..nv {
        let vbar = B[0] * s.vk[0][k] + B[1] * s.vk[1][k] + B[2] * s.vk[2][k] + B[3] * s.vk[3][k];
        let abar = B[0] * s.ak[0][k] + B[1] * s.ak[1][k] + B[2] * s.ak[2][k] + B[3] * s.ak[3][k];
        s.nv_a[k] = vbar;
        d.qvel[k] = s.v0[k] + h * abar;
    }
    integrate_pos(m, &s.q0, &s.nv_a, h, &mut d.qpos);
    d.scratch = s;
}

