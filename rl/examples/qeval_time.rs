use rand::SeedableRng;
use rl::nn::*;
use std::time::Instant;
fn main() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mlp = Mlp::new(&[14, 256, 256, 1], Activation::Relu, Activation::Identity, &mut rng);
    let (b, n) = (256, 50);
    let states = vec![0.3f32; b * 11];
    let actions: Vec<f32> = (0..b * n * 3).map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5).collect();
    let mut out = vec![0.0; b * n];
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut ws = MlpWorkspace::new_split(&mlp, b * n, b).with_gemm(GemmConfig::with_threads(threads));
        let mut qws = QEvalWorkspace::new(&mlp, b, n, threads);
        pool.install(|| {
            for _ in 0..3 {
                mlp.forward_split(&mut ws, &states, &actions, n);
                eval_split(&mlp, &mut qws, &states, &actions, n, &mut out);
            }
            let t = Instant::now();
            for _ in 0..20 {
                mlp.forward_split(&mut ws, &states, &actions, n);
            }
            let a = t.elapsed().as_secs_f64() / 20.0;
            let t = Instant::now();
            for _ in 0..20 {
                eval_split(&mlp, &mut qws, &states, &actions, n, &mut out);
            }
            let c = t.elapsed().as_secs_f64() / 20.0;
            println!(
                "threads {threads}: forward_split {:.2} ms, eval_split {:.2} ms ({:.0} GFLOP/s)",
                a * 1e3,
                c * 1e3,
                2.0 * 12800.0 * 256.0 * 256.0 / c / 1e9
            );
        });
    }
}
