//! The integer kernel of the int8 tables' temporal layers: int8 weights × int16 activations,
//! summed exactly in i32, rescaled to f32 for the LayerNorm and the residual add.
//!
//! A temporal layer computes `out[f][o] = Σ_i x[f][i] · W[i][o]` for the 27 feature rows `f`
//! over the 50 DCT coefficients `i`, with `W[i][o] ≈ q[i][o] · s[o]` (see [`crate::element`]).
//!
//! **The DC coefficient stays in f32.** Input `i = 0` is the DC coefficient of absolute positions
//! (√50 × the window's mean position, metres), tens of times larger than the motion coefficients
//! `i ≥ 1`. Quantized with them to one 16-bit scale per row, it left the motion coefficients a
//! few bits and cost a siMLPe model +45 % body error; so its term is one f32 multiply-add per
//! output, and the integer sum covers the 49 motion coefficients.
//!
//! **The row shifts fold into the widened weights.** Motion row `i`'s weights were quantized
//! after a gain of `2^e[i]` (`e = row_shift`, see [`crate::quantize`]): `W[i][o] ≈ q[i][o] · s[o] ·
//! 2^-e[i]`. With `E = max_i e[i]` (≤ [`MAX_ROW_SHIFT`] = 2), `q[i][o] · 2^(E − e[i])` is still an
//! i16 (|·| ≤ 508), so the widened weights carry the shifts and the sum's `2^-E` joins the row's
//! `2^-k`: the activations and the tile are those of a layer without shifts. Every scale, in order:
//!
//! ```text
//! 1. activations, per row f:  k[f] = 14 − ⌊log2 max_{i≥1} |x[f][i]|⌋, clamped to ±K_LIMIT, so max |x|·2^k ∈ [2^14, 2^15)
//!                             a[f][i] = round_half_even(x[f][i] · 2^k[f]), saturated to i16, i ≥ 1   (exact power-of-two scale)
//! 2. weights, per layer:      w[o][i] = q[i][o] · 2^(E − e[i]) as i16, output-major, i ≥ 1;  E = max_{i≥1} e[i]
//!                             dc[o] = (256 · q[0][o] + fine[o]) · (s[o] · 2^-8)   (exact in f32)
//! 3. products:                acc[f][o] = Σ_{i≥1} a[f][i] · w[o][i]   (i32, exact: |acc| ≤ 49 · 32768 · 508 < 2^30)
//! 4. back to f32:             out[f][o] = (f32(acc[f][o]) · s[o]) · 2^-(k[f] + E) + x[f][0] · dc[o]
//! ```
//!
//! **Layout, chosen for the Cortex-M4's DSP multiplies.** Activations and weights are packed in
//! pairs of motion coefficients, two i16 per `u32` (pair `p`: `lo = a[2p + 1]`, `hi = a[2p + 2]`,
//! the last pair's `hi` is 0): activations `[27][25]` words per row, weights `[50][25]` words per
//! output. One 32-bit load then feeds two
//! multiply-adds, which LLVM emits as `smlabb` (low × low) and `smlatt` (high × high), one cycle
//! each, from the plain Rust of `dual_mac`. The register tile is 3 rows × 2 outputs on the
//! Cortex-M4F: 6 accumulators, 3 + 2 operands and the two base pointers fit its 13 free core
//! registers, so each pair of inputs costs 5 loads and 12 single-cycle multiply-adds.
//!
//! The sums are exact integers, so the tiling and the order of the sum change no bit: host and
//! microcontroller agree without any care for summation order; steps 1 and 4 are single f32
//! operations, identical on both. [`reference()`] computes the same outputs with a plain triple
//! loop over unpacked i16 values; tests compare it with the tiled kernel bit for bit.

use crate::dims::{FEATURES, FRAMES_IN};
use crate::element::{Int8Temporal, MAX_ROW_SHIFT, bf16_to_f32};

/// Pairs of motion coefficients `1..50` (the last one padded with 0).
pub const PAIRS: usize = FRAMES_IN / 2;

/// Output rows computed together: 3 on the Cortex-M4F (see the module docs), 9 on hosts.
const TILE_ROWS: usize = if cfg!(target_arch = "arm") { 3 } else { 9 };
/// Outputs computed together: 2 on the Cortex-M4F, 10 on hosts.
const TILE_COLS: usize = if cfg!(target_arch = "arm") { 2 } else { 10 };

/// The bound of the activation exponent `k`: keeps `2^k` and `2^-k` normal floats.
const K_LIMIT: i32 = 100;

/// `1.5 · 2^23`: adding it to `|v| < 2^22` rounds `v` to an integer (half to even) in the low
/// mantissa bits.
const ROUNDING: f32 = 12_582_912.0;

