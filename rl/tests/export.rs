//! The export format read by a loader that shares no code with the writer: a few lines of JSON
//! and byte parsing written from the format's description (docs/cli.md, "The export format"), and a
//! forward pass in f64. For every algorithm the exported policy's action equals the trainer's
//! deterministic action on the same observations.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rl::config::TrainConfig;

/// The policy as the format describes it, parsed by hand.
struct Reader {
    layers: Vec<(Vec<f64>, Vec<f64>, usize, usize)>,
    obs_norm: Option<(Vec<f64>, Vec<f64>)>,
    squash: String,
    low: Vec<f64>,
    high: Vec<f64>,
}

impl Reader {
    fn parse(raw: &[u8]) -> Reader {
        let n = u64::from_le_bytes(raw[..8].try_into().unwrap()) as usize;
        let header: serde_json::Value = serde_json::from_slice(&raw[8..8 + n]).unwrap();
        let data = &raw[8 + n..];
        let tensor = |name: &str| -> Option<(Vec<f64>, Vec<usize>)> {
            let t = header.get(name)?;
            assert_eq!(t["dtype"], "F32", "{name}");
            let off: Vec<usize> =
                t["data_offsets"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
            let shape = t["shape"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
            let vals = data[off[0]..off[1]]
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64)
                .collect();
            Some((vals, shape))
        };
        let mut layers = Vec::new();
        for l in 0.. {
            let Some((w, shape)) = tensor(&format!("l{l}.weight")) else { break };
            layers.push((w, tensor(&format!("l{l}.bias")).unwrap().0, shape[0], shape[1]));
        }
        let (w, shape) = tensor("mu.weight").expect("mu.weight");
        layers.push((w, tensor("mu.bias").unwrap().0, shape[0], shape[1]));
        let meta = &header["__metadata__"];
        let list = |k: &str| serde_json::from_str::<Vec<f64>>(meta[k].as_str().unwrap()).unwrap();
        assert_eq!(meta["activation"], "relu");
        Reader {
            layers,
            obs_norm: tensor("obs_mean").map(|(m, _)| (m, tensor("obs_std").unwrap().0)),
            squash: meta["squash"].as_str().unwrap().to_string(),
            low: list("action_low"),
            high: list("action_high"),
        }
    }

    fn act(&self, obs: &[f64]) -> Vec<f64> {
        let mut x: Vec<f64> = match &self.obs_norm {
            Some((m, s)) => obs.iter().zip(m).zip(s).map(|((o, m), s)| (o - m) / s).collect(),
            None => obs.to_vec(),
        };
        let last = self.layers.len() - 1;
        for (l, (w, b, out, inp)) in self.layers.iter().enumerate() {
            assert_eq!(x.len(), *inp);
            let mut y: Vec<f64> =
                (0..*out).map(|o| b[o] + (0..*inp).map(|i| w[o * inp + i] * x[i]).sum::<f64>()).collect();
            if l < last {
                y.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            x = y;
        }
        match self.squash.as_str() {
            "tanh" => x
                .iter()
                .enumerate()
                .map(|(i, m)| self.low[i] + (self.high[i] - self.low[i]) * (m.tanh() + 1.0) / 2.0)
                .collect(),
            "clip" => x.iter().enumerate().map(|(i, m)| m.clamp(self.low[i], self.high[i])).collect(),
            other => panic!("squash {other}"),
        }
    }
}

fn observations(rng: &mut ChaCha8Rng, rows: usize, dim: usize) -> Vec<f32> {
    (0..rows * dim).map(|_| rng.random_range(-3.0..3.0)).collect()
}

/// Largest |a - b|, NaN-aware.
fn worst(a: &[f64], b: &[f64]) -> f64 {
    robots::compare::max_abs_diff(a, b).unwrap()
}

#[test]
fn off_policy_exports_act_as_the_trainer_does() {
    for (algo, env) in [("otr", "Hopper-v4"), ("sac", "Walker2d-v4"), ("td3", "HalfCheetah-v4"), ("ddpg", "Swimmer-v4")]
    {
        let cfg = TrainConfig::default_config().with_settings(&[format!("algo={algo}"), format!("env={env}")]).unwrap();
        let e = robots::make(env, &Default::default()).unwrap();
        let (od, space) = (e.obs_dim(), e.action_space().clone());
        let learner = rl::algo::Learner::off_policy(
            &cfg,
            &cfg.learner_spec(od, &space.low, &space.high, 0),
            &mut ChaCha8Rng::seed_from_u64(1),
        )
        .unwrap();
        let policy = learner.policy();
        let rows = 16;
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let obs = observations(&mut rng, rows, od);
        let mut pw = policy.workspace(rows);
        let mut ours = vec![0.0f32; rows * policy.act_dim];
        policy.act_deterministic(&mut pw, &obs, &mut ours);
        let bytes = rl::format::ExportedPolicy::from_policy(policy, env, algo).to_bytes().unwrap();
        let reader = Reader::parse(&bytes);
        assert_eq!(reader.squash, "tanh", "{algo}");
        let a = policy.act_dim;
        for r in 0..rows {
            let o: Vec<f64> = obs[r * od..(r + 1) * od].iter().map(|&x| x as f64).collect();
            let want: Vec<f64> = ours[r * a..(r + 1) * a].iter().map(|&x| x as f64).collect();
            let err = worst(&reader.act(&o), &want);
            assert!(err <= 1e-6, "{algo} on {env}, row {r}: exported action off by {err}");
        }
    }
}

#[test]
fn on_policy_exports_act_as_the_trainer_does() {
    let env = "Hopper-v4";
    let e = robots::make(env, &Default::default()).unwrap();
    let (od, space) = (e.obs_dim(), e.action_space().clone());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let policy = rl::policy::diag::DiagGaussian::new(od, &[256, 256], &space.low, &space.high, -0.5, &mut rng);
    // Observation normalisation as ppo's and trpo's `normalize_obs` keep it.
    let mean: Vec<f32> = (0..od).map(|_| rng.random_range(-1.0..1.0)).collect();
    let std: Vec<f32> = (0..od).map(|_| rng.random_range(0.5..2.0)).collect();
    let rows = 16;
    let obs = observations(&mut rng, rows, od);
    let normalised: Vec<f32> = obs.iter().enumerate().map(|(k, &x)| (x - mean[k % od]) / std[k % od]).collect();
    let mut gw = policy.workspace(rows, 1);
    let mut ours = vec![0.0f64; rows * policy.act_dim];
    policy.act_deterministic(&mut gw, &normalised, &mut ours);
    for (algo, norm) in [("ppo", Some((&mean[..], &std[..]))), ("trpo", None), ("trust-pcl", None)] {
        let reader = Reader::parse(&policy.export(env, algo, norm).to_bytes().unwrap());
        assert_eq!(reader.squash, "clip");
        let mut raw_ours = vec![0.0f64; rows * policy.act_dim];
        policy.act_deterministic(&mut gw, &obs, &mut raw_ours);
        let a = policy.act_dim;
        for r in 0..rows {
            let o: Vec<f64> = obs[r * od..(r + 1) * od].iter().map(|&x| x as f64).collect();
            let want = if norm.is_some() { &ours[r * a..(r + 1) * a] } else { &raw_ours[r * a..(r + 1) * a] };
            let err = worst(&reader.act(&o), want);
            assert!(err <= 1e-6, "{algo}, row {r}: exported action off by {err}");
        }
    }
}
