//! `rl bench sim --env ID [--steps N] [--envs K] [--threads T] --json`: env steps per second with
//! uniform random actions: K instances in a [`robots::VecEnv`] (same-step autoreset on termination
//! or truncation) stepped on a rayon pool of T threads of its own. `resets` counts the automatic
//! resets; `rss_bytes_per_env` is the growth of the resident set while building and resetting the
//! K instances, divided by K (null where /proc is not available).

use anyhow::{bail, Context, Result};
use clap::Subcommand;
use rand::Rng;
use serde_json::json;
use std::sync::Arc;

#[derive(Subcommand)]
pub enum BenchCmd {
    /// Simulator throughput.
    Sim {
        #[arg(long)]
        env: String,
        /// Total env steps over all instances.
        #[arg(long, default_value_t = 100_000)]
        steps: usize,
        /// Number of env instances.
        #[arg(long, default_value_t = 1)]
        envs: usize,
        /// Worker threads (default 1).
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Env keyword parameters (a JSON object), e.g. '{"physics": "rapier"}'.
        #[arg(long, default_value = "{}")]
        kwargs: String,
        /// Seed of the resets and the random actions: a long soak can run as pieces with
        /// different seeds, each a fresh random-action stream.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
    /// GFLOP/s of the learner's hot layer (12800x256 by 256x256, forward and backward).
    Nn {
        /// Threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        #[arg(long)]
        json: bool,
    },
    /// Gradient steps per second of an off-policy algorithm, one env step per update included;
    /// for ppo and trpo, policy updates (whole epochs: rollout plus update) per second; for
    /// trust-pcl, updates with their env_steps_per_update env steps per second.
    Update {
        /// The algorithm (default: the configuration's, the embedded default's unless --config
        /// names one).
        #[arg(long, value_enum)]
        algo: Option<rl::algo::Algo>,
        #[arg(long, default_value = "Hopper-v4")]
        env: String,
        /// Timed updates (after 10 warm-up updates).
        #[arg(long, default_value_t = 50)]
        updates: usize,
        /// Timed epochs of an on-policy algorithm, ppo or trpo (after one warm-up epoch).
        #[arg(long, default_value_t = 3)]
        epochs: usize,
        /// A training configuration (TOML over the default) whose hyperparameters to use.
        #[arg(long)]
        config: Option<String>,
        /// Time the updates from the last checkpoint of this `rl train` run (its algorithm, env,
        /// configuration, networks, optimiser states and replay buffer; the run is only read)
        /// instead of from fresh networks on random transitions: what a run costs per step once it
        /// has trained (Adam's moments, dead units) can differ from its first updates.
        #[arg(long, conflicts_with_all = ["config", "algo", "env"])]
        run: Option<String>,
        /// Learner threads, over the configuration's `threads` (0: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// SECTION.KEY=VALUE over the configuration, as `rl train --set` (e.g.
        /// `--set otr.variant=paper`); repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE", conflicts_with = "run")]
        set: Vec<String>,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: BenchCmd) -> Result<()> {
    match cmd {
        BenchCmd::Sim { env, steps, envs, threads, kwargs, seed, json } => {
            let kwargs = rl::util::parse_kwargs(&kwargs).context("--kwargs")?;
            sim(&env, &kwargs, SimRun { steps, envs, threads, seed }, json)
        }
        BenchCmd::Nn { threads, json } => {
            let t = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let v = rl::nn::bench_gflops(t);
            if json {
                outln!("{v}");
            } else {
                outln!("{}", serde_json::to_string_pretty(&v)?);
            }
            Ok(())
        }
        BenchCmd::Update { run: Some(run), updates, threads, json, .. }
            if rl::run::checkpoint::load_config(std::path::Path::new(&run))?.family()
                == rl::algo::Family::PathConsistency =>
        {
            let (_, core) = rl::run::Trainer::checkpointed_path_consistency(std::path::Path::new(&run), threads)?;
            time_path_consistency(core, updates, json)
        }
        BenchCmd::Update { run: Some(run), updates, threads, json, .. } => {
            let (cfg, learner, buf) = rl::run::Trainer::checkpointed_learner(std::path::Path::new(&run), threads)?;
            update(cfg, learner, buf, updates, json)
        }
        BenchCmd::Update { run: None, algo, env, updates, epochs, config, threads, set, json } => {
            let cfg = bench_config(algo, &env, config.as_deref(), threads, &set)?;
            match cfg.algo.family() {
                rl::algo::Family::OnPolicy => update_on_policy(cfg, epochs, json),
                rl::algo::Family::PathConsistency => update_path_consistency(cfg, updates, json),
                rl::algo::Family::OffPolicy => {
                    let (learner, buf) = fresh_learner(&cfg)?;
                    update(cfg, learner, buf, updates, json)
                }
            }
        }
    }
}

/// The configuration a bench runs: `config` (TOML over the default) or the default, with the
/// env and (if given) the algorithm and learner threads of the command line.
fn bench_config(
    algo: Option<rl::algo::Algo>,
    env_id: &str,
    config: Option<&str>,
    threads: Option<usize>,
    settings: &[String],
) -> Result<rl::config::TrainConfig> {
    let cfg = match config {
        Some(p) => rl::config::TrainConfig::from_file(p)?,
        None => rl::config::TrainConfig::default_config(),
    };
    let mut cfg = cfg.with_settings(settings)?;
    cfg.env = env_id.to_string();
    cfg.algo = algo.unwrap_or(cfg.algo);
    cfg.threads = threads.unwrap_or(cfg.threads);
    Ok(cfg)
}

/// Fresh networks of `cfg`'s off-policy algorithm on its env and a buffer of 5000 random
/// transitions.
fn fresh_learner(cfg: &rl::config::TrainConfig) -> Result<(Box<dyn rl::algo::OffPolicy>, rl::data::ReplayBuffer)> {
    use rand::SeedableRng;
    cfg.validate()?;
    let mut env = robots::make_default(&cfg.env)?;
    let space = env.action_space();
    let (od, ad) = (env.obs_dim(), env.action_dim());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let learner = rl::algo::Learner::off_policy(cfg, &cfg.learner_spec(od, &space.low, &space.high, 0), &mut rng)?;
    let mut buf = rl::data::ReplayBuffer::new(100_000, 1, od, ad);
    let (mut obs, _) = env.reset(Some(0));
    for _ in 0..5000 {
        let a = rl::util::uniform_action(&mut rng, &space);
        let s = env.step(&a)?;
        let done = s.terminated || s.truncated;
        buf.add(0, &obs, &a, s.reward, &s.obs, s.terminated, done)?;
        obs = if done { env.reset(None).0 } else { s.obs };
    }
    Ok((learner, buf))
}

/// An update loop as in training: one env step (policy action, stored in the buffer) and one
/// gradient step per iteration.
fn update(
    cfg: rl::config::TrainConfig,
    mut learner: Box<dyn rl::algo::OffPolicy>,
    mut buf: rl::data::ReplayBuffer,
    updates: usize,
    as_json: bool,
) -> Result<()> {
    use rand::SeedableRng;
    let (algo, env_id) = (cfg.algo.name(), cfg.env.as_str());
    let mut env = robots::make(env_id, &cfg.env_kwargs)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let (od, ad) = (env.obs_dim(), env.action_dim());
    let (mut obs, _) = env.reset(Some(0));
    let mut batch = rl::data::Batch::new(learner.batch_size(), od, ad);
    let mut pw = learner.policy().workspace(1);
    let mut o32 = vec![0.0f32; od];
    let mut a32 = vec![0.0f32; ad];
    let mut one = |learner: &mut Box<dyn rl::algo::OffPolicy>,
                   obs: &mut Vec<f64>,
                   env: &mut Box<dyn robots::Env>,
                   rng: &mut rand_chacha::ChaCha8Rng|
     -> Result<()> {
        for (o, &x) in o32.iter_mut().zip(obs.iter()) {
            *o = x as f32;
        }
        learner.explore(&mut pw, &o32, rng, &mut a32);
        let a: Vec<f64> = a32.iter().map(|&x| x as f64).collect();
        let s = env.step(&a)?;
        let done = s.terminated || s.truncated;
        buf.add(0, obs, &a, s.reward, &s.obs, s.terminated, done)?;
        *obs = if done { env.reset(None).0 } else { s.obs };
        buf.sample(rng, learner.batch_size(), &mut batch);
        learner.update(&batch, rng);
        Ok(())
    };
    // The update runs on a pool worker, as in `rl train`: the B*N-row passes split across the pool
    // with this thread taking one half, not waiting for two woken workers.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(cfg.learner_threads()).build()?;
    let secs = pool.install(|| -> Result<f64> {
        for _ in 0..10 {
            one(&mut learner, &mut obs, &mut env, &mut rng)?;
        }
        let t0 = std::time::Instant::now();
        for _ in 0..updates {
            one(&mut learner, &mut obs, &mut env, &mut rng)?;
        }
        Ok(t0.elapsed().as_secs_f64())
    })?;
    let ups = updates as f64 / secs;
    let variant = cfg.algo.section(&cfg).variant();
    if as_json {
        let (threads, buffered) = (cfg.learner_threads(), buf.len());
        outln!(
            "{}",
            json!({"algo": algo, "env": env_id, "updates_per_s": ups, "env_steps_per_s": ups, "updates": updates,
                   "seconds": secs, "threads": threads, "buffer_transitions": buffered,
                   // `otr_variant` is the field's name since issue 14 (scripts read it); `variant`
                   // is any algorithm's preset.
                   "variant": variant, "otr_variant": variant})
        );
    } else {
        let variant = variant.map(|v| format!(" (variant {v})")).unwrap_or_default();
        outln!("{algo}{variant} on {env_id}: {ups:.1} updates/s (one env step each)");
    }
    Ok(())
}

/// Updates of a path-consistency algorithm (trust-pcl) as in `rl train`: the configuration's
/// envs and hyperparameters, `env_steps_per_update` policy steps stored in the replay buffer and
/// one update on sampled windows, timed after the buffer holds `learning_starts` transitions and
/// 10 warm-up updates.
fn update_path_consistency(cfg: rl::config::TrainConfig, updates: usize, as_json: bool) -> Result<()> {
    time_path_consistency(rl::run::PathConsistencyCollector::new(&cfg)?, updates, as_json)
}

/// Time `updates` updates of `core` (each with its env steps) after filling its buffer to
/// `learning_starts` and 10 warm-up updates.
fn time_path_consistency(mut core: rl::run::PathConsistencyCollector, updates: usize, as_json: bool) -> Result<()> {
    use rl::run::Collect;
    if updates == 0 {
        bail!("--updates must be positive");
    }
    let cfg = core.config().clone();
    let w = cfg.algo.section(&cfg).windows().expect("a path-consistency algorithm has window settings");
    let stop = std::sync::atomic::AtomicBool::new(false);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(cfg.learner_threads()).build()?;
    let secs = pool.install(|| -> Result<f64> {
        let run_to = |core: &mut rl::run::PathConsistencyCollector, step: usize| -> Result<()> {
            while core.tally().step < step {
                core.advance(&stop, &mut |_| {})?;
            }
            Ok(())
        };
        while core.buffer.len() < w.learning_starts {
            let next = core.tally().step + 1;
            run_to(&mut core, next)?;
        }
        let warm = core.tally().step + 10 * w.env_steps_per_update;
        run_to(&mut core, warm)?;
        let t0 = std::time::Instant::now();
        run_to(&mut core, warm + updates * w.env_steps_per_update)?;
        Ok(t0.elapsed().as_secs_f64())
    })?;
    let ups = updates as f64 / secs;
    let sps = ups * w.env_steps_per_update as f64;
    let (algo, env_id) = (cfg.algo, cfg.env.as_str());
    if as_json {
        outln!(
            "{}",
            json!({"algo": algo, "env": env_id, "updates_per_s": ups, "env_steps_per_s": sps, "updates": updates,
                   "seconds": secs, "threads": cfg.learner_threads(), "batch_windows": w.batch_size, "rollout": w.rollout,
                   "env_steps_per_update": w.env_steps_per_update, "buffer_transitions": core.buffer.len()})
        );
    } else {
        outln!(
            "{algo} on {env_id}: {ups:.1} updates/s of {} windows x {} steps, {sps:.0} env steps/s ({} env steps per update)",
            w.batch_size, w.rollout, w.env_steps_per_update
        );
    }
    Ok(())
}

/// Whole epochs of an on-policy algorithm as in `rl train` (the configuration's envs, seed and
/// hyperparameters: steps_per_epoch env steps from the policy, then the policy update and the
/// value iterations), timed after one warm-up epoch. `updates_per_s` is epochs (policy updates)
/// per second; `env_steps_per_s` is epochs times steps_per_epoch per second.
fn update_on_policy(cfg: rl::config::TrainConfig, epochs: usize, as_json: bool) -> Result<()> {
    if epochs == 0 {
        bail!("--epochs must be positive");
    }
    let (algo, env_id) = (cfg.algo, cfg.env.as_str());
    let mut core = rl::run::OnPolicyCollector::new(&cfg)?;
    let per_epoch = core.steps_per_epoch();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(cfg.learner_threads()).build()?;
    let secs = pool.install(|| -> Result<f64> {
        core.epoch(&stop, &mut |_| {})?;
        let t0 = std::time::Instant::now();
        for _ in 0..epochs {
            core.epoch(&stop, &mut |_| {})?;
        }
        Ok(t0.elapsed().as_secs_f64())
    })?;
    let ups = epochs as f64 / secs;
    let sps = (epochs * per_epoch) as f64 / secs;
    if as_json {
        outln!(
            "{}",
            json!({"algo": algo, "env": env_id, "updates_per_s": ups, "env_steps_per_s": sps, "epochs": epochs, "steps_per_epoch": per_epoch, "seconds": secs})
        );
    } else {
        outln!("{algo} on {env_id}: {ups:.3} epochs/s of {per_epoch} env steps, {sps:.0} env steps/s");
    }
    Ok(())
}

/// The size and seed of one `rl bench sim` run.
struct SimRun {
    steps: usize,
    envs: usize,
    threads: usize,
    seed: u64,
}

fn sim(id: &str, kwargs: &serde_json::Map<String, serde_json::Value>, run: SimRun, as_json: bool) -> Result<()> {
    let SimRun { steps, envs: k, threads, seed } = run;
    if k == 0 || threads == 0 || steps == 0 {
        bail!("--steps, --envs and --threads must be positive");
    }
    let pool = Arc::new(rayon::ThreadPoolBuilder::new().num_threads(threads).build()?);
    let rss0 = rss_bytes();
    let mut venv = robots::VecEnv::builder(id).kwargs(kwargs.clone()).num_envs(k).pool(pool.clone()).build()?;
    venv.reset(Some(seed));
    let rss_per_env = rss0.zip(rss_bytes()).map(|(a, b)| b.saturating_sub(a) as f64 / k as f64);
    let space = venv.action_space().clone();
    let mut rng = rl::util::rng(seed.wrapping_add(1000));
    let mut actions = vec![0.0; k * space.dim()];
    let per = steps.div_ceil(k);
    // The loop runs on one of the pool's threads, as a learner's would: that thread takes a
    // share of every step, and the others are still spinning when the next step comes (from
    // outside, each step would wait for sleeping workers to be woken and then wake this thread).
    let mut unstable = 0usize;
    let secs = pool.install(|| -> Result<f64> {
        let t0 = std::time::Instant::now();
        for _ in 0..per {
            for a in actions.chunks_mut(space.dim()) {
                uniform_action_into(&mut rng, &space, a);
            }
            venv.step(&actions)?;
            unstable += venv.infos().iter().filter(|i| i.unstable).count();
        }
        Ok(t0.elapsed().as_secs_f64())
    })?;
    let resets = venv.episodes();
    let total = per * k;
    let sps = total as f64 / secs;
    if as_json {
        outln!(
            "{}",
            json!({"env": id, "kwargs": kwargs, "env_steps_per_s": sps, "steps": total, "envs": k, "threads": threads, "seed": seed, "seconds": secs, "resets": resets, "rss_bytes_per_env": rss_per_env, "unstable": unstable})
        );
    } else {
        let rss = rss_per_env.map_or(String::new(), |b| format!(", {:.0} KiB RSS per env", b / 1024.0));
        outln!("{id}: {total} env steps on {k} envs, {threads} threads: {secs:.3} s, {sps:.0} env steps/s ({resets} resets, {unstable} unstable{rss})");
    }
    Ok(())
}

/// `rl::util::uniform_action` into a buffer: uniform in the space, U(-1, 1) where unbounded.
fn uniform_action_into(rng: &mut impl Rng, space: &robots::BoxSpace, out: &mut [f64]) {
    for ((o, &lo), &hi) in out.iter_mut().zip(&space.low).zip(&space.high) {
        *o = if lo.is_finite() && hi.is_finite() && hi > lo {
            rng.random_range(lo..hi)
        } else {
            rng.random_range(-1.0..1.0)
        };
    }
}

/// Resident set size of this process (Linux: VmRSS of /proc/self/status), if known.
fn rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}
