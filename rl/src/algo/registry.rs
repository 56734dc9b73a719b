//! The algorithms `--algo` takes, as one table ([`algorithms!`]): per algorithm its name, its
//! family, its learner (whose `new(config, &LearnerSpec, rng)` is the constructor of every
//! algorithm) and its configuration section (module and type). The table declares the
//! algorithms' modules and makes [`Algo`], its [`Learner`] and `TrainConfig`'s sections; adding an
//! algorithm is its file in `algo/` and its row here.

use super::{AlgoConfig, LearnerSpec};
use super::{OffPolicy, OnPolicy, PathConsistency};
use crate::config::TrainConfig;
use anyhow::Result;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The algorithm table, handed to the macro `$then` (which makes a part of the crate from it):
/// `Variant "name" Family module::{Learner, Config};`. `name` is the algorithm's one name
/// (`--algo`, config.toml's `algo` and its `[name]` section, metrics, labels); `module` is its
/// file or folder under `algo/` (declared by the table: [`algo_modules`]) and its field of
/// `TrainConfig`; `Learner` and `Config` are the types of that module.
macro_rules! algorithms {
    ($then:ident) => {
        $then! {
            Otr "otr" OffPolicy otr::{Otr, OtrConfig};
            Sac "sac" OffPolicy sac::{Sac, SacConfig};
            Td3 "td3" OffPolicy td3::{Td3, Td3Config};
            Ddpg "ddpg" OffPolicy ddpg::{Ddpg, DdpgConfig};
            Ppo "ppo" OnPolicy ppo::{Ppo, PpoConfig};
            Trpo "trpo" OnPolicy trpo::{Trpo, TrpoConfig};
            TrustPcl "trust-pcl" PathConsistency trust_pcl::{TrustPcl, TrustPclConfig};
        }
    };
}
pub(crate) use algorithms;

/// The table's modules, declared where it is expanded (`algo/mod.rs`). rustfmt does not look
/// inside macros, so `.ci/run` checks these files by name.
macro_rules! algo_modules {
    ($($variant:ident $name:literal $family:ident $module:ident::{$learner:ident, $config:ident};)*) => {
        $(pub mod $module;)*
    };
}
pub(crate) use algo_modules;

/// How an algorithm gathers its experience.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// A replay buffer; one gradient step per env step.
    OffPolicy,
    /// Epochs of `steps_per_epoch` fresh env steps; one update per epoch.
    OnPolicy,
    /// A replay buffer of windows of consecutive transitions; one update per
    /// `env_steps_per_update` env steps.
    PathConsistency,
}

/// The learner of a run: an algorithm of its family's trait.
pub enum Learner {
    OffPolicy(Box<dyn OffPolicy>),
    OnPolicy(Box<dyn OnPolicy>),
    PathConsistency(Box<dyn PathConsistency>),
}

/// [`Algo`] and what depends on the algorithm alone, from the table.
macro_rules! algo_from_table {
    ($($variant:ident $name:literal $family:ident $module:ident::{$learner:ident, $config:ident};)*) => {
        /// An algorithm of `rl train --algo` (its name in config.toml and metrics).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, clap::ValueEnum)]
        pub enum Algo {
            $(#[value(name = $name)] #[serde(rename = $name)] $variant,)*
        }

        impl Algo {
            pub const ALL: [Algo; [$($name),*].len()] = [$(Algo::$variant),*];

            pub fn name(self) -> &'static str {
                match self {
                    $(Algo::$variant => $name,)*
                }
            }

            pub fn family(self) -> Family {
                match self {
                    $(Algo::$variant => Family::$family,)*
                }
            }

            /// Its section of the configuration.
            pub fn section(self, cfg: &TrainConfig) -> &dyn AlgoConfig {
                match self {
                    $(Algo::$variant => &cfg.$module,)*
                }
            }

            /// The `[SECTION]` keys of the preset `name` its `variant` key names: None for an
            /// algorithm without presets (where `variant` is an unknown key).
            pub fn preset(self, name: &str) -> Option<Result<toml::Value>> {
                match self {
                    $(Algo::$variant => <crate::algo::$module::$config as AlgoConfig>::preset(name),)*
                }
            }

            /// A run's curve label (`rl plot`, `rl report`) from its config.toml's `[SECTION]`
            /// table (None where it has none): the name, or with the preset and what departs
            /// from it.
            pub fn label(self, section: Option<&toml::Value>) -> String {
                match (self, section) {
                    $((Algo::$variant, Some(t)) => <crate::algo::$module::$config as AlgoConfig>::label(t).unwrap_or_else(|| $name.to_string()),)*
                    _ => self.name().to_string(),
                }
            }
        }

        impl Learner {
            /// `cfg.algo` with its section's hyperparameters, for `spec`'s env and resources,
            /// networks initialised from `rng`.
            pub fn new(cfg: &TrainConfig, spec: &LearnerSpec, rng: &mut ChaCha8Rng) -> Result<Learner> {
                Ok(match cfg.algo {
                    $(Algo::$variant => Learner::$family(Box::new(crate::algo::$module::$learner::new(cfg.$module.clone(), spec, rng)?)),)*
                })
            }
        }
    };
}
algorithms!(algo_from_table);

