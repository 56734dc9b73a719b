//! The rapier engine (issue 15) against real MuJoCo, through the env as a user picks it:
//! `robots::make(id, {"physics": "rapier"})` replays each line of a committed mujoco 4.0.1 trace
//! from the line's state with its action (`rl replay --trace T --kwargs '{"physics":"rapier"}'
//! --report` is the same computation). The figures are printed (`-- --nocapture`); the bounds
//! are 2x what was measured (`MEASURED`, its date and machine there), so that a change that moves the
//! engine further from MuJoCo fails.

use robots::trace::{fidelity, replay_onestep, replay_rollout, Fidelity, Trace};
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

/// Per id, with the robot's rapier settings (its sidecar's `[rapier]` table: stepping, substeps,
/// sweeps and position integration, chosen on the replay grids, docs/measurements.md
/// 2026-12-24), rapier's soft constraints without their stabilization pass, the
/// velocity-product forces explicit, MuJoCo's joint-limit rows and MuJoCo's contact rows (vendor
/// patches 0001-0004), the mass matrix along the tree, on MuJoCo's Euler the damping after the
/// constraints (0005, 0007) and on MuJoCo's RK4 MuJoCo's tableau over one-substep stages
/// (`"rapier_stepping": "rk4"`, 0008; all but Hopper): next_qpos max-error median and p95 over
/// all lines, the median over constraint-free lines, and next_qvel RMS/std (2026-12-24, AMD
/// EPYC Zen 3). Issue 44's targets: median <= 1e-3, p95 <= 1e-2, constraint-free <= 1e-5
/// (HalfCheetah 1e-9), RMS/std <= 0.05.
const MEASURED: [(&str, f64, f64, f64, f64); 7] = [
    // RK4, 4 sweeps (8 substeps, trapezoid, before: 2.6e-5, 1.8e-3, 3.4e-5, 0.038).
    ("InvertedPendulum-v4", 2.78e-17, 4.44e-16, 6.94e-18, 1.0e-11),
    // 4 substeps, 4 sweeps, trapezoid (rapier's contacts: 1.2e-4, 2.2e-3, 9.7e-7, 0.068; RK4 at
    // 10 sweeps: 3.4e-13, 1.2e-8, 8.9e-14, 1.5e-7, at a third of the speed).
    ("Hopper-v4", 2.19e-06, 9.06e-05, 9.73e-07, 0.00438),
    // RK4, 10 sweeps (2 substeps, 10 sweeps, trapezoid, before: 3.3e-4, 4.6e-3, 7.3e-5, 0.016;
    // rapier's contacts: 8.2e-4, 1.5e-2, 7.3e-5, 0.062).
    ("Walker2d-v4", 8.9e-12, 2.0e-04, 3.3e-12, 0.0027),
    // 1 substep, 100 sweeps, Euler positions, the damping after the constraints (patch 0007;
    // with it inside them, 10 sweeps: 4.6e-4, 2.5e-2, 2.4e-11, 0.038): constraint-free, MuJoCo's
    // Euler to round-off (3.4e-3 with rapier's semi-implicit Coriolis); rapier's contacts:
    // 6.4e-3, 4.9e-2, 0.135.
    ("HalfCheetah-v4", 1.50e-11, 1.01e-07, 2.42e-11, 1.01e-05),
    // RK4, 1 sweep, the fluid's forces at each stage's state (4 substeps, trapezoid, the forces
    // held over the timestep, before: 2.0e-4, 1.4e-3, 1.9e-4, 0.013).
    ("Swimmer-v4", 4.0e-13, 2.8e-12, 4.0e-13, 3.8e-11),
    // Free roots: rapier's free root at the torso's centre of mass. Ant: RK4, 10 sweeps (8
    // substeps, 1 sweep, trapezoid, before: 3.5e-3, 1.6e-2, 7.0e-5, 0.095; rapier's contacts:
    // 6.6e-3, 2.7e-2, 2.8e-3, 0.184); Humanoid: RK4, 10 sweeps (16 substeps, 30 sweeps,
    // trapezoid, before: 5.2e-4, 2.1e-3, 4.3e-4, 0.022; rapier's contacts: 4.8e-3, 2.4e-2,
    // 4.3e-4, 0.125).
    ("Ant-v4", 3.3e-08, 1.5e-04, 1.0e-12, 0.0058),
    ("Humanoid-v4", 1.3e-06, 5.5e-04, 1.3e-11, 0.0059),
];

