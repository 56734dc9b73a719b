//! The Walker2d env's API contract: spaces, keyword parameters, v4 vs v5 models and rewards,
//! resets, health and termination, truncation, bad actions.

use robots::{make, make_default, Env, EnvError};
use serde_json::json;

fn kw(v: serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
    v.as_object().unwrap().clone()
}

const Q0: [f64; 9] = [0.0, 1.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

fn friction(env: &dyn Env, geom: &str) -> f64 {
    env.model().geoms.iter().find(|g| g.name == geom).unwrap_or_else(|| panic!("geom {geom}")).friction[0]
}

#[test]
fn spaces_follow_gymnasium() {
    for id in ["Walker2d-v4", "Walker2d-v5"] {
        let env = make_default(id).unwrap();
        assert_eq!(env.obs_dim(), 17);
        assert_eq!((env.model().nq, env.model().nv), (9, 9));
        assert_eq!(env.action_space().low, vec![-1.0; 6]);
        assert_eq!(env.action_space().high, vec![1.0; 6]);
        assert!((env.dt() - 0.008).abs() < 1e-15);
        assert_eq!(env.max_episode_steps(), 1000);
        let with_x = make(id, &kw(json!({"exclude_current_positions_from_observation": false}))).unwrap();
        assert_eq!(with_x.obs_dim(), 18);
    }
    let fs = make("Walker2d-v5", &kw(json!({"frame_skip": 5}))).unwrap();
    assert!((fs.dt() - 0.01).abs() < 1e-15);
    assert!(make("Walker2d-v4", &kw(json!({"frame_skip": 5}))).is_err(), "v4 takes no frame_skip");
    assert!(make("Walker2d-v4", &kw(json!({"xml_file": "walker2d.xml"}))).is_err(), "v4 takes no xml_file");
    assert!(make("Walker2d-v5", &kw(json!({"default_camera_config": {"distance": 3.0}, "render_mode": "rgb_array"})))
        .is_ok());
}

#[test]
fn v4_has_the_unequal_foot_frictions_v5_does_not() {
    let v4 = make_default("Walker2d-v4").unwrap();
    let v5 = make_default("Walker2d-v5").unwrap();
    assert_eq!((friction(v4.as_ref(), "foot_geom"), friction(v4.as_ref(), "foot_left_geom")), (0.9, 1.9));
    assert_eq!((friction(v5.as_ref(), "foot_geom"), friction(v5.as_ref(), "foot_left_geom")), (1.9, 1.9));
    // Same bodies otherwise.
    for (a, b) in v4.model().bodies.iter().zip(&v5.model().bodies) {
        assert_eq!((&a.name, a.mass), (&b.name, b.mass));
    }
    // The robot touches the floor only: no self-contact pairs.
    for env in [&v4, &v5] {
        let m = env.model();
        assert_eq!(m.pairs.len(), 7, "each of the 7 robot geoms against the floor");
        assert!(m.pairs.iter().all(|p| m.geoms[p.g1].body == 0 || m.geoms[p.g2].body == 0));
    }
}

#[test]
fn xml_file_selects_a_urdf_or_the_default() {
    // v5's default file name is the built-in v5 asset.
    let d = make("Walker2d-v5", &kw(json!({"xml_file": "walker2d_v5.xml"}))).unwrap();
    assert_eq!(friction(d.as_ref(), "foot_geom"), 1.9);
    // A URDF (with its sidecar) is read from disk: here v4's model under v5's task.
    let path = format!("{}/../assets/urdf/walker2d.urdf", env!("CARGO_MANIFEST_DIR"));
    let custom = make("Walker2d-v5", &kw(json!({"xml_file": path}))).unwrap();
    assert_eq!(friction(custom.as_ref(), "foot_geom"), 0.9);
    // Gymnasium's other shipped file, v4's model.
    let v4_model = make("Walker2d-v5", &kw(json!({"xml_file": "walker2d.xml"}))).unwrap();
    assert_eq!(friction(v4_model.as_ref(), "foot_geom"), 0.9);
    let e = make("Walker2d-v5", &kw(json!({"xml_file": "walker2d_custom.xml"}))).err().unwrap().to_string();
    assert!(e.contains("xml_file"), "{e}");
}

#[test]
fn reset_is_seeded_and_noisy_within_scale() {
    let mut a = make_default("Walker2d-v4").unwrap();
    let mut b = make_default("Walker2d-v4").unwrap();
    let (oa, ia) = a.reset(Some(7));
    let (ob, _) = b.reset(Some(7));
    assert_eq!(oa, ob);
    assert!(ia.values.is_empty(), "v4 resets with an empty info");
    let (oc, _) = a.reset(Some(8));
    assert_ne!(oa, oc);
    let (q, v) = a.state();
    for k in 0..9 {
        assert!((q[k] - Q0[k]).abs() <= 5e-3 && v[k].abs() <= 5e-3);
    }
    let mut big = make("Walker2d-v4", &kw(json!({"reset_noise_scale": 0.1}))).unwrap();
    big.reset(Some(1));
    assert!(big.state().0.iter().zip(Q0).any(|(x, y)| (x - y).abs() > 5e-3));

    let mut v5 = make_default("Walker2d-v5").unwrap();
    let (_, info) = v5.reset(Some(3));
    let q = v5.state().0;
    assert_eq!(info.get("x_position"), Some(q[0]));
    assert!((info.get("z_distance_from_origin").unwrap() - (q[1] - 1.25)).abs() < 1e-15);
}

#[test]
fn bad_actions_and_kwargs_are_errors() {
    let mut env = make_default("Walker2d-v5").unwrap();
    env.reset(Some(0));
    assert!(matches!(env.step(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]), Err(EnvError::ActionNotFinite { index: 2, .. })));
    assert!(matches!(env.step(&[0.0; 3]), Err(EnvError::ActionLength { got: 3, want: 6 })));
    let e = make("Walker2d-v4", &kw(json!({"ctrl_cost_weigth": 1.0}))).err().unwrap().to_string();
    assert!(e.contains("ctrl_cost_weigth"), "{e}");
    // Hopper's parameter is not Walker2d's.
    let e = make("Walker2d-v5", &kw(json!({"healthy_state_range": [-100, 100]}))).err().unwrap().to_string();
    assert!(e.contains("healthy_state_range"), "{e}");
    let e = make("Walker2d-v4", &kw(json!({"healthy_angle_range": "wide"}))).err().unwrap().to_string();
    assert!(e.contains("healthy_angle_range"), "{e}");
    assert!(matches!(make_default("Walker2d-v3"), Err(EnvError::UnknownEnv(_))));
}

