//! `[otr]`: the hyperparameters, their modes and their checks.

use crate::algo::AlgoConfig;
use crate::policy::LogStd;
use serde::{Deserialize, Serialize};

/// `log_std`: how the policy's spread is parameterised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogStdKind {
    /// "state": a log-std head, clamped to [log_std_min, 2].
    State,
    /// "vector": one learned vector (the author's code).
    Vector,
    /// "fixed": a constant log_std_init; only the mean learns.
    Fixed,
}

/// `advantage_q`: which critic estimates the advantage of eq. (24).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AdvantageQ {
    /// "min": the smaller of the twins.
    Min,
    /// "q1": the first critic alone.
    Q1,
}

/// `entropy`: whether an entropy bonus with a tuned coefficient enters the advantage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Entropy {
    /// "none": the paper's update.
    None,
    /// "auto": -alpha log pi, alpha tuned to an entropy target.
    Auto,
}

/// `entropy_estimator`: how `entropy = "auto"` estimates the entropy's gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EntropyEstimator {
    Sampled,
    Closed,
}

/// `lr_schedule`: the policy's learning rate over the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    Constant,
    Linear,
}

/// Hyperparameters, with the paper's Table I values as defaults.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OtrConfig {
    /// Discount factor gamma.
    pub gamma: f32,
    /// Learning rate lambda_pi of the policy.
    pub lr_pi: f32,
    /// Learning rate lambda_Q of the Q networks.
    pub lr_q: f32,
    /// Minibatch size B.
    pub batch_size: usize,
    /// Action samples per state N.
    pub n_action_samples: usize,
    /// Polyak coefficient beta of the target Q networks.
    pub polyak: f32,
    /// Sliding window w for the scale C.
    pub window: usize,
    /// Hidden layer sizes of all networks.
    pub hidden: Vec<usize>,
    /// "state" (a log-std head, clamped to [log_std_min, 2]), "vector" (one learned vector, the
    /// author's code) or "fixed" (a constant log_std_init: only the mean learns).
    pub log_std: LogStdKind,
    /// Initial value of the log-std vector (its constant value when "fixed").
    pub log_std_init: f32,
    /// Floor of the log-std. The paper's update has no entropy term and nothing holds the spread
    /// in place (it collapses on Hopper: see results/README.md); -20 is SAC's clamp, i.e. no floor
    /// in practice. A floor such as -2 keeps exploration noise sigma >= 0.135 before the tanh.
    pub log_std_min: f32,
    /// The author's code adds -log pi * (1 - gamma)^4 to the advantage (an entropy-like
    /// counterweight), after the per-state centring of eq. (24).
    pub logp_advantage_term: bool,
    /// Which critic estimates the advantage of eq. (24): "min" (the smaller of the twins, as in the
    /// target of eq. 27) or "q1" (the paper writes one Q_phi; half the cost of the B*N-row pass).
    pub advantage_q: AdvantageQ,
    /// The preset this configuration started from ("paper": Algorithm 1 as written; see
    /// `variants.toml` in this folder); keys set beside it override the preset's.
    pub variant: String,
    /// Whether a log-std head output past its clamp still gets the gradient that points back
    /// inside (false: SAC's hard clamp, where an output past +2 never returns).
    pub clamp_inward: bool,
    /// Bound on the batch's mean KL(pi_new || pi_old) of the means per policy step; 0: none.
    pub max_kl: f32,
    /// Bound on the same KL's part of the spreads per policy step; 0: none.
    pub max_kl_spread: f32,
    /// "none" (the paper) or "auto": -alpha log pi in the advantage, alpha tuned so the mean
    /// entropy tracks `target_entropy_per_dim` * act_dim (SAC's dual, Haarnoja et al. 2018b).
    pub entropy: Entropy,
    /// Entropy target per action coordinate (SAC's -dim A heuristic: -1).
    pub target_entropy_per_dim: f32,
    /// Initial alpha of `entropy = "auto"`.
    pub alpha_init: f32,
    /// Adam's learning rate for log alpha.
    pub lr_alpha: f32,
    /// How `entropy = "auto"` estimates the entropy's gradient. "sampled": -alpha log pi(a_n|s)
    /// of each sample in the advantage, as the author's term. "closed": only the squash's part
    /// of log pi (a function of the action) is sampled; the Gaussian's part, a function of the
    /// noise alone whose mean gradient is known (d/d log sigma of its entropy, 0 for the mean),
    /// enters in closed form. Sampled, that part adds to the mean's gradient a zero-mean term of
    /// size alpha / sigma, which at a state whose spread sits at the floor sets the whole step.
    pub entropy_estimator: EntropyEstimator,
    /// Normalise the observations the networks see by their running mean and variance (the
    /// replay buffer keeps them raw; each batch is normalised by the statistics of its step;
    /// the exported policy carries them). Humanoid-v4's unclipped contact forces reach the
    /// input in the hundreds to thousands, where the score-function step moves the network's
    /// outputs by as much.
    pub normalize_obs: bool,
    /// "constant" (the paper: lambda_pi throughout) or "linear": the policy's learning rate is
    /// `lr_pi` for the first `lr_hold_fraction` of `lr_decay_steps`, goes linearly to
    /// `lr_pi_final` at `lr_decay_steps` and stays there, so the last policies move less between
    /// evaluations.
    pub lr_schedule: LrSchedule,
    /// The policy's learning rate at the end of the linear schedule.
    pub lr_pi_final: f32,
    /// The env step at which the linear schedule ends; 0: the run's `steps`.
    pub lr_decay_steps: usize,
    /// The share of the schedule's steps held at `lr_pi` before the rate falls, in [0, 1): a
    /// fraction, so one setting suits runs of any length.
    pub lr_hold_fraction: f32,
}

