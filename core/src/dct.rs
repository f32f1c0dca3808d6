//! The discrete cosine transform over time: the model works on 50 DCT coefficients, not 50 frames.
//!
//! Forward: each DCT row is symmetric or antisymmetric about the middle of the window,
//! `DCT[k][49 − n] = (−1)^k DCT[k][n]`, so [`folded_dct`] folds the window in half first and takes the
//! even and the odd coefficients from 25 folded frames each ([`DCT_EVEN`], [`DCT_ODD`]): half the
//! multiply-adds of `DCT · window` (33,750 instead of 67,500).
//!
//! Inverse: `DCT` is orthonormal, so its inverse is its transpose; only the first [`FRAMES_OUT`]
//! rows of the inverse are ever used (the model keeps 10 of the 50 reconstructed frames), so only
//! those are stored, input-major (as the product kernel takes its right operand), in [`IDCT_COLS`].

use crate::dims::{FRAMES_IN, FRAMES_OUT, ONE_SHOT_FRAMES};
use crate::linear::matmul;

include!(concat!(env!("OUT_DIR"), "/dct_table.rs"));

/// Folded frames: the DCT pairs frame `n` with frame `FRAMES_IN − 1 − n`.
pub const FOLDED_FRAMES: usize = FRAMES_IN / 2;

/// The even DCT rows on the folded frames: `DCT_EVEN[j][n] = DCT[2j][n]`, `n < 25`.
/// Shape `[25 coefficients][25 folded frames]`.
pub static DCT_EVEN: [[f32; FOLDED_FRAMES]; FOLDED_FRAMES] = dct_block(0, 2);

/// The odd DCT rows on the folded frames: `DCT_ODD[j][n] = DCT[2j + 1][n]`, `n < 25`.
/// Shape `[25 coefficients][25 folded frames]`.
pub static DCT_ODD: [[f32; FOLDED_FRAMES]; FOLDED_FRAMES] = dct_block(1, 2);

/// The DCT coefficient held by row `row` of [`folded_dct`]'s output: rows `0..25` hold the even
/// coefficients `0, 2, …, 48`, rows `25..50` the odd ones `1, 3, …, 49`.
pub const fn coefficient_of_row(row: usize) -> usize {
    if row < FOLDED_FRAMES {
        row.saturating_mul(2)
    } else {
        row.saturating_sub(FOLDED_FRAMES).saturating_mul(2).saturating_add(1)
    }
}

/// `DCT · window` over time, each of the `F` columns on its own, with the coefficients in the row
/// order of [`coefficient_of_row`]. `folded` is working memory.
///
/// ```text
/// window                           [50 frames][F]
/// folded   x[n] + x[49 − n]        [25][F]   rows 0..25
///          x[n] − x[49 − n]        [25][F]   rows 25..50
/// out      DCT_EVEN · sums         [25][F]   coefficients 0, 2, …, 48
///          DCT_ODD · differences   [25][F]   coefficients 1, 3, …, 49
/// ```
pub fn folded_dct<const F: usize>(
    window: &[[f32; F]; FRAMES_IN],
    folded: &mut [[f32; F]; FRAMES_IN],
    out: &mut [[f32; F]; FRAMES_IN],
) {
    fold_into(window, folded, 0);
    dct_of_folded(folded, out);
}

/// The first half of [`folded_dct`], into columns `first..first + C` of `folded`: the sums
/// `x[n] + x[49 − n]` (rows `0..25`) and the differences `x[n] − x[49 − n]` (rows `25..50`) of each
/// column of `window`. The backbone folds the window, then (a classifier of the gripper's path)
/// the end effector's path into the left wrist's columns; columns beyond `F` are not written.
pub fn fold_into<const C: usize, const F: usize>(
    window: &[[f32; C]; FRAMES_IN],
    folded: &mut [[f32; F]; FRAMES_IN],
    first: usize,
) {
    let (early, late) = window.split_at(FOLDED_FRAMES);
    let (sums, differences) = folded.split_at_mut(FOLDED_FRAMES);
    for (((sum, difference), x), y) in sums.iter_mut().zip(differences.iter_mut()).zip(early).zip(late.iter().rev()) {
        let columns = sum.iter_mut().skip(first).zip(difference.iter_mut().skip(first));
        for (((s, d), &x), &y) in columns.zip(x).zip(y) {
            *s = x + y;
            *d = x - y;
        }
    }
}

