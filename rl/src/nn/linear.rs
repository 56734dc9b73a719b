//! One dense layer `y = act(x W^T + b)` in PyTorch's `nn.Linear` layout, as a place in an MLP's
//! flat parameter vector, with its forward and backward products. Activations are batch-major
//! row-major: `x` is `[rows, fan_in]`, `y` is `[rows, fan_out]`.

use super::activation::Activation;
use super::gemm::{sgemm, GemmConfig, MatMut, MatRef};
use super::par::{row_bands, zip3_row_bands};
use super::simd::widest_fn;

/// Layers with at most this many outputs (a Q head, a value head) backpropagate to their input
/// in one fused pass, `dx = act'(x) * (dz W)`, instead of a GEMM (memory-bound at `k <= 4`) followed
/// by a separate activation pass over the `[rows, fan_in]` result.
pub const SMALL_FAN_OUT: usize = 4;

/// Whether a backward pass overwrites the gradient buffers or adds to them.
///
/// `Overwrite` is `optimizer.zero_grad(); loss.backward()` in one go (no zeroing pass needed);
/// `Accumulate` is PyTorch's `backward()` semantics, `grad += dL/dθ`, for summing the gradients
/// of several losses or minibatches into one step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GradMode {
    Overwrite,
    Accumulate,
}

impl GradMode {
    /// The `beta` of `C = A B + beta C` that implements this mode.
    pub fn beta(self) -> f32 {
        match self {
            GradMode::Overwrite => 0.0,
            GradMode::Accumulate => 1.0,
        }
    }
}

/// Shape and storage place of one dense layer: its weight `[fan_out, fan_in]` (row-major, so row
/// `o` holds the input weights of output `o`) starts at `offset` in the flat parameter vector,
/// followed by its bias `[fan_out]`. The gradient vector uses the same layout.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Linear {
    pub fan_in: usize,
    pub fan_out: usize,
    pub offset: usize,
}

impl Linear {
    /// Weight plus bias entries.
    pub fn n_params(&self) -> usize {
        self.fan_out * (self.fan_in + 1)
    }

    /// The weight `[fan_out, fan_in]` inside a flat parameter (or gradient) vector.
    pub fn weight<'a>(&self, flat: &'a [f32]) -> &'a [f32] {
        &flat[self.offset..self.offset + self.fan_out * self.fan_in]
    }

    /// The bias `[fan_out]` inside a flat parameter (or gradient) vector.
    pub fn bias<'a>(&self, flat: &'a [f32]) -> &'a [f32] {
        let start = self.offset + self.fan_out * self.fan_in;
        &flat[start..start + self.fan_out]
    }

    /// Weight and bias, mutably.
    pub fn weight_bias_mut<'a>(&self, flat: &'a mut [f32]) -> (&'a mut [f32], &'a mut [f32]) {
        let layer = &mut flat[self.offset..self.offset + self.n_params()];
        layer.split_at_mut(self.fan_out * self.fan_in)
    }

    /// `W^T` as a `[fan_in, fan_out]` view (the right operand of the forward product).
    fn weight_t<'a>(&self, params: &'a [f32]) -> MatRef<'a> {
        MatRef::new(self.weight(params), self.fan_out, self.fan_in).t()
    }

    /// `y = act(x W^T + b)` for `x` `[rows, fan_in]` into `y[..rows * fan_out]`.
    pub fn forward(&self, gemm: GemmConfig, params: &[f32], x: MatRef, y: &mut [f32], act: Activation) {
        let rows = x.rows();
        let y = &mut y[..rows * self.fan_out];
        sgemm(gemm, 1.0, x, self.weight_t(params), 0.0, MatMut::new(y, rows, self.fan_out));
        let bias = self.bias(params);
        row_bands(gemm.threads, y, self.fan_out, &|band: &mut [f32]| act.bias_apply(band, bias));
    }

    /// Parameter gradients from `dz` = dL/d(pre-activation) `[rows, fan_out]` and the layer's
    /// input `x` `[rows, fan_in]`: `dW (+)= dz^T x`, `db (+)= sum over rows of dz` (per `mode`).
    pub fn backward_params(&self, gemm: GemmConfig, x: MatRef, dz: &[f32], grads: &mut [f32], mode: GradMode) {
        let rows = x.rows();
        let dz = MatRef::new(&dz[..rows * self.fan_out], rows, self.fan_out);
        let (dw, db) = self.weight_bias_mut(grads);
        sgemm(gemm, 1.0, dz.t(), x, mode.beta(), MatMut::new(dw, self.fan_out, self.fan_in));
        column_sums(gemm.threads, dz, db, mode);
    }

    /// Input gradient `dx = dz W` `[rows, fan_in]` (always overwritten) from `dz` `[rows, fan_out]`.
    pub fn backward_input(&self, gemm: GemmConfig, params: &[f32], rows: usize, dz: &[f32], dx: &mut [f32]) {
        let dz = MatRef::new(&dz[..rows * self.fan_out], rows, self.fan_out);
        let w = MatRef::new(self.weight(params), self.fan_out, self.fan_in);
        sgemm(gemm, 1.0, dz, w, 0.0, MatMut::new(&mut dx[..rows * self.fan_in], rows, self.fan_in));
    }
}

