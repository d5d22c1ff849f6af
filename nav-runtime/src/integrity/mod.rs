//! Integrity monitoring around a generated filter: per-measurement gate statistics, GNSS fault
//! detection and exclusion per epoch ([`raim`]), rejection of landmarks on moving objects by
//! track consistency ([`motion`]), a horizontal protection level from the covariance, and
//! status flags a flight controller can act on. Thresholds come from the model's integrity
//! settings, mirrored here by [`IntegrityConfig`].

// Negated comparisons are deliberate: a NaN must fail every range check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod chi_square;
pub mod motion;
pub mod raim;

#[cfg(test)]
mod fault_tests;

pub use chi_square::{
    chi_square_upper_quantile, chi_square_upper_tail, normal_upper_quantile, regularized_gamma_q,
};
pub use motion::{LandmarkCandidate, MotionMonitor, ScreenReport};
pub use raim::{detect_and_exclude, FdeResult, PseudorangeResidual, MAX_SATELLITES};

use crate::filter::{ErrorStateFilter, Outcome};
use crate::math::Real;

/// Why an integrity computation was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntegrityError {
    /// An input was NaN or infinite.
    NonFinite,
    /// An input or setting outside its valid range (probability not in (0, 1), sigma not
    /// positive, line of sight not a unit vector, degrees of freedom out of range...).
    OutOfRange,
    /// An iteration (incomplete gamma, quantile) did not converge.
    NoConvergence,
    /// The satellites of an epoch do not determine position and clock.
    SingularGeometry,
    /// More measurements than the fixed-size buffers hold.
    TooManyMeasurements,
    /// A covariance entry was missing (index out of the filter's range) or not positive.
    BadCovariance,
}

impl core::fmt::Display for IntegrityError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::NonFinite => "an integrity input was NaN or infinite",
            Self::OutOfRange => "an integrity input or setting is out of range",
            Self::NoConvergence => "an integrity iteration did not converge",
            Self::SingularGeometry => "the satellites do not determine position and clock",
            Self::TooManyMeasurements => "more measurements than the buffers hold",
            Self::BadCovariance => "the covariance entry is missing or not positive",
        })
    }
}

impl core::error::Error for IntegrityError {}

/// The model's integrity settings: every threshold the monitors use. It mirrors
/// `nav_model::IntegritySettings` field for field, and [`Default`] (= [`Self::DEFAULT`])
/// reproduces that type's defaults, so a generated filter crate can emit its model's settings as
/// a `const` of this type.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IntegrityConfig {
    /// Probability of false alarm of the per-epoch GNSS residual test.
    pub gnss_false_alarm: f64,
    /// Fewest satellites fault exclusion may leave.
    pub gnss_min_satellites: u32,
    /// Probability of missed detection behind the horizontal protection level.
    pub missed_detection: f64,
    /// Horizontal alert limit, m: a protection level above it raises
    /// [`StatusFlags::HPL_EXCEEDED`].
    pub horizontal_alert_limit_m: f64,
    /// Share of an epoch's measurements the per-measurement gate may reject before
    /// [`StatusFlags::GATE_REJECTIONS_HIGH`] is raised.
    pub gate_reject_share_alarm: f64,
    /// Frames a landmark track must be seen (and consistent) over before it is used.
    pub landmark_min_track: u32,
    /// Largest share of an epoch's landmark measurements that may be rejected on track
    /// consistency grounds alone; beyond it the most consistent flagged ones are kept.
    pub landmark_max_reject_share: f64,
    /// Fewest landmark measurements per epoch the filter needs; fewer raises
    /// [`StatusFlags::VISION_DEGRADED`].
    pub landmark_min_used: u32,
    /// Frames of track history the moving-object test uses (at least 3; a monitor keeps at
    /// most its `W`).
    pub landmark_window: u32,
    /// Standard deviation of one apparent ground position of a landmark, per horizontal axis,
    /// m (image noise times range over focal length, plus the INS's frame-to-frame noise).
    pub landmark_ground_sigma_m: f64,
    /// False-alarm probability of each of the two moving-object tests per track and frame.
    pub landmark_false_alarm: f64,
}