/// The weight row of the padding coefficient 50.
const ZERO_ROW: [i8; FRAMES_IN] = [0; FRAMES_IN];

/// The packed operands of one temporal layer (7.7 KB), caller-owned and reused from layer to
/// layer like the rest of [`Scratch`](crate::Scratch): every call overwrites all of it, so it is
/// never cleared.
#[derive(Clone, Debug)]
pub struct TemporalScratch {
    /// `[50][25]`: output `o`'s motion-coefficient weights `w[o][2p + 1]`, `w[o][2p + 2]` in word `p` (step 2).
    weights: [[u32; PAIRS]; FRAMES_IN],
    /// `[27][25]`: row `f`'s activations `a[f][2p + 1]`, `a[f][2p + 2]` in word `p` (step 1).
    rows: [[u32; PAIRS]; FEATURES],
}

impl TemporalScratch {
    /// Zeroed; any contents are fine.
    pub const fn new() -> Self {
        Self { weights: [[0; PAIRS]; FRAMES_IN], rows: [[0; PAIRS]; FEATURES] }
    }
}

impl Default for TemporalScratch {
    fn default() -> Self {
        Self::new()
    }
}

/// `2^n` exactly, for `−126 ≤ n ≤ 127`.
#[inline(always)]
fn pow2(n: i32) -> f32 {
    f32::from_bits((n.wrapping_add(127) as u32) << 23)
}

/// `v` rounded half to even and saturated to the i16 range (one `ssat`), for `|v| < 2^22`.
#[inline(always)]
fn to_i16(v: f32) -> i16 {
    let rounded = ((v + ROUNDING).to_bits() as i32).wrapping_sub(ROUNDING.to_bits() as i32);
    rounded.clamp(i32::from(i16::MIN), i32::from(i16::MAX)) as i16
}

/// Two i16 in one word: `lo` in bits 0..16, `hi` in bits 16..32.
#[inline(always)]
fn pack(lo: i16, hi: i16) -> u32 {
    u32::from(lo as u16) | (u32::from(hi as u16) << 16)
}

/// `acc + lo(x)·lo(w) + hi(x)·hi(w)`: two 16 × 16-bit multiply-adds in one `smlad` on the
/// Cortex-M4F ([`intentmotion_dsp::smlad`]; plain Rust elsewhere, the same bits).
#[inline(always)]
fn dual_mac(acc: i32, x: u32, w: u32) -> i32 {
    intentmotion_dsp::smlad(x, w, acc)
}

/// Step 1 for one row: writes the packed i16 activations of the motion coefficients `x[1..50]`
/// and returns their exponent `k`.
#[inline(always)]
fn quantize_row(x: &[f32; FRAMES_IN], out: &mut [u32; PAIRS]) -> i32 {
    let [_, motion @ ..] = x;
    // The largest |x| as bits: shifted left by one, a float's bit pattern loses its sign and
    // orders like its magnitude.
    let max_bits = motion.iter().fold(0u32, |max, v| max.max(v.to_bits() << 1));
    let exponent = ((max_bits >> 24) as i32).wrapping_sub(127);
    let k = 14i32.wrapping_sub(exponent).clamp(-K_LIMIT, K_LIMIT);
    let scale = pow2(k);
    // 24 full pairs, then coefficient 49 with the padding
    let (pairs, odd) = motion.as_chunks::<2>();
    let Some((last, words)) = out.split_last_mut() else { return k };
    for (word, &[lo, hi]) in words.iter_mut().zip(pairs) {
        *word = pack(to_i16(lo * scale), to_i16(hi * scale));
    }
    *last = pack(odd.first().map_or(0, |&lo| to_i16(lo * scale)), 0);
    k
}

/// Step 2: the layer's motion-coefficient weights with their row shifts, widened to i16 pairs,
/// output-major (word `[o][p]` holds `w[o][2p + 1]` and `w[o][2p + 2]`); returns `E`, the
/// largest row shift.
#[inline(always)]
fn pack_weights(m: Int8Temporal<'_>, words: &mut [[u32; PAIRS]; FRAMES_IN]) -> i32 {
    let (shifts, most) = row_shifts(m);
    // `q[i][o] << (E − e[i])` (|q| ≤ 128, E − e ≤ 2: an i16); the padding row is zero
    let lift = |i: usize| u32::from(most.wrapping_sub(shifts.get(i).copied().unwrap_or(0)).unsigned_abs());
    for p in 0..PAIRS {
        let i = p.wrapping_mul(2).wrapping_add(1);
        let j = i.wrapping_add(1);
        let (lo, hi) = (m.weight.get(i).unwrap_or(&ZERO_ROW), m.weight.get(j).unwrap_or(&ZERO_ROW));
        let (lo_lift, hi_lift) = (lift(i), lift(j));
        for ((column, &l), &h) in words.iter_mut().zip(lo).zip(hi) {
            if let Some(word) = column.get_mut(p) {
                *word = pack(i16::from(l) << lo_lift, i16::from(h) << hi_lift);
            }
        }
    }
    i32::from(most)
}

