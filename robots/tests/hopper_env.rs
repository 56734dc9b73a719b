//! The Hopper env's API contract: spaces, keyword parameters, resets, truncation, bad actions.

use robots::{make, make_default, EnvError};
use serde_json::json;

fn kw(v: serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
    v.as_object().unwrap().clone()
}

#[test]
fn spaces_follow_gymnasium() {
    for id in ["Hopper-v4", "Hopper-v5"] {
        let env = make_default(id).unwrap();
        assert_eq!(env.obs_dim(), 11);
        assert_eq!(env.action_space().low, vec![-1.0; 3]);
        assert_eq!(env.action_space().high, vec![1.0; 3]);
        assert!((env.dt() - 0.008).abs() < 1e-15);
        let with_x = make(id, &kw(json!({"exclude_current_positions_from_observation": false}))).unwrap();
        assert_eq!(with_x.obs_dim(), 12);
    }
    let fs = make("Hopper-v5", &kw(json!({"frame_skip": 5}))).unwrap();
    assert!((fs.dt() - 0.01).abs() < 1e-15);
    assert!(make("Hopper-v4", &kw(json!({"frame_skip": 5}))).is_err(), "v4 takes no frame_skip");
}

#[test]
fn reset_is_seeded_and_noisy_within_scale() {
    let mut a = make_default("Hopper-v4").unwrap();
    let mut b = make_default("Hopper-v4").unwrap();
    let (oa, _) = a.reset(Some(7));
    let (ob, _) = b.reset(Some(7));
    assert_eq!(oa, ob);
    let (oc, _) = a.reset(Some(8));
    assert_ne!(oa, oc);
    let (q, v) = a.state();
    let q0 = [0.0, 1.25, 0.0, 0.0, 0.0, 0.0];
    for k in 0..6 {
        assert!((q[k] - q0[k]).abs() <= 5e-3 && v[k].abs() <= 5e-3);
    }
    let mut big = make("Hopper-v4", &kw(json!({"reset_noise_scale": 0.1}))).unwrap();
    big.reset(Some(1));
    assert!(big.state().0.iter().zip(q0).any(|(x, y)| (x - y).abs() > 5e-3));
}

#[test]
fn bad_actions_and_kwargs_are_errors() {
    let mut env = make_default("Hopper-v5").unwrap();
    env.reset(Some(0));
    assert!(matches!(env.step(&[0.0, f64::NAN, 0.0]), Err(EnvError::ActionNotFinite { index: 1, .. })));
    assert!(matches!(env.step(&[0.0, 0.0]), Err(EnvError::ActionLength { got: 2, want: 3 })));
    let e = make("Hopper-v4", &kw(json!({"ctrl_cost_weigth": 1.0}))).err().unwrap().to_string();
    assert!(e.contains("ctrl_cost_weigth"), "{e}");
    let e = make("Hopper-v4", &kw(json!({"healthy_z_range": 3}))).err().unwrap().to_string();
    assert!(e.contains("healthy_z_range"), "{e}");
    assert!(matches!(make_default("Hopper-v9"), Err(EnvError::UnknownEnv(_))));
    let e = make("Hopper-v5", &kw(json!({"xml_file": "hopper_custom.xml"}))).err().unwrap().to_string();
    assert!(e.contains("xml_file"), "{e}");
}

#[test]
fn out_of_range_actions_are_clamped_but_charged() {
    let mut a = make_default("Hopper-v4").unwrap();
    let mut b = make_default("Hopper-v4").unwrap();
    a.reset(Some(3));
    b.reset(Some(3));
    let sa = a.step(&[5.0, -5.0, 2.0]).unwrap();
    let sb = b.step(&[1.0, -1.0, 1.0]).unwrap();
    assert_eq!(sa.obs, sb.obs, "ctrl is clamped to ctrlrange");
    assert!((sb.reward - sa.reward - 1e-3 * (54.0 - 3.0)).abs() < 1e-12, "ctrl cost uses the raw action");
}

#[test]
fn episodes_truncate_at_1000_steps() {
    // Without termination, a passive hopper runs to TimeLimit.
    let mut env = make("Hopper-v5", &kw(json!({"terminate_when_unhealthy": false}))).unwrap();
    env.reset(Some(0));
    for i in 1..=1000 {
        let s = env.step(&[0.0; 3]).unwrap();
        assert!(!s.terminated);
        assert_eq!(s.truncated, i == 1000, "step {i}");
        assert!(
            !s.info.unstable && s.obs.iter().all(|x| x.is_finite()),
            "the instability guard fired or an observation is not finite"
        );
    }
}

#[test]
fn v4_pays_healthy_reward_when_unhealthy_v5_does_not() {
    for (id, expect) in [("Hopper-v4", 1.0), ("Hopper-v5", 0.0)] {
        let mut env = make_default(id).unwrap();
        env.reset(Some(0));
        // Fallen: torso at 0.3 m.
        env.set_state(&[0.0, 0.3, 0.0, 0.0, 0.0, 0.0], &[0.0; 6]).unwrap();
        let (r, term, info) = env.evaluate(&[0.0, 0.3, 0.0, 0.0, 0.0, 0.0], &[0.0; 3]);
        assert!(term);
        assert!((r - expect).abs() < 1e-12, "{id}: reward {r}");
        if id == "Hopper-v5" {
            assert_eq!(info.get("reward_survive"), Some(0.0));
            assert!((info.get("z_distance_from_origin").unwrap() - (0.3 - 1.25)).abs() < 1e-12);
        }
    }
}

#[test]
fn an_exploding_state_terminates_with_a_flag_not_nans() {
    let mut env = make_default("Hopper-v4").unwrap();
    env.reset(Some(0));
    // A state about to leave physical bounds (1e6 m): the guard must catch it.
    let q = [robots::mujoco_env::MAX_ABS_QPOS - 0.1, 1.25, 0.0, 0.0, 0.0, 0.0];
    let v = [100.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    env.set_state(&q, &v).unwrap();
    let s = env.step(&[0.0; 3]).unwrap();
    assert!(s.info.unstable, "guard did not fire");
    assert!(s.terminated);
    assert_eq!(s.reward, 0.0);
    assert!(s.obs.iter().all(|x| x.is_finite()));
    assert_eq!(env.state(), (q.to_vec(), v.to_vec()), "state rolled back to the last finite one");
    // A normal step from a normal state does not fire it.
    env.reset(Some(0));
    assert!(!env.step(&[0.0; 3]).unwrap().info.unstable);
}
