//! The one matrix product of `nn`: [`sgemm`], `C = alpha * A B + beta * C` on strided f32 views,
//! routed to a GEMM crate chosen by a bench ([`Backend`]), so the backend can be swapped here
//! without touching the layers.
//!
//! # Why `gemm`
//! Measured on the workload that dominates the learner: one 256 -> 256 layer over 12,800 rows
//! (256 states x 50 sampled actions), PyTorch layout (W is [out, in]): forward `Y = X W^T`,
//! backward `dX = dY W` and `dW = dY^T X`, each 2 * 12800 * 256 * 256 = 1.68 GFLOP. Machine:
//! 2-core KVM Intel Xeon with AVX-512F/BW/DQ/VL and FMA (2 MiB L2 per core), rustc 1.95;
//! `gemm` 0.19 with its `x86-v4` feature (the AVX-512 kernels; without it `gemm` stops at
//! AVX2+FMA), `matrixmultiply` 0.3.11 (default features: runtime AVX-512/AVX2/FMA dispatch),
//! numpy 2.4.6 on OpenBLAS 0.3.31 (SkylakeX kernels) via `tools/bench_numpy_sgemm.py`.
//! GFLOP/s, best of 15 (the summary printed by `cargo bench --bench nn`; the machine is shared,
//! so the criterion medians of the same bench scatter by 10-20%):
//!
//! | backend                      | threads | `X W^T` | `dY W` | `dY^T X` | all three |
//! | ---------------------------- | ------- | ------- | ------ | -------- | --------- |
//! | `gemm` (AVX-512)             | 1       | 154     | 154    | 129      | 145       |
//! | `matrixmultiply`             | 1       | 122     | 120    | 109      | 117       |
//! | numpy / OpenBLAS             | 1       | 123     | 119    | 117      | 119       |
//! | `gemm`, 2 row bands          | 2       | 256     | 253    | 210      | 238       |
//! | `matrixmultiply`, 2 row bands| 2       | 214     | 208    | 200      | 207       |
//! | numpy / OpenBLAS             | 2       | 202     | 228    | 233      | 220       |
//!
//! `gemm` is the faster crate on one thread (+24% over `matrixmultiply`, +22% over numpy) and
//! on two (+15%, +8%), hence [`DEFAULT_BACKEND`]. `gemm`'s own `Parallelism::Rayon(2)` did
//! worse than row bands on `dY^T X` (~140 against ~200 GFLOP/s), so threads are ours (below).
//!
//! # Threads
//! `threads > 1` splits the rows of `C` into `threads` bands computed with `rayon::join` on the
//! current rayon pool (the global pool when called outside one), each band a single-threaded
//! product, for every backend. That needs no support from the crate and keeps each band's
//! packing private to its thread. The elementwise passes of the layers use the same count.
//!
//! # Allocation
//! `sgemm` itself allocates nothing. Both crates allocate their packing buffers inside each call
//! (`gemm`: a `MemBuffer` for packed panels and a small `Vec<bool>`; `matrixmultiply`: one aligned
//! packing buffer), a few hundred KiB freed on return, which is noise next to the ~10 ms product.
//! [`Backend::Reference`] allocates nothing at all; the allocation test uses it to prove that the
//! layers above make no allocation of their own.

/// A read-only view of an f32 matrix inside a slice: element (i, j) is
/// `data[i * row_stride + j * col_stride]`. A row-major `[rows, cols]` matrix has
/// `row_stride = cols, col_stride = 1`; [`MatRef::t`] swaps the strides (a transpose, no copy).
#[derive(Clone, Copy, Debug)]
pub struct MatRef<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    row_stride: usize,
    col_stride: usize,
}

impl<'a> MatRef<'a> {
    /// A contiguous row-major `[rows, cols]` matrix at the start of `data`.
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self::strided(data, rows, cols, cols, 1)
    }

    /// A matrix with explicit strides (e.g. a block of columns of a wider row-major matrix).
    /// Panics if an element would fall outside `data`.
    pub fn strided(data: &'a [f32], rows: usize, cols: usize, row_stride: usize, col_stride: usize) -> Self {
        assert!(
            fits(data.len(), rows, cols, row_stride, col_stride),
            "MatRef {rows}x{cols} (strides {row_stride}, {col_stride}) outside a slice of {}",
            data.len()
        );
        Self { data, rows, cols, row_stride, col_stride }
    }

    /// The transpose (same data, swapped shape and strides).
    pub fn t(self) -> Self {
        Self { rows: self.cols, cols: self.rows, row_stride: self.col_stride, col_stride: self.row_stride, ..self }
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Row `i` as a slice (views with unit column stride only).
    pub fn row(&self, i: usize) -> &'a [f32] {
        assert_eq!(self.col_stride, 1, "row() of a view with column stride {}", self.col_stride);
        let start = i * self.row_stride;
        &self.data[start..start + self.cols]
    }

    fn at(&self, i: usize, j: usize) -> f32 {
        self.data[i * self.row_stride + j * self.col_stride]
    }

    /// Columns `c0..c0 + cols` (a block of columns of the matrix).
    pub fn cols_band(self, c0: usize, cols: usize) -> Self {
        assert!(c0 + cols <= self.cols, "columns {c0}..{} of a {}-column view", c0 + cols, self.cols);
        let start = (c0 * self.col_stride).min(self.data.len());
        Self { data: &self.data[start..], cols, ..self }
    }

    /// Rows `r0..r0 + rows` (a band of the matrix).
    fn rows_band(self, r0: usize, rows: usize) -> Self {
        let start = (r0 * self.row_stride).min(self.data.len());
        Self { data: &self.data[start..], rows, ..self }
    }
}

