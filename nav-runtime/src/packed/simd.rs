//! The host CPU's AVX2 for the covariance kernels, when it has it.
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

/// A kernel for [`dispatch`]: run in a context compiled with or without AVX2, so it must be
/// inlined into it.
pub(super) trait Kernel {
    /// What the kernel returns.
    type Output;
    /// Runs the kernel (always inlined: it is compiled with its caller's features).
    fn run(self) -> Self::Output;
}

/// Runs `kernel` compiled with AVX2 when the CPU has it ([`host_kernels_vectorised`]), else as
/// compiled for the build's target.
#[inline(always)]
pub(super) fn dispatch<K: Kernel>(kernel: K) -> K::Output {
    #[cfg(all(any(feature = "std", test), target_arch = "x86_64"))]
    if host_kernels_vectorised() {
        // SAFETY: the CPU has the feature the function is compiled with (just detected).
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

/// Whether the covariance kernels of [`crate::packed`] run compiled with AVX2 on this CPU:
/// on x86-64 with the `std` feature, when the CPU has it (the detection is cached, one load
/// per call). Benchmarks print it: their figures depend on it.
#[inline]
pub fn host_kernels_vectorised() -> bool {
    #[cfg(all(any(feature = "std", test), target_arch = "x86_64"))]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(all(any(feature = "std", test), target_arch = "x86_64")))]
    {
        false
    }
}
