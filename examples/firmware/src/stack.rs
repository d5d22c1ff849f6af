//! Stack peak by painting: the free RAM between the end of the static data and the stack
//! pointer is filled with a pattern at start; after the run the lowest overwritten word
//! marks the deepest the stack reached.

const PAINT: u32 = 0xC0DE_F00D;
/// Bytes left unpainted below the current stack pointer (this function's own frame).
const MARGIN: usize = 256;

extern "C" {
    /// End of .bss / .uninit (cortex-m-rt's link.x).
    static __sheap: u32;
    /// Initial stack pointer: the top of RAM (cortex-m-rt's link.x).
    static _stack_start: u32;
}

fn bottom() -> usize {
    // Only the address of the linker symbol is taken.
    core::ptr::addr_of!(__sheap) as usize
}

/// The top of the stack (initial stack pointer).
pub fn top() -> usize {
    // Only the address of the linker symbol is taken.
    core::ptr::addr_of!(_stack_start) as usize
}

/// Paints the free stack region below the caller's frame.
#[inline(never)]
pub fn paint() {
    let sp = cortex_m::register::msp::read() as usize;
    let mut p = bottom().next_multiple_of(4);
    while p + 4 <= sp - MARGIN {
        // SAFETY: [__sheap, sp - MARGIN) is RAM no one uses yet (no heap in this firmware).
        unsafe { core::ptr::write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
}

/// Deepest stack use since [`paint`], bytes from the top.
pub fn peak() -> usize {
    let mut p = bottom().next_multiple_of(4);
    // SAFETY: reading RAM between the static data and the top of RAM.
    while p < top() && unsafe { core::ptr::read_volatile(p as *const u32) } == PAINT {
        p += 4;
    }
    top() - p
}
