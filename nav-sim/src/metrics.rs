//! Metrics that judge a navigation solution against the truth: horizontal error, error as a
//! percentage of the distance flown, RMS / max accumulators, NEES / NIS and their chi-square
//! 95 % bounds, and per-epoch accumulators over Monte Carlo batches.

use nav_runtime::geodesy::{ecef_to_enu, geodetic_to_ecef, Geodetic};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use crate::error::SimError;

/// Horizontal (east, north) error in metres of `estimate` relative to `truth`, computed through
/// ECEF and resolved in the truth's ENU frame.
pub fn horizontal_error_m(estimate: &Geodetic, truth: &Geodetic) -> Result<(f64, f64), SimError> {
    let d = geodetic_to_ecef(estimate)? - geodetic_to_ecef(truth)?;
    let enu = ecef_to_enu(d, truth.latitude_rad, truth.longitude_rad);
    Ok((enu.x, enu.y))
}

/// `100 * error / distance`, or `None` before any distance was flown.
pub fn percent_of_distance(error_m: f64, distance_m: f64) -> Option<f64> {
    (distance_m > 0.0 && error_m.is_finite()).then(|| 100.0 * error_m / distance_m)
}

/// Running count, mean, RMS and maximum of |x|.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RunningStats {
    count: u64,
    sum: f64,
    sum_squares: f64,
    max_abs: f64,
}

impl RunningStats {
    /// Add a sample (non-finite samples are rejected).
    pub fn add(&mut self, x: f64) -> Result<(), SimError> {
        if !x.is_finite() {
            return Err(SimError::Metrics(format!("non-finite sample {x}")));
        }
        self.count += 1;
        self.sum += x;
        self.sum_squares += x * x;
        self.max_abs = self.max_abs.max(x.abs());
        Ok(())
    }
    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.count
    }
    /// Mean (`None` when empty).
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }
    /// Root mean square (`None` when empty).
    pub fn rms(&self) -> Option<f64> {
        (self.count > 0).then(|| (self.sum_squares / self.count as f64).sqrt())
    }
    /// Largest |x| (`None` when empty).
    pub fn max_abs(&self) -> Option<f64> {
        (self.count > 0).then_some(self.max_abs)
    }
}

/// Lower-triangular Cholesky factor of a row-major `n x n` matrix; errors when it is not
/// symmetric positive definite.
fn cholesky(matrix: &[f64], n: usize) -> Result<Vec<f64>, SimError> {
    if matrix.len() != n * n || n == 0 {
        return Err(SimError::Metrics(format!(
            "covariance has {} entries, expected {n} x {n}",
            matrix.len()
        )));
    }
    let scale = matrix.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for i in 0..n {
        for j in 0..i {
            let (a, b) = (matrix[i * n + j], matrix[j * n + i]);
            if (a - b).abs() > 1e-9 * scale.max(f64::MIN_POSITIVE) {
                return Err(SimError::Metrics(format!(
                    "covariance is not symmetric at ({i}, {j})"
                )));
            }
        }
    }
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum();
            let v = matrix[i * n + j] - s;
            if i == j {
                if !(v > 0.0 && v.is_finite()) {
                    return Err(SimError::Metrics(format!(
                        "covariance is not positive definite (pivot {i} = {v})"
                    )));
                }
                l[i * n + i] = v.sqrt();
            } else {
                l[i * n + j] = v / l[j * n + j];
            }
        }
    }
    Ok(l)
}

/// Normalised squared error `e^T P^-1 e` (NEES for state errors, NIS for innovations with
/// their covariance S). `covariance` is row-major `n x n` with `n = error.len()`.
pub fn normalized_squared_error(error: &[f64], covariance: &[f64]) -> Result<f64, SimError> {
    let n = error.len();
    if error.iter().any(|x| !x.is_finite()) {
        return Err(SimError::Metrics("non-finite error vector".into()));
    }
    let l = cholesky(covariance, n)?;
    // Forward substitution L y = e; then e^T P^-1 e = |y|^2.
    let mut y = vec![0.0; n];
    for i in 0..n {
        let s: f64 = (0..i).map(|k| l[i * n + k] * y[k]).sum();
        y[i] = (error[i] - s) / l[i * n + i];
    }
    Ok(y.iter().map(|v| v * v).sum())
}

/// The two-sided interval holding a chi-square(`dof`) variable with `probability` (e.g. 0.95).
pub fn chi_square_interval(dof: f64, probability: f64) -> Result<(f64, f64), SimError> {
    if !(dof > 0.0 && dof.is_finite() && probability > 0.0 && probability < 1.0) {
        return Err(SimError::Metrics(format!(
            "chi-square interval needs dof > 0 and 0 < p < 1 (got {dof}, {probability})"
        )));
    }
    let d = ChiSquared::new(dof).map_err(|e| SimError::Metrics(e.to_string()))?;
    let tail = 0.5 * (1.0 - probability);
    Ok((d.inverse_cdf(tail), d.inverse_cdf(1.0 - tail)))
}

