//! Criterion benches of one gradient step of each off-policy algorithm on Hopper-v4 (default
//! hyperparameters: otr's Table I with B = 256 and N = 50, SAC's, TD3's and DDPG's), on a replay
//! buffer of 5,000 random transitions, inside a rayon pool of all cores as `rl train` runs it.
//! `rl bench update --algo ALGO --json` measures the same with one env step per update.

use criterion::{criterion_group, criterion_main, Criterion};
use rand::SeedableRng;

fn updates(c: &mut Criterion) {
    let env_id = "Hopper-v4";
    let mut group = c.benchmark_group("update_hopper_v4");
    group.sample_size(10).warm_up_time(std::time::Duration::from_secs(1));
    use rl::algo::Algo;
    for algo in [Algo::Otr, Algo::Sac, Algo::Td3, Algo::Ddpg] {
        let mut cfg = rl::config::TrainConfig::default_config();
        cfg.algo = algo;
        let mut env = robots::make_default(env_id).unwrap();
        let space = env.action_space();
        let (od, ad) = (env.obs_dim(), env.action_dim());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut learner =
            rl::algo::Learner::off_policy(&cfg, &cfg.learner_spec(od, &space.low, &space.high, 0), &mut rng).unwrap();
        let mut buf = rl::data::ReplayBuffer::new(10_000, 1, od, ad);
        let (mut obs, _) = env.reset(Some(0));
        for _ in 0..5000 {
            let a = rl::util::uniform_action(&mut rng, &space);
            let s = env.step(&a).unwrap();
            let done = s.terminated || s.truncated;
            buf.add(0, &obs, &a, s.reward, &s.obs, s.terminated, done).unwrap();
            obs = if done { env.reset(None).0 } else { s.obs };
        }
        let mut batch = rl::data::Batch::new(learner.batch_size(), od, ad);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(cfg.learner_threads()).build().unwrap();
        group.bench_function(algo.name(), |b| {
            pool.install(|| {
                b.iter(|| {
                    buf.sample(&mut rng, learner.batch_size(), &mut batch);
                    learner.update(&batch, &mut rng)
                })
            })
        });
    }
    group.finish();
}

criterion_group!(benches, updates);
criterion_main!(benches);