impl IntegrityConfig {
    /// The defaults of `nav_model::IntegritySettings`, usable in `const` context.
    pub const DEFAULT: Self = Self {
        gnss_false_alarm: 1e-5,
        gnss_min_satellites: 5,
        missed_detection: 1e-7,
        horizontal_alert_limit_m: 40.0,
        gate_reject_share_alarm: 0.5,
        landmark_min_track: 3,
        landmark_max_reject_share: 0.5,
        landmark_min_used: 3,
        landmark_window: 10,
        landmark_ground_sigma_m: 0.5,
        landmark_false_alarm: 1e-3,
    };
}

impl Default for IntegrityConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl IntegrityConfig {
    /// Check every setting: probabilities in `(0, 0.5)`, shares in `[0, 1]`, at least 5
    /// satellites (a residual test needs one redundant satellite), a track length >= 1, a
    /// window of at least 3 frames (a velocity fit needs three), a positive alert limit and
    /// ground sigma.
    pub fn validate(&self) -> Result<(), IntegrityError> {
        let probabilities = [
            self.gnss_false_alarm,
            self.missed_detection,
            self.landmark_false_alarm,
        ];
        let shares = [self.landmark_max_reject_share, self.gate_reject_share_alarm];
        let positive = [self.horizontal_alert_limit_m, self.landmark_ground_sigma_m];
        if !probabilities
            .iter()
            .chain(&shares)
            .chain(&positive)
            .all(|p| p.is_finite())
        {
            return Err(IntegrityError::NonFinite);
        }
        let ok = probabilities.iter().all(|p| *p > 0.0 && *p < 0.5)
            && shares.iter().all(|s| (0.0..=1.0).contains(s))
            && positive.iter().all(|v| *v > 0.0)
            && self.gnss_min_satellites >= 5
            && self.landmark_min_track >= 1
            && self.landmark_window >= 3;
        if ok {
            Ok(())
        } else {
            Err(IntegrityError::OutOfRange)
        }
    }

    /// The protection-level multiplier `K` for the missed-detection probability: the two-sided
    /// normal quantile, `P(|Z| > K) = missed_detection` (5.33 for the default 1e-7).
    pub fn protection_factor(&self) -> Result<f64, IntegrityError> {
        self.validate()?;
        normal_upper_quantile(0.5 * self.missed_detection)
    }
}

/// Status flags a flight controller can act on, as bits of a `u32` (stable values: they go
/// over telemetry links).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StatusFlags(pub u32);

impl StatusFlags {
    /// Fewer usable satellites than `gnss_min_satellites`, or a fault that could not be
    /// resolved: GNSS is in use but not trustworthy on its own.
    pub const GNSS_DEGRADED: u32 = 1 << 0;
    /// At least one satellite was excluded by fault detection this epoch.
    pub const GNSS_FAULT_EXCLUDED: u32 = 1 << 1;
    /// No GNSS measurement was used this epoch.
    pub const NO_GNSS: u32 = 1 << 2;
    /// A detected GNSS fault could not be isolated (too few satellites); the epoch was not used.
    pub const GNSS_FAULT_UNRESOLVED: u32 = 1 << 3;
    /// Fewer landmark measurements were used than the filter needs, or the reject cap was hit.
    pub const VISION_DEGRADED: u32 = 1 << 4;
    /// At least one landmark track was rejected as a moving object.
    pub const LANDMARK_MOVING_REJECTED: u32 = 1 << 5;
    /// The horizontal protection level exceeds the alert limit.
    pub const HPL_EXCEEDED: u32 = 1 << 6;
    /// The filter reported a non-finite or non-positive result (diverged): do not trust it.
    pub const FILTER_DIVERGED: u32 = 1 << 7;
    /// The per-measurement gate rejected more than `gate_reject_share_alarm` of this epoch's
    /// measurements.
    pub const GATE_REJECTIONS_HIGH: u32 = 1 << 8;

    /// No flag set.
    pub const fn empty() -> Self {
        Self(0)
    }
    /// Whether every bit of `flag` is set.
    pub const fn contains(self, flag: u32) -> bool {
        self.0 & flag == flag
    }
    /// Set the bits of `flag`.
    pub fn insert(&mut self, flag: u32) {
        self.0 |= flag;
    }
    /// The raw bits.
    pub const fn bits(self) -> u32 {
        self.0
    }
}

