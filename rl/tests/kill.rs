//! Runs that survive being killed anywhere (issue 48, item 1): a short run of each family is
//! SIGKILLed at seeded random instants (anywhere in it: during a step, an evaluation or a
//! checkpoint write) and continued with `rl train --resume` each time; at the end its metrics
//! rows (wall-clock columns aside) and its exported policies equal those of the same run left
//! alone, bit for bit, and every resume found a checkpoint it could read (a run killed before
//! its first checkpoint starts again from step 0).
//!
//! Quick form here: `KILLS` kills per family, 4 by default. Long form, by hand:
//! `KILLS=50 cargo test --release -p rl --test kill`.

mod common;

use common::{checkpoint_step, rows};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn kills() -> usize {
    std::env::var("KILLS").ok().and_then(|v| v.parse().ok()).unwrap_or(4)
}

fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rl-kill-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `rl train ARGS --out OUT`, or `--resume OUT` once OUT has its config.toml.
fn command(args: &[&str], out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rl"));
    if out.join("config.toml").is_file() {
        c.args(["train", "--resume", out.to_str().unwrap(), "--quiet"]);
    } else {
        c.args(["train"]).args(args).args(["--out", out.to_str().unwrap(), "--quiet"]);
    }
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

fn policy(out: &Path, file: &str) -> Vec<(Vec<f32>, Vec<f32>)> {
    let p = rl::format::ExportedPolicy::load(&out.join(file)).unwrap_or_else(|e| panic!("{file}: {e:#}"));
    p.layers
}

fn killed_run_equals_uninterrupted(tag: &str, args: &[&str], steps: u64, seed: u64) {
    let alone = dir(&format!("{tag}-alone"));
    let start = Instant::now();
    let o = command(args, &alone).output().unwrap();
    assert!(o.status.success(), "{tag}: {}", String::from_utf8_lossy(&o.stderr));
    let full = start.elapsed();
    let (want_rows, want_policy, want_best) =
        (rows(&alone), policy(&alone, "policy.safetensors"), policy(&alone, "best.safetensors"));

    // Rounds of one killed run each, until `kills()` kills have landed inside runs.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut landed, mut rounds) = (0, 0);
    while landed < kills() {
        rounds += 1;
        assert!(rounds <= 10 * kills(), "{tag}: only {landed} kills landed in {rounds} rounds");
        let killed = dir(&format!("{tag}-killed"));
        loop {
            // Kill somewhere in what is left of the run (from its checkpoint on), or let it end.
            let left = 1.0 - checkpoint_step(&killed) as f64 / steps as f64;
            let wait = full.mul_f64((0.1 + 0.9 * left) * rng.random_range(0.05..1.0));
            let mut child = command(args, &killed).spawn().unwrap();
            let t = Instant::now();
            while t.elapsed() < wait && child.try_wait().unwrap().is_none() {
                std::thread::sleep(Duration::from_millis(2));
            }
            let running = child.try_wait().unwrap().is_none();
            if running && landed < kills() {
                child.kill().unwrap();
                landed += 1;
            }
            let o = child.wait_with_output().unwrap();
            let err = String::from_utf8_lossy(&o.stderr);
            if !running || o.status.success() {
                assert!(o.status.success(), "{tag}: the resumed run failed: {err}");
                break;
            }
            assert!(!err.contains("panicked"), "{tag}: a run panicked: {err}");
        }
        assert_eq!(rows(&killed), want_rows, "{tag}: metrics rows differ after kills (round {rounds})");
        assert!(policy(&killed, "policy.safetensors") == want_policy, "{tag}: policy.safetensors differs");
        assert!(policy(&killed, "best.safetensors") == want_best, "{tag}: best.safetensors differs");
        let _ = std::fs::remove_dir_all(&killed);
    }
    eprintln!("{tag}: {landed} kills landed in {rounds} killed runs, every one equal to the run left alone");
    let _ = std::fs::remove_dir_all(&alone);
}

const QUICK: [&str; 6] = ["--set", "threads=1", "--set", "eval_episodes=2", "--env", "InvertedPendulum-v4"];

#[test]
fn off_policy_run_survives_kills() {
    let mut args = QUICK.to_vec();
    args.extend([
        "--algo",
        "sac",
        "--steps",
        "2000",
        "--start-steps",
        "300",
        "--update-after",
        "300",
        "--eval-every",
        "250",
        "--set",
        "checkpoint_every=250",
        "--set",
        "sac.hidden=[32, 32]",
    ]);
    killed_run_equals_uninterrupted("sac", &args, 2000, 1);
}

#[test]
fn on_policy_run_survives_kills() {
    let mut args = QUICK.to_vec();
    args.extend([
        "--algo",
        "ppo",
        "--steps",
        "6000",
        "--eval-every",
        "1000",
        "--set",
        "checkpoint_every=1000",
        "--set",
        "ppo.steps_per_epoch=1000",
        "--set",
        "ppo.hidden=[32, 32]",
    ]);
    killed_run_equals_uninterrupted("ppo", &args, 12000, 2);
}

#[test]
fn path_consistency_run_survives_kills() {
    let mut args = QUICK.to_vec();
    args.extend([
        "--algo",
        "trust-pcl",
        "--steps",
        "2000",
        "--eval-every",
        "250",
        "--set",
        "checkpoint_every=250",
        "--set",
        "trust-pcl.learning_starts=300",
        "--set",
        "trust-pcl.hidden=[32, 32]",
    ]);
    killed_run_equals_uninterrupted("trust-pcl", &args, 2000, 3);
}

/// A run killed while writing its first checkpoint leaves `checkpoint.new/` alone: `--resume`
/// starts it again from step 0 (it answered "no checkpoint/state.json to resume from" before,
/// found by the test above), and the run ends as the one left alone.
#[test]
fn a_run_killed_in_its_first_checkpoint_write_starts_again() {
    let mut args = QUICK.to_vec();
    args.extend(["--algo", "ppo", "--steps", "2000", "--eval-every", "1000", "--set", "checkpoint_every=1000"]);
    args.extend(["--set", "ppo.steps_per_epoch=1000", "--set", "ppo.hidden=[16]"]);
    let alone = dir("first-alone");
    assert!(command(&args, &alone).status().unwrap().success());
    let killed = dir("first-killed");
    std::fs::create_dir_all(&killed).unwrap();
    for f in ["config.toml", "metrics.csv"] {
        std::fs::copy(alone.join(f), killed.join(f)).unwrap();
    }
    std::fs::create_dir_all(killed.join("checkpoint.new")).unwrap();
    std::fs::copy(alone.join("checkpoint/learner.safetensors"), killed.join("checkpoint.new/learner.safetensors"))
        .unwrap();
    let o = command(&args, &killed).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("starts again from step 0"), "{err}");
    assert_eq!(rows(&killed), rows(&alone));
    assert!(!killed.join("checkpoint.new").exists());
    let _ = std::fs::remove_dir_all(&alone);
    let _ = std::fs::remove_dir_all(&killed);
}

/// Two `rl train` on one run directory: the second is refused by name while the first holds it
/// (`.lock`), and can continue the run once the first is gone (its lock dies with it).
#[test]
fn a_run_directory_takes_one_trainer_at_a_time() {
    let mut args = QUICK.to_vec();
    args.extend(["--algo", "sac", "--steps", "200000", "--eval-every", "100000", "--set", "checkpoint_every=1000"]);
    let out = dir("lock");
    let mut first = command(&args, &out).spawn().unwrap();
    let t = Instant::now();
    while !out.join("checkpoint/state.json").exists() {
        assert!(t.elapsed() < Duration::from_secs(60), "no checkpoint within a minute");
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = command(&args, &out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("in use by another rl train"), "{err}");
    first.kill().unwrap();
    first.wait().unwrap();
    let mut again = command(&args, &out).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    assert!(again.try_wait().unwrap().is_none(), "the run did not continue once the first trainer was gone");
    again.kill().unwrap();
    again.wait().unwrap();
    let _ = std::fs::remove_dir_all(&out);
}
