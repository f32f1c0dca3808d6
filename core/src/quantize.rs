//! Symmetric int8 quantization of the weights, per output channel and per input row (no
//! calibration data needed).
//!
//! For each output channel `o` of a matrix: `scale_o` = the smallest bf16 value ≥
//! `max_i |W[i][o]| / 127`. For each input row `i`: `shift_i` = the largest `e ≤ MAX_SHIFT` with
//! `|W[i][o]| · 2^e ≤ 127 · scale_o` for every `o`, so that the row, lifted by `2^e`, still fits
//! the int8 range of every channel. Then `q[i][o] = round(W[i][o] · 2^shift_i / scale_o)`
//! (|q| ≤ 127, never clamped), and `W[i][o] ≈ q[i][o] · scale_o · 2^-shift_i`.
//!
//! **Why the shift.** A channel's scale follows its largest weight. In the temporal layers, the
//! weights of input row 0 (the DC coefficient of absolute positions, tens of times larger than
//! the other coefficients) are small, so with the scale alone they kept few significant bits
//! while multiplying the largest activations: rounding them cost up to +66 % body error on a
//! siMLPe model. The shift gives such rows up to 7 more bits. It costs one byte per input row
//! (2.5 KB per model) and, in the kernels, one exact multiply by a power of two per activation.
//!
//! **Error bound**: `|W[i][o] − q[i][o] · scale_o · 2^-shift_i| ≤ scale_o · 2^-shift_i / 2 ≤
//! max_i |W[i][o]| / 254 · (1 + 2⁻⁷) · 2^-shift_i` (the `2⁻⁷` is bf16's rounding of the scale,
//! always upwards). Tested on hand-made tensors.
//! Biases, LayerNorm gains/offsets and the intention embedding stay f32: together they are
//! 11 KB, and quantizing them would buy nothing the flash budget needs.

use crate::element::{MAX_SHIFT, bf16_to_f32, pow2_neg};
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
        let shifts = self.weight.each_ref().map(|row| row_shift(row, &scales));
        let mut weight = [[0i8; OUT]; IN];
        for ((q_row, row), &shift) in weight.iter_mut().zip(&self.weight).zip(&shifts) {
            let lift = 1.0 / pow2_neg(shift);
            for ((q, &w), &s) in q_row.iter_mut().zip(row).zip(&scales) {
                let scale = bf16_to_f32(s);
                *q = if scale > 0.0 { libm::roundf(w * lift / scale).clamp(-Q_MAX, Q_MAX) as i8 } else { 0 };
            }
        }
        Matrix { weight, scales, shifts }
    }
}

/// The largest shift `e ≤ MAX_SHIFT` with `|w[o]| · 2^e ≤ 127 · scale_o` for every channel `o`.
fn row_shift<const OUT: usize>(row: &[f32; OUT], scales: &[u16; OUT]) -> u8 {
    (0..=MAX_SHIFT)
        .rev()
        .find(|&e| {
            let lift = 1.0 / pow2_neg(e);
            row.iter().zip(scales).all(|(&w, &s)| w.abs() * lift <= Q_MAX * bf16_to_f32(s))
        })
        .unwrap_or(0)
}

impl<const IN: usize, const OUT: usize> Linear<f32, IN, OUT> {
    /// Quantized weights, same f32 bias.
    pub fn quantize(&self) -> Linear<i8, IN, OUT> {
        Linear { matrix: self.matrix.quantize(), bias: self.bias }
    }
}

impl Backbone<f32> {
    /// Every matrix quantized; LayerNorm parameters and biases unchanged.
    pub fn quantize(&self) -> Backbone<i8> {
        Backbone {
            fc_in: self.fc_in.quantize(),
            blocks: self.blocks.each_ref().map(|b| Block {
                temporal: b.temporal.quantize(),
                alpha: b.alpha,
                beta: b.beta,
            }),
            fc_out: self.fc_out.quantize(),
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
        core::array::from_fn(|i| {
            core::array::from_fn(|o| f32::from(m.weight[i][o]) * bf16_to_f32(m.scales[o]) * pow2_neg(m.shifts[i]))
        })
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
        let m = Matrix::<f32, 6, 4> { weight: w, scales: (), shifts: () };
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

    /// A row of small weights (the DC row) is lifted by the largest shift that keeps every
    /// channel in range, and its error shrinks by that factor; the other rows keep shift 0.
    #[test]
    fn a_row_of_small_weights_gets_a_shift() {
        let w: [[f32; 3]; 4] = core::array::from_fn(|i| {
            let scale = if i == 0 { 0.011 } else { 1.0 };
            [0.9 * scale, -0.5 * scale, if i == 3 { 1.0 } else { 0.2 * scale }]
        });
        let q = Matrix::<f32, 4, 3> { weight: w, scales: (), shifts: () }.quantize();
        // 0.9 · 0.011 · 2^6 = 0.63 ≤ 0.9 < 0.9 · 0.011 · 2^7; column 2 allows 2^6 too (0.2 · 0.704 < 1)
        assert_eq!(q.shifts, [6, 0, 0, 0]);
        let d = dequantized(&q);
        for o in 0..3 {
            let step = bf16_to_f32(q.scales[o]) * pow2_neg(6);
            assert!((w[0][o] - d[0][o]).abs() <= step / 2.0 * 1.000_001, "{o}");
        }
        assert!(q.weight[0][0].unsigned_abs() >= 64, "the lifted row uses the int8 range: {}", q.weight[0][0]);
    }

    /// The int8 kernel computes `(Σ x·q) · scale`, i.e. the product with the dequantized matrix
    /// up to f32 rounding.
    #[test]
    fn int8_product_matches_the_dequantized_product() {
        let w: [[f32; 5]; 7] =
            core::array::from_fn(|i| core::array::from_fn(|o| ((i * 5 + o * 3) % 11) as f32 * 0.1 - 0.5));
        let q = Matrix::<f32, 7, 5> { weight: w, scales: (), shifts: () }.quantize();
        let d = Matrix::<f32, 7, 5> { weight: dequantized(&q), scales: (), shifts: () };
        let x = [[0.3f32, -1.2, 0.7, 2.0, -0.1, 0.05, 1.1]];
        let (mut a, mut b) = ([[0.0; 5]], [[0.0; 5]]);
        q.apply(&x, &mut a);
        d.apply(&x, &mut b);
        for o in 0..5 {
            assert!((a[0][o] - b[0][o]).abs() < 1e-5, "{o}: {} vs {}", a[0][o], b[0][o]);
        }
    }
}
