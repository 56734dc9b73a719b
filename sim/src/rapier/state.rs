//! MuJoCo's state (qpos, qvel) in and out of rapier's multibody: joint coordinates through the
//! bridge's dof map, and a free root's velocity converted between MuJoCo's (the body origin's,
//! world axes; angular velocity in body axes) and rapier's (centre of mass, world axes).

use super::RapierEngine;
use crate::model::{JointKind, Model};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

impl RapierEngine {
    /// The free root's rotation in `qpos` (its quaternion at `adr + 3`).
    pub(super) fn root_rotation(qpos: &[f64], adr: usize) -> UnitQuaternion<f64> {
        UnitQuaternion::from_quaternion(Quaternion::new(qpos[adr + 3], qpos[adr + 4], qpos[adr + 5], qpos[adr + 6]))
    }

    /// The free root's centre-of-mass offset from its origin, world axes, at rotation `rot`.
    pub(super) fn root_com_offset(&self, link: usize, rot: &UnitQuaternion<f64>) -> Vector3<f64> {
        rot * self.robot.frame_shift[link]
    }

    /// Set the state from MuJoCo's qpos and qvel.
    pub fn set_state(&mut self, model: &Model, qpos: &[f64], qvel: &[f64]) {
        self.write_state(model, qpos, qvel);
        self.rk4.set_start(qpos, qvel);
    }

    /// Put MuJoCo's qpos and qvel into the multibody.
    pub(super) fn write_state(&mut self, model: &Model, qpos: &[f64], qvel: &[f64]) {
        self.robot.set_qpos(model, qpos);
        let mut root = None;
        for j in model.joints.iter().filter(|j| j.kind == JointKind::Free) {
            let (a, v) = (j.qpos_adr, j.dof_adr);
            let rot = Self::root_rotation(qpos, a);
            let w_world = rot * Vector3::new(qvel[v + 3], qvel[v + 4], qvel[v + 5]);
            let v_com =
                Vector3::new(qvel[v], qvel[v + 1], qvel[v + 2]) + w_world.cross(&self.root_com_offset(j.link, &rot));
            root = Some((v, v_com, w_world));
        }
        let mi = self.robot.multibody.expect("the robot is one multibody");
        let mb = self.robot.multibodies.get_multibody_mut(mi).expect("multibody");
        let mut vel = mb.generalized_velocity_mut();
        for (k, &r) in self.robot.dof.iter().enumerate() {
            vel[r] = qvel[k];
        }
        if let Some((v, v_com, w_world)) = root {
            for k in 0..3 {
                vel[self.robot.dof[v + k]] = v_com[k];
                vel[self.robot.dof[v + 3 + k]] = w_world[k];
            }
        }
    }

    /// MuJoCo's qpos and qvel of the current state.
    pub fn state(&self, model: &Model, qpos: &mut [f64], qvel: &mut [f64]) {
        let mb = self.robot.multibody();
        let v = mb.generalized_velocity();
        for j in &model.joints {
            if j.kind == JointKind::Free {
                self.free_root_state(j, &v, qpos, qvel);
                continue;
            }
            let h = self.robot.link_joint[j.link].expect("hinge/slide link has a multibody joint");
            let (mbj, id) = self.robot.multibodies.get(h).expect("multibody joint");
            let joint = &mbj.link(id).expect("multibody link").joint;
            let c = if j.kind == JointKind::Hinge { 3 } else { 0 };
            qpos[j.qpos_adr] = joint.coords()[c] + j.qpos_ref;
            qvel[j.dof_adr] = v[self.robot.dof[j.dof_adr]];
        }
    }

