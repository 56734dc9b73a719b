//! One timestep on rapier: MuJoCo's generalized forces (gear motors, springs, `qfrc_applied`)
//! as wrench pairs on the bodies, then rapier's substepped pipeline.

use super::{RapierEngine, Stepping};
use crate::model::{JointKind, Model};
use nalgebra::Vector3;
use rapier3d_f64::prelude::*;

impl RapierEngine {
    /// One timestep with controls `ctrl` (and the stored `qfrc_applied`), as the engine's
    /// [`Stepping`] says.
    pub fn step(&mut self, model: &Model, ctrl: &[f64]) {
        match self.stepping {
            Stepping::Substeps => {
                self.force.copy_from_slice(&self.qfrc_applied);
                self.add_actuation_and_springs(model, ctrl);
                self.apply_forces(model);
                self.run_pipeline();
            }
            Stepping::Rk4 => {
                let applied = std::mem::take(&mut self.qfrc_applied);
                self.step_rk4(model, ctrl, |_, _, f| f.copy_from_slice(&applied));
                self.qfrc_applied = applied;
            }
        }
    }

    /// rapier's pipeline over one timestep, its substeps included, from the forces applied.
    pub(super) fn run_pipeline(&mut self) {
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.robot.bodies,
            &mut self.robot.colliders,
            &mut self.robot.impulse_joints,
            &mut self.robot.multibodies,
            &mut self.soft_bodies,
            &mut self.ccd,
            &self.pairs,
            &(),
        );
    }

    /// Actuator forces gear * clamp(ctrl) and joint springs, added to each dof's `force`.
    pub(super) fn add_actuation_and_springs(&mut self, model: &Model, ctrl: &[f64]) {
        for (a, &u) in model.actuators.iter().zip(ctrl) {
            let u = if a.ctrllimited { u.clamp(a.ctrlrange[0], a.ctrlrange[1]) } else { u };
            self.force[a.dof] += a.gear * u;
        }
        for j in model.joints.iter().filter(|j| j.stiffness != 0.0 && j.kind != JointKind::Free) {
            let h = self.robot.link_joint[j.link].expect("hinge/slide link has a multibody joint");
            let (mbj, id) = self.robot.multibodies.get(h).expect("multibody joint");
            let c = if j.kind == JointKind::Hinge { 3 } else { 0 };
            let q = mbj.link(id).expect("multibody link").joint.coords()[c] + j.qpos_ref;
            self.force[j.dof_adr] -= j.stiffness * (q - j.springref);
        }
    }

    /// The dofs' generalized forces as wrench pairs on the bodies (reset every step: rapier's user
    /// forces persist).
    pub(super) fn apply_forces(&mut self, model: &Model) {
        for &b in &self.robot.link_body {
            self.robot.bodies[b].reset_forces(false);
            self.robot.bodies[b].reset_torques(false);
        }
        for j in &model.joints {
            if j.kind == JointKind::Free {
                // MuJoCo's free-joint force: a force at the body origin (world axes) and a
                // torque in body axes; the root's parent is the world.
                let f = &self.force[j.dof_adr..j.dof_adr + 6];
                if f.iter().any(|&x| x != 0.0) {
                    let pose = self.robot.link_pose(j.link);
                    let b = &mut self.robot.bodies[self.robot.link_body[j.link]];
                    let torque = pose.rotation * Vector3::new(f[3], f[4], f[5]);
                    let o = pose.translation.vector;
                    b.add_force_at_point(Vector::new(f[0], f[1], f[2]), Vector::new(o.x, o.y, o.z), false);
                    b.add_torque(Vector::new(torque.x, torque.y, torque.z), false);
                }
                continue;
            }
            let f = self.force[j.dof_adr];
            if f == 0.0 {
                continue;
            }
            let (child, parent) = (self.robot.link_body[j.link], self.robot.link_body[model.links[j.link].parent]);
            let rot = self.robot.bodies[child].position().rotation;
            let a: Vector3<f64> = j.axis;
            let axis = rot * Vector::new(a.x, a.y, a.z);
            match j.kind {
                JointKind::Hinge => {
                    self.robot.bodies[child].add_torque(axis * f, false);
                    self.robot.bodies[parent].add_torque(-axis * f, false);
                }
                JointKind::Slide => {
                    let com = self.robot.bodies[child].center_of_mass();
                    self.robot.bodies[child].add_force(axis * f, false);
                    self.robot.bodies[parent].add_force_at_point(-axis * f, com, false);
                }
                JointKind::Free => unreachable!("handled above"),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{airborne_state, engine, mujoco_step, robot, step_error};
    use super::RapierEngine;
    use crate::derived::Derived;
    use nalgebra::Vector3;

    /// In free flight without gravity the whole robot's centre of mass moves on a straight line
    /// at constant speed, however its links spin (up to the integrator's error). Humanoid's torso
    /// has its centre of mass off its frame: with rapier's free root at the frame instead of the
    /// centre of mass, the centre of mass wanders off its line by orders of magnitude more than
    /// with the root at the centre of mass (docs/measurements.md, "The rapier engine's settings").
    /// With RK4 stepping the wander over 100 steps is the MuJoCo engine's own RK4 error (measured
    /// 6.5e-7 m for both, the two centres of mass 4.5e-12 m apart).
    #[test]
    fn free_flight_keeps_the_centre_of_mass_on_a_line() {
        let mut m = robot("humanoid");
        m.opt.gravity = Vector3::zeros();
        let (qpos, qvel) = airborne_state(&m);
        let mut r = engine(&m);
        r.set_state(&m, &qpos, &qvel);
        let mut d = crate::Data::new(&m);
        let mut der = Derived::new(&m);
        let mut com = |d: &mut crate::Data, q: &[f64]| {
            d.qpos.copy_from_slice(q);
            crate::kinematics::positions(&m, d);
            crate::derived::subtree_com(&m, d, &mut der);
            der.subtree_com[1]
        };
        let (mut q, mut v) = (qpos.clone(), qvel.clone());
        let c0 = com(&mut d, &qpos);
        r.step(&m, &vec![0.0; m.nu()]);
        r.state(&m, &mut q, &mut v);
        let c1 = com(&mut d, &q);
        let velocity = (c1 - c0) / m.opt.timestep;
        let mut worst: f64 = 0.0;
        for n in 2..=100 {
            r.step(&m, &vec![0.0; m.nu()]);
            r.state(&m, &mut q, &mut v);
            let predicted = c0 + velocity * (n as f64 * m.opt.timestep);
            worst = worst.max((com(&mut d, &q) - predicted).norm());
        }
        // The MuJoCo engine's own wander from the same start, for scale.
        let mut md = crate::Data::new(&m);
        crate::mujoco::set_state(&m, &mut md, &qpos, &qvel).expect("state");
        let mut dd = crate::Data::new(&m);
        let mut mujoco_worst: f64 = 0.0;
        let mut gap: f64 = 0.0;
        r.set_state(&m, &qpos, &qvel);
        for n in 1..=100 {
            crate::mujoco::step(&m, &mut md);
            r.step(&m, &vec![0.0; m.nu()]);
            r.state(&m, &mut q, &mut v);
            let mq = md.qpos.clone();
            let cm = com(&mut dd, &mq);
            let predicted = c0 + velocity * (n as f64 * m.opt.timestep);
            mujoco_worst = mujoco_worst.max((cm - predicted).norm());
            gap = gap.max((com(&mut d, &q) - cm).norm());
        }
        eprintln!("centre of mass off its line: rapier {worst:.2e} m, the MuJoCo engine {mujoco_worst:.2e} m, {gap:.2e} m apart");
        assert!(worst < 1e-4, "centre of mass off its line by {worst:e} m");
        assert!(gap < 1e-9, "rapier's centre of mass {gap:e} m from the MuJoCo engine's");
    }

    /// With the velocity-product forces explicit ([`Coriolis::Explicit`], vendor patch 0001) one
    /// rapier substep is the MuJoCo engine's Euler step: HalfCheetah in the air (no contact, every
    /// joint inside its range, every dof moving, random controls) to 1e-10 in qpos and qvel
    /// (measured 4e-13 and 4e-11); rapier's own semi-implicit step is 2.5e-4 and 2.5e-2 away.
    /// Issue 44, item 2.
    #[test]
    fn explicit_coriolis_is_mujocos_euler_step() {
        use super::super::Coriolis;
        let m = robot("half_cheetah");
        assert_eq!(m.opt.integrator, crate::model::Integrator::Euler);
        let mut qpos = m.qpos0.clone();
        qpos[1] += 5.0;
        for j in m.joints.iter().filter(|j| j.limited) {
            qpos[j.qpos_adr] =
                0.5 * (j.range[0] + j.range[1]) + 0.2 * (j.range[1] - j.range[0]) * (j.qpos_adr as f64).sin();
        }
        let qvel: Vec<f64> = (0..m.nv).map(|k| 2.0 * (1.3 * k as f64 + 0.4).cos()).collect();
        let ctrl: Vec<f64> = (0..m.nu()).map(|k| 0.9 * (2.1 * k as f64).sin()).collect();
        let d = mujoco_step(&m, &qpos, &qvel, &ctrl);
        assert_eq!(d.efc.n, 0, "no constraint row in the air");
        let error = |coriolis| {
            let mut r = RapierEngine::new(&m, 1).expect("rapier engine");
            r.set_coriolis(coriolis);
            step_error(&mut r, &m, (&qpos, &qvel), &ctrl, &d)
        };
        let (dq, dv) = error(Coriolis::Explicit);
        eprintln!("explicit: qpos {dq:.2e}, qvel {dv:.2e} from the MuJoCo engine");
        assert!(dq < 1e-10 && dv < 1e-10, "explicit: qpos {dq:e}, qvel {dv:e} from the MuJoCo engine");
        let (dq, dv) = error(Coriolis::Implicit);
        eprintln!("rapier's semi-implicit step: qpos {dq:.2e}, qvel {dv:.2e} from the MuJoCo engine");
        assert!(dv > 1e-6, "rapier's own step is not MuJoCo's Euler step: qvel {dv:e}");
    }

    /// The multibody's mass matrix (armature included) is the MuJoCo engine's `qM` on the robots
    /// whose rapier coordinates are MuJoCo's (slide and hinge dofs: HalfCheetah, Hopper,
    /// Walker2d, Swimmer, InvertedPendulum), at a bent state: `M⁻¹` column by column through the
    /// multibody's solve, with the tree assembly and factor (vendor patch 0005) and with rapier's
    /// dense one. The two agree to round-off (measured 1.3e-16 to 4.5e-15 relative to the largest
    /// entry); against the inverse of MuJoCo's matrix they are 1e-10 off (measured 1.5e-15 on
    /// InvertedPendulum, 8.7e-11 to 1.8e-10 on the others, whose extra joints on one MuJoCo body
    /// hang on links of `FRAME_LINK_MASS`, 1e-9 kg). Issue 44, item 5.
    #[test]
    fn mass_matrix_is_the_mujoco_engines() {
        use super::super::MassMatrix;
        for name in ["half_cheetah", "hopper", "walker2d", "swimmer", "inverted_pendulum"] {
            let m = robot(name);
            let (nv, mut qpos) = (m.nv, m.qpos0.clone());
            for j in &m.joints {
                let (mid, half) = if j.limited {
                    (0.5 * (j.range[0] + j.range[1]), 0.3 * (j.range[1] - j.range[0]))
                } else {
                    (0.0, 0.4)
                };
                qpos[j.qpos_adr] = mid + half * (1.0 + j.qpos_adr as f64).sin();
            }
            let mut d = crate::Data::new(&m);
            crate::mujoco::set_state(&m, &mut d, &qpos, &vec![0.0; nv]).expect("state");
            let mut l = d.qm.clone();
            assert!(crate::mujoco::dynamics::cholesky(&mut l, nv), "{name}: qM positive definite");
            let mujoco_inv: Vec<Vec<f64>> = (0..nv)
                .map(|c| {
                    let mut e = vec![0.0; nv];
                    e[c] = 1.0;
                    crate::mujoco::dynamics::cholesky_solve(&l, nv, &mut e);
                    e
                })
                .collect();
            let scale = mujoco_inv.iter().flatten().fold(0.0f64, |a, x| a.max(x.abs()));
            let inverse = |mass_matrix: MassMatrix| -> Vec<Vec<f64>> {
                let mut r = engine(&m);
                r.set_mass_matrix(mass_matrix);
                r.set_state(&m, &qpos, &vec![0.0; nv]);
                let dof = r.robot.dof.clone();
                let robot = &mut r.robot;
                let mb = robot.multibodies.get_multibody_mut(robot.multibody.expect("multibody")).expect("multibody");
                // Kinematics and the mass matrix at dt = 0 (no damping or spring terms).
                mb.dof_inverse_inertia(&robot.bodies);
                (0..nv)
                    .map(|c| {
                        let mut e = nalgebra::DVector::<f64>::zeros(mb.ndofs());
                        e[dof[c]] = 1.0;
                        mb.solve_augmented_mass(&mut e);
                        (0..nv).map(|r| e[dof[r]]).collect()
                    })
                    .collect()
            };
            let distance = |a: &[Vec<f64>], b: &[Vec<f64>]| {
                a.iter().flatten().zip(b.iter().flatten()).fold(0.0f64, |w, (x, y)| w.max((x - y).abs())) / scale
            };
            let (tree, dense) = (inverse(MassMatrix::Tree), inverse(MassMatrix::Dense));
            let (apart, off) = (distance(&tree, &dense), distance(&tree, &mujoco_inv));
            eprintln!("{name}: M⁻¹ tree vs dense {apart:.1e}, tree vs the MuJoCo engine's {off:.1e} (relative)");
            assert!(apart < 5e-13, "{name}: tree and dense M⁻¹ {apart:e} apart");
            assert!(off < 1e-8, "{name}: M⁻¹ {off:e} from the MuJoCo engine's");
        }
    }

    /// A violated joint limit pushes the joint out with real velocity, as MuJoCo's reference
    /// acceleration -B v - K r does (K r / B = 26 r /s for solref (0.02, 1)), not with a
    /// position-only correction: Ant in the air from rest with every ankle at 0, 0.52 rad below
    /// its limit. Rapier's stabilization pass would undo the push (docs/measurements.md, "The
    /// rapier engine's settings"); the MuJoCo engine's speed is printed alongside.
    #[test]
    fn violated_limits_push_with_real_velocity() {
        let mut m = robot("ant");
        m.opt.gravity = Vector3::zeros();
        let mut qpos = m.qpos0.clone();
        qpos[2] += 5.0;
        let j = m.joints.iter().find(|j| j.name == "ankle_1").expect("ankle_1");
        assert!(qpos[j.qpos_adr] < j.range[0] - 0.5);
        let mut r = engine(&m);
        r.set_state(&m, &qpos, &vec![0.0; m.nv]);
        let mut d = crate::Data::new(&m);
        crate::mujoco::set_state(&m, &mut d, &qpos, &vec![0.0; m.nv]).expect("state");
        let (mut q, mut v) = (qpos.clone(), vec![0.0; m.nv]);
        for _ in 0..3 {
            r.step(&m, &vec![0.0; m.nu()]);
            crate::mujoco::step(&m, &mut d);
        }
        r.state(&m, &mut q, &mut v);
        let (ours, mujoco) = (v[j.dof_adr], d.qvel[j.dof_adr]);
        eprintln!("ankle_1 after 3 timesteps: rapier {ours:.3} rad/s, MuJoCo engine {mujoco:.3} rad/s");
        assert!(ours > 5.0, "rapier's ankle leaves its violated limit at {ours} rad/s");
    }
}

#[cfg(test)]
mod free_flight_tests {
    use super::super::testing::{airborne_state, mujoco_step, robot, step_error};
    use super::super::Positions;
    use super::RapierEngine;

    /// The robots with a free root in free flight (every joint inside its range, every dof
    /// moving, random controls) on MuJoCo's Euler integrator: one rapier substep with Euler
    /// positions is the MuJoCo engine's step. Measured: Ant 1.3e-13 / 2.7e-11 in qpos / qvel;
    /// Humanoid 5.6e-8 / 2.0e-5, all of it in the root's linear velocity (every other dof within
    /// 2e-10): rapier steps the root's centre of mass, MuJoCo its frame origin, 3.5 cm apart on
    /// Humanoid's torso (on Ant's they coincide), and the two semi-implicit steps differ by
    /// h^2 terms in w x (w x r) (at rest it shrinks ~6x per halving of h). Asserted at 10x.
    /// Issue 44, item 5.
    #[test]
    fn free_flight_is_mujocos_euler_step() {
        for (name, qpos_bound, qvel_bound) in [("ant", 1e-10, 1e-9), ("humanoid", 6e-7, 2e-4)] {
            let mut m = robot(name);
            m.opt.integrator = crate::model::Integrator::Euler;
            let (qpos, qvel) = airborne_state(&m);
            let ctrl: Vec<f64> = (0..m.nu()).map(|k| 0.9 * (2.1 * k as f64).sin()).collect();
            let d = mujoco_step(&m, &qpos, &qvel, &ctrl);
            assert_eq!(d.efc.n, 0, "{name}: no constraint row in the air");
            let mut r = RapierEngine::new(&m, 1).expect("rapier engine");
            r.set_positions(Positions::Euler);
            let (dq, dv) = step_error(&mut r, &m, (&qpos, &qvel), &ctrl, &d);
            eprintln!("{name} in the air: qpos {dq:.2e}, qvel {dv:.2e} from the MuJoCo engine's Euler step");
            assert!(dq < qpos_bound && dv < qvel_bound, "{name}: qpos {dq:e}, qvel {dv:e}");
        }
    }
}
