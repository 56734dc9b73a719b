//! Polyak averaging of target-network parameters.

/// `target = beta * target + (1 - beta) * source`, elementwise (`beta = 1 - tau` in the
/// SAC/TD3 papers; Stable-Baselines3's `polyak_update(params, target, tau)` computes
/// `target * (1 - tau) + tau * source` the same way).
pub fn polyak_update(target: &mut [f32], source: &[f32], beta: f32) {
    assert_eq!(
        target.len(),
        source.len(),
        "polyak_update: {} target vs {} source parameters",
        target.len(),
        source.len()
    );
    let keep = 1.0 - beta;
    blend(target, source, beta, keep);
}

super::simd::widest_fn! {
    fn blend(target: &mut [f32], source: &[f32], beta: f32, keep: f32) {
        target.iter_mut().zip(source).for_each(|(t, &s)| *t = *t * beta + keep * s);
    }
}
