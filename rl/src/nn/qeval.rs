//! Forward-only evaluation of a Q network `Q([s, a])` on `N` actions per state, the hot path of
//! the trust-region update (`B * N = 12,800` rows per critic per step), kept in cache.
//!
//! [`super::Mlp::forward_split`] runs each layer over all rows before the next one, so every
//! `[B * N, 256]` activation goes out to memory and back (13 MB per layer) and the elementwise
//! passes (bias, ReLU, the state-part broadcast) are memory-bound sweeps of their own. Nothing
//! here needs a backward pass, so [`eval_split`] instead walks the rows in chunks of a few states
//! (about [`CHUNK_ROWS`] rows, two ping-pong buffers that stay in L2), runs every layer on a chunk
//! before moving on, and fuses the cheap parts into the passes that touch the data anyway:
//! - first layer: `act(W_s s + b)` once per state, then `+ W_a a` per row as `da` fused
//!   multiply-adds per output (`da` is 1..17: a GEMM with such a `k` is all overhead);
//! - hidden layers: one single-threaded GEMM per chunk, bias and activation on the chunk in cache;
//! - a one-output last layer: `b + w . act(z + b_prev)` fused with the last hidden activation.
//!
//! Threads take disjoint ranges of chunks (`rayon::join`), each with its own buffers, so no
//! product is split across cores and nothing is shared but the read-only weights.

use super::activation::Activation;
use super::gemm::{sgemm, GemmConfig, MatMut, MatRef};
use super::simd::widest_fn;
use super::Mlp;

/// Rows per chunk aimed at: two `[CHUNK_ROWS, 256]` f32 buffers are 2 MiB, about one core's L2 (512 and 6,400 rows measured slower; `cargo bench --bench nn -- q_12800` compares this with the cached forward).
pub const CHUNK_ROWS: usize = 1024;

/// Buffers of [`eval_split`] for up to `max_states` states, reused by every call.
#[derive(Clone, Debug)]
pub struct QEvalWorkspace {
    max_states: usize,
    /// `W_s s + b0` per state, `[max_states, h0]`.
    state_part: Vec<f32>,
    /// `W_a^T` `[da, h0]`, so the per-row action part runs along contiguous outputs.
    w_a_t: Vec<f32>,
    /// One pair of ping-pong chunk buffers per thread.
    chunks: Vec<ChunkBuffers>,
}

#[derive(Clone, Debug)]
struct ChunkBuffers {
    x: Vec<f32>,
    y: Vec<f32>,
}

impl QEvalWorkspace {
    /// Buffers for `mlp` over up to `max_states` states of `n_per_state` actions each, on
    /// `threads` threads.
    pub fn new(mlp: &Mlp, max_states: usize, n_per_state: usize, threads: usize) -> Self {
        let width = mlp.layers().iter().map(|l| l.fan_out).max().unwrap_or(0);
        let rows = chunk_states(n_per_state) * n_per_state.max(1);
        let h0 = mlp.layers()[0].fan_out;
        Self {
            max_states,
            state_part: vec![0.0; max_states * h0],
            w_a_t: vec![0.0; mlp.in_dim() * h0],
            chunks: (0..threads.max(1))
                .map(|_| ChunkBuffers { x: vec![0.0; rows * width], y: vec![0.0; rows * width] })
                .collect(),
        }
    }

    pub fn threads(&self) -> usize {
        self.chunks.len()
    }
}

/// States per chunk: about [`CHUNK_ROWS`] rows, at least one state.
fn chunk_states(n_per_state: usize) -> usize {
    (CHUNK_ROWS / n_per_state.max(1)).max(1)
}

