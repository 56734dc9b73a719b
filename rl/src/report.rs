//! `rl report RUNS_ROOT --out DIR`: one page of a set of training runs. Every directory under
//! RUNS_ROOT holding a `metrics.csv` is a run; runs are grouped per env and per curve (the
//! algorithm, otr's variant and its departures, as `rl plot` labels them) within a study: the runs
//! of one env that sit in one directory. Where an env's runs sit in several directories (a 3-seed
//! study in `hopper-v4/`, a pair for another purpose in `sim-to-sim/hopper-v4/`), the runs outside
//! the directory holding most of them get the directory in their label (`td3 [sim-to-sim/hopper-v4]`),
//! so that two studies' seed 1 are never averaged as two seeds; within a study a seed run twice
//! is counted once ([`plot::keep_seeds_apart`]). Per env the page has the
//! learning curves (`rl plot`'s figure, `DIR/<env>.png`), a table of the evaluations (mean and 95%
//! confidence interval over seeds, Student t, at fixed steps and at each run's end; the best
//! evaluation; wall time; env steps per second) and each run's configuration where it differs from
//! the embedded default, and an episode of the best run's `best.safetensors` (`rl render`'s GIF)
//! where the run directory keeps it. `DIR/index.html` (self-contained but for the relative image links) and its
//! twin `DIR/report.md` are written atomically.

use crate::plot::{self, Run, XAxis};
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The steps at which the table compares curves (those no run of the env reaches are left out).
pub const TABLE_STEPS: [usize; 7] = [10_000, 50_000, 100_000, 200_000, 300_000, 1_000_000, 3_000_000];

/// What a report covered.
#[derive(Debug, Clone)]
pub struct Summary {
    pub runs: usize,
    pub envs: Vec<String>,
}

/// The run directories under `root` (itself included), sorted: every directory with a
/// `metrics.csv`. Checkpoint directories are not descended into.
pub fn find_runs(root: &Path) -> Result<Vec<PathBuf>> {
    if !root.is_dir() {
        bail!("{}: not a directory", root.display());
    }
    let mut found = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        if d.join("metrics.csv").is_file() {
            found.push(d);
            continue;
        }
        for e in std::fs::read_dir(&d).with_context(|| format!("cannot read {}", d.display()))? {
            let p = e?.path();
            if p.is_dir() && !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("checkpoint")) {
                stack.push(p);
            }
        }
    }
    found.sort();
    if found.is_empty() {
        bail!("{}: no run directory (one with a metrics.csv) below it", root.display());
    }
    Ok(found)
}

/// Mean and half-width of the 95% confidence interval (Student t over the values; 0 for one).
pub fn mean_ci(vals: &[f64]) -> (f64, f64) {
    let n = vals.len() as f64;
    let mean = vals.iter().sum::<f64>() / n;
    if vals.len() < 2 {
        return (mean, 0.0);
    }
    let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, plot::t975(vals.len() - 1) * (var / n).sqrt())
}

/// One run's figures for the table.
#[derive(Clone)]
struct RunFigures {
    run: Run,
    /// The run's curve label before [`label_studies`] and [`plot::keep_seeds_apart`] set it
    /// apart: what the paper's comparison groups by, wherever the run's directory sits.
    base_label: String,
    /// The evaluation at each of [`TABLE_STEPS`] the run logged.
    at: BTreeMap<usize, f64>,
    end_step: usize,
    end: f64,
    best: f64,
    wall_h: f64,
    steps_per_s: f64,
    config_diff: Vec<String>,
    /// The run's `[env_kwargs]`, as the JSON object `rl train` took them.
    env_kwargs: serde_json::Map<String, serde_json::Value>,
}

