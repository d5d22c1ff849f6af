//! GNSS fault detection and exclusion for one epoch: the weighted least-squares residual test
//! (snapshot RAIM). The epoch's pseudorange innovations are fitted with a position + clock
//! correction; the weighted sum of squared residuals is chi-square with `m - 4` degrees of
//! freedom when all satellites are healthy. While it exceeds the threshold set by the
//! false-alarm probability, the satellite with the largest normalised residual (w-test) is
//! excluded and the test is repeated, until the epoch is consistent or too few satellites
//! remain. The test uses only the geometry and the innovations, so it works for any filter.

// Dense matrix code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]
// Negated comparisons are deliberate: a NaN must fail every range check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::chi_square::chi_square_upper_quantile;
use super::{IntegrityConfig, IntegrityError};

/// Most satellites one epoch may hold (the exclusion mask is a `u64`).
pub const MAX_SATELLITES: usize = 64;
/// Unknowns of the snapshot fit: three position components and the receiver clock.
pub const FIT_UNKNOWNS: usize = 4;
/// Smallest pivot the 4x4 Cholesky factorisation accepts (relative to the diagonal): a
/// smaller one means the satellites do not determine position and clock.
const SINGULAR_PIVOT: f64 = 1e-10;

/// One satellite's pseudorange in an epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PseudorangeResidual {
    /// Caller's identifier (PRN), reported back in the result.
    pub id: u8,
    /// Unit line of sight from receiver to satellite, any right-handed frame (ENU or ECEF).
    pub line_of_sight: [f64; 3],
    /// Measured minus predicted pseudorange, m.
    pub innovation: f64,
    /// Standard deviation of the pseudorange error, m.
    pub sigma: f64,
}

/// The outcome of fault detection and exclusion for one epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FdeResult {
    /// Bit `i` set: observation `i` (index into the input slice) was excluded.
    pub excluded_mask: u64,
    /// Number of excluded satellites.
    pub excluded_count: usize,
    /// Test statistic (weighted SSE) of the final, retained set.
    pub statistic: f64,
    /// Detection threshold for the final set's degrees of freedom (0 when untestable).
    pub threshold: f64,
    /// Test statistic of the full set before any exclusion.
    pub initial_statistic: f64,
    /// `true` when the full set failed the test (a fault was detected).
    pub fault_detected: bool,
    /// `true` when the retained set passed the test (possibly after exclusions).
    pub consistent: bool,
    /// `true` when the retained set had too few satellites to test (`m - 4 < 1`) or to exclude
    /// further (fewer than `gnss_min_satellites` would remain).
    pub too_few: bool,
}

impl FdeResult {
    /// Whether observation `index` may be used by the filter.
    pub fn usable(&self, index: usize) -> bool {
        index < MAX_SATELLITES && self.excluded_mask & (1u64 << index) == 0
    }
}

