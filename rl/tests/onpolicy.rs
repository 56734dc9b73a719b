//! The on-policy baselines `ppo` and `trpo`: TRPO's conjugate gradient and Fisher-vector product
//! against dense linear algebra, one TRPO step inside its trust region, PPO's clipping, GAE,
//! learning InvertedPendulum-v4, resume, and the policy export.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rl::algo::ppo::clipped_surrogate;
use rl::algo::trpo::{conjugate_gradient, CgWorkspace, Trpo, TrpoConfig};
use rl::algo::{LearnerSpec, ValueFunction};
use rl::config::TrainConfig;
use rl::data::EpochBatch;
use rl::policy::diag::{kl, log_prob, DiagGaussian};
use rl::run::Collect;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

fn normal(rng: &mut ChaCha8Rng) -> f32 {
    rng.sample(rand_distr::StandardNormal)
}

/// x = A^-1 b by Gaussian elimination with partial pivoting, in f64.
fn dense_solve(a: &[f64], b: &[f64]) -> Vec<f64> {
    let n = b.len();
    let mut m: Vec<Vec<f64>> = (0..n).map(|i| [&a[i * n..(i + 1) * n], &[b[i]]].concat()).collect();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs())).unwrap();
        m.swap(c, p);
        for r in c + 1..n {
            let f = m[r][c] / m[c][c];
            let pivot = m[c].clone();
            m[r].iter_mut().zip(&pivot).skip(c).for_each(|(x, p)| *x -= f * p);
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        x[r] = (m[r][n] - (r + 1..n).map(|k| m[r][k] * x[k]).sum::<f64>()) / m[r][r];
    }
    x
}

#[test]
fn conjugate_gradient_matches_a_dense_solve() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 6;
    // A = M^T M + 0.5 I: symmetric positive definite.
    let m: Vec<f64> = (0..n * n).map(|_| normal(&mut rng) as f64).collect();
    let mut a = vec![0.0f64; n * n];
    for i in 0..n {
        for j in 0..n {
            a[i * n + j] = (0..n).map(|k| m[k * n + i] * m[k * n + j]).sum::<f64>() + if i == j { 0.5 } else { 0.0 };
        }
    }
    let b: Vec<f32> = (0..n).map(|_| normal(&mut rng)).collect();
    let want = dense_solve(&a, &b.iter().map(|&x| x as f64).collect::<Vec<_>>());
    let mut apply = |v: &[f32], out: &mut [f32]| {
        for i in 0..n {
            out[i] = (0..n).map(|j| a[i * n + j] * v[j] as f64).sum::<f64>() as f32;
        }
    };
    let mut x = vec![0.0f32; n];
    let mut ws = CgWorkspace::new(n);
    // n iterations solve an n x n system (exactly in exact arithmetic); a few more polish f32 rounding.
    conjugate_gradient(&mut apply, &b, n + 4, &mut x, &mut ws);
    let scale = want.iter().map(|w| w.abs()).fold(0.0, f64::max);
    for i in 0..n {
        assert!((x[i] as f64 - want[i]).abs() < 1e-3 * scale, "x[{i}] = {} vs {}", x[i], want[i]);
    }
}

