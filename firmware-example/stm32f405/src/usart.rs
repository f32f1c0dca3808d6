//! A polled driver for USART1 of the STM32F405 (RM0090 §30), by volatile register access
//! (`register.rs`).
//!
//! USART1 is what QEMU's netduinoplus2 connects to its first `-serial` (its SoC maps
//! `serial_hd(0)` to the USART at 0x4001_1000). QEMU's model has no baud rate and applies flow
//! control: it hands over the next received byte only after the previous one was read, so a
//! polling loop that is busy with a prediction loses nothing there. On a real STM32F405 bytes
//! arriving during a prediction overrun the one-byte data register (see the crate docs).

use core::sync::atomic::{AtomicBool, Ordering};

use crate::register::Register;

/// `USART_SR.RXNE`: a received byte is waiting in `DR`.
const SR_RXNE: u32 = 1 << 5;
/// `USART_SR.TXE`: `DR` can take the next byte to send.
const SR_TXE: u32 = 1 << 7;
/// `USART_CR1`: `UE` (enable), `TE` (transmitter), `RE` (receiver); 8N1 with the rest 0.
const CR1_UE_TE_RE: u32 = (1 << 13) | (1 << 3) | (1 << 2);
/// `RCC_AHB1ENR.GPIOAEN` and `RCC_APB2ENR.USART1EN`.
const GPIOAEN: u32 = 1 << 0;
const USART1EN: u32 = 1 << 4;
/// PA9 (TX) and PA10 (RX): alternate-function mode (`MODER` 0b10) and function 7 (USART1).
const MODER_MASK: u32 = 0b1111 << 18;
const MODER_AF: u32 = 0b1010 << 18;
const AFRH_MASK: u32 = 0xff << 4;
const AFRH_AF7: u32 = 0x77 << 4;

/// The registers this driver sets.
const RCC_AHB1ENR: Register = Register::at(0x4002_3830);
const RCC_APB2ENR: Register = Register::at(0x4002_3844);
const GPIOA_MODER: Register = Register::at(0x4002_0000);
const GPIOA_AFRH: Register = Register::at(0x4002_0024);
const USART1_SR: Register = Register::at(0x4001_1000);
const USART1_DR: Register = Register::at(0x4001_1004);
const USART1_BRR: Register = Register::at(0x4001_1008);
const USART1_CR1: Register = Register::at(0x4001_100c);

/// Whether [`Usart1::take`] has handed out the driver.
static TAKEN: AtomicBool = AtomicBool::new(false);

/// USART1 on PA9 (TX) / PA10 (RX), 8N1, owned: at most one exists.
pub struct Usart1 {
    _owned: (),
}

impl Usart1 {
    /// Clocks GPIOA and USART1, routes PA9/PA10 to USART1 and enables it at `baud` from a
    /// `pclk2_hz` peripheral clock (the reset clock is the 16 MHz HSI). `None` after the first
    /// call.
    pub fn take(pclk2_hz: u32, baud: u32) -> Option<Self> {
        if TAKEN.swap(true, Ordering::AcqRel) {
            return None;
        }
        RCC_AHB1ENR.modify(0, GPIOAEN);
        RCC_APB2ENR.modify(0, USART1EN);
        GPIOA_MODER.modify(MODER_MASK, MODER_AF);
        GPIOA_AFRH.modify(AFRH_MASK, AFRH_AF7);
        // 16× oversampling: BRR holds pclk / baud in 1/16ths of the divider, i.e. pclk / baud.
        USART1_BRR.write((pclk2_hz + baud / 2) / baud.max(1));
        USART1_CR1.write(CR1_UE_TE_RE);
        Some(Self { _owned: () })
    }

    /// Waits for the next received byte.
    pub fn read_byte(&mut self) -> u8 {
        while USART1_SR.read() & SR_RXNE == 0 {}
        // Reading SR then DR also clears an overrun flag (ORE) on the real chip.
        (USART1_DR.read() & 0xff) as u8
    }

    /// Sends `bytes`, waiting for the data register to empty before each.
    pub fn write_all(&mut self, bytes: &[u8]) {
        for &byte in bytes {
            while USART1_SR.read() & SR_TXE == 0 {}
            USART1_DR.write(u32::from(byte));
        }
    }
}

/// Text goes out as it is written (a reply line, piece by piece); never fails.
impl core::fmt::Write for Usart1 {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        self.write_all(s.as_bytes());
        Ok(())
    }
}
