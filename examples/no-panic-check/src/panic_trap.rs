//! The panic handler of the no-panic proof: it calls a function that is declared but defined
//! nowhere, so any binary in which a panic path survives optimisation fails to link, and the
//! linker names the function that still references the panic machinery.

use core::panic::PanicInfo;

extern "C" {
    /// Defined nowhere, on purpose: a live reference to it makes the link fail.
    fn navsynth_no_panic_check_failed_a_panic_path_survived() -> !;
}

/// Any surviving panic path leads here, and so to an undefined symbol at link time.
#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    // SAFETY: never runs: a binary only links when this function is unreachable.
    unsafe { navsynth_no_panic_check_failed_a_panic_path_survived() }
}
