//! Stack painting at reset, for the peak stack: with `register.rs`, the firmware's only `unsafe`
//! code.
//!
//! [`paint`] fills the free RAM between the statics and the stack pointer with [`PAINT`]; the
//! stack grows down into it, and the lowest word it ever overwrote marks its peak. `e2e.sh` reads
//! it from a dump of the RAM (QEMU's `pmemsave`) after the streams: peak stack = `_stack_start`
//! − the address of the lowest word above `__sheap` that is not [`PAINT`].

use core::ptr;

/// What a free word of RAM is painted with.
pub const PAINT: u32 = 0x5AA5_C33C;
/// Bytes left unpainted below the stack pointer of [`paint`] itself.
const MARGIN: usize = 64;

unsafe extern "C" {
    /// End of `.bss` and `.uninit` (cortex-m-rt's linker script): nothing static lies above it.
    static __sheap: u32;
}

/// Paints the RAM between the end of the statics and [`MARGIN`] bytes below the stack pointer.
/// Called once, first thing in `main`.
#[inline(never)]
pub fn paint() {
    let top = (cortex_m::register::msp::read() as usize & !3).saturating_sub(MARGIN);
    let mut at = ptr::addr_of!(__sheap) as usize;
    while at < top {
        // SAFETY: `at` is a word-aligned address (`__sheap` is 4-aligned, `at` moves by 4) in
        // `[__sheap, stack pointer − MARGIN)`: RAM above every static and below this function's
        // frame, which no live value occupies. No interrupt is enabled, so nothing else uses the
        // stack meanwhile.
        unsafe { ptr::write_volatile(ptr::with_exposed_provenance_mut::<u32>(at), PAINT) };
        at += 4;
    }
}
