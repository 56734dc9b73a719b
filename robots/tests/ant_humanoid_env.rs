//! Ant and Humanoid env contracts: observation sizes per version and switch, keyword parameters,
//! contact forces zero after reset and present after landing, termination ranges.

use robots::{make, make_default};
use serde_json::json;

fn kw(v: serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
    v.as_object().unwrap().clone()
}

#[test]
fn ant_observation_sizes() {
    assert_eq!(make_default("Ant-v4").unwrap().obs_dim(), 27);
    assert_eq!(make("Ant-v4", &kw(json!({"use_contact_forces": true}))).unwrap().obs_dim(), 111);
    assert_eq!(
        make("Ant-v4", &kw(json!({"exclude_current_positions_from_observation": false}))).unwrap().obs_dim(),
        29
    );
    assert_eq!(make_default("Ant-v5").unwrap().obs_dim(), 105);
    assert_eq!(make("Ant-v5", &kw(json!({"include_cfrc_ext_in_observation": false}))).unwrap().obs_dim(), 27);
    let env = make_default("Ant-v5").unwrap();
    assert_eq!(env.action_dim(), 8);
    assert!((env.dt() - 0.05).abs() < 1e-15);
    assert!(make("Ant-v4", &kw(json!({"include_cfrc_ext_in_observation": true}))).is_err(), "a v5-only key");
    assert!(make("Ant-v5", &kw(json!({"use_contact_forces": true}))).is_err(), "a v4-only key");
    assert!(make("Ant-v5", &kw(json!({"main_body": "no_such_body"}))).is_err());
    assert!(make("Ant-v5", &kw(json!({"main_body": "torso"}))).is_ok());
}

#[test]
fn ant_contact_forces_are_zero_after_reset_and_appear_on_the_ground() {
    let mut env = make_default("Ant-v5").unwrap();
    let (obs, _) = env.reset(Some(0));
    assert!(obs[27..].iter().all(|&x| x == 0.0), "cfrc_ext is zero right after a reset, as in MuJoCo");
    let mut touched = false;
    for _ in 0..40 {
        let s = env.step(&[0.0; 8]).unwrap();
        assert!(s.obs[27..].iter().all(|x| (-1.0..=1.0).contains(x)), "clipped to contact_force_range");
        touched |= s.obs[27..].iter().any(|&x| x != 0.0);
    }
    assert!(touched, "the ant lands and its contact forces show");
}

#[test]
fn ant_terminates_outside_the_healthy_z_range() {
    let mut env = make_default("Ant-v4").unwrap();
    env.reset(Some(0));
    let (mut q, v) = env.state();
    q[2] = 1.5;
    env.set_state(&q, &v).unwrap();
    let (_, terminated, _) = env.evaluate(&q, &[0.0; 8]);
    assert!(terminated, "z = 1.5 is above healthy_z_range (0.2, 1.0)");
    let env2 = make("Ant-v4", &kw(json!({"healthy_z_range": [0.2, 2.0]}))).unwrap();
    let mut env2 = env2;
    env2.set_state(&q, &v).unwrap();
    assert!(!env2.evaluate(&q, &[0.0; 8]).1);
}

#[test]
fn humanoid_observation_sizes() {
    assert_eq!(make_default("Humanoid-v4").unwrap().obs_dim(), 376);
    assert_eq!(
        make("Humanoid-v4", &kw(json!({"exclude_current_positions_from_observation": false}))).unwrap().obs_dim(),
        378
    );
    assert_eq!(make_default("Humanoid-v5").unwrap().obs_dim(), 348);
    let no_parts = make(
        "Humanoid-v5",
        &kw(json!({"include_cinert_in_observation": false, "include_cvel_in_observation": false,
                   "include_qfrc_actuator_in_observation": false, "include_cfrc_ext_in_observation": false})),
    )
    .unwrap();
    assert_eq!(no_parts.obs_dim(), 45);
    let mut env = make_default("Humanoid-v5").unwrap();
    let (obs, _) = env.reset(Some(1));
    assert_eq!(obs.len(), 348);
    assert_eq!(env.action_dim(), 17);
    assert_eq!(env.action_space().high, vec![0.4; 17]);
    assert!(obs[348 - 78..].iter().all(|&x| x == 0.0), "cfrc_ext zero after reset");
}

#[test]
fn humanoid_falls_and_terminates() {
    let mut env = make_default("Humanoid-v5").unwrap();
    env.reset(Some(2));
    let mut steps = 0;
    loop {
        let s = env.step(&[0.0; 17]).unwrap();
        steps += 1;
        assert!(
            !s.info.unstable && s.obs.iter().all(|x| x.is_finite()),
            "the instability guard fired or an observation is not finite"
        );
        if s.terminated {
            assert!(env.state().0[2] <= 1.0);
            break;
        }
        assert!(steps < 1000, "a passive humanoid falls");
    }
}

/// An inverted range is an error naming its key, not a panic in the step's clip (found by the
/// long fuzz of env_kwargs_structured: `contact_force_range: [0.0, -1.3e-308]` panicked in
/// `f64::clamp`), and an empty range is allowed.
#[test]
fn an_inverted_range_is_refused_by_name() {
    for (id, key) in
        [("Ant-v4", "contact_force_range"), ("Humanoid-v5", "contact_cost_range"), ("Hopper-v4", "healthy_z_range")]
    {
        let kwargs = serde_json::json!({ key: [0.0, -1.296599556073064e-308], "use_contact_forces": true });
        let mut k = kwargs.as_object().unwrap().clone();
        if id != "Ant-v4" {
            k.remove("use_contact_forces");
        }
        let e = robots::make(id, &k).err().unwrap_or_else(|| panic!("{id}: {key} inverted was accepted")).to_string();
        assert!(e.contains(key) && e.contains("low <= high"), "{id}: {e}");
    }
    let k = serde_json::json!({"contact_force_range": [0.5, 0.5], "use_contact_forces": true});
    let mut env = robots::make("Ant-v4", k.as_object().unwrap()).unwrap();
    env.reset(Some(1));
    env.step(&vec![0.0; env.action_dim()]).unwrap();
}
