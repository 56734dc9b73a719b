//! Helpers shared by the integration tests.
#![allow(dead_code)]

use robots::trace::Trace;

/// Path of a file under tests/data.
pub fn data(name: &str) -> String {
    format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Read a committed trace and build its env.
pub fn trace(name: &str) -> (Trace, Box<dyn robots::Env>) {
    Trace::read(&data(name)).unwrap_or_else(|e| panic!("{e}"))
}

pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}
