//! The training run of `rl train`, one loop for every algorithm: collect experience and learn
//! (the family's [`Collect`] strategy: [`collect`]: off-policy, on-policy or path-consistency), evaluate
//! deterministically on separate envs, append to `metrics.csv` ([`log`]), export the policy
//! (`policy.safetensors`, `best.safetensors`), checkpoint ([`state`], [`checkpoint`]) and stop cleanly
//! on Ctrl-C.

pub mod branch;
pub mod checkpoint;
pub mod collect;
pub mod evaluate;
pub mod log;
pub mod state;

pub use collect::{Advance, Collect, CollectorState};
pub use collect::{OffPolicyCollector, OnPolicyCollector, PathConsistencyCollector};
pub use evaluate::Evaluation;
pub use log::{RunLog, CSV_HEADER, ON_POLICY_CSV_HEADER, PATH_CONSISTENCY_CSV_HEADER};
pub use state::RunState;

use crate::algo::{Family, OffPolicy, UpdateStats};
use crate::config::TrainConfig;
use crate::data::ReplayBuffer;
use crate::format::ExportedPolicy;
use anyhow::{Context, Result};
use robots::VecEnv;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Training episodes whose mean return a metrics row reports.
const RECENT_EPISODES: usize = 10;

/// The run's counters: env steps, finished episodes, transitions the instability guard kept
/// out, the last training returns, and the largest policy-step KL and smallest batch-state
/// log-std since the last metrics row.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    pub step: usize,
    pub episodes: usize,
    pub dropped: usize,
    pub recent_returns: VecDeque<f64>,
    /// The largest finite per-step KL(pi_new || pi_old) of the gradient steps since the last
    /// row (metrics.csv `kl_max`, off-policy); `None` if none reported one.
    pub kl_max: Option<f32>,
    /// The smallest pre-clamp log-std coordinate of any batch state of the policy steps since
    /// the last row (metrics.csv `log_std_low`, off-policy); `None` if none reported one.
    pub log_std_low: Option<f32>,
}

impl Tally {
    /// Count one gradient step's KL into `kl_max` (NaN, from an algorithm without one, is not).
    pub fn policy_step_kl(&mut self, kl: f32) {
        if kl.is_finite() {
            self.kl_max = Some(self.kl_max.map_or(kl, |m| m.max(kl)));
        }
    }

    /// Count one gradient step's lowest batch-state log-std into `log_std_low` (NaN is not).
    pub fn policy_step_log_std_low(&mut self, low: f32) {
        if low.is_finite() {
            self.log_std_low = Some(self.log_std_low.map_or(low, |m| m.min(low)));
        }
    }

    pub fn episode_ended(&mut self, ret: f64) {
        self.episodes += 1;
        self.recent_returns.push_back(ret);
        if self.recent_returns.len() > RECENT_EPISODES {
            self.recent_returns.pop_front();
        }
    }
}

/// Mean and standard deviation of the returns.
pub(crate) fn mean_std(ret: &[f64]) -> (f64, f64) {
    let n = ret.len() as f64;
    let mean = ret.iter().sum::<f64>() / n;
    let var = ret.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// Options of a run that are not part of its configuration.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// What a finished (or interrupted) run reports.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub steps: usize,
    pub last_eval: Option<(f64, f64)>,
    pub best_eval: Option<f64>,
    pub interrupted: bool,
    pub dropped_unstable: usize,
}

/// A training run in progress: the collector of its family and the schedule around it.
pub struct Trainer {
    cfg: TrainConfig,
    out: PathBuf,
    collector: Box<dyn Collect>,
    last_eval: Option<(f64, f64)>,
    last_eval_step: Option<usize>,
    best_eval: Option<f64>,
    next_eval: usize,
    next_ckpt: usize,
    stats: UpdateStats,
    wall_before: f64,
    /// The run directory's lock, held while this trainer exists.
    _lock: std::fs::File,
}

