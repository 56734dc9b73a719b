//! The training workflow of `rl train`: vectorised envs, the replay buffer, the learner's
//! gradient steps, periodic deterministic evaluation on separate envs, `metrics.csv`, the policy
//! export (`policy.safetensors`, `best.safetensors`), checkpoints and Ctrl-C handling.

use crate::algo::{otr::Otr, sac::Sac, UpdateStats};
use crate::buffer::{Batch, ReplayBuffer};
use crate::config::TrainConfig;
use crate::export::ExportedPolicy;
use crate::policy::{PolicyWorkspace, SquashedGaussian};
use anyhow::{Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::VecEnv;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// The algorithm being trained.
/// Threads of the learner's pool: `threads` from the config, 0 meaning all cores.
pub fn learner_threads(cfg: &TrainConfig) -> usize {
    if cfg.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        cfg.threads
    }
}

pub enum Learner {
    Otr(Box<Otr>),
    Sac(Box<Sac>),
}

impl Learner {
    pub fn new(cfg: &TrainConfig, obs_dim: usize, low: &[f64], high: &[f64], rng: &mut impl Rng) -> Result<Self> {
        let threads = learner_threads(cfg);
        Ok(match cfg.algo.as_str() {
            "otr" => {
                let mut o = Otr::new(cfg.otr.clone(), obs_dim, low, high, rng).map_err(anyhow::Error::msg)?;
                o.set_threads(threads);
                Learner::Otr(Box::new(o))
            }
            _ => {
                let mut s = Sac::new(cfg.sac.clone(), obs_dim, low, high, rng);
                s.set_threads(threads);
                Learner::Sac(Box::new(s))
            }
        })
    }
    pub fn policy(&self) -> &SquashedGaussian {
        match self {
            Learner::Otr(o) => &o.policy,
            Learner::Sac(s) => &s.policy,
        }
    }
    pub fn batch_size(&self) -> usize {
        match self {
            Learner::Otr(o) => o.cfg.batch_size,
            Learner::Sac(s) => s.cfg.batch_size,
        }
    }
    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> UpdateStats {
        match self {
            Learner::Otr(o) => o.update(batch, rng),
            Learner::Sac(s) => s.update(batch, rng),
        }
    }
}

