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
    /// impulses carry the robot's weight: on average over 2 s after 3 s of settling, and step by
    /// step (measured: within 1e-6 of it, every step within 7.5e-12 with RK4 stepping, 5.1e-7
    /// on the substeps before; with the pyramid in rapier's fixed basis instead of MuJoCo's frame
    /// along the legs' capsules, Ant swayed from step to step by 6%).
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
        let weight = m.links.iter().map(|l| l.mass).sum::<f64>() * -m.opt.gravity.z;
        let (mut mean, mut worst, n) = (Vector3::zeros(), 0.0_f64, 200);
        for _ in 0..n {
            r.state(&m, &mut d.qpos, &mut d.qvel);
            crate::kinematics::positions(&m, &mut d);
            r.step(&m, &vec![0.0; m.nu()]);
            let mut der = Derived::new(&m);
            crate::derived::subtree_com(&m, &d, &mut der);
            r.contact_forces(&m, &d, &mut der);
            let f: Vector3<f64> = der.cfrc_ext.iter().map(|f| Vector3::new(f[3], f[4], f[5])).sum();
            worst = worst.max((f.z - weight).abs());
            mean += f / n as f64;
            // The feet (the ankles' bodies) carry it, not the torso.
            assert!(der.cfrc_ext[1].iter().all(|&x| x == 0.0), "{:?}", der.cfrc_ext[1]);
        }
        let (fz, fxy) = (mean.z, mean.x.hypot(mean.y));
        eprintln!("mean fz {fz:.6} (weight {weight:.6}), fxy {fxy:.2e}, worst step {worst:.2e}");
        assert!((fz - weight).abs() < 1e-3 * weight && fxy < 1e-2 * weight, "fz {fz} fxy {fxy} weight {weight}");
        assert!(worst < 1e-3 * weight, "a step's fz is {worst} from the weight {weight}");
    }
}

#[cfg(test)]
mod count_tests {
    use super::super::testing::robot;
    use crate::engine::{Engine, EngineOptions, Physics};

    /// Rapier's contact points active below their pair's margin are MuJoCo's contacts, state by
    /// state, after a state is set (a jump: every 10th state of a MuJoCo rollout under periodic
    /// controls, each set on the same engine): as many on every robot with contacts,
    /// the margins summed as MuJoCo sums them (Ant's 1 cm geoms make 2 cm pairs). Before the
    /// world was built again on a set state, HalfCheetah and Walker2d met MuJoCo's count in 102
    /// and 71 of these 200 states.
    #[test]
    fn contact_points_are_mujocos_after_a_set_state() {
        for name in ["ant", "hopper", "walker2d", "half_cheetah", "humanoid"] {
            let m = robot(name);
            let mut d = crate::Data::new(&m);
            crate::mujoco::set_state(&m, &mut d, &m.qpos0.clone(), &vec![0.0; m.nv]).unwrap();
            // Substeps: after an RK4 step the narrow phase holds its last stage's contacts.
            let options = EngineOptions {
                physics: Physics::Rapier,
                rapier_stepping: Some(crate::rapier::Stepping::Substeps),
                ..Default::default()
            };
            let mut engine = Engine::new(&m, options).expect("rapier engine");
            let mut ours = crate::Data::new(&m);
            let (mut same, mut states, mut total) = (0, 0, 0);
            for t in 0..2000 {
                for (k, c) in d.ctrl.iter_mut().enumerate() {
                    *c = (0.37 * t as f64 + 1.3 * k as f64).sin();
                }
                crate::mujoco::step(&m, &mut d);
                if t % 10 != 0 {
                    continue;
                }
                let (q, v) = (d.qpos.clone(), d.qvel.clone());
                let mut at = crate::Data::new(&m);
                crate::mujoco::set_state(&m, &mut at, &q, &v).unwrap();
                crate::mujoco::forward(&m, &mut at);
                let theirs = at.contacts.iter().filter(|c| c.dist < c.includemargin).count();
                engine.set_state(&m, &mut ours, &q, &v).unwrap();
                ours.ctrl.copy_from_slice(&d.ctrl);
                engine.step(&m, &mut ours);
                let Engine::Rapier { world, .. } = &engine else { unreachable!() };
                let mut mine = 0;
                for pair in world.narrow_phase.contact_pairs() {
                    let g1 = world.collider_geom[pair.collider1.into_raw_parts().0 as usize];
                    let g2 = world.collider_geom[pair.collider2.into_raw_parts().0 as usize];
                    let margin = m.geoms[g1].margin - m.geoms[g1].gap + m.geoms[g2].margin - m.geoms[g2].gap;
                    for manifold in pair.solver_manifolds() {
                        mine += manifold.data.solver_contacts.iter().filter(|c| c.dist < margin).count();
                    }
                }
                states += 1;
                total += theirs;
                same += usize::from(mine == theirs);
            }
            eprintln!("{name}: rapier's active contact points are MuJoCo's count in {same} of {states} states ({total} contacts)");
            assert_eq!(same, states, "{name}: {same} of {states}");
        }
    }
}