/// `out[r] = Q([states[r / N], actions[r]])` for `B * N` rows (`N = n_per_state`), the same
/// function as [`Mlp::forward_split`] (equal up to f32 summation order), caching nothing.
/// `states` is `[B, ds]`, `actions` `[B * N, da]` with `ds + da = mlp.in_dim()`; `out` holds
/// `B * N * out_dim` values.
pub fn eval_split(
    mlp: &Mlp,
    ws: &mut QEvalWorkspace,
    states: &[f32],
    actions: &[f32],
    n_per_state: usize,
    out: &mut [f32],
) {
    let layers = mlp.layers();
    let first = layers[0];
    let (in_dim, h0, out_dim) = (mlp.in_dim(), first.fan_out, mlp.out_dim());
    assert!(n_per_state > 0, "n_per_state must be positive");
    assert_eq!(actions.len() % n_per_state, 0, "actions length {} is not a multiple of N", actions.len());
    // B * ds + B * N * da = B * in_dim.
    let per_state = states.len() + actions.len() / n_per_state;
    assert_eq!(per_state % in_dim, 0, "states and actions do not split into rows of in_dim {in_dim}");
    let n_states = per_state / in_dim;
    assert!(n_states > 0 && n_states <= ws.max_states, "{n_states} states, workspace holds {}", ws.max_states);
    let state_dim = states.len() / n_states;
    let action_dim = in_dim - state_dim;
    let rows = n_states * n_per_state;
    assert_eq!(out.len(), rows * out_dim, "out has {} entries, {rows} rows x {out_dim} expected", out.len());
    assert!(layers.len() >= 2, "eval_split needs a hidden layer");

    // The state part, once per state: [B, ds] x W_s^T + b0 (pre-activation).
    let params = mlp.params();
    let w0 = first.weight(params);
    let w_s = MatRef::strided(w0, h0, state_dim, in_dim, 1);
    let state_part = &mut ws.state_part[..n_states * h0];
    sgemm(
        GemmConfig::default(),
        1.0,
        MatRef::new(states, n_states, state_dim),
        w_s.t(),
        0.0,
        MatMut::new(state_part, n_states, h0),
    );
    Activation::Identity.bias_apply(state_part, first.bias(params));
    for i in 0..action_dim {
        for j in 0..h0 {
            ws.w_a_t[i * h0 + j] = w0[j * in_dim + state_dim + i];
        }
    }

    let job = Job {
        mlp,
        state_part: &ws.state_part[..n_states * h0],
        w_a_t: &ws.w_a_t[..action_dim * h0],
        actions,
        action_dim,
        n_per_state,
        per_chunk: chunk_states(n_per_state),
    };
    let n_chunks = n_states.div_ceil(job.per_chunk);
    run_chunks(&job, &mut ws.chunks, 0, n_chunks, n_states, out);
}

/// What every chunk reads.
struct Job<'a> {
    mlp: &'a Mlp,
    state_part: &'a [f32],
    w_a_t: &'a [f32],
    actions: &'a [f32],
    action_dim: usize,
    n_per_state: usize,
    per_chunk: usize,
}

/// Chunks `c0..c1` into `out` (which starts at chunk `c0`), over the threads of `bufs`.
fn run_chunks(job: &Job, bufs: &mut [ChunkBuffers], c0: usize, c1: usize, n_states: usize, out: &mut [f32]) {
    if bufs.len() > 1 && c1 - c0 > 1 {
        let left_threads = bufs.len() / 2;
        let mid = c0 + (c1 - c0) * left_threads / bufs.len();
        let split_rows = (mid * job.per_chunk).min(n_states) * job.n_per_state - c0 * job.per_chunk * job.n_per_state;
        let (out_l, out_r) = out.split_at_mut(split_rows * job.mlp.out_dim());
        let (bufs_l, bufs_r) = bufs.split_at_mut(left_threads);
        rayon::join(
            || run_chunks(job, bufs_l, c0, mid, n_states, out_l),
            || run_chunks(job, bufs_r, mid, c1, n_states, out_r),
        );
        return;
    }
    let buf = &mut bufs[0];
    let out_dim = job.mlp.out_dim();
    let mut written = 0;
    for c in c0..c1 {
        let s0 = c * job.per_chunk;
        let s1 = (s0 + job.per_chunk).min(n_states);
        let rows = (s1 - s0) * job.n_per_state;
        eval_chunk(job, buf, s0, s1, &mut out[written..written + rows * out_dim]);
        written += rows * out_dim;
    }
}