impl Trainer {
    /// A fresh run of `cfg` into `out` (creates it; writes `config.toml` and the metrics header).
    /// A directory that already holds a run (metrics.csv or a checkpoint) is refused, not
    /// overwritten.
    pub fn new(cfg: &TrainConfig, out: &Path) -> Result<Trainer> {
        cfg.validate()?;
        let lock = checkpoint::lock_run_dir(out)?;
        if out.join("metrics.csv").exists() || checkpoint::find_checkpoint(out).is_ok() {
            anyhow::bail!(
                "{}: holds a run already (metrics.csv or checkpoint/); continue it with --resume {0} or choose another --out",
                out.display()
            );
        }
        let t = Trainer::build(cfg, out, lock)?;
        checkpoint::create(out, cfg)?;
        Ok(t)
    }

    /// The objects of a run of `cfg`, at step 0.
    fn build(cfg: &TrainConfig, out: &Path, lock: std::fs::File) -> Result<Trainer> {
        let collector: Box<dyn Collect> = match cfg.family() {
            Family::OffPolicy => Box::new(OffPolicyCollector::new(cfg)?),
            Family::OnPolicy => Box::new(OnPolicyCollector::new(cfg)?),
            Family::PathConsistency => Box::new(PathConsistencyCollector::new(cfg)?),
        };
        Ok(Trainer {
            out: out.to_path_buf(),
            collector,
            last_eval: None,
            last_eval_step: None,
            best_eval: None,
            next_eval: cfg.eval_every.max(1),
            next_ckpt: cfg.checkpoint_every.max(1),
            stats: UpdateStats::default(),
            wall_before: 0.0,
            _lock: lock,
            cfg: cfg.clone(),
        })
    }

    /// Continue the run in `out` from its checkpoint (`out/checkpoint/`, or `checkpoint.old/` if a
    /// crash came between the two renames of a checkpoint write), with its own `config.toml`;
    /// `steps` extends (or shortens) the total. metrics.csv keeps its rows up to the checkpoint.
    /// A run stopped before its first checkpoint starts again from step 0.
    pub fn resume(out: &Path, steps: Option<usize>) -> Result<Trainer> {
        let mut cfg = checkpoint::load_config(out)?;
        let lock = checkpoint::lock_run_dir(out)?;
        if let Some(s) = steps.filter(|&s| s != cfg.steps) {
            note_schedule_horizon(&cfg, s);
            cfg.steps = s;
        }
        let ckpt = match checkpoint::find_checkpoint(out) {
            Ok(c) => c,
            // Stopped (or killed) before its first checkpoint: nothing to continue, so the run
            // starts again from step 0 with its own configuration; its rows come back the same.
            Err(_) if !checkpoint::any_checkpoint_dir(out) => {
                eprintln!("rl train: {}: no checkpoint yet; the run starts again from step 0", out.display());
                checkpoint::clear_run_files(out)?;
                drop(lock);
                return Trainer::new(&cfg, out);
            }
            Err(e) => return Err(e),
        };
        let state_path = ckpt.join("state.json");
        let st = RunState::read(&state_path, &mut cfg)?;
        let mut t = Trainer::build(&cfg, out, lock)?;
        let (tally, collected) = st.split();
        t.collector.restore(&ckpt, &collected, &state_path)?;
        *t.collector.tally_mut() = tally;
        (t.last_eval, t.last_eval_step, t.best_eval) = (st.last_eval, st.last_eval_step, st.best_eval);
        (t.next_eval, t.next_ckpt, t.wall_before) = (st.next_eval, st.next_ckpt, st.wall_s);
        t.stats = state::stats_from_state(&st.stats);
        checkpoint::truncate_metrics(out, st.step, log::csv_header(cfg.family()))?;
        Ok(t)
    }

    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    pub fn step(&self) -> usize {
        self.collector.tally().step
    }

    /// The run's policy as it stands, in the export format.
    pub fn export(&self) -> ExportedPolicy {
        self.collector.export()
    }

