//! The one matrix-product kernel, and the two layer types built on it.
//!
//! Every product in the model — DCT, fc_in, the 48 temporal layers, fc_out, the IDCT rows and
//! the classifier head — is `out[r][o] = Σ_i a[r][i] · b[i][o]` with the sum taken in order
//! `i = 0, 1, …` starting from the `i = 0` term, each term rounded to f32 and added separately
//! (Rust never fuses a multiply and an add). That single accumulation order is what makes a
//! host build and a Cortex-M4F build produce bit-identical outputs, however each target's
//! compiler schedules or vectorises the independent outputs.

use crate::element::Element;

/// Output rows computed together (register blocking over rows: each weight load is reused this
/// often): 5 on the Cortex-M4F. On hosts, as many rows as keep a tile's accumulators in
/// registers: 6 with AVX2 (its 16 ymm registers hold 6 × 2 accumulators, the 2 weight vectors,
/// the broadcast activation and a product; 9 rows would need 18 accumulators and spill), or
/// [`WIDE_TILE_ROWS`] where the CPU executes AVX-512 (chosen at run time, [`host_tile_rows`]).
pub const TILE_ROWS: usize = if cfg!(target_arch = "arm") {
    5
} else if cfg!(target_feature = "avx512f") {
    9
} else {
    6
};
/// Host tile rows on a CPU that executes AVX-512F: 9 of its 32 zmm registers hold 9 accumulators
/// (27 = 3 × 9 rows in the temporal layers). [`matmul`] takes it at run time on x86-64 (in code
/// compiled for AVX-512F, `intentmotion_dsp::x86::with_avx512f`), with the `std` feature.
pub const WIDE_TILE_ROWS: usize = 9;

/// The tile rows [`matmul`] runs with on this CPU: [`WIDE_TILE_ROWS`] on an x86-64 that executes
/// AVX-512F (with the `std` feature), else [`TILE_ROWS`].
#[must_use]
pub fn host_tile_rows() -> usize {
    #[cfg(target_arch = "x86_64")]
    if intentmotion_dsp::x86::has_avx512f() {
        return WIDE_TILE_ROWS;
    }
    TILE_ROWS
}
/// Output columns computed together. On the Cortex-M4F a 5 × 5 tile keeps 25 accumulators,
/// 5 weights and 1 activation in the 32 single-precision registers, 10 loads per 25
/// multiply-adds. On hosts 16 columns are one 512-bit (or two 256-bit) vector. The shapes it was
/// chosen against are in the README's firmware and host-speed sections.
pub const TILE_COLS: usize = if cfg!(target_arch = "arm") { 5 } else { 16 };

/// Inputs per iteration of a tile's loop (after its first two): the loop body is unrolled this
/// often, so its counter and pointer updates are paid once per `INPUT_STEPS` inputs. 4 on the
/// Cortex-M4F (48 of the temporal layers' 50 inputs are 12 whole steps; longer bodies need more
/// address registers and spill); 1 on hosts, which vectorise across outputs instead.
const INPUT_STEPS: usize = if cfg!(target_arch = "arm") { 4 } else { 1 };

/// Columns of a tile of `rows` leftover rows (the 2 rows left of 27 by 5-row tiles, the single
/// row of the classifier head). On the Cortex-M4F: about 20 accumulators, so that each weight
/// load serves every row (2 × 10, 1 × 20; 2 × 12 spills registers). On hosts [`TILE_COLS`].
const fn leftover_cols(rows: usize) -> usize {
    if cfg!(target_arch = "arm") {
        let cols = 20usize.saturating_div(rows);
        if cols < TILE_COLS { TILE_COLS } else { cols }
    } else {
        TILE_COLS
    }
}

