//! The multilayer perceptron of the learner's policy and Q networks: dense layers in PyTorch's
//! `nn.Linear` layout, a hidden activation after every layer but the last and an output
//! activation after the last, all parameters in one flat `Vec<f32>` (PyTorch's `parameters()`
//! order: `W0, b0, W1, b1, ...`) with a gradient vector of the same layout.
//!
//! A forward pass caches every layer's output in an [`MlpWorkspace`] (sized once for a maximum
//! batch, reused across calls), and the backward pass reads that cache: neither allocates.
//! [`Mlp::forward_split`] is the Q-network form `Q([s, a])` over `n_per_state` actions per state
//! with the first layer split (see [`super::split`]); [`Mlp::forward`] is the plain form.

use rand::Rng;

use super::activation::Activation;
use super::gemm::{GemmConfig, MatRef};
use super::init::init_linear;
use super::linear::{GradMode, Linear, SMALL_FAN_OUT};
use super::par::zip_row_bands;
use super::split::{backward_split, forward_split, SplitGrads, SplitInput};

/// A dense f32 MLP with flat parameter and gradient storage.
#[derive(Clone, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    hidden: Activation,
    output: Activation,
    params: Vec<f32>,
    grads: Vec<f32>,
}

impl Mlp {
    /// An MLP with layer widths `sizes = [in, h1, ..., out]` (at least two entries), `hidden`
    /// after each hidden layer and `output` after the last, initialised as PyTorch's
    /// `nn.Linear` does (see [`super::init`]) from `rng`, layer by layer, weight before bias.
    /// Gradients start at zero.
    pub fn new<R: Rng + ?Sized>(sizes: &[usize], hidden: Activation, output: Activation, rng: &mut R) -> Self {
        let mut mlp = Self::zeros(sizes, hidden, output);
        for layer in mlp.layers.clone() {
            let (w, b) = layer.weight_bias_mut(&mut mlp.params);
            init_linear(w, b, layer.fan_in, rng);
        }
        mlp
    }

    /// The same architecture with all parameters zero (e.g. to load weights into).
    pub fn zeros(sizes: &[usize], hidden: Activation, output: Activation) -> Self {
        assert!(sizes.len() >= 2, "an MLP needs at least input and output sizes, got {sizes:?}");
        assert!(sizes.iter().all(|&s| s > 0), "layer sizes must be positive, got {sizes:?}");
        let mut offset = 0;
        let layers: Vec<Linear> = sizes
            .windows(2)
            .map(|w| {
                let layer = Linear { fan_in: w[0], fan_out: w[1], offset };
                offset += layer.n_params();
                layer
            })
            .collect();
        Self { layers, hidden, output, params: vec![0.0; offset], grads: vec![0.0; offset] }
    }

    pub fn layers(&self) -> &[Linear] {
        &self.layers
    }

    pub fn in_dim(&self) -> usize {
        self.layers[0].fan_in
    }

    pub fn out_dim(&self) -> usize {
        self.layers[self.layers.len() - 1].fan_out
    }

    /// Widest layer output (the size of a backprop buffer row).
    fn max_width(&self) -> usize {
        self.layers.iter().map(|l| l.fan_out.max(l.fan_in)).max().unwrap_or(0)
    }

    pub fn hidden_activation(&self) -> Activation {
        self.hidden
    }

    pub fn output_activation(&self) -> Activation {
        self.output
    }

    /// Number of parameters (weights and biases of all layers).
    pub fn n_params(&self) -> usize {
        self.params.len()
    }

    /// All parameters, flat: `W0, b0, W1, b1, ...`, each weight `[fan_out, fan_in]` row-major.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// The gradients, in the layout of [`Mlp::params`].
    pub fn grads(&self) -> &[f32] {
        &self.grads
    }

    pub fn grads_mut(&mut self) -> &mut [f32] {
        &mut self.grads
    }

    /// Parameters (mutable) and gradients together, for an optimizer step.
    pub fn params_and_grads_mut(&mut self) -> (&mut [f32], &mut [f32]) {
        (&mut self.params, &mut self.grads)
    }

    pub fn zero_grads(&mut self) {
        self.grads.fill(0.0);
    }

    /// Layer `l`'s weight `[fan_out, fan_in]` and bias `[fan_out]`.
    pub fn weight(&self, l: usize) -> &[f32] {
        self.layers[l].weight(&self.params)
    }

