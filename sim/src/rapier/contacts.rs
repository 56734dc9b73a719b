//! MuJoCo's `cfrc_ext` from rapier's contact impulses of the last step.

use super::RapierEngine;
use crate::derived::Derived;
use crate::model::Model;
use nalgebra::Vector3;
use rapier3d_f64::prelude::*;

impl RapierEngine {
    /// MuJoCo's `cfrc_ext` (torque about the root's subtree centre of mass, then force, world
    /// axes) of the contacts of the last step, from rapier's total contact impulses over the step
    /// divided by the timestep, at the midpoint of each contact's two points where they were
    /// found: the last timestep's start, whose geom poses `d` holds (a collider's frame is its
    /// geom's) and about which `out.subtree_com` is taken. Call after
    /// [`crate::derived::subtree_com`].
    pub fn contact_forces(&self, model: &Model, d: &crate::Data, out: &mut Derived) {
        for f in out.cfrc_ext.iter_mut() {
            *f = [0.0; 6];
        }
        let dt = model.opt.timestep;
        for pair in self.narrow_phase.contact_pairs() {
            let g1 = self.collider_geom[pair.collider1.into_raw_parts().0 as usize];
            let g2 = self.collider_geom[pair.collider2.into_raw_parts().0 as usize];
            for m in pair.solver_manifolds() {
                // rapier's impulses act on collider 1 along -normal and its friction basis.
                let dir: Vector = -m.data.normal;
                let t1 = rapier3d_f64::utils::OrthonormalBasis::orthonormal_vector(dir);
                let t2 = dir.cross(t1);
                for p in &m.points {
                    let imp = dir * p.data.impulse + t1 * p.data.tangent_impulse.x + t2 * p.data.tangent_impulse.y;
                    if imp == Vector::ZERO {
                        continue;
                    }
                    let on1 = Vector3::new(imp.x, imp.y, imp.z) / dt;
                    let (l1, l2) = (p.local_p1, p.local_p2);
                    let w1 = d.geom_xpos[g1] + d.geom_xmat[g1] * Vector3::new(l1.x, l1.y, l1.z);
                    let w2 = d.geom_xpos[g2] + d.geom_xmat[g2] * Vector3::new(l2.x, l2.y, l2.z);
                    let pos = 0.5 * (w1 + w2);
                    for (g, f) in [(g1, on1), (g2, -on1)] {
                        let b = model.geoms[g].body;
                        if b == 0 {
                            continue;
                        }
                        let t = (pos - out.subtree_com[model.bodies[b].root]).cross(&f);
                        let e = &mut out.cfrc_ext[b];
                        for k in 0..3 {
                            e[k] += t[k];
                            e[3 + k] += f[k];
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{engine, robot};
    use crate::derived::Derived;
    use nalgebra::Vector3;

    /// At rest on the floor, the contact forces [`RapierEngine::contact_forces`] reads from rapier's
    /// impulses carry the robot's weight.
    #[test]
    fn contact_forces_carry_the_weight_at_rest() {
        let m = robot("ant");
        let mut r = engine(&m);
        let mut qpos = m.qpos0.clone();
        qpos[2] = 0.6;
        r.set_state(&m, &qpos, &vec![0.0; m.nv]);
        let mut d = crate::Data::new(&m);
        for _ in 0..300 {
            r.step(&m, &vec![0.0; m.nu()]);
        }
        r.state(&m, &mut d.qpos, &mut d.qvel);
        crate::kinematics::positions(&m, &mut d);
        let mut der = Derived::new(&m);
        crate::derived::subtree_com(&m, &d, &mut der);
        r.contact_forces(&m, &d, &mut der);
        let weight = m.links.iter().map(|l| l.mass).sum::<f64>() * -m.opt.gravity.z;
        let f: Vector3<f64> = der.cfrc_ext.iter().map(|f| Vector3::new(f[3], f[4], f[5])).sum();
        let (fz, fxy) = (f.z, f.x.hypot(f.y));
        assert!((fz - weight).abs() < 1e-2 * weight && fxy < 1e-2 * weight, "fz {fz} fxy {fxy} weight {weight}");
        // The feet (the ankles' bodies) carry it, not the torso.
        assert!(der.cfrc_ext[1].iter().all(|&x| x == 0.0), "{:?}", der.cfrc_ext[1]);
    }
}