impl RunFigures {
    fn of(dir: &Path) -> Result<Self> {
        let run = Run::load(dir, "eval_mean")?;
        let path = dir.join("config.toml");
        let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
        let config: toml::Table = toml::from_str(&text).with_context(|| path.display().to_string())?;
        let n = run.steps.len();
        let (end_step, end, wall_s) = (run.steps[n - 1], run.values[n - 1], run.wall_s[n - 1]);
        let at = run
            .steps
            .iter()
            .zip(&run.values)
            .filter(|(s, v)| TABLE_STEPS.contains(s) && v.is_finite())
            .map(|(&s, &v)| (s, v))
            .collect();
        let best = run.values.iter().copied().filter(|v| v.is_finite()).fold(f64::NAN, f64::max);
        Ok(RunFigures {
            at,
            end_step,
            end,
            best,
            wall_h: wall_s / 3600.0,
            steps_per_s: end_step as f64 / wall_s.max(1e-9),
            config_diff: config_diff(&config)?,
            env_kwargs: env_kwargs(&config, dir)?,
            base_label: run.label.clone(),
            run,
        })
    }

    fn name(&self) -> String {
        self.run.dir.file_name().map_or_else(|| self.run.dir.display().to_string(), |n| n.to_string_lossy().into())
    }
}

/// A run's config.toml keys whose values differ from the embedded default's, as `key = value`:
/// the run keys, `env_kwargs` and the run's own algorithm's section (not the other algorithms').
fn config_diff(run: &toml::Table) -> Result<Vec<String>> {
    let base: toml::Table = toml::from_str(crate::config::DEFAULT_TOML).expect("the default parses");
    let algo = run.get("algo").and_then(|v| v.as_str()).unwrap_or("");
    let mut out = Vec::new();
    for (k, v) in run {
        match v {
            toml::Value::Table(t) if k == algo || k == "env_kwargs" => {
                let empty = toml::Table::new();
                let b = base.get(k).and_then(|b| b.as_table()).unwrap_or(&empty);
                for (kk, vv) in t {
                    if b.get(kk).is_none_or(|bv| !crate::util::same_value(vv, bv)) {
                        out.push(format!("{k}.{kk} = {}", crate::util::show_value(vv)));
                    }
                }
            }
            toml::Value::Table(_) => {}
            _ if k == "algo" || k == "env" => {}
            _ => {
                if base.get(k).is_none_or(|bv| !crate::util::same_value(v, bv)) {
                    out.push(format!("{k} = {}", crate::util::show_value(v)));
                }
            }
        }
    }
    Ok(out)
}

/// A run's config.toml `[env_kwargs]` (of the run in `dir`) as a JSON object (empty without one).
fn env_kwargs(run: &toml::Table, dir: &Path) -> Result<serde_json::Map<String, serde_json::Value>> {
    match run.get("env_kwargs") {
        Some(t) => serde_json::to_value(t)
            .ok()
            .and_then(|v| v.as_object().cloned())
            .with_context(|| format!("{}: env_kwargs is not a table", dir.join("config.toml").display())),
        None => Ok(serde_json::Map::new()),
    }
}