/// `out[r][o] = Σ_i a[r][i] · widen(b[i][o])`, summed in order of `i`.
///
/// Shapes: `a` R×I (rows of activations), `b` I×O (input-major weights), `out` R×O.
#[inline]
pub fn matmul<E: Element, const R: usize, const I: usize, const O: usize>(
    a: &[[f32; I]; R],
    b: &[[E; O]; I],
    out: &mut [[f32; O]; R],
) {
    #[cfg(target_arch = "x86_64")]
    if intentmotion_dsp::x86::with_avx512f(|| {
        matmul_tiled::<E, R, I, O, WIDE_TILE_ROWS, TILE_COLS, INPUT_STEPS>(a, b, out);
    })
    .is_some()
    {
        return;
    }
    matmul_tiled::<E, R, I, O, TILE_ROWS, TILE_COLS, INPUT_STEPS>(a, b, out);
}

/// [`matmul`] with an explicit tiling and `STEPS` inputs per loop iteration: `TR × TC` tiles,
/// then the remaining rows in tiles of 4, 2 and 1 (wider on the Cortex-M4F, see `leftover_cols`)
/// and the remaining columns in tiles of 8, 4, 2 and 1. Every tiling computes every output with
/// the same sum in the same order, so all tilings give bit-identical results (tested). On hosts
/// always inlined, so that [`matmul`]'s AVX-512 path compiles the whole kernel for AVX-512.
#[cfg_attr(target_arch = "arm", inline)]
#[cfg_attr(not(target_arch = "arm"), inline(always))]
pub fn matmul_tiled<
    E: Element,
    const R: usize,
    const I: usize,
    const O: usize,
    const TR: usize,
    const TC: usize,
    const STEPS: usize,
>(
    a: &[[f32; I]; R],
    b: &[[E; O]; I],
    out: &mut [[f32; O]; R],
) {
    let (a_tiles, a_rest) = a.as_chunks::<TR>();
    let (out_tiles, out_rest) = out.as_chunks_mut::<TR>();
    for (a_tile, out_tile) in a_tiles.iter().zip(out_tiles) {
        row_tile::<E, TR, I, O, TC, STEPS>(a_tile, b, out_tile);
    }
    let rest = rows_in_tiles::<E, 4, I, O, { leftover_cols(4) }, STEPS>(a_rest, b, out_rest);
    let rest = rows_in_tiles::<E, 2, I, O, { leftover_cols(2) }, STEPS>(rest.0, b, rest.1);
    rows_in_tiles::<E, 1, I, O, { leftover_cols(1) }, STEPS>(rest.0, b, rest.1);
}

/// Computes as many whole tiles of `T` rows as `a` holds; returns the rows left over.
#[inline(always)]
fn rows_in_tiles<
    'a,
    'o,
    E: Element,
    const T: usize,
    const I: usize,
    const O: usize,
    const TC: usize,
    const STEPS: usize,
>(
    a: &'a [[f32; I]],
    b: &[[E; O]; I],
    out: &'o mut [[f32; O]],
) -> (&'a [[f32; I]], &'o mut [[f32; O]]) {
    let (a_tiles, a_rest) = a.as_chunks::<T>();
    let (out_tiles, out_rest) = out.as_chunks_mut::<T>();
    for (a_tile, out_tile) in a_tiles.iter().zip(out_tiles) {
        row_tile::<E, T, I, O, TC, STEPS>(a_tile, b, out_tile);
    }
    (a_rest, out_rest)
}

/// `T` output rows: columns `TC` at a time, then the rest in tiles of 8, 4, 2 and 1.
#[inline(always)]
fn row_tile<E: Element, const T: usize, const I: usize, const O: usize, const TC: usize, const STEPS: usize>(
    a: &[[f32; I]; T],
    b: &[[E; O]; I],
    out: &mut [[f32; O]; T],
) {
    let full = O.checked_div(TC).unwrap_or(0);
    for j in 0..full {
        tile::<E, T, I, O, TC, STEPS>(a, b, j.saturating_mul(TC), out);
    }
    let c0 = cols_in_tile::<E, T, I, O, TC, 8, STEPS>(a, b, full.saturating_mul(TC), out);
    let c0 = cols_in_tile::<E, T, I, O, TC, 4, STEPS>(a, b, c0, out);
    let c0 = cols_in_tile::<E, T, I, O, TC, 2, STEPS>(a, b, c0, out);
    cols_in_tile::<E, T, I, O, TC, 1, STEPS>(a, b, c0, out);
}

