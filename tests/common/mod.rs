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

/// max |a - b| (robots::compare): a NaN, an infinity or a length mismatch fails the test.
pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    robots::compare::max_abs_diff(a, b).unwrap_or_else(|e| panic!("{e}"))
}
