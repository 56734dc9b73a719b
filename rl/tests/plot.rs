//! `rl plot`: the curves drawn pass through the means of the runs' rows (checked in the SVG's own
//! coordinates, up to the chart's affine map, to the pixel), a group of several seeds gets its
//! confidence band and a single seed none, PNG output is an image of the panel grid's size, and
//! bad input is an error naming the file or column.

use std::path::{Path, PathBuf};
use std::process::Command;

fn rl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rl")).args(args).output().expect("rl runs")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rl-plot-{}", std::process::id())).join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A run directory with `values` at steps 1000, 2000, ... (other columns arbitrary), of the seed
/// its name ends with (`sac-s2`: seed 2; 1 otherwise).
fn fake_run(name: &str, env: &str, algo: &str, values: &[f64]) -> PathBuf {
    let d = tmp(name);
    let seed: u64 = name.rsplit("-s").next().and_then(|s| s.parse().ok()).unwrap_or(1);
    std::fs::write(d.join("config.toml"), format!("env = \"{env}\"\nalgo = \"{algo}\"\nseed = {seed}\n")).unwrap();
    let mut csv = String::from("step,wall_s,eval_mean,eval_std\n");
    for (i, v) in values.iter().enumerate() {
        csv.push_str(&format!("{},{},{v},0\n", (i + 1) * 1000, (i + 1) * 10));
    }
    std::fs::write(d.join("metrics.csv"), csv).unwrap();
    d
}

