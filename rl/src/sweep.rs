//! `rl sweep PLAN.toml`: the runs of a plan (envs x algorithms x seeds, with shared and
//! per-algorithm `--set` overrides) as `rl train` child processes, each into
//! `ROOT/<env>/<algo>-s<seed>/`. The run directories hold all the state: a finished run is
//! skipped, a checkpointed one continues with `--resume`, so a stopped sweep is started again with
//! the same command. The local backend runs `jobs` children at a time.

use crate::algo::Algo;
use anyhow::{bail, Context, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A plan file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// The results root (relative paths from the plan file's directory's working directory, as
    /// `rl train --out` takes them).
    pub root: PathBuf,
    pub envs: Vec<String>,
    pub algos: Vec<Algo>,
    pub seeds: Vec<u64>,
    pub steps: usize,
    /// `--set KEY=VALUE` for every run.
    #[serde(default)]
    pub set: Vec<String>,
    /// `--set` per algorithm, after the shared ones.
    #[serde(default)]
    pub algo_set: BTreeMap<String, Vec<String>>,
    /// The plan file's stem (the Slurm job's name is `rl-sweep-<name>`).
    #[serde(skip)]
    pub name: String,
}

impl Plan {
    /// Read and check `path`: every env id known, every `algo_set` key a planned algorithm,
    /// every run's configuration valid (errors name the file and the run).
    pub fn load(path: &Path) -> Result<Plan> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        Plan::parse(&text, path)
    }

    /// [`Plan::load`] of `text`, the contents of `path` (which names the plan and its errors).
    pub fn parse(text: &str, path: &Path) -> Result<Plan> {
        let mut plan: Plan = toml::from_str(text).with_context(|| path.display().to_string())?;
        plan.name = path.file_stem().map_or("plan".into(), |s| s.to_string_lossy().to_string());
        if plan.envs.is_empty() || plan.algos.is_empty() || plan.seeds.is_empty() || plan.steps == 0 {
            bail!("{}: envs, algos and seeds must be non-empty and steps positive", path.display());
        }
        for k in plan.algo_set.keys() {
            if !plan.algos.iter().any(|a| a.name() == k) {
                bail!("{}: algo_set.{k} names no algorithm of the plan", path.display());
            }
        }
        for run in plan.runs() {
            run.config().with_context(|| format!("{}: run {}", path.display(), run.name()))?;
        }
        Ok(plan)
    }

    /// Every run, env by env, then algorithm, then seed.
    pub fn runs(&self) -> Vec<RunSpec> {
        let mut out = Vec::new();
        for env in &self.envs {
            for &algo in &self.algos {
                for &seed in &self.seeds {
                    let mut set = self.set.clone();
                    set.extend(self.algo_set.get(algo.name()).cloned().unwrap_or_default());
                    let dir = self.root.join(env).join(format!("{algo}-s{seed}"));
                    out.push(RunSpec { env: env.clone(), algo, seed, steps: self.steps, set, dir });
                }
            }
        }
        out
    }
}

/// One run of a plan.
#[derive(Debug, Clone)]
pub struct RunSpec {
    pub env: String,
    pub algo: Algo,
    pub seed: u64,
    pub steps: usize,
    pub set: Vec<String>,
    pub dir: PathBuf,
}

/// Where a run stands, read from its directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunStatus {
    /// No checkpoint yet.
    New,
    /// A checkpoint at this step, short of the plan's steps.
    Checkpointed(usize),
    /// Its checkpoint is at (or past) the plan's steps.
    Done(usize),
}

impl RunSpec {
    pub fn name(&self) -> String {
        format!("{}/{}-s{}", self.env, self.algo, self.seed)
    }

    /// The run's configuration (the embedded default with the run's keys), checked.
    pub fn config(&self) -> Result<crate::config::TrainConfig> {
        let mut cfg = crate::config::TrainConfig::default_config().with_settings(&self.set)?;
        (cfg.env, cfg.algo, cfg.seed, cfg.steps) = (self.env.clone(), self.algo, self.seed, self.steps);
        cfg.validate()?;
        robots::make(&cfg.env, &cfg.env_kwargs)?;
        Ok(cfg)
    }