    /// The learner and replay buffer of the last checkpoint in `out`, with the run's configuration,
    /// for `rl bench update --run`: reads the run and changes nothing in it.
    /// `threads` replaces the run's learner threads.
    pub fn checkpointed_learner(
        out: &Path,
        threads: Option<usize>,
    ) -> Result<(TrainConfig, Box<dyn OffPolicy>, ReplayBuffer)> {
        let mut cfg = checkpoint::load_config(out)?;
        cfg.threads = threads.unwrap_or(cfg.threads);
        if cfg.family() != Family::OffPolicy {
            anyhow::bail!(
                "{}: a {} run; only off-policy and path-consistency runs have a learner and replay buffer to time",
                out.display(),
                cfg.algo
            );
        }
        let ckpt = checkpoint::find_checkpoint(out)?;
        let venv = VecEnv::new(&cfg.env, &cfg.env_kwargs, 1)?;
        let mut learner = collect::off_policy::learner_for_run(&cfg, &venv)?;
        checkpoint::load_learner(&ckpt, learner.as_mut())?;
        let like = ReplayBuffer::new(cfg.buffer_size, cfg.envs, venv.obs_dim(), venv.action_dim());
        let buffer = checkpoint::load_buffer(&ckpt, &like)?;
        Ok((cfg, learner, buffer))
    }

    /// The collector of a path-consistency run restored from the last checkpoint in `out`, with
    /// the run's configuration, for `rl bench update --run`: reads the run and changes nothing in
    /// it. `threads` replaces the run's learner threads.
    pub fn checkpointed_path_consistency(
        out: &Path,
        threads: Option<usize>,
    ) -> Result<(TrainConfig, PathConsistencyCollector)> {
        let mut cfg = checkpoint::load_config(out)?;
        cfg.threads = threads.unwrap_or(cfg.threads);
        let ckpt = checkpoint::find_checkpoint(out)?;
        let state_path = ckpt.join("state.json");
        let st = RunState::read(&state_path, &mut cfg)?;
        let mut collector = PathConsistencyCollector::new(&cfg)?;
        let (tally, collected) = st.split();
        collector.restore(&ckpt, &collected, &state_path)?;
        *collector.tally_mut() = tally;
        Ok((cfg, collector))
    }

