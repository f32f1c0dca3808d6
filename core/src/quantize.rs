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
//! Biases, LayerNorm gains/offsets and the intention embedding stay f32: together they are
//! 11 KB, and quantizing them would buy nothing the flash budget needs.

use crate::element::bf16_to_f32;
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

impl<const IN: usize, const OUT: usize> Linear<f32, IN, OUT> {
    /// Quantized weights, same f32 bias.
    pub fn quantize(&self) -> Linear<i8, IN, OUT> {
        Linear { matrix: self.matrix.quantize(), bias: self.bias }
    }
}

impl Backbone<f32> {
    /// Every used matrix quantized (unused blocks stay zeroed); LayerNorm parameters and biases unchanged.
    pub fn quantize(&self) -> Backbone<i8> {
        Backbone {
            fc_in: self.fc_in.quantize(),
            blocks: core::array::from_fn(|i| match self.used_blocks().get(i) {
                Some(b) => {
                    let temporal = b.temporal.quantize();
                    let dc_fine = dc_refinement(&b.temporal, &temporal);
                    Block { temporal, dc_fine, alpha: b.alpha, beta: b.beta }
                }
                None => Block::zeroed(),
            }),
            depth: self.depth,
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
        m.weight.map(|row| core::array::from_fn(|o| f32::from(row[o]) * bf16_to_f32(m.scales[o])))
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
