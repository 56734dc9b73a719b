//! The update's unit tests: eq. (21) against its loss, the KL bound, the tuned entropy, the
//! schedule, the C window; and the labels of the variants.

use super::*;
use crate::algo::otr::{label, Entropy, LogStdKind, LrSchedule};
use crate::algo::testutil::{check_policy_gradient, random_batch, spec};
use crate::algo::Algo;
use crate::config::TrainConfig;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const OBS: usize = 3;

fn tiny(extra: impl FnOnce(&mut OtrConfig)) -> Otr {
    let mut cfg = OtrConfig { batch_size: 4, n_action_samples: 5, hidden: vec![8], ..OtrConfig::default() };
    extra(&mut cfg);
    Otr::new(cfg, &spec(OBS, &[-1.0, -2.0], &[1.0, 0.5]), &mut ChaCha8Rng::seed_from_u64(7)).unwrap()
}

/// eq. (21) is the gradient of N times eq. (18) at theta = theta_k: the analytic gradient of
/// `score_gradient` against central differences of (1/B) sum_b sum_n 1/2 (r_theta - r_hat)^2
/// with r_theta = pi_theta(a_n|s_b) / pi_k(a_n|s_b) on fixed samples, in both learned
/// parameterisations of the spread.
#[test]
fn score_gradient_is_the_gradient_of_the_papers_loss() {
    for log_std in [LogStdKind::State, LogStdKind::Vector] {
        let mut o = tiny(|c| c.log_std = log_std);
        let (b, n, a) = (4, 5, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let obs: Vec<f32> = (0..b * OBS).map(|_| rng.random_range(-1.0..1.0)).collect();
        o.policy.dist(&mut o.pw, &obs);
        let (mu_k, ls_k) = (o.pw.mu[..b * a].to_vec(), o.pw.log_sigma[..b * a].to_vec());
        o.policy.sample_n(&o.pw, b, n, 5, &mut o.eps, &mut o.acts, &mut o.logp);
        for v in o.adv.iter_mut() {
            *v = rng.random_range(-0.8..0.8);
        }
        // r_hat = exp(A/C) / mean_n exp(A/C) with C = 1, computed directly.
        let r_hat: Vec<f64> = (0..b)
            .flat_map(|bi| {
                let row = &o.adv[bi * n..(bi + 1) * n];
                let z = row.iter().map(|x| x.exp()).sum::<f64>() / n as f64;
                row.iter().map(move |x| x.exp() / z).collect::<Vec<_>>()
            })
            .collect();
        o.score_gradient(1.0);
        o.policy.backward(&mut o.pw, b);
        let mut analytic = o.policy.net.grads().to_vec();
        if log_std == LogStdKind::Vector {
            analytic.extend_from_slice(&o.policy.log_std_grad);
        }
        let eps = o.eps.clone();
        let mut pw = o.policy.workspace(b);
        check_policy_gradient(&mut o.policy, &analytic, |p| {
            p.dist(&mut pw, &obs);
            let mut j = 0.0f64;
            for bi in 0..b {
                for ni in 0..n {
                    let mut log_ratio = 0.0f64;
                    for i in 0..a {
                        let k = bi * a + i;
                        let u = mu_k[k] as f64 + (ls_k[k] as f64).exp() * eps[(bi * n + ni) * a + i] as f64;
                        let log_n = |mu: f64, ls: f64| -0.5 * ((u - mu) / ls.exp()).powi(2) - ls;
                        log_ratio +=
                            log_n(pw.mu[k] as f64, pw.log_sigma[k] as f64) - log_n(mu_k[k] as f64, ls_k[k] as f64);
                    }
                    j += 0.5 * (log_ratio.exp() - r_hat[bi * n + ni]).powi(2) / b as f64;
                }
            }
            j
        });
    }
}

/// With both bounds set, every step's KL parts stay within them, and the step is shortened
/// (the unbounded Adam step of lr 1e-3 on these nets is far larger than 1e-6).
#[test]
fn kl_bounded_step_stays_within_its_bounds() {
    let mut o = tiny(|c| {
        c.max_kl = 1e-6;
        c.max_kl_spread = 1e-7;
        c.log_std = LogStdKind::Vector;
    });
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let batch = random_batch(&mut rng, 4, OBS, 2);
    for _ in 0..20 {
        let st = o.update(&batch, &mut rng);
        let (kl_mean, kl_spread) = o.policy.kl_from(&o.pw, &o.old_mu, &o.old_log_sigma, 4);
        assert!(kl_mean <= 1e-6 * (1.0 + 1e-4) && kl_spread <= 1e-7 * (1.0 + 1e-4), "KL {kl_mean} {kl_spread}");
        assert!((st.diag.kl as f64 - (kl_mean + kl_spread)).abs() <= 1e-6 * (kl_mean + kl_spread) + 1e-12);
        assert!(st.diag.step_frac < 1.0, "the bound never shortened a step: {st:?}");
    }
}

/// The entropy coefficient falls while the policy's entropy is above its target and rises
/// while it is below.
#[test]
fn tuned_alpha_follows_the_entropy_target() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let batch = random_batch(&mut rng, 4, OBS, 2);
    for (target, falls) in [(-8.0f32, true), (8.0, false)] {
        let mut o = tiny(|c| {
            c.entropy = Entropy::Auto;
            c.target_entropy_per_dim = target / 2.0;
            c.lr_alpha = 0.01;
        });
        let la0 = o.log_alpha;
        for _ in 0..10 {
            o.update(&batch, &mut rng);
        }
        assert_eq!(o.log_alpha < la0, falls, "target {target}: log alpha {la0} -> {}", o.log_alpha);
    }
}

