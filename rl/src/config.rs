//! The training configuration: one TOML table of the run (env, algorithm, budget, loop) and one
//! per algorithm with its hyperparameters. The embedded default (`default.toml`) is the main
//! job's; `--config FILE.toml` overrides it key by key, and command-line flags override both.

use crate::algo::{algorithms, Algo, EpochSettings, Family, LearnerSpec};
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

/// The embedded default configuration.
pub const DEFAULT_TOML: &str = include_str!("default.toml");

// `TrainConfig` is made from the algorithm table (algo/registry.rs): the run's keys below, then
// one section per algorithm, `[NAME]` in the file.
macro_rules! train_config {
    ($($variant:ident $name:literal $family:ident $module:ident::{$learner:ident, $config:ident};)*) => {
        /// A training run's configuration.
        #[derive(Debug, Clone, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct TrainConfig {
            pub env: String,
            /// Keyword parameters of the env (as `gymnasium.make` kwargs).
            #[serde(default)]
            pub env_kwargs: serde_json::Map<String, serde_json::Value>,
            /// The algorithm (its section below holds its hyperparameters).
            pub algo: Algo,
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
            /// The gradient steps of `update_every` env steps are taken together after them (Spinning
            /// Up's loop and the otr author's: 50); 1 takes them one per env step, as Algorithm 1.
            #[serde(default = "one")]
            pub update_every: usize,
            pub eval_every: usize,
            pub eval_episodes: usize,
            pub checkpoint_every: usize,
            /// Also keep the checkpoint written at each multiple of this many env steps, as
            /// `DIR/checkpoints/STEP/` (0: none): the points `rl train --branch` can start a variant from.
            /// A multiple of `checkpoint_every`.
            #[serde(default)]
            pub checkpoint_keep_every: usize,
            /// Replay capacity of the off-policy algorithms (trust-pcl has its own, `trust-pcl.buffer_size`).
            pub buffer_size: usize,
            /// Threads for the matrix products (0: all cores).
            pub threads: usize,
            /// Stop as soon as an evaluation's mean return reaches this (none: run all steps).
            #[serde(default)]
            pub stop_at_return: Option<f64>,
            /// Off-policy runs: the Polyak factor beta of a running average of the policy's network,
            /// `avg = beta * avg + (1 - beta) * theta` after every gradient step. The average is evaluated
            /// beside the policy at every evaluation (metrics.csv `eval_avg_mean`, `eval_avg_std`) and
            /// exported as `policy_avg.safetensors`; it never acts or learns. 0 keeps none (and a run
            /// whose config.toml predates the key).
            #[serde(default)]
            pub policy_average: f64,
            $(
                #[doc = concat!("`[", $name, "]`: the hyperparameters of `--algo ", $name, "`.")]
                #[serde(default, rename = $name)]
                pub $module: crate::algo::$module::$config,
            )*
        }
    };
}
algorithms!(train_config);

fn one() -> usize {
    1
}

/// `base` with the preset `name` of `algo`'s section laid over that section; Ok(false) if the
/// algorithm has no presets.
fn apply_preset(base: &mut toml::Value, algo: Algo, name: &str) -> Result<bool> {
    let Some(preset) = algo.preset(name) else { return Ok(false) };
    let mut over = toml::Table::new();
    over.insert(algo.name().into(), preset?);
    merge(base, toml::Value::Table(over));
    Ok(true)
}

