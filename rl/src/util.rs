//! Small helpers shared by the subcommands.

use anyhow::{anyhow, Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::path::Path;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Uniform action in the space (bounded spaces only; unbounded coordinates get U(-1, 1)).
pub fn uniform_action(rng: &mut impl Rng, space: &robots::BoxSpace) -> Vec<f64> {
    space
        .low
        .iter()
        .zip(&space.high)
        .map(|(&lo, &hi)| {
            if lo.is_finite() && hi.is_finite() && hi > lo {
                rng.random_range(lo..hi)
            } else {
                rng.random_range(-1.0..1.0)
            }
        })
        .collect()
}

pub fn parse_kwargs(s: &str) -> Result<serde_json::Map<String, serde_json::Value>> {
    match serde_json::from_str::<serde_json::Value>(s).context("not valid JSON")? {
        serde_json::Value::Object(m) => Ok(m),
        v => Err(anyhow!("expected a JSON object, got {v}")),
    }
}

/// Write a file atomically: to a temporary file beside it, then rename over the target.
///
/// A target that exists and is not a regular file (`--out /dev/null`, a FIFO, a terminal) is
/// written in place: renaming over it would replace the device with a regular file, and for root
/// that breaks every later reader of `/dev/null` on the machine.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Ok(meta) = std::fs::metadata(path) {
        if meta.is_dir() {
            return Err(anyhow!("{}: is a directory, not a file path", path.display()));
        }
        if !meta.is_file() {
            return std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .and_then(|mut f| f.write_all(bytes))
                .with_context(|| format!("cannot write {}", path.display()));
        }
    }
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| anyhow!("{}: not a file path", path.display()))?;
    let tmp = dir.join(format!(".{}.tmp{}", name.to_string_lossy(), std::process::id()));
    let written = std::fs::File::create(&tmp)
        .with_context(|| format!("cannot create {}", tmp.display()))
        .and_then(|mut f| {
            f.write_all(bytes).and_then(|()| f.sync_all()).with_context(|| format!("cannot write {}", path.display()))
        })
        .and_then(|()| {
            std::fs::rename(&tmp, path)
                .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))
        });
    if written.is_err() {
        // A full disk leaves the target as it was; the partial temporary file goes too.
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// The generators a run derives from its seed, each its own stream (`seed ^ constant`): the
/// networks' initialisation, the actions taken in the envs, the update's minibatches and samples.
pub mod seed_streams {
    pub const INIT: u64 = 0x5eed_0001;
    pub const ACT: u64 = 0x5eed_0002;
    pub const UPDATE: u64 = 0x5eed_0003;
}

/// A TOML value as a label shows it: a float that is an f32 widened (the config's f32 keys are
/// written out so: 0.009999999776482582) in the f32's shortest form (0.01).
pub fn show_value(v: &toml::Value) -> String {
    match v.as_float() {
        Some(x) if (x as f32) as f64 == x && x.is_finite() => {
            let short = (x as f32).to_string();
            if short.contains('.') {
                short
            } else {
                format!("{short}.0")
            }
        }
        _ => v.to_string(),
    }
}

/// TOML values equal, integers and floats compared as numbers at f32 precision (the config's
/// f32 keys are written out widened).
pub fn same_value(a: &toml::Value, b: &toml::Value) -> bool {
    match (a.as_float().or(a.as_integer().map(|i| i as f64)), b.as_float().or(b.as_integer().map(|i| i as f64))) {
        (Some(x), Some(y)) => x as f32 == y as f32,
        _ => a == b,
    }
}

#[cfg(test)]
mod tests {
    use super::write_atomic;
    use std::os::unix::fs::FileTypeExt;
    use std::path::PathBuf;

    fn empty_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("rl-util-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_special_file_is_written_in_place_not_replaced() {
        let dir = empty_dir("fifo");
        let fifo = dir.join("out.fifo");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status().expect("run mkfifo");
        assert!(made.success(), "mkfifo {}", fifo.display());
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read(fifo).unwrap())
        };
        write_atomic(&fifo, b"metrics\n").unwrap();
        // Checked before the join: a replaced FIFO would leave the reader blocked for good.
        let kind = std::fs::symlink_metadata(&fifo).unwrap().file_type();
        assert!(kind.is_fifo(), "{} was replaced: {kind:?}", fifo.display());
        assert_eq!(reader.join().unwrap(), b"metrics\n");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1, "no temporary file is left");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_regular_file_is_replaced_and_a_directory_refused() {
        let dir = empty_dir("regular");
        let file = dir.join("a.json");
        std::fs::write(&file, "old").unwrap();
        write_atomic(&file, b"new").unwrap();
        assert_eq!(std::fs::read(&file).unwrap(), b"new");
        let err = write_atomic(&dir, b"x").unwrap_err();
        assert!(err.to_string().contains("is a directory"), "{err:#}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