/// The author's -log pi (1 - gamma)^4 is ~1e-8 of the advantages: it must still change the
/// step (it was rounded away in f32 before the centring).
#[test]
fn the_authors_logp_term_changes_the_step() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let batch = random_batch(&mut rng, 4, OBS, 2);
    let step = |term: bool| {
        let mut o = tiny(|c| c.logp_advantage_term = term);
        let st = o.update(&batch, &mut ChaCha8Rng::seed_from_u64(9));
        (o.policy.net.params().to_vec(), st.pi_loss)
    };
    let (with, without) = (step(true), step(false));
    assert_ne!(with.1, without.1, "the term left J_pi unchanged");
    assert_ne!(with.0, without.0, "the term left the policy unchanged");
}

/// The closed form of the entropy's Gaussian part is the expectation of what sampling it
/// gives: over many draws, the sampled alpha |eps|^2 / 2 in the advantage moves each log
/// sigma by -alpha (N - 1) / (C B) on average and each mean by nothing (its draws scatter
/// as 1/sigma around 0).
#[test]
fn the_closed_gaussian_entropy_is_the_sampled_ones_mean() {
    let mut o = tiny(|c| c.log_std = LogStdKind::Vector);
    let (b, n, a) = (4, 5, 2);
    let (alpha, c) = (0.7f64, 1e4);
    let obs: Vec<f32> = (0..b * OBS).map(|k| (k as f32 * 0.37).sin()).collect();
    o.policy.dist(&mut o.pw, &obs);
    let draws = 20000;
    let (mut d_ls, mut d_mu, mut d_mu_sq) = (0.0f64, 0.0f64, 0.0f64);
    for seed in 0..draws {
        o.policy.sample_n(&o.pw, b, n, seed, &mut o.eps, &mut o.acts, &mut o.logp);
        for k in 0..b * n {
            let e = &o.eps[k * a..(k + 1) * a];
            o.adv[k] = alpha * 0.5 * e.iter().map(|&x| x as f64 * x as f64).sum::<f64>();
        }
        o.score_gradient(c);
        d_ls += o.pw.d_log_sigma[..b * a].iter().map(|&x| x as f64).sum::<f64>() / (b * a) as f64;
        let m = o.pw.d_mu[..b * a].iter().map(|&x| x as f64).sum::<f64>() / (b * a) as f64;
        (d_mu, d_mu_sq) = (d_mu + m, d_mu_sq + m * m);
    }
    let closed = -alpha * (n - 1) as f64 / (c * b as f64);
    let d_ls = d_ls / draws as f64;
    assert!((d_ls - closed).abs() <= 0.03 * closed.abs(), "sampled mean {d_ls}, closed form {closed}");
    let (mean, sd) = (d_mu / draws as f64, (d_mu_sq / draws as f64).sqrt());
    assert!(mean.abs() <= 4.0 * sd / (draws as f64).sqrt(), "mean's gradient {mean} (spread {sd})");
}

/// The log-std head starts at log_std_init (its biases), not at the layer's random bias.
#[test]
fn the_head_starts_at_log_std_init() {
    let o = tiny(|c| c.log_std_init = -1.3);
    let last = o.policy.net.layers().len() - 1;
    assert_eq!(&o.policy.net.bias(last)[2..4], &[-1.3, -1.3]);
}

