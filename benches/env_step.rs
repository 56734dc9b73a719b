//! Criterion benches of env steps per second: one `Env::step` with uniform random actions,
//! resetting on termination or truncation (the workload of `rl bench sim`), per task.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::{Rng, SeedableRng};

fn env_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_step");
    group.throughput(Throughput::Elements(1));
    for id in robots::ENV_IDS {
        let mut env = robots::make_default(id).unwrap();
        env.reset(Some(0));
        let space = env.action_space();
        let mut rng = rand::rngs::StdRng::seed_from_u64(0);
        let mut action = vec![0.0; space.dim()];
        group.bench_function(*id, |b| {
            b.iter(|| {
                for (k, a) in action.iter_mut().enumerate() {
                    *a = rng.random_range(space.low[k]..space.high[k]);
                }
                let s = env.step(&action).unwrap();
                if s.terminated || s.truncated {
                    env.reset(None);
                }
                s.reward
            })
        });
    }
    group.finish();
}

criterion_group!(benches, env_steps);
criterion_main!(benches);
