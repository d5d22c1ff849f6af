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
//! multiply-add is two flops). Mixes the CPU lacks are reported as such.
//!
//! Run: `CARGO_TARGET_DIR=... cargo bench -p navsynth-tests --bench fp_peak`.

use std::hint::black_box;
use std::time::Instant;

/// Independent accumulator chains per mix.
const CHAINS: usize = 12;

/// Iterations per run.
const ITERATIONS: usize = 20_000_000;

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::{
    __m256d, __m512d, _mm256_add_pd, _mm256_castpd256_pd128, _mm256_extractf128_pd,
    _mm256_fmadd_pd, _mm256_mul_pd, _mm256_set1_pd, _mm256_sub_pd, _mm512_add_pd, _mm512_fmadd_pd,
    _mm512_reduce_add_pd, _mm512_set1_pd, _mm_add_pd, _mm_cvtsd_f64, _mm_unpackhi_pd,
};

/// The sum of the chains' lanes (so that no lane's work is dead).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sum4(x: &[__m256d; CHAINS]) -> f64 {
    let v = x
        .iter()
        .fold(_mm256_set1_pd(0.0), |s, &v| _mm256_add_pd(s, v));
    let pair = _mm_add_pd(_mm256_castpd256_pd128(v), _mm256_extractf128_pd::<1>(v));
    _mm_cvtsd_f64(_mm_add_pd(pair, _mm_unpackhi_pd(pair, pair)))
}

/// `x <- x - x c` on `CHAINS` four-lane vectors (a multiply, then a subtract).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn avx2_mul_sub(iterations: usize) -> f64 {
    let mut x: [__m256d; CHAINS] = core::array::from_fn(|k| _mm256_set1_pd(1.0 + k as f64));
    for _ in 0..iterations {
        // Opaque per iteration: the multiplies cannot be hoisted or folded.
        let c = _mm256_set1_pd(black_box(1e-9));
        for v in &mut x {
            *v = _mm256_sub_pd(*v, _mm256_mul_pd(*v, c));
        }
    }
    sum4(&x)
}

/// `x <- x c + x` (one fused multiply-add) on `CHAINS` four-lane vectors.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn avx2_fma(iterations: usize) -> f64 {
    let mut x: [__m256d; CHAINS] = core::array::from_fn(|k| _mm256_set1_pd(1.0 + k as f64));
    for _ in 0..iterations {
        let c = _mm256_set1_pd(black_box(1e-9));
        for v in &mut x {
            *v = _mm256_fmadd_pd(*v, c, *v);
        }
    }
    sum4(&x)
}

/// `x <- x c + x` on `CHAINS` eight-lane vectors.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,fma")]
fn avx512_fma(iterations: usize) -> f64 {
    let mut x: [__m512d; CHAINS] = core::array::from_fn(|k| _mm512_set1_pd(1.0 + k as f64));
    for _ in 0..iterations {
        let c = _mm512_set1_pd(black_box(1e-9));
        for v in &mut x {
            *v = _mm512_fmadd_pd(*v, c, *v);
        }
    }
    _mm512_reduce_add_pd(
        x.iter()
            .fold(_mm512_set1_pd(0.0), |s, &v| _mm512_add_pd(s, v)),
    )
}
/// Best rate of 5 runs of `run`, which does `flops_per_iteration` flops per iteration.
fn best_rate(flops_per_iteration: usize, run: impl Fn(usize) -> f64) -> f64 {
    let mut best = 0.0f64;
    for _ in 0..5 {
        let start = Instant::now();
        black_box(run(ITERATIONS));
        let seconds = start.elapsed().as_secs_f64();
        best = best.max((flops_per_iteration * ITERATIONS) as f64 / seconds / 1e9);
    }
    best
}

#[cfg(target_arch = "x86_64")]
fn main() {
    println!("fp_peak: f64 arithmetic, {CHAINS} independent chains, best of 5 runs");
    let report = |name: &str, has: bool, flops: usize, run: &dyn Fn(usize) -> f64| {
        if has {
            println!("{name:<34} {:>6.1} Gflop/s", best_rate(flops, run));
        } else {
            println!("{name:<34} (this CPU lacks it)");
        }
    };
    // SAFETY (each call below): the function needs the features its name gives, and each is
    // called only when std's detection reports them.
    report(
        "AVX2 multiply + subtract (4 lanes)",
        is_x86_feature_detected!("avx2"),
        CHAINS * 4 * 2,
        &|n| {
            #[allow(unsafe_code)]
            unsafe {
                avx2_mul_sub(n)
            }
        },
    );
    report(
        "AVX2 fused multiply-add (4 lanes)",
        is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
        CHAINS * 4 * 2,
        &|n| {
            #[allow(unsafe_code)]
            unsafe {
                avx2_fma(n)
            }
        },
    );
    report(
        "AVX-512 fused multiply-add (8 lanes)",
        is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma"),
        CHAINS * 8 * 2,
        &|n| {
            #[allow(unsafe_code)]
            unsafe {
                avx512_fma(n)
            }
        },
    );
}

#[cfg(not(target_arch = "x86_64"))]
fn main() {
    println!("fp_peak: x86-64 only");
}