/// The text of `rl train --help` after the flags: every hyperparameter key per algorithm with
/// its default, from the embedded default configuration (a section it leaves out has its
/// type's defaults).
pub fn hyperparameter_help() -> String {
    // The file's values as written (f32 keys read back as f64 would show their rounding), over
    // the types' defaults for a section the file leaves out.
    let mut base = toml::Value::try_from(TrainConfig::default_config()).expect("the default configuration serialises");
    merge(&mut base, toml::from_str(DEFAULT_TOML).expect("the embedded default configuration parses"));
    let mut out = String::from(
        "Hyperparameters (config keys with their defaults; set them in --config FILE.toml or with --set ALGO.KEY=VALUE):\n",
    );
    let t = base.as_table().expect("a table");
    out.push_str("\n  run:");
    for (k, v) in t.iter().filter(|(_, v)| !v.is_table()) {
        out.push_str(&format!(" {k}={v}"));
    }
    out.push('\n');
    for algo in Algo::ALL.map(Algo::name) {
        if let Some(toml::Value::Table(section)) = t.get(algo) {
            out.push_str(&format!("\n  {algo}:"));
            for (k, v) in section {
                out.push_str(&format!(" {k}={v}"));
            }
            out.push('\n');
        }
    }
    out
}

impl TrainConfig {
    /// The embedded default.
    pub fn default_config() -> Self {
        toml::from_str(DEFAULT_TOML).expect("the embedded default configuration parses")
    }

    /// The default with a TOML file's keys laid over it. A key of the wrong type or one no
    /// section has is named with its line in the file (`FILE:LINE: field `otr.lr_pi`: ...`).
    pub fn from_file(path: &str) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {path}"))?;
        Self::from_toml_over_default(&text).map_err(|e| match e.downcast_ref::<FieldError>() {
            Some(field) => match field.line_in(&text) {
                Some(line) => anyhow::anyhow!("{path}:{line}: {field}"),
                None => anyhow::anyhow!("{path}: {field}"),
            },
            None => e.context(path.to_string()),
        })
    }

    pub fn from_toml_over_default(text: &str) -> Result<Self> {
        let mut base: toml::Value = toml::from_str(DEFAULT_TOML)?;
        let over: toml::Value = toml::from_str(text)?;
        for algo in Algo::ALL {
            if let Some(name) = over.get(algo.name()).and_then(|o| o.get("variant")).and_then(|v| v.as_str()) {
                apply_preset(&mut base, algo, name)?;
            }
        }
        merge(&mut base, over);
        let cfg: TrainConfig = serde_path_to_error::deserialize(base).map_err(FieldError::from)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Threads of the learner's pool: `threads`, 0 meaning all cores.
    pub fn learner_threads(&self) -> usize {
        if self.threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            self.threads
        }
    }

    /// What this run's learner is built for: an env of `obs_dim` observations and the action box
    /// [`low`, `high`], on-policy updates of up to `rows` rows, the run's threads.
    pub fn learner_spec<'a>(&self, obs_dim: usize, low: &'a [f64], high: &'a [f64], rows: usize) -> LearnerSpec<'a> {
        LearnerSpec { obs_dim, low, high, rows, threads: self.learner_threads() }
    }

    /// The epoch settings of an on-policy algorithm (None for the off-policy ones).
    pub fn epoch_settings(&self) -> Option<EpochSettings> {
        self.algo.section(self).epoch()
    }

    /// Rows of an update: the batch size of an off-policy algorithm, steps_per_epoch of an
    /// on-policy one.
    pub fn batch_size(&self) -> usize {
        self.algo.section(self).batch_size()
    }

    pub fn family(&self) -> Family {
        self.algo.family()
    }

    pub fn validate(&self) -> Result<()> {
        if self.envs == 0 || self.steps == 0 || self.eval_episodes == 0 {
            bail!("steps, envs and eval_episodes must be positive");
        }
        if self.update_every == 0 {
            bail!("update_every must be positive");
        }
        if !self.checkpoint_keep_every.is_multiple_of(self.checkpoint_every) {
            bail!(
                "checkpoint_keep_every ({}) must be a multiple of checkpoint_every ({})",
                self.checkpoint_keep_every,
                self.checkpoint_every
            );
        }
        if !(0.0..1.0).contains(&self.policy_average) {
            bail!("policy_average must lie in [0, 1) (0: no average), not {}", self.policy_average);
        }
        if self.buffer_size < self.envs {
            bail!("buffer_size must be at least envs");
        }
        // Every section, not only the run's algorithm's: a config.toml must read back anywhere.
        for algo in Algo::ALL {
            algo.section(self).validate().map_err(anyhow::Error::msg)?;
        }
        if self.batch_size() == 0 {
            bail!("{}: batch_size / steps_per_epoch must be positive", self.algo);
        }
        Ok(())
    }

    /// Lay `SECTION.KEY=VALUE` settings (`--set`) over this configuration; VALUE is a TOML
    /// value (`0.2`, `[64, 64]`, `"q1"`, `true`), a bare word is taken as a string.
    pub fn with_settings(&self, settings: &[String]) -> Result<Self> {
        let mut base: toml::Value = toml::Value::try_from(self)?;
        // A variant's preset goes under every other setting, wherever it stands among them.
        for s in settings {
            let Some((key, name)) = s.split_once('=').map(|(k, v)| (k.trim(), v.trim().trim_matches('"'))) else {
                continue;
            };
            for algo in Algo::ALL {
                if key.strip_suffix(".variant") == Some(algo.name()) {
                    apply_preset(&mut base, algo, name)?;
                }
            }
        }
        for s in settings {
            let (key, value) = s.split_once('=').with_context(|| format!("--set {s:?}: expected KEY=VALUE"))?;
            let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
                Ok(mut t) => t.remove("v").expect("parsed"),
                Err(_) => toml::Value::String(value.to_string()),
            };
            let mut over = value;
            for part in key.trim().rsplit('.') {
                let mut t = toml::Table::new();
                t.insert(part.to_string(), over);
                over = toml::Value::Table(t);
            }
            merge(&mut base, over);
        }
        let cfg: TrainConfig = serde_path_to_error::deserialize(base)
            .map_err(FieldError::from)
            .with_context(|| format!("--set {}", settings.join(" ")))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }
}