/// (stroke colour, points) of every polyline in `svg` with more than two points.
fn polylines(svg: &str) -> Vec<(String, Vec<(f64, f64)>)> {
    svg.split("<polyline")
        .skip(1)
        .filter_map(|p| {
            let attr = |k: &str| p.split(&format!("{k}=\"")).nth(1).map(|r| r.split('"').next().unwrap().to_string());
            let pts: Vec<(f64, f64)> = attr("points")?
                .split_whitespace()
                .map(|xy| {
                    let (x, y) = xy.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect();
            (pts.len() > 2).then(|| (attr("stroke").unwrap().to_ascii_lowercase(), pts))
        })
        .collect()
}

/// `got` is `want` under one affine map, to within a pixel of rounding.
fn affine(got: &[f64], want: &[f64]) -> bool {
    let (g0, w0) = (got[0], want[0]);
    let (gn, wn) = (got[got.len() - 1], want[want.len() - 1]);
    let scale = (gn - g0) / (wn - w0);
    got.iter().zip(want).all(|(g, w)| (g - (g0 + (w - w0) * scale)).abs() <= 1.0)
}

#[test]
fn curves_pass_through_the_means_and_bands_mark_several_seeds() {
    let a = fake_run("sac-s1", "Toy-v0", "sac", &[0.0, 100.0, 400.0, 300.0, 1000.0]);
    let b = fake_run("sac-s2", "Toy-v0", "sac", &[100.0, 300.0, 200.0, 500.0, 800.0]);
    let c = fake_run("td3-s1", "Toy-v0", "td3", &[50.0, 60.0, 900.0]);
    let out = tmp("out").join("curves.svg");
    let r =
        rl(&["plot", a.to_str().unwrap(), b.to_str().unwrap(), c.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let svg = std::fs::read_to_string(&out).unwrap();
    let lines = polylines(&svg);
    assert_eq!(lines.len(), 2, "one mean line per group: {lines:?}");
    // sac is the first group (blue), td3 the second (orange).
    let (sac, td3) = (&lines[0], &lines[1]);
    assert_eq!((sac.0.as_str(), td3.0.as_str()), ("#1f77b4", "#ff7f0e"));
    let steps = [1000.0, 2000.0, 3000.0, 4000.0, 5000.0];
    let mean = [50.0, 200.0, 300.0, 400.0, 900.0];
    let (xs, ys): (Vec<f64>, Vec<f64>) = sac.1.iter().copied().unzip();
    assert!(affine(&xs, &steps) && affine(&ys, &mean), "sac's line {:?}", sac.1);
    let (txs, tys): (Vec<f64>, Vec<f64>) = td3.1.iter().copied().unzip();
    assert!(affine(&txs, &steps[..3]) && affine(&tys, &[50.0, 60.0, 900.0]), "td3's line {:?}", td3.1);
    // Both lines share the chart's map: td3's x pixels are sac's first three.
    assert!(txs.iter().zip(&xs).all(|(t, s)| (t - s).abs() <= 1.0));
    assert_eq!(svg.matches("<polygon").count(), 1, "a band for sac's two seeds, none for td3's one");
    assert!(svg.contains("sac (n = 2)") && svg.contains("td3 (n = 1)") && svg.contains("Toy-v0"));
    assert!(svg.contains("Student t"), "the figure says what its band is");

    let png = tmp("out").join("curves.png");
    let r = rl(&["plot", a.to_str().unwrap(), "--out", png.to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let (w, h) =
        (u32::from_be_bytes(bytes[16..20].try_into().unwrap()), u32::from_be_bytes(bytes[20..24].try_into().unwrap()));
    let legend = rl::plot::legend_height(1);
    assert_eq!((w, h), (rl::plot::PANEL.0, rl::plot::PANEL.1 + legend + 30), "one panel, its legend and the title");
}

/// Past ten groups the colours come round again, dashed: the eleventh group has the first's
/// colour and is drawn in dashes (short pieces), not as one line.
#[test]
fn the_eleventh_group_repeats_a_colour_dashed() {
    let dirs: Vec<PathBuf> = (0..11)
        .map(|k| fake_run(&format!("g{k:02}-s1"), "Toy-v0", &format!("g{k:02}"), &[0.0, 100.0 + k as f64, 50.0, 300.0]))
        .collect();
    let out = tmp("out11").join("curves.svg");
    let mut args: Vec<&str> = vec!["plot"];
    args.extend(dirs.iter().map(|d| d.to_str().unwrap()));
    args.extend(["--out", out.to_str().unwrap()]);
    let r = rl(&args);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let svg = std::fs::read_to_string(&out).unwrap();
    let lines = polylines(&svg);
    // A solid line has the runs' four points; a dash has two, or three where it turns a corner.
    let solid: Vec<_> = lines.iter().filter(|l| l.1.len() == 4).collect();
    assert_eq!(solid.len(), 10, "ten solid lines; the eleventh is dashed");
    assert_eq!(solid.iter().filter(|l| l.0 == "#1f77b4").count(), 1, "the first group's line");
    let dashes =
        svg.split("<polyline").skip(1).filter(|p| p.to_ascii_lowercase().contains("stroke=\"#1f77b4\"")).count();
    assert!(dashes > 10, "the eleventh group's dashes and legend in the first colour: {dashes} pieces");
}

#[test]
fn bad_input_names_the_file_or_column() {
    let good = fake_run("good", "Toy-v0", "sac", &[1.0, 2.0]);
    let empty = tmp("no-metrics");
    std::fs::write(empty.join("config.toml"), "env = \"Toy-v0\"\nalgo = \"sac\"\n").unwrap();
    let out = tmp("bad").join("x.svg");
    let o = out.to_str().unwrap();
    let cases: Vec<(Vec<&str>, Vec<String>)> = vec![
        (
            vec!["plot", empty.to_str().unwrap(), "--out", o],
            vec![Path::new(&empty).join("metrics.csv").display().to_string()],
        ),
        (
            vec!["plot", good.to_str().unwrap(), "--metric", "nope", "--out", o],
            vec!["\"nope\"".into(), "metrics.csv".into()],
        ),
        (
            vec!["plot", good.to_str().unwrap(), "--out", "/tmp/x.jpeg"],
            vec!["/tmp/x.jpeg".into(), ".svg or .png".into()],
        ),
    ];
    for (args, want) in cases {
        let r = rl(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && !err.contains("panicked"), "rl {args:?}: {err}");
        for w in want {
            assert!(err.contains(&w), "rl {args:?}: the error does not name {w:?}: {err}");
        }
    }
    assert!(!out.exists());
}
