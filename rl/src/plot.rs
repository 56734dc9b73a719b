//! `rl plot`: learning curves of training runs, as the paper's figures draw them. Runs are grouped
//! by (env, algorithm; its variant where the run's config names one); each group is one curve,
//! the mean over its seeds at every evaluation step with a shaded 95% confidence interval
//! (Student t over seeds), one panel per env in a grid. A run that stopped early counts at the
//! steps it reached. SVG or PNG by the output's extension; text in the bundled DejaVu Sans.

use anyhow::{anyhow, bail, Context, Result};
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What the x axis shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum XAxis {
    /// Env steps.
    Steps,
    /// Wall-clock hours (the mean over a curve's seeds at each step).
    Wall,
}

/// One run's metric against its steps and wall seconds, from DIR/metrics.csv and DIR/config.toml.
#[derive(Debug, Clone)]
pub struct Run {
    pub dir: PathBuf,
    pub env: String,
    /// The curve it belongs to: the algorithm, with its variant in brackets where named
    /// ([`crate::algo::Algo::label`]).
    pub label: String,
    /// The run's seed (config.toml's `seed`; None where it has none).
    pub seed: Option<u64>,
    pub steps: Vec<usize>,
    pub wall_s: Vec<f64>,
    pub values: Vec<f64>,
}

impl Run {
    /// Read `dir`'s config.toml (env, algo, its section's variant) and the column `metric` of its metrics.csv;
    /// errors name the file, the line or the column.
    pub fn load(dir: &Path, metric: &str) -> Result<Run> {
        let cfg_path = dir.join("config.toml");
        let text = std::fs::read_to_string(&cfg_path).with_context(|| format!("cannot read {}", cfg_path.display()))?;
        let cfg: toml::Value = toml::from_str(&text).with_context(|| cfg_path.display().to_string())?;
        let field = |k: &str| cfg.get(k).and_then(|v| v.as_str()).map(str::to_string);
        let env = field("env").ok_or_else(|| anyhow!("{}: no env", cfg_path.display()))?;
        let algo = field("algo").ok_or_else(|| anyhow!("{}: no algo", cfg_path.display()))?;
        let label = match crate::algo::Algo::from_name(&algo) {
            Ok(a) => a.label(cfg.get(a.name())),
            Err(_) => algo,
        };
        let label = physics_label(label, &cfg);
        let csv_path = dir.join("metrics.csv");
        let csv = std::fs::read_to_string(&csv_path).with_context(|| format!("cannot read {}", csv_path.display()))?;
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
        let col = |name: &str| {
            header
                .iter()
                .position(|h| *h == name)
                .ok_or_else(|| anyhow!("{}: no column {name:?} (columns: {})", csv_path.display(), header.join(", ")))
        };
        let (c_step, c_wall, c_metric) = (col("step")?, col("wall_s")?, col(metric)?);
        let seed = cfg.get("seed").and_then(|v| v.as_integer()).and_then(|s| u64::try_from(s).ok());
        let mut run = Run { dir: dir.to_path_buf(), env, label, seed, steps: vec![], wall_s: vec![], values: vec![] };
        for (i, line) in lines.enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            let num = |c: usize| -> Result<f64> {
                let s = f.get(c).ok_or_else(|| anyhow!("{}:{}: only {} fields", csv_path.display(), i + 2, f.len()))?;
                s.parse().map_err(|e| anyhow!("{}:{}: {:?}: {e}", csv_path.display(), i + 2, s))
            };
            run.steps.push(num(c_step)? as usize);
            run.wall_s.push(num(c_wall)?);
            run.values.push(num(c_metric)?);
        }
        if run.steps.is_empty() {
            bail!("{}: no rows", csv_path.display());
        }
        Ok(run)
    }
}

/// The label of a run on another engine than the default, e.g. "td3 on rapier": runs on two
/// physics are two curves, never one.
fn physics_label(label: String, cfg: &toml::Value) -> String {
    match cfg.get("env_kwargs").and_then(|k| k.get("physics")).and_then(|p| p.as_str()) {
        Some(p) if p != sim::Physics::default().name() => format!("{label} on {p}"),
        _ => label,
    }
}

/// One group's curve: at each x, the mean over the seeds that reached it and its 95% CI.
#[derive(Debug, Clone)]
pub struct Curve {
    pub env: String,
    pub label: String,
    /// Runs in the group (the legend's n).
    pub seeds: usize,
    pub x: Vec<f64>,
    pub mean: Vec<f64>,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

/// The two-sided 95% quantile of Student's t with `df` degrees of freedom.
pub fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => T[df - 1],
        // Within 0.002 of the exact quantile beyond 30 degrees of freedom.
        _ => 1.96 + 2.4 / df as f64,
    }
}

