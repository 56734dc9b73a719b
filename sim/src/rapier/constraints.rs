//! Where the rapier engine's constraint forces come from: rapier's own joint limits and
//! contacts, or, as a diagnostic (issue 44, item 3), the MuJoCo engine's.

use super::RapierEngine;
use crate::model::{Joint, JointKind, Model};
use rapier3d_f64::prelude::{
    ContactImpedance, GenericJoint, IntegrationParameters, JointAxesMask, LimitImpedance, Vector,
};

/// The source of the constraint forces. [`Constraints::Mujoco`] is a measuring instrument, not
/// a physics: each step the MuJoCo engine's forward pass at the step's start state gives its
/// constraint forces (`qfrc_constraint`: limits and contacts, solved with MuJoCo's impedance),
/// which act on rapier's multibody as generalized forces held over the timestep, with rapier's
/// joint limits and contacts switched off. What error is left on the replay is rapier's
/// integration of everything else; the difference to [`Constraints::Rapier`] is its constraint
/// model's share.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Constraints {
    /// rapier's joint limits and contacts (soft constraints mapped from solref/solimp).
    #[default]
    Rapier,
    /// The MuJoCo engine's constraint forces at the step's start, as generalized forces.
    Mujoco,
}

named_choices!(Constraints, "constraint source", { Rapier => "rapier", Mujoco => "mujoco" });

/// How rapier's joint-limit rows are made: rapier's soft rows (a spring-damper mapped from
/// solref/solimp, [`super::softness`]) or MuJoCo's (vendor patch 0003,
/// `GenericJoint::limit_impedance`: impedance d(r) from solimp, regulariser R, reference
/// acceleration aref, active within the margin).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Limits {
    /// rapier's soft rows.
    Soft,
    /// MuJoCo's rows: the engine's default, closer to MuJoCo on every task with limits
    /// (docs/measurements.md 2026-12-24).
    #[default]
    Mujoco,
}

named_choices!(Limits, "joint-limit rows", { Soft => "soft", Mujoco => "mujoco" });

/// How rapier's contact rows are made: rapier's (speculative rows, a spring-damper softness
/// mapped from solref/solimp, a circular friction cap) or MuJoCo's (vendor patch 0004,
/// `Collider::set_contact_impedance`: per point, unilateral rows along the edges of the
/// pyramidal friction cone, impedance d(r), regulariser R and reference acceleration aref,
/// active within the pair's margin).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Contacts {
    /// rapier's contact constraints.
    Soft,
    /// MuJoCo's rows: the engine's default, closer to MuJoCo on every contact task but Ant's
    /// median (docs/measurements.md 2026-12-24, "MuJoCo's contact rows").
    #[default]
    Mujoco,
}

named_choices!(Contacts, "contact rows", { Soft => "soft", Mujoco => "mujoco" });

impl RapierEngine {
    /// Make the contact rows as `contacts` says (every collider). MuJoCo's rows take each geom's
    /// solref, solimp and `margin - gap` (mixed per pair in rapier as MuJoCo mixes them), its
    /// body's translational `invweight0` (the ground's is 0) and the model's impratio; the
    /// margin takes the place of rapier's contact skin.
    pub fn set_contacts(&mut self, model: &Model, contacts: Contacts) {
        // rapier keeps a manifold's points within its prediction distance: MuJoCo's rows need
        // every point below its pair's margin (2 cm for Ant), with room to spare.
        let widest = model.pairs.iter().map(|p| p.margin - p.gap).fold(0.0, f64::max);
        let default = IntegrationParameters::default().normalized_prediction_distance;
        self.params.normalized_prediction_distance = match contacts {
            Contacts::Soft => default,
            Contacts::Mujoco => default.max(widest + 0.01),
        };
        for (g, (_, c)) in model.geoms.iter().zip(self.robot.colliders.iter_mut()) {
            match contacts {
                Contacts::Soft => {
                    c.set_contact_impedance(None);
                    c.set_contact_skin(g.margin - g.gap);
                }
                Contacts::Mujoco => {
                    c.set_contact_skin(0.0);
                    c.set_contact_impedance(Some(ContactImpedance {
                        solref: g.solref,
                        solimp: g.solimp,
                        margin: g.margin - g.gap,
                        min_timeconst: 2.0 * model.opt.timestep,
                        inv_weight: if g.body == 0 { 0.0 } else { model.bodies[g.body].invweight0[0] },
                        impratio: model.opt.impratio,
                        frictionless: g.condim == 1,
                        // MuJoCo's frame for a capsule on a plane: along the capsule's axis
                        // (the collider's z, `capsule_z`).
                        tangent_axis: matches!(g.shape, crate::model::Shape::Capsule { .. }).then_some(Vector::Z),
                    }));
                }
            }
        }
    }

