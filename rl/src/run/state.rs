//! `checkpoint/state.json`: the counters, schedule, generators, normaliser and env episodes of
//! a run between two steps. With `learner.safetensors` (networks, Adam moments, algorithm
//! scalars) and, off-policy, `buffer.bin` beside it, a run continues from it exactly as if
//! never stopped.

use super::{CollectorState, Tally};
use crate::algo::{Family, UpdateStats};
use crate::config::TrainConfig;
use anyhow::{bail, Context, Result};
use std::path::Path;

/// Format tag of an off-policy run's state.json.
pub const CHECKPOINT_FORMAT: &str = "rl-checkpoint/1";
/// Format tag of an on-policy run's state.json.
pub const ON_POLICY_CHECKPOINT_FORMAT: &str = "rl-onpolicy-checkpoint/1";

/// Format tag of a path-consistency (trust-pcl) run's state.json.
pub const PATH_CONSISTENCY_CHECKPOINT_FORMAT: &str = "rl-pcl-checkpoint/1";

/// The format tag of a family's checkpoints (the files beside state.json differ).
pub fn format_of(family: Family) -> &'static str {
    match family {
        Family::OffPolicy => CHECKPOINT_FORMAT,
        Family::OnPolicy => ON_POLICY_CHECKPOINT_FORMAT,
        Family::PathConsistency => PATH_CONSISTENCY_CHECKPOINT_FORMAT,
    }
}

/// One run's state.json, of any family.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RunState {
    pub format: String,
    /// The run's seed (its evaluations' seeds derive from it); a resume follows it over
    /// config.toml's. Absent in checkpoints written before it was recorded.
    #[serde(default)]
    pub seed: Option<u64>,
    pub env: String,
    pub algo: String,
    pub step: usize,
    pub episodes: usize,
    pub dropped_unstable: usize,
    pub recent_returns: Vec<f64>,
    /// The largest policy-step KL since the last metrics row (absent: none, or a checkpoint
    /// from before the column).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kl_max: Option<f32>,
    /// The smallest pre-clamp log-std of a batch state since the last metrics row (absent: none,
    /// or a checkpoint from before the column).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log_std_low: Option<f32>,
    pub last_eval: Option<(f64, f64)>,
    /// The step of `last_eval` (absent in off-policy checkpoints before the loops were one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_eval_step: Option<usize>,
    pub best_eval: Option<f64>,
    pub next_eval: usize,
    pub next_ckpt: usize,
    /// Wall seconds spent before this checkpoint (metrics.csv's clock continues from it).
    pub wall_s: f64,
    /// The last update's statistics: q_loss, pi_loss, scale, mean_log_std, mean_q and the
    /// diagnostics (null: NaN, e.g. td3's actor loss between delayed updates).
    pub stats: Vec<Option<f32>>,
    pub act_rng: robots::RngState,
    /// The update generator (off-policy: batch sampling and the algorithms' noise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upd_rng: Option<robots::RngState>,
    /// The observation normaliser (on-policy, `normalize_obs`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normalizer: Option<crate::data::ObsNormalizer>,
    pub venv: robots::VecEnvState,
}

/// The run loop's schedule at a checkpoint.
pub struct Schedule {
    pub last_eval: Option<(f64, f64)>,
    pub last_eval_step: Option<usize>,
    pub best_eval: Option<f64>,
    pub next_eval: usize,
    pub next_ckpt: usize,
    pub wall_s: f64,
}

impl RunState {
    pub fn new(cfg: &TrainConfig, tally: &Tally, c: CollectorState, s: Schedule, stats: &UpdateStats) -> Self {
        RunState {
            format: format_of(cfg.family()).into(),
            seed: Some(cfg.seed),
            env: cfg.env.clone(),
            algo: cfg.algo.name().into(),
            step: tally.step,
            episodes: tally.episodes,
            dropped_unstable: tally.dropped,
            recent_returns: tally.recent_returns.iter().copied().collect(),
            kl_max: tally.kl_max,
            log_std_low: tally.log_std_low,
            last_eval: s.last_eval,
            last_eval_step: s.last_eval_step,
            best_eval: s.best_eval,
            next_eval: s.next_eval,
            next_ckpt: s.next_ckpt,
            wall_s: s.wall_s,
            stats: stats_to_state(stats),
            act_rng: c.act_rng,
            upd_rng: c.upd_rng,
            normalizer: c.normalizer,
            venv: c.venv,
        }
    }

