//! Keyword parameters of `gymnasium.make(id, **kwargs)`, given as a JSON object. Each task reads
//! its own keys; a key it does not know, or a value of the wrong type, is an error naming both.

use crate::env::EnvError;
use serde_json::{Map, Value};
use std::collections::BTreeSet;

/// The largest `rapier_substeps` and `rapier_iterations` taken: each is a pass over the robot
/// per step (the robots use 1-16), and a step must end.
pub const MAX_RAPIER_COUNT: usize = 10_000;

/// The largest reset noise scale an env takes ([`Kwargs::noise_scale`]).
pub const MAX_NOISE_SCALE: f64 = 1e100;

/// A JSON object of keyword parameters being consumed by one env constructor.
pub struct Kwargs<'a> {
    env: &'a str,
    map: &'a Map<String, Value>,
    used: BTreeSet<String>,
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        // JSON has no infinities: accept Python's spellings as strings.
        Value::String(s) => match s.as_str() {
            "inf" | "Infinity" | "+inf" => Some(f64::INFINITY),
            "-inf" | "-Infinity" => Some(f64::NEG_INFINITY),
            _ => None,
        },
        _ => None,
    }
}

impl<'a> Kwargs<'a> {
    pub fn new(env: &'a str, map: &'a Map<String, Value>) -> Self {
        Kwargs { env, map, used: BTreeSet::new() }
    }
    fn err(&self, key: &str, msg: impl Into<String>) -> EnvError {
        EnvError::Kwarg { env: self.env.into(), key: key.into(), msg: msg.into() }
    }
    pub fn f64(&mut self, key: &str, default: f64) -> Result<f64, EnvError> {
        self.used.insert(key.into());
        match self.map.get(key) {
            None => Ok(default),
            Some(v) => number(v).ok_or_else(|| self.err(key, format!("expected a number, got {v}"))),
        }
    }
    /// A number that must be finite (`reset_noise_scale`: an infinite scale would put an
    /// infinite state into the reset).
    pub fn finite(&mut self, key: &str, default: f64) -> Result<f64, EnvError> {
        let v = self.f64(key, default)?;
        if !v.is_finite() {
            return Err(self.err(key, format!("expected a finite number, got {v}")));
        }
        Ok(v)
    }
    /// A reset noise scale: finite and at most [`MAX_NOISE_SCALE`] in size. Gymnasium takes any
    /// float, but a scale near f64::MAX overflows the uniform draw's range and the Gaussian's
    /// product (a reset state of inf), and one far beyond the robot's size is no state any
    /// engine steps.
    pub fn noise_scale(&mut self, key: &str, default: f64) -> Result<f64, EnvError> {
        let v = self.finite(key, default)?;
        if v.abs() > MAX_NOISE_SCALE {
            return Err(self.err(key, format!("expected at most {MAX_NOISE_SCALE:e} in size, got {v:e}")));
        }
        Ok(v)
    }
    pub fn usize(&mut self, key: &str, default: usize) -> Result<usize, EnvError> {
        self.used.insert(key.into());
        match self.map.get(key) {
            None => Ok(default),
            Some(v) => v
                .as_u64()
                .filter(|&n| n > 0)
                .map(|n| n as usize)
                .ok_or_else(|| self.err(key, format!("expected a positive integer, got {v}"))),
        }
    }
    pub fn bool(&mut self, key: &str, default: bool) -> Result<bool, EnvError> {
        self.used.insert(key.into());
        match self.map.get(key) {
            None => Ok(default),
            Some(v) => v.as_bool().ok_or_else(|| self.err(key, format!("expected true or false, got {v}"))),
        }
    }
    pub fn range(&mut self, key: &str, default: (f64, f64)) -> Result<(f64, f64), EnvError> {
        self.used.insert(key.into());
        match self.map.get(key) {
            None => Ok(default),
            Some(Value::Array(a)) if a.len() == 2 => match (number(&a[0]), number(&a[1])) {
                // An inverted range is refused: numpy's clip would silently give `high` everywhere
                // (and Rust's clamp panics), a healthy range would hold nothing.
                (Some(lo), Some(hi)) if lo > hi => {
                    Err(self.err(key, format!("expected low <= high, got [{lo:e}, {hi:e}]")))
                }
                (Some(lo), Some(hi)) => Ok((lo, hi)),
                _ => Err(self.err(key, format!("expected two numbers, got {}", Value::Array(a.clone())))),
            },
            Some(v) => Err(self.err(key, format!("expected [low, high], got {v}"))),
        }
    }
    pub fn string(&mut self, key: &str) -> Result<Option<String>, EnvError> {
        self.used.insert(key.into());
        match self.map.get(key) {
            None => Ok(None),
            Some(Value::String(s)) => Ok(Some(s.clone())),
            Some(v) => Err(self.err(key, format!("expected a string, got {v}"))),
        }
    }
    /// The model options Gymnasium's v5 envs take and v4 envs do not: `xml_file` (a .urdf of ours,
    /// or the env's default MJCF name), `frame_skip` and `default_camera_config` (no effect here).
    /// Returns (xml_file, frame_skip).
    pub fn model_options(
        &mut self,
        version: crate::gym::Version,
        default_frame_skip: usize,
    ) -> Result<(Option<String>, usize), EnvError> {
        match version {
            crate::gym::Version::V5 => {
                let xml = self.string("xml_file")?;
                self.ignore("default_camera_config");
                Ok((xml, self.usize("frame_skip", default_frame_skip)?))
            }
            crate::gym::Version::V4 => Ok((None, default_frame_skip)),
        }
    }
    /// The engine that steps the env, which every env takes: `physics` ("mujoco", the default, or
    /// "rapier") and, with rapier, `rapier_substeps` (solver substeps per timestep; default by
    /// the model's integrator, `sim::rapier::default_substeps`), `rapier_iterations` (the
    /// solver's Gauss-Seidel sweeps per substep; default the model's, `sim::rapier::default_iterations`), `rapier_coriolis`
    /// ("explicit", the default, or "implicit", rapier's own: `sim::rapier::Coriolis`),
    /// `rapier_mass_matrix` ("tree", the default, or "dense", rapier's own:
    /// `sim::rapier::MassMatrix`), `rapier_damping` ("implicit", rapier's own, or
    /// "after-constraints"; default by the model's integrator, `sim::rapier::default_damping`) and
    /// `rapier_positions` ("euler" or "trapezoid"; default by the model's integrator,
    /// `sim::rapier::default_positions`) and `rapier_stepping` ("substeps" or "rk4"; default the
    /// model's, `sim::rapier::default_stepping`) and `rapier_constraints` ("rapier", the default, or
    /// "mujoco": the MuJoCo engine's constraint forces, a diagnostic, `sim::rapier::Constraints`)
    /// and `rapier_limits` ("soft" or "mujoco", the default: `sim::rapier::Limits`) and
    /// `rapier_contacts` ("soft" or "mujoco", the default: `sim::rapier::Contacts`).
    pub fn engine_options(&mut self) -> Result<sim::EngineOptions, EnvError> {
        let physics = match self.string("physics")? {
            None => sim::Physics::Mujoco,
            Some(s) => s.parse().map_err(|msg: String| self.err("physics", msg))?,
        };
        let rapier_substeps = self.rapier_count("rapier_substeps", physics)?;
        let rapier_iterations = self.rapier_count("rapier_iterations", physics)?;
        let rapier_coriolis = self.rapier_option("rapier_coriolis", physics)?.unwrap_or_default();
        let rapier_mass_matrix = self.rapier_option("rapier_mass_matrix", physics)?.unwrap_or_default();
        let rapier_damping = self.rapier_option("rapier_damping", physics)?;
        let rapier_positions = self.rapier_option("rapier_positions", physics)?;
        let rapier_stepping = self.rapier_option("rapier_stepping", physics)?;
        let rapier_constraints = self.rapier_option("rapier_constraints", physics)?.unwrap_or_default();
        let rapier_limits = self.rapier_option("rapier_limits", physics)?.unwrap_or_default();
        let rapier_contacts = self.rapier_option("rapier_contacts", physics)?.unwrap_or_default();
        Ok(sim::EngineOptions {
            physics,
            rapier_substeps,
            rapier_iterations,
            rapier_coriolis,
            rapier_mass_matrix,
            rapier_damping,
            rapier_positions,
            rapier_stepping,
            rapier_constraints,
            rapier_limits,
            rapier_contacts,
        })
    }
    /// A count the rapier engine takes (`rapier_substeps`, `rapier_iterations`): `None` when
    /// absent, an error naming the key when given without `"physics": "rapier"`, not a positive
    /// integer or above [`MAX_RAPIER_COUNT`].
    fn rapier_count(&mut self, key: &str, physics: sim::Physics) -> Result<Option<usize>, EnvError> {
        let given = self.map.contains_key(key);
        self.used.insert(key.into());
        match given {
            false => Ok(None),
            true if physics != sim::Physics::Rapier => Err(self.err(key, "only with \"physics\": \"rapier\"")),
            true => match self.usize(key, 1)? {
                n if n > MAX_RAPIER_COUNT => Err(self.err(
                    key,
                    format!("expected at most {MAX_RAPIER_COUNT} (each is a pass over the robot per step), got {n}"),
                )),
                n => Ok(Some(n)),
            },
        }
    }
    /// A named setting of the rapier engine (`key` as a string, parsed by `T`'s `FromStr`): `None`
    /// when absent, an error naming the key when given without `"physics": "rapier"` or with a
    /// value `T` does not know.
    fn rapier_option<T: std::str::FromStr<Err = String>>(
        &mut self,
        key: &str,
        physics: sim::Physics,
    ) -> Result<Option<T>, EnvError> {
        match self.string(key)? {
            None => Ok(None),
            Some(_) if physics != sim::Physics::Rapier => Err(self.err(key, "only with \"physics\": \"rapier\"")),
            Some(s) => s.parse().map(Some).map_err(|msg: String| self.err(key, msg)),
        }
    }
    /// The keys every env reads last, `render_mode` (no effect here) and the engine options
    /// ([`Kwargs::engine_options`]), then [`Kwargs::finish`]. Returns the engine options.
    pub fn engine_and_finish(mut self) -> Result<sim::EngineOptions, EnvError> {
        self.ignore("render_mode");
        let engine = self.engine_options()?;
        self.finish()?;
        Ok(engine)
    }
    /// Accept a key whose value has no effect here (e.g. rendering options).
    pub fn ignore(&mut self, key: &str) {
        self.used.insert(key.into());
    }
    /// Fail on any key not read.
    pub fn finish(self) -> Result<(), EnvError> {
        if let Some(k) = self.map.keys().find(|k| !self.used.contains(*k)) {
            return Err(self.err(k, "not a keyword parameter of this env"));
        }
        Ok(())
    }
}