impl Algo {
    pub fn is_on_policy(self) -> bool {
        self.family() == Family::OnPolicy
    }

    /// The algorithm called `name`; the error lists the names.
    pub fn from_name(name: &str) -> Result<Algo> {
        Algo::ALL
            .into_iter()
            .find(|a| a.name() == name)
            .ok_or_else(|| anyhow::anyhow!("algo '{name}' is not one of: {}", Algo::ALL.map(|a| a.name()).join(", ")))
    }
}

/// Read by name, so that a config file's unknown algorithm gets the list of names.
impl<'de> Deserialize<'de> for Algo {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        Algo::from_name(&name).map_err(serde::de::Error::custom)
    }
}

impl std::fmt::Display for Algo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Learner {
    /// The off-policy learner of `cfg` (an error for the other families).
    pub fn off_policy(cfg: &TrainConfig, spec: &LearnerSpec, rng: &mut ChaCha8Rng) -> Result<Box<dyn OffPolicy>> {
        match Learner::new(cfg, spec, rng)? {
            Learner::OffPolicy(l) => Ok(l),
            _ => anyhow::bail!("{} is not an off-policy algorithm", cfg.algo),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    /// config.toml, `--algo` and metrics all spell an algorithm by its one name.
    #[test]
    fn every_spelling_of_an_algorithm_is_its_name() {
        for a in Algo::ALL {
            let toml = toml::to_string(&std::collections::BTreeMap::from([("algo", a)])).unwrap();
            assert_eq!(toml.trim(), format!("algo = \"{}\"", a.name()));
            assert_eq!(a.to_possible_value().unwrap().get_name(), a.name());
            assert_eq!(Algo::from_name(a.name()).unwrap(), a);
        }
    }

    /// Every row of the table gives a section config.toml writes under the algorithm's name and
    /// reads back, and a learner of the row's family built from the default configuration.
    #[test]
    fn every_row_builds_its_learner_and_section() {
        use rand::SeedableRng;
        let (low, high) = ([-1.0; 2], [1.0; 2]);
        for a in Algo::ALL {
            let mut cfg = TrainConfig::default_config();
            cfg.algo = a;
            let text = cfg.to_toml();
            assert!(text.contains(&format!("\n[{}]\n", a.name())), "{a}: no [{}] in {text}", a.name());
            let back = TrainConfig::from_toml_over_default(&text).unwrap();
            assert_eq!(back.to_toml(), text, "{a}: the section reads back");
            let spec = LearnerSpec { obs_dim: 3, low: &low, high: &high, rows: 8, threads: 1 };
            let learner = Learner::new(&cfg, &spec, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
            let family = match learner {
                Learner::OffPolicy(_) => Family::OffPolicy,
                Learner::OnPolicy(_) => Family::OnPolicy,
                Learner::PathConsistency(_) => Family::PathConsistency,
            };
            assert_eq!(family, a.family(), "{a}");
        }
    }
}
