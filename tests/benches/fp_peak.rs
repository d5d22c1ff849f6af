//! Measures this CPU's peak `f64` arithmetic rate for three instruction mixes, so that the flop
//! rates of the filters in `filter_step` (counted by `scripts/count-flops.sh`) can be read
//! against what the hardware allows:
//!
//! - AVX2 multiply and subtract, four lanes: what the compact filter's covariance kernels are
//!   (they keep a multiply and a subtract apart, for the same rounding as the plain form and
//!   the IR interpreter, so they get no fused multiply-add);
//! - AVX2 fused multiply-add, four lanes;
//! - AVX-512 fused multiply-add, eight lanes: what nalgebra's and faer's matrix products pick
//!   on a CPU that has it.
//!
//! Each mix runs 12 independent chains (enough to cover the latencies) of `x <- x - x c` or
//! `x <- x c + x` for many iterations; the best of 5 runs is printed in Gflop/s (a fused
//! multiply-add is two flops). Mixes the CPU lacks are reported as such. Runs on a shared
//! machine vary: run it more than once.
//!
//! Run: `CARGO_TARGET_DIR=... cargo bench -p navsynth-tests --bench fp_peak`.

// Only the x86-64 mixes use what follows.
#![cfg_attr(not(target_arch = "x86_64"), allow(dead_code, unused_imports))]

use std::hint::black_box;
use std::time::Instant;

/// Independent accumulator chains per mix.
const CHAINS: usize = 12;

/// Iterations per run.
const ITERATIONS: usize = 20_000_000;

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::{
    __m256d, _mm256_add_pd, _mm256_castpd256_pd128, _mm256_extractf128_pd, _mm256_fmadd_pd,
    _mm256_mul_pd, _mm256_set1_pd, _mm256_sub_pd, _mm512_add_pd, _mm512_fmadd_pd,
    _mm512_reduce_add_pd, _mm512_set1_pd, _mm_add_pd, _mm_cvtsd_f64, _mm_unpackhi_pd,
};

/// Defines `fn $name(iterations) -> Option<f64>`: `CHAINS` independent vectors (`$splat` of
/// a value), each stepped as `$step` (of the vector `$x` and the splatted constant `$c`) per
/// iteration, compiled with the target features listed, then summed over every lane (`$sum` of
/// the chains `$all`: no lane's work is dead); `None` when the CPU lacks a feature.
#[cfg(target_arch = "x86_64")]
macro_rules! chains {
    ($(#[$doc:meta])* fn $name:ident [$($feature:tt),+], $splat:ident,
     |$x:ident, $c:ident| $step:expr, |$all:ident| $sum:expr) => {
        $(#[$doc])*
        fn $name(iterations: usize) -> Option<f64> {
            $(#[target_feature(enable = $feature)])+
            fn run(iterations: usize) -> f64 {
                let mut chains: [_; CHAINS] = core::array::from_fn(|k| $splat(1.0 + k as f64));
                for _ in 0..iterations {
                    // Opaque per iteration: the multiplies cannot be hoisted or folded.
                    let $c = $splat(black_box(1e-9));
                    for $x in &mut chains {
                        *$x = $step;
                    }
                }
                let $all = &chains;
                $sum
            }
            if !($(std::is_x86_feature_detected!($feature))&&+) {
                return None;
            }
            // SAFETY: `run` needs exactly the features just detected.
            Some(unsafe { run(iterations) })
        }
    };
}

/// The sum of four-lane chains' lanes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sum4(x: &[__m256d; CHAINS]) -> f64 {
    let v = x
        .iter()
        .fold(_mm256_set1_pd(0.0), |s, &v| _mm256_add_pd(s, v));
    let pair = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd::<1>(v));
    _mm_cvtsd_f64(_mm_add_pd(pair, _mm_unpackhi_pd(pair, pair)))
}

#[cfg(target_arch = "x86_64")]
chains! {
    /// `x <- x - x c` on four-lane vectors: a multiply, then a subtract.
    fn avx2_mul_sub["avx2"], _mm256_set1_pd,
    |v, c| _mm256_sub_pd(*v, _mm256_mul_pd(*v, c)), |all| sum4(all)
}

#[cfg(target_arch = "x86_64")]
chains! {
    /// `x <- x c + x` on four-lane vectors: one fused multiply-add.
    fn avx2_fma["avx2", "fma"], _mm256_set1_pd,
    |v, c| _mm256_fmadd_pd(*v, c, *v), |all| sum4(all)
}

#[cfg(target_arch = "x86_64")]
chains! {
    /// `x <- x c + x` on eight-lane vectors.
    fn avx512_fma["avx512f", "fma"], _mm512_set1_pd,
    |v, c| _mm512_fmadd_pd(*v, c, *v),
    |all| _mm512_reduce_add_pd(all.iter().fold(_mm512_set1_pd(0.0), |s, &v| _mm512_add_pd(s, v)))
}

/// A mix: runs its chains for the iterations given (`None` when the CPU lacks its features).
type Mix = fn(usize) -> Option<f64>;

/// Best rate of 5 runs of `run`, which does `flops_per_iteration` flops per iteration (`None`
/// when the CPU cannot run it).
fn best_rate(flops_per_iteration: usize, run: Mix) -> Option<f64> {
    let mut best = 0.0f64;
    for _ in 0..5 {
        let start = Instant::now();
        black_box(run(ITERATIONS)?);
        let seconds = start.elapsed().as_secs_f64();
        best = best.max((flops_per_iteration * ITERATIONS) as f64 / seconds / 1e9);
    }
    Some(best)
}

#[cfg(target_arch = "x86_64")]
fn main() {
    println!("fp_peak: f64 arithmetic, {CHAINS} independent chains, best of 5 runs");
    let mixes: [(&str, usize, Mix); 3] = [
        (
            "AVX2 multiply + subtract (4 lanes)",
            CHAINS * 4 * 2,
            avx2_mul_sub,
        ),
        (
            "AVX2 fused multiply-add (4 lanes)",
            CHAINS * 4 * 2,
            avx2_fma,
        ),
        (
            "AVX-512 fused multiply-add (8 lanes)",
            CHAINS * 8 * 2,
            avx512_fma,
        ),
    ];
    for (name, flops, run) in mixes {
        match best_rate(flops, run) {
            Some(rate) => println!("{name:<36} {rate:>6.1} Gflop/s"),
            None => println!("{name:<36} (this CPU lacks it)"),
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn main() {
    println!("fp_peak: x86-64 only");
}
