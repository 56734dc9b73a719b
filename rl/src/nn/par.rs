//! Splitting the elementwise passes of a layer (bias + activation, activation derivatives,
//! per-state broadcasts and sums) into row bands over the current rayon pool, so that with
//! `threads > 1` they do not stay serial next to the parallel products. `rayon::join` only:
//! no allocation. Each band runs through [`widest`] (the AVX-512/AVX2 copy of `f`
//! where the compiler inlines `f` into it).

use super::simd::widest;

/// Fewest elements per band: below this a pass stays on one thread.
const MIN_BAND_LEN: usize = 1 << 15;

/// Run `f(band_of_a, band_of_b, band_of_c)` over `threads` bands of corresponding whole rows of
/// `a` (rows of `a_row` elements), `b` (rows of `b_row`) and `c` (rows of `c_row`); `b` and `c`
/// hold at least as many rows as `a` (`a.len() / a_row`), only those rows are passed on.
#[allow(clippy::too_many_arguments)]
pub fn zip3_row_bands<F>(
    threads: usize,
    a: &mut [f32],
    a_row: usize,
    b: &[f32],
    b_row: usize,
    c: &[f32],
    c_row: usize,
    f: &F,
) where
    F: Fn(&mut [f32], &[f32], &[f32]) + Sync,
{
    let rows = a.len().checked_div(a_row).unwrap_or(0);
    let (b, c) = (&b[..rows * b_row], &c[..rows * c_row]);
    if threads <= 1 || rows < 2 || a.len() < 2 * MIN_BAND_LEN {
        return widest(|| f(a, b, c));
    }
    let left = threads / 2;
    let top = rows * left / threads;
    let (a_top, a_bottom) = a.split_at_mut(top * a_row);
    let (b_top, b_bottom) = b.split_at(top * b_row);
    let (c_top, c_bottom) = c.split_at(top * c_row);
    rayon::join(
        || zip3_row_bands(left, a_top, a_row, b_top, b_row, c_top, c_row, f),
        || zip3_row_bands(threads - left, a_bottom, a_row, b_bottom, b_row, c_bottom, c_row, f),
    );
}

/// [`zip3_row_bands`] over two arrays.
pub fn zip_row_bands<F>(threads: usize, a: &mut [f32], a_row: usize, b: &[f32], b_row: usize, f: &F)
where
    F: Fn(&mut [f32], &[f32]) + Sync,
{
    zip3_row_bands(threads, a, a_row, b, b_row, &[], 0, &|a: &mut [f32], b: &[f32], _: &[f32]| f(a, b));
}

/// [`zip3_row_bands`] over one array.
pub fn row_bands<F>(threads: usize, a: &mut [f32], row_len: usize, f: &F)
where
    F: Fn(&mut [f32]) + Sync,
{
    zip3_row_bands(threads, a, row_len, &[], 0, &[], 0, &|band: &mut [f32], _: &[f32], _: &[f32]| f(band));
}
