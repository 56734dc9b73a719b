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

/// The buffers of one classic RK4 timestep over MuJoCo's state (MuJoCo's tableau, as
/// mj_RungeKutta): the start state, each stage's state, acceleration and rotation rates. Any
/// engine that can give the acceleration at a state steps with it: the MuJoCo engine by a
/// forward pass per stage, the rapier engine by one rapier substep per stage.
#[derive(Debug, Clone, Default)]
pub struct Rk4Stages {
    q0: Vec<f64>,
    v0: Vec<f64>,
    qk: [Vec<f64>; 4],
    vk: [Vec<f64>; 4],
    ak: [Vec<f64>; 4],
    /// The stages' rotation rates in the exponential's coordinates (free joints; RKMK).
    rk: [Vec<f64>; 4],
}

impl Rk4Stages {
    pub fn new(m: &Model) -> Rk4Stages {
        let (z, nq, nv) = (|n: usize| vec![0.0; n], m.nq, m.nv);
        Rk4Stages {
            q0: z(nq),
            v0: z(nv),
            qk: [z(nq), z(nq), z(nq), z(nq)],
            vk: [z(nv), z(nv), z(nv), z(nv)],
            ak: [z(nv), z(nv), z(nv), z(nv)],
            rk: [z(nv), z(nv), z(nv), z(nv)],
        }
    }

    /// The last stage's acceleration (where MuJoCo's next solve starts).
    pub fn last_acceleration(&self) -> &[f64] {
        &self.ak[3]
    }

    /// One timestep `h` from (qpos, qvel), written back into them: `acceleration(q, v, a)`
    /// writes the acceleration at the state (q, v) into `a`, once per stage, stage 0 first
    /// (at the start state itself). The start state is copied first, so the callback may
    /// overwrite what `qpos` and `qvel` came from (MuJoCo's stages run in `Data` itself).
    pub fn step(
        &mut self,
        m: &Model,
        h: f64,
        (qpos, qvel): (&[f64], &[f64]),
        acceleration: impl FnMut(&[f64], &[f64], &mut [f64]),
    ) {
        self.q0.copy_from_slice(qpos);
        self.v0.copy_from_slice(qvel);
        self.stages(m, h, acceleration);
    }

    /// The four stages from the start state in `q0`, `v0`.
    fn stages(&mut self, m: &Model, h: f64, mut acceleration: impl FnMut(&[f64], &[f64], &mut [f64])) {
        // MuJoCo's tableau: each stage uses only the previous one (A is diagonal below the diagonal).
        const A: [f64; 3] = [0.5, 0.5, 1.0];
        let nv = m.nv;
        let s = self;
        s.qk[0].copy_from_slice(&s.q0);
        s.vk[0].copy_from_slice(&s.v0);
        acceleration(&s.qk[0], &s.vk[0], &mut s.ak[0]);
        // Stage 0 starts at q0: theta = 0, so its rates are its angular velocity (only a free
        // joint's angular entries of the rates are read).
        s.rk[0].copy_from_slice(&s.v0);
        for i in 1..4 {
            let a = A[i - 1];
            for k in 0..nv {
                s.vk[i][k] = s.v0[k] + h * a * s.ak[i - 1][k];
            }
            rk_positions(m, &s.q0, &[&s.vk[i - 1]], &[&s.rk[i - 1]], &[a], h, false, &mut s.qk[i]);
            let (done, rest) = s.rk.split_at_mut(i);
            rkmk_rates(m, &done[i - 1], h * a, &s.vk[i], &mut rest[0]);
            acceleration(&s.qk[i], &s.vk[i], &mut s.ak[i]);
        }
    }

    /// The state at the end of the timestep `h` the last [`Rk4Stages::step`] took.
    pub fn end_state(&self, m: &Model, h: f64, qpos: &mut [f64], qvel: &mut [f64]) {
        const B: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];
        let s = self;
        for k in 0..m.nv {
            let abar = B[0] * s.ak[0][k] + B[1] * s.ak[1][k] + B[2] * s.ak[2][k] + B[3] * s.ak[3][k];
            qvel[k] = s.v0[k] + h * abar;
        }
        rk_positions(
            m,
            &s.q0,
            &[&s.vk[0], &s.vk[1], &s.vk[2], &s.vk[3]],
            &[&s.rk[0], &s.rk[1], &s.rk[2], &s.rk[3]],
            &B,
            h,
            true,
            qpos,
        );
    }
}

/// RK4 whose every stage is a full forward pass (collisions included) in `d` itself.
fn rk4(m: &Model, d: &mut Data) {
    let h = m.opt.timestep;
    let mut stages = std::mem::take(&mut d.rk4);
    stages.q0.copy_from_slice(&d.qpos);
    stages.v0.copy_from_slice(&d.qvel);
    stages.stages(m, h, |q, v, a| {
        d.qpos.copy_from_slice(q);
        d.qvel.copy_from_slice(v);
        forward(m, d);
        a.copy_from_slice(&d.qacc);
    });
    stages.end_state(m, h, &mut d.qpos, &mut d.qvel);
    // mj_advance: the next step's solver starts from the last stage's acceleration.
    d.qacc_warmstart.copy_from_slice(stages.last_acceleration());
    d.rk4 = stages;
}
