//! The system clock of the STM32F405 (RM0090 §7, RCC; §3.5, flash wait states): the 16 MHz
//! reset clock (HSI), or with the `pll` feature 168 MHz from a PLL on the HSE crystal. Registers
//! through `register.rs`.
//!
//! [`init`] never hangs: every wait for a ready flag is bounded, and if the crystal, the PLL, the
//! flash wait states or the clock switch do not come up it puts the chip back on the HSI and says
//! so. QEMU 10.0's `netduinoplus2` models only the RCC's peripheral clock-enable and reset
//! registers (writes to the others are logged as "The RCC peripheral only supports enable and
//! reset in QEMU"; HSERDY never sets) and the flash interface not at all, so there `init` waits
//! out [`HSE_TIMEOUT`] and runs on the HSI, as the firmware does without the feature. USART1's baud rate divider is computed from the
//! [`Clocks`] `init` returns, the clock actually running.

use crate::register::Register;

/// The crystal on the board's OSC_IN/OSC_OUT pins: 8 MHz on most STM32F405 boards (set it to
/// 25 MHz, 12 MHz, … for others; the PLL divider follows, see [`PLLCFGR`]).
pub const HSE_HZ: u32 = 8_000_000;

/// The internal RC oscillator the chip resets to (RM0090 §7.2.2), ±1 % at 25 °C.
const HSI_HZ: u32 = 16_000_000;
/// The system clock with the PLL: the STM32F405's maximum.
const PLL_SYSCLK_HZ: u32 = 168_000_000;

/// Polls of `RCC_CR.HSERDY` before giving up on the crystal: at least 4 CPU cycles each at
/// 16 MHz, ≥ 100 ms (ST's HAL waits 100 ms; a crystal starts in 1–10 ms).
pub const HSE_TIMEOUT: u32 = 400_000;
/// Polls of `RCC_CR.PLLRDY`, of `RCC_CFGR.SWS` and of `FLASH_ACR`: ≥ 25 ms (the PLL locks in
/// about 0.1 ms, a switch takes a few cycles).
const READY_TIMEOUT: u32 = 100_000;

// RCC_CR (RM0090 §7.3.1).
const CR_HSEON: u32 = 1 << 16;
const CR_HSERDY: u32 = 1 << 17;
const CR_PLLON: u32 = 1 << 24;
const CR_PLLRDY: u32 = 1 << 25;

/// `RCC_PLLCFGR` (RM0090 §7.3.2) for 168 MHz from [`HSE_HZ`]:
/// - PLLM [5:0] = HSE / 2 MHz (4 for 8 MHz): the VCO input at 2 MHz, ST's advice against
///   jitter; 1 MHz (M = HSE / 1 MHz, 25 for 25 MHz) when HSE is an odd number of MHz.
/// - PLLN [14:6] = 336 MHz / VCO input (168 at 2 MHz, 336 at 1 MHz): the VCO at 336 MHz.
/// - PLLP [17:16] = 0b00, ÷2: SYSCLK = 168 MHz.
/// - PLLSRC [22] = 1: HSE.
/// - PLLQ [27:24] = 7: 336 / 7 = 48 MHz for USB OTG FS and SDIO (unused here).
/// - bit 29 kept at its reset value 1 (reserved; the register resets to 0x2400_3010).
///
/// With the 8 MHz default: 0x2740_2A04 (checked below).
pub const PLLCFGR: u32 = {
    let vco_in = if HSE_HZ.is_multiple_of(2_000_000) { 2_000_000 } else { 1_000_000 };
    assert!(
        HSE_HZ.is_multiple_of(vco_in) && HSE_HZ >= 4_000_000 && HSE_HZ <= 26_000_000,
        "HSE must be 4..=26 whole MHz"
    );
    let m = HSE_HZ / vco_in;
    let n = 2 * PLL_SYSCLK_HZ / vco_in;
    assert!(m >= 2 && m <= 63 && n >= 50 && n <= 432);
    (1 << 29) | (7 << 24) | (1 << 22) | (n << 6) | m
};
const _: () = assert!(HSE_HZ != 8_000_000 || PLLCFGR == 0x2740_2a04);

// RCC_CFGR (RM0090 §7.3.3).
const CFGR_SW_MASK: u32 = 0b11;
const CFGR_SW_PLL: u32 = 0b10;
const CFGR_SWS_MASK: u32 = 0b11 << 2;
const CFGR_SWS_PLL: u32 = 0b10 << 2;
/// HPRE [7:4] = 0 (AHB = SYSCLK, 168 MHz), PPRE1 [12:10] = 0b101 (APB1 = ÷4, 42 MHz, its
/// maximum), PPRE2 [15:13] = 0b100 (APB2 = ÷2, 84 MHz, its maximum: USART1's clock).
const CFGR_PRESCALERS_MASK: u32 = 0xfcf0;
const CFGR_PRESCALERS_168: u32 = (0b100 << 13) | (0b101 << 10);

/// `FLASH_ACR` (RM0090 §3.9.1) for 168 MHz at 2.7–3.6 V: LATENCY [2:0] = 5 wait states, PRFTEN [8]
/// (prefetch), ICEN [9] and DCEN [10] (instruction and data caches). Set before SYSCLK rises.
const ACR_168: u32 = (1 << 10) | (1 << 9) | (1 << 8) | 5;
const ACR_LATENCY_MASK: u32 = 0b111;

