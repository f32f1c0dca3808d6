//! Weight element storage: `f32`, or `i8` with one bf16 scale per output channel.
//!
//! Every layer is generic over [`Element`], so there is one forward pass for both storages.
//! A matrix product accumulates `input · widen(weight)` in f32 and then calls [`Element::rescale`]
//! once per output row: for `f32` that is a no-op (the f32 path computes exactly what an
//! unquantized kernel computes), for `i8` it multiplies each output channel by its scale.
//!
//! Scales are stored as bf16 (the upper 16 bits of an f32): the quantizer picks a scale that is
//! exactly representable, so nothing is lost, and the 2-byte scales keep the int8 predictor's
//! tables under 140 KB.

use crate::format::{FormatError, Storage, TensorVisitor};

/// How a weight element is stored and turned back into an `f32` factor.
pub trait Element: Copy + PartialEq + core::fmt::Debug + Send + Sync + 'static {
    /// Per-output-channel scales of a layer with `N` outputs: `()` for f32, bf16 bits for i8.
    type Scales<const N: usize>: Copy + PartialEq + core::fmt::Debug + Send + Sync;
    /// The zero element.
    const ZERO: Self;
    /// The weight-file storage tag of this element type.
    const STORAGE: Storage;
    /// The element as the f32 factor the kernel multiplies by (before the per-channel scale).
    fn widen(self) -> f32;
    /// Scales of an all-zero layer.
    fn unit_scales<const N: usize>() -> Self::Scales<N>;
    /// Applies the per-output-channel scales to one accumulated output row.
    fn rescale<const N: usize>(row: &mut [f32; N], scales: &Self::Scales<N>);
    /// Visits one matrix's elements, then its scales (see [`crate::format`]).
    ///
    /// # Errors
    /// The visitor's.
    fn visit<V: TensorVisitor, const N: usize>(
        elements: &mut [Self],
        scales: &mut Self::Scales<N>,
        visitor: &mut V,
    ) -> Result<(), FormatError>;
}

impl Element for f32 {
    type Scales<const N: usize> = ();
    const ZERO: Self = 0.0;
    const STORAGE: Storage = Storage::F32;

    #[inline(always)]
    fn widen(self) -> f32 {
        self
    }

    fn unit_scales<const N: usize>() {}

    #[inline(always)]
    fn rescale<const N: usize>(_row: &mut [f32; N], _scales: &()) {}

    fn visit<V: TensorVisitor, const N: usize>(elements: &mut [f32], _: &mut (), v: &mut V) -> Result<(), FormatError> {
        v.f32s(elements)
    }
}

/// The f32 whose upper 16 bits are `bits` (a bf16 value, exactly).
#[inline(always)]
pub fn bf16_to_f32(bits: u16) -> f32 {
    f32::from_bits(u32::from(bits) << 16)
}

impl Element for i8 {
    type Scales<const N: usize> = [u16; N];
    const ZERO: Self = 0;
    const STORAGE: Storage = Storage::Int8;

    #[inline(always)]
    fn widen(self) -> f32 {
        f32::from(self)
    }

    fn unit_scales<const N: usize>() -> [u16; N] {
        [0x3F80; N] // 1.0
    }

    #[inline(always)]
    fn rescale<const N: usize>(row: &mut [f32; N], scales: &[u16; N]) {
        for (value, &scale) in row.iter_mut().zip(scales) {
            *value *= bf16_to_f32(scale);
        }
    }

    fn visit<V: TensorVisitor, const N: usize>(
        elements: &mut [i8],
        scales: &mut [u16; N],
        v: &mut V,
    ) -> Result<(), FormatError> {
        v.i8s(elements)?;
        v.bf16s(scales)
    }
}
