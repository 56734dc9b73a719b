//! The `rl` command line: `envs`, `describe`, `replay`, `train`, `eval`, `plot`, `report`, `render`,
//! `sweep`, `bench`; with no subcommand, the main job: `train` with the embedded default
//! configuration (otr on Hopper-v4). Subcommands with more than a screen of their own live in
//! `bench`, `describe`, `render`, `replay_trace` and `sweep`.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use std::io::Write;

/// `print!` / `println!` for the program's output on stdout: a reader that went away (`rl envs |
/// head -1`) ends the program quietly with success, as Unix tools do, instead of a panic; any
/// other write error is reported and exits non-zero.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = write!(std::io::stdout(), $($t)*) {
            crate::cli::stdout_failed(e)
        }
    }};
}
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($t)*) {
            crate::cli::stdout_failed(e)
        }
    }};
}

/// What `out!`/`outln!` do when stdout refuses a write.
fn stdout_failed(e: std::io::Error) -> ! {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        std::process::exit(0);
    }
    eprintln!("rl: cannot write to stdout: {e}");
    std::process::exit(1)
}

mod bench;
mod describe;
mod render;
mod replay_trace;
mod sweep;

#[derive(Parser)]
#[command(
    name = "rl",
    version,
    about = "MuJoCo locomotion tasks in pure Rust: simulate, train (otr and its baselines), evaluate, plot, benchmark"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// List the env ids with their observation and action dimensions.
    Envs {
        #[arg(long)]
        json: bool,
    },
    /// Describe an env's model: timestep, frame skip, bodies, joints, actuators (MuJoCo's names).
    Describe {
        #[arg(long)]
        env: String,
        /// Keyword parameters as a JSON object, e.g. '{"frame_skip":5}'.
        #[arg(long, default_value = "{}")]
        kwargs: String,
        #[arg(long)]
        json: bool,
    },
    /// Replay a MuJoCo trace (mujoco-trace/1) through our env.
    Replay(replay_trace::ReplayArgs),
    /// Train a policy (the paper's `otr`, or a baseline: sac, td3, ddpg, ppo, trpo); writes DIR/metrics.csv, DIR/policy.safetensors, DIR/best.safetensors.
    Train(TrainArgs),
    /// Evaluate a run's policy or any policy file in the export format.
    Eval(EvalArgs),
    /// Learning curves of runs: a panel per env, a curve per algorithm (mean over seeds, 95% CI).
    Plot {
        /// Run directories (each with metrics.csv and config.toml).
        #[arg(required = true, num_args = 1..)]
        runs: Vec<std::path::PathBuf>,
        /// FILE.svg or FILE.png.
        #[arg(long)]
        out: std::path::PathBuf,
        #[arg(long, value_enum, default_value = "steps")]
        x: rl::plot::XAxis,
        /// A metrics.csv column.
        #[arg(long, default_value = "eval_mean")]
        metric: String,
        /// One curve per run instead of the mean over seeds (e.g. to see each seed's log-std).
        #[arg(long)]
        each: bool,
    },
    /// Run a plan's training runs (envs x algos x seeds): `rl sweep PLAN.toml --backend local`, or
    /// `rl sweep status PLAN.toml`.
    Sweep(sweep::SweepArgs),
    /// Draw a policy's episodes headless into an animated GIF (and PNG frames).
    Render(render::RenderArgs),
    /// One page of the runs under a directory: curves, evaluation tables, configurations (DIR/index.html, DIR/report.md).
    Report {
        /// A directory holding run directories (each with metrics.csv and config.toml), at any depth.
        root: std::path::PathBuf,
        /// The report's directory.
        #[arg(long)]
        out: std::path::PathBuf,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: bench::BenchCmd,
    },
}

