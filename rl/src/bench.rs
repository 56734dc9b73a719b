//! `rl bench sim --env ID [--steps N] [--envs K] [--threads T] --json`: env steps per second with
//! uniform random actions, resetting on termination or truncation.

use anyhow::{bail, Result};
use clap::Subcommand;
use rayon::prelude::*;
use serde_json::json;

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
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: BenchCmd) -> Result<()> {
    match cmd {
        BenchCmd::Sim { env, steps, envs, threads, json } => sim(&env, steps, envs, threads, json),
    }
}

fn sim(id: &str, steps: usize, k: usize, threads: usize, as_json: bool) -> Result<()> {
    if k == 0 || threads == 0 || steps == 0 {
        bail!("--steps, --envs and --threads must be positive");
    }
    let mut instances = Vec::with_capacity(k);
    for i in 0..k {
        let mut e = robots::make_default(id)?;
        e.reset(Some(i as u64));
        instances.push((e, crate::util::rng(1000 + i as u64)));
    }
    let per = steps.div_ceil(k);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let t0 = std::time::Instant::now();
    let resets: usize = pool.install(|| {
        instances
            .par_iter_mut()
            .map(|(env, rng)| {
                let space = env.action_space();
                let mut resets = 0;
                for _ in 0..per {
                    let a = crate::util::uniform_action(rng, &space);
                    let s = env.step(&a).expect("valid action");
                    if s.terminated || s.truncated {
                        env.reset(None);
                        resets += 1;
                    }
                }
                resets
            })
            .sum()
    });
    let secs = t0.elapsed().as_secs_f64();
    let total = per * k;
    let sps = total as f64 / secs;
    if as_json {
        println!("{}", json!({"env": id, "env_steps_per_s": sps, "steps": total, "envs": k, "threads": threads, "seconds": secs, "resets": resets}));
    } else {
        println!("{id}: {total} env steps on {k} envs, {threads} threads: {secs:.3} s, {sps:.0} env steps/s ({resets} resets)");
    }
    Ok(())
}