/// A configuration key that does not deserialize (a wrong type, or a name no section has): its
/// path from the document's root and why.
#[derive(Debug)]
pub struct FieldError {
    /// Table keys and array indices, outermost first (`otr`, `hidden`, `1`).
    pub path: Vec<PathStep>,
    pub message: String,
}

/// One step of a [`FieldError`]'s path.
#[derive(Debug)]
pub enum PathStep {
    Key(String),
    Index(usize),
}

impl From<serde_path_to_error::Error<toml::de::Error>> for FieldError {
    fn from(e: serde_path_to_error::Error<toml::de::Error>) -> Self {
        use serde_path_to_error::Segment;
        let path = e
            .path()
            .iter()
            .filter_map(|s| match s {
                Segment::Map { key } => Some(PathStep::Key(key.clone())),
                Segment::Seq { index } => Some(PathStep::Index(*index)),
                Segment::Enum { .. } | Segment::Unknown => None,
            })
            .collect();
        Self { path, message: e.into_inner().message().to_string() }
    }
}

impl FieldError {
    /// The 1-based line of the key (or array element) in the TOML `text` it came from; None if
    /// the text does not hold it (the key came from the default or a variant's preset).
    pub fn line_in(&self, text: &str) -> Option<usize> {
        let doc: toml_edit::ImDocument<String> = text.parse().ok()?;
        let (last, outer) = self.path.split_last()?;
        let mut item = doc.as_item();
        for step in outer {
            item = match step {
                PathStep::Key(k) => item.get(k.as_str())?,
                PathStep::Index(i) => item.get(*i)?,
            };
        }
        let span = match last {
            PathStep::Key(k) => {
                let (key, value) = item.as_table_like()?.get_key_value(k)?;
                key.span().or_else(|| value.span())?
            }
            PathStep::Index(i) => item.as_array()?.get(*i)?.span()?,
        };
        Some(text[..span.start].matches('\n').count() + 1)
    }
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let path: Vec<String> = self
            .path
            .iter()
            .map(|s| match s {
                PathStep::Key(k) => k.clone(),
                PathStep::Index(i) => i.to_string(),
            })
            .collect();
        write!(f, "field `{}`: {}", path.join("."), self.message)
    }
}

impl std::error::Error for FieldError {}