    pub fn bias(&self, l: usize) -> &[f32] {
        self.layers[l].bias(&self.params)
    }

    fn activation(&self, l: usize) -> Activation {
        if l + 1 == self.layers.len() {
            self.output
        } else {
            self.hidden
        }
    }

    /// Forward `x` `[rows, in_dim]` (rows = `x.len() / in_dim`, at most the workspace's
    /// `max_rows`), caching activations in `ws` for a backward pass; returns the output
    /// `[rows, out_dim]` (also [`MlpWorkspace::output`]).
    pub fn forward<'w>(&self, ws: &'w mut MlpWorkspace, x: &[f32]) -> &'w [f32] {
        ws.check(self);
        let in_dim = self.in_dim();
        assert_eq!(x.len() % in_dim, 0, "input length {} is not a multiple of in_dim {in_dim}", x.len());
        let rows = x.len() / in_dim;
        assert!(rows <= ws.max_rows, "{rows} rows exceed the workspace's max_rows {}", ws.max_rows);
        ws.input[..x.len()].copy_from_slice(x);
        let layer = &self.layers[0];
        layer.forward(
            ws.gemm,
            &self.params,
            MatRef::new(&ws.input[..x.len()], rows, in_dim),
            &mut ws.acts[0],
            self.activation(0),
        );
        self.forward_rest(ws, rows);
        ws.pass = Some(Pass::Plain { rows });
        ws.output()
    }

    /// Forward the Q-network form: row `r` of the input is `[states[r / n_per_state], actions[r]]`
    /// with `states` `[B, ds]`, `actions` `[B * n_per_state, da]`, `ds + da = in_dim`; the first
    /// layer's state part is computed once per state (see [`super::split`]). Returns the output
    /// `[B * n_per_state, out_dim]`; equal (up to f32 rounding) to [`Mlp::forward`] on the
    /// concatenated rows. The workspace needs `max_states >= B` ([`MlpWorkspace::new_split`]).
    pub fn forward_split<'w>(
        &self,
        ws: &'w mut MlpWorkspace,
        states: &[f32],
        actions: &[f32],
        n_per_state: usize,
    ) -> &'w [f32] {
        ws.check(self);
        assert!(n_per_state > 0, "n_per_state must be positive");
        let in_dim = self.in_dim();
        assert!(!states.is_empty() || actions.is_empty(), "no states but {} action entries", actions.len());
        // Rows of actions = B * N; B * ds + B * N * da = len(states) + len(actions), ds + da = in_dim.
        let (n_states, state_dim) = split_dims(states.len(), actions.len(), n_per_state, in_dim);
        let (action_dim, rows) = (in_dim - state_dim, n_states * n_per_state);
        assert!(rows <= ws.max_rows, "{rows} rows exceed the workspace's max_rows {}", ws.max_rows);
        assert!(n_states <= ws.max_states, "{n_states} states exceed the workspace's max_states {}", ws.max_states);
        ws.states[..states.len()].copy_from_slice(states);
        ws.input[..actions.len()].copy_from_slice(actions);
        let input = SplitInput {
            states: MatRef::new(&ws.states[..states.len()], n_states, state_dim),
            actions: MatRef::new(&ws.input[..actions.len()], rows, action_dim),
            n_per_state,
        };
        forward_split(
            ws.gemm,
            &self.layers[0],
            &self.params,
            input,
            &mut ws.state_part,
            &mut ws.acts[0],
            self.activation(0),
        );
        self.forward_rest(ws, rows);
        ws.pass = Some(Pass::Split { n_states, state_dim, n_per_state });
        ws.output()
    }

    /// Layers 1.. of a forward pass whose first layer output is in `ws.acts[0]`.
    fn forward_rest(&self, ws: &mut MlpWorkspace, rows: usize) {
        for l in 1..self.layers.len() {
            let layer = &self.layers[l];
            let (done, rest) = ws.acts.split_at_mut(l);
            let x = MatRef::new(&done[l - 1][..rows * layer.fan_in], rows, layer.fan_in);
            layer.forward(ws.gemm, &self.params, x, &mut rest[0], self.activation(l));
        }
    }

    /// Backward from `d_out` = dL/d(output) `[rows, out_dim]` of the last forward pass in `ws`:
    /// parameter gradients into [`Mlp::grads`], overwritten or added per `mode`.
    pub fn backward(&mut self, ws: &mut MlpWorkspace, d_out: &[f32], mode: GradMode) {
        let mut grads = std::mem::take(&mut self.grads);
        self.backprop(ws, d_out, Some((&mut grads, mode)), false);
        self.grads = grads;
    }

    /// [`Mlp::backward`] plus the input gradients into the workspace: after a plain forward
    /// [`MlpWorkspace::input_grad`] `[rows, in_dim]`; after a split forward
    /// [`MlpWorkspace::state_grad`] `[B, ds]` and [`MlpWorkspace::action_grad`] `[B * N, da]`.
    pub fn backward_with_input_grad(&mut self, ws: &mut MlpWorkspace, d_out: &[f32], mode: GradMode) {
        let mut grads = std::mem::take(&mut self.grads);
        self.backprop(ws, d_out, Some((&mut grads, mode)), true);
        self.grads = grads;
    }

    /// Only the input gradients (as in [`Mlp::backward_with_input_grad`]), parameter gradients
    /// untouched: e.g. dQ/da for an actor update through a frozen critic.
    pub fn input_grad(&self, ws: &mut MlpWorkspace, d_out: &[f32]) {
        self.backprop(ws, d_out, None, true);
    }

    fn backprop(
        &self,
        ws: &mut MlpWorkspace,
        d_out: &[f32],
        mut grads: Option<(&mut [f32], GradMode)>,
        want_input_grad: bool,
    ) {
        ws.check(self);
        let pass = ws.pass.expect("backward before any forward pass on this workspace");
        let rows = pass.rows();
        let last = self.layers.len() - 1;
        let out_len = rows * self.out_dim();
        assert_eq!(d_out.len(), out_len, "d_out has {} entries, the last forward produced {out_len}", d_out.len());
        ws.delta[..out_len].copy_from_slice(d_out);
        let output = self.output;
        zip_row_bands(
            ws.gemm.threads,
            &mut ws.delta[..out_len],
            self.out_dim(),
            &ws.acts[last],
            self.out_dim(),
            &|d: &mut [f32], y: &[f32]| output.backprop(y, d),
        );
        for l in (1..=last).rev() {
            let layer = &self.layers[l];
            let x = MatRef::new(&ws.acts[l - 1][..rows * layer.fan_in], rows, layer.fan_in);
            if let Some((g, mode)) = grads.as_mut() {
                layer.backward_params(ws.gemm, x, &ws.delta, g, *mode);
            }
            let (hidden, threads) = (self.hidden, ws.gemm.threads);
            if layer.fan_out <= SMALL_FAN_OUT {
                layer.backward_input_through(
                    threads,
                    &self.params,
                    &ws.delta[..rows * layer.fan_out],
                    &ws.acts[l - 1],
                    hidden,
                    &mut ws.delta_prev,
                );
            } else {
                layer.backward_input(ws.gemm, &self.params, rows, &ws.delta, &mut ws.delta_prev);
                zip_row_bands(
                    threads,
                    &mut ws.delta_prev[..rows * layer.fan_in],
                    layer.fan_in,
                    &ws.acts[l - 1],
                    layer.fan_in,
                    &|d: &mut [f32], y: &[f32]| hidden.backprop(y, d),
                );
            }
            std::mem::swap(&mut ws.delta, &mut ws.delta_prev);
        }
        let first = &self.layers[0];
        match pass {
            Pass::Plain { rows } => {
                let x = MatRef::new(&ws.input[..rows * first.fan_in], rows, first.fan_in);
                if let Some((g, mode)) = grads {
                    first.backward_params(ws.gemm, x, &ws.delta, g, mode);
                }
                if want_input_grad {
                    first.backward_input(ws.gemm, &self.params, rows, &ws.delta, &mut ws.input_grad);
                }
            }
            Pass::Split { n_states, state_dim, n_per_state } => {
                let action_dim = first.fan_in - state_dim;
                let input = SplitInput {
                    states: MatRef::new(&ws.states[..n_states * state_dim], n_states, state_dim),
                    actions: MatRef::new(&ws.input[..rows * action_dim], rows, action_dim),
                    n_per_state,
                };
                let out = SplitGrads {
                    params: grads,
                    states: want_input_grad.then_some(&mut ws.state_grad[..]),
                    actions: want_input_grad.then_some(&mut ws.input_grad[..]),
                };
                backward_split(ws.gemm, first, &self.params, input, &ws.delta, &mut ws.state_delta, out);
            }
        }
        ws.input_grad_of = if want_input_grad { Some(pass) } else { None };
    }

    /// Polyak averaging of a target network: `self = beta * self + (1 - beta) * source`
    /// (parameters only; `beta = 1 - tau`).
    pub fn polyak_from(&mut self, source: &Mlp, beta: f32) {
        assert_eq!(self.layers, source.layers, "polyak_from: different architectures");
        super::polyak::polyak_update(&mut self.params, &source.params, beta);
    }
}