/// One tile of `C` columns from `c0` if `C < TC` and that many columns remain; returns the next
/// column.
#[inline(always)]
fn cols_in_tile<
    E: Element,
    const T: usize,
    const I: usize,
    const O: usize,
    const TC: usize,
    const C: usize,
    const STEPS: usize,
>(
    a: &[[f32; I]; T],
    b: &[[E; O]; I],
    c0: usize,
    out: &mut [[f32; O]; T],
) -> usize {
    if C >= TC || O.saturating_sub(c0) < C {
        return c0;
    }
    tile::<E, T, I, O, C, STEPS>(a, b, c0, out);
    c0.saturating_add(C)
}

/// The register tile: `out[t][c0 + c] = Σ_i a[t][i] · b[i][c0 + c]` for `t < T`, `c < C`.
///
/// The sum starts from the `i = 0` product itself (`0.0 + p` differs from `p` only in turning a
/// `-0.0` into `+0.0`), which saves initialising the accumulators. `i = 1` is taken before the
/// loop too, so that the 48 inputs left of the temporal layers' 50 are 12 whole steps of
/// [`INPUT_STEPS`] (rather than one leftover input at the end). Every input is still added in
/// order of `i`.
#[inline(always)]
fn tile<E: Element, const T: usize, const I: usize, const O: usize, const C: usize, const STEPS: usize>(
    a: &[[f32; I]; T],
    b: &[[E; O]; I],
    c0: usize,
    out: &mut [[f32; O]; T],
) {
    let mut acc = [[0.0f32; C]; T];
    let (first_two, rest) = b.split_at(I.min(2));
    let mut rows = first_two.iter().enumerate();
    if let Some((i, b_row)) = rows.next() {
        accumulate::<E, T, I, O, C, true>(&mut acc, a, i, b_row, c0);
    }
    for (i, b_row) in rows {
        // the second input (`for`, not `if let`: LLVM emits less code for it on the Cortex-M4F)
        accumulate::<E, T, I, O, C, false>(&mut acc, a, i, b_row, c0);
    }
    let (steps, leftover) = rest.as_chunks::<STEPS>();
    for (step, b_rows) in steps.iter().enumerate() {
        let i0 = step.wrapping_mul(STEPS).wrapping_add(2);
        for (k, b_row) in b_rows.iter().enumerate() {
            accumulate::<E, T, I, O, C, false>(&mut acc, a, i0.wrapping_add(k), b_row, c0);
        }
    }
    let i0 = I.wrapping_sub(leftover.len());
    for (k, b_row) in leftover.iter().enumerate() {
        accumulate::<E, T, I, O, C, false>(&mut acc, a, i0.wrapping_add(k), b_row, c0);
    }
    for (out_row, acc_row) in out.iter_mut().zip(&acc) {
        if let Some(dst) = out_row.get_mut(c0..).and_then(<[f32]>::first_chunk_mut::<C>) {
            *dst = *acc_row;
        }
    }
}

/// One input of a tile: `acc[t][c] (+)= a[t][i] · b[i][c0 + c]`, the sum's first term when `FIRST`.
#[inline(always)]
fn accumulate<E: Element, const T: usize, const I: usize, const O: usize, const C: usize, const FIRST: bool>(
    acc: &mut [[f32; C]; T],
    a: &[[f32; I]; T],
    i: usize,
    b_row: &[E; O],
    c0: usize,
) {
    let Some(w) = b_row.get(c0..).and_then(<[E]>::first_chunk::<C>) else { return };
    for (acc_row, a_row) in acc.iter_mut().zip(a) {
        let x = a_row.get(i).copied().unwrap_or(0.0);
        for (sum, &w) in acc_row.iter_mut().zip(w) {
            let product = x * w.widen();
            *sum = if FIRST { product } else { *sum + product };
        }
    }
}

