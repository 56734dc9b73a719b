use rand::{Rng, SeedableRng};
use rl::nn::*;
use std::time::Instant;
fn t<F: FnMut()>(mut f: F) -> f64 { f(); let mut best = f64::MAX; for _ in 0..15 { let t0 = Instant::now(); f(); best = best.min(t0.elapsed().as_secs_f64()); } best * 1e3 }
#[test]
fn profile() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let rows = 12800; let w = 256;
    let g = GemmConfig::default();
    let rnd = |n: usize, rng: &mut rand_chacha::ChaCha8Rng| -> Vec<f32> { (0..n).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let wt = rnd(w * w, &mut rng);
    // several big buffers to defeat caches between ops
    let bufs: Vec<Vec<f32>> = (0..6).map(|_| rnd(rows * w, &mut rng)).collect();
    let (dz, acts) = (&bufs[0], &bufs[1]);
    let mut out = vec![0.0f32; rows * w];
    let mut flush = vec![0.0f32; 64 << 20 >> 2];
    let mut go = |name: &str, f: &mut dyn FnMut(&mut [f32])| { let ms = t(|| { flush.iter_mut().for_each(|x| *x += 1.0); let t0 = Instant::now(); f(&mut out); let _ = t0; }); eprintln!("{name:40} {ms:8.3} ms (incl flush)"); };
    go("flush only", &mut |_o| {});
    go("dX gemm full", &mut |o| sgemm(g, 1.0, MatRef::new(dz, rows, w), MatRef::new(&wt, w, w), 0.0, MatMut::new(o, rows, w)));
    go("dX gemm + relu mask full", &mut |o| { sgemm(g, 1.0, MatRef::new(dz, rows, w), MatRef::new(&wt, w, w), 0.0, MatMut::new(o, rows, w)); Activation::Relu.backprop(acts, o); });
    for chunk in [128usize, 256, 512, 1024, 2048] {
        go(&format!("dX gemm + relu chunked {chunk}"), &mut |o| { for c0 in (0..rows).step_by(chunk) { let r = chunk.min(rows - c0);
            sgemm(g, 1.0, MatRef::new(&dz[c0 * w..], r, w), MatRef::new(&wt, w, w), 0.0, MatMut::new(&mut o[c0 * w..], r, w)); Activation::Relu.backprop(&acts[c0 * w..(c0 + r) * w], &mut o[c0 * w..(c0 + r) * w]); } });
    }
    go("relu mask only", &mut |o| Activation::Relu.backprop(acts, o));
}