/// Weighted least-squares fit of position + clock to the innovations of the satellites in
/// `mask`: returns (weighted SSE, normalised residuals w_i = r_i / (sigma_i sqrt(1 - h_ii))).
/// `w` is zero for satellites outside the mask.
fn residual_test(
    obs: &[PseudorangeResidual],
    mask: u64,
) -> Result<(f64, [f64; MAX_SATELLITES]), IntegrityError> {
    let row = |o: &PseudorangeResidual| {
        [
            o.line_of_sight[0],
            o.line_of_sight[1],
            o.line_of_sight[2],
            1.0,
        ]
    };
    // Normal equations N = H^T W H, b = H^T W y.
    let mut n = [[0.0f64; FIT_UNKNOWNS]; FIT_UNKNOWNS];
    let mut b = [0.0f64; FIT_UNKNOWNS];
    for (i, o) in obs.iter().enumerate() {
        if mask & (1u64 << i) == 0 {
            continue;
        }
        let h = row(o);
        let w = 1.0 / (o.sigma * o.sigma);
        for r in 0..FIT_UNKNOWNS {
            b[r] += w * h[r] * o.innovation;
            for c in 0..FIT_UNKNOWNS {
                n[r][c] += w * h[r] * h[c];
            }
        }
    }
    // Cholesky N = L L^T.
    let mut l = [[0.0f64; FIT_UNKNOWNS]; FIT_UNKNOWNS];
    for i in 0..FIT_UNKNOWNS {
        for j in 0..=i {
            let mut s = n[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if !(s > SINGULAR_PIVOT * n[i][i].max(1e-300)) {
                    return Err(IntegrityError::SingularGeometry);
                }
                l[i][i] = libm::sqrt(s);
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let solve = |rhs: [f64; FIT_UNKNOWNS]| {
        let mut y = [0.0; FIT_UNKNOWNS];
        for i in 0..FIT_UNKNOWNS {
            let mut s = rhs[i];
            for k in 0..i {
                s -= l[i][k] * y[k];
            }
            y[i] = s / l[i][i];
        }
        let mut x = [0.0; FIT_UNKNOWNS];
        for i in (0..FIT_UNKNOWNS).rev() {
            let mut s = y[i];
            for k in i + 1..FIT_UNKNOWNS {
                s -= l[k][i] * x[k];
            }
            x[i] = s / l[i][i];
        }
        x
    };
    let x = solve(b);
    let mut sse = 0.0;
    let mut normalised = [0.0; MAX_SATELLITES];
    for (i, o) in obs.iter().enumerate() {
        if mask & (1u64 << i) == 0 {
            continue;
        }
        let h = row(o);
        let fitted: f64 = (0..FIT_UNKNOWNS).map(|k| h[k] * x[k]).sum();
        let residual = o.innovation - fitted;
        sse += residual * residual / (o.sigma * o.sigma);
        // Leverage h_ii = w_i h_i^T N^-1 h_i; the residual's variance is sigma^2 (1 - h_ii).
        let ninv_h = solve(h);
        let leverage: f64 =
            (0..FIT_UNKNOWNS).map(|k| h[k] * ninv_h[k]).sum::<f64>() / (o.sigma * o.sigma);
        let redundancy = 1.0 - leverage;
        normalised[i] = if redundancy > 1e-9 {
            residual / (o.sigma * libm::sqrt(redundancy))
        } else {
            0.0 // a satellite the fit reproduces exactly carries no test information
        };
    }
    Ok((sse, normalised))
}

/// Detection threshold (chi-square quantile) for an epoch with `m` satellites.
fn threshold_for(m: usize, config: &IntegrityConfig) -> Result<f64, IntegrityError> {
    chi_square_upper_quantile(config.gnss_false_alarm, (m - FIT_UNKNOWNS) as u32)
}

/// Run fault detection and exclusion over one epoch's pseudoranges.
///
/// Exclusion stops when the retained set passes, or when removing one more satellite would
/// leave fewer than `max(config.gnss_min_satellites, 5)` (a set must keep at least one
/// redundant satellite to stay testable).
///
/// Errors (nothing is computed): more than [`MAX_SATELLITES`] observations, a non-finite
/// value, a non-positive sigma or a line of sight that is not a unit vector, an invalid
/// configuration, or a geometry that does not determine position and clock.
pub fn detect_and_exclude(
    obs: &[PseudorangeResidual],
    config: &IntegrityConfig,
) -> Result<FdeResult, IntegrityError> {
    config.validate()?;
    if obs.len() > MAX_SATELLITES {
        return Err(IntegrityError::TooManyMeasurements);
    }
    for o in obs {
        let finite = o.innovation.is_finite()
            && o.sigma.is_finite()
            && o.line_of_sight.iter().all(|v| v.is_finite());
        if !finite {
            return Err(IntegrityError::NonFinite);
        }
        let norm2: f64 = o.line_of_sight.iter().map(|v| v * v).sum();
        if o.sigma <= 0.0 || (norm2 - 1.0).abs() > 1e-6 {
            return Err(IntegrityError::OutOfRange);
        }
    }
    let mut mask: u64 = if obs.len() == MAX_SATELLITES {
        u64::MAX
    } else {
        (1u64 << obs.len()) - 1
    };
    let mut m = obs.len();
    let mut result = FdeResult {
        excluded_mask: 0,
        excluded_count: 0,
        statistic: 0.0,
        threshold: 0.0,
        initial_statistic: 0.0,
        fault_detected: false,
        consistent: false,
        too_few: m <= FIT_UNKNOWNS,
    };
    if m <= FIT_UNKNOWNS {
        // No redundancy: nothing can be tested (an exactly determined fit has zero residuals).
        return Ok(result);
    }
    // The retained set must stay testable (m - 4 >= 1) and as large as the model demands.
    let min_remaining = (config.gnss_min_satellites as usize).max(FIT_UNKNOWNS + 1);
    let mut first = true;
    loop {
        let (sse, w) = residual_test(obs, mask)?;
        let threshold = threshold_for(m, config)?;
        if first {
            result.initial_statistic = sse;
            result.fault_detected = sse > threshold;
            first = false;
        }
        result.statistic = sse;
        result.threshold = threshold;
        if sse <= threshold {
            result.consistent = true;
            break;
        }
        if m - 1 < min_remaining {
            result.too_few = true;
            break;
        }
        // Exclude the satellite with the largest |w|: removing it lowers the SSE by exactly w^2.
        let mut worst = 0;
        let mut worst_w = -1.0;
        for (i, wi) in w.iter().enumerate().take(obs.len()) {
            if mask & (1u64 << i) != 0 && wi.abs() > worst_w {
                worst_w = wi.abs();
                worst = i;
            }
        }
        mask &= !(1u64 << worst);
        m -= 1;
        result.excluded_mask |= 1u64 << worst;
        result.excluded_count += 1;
    }
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_from_az_el(az_deg: f64, el_deg: f64) -> [f64; 3] {
        let (az, el) = (az_deg.to_radians(), el_deg.to_radians());
        [
            libm::cos(el) * libm::sin(az),
            libm::cos(el) * libm::cos(az),
            libm::sin(el),
        ]
    }

    fn geometry() -> [PseudorangeResidual; 8] {
        let az_el = [
            (0.0, 80.0),
            (40.0, 35.0),
            (95.0, 20.0),
            (150.0, 50.0),
            (200.0, 15.0),
            (250.0, 40.0),
            (300.0, 25.0),
            (340.0, 60.0),
        ];
        let mut out = [PseudorangeResidual {
            id: 0,
            line_of_sight: [0.0, 0.0, 1.0],
            innovation: 0.0,
            sigma: 1.0,
        }; 8];
        for (i, (az, el)) in az_el.iter().enumerate() {
            out[i].id = i as u8 + 1;
            out[i].line_of_sight = unit_from_az_el(*az, *el);
        }
        out
    }

    /// Innovations that a position + clock offset explains exactly give SSE 0 (the fit
    /// absorbs them); the test passes with no exclusion.
    #[test]
    fn common_position_and_clock_offset_is_consistent() {
        let mut obs = geometry();
        let (dp, clk) = ([12.0, -7.0, 3.0], 250.0);
        for o in obs.iter_mut() {
            o.innovation = o
                .line_of_sight
                .iter()
                .zip(dp)
                .map(|(u, d)| u * d)
                .sum::<f64>()
                + clk;
        }
        let r = detect_and_exclude(&obs, &IntegrityConfig::default()).unwrap();
        assert!(r.statistic < 1e-12, "{}", r.statistic);
        assert!(r.consistent && !r.fault_detected && r.excluded_count == 0);
    }

    /// The w-test identity: excluding satellite i lowers the SSE by exactly w_i^2 (an
    /// independent re-fit is the oracle).
    #[test]
    fn exclusion_lowers_sse_by_w_squared() {
        let mut obs = geometry();
        let noise = [0.3, -1.1, 0.7, 0.2, -0.4, 1.5, -0.8, 0.1];
        for (o, n) in obs.iter_mut().zip(noise) {
            o.innovation = n;
        }
        let full = (1u64 << obs.len()) - 1;
        let (sse, w) = residual_test(&obs, full).unwrap();
        for i in 0..obs.len() {
            let (sse_without, _) = residual_test(&obs, full & !(1u64 << i)).unwrap();
            assert!(
                (sse - sse_without - w[i] * w[i]).abs() < 1e-9,
                "satellite {i}"
            );
        }
    }

    #[test]
    fn a_step_fault_is_excluded_and_the_rest_is_kept() {
        let mut obs = geometry();
        let noise = [0.3, -1.1, 0.7, 0.2, -0.4, 1.5, -0.8, 0.1];
        for (o, n) in obs.iter_mut().zip(noise) {
            o.innovation = 0.5 * n;
        }
        obs[3].innovation += 50.0;
        let r = detect_and_exclude(&obs, &IntegrityConfig::default()).unwrap();
        assert!(r.fault_detected && r.consistent);
        assert_eq!(r.excluded_mask, 1 << 3);
        assert!(!r.usable(3) && r.usable(0));
    }

    #[test]
    fn too_few_satellites_stop_exclusion() {
        let mut obs = geometry();
        obs[0].innovation = 80.0;
        // Five satellites with a fault: it is detected, but excluding one would leave 4 <
        // gnss_min_satellites = 5, so nothing is excluded and the epoch stays unresolved.
        let r = detect_and_exclude(&obs[..5], &IntegrityConfig::default()).unwrap();
        assert!(r.fault_detected && !r.consistent && r.too_few, "{r:?}");
        assert_eq!(r.excluded_count, 0);
        // Four satellites cannot be tested at all.
        let r = detect_and_exclude(&obs[..4], &IntegrityConfig::default()).unwrap();
        assert!(r.too_few && !r.consistent && !r.fault_detected);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut obs = geometry();
        obs[2].innovation = f64::NAN;
        let c = IntegrityConfig::default();
        assert_eq!(detect_and_exclude(&obs, &c), Err(IntegrityError::NonFinite));
        let mut obs = geometry();
        obs[2].sigma = 0.0;
        assert_eq!(
            detect_and_exclude(&obs, &c),
            Err(IntegrityError::OutOfRange)
        );
        let mut obs = geometry();
        obs[2].line_of_sight = [1.0, 1.0, 0.0];
        assert_eq!(
            detect_and_exclude(&obs, &c),
            Err(IntegrityError::OutOfRange)
        );
        // All satellites in one direction: position and clock are not determined.
        let mut obs = geometry();
        for o in obs.iter_mut() {
            o.line_of_sight = [0.0, 0.0, 1.0];
        }
        assert_eq!(
            detect_and_exclude(&obs, &c),
            Err(IntegrityError::SingularGeometry)
        );
    }
}
