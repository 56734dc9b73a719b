//! Soak tests: every registered env under long random-action rollouts, resetting on termination
//! or truncation, must never panic and must keep every observation, reward and info value finite.
//! Actions are mostly uniform in the action space, with occasional out-of-bounds and extreme
//! (up to ±1e150) actions and whole episodes of saturating bang-bang actions. Rejected actions
//! (NaN, infinite, wrong length) must be errors that leave the env untouched.
//!
//! Rarely the action is huge (up to ±f64::MAX). The actuators clamp it to their ctrlrange, so the
//! state stays finite, but the control cost is computed, as in Gymnasium, from the unclipped
//! action: `ctrl_cost_weight * sum(a^2)` overflows to +inf once |a| exceeds about 1e154, so the
//! reward is then -inf (numpy gives the same). For those steps only "not NaN" is required of the
//! reward and the info values.
//!
//! `soak_20k_steps_per_env` runs in CI; the 1e6-step variant is run by hand:
//! `cargo test --release --test soak -- --ignored`. The same soaks run on the rapier engine
//! (`physics: "rapier"`) for every id it steps, 5k steps each in CI (rapier is ~10x slower).

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use robots::{make, make_default, BoxSpace, Env, EnvError, VecEnv, ENV_IDS};

/// What a soak saw, for the summary line.
#[derive(Debug, Default)]
struct Stats {
    episodes: usize,
    truncations: usize,
    unstable: usize,
    out_of_bounds: usize,
    extreme: usize,
    huge: usize,
}

/// Extreme but with a finite control cost.
const EXTREMES: &[f64] = &[1e150, -1e150, 1e12, -1e12, 1e6, -1e6, f64::MIN_POSITIVE, -0.0];
/// Huge: the control cost overflows.
const HUGE: &[f64] = &[f64::MAX, -f64::MAX, 1e300, -1e300, 1e155, -1e155];

/// How the next action is drawn.
enum Kind {
    Uniform,
    OutOfBounds,
    Extreme,
    Huge,
}

fn draw(rng: &mut StdRng, space: &BoxSpace, kind: &Kind, a: &mut [f64]) {
    for (k, x) in a.iter_mut().enumerate() {
        let (lo, hi) = (space.low[k], space.high[k]);
        let bounded = lo.is_finite() && hi.is_finite() && hi > lo;
        *x = match kind {
            Kind::Uniform if bounded => rng.random_range(lo..hi),
            Kind::Uniform => rng.random_range(-1.0..1.0),
            Kind::OutOfBounds if bounded => {
                let w = 10.0 * (hi - lo);
                rng.random_range(lo - w..hi + w)
            }
            Kind::OutOfBounds => rng.random_range(-100.0..100.0),
            Kind::Extreme => EXTREMES[rng.random_range(0..EXTREMES.len())],
            Kind::Huge => HUGE[rng.random_range(0..HUGE.len())],
        };
    }
}

fn assert_finite(id: &str, what: &str, t: usize, obs: &[f64], dim: usize) {
    assert_eq!(obs.len(), dim, "{id}: {what} at step {t} has {} elements, the space {dim}", obs.len());
    if let Some(k) = obs.iter().position(|x| !x.is_finite()) {
        panic!("{id}: {what} at step {t}: element {k} is {} (obs {obs:?})", obs[k]);
    }
}

/// A bad action is an error and changes nothing: same state, same step count.
fn assert_rejected(id: &str, env: &mut dyn Env, action: &[f64], t: usize) {
    let before = (env.state(), env.elapsed_steps(), env.obs());
    match env.step(action) {
        Err(EnvError::ActionLength { .. } | EnvError::ActionNotFinite { .. }) => {}
        other => panic!("{id}: step {t}: action {action:?} should be rejected, got {other:?}"),
    }
    assert_eq!(
        (env.state(), env.elapsed_steps(), env.obs()),
        before,
        "{id}: step {t}: a rejected action changed the env"
    );
}

fn soak(id: &str, kwargs: &serde_json::Map<String, serde_json::Value>, steps: usize, seed: u64) -> Stats {
    let mut env = make(id, kwargs).unwrap();
    let (space, dim, adim) = (env.action_space(), env.obs_dim(), env.action_dim());
    let mut rng = StdRng::seed_from_u64(seed);
    let mut stats = Stats::default();
    let mut action = vec![0.0; adim];
    let (obs, _) = env.reset(Some(seed));
    assert_finite(id, "reset obs", 0, &obs, dim);
    // Every 10th episode (the 4th, 14th, ...) saturates: all actions extreme.
    let mut bang_bang = false;
    for t in 0..steps {
        let kind = match rng.random::<f64>() {
            _ if bang_bang => Kind::Extreme,
            p if p < 0.97 => Kind::Uniform,
            p if p < 0.99 => Kind::OutOfBounds,
            p if p < 0.998 => Kind::Extreme,
            _ => Kind::Huge,
        };
        let huge = matches!(kind, Kind::Huge);
        match kind {
            Kind::OutOfBounds => stats.out_of_bounds += 1,
            Kind::Extreme => stats.extreme += 1,
            Kind::Huge => stats.huge += 1,
            Kind::Uniform => {}
        }
        draw(&mut rng, &space, &kind, &mut action);
        if t % 997 == 0 {
            let mut bad = action.clone();
            bad[rng.random_range(0..adim)] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][t % 3];
            assert_rejected(id, &mut *env, &bad, t);
            assert_rejected(id, &mut *env, &action[..adim - 1], t);
        }
        let s = env.step(&action).unwrap_or_else(|e| panic!("{id}: step {t}: action {action:?}: {e}"));
        assert_finite(id, "obs", t, &s.obs, dim);
        let ok = |v: f64| if huge { !v.is_nan() } else { v.is_finite() };
        assert!(ok(s.reward), "{id}: step {t}: reward {} (action {action:?})", s.reward);
        for (k, v) in s.info.values.iter() {
            assert!(ok(v), "{id}: step {t}: info[{k}] = {v} (action {action:?})");
        }
        stats.unstable += usize::from(s.info.unstable);
        if s.terminated || s.truncated {
            stats.episodes += 1;
            stats.truncations += usize::from(s.truncated);
            assert!(env.elapsed_steps() <= env.max_episode_steps(), "{id}: episode longer than the time limit");
            let (obs, _) = env.reset(None);
            assert_finite(id, "reset obs", t, &obs, dim);
            bang_bang = stats.episodes % 10 == 3;
        } else {
            assert!(
                env.elapsed_steps() < env.max_episode_steps(),
                "{id}: step {t}: time limit passed without truncation"
            );
        }
    }
    // The env's guard rolls an exploded state back and ends the episode with reward 0, which
    // every finiteness check above would pass through: it must not have fired.
    assert_eq!(stats.unstable, 0, "{id}: the instability guard fired in {} of {steps} steps", stats.unstable);
    stats
}