pub fn main() {
    let cli = Cli::parse();
    let result = match cli.cmd {
        None => train(TrainArgs {
            env: None,
            algo: None,
            steps: None,
            seed: None,
            out: None,
            config: None,
            envs: None,
            start_steps: None,
            update_after: None,
            eval_every: None,
            print_config: false,
            quiet: false,
            resume: None,
            branch: None,
            set: Vec::new(),
        }),
        Some(Cmd::Envs { json }) => envs(json),
        Some(Cmd::Describe { env, kwargs, json }) => describe::run(&env, &kwargs, json),
        Some(Cmd::Replay(a)) => replay_trace::run(a),
        Some(Cmd::Bench { what }) => bench::run(what),
        Some(Cmd::Train(a)) => train(a),
        Some(Cmd::Eval(a)) => eval(a),
        Some(Cmd::Plot { runs, out, x, metric, each }) => plot(&runs, &out, x, &metric, each),
        Some(Cmd::Report { root, out }) => report(&root, &out),
        Some(Cmd::Render(a)) => render::run(a),
        Some(Cmd::Sweep(a)) => sweep::run(a),
    };
    if let Err(e) = result {
        // A reader of stdout that went away is the reader's choice, not an error of ours.
        let broken_pipe = e
            .chain()
            .any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe));
        if broken_pipe {
            std::process::exit(0);
        }
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

#[derive(clap::Args)]
#[command(after_long_help = rl::config::hyperparameter_help())]
struct TrainArgs {
    /// Env id (default from the configuration: Hopper-v4).
    #[arg(long)]
    env: Option<String>,
    /// The algorithm (default from the configuration: otr).
    #[arg(long, value_enum)]
    algo: Option<rl::algo::Algo>,
    /// Total env steps.
    #[arg(long)]
    steps: Option<usize>,
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory (default runs/<date>-<algo>-<env>/).
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    /// A TOML file laid over the embedded default configuration (same keys as `rl train --print-config`).
    #[arg(long)]
    config: Option<String>,
    /// Vectorised env instances.
    #[arg(long)]
    envs: Option<usize>,
    /// Uniform random actions for this many initial env steps.
    #[arg(long)]
    start_steps: Option<usize>,
    /// No gradient step before this many env steps.
    #[arg(long)]
    update_after: Option<usize>,
    /// Evaluate every this many env steps.
    #[arg(long)]
    eval_every: Option<usize>,
    /// Print the effective configuration (TOML) and exit.
    #[arg(long)]
    print_config: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Set one hyperparameter, SECTION.KEY=VALUE (e.g. `td3.policy_delay=3`, `otr.advantage_q=q1`,
    /// `eval_every=5000`); repeatable, applied after --config and before the other flags.
    #[arg(long, value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Continue the run in this directory from its last checkpoint (with its own config.toml;
    /// only --steps, to change the total, and --quiet may be given with it).
    #[arg(long, value_name = "DIR")]
    resume: Option<std::path::PathBuf>,
    /// Start a new run (--out) from another run's checkpoint: a run directory (its latest) or a
    /// kept one, RUN/checkpoints/STEP (`checkpoint_keep_every`), with --set keys changed and
    /// --steps as its total; its env, algorithm, seed and envs stay the source's.
    #[arg(long, value_name = "DIR")]
    branch: Option<std::path::PathBuf>,
}

#[derive(clap::Args)]
struct EvalArgs {
    /// A run directory (uses DIR/policy.safetensors and DIR/config.toml).
    #[arg(long)]
    run: Option<std::path::PathBuf>,
    /// A policy file in the export format.
    #[arg(long)]
    policy: Option<std::path::PathBuf>,
    #[arg(long)]
    env: Option<String>,
    /// The env's keyword parameters as a JSON object (e.g. '{"use_contact_forces": true}'); with
    /// --run, laid over the run's own `[env_kwargs]` key by key.
    #[arg(long)]
    kwargs: Option<String>,
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long)]
    json: bool,
}

fn train_config(a: &TrainArgs) -> Result<rl::config::TrainConfig> {
    let mut cfg = match &a.config {
        Some(p) => rl::config::TrainConfig::from_file(p)?,
        None => rl::config::TrainConfig::default_config(),
    };
    if !a.set.is_empty() {
        cfg = cfg.with_settings(&a.set)?;
    }
    if let Some(v) = &a.env {
        cfg.env = v.clone();
    }
    if let Some(v) = a.algo {
        cfg.algo = v;
    }
    if let Some(v) = a.steps {
        cfg.steps = v;
    }
    if let Some(v) = a.seed {
        cfg.seed = v;
    }
    if let Some(v) = a.envs {
        cfg.envs = v;
    }
    if let Some(v) = a.start_steps {
        cfg.start_steps = v;
    }
    if let Some(v) = a.update_after {
        cfg.update_after = v;
    }
    if let Some(v) = a.eval_every {
        cfg.eval_every = v;
    }
    cfg.validate()?;
    robots::make(&cfg.env, &cfg.env_kwargs)?;
    Ok(cfg)
}

