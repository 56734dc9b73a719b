//! Criterion benches of the learner's dominant matrix products: one 256 -> 256 dense layer over
//! 12,800 rows (256 states x 50 sampled actions), PyTorch layout (W is [out, in]), per GEMM
//! backend of `rl::nn::sgemm` and thread count: forward `Y = X W^T`, backward `dX = dY W` and
//! `dW = dY^T X`. Throughput is in FLOPs (2 * 12800 * 256 * 256 per product), so criterion's
//! "Gelem/s" reads as GFLOP/s. The `layer` group times the whole `Linear` forward (with bias
//! and ReLU) plus backward (dW, db, dX) on the default backend; `adam_step_210k` one Adam step
//! with and without subnormals flushed.
//! After the criterion groups, a best-of-repetitions JSON summary per backend and thread count
//! (`rl::nn::bench_products`) is printed for comparison with `python tools/bench_numpy_sgemm.py`.

use std::time::Duration;

use criterion::{criterion_group, BenchmarkId, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rl::nn::{sgemm, Activation, Backend, GemmConfig, GradMode, Linear, MatMut, MatRef};

const ROWS: usize = 256 * 50;
const WIDTH: usize = 256;
const FLOPS: u64 = 2 * (ROWS * WIDTH * WIDTH) as u64;

fn random(n: usize, rng: &mut impl Rng) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap()
}

fn products(c: &mut Criterion) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let (x, w, dy) = (random(ROWS * WIDTH, &mut rng), random(WIDTH * WIDTH, &mut rng), random(ROWS * WIDTH, &mut rng));
    let (mut y, mut dx, mut dw) = (vec![0.0; ROWS * WIDTH], vec![0.0; ROWS * WIDTH], vec![0.0; WIDTH * WIDTH]);
    let mut group = c.benchmark_group("sgemm_12800x256x256");
    group
        .throughput(Throughput::Elements(FLOPS))
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    for backend in [Backend::Gemm, Backend::MatrixMultiply] {
        for threads in [1, 2] {
            let cfg = GemmConfig { backend, threads };
            let pool = pool(threads);
            let id = |op: &str| BenchmarkId::new(op, format!("{}/{threads}t", backend.name()));
            group.bench_function(id("forward_xwt"), |b| {
                pool.install(|| {
                    b.iter(|| {
                        sgemm(
                            cfg,
                            1.0,
                            MatRef::new(&x, ROWS, WIDTH),
                            MatRef::new(&w, WIDTH, WIDTH).t(),
                            0.0,
                            MatMut::new(&mut y, ROWS, WIDTH),
                        )
                    })
                })
            });
            group.bench_function(id("backward_dx_dyw"), |b| {
                pool.install(|| {
                    b.iter(|| {
                        sgemm(
                            cfg,
                            1.0,
                            MatRef::new(&dy, ROWS, WIDTH),
                            MatRef::new(&w, WIDTH, WIDTH),
                            0.0,
                            MatMut::new(&mut dx, ROWS, WIDTH),
                        )
                    })
                })
            });
            group.bench_function(id("backward_dw_dytx"), |b| {
                pool.install(|| {
                    b.iter(|| {
                        sgemm(
                            cfg,
                            1.0,
                            MatRef::new(&dy, ROWS, WIDTH).t(),
                            MatRef::new(&x, ROWS, WIDTH),
                            0.0,
                            MatMut::new(&mut dw, WIDTH, WIDTH),
                        )
                    })
                })
            });
        }
    }
    group.finish();
}

fn layer(c: &mut Criterion) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let lin = Linear { fan_in: WIDTH, fan_out: WIDTH, offset: 0 };
    let params = random(lin.n_params(), &mut rng);
    let mut grads = vec![0.0; lin.n_params()];
    let (x, dz) = (random(ROWS * WIDTH, &mut rng), random(ROWS * WIDTH, &mut rng));
    let (mut y, mut dx) = (vec![0.0; ROWS * WIDTH], vec![0.0; ROWS * WIDTH]);
    let mut group = c.benchmark_group("linear_12800x256x256_fwd_bwd");
    group
        .throughput(Throughput::Elements(3 * FLOPS))
        .sample_size(15)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    for threads in [1, 2] {
        let cfg = GemmConfig::with_threads(threads);
        let pool = pool(threads);
        group.bench_function(BenchmarkId::new("relu_layer", format!("{}/{threads}t", cfg.backend.name())), |b| {
            pool.install(|| {
                b.iter(|| {
                    let xm = MatRef::new(&x, ROWS, WIDTH);
                    lin.forward(cfg, &params, xm, &mut y, Activation::Relu);
                    lin.backward_params(cfg, xm, &dz, &mut grads, GradMode::Overwrite);
                    lin.backward_input(cfg, &params, ROWS, &dz, &mut dx);
                })
            })
        });
    }
    group.finish();
}