/// Mean and standard deviation of `episodes` deterministic episodes, run in parallel on their
/// own envs (instance i seeded `seed + i`).
pub fn evaluate(
    policy: &SquashedGaussian,
    env: &str,
    kwargs: &serde_json::Map<String, serde_json::Value>,
    episodes: usize,
    seed: u64,
) -> Result<(f64, f64)> {
    let mut venv = VecEnv::new(env, kwargs, episodes)?;
    venv.reset(Some(seed));
    let (od, ad) = (venv.obs_dim(), venv.action_dim());
    let mut pw = policy.workspace(episodes);
    let mut obs = vec![0.0f32; episodes * od];
    let mut act32 = vec![0.0f32; episodes * ad];
    let mut act = vec![0.0f64; episodes * ad];
    let mut ret = vec![0.0f64; episodes];
    let mut done = vec![false; episodes];
    while done.iter().any(|d| !d) {
        for (o, &x) in obs.iter_mut().zip(venv.obs()) {
            *o = x as f32;
        }
        policy.act_deterministic(&mut pw, &obs, &mut act32);
        for (a, &x) in act.iter_mut().zip(&act32) {
            *a = x as f64;
        }
        venv.step(&act)?;
        for i in 0..episodes {
            if !done[i] {
                ret[i] += venv.rewards()[i];
                done[i] = venv.done(i);
            }
        }
    }
    let mean = ret.iter().sum::<f64>() / episodes as f64;
    let var = ret.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / episodes as f64;
    Ok((mean, var.sqrt()))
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

const CSV_HEADER: &str =
    "step,wall_s,eval_mean,eval_std,q_loss,pi_loss,scale,log_std,mean_q,fps,episodes,train_return,bytes_per_transition";

/// Train from scratch into `out`.
pub fn run(cfg: &TrainConfig, out: &Path, opts: &RunOptions, stop: Arc<AtomicBool>) -> Result<RunSummary> {
    cfg.validate()?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    crate::util::write_atomic(&out.join("config.toml"), cfg.to_toml().as_bytes())?;
    let k = cfg.envs;
    let mut venv = VecEnv::new(&cfg.env, &cfg.env_kwargs, k)?;
    venv.reset(Some(cfg.seed));
    let (od, ad) = (venv.obs_dim(), venv.action_dim());
    let space = venv.action_space().clone();
    let mut init_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed_0001);
    let mut act_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed_0002);
    let mut upd_rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed_0003);
    let mut learner = Learner::new(cfg, od, &space.low, &space.high, &mut init_rng)?;
    let mut buffer = ReplayBuffer::new(cfg.buffer_size, k, od, ad);
    let mut batch = Batch::new(learner.batch_size(), od, ad);
    let mut pw: PolicyWorkspace = learner.policy().workspace(k);

    let mut csv = std::fs::File::create(out.join("metrics.csv"))
        .with_context(|| format!("cannot create {}", out.join("metrics.csv").display()))?;
    writeln!(csv, "{CSV_HEADER}")?;
    let bar = if opts.progress { Some(progress_bar(cfg.steps as u64)) } else { None };
    let t0 = Instant::now();
    let mut obs32 = vec![0.0f32; k * od];
    let mut act32 = vec![0.0f32; k * ad];
    let mut act = vec![0.0f64; k * ad];
    let mut prev_obs = venv.obs().to_vec();
    let mut stats = UpdateStats::default();
    let (mut step, mut episodes, mut dropped) = (0usize, 0usize, 0usize);
    let mut recent_returns: std::collections::VecDeque<f64> = Default::default();
    let (mut last_eval, mut best_eval): (Option<(f64, f64)>, Option<f64>) = (None, None);
    let mut next_eval = cfg.eval_every.max(1);
    let mut next_ckpt = cfg.checkpoint_every.max(1);
    let mut last_fps_t = (Instant::now(), 0usize);
    let mut interrupted = false;
    while step < cfg.steps {
        // Act: uniform random for start_steps, then the stochastic policy.
        if step < cfg.start_steps {
            for i in 0..k * ad {
                let j = i % ad;
                act[i] = act_rng.random_range(space.low[j]..space.high[j]);
            }
        } else {
            for (o, &x) in obs32.iter_mut().zip(&prev_obs) {
                *o = x as f32;
            }
            learner.policy().act_sample(&mut pw, &obs32, &mut act_rng, &mut act32);
            for (a, &x) in act.iter_mut().zip(&act32) {
                *a = x as f64;
            }
        }
        venv.step(&act)?;
        for i in 0..k {
            let unstable = venv.infos()[i].unstable;
            if unstable {
                // The env rolled back and ended the episode: keep this transition out of D.
                dropped += 1;
            } else {
                let o = &prev_obs[i * od..(i + 1) * od];
                buffer
                    .add(
                        i,
                        o,
                        &act[i * ad..(i + 1) * ad],
                        venv.rewards()[i],
                        venv.final_obs_row(i),
                        venv.terminated()[i],
                        venv.done(i),
                    )
                    .with_context(|| format!("step {step}: env {i} produced a transition the buffer refuses"))?;
            }
            if venv.done(i) {
                episodes += 1;
                recent_returns.push_back(venv.final_returns()[i]);
                if recent_returns.len() > 10 {
                    recent_returns.pop_front();
                }
            }
        }
        prev_obs.copy_from_slice(venv.obs());
        step += k;
        // Learn: one gradient step per env step (updates_per_step of them).
        if step >= cfg.update_after && buffer.len() >= learner.batch_size().min(buffer.capacity()) {
            for _ in 0..k * cfg.updates_per_step {
                buffer.sample(&mut upd_rng, learner.batch_size(), &mut batch);
                stats = learner.update(&batch, &mut upd_rng);
            }
        }
        if let Some(b) = &bar {
            b.set_position(step.min(cfg.steps) as u64);
        }
        let stop_now = stop.load(Ordering::SeqCst);
        if step >= next_eval || step >= cfg.steps || stop_now {
            let eval_seed = cfg.seed.wrapping_mul(1_000_003).wrapping_add(step as u64);
            let ev = evaluate(learner.policy(), &cfg.env, &cfg.env_kwargs, cfg.eval_episodes, eval_seed)?;
            last_eval = Some(ev);
            let policy = ExportedPolicy::from_policy(learner.policy(), &cfg.env, &cfg.algo);
            policy.save(&out.join("policy.safetensors"))?;
            if best_eval.is_none_or(|b| ev.0 > b) {
                best_eval = Some(ev.0);
                policy.save(&out.join("best.safetensors"))?;
            }
            let now = Instant::now();
            let fps = (step - last_fps_t.1) as f64 / now.duration_since(last_fps_t.0).as_secs_f64().max(1e-9);
            last_fps_t = (now, step);
            let train_ret = if recent_returns.is_empty() {
                f64::NAN
            } else {
                recent_returns.iter().sum::<f64>() / recent_returns.len() as f64
            };
            writeln!(
                csv,
                "{step},{:.3},{:.4},{:.4},{:.6},{:.6},{:.6},{:.6},{:.4},{:.1},{episodes},{:.4},{:.1}",
                t0.elapsed().as_secs_f64(),
                ev.0,
                ev.1,
                stats.q_loss,
                stats.pi_loss,
                stats.scale,
                stats.mean_log_std,
                stats.mean_q,
                fps,
                train_ret,
                buffer.bytes_per_transition()
            )?;
            csv.flush()?;
            if let Some(b) = &bar {
                b.set_message(format!("eval {:.1} ± {:.1} (best {:.1})", ev.0, ev.1, best_eval.unwrap()));
            }
            while next_eval <= step {
                next_eval += cfg.eval_every.max(1);
            }
            if cfg.stop_at_return.is_some_and(|t| ev.0 >= t) {
                break;
            }
        }
        if step >= next_ckpt {
            write_checkpoint(out, cfg, step, &learner)?;
            while next_ckpt <= step {
                next_ckpt += cfg.checkpoint_every.max(1);
            }
        }
        if stop_now {
            interrupted = true;
            break;
        }
    }
    write_checkpoint(out, cfg, step, &learner)?;
    if let Some(b) = bar {
        b.finish();
    }
    Ok(RunSummary { steps: step, last_eval, best_eval, interrupted, dropped_unstable: dropped })
}

/// The learner's policy and counters (a full resumable checkpoint is written beside it).
fn write_checkpoint(out: &Path, cfg: &TrainConfig, step: usize, learner: &Learner) -> Result<()> {
    let dir = out.join("checkpoint");
    std::fs::create_dir_all(&dir)?;
    ExportedPolicy::from_policy(learner.policy(), &cfg.env, &cfg.algo).save(&dir.join("policy.safetensors"))?;
    crate::util::write_atomic(
        &dir.join("state.json"),
        serde_json::json!({"step": step, "env": cfg.env, "algo": cfg.algo}).to_string().as_bytes(),
    )?;
    Ok(())
}

fn progress_bar(total: u64) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(total);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} steps, {per_sec}, ETA {eta} | {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b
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
