//! Deterministic random streams: one ChaCha8 generator per (seed, purpose), plus a stateless
//! hash for procedurally generated content (landmark cells) that must not depend on the order
//! in which it is visited.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// The purposes that get their own random stream, so that one sensor's draws never shift
/// another's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    /// IMU turn-on errors and noise.
    Imu = 1,
    /// GNSS receiver clock, noise and multipath.
    Gnss = 2,
    /// Camera pixel noise, track lifetimes and false matches.
    Camera = 3,
    /// Altimeter noise.
    Altimeter = 4,
    /// Initial alignment errors.
    Alignment = 5,
    /// Satellite clock and orbit shape parameters of the constellation.
    Constellation = 6,
    /// Errors of the navigator's terrain model.
    TerrainModel = 7,
}

/// A generator for `purpose` under `seed`.
pub fn stream(seed: u64, purpose: Purpose) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(purpose as u64);
    rng
}

/// A generator for one procedurally generated cell `(i, j)` under `seed`: the same cell always
/// gets the same content whatever order cells are visited in.
pub fn cell_stream(seed: u64, i: i64, j: i64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(mix(mix(seed ^ 0x6c61_6e64_6d61_726b, i as u64), j as u64))
}

/// SplitMix64 finaliser of `a` combined with `b`: a cheap, well-mixed 64-bit hash.
fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_add(0x9e37_79b9_7f4a_7c15).wrapping_add(a << 6);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A standard normal draw.
pub fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// A normal draw with standard deviation `sigma` (zero when `sigma` is zero).
pub fn gaussian(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    sigma * normal(rng)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4).map(|_| stream(7, Purpose::Imu).random()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        let imu: u64 = stream(7, Purpose::Imu).random();
        let gnss: u64 = stream(7, Purpose::Gnss).random();
        let other_seed: u64 = stream(8, Purpose::Imu).random();
        assert_ne!(imu, gnss);
        assert_ne!(imu, other_seed);
        let c1: u64 = cell_stream(1, 3, -4).random();
        let c2: u64 = cell_stream(1, 3, -4).random();
        let c3: u64 = cell_stream(1, -4, 3).random();
        assert_eq!(c1, c2);
        assert_ne!(c1, c3);
    }

    #[test]
    fn gaussian_has_the_requested_spread() {
        let mut rng = stream(3, Purpose::Camera);
        let n = 50_000;
        let xs: Vec<f64> = (0..n).map(|_| gaussian(&mut rng, 2.5)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        // Standard error of the std estimate is sigma / sqrt(2n) = 0.008.
        assert!((var.sqrt() - 2.5).abs() < 0.04, "{}", var.sqrt());
        assert!(mean.abs() < 0.05);
    }
}
