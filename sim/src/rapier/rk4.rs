//! MuJoCo's RK4 on rapier ([`Stepping::Rk4`]): each of the four stages is one rapier substep from
//! the stage's state, whose velocity change over the substep is the constrained acceleration at
//! that state, read back in MuJoCo's coordinates and combined by MuJoCo's own tableau
//! ([`Rk4Stages`], the one the MuJoCo engine steps with).
//!
//! Why one substep gives the acceleration at the state: with explicit velocity-product forces
//! (patch 0001) and no damping inside the solve, the multibody's free velocity change over a
//! substep `dt` is `dt M⁻¹ (f - c)` at the substep's start, and MuJoCo's limit and contact rows
//! (patches 0003, 0004) converge to impulses with `J a + R f = aref` whatever `dt` is. So the
//! stage's acceleration is MuJoCo's forward dynamics at that state, up to how far the sweeps
//! converge; the joint damping is an explicit force here, as MuJoCo's RK4 takes it.

use super::{RapierEngine, Stepping};
use crate::model::{JointKind, Model};
use crate::mujoco::integrate::Rk4Stages;
use nalgebra::Vector3;

/// The buffers of the engine's RK4 step, kept between steps (the step allocates nothing).
#[derive(Clone, Default)]
pub(super) struct Rk4Buffers {
    stages: Rk4Stages,
    /// MuJoCo's state at the step's start and end; the last end is the quaternion sign the
    /// next start keeps (see [`RapierEngine::state`]).
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    /// The multibody's generalized velocities at a stage's start (rapier's coordinates).
    rapier_vel: Vec<f64>,
    /// The further generalized forces of the stage being evaluated.
    applied: Vec<f64>,
}

impl Rk4Buffers {
    pub(super) fn new(model: &Model, rapier_dofs: usize) -> Rk4Buffers {
        Rk4Buffers {
            stages: Rk4Stages::new(model),
            qpos: model.qpos0.clone(),
            qvel: vec![0.0; model.nv],
            rapier_vel: vec![0.0; rapier_dofs],
            applied: vec![0.0; model.nv],
        }
    }

    /// The state a [`RapierEngine::set_state`] gave, as the next step's start.
    pub(super) fn set_start(&mut self, qpos: &[f64], qvel: &[f64]) {
        if self.qpos.len() == qpos.len() {
            self.qpos.copy_from_slice(qpos);
            self.qvel.copy_from_slice(qvel);
        }
    }
}

impl RapierEngine {
    /// One RK4 timestep with controls `ctrl`; `applied(qpos, qvel, f)` writes each stage's
    /// further generalized forces (MuJoCo's `qfrc_applied`, the fluid's at the stage's state).
    pub(super) fn step_rk4(
        &mut self,
        model: &Model,
        ctrl: &[f64],
        mut applied: impl FnMut(&[f64], &[f64], &mut [f64]),
    ) {
        debug_assert_eq!(self.stepping, Stepping::Rk4);
        let mut b = std::mem::take(&mut self.rk4);
        self.state(model, &mut b.qpos, &mut b.qvel);
        let Rk4Buffers { stages, qpos, qvel, rapier_vel, applied: f } = &mut b;
        // Stage 0 is the step's start, the world's state already (read just above): only the
        // later stages write theirs.
        let mut stage = 0;
        stages.step(model, model.opt.timestep, (qpos, qvel), |q, v, a| {
            if stage > 0 {
                self.write_state(model, q, v);
            }
            stage += 1;
            applied(q, v, f);
            self.stage_acceleration(model, ctrl, (q, v), f, rapier_vel, a);
        });
        stages.end_state(model, model.opt.timestep, qpos, qvel);
        self.write_state(model, qpos, qvel);
        self.rk4 = b;
    }