/// The layer's row shifts, clamped to `0..=MAX_ROW_SHIFT` (which the weight file guarantees
/// already), and `E`, the largest of the motion rows' (`shift[0]` is unused).
#[inline(always)]
fn row_shifts(m: Int8Temporal<'_>) -> ([i8; FRAMES_IN], i8) {
    let shifts = m.row_shift.map(|e| e.clamp(0, MAX_ROW_SHIFT));
    let most = shifts.iter().skip(1).fold(0, |most, &e| most.max(e));
    (shifts, most)
}

/// The DC row's weight for output `o` in f32: `(256 · q[0][o] + fine[o]) · (s[o] · 2^-8)`, exact.
#[inline(always)]
fn dc_weight(m: Int8Temporal<'_>, o: usize) -> f32 {
    let q = m.weight.first().and_then(|row| row.get(o)).map_or(0, |&q| i32::from(q));
    let fine = m.dc_fine.get(o).map_or(0, |&f| i32::from(f));
    let scale = bf16_to_f32(m.scales.get(o).copied().unwrap_or(0));
    q.wrapping_mul(256).wrapping_add(fine) as f32 * (scale * pow2(-8))
}

/// One temporal layer with int8 weights: `out[f] = m · a[f]` for each of the 27 rows,
/// `[27][50] → [27][50]` (steps 1–4 above), its packed operands in `scratch`.
#[inline(never)]
pub fn temporal(
    m: Int8Temporal<'_>,
    a: &[[f32; FRAMES_IN]; FEATURES],
    out: &mut [[f32; FRAMES_IN]; FEATURES],
    scratch: &mut TemporalScratch,
) {
    products::<TILE_ROWS, TILE_COLS>(m, a, out, scratch);
}

/// Steps 1–4 in `TR × TC` register tiles.
#[inline(always)]
fn products<const TR: usize, const TC: usize>(
    m: Int8Temporal<'_>,
    a: &[[f32; FRAMES_IN]; FEATURES],
    out: &mut [[f32; FRAMES_IN]; FEATURES],
    TemporalScratch { weights, rows }: &mut TemporalScratch,
) {
    const { assert!(FEATURES.is_multiple_of(TR) && FRAMES_IN.is_multiple_of(TC)) };
    let most = pack_weights(m, weights);
    let scales: [f32; FRAMES_IN] = m.scales.map(bf16_to_f32);
    let dc: [f32; FRAMES_IN] = core::array::from_fn(|o| dc_weight(m, o));
    let mut back = [0.0f32; FEATURES];
    for ((packed, back), x) in rows.iter_mut().zip(back.iter_mut()).zip(a) {
        *back = pow2(quantize_row(x, packed).wrapping_add(most).wrapping_neg());
    }
    let (row_tiles, _) = rows.as_chunks::<TR>();
    let (back_tiles, _) = back.as_chunks::<TR>();
    let (a_tiles, _) = a.as_chunks::<TR>();
    let (out_tiles, _) = out.as_chunks_mut::<TR>();
    let (weight_tiles, _) = weights.as_chunks::<TC>();
    let (scale_tiles, _) = scales.as_chunks::<TC>();
    let (dc_tiles, _) = dc.as_chunks::<TC>();
    for (((x, &back), a), out) in row_tiles.iter().zip(back_tiles).zip(a_tiles).zip(out_tiles) {
        let x_dc: [f32; TR] = core::array::from_fn(|t| a.get(t).map_or(0.0, |row| row[0]));
        for (j, ((w, scale), dc)) in weight_tiles.iter().zip(scale_tiles).zip(dc_tiles).enumerate() {
            let acc = tile::<TR, TC>(x, w);
            let o0 = j.wrapping_mul(TC);
            for (((out_row, acc_row), &back), &x_dc) in out.iter_mut().zip(&acc).zip(&back).zip(&x_dc) {
                if let Some(dst) = out_row.get_mut(o0..).and_then(<[f32]>::first_chunk_mut::<TC>) {
                    for (((d, &sum), &scale), &dc) in dst.iter_mut().zip(acc_row).zip(scale).zip(dc) {
                        *d = (sum as f32 * scale) * back + x_dc * dc;
                    }
                }
            }
        }
    }
}

