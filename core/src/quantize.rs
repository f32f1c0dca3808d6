//! Symmetric per-output-channel int8 quantization of the weights (no calibration data needed).
//!
//! For each output channel `o` of a matrix: `scale_o` = the smallest bf16 value ≥
//! `max_i |W[i][o]| / 127`, `q[i][o] = round(W[i][o] / scale_o)` (|q| ≤ 127, never clamped).
//!
//! **Error bound**: `|W[i][o] − q[i][o] · scale_o| ≤ scale_o / 2 ≤ max_i |W[i][o]| / 254 · (1 + 2⁻⁷)`
//! (the `2⁻⁷` is bf16's rounding of the scale, always upwards). Tested on hand-made tensors.
//! A temporal layer's row 0 gets 8 more bits ([`dc_refinement`]): it multiplies the DC coefficient
//! of absolute positions, the largest activation by far, so its rounding error dominated: with 7
//! bits, a siMLPe model lost 45–66 % body accuracy (zeroing that row in f32 and int8 alike closed
//! the gap, measured).
//!
//! **Row shifts.** Before the per-channel quantization, each motion row `i ≥ 1` of a temporal
//! layer is multiplied by `2^e[i]` ([`row_shifts`]: the largest `e ≤ MAX_ROW_SHIFT` that keeps
//! the row's largest weight at or below the layer's), so rows of small weights get up to 4×
//! finer steps; the channel scales follow the shifted rows. The integer kernel undoes the gains
//! exactly when it widens the weights (see [`crate::qmatmul`]), so the product is unchanged but
//! for rounding.
//! The steps of the rows that set a channel's maximum grow by at most 4×. Measured by rounding
//! only the temporal layers in f32 ("fake quantization"), body / right-hand error over f32, every
//! 3rd window:
//!
//! | shifts up to | none | 1 | **2** | 3 | never raising a channel's maximum | minimising Σ step² |
//! |---|---|---|---|---|---|---|
//! | authors' predictor, receiver fold 9 | +2.88 % / +2.81 % | +2.47 % | **+1.60 % / +1.59 %** | +1.85 % | +2.88 % | +2.16 % |
//! | receiver predictor (IntentMotion + warm-up, seed 888), fold 8, a training fold | +2.26 % / +1.43 % | +0.56 % / +0.01 % | **+0.53 % / +0.01 %** | +0.59 % / −0.12 % | | +2.04 % / +2.01 % |
//!
//! **What stays f32.** fc_in and fc_out (27 × 27 each, 1.5 % of the weights, 4.3 KB more per
//! model than int8): rounding them alone cost a trained receiver predictor +0.84 % body and
//! +1.91 % right-hand error (fake-quantized, fold 8 of a model trained on folds 0–8), more than
//! all 48 temporal layers with row shifts (+0.53 % / +0.01 %). Biases, LayerNorm gains/offsets
//! and the intention embedding: 11 KB, and quantizing them would buy nothing the flash needs.

use crate::element::{MAX_ROW_SHIFT, bf16_to_f32};
use crate::linear::{Linear, Matrix};
use crate::weights::{Backbone, Block, ClassifierWeights, Head, PredictorWeights};

/// Largest magnitude of a quantized weight.
pub const Q_MAX: f32 = 127.0;

/// The smallest bf16 (as bits) that is ≥ `x`, for finite `x ≥ 0`.
pub fn bf16_at_least(x: f32) -> u16 {
    let upper = (x.to_bits() >> 16) as u16;
    if bf16_to_f32(upper) >= x { upper } else { upper.saturating_add(1) }
}

