//! The rapier engine (issue 15) against real MuJoCo, through the env as a user picks it:
//! `robots::make(id, {"physics": "rapier"})` replays each line of a committed mujoco 4.0.1 trace
//! from the line's state with its action (`rl replay --trace T --kwargs '{"physics":"rapier"}'
//! --report` is the same computation). The figures are printed (`-- --nocapture`); the bounds
//! are 2x what was measured on 2026-12-18 (AMD EPYC Zen 1), so that a change that moves the
//! engine further from MuJoCo fails.

use robots::trace::{fidelity, replay_onestep, Fidelity, Trace};
use serde_json::json;

fn kwargs(v: serde_json::Value) -> serde_json::Map<String, serde_json::Value> {
    v.as_object().unwrap().clone()
}

/// One-step fidelity of `id` on rapier, with the trace header's kwargs plus `extra`.
fn report(id: &str, extra: serde_json::Value) -> Fidelity {
    let path = format!("{}/tests/data/{id}.trace.jsonl.gz", env!("CARGO_MANIFEST_DIR"));
    let (trace, _) = Trace::read(&path).unwrap();
    let mut k = trace.header.kwargs.clone();
    k.insert("physics".into(), "rapier".into());
    k.extend(kwargs(extra));
    let mut env = robots::make(id, &k).unwrap();
    let ours = replay_onestep(&trace, env.as_mut()).unwrap();
    let f = fidelity(&trace, &ours).unwrap();
    eprintln!(
        "{id} on rapier: next_qpos max-error median {:.2e}, p95 {:.2e}; constraint-free median {:.2e} ({} lines); qvel RMS/std {:.3}; terminated agreement {:.4}",
        f.qpos_err_median, f.qpos_err_p95, f.free_qpos_err_median, f.free_lines, f.qvel_norm_rms, f.terminated_agreement
    );
    f
}

/// Per id, with the default substeps and the soft limits and contacts mapped from solref/solimp
/// (2026-12-18): next_qpos max-error median and p95 over all lines, the median over
/// constraint-free lines, and next_qvel RMS/std. Issue 15's targets: median <= 1e-3, p95 <= 1e-2,
/// constraint-free <= 1e-4, RMS/std <= 0.1.
const MEASURED: [(&str, f64, f64, f64, f64); 5] = [
    ("InvertedPendulum-v4", 7.36e-4, 1.64e-2, 1.74e-4, 0.140),
    ("Hopper-v4", 2.38e-4, 5.29e-3, 5.07e-5, 0.147),
    ("Walker2d-v4", 5.04e-3, 6.59e-2, 2.67e-4, 0.181),
    ("HalfCheetah-v4", 9.16e-3, 5.23e-2, 3.42e-3, 0.134),
    // Fluid forces from MuJoCo's model, held over the timestep's 16 rapier substeps.
    ("Swimmer-v4", 4.13e-4, 1.96e-3, 4.08e-4, 0.0245),
];

/// Each id within 2x its measured figures (the errors are deterministic; 2x leaves room for a
/// platform's last bits, not for a change that moves the engine away from MuJoCo).
#[test]
fn hinge_and_slide_robots_step_near_mujoco() {
    for (id, median, p95, free, qvel) in MEASURED {
        let f = report(id, json!({}));
        assert!(f.free_lines > 0, "{id}: the trace has constraint-free lines");
        assert!(
            f.qpos_err_median <= 2.0 * median
                && f.qpos_err_p95 <= 2.0 * p95
                && f.free_qpos_err_median <= 2.0 * free
                && f.qvel_norm_rms <= 2.0 * qvel,
            "{id}: {f:?}"
        );
    }
}

/// Hopper-v4 (v4 and v5) meets issue 15's one-step position targets: median, p95 and
/// constraint-free lines, and terminated agreement; its next_qvel RMS/std (0.15) does not yet.
#[test]
fn hopper_meets_the_position_targets() {
    for id in ["Hopper-v4", "Hopper-v5"] {
        let f = report(id, json!({}));
        assert!(
            f.qpos_err_median <= 1e-3
                && f.qpos_err_p95 <= 1e-2
                && f.free_qpos_err_median <= 1e-4
                && f.terminated_agreement >= 0.99,
            "{id}: {f:?}"
        );
    }
}

/// `rapier_substeps` reaches the engine: one substep instead of RK4's default 16 moves Hopper's
/// constraint-free lines away from MuJoCo's RK4 (measured 8e-4 at 1 substep, 5e-5 at 16).
#[test]
fn substeps_are_a_parameter() {
    let one = report("Hopper-v4", json!({"rapier_substeps": 1}));
    assert!(one.free_qpos_err_median > 4e-4, "{one:?}");
}

/// A model with a free root is refused with its joint's name, not stepped wrongly; a physics
/// that does not exist, and substeps without rapier, are errors naming the keyword.
#[test]
fn bad_physics_choices_are_errors() {
    let err = |id: &str, k: serde_json::Value| robots::make(id, &kwargs(k)).err().expect("refused").to_string();
    let e = err("Ant-v4", json!({"physics": "rapier"}));
    assert!(e.contains("free joint") && e.contains("root"), "{e}");
    let e = err("Hopper-v4", json!({"physics": "bullet"}));
    assert!(e.contains("'physics'") && e.contains("bullet"), "{e}");
    let e = err("Hopper-v4", json!({"rapier_substeps": 4}));
    assert!(e.contains("'rapier_substeps'") && e.contains("rapier"), "{e}");
    let e = err("Hopper-v4", json!({"physics": "rapier", "rapier_substeps": 0}));
    assert!(e.contains("'rapier_substeps'"), "{e}");
}

/// An env on rapier is a full env: reset is seeded, a clone steps as the original does (its
/// rapier world is copied, not shared), and the default physics is MuJoCo's.
#[test]
fn rapier_envs_reset_clone_and_step() {
    let mut a = robots::make("Hopper-v4", &kwargs(json!({"physics": "rapier"}))).unwrap();
    let mut m = robots::make_default("Hopper-v4").unwrap();
    assert_eq!(a.reset(Some(3)).0, m.reset(Some(3)).0, "same reset state on both engines");
    let mut b = a.clone_box();
    let act = [0.3, -0.2, 0.5];
    let (sa, sb, sm) = (a.step(&act).unwrap(), b.step(&act).unwrap(), m.step(&act).unwrap());
    assert_eq!(sa.obs, sb.obs);
    assert_ne!(sa.obs, sm.obs, "the two engines differ in the last bits at least");
    let diff = sa.obs.iter().zip(&sm.obs).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(diff < 0.05, "one step from a standing start stays near MuJoCo's: {diff}");
    for _ in 0..50 {
        a.step(&act).unwrap();
    }
    assert_ne!(a.state(), b.state(), "the clone is independent");
}