impl Default for OtrConfig {
    fn default() -> Self {
        OtrConfig {
            gamma: 0.99,
            lr_pi: 1e-3,
            lr_q: 1e-3,
            batch_size: 256,
            n_action_samples: 50,
            polyak: 0.995,
            window: 200,
            hidden: vec![256, 256],
            log_std: LogStdKind::State,
            log_std_init: -0.5,
            log_std_min: crate::policy::LOG_STD_MIN,
            logp_advantage_term: false,
            advantage_q: AdvantageQ::Min,
            variant: "paper".into(),
            clamp_inward: false,
            max_kl: 0.0,
            max_kl_spread: 0.0,
            entropy: Entropy::None,
            target_entropy_per_dim: -1.0,
            alpha_init: 1.0,
            lr_alpha: 3e-4,
            entropy_estimator: EntropyEstimator::Sampled,
            normalize_obs: false,
            lr_schedule: LrSchedule::Constant,
            lr_pi_final: 0.0,
            lr_decay_steps: 0,
            lr_hold_fraction: 0.0,
        }
    }
}

impl OtrConfig {
    /// The checks serde's types do not make (the modes are enums: an unknown one is refused by
    /// name when the configuration is read).
    pub fn validate(&self) -> Result<(), String> {
        super::variants::variant(&self.variant).map_err(|e| e.to_string())?;
        if !(self.log_std_min.is_finite() && self.log_std_min < crate::policy::LOG_STD_MAX) {
            return Err(format!(
                "otr.log_std_min must be finite and below {}, not {}",
                crate::policy::LOG_STD_MAX,
                self.log_std_min
            ));
        }
        if self.log_std != LogStdKind::State && self.log_std_init < self.log_std_min {
            return Err(format!(
                "otr.log_std_init ({}) is below otr.log_std_min ({})",
                self.log_std_init, self.log_std_min
            ));
        }
        for (name, v) in [("max_kl", self.max_kl), ("max_kl_spread", self.max_kl_spread)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("otr.{name} must be finite and >= 0 (0: no bound), not {v}"));
            }
        }
        if !(self.lr_pi_final.is_finite() && self.lr_pi_final >= 0.0) {
            return Err(format!("otr.lr_pi_final must be finite and >= 0, not {}", self.lr_pi_final));
        }
        if !(self.lr_hold_fraction >= 0.0 && self.lr_hold_fraction < 1.0) {
            return Err(format!("otr.lr_hold_fraction must be in [0, 1), not {}", self.lr_hold_fraction));
        }
        if !(self.alpha_init.is_finite() && self.alpha_init > 0.0) {
            return Err(format!("otr.alpha_init must be positive, not {}", self.alpha_init));
        }
        if self.window == 0 || self.batch_size == 0 || self.n_action_samples < 2 {
            return Err("otr.window and otr.batch_size must be positive and otr.n_action_samples at least 2".into());
        }
        Ok(())
    }

    pub fn log_std_mode(&self) -> LogStd {
        match self.log_std {
            LogStdKind::State => LogStd::StateDependent,
            LogStdKind::Vector => LogStd::StateIndependent { init: self.log_std_init },
            LogStdKind::Fixed => LogStd::Fixed { value: self.log_std_init },
        }
    }
}

impl AlgoConfig for OtrConfig {
    fn batch_size(&self) -> usize {
        self.batch_size
    }

    fn validate(&self) -> Result<(), String> {
        OtrConfig::validate(self)
    }

    fn variant(&self) -> Option<&str> {
        Some(&self.variant)
    }

    fn preset(name: &str) -> Option<anyhow::Result<toml::Value>> {
        Some(super::variant(name))
    }

    fn label(table: &toml::Value) -> Option<String> {
        Some(super::label(table))
    }

    /// A schedule that spans the run's steps (`lr_decay_steps = 0`, as in the default `hold`)
    /// spans the new total from the resume on, so the rate moves there.
    fn resume_note(&self, old_steps: usize, new_steps: usize) -> Option<String> {
        (self.lr_schedule == LrSchedule::Linear && self.lr_decay_steps == 0).then(|| {
            format!(
                "otr's learning-rate schedule spans the run's steps (otr.lr_decay_steps = 0): \
                 it spanned {old_steps} steps and spans {new_steps} from here on, so the rate changes at the resume"
            )
        })
    }
}