/// Counts of the per-measurement gate over one epoch (or any window the caller chooses).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GateCounters {
    /// Measurements the gate accepted.
    pub accepted: u32,
    /// Measurements the gate rejected.
    pub rejected: u32,
    /// Sum of the accepted measurements' NIS.
    pub accepted_nis_sum: f64,
    /// Sum of the accepted measurements' degrees of freedom (for the average NIS per dof).
    pub accepted_dof: u32,
    /// Largest NIS seen (accepted or not).
    pub max_nis: f64,
}

impl GateCounters {
    /// Record one filter outcome.
    pub fn record<T: Real, const D: usize>(&mut self, outcome: &Outcome<T, D>) {
        let nis = outcome.nis.to_f64();
        if outcome.accepted {
            self.accepted += 1;
            self.accepted_nis_sum += nis;
            self.accepted_dof += D as u32;
        } else {
            self.rejected += 1;
        }
        if nis > self.max_nis {
            self.max_nis = nis;
        }
    }
    /// Mean NIS per degree of freedom of the accepted measurements (≈ 1 for a consistent
    /// filter), `None` before any.
    pub fn mean_nis_per_dof(&self) -> Option<f64> {
        (self.accepted_dof > 0).then(|| self.accepted_nis_sum / self.accepted_dof as f64)
    }
    /// Share of rejected measurements (0 when none was seen).
    pub fn reject_share(&self) -> f64 {
        let total = self.accepted + self.rejected;
        if total == 0 {
            0.0
        } else {
            self.rejected as f64 / total as f64
        }
    }
}

/// Horizontal protection level `K * sqrt(lambda_max)` from the 2x2 horizontal position
/// covariance `[[p_ee, p_en], [p_en, p_nn]]` (m^2): `lambda_max` is the semi-major axis
/// variance of the error ellipse.
///
/// Errors: non-finite input, `k` not positive, or a covariance that is not positive
/// semi-definite.
pub fn horizontal_protection_level(
    p_ee: f64,
    p_en: f64,
    p_nn: f64,
    k: f64,
) -> Result<f64, IntegrityError> {
    if ![p_ee, p_en, p_nn, k].iter().all(|v| v.is_finite()) {
        return Err(IntegrityError::NonFinite);
    }
    if k <= 0.0 {
        return Err(IntegrityError::OutOfRange);
    }
    if p_ee < 0.0 || p_nn < 0.0 || p_en * p_en > p_ee * p_nn * (1.0 + 1e-12) {
        return Err(IntegrityError::BadCovariance);
    }
    let mean = 0.5 * (p_ee + p_nn);
    let half_diff = 0.5 * (p_ee - p_nn);
    let lambda_max = mean + libm::sqrt(half_diff * half_diff + p_en * p_en);
    Ok(k * libm::sqrt(lambda_max))
}

/// [`horizontal_protection_level`] read from a filter's covariance, with the east and north
/// position-error states at `east` and `north` (see [`state_index`]).
pub fn filter_horizontal_protection_level<F: ErrorStateFilter>(
    filter: &F,
    east: usize,
    north: usize,
    k: f64,
) -> Result<f64, IntegrityError> {
    let get = |i, j| {
        filter
            .covariance(i, j)
            .map(|v| v.to_f64())
            .ok_or(IntegrityError::BadCovariance)
    };
    horizontal_protection_level(get(east, east)?, get(east, north)?, get(north, north)?, k)
}

/// Index of the state called `name` in `names` (a filter's `STATE_NAMES`).
pub fn state_index(names: &[&str], name: &str) -> Option<usize> {
    names.iter().position(|n| *n == name)
}

/// What happened in one epoch, for [`epoch_status`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpochSummary {
    /// The epoch's GNSS fault detection result, `None` when no satellite was received.
    pub gnss: Option<FdeResult>,
    /// Satellites received (before exclusion).
    pub satellites: usize,
    /// Pseudoranges the filter accepted.
    pub gnss_used: usize,
    /// Landmark measurements the filter accepted (compared with `landmark_min_used`; an
    /// epoch without camera frames should report `vision: None` and is not judged).
    pub landmarks_used: usize,
    /// The landmark screening report, if landmarks were screened.
    pub vision: Option<ScreenReport>,
    /// Gate statistics of the epoch's updates.
    pub gate: GateCounters,
    /// The horizontal protection level, m (`None` if not computed), compared with
    /// `horizontal_alert_limit_m`.
    pub hpl: Option<f64>,
    /// A filter call returned `Diverged` or `NotPositive` this epoch.
    pub filter_failed: bool,
}