/// Open loop on rapier, as `rl replay --mode rollout --report` measures it: each trace episode
/// replayed from its first state with the trace's actions, the largest |error| of qpos[0..3]
/// (the root's x, z and angle) at the 25th step over the episodes.
fn open_loop_25(id: &str) -> f64 {
    let path = format!("{}/tests/data/{id}.trace.jsonl.gz", env!("CARGO_MANIFEST_DIR"));
    let (trace, _) = Trace::read(&path).unwrap();
    let mut k = trace.header.kwargs.clone();
    k.insert("physics".into(), "rapier".into());
    let mut env = robots::make(id, &k).unwrap();
    let rolled = replay_rollout(&trace, env.as_mut()).unwrap();
    let (mut worst, mut step, mut episode) = (0.0f64, 0, None);
    for (line, ours) in trace.lines.iter().zip(&rolled) {
        if episode != Some(line.episode) {
            (episode, step) = (Some(line.episode), 0);
        }
        step += 1;
        if step == 25 {
            worst = (0..3).map(|i| (line.next_qpos[i] - ours.next_qpos[i]).abs()).fold(worst, f64::max);
        }
    }
    eprintln!("{id} on rapier: open loop, qpos[0..3] at step 25, max |error| {worst:.2e}");
    worst
}

/// Issue 44's open-loop target, within 1e-2 at 25 steps, on Hopper, Walker2d, HalfCheetah and
/// Swimmer (measured 2026-12-24, seventh session: Hopper-v4 3.4e-3 on its substeps, Walker2d-v4
/// 1.3e-3 and Swimmer-v4 3.2e-11 on RK4 stepping, before it 6.1e-2 and 6.7e-3; HalfCheetah-v4
/// 2.4e-3 at its 100 sweeps, 2.6e-2 at 30). Bounds at the target: the motion is chaotic beyond
/// (HalfCheetah 0.3 at 50 steps).
#[test]
fn open_loop_stays_near_mujoco_for_25_steps() {
    for id in ["Hopper-v4", "Walker2d-v4", "Swimmer-v4", "HalfCheetah-v4"] {
        let e = open_loop_25(id);
        assert!(e < 1e-2, "{id}: open loop {e:e} from MuJoCo at step 25");
    }
}

/// Each id within 2x its measured figures (the errors are deterministic; 2x leaves room for a
/// platform's last bits, not for a change that moves the engine away from MuJoCo).
#[test]
fn every_robot_steps_near_mujoco() {
    for (id, median, p95, free, qvel) in MEASURED {
        let f = report(id, json!({}));
        assert!(f.free_lines > 0, "{id}: the trace has constraint-free lines");
        // Round-off figures get a floor: their last bits are a platform's.
        let bound = |x: f64| 2.0 * x + 1e-14;
        assert!(
            f.qpos_err_median <= bound(median)
                && f.qpos_err_p95 <= bound(p95)
                && f.free_qpos_err_median <= bound(free)
                && f.qvel_norm_rms <= 2.0 * qvel + 1e-9
                && f.terminated_agreement >= 0.99,
            "{id}: {f:?}"
        );
    }
}

/// Hopper (v4 and v5) meets every one-step target of issue 15: median, p95, constraint-free
/// lines, next_qvel RMS/std and terminated agreement.
#[test]
fn hopper_meets_the_one_step_targets() {
    for id in ["Hopper-v4", "Hopper-v5"] {
        let f = report(id, json!({}));
        assert!(
            f.qpos_err_median <= 1e-3
                && f.qpos_err_p95 <= 1e-2
                && f.free_qpos_err_median <= 1e-4
                && f.qvel_norm_rms <= 0.1
                && f.terminated_agreement >= 0.99,
            "{id}: {f:?}"
        );
    }
}