impl<const IN: usize, const OUT: usize> Matrix<f32, IN, OUT> {
    /// The int8 matrix closest to `self` under the scheme above.
    pub fn quantize(&self) -> Matrix<i8, IN, OUT> {
        let mut max = [0.0f32; OUT];
        for row in &self.weight {
            for (m, w) in max.iter_mut().zip(row) {
                *m = m.max(w.abs());
            }
        }
        let scales = max.map(|m| bf16_at_least(m / Q_MAX));
        let mut weight = [[0i8; OUT]; IN];
        for (q_row, row) in weight.iter_mut().zip(&self.weight) {
            for ((q, &w), &s) in q_row.iter_mut().zip(row).zip(&scales) {
                let scale = bf16_to_f32(s);
                *q = if scale > 0.0 { libm::roundf(w / scale).clamp(-Q_MAX, Q_MAX) as i8 } else { 0 };
            }
        }
        Matrix { weight, scales }
    }
}

/// The DC row's refinement: `fine[o] = round((W[0][o] / scale_o − q[0][o]) · 256)`, clamped to
/// ±127, so that `(q[0][o] + fine[o] / 256) · scale_o` is within `scale_o / 512` of `W[0][o]`
/// (clamping at +0.5 − 1/512 steps costs at most one more 1/256 step).
pub fn dc_refinement<const N: usize>(w: &Matrix<f32, N, N>, q: &Matrix<i8, N, N>) -> [i8; N] {
    let (Some(w0), Some(q0)) = (w.weight.first(), q.weight.first()) else { return [0; N] };
    core::array::from_fn(|o| {
        let scale = q.scales.get(o).map_or(0.0, |&s| bf16_to_f32(s));
        let (w, q) = (w0.get(o).copied().unwrap_or(0.0), q0.get(o).copied().unwrap_or(0));
        if scale > 0.0 { libm::roundf((w / scale - f32::from(q)) * 256.0).clamp(-127.0, 127.0) as i8 } else { 0 }
    })
}

/// A temporal layer's row shifts: `e[0] = 0` (the DC row is refined instead), and for each
/// motion row `i ≥ 1` the largest `e ≤ MAX_ROW_SHIFT` with `max_o |W[i][o]| · 2^e ≤ max |W|`
/// (0 for an all-zero row).
pub fn row_shifts<const N: usize>(w: &Matrix<f32, N, N>) -> [i8; N] {
    let row_max = |row: &[f32; N]| row.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let layer_max = w.weight.iter().map(row_max).fold(0.0f32, f32::max);
    let mut shifts = [0i8; N];
    for (shift, row) in shifts.iter_mut().zip(&w.weight).skip(1) {
        let max = row_max(row);
        if max > 0.0 {
            *shift = (0..=MAX_ROW_SHIFT).rev().find(|&e| max * f32::from(1u8 << e) <= layer_max).unwrap_or(0);
        }
    }
    shifts
}

/// `W[i][o] · 2^e[i]`, the rows [`row_shifts`] chose multiplied by their gains (exact: powers of two).
fn shifted<const N: usize>(w: &Matrix<f32, N, N>, shifts: &[i8; N]) -> Matrix<f32, N, N> {
    let mut out = w.clone();
    for (row, &e) in out.weight.iter_mut().zip(shifts) {
        let gain = f32::from(1u8 << e.clamp(0, MAX_ROW_SHIFT));
        row.iter_mut().for_each(|v| *v *= gain);
    }
    out
}

impl<const IN: usize, const OUT: usize> Linear<f32, IN, OUT> {
    /// Quantized weights, same f32 bias.
    pub fn quantize(&self) -> Linear<i8, IN, OUT> {
        Linear { matrix: self.matrix.quantize(), bias: self.bias }
    }
}

impl Backbone<f32> {
    /// Every used temporal matrix quantized (unused blocks stay zeroed); fc_in, fc_out, LayerNorm
    /// parameters, biases and the input frame unchanged (f32).
    pub fn quantize(&self) -> Backbone<i8> {
        Backbone {
            fc_in: self.fc_in.clone(),
            blocks: core::array::from_fn(|i| match self.used_blocks().get(i) {
                Some(b) => {
                    let row_shift = row_shifts(&b.temporal);
                    let gained = shifted(&b.temporal, &row_shift);
                    let temporal = gained.quantize();
                    let dc_fine = dc_refinement(&gained, &temporal);
                    Block { temporal, dc_fine, row_shift, alpha: b.alpha, beta: b.beta }
                }
                None => Block::zeroed(),
            }),
            depth: self.depth,
            fc_out: self.fc_out.clone(),
            input: self.input,
        }
    }
}

