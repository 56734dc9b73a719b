//! `rl replay --trace FILE [--mode onestep|rollout] [--out FILE] [--report]`.

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use robots::trace::{fidelity, replay_onestep, replay_rollout, Trace};
use serde_json::json;
use std::path::PathBuf;

#[derive(Clone, Copy, ValueEnum, PartialEq, Eq, Debug)]
pub enum Mode {
    Onestep,
    Rollout,
}

#[derive(Args)]
pub struct ReplayArgs {
    /// Trace file (mujoco-trace/1 JSON Lines).
    #[arg(long)]
    trace: String,
    #[arg(long, value_enum, default_value = "onestep")]
    mode: Mode,
    /// Output file (replay/1 JSON Lines), written atomically; stdout when absent.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print fidelity statistics against the trace (JSON) on stderr.
    #[arg(long)]
    report: bool,
    /// Env keyword parameters (a JSON object) laid over the trace header's, key by key: e.g.
    /// '{"physics": "rapier"}' replays MuJoCo's trace on the rapier engine.
    #[arg(long)]
    kwargs: Option<String>,
}

pub fn run(a: ReplayArgs) -> Result<()> {
    let (trace, mut env) = Trace::read(&a.trace)?;
    if let Some(k) = &a.kwargs {
        let mut kwargs = trace.header.kwargs.clone();
        kwargs.extend(rl::util::parse_kwargs(k).context("--kwargs")?);
        env = robots::make(&trace.header.env, &kwargs).with_context(|| format!("{} with --kwargs", a.trace))?;
    }
    let ours = match a.mode {
        Mode::Onestep => replay_onestep(&trace, env.as_mut())?,
        Mode::Rollout => replay_rollout(&trace, env.as_mut())?,
    };
    let mode = if a.mode == Mode::Onestep { "onestep" } else { "rollout" };
    let mut text = json!({"format": "replay/1", "env": trace.header.env, "mode": mode}).to_string();
    text.push('\n');
    for o in &ours {
        text.push_str(
            &json!({"next_qpos": o.next_qpos, "next_qvel": o.next_qvel, "next_obs": o.next_obs,
                              "reward": o.reward, "terminated": o.terminated})
            .to_string(),
        );
        text.push('\n');
    }
    match &a.out {
        Some(p) => rl::util::write_atomic(p, text.as_bytes())?,
        None => {
            use std::io::Write;
            std::io::stdout().lock().write_all(text.as_bytes())?;
        }
    }
    if a.report {
        if a.mode == Mode::Onestep {
            eprintln!("{}", serde_json::to_string(&fidelity(&trace, &ours)?)?);
        } else {
            eprintln!("{}", serde_json::to_string(&rollout_report(&trace, &ours))?);
        }
    }
    Ok(())
}

/// Mean |error| of (x, z, angle) = qpos[0..3] at steps 10, 25, 50 of each episode's rollout.
fn rollout_report(trace: &Trace, ours: &[robots::trace::ReplayLine]) -> serde_json::Value {
    let mut by_t: std::collections::BTreeMap<i64, Vec<[f64; 3]>> = Default::default();
    let mut start = None;
    let mut k = 0i64;
    for (l, o) in trace.lines.iter().zip(ours) {
        if start != Some(l.episode) {
            start = Some(l.episode);
            k = 0;
        }
        k += 1;
        if [10, 25, 50].contains(&k) {
            let e = [0, 1, 2].map(|i| (l.next_qpos[i] - o.next_qpos[i]).abs());
            by_t.entry(k).or_default().push(e);
        }
    }
    let rows: Vec<_> = by_t
        .iter()
        .map(|(t, v)| {
            let n = v.len() as f64;
            let mean = |i: usize| v.iter().map(|e| e[i]).sum::<f64>() / n;
            let max = |i: usize| v.iter().map(|e| e[i]).fold(0.0, f64::max);
            json!({"step": t, "episodes": v.len(), "mean_abs_err": [mean(0), mean(1), mean(2)], "max_abs_err": [max(0), max(1), max(2)]})
        })
        .collect();
    json!({"env": trace.header.env, "mode": "rollout", "qpos_coords": "0..3", "by_step": rows})
}