/// The status flags of an epoch.
pub fn epoch_status(summary: &EpochSummary, config: &IntegrityConfig) -> StatusFlags {
    let mut flags = StatusFlags::empty();
    if summary.gnss_used == 0 {
        flags.insert(StatusFlags::NO_GNSS);
    }
    if let Some(fde) = summary.gnss {
        if fde.excluded_count > 0 {
            flags.insert(StatusFlags::GNSS_FAULT_EXCLUDED);
        }
        if fde.fault_detected && !fde.consistent {
            flags.insert(StatusFlags::GNSS_FAULT_UNRESOLVED | StatusFlags::GNSS_DEGRADED);
        }
    }
    if summary.satellites > 0 && summary.gnss_used < config.gnss_min_satellites as usize {
        flags.insert(StatusFlags::GNSS_DEGRADED);
    }
    if let Some(v) = summary.vision {
        if summary.landmarks_used < config.landmark_min_used as usize {
            flags.insert(StatusFlags::VISION_DEGRADED);
        }
        if v.rejected > 0 {
            flags.insert(StatusFlags::LANDMARK_MOVING_REJECTED);
        }
        if v.kept_by_cap > 0 {
            flags.insert(StatusFlags::VISION_DEGRADED);
        }
    }
    if summary.gate.reject_share() > config.gate_reject_share_alarm {
        flags.insert(StatusFlags::GATE_REJECTIONS_HIGH);
    }
    match summary.hpl {
        Some(hpl) if !(hpl <= config.horizontal_alert_limit_m) => {
            flags.insert(StatusFlags::HPL_EXCEEDED)
        }
        _ => {}
    }
    if summary.filter_failed {
        flags.insert(StatusFlags::FILTER_DIVERGED);
    }
    flags
}

#[cfg(test)]
mod tests {
    use super::*;

    /// HPL of a diagonal covariance is K times the larger sigma; a rotated ellipse gives the
    /// same HPL as its principal axes (eigenvalues are rotation-invariant).
    #[test]
    fn hpl_uses_the_semi_major_axis() {
        let k = IntegrityConfig::default().protection_factor().unwrap();
        assert!((k - 5.326_724).abs() < 1e-5);
        let hpl = horizontal_protection_level(4.0, 0.0, 9.0, k).unwrap();
        assert!((hpl - 3.0 * k).abs() < 1e-12);
        let (a, b, th): (f64, f64, f64) = (16.0, 1.0, 0.7);
        let (c, s) = (th.cos(), th.sin());
        let p_ee = a * c * c + b * s * s;
        let p_nn = a * s * s + b * c * c;
        let p_en = (a - b) * c * s;
        let hpl = horizontal_protection_level(p_ee, p_en, p_nn, 1.0).unwrap();
        assert!((hpl - 4.0).abs() < 1e-12);
        assert_eq!(
            horizontal_protection_level(1.0, 2.0, 1.0, 1.0),
            Err(IntegrityError::BadCovariance)
        );
        assert_eq!(
            horizontal_protection_level(f64::NAN, 0.0, 1.0, 1.0),
            Err(IntegrityError::NonFinite)
        );
    }

