//! What a run directory holds: `config.toml`, `metrics.csv` (a header and one row per evaluation,
//! cut back to the checkpoint's step on resume), the exported policies and `checkpoint/`,
//! replaced atomically as a whole.

use super::log::csv_header;
use crate::config::TrainConfig;
use crate::data::ReplayBuffer;
use crate::format::{Checkpointed, TensorStore};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// The lock a run holds on its directory while it trains (`out/.lock`, an OS file lock that dies
/// with the process): a second `rl train` on the same directory is refused by name instead of
/// writing beside the first.
pub fn lock_run_dir(out: &Path) -> Result<std::fs::File> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let path = out.join(".lock");
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("cannot open {}", path.display()))?;
    match f.try_lock() {
        Ok(()) => Ok(f),
        Err(std::fs::TryLockError::WouldBlock) => {
            anyhow::bail!("{}: in use by another rl train (its {} is held)", out.display(), path.display())
        }
        Err(std::fs::TryLockError::Error(e)) => Err(e).with_context(|| format!("cannot lock {}", path.display())),
    }
}

/// Whether a process holds `out`'s run lock now (see [`lock_run_dir`]).
pub fn run_dir_in_use(out: &Path) -> bool {
    let Ok(f) = std::fs::OpenOptions::new().write(true).open(out.join(".lock")) else { return false };
    matches!(f.try_lock(), Err(std::fs::TryLockError::WouldBlock))
}

/// A fresh run directory: created, with `config.toml` and the metrics header.
pub fn create(out: &Path, cfg: &TrainConfig) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    crate::util::write_atomic(&out.join("config.toml"), cfg.to_toml().as_bytes())?;
    crate::util::write_atomic(&out.join("metrics.csv"), format!("{}\n", csv_header(cfg.family())).as_bytes())
}

/// The run's own configuration (`out/config.toml`).
pub fn load_config(out: &Path) -> Result<TrainConfig> {
    let path = out.join("config.toml");
    TrainConfig::from_file(&path.to_string_lossy()).with_context(|| format!("{}: not a run directory", out.display()))
}

/// A resumed run continues the checkpoint's run: where config.toml's seed differs from the one
/// the checkpoint recorded (an edited or copied run directory), the checkpoint's is used, and
/// stderr says so.
pub fn follow_checkpoint_seed(cfg: &mut TrainConfig, checkpoint_seed: Option<u64>, state_path: &Path) {
    if let Some(seed) = checkpoint_seed.filter(|&s| s != cfg.seed) {
        eprintln!(
            "rl train: {} is a checkpoint of seed {seed}, config.toml says {}; continuing with seed {seed}",
            state_path.display(),
            cfg.seed
        );
        cfg.seed = seed;
    }
}

/// The checkpoint to resume from: `out/checkpoint/`, or `checkpoint.old/` if a crash came between
/// the two renames of [`write_checkpoint`].
pub fn find_checkpoint(out: &Path) -> Result<PathBuf> {
    [out.join("checkpoint"), out.join("checkpoint.old")]
        .into_iter()
        .find(|d| d.join("state.json").is_file())
        .ok_or_else(|| anyhow::anyhow!("{}: no checkpoint/state.json to resume from", out.display()))
}

/// Whether `out` has got as far as one whole checkpoint: `checkpoint/` or `checkpoint.old/`
/// exists ([`write_checkpoint`] gives those names only to complete ones; a `checkpoint.new/`
/// alone is a first checkpoint that was never finished).
pub fn any_checkpoint_dir(out: &Path) -> bool {
    ["checkpoint", "checkpoint.old"].iter().any(|d| out.join(d).exists())
}

/// Remove what a run writes before its first checkpoint (metrics.csv, the exported policies, an
/// unfinished `checkpoint.new/`), so that it can start again from step 0; config.toml is
/// rewritten by the new start.
pub fn clear_run_files(out: &Path) -> Result<()> {
    let new = out.join("checkpoint.new");
    if new.exists() {
        std::fs::remove_dir_all(&new).with_context(|| format!("cannot remove {}", new.display()))?;
    }
    for f in ["metrics.csv", "policy.safetensors", "best.safetensors", "policy_avg.safetensors"] {
        let p = out.join(f);
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("cannot remove {}", p.display()))?;
        }
    }
    Ok(())
}

/// Write `out/checkpoint/` atomically: `fill` writes the files into `checkpoint.new/`, the old
/// checkpoint is renamed to `checkpoint.old/`, the new one into place, then the old one is
/// removed. At every instant one complete checkpoint exists under a name [`find_checkpoint`] reads.
pub fn write_checkpoint(out: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let (new, cur, old) = (out.join("checkpoint.new"), out.join("checkpoint"), out.join("checkpoint.old"));
    if new.exists() {
        std::fs::remove_dir_all(&new)?;
    }
    std::fs::create_dir_all(&new)?;
    fill(&new)?;
    if old.exists() {
        std::fs::remove_dir_all(&old)?;
    }
    if cur.exists() {
        std::fs::rename(&cur, &old)?;
    }
    std::fs::rename(&new, &cur)?;
    if old.exists() {
        std::fs::remove_dir_all(&old)?;
    }
    Ok(())
}