/// Count a seed once per curve: where runs of one env and label share a seed (a 50k screen and
/// the 300k run of that seed, or one seed run on two machines), the one that reached the most
/// steps (the first in path order on a tie) stays in the curve and every other gets its
/// directory's name in its label, a curve of its own. A mean over "seeds" that holds one seed
/// twice would be narrower than the seeds allow and lean to that seed.
pub fn keep_seeds_apart(runs: &mut [&mut Run]) {
    let mut order: Vec<usize> = (0..runs.len()).collect();
    let last = |r: &Run| r.steps.last().copied().unwrap_or(0);
    order.sort_by(|&a, &b| last(runs[b]).cmp(&last(runs[a])).then_with(|| runs[a].dir.cmp(&runs[b].dir)));
    let mut seen = std::collections::HashSet::new();
    for i in order {
        let r = &mut *runs[i];
        let Some(seed) = r.seed else { continue };
        if !seen.insert((r.env.clone(), r.label.clone(), seed)) {
            let name = r.dir.file_name().map_or_else(|| r.dir.display().to_string(), |n| n.to_string_lossy().into());
            r.label = format!("{} {name}", r.label);
        }
    }
}

/// The curves of `runs`, sorted by env then label: one per group, or with `each` one per run
/// (labelled with its directory's name). Non-finite values (a NaN column) are skipped.
pub fn curves(runs: &[Run], x_axis: XAxis, each: bool) -> Vec<Curve> {
    let mut groups: BTreeMap<(String, String), Vec<&Run>> = BTreeMap::new();
    for r in runs {
        let label = match r.dir.file_name().filter(|_| each) {
            Some(name) => format!("{} {}", r.label, name.to_string_lossy()),
            None => r.label.clone(),
        };
        groups.entry((r.env.clone(), label)).or_default().push(r);
    }
    let mut out = Vec::new();
    for ((env, label), members) in groups {
        let mut at: BTreeMap<usize, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
        for r in &members {
            for ((&s, &w), &v) in r.steps.iter().zip(&r.wall_s).zip(&r.values) {
                if v.is_finite() {
                    let e = at.entry(s).or_default();
                    e.0.push(v);
                    e.1.push(w);
                }
            }
        }
        let mut c = Curve { env, label, seeds: members.len(), x: vec![], mean: vec![], lo: vec![], hi: vec![] };
        for (step, (vals, walls)) in at {
            let n = vals.len() as f64;
            let mean = vals.iter().sum::<f64>() / n;
            let half = if vals.len() > 1 {
                let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
                t975(vals.len() - 1) * (var / n).sqrt()
            } else {
                0.0
            };
            c.x.push(match x_axis {
                XAxis::Steps => step as f64,
                XAxis::Wall => walls.iter().sum::<f64>() / n / 3600.0,
            });
            c.mean.push(mean);
            c.lo.push(mean - half);
            c.hi.push(mean + half);
        }
        out.push(c);
    }
    out
}

/// The bundled font, registered once for plotters' "sans-serif".
pub(crate) fn register_font() -> Result<()> {
    static FONT: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *FONT.get_or_init(|| {
        plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../../assets/fonts/DejaVuSans.ttf"),
        )
        .is_ok()
    });
    if ok {
        Ok(())
    } else {
        bail!("the bundled font does not load")
    }
}

/// Pixel size of one panel.
pub const PANEL: (u32, u32) = (600, 420);
const TITLE_HEIGHT: u32 = 30;

/// Tableau's ten qualitative colours: distinct on white, the first ones for the first curves.
const COLORS: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
];

/// The dash (length, gap, in pixels) of the `i`th curve of a panel: the colours repeat after ten
/// curves, so the first ten are solid (None) and each later round of them gets longer dashes,
/// that no two curves of a panel look the same.
fn dash(i: usize) -> Option<(u32, u32)> {
    let round = (i / COLORS.len()) as u32;
    (round > 0).then_some((4 * round, 4))
}