/// Averages NEES or NIS samples of a fixed dimension and tests them against chi-square bounds:
/// the sum of N samples is chi-square(N dof) for a consistent filter, so the mean must lie in
/// `[chi2_lo(N dof) / N, chi2_hi(N dof) / N]` (Bar-Shalom, Li & Kirubarajan, ch. 5.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConsistencyTest {
    dof: usize,
    count: u64,
    sum: f64,
    inside_single_bounds: u64,
    single_bounds: (f64, f64),
}

impl ConsistencyTest {
    /// A test for samples of dimension `dof`.
    pub fn new(dof: usize) -> Result<Self, SimError> {
        Ok(Self {
            dof,
            count: 0,
            sum: 0.0,
            inside_single_bounds: 0,
            single_bounds: chi_square_interval(dof as f64, 0.95)?,
        })
    }
    /// Add one NEES/NIS sample.
    pub fn add(&mut self, value: f64) -> Result<(), SimError> {
        if !(value.is_finite() && value >= 0.0) {
            return Err(SimError::Metrics(format!(
                "NEES/NIS sample {value} is not >= 0"
            )));
        }
        self.count += 1;
        self.sum += value;
        let (lo, hi) = self.single_bounds;
        self.inside_single_bounds += (value >= lo && value <= hi) as u64;
        Ok(())
    }
    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.count
    }
    /// Mean of the samples.
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }
    /// 95 % bounds on the mean for the current sample count.
    pub fn mean_bounds_95(&self) -> Option<(f64, f64)> {
        if self.count == 0 {
            return None;
        }
        let n = self.count as f64;
        chi_square_interval(n * self.dof as f64, 0.95)
            .ok()
            .map(|(lo, hi)| (lo / n, hi / n))
    }
    /// Whether the mean lies inside its 95 % bounds.
    pub fn is_consistent(&self) -> Option<bool> {
        let (lo, hi) = self.mean_bounds_95()?;
        let m = self.mean()?;
        Some(m >= lo && m <= hi)
    }
    /// Share of single samples inside the single-sample 95 % interval (about 0.95 when
    /// consistent).
    pub fn share_inside_single_bounds(&self) -> Option<f64> {
        (self.count > 0).then(|| self.inside_single_bounds as f64 / self.count as f64)
    }
}

/// Statistics per epoch (time index) over a batch of Monte Carlo runs: horizontal error, its
/// percentage of the distance, and NEES.
#[derive(Clone, Debug, PartialEq)]
pub struct MonteCarloBatch {
    nees_dof: usize,
    epochs: Vec<EpochStats>,
}

/// One epoch's statistics across runs.
#[derive(Clone, Debug, PartialEq)]
pub struct EpochStats {
    /// Horizontal error magnitude (m).
    pub horizontal_error_m: RunningStats,
    /// Horizontal error as % of distance.
    pub percent_of_distance: RunningStats,
    /// NEES of the runs.
    pub nees: ConsistencyTest,
}

impl MonteCarloBatch {
    /// A batch whose NEES samples have dimension `nees_dof`.
    pub fn new(nees_dof: usize) -> Result<Self, SimError> {
        ConsistencyTest::new(nees_dof)?;
        Ok(Self {
            nees_dof,
            epochs: Vec::new(),
        })
    }

    /// Record epoch `index` of one run: horizontal error (m), distance flown (m), optional NEES.
    pub fn add(
        &mut self,
        index: usize,
        horizontal_error_m: f64,
        distance_m: f64,
        nees: Option<f64>,
    ) -> Result<(), SimError> {
        while self.epochs.len() <= index {
            self.epochs.push(EpochStats {
                horizontal_error_m: RunningStats::default(),
                percent_of_distance: RunningStats::default(),
                nees: ConsistencyTest::new(self.nees_dof)?,
            });
        }
        let e = &mut self.epochs[index];
        e.horizontal_error_m.add(horizontal_error_m)?;
        if let Some(p) = percent_of_distance(horizontal_error_m, distance_m) {
            e.percent_of_distance.add(p)?;
        }
        if let Some(n) = nees {
            e.nees.add(n)?;
        }
        Ok(())
    }