/// The trust-region update's hot path: a 256x256 Q network on 256 states x 50 actions (Hopper:
/// 11 + 3 inputs), as the layer-by-layer cached forward (`Mlp::forward_split`) against the
/// chunked forward-only evaluation the update uses (`rl::nn::eval_split`), side by side.
fn q_eval(c: &mut Criterion) {
    use rl::nn::{eval_split, Mlp, MlpWorkspace, QEvalWorkspace};
    let mut rng = rand::rngs::StdRng::seed_from_u64(2);
    let mlp = Mlp::new(&[14, WIDTH, WIDTH, 1], Activation::Relu, Activation::Identity, &mut rng);
    let (b, n) = (256, 50);
    let (states, actions) = (random(b * 11, &mut rng), random(b * n * 3, &mut rng));
    let mut out = vec![0.0; b * n];
    let mut group = c.benchmark_group("q_12800_rows");
    group
        .throughput(Throughput::Elements(FLOPS))
        .sample_size(15)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    for threads in [1, 2] {
        let pool = pool(threads);
        let mut ws = MlpWorkspace::new_split(&mlp, b * n, b).with_gemm(GemmConfig::with_threads(threads));
        let mut qws = QEvalWorkspace::new(&mlp, b, n, threads);
        group.bench_function(BenchmarkId::new("forward_split", format!("{threads}t")), |bch| {
            pool.install(|| bch.iter(|| mlp.forward_split(&mut ws, &states, &actions, n)[0]))
        });
        group.bench_function(BenchmarkId::new("eval_split", format!("{threads}t")), |bch| {
            pool.install(|| bch.iter(|| eval_split(&mlp, &mut qws, &states, &actions, n, &mut out)))
        });
    }
    group.finish();
}

/// One Adam step over the parameters of a sac learner on Hopper (two 14-256-256-1 critics and an
/// 11-256-256-6 policy, 210k parameters) in a trained run's state: a third of the first moments
/// subnormal, their gradients zero (dead units), as in a Hopper-v4 checkpoint. With the flush
/// (the default) against without it (PyTorch's default); throughput in parameters.
fn adam(c: &mut Criterion) {
    use rl::nn::{Adam, AdamConfig};
    const N: usize = 2 * 69_889 + 70_406;
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let dead: Vec<bool> = (0..N).map(|_| rng.random_range(0.0..1.0) < 0.33).collect();
    let m: Vec<f32> = dead.iter().map(|&d| if d { 4.0 * 1.4e-45 } else { rng.random_range(-1e-3..1e-3) }).collect();
    let v: Vec<f32> = dead.iter().map(|&d| if d { 1e-12 } else { rng.random_range(1e-8..1e-6) }).collect();
    let grads: Vec<f32> = dead.iter().map(|&d| if d { 0.0 } else { rng.random_range(-1e-3..1e-3) }).collect();
    let params0 = random(N, &mut rng);
    let mut group = c.benchmark_group("adam_step_210k");
    group
        .throughput(Throughput::Elements(N as u64))
        .sample_size(30)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(2));
    for flush in [true, false] {
        let mut opt = Adam::new(N, AdamConfig { flush_denormals: flush, ..AdamConfig::default() });
        opt.set_state(&m, &v, 50_000);
        let mut params = params0.clone();
        let id = if flush { "flush_subnormals" } else { "keep_subnormals" };
        group.bench_function(id, |b| b.iter(|| opt.step(&mut params, &grads)));
    }
    group.finish();
}

/// Best-of-15 GFLOP/s per backend and thread count, interleaving the products.
fn summary() {
    for threads in [1, 2] {
        for backend in [Backend::Gemm, Backend::MatrixMultiply] {
            println!("best-of {}", rl::nn::bench_products(backend, threads, 15));
        }
    }
}

criterion_group!(benches, products, layer, q_eval, adam);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    if std::env::args().any(|a| a == "--bench") {
        summary(); // not under `cargo test --benches`
    }
}
