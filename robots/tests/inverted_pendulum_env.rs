//! The InvertedPendulum env's API contract: spaces, keyword parameters (v4 has none), the model
//! (the rail in the world, no contacts), resets, termination and the v4 vs v5 reward, truncation.

use robots::{make, make_default, EnvError};
use serde_json::json;

fn kw(v: serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
    v.as_object().unwrap().clone()
}

const IDS: [&str; 2] = ["InvertedPendulum-v4", "InvertedPendulum-v5"];

/// A balancing feedback on (x, angle, dx, dangle); keeps the pole up from Gymnasium's resets.
fn balance(o: &[f64]) -> [f64; 1] {
    [(0.5 * o[0] + 20.0 * o[1] + 0.5 * o[2] + 2.0 * o[3]).clamp(-3.0, 3.0)]
}

#[test]
fn spaces_follow_gymnasium() {
    for id in IDS {
        let env = make_default(id).unwrap();
        assert_eq!(env.obs_dim(), 4);
        assert_eq!((env.model().nq, env.model().nv), (2, 2));
        assert_eq!(env.action_space().low, vec![-3.0]);
        assert_eq!(env.action_space().high, vec![3.0]);
        assert!((env.dt() - 0.04).abs() < 1e-15);
        assert_eq!(env.max_episode_steps(), 1000);
    }
    let fs = make("InvertedPendulum-v5", &kw(json!({"frame_skip": 1}))).unwrap();
    assert!((fs.dt() - 0.02).abs() < 1e-15);
    assert!(make("InvertedPendulum-v5", &kw(json!({"default_camera_config": {"distance": 3.0}}))).is_ok());
    assert!(make("InvertedPendulum-v5", &kw(json!({"xml_file": "inverted_pendulum.xml"}))).is_ok());
    // v4 takes no task parameters at all.
    for k in ["frame_skip", "reset_noise_scale", "xml_file", "default_camera_config"] {
        let v = if k == "xml_file" { json!("inverted_pendulum.xml") } else { json!(1) };
        let e = make("InvertedPendulum-v4", &kw(json!({ k: v })))
            .err()
            .unwrap_or_else(|| panic!("v4 took {k}"))
            .to_string();
        assert!(e.contains(k), "{e}");
    }
    assert!(make("InvertedPendulum-v4", &kw(json!({"render_mode": "rgb_array"}))).is_ok());
}