    /// Run until `cfg.steps` (or `stop_at_return`, or `stop`), on a rayon pool of the learner's
    /// threads (the B*N-row passes split across it with this thread taking a share).
    pub fn run(&mut self, opts: &RunOptions, stop: Arc<AtomicBool>) -> Result<RunSummary> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(self.cfg.learner_threads()).build()?;
        pool.install(|| self.run_loop(opts, &stop))
    }

    fn run_loop(&mut self, opts: &RunOptions, stop: &AtomicBool) -> Result<RunSummary> {
        let cfg = self.cfg.clone();
        let mut log = RunLog::open(&self.out, cfg.steps, self.step(), self.wall_before, opts.progress)?;
        let mut interrupted = false;
        while self.step() < cfg.steps {
            match self.collector.advance(stop, &mut |s| log.set_position(s))? {
                Advance::Stepped(Some(stats)) => self.stats = stats,
                Advance::Stepped(None) => {}
                Advance::Abandoned => interrupted = true,
            }
            let stop_now = interrupted || stop.load(Ordering::SeqCst);
            let step = self.step();
            if (step >= self.next_eval || step >= cfg.steps || stop_now) && self.last_eval_step != Some(step) {
                let eval_seed = checkpoint::eval_seed(cfg.seed, step);
                let ev = self.collector.evaluate(eval_seed)?;
                (self.last_eval, self.last_eval_step) = (Some(ev), Some(step));
                let ev_average = self.collector.evaluate_average(eval_seed)?;
                checkpoint::save_policies(&self.out, &self.collector.export(), ev.0, &mut self.best_eval)?;
                if let Some(avg) = self.collector.export_average() {
                    avg.save(&self.out.join("policy_avg.safetensors"))?;
                }
                let (wall_s, fps) = log.clocks(step);
                let tally = self.collector.tally();
                let row = log::MetricsRow {
                    step,
                    wall_s,
                    eval: ev,
                    eval_average: ev_average,
                    stats: self.stats,
                    fps,
                    episodes: tally.episodes,
                    train_return: log::mean_or_nan(tally.recent_returns.iter()),
                    bytes_per_transition: self.collector.bytes_per_transition(),
                    unstable: tally.dropped,
                    kl_max: (cfg.family() == Family::OffPolicy).then_some(tally.kl_max.unwrap_or(f32::NAN)),
                    log_std_low: (cfg.family() == Family::OffPolicy).then_some(tally.log_std_low.unwrap_or(f32::NAN)),
                };
                log.write(&row, self.best_eval)?;
                (self.collector.tally_mut().kl_max, self.collector.tally_mut().log_std_low) = (None, None);
                checkpoint::advance_past(&mut self.next_eval, step, cfg.eval_every);
                if cfg.stop_at_return.is_some_and(|t| ev.0 >= t) {
                    break;
                }
            }
            if step >= self.next_ckpt {
                checkpoint::advance_past(&mut self.next_ckpt, step, cfg.checkpoint_every);
                self.write_checkpoint(log.wall_s())?;
                // The first scheduled checkpoint at or after a multiple of the keep interval (a
                // step of `envs` env steps passes it by less than `envs`).
                if cfg.checkpoint_keep_every > 0 && step % cfg.checkpoint_keep_every < cfg.envs {
                    checkpoint::keep_checkpoint(&self.out, step)?;
                }
            }
            if stop_now {
                interrupted = true;
                break;
            }
        }
        self.write_checkpoint(log.wall_s())?;
        self.wall_before = log.finish();
        let tally = self.collector.tally();
        Ok(RunSummary {
            steps: tally.step,
            last_eval: self.last_eval,
            best_eval: self.best_eval,
            interrupted,
            dropped_unstable: tally.dropped,
        })
    }

    /// Write `out/checkpoint/` (see [`checkpoint::write_checkpoint`]): the exported policy, the learner
    /// (learner.safetensors; buffer.bin off-policy), state.json, and a copy of the best policy so
    /// far (best.safetensors, so that a branch from the checkpoint has the best of its own past).
    fn write_checkpoint(&self, wall_s: f64) -> Result<()> {
        checkpoint::write_checkpoint(&self.out, |ckpt| {
            self.collector.export().save(&ckpt.join("policy.safetensors"))?;
            let best = self.out.join("best.safetensors");
            if best.is_file() {
                std::fs::copy(&best, ckpt.join("best.safetensors")).context("best.safetensors")?;
            }
            let collected = self.collector.save(ckpt)?;
            let st = RunState::new(
                &self.cfg,
                self.collector.tally(),
                collected,
                state::Schedule {
                    last_eval: self.last_eval,
                    last_eval_step: self.last_eval_step,
                    best_eval: self.best_eval,
                    next_eval: self.next_eval,
                    next_ckpt: self.next_ckpt,
                    wall_s,
                },
                &self.stats,
            );
            crate::util::write_atomic(&ckpt.join("state.json"), serde_json::to_string(&st)?.as_bytes())
                .context("state.json")
        })
    }
}

/// Train from scratch into `out`.
pub fn run(cfg: &TrainConfig, out: &Path, opts: &RunOptions, stop: Arc<AtomicBool>) -> Result<RunSummary> {
    Trainer::new(cfg, out)?.run(opts, stop)
}

/// `runs/<date>-<algo>-<env>/`, made unique with a suffix if it exists.
pub fn default_run_dir(cfg: &TrainConfig) -> PathBuf {
    let date = chrono::Local::now().format("%Y-%m-%d");
    let base = PathBuf::from("runs").join(format!("{date}-{}-{}", cfg.algo, cfg.env));
    if !base.exists() {
        return base;
    }
    (2..).map(|i| PathBuf::from(format!("{}-{i}", base.display()))).find(|p| !p.exists()).unwrap()
}

/// A resume with another total than the run's: what that changes beyond the length (a schedule
/// that spans the run's steps moves), as the algorithm's section says, goes to stderr. Give the
/// first part's total again to continue it exactly.
fn note_schedule_horizon(cfg: &TrainConfig, new_steps: usize) {
    if let Some(note) = cfg.algo.section(cfg).resume_note(cfg.steps, new_steps) {
        eprintln!("rl train: {note}");
    }
}
