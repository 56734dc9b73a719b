//! The training configuration: one TOML table of the run (env, algorithm, budget, loop) and one
//! per algorithm with its hyperparameters. The embedded default (`default.toml`) is the main
//! job's; `--config FILE.toml` overrides it key by key, and command-line flags override both.

use crate::algo::{otr::OtrConfig, sac::SacConfig};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

/// The embedded default configuration.
pub const DEFAULT_TOML: &str = include_str!("default.toml");

/// A training run's configuration.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub env: String,
    /// Keyword parameters of the env (as `gymnasium.make` kwargs).
    #[serde(default)]
    pub env_kwargs: serde_json::Map<String, serde_json::Value>,
    /// "otr" or "sac".
    pub algo: String,
    /// Total env steps.
    pub steps: usize,
    pub seed: u64,
    /// Vectorised env instances.
    pub envs: usize,
    /// Uniform random actions for the first `start_steps` env steps.
    pub start_steps: usize,
    /// No gradient step before this many env steps.
    pub update_after: usize,
    /// Gradient steps per env step.
    pub updates_per_step: usize,
    pub eval_every: usize,
    pub eval_episodes: usize,
    pub checkpoint_every: usize,
    pub buffer_size: usize,
    /// Threads for the matrix products (0: all cores).
    pub threads: usize,
    /// Stop as soon as an evaluation's mean return reaches this (none: run all steps).
    #[serde(default)]
    pub stop_at_return: Option<f64>,
    #[serde(default)]
    pub otr: OtrConfig,
    #[serde(default)]
    pub sac: SacConfig,
}

impl TrainConfig {
    /// The embedded default.
    pub fn default_config() -> Self {
        toml::from_str(DEFAULT_TOML).expect("the embedded default configuration parses")
    }

    /// The default with a TOML file's keys laid over it.
    pub fn from_file(path: &str) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {path}"))?;
        Self::from_toml_over_default(&text).with_context(|| format!("{path}"))
    }

    pub fn from_toml_over_default(text: &str) -> Result<Self> {
        let mut base: toml::Value = toml::from_str(DEFAULT_TOML)?;
        let over: toml::Value = toml::from_str(text)?;
        merge(&mut base, over);
        let cfg: TrainConfig = base.try_into()?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<()> {
        if !["otr", "sac"].contains(&self.algo.as_str()) {
            bail!("algo '{}' is not one of: otr, sac", self.algo);
        }
        if self.envs == 0 || self.steps == 0 || self.eval_episodes == 0 {
            bail!("steps, envs and eval_episodes must be positive");
        }
        if self.buffer_size < self.envs {
            bail!("buffer_size must be at least envs");
        }
        self.otr.validate().map_err(anyhow::Error::msg)?;
        let batch = if self.algo == "otr" { self.otr.batch_size } else { self.sac.batch_size };
        if batch == 0 {
            bail!("batch_size must be positive");
        }
        Ok(())
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }
}

fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(bv) if bv.is_table() && v.is_table() => merge(bv, v),
                    _ => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_the_papers_table_one() {
        let c = TrainConfig::default_config();
        assert_eq!((c.env.as_str(), c.algo.as_str(), c.steps), ("Hopper-v4", "otr", 300_000));
        let o = &c.otr;
        assert_eq!(
            (o.gamma, o.lr_pi, o.lr_q, o.batch_size, o.n_action_samples, o.polyak, o.window),
            (0.99, 1e-3, 1e-3, 256, 50, 0.995, 200)
        );
        assert_eq!(o.hidden, vec![256, 256]);
        assert_eq!((c.start_steps, c.update_after), (10_000, 1000));
    }

    #[test]
    fn files_override_keys_and_bad_keys_are_errors() {
        let c = TrainConfig::from_toml_over_default("steps = 5\n[otr]\nn_action_samples = 7\n").unwrap();
        assert_eq!((c.steps, c.otr.n_action_samples, c.otr.batch_size), (5, 7, 256));
        assert!(TrainConfig::from_toml_over_default("stepz = 5").is_err());
        assert!(TrainConfig::from_toml_over_default("[otr]\nlog_std = \"wide\"").is_err());
        assert!(TrainConfig::from_toml_over_default("algo = \"ppo2\"").is_err());
    }
}