/// The linear schedule holds lr_pi for lr_hold_fraction of lr_decay_steps (or the run's steps),
/// runs it to lr_pi_final at their end and holds it after; "constant" leaves lr_pi alone; a bad
/// schedule name or hold fraction is refused by name.
#[test]
fn the_linear_schedule_ends_at_lr_pi_final() {
    let mut o = tiny(|c| {
        c.lr_schedule = LrSchedule::Linear;
        c.lr_pi = 1e-3;
        c.lr_pi_final = 1e-4;
    });
    let close = |x: f32, y: f32| (x - y).abs() <= 1e-9;
    for (step, lr) in [(0, 1e-3), (500, 5.5e-4), (1000, 1e-4), (1500, 1e-4)] {
        o.set_progress(step, 1000);
        assert!(close(o.policy.lr(), lr), "step {step}: lr {} not {lr}", o.policy.lr());
    }
    o.cfg.lr_decay_steps = 2000;
    o.set_progress(1000, 1000);
    assert!(close(o.policy.lr(), 5.5e-4), "lr_decay_steps ignored: {}", o.policy.lr());
    // Held at lr_pi for the first half of the schedule, then linear to its end; with
    // lr_decay_steps = 0 the fraction is of the run's steps.
    o.cfg.lr_hold_fraction = 0.5;
    for (step, lr) in [(0, 1e-3), (999, 1e-3), (1500, 5.5e-4), (2000, 1e-4), (2500, 1e-4)] {
        o.set_progress(step, 1000);
        assert!(close(o.policy.lr(), lr), "lr_hold_fraction: step {step}: lr {} not {lr}", o.policy.lr());
    }
    o.cfg.lr_decay_steps = 0;
    for (step, lr) in [(3000, 1e-3), (4500, 5.5e-4), (6000, 1e-4)] {
        o.set_progress(step, 6000);
        assert!(close(o.policy.lr(), lr), "held share of the run: step {step}: lr {} not {lr}", o.policy.lr());
    }
    for bad in [1.0, -0.1, f32::NAN] {
        let c = OtrConfig { lr_hold_fraction: bad, ..OtrConfig::default() };
        assert!(c.validate().unwrap_err().contains("otr.lr_hold_fraction"), "{bad}");
    }
    let mut c = tiny(|_| {});
    c.set_progress(900, 1000);
    assert_eq!(c.policy.lr(), c.cfg.lr_pi);
    // An unknown schedule is refused when the configuration is read, by key and value.
    let err = crate::config::TrainConfig::default_config().with_settings(&["otr.lr_schedule=cosine".into()]);
    let err = format!("{:#}", err.unwrap_err());
    assert!(err.contains("`otr.lr_schedule`") && err.contains("cosine"), "{err}");
}

/// A batch of window 1 is the author's C: C of this batch alone.
#[test]
fn window_one_is_the_batch_scale() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut o = tiny(|c| c.window = 1);
    for _ in 0..3 {
        let batch = random_batch(&mut rng, 4, OBS, 2);
        let st = o.update(&batch, &mut rng);
        let c_k = 0.99f32 * 0.99 * st.diag.adv_max / (0.01 * 0.01);
        assert!((st.scale - c_k).abs() <= 1e-3 * c_k, "C {} vs this batch's {c_k}", st.scale);
        assert_eq!(o.c_window.len(), 1);
    }
}

