//! `checkpoint_keep_every` and `rl train --branch`: a run keeps the checkpoints of its multiples;
//! a branch from one with nothing changed takes the source's own next steps (rows and policy bit
//! for bit), a branch with a key changed shares the source's rows to the branch step and then
//! departs; what a branch may not change, or where it may not go, is refused by name.

mod common;

use common::rows;
use std::path::Path;
use std::process::Command;

fn rl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rl")).args(args).output().expect("rl runs")
}

fn ok(args: &[&str]) -> String {
    let out = rl(args);
    assert!(out.status.success(), "rl {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn err(args: &[&str]) -> String {
    let out = rl(args);
    assert!(!out.status.success(), "rl {args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn step_of(row: &str) -> usize {
    row.split(',').next().unwrap().parse().unwrap()
}

fn policy(dir: &Path) -> rl::format::ExportedPolicy {
    rl::format::ExportedPolicy::load(&dir.join("policy.safetensors")).unwrap()
}

#[test]
fn a_branch_continues_its_source_or_departs_from_it() {
    let tmp = std::env::temp_dir().join(format!("rl-branch-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    let cfg = tmp.join("cfg.toml");
    // Small networks: this checks the mechanics, not learning. Two envs, so steps move by 2.
    std::fs::write(
        &cfg,
        "env = \"InvertedPendulum-v4\"\nseed = 3\nenvs = 2\nstart_steps = 500\nupdate_after = 500\neval_every = 400\n\
         eval_episodes = 2\ncheckpoint_every = 400\ncheckpoint_keep_every = 800\n\
         [otr]\nbatch_size = 32\nn_action_samples = 8\nhidden = [32, 32]\n",
    )
    .unwrap();
    let (source, same, other) = (tmp.join("source"), tmp.join("same"), tmp.join("other"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    ok(&["train", "--config", &s(&cfg), "--algo", "otr", "--steps", "2000", "--out", &s(&source), "--quiet"]);
    // The multiples of 800 are kept (whole, with the best policy so far); 400 and 1200 are not.
    for step in [800, 1600] {
        let kept = source.join(format!("checkpoints/{step}"));
        for f in ["state.json", "learner.safetensors", "buffer.bin", "policy.safetensors", "best.safetensors"] {
            assert!(kept.join(f).is_file(), "{} lacks {f}", kept.display());
        }
    }
    let kept: Vec<String> = std::fs::read_dir(source.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(kept.len(), 2, "{kept:?}");

    // Nothing changed: the branch from 800 is the source from 800 on, bit for bit.
    let out = ok(&["train", "--branch", &s(&source.join("checkpoints/800")), "--out", &s(&same), "--quiet"]);
    assert!(out.contains("branching otr on InvertedPendulum-v4") && out.contains("at step 800"), "{out}");
    assert_eq!(rows(&same), rows(&source), "an unchanged branch departs from its source");
    assert!(policy(&same).layers == policy(&source).layers, "an unchanged branch ends with another policy");

    // A key changed: the rows to 800 are the source's, every evaluation after differs.
    ok(&[
        "train",
        "--branch",
        &s(&source.join("checkpoints/800")),
        "--out",
        &s(&other),
        "--set",
        "otr.lr_pi=0.003",
        "--steps",
        "1600",
        "--quiet",
    ]);
    let (a, b) = (rows(&source), rows(&other));
    let before = |r: &Vec<String>| r.iter().filter(|x| step_of(x) <= 800).cloned().collect::<Vec<_>>();
    assert_eq!(before(&a), before(&b));
    let after: Vec<(&String, &String)> = a.iter().zip(&b).filter(|(x, _)| step_of(x) > 800).collect();
    assert_eq!(after.len(), 2, "rows after the branch step: {b:?}");
    assert!(after.iter().all(|(x, y)| x != y), "a changed rate took the source's steps: {after:?}");
    let config = std::fs::read_to_string(other.join("config.toml")).unwrap();
    assert!(config.contains("lr_pi = 0.003") && config.contains("steps = 1600"), "{config}");
    let provenance: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(other.join("branch.json")).unwrap()).unwrap();
    assert_eq!((provenance["step"].as_u64(), provenance["set"][0].as_str()), (Some(800), Some("otr.lr_pi=0.003")));
    // The branch is a run like any other: it resumes.
    ok(&["train", "--resume", &s(&other), "--steps", "2000", "--quiet"]);
    assert_eq!(rows(&other).last().map(|r| step_of(r)), Some(2000));

    // What a branch may not change, and where it may not go.
    let kept800 = s(&source.join("checkpoints/800"));
    let fresh = s(&tmp.join("fresh"));
    for (key, setting) in [("seed", "seed=4"), ("env", "env=Hopper-v4"), ("envs", "envs=3"), ("algo", "algo=sac")] {
        let e = err(&["train", "--branch", &kept800, "--out", &fresh, "--set", setting]);
        assert!(e.contains(&format!("--set {key}: a branch keeps the {key}")), "{setting}: {e}");
    }
    let e = err(&["train", "--branch", &kept800, "--out", &fresh, "--seed", "4"]);
    assert!(e.contains("--seed cannot be combined with --branch"), "{e}");
    let e = err(&["train", "--branch", &kept800, "--set", "otr.lr_pi=0.003"]);
    assert!(e.contains("--branch needs --out"), "{e}");
    let e = err(&["train", "--branch", &kept800, "--out", &s(&same)]);
    assert!(e.contains("not empty"), "{e}");
    let e = err(&["train", "--branch", &kept800, "--out", &fresh, "--steps", "800"]);
    assert!(e.contains("at step 800"), "{e}");
    // A changed key the checkpoint's learner does not fit is refused, and leaves no directory.
    let e = err(&["train", "--branch", &kept800, "--out", &fresh, "--set", "otr.hidden=[16, 16]"]);
    assert!(e.contains("learner.safetensors") || e.contains("shape"), "{e}");
    assert!(!tmp.join("fresh").exists(), "a branch that could not start left its directory");
    let e = err(&["train", "--branch", &s(&tmp), "--out", &fresh]);
    assert!(e.contains("no checkpoint/state.json"), "{e}");
    assert!(!tmp.join("fresh").exists(), "a refused branch left a directory");
    // With three envs the steps are multiples of 3: the kept checkpoints are the first scheduled
    // ones at or after each multiple of the interval.
    let three = tmp.join("three");
    ok(&[
        "train",
        "--config",
        &s(&cfg),
        "--steps",
        "900",
        "--out",
        &s(&three),
        "--quiet",
        "--set",
        "envs=3",
        "--set",
        "checkpoint_every=200",
        "--set",
        "checkpoint_keep_every=400",
    ]);
    let mut kept: Vec<String> = std::fs::read_dir(three.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    kept.sort();
    assert_eq!(kept, ["402", "801"]);
    let e = err(&["train", "--config", &s(&cfg), "--set", "checkpoint_keep_every=600", "--out", &fresh]);
    assert!(e.contains("checkpoint_keep_every (600) must be a multiple of checkpoint_every (400)"), "{e}");
    let _ = std::fs::remove_dir_all(&tmp);
}