widest_fn! {
    /// All layers on the rows of states `s0..s1`, the elementwise parts in the CPU's widest vectors.
    fn eval_chunk(job: &Job, buf: &mut ChunkBuffers, s0: usize, s1: usize, out: &mut [f32]) {
        let mlp = job.mlp;
        let layers = mlp.layers();
        let (params, hidden) = (mlp.params(), mlp.hidden_activation());
        let (n, da) = (job.n_per_state, job.action_dim);
        let h0 = layers[0].fan_out;
        let rows = (s1 - s0) * n;

        let last = layers.len() - 1;
        // The last hidden activation is fused into a one-output head; otherwise applied here.
        let fuse_head = layers[last].fan_out == 1;
        let first_act = if fuse_head && last == 1 { Activation::Identity } else { hidden };

        // Layer 0: x[r] = act(state_part[s] + W_a a_r), one pass per row.
        let x = &mut buf.x[..rows * h0];
        match da {
            1 => first_layer::<1>(job, x, s0, s1, first_act),
            2 => first_layer::<2>(job, x, s0, s1, first_act),
            3 => first_layer::<3>(job, x, s0, s1, first_act),
            6 => first_layer::<6>(job, x, s0, s1, first_act),
            8 => first_layer::<8>(job, x, s0, s1, first_act),
            17 => first_layer::<17>(job, x, s0, s1, first_act),
            _ => first_layer::<0>(job, x, s0, s1, first_act),
        }

        // Hidden layers 1..last: pre-activation by GEMM, bias (+ activation unless fused below).
        let (mut cur, mut nxt) = (&mut buf.x, &mut buf.y);
        for l in 1..last {
            let layer = layers[l];
            let x = MatRef::new(&cur[..rows * layer.fan_in], rows, layer.fan_in);
            let w_t = MatRef::new(layer.weight(params), layer.fan_out, layer.fan_in).t();
            let y = &mut nxt[..rows * layer.fan_out];
            sgemm(GemmConfig::default(), 1.0, x, w_t, 0.0, MatMut::new(y, rows, layer.fan_out));
            if fuse_head && l + 1 == last {
                Activation::Identity.bias_apply(y, layer.bias(params));
            } else {
                hidden.bias_apply(y, layer.bias(params));
            }
            std::mem::swap(&mut cur, &mut nxt);
        }

        let head = layers[last];
        if fuse_head {
            // out[r] = b + sum_j w_j act(z_rj): z already has its bias.
            let (w, b) = (head.weight(params), head.bias(params)[0]);
            let output = mlp.output_activation();
            for (r, o) in out.iter_mut().enumerate().take(rows) {
                let z = &cur[r * head.fan_in..(r + 1) * head.fan_in];
                let mut v = [b + dot_act(z, w, hidden)];
                output.apply(&mut v);
                *o = v[0];
            }
        } else {
            let x = MatRef::new(&cur[..rows * head.fan_in], rows, head.fan_in);
            let w_t = MatRef::new(head.weight(params), head.fan_out, head.fan_in).t();
            sgemm(
                GemmConfig::default(),
                1.0,
                x,
                w_t,
                0.0,
                MatMut::new(&mut out[..rows * head.fan_out], rows, head.fan_out),
            );
            mlp.output_activation().bias_apply(&mut out[..rows * head.fan_out], head.bias(params));
        }
    }
}

/// Layer 0 on the rows of states `s0..s1` into `x`. `DA` is the action size as a constant (0:
/// read it from `job`) so that the loop over the action's coordinates unrolls; [`eval_chunk`]
/// instantiates it for the six tasks' sizes (Swimmer 2, Hopper 3, Walker2d and HalfCheetah 6,
/// Ant 8, Humanoid 17).
#[inline(always)]
fn first_layer<const DA: usize>(job: &Job, x: &mut [f32], s0: usize, s1: usize, act: Activation) {
    let da = if DA == 0 { job.action_dim } else { DA };
    let (n, h0) = (job.n_per_state, job.mlp.layers()[0].fan_out);
    for s in s0..s1 {
        let sp = &job.state_part[s * h0..(s + 1) * h0];
        for k in 0..n {
            let r = (s - s0) * n + k;
            let a = &job.actions[(s * n + k) * da..(s * n + k + 1) * da];
            first_layer_row(&mut x[r * h0..(r + 1) * h0], sp, &job.w_a_t[..da * h0], a, da, act);
        }
    }
}

