//! x86-64 hosts: code compiled for AVX-512F, run only where the CPU executes it.
//!
//! A host build targets AVX2 (`x86-64-v3`) so that one binary runs on every x86-64 PC of the
//! last decade; [`with_avx512f`] lets a kernel take AVX-512's 32 vector registers (a wider
//! register tile) on a CPU that has them, chosen at run time. Whatever the compiler inlines into
//! the closure is compiled for AVX-512F; the results are the same bits either way (the kernels
//! sum in one fixed order, and Rust never fuses a multiply and an add).

/// Whether this CPU executes AVX-512F instructions (CPUID, read once and cached by `std`);
/// `false` without the `std` feature, where nothing can run them.
#[must_use]
pub fn has_avx512f() -> bool {
    #[cfg(feature = "std")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(feature = "std"))]
    {
        false
    }
}

/// `f()` run inside a function compiled for AVX-512F if this CPU executes it ([`has_avx512f`]),
/// so that the code the compiler inlines into it (an `#[inline(always)]` kernel) may use
/// AVX-512; `None`, and `f` not run, otherwise.
#[inline]
pub fn with_avx512f<R>(f: impl FnOnce() -> R) -> Option<R> {
    #[target_feature(enable = "avx512f")]
    fn compiled_for_avx512f<R>(f: impl FnOnce() -> R) -> R {
        f()
    }
    if !has_avx512f() {
        return None;
    }
    // SAFETY: a function compiled for a target feature may be called exactly when the CPU
    // executes that feature's instructions; `has_avx512f` has just read that it does (CPUID).
    Some(unsafe { compiled_for_avx512f(f) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_the_closure_exactly_where_the_cpu_has_avx512f() {
        let mut ran = false;
        let got = with_avx512f(|| {
            ran = true;
            41 + 1
        });
        assert_eq!(got.is_some(), has_avx512f());
        assert_eq!(ran, has_avx512f());
        assert!(got.is_none_or(|v| v == 42));
    }
}
