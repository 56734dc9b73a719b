//! The `rl` command line: `envs`, `describe`, `replay`, `bench sim`; with no subcommand, the
//! main job (until the learner lands: the env list and a short Hopper rollout summary).

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use std::io::Write;

mod bench;
mod describe;
mod replay;
mod util;

#[derive(Parser)]
#[command(name = "rl", version, about = "MuJoCo locomotion tasks in pure Rust: simulate, replay, benchmark")]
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
    Replay(replay::ReplayArgs),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: bench::BenchCmd,
    },
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.cmd {
        None => main_job(),
        Some(Cmd::Envs { json }) => envs(json),
        Some(Cmd::Describe { env, kwargs, json }) => describe::run(&env, &kwargs, json),
        Some(Cmd::Replay(a)) => replay::run(a),
        Some(Cmd::Bench { what }) => bench::run(what),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn envs(json: bool) -> Result<()> {
    let mut out = std::io::stdout().lock();
    for id in robots::ENV_IDS {
        let env = robots::make_default(id)?;
        if json {
            writeln!(out, "{}", serde_json::json!({"id": id, "obs_dim": env.obs_dim(), "action_dim": env.action_dim(), "dt": env.dt()}))?;
        } else {
            writeln!(out, "{id:<16} obs {:>4}  action {:>3}  dt {}", env.obs_dim(), env.action_dim(), env.dt())?;
        }
    }
    Ok(())
}

/// The default job before training exists: list the envs, then roll out Hopper-v4 with random
/// actions for a few episodes and summarise.
fn main_job() -> Result<()> {
    println!("rl: no subcommand given; the learner is not built yet, so the main job lists the envs");
    println!("and rolls out Hopper-v4 with uniform random actions (see `rl --help`).\n");
    envs(false)?;
    let mut env = robots::make_default("Hopper-v4")?;
    let space = env.action_space();
    let mut rng = util::rng(0);
    let t0 = std::time::Instant::now();
    let (mut returns, mut lengths) = (Vec::new(), Vec::new());
    for ep in 0..10u64 {
        env.reset(Some(ep));
        let (mut ret, mut len) = (0.0, 0);
        loop {
            let a = util::uniform_action(&mut rng, &space);
            let s = env.step(&a)?;
            ret += s.reward;
            len += 1;
            if s.terminated || s.truncated {
                break;
            }
        }
        returns.push(ret);
        lengths.push(len);
    }
    let steps: usize = lengths.iter().sum();
    let secs = t0.elapsed().as_secs_f64();
    let mean = returns.iter().sum::<f64>() / returns.len() as f64;
    println!("\nHopper-v4, 10 episodes of random actions (seeds 0..9):");
    println!("  mean return {mean:.2}, returns {:?}", returns.iter().map(|r| (r * 100.0).round() / 100.0).collect::<Vec<_>>());
    println!("  episode lengths {lengths:?}");
    println!("  {steps} env steps in {secs:.3} s ({:.0} env steps/s, one thread)", steps as f64 / secs);
    if !mean.is_finite() {
        bail!("non-finite return");
    }
    Ok(())
}

#[allow(dead_code)]
fn parse_kwargs(s: &str) -> Result<serde_json::Map<String, serde_json::Value>> {
    util::parse_kwargs(s).context("--kwargs")
}
