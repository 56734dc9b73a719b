//! The ground-contact calibration grid (run by hand: `cargo test --release --test contact_grid
//! -- --ignored --nocapture`): one-step replay error of the Hopper traces for contact parameters
//! scaled around the model's (solref time constant, solimp dmin/dmax, friction). It shows the
//! error minimum sits at MuJoCo's own values, which our contact model uses as they are.

mod common;
use robots::trace::Trace;

fn onestep_median_p95(m: &sim::Model, t: &Trace) -> (f64, f64) {
    let mut d = sim::Data::new(m);
    let mut errs: Vec<f64> = t
        .lines
        .iter()
        .map(|l| {
            sim::set_state(m, &mut d, &l.qpos, &l.qvel).unwrap();
            d.ctrl.copy_from_slice(&l.action);
            for _ in 0..m.frame_skip {
                sim::step(m, &mut d);
            }
            common::max_abs_diff(&d.qpos, &l.next_qpos)
        })
        .collect();
    errs.sort_by(|a, b| a.partial_cmp(b).unwrap());
    (errs[errs.len() / 2], errs[errs.len() * 95 / 100])
}

#[test]
#[ignore]
fn contact_parameter_grid() {
    let (t, env) = common::trace("Hopper-v4.trace.jsonl.gz");
    let base = env.model().clone();
    println!("| solref timeconst x | solimp dmin,dmax x | friction x | median | p95 |");
    println!("|---:|---:|---:|---:|---:|");
    for tc in [0.5, 1.0, 2.0] {
        for dm in [0.9, 1.0, 1.05] {
            for fr in [0.5, 1.0, 1.5] {
                let mut m = base.clone();
                for p in m.pairs.iter_mut() {
                    p.solref[0] *= tc;
                    p.solimp[0] = (p.solimp[0] * dm).min(0.9999);
                    p.solimp[1] = (p.solimp[1] * dm).min(0.9999);
                    for f in p.friction.iter_mut() {
                        *f *= fr;
                    }
                }
                let (med, p95) = onestep_median_p95(&m, &t);
                println!("| {tc} | {dm} | {fr} | {med:.1e} | {p95:.1e} |");
                if tc == 1.0 && dm == 1.0 && fr == 1.0 {
                    assert!(p95 < 1e-12, "the model's own parameters are the best: p95 {p95}");
                } else {
                    assert!(p95 > 1e-9, "a perturbed setting cannot match as well");
                }
            }
        }
    }
}