/// `(B, ds)` from the lengths of `states` (`B * ds`) and `actions` (`B * N * da`) with
/// `ds + da = in_dim`: `len_s + len_a / N = B * in_dim`.
fn split_dims(len_states: usize, len_actions: usize, n_per_state: usize, in_dim: usize) -> (usize, usize) {
    assert_eq!(
        len_actions % n_per_state,
        0,
        "actions length {len_actions} is not a multiple of n_per_state {n_per_state}"
    );
    let per_state_total = len_states + len_actions / n_per_state;
    assert_eq!(
        per_state_total % in_dim,
        0,
        "states ({len_states}) and actions ({len_actions}) do not make rows of in_dim {in_dim}"
    );
    let n_states = per_state_total / in_dim;
    if n_states == 0 {
        return (0, 0);
    }
    assert_eq!(len_states % n_states, 0, "states length {len_states} does not split over {n_states} states");
    (n_states, len_states / n_states)
}

/// What the last forward pass on a workspace was (the backward pass follows it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pass {
    Plain { rows: usize },
    Split { n_states: usize, state_dim: usize, n_per_state: usize },
}

impl Pass {
    fn rows(&self) -> usize {
        match *self {
            Pass::Plain { rows } => rows,
            Pass::Split { n_states, n_per_state, .. } => n_states * n_per_state,
        }
    }
}

