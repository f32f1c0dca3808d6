//! The Cortex-M4 DSP and FPU instructions that IntentMotion's kernels need, as safe functions.
//!
//! Stable Rust has no intrinsics for the Armv7E-M DSP extension (`core::arch::arm::__smlad` is
//! unstable), and LLVM does not form `smlad` from plain Rust inside a register tile (it emits
//! `smlabb` + `smlatt`: two cycles where one does). This crate is the workspace's only `unsafe`
//! code: each function wraps exactly one instruction in one `asm!` block, with its `// SAFETY:`
//! reason, and `intentmotion-core` keeps `#![forbid(unsafe_code)]` and calls these functions.
//!
//! | function | instruction | cycles (Cortex-M4) | used by |
//! |---|---|---|---|
//! | [`smlad`] | `SMLAD`: two signed 16 × 16 multiplies, both added to a 32-bit accumulator | 1 | the int8 temporal layer (`core/src/qmatmul.rs`) |
//! | [`vsqrt`] | `VSQRT.F32`: the correctly rounded IEEE 754 square root | 14 | the LayerNorm (`core/src/norm.rs`) |
//!
//! | [`x86::with_avx512f`] | runs a closure inside a function compiled for AVX-512F, where CPUID says the CPU has it | | the host matrix kernel's 9-row tile (`core/src/linear.rs`) |
//!
//! On every other target (the host, a Cortex-M3, a test run) each function is a portable one
//! with the same result for every input; the [`portable`] module holds them so that a firmware
//! can check the instruction against them on its own core (`firmware-example` does).
//!
//! `cfg(intentmotion_dsp)` (set by `build.rs` for `thumbv7em-*` and `thumbv8m.main-*`) selects
//! the instructions; `cfg(intentmotion_fpu)` (those targets' `eabihf` variants) selects `vsqrt`.
//!
//! ```
//! // lo × lo + hi × hi + acc, the halves read as signed 16-bit numbers
//! let x = (3u32 << 16) | 0xFFFE; // hi 3, lo −2
//! let y = (5u32 << 16) | 7; //      hi 5, lo 7
//! assert_eq!(intentmotion_dsp::smlad(x, y, 100), 100 + (-2 * 7) + 3 * 5);
//! assert_eq!(intentmotion_dsp::vsqrt(2.25), 1.5);
//! ```
#![cfg_attr(not(test), no_std)]
#![deny(clippy::arithmetic_side_effects, clippy::panic, clippy::indexing_slicing)]

#[cfg(feature = "std")]
extern crate std;

#[cfg(target_arch = "x86_64")]
pub mod x86;

/// `acc + lo(x) · lo(y) + hi(x) · hi(y)`, the halves of `x` and `y` read as `i16`, the sum
/// wrapping modulo 2^32 (`SMLAD` on Armv7E-M, one cycle on the Cortex-M4).
#[inline(always)]
pub fn smlad(x: u32, y: u32, acc: i32) -> i32 {
    #[cfg(intentmotion_dsp)]
    {
        let out: i32;
        // SAFETY: `smlad` reads three core registers and writes one. It reads and writes no
        // memory and no stack (`nomem, nostack`), and its result depends on its inputs alone
        // (`pure`). It may set the APSR's sticky Q flag on an overflowing sum, so the block does
        // not claim `preserves_flags`; no Rust code reads Q.
        unsafe {
            core::arch::asm!(
                "smlad {out}, {x}, {y}, {acc}",
                out = lateout(reg) out,
                x = in(reg) x,
                y = in(reg) y,
                acc = in(reg) acc,
                options(pure, nomem, nostack),
            );
        }
        out
    }
    #[cfg(not(intentmotion_dsp))]
    {
        portable::smlad(x, y, acc)
    }
}

