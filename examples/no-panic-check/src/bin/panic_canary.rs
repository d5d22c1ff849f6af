//! Control for the no-panic proof: a binary with the same panic trap and one panic path the
//! optimiser cannot remove (an index read from a volatile static into a 4-element array).
//! It must FAIL to link, naming `navsynth_no_panic_check_failed_a_panic_path_survived`;
//! if it ever links, the trap proves nothing. Built only with `--features canary`.
#![no_std]
#![no_main]

use core::hint::black_box;
use core::ptr::read_volatile;

use cortex_m_rt::entry;

/// The panic handler under test.
#[path = "../panic_trap.rs"]
mod panic_trap;

/// An index the optimiser cannot know (it is 7: out of range at run time too).
static INDEX: usize = 7;

#[entry]
fn main() -> ! {
    let table = black_box([1.0_f32, 2.0, 3.0, 4.0]);
    // SAFETY: a reference to a static is valid, aligned and initialised.
    let i = unsafe { read_volatile(&INDEX) };
    // Indexing with an unknown index keeps a bounds check, and so a panic path.
    black_box(table[i]);
    loop {
        black_box(());
    }
}