#[test]
fn velocities_are_clipped_in_the_observation() {
    let mut env = make("Walker2d-v5", &kw(json!({"exclude_current_positions_from_observation": false}))).unwrap();
    env.reset(Some(0));
    let mut v = [0.0; 9];
    v[3] = 25.0;
    v[8] = -12.0;
    env.set_state(&Q0, &v).unwrap();
    let o = env.obs();
    assert_eq!(&o[..9], &Q0);
    assert_eq!((o[9 + 3], o[9 + 8]), (10.0, -10.0));
}

#[test]
fn health_is_the_open_z_and_angle_ranges() {
    let env_of = |id: &str, k: serde_json::Value| {
        let mut e = make(id, &kw(k)).unwrap();
        e.reset(Some(0));
        e
    };
    let at = |env: &mut Box<dyn Env>, z: f64, angle: f64| {
        let mut q = Q0;
        q[1] = z;
        q[2] = angle;
        env.set_state(&q, &[0.0; 9]).unwrap();
        env.evaluate(&q, &[0.0; 6])
    };
    for id in ["Walker2d-v4", "Walker2d-v5"] {
        let mut env = env_of(id, json!({}));
        for (z, angle, healthy) in [
            (1.25, 0.0, true),
            (0.81, 0.99, true),
            (0.8, 0.0, false),
            (2.0, 0.0, false),
            (0.5, 0.0, false),
            (1.25, 1.0, false),
            (1.25, -1.0, false),
            (1.25, -0.99, true),
        ] {
            let (r, term, info) = at(&mut env, z, angle);
            assert_eq!(term, !healthy, "{id}: z {z} angle {angle}");
            // v4 pays the healthy reward while terminate_when_unhealthy, fallen or not; v5 only when healthy.
            let want = if id == "Walker2d-v4" || healthy { 1.0 } else { 0.0 };
            assert!((r - want).abs() < 1e-12, "{id}: z {z} angle {angle}: reward {r}");
            if id == "Walker2d-v5" {
                assert_eq!(info.get("reward_survive"), Some(want));
                assert_eq!(info.get("reward_forward"), Some(0.0));
                assert!((info.get("z_distance_from_origin").unwrap() - (z - 1.25)).abs() < 1e-12);
            } else {
                assert!(info.get("reward_survive").is_none() && info.get("z_distance_from_origin").is_none());
            }
            assert_eq!(info.get("x_velocity"), Some(0.0));
        }
        // Custom ranges, and no termination when asked.
        let mut wide = env_of(id, json!({"healthy_z_range": [0.1, "inf"], "healthy_angle_range": [-3, 3]}));
        assert!(!at(&mut wide, 5.0, 2.0).1);
        let mut keep = env_of(id, json!({"terminate_when_unhealthy": false, "healthy_reward": 2.0}));
        let (r, term, _) = at(&mut keep, 0.3, 0.0);
        assert!(!term);
        // v4: float(is_healthy or terminate_when_unhealthy) = 0 here, as v5's is_healthy.
        assert_eq!(r, 0.0, "{id}");
        let (r, _, _) = at(&mut keep, 1.25, 0.0);
        assert_eq!(r, 2.0, "{id}");
    }
}

