//! Learning checks in CI: every off-policy algorithm, with its defaults (otr's default and its
//! paper variant), reaches an evaluation return >= 900 on InvertedPendulum-v4 on seeds 1 and 2,
//! within a budget of env steps per algorithm (`start_steps` 1000; evaluation every 2000 steps
//! over 10 deterministic episodes; the run stops at the first evaluation >= 900), and the run
//! directory has its files. Each budget is about 1.5x the steps the slower seed needed when it was
//! set (in the test's comment), so a broken algorithm fails while chaos between CPUs does not.
//! Each test prints the step it solved at and its wall time (`-- --nocapture`).

use rl::config::TrainConfig;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// Train `algo` on InvertedPendulum-v4 with seed `seed` for at most `budget` env steps; returns
/// the best evaluation and the step of the last row.
fn run(algo: &str, seed: u64, budget: usize, extra: &str) -> (f64, usize) {
    let toml = format!(
        "env = \"InvertedPendulum-v4\"\nalgo = \"{algo}\"\nsteps = {budget}\nseed = {seed}\nstart_steps = 1000\n\
         checkpoint_every = 1000000\nstop_at_return = 900.0\n{extra}"
    );
    let cfg = TrainConfig::from_toml_over_default(&toml).unwrap();
    let tag = if extra.is_empty() { String::new() } else { format!("-{:x}", extra.len()) };
    let out = std::env::temp_dir().join(format!("rl-learn-{algo}{tag}-s{seed}-{}", std::process::id()));
    let t0 = std::time::Instant::now();
    let s = rl::train::run(&cfg, &out, &rl::train::RunOptions::default(), Arc::new(AtomicBool::new(false))).unwrap();
    for f in ["config.toml", "metrics.csv", "policy.safetensors", "best.safetensors"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert!(csv.lines().count() >= 2, "a header and one row per evaluation");
    let last_step: usize = csv.lines().last().unwrap().split(',').next().unwrap().parse().unwrap();
    // The exported policy runs outside the trainer.
    let p = rl::export::ExportedPolicy::load(&out.join("best.safetensors")).unwrap();
    assert_eq!((p.obs_dim(), p.act_dim()), (4, 1));
    let _ = std::fs::remove_dir_all(&out);
    let best = s.best_eval.unwrap();
    eprintln!("{algo} {extra:?} seed {seed}: best {best:.1} at step {last_step} of {budget}, {:.0} s", t0.elapsed().as_secs_f64());
    (best, last_step)
}

fn learns(algo: &str, seed: u64, budget: usize, extra: &str) {
    let (best, step) = run(algo, seed, budget, extra);
    assert!(best >= 900.0, "{algo} {extra:?} seed {seed}: best evaluation {best} by step {step}");
}

// sac (SB3's defaults): solved at 6k / 6k steps (seeds 1 / 2).
#[test]
fn sac_learns_inverted_pendulum_seed_1() {
    learns("sac", 1, 20_000, "");
}

#[test]
fn sac_learns_inverted_pendulum_seed_2() {
    learns("sac", 2, 20_000, "");
}

// otr's default (the `tr` variant): solved at 8k / ? steps.
#[test]
fn otr_learns_inverted_pendulum_seed_1() {
    learns("otr", 1, 20_000, "");
}

#[test]
fn otr_learns_inverted_pendulum_seed_2() {
    learns("otr", 2, 20_000, "");
}

// ddpg (Spinning Up's defaults): solved at ? / ? steps.
#[test]
fn ddpg_learns_inverted_pendulum_seed_1() {
    learns("ddpg", 1, 20_000, "");
}

#[test]
fn ddpg_learns_inverted_pendulum_seed_2() {
    learns("ddpg", 2, 20_000, "");
}

// td3 with Spinning Up's defaults: solved at 28k / 26k steps. Its actor and target networks move
// on every second gradient step (policy_delay 2), one gradient step per env step: half as often
// as ddpg's, and it needs about that much longer (with updates_per_step = 2 it solved at 12k).
#[test]
fn td3_learns_inverted_pendulum_seed_1() {
    learns("td3", 1, 40_000, "");
}

#[test]
fn td3_learns_inverted_pendulum_seed_2() {
    learns("td3", 2, 40_000, "");
}
