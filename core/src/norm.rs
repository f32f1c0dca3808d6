//! LayerNorm over the 27 features of each DCT row, fused with the block's residual add.
//!
//! Biased variance, `eps = 1e-5`, per-feature gain `alpha` and offset `beta`, as siMLPe's `LN`
//! with `norm_axis = 'spatial'`. The square root is the correctly rounded IEEE one, never an
//! approximation (see [`sqrt`]).

use crate::dims::{FEATURES, FRAMES_IN};

/// LayerNorm epsilon, as in the reference implementation.
pub const LN_EPS: f32 = 1e-5;

/// The correctly rounded IEEE 754 square root: `f32::sqrt` (one `vsqrtss`) when `std` is linked,
/// [`intentmotion_dsp::vsqrt`] otherwise (`vsqrt.f32` on a Cortex-M4F, 14 cycles; `libm::sqrtf`
/// on a target without an FPU). All of them are correctly rounded, so they agree bit for bit
/// (tested here, and on the Cortex-M4F by the firmware example), and this choice cannot break
/// host/MCU identity. On x86 the hardware instruction also matters for speed: libm's software
/// root uses legacy-SSE `sqrtss`, which pays an AVX→SSE transition per call inside the
/// AVX-vectorised LayerNorm.
#[inline(always)]
pub fn sqrt(x: f32) -> f32 {
    #[cfg(feature = "std")]
    {
        x.sqrt()
    }
    #[cfg(not(feature = "std"))]
    {
        intentmotion_dsp::vsqrt(x)
    }
}

/// Columns whose statistics are summed together: all 50 on hosts (vectorised across columns),
/// 5 on the Cortex-M4F so that a chunk's ten running sums stay in registers. Every chunking sums
/// over `f` in the same order, so all give bit-identical results (tested).
pub const NORM_CHUNK: usize = if cfg!(target_arch = "arm") { 5 } else { FRAMES_IN };

/// Feature rows normalised together once the statistics are known: each column's mean and
/// inverse deviation are loaded once per tile of rows, each row's `alpha` and `beta` once per
/// [`NORM_COLUMNS`] columns. 9 on the Cortex-M4F: with the flash's wait states (`WS=5`) a
/// LayerNorm costs 26.1 k estimated cycles against 30.1 k with 3 rows (25.9 k against 26.0 k at zero
/// wait states; 27 rows 26.0 k, 3 × 5 tiles 26.6 k: docs/results.md, "Kernel changes"); 3 on hosts.
const NORM_ROWS: usize = if cfg!(target_arch = "arm") { 9 } else { 3 };

/// Columns normalised together (see [`NORM_ROWS`]): 10 on the Cortex-M4F, where a row's 10
/// values lie within `vldr`'s ±1020-byte offsets of one address; all 50 on hosts, where a row's
/// columns are vectorised.
const NORM_COLUMNS: usize = if cfg!(target_arch = "arm") { 10 } else { FRAMES_IN };

/// `1 / 27`: statistics multiply by it instead of dividing (one `vmul` instead of a 14-cycle
/// `vdiv` on the Cortex-M4F).
const INV_FEATURES: f32 = 1.0 / FEATURES as f32;

/// `z[f][k] = (z[f][k] + beta[f]) + (u[f][k] − mean_k) · inv_std_k · alpha[f]`, where
/// `mean_k` and the biased variance `var_k` (`inv_std_k = 1 / sqrt(var_k + eps)`) are taken over
/// the features `f` of column `k` of `u`, in one pass of shifted sums (shift = the column's first
/// value, which keeps the variance exact to f32 rounding; the parity tests bound the result
/// against a float64 reference).
///
/// Shapes: `z`, `u` `[FEATURES][FRAMES_IN]` (feature-major), `alpha`, `beta` `[FEATURES]`.
///
/// Never inlined: inlined into the block loop it runs slower on the Cortex-M4F (more register
/// pressure in the block loop), and the host calls it once per block.
#[inline(never)]
pub fn add_layer_norm(
    z: &mut [[f32; FRAMES_IN]; FEATURES],
    u: &[[f32; FRAMES_IN]; FEATURES],
    alpha: &[f32; FEATURES],
    beta: &[f32; FEATURES],
) {
    add_layer_norm_tiled::<NORM_CHUNK, NORM_ROWS, NORM_COLUMNS>(z, u, alpha, beta);
}

