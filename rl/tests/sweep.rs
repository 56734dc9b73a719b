//! `rl sweep --backend local`: every run of a plan ends with its metrics and policy in
//! ROOT/<env>/<algo>-s<seed>/; a second sweep skips the finished runs; a plan with more steps
//! resumes each run from its checkpoint (its earlier rows kept as they were); a run that fails is
//! retried once and reported with its log while the others finish; a bad plan is refused by name.

mod common;

use common::rows;
use std::path::{Path, PathBuf};
use std::process::Command;

fn rl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rl")).args(args).output().expect("rl runs")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rl-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// plans/smoke.toml with its root in `dir` and `steps` steps.
fn plan(dir: &Path, steps: usize) -> PathBuf {
    let smoke = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../plans/smoke.toml")).unwrap();
    let text = smoke
        .replace("root = \"runs/smoke\"", &format!("root = {:?}", dir.join("runs").display().to_string()))
        .replace("steps = 3000", &format!("steps = {steps}"));
    let p = dir.join("plan.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn text(o: &std::process::Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn local_sweep_runs_skips_and_resumes() {
    let d = tmp("local");
    let p = plan(&d, 2000);
    let o = rl(&["sweep", p.to_str().unwrap(), "--backend", "local", "--jobs", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("4 done, 0 already finished, 0 failed"), "{}", text(&o));
    let runs = d.join("runs/InvertedPendulum-v4");
    for r in ["sac-s1", "sac-s2", "td3-s1", "td3-s2"] {
        let csv = std::fs::read_to_string(runs.join(r).join("metrics.csv")).unwrap();
        assert_eq!(csv.lines().last().unwrap().split(',').next(), Some("2000"), "{r}: {csv}");
        assert!(runs.join(r).join("policy.safetensors").is_file(), "{r}");
    }
    let before = std::fs::read_to_string(runs.join("td3-s2/metrics.csv")).unwrap();
    // --dry-run lists the runs and where they stand, and starts none; Slurm's flags are refused.
    let o = rl(&["sweep", plan(&d, 3000).to_str().unwrap(), "--dry-run"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.matches("train --resume").count(), 4, "{out}");
    assert!(out.contains("# resumes from 2000"), "{out}");
    assert_eq!(std::fs::read_to_string(runs.join("td3-s2/metrics.csv")).unwrap(), before);
    let o = rl(&["sweep", p.to_str().unwrap(), "--submit"]);
    assert!(!o.status.success() && text(&o).contains("--submit is an option of --backend slurm"), "{}", text(&o));
    let p = plan(&d, 2000);
    let o = rl(&["sweep", p.to_str().unwrap(), "--jobs", "2"]);
    assert!(o.status.success() && text(&o).contains("0 done, 4 already finished"), "{}", text(&o));
    // More steps: each run continues from its checkpoint.
    let p = plan(&d, 3000);
    let o = rl(&["sweep", p.to_str().unwrap(), "--jobs", "2"]);
    assert!(o.status.success() && text(&o).contains("4 done"), "{}", text(&o));
    let log = std::fs::read_to_string(runs.join("td3-s2.log")).unwrap();
    assert!(log.contains("resuming td3 on InvertedPendulum-v4 at step 2000"), "{log}");
    let after = std::fs::read_to_string(runs.join("td3-s2/metrics.csv")).unwrap();
    let cols = |t: &str| {
        t.lines()
            .map(|l| l.split(',').take(1).chain(l.split(',').skip(2).take(2)).collect::<Vec<_>>().join(","))
            .collect::<Vec<_>>()
    };
    assert_eq!(cols(&after)[..cols(&before).len()], cols(&before)[..], "the first rows stay");
    assert_eq!(after.lines().last().unwrap().split(',').next(), Some("3000"));
    let o = rl(&["sweep", "status", p.to_str().unwrap()]);
    assert_eq!(String::from_utf8_lossy(&o.stdout).matches("done (3000 steps)").count(), 4, "{}", text(&o));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_failing_run_is_retried_once_and_reported() {
    let d = tmp("fail");
    let p = plan(&d, 1000);
    // A run that started and never checkpointed is set aside and run again.
    let partial = d.join("runs/InvertedPendulum-v4/td3-s1");
    std::fs::create_dir_all(&partial).unwrap();
    std::fs::write(partial.join("metrics.csv"), "step,wall_s\n").unwrap();
    // A checkpoint that cannot be resumed: the run fails on both attempts.
    let bad = d.join("runs/InvertedPendulum-v4/sac-s2");
    std::fs::create_dir_all(bad.join("checkpoint")).unwrap();
    std::fs::write(bad.join("checkpoint/state.json"), "{\"step\": 500}").unwrap();
    let o = rl(&["sweep", p.to_str().unwrap(), "--jobs", "2"]);
    let out = text(&o);
    assert!(!o.status.success(), "{out}");
    assert!(out.contains("sac-s2 failed") && out.contains("retrying once") && out.contains("failed again"), "{out}");
    assert!(out.contains("config.toml"), "the log's last lines say why: {out}");
    assert!(out.contains("3 done") && out.contains("1 failed: InvertedPendulum-v4/sac-s2"), "{out}");
    let aside = d.join("runs/InvertedPendulum-v4/td3-s1.unfinished-1/metrics.csv");
    assert!(out.contains("td3-s1 had no checkpoint") && aside.is_file(), "{out}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_plans_are_refused_by_name() {
    let d = tmp("bad");
    let cases = [
        ("envs = [\"Nope-v4\"]\nalgos = [\"sac\"]\nseeds = [1]\nsteps = 10\nroot = \"r\"\n", vec!["plan.toml", "Nope-v4"]),
        ("envs = [\"Hopper-v4\"]\nalgos = [\"sacc\"]\nseeds = [1]\nsteps = 10\nroot = \"r\"\n", vec!["plan.toml", "sacc"]),
        (
            "envs = [\"Hopper-v4\"]\nalgos = [\"sac\"]\nseeds = [1]\nsteps = 10\nroot = \"r\"\n[algo_set]\ntd3 = []\n",
            vec!["plan.toml", "algo_set.td3"],
        ),
        (
            "envs = [\"Hopper-v4\"]\nalgos = [\"sac\"]\nseeds = [1]\nsteps = 10\nroot = \"r\"\nset = [\"sac.nope=1\"]\n",
            vec!["plan.toml", "Hopper-v4/sac-s1", "nope"],
        ),
        ("envs = []\nalgos = [\"sac\"]\nseeds = [1]\nsteps = 10\nroot = \"r\"\n", vec!["plan.toml", "non-empty"]),
    ];
    for (plan, want) in cases {
        let p = d.join("plan.toml");
        std::fs::write(&p, plan).unwrap();
        let o = rl(&["sweep", p.to_str().unwrap()]);
        let err = text(&o);
        assert!(!o.status.success() && !err.contains("panicked"), "{plan}: {err}");
        for w in want {
            assert!(err.contains(w), "{plan}: {err:?} does not name {w:?}");
        }
    }
    assert!(!d.join("r").exists(), "no run started from a bad plan");
    let _ = std::fs::remove_dir_all(&d);
}

/// Every committed plan in plans/ names runs whose configurations validate (`--dry-run` builds
/// each run's config and starts nothing): a key renamed or a value refused in the code fails here,
/// not hours into a sweep.
#[test]
fn every_committed_plan_validates() {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../plans"));
    let mut plans: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    plans.sort();
    assert!(plans.len() >= 10, "{plans:?}");
    for p in plans {
        let o = rl(&["sweep", p.to_str().unwrap(), "--dry-run"]);
        assert!(o.status.success(), "{}: {}", p.display(), text(&o));
        assert!(String::from_utf8_lossy(&o.stdout).contains("rl train --env"), "{}: {}", p.display(), text(&o));
    }
}

/// The sweep process itself SIGKILLed mid-plan and started again (issue 48, item 4): its runs
/// stop at a checkpoint once it is gone, the new sweep waits for any still holding its
/// directory, every run ends once with the rows of a sweep left alone (none duplicated), and a
/// run that had a checkpoint continues from it rather than from zero.
#[test]
fn a_killed_sweep_restarts_and_every_run_ends_once() {
    let names = ["sac-s1", "sac-s2", "td3-s1", "td3-s2"];
    let clean = tmp("kill-clean");
    let o = rl(&["sweep", plan(&clean, 5000).to_str().unwrap(), "--jobs", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    let d = tmp("kill");
    let p = plan(&d, 5000);
    let runs = d.join("runs/InvertedPendulum-v4");
    let mut sweep = Command::new(env!("CARGO_BIN_EXE_rl"))
        .args(["sweep", p.to_str().unwrap(), "--jobs", "2"])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let step_of = |r: &str| common::checkpoint_step(&runs.join(r));
    let t = std::time::Instant::now();
    while names.iter().all(|r| step_of(r) < 2000) {
        assert!(t.elapsed().as_secs() < 120, "no run reached a checkpoint at 2000");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    sweep.kill().unwrap();
    sweep.wait().unwrap();
    let had: Vec<&str> = names.iter().copied().filter(|r| step_of(r) > 0).collect();
    let o = rl(&["sweep", p.to_str().unwrap(), "--jobs", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    let step = |row: &String| row.split(',').next().unwrap().parse::<u64>().unwrap();
    for r in names {
        let (got, want) = (rows(&runs.join(r)), rows(&clean.join("runs/InvertedPendulum-v4").join(r)));
        // Each step once, in order (no run wrote beside another); a run stopped by the sweep's
        // end adds the row of its stop (as Ctrl-C does); every other row is the clean sweep's.
        let steps: Vec<u64> = got.iter().map(step).collect();
        assert!(steps.windows(2).all(|w| w[0] < w[1]), "{r}: steps {steps:?}");
        let want_steps: std::collections::BTreeSet<u64> = want.iter().map(step).collect();
        let kept: Vec<String> = got.into_iter().filter(|row| want_steps.contains(&step(row))).collect();
        assert_eq!(kept, want, "{r}: {}", text(&o));
    }
    for r in &had {
        let log = std::fs::read_to_string(runs.join(format!("{r}.log"))).unwrap();
        assert!(log.contains("resuming"), "{r} had a checkpoint but started from zero: {log}");
    }
    assert!(!had.is_empty());
    let _ = std::fs::remove_dir_all(&d);
    let _ = std::fs::remove_dir_all(&clean);
}