/// Every buffer one [`Mlp`] needs for forward and backward passes of up to `max_rows` rows
/// (and, for [`Mlp::forward_split`], up to `max_states` states): allocated once, reused by every
/// call, so an update loop allocates nothing. Holds the cache of the last forward pass, so use
/// one workspace per network whose backward pass is still to come (e.g. one per twin critic).
#[derive(Clone, Debug)]
pub struct MlpWorkspace {
    gemm: GemmConfig,
    widths: Vec<usize>,
    max_rows: usize,
    max_states: usize,
    /// Copy of the plain input `[rows, in_dim]`, or of the actions `[rows, da]` of a split pass.
    input: Vec<f32>,
    /// Copy of the states `[B, ds]` of a split pass.
    states: Vec<f32>,
    /// `W_s s + b` `[B, h1]` of a split pass.
    state_part: Vec<f32>,
    /// `acts[l]`: output of layer `l` after its activation, `[rows, fan_out(l)]`.
    acts: Vec<Vec<f32>>,
    /// dL/d(pre-activation) of the layer being backpropagated, and of the one below.
    delta: Vec<f32>,
    delta_prev: Vec<f32>,
    /// Per-state sums of the first layer's delta `[B, h1]` (split pass).
    state_delta: Vec<f32>,
    /// dL/dx `[rows, in_dim]` (plain) or dL/d(actions) `[rows, da]` (split).
    input_grad: Vec<f32>,
    /// dL/d(states) `[B, ds]` (split).
    state_grad: Vec<f32>,
    pass: Option<Pass>,
    input_grad_of: Option<Pass>,
}

impl MlpWorkspace {
    /// Buffers for plain forward/backward passes of `mlp` over up to `max_rows` rows.
    pub fn new(mlp: &Mlp, max_rows: usize) -> Self {
        Self::new_split(mlp, max_rows, 0)
    }