    /// MuJoCo's acceleration `qacc` at the state (q, v) with controls `ctrl` and further forces
    /// `applied`: one rapier substep from the state, which the world holds already.
    fn stage_acceleration(
        &mut self,
        model: &Model,
        ctrl: &[f64],
        (q, v): (&[f64], &[f64]),
        applied: &[f64],
        rapier_vel: &mut [f64],
        qacc: &mut [f64],
    ) {
        // MuJoCo's joint damping at the stage's velocities: its RK4 takes it explicitly, and
        // the multibody's own damping is off.
        for k in 0..model.nv {
            self.force[k] = applied[k] - model.dof_damping[k] * v[k];
        }
        self.add_actuation_and_springs(model, ctrl);
        self.apply_forces(model);
        rapier_vel.copy_from_slice(self.robot.multibody().generalized_velocity().as_slice());
        self.run_pipeline();
        let dt = model.opt.timestep;
        let after = self.robot.multibody().generalized_velocity();
        for (k, &r) in self.robot.dof.iter().enumerate() {
            qacc[k] = (after[r] - rapier_vel[r]) / dt;
        }
        for j in model.joints.iter().filter(|j| j.kind == JointKind::Free) {
            // rapier's root velocity is its centre of mass's and its angular velocity, both in
            // world axes; MuJoCo's is its origin's (world) and its angular velocity in body
            // axes. Differentiated at the stage's state: v_o = v_c - w x r with r = R c moving
            // as w x r, and R^T w, whose derivative is R^T dw/dt (w x w = 0).
            let (a, d) = (j.qpos_adr, j.dof_adr);
            let rot = Self::root_rotation(q, a);
            let w = rot * Vector3::new(v[d + 3], v[d + 4], v[d + 5]);
            let r = self.root_com_offset(j.link, &rot);
            let a_com = Vector3::new(qacc[d], qacc[d + 1], qacc[d + 2]);
            let alpha = Vector3::new(qacc[d + 3], qacc[d + 4], qacc[d + 5]);
            let a_origin = a_com - alpha.cross(&r) - w.cross(&w.cross(&r));
            let alpha_local = rot.inverse() * alpha;
            qacc[d..d + 3].copy_from_slice(a_origin.as_slice());
            qacc[d + 3..d + 6].copy_from_slice(alpha_local.as_slice());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{max_difference, robot};
    use super::super::{RapierEngine, Stepping};

    /// A stage's acceleration is the MuJoCo engine's forward `qacc` at the stage's state, with
    /// contacts, limits, damping and a free root: each robot let fall onto the floor under
    /// moving controls by the MuJoCo engine (RK4), then one stage at 100 sweeps. Measured
    /// (relative to the largest |qacc|): Hopper 1.4e-10, Walker2d 4.7e-10, Ant 1.1e-11,
    /// HalfCheetah 6.4e-11, asserted at 1e-7; Humanoid 8.4e-4, asserted at 2e-3: its sphere foot
    /// on the floor takes a pyramid whose edge forces sum to 272.63 N against MuJoCo's 272.55
    /// (the capsule feet of the others match; a self-contact beside it is inactive in both, and
    /// the pyramid's frame set to MuJoCo's `mju_makeFrame` rule moved nothing: issue 44, to
    /// find). With one sweep
    /// the rows are far from converged (Walker2d's one contact aside: 2e-2 to 0.75).
    #[test]
    fn a_stage_is_mujocos_forward_acceleration() {
        for (name, settle) in
            [("hopper", 150), ("walker2d", 150), ("ant", 150), ("humanoid", 400), ("half_cheetah", 150)]
        {
            let mut m = robot(name);
            m.opt.integrator = crate::model::Integrator::Rk4;
            let mut d = crate::Data::new(&m);
            let q0 = m.qpos0.clone();
            crate::mujoco::set_state(&m, &mut d, &q0, &vec![0.0; m.nv]).expect("state");
            for k in 0..settle {
                for (i, c) in d.ctrl.iter_mut().enumerate() {
                    *c = 0.4 * (0.05 * k as f64 + i as f64).sin();
                }
                crate::mujoco::step(&m, &mut d);
            }
            crate::mujoco::forward(&m, &mut d);
            assert!(!d.contacts.is_empty(), "{name}: on the floor");
            let (q, v, ctrl) = (d.qpos.clone(), d.qvel.clone(), d.ctrl.clone());
            let scale = d.qacc.iter().fold(0.0f64, |w, x| w.max(x.abs()));
            let off = |sweeps: usize| {
                let mut r = RapierEngine::new(&m, 1).expect("rapier engine");
                r.set_stepping(&m, Stepping::Rk4).expect("rk4");
                r.set_iterations(sweeps);
                let (mut rapier_vel, mut a) = (vec![0.0; r.robot.multibody().ndofs()], vec![0.0; m.nv]);
                r.write_state(&m, &q, &v);
                r.stage_acceleration(&m, &ctrl, (&q, &v), &vec![0.0; m.nv], &mut rapier_vel, &mut a);
                max_difference(&a, &d.qacc) / scale
            };
            let (converged, one) = (off(100), off(1));
            eprintln!(
                "{name}: {} contacts, {} rows: qacc {converged:.1e} off at 100 sweeps, {one:.1e} at 1 (relative)",
                d.contacts.len(),
                d.efc.n
            );
            let bound = if name == "humanoid" { 2e-3 } else { 1e-7 };
            assert!(converged < bound, "{name}: a stage's qacc {converged:e} from MuJoCo's");
        }
    }
}