/// Ant's observation with contact forces (`use_contact_forces`) on rapier: cfrc_ext comes from
/// rapier's contact impulses, on the bodies MuJoCo has them on. Measured 2026-12-24 on the
/// committed trace (40,320 entries), as (non-zero in both, in MuJoCo's only, in rapier's only,
/// cosine similarity): rapier's contacts (`"rapier_contacts": "soft"`) 1,980, 60, 1,350, 0.69
/// (its speculative rows touch down in more lines); MuJoCo's rows 1,866, 174, 606, 0.79; with
/// RK4 stepping (seventh session) rapier's contacts 2,016, 24, 1,506, 0.72, MuJoCo's rows
/// 1,998, 42, 36, 0.98 (the impulses are the last stage's, as MuJoCo's forces are).
#[test]
fn ant_contact_forces_come_from_rapier_contacts() {
    let path = format!("{}/tests/data/Ant-v4.contact_forces.trace.jsonl.gz", env!("CARGO_MANIFEST_DIR"));
    let (trace, _) = Trace::read(&path).unwrap();
    for contacts in ["soft", "mujoco"] {
        let mut k = trace.header.kwargs.clone();
        k.insert("physics".into(), "rapier".into());
        k.insert("rapier_contacts".into(), contacts.into());
        let mut env = robots::make("Ant-v4", &k).unwrap();
        let ours = replay_onestep(&trace, env.as_mut()).unwrap();
        let (mut both, mut theirs_only, mut ours_only, mut products, mut norms) = (0, 0, 0, 0.0, [0.0, 0.0]);
        for (line, mine) in trace.lines.iter().zip(&ours) {
            let (a, b) = (&line.next_obs[27..], &mine.next_obs[27..]);
            assert_eq!(a.len(), b.len());
            for (x, y) in a.iter().zip(b) {
                match (*x != 0.0, *y != 0.0) {
                    (true, true) => both += 1,
                    (true, false) => theirs_only += 1,
                    (false, true) => ours_only += 1,
                    _ => {}
                }
                products += x * y;
                norms[0] += x * x;
                norms[1] += y * y;
            }
        }
        let cosine = products / (norms[0] * norms[1]).sqrt();
        eprintln!(
            "Ant-v4 cfrc_ext on rapier ({contacts} contacts): both {both}, MuJoCo only {theirs_only}, rapier only {ours_only}; cosine {cosine:.3}"
        );
        let (ratio, least_cosine) = if contacts == "soft" { (5, 0.5) } else { (5, 0.6) };
        assert!(
            both > ratio * theirs_only.max(1) && cosine > least_cosine,
            "{contacts}: {both} {theirs_only} {ours_only} {cosine}"
        );
    }
}

/// Issue 44's constraint-free target for HalfCheetah (MuJoCo's Euler): <= 1e-9 with the explicit
/// velocity-product forces, the default; rapier's own semi-implicit integration stays available
/// (`"rapier_coriolis": "implicit"`) and is 1e-3 away.
#[test]
fn half_cheetah_is_mujocos_euler_where_nothing_touches() {
    let explicit = report("HalfCheetah-v4", json!({}));
    assert!(explicit.free_qpos_err_median <= 1e-9, "{explicit:?}");
    let implicit = report("HalfCheetah-v4", json!({"rapier_coriolis": "implicit"}));
    assert!(implicit.free_qpos_err_median > 1e-4, "{implicit:?}");
}

/// The constraint model's share of the error (issue 44, item 3's diagnostic): with the MuJoCo
/// engine's constraint forces at each step's start in place of rapier's limits and contacts
/// (`"rapier_constraints": "mujoco"`), HalfCheetah (MuJoCo's Euler, which holds them over the
/// step too) replays real MuJoCo's trace to round-off on every line (measured median 1.3e-11,
/// p95 7.5e-11), where rapier's own constraints left 7.2e-3; Hopper's median is 5.8e-6 (RK4
/// re-evaluates the forces within the step, the diagnostic holds them), and with MuJoCo's rows
/// inside rapier (patches 0003, 0004), made at every substep as RK4 remakes them at every stage,
/// the engine's own is below it (2.2e-6; rapier's soft rows left 1.9e-4).
#[test]
fn mujocos_constraint_forces_leave_only_the_integration_error() {
    let cheetah = report("HalfCheetah-v4", json!({"rapier_constraints": "mujoco"}));
    assert!(cheetah.qpos_err_p95 <= 1e-9 && cheetah.qvel_norm_rms <= 1e-6, "{cheetah:?}");
    let hopper = report("Hopper-v4", json!({"rapier_constraints": "mujoco"}));
    let own = report("Hopper-v4", json!({}));
    assert!(hopper.qpos_err_median <= 2.0 * 7.5e-6 && own.qpos_err_median < 5.0 * hopper.qpos_err_median, "{hopper:?}");
}