impl TrainArgs {
    /// Refuse the first flag that describes a new run, other than `allowed`, given beside `mode`
    /// (`--resume` or `--branch`, which take the run's description from a run directory).
    fn refuse_beside(&self, mode: &str, allowed: &[&str], why: &str) -> Result<()> {
        let given = [
            ("--resume", self.resume.is_some()),
            ("--branch", self.branch.is_some()),
            ("--env", self.env.is_some()),
            ("--algo", self.algo.is_some()),
            ("--seed", self.seed.is_some()),
            ("--out", self.out.is_some()),
            ("--config", self.config.is_some()),
            ("--envs", self.envs.is_some()),
            ("--start-steps", self.start_steps.is_some()),
            ("--update-after", self.update_after.is_some()),
            ("--eval-every", self.eval_every.is_some()),
            ("--print-config", self.print_config),
            ("--set", !self.set.is_empty()),
        ];
        match given.iter().find(|(flag, on)| *on && *flag != mode && !allowed.contains(flag)) {
            Some((flag, _)) => anyhow::bail!("{flag} cannot be combined with {mode}: {why}"),
            None => Ok(()),
        }
    }
}

/// Stop the run (as Ctrl-C does: it checkpoints first) once the process that started it is gone:
/// a run of a sweep that was killed does not train on beside the sweep that resumes it.
fn stop_when_orphaned(stop: std::sync::Arc<std::sync::atomic::AtomicBool>) {
    let parent = std::os::unix::process::parent_id();
    std::thread::spawn(move || loop {
        std::thread::sleep(std::time::Duration::from_millis(100));
        if std::os::unix::process::parent_id() != parent {
            eprintln!("rl train: the sweep that started this run is gone: stopping at a checkpoint");
            stop.store(true, std::sync::atomic::Ordering::SeqCst);
            return;
        }
    });
}

fn train(a: TrainArgs) -> Result<()> {
    let mut trainer = if let Some(from) = &a.branch {
        a.refuse_beside("--branch", &["--out", "--set"], "a branch is its source's run with --set keys changed")?;
        let Some(out) = &a.out else { anyhow::bail!("--branch needs --out, the new run's directory") };
        let (t, step) = rl::run::branch::branch(from, out, &a.set, a.steps)?;
        let cfg = t.config();
        outln!(
            "rl train: branching {} on {} from {} at step {step} to {} (seed {}{}), into {}/",
            cfg.algo,
            cfg.env,
            from.display(),
            cfg.steps,
            cfg.seed,
            if a.set.is_empty() { String::new() } else { format!("; {}", a.set.join(" ")) },
            out.display()
        );
        t
    } else if let Some(dir) = &a.resume {
        a.refuse_beside("--resume", &[], "the run continues with its own config.toml")?;
        let t = rl::run::Trainer::resume(dir, a.steps)?;
        let cfg = t.config();
        outln!(
            "rl train: resuming {} on {} at step {} of {} (seed {}), in {}/",
            cfg.algo,
            cfg.env,
            t.step(),
            cfg.steps,
            cfg.seed,
            dir.display()
        );
        t
    } else {
        let cfg = train_config(&a)?;
        if a.print_config {
            out!("{}", cfg.to_toml());
            return Ok(());
        }
        let out = a.out.clone().unwrap_or_else(|| rl::run::default_run_dir(&cfg));
        outln!(
            "rl train: {} on {} for {} env steps (seed {}), into {}/",
            cfg.algo,
            cfg.env,
            cfg.steps,
            cfg.seed,
            out.display()
        );
        rl::run::Trainer::new(&cfg, &out)?
    };
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let s2 = stop.clone();
    let _ = ctrlc::set_handler(move || {
        eprintln!("\ninterrupted: finishing the current step, evaluating and saving before exit");
        s2.store(true, std::sync::atomic::Ordering::SeqCst);
    });
    if std::env::var_os(rl::sweep::STOP_WITH_PARENT).is_some() {
        stop_when_orphaned(stop.clone());
    }
    let summary = trainer.run(&rl::run::RunOptions { progress: !a.quiet }, stop)?;
    outln!(
        "done: {} steps, last eval {}, best {}{}",
        summary.steps,
        summary.last_eval.map_or("-".into(), |(m, s)| format!("{m:.1} ± {s:.1}")),
        summary.best_eval.map_or("-".into(), |b| format!("{b:.1}")),
        if summary.dropped_unstable > 0 {
            format!(", {} unstable transitions kept out of the buffer", summary.dropped_unstable)
        } else {
            String::new()
        }
    );
    if summary.interrupted {
        std::process::exit(130);
    }
    Ok(())
}

