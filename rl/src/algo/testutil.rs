//! Helpers of the algorithms' unit tests: a finite-difference check of a policy gradient and
//! random minibatches.

use crate::algo::LearnerSpec;
use crate::data::Batch;
use crate::policy::{LogStd, SquashedGaussian};
use rand::Rng;

/// Compare `analytic` (the network's gradient, then the log-std vector's when it is learned) with
/// central differences of `loss` over a spread of the policy's parameters, restoring each.
/// Differences use f64 losses of f32 parameters, so the tolerance is loose (2% of the larger
/// magnitude plus 1e-4 of the gradient's scale): enough to catch a wrong sign, factor or term.
pub fn check_policy_gradient(
    policy: &mut SquashedGaussian,
    analytic: &[f32],
    mut loss: impl FnMut(&SquashedGaussian) -> f64,
) {
    let n_net = policy.net.n_params();
    let learned_vector = matches!(policy.log_std_mode, LogStd::StateIndependent { .. });
    let total = n_net + if learned_vector { policy.act_dim } else { 0 };
    assert_eq!(analytic.len(), total, "gradient of {} for {total} parameters", analytic.len());
    let scale = analytic.iter().fold(0.0f32, |m, g| m.max(g.abs())) as f64;
    assert!(scale > 0.0, "an all-zero gradient checks nothing");
    let h = 2e-4f32;
    let mut checked = 0;
    // Every parameter of the last layer (the heads) and the vector, every 7th elsewhere.
    let last = policy.net.layers().last().unwrap().offset;
    for j in (0..total).filter(|&j| j >= last || j % 7 == 0) {
        let x0 = *param_mut(policy, j);
        *param_mut(policy, j) = x0 + h;
        let up = loss(policy);
        *param_mut(policy, j) = x0 - h;
        let down = loss(policy);
        *param_mut(policy, j) = x0;
        let numeric = (up - down) / (2.0 * h as f64);
        let g = analytic[j] as f64;
        let tol = 2e-2 * numeric.abs().max(g.abs()) + 1e-4 * scale;
        assert!((numeric - g).abs() <= tol, "parameter {j}: analytic {g:.6e}, finite differences {numeric:.6e}");
        checked += 1;
    }
    assert!(checked >= 10, "only {checked} parameters checked");
}

/// Parameter `j` in the layout of [`SquashedGaussian::params_into`].
fn param_mut(p: &mut SquashedGaussian, j: usize) -> &mut f32 {
    let n_net = p.net.n_params();
    if j < n_net {
        &mut p.net.params_mut()[j]
    } else {
        &mut p.log_std[j - n_net]
    }
}

/// A minibatch of `b` random transitions (observations and rewards in [-1, 1], actions inside
/// [-1, 0.5], one terminal).
pub fn random_batch(rng: &mut impl Rng, b: usize, obs_dim: usize, act_dim: usize) -> Batch {
    let mut batch = Batch::new(b, obs_dim, act_dim);
    batch
        .obs
        .iter_mut()
        .chain(batch.next_obs.iter_mut())
        .chain(batch.rew.iter_mut())
        .for_each(|x| *x = rng.random_range(-1.0..1.0));
    batch.act.iter_mut().for_each(|x| *x = rng.random_range(-1.0..0.5));
    batch.done[0] = 1.0;
    batch
}

/// The spec of a unit test's learner: `obs_dim` observations, the action box [`low`, `high`],
/// one thread, no on-policy rows.
pub fn spec<'a>(obs_dim: usize, low: &'a [f64], high: &'a [f64]) -> LearnerSpec<'a> {
    LearnerSpec { obs_dim, low, high, rows: 0, threads: 1 }
}