/// `√x`, correctly rounded as IEEE 754 `squareRoot` (`VSQRT.F32` on a Cortex-M4F, 14 cycles):
/// bit for bit `f32::sqrt` for every input, NaN included.
#[inline(always)]
pub fn vsqrt(x: f32) -> f32 {
    #[cfg(intentmotion_fpu)]
    {
        let (out, saved): (u32, u32);
        // SAFETY: the block moves `x` into `s15`, takes its root there with `vsqrt.f32` and
        // moves the result out, saving `s15` in a core register first and restoring it last
        // (stable Rust cannot name `s15` as an operand: the `sreg` class needs the double-
        // precision `vfp2` feature, which the Cortex-M4F lacks), so every register but the
        // declared outputs leaves the block as it entered. No memory, no stack, a result that
        // depends on `x` alone. `vsqrt` may set the FPSCR's cumulative exception flags (invalid
        // operation for x < 0, inexact), which no Rust code reads, so the block does not claim
        // `preserves_flags`. The rounding mode is the FPSCR's, round to nearest from reset,
        // which all Rust code assumes.
        unsafe {
            core::arch::asm!(
                "vmov {saved}, s15",
                "vmov s15, {x}",
                "vsqrt.f32 s15, s15",
                "vmov {out}, s15",
                "vmov s15, {saved}",
                x = in(reg) x.to_bits(),
                out = lateout(reg) out,
                saved = out(reg) saved,
                options(pure, nomem, nostack),
            );
        }
        let _ = saved;
        f32::from_bits(out)
    }
    #[cfg(not(intentmotion_fpu))]
    {
        portable::vsqrt(x)
    }
}

/// The portable twins: what each instruction computes, in plain Rust, on every target.
pub mod portable {
    /// [`smlad`](crate::smlad) in plain Rust: two `i16 × i16` products (each fits an `i32`)
    /// added to `acc` with wrap-around, as the instruction adds them.
    #[inline(always)]
    pub fn smlad(x: u32, y: u32, acc: i32) -> i32 {
        let lo = i32::from(x as i16).wrapping_mul(i32::from(y as i16));
        let hi = i32::from((x >> 16) as i16).wrapping_mul(i32::from((y >> 16) as i16));
        acc.wrapping_add(lo).wrapping_add(hi)
    }

    /// [`vsqrt`](crate::vsqrt) in plain Rust: `libm::sqrtf`, IEEE's correctly rounded root.
    #[inline(always)]
    pub fn vsqrt(x: f32) -> f32 {
        libm::sqrtf(x)
    }
}

/// Inputs that exercise every corner of the instructions: the extremes of each half, signs,
/// overflowing sums, zeros, subnormals, infinities and NaN. A firmware runs the instructions on
/// them and compares with [`portable`]; the host tests do the same with whatever `smlad` and
/// `vsqrt` are there.
pub mod corners {
    /// `(x, y, acc)` for [`smlad`](crate::smlad).
    pub const SMLAD: [(u32, u32, i32); 12] = [
        (0, 0, 0),
        (0x0001_0001, 0x0001_0001, 0),
        (0x7FFF_7FFF, 0x7FFF_7FFF, 0),
        (0x8000_8000, 0x8000_8000, 0),
        (0x8000_8000, 0x8000_8000, i32::MAX),
        (0x8000_7FFF, 0x7FFF_8000, i32::MIN),
        (0xFFFF_FFFF, 0x0001_0001, 5),
        (0x1234_ABCD, 0xFEDC_5678, -77_777),
        (0x7FFF_8000, 0x7FFF_8000, i32::MAX),
        (0x0003_FFFE, 0x0005_0007, 100),
        (0x0000_FFFF, 0xFFFF_0000, 1),
        (0x01FC_FE04, 0x7FFF_8001, 1 << 29),
    ];

    /// Inputs of [`vsqrt`](crate::vsqrt).
    pub const VSQRT: [f32; 14] = [
        0.0,
        -0.0,
        1.0,
        2.0,
        2.25,
        1e-5,
        1.0e-40,
        f32::MIN_POSITIVE,
        f32::MAX,
        f32::INFINITY,
        -1.0,
        f32::NAN,
        0.499_999_97,
        12_345.678,
    ];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smlad_matches_the_portable_twin_and_the_arithmetic() {
        for (x, y, acc) in corners::SMLAD {
            let want = i64::from(acc)
                + i64::from(x as i16) * i64::from(y as i16)
                + i64::from((x >> 16) as i16) * i64::from((y >> 16) as i16);
            assert_eq!(i64::from(smlad(x, y, acc)), (want as i32).into(), "{x:#x} {y:#x} {acc}");
            assert_eq!(smlad(x, y, acc), portable::smlad(x, y, acc));
        }
    }

    #[test]
    fn vsqrt_is_the_correctly_rounded_root() {
        for x in corners::VSQRT {
            let (got, want) = (vsqrt(x), (x as f64).sqrt() as f32);
            assert!(got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()), "{x}: {got} vs {want}");
            assert_eq!(portable::vsqrt(x).to_bits(), got.to_bits());
        }
    }
}
