//! Weight element storage: `f32`, or `i8` with one bf16 scale per output channel.
//!
//! Every layer is generic over [`Element`], so there is one forward pass for both storages.
//! The two storages differ in three places only:
//! - how a stored weight turns into the factor a product multiplies by ([`Element::widen`],
//!   [`Element::rescale`]);
//! - the temporal layers' product: f32 tables run the f32 kernel of `linear`, int8
//!   tables the integer kernel of `qmatmul` (int16 activations, exact i32 sums), chosen
//!   through [`Element::as_int8_temporal`];
//! - how their tensors are visited by a reader or writer ([`Element::visit`]).
//!
//! **int8 scheme.** `W[i][o] ≈ q[i][o] · scale[o]` with `|q| ≤ 127`, the scale following each
//! output channel's largest weight (see `quantize`). A temporal layer carries two more
//! `i8` per DCT row (its "row codes", 100 B per layer):
//! - its row 0, which multiplies the DC coefficient of absolute positions (the largest activation
//!   by far), keeps 8 more bits: `W[0][o] ≈ (q[0][o] + fine[o] / 256) · scale[o]`;
//! - each motion row `i ≥ 1` has a power-of-two gain `2^shift[i]` (0 ≤ shift ≤ [`MAX_ROW_SHIFT`] = 2)
//!   applied before the per-channel quantization, so rows of small weights get finer steps:
//!   `W[i][o] ≈ q[i][o] · scale[o] · 2^-shift[i]`. The integer kernel folds the shifts into the
//!   weights it widens to i16, exactly (see `qmatmul`).
//!
//! Scales are stored as bf16 (the upper 16 bits of an f32): the quantizer picks a scale that is
//! exactly representable, so nothing is lost, and the 2-byte scales keep the int8 predictor's
//! tables under 140 KB.
//!
//! This module is the bottom of the crate's imports: it uses nothing of the crate but its sizes.

use crate::dims::FRAMES_IN;

/// How the weight elements are stored (a weight file's storage tag).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Storage {
    /// 4-byte floats.
    F32 = 0,
    /// Symmetric int8 with one bf16 scale per output channel.
    Int8 = 1,
}

/// Visits a model's tensors, in file order: reading and writing a weight file are two visitors.
pub trait TensorVisitor {
    /// What a visit can fail with.
    type Error;
    /// One f32 tensor, flattened row-major.
    ///
    /// # Errors
    /// The visitor's own (truncated input, non-finite value).
    fn f32s(&mut self, values: &mut [f32]) -> Result<(), Self::Error>;
    /// One i8 tensor, flattened row-major.
    ///
    /// # Errors
    /// The visitor's own (truncated input).
    fn i8s(&mut self, values: &mut [i8]) -> Result<(), Self::Error>;
    /// One temporal layer's row shifts (see [`Int8Temporal::row_shift`]).
    ///
    /// # Errors
    /// The visitor's own (truncated input, a shift outside `0..=MAX_ROW_SHIFT`).
    fn row_shifts(&mut self, values: &mut [i8]) -> Result<(), Self::Error>;
    /// One tensor of bf16 scales (as bits).
    ///
    /// # Errors
    /// The visitor's own (truncated input, negative or non-finite scale).
    fn bf16s(&mut self, values: &mut [u16]) -> Result<(), Self::Error>;
}

/// How a weight element is stored and turned back into an `f32` factor.
pub trait Element: Copy + PartialEq + core::fmt::Debug + Send + Sync + 'static {
    /// Per-output-channel scales of a layer with `N` outputs: `()` for f32, bf16 bits for i8.
    type Scales<const N: usize>: Copy + PartialEq + core::fmt::Debug + Send + Sync;
    /// One code per DCT row of a temporal layer (the DC-row refinement, the row shifts): `()` for
    /// f32, `[i8; 50]` for i8.
    type RowCodes: Copy + PartialEq + core::fmt::Debug + Send + Sync;
    /// The zero element.
    const ZERO: Self;
    /// The weight-file storage tag of this element type.
    const STORAGE: Storage;
    /// The element as the f32 factor the kernel multiplies by (before the per-channel scale).
    fn widen(self) -> f32;
    /// Scales of an all-zero layer.
    fn unit_scales<const N: usize>() -> Self::Scales<N>;
    /// The row codes of an all-zero layer (no refinement, no shift).
    fn zero_row_codes() -> Self::RowCodes;
    /// Applies the per-output-channel scales to one accumulated output row.
    fn rescale<const N: usize>(row: &mut [f32; N], scales: &Self::Scales<N>);
    /// A temporal layer's parts as int8: `Some` for i8 storage, `None` for f32 (which the layer
    /// uses to pick its kernel at compile time).
    fn as_int8_temporal<'a>(
        weight: &'a [[Self; FRAMES_IN]; FRAMES_IN],
        scales: &'a Self::Scales<FRAMES_IN>,
        dc_fine: &'a Self::RowCodes,
        row_shift: &'a Self::RowCodes,
    ) -> Option<Int8Temporal<'a>>;
    /// Visits a temporal layer's DC-row refinement, then its row shifts (nothing for f32).
    ///
    /// # Errors
    /// The visitor's.
    fn visit_row_codes<V: TensorVisitor>(
        dc_fine: &mut Self::RowCodes,
        row_shift: &mut Self::RowCodes,
        visitor: &mut V,
    ) -> Result<(), V::Error>;
    /// Visits one matrix's elements, then its scales (see [`crate::format`]).
    ///
    /// # Errors
    /// The visitor's.
    fn visit<V: TensorVisitor, const OUT: usize>(
        elements: &mut [Self],
        scales: &mut Self::Scales<OUT>,
        visitor: &mut V,
    ) -> Result<(), V::Error>;
}

