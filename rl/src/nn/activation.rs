//! Elementwise activations of the MLP layers and their derivatives, written in terms of the
//! activation's *output* `y` (so the forward pass only has to cache post-activation values):
//! ReLU' = `[y > 0]`, tanh' = `1 - y^2`, identity' = 1.

/// The nonlinearity applied after a dense layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activation {
    Identity,
    Relu,
    Tanh,
}

impl Activation {
    /// `x = act(x + bias)` over the rows of a row-major `[rows, bias.len()]` block: the bias add
    /// of a dense layer fused with its activation (one pass over the output).
    #[inline(always)]
    pub fn bias_apply(self, x: &mut [f32], bias: &[f32]) {
        let width = bias.len();
        debug_assert_eq!(x.len() % width.max(1), 0);
        for row in x.chunks_exact_mut(width) {
            match self {
                Activation::Identity => row.iter_mut().zip(bias).for_each(|(v, b)| *v += b),
                Activation::Relu => row.iter_mut().zip(bias).for_each(|(v, b)| *v = relu(*v + b)),
                Activation::Tanh => row.iter_mut().zip(bias).for_each(|(v, b)| *v = (*v + b).tanh()),
            }
        }
    }

    /// `x = act(x)` in place.
    #[inline(always)]
    pub fn apply(self, x: &mut [f32]) {
        match self {
            Activation::Identity => {}
            Activation::Relu => x.iter_mut().for_each(|v| *v = relu(*v)),
            Activation::Tanh => x.iter_mut().for_each(|v| *v = v.tanh()),
        }
    }

    /// Backpropagate through the activation: `d *= act'(.)` given the activation's output `y`
    /// (`d` is dL/dy on entry, dL/d(pre-activation) on return).
    #[inline(always)]
    pub fn backprop(self, y: &[f32], d: &mut [f32]) {
        debug_assert_eq!(y.len(), d.len());
        match self {
            Activation::Identity => {}
            Activation::Relu => d.iter_mut().zip(y).for_each(|(g, &y)| *g = if y > 0.0 { *g } else { 0.0 }),
            Activation::Tanh => d.iter_mut().zip(y).for_each(|(g, &y)| *g *= 1.0 - y * y),
        }
    }
}

/// ReLU that keeps NaN as NaN (as `torch.relu` does), so a diverged net stays visibly diverged.
#[inline(always)]
fn relu(v: f32) -> f32 {
    if v < 0.0 {
        0.0
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_from_outputs() {
        let mut x = [-1.0f32, 0.0, 2.0, f32::NAN];
        Activation::Relu.bias_apply(&mut x, &[0.5]);
        assert_eq!(&x[..3], &[0.0, 0.5, 2.5]);
        assert!(x[3].is_nan(), "ReLU keeps NaN");
        let mut d = [1.0f32, 1.0, 1.0];
        Activation::Relu.backprop(&[0.0, 0.5, 2.5], &mut d);
        assert_eq!(d, [0.0, 1.0, 1.0]);
        let y = 0.3f32.tanh();
        let mut d = [2.0f32];
        Activation::Tanh.backprop(&[y], &mut d);
        assert!((d[0] - 2.0 * (1.0 - y * y)).abs() < 1e-7);
    }
}
