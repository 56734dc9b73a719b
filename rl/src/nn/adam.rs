//! Adam with PyTorch's semantics (`torch.optim.Adam`, single-tensor path, `amsgrad = False`,
//! `maximize = False`) over a flat parameter vector, and gradient clipping by global norm as
//! `torch.nn.utils.clip_grad_norm_` does it. The step runs with subnormals flushed to zero, as
//! PyTorch's after `torch.set_flush_denormal(True)` ([`super::denormal`] says why).
//!
//! One step `t = 1, 2, ...` with gradient `g`:
//! ```text
//! g   = g + weight_decay * p            (only if weight_decay != 0: L2, not AdamW)
//! m   = m + (1 - beta1) * (g - m)       (exp_avg.lerp_(grad, 1 - beta1))
//! v   = beta2 * v + (1 - beta2) * g * g (exp_avg_sq.mul_(beta2).addcmul_(grad, grad, 1 - beta2))
//! step_size = lr / (1 - beta1^t)        (in f64, as PyTorch does with the Python float step)
//! denom     = sqrt(v) / sqrt(1 - beta2^t) + eps
//! p   = p - step_size * m / denom
//! ```

use super::denormal::FlushDenormals;
use super::simd::widest_fn;

/// Hyperparameters; [`Default`] is `torch.optim.Adam`'s (lr 1e-3, betas (0.9, 0.999), eps 1e-8,
/// no weight decay), with no gradient clipping and subnormals flushed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamConfig {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    /// Added to `sqrt(v_hat)`, outside the square root.
    pub eps: f32,
    /// L2 penalty added to the gradient (PyTorch Adam's `weight_decay`, not decoupled).
    pub weight_decay: f32,
    /// Clip the gradient to this global L2 norm before the step, as `clip_grad_norm_`.
    pub max_grad_norm: Option<f32>,
    /// Run the step with subnormals flushed to zero (the default; [`super::denormal`] says why);
    /// `false` keeps them, as PyTorch does by default: with a third of the first moments
    /// subnormal a step over 210k parameters took 8.94 ms against 0.29 ms flushed
    /// (`cargo bench --bench nn -- adam_step`).
    pub flush_denormals: bool,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
            max_grad_norm: None,
            flush_denormals: true,
        }
    }
}

impl AdamConfig {
    pub fn with_lr(lr: f32) -> Self {
        Self { lr, ..Self::default() }
    }
}

/// Adam's state for one flat parameter vector: first and second moments and the step count.
#[derive(Clone, Debug)]
pub struct Adam {
    pub config: AdamConfig,
    m: Vec<f32>,
    v: Vec<f32>,
    step: u64,
}

impl Adam {
    pub fn new(n_params: usize, config: AdamConfig) -> Self {
        Self { config, m: vec![0.0; n_params], v: vec![0.0; n_params], step: 0 }
    }

    /// Steps taken so far.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Continue from saved moments and step count (a checkpoint). Panics on a length mismatch.
    pub fn set_state(&mut self, m: &[f32], v: &[f32], step: u64) {
        assert_eq!((m.len(), v.len()), (self.m.len(), self.v.len()), "Adam state of another size");
        self.m.copy_from_slice(m);
        self.v.copy_from_slice(v);
        self.step = step;
    }

    /// First and second moment estimates (`exp_avg`, `exp_avg_sq`).
    pub fn moments(&self) -> (&[f32], &[f32]) {
        (&self.m, &self.v)
    }

    /// One Adam step of `params` along `grads` (not modified; a configured clip scales them on
    /// the fly exactly as `clip_grad_norm_` would in place). Returns the gradient's global L2
    /// norm before clipping when `max_grad_norm` is set, else `None`.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32]) -> Option<f32> {
        assert_eq!(params.len(), self.m.len(), "Adam built for {} parameters, got {}", self.m.len(), params.len());
        assert_eq!(grads.len(), params.len(), "{} gradients for {} parameters", grads.len(), params.len());
        let (norm, clip) = match self.config.max_grad_norm {
            Some(max_norm) => {
                let norm = global_norm(grads);
                (Some(norm), clip_coefficient(norm, max_norm))
            }
            None => (None, None),
        };
        self.step += 1;
        let c = self.config;
        let t = self.step as f64;
        let bias_correction1 = 1.0 - (c.beta1 as f64).powf(t);
        let bias_correction2 = 1.0 - (c.beta2 as f64).powf(t);
        let step_size = (c.lr as f64 / bias_correction1) as f32;
        let bias_correction2_sqrt = bias_correction2.sqrt() as f32;
        let (one_minus_beta1, one_minus_beta2) = (1.0 - c.beta1, 1.0 - c.beta2);
        // Subnormal moments would cost a microcode assist per operation; flushing them moves no
        // parameter (see `denormal`).
        let _flush = c.flush_denormals.then(FlushDenormals::new);
        let step = AdamStep {
            one_minus_beta1,
            one_minus_beta2,
            beta2: c.beta2,
            bias_correction2_sqrt,
            step_size,
            eps: c.eps,
            weight_decay: c.weight_decay,
            clip,
        };
        adam_update(params, grads, &mut self.m, &mut self.v, step);
        norm
    }
}

/// The scalars of one step of [`Adam::step`].
#[derive(Clone, Copy)]
struct AdamStep {
    one_minus_beta1: f32,
    one_minus_beta2: f32,
    beta2: f32,
    bias_correction2_sqrt: f32,
    step_size: f32,
    eps: f32,
    weight_decay: f32,
    clip: Option<f32>,
}

widest_fn! {
    /// The update of the single-tensor path, parameter by parameter.
    fn adam_update(params: &mut [f32], grads: &[f32], m: &mut [f32], v: &mut [f32], k: AdamStep) {
        for ((p, &g), (m, v)) in params.iter_mut().zip(grads).zip(m.iter_mut().zip(v.iter_mut())) {
            let mut g = match k.clip {
                Some(coef) => g * coef,
                None => g,
            };
            if k.weight_decay != 0.0 {
                g += k.weight_decay * *p;
            }
            *m += k.one_minus_beta1 * (g - *m);
            *v = *v * k.beta2 + k.one_minus_beta2 * g * g;
            let denom = v.sqrt() / k.bias_correction2_sqrt + k.eps;
            *p += -k.step_size * (*m / denom);
        }
    }
}

/// The L2 norm of a gradient vector, accumulated in f64.
pub fn global_norm(grads: &[f32]) -> f32 {
    grads.iter().map(|&g| (g as f64) * (g as f64)).sum::<f64>().sqrt() as f32
}

/// `clip_grad_norm_`'s factor `max_norm / (norm + 1e-6)` when it is below 1, else `None`.
fn clip_coefficient(norm: f32, max_norm: f32) -> Option<f32> {
    let coef = max_norm / (norm + 1e-6);
    (coef < 1.0).then_some(coef)
}

/// `torch.nn.utils.clip_grad_norm_(grads, max_norm)`: scale `grads` in place by
/// `max_norm / (norm + 1e-6)` if that is below 1; returns the norm before clipping.
pub fn clip_grad_norm(grads: &mut [f32], max_norm: f32) -> f32 {
    let norm = global_norm(grads);
    if let Some(coef) = clip_coefficient(norm, max_norm) {
        grads.iter_mut().for_each(|g| *g *= coef);
    }
    norm
}
