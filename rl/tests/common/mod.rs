//! Helpers shared by the integration tests that compare runs row by row.

use std::path::Path;

/// metrics.csv rows (printed to 4-6 decimals) without the wall-clock and fps columns.
pub fn rows(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let skip: Vec<usize> =
        header.iter().enumerate().filter(|(_, h)| ["wall_s", "fps"].contains(h)).map(|(i, _)| i).collect();
    text.lines()
        .skip(1)
        .map(|l| {
            l.split(',').enumerate().filter(|(i, _)| !skip.contains(i)).map(|(_, v)| v).collect::<Vec<_>>().join(",")
        })
        .collect()
}

/// The step of the checkpoint a resume of the run in `dir` starts from (0 without one).
#[allow(dead_code)] // not every test file that includes this module uses it
pub fn checkpoint_step(dir: &Path) -> u64 {
    rl::run::checkpoint::find_checkpoint(dir)
        .ok()
        .and_then(|c| std::fs::read_to_string(c.join("state.json")).ok())
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["step"].as_u64())
        .unwrap_or(0)
}