/// Draw `curves` of `metric` into `out` (.svg or .png): one panel per env, three to a row;
/// `each` says the curves are single runs (the title says so).
pub fn draw(curves: &[Curve], metric: &str, x_axis: XAxis, each: bool, out: &Path) -> Result<()> {
    if curves.is_empty() {
        bail!("nothing to plot");
    }
    register_font()?;
    let envs: Vec<&str> = {
        let mut e: Vec<&str> = curves.iter().map(|c| c.env.as_str()).collect();
        e.dedup();
        e
    };
    let cols = envs.len().min(3);
    let rows = envs.len().div_ceil(cols);
    let per_panel = envs.iter().map(|e| curves.iter().filter(|c| c.env == *e).count()).max().unwrap_or(0);
    let legend = legend_height(per_panel);
    let size = (PANEL.0 * cols as u32, (PANEL.1 + legend) * rows as u32 + TITLE_HEIGHT);
    let ext = out.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let err = |e: String| anyhow!("{}: {e}", out.display());
    match ext.as_str() {
        "svg" => {
            let root = SVGBackend::new(out, size).into_drawing_area();
            draw_on(&root, &envs, (rows, cols), curves, metric, x_axis, each).map_err(|e| err(e.to_string()))?;
            root.present().map_err(|e| err(e.to_string()))
        }
        "png" => {
            let root = BitMapBackend::new(out, size).into_drawing_area();
            draw_on(&root, &envs, (rows, cols), curves, metric, x_axis, each).map_err(|e| err(e.to_string()))?;
            root.present().map_err(|e| err(e.to_string()))
        }
        _ => bail!("{}: the output must end in .svg or .png", out.display()),
    }
}

/// Height of the legend under each panel for `curves` entries: one line each, so that no legend
/// covers a curve however many a panel holds.
pub fn legend_height(curves: usize) -> u32 {
    LEGEND_LINE * curves as u32 + 12
}
const LEGEND_LINE: u32 = 18;

/// The y range of a panel: the means' range, widened to the bands but never by more than a quarter
/// of it (a 3-seed Student-t band is often several times the spread of the means and would flatten
/// every curve; the band is cut at the panel's edge).
fn y_range(curves: &[&Curve]) -> (f64, f64) {
    let fold = |f: fn(&Curve) -> &Vec<f64>, init: f64, pick: fn(f64, f64) -> f64| {
        curves.iter().flat_map(|c| f(c).iter().copied()).filter(|v| v.is_finite()).fold(init, pick)
    };
    let (m0, m1) = (fold(|c| &c.mean, f64::INFINITY, f64::min), fold(|c| &c.mean, f64::NEG_INFINITY, f64::max));
    // Flat means (InvertedPendulum at 1000 on every seed) leave nothing to cut the band to.
    let reach = if m1 > m0 { (m1 - m0) * 0.25 } else { f64::INFINITY };
    let (y0, y1) = (fold(|c| &c.lo, m0, f64::min).max(m0 - reach), fold(|c| &c.hi, m1, f64::max).min(m1 + reach));
    let pad = if y1 > y0 { (y1 - y0) * 0.05 } else { y0.abs().max(1.0) * 0.05 };
    (y0 - pad, y1 + pad)
}