    /// Make the joint-limit rows as `limits` says (every limited hinge and slide).
    pub fn set_limits(&mut self, model: &Model, limits: Limits) {
        for j in model.joints.iter().filter(|j| j.limited && j.kind != JointKind::Free) {
            self.joint_data_mut(j).limit_impedance = match limits {
                Limits::Soft => None,
                Limits::Mujoco => Some(LimitImpedance {
                    solref: j.solref_limit,
                    solimp: j.solimp_limit,
                    margin: j.margin,
                    min_timeconst: 2.0 * model.opt.timestep,
                    inv_weight: model.dof_invweight0[j.dof_adr],
                }),
            };
        }
    }

    /// Take the constraint forces from `constraints`: with [`Constraints::Mujoco`] rapier's
    /// joint limits and contact pairs are off and [`RapierEngine::step_data`] applies the MuJoCo
    /// engine's; [`Constraints::Rapier`] turns rapier's back on.
    pub fn set_constraints(&mut self, model: &Model, constraints: Constraints) {
        let rapier = constraints == Constraints::Rapier;
        self.mujoco_constraints = !rapier;
        self.pairs.enabled = rapier;
        for j in model.joints.iter().filter(|j| j.limited && j.kind != JointKind::Free) {
            let axis = if j.kind == JointKind::Hinge { JointAxesMask::ANG_X } else { JointAxesMask::LIN_X };
            self.joint_data_mut(j).limit_axes.set(axis, rapier);
        }
    }