    pub fn status(&self) -> RunStatus {
        let step = crate::run::checkpoint::find_checkpoint(&self.dir)
            .ok()
            .and_then(|c| std::fs::read_to_string(c.join("state.json")).ok())
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["step"].as_u64());
        match step {
            None => RunStatus::New,
            Some(s) if s as usize >= self.steps => RunStatus::Done(s as usize),
            Some(s) => RunStatus::Checkpointed(s as usize),
        }
    }

    /// The run's log (beside its directory, so that `rl train` creates the directory itself).
    pub fn log_path(&self) -> PathBuf {
        self.dir.with_extension("log")
    }

    /// The `rl train` arguments that start or continue it with `threads` learner threads.
    pub fn train_args(&self, threads: usize) -> Vec<String> {
        let mut a: Vec<String> = vec!["train".into()];
        if matches!(self.status(), RunStatus::Checkpointed(_)) {
            a.extend(["--resume".into(), self.dir.display().to_string()]);
            a.extend(["--steps".into(), self.steps.to_string(), "--quiet".into()]);
            return a;
        }
        for (flag, v) in [
            ("--env", self.env.clone()),
            ("--algo", self.algo.name().to_string()),
            ("--seed", self.seed.to_string()),
            ("--steps", self.steps.to_string()),
            ("--out", self.dir.display().to_string()),
        ] {
            a.extend([flag.to_string(), v]);
        }
        a.push("--quiet".into());
        for s in self.set.iter().cloned().chain([format!("threads={threads}")]) {
            a.extend(["--set".into(), s]);
        }
        a
    }
}

/// A run that started but never checkpointed cannot be resumed, and `rl train` refuses its
/// directory: it is renamed `<dir>.unfinished-N` (kept, not deleted) so that the run starts again.
fn set_aside_unresumable(run: &RunSpec) -> Result<()> {
    if run.status() != RunStatus::New || !run.dir.exists() {
        return Ok(());
    }
    let aside = (1..).map(|n| run.dir.with_extension(format!("unfinished-{n}"))).find(|p| !p.exists()).unwrap();
    std::fs::rename(&run.dir, &aside).with_context(|| format!("cannot move {} aside", run.dir.display()))?;
    eprintln!("sweep: {} had no checkpoint; its directory is now {}", run.name(), aside.display());
    Ok(())
}

/// The last `n` lines of a file (empty if it cannot be read).
fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

/// The environment variable a sweep sets on the `rl train` runs it starts: such a run stops at a
/// checkpoint once the sweep is gone (killed), instead of training on beside the next sweep.
pub const STOP_WITH_PARENT: &str = "RL_STOP_WITH_PARENT";

/// What a sweep ended with.
#[derive(Debug, Clone, Default)]
pub struct SweepSummary {
    pub done: usize,
    pub skipped: usize,
    pub failed: Vec<String>,
    pub interrupted: bool,
}

/// A child `rl train` of the local backend.
struct Running {
    run: RunSpec,
    child: Child,
    attempt: usize,
}

