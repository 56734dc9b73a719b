//! An episode from a seed is the same whatever came before it (Gymnasium's env_checker checks
//! this): on every id and both engines, the first 20 steps after `reset(Some(3))` are equal bit
//! for bit in a fresh env and in one that ran another episode first. Found by issue 47's
//! check_env on rapier, whose contact warm start outlived the reset.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn trace(env: &mut dyn robots::Env, seed: u64) -> Vec<u64> {
    let (obs, _) = env.reset(Some(seed));
    let mut out: Vec<u64> = obs.iter().map(|x| x.to_bits()).collect();
    let space = env.action_space();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..20 {
        let a: Vec<f64> = space.low.iter().zip(&space.high).map(|(l, h)| rng.random_range(*l..*h)).collect();
        let s = env.step(&a).unwrap();
        out.extend(s.obs.iter().map(|x| x.to_bits()));
        out.push(s.reward.to_bits());
        if s.terminated {
            break;
        }
    }
    out
}

#[test]
fn an_episode_from_a_seed_does_not_depend_on_the_episodes_before() {
    for physics in ["mujoco", "rapier"] {
        for id in robots::ENV_IDS {
            let kwargs = serde_json::json!({ "physics": physics });
            let kwargs = kwargs.as_object().unwrap();
            let fresh = trace(robots::make(id, kwargs).unwrap().as_mut(), 3);
            let mut env = robots::make(id, kwargs).unwrap();
            trace(env.as_mut(), 8);
            assert_eq!(trace(env.as_mut(), 3), fresh, "{id} on {physics}: the episode depends on the one before");
        }
    }
}

/// An infinite `reset_noise_scale` (the string "inf", which number keys accept for ranges) is an
/// error naming the key on every id; it made reset panic before (found by tests/fuzz_parsers.rs,
/// issue 48).
#[test]
fn an_infinite_reset_noise_scale_is_refused_by_name() {
    for id in robots::ENV_IDS {
        let kwargs = serde_json::json!({ "reset_noise_scale": "inf" });
        match robots::make(id, kwargs.as_object().unwrap()) {
            Ok(_) => panic!("{id}: an infinite reset_noise_scale was taken"),
            Err(e) => assert!(e.to_string().contains("reset_noise_scale"), "{id}: {e}"),
        }
    }
}

/// A finite reset_noise_scale too large to give a finite reset state is refused by name too
/// (the long fuzz of env_kwargs_structured: Hopper-v5 with 1.7e308 panicked in the uniform draw),
/// and the largest one taken resets and steps on every id without a panic.
#[test]
fn a_huge_reset_noise_scale_is_refused_and_the_largest_taken_steps() {
    for id in robots::ENV_IDS {
        let kwargs = serde_json::json!({ "reset_noise_scale": 1.7024552264217484e308 });
        match robots::make(id, kwargs.as_object().unwrap()) {
            Ok(_) => panic!("{id}: reset_noise_scale 1.7e308 was taken"),
            Err(e) => assert!(e.to_string().contains("reset_noise_scale"), "{id}: {e}"),
        }
        for physics in ["mujoco", "rapier"] {
            let kwargs =
                serde_json::json!({ "reset_noise_scale": robots::kwargs::MAX_NOISE_SCALE, "physics": physics });
            let mut env = match robots::make(id, kwargs.as_object().unwrap()) {
                Ok(env) => env,
                // InvertedPendulum-v4 has no reset_noise_scale in Gymnasium either.
                Err(e) if e.to_string().contains("not a keyword parameter") => break,
                Err(e) => panic!("{id} {physics}: {e}"),
            };
            env.reset(Some(3));
            let _ = env.step(&vec![0.0; env.action_dim()]);
        }
    }
}

/// A restored episode state goes on as the episode would have, bit for bit, on every id of the
/// MuJoCo engine: the state carries the solver's warm start (Humanoid's PGS starts from the last
/// step's acceleration, as MuJoCo's does), so a run resumed from a checkpoint steps as the
/// uninterrupted one, whatever the env it is restored into did before.
#[test]
fn a_restored_episode_goes_on_as_the_episode_would_have() {
    let steps = |env: &mut dyn robots::Env, n: usize, seed: u64| -> Vec<u64> {
        let space = env.action_space();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::new();
        for _ in 0..n {
            let a: Vec<f64> = space.low.iter().zip(&space.high).map(|(l, h)| rng.random_range(*l..*h)).collect();
            let s = env.step(&a).unwrap();
            out.extend(s.obs.iter().map(|x| x.to_bits()));
            out.push(s.reward.to_bits());
        }
        out
    };
    for id in robots::ENV_IDS {
        let kwargs = serde_json::Map::new();
        let mut env = robots::make(id, &kwargs).unwrap();
        env.reset(Some(3));
        steps(env.as_mut(), 15, 1);
        let saved = env.episode_state();
        let json = serde_json::to_string(&saved).unwrap();
        let on = steps(env.as_mut(), 10, 2);
        let mut other = robots::make(id, &kwargs).unwrap();
        other.reset(Some(9));
        steps(other.as_mut(), 7, 4);
        other.restore_episode_state(&serde_json::from_str(&json).unwrap()).unwrap();
        assert_eq!(steps(other.as_mut(), 10, 2), on, "{id}: the restored episode went another way");
    }
}