    /// The rapier joint of hinge or slide `j`.
    fn joint_data_mut(&mut self, j: &Joint) -> &mut GenericJoint {
        let h = self.robot.link_joint[j.link].expect("hinge/slide link has a multibody joint");
        let (mb, id) = self.robot.multibodies.get_mut(h).expect("multibody joint");
        &mut mb.link_mut(id).expect("multibody link").joint.data
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{engine, max_difference, mujoco_step, robot, step_error};
    use super::{Constraints, Limits};

    /// With the MuJoCo engine's constraint forces, HalfCheetah (MuJoCo's Euler, which holds
    /// the constraint forces of the step's start over the step) pressed into the floor takes the
    /// MuJoCo engine's timestep to round-off: its one rapier substep with explicit
    /// velocity-product forces is that Euler step (measured 1.5e-12 in qpos, 1.5e-10 in qvel
    /// beside contact forces of 1.2e3). With rapier's own contact constraints it is far off (the
    /// engine's default, MuJoCo's rows inside rapier, is 2.3e-6 away since patch 0007).
    #[test]
    fn mujoco_constraint_forces_give_mujocos_euler_step() {
        let m = robot("half_cheetah");
        let mut qpos = m.qpos0.clone();
        qpos[1] -= 0.15;
        let qvel: Vec<f64> = (0..m.nv).map(|k| 0.3 * (1.7 * k as f64).cos()).collect();
        let ctrl: Vec<f64> = (0..m.nu()).map(|k| 0.8 * (2.3 * k as f64).sin()).collect();
        let d = mujoco_step(&m, &qpos, &qvel, &ctrl);
        let pushed = d.qfrc_constraint.iter().map(|f| f.abs()).fold(0.0, f64::max);
        assert!(pushed > 1.0, "the floor pushes: {:?}", d.qfrc_constraint);
        let error = |constraints: Constraints, contacts: super::Contacts| -> (f64, f64) {
            let mut r = engine(&m);
            r.set_contacts(&m, contacts);
            r.set_constraints(&m, constraints);
            r.set_state(&m, &qpos, &qvel);
            let mut ours = crate::Data::new(&m);
            crate::mujoco::set_state(&m, &mut ours, &qpos, &qvel).expect("state");
            ours.ctrl.copy_from_slice(&ctrl);
            r.step_data(&m, &mut ours);
            let dq = max_difference(&ours.qpos, &d.qpos);
            let dv = max_difference(&ours.qvel, &d.qvel);
            (dq, dv)
        };
        let (dq, dv) = error(Constraints::Mujoco, super::Contacts::Mujoco);
        eprintln!("HalfCheetah pressed into the floor (|qfrc_constraint| up to {pushed:.1}): qpos {dq:.2e}, qvel {dv:.2e} from the MuJoCo engine");
        assert!(dq < 1e-9 && dv < 1e-9, "qpos {dq:e}, qvel {dv:e} from the MuJoCo engine");
        let (dq, dv) = error(Constraints::Rapier, super::Contacts::Soft);
        eprintln!("with rapier's own contacts: qpos {dq:.2e}, qvel {dv:.2e}");
        assert!(dv > 1e-4, "rapier's contacts are not MuJoCo's: qvel {dv:e}");
        let mut r = engine(&m);
        r.set_constraints(&m, Constraints::Mujoco);
        r.set_constraints(&m, Constraints::Rapier);
        assert!(r.pairs.enabled && !r.mujoco_constraints, "rapier's constraints come back");
    }

    /// With MuJoCo's limit rows (vendor patch 0003), one rapier substep of HalfCheetah in the air
    /// with one joint past its limit is the MuJoCo engine's Euler step to 1e-8 (the model's
    /// damping zeroed: MuJoCo solves the constraint force with the mass matrix and applies it
    /// with the damping's implicit term, rapier solves and applies with the latter). rapier's
    /// soft row is far off.
    #[test]
    fn mujoco_limit_rows_give_mujocos_euler_step() {
        let mut m = robot("half_cheetah");
        m.dof_damping.iter_mut().for_each(|d| *d = 0.0);
        let mut qpos = m.qpos0.clone();
        qpos[1] += 5.0;
        let limited: Vec<usize> = (0..m.joints.len()).filter(|&i| m.joints[i].limited).collect();
        for &i in &limited {
            let j = &m.joints[i];
            qpos[j.qpos_adr] = 0.5 * (j.range[0] + j.range[1]);
        }
        let past = &m.joints[limited[1]];
        qpos[past.qpos_adr] = past.range[1] + 0.05;
        let mut qvel: Vec<f64> = (0..m.nv).map(|k| 0.5 * (1.3 * k as f64 + 0.4).cos()).collect();
        // Moving and driven further past it: the row pushes back.
        qvel[past.dof_adr] = 1.0;
        let mut ctrl: Vec<f64> = (0..m.nu()).map(|k| 0.7 * (2.1 * k as f64).sin()).collect();
        for (a, u) in m.actuators.iter().zip(ctrl.iter_mut()) {
            if a.dof == past.dof_adr {
                *u = a.gear.signum();
            }
        }
        let d = mujoco_step(&m, &qpos, &qvel, &ctrl);
        assert_eq!(d.efc.n, 1, "one limit row, no contact");
        let force = d.qfrc_constraint.iter().map(|f| f.abs()).fold(0.0, f64::max);
        assert!(force > 1.0, "the limit pushes: {:?}", d.qfrc_constraint);
        let error = |limits: Limits| -> (f64, f64) {
            let mut r = super::super::RapierEngine::new(&m, 1).expect("rapier engine");
            r.set_limits(&m, limits);
            step_error(&mut r, &m, (&qpos, &qvel), &ctrl, &d)
        };
        let (dq, dv) = error(Limits::Mujoco);
        eprintln!("one limit row, MuJoCo's (force {force:.1}): qpos {dq:.2e}, qvel {dv:.2e} from the MuJoCo engine");
        // Measured 1.6e-11 / 1.6e-9, as much as the same state where the row's force is zero
        // (1.7e-9: the undamped dynamics' round-off at these speeds); the soft row's is 0.5.
        assert!(dq < 1e-10 && dv < 1e-8, "qpos {dq:e}, qvel {dv:e} from the MuJoCo engine");
        let (dq, dv) = error(Limits::Soft);
        eprintln!("rapier's soft row: qpos {dq:.2e}, qvel {dv:.2e}");
        assert!(dv > 1e-4, "rapier's soft row is not MuJoCo's: qvel {dv:e}");
    }
}

#[cfg(test)]
mod contact_tests {
    use super::super::testing::{mujoco_step, robot, step_error};
    use super::{Contacts, Limits};