    /// The state at `path`, checked against the run's `cfg` (format, env, algorithm); `cfg`
    /// follows the checkpoint's seed where the two differ.
    pub fn read(path: &Path, cfg: &mut TrainConfig) -> Result<RunState> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        RunState::parse(&text, path, cfg)
    }

    /// [`RunState::read`] of `text`, the contents of `path` (which names its errors).
    pub fn parse(text: &str, path: &Path, cfg: &mut TrainConfig) -> Result<RunState> {
        let st: RunState =
            serde_json::from_str(text).with_context(|| format!("{}: not a checkpoint", path.display()))?;
        super::checkpoint::follow_checkpoint_seed(cfg, st.seed, path);
        let want = format_of(cfg.family());
        if st.format != want {
            bail!("{}: format {:?}, this rl reads {want:?} for {}", path.display(), st.format, cfg.algo);
        }
        if st.env != cfg.env || st.algo != cfg.algo.name() {
            bail!(
                "{}: checkpoint of {} on {}, config.toml says {} on {}",
                path.display(),
                st.algo,
                st.env,
                cfg.algo,
                cfg.env
            );
        }
        Ok(st)
    }

    /// The counters and the collector's part.
    pub fn split(&self) -> (Tally, CollectorState) {
        let tally = Tally {
            step: self.step,
            episodes: self.episodes,
            dropped: self.dropped_unstable,
            recent_returns: self.recent_returns.iter().copied().collect(),
            kl_max: self.kl_max,
            log_std_low: self.log_std_low,
        };
        let c = CollectorState {
            act_rng: self.act_rng.clone(),
            upd_rng: self.upd_rng.clone(),
            normalizer: self.normalizer.clone(),
            venv: self.venv.clone(),
        };
        (tally, c)
    }
}

/// [`UpdateStats`] as a checkpoint stores them: q_loss, pi_loss, scale, mean_log_std, mean_q,
/// then the [`crate::algo::Diagnostics`] in their column order, NaN as null (JSON has no NaN).
pub fn stats_to_state(st: &UpdateStats) -> Vec<Option<f32>> {
    [st.q_loss, st.pi_loss, st.scale, st.mean_log_std, st.mean_q]
        .into_iter()
        .chain(st.diag.values())
        .map(|x| (!x.is_nan()).then_some(x))
        .collect()
}

/// Inverse of [`stats_to_state`]; a checkpoint written before the diagnostics existed (five
/// values) reads with them NaN.
pub fn stats_from_state(s: &[Option<f32>]) -> UpdateStats {
    let v = |i: usize| s.get(i).copied().flatten().unwrap_or(f32::NAN);
    let mut d = [f32::NAN; 9];
    for (i, x) in d.iter_mut().enumerate() {
        *x = v(5 + i);
    }
    UpdateStats {
        q_loss: v(0),
        pi_loss: v(1),
        scale: v(2),
        mean_log_std: v(3),
        mean_q: v(4),
        diag: crate::algo::Diagnostics::from_values(d),
        // A row's low is the tally's (`log_std_low` in state.json), not the last step's.
        log_std_low: f32::NAN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The counters a checkpoint keeps come back from state.json as they went in, the interval's
    /// KL maximum among them (a run stopped between two rows reports the whole interval's).
    #[test]
    fn the_tally_survives_state_json() {
        let cfg = TrainConfig::default_config();
        let venv = robots::VecEnv::new(&cfg.env, &cfg.env_kwargs, 1).unwrap();
        use rand::SeedableRng;
        let rng = robots::RngState::of(&rand_chacha::ChaCha8Rng::seed_from_u64(1));
        for (kl_max, log_std_low) in [(Some(0.25f32), Some(-7.5f32)), (None, None)] {
            let c = CollectorState { act_rng: rng.clone(), upd_rng: None, normalizer: None, venv: venv.snapshot() };
            let s = Schedule {
                last_eval: None,
                last_eval_step: None,
                best_eval: None,
                next_eval: 2,
                next_ckpt: 3,
                wall_s: 0.5,
            };
            let tally =
                Tally { step: 7, episodes: 2, dropped: 1, recent_returns: [3.0, 4.5].into(), kl_max, log_std_low };
            let st = RunState::new(&cfg, &tally, c, s, &UpdateStats::default());
            let back: RunState = serde_json::from_str(&serde_json::to_string(&st).unwrap()).unwrap();
            let (t, _) = back.split();
            assert_eq!((t.step, t.episodes, t.dropped, t.kl_max, t.log_std_low), (7, 2, 1, kl_max, log_std_low));
            assert_eq!(t.recent_returns, tally.recent_returns);
        }
    }
}
