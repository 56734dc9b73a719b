//! PyTorch-default initialisation of a dense layer, exactly `torch.nn.Linear.reset_parameters`:
//! `kaiming_uniform_(weight, a = sqrt(5))` then `uniform_(bias, -bound, bound)`. With
//! `a = sqrt(5)` the Kaiming gain is `sqrt(2 / (1 + a^2)) = sqrt(1/3)` and the Kaiming bound
//! `gain * sqrt(3 / fan_in)` reduces to `1 / sqrt(fan_in)`, the same bound as the bias: so both
//! are `U(-1/sqrt(fan_in), 1/sqrt(fan_in))`, the weight drawn first, then the bias (PyTorch's order).

use rand::distr::{Distribution, Uniform};
use rand::Rng;

/// The bound `1 / sqrt(fan_in)` of PyTorch's default `nn.Linear` initialisation.
pub fn linear_bound(fan_in: usize) -> f32 {
    assert!(fan_in > 0, "a dense layer needs fan_in > 0");
    (1.0 / (fan_in as f64).sqrt()) as f32
}

/// Fill `weight` (`[fan_out, fan_in]` row-major) and then `bias` (`[fan_out]`) with
/// `U(-1/sqrt(fan_in), 1/sqrt(fan_in))` draws from `rng`.
pub fn init_linear<R: Rng + ?Sized>(weight: &mut [f32], bias: &mut [f32], fan_in: usize, rng: &mut R) {
    assert_eq!(weight.len(), bias.len() * fan_in, "weight must be [fan_out, fan_in] for bias [fan_out]");
    let bound = linear_bound(fan_in);
    let dist = Uniform::new(-bound, bound).expect("finite positive bound");
    for w in weight.iter_mut() {
        *w = dist.sample(rng);
    }
    for b in bias.iter_mut() {
        *b = dist.sample(rng);
    }
}