/// Soak every env, one thread per env; report all failures, not just the first.
fn soak_all(steps: usize) {
    soak_ids(ENV_IDS, &serde_json::Map::new(), steps);
}

/// The rapier engine's kwargs.
fn rapier() -> serde_json::Map<String, serde_json::Value> {
    serde_json::json!({"physics": "rapier"}).as_object().unwrap().clone()
}

fn soak_ids(ids: &[&str], kwargs: &serde_json::Map<String, serde_json::Value>, steps: usize) {
    let results: Vec<(&str, std::thread::Result<Stats>)> = std::thread::scope(|s| {
        let handles: Vec<_> = ids
            .iter()
            .enumerate()
            .map(|(i, &id)| {
                (
                    id,
                    std::thread::Builder::new()
                        .name(id.into())
                        .spawn_scoped(s, move || soak(id, kwargs, steps, 1000 + i as u64))
                        .unwrap(),
                )
            })
            .collect();
        handles.into_iter().map(|(id, h)| (id, h.join())).collect()
    });
    let mut failed = Vec::new();
    for (id, r) in results {
        match r {
            Ok(st) => eprintln!("{id} {kwargs:?}: {steps} steps: {st:?}"),
            Err(_) => failed.push(id),
        }
    }
    assert!(failed.is_empty(), "soak failed for {failed:?} (see the panics above)");
}

#[test]
fn soak_20k_steps_per_env() {
    soak_all(20_000);
}

#[test]
#[ignore = "long: run by hand with `cargo test --release --test soak -- --ignored`"]
fn soak_1e6_steps_per_env() {
    soak_all(1_000_000);
}

#[test]
fn soak_rapier_5k_steps_per_env() {
    soak_ids(ENV_IDS, &rapier(), 5_000);
}

#[test]
#[ignore = "long: run by hand with `cargo test --release --test soak -- --ignored`"]
fn soak_rapier_1e6_steps_per_env() {
    soak_ids(ENV_IDS, &rapier(), 1_000_000);
}

#[test]
fn bad_actions_are_errors_for_every_env() {
    for &id in ENV_IDS {
        let mut env = make_default(id).unwrap();
        env.reset(Some(0));
        let n = env.action_dim();
        env.step(&vec![0.0; n]).unwrap();
        for k in 0..n {
            for bad in [f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut a = vec![0.0; n];
                a[k] = bad;
                assert!(
                    matches!(env.step(&a), Err(EnvError::ActionNotFinite { index, .. }) if index == k),
                    "{id}: {a:?}"
                );
                assert_rejected(id, &mut *env, &a, 1);
            }
        }
        for len in [0, n - 1, n + 1, 2 * n] {
            let a = vec![0.0; len];
            assert!(
                matches!(env.step(&a), Err(EnvError::ActionLength { got, want }) if got == len && want == n),
                "{id}: length {len}"
            );
            assert_rejected(id, &mut *env, &a, 1);
        }
        assert_eq!(env.elapsed_steps(), 1, "{id}: rejected actions counted as steps");

        // The vectorised env rejects them too, before stepping any instance.
        let mut v = VecEnv::new(id, &serde_json::Map::new(), 3).unwrap();
        v.reset(Some(0));
        let mut a = vec![0.0; 3 * n];
        a[2 * n] = f64::NAN;
        assert!(matches!(v.step(&a), Err(EnvError::ActionNotFinite { index, .. }) if index == 2 * n), "{id}: vec NaN");
        assert!(matches!(v.step(&a[1..]), Err(EnvError::ActionLength { .. })), "{id}: vec length");
        assert!((0..3).all(|i| v.env(i).elapsed_steps() == 0), "{id}: a rejected batch stepped an instance");
        a[2 * n] = 0.0;
        v.step(&a).unwrap();
        assert!(
            v.obs().iter().chain(v.final_obs()).chain(v.rewards()).all(|x| x.is_finite()),
            "{id}: vec step not finite"
        );
    }
}