/// The Fisher-vector product of the mean KL against F = 1/N sum_s J_s^T diag(1/sigma^2) J_s (J by
/// central finite differences of mu) with the 2 I log-std block, on a tiny network; and v^T F v
/// against the second difference of the mean KL(pi_old || pi_theta) along v.
#[test]
fn fisher_vector_product_matches_a_dense_fisher() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let (od, ad, rows) = (3, 2, 4);
    let mut pi = DiagGaussian::new(od, &[5], &[-1.0; 2], &[1.0; 2], -0.5, &mut rng);
    pi.log_std = vec![-0.3, 0.2];
    let obs: Vec<f32> = (0..rows * od).map(|_| normal(&mut rng)).collect();
    let (nn, np) = (pi.net.n_params(), pi.n_params());
    let mut gw = pi.workspace(rows, 1);
    let mu0 = pi.mean(&mut gw, &obs).to_vec();
    // J [rows * ad, nn] by central differences.
    let h = 1e-3f32;
    let mut jac = vec![0.0f64; rows * ad * nn];
    let mut probe = pi.clone();
    let mut pw = probe.workspace(rows, 1);
    for j in 0..nn {
        let p0 = probe.net.params()[j];
        probe.net.params_mut()[j] = p0 + h;
        let up = probe.mean(&mut pw, &obs).to_vec();
        probe.net.params_mut()[j] = p0 - h;
        let down = probe.mean(&mut pw, &obs).to_vec();
        probe.net.params_mut()[j] = p0;
        for k in 0..rows * ad {
            jac[k * nn + j] = (up[k] as f64 - down[k] as f64) / (2.0 * h as f64);
        }
    }
    let mut fisher = vec![0.0f64; np * np];
    for s in 0..rows {
        for i in 0..ad {
            let w = (-2.0 * pi.log_std[i] as f64).exp() / rows as f64;
            let row = &jac[(s * ad + i) * nn..(s * ad + i + 1) * nn];
            for p in 0..nn {
                for q in 0..nn {
                    fisher[p * np + q] += w * row[p] * row[q];
                }
            }
        }
    }
    for i in 0..ad {
        fisher[(nn + i) * np + nn + i] = 2.0;
    }
    for trial in 0..3 {
        let v: Vec<f32> = (0..np).map(|_| normal(&mut rng)).collect();
        let mut fv = vec![0.0f32; np];
        pi.mean(&mut gw, &obs);
        pi.fisher_vector_product(&mut gw, &v, &mut fv);
        let want: Vec<f64> = (0..np).map(|p| (0..np).map(|q| fisher[p * np + q] * v[q] as f64).sum()).collect();
        let scale = want.iter().map(|w| w.abs()).fold(0.0, f64::max);
        for p in 0..np {
            assert!(
                (fv[p] as f64 - want[p]).abs() < 2e-3 * scale,
                "trial {trial}, entry {p}: F v = {} vs dense {}",
                fv[p],
                want[p]
            );
        }
        // v^T F v = d^2/de^2 mean KL(pi_old || pi_{theta + e v}) at e = 0.
        let vfv: f64 = v.iter().zip(&fv).map(|(&a, &b)| a as f64 * b as f64).sum();
        let mut theta = vec![0.0f32; np];
        pi.params_to(&mut theta);
        // Small enough to stay off the ReLU kinks; the KL in f64 (the closed form of rl::policy::diag::kl).
        let eps = 1e-3f32;
        let kl64 = |mp: &[f32], lp: &[f32], mq: &[f32], lq: &[f32]| -> f64 {
            (0..mp.len())
                .map(|i| {
                    let (lp, lq) = (lp[i] as f64, lq[i] as f64);
                    let dm = (mp[i] as f64 - mq[i] as f64) / lq.exp();
                    lq - lp + 0.5 * ((2.0 * (lp - lq)).exp() + dm * dm) - 0.5
                })
                .sum()
        };
        let mut kl_at = |e: f32| {
            let moved: Vec<f32> = theta.iter().zip(&v).map(|(&t, &d)| t + e * d).collect();
            probe.set_params(&moved);
            let mu = probe.mean(&mut pw, &obs).to_vec();
            (0..rows)
                .map(|s| kl64(&mu0[s * ad..(s + 1) * ad], &pi.log_std, &mu[s * ad..(s + 1) * ad], &probe.log_std))
                .sum::<f64>()
                / rows as f64
        };
        let second = (kl_at(eps) + kl_at(-eps)) / (eps as f64 * eps as f64);
        assert!(
            (second - vfv).abs() < 0.01 * vfv.abs(),
            "trial {trial}: v^T F v = {vfv}, KL second difference {second}"
        );
    }
}

/// A batch of `n` transitions of one env from random observations, actions sampled from `pi`,
/// random rewards, paths terminated at a few rows and cut at the end.
fn random_batch(pi: &DiagGaussian, vf: &mut ValueFunction, n: usize, rng: &mut ChaCha8Rng) -> EpochBatch {
    let (od, ad) = (pi.net.in_dim(), pi.act_dim);
    let mut b = EpochBatch::new(1, n, od, ad);
    let mut gw = pi.workspace(1, 1);
    let (mut act, mut env_act) = (vec![0.0f32; ad], vec![0.0f64; ad]);
    for r in 0..n {
        let o: Vec<f32> = (0..od).map(|_| normal(rng)).collect();
        pi.sample(&mut gw, &o, rng, &mut act, &mut env_act);
        b.push(0, &o, &act, normal(rng));
        if r % 17 == 16 {
            b.terminate(0);
        }
    }
    let last: Vec<f32> = (0..od).map(|_| normal(rng)).collect();
    b.cut(0, &last);
    b.finish(0.99, 0.97, vf);
    b
}

