//! The split first layer of a Q network `Q(s, a)` evaluated on `n_per_state` actions per state.
//!
//! The layer input is the concatenation `[s, a]` (`fan_in = ds + da`), so its weight splits into
//! column blocks `W = [W_s | W_a]` (`W_s` `[h, ds]`, `W_a` `[h, da]`, both views into the one
//! `[h, fan_in]` weight) and `z_r = W_s s_{r / N} + W_a a_r + b` for row `r` of `B * N` rows
//! (`N = n_per_state`, state `r / N`: the actions of a state are consecutive rows). The state part
//! `W_s s + b` is computed once per state (`B` rows) and broadcast over its `N` rows, so the layer
//! costs `B * ds + B * N * da` multiply-adds per output instead of `B * N * (ds + da)`.
//!
//! Backward: `dW_a = dZ^T A` over all `B * N` rows; the state part sees the per-state sums
//! `dZ_s[b] = sum_{j < N} dZ[b N + j]`, so `dW_s = dZ_s^T S`, `db = sum_b dZ_s[b]`,
//! `dS = dZ_s W_s` and `dA = dZ W_a`.

use super::activation::Activation;
use super::gemm::{sgemm, GemmConfig, MatMut, MatRef};
use super::linear::{column_sums, GradMode, Linear};
use super::par::zip_row_bands;

/// The split layer's inputs: `states` `[B, ds]` and `actions` `[B * n_per_state, da]`, row-major,
/// with `ds + da` the layer's `fan_in`.
#[derive(Clone, Copy, Debug)]
pub struct SplitInput<'a> {
    pub states: MatRef<'a>,
    pub actions: MatRef<'a>,
    pub n_per_state: usize,
}

impl<'a> SplitInput<'a> {
    pub fn n_states(&self) -> usize {
        self.states.rows()
    }

    pub fn rows(&self) -> usize {
        self.actions.rows()
    }

    fn state_dim(&self) -> usize {
        self.states.cols()
    }

    fn action_dim(&self) -> usize {
        self.actions.cols()
    }

    fn check(&self, layer: &Linear) {
        assert!(self.n_per_state > 0, "n_per_state must be positive");
        assert_eq!(self.rows(), self.n_states() * self.n_per_state, "actions must have n_states * n_per_state rows");
        assert_eq!(
            self.state_dim() + self.action_dim(),
            layer.fan_in,
            "state_dim + action_dim must equal the first layer's fan_in"
        );
    }
}

/// `W_s` `[h, ds]` and `W_a` `[h, da]`: the column blocks of a `[h, ds + da]` row-major matrix.
fn column_blocks<'a>(w: &'a [f32], layer: &Linear, state_dim: usize) -> (MatRef<'a>, MatRef<'a>) {
    let (h, fan_in) = (layer.fan_out, layer.fan_in);
    (MatRef::strided(w, h, state_dim, fan_in, 1), MatRef::strided(&w[state_dim..], h, fan_in - state_dim, fan_in, 1))
}

/// `y[r] = act(W_s s_{r / N} + W_a a_r + b)` into `y[..B * N * h]`, with `state_part[..B * h]`
/// the scratch for `W_s s + b`.
pub fn forward_split(
    gemm: GemmConfig,
    layer: &Linear,
    params: &[f32],
    input: SplitInput,
    state_part: &mut [f32],
    y: &mut [f32],
    act: Activation,
) {
    input.check(layer);
    let (h, n_states, rows) = (layer.fan_out, input.n_states(), input.rows());
    let (w_s, w_a) = column_blocks(layer.weight(params), layer, input.state_dim());
    let state_part = &mut state_part[..n_states * h];
    sgemm(gemm, 1.0, input.states, w_s.t(), 0.0, MatMut::new(state_part, n_states, h));
    Activation::Identity.bias_apply(state_part, layer.bias(params));
    let y = &mut y[..rows * h];
    sgemm(gemm, 1.0, input.actions, w_a.t(), 0.0, MatMut::new(y, rows, h));
    // Rows of N * h outputs per state, each plus that state's part.
    zip_row_bands(gemm.threads, y, input.n_per_state * h, state_part, h, &|y: &mut [f32], s_part: &[f32]| {
        for (y_block, s_row) in y.chunks_exact_mut(input.n_per_state * h).zip(s_part.chunks_exact(h)) {
            act.bias_apply(y_block, s_row);
        }
    });
}

/// Where the split layer's backward pass writes: parameter gradients (with their mode) and
/// the input gradients `dS` `[B, ds]` and `dA` `[B * N, da]`, each optional.
pub struct SplitGrads<'a> {
    pub params: Option<(&'a mut [f32], GradMode)>,
    pub states: Option<&'a mut [f32]>,
    pub actions: Option<&'a mut [f32]>,
}

/// Backward through the split layer from `dz` = dL/d(pre-activation) `[B * N, h]`, with
/// `state_delta[..B * h]` the scratch for the per-state sums `dZ_s`.
pub fn backward_split(
    gemm: GemmConfig,
    layer: &Linear,
    params: &[f32],
    input: SplitInput,
    dz: &[f32],
    state_delta: &mut [f32],
    out: SplitGrads,
) {
    input.check(layer);
    let (h, n_states, rows, ds, da) =
        (layer.fan_out, input.n_states(), input.rows(), input.state_dim(), input.action_dim());
    let dz_all = MatRef::new(&dz[..rows * h], rows, h);
    let state_delta = &mut state_delta[..n_states * h];
    let need_state_delta = out.params.is_some() || out.states.is_some();
    if need_state_delta {
        let n = input.n_per_state;
        zip_row_bands(gemm.threads, state_delta, h, &dz[..rows * h], n * h, &|sd: &mut [f32], dz: &[f32]| {
            for (sd_row, dz_block) in sd.chunks_exact_mut(h).zip(dz.chunks_exact(n * h)) {
                column_sums(1, MatRef::new(dz_block, n, h), sd_row, GradMode::Overwrite);
            }
        });
    }
    let dz_s = MatRef::new(state_delta, n_states, h);
    if let Some((grads, mode)) = out.params {
        let (dw, db) = layer.weight_bias_mut(grads);
        let fan_in = layer.fan_in;
        sgemm(gemm, 1.0, dz_all.t(), input.actions, mode.beta(), MatMut::strided(&mut dw[ds..], h, da, fan_in));
        sgemm(gemm, 1.0, dz_s.t(), input.states, mode.beta(), MatMut::strided(dw, h, ds, fan_in));
        column_sums(gemm.threads, dz_s, db, mode);
    }
    let (w_s, w_a) = column_blocks(layer.weight(params), layer, ds);
    if let Some(d_states) = out.states {
        sgemm(gemm, 1.0, dz_s, w_s, 0.0, MatMut::new(&mut d_states[..n_states * ds], n_states, ds));
    }
    if let Some(d_actions) = out.actions {
        sgemm(gemm, 1.0, dz_all, w_a, 0.0, MatMut::new(&mut d_actions[..rows * da], rows, da));
    }
}
