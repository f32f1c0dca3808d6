//! Instruction-count markers and stack painting: the firmware's only `unsafe` code.

use core::hint::black_box;
use core::ptr;

/// Start marker for `count-insns.sh`: the instructions executed between a call of this and of
/// [`bench_stop`] are counted. The bodies differ so that LTO cannot merge the two.
#[unsafe(no_mangle)]
#[unsafe(naked)]
pub extern "C" fn bench_start() {
    core::arch::naked_asm!("bx lr")
}

/// Stop marker for `count-insns.sh`.
#[unsafe(no_mangle)]
#[unsafe(naked)]
pub extern "C" fn bench_stop() {
    core::arch::naked_asm!("nop", "bx lr")
}

/// Runs `work` between the two markers (once per call: `count-insns.sh` prints one count per pair).
pub fn counted<R>(work: impl FnOnce() -> R) -> R {
    bench_start();
    let result = black_box(work());
    bench_stop();
    result
}

/// What a stack word below the stack pointer is painted with.
const PAINT: u32 = 0x5AA5_C33C;
/// Bytes painted below the stack pointer: far more than a forward pass needs.
const PAINTED: usize = 64 * 1024;

unsafe extern "C" {
    /// End of `.bss` and `.uninit` (cortex-m-rt's linker script): nothing static lies above it.
    static __sheap: u32;
}

/// Runs `work` and returns its result and the peak stack it used, bytes: the span below the
/// current stack pointer that it overwrote. `None` if it overwrote all of the painted region.
#[inline(never)]
pub fn peak_stack<R>(work: impl FnOnce() -> R) -> (R, Option<usize>) {
    let top = (cortex_m::register::msp::read() as usize) & !3;
    let bottom = top.saturating_sub(PAINTED).max(ptr::addr_of!(__sheap) as usize);
    let words = (top - bottom) / 4;
    let region = bottom as *mut u32;
    for i in 0..words {
        // SAFETY: `[bottom, top)` lies below the stack pointer and above every static
        // (`__sheap`): memory that no live value occupies. No interrupt is enabled, so nothing
        // else uses the stack meanwhile.
        unsafe { ptr::write_volatile(region.add(i), PAINT) };
    }
    let result = opaque(work);
    // SAFETY: as above; `work` has returned, so the region is unused again.
    let untouched = (0..words).take_while(|&i| unsafe { ptr::read_volatile(region.add(i)) } == PAINT).count();
    let used = (words - untouched) * 4;
    (result, (untouched > 0).then_some(used))
}

/// Calls `work` in a frame of its own below the painted top (were `work` inlined into
/// [`peak_stack`], its locals would sit in `peak_stack`'s frame, above the paint).
#[inline(never)]
fn opaque<R>(work: impl FnOnce() -> R) -> R {
    work()
}