/// One TRPO update on a fixed batch of 256 transitions (tiny networks): the accepted step keeps
/// the mean KL(pi_old || pi_new) within delta and improves the surrogate mean(r A).
#[test]
fn one_trpo_step_stays_in_the_trust_region_and_improves_the_surrogate() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let cfg = TrpoConfig { hidden: vec![16, 16], train_v_iters: 5, ..TrpoConfig::default() };
    let (od, ad, n) = (4, 2, 256);
    let mut trpo = Trpo::new(
        cfg.clone(),
        &LearnerSpec { obs_dim: od, low: &[-1.0; 2], high: &[1.0; 2], rows: n, threads: 1 },
        &mut rng,
    )
    .unwrap();
    let batch = random_batch(&trpo.policy, &mut trpo.vf, n, &mut rng);
    let old = trpo.policy.clone();
    let mut gw = old.workspace(n, 1);
    let mu_old = old.mean(&mut gw, batch.obs()).to_vec();
    let stats = trpo.update(&batch);
    let mu_new = trpo.policy.mean(&mut gw, batch.obs()).to_vec();
    let (ls_old, ls_new) = (&old.log_std, &trpo.policy.log_std);
    let (mut mean_kl, mut surr_old, mut surr_new) = (0.0f64, 0.0f64, 0.0f64);
    for r in 0..n {
        let s = r * ad..(r + 1) * ad;
        let a = &batch.act()[s.clone()];
        mean_kl += kl(&mu_old[s.clone()], ls_old, &mu_new[s.clone()], ls_new) as f64 / n as f64;
        let lp_old = log_prob(&mu_old[s.clone()], ls_old, a);
        let ratio = (log_prob(&mu_new[s], ls_new, a) - lp_old).exp();
        surr_old += batch.adv()[r] as f64 / n as f64;
        surr_new += (ratio * batch.adv()[r]) as f64 / n as f64;
    }
    assert!(old.net.params() != trpo.policy.net.params(), "the line search accepted no step");
    assert!(mean_kl <= cfg.delta as f64 * 1.01, "KL(old, new) = {mean_kl} above delta {}", cfg.delta);
    assert!(mean_kl > 0.1 * cfg.delta as f64, "KL {mean_kl}: the step should use the trust region");
    assert!((stats.scale as f64 - mean_kl).abs() < 1e-4, "reported KL {} vs {mean_kl}", stats.scale);
    assert!(surr_new > surr_old + 1e-3, "surrogate {surr_old} -> {surr_new}");
}

/// PPO's clipped surrogate: samples whose ratio is beyond 1 + eps with A > 0, or below 1 - eps
/// with A < 0, get zero gradient; the others the gradient of the unclipped -r A / n. Checked
/// analytically and by central differences of the loss.
#[test]
fn ppo_clipping_zeroes_the_gradient_beyond_the_clip_range() {
    let clip = 0.2f32;
    let ls = [-0.4f32];
    // (ratio, advantage, clipped?)
    let cases = [
        (1.5, 1.0, true),
        (1.5, -1.0, false),
        (0.5, -0.7, true),
        (0.5, 0.7, false),
        (1.1, 2.0, false),
        (0.9, -2.0, false),
    ];
    let n = cases.len();
    let mu: Vec<f32> = (0..n).map(|r| 0.1 * r as f32 - 0.2).collect();
    let act: Vec<f32> = (0..n).map(|r| 0.3 - 0.15 * r as f32).collect();
    let adv: Vec<f32> = cases.iter().map(|c| c.1).collect();
    let logp_old: Vec<f32> =
        (0..n).map(|r| log_prob(&mu[r..r + 1], &ls, &act[r..r + 1]) - (cases[r].0 as f32).ln()).collect();
    let (mut d_mu, mut d_ls) = (vec![0.0f32; n], vec![0.0f32; 1]);
    let loss = |mu: &[f32], ls: &[f32]| {
        let (mut dm, mut dl) = (vec![0.0f32; n], vec![0.0f32; 1]);
        clipped_surrogate(mu, ls, &act, &adv, &logp_old, clip, &mut dm, &mut dl).0 as f64
    };
    clipped_surrogate(&mu, &ls, &act, &adv, &logp_old, clip, &mut d_mu, &mut d_ls);
    let sigma2 = (2.0 * ls[0]).exp();
    let mut unclipped_ls = 0.0f32;
    for (r, &(ratio, a, clipped)) in cases.iter().enumerate() {
        let z = (act[r] - mu[r]) / ls[0].exp();
        let g_mu = -a * ratio as f32 * (act[r] - mu[r]) / sigma2 / n as f32;
        if clipped {
            assert_eq!(d_mu[r], 0.0, "sample {r} (ratio {ratio}, A {a}) is clipped");
        } else {
            assert!((d_mu[r] - g_mu).abs() < 1e-5 * (1.0 + g_mu.abs()), "sample {r}: {} vs {g_mu}", d_mu[r]);
            unclipped_ls += -a * ratio as f32 * (z * z - 1.0) / n as f32;
        }
        let h = 1e-3f32;
        let (mut up, mut down) = (mu.clone(), mu.clone());
        up[r] += h;
        down[r] -= h;
        let fd = (loss(&up, &ls) - loss(&down, &ls)) / (2.0 * h as f64);
        assert!((fd - d_mu[r] as f64).abs() < 1e-3, "sample {r}: finite difference {fd} vs {}", d_mu[r]);
    }
    assert!((d_ls[0] - unclipped_ls).abs() < 1e-5, "d log_std {} vs {unclipped_ls}", d_ls[0]);
    let h = 1e-3f32;
    let fd = (loss(&mu, &[ls[0] + h]) - loss(&mu, &[ls[0] - h])) / (2.0 * h as f64);
    assert!((fd - d_ls[0] as f64).abs() < 1e-3, "d log_std: finite difference {fd} vs {}", d_ls[0]);
}

