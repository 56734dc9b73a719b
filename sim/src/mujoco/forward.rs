//! One forward pass (MuJoCo's mj_forward): kinematics, smooth dynamics, collision, constraint
//! rows and the constrained acceleration.

use super::{collision, constraint, dynamics, fluid, pgs, solver};
use crate::data::Data;
use crate::kinematics;
use crate::model::{Model, Solver};

/// Everything derived from (qpos, qvel, ctrl): poses, M, forces, contacts, qacc.
pub fn forward(m: &Model, d: &mut Data) {
    kinematics::positions(m, d);
    kinematics::velocities(m, d);
    dynamics::mass_matrix(m, d);
    dynamics::bias_forces(m, d);
    dynamics::passive_forces(m, d);
    if m.opt.density > 0.0 || m.opt.viscosity > 0.0 {
        fluid::add_fluid_forces(m, d);
    }
    dynamics::actuation(m, d);
    let nv = m.nv;
    d.qld.copy_from_slice(&d.qm);
    let ok = dynamics::factor_tree(m, &mut d.qld);
    for k in 0..nv {
        d.qacc_smooth[k] = d.qfrc_applied[k] + d.qfrc_actuator[k] + d.qfrc_passive[k] - d.qfrc_bias[k];
    }
    if ok {
        dynamics::solve_tree(m, &d.qld, &mut d.qacc_smooth);
    } else {
        d.qacc_smooth.iter_mut().for_each(|x| *x = f64::NAN);
    }
    collision::detect(m, d);
    constraint::make_rows(m, d);
    if m.opt.solver == Solver::Pgs && d.efc.n > 0 {
        pgs::solve(m, d);
    } else {
        solver::solve(m, d);
    }
}

/// Set the physical state (MuJoCo's `set_state` followed by `mj_forward`). The warm start stays,
/// as in MuJoCo (Gymnasium's set_state keeps the last step's qacc_warmstart).
pub fn set_state(m: &Model, d: &mut Data, qpos: &[f64], qvel: &[f64]) -> Result<(), crate::SimError> {
    if qpos.len() != m.nq || qvel.len() != m.nv {
        return Err(crate::SimError::State(format!(
            "state sizes qpos {} qvel {}, model needs {} and {}",
            qpos.len(),
            qvel.len(),
            m.nq,
            m.nv
        )));
    }
    if let Some(i) = qpos.iter().chain(qvel).position(|x| !x.is_finite()) {
        return Err(crate::SimError::State(format!("state element {i} is not finite")));
    }
    d.qpos.copy_from_slice(qpos);
    d.qvel.copy_from_slice(qvel);
    forward(m, d);
    Ok(())
}
