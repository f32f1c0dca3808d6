//! The discrete cosine transform over time: the model works on 50 DCT coefficients, not 50 frames.
//!
//! `DCT` is orthonormal, so its inverse is its transpose; only the first [`FRAMES_OUT`] rows of
//! the inverse are ever used (the model keeps 10 of the 50 reconstructed frames), so only those
//! are stored, input-major (as the product kernel takes its right operand), in [`IDCT_COLS`].

use crate::dims::{FRAMES_IN, FRAMES_OUT};

include!(concat!(env!("OUT_DIR"), "/dct_table.rs"));

/// Rows `0..FRAMES_OUT` of the inverse DCT, transposed: `IDCT_COLS[k][t] = IDCT[t][k] = DCT[k][t]`.
/// Shape `[50 coefficients][10 frames]`.
pub static IDCT_COLS: [[f32; FRAMES_OUT]; FRAMES_IN] = idct_cols();

/// `IDCT_ROW_SUMS[t] = Σ_k IDCT[t][k]`, summed in order of `k`: the inverse DCT of a coefficient
/// vector that is the same in every row (fc_out's bias) at frame `t`.
pub static IDCT_ROW_SUMS: [f32; FRAMES_OUT] = idct_row_sums();

#[allow(
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    reason = "const evaluation: an out-of-bounds index or an overflow is a compile error, not a runtime panic"
)]
const fn idct_cols() -> [[f32; FRAMES_OUT]; FRAMES_IN] {
    let mut cols = [[0.0; FRAMES_OUT]; FRAMES_IN];
    let mut k = 0;
    while k < FRAMES_IN {
        let mut t = 0;
        while t < FRAMES_OUT {
            cols[k][t] = DCT[k][t];
            t += 1;
        }
        k += 1;
    }
    cols
}

#[allow(
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    reason = "const evaluation: an out-of-bounds index or an overflow is a compile error, not a runtime panic"
)]
const fn idct_row_sums() -> [f32; FRAMES_OUT] {
    let mut sums = [0.0; FRAMES_OUT];
    let mut t = 0;
    while t < FRAMES_OUT {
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

    #[test]
    fn idct_cols_are_the_first_dct_columns() {
        for k in 0..FRAMES_IN {
            for t in 0..FRAMES_OUT {
                assert_eq!(IDCT_COLS[k][t].to_bits(), DCT[k][t].to_bits());
            }
        }
    }

    /// A constant coefficient vector `c` reconstructs to `c · IDCT_ROW_SUMS[t]` at frame `t`.
    #[test]
    fn idct_row_sums_reconstruct_a_constant_coefficient_vector() {
        for t in 0..FRAMES_OUT {
            let exact: f64 = (0..FRAMES_IN).map(|k| f64::from(DCT[k][t])).sum();
            assert!((f64::from(IDCT_ROW_SUMS[t]) - exact).abs() < 1e-6, "frame {t}");
        }
    }
}