/// GAE and rewards-to-go with a constant value function V = c: a terminated path ends with value
/// 0, a cut one with c; advantages are normalised.
#[test]
fn gae_bootstraps_cut_paths_and_not_terminated_ones() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (c, gamma, lam) = (2.0f32, 0.9f32, 0.8f32);
    let mut vf = ValueFunction::new(1, &[4], 1e-3, 8, 1, &mut rng);
    vf.net.params_mut().fill(0.0);
    let n = vf.net.n_params();
    vf.net.params_mut()[n - 1] = c; // the output bias
    let mut b = EpochBatch::new(2, 3, 1, 1);
    // env 0: r = 1, 2 then terminal; then a fresh path of one step cut at the epoch end.
    // env 1: r = 1, 1, 1, cut by truncation at the last step.
    for (t, (r0, r1)) in [(1.0, 1.0), (2.0, 1.0), (4.0, 1.0)].into_iter().enumerate() {
        b.push(0, &[0.0], &[0.0], r0);
        b.push(1, &[0.0], &[0.0], r1);
        if t == 1 {
            b.terminate(0);
        }
    }
    b.cut(1, &[0.0]);
    b.cut(0, &[0.0]);
    b.cut(1, &[0.0]); // already closed: no effect
    b.finish(gamma, lam, &mut vf);
    let g = gamma;
    let want_ret =
        [1.0 + g * 2.0, 2.0, 4.0 + g * c, 1.0 + g * (1.0 + g * (1.0 + g * c)), 1.0 + g * (1.0 + g * c), 1.0 + g * c];
    for (r, (&got, &want)) in b.ret().iter().zip(&want_ret).enumerate() {
        assert!((got - want).abs() < 1e-5, "ret[{r}] = {got}, want {want}");
    }
    // Raw advantages: delta = r + gamma V' - V with V' = 0 after the terminal step.
    let d = [1.0 + g * c - c, 2.0 - c, 4.0 + g * c - c, 1.0 + g * c - c, 1.0 + g * c - c, 1.0 + g * c - c];
    let gl = gamma * lam;
    let raw = [d[0] + gl * d[1], d[1], d[2], d[3] + gl * (d[4] + gl * d[5]), d[4] + gl * d[5], d[5]];
    let mean = raw.iter().sum::<f32>() / 6.0;
    let std = (raw.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / 6.0).sqrt();
    for (r, raw) in raw.iter().enumerate() {
        let want = (raw - mean) / std;
        assert!((b.adv()[r] - want).abs() < 1e-4, "adv[{r}] = {}, want {want}", b.adv()[r]);
    }
    assert!((b.mean_value() - c).abs() < 1e-6);
}