/// `row = act(sp + sum_i a_i W_a[:, i])` (`w_a_t` is `W_a^T`, `[da, h0]`), added in the order
/// of `i` for every output, 16 outputs at a time in registers (one pass over the row).
#[inline(always)]
fn first_layer_row(row: &mut [f32], sp: &[f32], w_a_t: &[f32], a: &[f32], da: usize, act: Activation) {
    const L: usize = 16;
    let h0 = row.len();
    let (sp, a) = (&sp[..h0], &a[..da]);
    let blocks = h0 / L * L;
    for j0 in (0..blocks).step_by(L) {
        let mut v = [0.0f32; L];
        v.copy_from_slice(&sp[j0..j0 + L]);
        for i in 0..da {
            let w = &w_a_t[i * h0 + j0..i * h0 + j0 + L];
            for l in 0..L {
                v[l] += a[i] * w[l];
            }
        }
        act.apply(&mut v);
        row[j0..j0 + L].copy_from_slice(&v);
    }
    for j in blocks..h0 {
        let mut v = [sp[j]];
        for i in 0..da {
            v[0] += a[i] * w_a_t[i * h0 + j];
        }
        act.apply(&mut v);
        row[j] = v[0];
    }
}

/// `sum_j w_j act(z_j)` with 16 independent partial sums (vectorisable).
#[inline(always)]
fn dot_act(z: &[f32], w: &[f32], act: Activation) -> f32 {
    const L: usize = 16;
    let mut acc = [0.0f32; L];
    let (zc, wc) = (z.chunks_exact(L), w.chunks_exact(L));
    let (z_rest, w_rest) = (zc.remainder(), wc.remainder());
    for (zb, wb) in zc.zip(wc) {
        let mut v = [0.0f32; L];
        v.copy_from_slice(zb);
        act.apply(&mut v);
        for i in 0..L {
            acc[i] += v[i] * wb[i];
        }
    }
    let mut tail = 0.0;
    for (&zi, &wi) in z_rest.iter().zip(w_rest) {
        let mut v = [zi];
        act.apply(&mut v);
        tail += v[0] * wi;
    }
    acc.iter().sum::<f32>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Activation, MlpWorkspace};
    use rand::{Rng, SeedableRng};

    fn check(sizes: &[usize], n_states: usize, n: usize, threads: usize) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mlp = Mlp::new(sizes, Activation::Relu, Activation::Identity, &mut rng);
        let (ds, da) = (5, sizes[0] - 5);
        let states: Vec<f32> = (0..n_states * ds).map(|_| rng.random_range(-1.0..1.0)).collect();
        let actions: Vec<f32> = (0..n_states * n * da).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut ws = MlpWorkspace::new_split(&mlp, n_states * n, n_states);
        let reference = mlp.forward_split(&mut ws, &states, &actions, n).to_vec();
        let mut qws = QEvalWorkspace::new(&mlp, n_states, n, threads);
        let mut out = vec![f32::NAN; reference.len()];
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| eval_split(&mlp, &mut qws, &states, &actions, n, &mut out));
        for (r, (a, b)) in out.iter().zip(&reference).enumerate() {
            assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{sizes:?} row {r}: {a} vs {b}");
        }
    }

    #[test]
    fn equals_forward_split() {
        check(&[8, 32, 32, 1], 13, 7, 1);
        check(&[8, 32, 32, 1], 37, 50, 2);
        check(&[8, 64, 1], 11, 50, 2);
        check(&[6, 16, 24, 16, 3], 20, 30, 3);
        // Widths that are not a multiple of the 16-output blocks of the first layer.
        check(&[8, 40, 1], 9, 5, 1);
        check(&[7, 21, 13, 1], 9, 5, 2);
        // Action sizes of the generic first layer (4) and of Humanoid (17).
        check(&[9, 32, 1], 7, 5, 1);
        check(&[22, 48, 32, 1], 5, 9, 2);
    }
}