/// `rapier_substeps` and `rapier_positions` reach the engine, and the trapezoid rule (vendor
/// patch 0002) is what lets Hopper drop from 16 substeps: its constraint-free median is 4.0e-6
/// at 1 substep with trapezoid positions, 8.1e-4 with Euler positions at 1 and 5.1e-5 at 16.
#[test]
fn substeps_and_positions_are_parameters() {
    let trapezoid_one = report("Hopper-v4", json!({"rapier_substeps": 1, "rapier_positions": "trapezoid"}));
    let euler_one = report("Hopper-v4", json!({"rapier_substeps": 1, "rapier_positions": "euler"}));
    let euler_sixteen = report("Hopper-v4", json!({"rapier_substeps": 16, "rapier_positions": "euler"}));
    assert!(trapezoid_one.free_qpos_err_median < 1e-5, "{trapezoid_one:?}");
    assert!(euler_one.free_qpos_err_median > 4e-4, "{euler_one:?}");
    assert!(
        euler_sixteen.free_qpos_err_median > 5.0 * trapezoid_one.free_qpos_err_median
            && euler_sixteen.free_qpos_err_median < euler_one.free_qpos_err_median / 8.0,
        "{euler_sixteen:?}"
    );
}

/// `rapier_stepping` reaches the engine: on Ant-v4 (RK4 stepping by its sidecar) rapier's
/// substeps at the robot's earlier 8 substeps, 1 sweep and trapezoid positions replay as they
/// did (median 3.5e-3), and RK4 over one-substep stages at 10 sweeps is MuJoCo's RK4 to the
/// sweeps' convergence (median 3.3e-8, constraint-free 1.0e-12, measured 2026-12-24).
#[test]
fn rk4_stepping_is_mujocos_rk4() {
    let substeps = report(
        "Ant-v4",
        json!({"rapier_stepping": "substeps", "rapier_substeps": 8, "rapier_iterations": 1, "rapier_positions": "trapezoid"}),
    );
    let rk4 = report("Ant-v4", json!({"rapier_stepping": "rk4"}));
    assert!(substeps.qpos_err_median > 1e-3 && substeps.free_qpos_err_median > 1e-5, "{substeps:?}");
    assert!(rk4.qpos_err_median < 1e-6 && rk4.free_qpos_err_median < 1e-10, "{rk4:?}");
}

/// MuJoCo's joint-limit rows (vendor patch 0003, the default) against rapier's soft rows
/// (`"rapier_limits": "soft"`), everything else the default (RK4 stepping on both robots since
/// the seventh session): Ant-v4's median 2.7e-2 -> 3.3e-8 and p95 1.0e-1 -> 1.5e-4,
/// Walker2d-v4's 1.0e-3 -> 8.9e-12 (measured 2026-12-24; on the substeps before, Ant 2.2e-2 ->
/// 3.5e-3 and Walker2d 1.8e-3 -> 3.3e-4).
#[test]
fn mujocos_limit_rows_beat_rapiers_soft_rows() {
    for id in ["Ant-v4", "Walker2d-v4"] {
        let mujoco = report(id, json!({}));
        let soft = report(id, json!({"rapier_limits": "soft"}));
        assert!(
            mujoco.qpos_err_median < soft.qpos_err_median / 2.0 && mujoco.qpos_err_p95 < soft.qpos_err_p95,
            "{id}: {mujoco:?} against {soft:?}"
        );
    }
}

/// On MuJoCo's Euler (HalfCheetah), the damping after the constraints (vendor patch 0007, the
/// default there) against rapier's damping inside them, at the robot's 100 sweeps: the
/// constraints then meet the step MuJoCo's do and the error falls by orders of magnitude
/// (measured 2026-12-24: v4 median 4.5e-4 -> 1.5e-11, p95 2.4e-2 -> 1.0e-7, qvel RMS/std 0.036 ->
/// 1.0e-5; v5 4.6e-4 -> 1.2e-11, 1.9e-2 -> 5.6e-8, 0.036 -> 2.3e-5).
#[test]
fn damping_after_the_constraints_is_mujocos_euler() {
    for id in ["HalfCheetah-v4", "HalfCheetah-v5"] {
        let after = report(id, json!({}));
        let inside = report(id, json!({"rapier_damping": "implicit"}));
        assert!(
            after.qpos_err_median < inside.qpos_err_median / 1e6
                && after.qpos_err_p95 < inside.qpos_err_p95 / 1e4
                && after.qvel_norm_rms < inside.qvel_norm_rms / 1e3,
            "{id}: {after:?} against {inside:?}"
        );
    }
}