/// A run's otr label names its variant and what it changed of the preset.
#[test]
fn otr_labels_name_the_variant_and_its_departures() {
    let cfg = |extra: &str| -> toml::Value {
        let c = crate::config::TrainConfig::default_config()
            .with_settings(&extra.split(' ').map(String::from).collect::<Vec<_>>())
            .unwrap();
        toml::from_str::<toml::Value>(&c.to_toml()).unwrap()["otr"].clone()
    };
    assert_eq!(label(&cfg("seed=2")), "otr [hold]");
    assert_eq!(label(&cfg("otr.variant=tr otr.entropy=none")), "otr [tr, entropy=\"none\"]");
    assert_eq!(label(&cfg("otr.variant=paper")), "otr [paper]");
    // f32 keys are written widened (0.009999999776482582): the label shows them short.
    assert_eq!(label(&cfg("otr.variant=tr otr.max_kl=0.01")), "otr [tr, max_kl=0.01]");
    assert_eq!(label(&cfg("otr.variant=tr otr.max_kl=0")), "otr [tr, max_kl=0.0]");
    // tr without both bounds is the `ent` preset, and is labelled so; ent with both is `tr`.
    assert_eq!(label(&cfg("otr.variant=tr otr.max_kl=0 otr.max_kl_spread=0")), "otr [ent]");
    assert_eq!(label(&cfg("otr.variant=ent otr.max_kl=0.001 otr.max_kl_spread=0.0001")), "otr [tr]");
    assert_eq!(label(&cfg("otr.variant=ent")), "otr [ent]");
    assert_eq!(label(&cfg("otr.variant=ent otr.entropy=none")), "otr [ent, entropy=\"none\"]");
    // `ent` with its rate annealed to 0 is the `anneal` preset (the study's runs of it set the
    // schedule beside `ent`), and labelled so.
    assert_eq!(label(&cfg("otr.variant=ent otr.lr_schedule=linear otr.lr_pi_final=0")), "otr [anneal]");
    // The study's held-rate runs set the schedule beside `ent` too: they are the `hold` preset.
    assert_eq!(
        label(&cfg("otr.variant=ent otr.lr_schedule=linear otr.lr_pi_final=0 otr.lr_hold_fraction=0.5")),
        "otr [hold]"
    );
    // A key a preset leaves to the defaults is a departure from it (the preset as a run gets it).
    assert_eq!(label(&cfg("otr.variant=ent otr.lr_decay_steps=1000")), "otr [ent, lr_decay_steps=1000]");
    assert_eq!(label(&cfg("otr.lr_hold_fraction=0.25")), "otr [hold, lr_hold_fraction=0.25]");
    assert_eq!(
        label(&cfg("otr.variant=tr otr.lr_schedule=linear otr.lr_pi_final=0.0001")),
        "otr [tr, lr_pi_final=0.0001, lr_schedule=\"linear\"]"
    );
    assert_eq!(label(&toml::from_str("gamma = 0.99").unwrap()), "otr");
    // A run from before the schedule existed ran at a constant rate: `ent`, not `anneal`.
    let mut old_ent = cfg("otr.variant=tr otr.max_kl=0 otr.max_kl_spread=0");
    for k in ["lr_schedule", "lr_pi_final", "lr_decay_steps", "lr_hold_fraction"] {
        old_ent.as_table_mut().unwrap().remove(k);
    }
    assert_eq!(label(&old_ent), "otr [ent]");
    // Before the variants: the paper's reading, with the keys the run set otherwise.
    let old: toml::Value = toml::from_str("n_action_samples = 50\nlog_std = \"fixed\"").unwrap();
    assert_eq!(label(&old), "otr [log_std=\"fixed\"]");
}

#[test]
fn the_paper_variant_is_the_papers_table_one() {
    let d = TrainConfig::default_config();
    assert_eq!((d.env.as_str(), d.algo, d.steps), ("Hopper-v4", Algo::Otr, 300_000));
    let c = d.with_settings(&["otr.variant=paper".into()]).unwrap();
    let o = &c.otr;
    assert_eq!(
        (o.gamma, o.lr_pi, o.lr_q, o.batch_size, o.n_action_samples, o.polyak, o.window),
        (0.99, 1e-3, 1e-3, 256, 50, 0.995, 200)
    );
    assert_eq!(o.hidden, vec![256, 256]);
    assert_eq!((c.start_steps, c.update_after), (10_000, 1000));
}

/// A variant's preset goes under the keys given beside it, in a file and in --set, wherever
/// the variant stands among the settings; an unknown variant is an error naming the known ones.
#[test]
fn otr_variant_presets_lie_under_explicit_keys() {
    let base = TrainConfig::default_config().with_settings(&["otr.max_kl=0.5".into()]).unwrap();
    let s = base.with_settings(&["otr.n_action_samples=20".into(), "otr.variant=paper".into()]).unwrap();
    assert_eq!((s.otr.variant.as_str(), s.otr.n_action_samples, s.otr.max_kl), ("paper", 20, 0.0));
    let f = TrainConfig::from_toml_over_default("[otr]\nvariant = \"paper\"\nmax_kl = 0.01\n").unwrap();
    assert_eq!((f.otr.max_kl, f.otr.log_std, f.otr.window), (0.01, LogStdKind::State, 200));
    // A run's own config.toml (every key written out) reads back as itself.
    let again = TrainConfig::from_toml_over_default(&s.to_toml()).unwrap();
    assert_eq!(again.to_toml(), s.to_toml());
    let err = base.with_settings(&["otr.variant=wide".into()]).unwrap_err().to_string();
    assert!(err.contains("'wide'") && err.contains("paper"), "{err}");
    assert!(TrainConfig::from_toml_over_default("update_every = 0").is_err());
}

