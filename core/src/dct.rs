//! The discrete cosine transform over time: the model works on 50 DCT coefficients, not 50 frames.
//!
//! `DCT` is orthonormal, so its inverse is its transpose; only the first [`FRAMES_OUT`] rows of
//! the inverse are ever used (the model keeps 10 of the 50 reconstructed frames), so only those
//! are stored, in [`IDCT_ROWS`].

use crate::dims::{FRAMES_IN, FRAMES_OUT};

include!(concat!(env!("OUT_DIR"), "/dct_table.rs"));

/// Rows `0..FRAMES_OUT` of the inverse DCT: `IDCT_ROWS[t][k] = DCT[k][t]`.
pub static IDCT_ROWS: [[f32; FRAMES_IN]; FRAMES_OUT] = idct_rows();

#[allow(
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    reason = "const evaluation: an out-of-bounds index or an overflow is a compile error, not a runtime panic"
)]
const fn idct_rows() -> [[f32; FRAMES_IN]; FRAMES_OUT] {
    let mut rows = [[0.0; FRAMES_IN]; FRAMES_OUT];
    let mut t = 0;
    while t < FRAMES_OUT {
        let mut k = 0;
        while k < FRAMES_IN {
            rows[t][k] = DCT[k][t];
            k += 1;
        }
        t += 1;
    }
    rows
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
    fn idct_rows_are_the_transpose() {
        for t in 0..FRAMES_OUT {
            for k in 0..FRAMES_IN {
                assert_eq!(IDCT_ROWS[t][k].to_bits(), DCT[k][t].to_bits());
            }
        }
    }
}
