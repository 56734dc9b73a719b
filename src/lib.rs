//! Thin root package of the workspace: it exists so that `tests/` and `benches/` at the repository
//! root are real cargo targets. The code lives in `sim`, `robots` and `rl`.
pub use robots;
pub use sim;
