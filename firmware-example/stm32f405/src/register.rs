//! One 32-bit memory-mapped peripheral register of the STM32F405, read and written volatile:
//! with `stack.rs`, the firmware's only `unsafe` code, used by `clock.rs` (RCC, flash interface)
//! and `usart.rs` (RCC clock enables, GPIOA, USART1).

use core::ptr;

/// A register. Only the `const`s of `clock.rs` and `usart.rs` build one, each the address of a
/// word-aligned register of RM0090's memory map (§2.3).
#[derive(Clone, Copy)]
pub struct Register(usize);

impl Register {
    /// The register at `address` (a word-aligned peripheral register of RM0090 §2.3).
    pub const fn at(address: usize) -> Self {
        Self(address)
    }

    /// The register's value.
    pub fn read(self) -> u32 {
        // SAFETY: `self.0` is the address of a word-aligned peripheral register (see `at`),
        // readable at any time; reading it has no effect on memory Rust knows about (reading
        // `USART1_DR` clears `RXNE`, which only the `Usart1` owning it relies on).
        unsafe { ptr::read_volatile(ptr::with_exposed_provenance::<u32>(self.0)) }
    }

    /// Sets the register to `value`.
    pub fn write(self, value: u32) {
        // SAFETY: as in `read`. Writing these registers changes no memory Rust knows about; what
        // they change (clocks, wait states, pins, the USART) is sequenced by `clock::init` and
        // `Usart1::take` as RM0090 §7.2, §3.5.1 and §30 require, with no interrupt enabled.
        unsafe { ptr::write_volatile(ptr::with_exposed_provenance_mut::<u32>(self.0), value) }
    }

    /// Clears the bits of `clear`, then sets those of `set`.
    pub fn modify(self, clear: u32, set: u32) {
        self.write((self.read() & !clear) | set);
    }
}