#[test]
fn reward_is_forward_velocity_plus_healthy_minus_ctrl_cost() {
    let mut env = make("Walker2d-v5", &kw(json!({"forward_reward_weight": 2.0, "ctrl_cost_weight": 0.1}))).unwrap();
    env.reset(Some(0));
    let mut prev = Q0;
    prev[0] = -0.016;
    env.set_state(&Q0, &[0.0; 9]).unwrap();
    let a = [1.0, -1.0, 0.5, 0.0, 0.0, 2.0];
    let (r, _, info) = env.evaluate(&prev, &a);
    let v = 0.016 / 0.008;
    assert!((info.get("x_velocity").unwrap() - v).abs() < 1e-12);
    assert!((info.get("reward_ctrl").unwrap() + 0.1 * 6.25).abs() < 1e-12);
    assert!((r - (2.0 * v + 1.0 - 0.625)).abs() < 1e-12);
}

#[test]
fn out_of_range_actions_are_clamped_but_charged() {
    let mut a = make_default("Walker2d-v4").unwrap();
    let mut b = make_default("Walker2d-v4").unwrap();
    a.reset(Some(3));
    b.reset(Some(3));
    let sa = a.step(&[5.0, -5.0, 2.0, 0.0, 1.0, -3.0]).unwrap();
    let sb = b.step(&[1.0, -1.0, 1.0, 0.0, 1.0, -1.0]).unwrap();
    assert_eq!(sa.obs, sb.obs, "ctrl is clamped to ctrlrange");
    assert!((sb.reward - sa.reward - 1e-3 * (64.0 - 5.0)).abs() < 1e-12, "ctrl cost uses the raw action");
}

#[test]
fn a_passive_walker_falls_and_terminates() {
    for id in ["Walker2d-v4", "Walker2d-v5"] {
        let mut env = make_default(id).unwrap();
        env.reset(Some(0));
        let mut ended = None;
        for i in 1..=1000 {
            let s = env.step(&[0.0; 6]).unwrap();
            assert!(!s.info.unstable && s.obs.iter().all(|x| x.is_finite()));
            if s.terminated {
                ended = Some(i);
                let q = env.state().0;
                assert!(!(0.8 < q[1] && q[1] < 2.0 && -1.0 < q[2] && q[2] < 1.0), "{id}: terminated while healthy");
                break;
            }
        }
        assert!(ended.is_some_and(|i| i < 1000), "{id}: a passive walker should fall");
    }
}

#[test]
fn episodes_truncate_at_1000_steps() {
    let mut env = make("Walker2d-v5", &kw(json!({"terminate_when_unhealthy": false}))).unwrap();
    env.reset(Some(0));
    for i in 1..=1000 {
        let s = env.step(&[0.0; 6]).unwrap();
        assert!(!s.terminated);
        assert_eq!(s.truncated, i == 1000, "step {i}");
        assert!(
            !s.info.unstable && s.obs.iter().all(|x| x.is_finite()),
            "the instability guard fired or an observation is not finite"
        );
    }
    assert_eq!(env.elapsed_steps(), 1000);
    env.reset(Some(1));
    assert_eq!(env.elapsed_steps(), 0);
}