fn plot(
    dirs: &[std::path::PathBuf],
    out: &std::path::Path,
    x: rl::plot::XAxis,
    metric: &str,
    each: bool,
) -> Result<()> {
    let mut runs = dirs.iter().map(|d| rl::plot::Run::load(d, metric)).collect::<Result<Vec<_>>>()?;
    if !each {
        rl::plot::keep_seeds_apart(&mut runs.iter_mut().collect::<Vec<_>>());
    }
    let curves = rl::plot::curves(&runs, x, each);
    rl::plot::draw(&curves, metric, x, each, out)?;
    let groups: Vec<String> = curves.iter().map(|c| format!("{} {} (n = {})", c.env, c.label, c.seeds)).collect();
    outln!("{}: {}", out.display(), groups.join(", "));
    Ok(())
}

fn report(root: &std::path::Path, out: &std::path::Path) -> Result<()> {
    let s = rl::report::write(root, out)?;
    outln!("{}: {} runs on {}", out.join("index.html").display(), s.runs, s.envs.join(", "));
    Ok(())
}

fn eval(a: EvalArgs) -> Result<()> {
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let given = match &a.kwargs {
        Some(k) => rl::util::parse_kwargs(k).context("--kwargs")?,
        None => Default::default(),
    };
    let (policy_path, env, mut kwargs) = match (&a.run, &a.policy) {
        (Some(dir), None) => {
            let cfg = rl::config::TrainConfig::from_file(&dir.join("config.toml").display().to_string())?;
            // Another env than the run's takes only the kwargs given here.
            let own = if a.env.as_ref().is_none_or(|e| *e == cfg.env) { cfg.env_kwargs } else { Default::default() };
            (dir.join("policy.safetensors"), a.env.clone().unwrap_or(cfg.env), own)
        }
        (None, Some(p)) => {
            (p.clone(), a.env.clone().ok_or_else(|| anyhow::anyhow!("--policy needs --env"))?, Default::default())
        }
        _ => bail!("give exactly one of --run DIR or --policy FILE"),
    };
    kwargs.extend(given);
    let policy = rl::format::ExportedPolicy::load(&policy_path)?;
    let mut e = robots::make(&env, &kwargs)?;
    if e.obs_dim() != policy.obs_dim() || e.action_dim() != policy.act_dim() {
        bail!(
            "{}: policy maps {} observations to {} actions, {env} has {} and {}",
            policy_path.display(),
            policy.obs_dim(),
            policy.act_dim(),
            e.obs_dim(),
            e.action_dim()
        );
    }
    let mut returns = Vec::new();
    for ep in 0..a.episodes {
        let (mut obs, _) = e.reset(Some(a.seed + ep as u64));
        let mut ret = 0.0;
        loop {
            let s = e.step(&policy.act(&obs))?;
            ret += s.reward;
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
        returns.push(ret);
    }
    let mean = returns.iter().sum::<f64>() / returns.len() as f64;
    let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / returns.len() as f64).sqrt();
    if a.json {
        outln!(
            "{}",
            serde_json::json!({"env": env, "kwargs": kwargs, "episodes": a.episodes, "mean_return": mean, "std_return": std, "returns": returns})
        );
    } else {
        outln!("{env}: {} episodes, mean return {mean:.2} ± {std:.2}", a.episodes);
    }
    Ok(())
}

fn envs(json: bool) -> Result<()> {
    let mut out = std::io::stdout().lock();
    for id in robots::ENV_IDS {
        let env = robots::make_default(id)?;
        if json {
            writeln!(
                out,
                "{}",
                serde_json::json!({"id": id, "obs_dim": env.obs_dim(), "action_dim": env.action_dim(), "dt": env.dt()})
            )?;
        } else {
            writeln!(out, "{id:<16} obs {:>4}  action {:>3}  dt {}", env.obs_dim(), env.action_dim(), env.dt())?;
        }
    }
    Ok(())
}