/// A mutable view of an f32 matrix with unit column stride: element (i, j) is
/// `data[i * row_stride + j]` (a row-major matrix, or a block of columns of a wider one).
#[derive(Debug)]
pub struct MatMut<'a> {
    data: &'a mut [f32],
    rows: usize,
    cols: usize,
    row_stride: usize,
}

impl<'a> MatMut<'a> {
    /// A contiguous row-major `[rows, cols]` matrix at the start of `data`.
    pub fn new(data: &'a mut [f32], rows: usize, cols: usize) -> Self {
        Self::strided(data, rows, cols, cols)
    }

    /// A `[rows, cols]` matrix whose rows start `row_stride` elements apart (`row_stride >= cols`).
    pub fn strided(data: &'a mut [f32], rows: usize, cols: usize, row_stride: usize) -> Self {
        assert!(row_stride >= cols || rows <= 1, "MatMut rows would overlap: row_stride {row_stride} < cols {cols}");
        assert!(
            fits(data.len(), rows, cols, row_stride, 1),
            "MatMut {rows}x{cols} (row stride {row_stride}) outside a slice of {}",
            data.len()
        );
        Self { data, rows, cols, row_stride }
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Split into rows `..r` and `r..` (disjoint, so both can be written from different threads).
    fn split_rows(self, r: usize) -> (MatMut<'a>, MatMut<'a>) {
        let (rows, cols, row_stride) = (self.rows, self.cols, self.row_stride);
        let at = (r * row_stride).min(self.data.len());
        let (top, bottom) = self.data.split_at_mut(at);
        (MatMut { data: top, rows: r, cols, row_stride }, MatMut { data: bottom, rows: rows - r, cols, row_stride })
    }
}

/// Whether a `[rows, cols]` view with these strides stays inside a slice of `len` elements.
fn fits(len: usize, rows: usize, cols: usize, row_stride: usize, col_stride: usize) -> bool {
    rows == 0 || cols == 0 || (rows - 1) * row_stride + (cols - 1) * col_stride < len
}

/// Which GEMM implementation [`sgemm`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// The `gemm` crate (sarah-ek), runtime dispatch up to AVX-512 (`x86-v4` feature on).
    Gemm,
    /// The `matrixmultiply` crate (bluss), runtime AVX-512/AVX2/FMA dispatch.
    MatrixMultiply,
    /// A plain triple loop in f32: slow, allocation-free, the oracle of the tests.
    Reference,
}

impl Backend {
    pub fn name(self) -> &'static str {
        match self {
            Backend::Gemm => "gemm",
            Backend::MatrixMultiply => "matrixmultiply",
            Backend::Reference => "reference",
        }
    }
}

/// The backend picked by the bench in this module's doc.
pub const DEFAULT_BACKEND: Backend = Backend::Gemm;

/// How products run: the backend and the number of row bands computed in parallel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GemmConfig {
    pub backend: Backend,
    /// Row bands of `C` computed in parallel on the current rayon pool (1 = this thread only);
    /// the layers' elementwise passes are split the same way.
    pub threads: usize,
}

impl Default for GemmConfig {
    fn default() -> Self {
        Self { backend: DEFAULT_BACKEND, threads: 1 }
    }
}

impl GemmConfig {
    pub fn with_threads(threads: usize) -> Self {
        Self { threads, ..Self::default() }
    }
}

/// Fewest rows of `C` per band when splitting over threads.
const MIN_BAND_ROWS: usize = 32;

/// `C = alpha * A B + beta * C` with `A` `[m, k]`, `B` `[k, n]`, `C` `[m, n]`. With `beta == 0`
/// the old contents of `C` are never read (NaN or garbage there is fine). Panics on a shape mismatch.
pub fn sgemm(cfg: GemmConfig, alpha: f32, a: MatRef, b: MatRef, beta: f32, c: MatMut) {
    assert_eq!(a.cols, b.rows, "sgemm: A is {}x{} but B is {}x{}", a.rows, a.cols, b.rows, b.cols);
    assert_eq!((c.rows, c.cols), (a.rows, b.cols), "sgemm: C is {}x{}, A B is {}x{}", c.rows, c.cols, a.rows, b.cols);
    banded(cfg.backend, cfg.threads.max(1), alpha, a, b, beta, c);
}