/// [`add_layer_norm`] with the statistics summed over chunks of `C` columns (`C` divides 50), and
/// the normalisation in tiles of `ROWS` features × `COLS` columns (dividing 27 and 50).
pub fn add_layer_norm_tiled<const C: usize, const ROWS: usize, const COLS: usize>(
    z: &mut [[f32; FRAMES_IN]; FEATURES],
    u: &[[f32; FRAMES_IN]; FEATURES],
    alpha: &[f32; FEATURES],
    beta: &[f32; FEATURES],
) {
    const {
        assert!(C > 0 && FRAMES_IN.is_multiple_of(C) && FEATURES.is_multiple_of(ROWS) && FRAMES_IN.is_multiple_of(COLS))
    };
    let mut mean = [0.0f32; FRAMES_IN];
    let mut inv_std = [0.0f32; FRAMES_IN];
    let (mean_chunks, _) = mean.as_chunks_mut::<C>();
    let (inv_std_chunks, _) = inv_std.as_chunks_mut::<C>();
    for (k0, (m, s)) in (0..).step_by(C).zip(mean_chunks.iter_mut().zip(inv_std_chunks)) {
        column_statistics(u, k0, m, s);
    }
    let (z_tiles, _) = z.as_chunks_mut::<ROWS>();
    let (u_tiles, _) = u.as_chunks::<ROWS>();
    let (alpha_tiles, _) = alpha.as_chunks::<ROWS>();
    let (beta_tiles, _) = beta.as_chunks::<ROWS>();
    let (mean_steps, _) = mean.as_chunks::<COLS>();
    let (inv_std_steps, _) = inv_std.as_chunks::<COLS>();
    for ((z_tile, u_tile), (a, b)) in z_tiles.iter_mut().zip(u_tiles).zip(alpha_tiles.iter().zip(beta_tiles)) {
        for (k0, (m, s)) in (0..).step_by(COLS).zip(mean_steps.iter().zip(inv_std_steps)) {
            for ((z_row, u_row), (&a, &b)) in z_tile.iter_mut().zip(u_tile).zip(a.iter().zip(b)) {
                let z_columns = z_row.get_mut(k0..).and_then(<[f32]>::first_chunk_mut::<COLS>);
                let u_columns = u_row.get(k0..).and_then(<[f32]>::first_chunk::<COLS>);
                let (Some(z_columns), Some(u_columns)) = (z_columns, u_columns) else { continue };
                for (((z, &x), &m), &s) in z_columns.iter_mut().zip(u_columns).zip(m).zip(s) {
                    *z = (*z + b) + (x - m) * s * a;
                }
            }
        }
    }
}