    /// MuJoCo's qpos and qvel of the free root `j` from its rapier body and velocities `v`. The
    /// quaternion keeps the sign of the one in `qpos` (both are the same rotation; MuJoCo's own
    /// integration never flips it, and observations read its components).
    fn free_root_state(
        &self,
        j: &crate::model::Joint,
        v: &nalgebra::DVectorView<f64>,
        qpos: &mut [f64],
        qvel: &mut [f64],
    ) {
        let (a, d) = (j.qpos_adr, j.dof_adr);
        let pose = self.robot.link_pose(j.link);
        let mut q = *pose.rotation.quaternion();
        let prev = Quaternion::new(qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6]);
        if q.dot(&prev) < 0.0 {
            q = -q;
        }
        qpos[a..a + 3].copy_from_slice(pose.translation.vector.as_slice());
        qpos[a + 3..a + 7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
        let r = |k: usize| v[self.robot.dof[d + k]];
        let (v_com, w_world) = (Vector3::new(r(0), r(1), r(2)), Vector3::new(r(3), r(4), r(5)));
        let v_origin = v_com - w_world.cross(&self.root_com_offset(j.link, &pose.rotation));
        let w_local = pose.rotation.inverse() * w_world;
        qvel[d..d + 3].copy_from_slice(v_origin.as_slice());
        qvel[d + 3..d + 6].copy_from_slice(w_local.as_slice());
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{airborne_state, engine, robot};

    /// MuJoCo's free-joint state (origin velocity in world axes, angular velocity in body axes)
    /// survives the conversion to rapier's (centre of mass, world axes) and back.
    #[test]
    fn free_root_state_round_trips() {
        for name in ["ant", "humanoid"] {
            let m = robot(name);
            let (qpos, qvel) = airborne_state(&m);
            let mut r = engine(&m);
            r.set_state(&m, &qpos, &qvel);
            let (mut q, mut v) = (qpos.clone(), qvel.clone());
            q.iter_mut().chain(v.iter_mut()).for_each(|x| *x = 0.0);
            q[3] = 1.0;
            r.state(&m, &mut q, &mut v);
            let err = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            assert!(
                err(&q, &qpos) < 1e-12 && err(&v, &qvel) < 1e-12,
                "{name}: {:e} {:e}",
                err(&q, &qpos),
                err(&v, &qvel)
            );
        }
    }

    /// A state set on a world that has stepped elsewhere steps as from a new world: the
    /// colliders follow the set state (`RapierRobot::sync_colliders`). Ant: a world stepped 40
    /// timesteps in the air, then set to a state with a foot on the floor and stepped once,
    /// against a new world set to it (measured 2.8e-17 in qpos, 0 in qvel; 3.8e-4 and 0.12
    /// rad/s before the colliders followed, their contacts where the last step left them).
    #[test]
    fn a_set_state_moves_the_colliders() {
        let m = robot("ant");
        let mut d = crate::Data::new(&m);
        let q0 = m.qpos0.clone();
        crate::mujoco::set_state(&m, &mut d, &q0, &vec![0.0; m.nv]).expect("state");
        for k in 0..150 {
            d.ctrl.iter_mut().enumerate().for_each(|(i, c)| *c = 0.4 * (0.05 * k as f64 + i as f64).sin());
            crate::mujoco::step(&m, &mut d);
        }
        crate::mujoco::forward(&m, &mut d);
        assert!(!d.contacts.is_empty(), "a foot on the floor");
        let ctrl = d.ctrl.clone();
        let step_from = |r: &mut super::RapierEngine| {
            r.set_state(&m, &d.qpos, &d.qvel);
            r.step(&m, &ctrl);
            let (mut q, mut v) = (d.qpos.clone(), d.qvel.clone());
            r.state(&m, &mut q, &mut v);
            (q, v)
        };
        let mut used = engine(&m);
        let (qpos, qvel) = airborne_state(&m);
        used.set_state(&m, &qpos, &qvel);
        for _ in 0..40 {
            used.step(&m, &ctrl);
        }
        let (q_used, v_used) = step_from(&mut used);
        let (q_new, v_new) = step_from(&mut engine(&m));
        let err = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        let (dq, dv) = (err(&q_used, &q_new), err(&v_used, &v_new));
        eprintln!("a stepped world set to a state: qpos {dq:.1e}, qvel {dv:.1e} from a new world's step");
        assert!(dq < 1e-12 && dv < 1e-10, "qpos {dq:e}, qvel {dv:e}");
    }
}