    /// Buffers for plain passes of up to `max_rows` rows and split passes of up to `max_states`
    /// states (with `states * n_per_state <= max_rows`).
    pub fn new_split(mlp: &Mlp, max_rows: usize, max_states: usize) -> Self {
        let (in_dim, h1, width) = (mlp.in_dim(), mlp.layers[0].fan_out, mlp.max_width());
        Self {
            gemm: GemmConfig::default(),
            widths: widths(mlp).collect(),
            max_rows,
            max_states,
            input: vec![0.0; max_rows * in_dim],
            states: vec![0.0; max_states * in_dim],
            state_part: vec![0.0; max_states * h1],
            acts: mlp.layers.iter().map(|l| vec![0.0; max_rows * l.fan_out]).collect(),
            delta: vec![0.0; max_rows * width],
            delta_prev: vec![0.0; max_rows * width],
            state_delta: vec![0.0; max_states * h1],
            input_grad: vec![0.0; max_rows * in_dim],
            state_grad: vec![0.0; max_states * in_dim],
            pass: None,
            input_grad_of: None,
        }
    }

    /// Use this GEMM configuration (backend and threads) for the products.
    pub fn with_gemm(mut self, gemm: GemmConfig) -> Self {
        self.gemm = gemm;
        self
    }

    pub fn gemm(&self) -> GemmConfig {
        self.gemm
    }

    pub fn set_gemm(&mut self, gemm: GemmConfig) {
        self.gemm = gemm;
    }

    pub fn max_rows(&self) -> usize {
        self.max_rows
    }

    pub fn max_states(&self) -> usize {
        self.max_states
    }

    /// Output `[rows, out_dim]` of the last forward pass.
    pub fn output(&self) -> &[f32] {
        let pass = self.pass.expect("no forward pass yet");
        let last = self.acts.len() - 1;
        &self.acts[last][..pass.rows() * self.widths[last + 1]]
    }

    /// Output of hidden layer `l` (after its activation) in the last forward pass.
    pub fn layer_output(&self, l: usize) -> &[f32] {
        let pass = self.pass.expect("no forward pass yet");
        &self.acts[l][..pass.rows() * self.widths[l + 1]]
    }

    /// dL/dx `[rows, in_dim]` of the last backward pass that computed input gradients after a
    /// plain forward pass.
    pub fn input_grad(&self) -> &[f32] {
        match self.input_grad_of {
            Some(Pass::Plain { rows }) => &self.input_grad[..rows * self.widths[0]],
            _ => panic!("no input gradient of a plain pass (use backward_with_input_grad or input_grad after forward)"),
        }
    }

    /// dL/d(states) `[B, ds]` of the last split backward pass that computed input gradients.
    pub fn state_grad(&self) -> &[f32] {
        match self.input_grad_of {
            Some(Pass::Split { n_states, state_dim, .. }) => &self.state_grad[..n_states * state_dim],
            _ => panic!("no state gradient of a split pass"),
        }
    }

    /// dL/d(actions) `[B * N, da]` of the last split backward pass that computed input gradients.
    pub fn action_grad(&self) -> &[f32] {
        match self.input_grad_of {
            Some(Pass::Split { n_states, state_dim, n_per_state }) => {
                &self.input_grad[..n_states * n_per_state * (self.widths[0] - state_dim)]
            }
            _ => panic!("no action gradient of a split pass"),
        }
    }

    fn check(&self, mlp: &Mlp) {
        assert!(
            self.widths.iter().copied().eq(widths(mlp)),
            "workspace built for layer widths {:?}, not this MLP's",
            self.widths
        );
    }
}

/// `[in, h1, ..., out]` of an MLP.
fn widths(mlp: &Mlp) -> impl Iterator<Item = usize> + '_ {
    std::iter::once(mlp.in_dim()).chain(mlp.layers.iter().map(|l| l.fan_out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_dims_recovers_states_and_state_dim() {
        // B = 4 states of ds = 17, N = 50 actions of da = 6 each: in_dim 23.
        assert_eq!(split_dims(4 * 17, 4 * 50 * 6, 50, 23), (4, 17));
        assert_eq!(split_dims(0, 0, 50, 23), (0, 0));
    }

    #[test]
    fn layout_is_pytorch_parameters_order() {
        let mlp = Mlp::zeros(&[3, 4, 2], Activation::Relu, Activation::Identity);
        let l = mlp.layers();
        assert_eq!((l[0].offset, l[1].offset, mlp.n_params()), (0, 16, 16 + 10));
        assert_eq!((mlp.weight(1).len(), mlp.bias(1).len()), (8, 2));
    }
}