#[test]
fn the_rail_is_a_world_geom_and_nothing_collides() {
    let env = make_default("InvertedPendulum-v4").unwrap();
    let m = env.model();
    let names: Vec<&str> = m.bodies.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["world", "cart", "pole"]);
    let rail = m.geoms.iter().find(|g| g.name == "rail").expect("rail geom");
    assert_eq!(rail.body, 0);
    assert!(
        matches!(rail.shape, sim::model::Shape::Capsule { radius, half_length } if radius == 0.02 && half_length == 1.0)
    );
    assert_eq!(m.geoms.len(), 3);
    assert!(m.geoms.iter().all(|g| g.contype == 0), "every geom has contype 0");
    assert!(m.pairs.is_empty(), "no geom pair can collide");
    // Only the joint limits constrain it.
    assert!(m.joints.iter().all(|j| j.limited));
    assert_eq!(m.joints[0].range, [-1.0, 1.0]);
    assert!((m.joints[1].range[1] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
}

#[test]
fn reset_is_seeded_and_noisy_within_scale() {
    for id in IDS {
        let mut a = make_default(id).unwrap();
        let mut b = make_default(id).unwrap();
        let (oa, ia) = a.reset(Some(7));
        let (ob, _) = b.reset(Some(7));
        assert_eq!(oa, ob);
        assert!(ia.values.is_empty(), "{id}: reset info is empty");
        let (oc, _) = a.reset(Some(8));
        assert_ne!(oa, oc);
        assert!(oc.iter().all(|x| x.abs() <= 0.01), "{id}: {oc:?}");
        assert_eq!(oc, [a.state().0, a.state().1].concat(), "obs is qpos then qvel");
    }
    let mut big = make("InvertedPendulum-v5", &kw(json!({"reset_noise_scale": 0.1}))).unwrap();
    let (o, _) = big.reset(Some(1));
    assert!(o.iter().any(|x| x.abs() > 0.01) && o.iter().all(|x| x.abs() <= 0.1));
    let mut none = make("InvertedPendulum-v5", &kw(json!({"reset_noise_scale": 0.0}))).unwrap();
    assert_eq!(none.reset(Some(1)).0, vec![0.0; 4]);
}

#[test]
fn bad_actions_and_kwargs_are_errors() {
    let mut env = make_default("InvertedPendulum-v5").unwrap();
    env.reset(Some(0));
    assert!(matches!(env.step(&[f64::INFINITY]), Err(EnvError::ActionNotFinite { index: 0, .. })));
    assert!(matches!(env.step(&[0.0, 0.0]), Err(EnvError::ActionLength { got: 2, want: 1 })));
    let e = make("InvertedPendulum-v5", &kw(json!({"reset_noise": 0.1}))).err().unwrap().to_string();
    assert!(e.contains("reset_noise"), "{e}");
    let e = make("InvertedPendulum-v5", &kw(json!({"reset_noise_scale": "big"}))).err().unwrap().to_string();
    assert!(e.contains("reset_noise_scale"), "{e}");
    let e = make("InvertedPendulum-v5", &kw(json!({"frame_skip": 0}))).err().unwrap().to_string();
    assert!(e.contains("frame_skip"), "{e}");
    let e = make("InvertedPendulum-v5", &kw(json!({"xml_file": "cartpole.xml"}))).err().unwrap().to_string();
    assert!(e.contains("xml_file"), "{e}");
    assert!(matches!(make_default("InvertedPendulum-v2"), Err(EnvError::UnknownEnv(_))));
}

#[test]
fn termination_is_pole_angle_beyond_0_2_and_v5_pays_nothing_then() {
    for id in IDS {
        let mut env = make_default(id).unwrap();
        env.reset(Some(0));
        for (x, angle, terminated) in [
            (0.0, 0.0, false),
            (0.9, 0.2, false),
            (-0.5, -0.2, false),
            (0.0, 0.2000001, true),
            (0.0, -0.3, true),
            (0.0, 1.5, true),
        ] {
            env.set_state(&[x, angle], &[3.0, -4.0]).unwrap();
            let (r, term, info) = env.evaluate(&[0.0, 0.0], &[3.0]);
            assert_eq!(term, terminated, "{id}: angle {angle}");
            if id == "InvertedPendulum-v4" {
                assert_eq!(r, 1.0, "v4 pays 1 on every step");
                assert!(info.values.is_empty());
            } else {
                let want = if terminated { 0.0 } else { 1.0 };
                assert_eq!(r, want, "{id}: angle {angle}");
                assert_eq!(info.get("reward_survive"), Some(want));
            }
        }
    }
}

#[test]
fn a_balanced_pole_runs_to_the_time_limit() {
    for id in IDS {
        let mut env = make_default(id).unwrap();
        let (mut o, _) = env.reset(Some(0));
        let mut total = 0.0;
        for i in 1..=1000 {
            let s = env.step(&balance(&o)).unwrap();
            assert!(!s.terminated, "{id}: fell at step {i}: {:?}", s.obs);
            assert_eq!(s.truncated, i == 1000, "{id}: step {i}");
            total += s.reward;
            o = s.obs;
        }
        assert_eq!(total, 1000.0, "{id}: above the 950 reward threshold");
        assert!(o[1].abs() < 0.01, "{id}: balanced at the end, {o:?}");
    }
}

#[test]
fn an_unbalanced_pole_falls_onto_the_hinge_limit() {
    for id in IDS {
        let mut env = make_default(id).unwrap();
        env.reset(Some(0));
        env.set_state(&[0.0, 0.05], &[0.0, 0.0]).unwrap();
        let mut first = None;
        let mut rewards = Vec::new();
        for i in 1..=100 {
            let s = env.step(&[0.0]).unwrap();
            if s.terminated && first.is_none() {
                first = Some(i);
            }
            assert_eq!(s.terminated, s.obs[1].abs() > 0.2);
            rewards.push(s.reward);
        }
        let first = first.expect("the pole falls");
        assert!(first < 50, "{id}: fell only at step {first}");
        // At rest on the soft hinge limit (90 degrees) and the cart inside its rail.
        let (q, v) = env.state();
        assert!((q[1] - std::f64::consts::FRAC_PI_2).abs() < 0.01 && v[1].abs() < 0.1, "{id}: {q:?} {v:?}");
        assert!(q[0].abs() < 1.01);
        let after: f64 = rewards[first - 1..].iter().sum();
        assert_eq!(after, if id == "InvertedPendulum-v4" { (101 - first) as f64 } else { 0.0 }, "{id}");
    }
}