/// `mean[c]` and `inv_std[c]` of the columns `k0 + c` of `u`, `c < C`: one pass over `f` (in
/// order) of `d = x − shift`, shift = the column's first value; `mean = shift + Σd/N`,
/// `var = (Σd² − Σd · Σd/N)/N`, stable because the shift is a sample.
#[inline(always)]
fn column_statistics<const C: usize>(
    u: &[[f32; FRAMES_IN]; FEATURES],
    k0: usize,
    mean: &mut [f32; C],
    inv_std: &mut [f32; C],
) {
    let chunk = |row: &[f32; FRAMES_IN]| row.get(k0..).and_then(<[f32]>::first_chunk::<C>).copied();
    let shift = u.first().and_then(chunk).unwrap_or([0.0; C]);
    let (mut sum, mut sum_sq) = ([0.0f32; C], [0.0f32; C]);
    for row in u {
        for (((s, q), x), &c) in sum.iter_mut().zip(&mut sum_sq).zip(chunk(row).unwrap_or([0.0; C])).zip(&shift) {
            let d = x - c;
            *s += d;
            *q += d * d;
        }
    }
    for ((((m, v), &s), &q), &c) in mean.iter_mut().zip(inv_std).zip(&sum).zip(&sum_sq).zip(&shift) {
        let mean_shifted = s * INV_FEATURES;
        *m = c + mean_shifted;
        *v = 1.0 / sqrt((q - s * mean_shifted) * INV_FEATURES + LN_EPS);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::max_difference;

    fn sample() -> [[f32; FRAMES_IN]; FEATURES] {
        core::array::from_fn(|f| core::array::from_fn(|k| ((f * 7 + k * 3) % 11) as f32 * 0.1 - 0.4))
    }

    /// Each column comes out, less the residual `z` held and `beta`, and divided by `alpha`, with
    /// mean 0 and variance ≈ 1 − eps/var.
    #[test]
    fn normalises_each_column_over_features() {
        let u = sample();
        let beta: [f32; FEATURES] = core::array::from_fn(|f| 0.3 + 0.01 * f as f32);
        let alpha: [f32; FEATURES] = core::array::from_fn(|f| if f % 2 == 0 { 0.5 + 0.05 * f as f32 } else { -1.0 });
        let residual = 2.0;
        let mut z = [[residual; FRAMES_IN]; FEATURES];
        add_layer_norm(&mut z, &u, &alpha, &beta);
        for k in 0..FRAMES_IN {
            let normalised =
                |f: usize| (f64::from(z[f][k]) - f64::from(residual) - f64::from(beta[f])) / f64::from(alpha[f]);
            let var: f64 = (0..FEATURES).map(|f| normalised(f).powi(2)).sum::<f64>() / FEATURES as f64;
            let centre: f64 = (0..FEATURES).map(normalised).sum::<f64>() / FEATURES as f64;
            assert!(centre.abs() < 1e-5, "column {k}: centre {centre}");
            assert!((var - 1.0).abs() < 1e-3, "column {k}: var {var}");
        }
    }

    /// `f32::sqrt` and `libm::sqrtf` are both correctly rounded: equal on every 251st bit
    /// pattern of the non-negative floats (8.5 M values, subnormals and powers of 4 included).
    #[test]
    fn std_and_libm_square_roots_agree_bit_for_bit() {
        for bits in (0..0x7F80_0000u32).step_by(251).chain([0, 1, 0x0080_0000, 0x3F80_0000, 0x4080_0000, 0x7F7F_FFFF]) {
            let x = f32::from_bits(bits);
            assert_eq!(x.sqrt().to_bits(), libm::sqrtf(x).to_bits(), "sqrt({x:e})");
        }
    }

    /// The square root the firmware takes (`intentmotion_dsp::vsqrt`: its portable twin here)
    /// equals `f32::sqrt` on the LayerNorm's edge cases too.
    #[test]
    fn the_firmware_square_root_equals_std() {
        for x in [0.0, -0.0, 1.0, 4.0, f32::MIN_POSITIVE, f32::MAX, f32::INFINITY, -1.0, f32::NAN, 1e-5, 2.0] {
            let (want, got) = (x.sqrt(), intentmotion_dsp::vsqrt(x));
            assert!(want.to_bits() == got.to_bits() || (want.is_nan() && got.is_nan()), "sqrt({x:e})");
        }
    }

    #[test]
    fn host_and_mcu_tilings_are_bit_identical() {
        let u = sample();
        let alpha: [f32; FEATURES] = core::array::from_fn(|f| 0.5 + f as f32 * 0.05);
        let beta: [f32; FEATURES] = core::array::from_fn(|f| f as f32 * 0.01);
        let start: [[f32; FRAMES_IN]; FEATURES] =
            core::array::from_fn(|f| core::array::from_fn(|k| (f + k) as f32 * 0.01));
        let (mut a, mut b, mut c) = (start, start, start);
        add_layer_norm_tiled::<50, 3, 50>(&mut a, &u, &alpha, &beta);
        add_layer_norm_tiled::<10, 9, 1>(&mut b, &u, &alpha, &beta);
        add_layer_norm_tiled::<5, 3, 10>(&mut c, &u, &alpha, &beta);
        let bits = |m: &[[f32; FRAMES_IN]; FEATURES]| m.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(bits(&a), bits(&c));
    }

    /// The claim that lets the model drop the 48 temporal biases: adding a constant to a whole
    /// column (what a temporal-layer bias does) leaves the output unchanged up to rounding.
    #[test]
    fn a_per_column_constant_does_not_change_the_output() {
        let u = sample();
        let mut shifted = u;
        for row in &mut shifted {
            for (k, x) in row.iter_mut().enumerate() {
                *x += 0.37 * k as f32 - 2.0;
            }
        }
        let alpha: [f32; FEATURES] = core::array::from_fn(|f| 0.5 + f as f32 * 0.05);
        let beta: [f32; FEATURES] = core::array::from_fn(|f| f as f32 * 0.01);
        let (mut a, mut b) = ([[0.0; FRAMES_IN]; FEATURES], [[0.0; FRAMES_IN]; FEATURES]);
        add_layer_norm(&mut a, &u, &alpha, &beta);
        add_layer_norm(&mut b, &shifted, &alpha, &beta);
        let worst = max_difference(a.iter().flatten(), b.iter().flatten());
        assert!(worst < 1e-5, "max difference {worst}");
    }
}
