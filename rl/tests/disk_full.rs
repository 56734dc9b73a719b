//! A full disk under a run (issue 48, item 2): the run's directory sits on a small tmpfs (mounted
//! in a mount namespace of its own: `unshare -rm`, root or not), the disk is filled once the run
//! has checkpointed, and then: the run fails with an error that names the path and says there
//! is no space; its previous checkpoint and its exported policies are whole; with the space back,
//! `rl train --resume` ends it exactly as the run left alone.
//!
//! The outer test re-runs this binary inside the namespace for the inner one; where no namespace
//! can be made (no `unshare`, user namespaces off) it says so and fails, as CI must have one.

mod common;

use common::rows;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const ARGS: [&str; 22] = [
    "--env",
    "InvertedPendulum-v4",
    "--algo",
    "sac",
    "--steps",
    "6000",
    "--start-steps",
    "300",
    "--update-after",
    "300",
    "--eval-every",
    "500",
    "--set",
    "checkpoint_every=500",
    "--set",
    "sac.hidden=[32, 32]",
    "--set",
    "threads=1",
    "--set",
    "eval_episodes=2",
    "--quiet",
    "--seed",
];

fn rl() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rl"));
    c.stdout(Stdio::null());
    c
}

#[test]
fn a_full_disk_fails_the_run_by_name_and_loses_nothing() {
    // The disk filled to the last byte (the next export fails), and with a few pages spare (the
    // exports fit, a checkpoint's buffer.bin does not).
    for spare_kb in ["0", "24"] {
        let mnt = std::env::temp_dir().join(format!("rl-disk-full-{}-{spare_kb}", std::process::id()));
        std::fs::create_dir_all(&mnt).unwrap();
        let script = format!(
            "mount -t tmpfs -o size=8m tmpfs '{}' && exec '{}' --exact inside_a_small_filesystem --include-ignored --nocapture",
            mnt.display(),
            std::env::current_exe().unwrap().display()
        );
        let o = Command::new("unshare")
            .args(["-rm", "sh", "-c", &script])
            .env("RL_DISK_FULL_DIR", &mnt)
            .env("RL_DISK_SPARE_KB", spare_kb)
            .output();
        let o = o.expect("unshare runs (util-linux): the disk-full test needs a mount namespace");
        let (out, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(
            o.status.success() && out.contains("1 passed"),
            "the inner test failed ({spare_kb} KiB spare):\n{out}\n{err}"
        );
        println!("{}", out.lines().filter(|l| l.starts_with("the run said")).collect::<Vec<_>>().join("\n"));
        let _ = std::fs::remove_dir_all(&mnt);
    }
}

/// The inner test: `RL_DISK_FULL_DIR` is a small filesystem of this process's own.
#[test]
#[ignore = "run inside a mount namespace by a_full_disk_fails_the_run_by_name_and_loses_nothing"]
fn inside_a_small_filesystem() {
    let small = PathBuf::from(std::env::var("RL_DISK_FULL_DIR").expect("RL_DISK_FULL_DIR"));
    let alone = std::env::temp_dir().join(format!("rl-disk-alone-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&alone);
    assert!(rl().arg("train").args(ARGS).arg("1").arg("--out").arg(&alone).status().unwrap().success());

    let out = small.join("run");
    let child = rl().arg("train").args(ARGS).arg("1").arg("--out").arg(&out).stderr(Stdio::piped()).spawn().unwrap();
    let t = Instant::now();
    while !out.join("checkpoint/state.json").exists() {
        assert!(t.elapsed() < Duration::from_secs(60), "no checkpoint within a minute");
        std::thread::sleep(Duration::from_millis(5));
    }
    // Fill what is left of the filesystem.
    let filler = small.join("filler");
    let mut f = std::fs::File::create(&filler).unwrap();
    let block = vec![0u8; 1 << 16];
    while std::io::Write::write_all(&mut f, &block).is_ok() {}
    let spare: u64 = std::env::var("RL_DISK_SPARE_KB").ok().and_then(|v| v.parse().ok()).unwrap_or(0) << 10;
    let len = f.metadata().unwrap().len();
    f.set_len(len.saturating_sub(spare)).unwrap();
    drop(f);
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the run ended well on a full disk: {err}");
    assert!(err.contains(small.to_str().unwrap()) && err.to_lowercase().contains("no space"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    println!("the run said: {}", err.trim());
    // What is there is whole: the exports load, and no temporary file is left beside them.
    for file in ["policy.safetensors", "best.safetensors"] {
        rl::format::ExportedPolicy::load(&out.join(file)).unwrap_or_else(|e| panic!("{file}: {e:#}"));
    }
    let leftovers: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "partial files left: {leftovers:?}");
    // With the space back the run resumes from its last whole checkpoint and ends as the run left alone.
    std::fs::remove_file(&filler).unwrap();
    let o = rl().args(["train", "--resume"]).arg(&out).arg("--quiet").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(rows(&out), rows(&alone), "the resumed run's rows differ from the run left alone");
    let _ = std::fs::remove_dir_all(&alone);
    println!("1 passed");
}