    /// With MuJoCo's contact rows (vendor patch 0004), one rapier substep of HalfCheetah with
    /// both feet in the floor (two contacts, eight pyramid edges; the model's damping zeroed, as
    /// for the limit rows, and no joint past its limit) is the MuJoCo engine's Euler step once
    /// the sweeps converge: measured 1.3e-2 / 7.1e-4 / 4.0e-8 / 2.2e-12 in qpos after 1 / 10 /
    /// 100 / 1000 sweeps (the edges are nearly parallel rows, which Gauss-Seidel converges on
    /// slowly); rapier's own rows 2.5e-2.
    #[test]
    fn mujoco_contact_rows_give_mujocos_euler_step() {
        let mut m = robot("half_cheetah");
        m.dof_damping.iter_mut().for_each(|d| *d = 0.0);
        let mut qpos = m.qpos0.clone();
        qpos[1] -= 0.15;
        let qvel: Vec<f64> = (0..m.nv).map(|k| 0.3 * (1.7 * k as f64).cos()).collect();
        let ctrl: Vec<f64> = (0..m.nu()).map(|k| 0.8 * (2.3 * k as f64).sin()).collect();
        let d = mujoco_step(&m, &qpos, &qvel, &ctrl);
        let contacts = d.contacts.len();
        let limits = (0..d.efc.n).filter(|&i| d.efc.kind[i] == crate::data::RowKind::Limit).count();
        let pushed = d.qfrc_constraint.iter().map(|f| f.abs()).fold(0.0, f64::max);
        eprintln!("{contacts} contacts, {limits} limit rows, {} rows, |qfrc_constraint| {pushed:.1}", d.efc.n);
        assert!(contacts > 0 && limits == 0, "{contacts} contacts, {limits} limit rows");
        let error = |contacts: Contacts, iterations: usize| -> (f64, f64) {
            let mut r = super::super::RapierEngine::new(&m, 1).expect("rapier engine");
            r.set_limits(&m, Limits::Mujoco);
            r.set_contacts(&m, contacts);
            r.set_iterations(iterations);
            step_error(&mut r, &m, (&qpos, &qvel), &ctrl, &d)
        };
        let mut converged = (f64::INFINITY, f64::INFINITY);
        for it in [1, 10, 100, 1000] {
            converged = error(Contacts::Mujoco, it);
            eprintln!("MuJoCo's rows, {it} sweeps: qpos {:.2e}, qvel {:.2e}", converged.0, converged.1);
        }
        let (dq, dv) = error(Contacts::Soft, 1000);
        eprintln!("rapier's rows: qpos {dq:.2e}, qvel {dv:.2e}");
        let (dq, dv) = converged;
        assert!(dq < 1e-10 && dv < 1e-8, "qpos {dq:e}, qvel {dv:e} from the MuJoCo engine");
    }

    /// With the model's joint damping (HalfCheetah's is up to 6 N m s/rad on 0.1 armature):
    /// MuJoCo's Euler solves the constraint forces with the mass matrix and damps the
    /// constrained step implicitly afterwards. With the damping after the constraints (vendor
    /// patch 0007, the default for Euler models) one rapier substep with a limit past its
    /// range and a foot in the floor is the MuJoCo engine's Euler step once the sweeps converge
    /// (measured 5.5e-5 / 1.2e-10 / 7.5e-12 in qpos after 10 / 100 / 1000 sweeps, 7.5e-10 in
    /// qvel at 1000: the undamped model's round-off at these speeds); with rapier's own damping
    /// inside the constraints it is 3.4e-3 off however many sweeps.
    #[test]
    fn damping_after_constraints_gives_mujocos_euler_step() {
        use super::super::Damping;
        let m = robot("half_cheetah");
        assert!(m.dof_damping.iter().any(|&d| d > 1.0), "HalfCheetah's joints are damped");
        let mut qpos = m.qpos0.clone();
        qpos[1] -= 0.15;
        let past = m.joints.iter().find(|j| j.limited).expect("a limited joint");
        qpos[past.qpos_adr] = past.range[1] + 0.03;
        let mut qvel: Vec<f64> = (0..m.nv).map(|k| 0.3 * (1.7 * k as f64).cos()).collect();
        qvel[past.dof_adr] = 0.5;
        let ctrl: Vec<f64> = (0..m.nu()).map(|k| 0.8 * (2.3 * k as f64).sin()).collect();
        let d = mujoco_step(&m, &qpos, &qvel, &ctrl);
        let limits = (0..d.efc.n).filter(|&i| d.efc.kind[i] == crate::data::RowKind::Limit).count();
        assert!(!d.contacts.is_empty() && limits > 0, "{} contacts, {limits} limit rows", d.contacts.len());
        let error = |damping: Damping| -> (f64, f64) {
            let mut r = super::super::RapierEngine::new(&m, 1).expect("rapier engine");
            r.set_damping(damping);
            r.set_iterations(1000);
            step_error(&mut r, &m, (&qpos, &qvel), &ctrl, &d)
        };
        let (dq, dv) = error(Damping::AfterConstraints);
        eprintln!("damping after the constraints: qpos {dq:.2e}, qvel {dv:.2e} from the MuJoCo engine");
        assert!(dq < 1e-10 && dv < 1e-8, "qpos {dq:e}, qvel {dv:e} from the MuJoCo engine");
        let (dq, dv) = error(Damping::Implicit);
        eprintln!("rapier's damping inside the constraints: qpos {dq:.2e}, qvel {dv:.2e}");
        assert!(dv > 1e-4, "rapier's own damping is not MuJoCo's Euler: qvel {dv:e}");
    }
}