/// The embedded `[otr]` is the preset it names, key for key, and the paper's variant differs
/// from it in what docs/algorithms/otr.md says (the entropy term, the inward clamp, N, the rate's
/// schedule).
#[test]
fn default_otr_is_its_named_preset() {
    let d = TrainConfig::default_config();
    let again = d.with_settings(&[format!("otr.variant={}", d.otr.variant)]).unwrap();
    assert_eq!(again.to_toml(), d.to_toml());
    let p = d.with_settings(&["otr.variant=paper".into()]).unwrap();
    assert_eq!(
        (p.otr.max_kl, p.otr.entropy, p.otr.clamp_inward, p.otr.n_action_samples, p.otr.lr_schedule),
        (0.0, Entropy::None, false, 50, LrSchedule::Constant)
    );
    assert_eq!((d.otr.variant.as_str(), d.otr.entropy, d.otr.clamp_inward), ("hold", Entropy::Auto, true));
    assert_eq!((d.otr.lr_schedule, d.otr.lr_hold_fraction, d.otr.lr_pi_final), (LrSchedule::Linear, 0.5, 0.0));
    assert_eq!((d.otr.max_kl, d.otr.max_kl_spread, d.otr.n_action_samples), (0.0, 0.0, 20));
}

/// `ent` is `tr` without its two KL bounds and nothing else: the study's comparison of the
/// two is one of the bound alone.
#[test]
fn ent_is_tr_without_the_bounds() {
    let (tr, ent) = (resolved_otr("tr"), resolved_otr("ent"));
    assert_eq!(differing_keys(&tr, &ent), ["max_kl", "max_kl_spread", "variant"]);
    let e = TrainConfig::default_config().with_settings(&["otr.variant=ent".into()]).unwrap();
    assert_eq!((e.otr.max_kl, e.otr.max_kl_spread, e.otr.entropy), (0.0, 0.0, Entropy::Auto));
}

/// The `[otr]` table a run gets with `otr.variant = v` over the embedded default.
fn resolved_otr(v: &str) -> toml::Table {
    let c = TrainConfig::default_config().with_settings(&[format!("otr.variant={v}")]).unwrap();
    toml::from_str::<toml::Table>(&c.to_toml()).unwrap()["otr"].as_table().unwrap().clone()
}

/// The keys of `a` whose values `b` does not share.
fn differing_keys<'a>(a: &'a toml::Table, b: &toml::Table) -> Vec<&'a str> {
    a.keys().filter(|k| a.get(*k) != b.get(*k)).map(|k| k.as_str()).collect()
}

/// `anneal` is `ent` with the policy's rate falling linearly to 0 over the run and nothing
/// else, and the presets before it fix Table I's constant rate (every schedule key) whatever
/// the embedded default.
#[test]
fn anneal_is_ent_with_its_rate_annealed() {
    let (ent, anneal) = (resolved_otr("ent"), resolved_otr("anneal"));
    assert_eq!(differing_keys(&ent, &anneal), ["lr_schedule", "variant"]);
    assert_eq!((anneal["lr_pi_final"].as_float(), anneal["lr_hold_fraction"].as_float()), (Some(0.0), Some(0.0)));
    for v in ["paper", "tr", "ent"] {
        let t = resolved_otr(v);
        let schedule = ["lr_schedule", "lr_pi_final", "lr_decay_steps", "lr_hold_fraction"].map(|k| t[k].to_string());
        assert_eq!(schedule, ["\"constant\"", "0.0", "0", "0.0"], "{v}");
    }
}

/// `hold` is `anneal` with the rate held at lr_pi for the first half of the run (and so `ent`
/// to mid-run; the schedule itself: `the_linear_schedule_ends_at_lr_pi_final` above).
#[test]
fn hold_is_anneal_held_to_mid_run() {
    let (anneal, hold) = (resolved_otr("anneal"), resolved_otr("hold"));
    assert_eq!(differing_keys(&anneal, &hold), ["lr_hold_fraction", "variant"]);
    assert_eq!(
        (hold["lr_schedule"].as_str(), hold["lr_hold_fraction"].as_float(), hold["lr_pi_final"].as_float()),
        (Some("linear"), Some(0.5), Some(0.0))
    );
    assert_eq!(hold["lr_decay_steps"].as_integer(), Some(0), "the half is of the run's steps");
}