/// The register tile: `acc[t][c] = Σ_p dual_mac(x[t][p], w[c][p])`, the 25 pairs written out
/// (a loop over them makes LLVM keep an index and spill accumulators: the unrolled 3 × 2 tile
/// is 125 loads and 150 `smlad` with no stack traffic). Never inlined: inlined, LLVM hoists
/// the operand that does not change across the caller's loop (75 row words) out of it and spills
/// their halves to the stack, which costs more than the call; and step 4 stays in the caller,
/// where its operands do not take the tile's registers.
#[inline(never)]
fn tile<const TR: usize, const TC: usize>(x: &[[u32; PAIRS]; TR], w: &[[u32; PAIRS]; TC]) -> [[i32; TC]; TR] {
    macro_rules! pairs {
        ($acc:ident; $($p:literal)*) => {
            const { assert!([$($p),*].len() == PAIRS) };
            $( pair::<TR, TC, $p>(&mut $acc, x, w); )*
        };
    }
    let mut acc = [[0i32; TC]; TR];
    pairs!(acc; 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24);
    acc
}

/// One input pair `P` of a tile: `TR + TC` word loads, `TR · TC` `smlad`.
#[inline(always)]
fn pair<const TR: usize, const TC: usize, const P: usize>(
    acc: &mut [[i32; TC]; TR],
    x: &[[u32; PAIRS]; TR],
    w: &[[u32; PAIRS]; TC],
) {
    let xs: [u32; TR] = core::array::from_fn(|t| x.get(t).and_then(|row| row.get(P)).copied().unwrap_or(0));
    let ws: [u32; TC] = core::array::from_fn(|c| w.get(c).and_then(|row| row.get(P)).copied().unwrap_or(0));
    for (acc_row, &xv) in acc.iter_mut().zip(&xs) {
        for (sum, &wv) in acc_row.iter_mut().zip(&ws) {
            *sum = dual_mac(*sum, xv, wv);
        }
    }
}