/// The second half of [`folded_dct`]: the DCT coefficients of a window folded by [`fold_into`],
/// in the row order of [`coefficient_of_row`].
pub fn dct_of_folded<const F: usize>(folded: &[[f32; F]; FRAMES_IN], out: &mut [[f32; F]; FRAMES_IN]) {
    let (folded_halves, _) = folded.as_chunks::<FOLDED_FRAMES>();
    let (out_halves, _) = out.as_chunks_mut::<FOLDED_FRAMES>();
    for ((table, half), out_half) in [&DCT_EVEN, &DCT_ODD].into_iter().zip(folded_halves).zip(out_halves) {
        matmul(table, half, out_half);
    }
}

/// Rows `0..FRAMES_OUT` of the inverse DCT, transposed: `IDCT_COLS[k][t] = IDCT[t][k] = DCT[k][t]`.
/// Shape `[50 coefficients][10 frames]`.
pub static IDCT_COLS: [[f32; FRAMES_OUT]; FRAMES_IN] = dct_block(0, 1);

/// `IDCT_ROW_SUMS[t] = Σ_k IDCT[t][k]`, summed in order of `k`: the inverse DCT of a coefficient
/// vector that is the same in every row (fc_out's bias) at frame `t`.
pub static IDCT_ROW_SUMS: [f32; FRAMES_OUT] = idct_row_sums();

/// Rows `0..25` of the inverse DCT, transposed, for one-shot predictors: `[50][25]`.
pub static IDCT_COLS_ONE_SHOT: [[f32; ONE_SHOT_FRAMES]; FRAMES_IN] = dct_block(0, 1);

/// [`IDCT_ROW_SUMS`] of rows `0..25`.
pub static IDCT_ROW_SUMS_ONE_SHOT: [f32; ONE_SHOT_FRAMES] = idct_row_sums();

/// `Σₙ DCT[0][n]` (√50 up to rounding): the DC coefficient of a window whose every frame is 1.
/// The other rows sum to 0, so shifting a window by `c` moves only its DC coefficient, by `c · DC_ROW_SUM`.
pub static DC_ROW_SUM: f32 = dc_row_sum();

/// `block[j][n] = DCT[first + stride · j][n]`, `j < ROWS`, `n < COLS`: a block of the DCT's rows
/// and leading columns, as the folded halves and the used IDCT rows take it.
#[allow(
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    reason = "const evaluation: an out-of-bounds index or an overflow is a compile error, not a runtime panic"
)]
const fn dct_block<const ROWS: usize, const COLS: usize>(first: usize, stride: usize) -> [[f32; COLS]; ROWS] {
    let mut block = [[0.0; COLS]; ROWS];
    let mut j = 0;
    while j < ROWS {
        let mut n = 0;
        while n < COLS {
            block[j][n] = DCT[first + stride * j][n];
            n += 1;
        }
        j += 1;
    }
    block
}

#[allow(
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    reason = "const evaluation: an out-of-bounds index or an overflow is a compile error, not a runtime panic"
)]
const fn idct_row_sums<const N: usize>() -> [f32; N] {
    let mut sums = [0.0; N];
    let mut t = 0;
    while t < N {
        let mut sum = DCT[0][t];
        let mut k = 1;
        while k < FRAMES_IN {
            sum += DCT[k][t];
            k += 1;
        }
        sums[t] = sum;
        t += 1;
    }
    sums
}