/// Learning: `algo` on InvertedPendulum-v4, seed 1, every hyperparameter at its default
/// (Spinning Up's: 4000 env steps per epoch on 1 env, 256x256 ReLU networks, log-std -0.5, no
/// observation normalisation; evaluation every 2000 steps, i.e. after every epoch, over 10
/// deterministic episodes), `threads = 1` (to bound the test's CPU), stopping at the first
/// evaluation >= 900, within 100k env steps.
fn learn(algo: &str) -> rl::run::RunSummary {
    let toml = format!(
        "env = \"InvertedPendulum-v4\"\nalgo = \"{algo}\"\nsteps = 100000\nseed = 1\nthreads = 1\nstop_at_return = 900.0\n"
    );
    let cfg = TrainConfig::from_toml_over_default(&toml).unwrap();
    let out = std::env::temp_dir().join(format!("rl-onpolicy-learn-{algo}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let opts = rl::run::RunOptions::default();
    let s = rl::run::run(&cfg, &out, &opts, Arc::new(AtomicBool::new(false))).unwrap();
    for f in ["config.toml", "metrics.csv", "policy.safetensors", "best.safetensors", "checkpoint/state.json"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let p = rl::format::ExportedPolicy::load(&out.join("best.safetensors")).unwrap();
    assert_eq!((p.obs_dim(), p.act_dim(), p.squash.as_str()), (4, 1, "clip"));
    assert!(p.obs_mean.is_none() && p.obs_std.is_none(), "no normalisation by default");
    eprintln!("{algo}: best evaluation {:?} at step {}", s.best_eval, s.steps);
    let _ = std::fs::remove_dir_all(&out);
    s
}

#[test]
fn ppo_learns_inverted_pendulum_in_100k_steps() {
    let s = learn("ppo");
    assert!(s.best_eval.unwrap() >= 900.0, "ppo best evaluation {:?}", s.best_eval);
}

#[test]
fn trpo_learns_inverted_pendulum_in_100k_steps() {
    let s = learn("trpo");
    assert!(s.best_eval.unwrap() >= 900.0, "trpo best evaluation {:?}", s.best_eval);
}

/// The export of a run with observation normalisation: `squash = "clip"` in the file's metadata,
/// `obs_mean` / `obs_std` present (the normaliser's), and the file's deterministic action equal to
/// clip(mu(normalised obs), low, high) of the trainer's policy.
#[test]
fn export_is_clipped_and_records_the_normalisation() {
    let toml = "env = \"InvertedPendulum-v4\"\nalgo = \"ppo\"\nseed = 4\nthreads = 1\n\
                [ppo]\nsteps_per_epoch = 500\nhidden = [16, 16]\nnormalize_obs = true\ntrain_v_iters = 5\n";
    let cfg = TrainConfig::from_toml_over_default(toml).unwrap();
    let mut core = rl::run::OnPolicyCollector::new(&cfg).unwrap();
    core.epoch(&AtomicBool::new(false), &mut |_| {}).unwrap().unwrap();
    let path = std::env::temp_dir().join(format!("rl-onpolicy-export-{}.safetensors", std::process::id()));
    core.export().save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    assert_eq!(header.metadata().as_ref().unwrap().get("squash").map(String::as_str), Some("clip"));
    let p = rl::format::ExportedPolicy::load(&path).unwrap();
    let norm = core.norm.as_ref().unwrap();
    let (mean, std) = norm.stats();
    assert_eq!((p.obs_mean.as_deref(), p.obs_std.as_deref()), (Some(mean), Some(std)));
    assert!(norm.count > 400.0 && std.iter().any(|&s| (s - 1.0).abs() > 1e-3), "the statistics were updated");
    let pi = core.learner.policy();
    let mut gw = pi.workspace(1, 1);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for _ in 0..20 {
        let obs: Vec<f64> = (0..4).map(|_| 3.0 * normal(&mut rng) as f64).collect();
        let x: Vec<f32> = (0..4).map(|i| (obs[i] as f32 - mean[i]) / std[i]).collect();
        let mut ours = [0.0f64];
        pi.act_deterministic(&mut gw, &x, &mut ours);
        let theirs = p.act(&obs);
        assert!((ours[0] - theirs[0]).abs() < 1e-5, "{ours:?} vs {theirs:?}");
        assert!((-3.0..=3.0).contains(&theirs[0]));
    }
    let _ = std::fs::remove_file(&path);
}
