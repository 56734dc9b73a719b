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