type DrawResult<DB> = std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    envs: &[&str],
    grid: (usize, usize),
    curves: &[Curve],
    metric: &str,
    x_axis: XAxis,
    each: bool,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(TITLE_HEIGHT);
    let what = if each { "one curve per run" } else { "mean over seeds; band: 95% CI (Student t over seeds)" };
    title.titled(&format!("{metric}: {what}"), ("sans-serif", 15))?;
    let x_desc = match x_axis {
        XAxis::Steps => "env steps",
        XAxis::Wall => "wall-clock hours",
    };
    let mut labels: Vec<&str> = Vec::new();
    for c in curves {
        if !labels.contains(&c.label.as_str()) {
            labels.push(&c.label);
        }
    }
    for (env, panel) in envs.iter().zip(body.split_evenly(grid)) {
        let (panel, legend) = panel.split_vertically(PANEL.1);
        let mine: Vec<&Curve> = curves.iter().filter(|c| c.env == *env).collect();
        let xs = || mine.iter().flat_map(|c| c.x.iter().copied()).filter(|v| v.is_finite());
        let (x0, x1) = (xs().fold(0.0, f64::min), xs().fold(f64::NEG_INFINITY, f64::max));
        let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
        let (y0, y1) = y_range(&mine);
        let mut chart = ChartBuilder::on(&panel)
            .caption(*env, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(metric)
            .x_labels(6)
            .y_labels(6)
            .x_label_formatter(&|v| match x_axis {
                XAxis::Steps if *v >= 1000.0 => format!("{:.0}k", v / 1000.0),
                XAxis::Steps => format!("{v:.0}"),
                XAxis::Wall => format!("{v:.2}"),
            })
            .y_label_formatter(&|v| match (y1 - y0).abs() {
                s if s >= 20.0 => format!("{v:.0}"),
                s if s >= 2.0 => format!("{v:.1}"),
                _ => format!("{v:.3}"),
            })
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(215, 215, 215))
            .label_style(("sans-serif", 13))
            .draw()?;
        // Many overlapping bands at 0.2 turn to one grey: lighter the more curves a panel holds.
        let band_alpha = if mine.len() > 4 { 0.08 } else { 0.2 };
        for (i, c) in mine.iter().enumerate() {
            // A curve's colour and dash follow its label, the same in every panel.
            let style = labels.iter().position(|l| *l == c.label).unwrap_or(i);
            let (r, g, b) = COLORS[style % COLORS.len()];
            let color = RGBColor(r, g, b).to_rgba();
            if c.seeds > 1 {
                let band: Vec<(f64, f64)> =
                    c.x.iter()
                        .zip(&c.hi)
                        .chain(c.x.iter().zip(&c.lo).rev())
                        .map(|(&x, &y)| (x, y.clamp(y0, y1)))
                        .collect();
                chart.draw_series(std::iter::once(Polygon::new(band, color.mix(band_alpha).filled())))?;
            }
            let points = c.x.iter().copied().zip(c.mean.iter().copied());
            let y = 6 + LEGEND_LINE as i32 * i as i32;
            let sample = [(72, y + 8), (92, y + 8)];
            if let Some((len, gap)) = dash(style) {
                chart.draw_series(DashedLineSeries::new(points, len, gap, color.stroke_width(2)))?;
                legend.draw(&DashedPathElement::new(sample, len, gap, color.stroke_width(2)))?;
            } else {
                chart.draw_series(LineSeries::new(points, color.stroke_width(2)))?;
                legend.draw(&PathElement::new(sample.to_vec(), color.stroke_width(2)))?;
            }
            legend.draw(&Text::new(format!("{} (n = {})", c.label, c.seeds), (98, y), ("sans-serif", 13)))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(env: &str, label: &str, steps: &[usize], values: &[f64]) -> Run {
        Run {
            dir: PathBuf::new(),
            env: env.into(),
            label: label.into(),
            seed: None,
            steps: steps.to_vec(),
            wall_s: steps.iter().map(|&s| s as f64 / 100.0).collect(),
            values: values.to_vec(),
        }
    }

    /// Three seeds of one curve: the mean and the t-interval at each step; a seed that stopped
    /// early leaves the later points to the others; groups split by env and label.
    /// Two runs of one seed in one curve are not two seeds: the longer stays, the other is
    /// labelled with its directory; other seeds, other labels and other envs are left alone.
    #[test]
    fn a_seed_repeated_in_a_curve_gets_its_own() {
        let at = |dir: &str, env: &str, seed: u64, last: usize| Run {
            dir: PathBuf::from("results/e").join(dir),
            seed: Some(seed),
            ..run(env, "otr [ent]", &[last], &[1.0])
        };
        let mut runs = vec![
            at("otr-ent-s1", "E", 1, 50_000),
            at("otr-ent300-s1", "E", 1, 300_000),
            at("otr-ent300-s2", "E", 2, 300_000),
            at("otr-ent300z3-s1", "E", 1, 300_000),
            at("other-s1", "F", 1, 50_000),
        ];
        keep_seeds_apart(&mut runs.iter_mut().collect::<Vec<_>>());
        let labels: Vec<&str> = runs.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(
            labels,
            ["otr [ent] otr-ent-s1", "otr [ent]", "otr [ent]", "otr [ent] otr-ent300z3-s1", "otr [ent]"]
        );
        let curves = curves(&runs, XAxis::Steps, false);
        let e: Vec<(&str, usize)> =
            curves.iter().filter(|c| c.env == "E").map(|c| (c.label.as_str(), c.seeds)).collect();
        assert_eq!(e, [("otr [ent]", 2), ("otr [ent] otr-ent-s1", 1), ("otr [ent] otr-ent300z3-s1", 1)]);
    }

    /// The y range follows the means: a band inside a quarter of their range is shown whole, a
    /// wider one is cut there (and padded 5% either way).
    #[test]
    fn y_range_follows_the_means_not_a_wide_band() {
        let curve = |mean: &[f64], half: f64| Curve {
            env: "E".into(),
            label: "a".into(),
            seeds: 3,
            x: (0..mean.len()).map(|i| i as f64).collect(),
            mean: mean.to_vec(),
            lo: mean.iter().map(|m| m - half).collect(),
            hi: mean.iter().map(|m| m + half).collect(),
        };
        let (narrow, wide) = (curve(&[0.0, 1000.0], 100.0), curve(&[0.0, 1000.0], 5000.0));
        let close = |(a, b): (f64, f64), (c, d): (f64, f64)| (a - c).abs() < 1e-9 && (b - d).abs() < 1e-9;
        assert!(close(y_range(&[&narrow]), (-100.0 - 60.0, 1100.0 + 60.0)), "{:?}", y_range(&[&narrow]));
        assert!(close(y_range(&[&wide]), (-250.0 - 75.0, 1250.0 + 75.0)), "{:?}", y_range(&[&wide]));
        // Flat means: the band whole; flat and bandless: 5% of the value either way.
        let (flat, flat_band) = (curve(&[1000.0, 1000.0], 0.0), curve(&[1000.0, 1000.0], 10.0));
        assert!(close(y_range(&[&flat]), (950.0, 1050.0)), "{:?}", y_range(&[&flat]));
        assert!(close(y_range(&[&flat_band]), (990.0 - 1.0, 1010.0 + 1.0)), "{:?}", y_range(&[&flat_band]));
    }

    /// The first ten curves are solid, each later round of ten dashed unlike the round before.
    #[test]
    fn every_round_of_the_palette_has_its_own_dash() {
        assert_eq!((dash(0), dash(9)), (None, None));
        assert_eq!((dash(10), dash(19), dash(20)), (Some((4, 4)), Some((4, 4)), Some((8, 4))));
    }

    /// A run on rapier is its own curve; the default physics, named or not, is not marked.
    #[test]
    fn runs_on_another_physics_are_labelled() {
        let cfg = |k: &str| -> toml::Value { toml::from_str(k).unwrap() };
        assert_eq!(physics_label("td3".into(), &cfg("[env_kwargs]\nphysics = \"rapier\"")), "td3 on rapier");
        assert_eq!(physics_label("td3".into(), &cfg("[env_kwargs]\nphysics = \"mujoco\"")), "td3");
        assert_eq!(physics_label("otr [tr]".into(), &cfg("[env_kwargs]")), "otr [tr]");
    }

    #[test]
    fn curves_are_means_with_student_t_intervals() {
        let runs = [
            run("A-v4", "sac", &[1000, 2000], &[1.0, 10.0]),
            run("A-v4", "sac", &[1000, 2000], &[2.0, 20.0]),
            run("A-v4", "sac", &[1000], &[3.0]),
            run("A-v4", "td3", &[1000], &[5.0]),
            run("B-v4", "sac", &[1000], &[7.0]),
        ];
        let c = curves(&runs, XAxis::Steps, false);
        assert_eq!(
            c.iter().map(|c| (c.env.as_str(), c.label.as_str(), c.seeds)).collect::<Vec<_>>(),
            [("A-v4", "sac", 3), ("A-v4", "td3", 1), ("B-v4", "sac", 1)]
        );
        let sac = &c[0];
        assert_eq!((sac.x.as_slice(), sac.mean.as_slice()), (&[1000.0, 2000.0][..], &[2.0, 15.0][..]));
        // n = 3 at 1000: sd 1, half-width t(2) / sqrt(3); n = 2 at 2000: sd 7.07, t(1) * 5.
        assert!((sac.hi[0] - 2.0 - 4.303 / 3f64.sqrt()).abs() < 1e-12);
        assert!((sac.hi[1] - 15.0 - 12.706 * 5.0).abs() < 1e-9 && (sac.lo[1] - 15.0 + 12.706 * 5.0).abs() < 1e-9);
        assert_eq!((c[1].lo[0], c[1].hi[0]), (5.0, 5.0), "one seed: no interval");
        let wall = curves(&runs[..2], XAxis::Wall, false);
        let mut named = runs[..2].to_vec();
        (named[0].dir, named[1].dir) = ("r/sac-s1".into(), "r/sac-s2".into());
        let each = curves(&named, XAxis::Steps, true);
        assert_eq!(
            each.iter().map(|c| (c.label.as_str(), c.seeds)).collect::<Vec<_>>(),
            [("sac sac-s1", 1), ("sac sac-s2", 1)]
        );
        assert_eq!(each[1].mean, [2.0, 20.0]);
        assert!((wall[0].x[1] - 20.0 / 3600.0).abs() < 1e-12, "hours");
        assert!((t975(40) - 2.021).abs() < 2e-3 && (t975(120) - 1.980).abs() < 2e-3);
    }
}
