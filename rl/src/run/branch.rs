//! `rl train --branch FROM`: a new run that starts from another run's checkpoint with some of its
//! hyperparameters changed, so that variants of a run's second half are screened from one shared
//! first half instead of each repeating it. With nothing changed a branch takes the very steps the
//! source run took after its checkpoint, as `--resume` does.

use super::checkpoint;
use super::state::RunState;
use super::Trainer;
use crate::config::TrainConfig;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// Where a branch starts: the run it comes from and the checkpoint in it.
#[derive(Debug, Clone)]
pub struct BranchPoint {
    /// The source run's directory (its config.toml and metrics.csv).
    pub run: PathBuf,
    /// The checkpoint directory: `RUN/checkpoints/STEP/` (kept, see `checkpoint_keep_every`),
    /// `RUN/checkpoint/`, or the latest of `RUN`.
    pub checkpoint: PathBuf,
}

impl BranchPoint {
    /// `from` is a run directory (its latest checkpoint) or a checkpoint directory in one.
    pub fn locate(from: &Path) -> Result<BranchPoint> {
        if !from.join("state.json").is_file() {
            let checkpoint = checkpoint::find_checkpoint(from)?;
            return Ok(BranchPoint { run: from.to_path_buf(), checkpoint });
        }
        let parent = from.parent().unwrap_or(Path::new("."));
        let run = if parent.file_name().is_some_and(|n| n == "checkpoints") {
            parent.parent().unwrap_or(Path::new("."))
        } else {
            parent
        };
        if !run.join("config.toml").is_file() {
            bail!("{}: a checkpoint outside a run directory (no config.toml in {})", from.display(), run.display());
        }
        Ok(BranchPoint { run: run.to_path_buf(), checkpoint: from.to_path_buf() })
    }
}

/// The keys a branch keeps from its source: its data so far came from them.
const FIXED: [&str; 5] = ["env", "env_kwargs", "algo", "seed", "envs"];

/// Start `out` as a branch of `from` with `settings` (`SECTION.KEY=VALUE`, as `--set`) laid over
/// the source's configuration and `steps` as its total: the checkpoint, the metrics rows up to its
/// step, the policy and the best policy of the source at that step are copied into `out`, which
/// then resumes. Returns the trainer and the step it starts from. `out/branch.json` records where
/// the branch came from and what it changed.
pub fn branch(from: &Path, out: &Path, settings: &[String], steps: Option<usize>) -> Result<(Trainer, usize)> {
    let point = BranchPoint::locate(from)?;
    let source = checkpoint::load_config(&point.run)?;
    let mut cfg = source.with_settings(settings)?;
    if let Some(s) = steps {
        cfg.steps = s;
    }
    let (was, now) = (toml::Value::try_from(&source)?, toml::Value::try_from(&cfg)?);
    if let Some(key) = FIXED.iter().find(|k| was.get(**k) != now.get(**k)) {
        bail!(
            "--set {key}: a branch keeps the {key} of {} (its replay data came from it); start a new run to change it",
            point.run.display()
        );
    }
    cfg.validate()?;
    let step = RunState::read(&point.checkpoint.join("state.json"), &mut source.clone())?.step;
    if step >= cfg.steps {
        bail!(
            "{}: the checkpoint is at step {step}, not before the branch's last step {}",
            point.checkpoint.display(),
            cfg.steps
        );
    }
    if out.exists() && std::fs::read_dir(out)?.next().is_some() {
        bail!("{}: not empty; a branch starts in a new directory", out.display());
    }
    // A branch that cannot start (a learner the changed keys no longer fit) leaves no directory.
    start(&point, out, &cfg, settings, step).inspect_err(|_| {
        let _ = std::fs::remove_dir_all(out);
    })
}

/// Fill the empty `out` from the branch point and resume it.
fn start(
    point: &BranchPoint,
    out: &Path,
    cfg: &TrainConfig,
    settings: &[String],
    step: usize,
) -> Result<(Trainer, usize)> {
    let ckpt = out.join("checkpoint");
    // A running source replaces its checkpoint/ as a whole: its state.json the same before and
    // after the copy says every file came from one checkpoint.
    let state = |dir: &Path| std::fs::read(dir.join("state.json")).context("state.json");
    let before = state(&point.checkpoint)?;
    checkpoint::copy_files(&point.checkpoint, &ckpt)?;
    if state(&point.checkpoint).ok().as_ref() != Some(&before) || state(&ckpt)? != before {
        bail!(
            "{}: the source wrote a new checkpoint while it was copied; branch again, or from a kept one (checkpoints/STEP)",
            point.checkpoint.display()
        );
    }
    for name in ["policy.safetensors", "best.safetensors"] {
        if ckpt.join(name).is_file() {
            std::fs::copy(ckpt.join(name), out.join(name)).with_context(|| format!("cannot copy {name}"))?;
        }
    }
    if !out.join("best.safetensors").is_file() {
        eprintln!(
            "rl train: {} keeps no best.safetensors (written before checkpoints kept one); the branch writes its own when an evaluation beats the source's best",
            point.checkpoint.display()
        );
    }
    let metrics = point.run.join("metrics.csv");
    if metrics.is_file() {
        std::fs::copy(&metrics, out.join("metrics.csv")).context("metrics.csv")?;
    }
    crate::util::write_atomic(&out.join("config.toml"), cfg.to_toml().as_bytes())?;
    let provenance = serde_json::json!({
        "from": point.run.display().to_string(),
        "checkpoint": point.checkpoint.display().to_string(),
        "step": step,
        "set": settings,
        "steps": cfg.steps,
    });
    crate::util::write_atomic(&out.join("branch.json"), serde_json::to_string_pretty(&provenance)?.as_bytes())?;
    let trainer = Trainer::resume(out, None)
        .with_context(|| format!("cannot start a branch from {} with {settings:?}", point.checkpoint.display()))?;
    Ok((trainer, step))
}