/// MuJoCo's contact rows (vendor patch 0004, the default) against rapier's contact constraints
/// (`"rapier_contacts": "soft"`, one sweep per substep as before), everything else the default:
/// on every robot with contacts the median, p95 and qvel RMS/std all fall (measured 2026-12-24,
/// seventh session, medians: Hopper-v4 1.2e-4 -> 2.2e-6, Walker2d-v4 3.3e-5 -> 8.9e-12,
/// HalfCheetah-v4 5.7e-3 -> 1.5e-11, Ant-v4 4.6e-3 -> 3.3e-8, Humanoid-v4 4.3e-3 -> 1.3e-6).
#[test]
fn mujocos_contact_rows_beat_rapiers_contacts() {
    for id in ["Hopper-v4", "Walker2d-v4", "HalfCheetah-v4", "Ant-v4", "Humanoid-v4"] {
        let mujoco = report(id, json!({}));
        let soft = report(id, json!({"rapier_contacts": "soft", "rapier_iterations": 1}));
        assert!(
            mujoco.qpos_err_median < soft.qpos_err_median / 1.5
                && mujoco.qpos_err_p95 < soft.qpos_err_p95
                && mujoco.qvel_norm_rms < soft.qvel_norm_rms / 1.5,
            "{id}: {mujoco:?} against {soft:?}"
        );
    }
}

/// A physics that does not exist, and rapier's settings without rapier or with a value that
/// does not exist, are errors naming the keyword.
#[test]
fn bad_physics_choices_are_errors() {
    let err = |id: &str, k: serde_json::Value| robots::make(id, &kwargs(k)).err().expect("refused").to_string();
    let e = err("Hopper-v4", json!({"physics": "bullet"}));
    assert!(e.contains("'physics'") && e.contains("bullet"), "{e}");
    let e = err("Hopper-v4", json!({"rapier_substeps": 4}));
    assert!(e.contains("'rapier_substeps'") && e.contains("rapier"), "{e}");
    let e = err("Ant-v4", json!({"physics": "rapier", "rapier_substeps": 4}));
    assert!(e.contains("rk4") && e.contains("one rapier substep per stage"), "{e}");
    let e = err("Hopper-v4", json!({"physics": "rapier", "rapier_stepping": "heun"}));
    assert!(e.contains("'rapier_stepping'") && e.contains("substeps, rk4"), "{e}");
    let e = err("Hopper-v4", json!({"physics": "rapier", "rapier_substeps": 0}));
    assert!(e.contains("'rapier_substeps'"), "{e}");
    // Each named choice: refused without rapier, and a value that is none of them names them all.
    let choices = [
        ("rapier_coriolis", "explicit", "semi", "explicit, implicit"),
        ("rapier_mass_matrix", "tree", "sparse", "tree, dense"),
        ("rapier_damping", "implicit", "explicit", "implicit, after-constraints"),
        ("rapier_positions", "trapezoid", "rk4", "euler, trapezoid"),
        ("rapier_constraints", "mujoco", "bullet", "rapier, mujoco"),
        ("rapier_limits", "mujoco", "hard", "soft, mujoco"),
        ("rapier_contacts", "mujoco", "hard", "soft, mujoco"),
    ];
    for (key, good, bad, names) in choices {
        let quoted = format!("'{key}'");
        let e = err("Hopper-v4", json!({ key: good }));
        assert!(e.contains(&quoted) && e.contains("rapier"), "{e}");
        let e = err("Hopper-v4", json!({"physics": "rapier", key: bad}));
        assert!(e.contains(&quoted) && e.contains(names), "{e}");
    }
    let e = err("Hopper-v4", json!({"rapier_iterations": 4}));
    assert!(e.contains("'rapier_iterations'") && e.contains("rapier"), "{e}");
    let e = err("Hopper-v4", json!({"physics": "rapier", "rapier_iterations": 0}));
    assert!(e.contains("'rapier_iterations'") && e.contains("positive integer"), "{e}");
    let e = err("Hopper-v4", json!({"physics": "rapier", "rapier_substeps": 1_000_000_000_000u64}));
    assert!(e.contains("'rapier_substeps'") && e.contains("at most 10000"), "{e}");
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