/// `over`'s keys laid over `base`, tables merged key by key.
pub(crate) fn merge(base: &mut toml::Value, over: toml::Value) {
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
    use crate::algo::otr::AdvantageQ;

    #[test]
    fn a_bad_key_in_a_file_is_named_with_its_line() {
        let dir = std::env::temp_dir().join(format!("rl-config-line-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cases = [
            (
                "steps = 5\n[otr]\nlr_pi = 1e-3\nn_action_sample = 20\n",
                ":4: field `otr.n_action_sample`: unknown field",
            ),
            ("steps = 5\n\n[otr]\nlr_pi = \"a\"\n", ":4: field `otr.lr_pi`: invalid type: string \"a\""),
            ("stepz = 5\n", ":1: field `stepz`: unknown field"),
            ("[sac]\nhidden = [64, \"x\"]\n", ":2: field `sac.hidden.1`: invalid type: string \"x\""),
            ("otr = { lr_q = true }\n", ":1: field `otr.lr_q`: invalid type: boolean"),
            // A mode is an enum: an unknown one is named by key, line and value.
            ("steps = 5\n[otr]\nentropy = \"sometimes\"\n", ":3: field `otr.entropy`: unknown variant `sometimes`"),
        ];
        for (i, (text, want)) in cases.iter().enumerate() {
            let path = dir.join(format!("c{i}.toml"));
            std::fs::write(&path, text).unwrap();
            let path = path.display().to_string();
            let err = format!("{:#}", TrainConfig::from_file(&path).unwrap_err());
            assert!(err.starts_with(&format!("{path}{want}")), "{text:?}: {err}");
        }
        // A value outside its range is not a type error: the file is named, the check's words say the key.
        let path = dir.join("range.toml");
        std::fs::write(&path, "policy_average = 2.0\n").unwrap();
        let err = format!("{:#}", TrainConfig::from_file(&path.display().to_string()).unwrap_err());
        assert!(err.contains("range.toml") && err.contains("policy_average"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn files_override_keys_and_bad_keys_are_errors() {
        let c = TrainConfig::from_toml_over_default("steps = 5\n[otr]\nn_action_samples = 7\n").unwrap();
        assert_eq!((c.steps, c.otr.n_action_samples, c.otr.batch_size), (5, 7, 256));
        assert!(TrainConfig::from_toml_over_default("stepz = 5").is_err());
        assert!(TrainConfig::from_toml_over_default("[otr]\nlog_std = \"wide\"").is_err());
        assert!(TrainConfig::from_toml_over_default("algo = \"ppo2\"").is_err());
    }

    #[test]
    fn settings_and_baseline_defaults() {
        let c = TrainConfig::default_config();
        assert_eq!((c.td3.policy_delay, c.td3.target_noise, c.td3.noise_clip, c.td3.batch_size), (2, 0.2, 0.5, 100));
        assert_eq!((c.ppo.clip_ratio, c.ppo.lam, c.ppo.steps_per_epoch, c.ppo.train_pi_iters), (0.2, 0.97, 4000, 80));
        assert_eq!((c.trpo.delta, c.trpo.cg_iters, c.trpo.damping_coeff, c.trpo.backtrack_coeff), (0.01, 10, 0.1, 0.8));
        let s = c.with_settings(&["td3.policy_delay=3".into(), "otr.advantage_q=q1".into(), "steps=7".into()]).unwrap();
        assert_eq!((s.td3.policy_delay, s.otr.advantage_q, s.steps), (3, AdvantageQ::Q1, 7));
        assert!(c.with_settings(&["td3.polcy_delay=3".into()]).is_err(), "unknown keys are errors");
        assert!(c.with_settings(&["steps".into()]).is_err());
        let help = hyperparameter_help();
        for algo in Algo::ALL {
            assert!(help.contains(&format!("  {algo}:")), "{algo} missing from the help");
        }
        assert!(help.contains("policy_delay=2") && help.contains("clip_ratio=0.2"));
    }
}