impl Element for f32 {
    type Scales<const N: usize> = ();
    type RowCodes = ();
    const ZERO: Self = 0.0;
    const STORAGE: Storage = Storage::F32;

    #[inline(always)]
    fn widen(self) -> f32 {
        self
    }

    fn unit_scales<const N: usize>() {}

    fn zero_row_codes() {}

    #[inline(always)]
    fn rescale<const N: usize>(_row: &mut [f32; N], _scales: &()) {}

    #[inline(always)]
    fn as_int8_temporal<'a>(
        _: &'a [[f32; FRAMES_IN]; FRAMES_IN],
        _: &'a (),
        _: &'a (),
        _: &'a (),
    ) -> Option<Int8Temporal<'a>> {
        None
    }

    fn visit_row_codes<V: TensorVisitor>(_: &mut (), _: &mut (), _: &mut V) -> Result<(), V::Error> {
        Ok(())
    }

    fn visit<V: TensorVisitor, const OUT: usize>(elements: &mut [f32], _: &mut (), v: &mut V) -> Result<(), V::Error> {
        v.f32s(elements)
    }
}

/// The parts of an int8 temporal layer `50 → 50`, borrowed.
#[derive(Clone, Copy, Debug)]
pub struct Int8Temporal<'a> {
    /// `[50][50]` quantized weights, input-major.
    pub weight: &'a [[i8; FRAMES_IN]; FRAMES_IN],
    /// `[50]` bf16 scales.
    pub scales: &'a [u16; FRAMES_IN],
    /// `[50]` refinement of row 0, in 1/256 steps.
    pub dc_fine: &'a [i8; FRAMES_IN],
    /// `[50]` row shifts: row `i`'s weights are `q[i][o] · s[o] · 2^-shift[i]` (`shift[0]` unused).
    pub row_shift: &'a [i8; FRAMES_IN],
}

/// The largest row shift (a gain of 4); a weight file with a larger one is refused. The integer
/// kernel relies on it: `q · 2^MAX_ROW_SHIFT` must stay an i16 (see `qmatmul`).
pub const MAX_ROW_SHIFT: i8 = 2;

/// The f32 whose upper 16 bits are `bits` (a bf16 value, exactly).
#[inline(always)]
pub fn bf16_to_f32(bits: u16) -> f32 {
    f32::from_bits(u32::from(bits) << 16)
}

impl Element for i8 {
    type Scales<const N: usize> = [u16; N];
    type RowCodes = [i8; FRAMES_IN];
    const ZERO: Self = 0;
    const STORAGE: Storage = Storage::Int8;

    #[inline(always)]
    fn widen(self) -> f32 {
        f32::from(self)
    }

    fn unit_scales<const N: usize>() -> [u16; N] {
        [0x3F80; N] // 1.0
    }

    fn zero_row_codes() -> [i8; FRAMES_IN] {
        [0; FRAMES_IN]
    }

    #[inline(always)]
    fn rescale<const N: usize>(row: &mut [f32; N], scales: &[u16; N]) {
        for (value, &scale) in row.iter_mut().zip(scales) {
            *value *= bf16_to_f32(scale);
        }
    }

    #[inline(always)]
    fn as_int8_temporal<'a>(
        weight: &'a [[i8; FRAMES_IN]; FRAMES_IN],
        scales: &'a [u16; FRAMES_IN],
        dc_fine: &'a [i8; FRAMES_IN],
        row_shift: &'a [i8; FRAMES_IN],
    ) -> Option<Int8Temporal<'a>> {
        Some(Int8Temporal { weight, scales, dc_fine, row_shift })
    }

    fn visit_row_codes<V: TensorVisitor>(
        dc_fine: &mut [i8; FRAMES_IN],
        row_shift: &mut [i8; FRAMES_IN],
        v: &mut V,
    ) -> Result<(), V::Error> {
        v.i8s(dc_fine)?;
        v.row_shifts(row_shift)
    }

    fn visit<V: TensorVisitor, const OUT: usize>(
        elements: &mut [i8],
        scales: &mut [u16; OUT],
        v: &mut V,
    ) -> Result<(), V::Error> {
        v.i8s(elements)?;
        v.bf16s(scales)
    }
}
