//! IntentMotion on an STM32F405 (QEMU `netduinoplus2`): the UART line protocol of
//! `intentmotion::protocol` over USART1.
//!
//! The main loop polls USART1 for bytes, splits them into lines with a [`LineBuffer`], answers
//! each line with a [`Session`] (the pipeline, frames, classification, reset) and writes the
//! reply line back. Nothing else runs and nothing is printed besides the replies: no
//! semihosting (which would stop a board without a debugger). Tested under QEMU only.
//!
//! The weight tables are the `intentmotion` crate's (int8 by default here, see
//! `.cargo/config.toml`); the [`Session`] (35.7 KB), the line buffer (1 KB) and a buffer for the
//! short replies ([`SHORT_REPLY_CAPACITY`]) are `static`s in `.bss`, so the stack only holds what
//! one command needs. A prediction reply is not buffered: [`write_reply_to`] formats it number by
//! number straight into USART1 (the same bytes as a buffered [`write_reply`](intentmotion::protocol::write_reply),
//! without its 11.5 KB buffer). At reset the free RAM is painted ([`stack::paint`]), so that
//! `e2e.sh` can read the peak stack from a RAM dump.
//!
//! Real hardware (untested, no chip here): by default the firmware runs from the 16 MHz reset
//! clock, so a 25-frame pipeline command (13.1 M estimated cycles, see the README) takes about
//! 0.8 s; with the `pll` feature from 168 MHz ([`clock`]), about a tenth of that (more than
//! 13.1 M / 168 MHz = 78 ms: the flash has 5 wait states there, behind its prefetch and
//! caches). Bytes that arrive while it runs overrun the one-byte receive register: a robot
//! computer waits for each reply before it sends the next line (as `intentmotion stream` does).
//! QEMU's USART applies flow control instead and has no baud rate. With the `defmt` feature the
//! firmware logs its boot (clocks, baud, tables), every rejected line and every verdict through
//! defmt over RTT, for a debug probe (`probe-rs run`) to read; USART1 carries the same bytes as
//! without it.
#![no_std]
#![no_main]

mod clock;
mod register;
mod stack;
mod usart;

#[cfg(feature = "defmt")]
use defmt_rtt as _;

use core::mem::MaybeUninit;

use cortex_m_rt::entry;
use intentmotion::protocol::{
    LINE_CAPACITY, LineBuffer, ProtocolError, Response, SHORT_REPLY_CAPACITY, Session, checksum, write_reply_to,
};
use intentmotion::stream::StreamConfig;
use intentmotion::{CLASSIFIER, PREDICTOR, Storage};

use usart::Usart1;

/// The line rate: 16 MHz / 17 gives 941,176 Bd on a real chip (2.1 % fast), the `pll` feature's
/// 84 MHz / 91 gives 923,077 Bd (0.16 % fast); QEMU ignores it.
const BAUD: u32 = 921_600;

type BoardSession = Session<'static, Storage, Storage>;

#[entry]
fn main() -> ! {
    // cortex-m-rt turns these into `&'static mut` references: in .bss, not on the stack.
    static mut SESSION: MaybeUninit<BoardSession> = MaybeUninit::uninit();
    static mut LINES: LineBuffer<LINE_CAPACITY> = LineBuffer::new();
    static mut SHORT_REPLY: [u8; SHORT_REPLY_CAPACITY] = [0; SHORT_REPLY_CAPACITY];

    stack::paint();
    let session = SESSION.write(Session::new(&PREDICTOR, &CLASSIFIER, StreamConfig::DEFAULT));
    let clocks = clock::init();
    let Some(mut serial) = Usart1::take(clocks.pclk2_hz, BAUD) else {
        // Unreachable: this is the only call.
        cortex_m::peripheral::SCB::sys_reset()
    };
    log_boot(&clocks);
    loop {
        let byte = serial.read_byte();
        let Some(line) = LINES.push(byte) else { continue };
        // A checksummed line gets a checksummed reply (`protocol::checksum`).
        let sealed = line.as_ref().is_ok_and(|line| checksum::present(line));
        let result = line.and_then(|line| session.handle(line));
        // Writing to USART1 cannot fail, and every reply but a prediction fits SHORT_REPLY_CAPACITY
        // bytes; were one too long, the line would get no reply.
        let _ = if sealed {
            write_reply_to(&result, SHORT_REPLY, &mut checksum::Sealed::new(&mut serial))
        } else {
            write_reply_to(&result, SHORT_REPLY, &mut serial)
        };
        log_result(&result);
    }
}

/// With the `defmt` feature: the clocks, the line rate and the weight tables, once at boot.
fn log_boot(clocks: &clock::Clocks) {
    #[cfg(feature = "defmt")]
    defmt::info!(
        "boot: SYSCLK {=u32} Hz ({}), APB2 {=u32} Hz, USART1 {=u32} Bd; tables: predictor {=usize} B (CRC-32 {=u32:#010x}), classifier {=usize} B (CRC-32 {=u32:#010x})",
        clocks.sysclk_hz,
        clocks.source,
        clocks.pclk2_hz,
        BAUD,
        core::mem::size_of_val(&PREDICTOR),
        intentmotion::PREDICTOR_CRC32,
        core::mem::size_of_val(&CLASSIFIER),
        intentmotion::CLASSIFIER_CRC32,
    );
    #[cfg(not(feature = "defmt"))]
    let _ = clocks;
}

/// With the `defmt` feature, after the reply went out: a rejected line's error code (a warning)
/// and the intention of a prediction or a classification. Accepted frames are not logged.
fn log_result(result: &Result<Response<'_>, ProtocolError>) {
    #[cfg(feature = "defmt")]
    match result {
        Err(error) => defmt::warn!("line rejected: {}", error),
        Ok(Response::Prediction { frames, intention, .. }) => {
            defmt::info!("prediction: {=usize} frames, intention {}", frames.len(), intention)
        }
        Ok(Response::Classification(class)) => defmt::info!("classification: {}", class.intention),
        Ok(Response::Reset) => defmt::info!("reset"),
        Ok(_) => {}
    }
    #[cfg(not(feature = "defmt"))]
    let _ = result;
}

/// `core` and the protocol do not panic (their lints deny it); should anything else, the chip
/// resets and the host sees a link that lost its replies and frames.
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    cortex_m::peripheral::SCB::sys_reset()
}
