//! # nav-runtime
//!
//! Everything a firmware needs around a navsynth-generated filter, as a `no_std` library:
//! WGS-84 geodesy, strapdown INS mechanisation and static alignment, GNSS and camera
//! measurement prediction, landmark management and integrity monitoring. Generated filter
//! crates depend only on this crate (and `libm`).
// no_std unless the `std` feature is on; unit tests always have std (for printing figures).
#![cfg_attr(not(any(feature = "std", test)), no_std)]
// Unsafe code is denied except one audited FPU instruction (`math::sqrtf`) and the call of the
// kernels compiled with AVX2 once the CPU is known to have it (`packed::avx2`).
#![deny(unsafe_code)]
#![warn(missing_docs)]

/// `impl From<Source> for Target` wrapping each source error in its variant:
/// `error_from!(Target: Variant(Source), ...)`.
macro_rules! error_from {
    ($target:ty: $($variant:ident($source:ty)),+ $(,)?) => {
        $(impl From<$source> for $target {
            fn from(e: $source) -> Self {
                Self::$variant(e)
            }
        })+
    };
}

pub mod math;

pub mod camera;
pub mod filter;
pub mod geodesy;
pub mod gnss;
pub mod ins;
pub mod integrity;
pub mod landmarks;
pub mod log;
pub mod navigator;
pub mod packed;
pub mod quat;
pub mod replay;
pub mod rest;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
