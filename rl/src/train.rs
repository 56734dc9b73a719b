//! The training workflow of `rl train`: vectorised envs, the replay buffer, the learner's
//! gradient steps, periodic deterministic evaluation on separate envs, `metrics.csv`, the policy
//! export (`policy.safetensors`, `best.safetensors`), checkpoints and Ctrl-C handling.

use crate::algo::{ddpg::Ddpg, otr::Otr, sac::Sac, td3::Td3, UpdateStats};
use crate::buffer::{Batch, ReplayBuffer};
use crate::checkpoint::{Checkpointed, TensorStore};
use crate::config::TrainConfig;
use crate::export::ExportedPolicy;
use crate::policy::{PolicyWorkspace, SquashedGaussian};
use anyhow::{Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robots::VecEnv;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Threads of the learner's pool: `threads` from the config, 0 meaning all cores.
pub fn learner_threads(cfg: &TrainConfig) -> usize {
    if cfg.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        cfg.threads
    }
}

/// The algorithm being trained.
pub enum Learner {
    Otr(Box<Otr>),
    Sac(Box<Sac>),
    Td3(Box<Td3>),
    Ddpg(Box<Ddpg>),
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
            "sac" => {
                let mut s = Sac::new(cfg.sac.clone(), obs_dim, low, high, rng);
                s.set_threads(threads);
                Learner::Sac(Box::new(s))
            }
            "td3" => Learner::Td3(Box::new(Td3::new(cfg.td3.clone(), obs_dim, low, high, rng))),
            "ddpg" => Learner::Ddpg(Box::new(Ddpg::new(cfg.ddpg.clone(), obs_dim, low, high, rng))),
            other => anyhow::bail!("{other} is not an off-policy algorithm"),
        })
    }
    /// The learner a run of `cfg` starts from: the networks initialised from the run's seed.
    fn for_run(cfg: &TrainConfig, obs_dim: usize, low: &[f64], high: &[f64]) -> Result<Self> {
        Learner::new(
            cfg,
            obs_dim,
            low,
            high,
            &mut ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::INIT),
        )
    }

    /// The policy that is evaluated and exported (its deterministic action is the squashed mean).
    pub fn policy(&self) -> &SquashedGaussian {
        match self {
            Learner::Otr(o) => &o.policy,
            Learner::Sac(s) => &s.policy,
            Learner::Td3(t) => &t.actor,
            Learner::Ddpg(d) => &d.actor,
        }
    }
    pub fn batch_size(&self) -> usize {
        match self {
            Learner::Otr(o) => o.cfg.batch_size,
            Learner::Sac(s) => s.cfg.batch_size,
            Learner::Td3(t) => t.cfg.batch_size,
            Learner::Ddpg(d) => d.cfg.batch_size,
        }
    }
    /// Actions that explore: a sample of the stochastic policy (otr, sac) or the deterministic
    /// action plus Gaussian noise, clipped (td3, ddpg).
    pub fn explore(&self, pw: &mut PolicyWorkspace, obs: &[f32], rng: &mut impl Rng, out: &mut [f32]) {
        match self {
            Learner::Otr(o) => o.policy.act_sample(pw, obs, rng, out),
            Learner::Sac(s) => s.policy.act_sample(pw, obs, rng, out),
            Learner::Td3(t) => t.explore(pw, obs, rng, out),
            Learner::Ddpg(d) => d.explore(pw, obs, rng, out),
        }
    }
    pub fn update(&mut self, batch: &Batch, rng: &mut impl Rng) -> UpdateStats {
        match self {
            Learner::Otr(o) => o.update(batch, rng),
            Learner::Sac(s) => s.update(batch, rng),
            Learner::Td3(t) => t.update(batch, rng),
            Learner::Ddpg(d) => d.update(batch, rng),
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

pub use crate::rundir::CSV_HEADER;

/// Format tag of `checkpoint/state.json`.
pub const CHECKPOINT_FORMAT: &str = "rl-checkpoint/1";

/// Counters, generators and env episodes of a run between two steps: `checkpoint/state.json`.
/// With `learner.safetensors` (networks, Adam moments, algorithm scalars) and `buffer.bin` (the
/// replay buffer) beside it, a run continues from it exactly as if never stopped.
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
    pub last_eval: Option<(f64, f64)>,
    pub best_eval: Option<f64>,
    pub next_eval: usize,
    pub next_ckpt: usize,
    /// Wall seconds spent before this checkpoint (metrics.csv's clock continues from it).
    pub wall_s: f64,
    /// The last update's statistics: q_loss, pi_loss, scale, mean_log_std, mean_q (null: NaN,
    /// e.g. td3's actor loss between delayed updates).
    pub stats: Vec<Option<f32>>,
    pub act_rng: robots::RngState,
    pub upd_rng: robots::RngState,
    pub venv: robots::VecEnvState,
}

impl Checkpointed for Learner {
    fn save(&self, prefix: &str, store: &mut TensorStore) {
        match self {
            Learner::Otr(o) => o.save(prefix, store),
            Learner::Sac(s) => s.save(prefix, store),
            Learner::Td3(t) => t.save(prefix, store),
            Learner::Ddpg(d) => d.save(prefix, store),
        }
    }

    fn load(&mut self, prefix: &str, store: &TensorStore) -> Result<()> {
        match self {
            Learner::Otr(o) => o.load(prefix, store),
            Learner::Sac(s) => s.load(prefix, store),
            Learner::Td3(t) => t.load(prefix, store),
            Learner::Ddpg(d) => d.load(prefix, store),
        }
    }
}

/// Networks, targets and optimiser states from `dir/learner.safetensors` into `learner`.
fn load_learner(dir: &Path, learner: &mut Learner) -> Result<()> {
    let lpath = dir.join("learner.safetensors");
    let store =
        TensorStore::from_bytes(&std::fs::read(&lpath).with_context(|| format!("cannot read {}", lpath.display()))?)
            .with_context(|| lpath.display().to_string())?;
    learner.load("", &store).with_context(|| lpath.display().to_string())
}

/// The replay buffer of `dir/buffer.bin`.
fn load_buffer(dir: &Path) -> Result<ReplayBuffer> {
    let bpath = dir.join("buffer.bin");
    let bytes = std::fs::read(&bpath).with_context(|| format!("cannot read {}", bpath.display()))?;
    ReplayBuffer::from_bytes(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", bpath.display()))
}

/// A training run in progress: everything `rl train` holds between steps.
pub struct Trainer {
    cfg: TrainConfig,
    out: PathBuf,
    venv: VecEnv,
    learner: Learner,
    buffer: ReplayBuffer,
    batch: Batch,
    pw: PolicyWorkspace,
    act_rng: ChaCha8Rng,
    upd_rng: ChaCha8Rng,
    step: usize,
    episodes: usize,
    dropped: usize,
    recent_returns: std::collections::VecDeque<f64>,
    last_eval: Option<(f64, f64)>,
    best_eval: Option<f64>,
    next_eval: usize,
    next_ckpt: usize,
    stats: UpdateStats,
    wall_before: f64,
}

impl Trainer {
    /// A fresh run of `cfg` into `out` (creates it; writes `config.toml` and the metrics header).
    pub fn new(cfg: &TrainConfig, out: &Path) -> Result<Trainer> {
        cfg.validate()?;
        crate::rundir::create(out, cfg)?;
        Trainer::build(cfg, out)
    }

    /// The objects of a run of `cfg`, at step 0.
    fn build(cfg: &TrainConfig, out: &Path) -> Result<Trainer> {
        let k = cfg.envs;
        let mut venv = VecEnv::new(&cfg.env, &cfg.env_kwargs, k)?;
        venv.reset(Some(cfg.seed));
        let (od, ad) = (venv.obs_dim(), venv.action_dim());
        let space = venv.action_space().clone();
        let learner = Learner::for_run(cfg, od, &space.low, &space.high)?;
        let batch = Batch::new(learner.batch_size(), od, ad);
        let pw = learner.policy().workspace(k);
        Ok(Trainer {
            out: out.to_path_buf(),
            venv,
            buffer: ReplayBuffer::new(cfg.buffer_size, k, od, ad),
            batch,
            pw,
            learner,
            act_rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::ACT),
            upd_rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ crate::util::seed_streams::UPDATE),
            step: 0,
            episodes: 0,
            dropped: 0,
            recent_returns: Default::default(),
            last_eval: None,
            best_eval: None,
            next_eval: cfg.eval_every.max(1),
            next_ckpt: cfg.checkpoint_every.max(1),
            stats: UpdateStats::default(),
            wall_before: 0.0,
            cfg: cfg.clone(),
        })
    }

    /// Continue the run in `out` from its checkpoint (`out/checkpoint/`, or `checkpoint.old/` if a
    /// crash came between the two renames of a checkpoint write), with its own `config.toml`;
    /// `steps` extends (or shortens) the total. metrics.csv keeps its rows up to the checkpoint.
    pub fn resume(out: &Path, steps: Option<usize>) -> Result<Trainer> {
        let mut cfg = crate::rundir::load_config(out, steps)?;
        let dir = crate::rundir::find_checkpoint(out)?;
        let state_path = dir.join("state.json");
        let text = std::fs::read_to_string(&state_path)?;
        let st: RunState =
            serde_json::from_str(&text).with_context(|| format!("{}: not a checkpoint", state_path.display()))?;
        crate::rundir::follow_checkpoint_seed(&mut cfg, st.seed, &state_path);
        if st.format != CHECKPOINT_FORMAT {
            anyhow::bail!("{}: format {:?}, this rl reads {CHECKPOINT_FORMAT:?}", state_path.display(), st.format);
        }
        if st.env != cfg.env || st.algo != cfg.algo {
            anyhow::bail!(
                "{}: checkpoint of {} on {}, config.toml says {} on {}",
                state_path.display(),
                st.algo,
                st.env,
                cfg.algo,
                cfg.env
            );
        }
        let mut t = Trainer::build(&cfg, out)?;
        load_learner(&dir, &mut t.learner)?;
        t.buffer = load_buffer(&dir)?;
        t.venv.restore(&st.venv).with_context(|| state_path.display().to_string())?;
        let rng = |r: &robots::RngState| r.to_rng().map_err(|e| anyhow::anyhow!("{}: {e}", state_path.display()));
        t.act_rng = rng(&st.act_rng)?;
        t.upd_rng = rng(&st.upd_rng)?;
        t.step = st.step;
        t.episodes = st.episodes;
        t.dropped = st.dropped_unstable;
        t.recent_returns = st.recent_returns.iter().copied().collect();
        t.last_eval = st.last_eval;
        t.best_eval = st.best_eval;
        t.next_eval = st.next_eval;
        t.next_ckpt = st.next_ckpt;
        t.wall_before = st.wall_s;
        t.stats = crate::rundir::stats_from_state(&st.stats);
        crate::rundir::truncate_metrics(out, st.step)?;
        Ok(t)
    }

    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// The learner and replay buffer of the last checkpoint in `out`, with the run's configuration,
    /// for `rl bench update --run`: reads the run and changes nothing in it.
    /// `threads` replaces the run's learner threads.
    pub fn checkpointed_learner(out: &Path, threads: Option<usize>) -> Result<(TrainConfig, Learner, ReplayBuffer)> {
        let mut cfg = crate::rundir::load_config(out, None)?;
        cfg.threads = threads.unwrap_or(cfg.threads);
        if crate::config::is_on_policy(&cfg.algo) {
            anyhow::bail!(
                "{}: a {} run; only off-policy runs have a learner and replay buffer to time",
                out.display(),
                cfg.algo
            );
        }
        let dir = crate::rundir::find_checkpoint(out)?;
        let env = robots::make(&cfg.env, &cfg.env_kwargs)?;
        let space = env.action_space();
        let mut learner = Learner::for_run(&cfg, env.obs_dim(), &space.low, &space.high)?;
        load_learner(&dir, &mut learner)?;
        let buffer = load_buffer(&dir)?;
        Ok((cfg, learner, buffer))
    }

    pub fn step(&self) -> usize {
        self.step
    }

    /// Run until `cfg.steps` (or `stop_at_return`, or `stop`), on a rayon pool of the learner's
    /// threads (the B*N-row passes split across it with this thread taking a share).
    pub fn run(&mut self, opts: &RunOptions, stop: Arc<AtomicBool>) -> Result<RunSummary> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(learner_threads(&self.cfg)).build()?;
        pool.install(|| self.run_loop(opts, stop))
    }

    fn run_loop(&mut self, opts: &RunOptions, stop: Arc<AtomicBool>) -> Result<RunSummary> {
        let cfg = self.cfg.clone();
        let (k, od, ad) = (cfg.envs, self.venv.obs_dim(), self.venv.action_dim());
        let space = self.venv.action_space().clone();
        let mut log = crate::rundir::RunLog::open(&self.out, cfg.steps, self.step, self.wall_before, opts.progress)?;
        let mut obs32 = vec![0.0f32; k * od];
        let mut act32 = vec![0.0f32; k * ad];
        let mut act = vec![0.0f64; k * ad];
        let mut prev_obs = self.venv.obs().to_vec();
        let mut interrupted = false;
        while self.step < cfg.steps {
            // Act: uniform random for start_steps, then the exploring policy.
            if self.step < cfg.start_steps {
                for i in 0..k * ad {
                    let j = i % ad;
                    act[i] = self.act_rng.random_range(space.low[j]..space.high[j]);
                }
            } else {
                for (o, &x) in obs32.iter_mut().zip(&prev_obs) {
                    *o = x as f32;
                }
                self.learner.explore(&mut self.pw, &obs32, &mut self.act_rng, &mut act32);
                for (a, &x) in act.iter_mut().zip(&act32) {
                    *a = x as f64;
                }
            }
            self.venv.step(&act)?;
            for i in 0..k {
                if self.venv.infos()[i].unstable {
                    // The env rolled back and ended the episode: keep this transition out of D.
                    self.dropped += 1;
                } else {
                    let o = &prev_obs[i * od..(i + 1) * od];
                    self.buffer
                        .add(
                            i,
                            o,
                            &act[i * ad..(i + 1) * ad],
                            self.venv.rewards()[i],
                            self.venv.final_obs_row(i),
                            self.venv.terminated()[i],
                            self.venv.done(i),
                        )
                        .with_context(|| {
                            format!("step {}: env {i} produced a transition the buffer refuses", self.step)
                        })?;
                }
                if self.venv.done(i) {
                    self.episodes += 1;
                    self.recent_returns.push_back(self.venv.final_returns()[i]);
                    if self.recent_returns.len() > 10 {
                        self.recent_returns.pop_front();
                    }
                }
            }
            prev_obs.copy_from_slice(self.venv.obs());
            self.step += k;
            // Learn: updates_per_step gradient steps per env step, taken after every
            // update_every-th loop iteration for the iterations since the last.
            let bs = self.learner.batch_size();
            let due = (self.step / k) % cfg.update_every == 0;
            if due && self.step >= cfg.update_after && self.buffer.len() >= bs.min(self.buffer.capacity()) {
                for _ in 0..k * cfg.updates_per_step * cfg.update_every {
                    self.buffer.sample(&mut self.upd_rng, bs, &mut self.batch);
                    self.stats = self.learner.update(&self.batch, &mut self.upd_rng);
                }
            }
            log.set_position(self.step);
            let stop_now = stop.load(Ordering::SeqCst);
            let step = self.step;
            if step >= self.next_eval || step >= cfg.steps || stop_now {
                let eval_seed = crate::rundir::eval_seed(cfg.seed, step);
                let ev = evaluate(self.learner.policy(), &cfg.env, &cfg.env_kwargs, cfg.eval_episodes, eval_seed)?;
                self.last_eval = Some(ev);
                crate::rundir::save_policies(
                    &self.out,
                    &ExportedPolicy::from_policy(self.learner.policy(), &cfg.env, &cfg.algo),
                    ev.0,
                    &mut self.best_eval,
                )?;
                let (wall_s, fps) = log.clocks(step);
                let row = crate::rundir::MetricsRow {
                    step,
                    wall_s,
                    eval: ev,
                    stats: self.stats,
                    fps,
                    episodes: self.episodes,
                    train_return: crate::rundir::mean_or_nan(self.recent_returns.iter()),
                    bytes_per_transition: self.buffer.bytes_per_transition(),
                    unstable: self.dropped,
                };
                log.write(&row, self.best_eval)?;
                crate::rundir::advance_past(&mut self.next_eval, step, cfg.eval_every);
                if cfg.stop_at_return.is_some_and(|t| ev.0 >= t) {
                    break;
                }
            }
            if step >= self.next_ckpt {
                crate::rundir::advance_past(&mut self.next_ckpt, step, cfg.checkpoint_every);
                self.write_checkpoint(log.wall_s())?;
            }
            if stop_now {
                interrupted = true;
                break;
            }
        }
        self.write_checkpoint(log.wall_s())?;
        self.wall_before = log.finish();
        Ok(RunSummary {
            steps: self.step,
            last_eval: self.last_eval,
            best_eval: self.best_eval,
            interrupted,
            dropped_unstable: self.dropped,
        })
    }

    /// Write `out/checkpoint/` (see [`crate::rundir::write_checkpoint`]): the exported policy,
    /// learner.safetensors, buffer.bin and state.json.
    fn write_checkpoint(&self, wall_s: f64) -> Result<()> {
        crate::rundir::write_checkpoint(&self.out, |dir| {
            let cfg = &self.cfg;
            ExportedPolicy::from_policy(self.learner.policy(), &cfg.env, &cfg.algo)
                .save(&dir.join("policy.safetensors"))?;
            let mut store = TensorStore::default();
            self.learner.save("", &mut store);
            crate::util::write_atomic(&dir.join("learner.safetensors"), &store.to_bytes()?)?;
            crate::util::write_atomic(&dir.join("buffer.bin"), &self.buffer.to_bytes())?;
            let state = RunState {
                format: CHECKPOINT_FORMAT.into(),
                seed: Some(cfg.seed),
                env: cfg.env.clone(),
                algo: cfg.algo.clone(),
                step: self.step,
                episodes: self.episodes,
                dropped_unstable: self.dropped,
                recent_returns: self.recent_returns.iter().copied().collect(),
                last_eval: self.last_eval,
                best_eval: self.best_eval,
                next_eval: self.next_eval,
                next_ckpt: self.next_ckpt,
                wall_s,
                stats: crate::rundir::stats_to_state(&self.stats),
                act_rng: robots::RngState::of(&self.act_rng),
                upd_rng: robots::RngState::of(&self.upd_rng),
                venv: self.venv.snapshot(),
            };
            crate::util::write_atomic(&dir.join("state.json"), serde_json::to_string(&state)?.as_bytes())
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
