//! The rapier engine (`sim::rapier_engine`, issue 15's first part) against real MuJoCo: from
//! each line's state of a committed mujoco 4.0.1 trace, `frame_skip` rapier steps with the line's
//! action, compared with MuJoCo's next state. The figures are printed (`-- --nocapture`); the
//! bounds are 2x what was measured on 2026-12-18 (AMD EPYC Zen 1), so that a change that moves the
//! engine further from MuJoCo fails; on contact lines they are far from issue 15's targets (this
//! engine has no calibration yet).

use robots::trace::Trace;
use sim::rapier_engine::RapierEngine;

/// Per-line max |next_qpos error|, and whether the line had no active constraint before or after.
fn onestep(id: &str, substeps: usize) -> Vec<(f64, bool)> {
    let path = format!("{}/tests/data/{id}.trace.jsonl.gz", env!("CARGO_MANIFEST_DIR"));
    let (trace, env): (Trace, _) = Trace::read(&path).unwrap();
    let model = env.model();
    let frame_skip = (env.dt() / model.opt.timestep).round() as usize;
    let mut engine = RapierEngine::new(model, substeps).unwrap();
    let (mut q, mut v) = (vec![0.0; model.nq], vec![0.0; model.nv]);
    trace
        .lines
        .iter()
        .map(|l| {
            engine.set_state(model, &l.qpos, &l.qvel);
            for _ in 0..frame_skip {
                engine.step(model, &l.action);
            }
            engine.state(model, &mut q, &mut v);
            let err = q.iter().zip(&l.next_qpos).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            (err, l.nefc.unwrap_or(1) == 0 && l.next_nefc.unwrap_or(1) == 0)
        })
        .collect()
}

fn quantile(mut v: Vec<f64>, p: f64) -> f64 {
    assert!(!v.is_empty());
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// (median, p95) over all lines and the median over constraint-free lines.
fn figures(id: &str, substeps: usize) -> (f64, f64, Option<f64>) {
    let e = onestep(id, substeps);
    let all: Vec<f64> = e.iter().map(|x| x.0).collect();
    let free: Vec<f64> = e.iter().filter(|x| x.1).map(|x| x.0).collect();
    let f = (!free.is_empty()).then(|| quantile(free.clone(), 0.5));
    let (m, p) = (quantile(all.clone(), 0.5), quantile(all, 0.95));
    eprintln!("{id}, {substeps} substeps: next_qpos max-error median {m:.2e}, p95 {p:.2e}; constraint-free median {f:?} ({} lines)", free.len());
    (m, p, f)
}

/// Per id: (median, p95) of next_qpos max-error over all lines and the median over
/// constraint-free lines, measured with the default substeps (2026-12-18). Issue 15's targets:
/// median <= 1e-3, p95 <= 1e-2, constraint-free <= 1e-4; contacts and limits are uncalibrated.
const MEASURED: [(&str, f64, f64, f64); 4] = [
    ("InvertedPendulum-v4", 7.56e-4, 6.02e-2, 1.78e-4),
    ("Hopper-v4", 4.60e-4, 2.63e-2, 5.07e-5),
    ("Walker2d-v4", 7.82e-2, 1.55, 2.68e-4),
    ("HalfCheetah-v4", 9.31e-3, 5.71e-2, 3.38e-3),
];

/// Each id within 2x its measured figures (the errors are deterministic; 2x leaves room for a
/// platform's last bits, not for a change that moves the engine away from MuJoCo).
#[test]
fn planar_robots_step_near_mujoco() {
    for (id, median, p95, free) in MEASURED {
        let path = format!("{}/tests/data/{id}.trace.jsonl.gz", env!("CARGO_MANIFEST_DIR"));
        let (_, env) = Trace::read(&path).unwrap();
        let substeps = sim::rapier_engine::default_substeps(env.model());
        let (m, p, f) = figures(id, substeps);
        let f = f.expect("the trace has constraint-free lines");
        assert!(m <= 2.0 * median && p <= 2.0 * p95 && f <= 2.0 * free, "{id}: {m:.3e} / {p:.3e} / {f:.3e}");
    }
}

/// Hopper-v4 meets issue 15's one-step targets where no contact acts (constraint-free lines) and
/// in the median over all lines; its p95 (contact lines) does not yet.
#[test]
fn hopper_meets_the_constraint_free_and_median_targets() {
    let (median, _, free) = figures("Hopper-v4", 16);
    assert!(median <= 1e-3 && free.unwrap() <= 1e-4, "median {median:.3e}, constraint-free {free:?}");
}

/// A model with a free root is refused with its joint's name, not stepped wrongly.
#[test]
fn free_roots_are_refused_by_name() {
    let path = format!("{}/tests/data/Ant-v4.trace.jsonl.gz", env!("CARGO_MANIFEST_DIR"));
    let (_, env) = Trace::read(&path).unwrap();
    let err = RapierEngine::new(env.model(), 4).err().expect("refused").to_string();
    assert!(err.contains("free joint"), "{err}");
}
