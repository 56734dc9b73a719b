//! Where the rapier engine's constraint forces come from: rapier's own joint limits and
//! contacts, or, as a diagnostic (issue 44, item 3), the MuJoCo engine's.

use super::RapierEngine;
use crate::model::{JointKind, Model};
use rapier3d_f64::prelude::JointAxesMask;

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

impl Constraints {
    /// The names the keyword parameter takes.
    pub const NAMES: [&'static str; 2] = ["rapier", "mujoco"];
}

impl std::str::FromStr for Constraints {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "rapier" => Ok(Constraints::Rapier),
            "mujoco" => Ok(Constraints::Mujoco),
            _ => Err(format!("unknown constraint source '{s}' (expected one of {})", Constraints::NAMES.join(", "))),
        }
    }
}

impl RapierEngine {
    /// Take the constraint forces from `constraints`: with [`Constraints::Mujoco`] rapier's
    /// joint limits and contact pairs are off and [`RapierEngine::step_data`] applies the MuJoCo
    /// engine's; [`Constraints::Rapier`] turns rapier's back on.
    pub fn set_constraints(&mut self, model: &Model, constraints: Constraints) {
        let rapier = constraints == Constraints::Rapier;
        self.mujoco_constraints = !rapier;
        self.pairs.enabled = rapier;
        for j in model.joints.iter().filter(|j| j.limited && j.kind != JointKind::Free) {
            let h = self.robot.link_joint[j.link].expect("hinge/slide link has a multibody joint");
            let (mb, id) = self.robot.multibodies.get_mut(h).expect("multibody joint");
            let axis = if j.kind == JointKind::Hinge { JointAxesMask::ANG_X } else { JointAxesMask::LIN_X };
            mb.link_mut(id).expect("multibody link").joint.data.limit_axes.set(axis, rapier);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{engine, robot};
    use super::Constraints;

    /// With the MuJoCo engine's constraint forces, HalfCheetah (MuJoCo's Euler, which holds
    /// the constraint forces of the step's start over the step) pressed into the floor takes the
    /// MuJoCo engine's timestep to round-off: its one rapier substep with explicit
    /// velocity-product forces is that Euler step (measured 1.5e-12 in qpos, 1.5e-10 in qvel
    /// beside contact forces of 1.2e3). With rapier's own contacts it is far off.
    #[test]
    fn mujoco_constraint_forces_give_mujocos_euler_step() {
        let m = robot("half_cheetah");
        let mut qpos = m.qpos0.clone();
        qpos[1] -= 0.15;
        let qvel: Vec<f64> = (0..m.nv).map(|k| 0.3 * (1.7 * k as f64).cos()).collect();
        let ctrl: Vec<f64> = (0..m.nu()).map(|k| 0.8 * (2.3 * k as f64).sin()).collect();
        let mut d = crate::Data::new(&m);
        crate::mujoco::set_state(&m, &mut d, &qpos, &qvel).expect("state");
        d.ctrl.copy_from_slice(&ctrl);
        crate::mujoco::step(&m, &mut d);
        let pushed = d.qfrc_constraint.iter().map(|f| f.abs()).fold(0.0, f64::max);
        assert!(pushed > 1.0, "the floor pushes: {:?}", d.qfrc_constraint);
        let error = |constraints: Constraints| -> (f64, f64) {
            let mut r = engine(&m);
            r.set_constraints(&m, constraints);
            r.set_state(&m, &qpos, &qvel);
            let mut ours = crate::Data::new(&m);
            crate::mujoco::set_state(&m, &mut ours, &qpos, &qvel).expect("state");
            ours.ctrl.copy_from_slice(&ctrl);
            r.step_data(&m, &mut ours);
            let dq = ours.qpos.iter().zip(&d.qpos).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let dv = ours.qvel.iter().zip(&d.qvel).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            (dq, dv)
        };
        let (dq, dv) = error(Constraints::Mujoco);
        eprintln!("HalfCheetah pressed into the floor (|qfrc_constraint| up to {pushed:.1}): qpos {dq:.2e}, qvel {dv:.2e} from the MuJoCo engine");
        assert!(dq < 1e-9 && dv < 1e-9, "qpos {dq:e}, qvel {dv:e} from the MuJoCo engine");
        let (dq, dv) = error(Constraints::Rapier);
        eprintln!("with rapier's own contacts: qpos {dq:.2e}, qvel {dv:.2e}");
        assert!(dv > 1e-4, "rapier's contacts are not MuJoCo's: qvel {dv:e}");
        let mut r = engine(&m);
        r.set_constraints(&m, Constraints::Mujoco);
        r.set_constraints(&m, Constraints::Rapier);
        assert!(r.pairs.enabled && !r.mujoco_constraints, "rapier's constraints come back");
    }
}