    /// The per-epoch statistics.
    pub fn epochs(&self) -> &[EpochStats] {
        &self.epochs
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::{normal, stream, Purpose};

    #[test]
    fn chi_square_quantiles_match_published_tables() {
        // NIST/SEMATECH e-Handbook, table 1.3.6.7.4 (critical values of chi-square).
        let (lo, hi) = chi_square_interval(10.0, 0.95).unwrap();
        assert!(
            (lo - 3.247).abs() < 1e-3 && (hi - 20.483).abs() < 1e-3,
            "{lo} {hi}"
        );
        let (lo, hi) = chi_square_interval(2.0, 0.90).unwrap();
        // Two dof: exponential with mean 2, quantile -2 ln(1 - p).
        assert!((lo + 2.0 * (0.95f64).ln()).abs() < 1e-9);
        assert!((hi + 2.0 * (0.05f64).ln()).abs() < 1e-9);
        assert!(chi_square_interval(0.0, 0.95).is_err());
        assert!(chi_square_interval(3.0, 1.0).is_err());
    }

    #[test]
    fn normalized_squared_error_by_hand() {
        let e = [1.0, 2.0];
        assert!((normalized_squared_error(&e, &[2.0, 0.0, 0.0, 4.0]).unwrap() - 1.5).abs() < 1e-15);
        // P = [[2, 1], [1, 2]], P^-1 = [[2, -1], [-1, 2]] / 3: (2 - 4 + 8) / 3 = 2.
        assert!((normalized_squared_error(&e, &[2.0, 1.0, 1.0, 2.0]).unwrap() - 2.0).abs() < 1e-14);
        assert!(normalized_squared_error(&e, &[1.0, 2.0, 2.0, 1.0]).is_err());
        assert!(normalized_squared_error(&e, &[1.0, 0.5, 0.0, 1.0]).is_err());
        assert!(normalized_squared_error(&e, &[1.0]).is_err());
        assert!(normalized_squared_error(&[f64::NAN, 0.0], &[1.0, 0.0, 0.0, 1.0]).is_err());
    }

    #[test]
    fn consistent_samples_pass_and_overconfident_ones_fail() {
        // e = L w with P = L L^T: a consistent "filter".
        let p = [4.0, 1.2, 0.0, 1.2, 1.0, 0.3, 0.0, 0.3, 0.5];
        let l = cholesky(&p, 3).unwrap();
        let mut rng = stream(8, Purpose::Gnss);
        let mut good = ConsistencyTest::new(3).unwrap();
        let mut over = ConsistencyTest::new(3).unwrap();
        for _ in 0..20_000 {
            let w = [normal(&mut rng), normal(&mut rng), normal(&mut rng)];
            let e: Vec<f64> = (0..3)
                .map(|i| (0..3).map(|k| l[i * 3 + k] * w[k]).sum())
                .collect();
            good.add(normalized_squared_error(&e, &p).unwrap()).unwrap();
            // The same errors judged with a covariance half as large: NEES doubles.
            let half: Vec<f64> = p.iter().map(|x| 0.5 * x).collect();
            over.add(normalized_squared_error(&e, &half).unwrap())
                .unwrap();
        }
        println!(
            "NEES mean {:?} bounds {:?}",
            good.mean(),
            good.mean_bounds_95()
        );
        assert_eq!(good.is_consistent(), Some(true), "{:?}", good.mean());
        assert_eq!(over.is_consistent(), Some(false));
        assert!((good.share_inside_single_bounds().unwrap() - 0.95).abs() < 0.02);
        let (lo, hi) = good.mean_bounds_95().unwrap();
        assert!(lo < 3.0 && hi > 3.0 && hi - lo < 0.1);
    }

    #[test]
    fn horizontal_error_and_batch_statistics() {
        let truth = Geodetic::from_degrees(50.0, 10.0, 300.0);
        // 100 m of arc north at 300 m height.
        let radius = nav_runtime::geodesy::meridian_radius(truth.latitude_rad) + 300.0;
        let estimate = Geodetic {
            latitude_rad: truth.latitude_rad + 100.0 / radius,
            ..truth
        };
        let (e, n) = horizontal_error_m(&estimate, &truth).unwrap();
        assert!(e.abs() < 1e-6 && (n - 100.0).abs() < 0.01, "{e} {n}");
        assert_eq!(percent_of_distance(5.0, 1000.0), Some(0.5));
        assert_eq!(percent_of_distance(5.0, 0.0), None);
        let mut batch = MonteCarloBatch::new(2).unwrap();
        for (run, err) in [3.0, 4.0].iter().enumerate() {
            batch.add(0, *err, 1000.0, Some(2.0 + run as f64)).unwrap();
            batch.add(2, 2.0 * err, 2000.0, None).unwrap();
        }
        let e0 = &batch.epochs()[0];
        assert!((e0.horizontal_error_m.rms().unwrap() - (12.5f64).sqrt()).abs() < 1e-12);
        assert_eq!(e0.horizontal_error_m.max_abs(), Some(4.0));
        assert_eq!(e0.percent_of_distance.mean(), Some(0.35));
        assert_eq!(e0.nees.mean(), Some(2.5));
        assert_eq!(batch.epochs()[1].horizontal_error_m.count(), 0);
        assert_eq!(batch.epochs()[2].horizontal_error_m.max_abs(), Some(8.0));
        assert!(RunningStats::default().add(f64::INFINITY).is_err());
    }
}
