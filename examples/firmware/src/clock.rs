//! An instruction counter for QEMU: run with `-icount shift=0` and the emulated clock
//! advances exactly 1 ns per executed instruction, so SysTick (on the processor clock)
//! counts instructions in units of `ns per tick`. The firmware calibrates the unit on a loop
//! of known length ([`calibrate`]) instead of assuming the board's clock. Without `-icount`
//! the figures follow the host's wall clock and mean nothing.
//!
//! SysTick is 24 bits: its wraps are counted in the SysTick exception, and a reading that
//! races a wrap is retried.

use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;
use cortex_m_rt::exception;

const RELOAD: u32 = 0x00FF_FFFF;
static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    // Only this handler writes WRAPS; load + store is enough (thumbv6m has no atomic RMW).
    WRAPS.store(
        WRAPS.load(Ordering::Relaxed).wrapping_add(1),
        Ordering::Relaxed,
    );
}

/// Starts SysTick free-running on the processor clock with its wrap interrupt.
pub fn start(mut syst: SYST) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
    // The counter reads 0 until its first reload; wait for it so that ticks() never goes back.
    while SYST::get_current() == 0 {}
}

/// Ticks since [`start`].
pub fn ticks() -> u64 {
    loop {
        let before = WRAPS.load(Ordering::Relaxed);
        let current = SYST::get_current();
        if WRAPS.load(Ordering::Relaxed) == before {
            return u64::from(before) * u64::from(RELOAD + 1) + u64::from(RELOAD - current);
        }
    }
}

/// Instructions of the calibration loop.
pub const CALIBRATION_INSTRUCTIONS: u32 = 2 * CALIBRATION_ITERATIONS;
const CALIBRATION_ITERATIONS: u32 = 1_000_000;

/// Ticks for a loop of exactly [`CALIBRATION_INSTRUCTIONS`] instructions (`subs` + `bne`
/// per iteration).
pub fn calibrate() -> u64 {
    let start = ticks();
    // SAFETY: a register-only countdown loop; no memory, no stack.
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {n}, #1",
            "bne 2b",
            n = inout(reg) CALIBRATION_ITERATIONS => _,
            options(nomem, nostack),
        );
    }
    ticks().saturating_sub(start)
}