/// The paper's six tasks in the order of its Figs. 2-3, each as the id and keyword parameters that
/// make it the paper's -v3 task (README's v3 mapping), on the MuJoCo engine.
pub const PAPER_TASKS: [(&str, &str); 6] = [
    ("Swimmer-v4", "{}"),
    ("Hopper-v4", "{}"),
    ("Walker2d-v4", "{}"),
    ("HalfCheetah-v4", "{}"),
    ("Ant-v4", r#"{"use_contact_forces": true}"#),
    ("Humanoid-v4", r#"{"contact_cost_weight": 5e-7}"#),
];

/// The baselines of the paper's Fig. 2 (trust-region methods) and Fig. 3 (off-policy methods;
/// td3 is ours, beside the paper's DDPG and SAC).
pub const PAPER_TRUST_REGION: [&str; 3] = ["trpo", "ppo", "trust-pcl"];
pub const PAPER_OFF_POLICY: [&str; 3] = ["sac", "ddpg", "td3"];

/// What the paper reports of each task (its Section V on Figs. 2-3), as comparisons of mean final
/// returns: (a, relation, b), `>` for "above" and `~` for "about the level of" (a >= 0.9 b).
/// One claim: method a, relation, method b.
type Claim = (&'static str, char, &'static str);

const PAPER_CLAIMS: [(&str, &[Claim]); 6] = [
    ("Swimmer-v4", &[("otr", '>', "sac"), ("otr", '>', "trpo"), ("otr", '>', "ppo"), ("otr", '>', "trust-pcl")]),
    (
        "Hopper-v4",
        &[
            ("otr", '~', "sac"),
            ("otr", '>', "ddpg"),
            ("otr", '>', "trpo"),
            ("otr", '>', "ppo"),
            ("otr", '>', "trust-pcl"),
        ],
    ),
    (
        "Walker2d-v4",
        &[
            ("otr", '~', "sac"),
            ("otr", '>', "ddpg"),
            ("otr", '>', "trpo"),
            ("otr", '>', "ppo"),
            ("otr", '>', "trust-pcl"),
        ],
    ),
    (
        "HalfCheetah-v4",
        &[
            ("otr", '~', "sac"),
            ("otr", '~', "ddpg"),
            ("otr", '>', "trust-pcl"),
            ("trust-pcl", '>', "trpo"),
            ("trust-pcl", '>', "ppo"),
        ],
    ),
    (
        "Ant-v4",
        &[
            ("otr", '~', "sac"),
            ("otr", '~', "ddpg"),
            ("otr", '>', "trust-pcl"),
            ("trust-pcl", '>', "trpo"),
            ("trust-pcl", '>', "ppo"),
        ],
    ),
    (
        "Humanoid-v4",
        &[
            ("otr", '~', "sac"),
            ("otr", '>', "ddpg"),
            ("otr", '>', "trpo"),
            ("otr", '>', "ppo"),
            ("otr", '>', "trust-pcl"),
        ],
    ),
];

/// Whether a run is of paper task `task` (its index in [`PAPER_TASKS`]): the id, exactly the
/// task's keyword parameters, the MuJoCo engine.
fn is_paper_task(f: &RunFigures, task: usize) -> bool {
    let (id, kwargs) = PAPER_TASKS[task];
    let want: serde_json::Map<String, serde_json::Value> = serde_json::from_str(kwargs).expect("a JSON object");
    let mut have = f.env_kwargs.clone();
    if have.get("physics").and_then(|p| p.as_str()) == Some("mujoco") {
        have.remove("physics");
    }
    f.run.env == id && have == want
}

/// The method a paper curve stands for: `otr` for the default variant's curves (and those that
/// depart from it), the algorithm for a baseline's plain curve; None for any other curve (another
/// variant, a run kept apart by its directory, another engine).
fn paper_method(label: &str, default_variant: &str) -> Option<&'static str> {
    let otr = format!("otr [{default_variant}");
    if label.starts_with(&otr) && matches!(label[otr.len()..].chars().next(), Some(']') | Some(',')) {
        return Some("otr");
    }
    PAPER_TRUST_REGION.iter().chain(&PAPER_OFF_POLICY).find(|m| **m == label).copied()
}

/// The section comparing the paper's methods on its six tasks: its Fig. 2 (otr and the
/// trust-region baselines) and Fig. 3 (otr and the off-policy ones), one panel per task in the
/// paper's order, and a table of final and best returns with the paper's claims checked against
/// them. Nothing when no run is of a paper task.
fn paper_comparison(page: &mut Page, figs: &[RunFigures], out: &Path) -> Result<()> {
    let default_variant = crate::config::TrainConfig::default_config().otr.variant;
    // (task index, method, run) of each run that belongs to the comparison, labelled by its
    // base label wherever its directory sits; one run per (task, label, seed), the longest first
    // (then the first in path order), so a copy of a run in another study is not counted twice.
    let mut candidates: Vec<(usize, &'static str, RunFigures)> = figs
        .iter()
        .filter_map(|f| {
            let task = (0..PAPER_TASKS.len()).find(|&t| is_paper_task(f, t))?;
            let method = paper_method(&f.base_label, &default_variant)?;
            let mut f = f.clone();
            f.run.label = f.base_label.clone();
            Some((task, method, f))
        })
        .collect();
    candidates.sort_by(|(_, _, a), (_, _, b)| b.end_step.cmp(&a.end_step).then_with(|| a.run.dir.cmp(&b.run.dir)));
    let mut seen = std::collections::HashSet::new();
    candidates.retain(|(t, _, f)| f.run.seed.is_none() || seen.insert((*t, f.run.label.clone(), f.run.seed)));
    candidates.sort_by(|(_, _, a), (_, _, b)| a.run.dir.cmp(&b.run.dir));
    let chosen: Vec<(usize, &'static str, &RunFigures)> = candidates.iter().map(|(t, m, f)| (*t, *m, f)).collect();
    if chosen.is_empty() {
        return Ok(());
    }
    page.heading(2, "The paper's comparison");
    page.para(&format!(
        "The paper's six tasks in its order (its -v3 tasks as README's v3 mapping gives them: \
         Ant-v4 with use_contact_forces, Humanoid-v4 with contact_cost_weight 5e-7, the MuJoCo \
         engine), otr's default (`{default_variant}`, and the runs that depart from it in named \
         keys) against the trust-region baselines (its Fig. 2) and the off-policy ones (its Fig. 3). \
         Mean over seeds, band: 95% CI. The table gives each method's mean final and best \
         evaluation over its seeds, and checks what the paper reports of each task against them: \
         `a > b` (above) and `a ~ b` (about its level: a's mean final >= 0.9x b's)."
    ));
    let order =
        |method: &str| ["otr"].iter().chain(&PAPER_TRUST_REGION).chain(&PAPER_OFF_POLICY).position(|m| *m == method);
    for (fig, methods, file) in
        [("Fig. 2", &PAPER_TRUST_REGION, "paper-fig2.png"), ("Fig. 3", &PAPER_OFF_POLICY, "paper-fig3.png")]
    {
        let runs: Vec<Run> = chosen
            .iter()
            .filter(|(_, m, _)| *m == "otr" || methods.contains(m))
            .map(|(_, _, f)| f.run.clone())
            .collect();
        let mut curves = plot::curves(&runs, XAxis::Steps, false);
        let task_of = |env: &str| PAPER_TASKS.iter().position(|(id, _)| *id == env);
        curves.sort_by_key(|c| {
            (task_of(&c.env), paper_method(&c.label, &default_variant).and_then(order), c.label.clone())
        });
        if !curves.is_empty() {
            plot::draw(&curves, "eval_mean", XAxis::Steps, false, &out.join(file))?;
            page.para(&format!("Its {fig}: otr against {}.", methods.join(", ")));
            page.image(file, &format!("the paper's {fig}: otr against {}", methods.join(", ")));
        }
    }
    // Per task and method: the seeds' finals and bests (otr: its default's plain curve).
    let plain_otr = format!("otr [{default_variant}]");
    let mut header = vec!["task".to_string()];
    let all: Vec<&str> = ["otr"].iter().chain(&PAPER_TRUST_REGION).chain(&PAPER_OFF_POLICY).copied().collect();
    header.extend(all.iter().map(|m| m.to_string()));
    let (mut table, mut claim_rows) = (Vec::new(), Vec::new());
    for (t, (task, _)) in PAPER_TASKS.iter().enumerate() {
        let of = |m: &str| -> Vec<&RunFigures> {
            chosen
                .iter()
                .filter(|(tt, mm, f)| *tt == t && *mm == m && (m != "otr" || f.run.label == plain_otr))
                .map(|(_, _, f)| *f)
                .collect()
        };
        let finals = |m: &str| -> Option<f64> {
            let v: Vec<f64> = of(m).iter().map(|f| f.end).collect();
            (!v.is_empty()).then(|| mean_ci(&v).0)
        };
        let mut row = vec![task.to_string()];
        for m in &all {
            let fs = of(m);
            row.push(if fs.is_empty() {
                "-".into()
            } else {
                let end: Vec<f64> = fs.iter().map(|f| f.end).collect();
                let best: Vec<f64> = fs.iter().map(|f| f.best).collect();
                format!("{:.0} / {:.0} ({})", mean_ci(&end).0, mean_ci(&best).0, fs.len())
            });
        }
        let claims = PAPER_CLAIMS.iter().find(|(id, _)| id == task).map_or(&[][..], |(_, c)| c);
        let checked: Vec<Vec<String>> = claims
            .iter()
            .map(|&(a, rel, b)| {
                let verdict = match (finals(a), finals(b)) {
                    (Some(x), Some(y)) if rel == '>' => {
                        if x > y {
                            "yes"
                        } else {
                            "no"
                        }
                    }
                    (Some(x), Some(y)) => {
                        if x >= 0.9 * y {
                            "yes"
                        } else {
                            "no"
                        }
                    }
                    _ => "not run",
                };
                vec![task.to_string(), format!("{a} {rel} {b}"), verdict.to_string()]
            })
            .collect();
        claim_rows.extend(checked);
        table.push(row);
    }
    let mut numeric = vec![false];
    numeric.extend(std::iter::repeat_n(true, all.len()));
    page.para("Each method's mean final / mean best evaluation over its seeds (the seeds in brackets):");
    page.table(&header, &table, &numeric);
    page.para("What the paper reports of each task, and whether the mean finals above agree:");
    let claims_header = ["task", "the paper reports", "here"].map(String::from);
    page.table(&claims_header, &claim_rows, &[false, false, false]);
    page.para(&format!(
        "otr's cells are its default's plain curve (`{plain_otr}`); its departures are drawn in \
         the figures beside it. A method's final is its runs' last evaluation, whatever step each \
         reached (the figures show where that is)."
    ));
    Ok(())
}

/// One row of an env's table: a curve over its seeds.
struct Row {
    label: String,
    seeds: usize,
    /// At each table step: (mean, CI half-width, seeds that reached it).
    at: Vec<Option<(f64, f64, usize)>>,
    end: (f64, f64),
    end_steps: (usize, usize),
    best: (f64, f64),
    wall_h: f64,
    steps_per_s: f64,
}

fn rows(figs: &[&RunFigures], steps: &[usize]) -> Vec<Row> {
    let mut groups: BTreeMap<&str, Vec<&RunFigures>> = BTreeMap::new();
    for f in figs {
        groups.entry(f.run.label.as_str()).or_default().push(f);
    }
    groups
        .into_iter()
        .map(|(label, members)| {
            let at = steps
                .iter()
                .map(|s| {
                    let v: Vec<f64> = members.iter().filter_map(|m| m.at.get(s).copied()).collect();
                    (!v.is_empty()).then(|| {
                        let (m, h) = mean_ci(&v);
                        (m, h, v.len())
                    })
                })
                .collect();
            let col = |f: fn(&RunFigures) -> f64| members.iter().map(|m| f(m)).collect::<Vec<f64>>();
            let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
            Row {
                label: label.to_string(),
                seeds: members.len(),
                at,
                end: mean_ci(&col(|m| m.end)),
                end_steps: (
                    members.iter().map(|m| m.end_step).min().unwrap_or(0),
                    members.iter().map(|m| m.end_step).max().unwrap_or(0),
                ),
                best: mean_ci(&col(|m| m.best)),
                wall_h: mean(col(|m| m.wall_h)),
                steps_per_s: mean(col(|m| m.steps_per_s)),
            }
        })
        .collect()
}

fn fmt_ci((m, h): (f64, f64)) -> String {
    if h > 0.0 {
        format!("{m:.0} ± {h:.0}")
    } else {
        format!("{m:.0}")
    }
}

fn fmt_steps(s: usize) -> String {
    if s >= 1_000_000 && s.is_multiple_of(1_000_000) {
        format!("{}M", s / 1_000_000)
    } else if s >= 1000 && s.is_multiple_of(1000) {
        format!("{}k", s / 1000)
    } else {
        s.to_string()
    }
}

/// A page in both forms, written side by side.
#[derive(Default)]
struct Page {
    html: String,
    md: String,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

impl Page {
    fn heading(&mut self, level: usize, text: &str) {
        let _ = writeln!(self.html, "<h{level}>{}</h{level}>", esc(text));
        let _ = writeln!(self.md, "{} {text}\n", "#".repeat(level));
    }

    fn para(&mut self, text: &str) {
        // `code` spans become <code> in the HTML.
        let html: String = esc(text)
            .split('`')
            .enumerate()
            .map(|(i, part)| if i % 2 == 1 { format!("<code>{part}</code>") } else { part.to_string() })
            .collect();
        let _ = writeln!(self.html, "<p>{html}</p>");
        let _ = writeln!(self.md, "{text}\n");
    }

    fn image(&mut self, file: &str, alt: &str) {
        let _ = writeln!(self.html, "<p><img src=\"{}\" alt=\"{}\"></p>", esc(file), esc(alt));
        let _ = writeln!(self.md, "![{alt}]({file})\n");
    }

    /// A table; `numeric` columns are right-aligned.
    fn table(&mut self, header: &[String], rows: &[Vec<String>], numeric: &[bool]) {
        let align = |i: usize| if numeric.get(i).copied().unwrap_or(false) { " class=\"n\"" } else { "" };
        self.html.push_str("<table>\n<tr>");
        for (i, h) in header.iter().enumerate() {
            let _ = write!(self.html, "<th{}>{}</th>", align(i), esc(h));
        }
        self.html.push_str("</tr>\n");
        for r in rows {
            self.html.push_str("<tr>");
            for (i, c) in r.iter().enumerate() {
                let _ = write!(self.html, "<td{}>{}</td>", align(i), esc(c));
            }
            self.html.push_str("</tr>\n");
        }
        self.html.push_str("</table>\n");
        let cell = |c: &String| c.replace('|', "\\|");
        let _ = writeln!(self.md, "| {} |", header.iter().map(cell).collect::<Vec<_>>().join(" | "));
        let _ = writeln!(
            self.md,
            "|{}|",
            (0..header.len()).map(|i| if numeric[i] { " ---: " } else { " --- " }).collect::<Vec<_>>().join("|")
        );
        for r in rows {
            let _ = writeln!(self.md, "| {} |", r.iter().map(cell).collect::<Vec<_>>().join(" | "));
        }
        self.md.push('\n');
    }
}

/// Size and length of the best policy's GIF in a report.
const GIF_OPTIONS: crate::render::RenderOptions =
    crate::render::RenderOptions { width: 320, height: 240, fps: 20.0, episodes: 1, seed: 0, max_steps: Some(400) };

/// The env's best run (highest best evaluation) with a `best.safetensors`: one episode of it as
/// `DIR/<env>-best.gif`, or a line saying why there is none.
fn best_episode(page: &mut Page, env: &str, figs: &[&RunFigures], out: &Path) -> Result<()> {
    let with_policy = figs.iter().filter(|f| f.run.dir.join("best.safetensors").is_file());
    let Some(best) = with_policy.max_by(|a, b| a.best.total_cmp(&b.best)) else {
        page.para("No run of this env keeps its best.safetensors here, so there is no episode to watch.");
        return Ok(());
    };
    let path = best.run.dir.join("best.safetensors");
    let policy = crate::format::ExportedPolicy::load(&path)?;
    let cfg = crate::config::TrainConfig::from_file(&best.run.dir.join("config.toml").display().to_string())?;
    let mut e = robots::make(env, &cfg.env_kwargs)?;
    let poses =
        crate::render::rollout(&policy, e.as_mut(), &GIF_OPTIONS).with_context(|| path.display().to_string())?;
    let frames = crate::render::frames(e.model(), env, &poses, &GIF_OPTIONS)?;
    let gif = format!("{env}-best.gif");
    crate::render::write_gif(&out.join(&gif), &frames, GIF_OPTIONS.width, GIF_OPTIONS.height, GIF_OPTIONS.fps)?;
    page.para(&format!(
        "The best policy, of `{}` (best evaluation {:.0}): one deterministic episode (seed 0, at most {} steps), return {:.1}.",
        best.name(),
        best.best,
        GIF_OPTIONS.max_steps.unwrap_or(0),
        poses.last().map_or(0.0, |p| p.ret)
    ));
    page.image(&gif, &format!("{env}, the best policy"));
    Ok(())
}

const STYLE: &str = "body{font-family:'DejaVu Sans',Verdana,sans-serif;max-width:1280px;margin:2em auto;\
padding:0 1em;color:#222;line-height:1.45}h1{font-size:1.6em}h2{margin-top:2em;border-bottom:1px solid #ccc;\
padding-bottom:.2em}table{border-collapse:collapse;margin:1em 0;font-size:.92em}th,td{border:1px solid #ccc;\
padding:.3em .6em;text-align:left;vertical-align:top}th{background:#f3f3f3}td.n,th.n{text-align:right;\
font-variant-numeric:tabular-nums;white-space:nowrap}img{max-width:100%;border:1px solid #eee}code{font-size:.95em}";

/// Keep an env's studies apart: runs outside the directory (relative to `root`) that holds most of
/// that env's runs get their directory appended to their label.
fn label_studies(root: &Path, figs: &mut [RunFigures]) {
    let studies: Vec<String> = figs
        .iter()
        .map(|f| {
            let parent = f.run.dir.parent().unwrap_or(&f.run.dir);
            parent.strip_prefix(root).unwrap_or(parent).display().to_string()
        })
        .collect();
    let mut counts: BTreeMap<(String, &str), usize> = BTreeMap::new();
    for (f, study) in figs.iter().zip(&studies) {
        *counts.entry((f.run.env.clone(), study)).or_default() += 1;
    }
    // Each env's own directory: the one with the most of its runs (the first in path order on a tie).
    let mut main: BTreeMap<String, (&str, usize)> = BTreeMap::new();
    for ((env, study), n) in counts {
        let e = main.entry(env).or_insert((study, n));
        if n > e.1 {
            *e = (study, n);
        }
    }
    for (f, study) in figs.iter_mut().zip(&studies) {
        if main[&f.run.env].0 != study {
            let shown = if study.is_empty() { "." } else { study };
            f.run.label = format!("{} [{shown}]", f.run.label);
        }
    }
}

/// Write the report of the runs under `root` into `out`.
pub fn write(root: &Path, out: &Path) -> Result<Summary> {
    let dirs = find_runs(root)?;
    let mut figs = dirs.iter().map(|d| RunFigures::of(d)).collect::<Result<Vec<_>>>()?;
    label_studies(root, &mut figs);
    plot::keep_seeds_apart(&mut figs.iter_mut().map(|f| &mut f.run).collect::<Vec<_>>());
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut by_env: BTreeMap<&str, Vec<&RunFigures>> = BTreeMap::new();
    for f in &figs {
        by_env.entry(f.run.env.as_str()).or_default().push(f);
    }
    let mut page = Page::default();
    page.heading(1, &format!("Training runs under {}", root.display()));
    page.para(&format!(
        "{} runs on {} env(s). Evaluations are the mean return of deterministic episodes on separate \
         envs; a curve is the mean over its seeds with a 95% confidence interval (Student t over seeds), \
         and so is each table cell (mean ± half-width; no interval for one seed). A run's configuration \
         lists its keys that differ from today's embedded default; a run from before a key existed \
         lacks it (and ran without it). An otr curve's brackets name the preset its runs depart from \
         least (their own on a tie) and the keys in which they depart from it; `otr` alone is a run \
         from before the variants were named (the paper's reading). A curve's band is cut at its \
         panel's edge. \
         Written by `rl report`.",
        figs.len(),
        by_env.len()
    ));
    paper_comparison(&mut page, &figs, out)?;
    for (env, env_figs) in &by_env {
        page.heading(2, env);
        // Curves over several seeds in one figure, single runs (ablations, screens) in another,
        // so that neither legend hides the other's curves.
        let runs: Vec<Run> = env_figs.iter().map(|f| f.run.clone()).collect();
        let curves = plot::curves(&runs, XAxis::Steps, false);
        let (seeded, single): (Vec<_>, Vec<_>) = curves.into_iter().partition(|c| c.seeds > 1);
        for (set, suffix, what) in [(seeded, "", "over seeds"), (single, "-single", "single runs")] {
            if !set.is_empty() {
                let png = format!("{env}{suffix}.png");
                plot::draw(&set, "eval_mean", XAxis::Steps, !suffix.is_empty(), &out.join(&png))?;
                page.image(&png, &format!("{env} learning curves, {what}"));
            }
        }
        let max_step = env_figs.iter().map(|f| f.end_step).max().unwrap_or(0);
        let steps: Vec<usize> = TABLE_STEPS.iter().copied().filter(|&s| s <= max_step).collect();
        let mut header = vec!["curve".to_string(), "seeds".to_string()];
        header.extend(steps.iter().map(|&s| format!("at {}", fmt_steps(s))));
        header.extend(["end".into(), "end step".into(), "best".into(), "wall h".into(), "steps/s".into()]);
        let table: Vec<Vec<String>> = rows(env_figs, &steps)
            .into_iter()
            .map(|r| {
                let mut cells = vec![r.label.clone(), r.seeds.to_string()];
                cells.extend(r.at.iter().map(|a| match a {
                    Some((m, h, n)) if *n == r.seeds => fmt_ci((*m, *h)),
                    Some((m, h, n)) => format!("{} (n = {n})", fmt_ci((*m, *h))),
                    None => "-".into(),
                }));
                let (lo, hi) = r.end_steps;
                let end_step = if lo == hi { fmt_steps(lo) } else { format!("{}-{}", fmt_steps(lo), fmt_steps(hi)) };
                cells.extend([
                    fmt_ci(r.end),
                    end_step,
                    fmt_ci(r.best),
                    format!("{:.2}", r.wall_h),
                    format!("{:.0}", r.steps_per_s),
                ]);
                cells
            })
            .collect();
        let mut numeric = vec![false, true];
        numeric.extend(std::iter::repeat_n(true, header.len() - 2));
        page.table(&header, &table, &numeric);
        let runs_header: Vec<String> =
            ["run", "curve", "end step", "end", "best", "configuration (where it differs from the default)"]
                .map(String::from)
                .into();
        let run_rows: Vec<Vec<String>> = env_figs
            .iter()
            .map(|f| {
                vec![
                    f.name(),
                    f.run.label.clone(),
                    fmt_steps(f.end_step),
                    format!("{:.0}", f.end),
                    format!("{:.0}", f.best),
                    f.config_diff.join(", "),
                ]
            })
            .collect();
        page.table(&runs_header, &run_rows, &[false, false, true, true, true, false]);
        best_episode(&mut page, env, env_figs, out)?;
    }
    let html = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n{}</body>\n</html>\n",
        esc(&format!("rl report: {}", root.display())),
        page.html
    );
    crate::util::write_atomic(&out.join("index.html"), html.as_bytes())?;
    crate::util::write_atomic(&out.join("report.md"), page.md.as_bytes())?;
    Ok(Summary { runs: figs.len(), envs: by_env.keys().map(|e| e.to_string()).collect() })
}
