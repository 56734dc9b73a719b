//! Committed checkpoints keep loading: `data/checkpoints/otr-v1/` (format `rl-checkpoint/1`, an
//! off-policy run) and `ppo-v1/` (`rl-onpolicy-checkpoint/1`), written by this rl on 2026-12-18
//! with `rl train --config data/checkpoints/NAME.toml --algo ALGO --steps 400|200 --out ...`.
//! A change to the checkpoint files that old runs cannot resume from fails here; a new format
//! gets a new tag and a new fixture beside these, and these must still load or be refused by name.

use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/checkpoints").join(name)
}

/// A copy of the fixture in a fresh temporary directory of the test `tag` (a resume writes into
/// its run directory; tests run in parallel).
fn copy_of(name: &str, tag: &str) -> PathBuf {
    let to = std::env::temp_dir().join(format!("rl-fixture-{name}-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&to);
    let from = fixture(name);
    for sub in ["", "checkpoint"] {
        std::fs::create_dir_all(to.join(sub)).unwrap();
        for e in std::fs::read_dir(from.join(sub)).unwrap() {
            let e = e.unwrap();
            if e.file_type().unwrap().is_file() {
                std::fs::copy(e.path(), to.join(sub).join(e.file_name())).unwrap();
            }
        }
    }
    to
}

fn state(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("checkpoint/state.json")).unwrap()).unwrap()
}

/// The learner restored from the fixture's learner.safetensors is the policy the checkpoint
/// exported beside it, weight for weight, and its replay buffer holds every transition the run
/// had taken; the run then resumes and trains on.
#[test]
fn off_policy_fixture_loads_and_resumes() {
    let dir = copy_of("otr-v1", "resume");
    let st = state(&dir);
    assert_eq!(
        (st["format"].as_str(), st["step"].as_u64(), st["seed"].as_u64()),
        (Some("rl-checkpoint/1"), Some(400), Some(7))
    );
    let (cfg, learner, buffer) = rl::run::Trainer::checkpointed_learner(&dir, Some(1)).unwrap();
    assert_eq!(
        (cfg.algo.name(), cfg.env.as_str(), cfg.otr.hidden.as_slice()),
        ("otr", "InvertedPendulum-v4", &[8, 8][..])
    );
    assert_eq!(buffer.len(), 400);
    let exported = rl::format::ExportedPolicy::from_policy(learner.policy(), &cfg.env, cfg.algo.name());
    let written = rl::format::ExportedPolicy::load(&dir.join("checkpoint/policy.safetensors")).unwrap();
    assert!(exported.layers == written.layers, "the restored policy differs from the one the checkpoint exported");

    let out = Command::new(env!("CARGO_BIN_EXE_rl"))
        .args(["train", "--resume", dir.to_str().unwrap(), "--steps", "800", "--quiet"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let st = state(&dir);
    assert_eq!(st["step"].as_u64(), Some(800));
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let steps: Vec<&str> = csv.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
    assert_eq!(steps, ["400", "800"], "the fixture's row, then the resumed run's");
    // The fixture's row predates the `unstable` column: under today's header it reads NaN there.
    let header = csv.lines().next().unwrap();
    assert_eq!(header, rl::run::CSV_HEADER);
    assert!(csv.lines().all(|l| l.split(',').count() == header.split(',').count()), "{csv}");
    assert!(csv.lines().nth(1).unwrap().ends_with(",NaN"), "{csv}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run whose checkpoint predates `policy_average` and whose config.toml is given the key
/// resumes with an average started from the policy as the checkpoint left it, evaluates it and
/// checkpoints it.
#[test]
fn off_policy_fixture_starts_an_average_on_resume() {
    let dir = copy_of("otr-v1", "average");
    let path = dir.join("config.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(!text.contains("policy_average"), "{text}");
    std::fs::write(&path, text.replacen("\nseed = ", "\npolicy_average = 0.99\nseed = ", 1)).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rl"))
        .args(["train", "--resume", dir.to_str().unwrap(), "--steps", "800", "--quiet"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let at = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let last: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
    assert_eq!(last[0], "800", "{csv}");
    let avg: f64 = last[at("eval_avg_mean")].parse().unwrap();
    assert!(avg.is_finite(), "{csv}");
    // The fixture's own row (step 400) has no average: NaN under today's header.
    assert!(csv.lines().nth(1).unwrap().ends_with(",NaN,NaN,NaN"), "{csv}");
    assert!(dir.join("policy_avg.safetensors").is_file() && dir.join("checkpoint/average.safetensors").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The same for an on-policy checkpoint (no replay buffer; an observation normaliser).
#[test]
fn on_policy_fixture_loads_and_resumes() {
    let dir = copy_of("ppo-v1", "resume");
    let st = state(&dir);
    assert_eq!((st["format"].as_str(), st["step"].as_u64()), (Some("rl-onpolicy-checkpoint/1"), Some(200)));
    assert!(st["normalizer"].is_object(), "the fixture has a normaliser");
    let t = rl::run::Trainer::resume(&dir, None).unwrap();
    let written = rl::format::ExportedPolicy::load(&dir.join("checkpoint/policy.safetensors")).unwrap();
    let restored = t.export();
    assert!(restored.layers == written.layers, "the restored policy differs from the one the checkpoint exported");
    assert_eq!((&restored.obs_mean, &restored.obs_std), (&written.obs_mean, &written.obs_std));
    drop(t);
    let out = Command::new(env!("CARGO_BIN_EXE_rl"))
        .args(["train", "--resume", dir.to_str().unwrap(), "--steps", "400", "--quiet"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(state(&dir)["step"].as_u64(), Some(400));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A checkpoint of a format this rl does not read is refused with the file and both tags named.
#[test]
fn unknown_checkpoint_format_is_refused_by_name() {
    let dir = copy_of("otr-v1", "format");
    let path = dir.join("checkpoint/state.json");
    let text = std::fs::read_to_string(&path).unwrap().replace("rl-checkpoint/1", "rl-checkpoint/99");
    std::fs::write(&path, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rl"))
        .args(["train", "--resume", dir.to_str().unwrap(), "--steps", "800", "--quiet"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && !err.contains("panicked"), "{err}");
    assert!(err.contains("state.json") && err.contains("rl-checkpoint/99") && err.contains("rl-checkpoint/1"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A buffer.bin of another run's shape (here: another observation size) is refused by name at
/// resume; before, it loaded and the first sample indexed past its rows (issue 48).
#[test]
fn a_buffer_of_another_shape_is_refused() {
    let dir = copy_of("otr-v1", "shape");
    let other = rl::data::ReplayBuffer::new(1000, 1, 5, 1);
    std::fs::write(dir.join("checkpoint/buffer.bin"), other.to_bytes()).unwrap();
    let err = format!("{:#}", rl::run::Trainer::resume(&dir, None).err().expect("refused"));
    assert!(err.contains("buffer.bin") && err.contains("the run's is"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