/// Run the plan's unfinished runs `jobs` at a time with `rl` (this binary) as the trainer. A run
/// that fails is retried once, then reported with its log's last lines. When `stop` is raised
/// (Ctrl-C reaches the children too: each checkpoints), no new run starts and the running ones are
/// waited for.
pub fn run_local(plan: &Plan, rl: &Path, jobs: usize, threads: usize, stop: &AtomicBool) -> Result<SweepSummary> {
    let runs = plan.runs();
    let mut summary = SweepSummary::default();
    let mut queue: std::collections::VecDeque<(RunSpec, usize)> = std::collections::VecDeque::new();
    for r in runs {
        match r.status() {
            RunStatus::Done(_) => summary.skipped += 1,
            _ => queue.push_back((r, 1)),
        }
    }
    let total = queue.len();
    // Steps still to take over the queued and running runs, for the rate and ETA.
    let remaining = |queue: &std::collections::VecDeque<(RunSpec, usize)>, running: &[Running]| -> usize {
        queue.iter().map(|(r, _)| r.steps.saturating_sub(last_step(&r.dir))).sum::<usize>()
            + running.iter().map(|r| r.run.steps.saturating_sub(last_step(&r.run.dir))).sum::<usize>()
    };
    let mut last_remaining = remaining(&queue, &[]);
    let mut running: Vec<Running> = Vec::new();
    let (t0, mut last_line) = (Instant::now(), Instant::now() - Duration::from_secs(60));
    let mut forwarded = false;
    let mut waiting: Vec<String> = Vec::new();
    loop {
        if stop.load(Ordering::SeqCst) && !forwarded {
            // A terminal's Ctrl-C reaches the children already; a `kill -INT` of the sweep does not.
            for r in &running {
                let _ = Command::new("kill").args(["-INT", &r.child.id().to_string()]).status();
            }
            forwarded = true;
        }
        while running.len() < jobs.max(1) && !stop.load(Ordering::SeqCst) {
            let Some((run, attempt)) = queue.pop_front() else { break };
            // A run still held by an `rl train` of an earlier sweep (killed, its runs stopping at
            // their checkpoints) is started once that one has let go of it.
            if crate::run::checkpoint::run_dir_in_use(&run.dir) {
                if !waiting.contains(&run.name()) {
                    eprintln!("sweep: {} is still held by an earlier rl train; it starts once that stops", run.name());
                    waiting.push(run.name());
                }
                queue.push_back((run, attempt));
                break;
            }
            std::fs::create_dir_all(run.dir.parent().unwrap_or(Path::new(".")))?;
            set_aside_unresumable(&run)?;
            let log = std::fs::File::create(run.log_path()).with_context(|| run.log_path().display().to_string())?;
            let child = Command::new(rl)
                .args(run.train_args(threads))
                .env(STOP_WITH_PARENT, "1")
                .stdout(log.try_clone()?)
                .stderr(log)
                .stdin(Stdio::null())
                .spawn()
                .with_context(|| format!("cannot start {}", rl.display()))?;
            eprintln!("sweep: {} started{}", run.name(), if attempt > 1 { " (retry)" } else { "" });
            running.push(Running { run, child, attempt });
        }
        if running.is_empty() && (queue.is_empty() || stop.load(Ordering::SeqCst)) {
            break;
        }
        let mut i = 0;
        while i < running.len() {
            match running[i].child.try_wait()? {
                None => i += 1,
                Some(status) => {
                    let r = running.swap_remove(i);
                    if status.success() {
                        summary.done += 1;
                        eprintln!("sweep: {} done", r.run.name());
                    } else if stop.load(Ordering::SeqCst) {
                        summary.interrupted = true;
                        eprintln!("sweep: {} stopped ({status}); it continues from its checkpoint", r.run.name());
                    } else if r.attempt < 2 {
                        eprintln!(
                            "sweep: {} failed ({status}), retrying once:\n{}",
                            r.run.name(),
                            tail(&r.run.log_path(), 5)
                        );
                        queue.push_back((r.run, r.attempt + 1));
                    } else {
                        eprintln!("sweep: {} failed again ({status}):\n{}", r.run.name(), tail(&r.run.log_path(), 10));
                        summary.failed.push(r.run.name());
                    }
                }
            }
        }
        if last_line.elapsed() >= Duration::from_secs(30) {
            let left = remaining(&queue, &running);
            let rate = last_remaining.saturating_sub(left) as f64 / last_line.elapsed().as_secs_f64().min(1e9);
            (last_line, last_remaining) = (Instant::now(), left);
            let eta = if rate > 0.0 { format!("ETA {:.1} h", left as f64 / rate / 3600.0) } else { "ETA -".into() };
            eprintln!(
                "sweep: {} of {total} finished, {} running, {} queued; {rate:.0} env steps/s over the last rows, \
                 {left} steps to go, {eta} ({:.0} min so far)",
                summary.done + summary.failed.len(),
                running.len(),
                queue.len(),
                t0.elapsed().as_secs_f64() / 60.0
            );
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    summary.interrupted |= stop.load(Ordering::SeqCst) && !queue.is_empty();
    Ok(summary)
}

/// The step of a run's last metrics row (0 without one).
pub fn last_step(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("metrics.csv"))
        .ok()
        .and_then(|t| t.lines().last().and_then(|l| l.split(',').next()).and_then(|s| s.parse().ok()))
        .unwrap_or(0)
}

/// One line per run: its name, status and last logged step; then, where Slurm's `squeue`
/// answers, the plan's queued and running array tasks.
pub fn status_lines(plan: &Plan) -> Vec<String> {
    let mut lines = run_lines(plan);
    let name = format!("rl-sweep-{}", plan.name);
    if let Ok(o) = Command::new("squeue").args(["-h", "-n", &name, "-o", "%i %T %M %R"]).output() {
        if o.status.success() {
            let q = String::from_utf8_lossy(&o.stdout);
            lines.push(format!("slurm: {} array tasks of job {name} queued or running", q.lines().count()));
            lines.extend(q.lines().map(|l| format!("  {l}")));
        }
    }
    lines
}

fn run_lines(plan: &Plan) -> Vec<String> {
    plan.runs()
        .iter()
        .map(|r| {
            let status = match r.status() {
                RunStatus::New if r.dir.join("metrics.csv").exists() => "started".to_string(),
                RunStatus::New => "new".to_string(),
                RunStatus::Checkpointed(s) => format!("checkpointed at {s}"),
                RunStatus::Done(s) => format!("done ({s} steps)"),
            };
            format!("{:<40} {:<24} last row at step {}", r.name(), status, last_step(&r.dir))
        })
        .collect()
}

/// The Slurm job array of a plan's unfinished runs: one array task per run, each
/// `rl sweep PLAN --task I` (which starts or resumes run I), its output in `ROOT/slurm/`, requeued
/// on preemption. Slurm's SIGTERM (scancel, preemption, the time limit) reaches `rl train` as
/// SIGINT, on which it checkpoints; the requeued or resubmitted task resumes from there.
#[derive(Debug, Clone)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// HH:MM:SS (or any form sbatch's --time takes).
    pub time: Option<String>,
    pub threads: usize,
}