#[allow(
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    reason = "const evaluation: an out-of-bounds index or an overflow is a compile error, not a runtime panic"
)]
const fn dc_row_sum() -> f32 {
    let mut sum = 0.0;
    let mut n = 0;
    while n < FRAMES_IN {
        sum += DCT[0][n];
        n += 1;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `DCT · DCTᵀ = I` to within f32 rounding of 50-term sums.
    #[test]
    fn dct_is_orthonormal() {
        let mut worst = 0.0f64;
        for a in 0..FRAMES_IN {
            for b in 0..FRAMES_IN {
                let dot: f64 = (0..FRAMES_IN).map(|n| f64::from(DCT[a][n]) * f64::from(DCT[b][n])).sum();
                let want = if a == b { 1.0 } else { 0.0 };
                worst = worst.max((dot - want).abs());
            }
        }
        assert!(worst < 1e-6, "max |DCT DCTᵀ - I| = {worst}");
    }

    /// The table's rows are even and odd about the window's middle to within one rounding of
    /// the cosine (the premise of the folded DCT).
    #[test]
    fn dct_rows_are_even_or_odd_about_the_middle() {
        for k in 0..FRAMES_IN {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            for n in 0..FOLDED_FRAMES {
                let (x, y) = (DCT[k][n], sign * DCT[k][FRAMES_IN - 1 - n]);
                assert!((x - y).abs() <= 2.0 * f32::EPSILON * DCT[0][0], "row {k}, frame {n}: {x} vs {y}");
            }
        }
    }

    /// The folded DCT equals the full product `DCT · window` (float64) to within f32 rounding,
    /// row by row in the order of `coefficient_of_row`.
    #[test]
    fn folded_dct_equals_the_full_product() {
        let window: [[f32; 3]; FRAMES_IN] =
            core::array::from_fn(|n| core::array::from_fn(|c| ((n * 7 + c * 13) % 17) as f32 * 0.21 - 1.5));
        let (mut folded, mut out) = ([[0.0; 3]; FRAMES_IN], [[0.0; 3]; FRAMES_IN]);
        folded_dct(&window, &mut folded, &mut out);
        let mut rows_seen = [false; FRAMES_IN];
        for (row, out_row) in out.iter().enumerate() {
            let k = coefficient_of_row(row);
            rows_seen[k] = true;
            for (c, &value) in out_row.iter().enumerate() {
                let exact: f64 = (0..FRAMES_IN).map(|n| f64::from(DCT[k][n]) * f64::from(window[n][c])).sum();
                assert!((f64::from(value) - exact).abs() < 1e-5, "coefficient {k}, column {c}: {value} vs {exact}");
            }
        }
        assert!(rows_seen.iter().all(|&seen| seen), "every coefficient has a row");
    }

    #[test]
    fn idct_cols_are_the_first_dct_columns() {
        for k in 0..FRAMES_IN {
            for t in 0..FRAMES_OUT {
                assert_eq!(IDCT_COLS[k][t].to_bits(), DCT[k][t].to_bits());
            }
            for t in 0..ONE_SHOT_FRAMES {
                assert_eq!(IDCT_COLS_ONE_SHOT[k][t].to_bits(), DCT[k][t].to_bits());
            }
        }
    }

    /// A constant coefficient vector `c` reconstructs to `c · IDCT_ROW_SUMS[t]` at frame `t`.
    #[test]
    fn idct_row_sums_reconstruct_a_constant_coefficient_vector() {
        for t in 0..ONE_SHOT_FRAMES {
            let exact: f64 = (0..FRAMES_IN).map(|k| f64::from(DCT[k][t])).sum();
            assert!((f64::from(IDCT_ROW_SUMS_ONE_SHOT[t]) - exact).abs() < 1e-6, "frame {t}");
            if t < FRAMES_OUT {
                assert_eq!(IDCT_ROW_SUMS[t].to_bits(), IDCT_ROW_SUMS_ONE_SHOT[t].to_bits());
            }
        }
    }

    /// Shifting a window by a constant moves only its DC coefficient, by `c · DC_ROW_SUM` (the
    /// premise of the classifier's end-effector frame, [`crate::backbone`]).
    #[test]
    fn a_constant_shift_moves_only_the_dc_coefficient() {
        assert!((f64::from(DC_ROW_SUM) - 50f64.sqrt()).abs() < 1e-5, "{DC_ROW_SUM}");
        let window: [[f32; 3]; FRAMES_IN] =
            core::array::from_fn(|n| core::array::from_fn(|c| ((n * 5 + c * 11) % 13) as f32 * 0.17 - 1.0));
        let c = [0.8f32, -2.5, 1.1];
        let shifted = window.map(|f| core::array::from_fn(|i| f[i] - c[i]));
        let (mut folded, mut out, mut out_shifted) =
            ([[0.0; 3]; FRAMES_IN], [[0.0; 3]; FRAMES_IN], [[0.0; 3]; FRAMES_IN]);
        folded_dct(&window, &mut folded, &mut out);
        folded_dct(&shifted, &mut folded, &mut out_shifted);
        for (row, (a, b)) in out.iter().zip(&out_shifted).enumerate() {
            for i in 0..3 {
                let moved = if coefficient_of_row(row) == 0 { c[i] * DC_ROW_SUM } else { 0.0 };
                assert!((a[i] - moved - b[i]).abs() < 2e-5, "row {row}, column {i}: {} vs {}", a[i] - moved, b[i]);
            }
        }
    }
}
