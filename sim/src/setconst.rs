//! Model constants MuJoCo computes at compile time from the reference pose (mj_setConst):
//! `dof_invweight0` and `body_invweight0`, the diagonal approximations of J M^-1 J' that scale
//! the constraint regulariser.

use crate::data::Data;
use crate::kinematics::{add_point_jacobian, add_rot_jacobian, positions};
use crate::model::{JointKind, Model};
use crate::mujoco::dynamics::{cholesky, cholesky_solve, mass_matrix};

/// Fill `m.dof_invweight0` and each body's `invweight0` at qpos0.
pub fn set_invweights(m: &mut Model) {
    let nv = m.nv;
    if nv == 0 {
        return;
    }
    let mut d = Data::new(m);
    positions(m, &mut d);
    mass_matrix(m, &mut d);
    let mut l = d.qm.clone();
    if !cholesky(&mut l, nv) {
        return;
    }
    // Full inverse (nv is small).
    let mut minv = vec![0.0; nv * nv];
    let mut col = vec![0.0; nv];
    for c in 0..nv {
        col.iter_mut().for_each(|x| *x = 0.0);
        col[c] = 1.0;
        cholesky_solve(&l, nv, &mut col);
        for r in 0..nv {
            minv[r * nv + c] = col[r];
        }
    }
    for j in 0..m.joints.len() {
        let jt = &m.joints[j];
        let a = jt.dof_adr;
        match jt.kind {
            JointKind::Hinge | JointKind::Slide => m.dof_invweight0[a] = minv[a * nv + a],
            JointKind::Free => {
                let t = (0..3).map(|k| minv[(a + k) * nv + a + k]).sum::<f64>() / 3.0;
                let r = (3..6).map(|k| minv[(a + k) * nv + a + k]).sum::<f64>() / 3.0;
                for k in 0..3 {
                    m.dof_invweight0[a + k] = t;
                    m.dof_invweight0[a + 3 + k] = r;
                }
            }
        }
    }
    let mut jac = vec![0.0; 6 * nv];
    for b in 1..m.bodies.len() {
        let link = m.bodies[b].link;
        jac.iter_mut().for_each(|x| *x = 0.0);
        let com = d.xipos[link];
        add_point_jacobian(m, &d, link, &com, 1.0, &mut jac[..3 * nv]);
        add_rot_jacobian(m, &d, link, 1.0, &mut jac[3 * nv..]);
        let mut w = [0.0; 2];
        for r in 0..6 {
            let row = &jac[r * nv..(r + 1) * nv];
            let mut v = 0.0;
            for i in 0..nv {
                if row[i] == 0.0 {
                    continue;
                }
                for k in 0..nv {
                    v += row[i] * minv[i * nv + k] * row[k];
                }
            }
            w[r / 3] += v / 3.0;
        }
        m.bodies[b].invweight0 = w;
    }
}