/// The sbatch script of `plan` (read from `plan_path`), run by `rl` from `workdir`; None when
/// every run is finished.
pub fn sbatch_script(plan: &Plan, plan_path: &Path, rl: &Path, workdir: &Path, opts: &SlurmOptions) -> Option<String> {
    let todo: Vec<String> = plan
        .runs()
        .iter()
        .enumerate()
        .filter(|(_, r)| !matches!(r.status(), RunStatus::Done(_)))
        .map(|(i, _)| i.to_string())
        .collect();
    if todo.is_empty() {
        return None;
    }
    let name = &plan.name;
    let out_dir = plan.root.join("slurm");
    let mut s = String::from("#!/bin/bash\n");
    s += &format!("#SBATCH --job-name=rl-sweep-{name}\n");
    s += &format!("#SBATCH --array={}\n", todo.join(","));
    s += &format!("#SBATCH --cpus-per-task={}\n", opts.threads);
    s += &format!("#SBATCH --chdir={}\n", workdir.display());
    s += &format!("#SBATCH --output={}/%A_%a.out\n", out_dir.display());
    s += "#SBATCH --requeue\n#SBATCH --open-mode=append\n";
    if let Some(p) = &opts.partition {
        s += &format!("#SBATCH --partition={p}\n");
    }
    if let Some(t) = &opts.time {
        // Warn the job two minutes before its limit, so that it checkpoints in time.
        s += &format!("#SBATCH --time={t}\n#SBATCH --signal=B:TERM@120\n");
    }
    s += &format!(
        "# One run of {} per array task; on SIGTERM rl train gets SIGINT and checkpoints.\n\
         {} sweep {} --task \"$SLURM_ARRAY_TASK_ID\" --threads-per-run {} &\n\
         pid=$!\n\
         trap 'kill -INT $pid; wait $pid' TERM\n\
         wait $pid\n",
        plan_path.display(),
        rl.display(),
        plan_path.display(),
        opts.threads
    );
    Some(s)
}

/// Run the `index`-th run of `plan` in this process's place (`rl train`, or `--resume` when
/// checkpointed, exec'd so that Slurm's signals reach it); a finished run returns at once.
pub fn run_task(plan: &Plan, index: usize, rl: &Path, threads: usize) -> Result<std::process::ExitStatus> {
    let runs = plan.runs();
    let run = runs.get(index).ok_or_else(|| anyhow::anyhow!("--task {index}: the plan has {} runs", runs.len()))?;
    if let RunStatus::Done(s) = run.status() {
        eprintln!("sweep: {} is done ({s} steps)", run.name());
        return Ok(std::process::ExitStatus::default());
    }
    eprintln!("sweep: {} ({:?})", run.name(), run.status());
    let mut cmd = Command::new(rl);
    cmd.args(run.train_args(threads));
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        let err = cmd.exec();
        Err(err).with_context(|| format!("cannot start {}", rl.display()))
    }
    #[cfg(not(unix))]
    cmd.status().with_context(|| format!("cannot start {}", rl.display()))
}