/// The clock [`init`] left running.
#[derive(Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Source {
    /// The 16 MHz HSI: the reset clock (without the `pll` feature).
    Hsi,
    /// The HSI, because the PLL set-up failed at the step named.
    HsiFallback(Step),
    /// The PLL on the HSE crystal: 168 MHz.
    Pll,
}

/// Where the PLL set-up gave up.
#[derive(Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Step {
    /// `HSERDY` stayed 0: no crystal, or no RCC (QEMU).
    Hse,
    /// `PLLRDY` stayed 0.
    PllLock,
    /// `FLASH_ACR` did not read back 5 wait states.
    FlashLatency,
    /// `SWS` did not show the PLL.
    Switch,
}

/// The clocks running after [`init`]. Only the `defmt` log reads `sysclk_hz` and `source`.
#[derive(Clone, Copy)]
#[cfg_attr(not(feature = "defmt"), allow(dead_code))]
pub struct Clocks {
    /// SYSCLK = HCLK (the core), Hz.
    pub sysclk_hz: u32,
    /// APB2 (USART1), Hz.
    pub pclk2_hz: u32,
    /// How SYSCLK is made.
    pub source: Source,
}

/// The registers of the RCC and the flash interface this module sets.
const RCC_CR: Register = Register::at(0x4002_3800);
const RCC_PLLCFGR: Register = Register::at(0x4002_3804);
const RCC_CFGR: Register = Register::at(0x4002_3808);
const FLASH_ACR: Register = Register::at(0x4002_3c00);

/// Polls until `register & mask == want`, at most `polls` times. Not inlined: a cold path, which
/// LLVM would otherwise unroll at every call.
#[inline(never)]
fn wait(register: Register, mask: u32, want: u32, polls: u32) -> bool {
    (0..polls).any(|_| register.read() & mask == want)
}

/// The clocks for the firmware: with the `pll` feature [`pll`]'s 168 MHz (or its fall-back),
/// else the 16 MHz reset clock, untouched. Called once, before USART1 is set up.
pub fn init() -> Clocks {
    if cfg!(feature = "pll") { pll() } else { Clocks { sysclk_hz: HSI_HZ, pclk2_hz: HSI_HZ, source: Source::Hsi } }
}

/// Switches SYSCLK to 168 MHz from the PLL on the HSE crystal (APB2 84 MHz, APB1 42 MHz), or
/// leaves the chip on the 16 MHz HSI if a step fails. The voltage regulator's reset setting
/// (PWR_CR.VOS = 1, scale 1) allows 168 MHz on the STM32F405, so PWR is not touched.
fn pll() -> Clocks {
    let hsi = |step| {
        fall_back();
        Clocks { sysclk_hz: HSI_HZ, pclk2_hz: HSI_HZ, source: Source::HsiFallback(step) }
    };
    RCC_CR.modify(0, CR_HSEON);
    if !wait(RCC_CR, CR_HSERDY, CR_HSERDY, HSE_TIMEOUT) {
        return hsi(Step::Hse);
    }
    // The PLL must be off while PLLCFGR changes.
    RCC_CR.modify(CR_PLLON, 0);
    RCC_PLLCFGR.write(PLLCFGR);
    RCC_CR.modify(0, CR_PLLON);
    if !wait(RCC_CR, CR_PLLRDY, CR_PLLRDY, READY_TIMEOUT) {
        return hsi(Step::PllLock);
    }
    // Wait states before the faster clock (RM0090 §3.5.1: check that LATENCY took by reading it).
    FLASH_ACR.write(ACR_168);
    if !wait(FLASH_ACR, ACR_LATENCY_MASK, ACR_168 & ACR_LATENCY_MASK, READY_TIMEOUT) {
        return hsi(Step::FlashLatency);
    }
    RCC_CFGR.modify(CFGR_PRESCALERS_MASK, CFGR_PRESCALERS_168);
    RCC_CFGR.modify(CFGR_SW_MASK, CFGR_SW_PLL);
    if !wait(RCC_CFGR, CFGR_SWS_MASK, CFGR_SWS_PLL, READY_TIMEOUT) {
        return hsi(Step::Switch);
    }
    Clocks { sysclk_hz: PLL_SYSCLK_HZ, pclk2_hz: PLL_SYSCLK_HZ / 2, source: Source::Pll }
}

/// Back to the reset configuration: SYSCLK on the HSI (it stays on from reset), undivided
/// buses, then PLL and HSE off and the flash at 0 wait states with the accelerators of reset
/// (none; 16 MHz needs no wait state). Should SWS never show the HSI, the PLL stays on (the
/// RCC keeps a PLL that is the system clock running) and the wait states stay.
fn fall_back() {
    RCC_CFGR.modify(CFGR_SW_MASK | CFGR_PRESCALERS_MASK, 0);
    // Until SWS shows the HSI (0b00) the flash must keep its wait states; bounded like the rest.
    let on_hsi = wait(RCC_CFGR, CFGR_SWS_MASK, 0, READY_TIMEOUT);
    if on_hsi {
        RCC_CR.modify(CR_PLLON | CR_HSEON, 0);
        FLASH_ACR.write(0);
    }
}