/// Steps 1–4 with a plain triple loop over unpacked i16 values: what [`temporal()`] must equal
/// bit for bit (tests).
pub fn reference(m: Int8Temporal<'_>, a: &[[f32; FRAMES_IN]; FEATURES], out: &mut [[f32; FRAMES_IN]; FEATURES]) {
    let (shifts, most) = row_shifts(m);
    let e = |i: usize| i32::from(shifts.get(i).copied().unwrap_or(0));
    let most = i32::from(most);
    for (x, out_row) in a.iter().zip(out.iter_mut()) {
        let mut packed = [0u32; PAIRS];
        let k = quantize_row(x, &mut packed);
        // values[i] for the motion coefficients i = 1..50
        let values: [i32; FRAMES_IN] = core::array::from_fn(|i| {
            let word = packed.get(i.wrapping_sub(1) / 2).copied().unwrap_or(0);
            let v = if i == 0 {
                0
            } else if i % 2 == 1 {
                word as i16
            } else {
                (word >> 16) as i16
            };
            i32::from(v)
        });
        for (o, value) in out_row.iter_mut().enumerate() {
            let q = |i: usize| i32::from(m.weight.get(i).and_then(|row| row.get(o)).copied().unwrap_or(0));
            let mut acc = 0i32;
            for (i, &v) in values.iter().enumerate().skip(1) {
                // q · 2^(E − e[i]): the row's weight in units of s · 2^-E
                acc = acc.wrapping_add(v.wrapping_mul(q(i).wrapping_mul(1 << most.wrapping_sub(e(i)))));
            }
            let scale = bf16_to_f32(m.scales.get(o).copied().unwrap_or(0));
            let dc = dc_weight(m, o);
            let back = pow2(k.wrapping_add(most).wrapping_neg());
            *value = (acc as f32 * scale) * back + x.first().copied().unwrap_or(0.0) * dc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(state: &mut u32) -> u32 {
        *state = state.wrapping_mul(1_103_515_245).wrapping_add(12_345);
        *state >> 8
    }

    /// Random weights, scales, DC refinements and row shifts (every shift `0..=MAX_ROW_SHIFT`).
    fn layer(seed: u32) -> ([[i8; 50]; 50], [u16; 50], [i8; 50], [i8; 50]) {
        let mut s = seed;
        let weight = core::array::from_fn(|_| core::array::from_fn(|_| (lcg(&mut s) % 255) as i8));
        let scales = core::array::from_fn(|_| 0x3A00 + (lcg(&mut s) % 512) as u16);
        let fine = core::array::from_fn(|_| (lcg(&mut s) % 255) as i8);
        let shift = core::array::from_fn(|i| (lcg(&mut s) % (MAX_ROW_SHIFT as u32 + 1)) as i8 * i8::from(i > 0));
        (weight, scales, fine, shift)
    }

    fn activations(seed: u32) -> [[f32; 50]; 27] {
        let mut s = seed;
        core::array::from_fn(|f| {
            core::array::from_fn(|i| {
                let v = (lcg(&mut s) % 20_001) as f32 / 10_000.0 - 1.0;
                // the DC column dwarfs the rest, as in the residual stream; one row is all zero
                if f == 4 {
                    0.0
                } else if i == 0 {
                    7.0 * v
                } else {
                    v * 0.1
                }
            })
        })
    }

    /// The tiled kernel equals the plain reference bit for bit, on the host tiling, the
    /// Cortex-M4F tiling and an odd one.
    #[test]
    fn every_tiling_equals_the_reference() {
        for seed in 1..6 {
            let (weight, scales, fine, shift) = layer(seed);
            let m = Int8Temporal { weight: &weight, scales: &scales, dc_fine: &fine, row_shift: &shift };
            let a = activations(seed * 7);
            let mut want = [[0.0f32; 50]; 27];
            reference(m, &a, &mut want);
            let mut got = [[0.0f32; 50]; 27];
            temporal(m, &a, &mut got, &mut TemporalScratch::new());
            assert_eq!(got.map(|r| r.map(f32::to_bits)), want.map(|r| r.map(f32::to_bits)));
            let mut tiles = [[[0.0f32; 50]; 27]; 3];
            let mut scratch = TemporalScratch::new();
            products::<3, 2>(m, &a, &mut tiles[0], &mut scratch);
            products::<9, 10>(m, &a, &mut tiles[1], &mut scratch);
            products::<27, 25>(m, &a, &mut tiles[2], &mut scratch);
            assert!(tiles.iter().all(|t| t.map(|r| r.map(f32::to_bits)) == tiles[0].map(|r| r.map(f32::to_bits))));
        }
    }

    /// The result is within the quantization error of the f32 product with the dequantized
    /// weights (the DC row refined, row `i` divided by `2^shift[i]`): the DC term is exact f32,
    /// the motion coefficients keep 15 bits of each row's largest motion coefficient.
    #[test]
    fn matches_the_dequantized_f32_product() {
        let (weight, scales, fine, shift) = layer(3);
        for shifted in [false, true] {
            let shift = if shifted { shift } else { [0; 50] };
            let m = Int8Temporal { weight: &weight, scales: &scales, dc_fine: &fine, row_shift: &shift };
            within_the_quantization_error(m);
        }
    }

    fn within_the_quantization_error(m: Int8Temporal<'_>) {
        let (weight, scales, fine, shift) = (m.weight, m.scales, m.dc_fine, m.row_shift);
        let a = activations(11);
        let mut got = [[0.0f32; 50]; 27];
        temporal(m, &a, &mut got, &mut TemporalScratch::new());
        let gain = |i: usize| 0.5f64.powi(i32::from(shift[i]));
        for f in 0..27 {
            let row_max = (1..50).map(|i| f64::from(a[f][i]).abs()).fold(0.0, f64::max);
            for o in 0..50 {
                let scale = f64::from(bf16_to_f32(scales[o]));
                let mut exact = f64::from(a[f][0]) * (f64::from(weight[0][o]) + f64::from(fine[o]) / 256.0) * scale;
                let mut bound = 0.0f64;
                for i in 1..50 {
                    let w = f64::from(weight[i][o]) * scale;
                    exact += f64::from(a[f][i]) * gain(i) * w;
                    bound += w.abs();
                }
                // half a step of 2^-k per (shifted) motion coefficient, k from the row's largest one
                let step = row_max / 16_384.0;
                let tolerance = bound * step / 2.0 + exact.abs() * 1e-6 + 1e-30;
                assert!((f64::from(got[f][o]) - exact).abs() <= tolerance, "{f},{o}: {} vs {exact}", got[f][o]);
            }
        }
        assert!(got[4].iter().all(|&v| v == 0.0), "a zero row stays zero");
    }

    #[test]
    fn rounding_is_half_to_even_and_saturates() {
        assert_eq!([to_i16(0.5), to_i16(1.5), to_i16(-2.5), to_i16(2.4999)], [0, 2, -2, 2]);
        assert_eq!([to_i16(32767.6), to_i16(-40000.0)], [32767, -32768]);
        assert_eq!(dual_mac(5, pack(-3, 1000), pack(7, -32767)), 5 - 21 - 32_767_000);
    }
}