    #[test]
    fn config_validation() {
        assert!(IntegrityConfig::default().validate().is_ok());
        let d = IntegrityConfig::default();
        let bad = [
            IntegrityConfig {
                gnss_false_alarm: 0.0,
                ..d
            },
            IntegrityConfig {
                landmark_max_reject_share: 1.5,
                ..d
            },
            IntegrityConfig {
                gnss_min_satellites: 4,
                ..d
            },
            IntegrityConfig {
                landmark_min_track: 0,
                ..d
            },
            IntegrityConfig {
                landmark_window: 2,
                ..d
            },
            IntegrityConfig {
                landmark_ground_sigma_m: 0.0,
                ..d
            },
            IntegrityConfig {
                landmark_false_alarm: 0.6,
                ..d
            },
            IntegrityConfig {
                horizontal_alert_limit_m: -1.0,
                ..d
            },
            IntegrityConfig {
                gate_reject_share_alarm: 1.5,
                ..d
            },
        ];
        for c in bad {
            assert_eq!(c.validate(), Err(IntegrityError::OutOfRange), "{c:?}");
        }
        let c = IntegrityConfig {
            missed_detection: f64::INFINITY,
            ..d
        };
        assert_eq!(c.validate(), Err(IntegrityError::NonFinite));
    }

    #[test]
    fn gate_counters_and_flags() {
        let mut g = GateCounters::default();
        let ok = Outcome::<f64, 1> {
            innovation: [1.0],
            variance: [1.0],
            nis: 1.0,
            accepted: true,
        };
        let bad = Outcome::<f64, 1> {
            nis: 90.0,
            accepted: false,
            ..ok
        };
        g.record(&ok);
        g.record(&ok);
        g.record(&bad);
        assert_eq!((g.accepted, g.rejected), (2, 1));
        assert_eq!(g.mean_nis_per_dof(), Some(1.0));
        assert_eq!(g.max_nis, 90.0);
        let summary = EpochSummary {
            satellites: 8,
            gnss_used: 4,
            landmarks_used: 1,
            vision: Some(ScreenReport::default()),
            gate: g,
            hpl: Some(60.0),
            ..Default::default()
        };
        let f = epoch_status(&summary, &IntegrityConfig::default());
        assert!(f.contains(StatusFlags::GNSS_DEGRADED));
        assert!(f.contains(StatusFlags::VISION_DEGRADED));
        assert!(f.contains(StatusFlags::HPL_EXCEEDED));
        assert!(!f.contains(StatusFlags::NO_GNSS));
        assert!(!f.contains(StatusFlags::FILTER_DIVERGED));
        let quiet = EpochSummary {
            satellites: 8,
            gnss_used: 8,
            hpl: Some(10.0),
            ..Default::default()
        };
        assert_eq!(
            epoch_status(&quiet, &IntegrityConfig::default()),
            StatusFlags::empty()
        );
        // A NaN HPL is never "within the limit".
        let nan = EpochSummary {
            hpl: Some(f64::NAN),
            ..quiet
        };
        assert!(epoch_status(&nan, &IntegrityConfig::default()).contains(StatusFlags::HPL_EXCEEDED));
    }

    /// The flags follow the configured thresholds, not constants: the alert limit, the gate
    /// alarm share and the landmark minimum move the decisions.
    #[test]
    fn flags_follow_the_configured_thresholds() {
        let d = IntegrityConfig::default();
        let mut gate = GateCounters::default();
        let ok = Outcome::<f64, 2> {
            innovation: [0.0; 2],
            variance: [1.0; 2],
            nis: 1.0,
            accepted: true,
        };
        gate.record(&ok);
        gate.record(&ok);
        gate.record(&Outcome {
            accepted: false,
            ..ok
        }); // one third rejected
        let summary = EpochSummary {
            satellites: 8,
            gnss_used: 8,
            landmarks_used: 4,
            vision: Some(ScreenReport::default()),
            gate,
            hpl: Some(30.0),
            ..Default::default()
        };
        assert_eq!(epoch_status(&summary, &d), StatusFlags::empty());
        let strict = IntegrityConfig {
            horizontal_alert_limit_m: 25.0,
            gate_reject_share_alarm: 0.25,
            landmark_min_used: 5,
            ..d
        };
        let f = epoch_status(&summary, &strict);
        assert!(f.contains(StatusFlags::HPL_EXCEEDED));
        assert!(f.contains(StatusFlags::GATE_REJECTIONS_HIGH));
        assert!(f.contains(StatusFlags::VISION_DEGRADED));
        // Without camera frames (`vision: None`) the landmark minimum is not judged.
        let no_camera = EpochSummary {
            vision: None,
            landmarks_used: 0,
            ..summary
        };
        assert!(!epoch_status(&no_camera, &strict).contains(StatusFlags::VISION_DEGRADED));
    }
}