impl Linear {
    /// Backward to the input through the activation below this layer in one pass (meant for
    /// `fan_out <= SMALL_FAN_OUT`): `dx[r] = below'(x[r]) * sum_o dz[r, o] W[o]` into
    /// `dx[..rows * fan_in]`, with `dz` `[rows, fan_out]` and `x` the layer's input
    /// `[rows, fan_in]` (the output of the layer below, after its activation `below`).
    pub fn backward_input_through(
        &self,
        threads: usize,
        params: &[f32],
        dz: &[f32],
        x: &[f32],
        below: Activation,
        dx: &mut [f32],
    ) {
        let (fan_in, fan_out) = (self.fan_in, self.fan_out);
        let rows = dz.len() / fan_out;
        let w = self.weight(params);
        zip3_row_bands(
            threads,
            &mut dx[..rows * fan_in],
            fan_in,
            x,
            fan_in,
            dz,
            fan_out,
            &|dx: &mut [f32], x: &[f32], dz: &[f32]| {
                for ((dx_row, x_row), dz_row) in
                    dx.chunks_exact_mut(fan_in).zip(x.chunks_exact(fan_in)).zip(dz.chunks_exact(fan_out))
                {
                    let g0 = dz_row[0];
                    dx_row.iter_mut().zip(&w[..fan_in]).for_each(|(d, &w)| *d = g0 * w);
                    for (o, &g) in dz_row.iter().enumerate().skip(1) {
                        dx_row.iter_mut().zip(&w[o * fan_in..(o + 1) * fan_in]).for_each(|(d, &w)| *d += g * w);
                    }
                    below.backprop(x_row, dx_row);
                }
            },
        );
    }
}

/// `out (+)= sum over the rows of m` (a row-major `[rows, out.len()]` view with unit column
/// stride), summed in f32 in row order, like the bias gradient of `nn.Linear`. With
/// `threads > 1` the columns are split into bands (each band sums all rows of its columns).
pub fn column_sums(threads: usize, m: MatRef, out: &mut [f32], mode: GradMode) {
    assert_eq!(m.cols(), out.len());
    let cols = out.len();
    if threads <= 1 || cols < 16 || m.rows() * cols < (1 << 16) {
        return column_sums_serial(m, out, mode);
    }
    let left = threads / 2;
    let split = cols * left / threads;
    let (out_left, out_right) = out.split_at_mut(split);
    let (m_left, m_right) = (m.cols_band(0, split), m.cols_band(split, cols - split));
    rayon::join(|| column_sums(left, m_left, out_left, mode), || column_sums(threads - left, m_right, out_right, mode));
}

widest_fn! {
    fn column_sums_serial(m: MatRef, out: &mut [f32], mode: GradMode) {
        if mode == GradMode::Overwrite {
            out.fill(0.0);
        }
        for i in 0..m.rows() {
            let row = m.row(i);
            out.iter_mut().zip(row).for_each(|(o, v)| *o += v);
        }
    }
}