/// A bias-free linear map `IN → OUT`, stored input-major: `weight[i][o]` is PyTorch's
/// `weight[o][i]`, so one input's weights for consecutive outputs are contiguous.
#[derive(Clone, Debug, PartialEq)]
pub struct Matrix<E: Element, const IN: usize, const OUT: usize> {
    /// `[IN][OUT]` weight elements.
    pub weight: [[E; OUT]; IN],
    /// Per-output-channel scales (`()` for f32).
    pub scales: E::Scales<OUT>,
}

impl<E: Element, const IN: usize, const OUT: usize> Matrix<E, IN, OUT> {
    /// The all-zero matrix.
    pub fn zeroed() -> Self {
        Self { weight: [[E::ZERO; OUT]; IN], scales: E::unit_scales() }
    }

    /// `out[r] = self · input[r]` for each of the `R` rows: `[R][IN] → [R][OUT]`, f32 activations.
    #[inline]
    pub fn apply<const R: usize>(&self, input: &[[f32; IN]; R], out: &mut [[f32; OUT]; R]) {
        matmul(input, &self.weight, out);
        for row in out.iter_mut() {
            E::rescale(row, &self.scales);
        }
    }
}

/// A linear layer `y = W x + b`, applied to each row of its input.
#[derive(Clone, Debug, PartialEq)]
pub struct Linear<E: Element, const IN: usize, const OUT: usize> {
    /// `W`, input-major.
    pub matrix: Matrix<E, IN, OUT>,
    /// `b`: `[OUT]`, always f32.
    pub bias: [f32; OUT],
}

impl<E: Element, const IN: usize, const OUT: usize> Linear<E, IN, OUT> {
    /// The all-zero layer.
    pub fn zeroed() -> Self {
        Self { matrix: Matrix::zeroed(), bias: [0.0; OUT] }
    }

