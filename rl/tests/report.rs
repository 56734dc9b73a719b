//! `rl report`: the page's table holds the mean and Student-t interval of the runs' rows at the
//! fixed steps and at the end, each run's departures from the default configuration, the figures
//! it links exist as PNGs, and bad input is an error naming what is wrong.

use std::path::{Path, PathBuf};
use std::process::Command;

fn rl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rl")).args(args).output().expect("rl runs")
}

fn root(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rl-report-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A run directory with `values` at steps 5000, 10000, ... and `extra` config lines.
fn fake_run(dir: &Path, env: &str, algo: &str, extra: &str, values: &[f64]) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("config.toml"), format!("env = \"{env}\"\nalgo = \"{algo}\"\n{extra}")).unwrap();
    let mut csv = String::from("step,wall_s,eval_mean,eval_std\n");
    for (i, v) in values.iter().enumerate() {
        csv.push_str(&format!("{},{},{v},0\n", (i + 1) * 5000, (i + 1) * 100));
    }
    std::fs::write(dir.join("metrics.csv"), csv).unwrap();
}

#[test]
fn report_tables_hold_the_runs_means_and_intervals() {
    let r = root("ok");
    // Two sac seeds (10 and 30 at 10k, 50 and 70 at their end), one td3 run, a second env; one
    // run nested a level deeper.
    fake_run(&r.join("hopper/sac-s1"), "Hopper-v4", "sac", "seed = 1\n", &[0.0, 10.0, 50.0]);
    fake_run(&r.join("hopper/sac-s2"), "Hopper-v4", "sac", "seed = 2\n", &[0.0, 30.0, 70.0]);
    fake_run(&r.join("hopper/td3-s1"), "Hopper-v4", "td3", "td3.policy_delay = 3\n", &[5.0, 6.0]);
    fake_run(&r.join("deeper/more/ip"), "InvertedPendulum-v4", "sac", "", &[1000.0]);
    // Another study's sac seed 1 on Hopper: its own curve, not a third seed of the first study's.
    fake_run(&r.join("pairs/hopper/sac-s1"), "Hopper-v4", "sac", "seed = 1\n", &[1000.0, 1000.0, 1000.0]);
    // A shorter run of sac's seed 1 in the same study (a screen): seed 1 counts once in sac's row,
    // the screen is a row of its own.
    fake_run(&r.join("hopper/sac-screen-s1"), "Hopper-v4", "sac", "seed = 1\n", &[500.0, 500.0]);
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/checkpoints/otr-v1/best.safetensors");
    std::fs::copy(fixture, r.join("deeper/more/ip/best.safetensors")).unwrap();
    let out = r.join("report");
    let o = rl(&["report", r.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    // sac at 10k: mean 20, half-width t(0.975, 1) * s / sqrt(2) = 12.706 * 14.142 / 1.414 = 127.
    let sac = md.lines().find(|l| l.starts_with("| sac | 2 |")).unwrap_or_else(|| panic!("{md}"));
    let cells: Vec<&str> = sac.split('|').map(str::trim).collect();
    assert_eq!(&cells[3..7], ["20 ± 127", "60 ± 127", "15k", "60 ± 127"], "at 10k, end, end step, best: {sac}");
    let pair = md.lines().find(|l| l.starts_with("| sac [pairs/hopper] | 1 |")).unwrap_or_else(|| panic!("{md}"));
    assert!(pair.starts_with("| sac [pairs/hopper] | 1 | 1000 | 1000 | 15k |"), "{pair}");
    let screen = md.lines().find(|l| l.starts_with("| sac sac-screen-s1 | 1 |")).unwrap_or_else(|| panic!("{md}"));
    assert!(screen.starts_with("| sac sac-screen-s1 | 1 | 500 | 500 | 10k |"), "{screen}");
    let td3 = md.lines().find(|l| l.starts_with("| td3 | 1 |")).unwrap();
    assert!(td3.starts_with("| td3 | 1 | 6 | 6 | 10k | 6 |"), "at 10k, at the end (10k), best: {td3}");
    assert!(md.contains("td3.policy_delay = 3"), "the departure from the default is listed: {md}");
    assert!(!md.contains("td3.policy_delay = 3, seed"), "{md}");
    for png in ["Hopper-v4.png", "Hopper-v4-single.png", "InvertedPendulum-v4-single.png"] {
        let bytes = std::fs::read(out.join(png)).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
        assert!(html.contains(&format!("src=\"{png}\"")) && md.contains(&format!("]({png})")), "{png} not linked");
    }
    // The run that keeps its best policy gets its episode; the others say why there is none.
    let gif = std::fs::read(out.join("InvertedPendulum-v4-best.gif")).unwrap();
    assert_eq!(&gif[..3], b"GIF");
    assert!(md.contains("](InvertedPendulum-v4-best.gif)") && md.contains("no episode to watch"), "{md}");
    assert!(html.contains("<h2>InvertedPendulum-v4</h2>") && html.contains("<td class=\"n\">20 ± 127</td>"));
    let _ = std::fs::remove_dir_all(&r);
}

/// The paper's comparison: runs of the paper's tasks (Ant-v4 only with its v3 kwargs) go into
/// its two figures and its table, otr's cell is its default's plain curve, the claims are checked
/// against the finals, and a run of another variant, engine or task version stays out.
#[test]
fn report_compares_the_papers_methods_on_its_tasks() {
    let r = root("paper");
    // otr's runs carry their whole [otr] table, as `rl train` writes it.
    let otr = |dir: &str, seed: u64, variant: &str, v: &[f64]| {
        let cfg = rl::config::TrainConfig::default_config().with_settings(&[format!("otr.variant={variant}")]).unwrap();
        let toml = cfg.to_toml();
        let otr_table = &toml[toml.find("[otr]").expect("an [otr] table")..];
        let otr_table = &otr_table[..otr_table[1..].find("\n[").map_or(otr_table.len(), |i| i + 1)];
        fake_run(&r.join(dir), "Swimmer-v4", "otr", &format!("seed = {seed}\n{otr_table}\n"), v)
    };
    otr("swim/otr-s1", 1, "hold", &[10.0, 40.0]);
    otr("swim/otr-s2", 2, "hold", &[10.0, 60.0]);
    otr("swim/otr-paper-s1", 1, "paper", &[10.0, 500.0]);
    fake_run(&r.join("swim/sac-s1"), "Swimmer-v4", "sac", "seed = 1\n", &[10.0, 30.0]);
    fake_run(&r.join("swim/trpo-s1"), "Swimmer-v4", "trpo", "seed = 1\n", &[10.0, 70.0]);
    // A run in another study of the same task (its env table labels it `sac [other/swim]`) is
    // still sac's seed 2 here; a shorter copy of otr's seed 1 elsewhere is not a third otr run.
    fake_run(&r.join("other/swim/sac-s2"), "Swimmer-v4", "sac", "seed = 2\n", &[10.0, 50.0]);
    otr("other/swim/otr-s1", 1, "hold", &[999.0]);
    fake_run(
        &r.join("swim/ppo-rapier-s1"),
        "Swimmer-v4",
        "ppo",
        "seed = 1\n[env_kwargs]\nphysics = \"rapier\"\n",
        &[900.0],
    );
    fake_run(
        &r.join("ant/sac-s1"),
        "Ant-v4",
        "sac",
        "seed = 1\n[env_kwargs]\nuse_contact_forces = true\n",
        &[1.0, 2000.0],
    );
    fake_run(&r.join("ant-v4/sac-s1"), "Ant-v4", "sac", "seed = 1\n", &[1.0, 9000.0]);
    let out = r.join("report");
    let o = rl(&["report", r.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("## The paper's comparison"), "{md}");
    for png in ["paper-fig2.png", "paper-fig3.png"] {
        assert_eq!(&std::fs::read(out.join(png)).unwrap()[1..4], b"PNG", "{png}");
    }
    let row = |task: &str| {
        let l = md.lines().find(|l| l.starts_with(&format!("| {task} |"))).unwrap_or_else(|| panic!("{md}"));
        l.split('|').map(|c| c.trim().to_string()).collect::<Vec<_>>()
    };
    // otr: the two hold seeds (finals 40, 60; the paper variant's 500 and the shorter copy left
    // out); trpo 70, sac 30 and 50.
    let swim = row("Swimmer-v4");
    assert_eq!((swim[2].as_str(), swim[3].as_str(), swim[4].as_str()), ("50 / 50 (2)", "70 / 70 (1)", "-"), "{swim:?}");
    assert_eq!(swim[6], "40 / 40 (2)", "{swim:?}");
    for (claim, verdict) in [("otr > sac", "yes"), ("otr > trpo", "no"), ("otr > ppo", "not run")] {
        // ppo's only run is on rapier: no paper run.
        assert!(md.contains(&format!("| Swimmer-v4 | {claim} | {verdict} |")), "{claim}: {md}");
    }
    // Ant: only the run with the v3 kwargs.
    assert_eq!(row("Ant-v4")[6], "2000 / 2000 (1)", "{md}");
    let _ = std::fs::remove_dir_all(&r);
}

#[test]
fn report_refuses_bad_input_by_name() {
    let r = root("bad");
    let o = rl(&["report", r.to_str().unwrap(), "--out", r.join("out").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("no run directory"), "{err}");
    let run = r.join("run");
    fake_run(&run, "Hopper-v4", "sac", "", &[1.0]);
    std::fs::remove_file(run.join("config.toml")).unwrap();
    let o = rl(&["report", r.to_str().unwrap(), "--out", r.join("out").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("config.toml"), "{err}");
    std::fs::write(run.join("config.toml"), "env = \"Hopper-v4\"\nalgo = \"sac\"\n").unwrap();
    std::fs::write(run.join("metrics.csv"), "step,wall_s,eval_mean\n1000,1,oops\n").unwrap();
    let o = rl(&["report", r.to_str().unwrap(), "--out", r.join("out").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("metrics.csv:2") && err.contains("oops"), "{err}");
    let _ = std::fs::remove_dir_all(&r);
}