impl PredictorWeights<f32> {
    /// The int8 predictor (the embedding stays f32).
    pub fn quantize(&self) -> PredictorWeights<i8> {
        PredictorWeights {
            backbone: self.backbone.quantize(),
            embedding: self.embedding,
            conditioned: self.conditioned,
            horizon: self.horizon,
        }
    }
}

impl ClassifierWeights<f32> {
    /// The int8 classifier, head included.
    pub fn quantize(&self) -> ClassifierWeights<i8> {
        let Head { hidden1, hidden2, logits } = &self.head;
        ClassifierWeights {
            backbone: self.backbone.quantize(),
            head: Head { hidden1: hidden1.quantize(), hidden2: hidden2.quantize(), logits: logits.quantize() },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dequantized<const IN: usize, const OUT: usize>(m: &Matrix<i8, IN, OUT>) -> [[f32; OUT]; IN] {
        m.weight.map(|row| core::array::from_fn(|o| f32::from(row[o]) * bf16_to_f32(m.scales[o])))
    }

    /// A column too small for a positive bf16 scale (its largest |w| / 127 rounds to 0) has scale
    /// 0, codes 0 and a DC refinement of 0: no code that the zero scale would hide (`w / 0` is
    /// infinite, and would clamp to ±127).
    #[test]
    fn a_column_whose_scale_underflows_is_all_zero_codes() {
        let mut w = Matrix::<f32, 2, 2>::zeroed();
        w.weight[0][0] = f32::from_bits(1); // the smallest subnormal, 1.4e-45
        w.weight[1][0] = -f32::from_bits(1);
        w.weight[0][1] = 0.5;
        let q = w.quantize();
        assert_eq!(q.scales[0], 0);
        assert_eq!(q.weight.map(|row| row[0]), [0, 0]);
        assert!(q.weight[0][1] > 120, "the other column is quantized as usual");
        assert_eq!(dc_refinement(&w, &q)[0], 0);
    }

    #[test]
    fn bf16_at_least_rounds_up_and_is_exact_when_representable() {
        assert_eq!(bf16_to_f32(bf16_at_least(1.0)), 1.0);
        assert_eq!(bf16_to_f32(bf16_at_least(0.0)), 0.0);
        let x = 1.0 + 1e-3; // not a bf16
        let up = bf16_to_f32(bf16_at_least(x));
        assert!(up >= x && up <= x * (1.0 + 1.0 / 128.0), "{up}");
    }

    /// The stated bound, on columns with very different ranges, a zero column and exact extremes.
    #[test]
    fn error_is_within_half_a_step_of_each_channel() {
        let w: [[f32; 4]; 6] = core::array::from_fn(|i| {
            let x = i as f32 - 2.5;
            [x * 0.37, x * 1e-9, 0.0, if i == 0 { 250.0 } else { x }]
        });
        let m = Matrix::<f32, 6, 4> { weight: w, scales: () };
        let q = m.quantize();
        let d = dequantized(&q);
        for o in 0..4 {
            let max = (0..6).map(|i| w[i][o].abs()).fold(0.0f32, f32::max);
            let bound = max / 254.0 * (1.0 + 1.0 / 128.0);
            for i in 0..6 {
                let err = (w[i][o] - d[i][o]).abs();
                assert!(
                    err <= bound * 1.000_001 + f32::MIN_POSITIVE,
                    "w[{i}][{o}] = {}: error {err} > {bound}",
                    w[i][o]
                );
                assert!(q.weight[i][o].unsigned_abs() <= 127);
            }
        }
        // The largest weight of a column maps to ±127 or one below (scale rounded up).
        assert!(q.weight[0][3] >= 126, "{}", q.weight[0][3]);
        // A zero column stays exactly zero.
        assert!((0..6).all(|i| d[i][2] == 0.0));
    }

    /// The refined DC row is within a 512th of each channel's scale of the f32 weight.
    #[test]
    fn the_dc_refinement_adds_eight_bits() {
        let w: [[f32; 4]; 4] =
            core::array::from_fn(|i| core::array::from_fn(|o| ((i * 7 + o * 3) % 13) as f32 * 0.0137 - 0.08));
        let m = Matrix::<f32, 4, 4> { weight: w, scales: () };
        let q = m.quantize();
        let fine = dc_refinement(&m, &q);
        for o in 0..4 {
            let scale = bf16_to_f32(q.scales[o]);
            let coarse = f32::from(q.weight[0][o]) * scale;
            let refined = (f32::from(q.weight[0][o]) + f32::from(fine[o]) / 256.0) * scale;
            assert!((refined - w[0][o]).abs() <= scale / 256.0, "{o}: {refined} vs {}", w[0][o]);
            assert!((refined - w[0][o]).abs() <= (coarse - w[0][o]).abs() + 1e-9, "{o}");
        }
    }

    /// A row of small weights is shifted up (and gets finer steps); a row that already holds the
    /// layer's largest weight, the DC row and a zero row are not; no shift exceeds the cap.
    #[test]
    fn row_shifts_lift_rows_of_small_weights_only() {
        let w: [[f32; 5]; 5] = core::array::from_fn(|i| {
            core::array::from_fn(|o| {
                let v = 0.1 + 0.01 * o as f32;
                match i {
                    0 => 0.001 * v, // the DC row: never shifted
                    1 => v,         // holds the layer's maximum
                    2 => v / 3.0,   // 1/3 of it: shift 1
                    3 => v / 100.0, // tiny: the cap
                    _ => 0.0,       // zero
                }
            })
        });
        let m = Matrix::<f32, 5, 5> { weight: w, scales: () };
        assert_eq!(row_shifts(&m), [0, 0, 1, MAX_ROW_SHIFT, 0]);
        // The shifted row's error shrinks by its gain, the row that sets the maximum keeps its own.
        let plain = dequantized(&m.quantize());
        let shifts = row_shifts(&m);
        let gained = shifted(&m, &shifts);
        let q = gained.quantize();
        let with: [[f32; 5]; 5] = core::array::from_fn(|i| {
            core::array::from_fn(|o| f32::from(q.weight[i][o]) * bf16_to_f32(q.scales[o]) / f32::from(1u8 << shifts[i]))
        });
        let err = |d: &[[f32; 5]; 5], i: usize| crate::test_support::max_difference(&d[i], &w[i]);
        let step = bf16_to_f32(q.scales[4]);
        assert!(err(&with, 3) <= step / 2.0 / 4.0 * 1.0001, "{} > {}", err(&with, 3), step / 8.0);
        assert!(err(&with, 1) <= step / 2.0 * 1.0001);
        assert!(err(&with, 3) < err(&plain, 3) || err(&plain, 3) == 0.0);
    }

    /// The int8 kernel computes `(Σ x·q) · scale`, i.e. the product with the dequantized matrix
    /// up to f32 rounding.
    #[test]
    fn int8_product_matches_the_dequantized_product() {
        let w: [[f32; 5]; 7] =
            core::array::from_fn(|i| core::array::from_fn(|o| ((i * 5 + o * 3) % 11) as f32 * 0.1 - 0.5));
        let q = Matrix::<f32, 7, 5> { weight: w, scales: () }.quantize();
        let d = Matrix::<f32, 7, 5> { weight: dequantized(&q), scales: () };
        let x = [[0.3f32, -1.2, 0.7, 2.0, -0.1, 0.05, 1.1]];
        let (mut a, mut b) = ([[0.0; 5]], [[0.0; 5]]);
        q.apply(&x, &mut a);
        d.apply(&x, &mut b);
        for o in 0..5 {
            assert!((a[0][o] - b[0][o]).abs() < 1e-5, "{o}: {} vs {}", a[0][o], b[0][o]);
        }
    }
}