    /// `out[r] = W input[r] + b` for each of the `R` rows: `[R][IN] → [R][OUT]`.
    #[inline]
    pub fn apply<const R: usize>(&self, input: &[[f32; IN]; R], out: &mut [[f32; OUT]; R]) {
        self.matrix.apply(input, out);
        for row in out.iter_mut() {
            for (value, bias) in row.iter_mut().zip(&self.bias) {
                *value += *bias;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matmul_matches_a_hand_computed_product() {
        let a = [[1.0, 2.0], [3.0, 4.0], [-1.0, 0.5]];
        let b = [[1.0, 0.0, 2.0], [0.0, 1.0, -1.0]];
        let mut out = [[0.0; 3]; 3];
        matmul(&a, &b, &mut out);
        assert_eq!(out, [[1.0, 2.0, 0.0], [3.0, 4.0, 2.0], [-1.0, 0.5, -2.5]]);
    }

    /// `host_tile_rows` (what the benchmarks report) names the tile `matmul` dispatches to: the
    /// 9-row tile where the CPU executes AVX-512F, else this target's.
    #[test]
    fn the_reported_tile_is_the_dispatched_one() {
        #[cfg(target_arch = "x86_64")]
        let wide = intentmotion_dsp::x86::has_avx512f();
        #[cfg(not(target_arch = "x86_64"))]
        let wide = false;
        assert_eq!(host_tile_rows(), if wide { WIDE_TILE_ROWS } else { TILE_ROWS });
    }

    /// The host tilings (AVX-512 and other), the Cortex-M4F tiling and an untiled reference
    /// agree bit for bit on every shape the model uses.
    #[test]
    fn all_tilings_are_bit_identical() {
        fn check<const R: usize, const I: usize, const O: usize>() {
            let a: [[f32; I]; R] =
                core::array::from_fn(|r| core::array::from_fn(|i| ((r * 31 + i * 17) % 23) as f32 * 0.37 - 4.1));
            let b: [[f32; O]; I] =
                core::array::from_fn(|i| core::array::from_fn(|o| ((i * 13 + o * 7) % 19) as f32 * 0.11 - 1.3));
            let mut reference = [[0.0f32; O]; R];
            for r in 0..R {
                for o in 0..O {
                    let mut sum = a[r][0] * b[0][o];
                    for i in 1..I {
                        sum += a[r][i] * b[i][o];
                    }
                    reference[r][o] = sum;
                }
            }
            let bits = |m: &[[f32; O]; R]| m.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
            let mut avx512 = [[0.0; O]; R];
            matmul_tiled::<f32, R, I, O, 9, 16, 1>(&a, &b, &mut avx512);
            let mut avx2 = [[0.0; O]; R];
            matmul_tiled::<f32, R, I, O, 6, 16, 1>(&a, &b, &mut avx2);
            let mut mcu = [[0.0; O]; R];
            matmul_tiled::<f32, R, I, O, 5, 5, 4>(&a, &b, &mut mcu);
            let mut odd = [[0.0; O]; R];
            matmul_tiled::<f32, R, I, O, 3, 7, 3>(&a, &b, &mut odd);
            // What `matmul` runs on this CPU: on an x86-64 with AVX-512F (and `std`), the 9-row
            // tile compiled for AVX-512F; else this target's own.
            let mut dispatched = [[0.0; O]; R];
            matmul::<f32, R, I, O>(&a, &b, &mut dispatched);
            assert_eq!(bits(&dispatched), bits(&reference), "run-time tile, {} rows, {R}x{I}x{O}", host_tile_rows());
            assert_eq!(bits(&avx512), bits(&reference), "AVX-512 host tiling {R}x{I}x{O}");
            assert_eq!(bits(&avx2), bits(&reference), "AVX2 host tiling {R}x{I}x{O}");
            assert_eq!(bits(&mcu), bits(&reference), "MCU tiling {R}x{I}x{O}");
            assert_eq!(bits(&odd), bits(&reference), "3x7 tiling, 3 steps {R}x{I}x{O}");
        }
        check::<27, 50, 50>(); // temporal layers
        check::<25, 25, 27>(); // folded DCT halves
        check::<50, 27, 27>(); // fc_in, fc_out
        check::<10, 50, 27>(); // IDCT rows
        check::<1, 27, 128>(); // head
        check::<1, 128, 64>();
        check::<1, 64, 2>();
    }

    /// The sum starts from its first term: a `-0.0` product stays `-0.0` (a sum from `0.0` would
    /// give `+0.0`), on every tiling.
    #[test]
    fn the_sum_starts_from_the_first_product() {
        let a = [[-1.0f32, 0.0]; 3];
        let b = [[0.0f32; 3], [-0.0; 3]];
        let mut out = [[1.0f32; 3]; 3];
        matmul(&a, &b, &mut out);
        assert!(out.iter().flatten().all(|v| v.to_bits() == (-0.0f32).to_bits()), "{out:?}");
    }

    #[test]
    fn linear_adds_its_bias_to_every_row() {
        let layer =
            Linear::<f32, 2, 2> { matrix: Matrix { weight: [[2.0, 0.0], [0.0, 3.0]], scales: () }, bias: [0.5, -1.0] };
        let mut out = [[0.0; 2]; 2];
        layer.apply(&[[1.0, 1.0], [0.0, 2.0]], &mut out);
        assert_eq!(out, [[2.5, 2.0], [0.5, 5.0]]);
    }

    #[test]
    fn int8_matrix_scales_each_output_channel() {
        // bf16 scales 0.5 (0x3F00) and 0.25 (0x3E80)
        let m = Matrix::<i8, 2, 2> { weight: [[10, -20], [5, 127]], scales: [0x3F00, 0x3E80] };
        let mut out = [[0.0; 2]; 1];
        m.apply(&[[1.0, 2.0]], &mut out);
        // channel 0: (10 + 10) · 0.5; channel 1: (-20 + 254) · 0.25
        assert_eq!(out, [[10.0, 58.5]]);
    }
}
