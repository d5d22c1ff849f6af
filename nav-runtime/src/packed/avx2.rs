//! The covariance kernels in a second form compiled with AVX2, run when the host CPU has it.
//!
//! A host build targets baseline x86-64 (SSE2: two `f64` lanes, two-operand instructions)
//! unless told otherwise, and a library cannot change that for the binary it is linked into.
//! The dense EKFs the filters are measured against pick their kernels at run time by the CPU's
//! features (nalgebra's `matrixmultiply`, faer); so do the kernels here that run down rows of P
//! (the flush of held terms, the gain correction, `P h^T`, the grouped block's pass): in a
//! build with `std` (the detection needs it) on x86-64, each is compiled a second time with
//! AVX2 enabled (four `f64` lanes, three-operand instructions), and [`dispatch`] runs that one
//! when the CPU has AVX2. Everywhere else (no `std`, firmware, other architectures) there is
//! only the first.
//!
//! Both forms compute the same bits: every entry gets the same multiplies and adds in the
//! same order (the loops are vectorised across entries, and Rust never contracts a multiply and
//! an add into a fused one). A fused multiply-add would not: tried, it moved the compact f64
//! filter 3e-8 away from the free-running IR interpreter in its first step (against the 1e-9 it
//! is proven to), because the first pseudorange's update is ill-conditioned (a variance of
//! 1e10 m^2 collapsing to a few m^2) and only the same rounding keeps the two together there.

/// A kernel for [`dispatch`]. Its [`Kernel::run`] must be `#[inline(always)]`, and so must
/// everything it calls that does the work: a function left out of line is compiled once,
/// without AVX2, whoever calls it (nothing checks this; `objdump` of a bench binary shows it:
/// every `with_avx2` copy should call nothing and use `ymm` registers).
pub(super) trait Kernel {
    /// What the kernel returns.
    type Output;
    /// Runs the kernel (`#[inline(always)]`: see the trait).
    fn run(self) -> Self::Output;
}

/// Runs `kernel` compiled with AVX2 when the CPU has it ([`host_kernels_use_avx2`]), else as
/// compiled for the build's target (which may already include AVX2: then there is nothing to
/// detect).
#[inline(always)]
pub(super) fn dispatch<K: Kernel>(kernel: K) -> K::Output {
    #[cfg(all(any(feature = "std", test), target_arch = "x86_64"))]
    if !cfg!(target_feature = "avx2") && detected() {
        // SAFETY: `with_avx2` needs the CPU to have AVX2, and the detection says it has (it
        // also checks that the OS saves the 256-bit registers). The kernel takes and returns
        // no vector values, so the two functions' calling conventions agree.
        #[allow(unsafe_code)]
        return unsafe { with_avx2(kernel) };
    }
    kernel.run()
}

/// `kernel`, compiled with AVX2.
#[cfg(all(any(feature = "std", test), target_arch = "x86_64"))]
#[target_feature(enable = "avx2")]
fn with_avx2<K: Kernel>(kernel: K) -> K::Output {
    kernel.run()
}

/// `std`'s detection of AVX2 (cached: one load per call).
#[cfg(all(any(feature = "std", test), target_arch = "x86_64"))]
#[inline(always)]
fn detected() -> bool {
    std::is_x86_feature_detected!("avx2")
}

/// Whether the covariance kernels of [`crate::packed`] run compiled with AVX2 here: when the
/// build targets AVX2, or on x86-64 with the `std` feature when the CPU has it. Benchmarks
/// print it: their figures depend on it.
#[inline]
pub fn host_kernels_use_avx2() -> bool {
    #[cfg(all(any(feature = "std", test), target_arch = "x86_64"))]
    if detected() {
        return true;
    }
    cfg!(target_feature = "avx2")
}
