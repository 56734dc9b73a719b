//! Splitting the elementwise passes of a layer (bias + activation, activation derivatives,
//! per-state broadcasts and sums) into row bands over the current rayon pool, so that with
//! `threads > 1` they do not stay serial next to the parallel products. `rayon::join` only:
//! no allocation.

/// Fewest elements per band: below this a pass stays on one thread.
const MIN_BAND_LEN: usize = 1 << 15;

/// Run `f(band_of_a, band_of_b)` over `threads` bands of corresponding whole rows of `a`
/// (rows of `a_row` elements) and `b` (rows of `b_row`); both hold the same number of rows
/// (only the first `rows` rows are touched, `rows = a.len() / a_row`).
pub fn zip_row_bands<F>(threads: usize, a: &mut [f32], a_row: usize, b: &[f32], b_row: usize, f: &F)
where
    F: Fn(&mut [f32], &[f32]) + Sync,
{
    let rows = a.len().checked_div(a_row).unwrap_or(0);
    debug_assert!(b.len() >= rows * b_row);
    if threads <= 1 || rows < 2 || a.len() < 2 * MIN_BAND_LEN {
        return f(a, &b[..rows * b_row]);
    }
    let left = threads / 2;
    let top = rows * left / threads;
    let (a_top, a_bottom) = a.split_at_mut(top * a_row);
    let (b_top, b_bottom) = b.split_at(top * b_row);
    rayon::join(|| zip_row_bands(left, a_top, a_row, b_top, b_row, f), || zip_row_bands(threads - left, a_bottom, a_row, b_bottom, b_row, f));
}

/// Run `f(band)` over `threads` bands of whole rows (of `row_len` elements) of `a`.
pub fn row_bands<F>(threads: usize, a: &mut [f32], row_len: usize, f: &F)
where
    F: Fn(&mut [f32]) + Sync,
{
    zip_row_bands(threads, a, row_len, &[], 0, &|band: &mut [f32], _: &[f32]| f(band));
}