/// Split `C` (and `A`) into `threads` row bands and run them through `rayon::join`.
fn banded(backend: Backend, threads: usize, alpha: f32, a: MatRef, b: MatRef, beta: f32, c: MatMut) {
    let m = c.rows;
    if threads <= 1 || m < 2 * MIN_BAND_ROWS {
        return product(backend, alpha, a, b, beta, c);
    }
    let left = threads / 2;
    let top_rows = m * left / threads;
    let (c_top, c_bottom) = c.split_rows(top_rows);
    let (a_top, a_bottom) = (a.rows_band(0, top_rows), a.rows_band(top_rows, m - top_rows));
    rayon::join(
        || banded(backend, left, alpha, a_top, b, beta, c_top),
        || banded(backend, threads - left, alpha, a_bottom, b, beta, c_bottom),
    );
}

/// One single-threaded product on one backend.
fn product(backend: Backend, alpha: f32, a: MatRef, b: MatRef, beta: f32, c: MatMut) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 || alpha == 0.0 {
        return scale(beta, c);
    }
    match backend {
        Backend::Gemm => unsafe {
            // SAFETY: `MatRef::strided`/`MatMut::strided` checked that every element of the three
            // views lies inside its slice, `C` is borrowed mutably (no aliasing with A or B), and
            // the strides are those of the views. `gemm` computes
            // dst = alpha_g * dst + beta_g * lhs rhs, reading dst only when `read_dst`.
            gemm::gemm(
                m,
                n,
                k,
                c.data.as_mut_ptr(),
                1,
                c.row_stride as isize,
                beta != 0.0,
                a.data.as_ptr(),
                a.col_stride as isize,
                a.row_stride as isize,
                b.data.as_ptr(),
                b.col_stride as isize,
                b.row_stride as isize,
                beta,
                alpha,
                false,
                false,
                false,
                gemm::Parallelism::None,
            )
        },
        Backend::MatrixMultiply => unsafe {
            // SAFETY: as above; `matrixmultiply` does not read C when beta == 0.
            matrixmultiply::sgemm(
                m,
                k,
                n,
                alpha,
                a.data.as_ptr(),
                a.row_stride as isize,
                a.col_stride as isize,
                b.data.as_ptr(),
                b.row_stride as isize,
                b.col_stride as isize,
                beta,
                c.data.as_mut_ptr(),
                c.row_stride as isize,
                1,
            )
        },
        Backend::Reference => reference(alpha, a, b, beta, c),
    }
}

/// `C = beta * C` (`beta == 0` writes zeros without reading).
fn scale(beta: f32, c: MatMut) {
    for i in 0..c.rows {
        let row = &mut c.data[i * c.row_stride..i * c.row_stride + c.cols];
        if beta == 0.0 {
            row.fill(0.0);
        } else {
            row.iter_mut().for_each(|x| *x *= beta);
        }
    }
}

/// The triple loop: each `C[i][j]` is a dot product accumulated in f32 over `p = 0..k`.
fn reference(alpha: f32, a: MatRef, b: MatRef, beta: f32, c: MatMut) {
    for i in 0..a.rows {
        for j in 0..b.cols {
            let mut acc = 0.0f32;
            for p in 0..a.cols {
                acc += a.at(i, p) * b.at(p, j);
            }
            let dst = &mut c.data[i * c.row_stride + j];
            *dst = if beta == 0.0 { alpha * acc } else { alpha * acc + beta * *dst };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_index_and_transpose() {
        let data: Vec<f32> = (0..12).map(|i| i as f32).collect();
        let m = MatRef::new(&data, 3, 4);
        assert_eq!((m.rows(), m.cols(), m.at(1, 2)), (3, 4, 6.0));
        let t = m.t();
        assert_eq!((t.rows(), t.cols(), t.at(2, 1)), (4, 3, 6.0));
        let block = MatRef::strided(&data[1..], 3, 2, 4, 1);
        assert_eq!(block.row(2), &[9.0, 10.0]);
    }

    #[test]
    #[should_panic(expected = "outside a slice")]
    fn views_are_bounds_checked() {
        let data = [0.0f32; 11];
        MatRef::new(&data, 3, 4);
    }

    #[test]
    fn banded_split_covers_every_row() {
        // 3 threads over 100 rows: bands of 33 / 33 / 34 rows, each the product of its own rows.
        let (m, k, n) = (100, 3, 2);
        let a: Vec<f32> = (0..m * k).map(|i| (i % 7) as f32).collect();
        let b = [1.0f32, 0.0, 0.0, 1.0, 1.0, 1.0];
        let mut c = vec![f32::NAN; m * n];
        let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
        pool.install(|| {
            sgemm(
                GemmConfig { backend: Backend::Reference, threads: 3 },
                1.0,
                MatRef::new(&a, m, k),
                MatRef::new(&b, k, n),
                0.0,
                MatMut::new(&mut c, m, n),
            )
        });
        for i in 0..m {
            assert_eq!(c[i * n], a[i * k] + a[i * k + 2]);
            assert_eq!(c[i * n + 1], a[i * k + 1] + a[i * k + 2]);
        }
    }
}