/// Keep a copy of `out/checkpoint/` as `out/checkpoints/STEP/` (written as `STEP.new/` and
/// renamed, so a kept checkpoint is whole or absent): a point `rl train --branch` can start from.
pub fn keep_checkpoint(out: &Path, step: usize) -> Result<()> {
    let root = out.join("checkpoints");
    let (new, kept) = (root.join(format!("{step}.new")), root.join(step.to_string()));
    for d in [&new, &kept] {
        if d.exists() {
            std::fs::remove_dir_all(d).with_context(|| format!("cannot replace {}", d.display()))?;
        }
    }
    copy_files(&out.join("checkpoint"), &new)?;
    std::fs::rename(&new, &kept).with_context(|| format!("cannot rename {} to {}", new.display(), kept.display()))
}

/// Copy the files of directory `from` (not its subdirectories) into `to`, created if missing.
pub fn copy_files(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("cannot create {}", to.display()))?;
    for entry in std::fs::read_dir(from).with_context(|| format!("cannot read {}", from.display()))? {
        let path = entry?.path();
        if path.is_file() {
            std::fs::copy(&path, to.join(path.file_name().unwrap()))
                .with_context(|| format!("cannot copy {} into {}", path.display(), to.display()))?;
        }
    }
    Ok(())
}

/// Keep the rows up to `step` of `out/metrics.csv` under today's `header` (rewritten
/// atomically).
pub fn truncate_metrics(out: &Path, step: usize, header: &str) -> Result<()> {
    let path = out.join("metrics.csv");
    let old = std::fs::read_to_string(&path).unwrap_or_default();
    let mut kept = format!("{header}\n");
    let columns = header.split(',').count();
    // Whole lines only: a row cut short by a full disk or a kill has no newline yet.
    for line in old.split_inclusive('\n').skip(1).filter_map(|l| l.strip_suffix('\n')) {
        if line.split(',').next().and_then(|s| s.parse::<usize>().ok()).is_some_and(|s| s <= step) {
            kept.push_str(line);
            // A row written before a column was added gets NaN in it, under today's header.
            for _ in line.split(',').count()..columns {
                kept.push_str(",NaN");
            }
            kept.push('\n');
        }
    }
    crate::util::write_atomic(&path, kept.as_bytes())
}

/// The seed of the evaluation envs at `step` (instance i gets `+ i`): fixed per run and step, so a
/// resumed run evaluates on the same episodes as an uninterrupted one.
pub fn eval_seed(seed: u64, step: usize) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(step as u64)
}

/// After an evaluation with mean return `mean`: `out/policy.safetensors`, and
/// `out/best.safetensors` (with `best` updated) when it beats the best so far.
pub fn save_policies(
    out: &Path,
    policy: &crate::format::ExportedPolicy,
    mean: f64,
    best: &mut Option<f64>,
) -> Result<()> {
    policy.save(&out.join("policy.safetensors"))?;
    if best.is_none_or(|b| mean > b) {
        *best = Some(mean);
        policy.save(&out.join("best.safetensors"))?;
    }
    Ok(())
}

/// Move a schedule point (`next_eval`, `next_ckpt`) past `step` in strides of `every`.
pub fn advance_past(next: &mut usize, step: usize, every: usize) {
    while *next <= step {
        *next += every.max(1);
    }
}

/// Networks, targets and optimiser states of `learner` into `dir/learner.safetensors`.
pub fn save_learner(dir: &Path, learner: &dyn Checkpointed) -> Result<()> {
    save_tensors(&dir.join("learner.safetensors"), "", learner)
}

/// Networks, targets and optimiser states from `dir/learner.safetensors` into `learner`.
pub fn load_learner(dir: &Path, learner: &mut dyn Checkpointed) -> Result<()> {
    load_tensors(&dir.join("learner.safetensors"), "", learner)
}

/// `item`'s tensors, named under `prefix`, into the safetensors file `path` (atomically).
pub fn save_tensors(path: &Path, prefix: &str, item: &dyn Checkpointed) -> Result<()> {
    let mut store = TensorStore::default();
    item.save(prefix, &mut store);
    crate::util::write_atomic(path, &store.to_bytes()?)
}

/// The inverse of [`save_tensors`]; errors name `path`.
pub fn load_tensors(path: &Path, prefix: &str, item: &mut dyn Checkpointed) -> Result<()> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let store = TensorStore::from_bytes(&bytes).with_context(|| path.display().to_string())?;
    item.load(prefix, &store).with_context(|| path.display().to_string())
}

/// The replay buffer of `dir/buffer.bin`, which must have the shape of the run's `like`
/// (instances, dimensions, capacity).
pub fn load_buffer(dir: &Path, like: &ReplayBuffer) -> Result<ReplayBuffer> {
    let bpath = dir.join("buffer.bin");
    let bytes = std::fs::read(&bpath).with_context(|| format!("cannot read {}", bpath.display()))?;
    let buffer = ReplayBuffer::from_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", bpath.display()))?;
    if buffer.shape() != like.shape() {
        anyhow::bail!(
            "{}: a buffer of (envs, obs_dim, act_dim, slots) {:?}, the run's is {:?}",
            bpath.display(),
            buffer.shape(),
            like.shape()
        );
    }
    Ok(buffer)
}
