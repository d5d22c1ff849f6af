//! Replay of a navlog ([`crate::log`]) through a [`Navigator`]: the records go into the
//! navigator exactly as the simulator's closed loop feeds its sensor events (IMU increments,
//! altimeter, GNSS epochs, camera frames), so that firmware, `navsynth replay` and tests run
//! one code path. Zero-allocation, `no_std`.
//!
//! What the log holds (initial INS state, clock, origin, GNSS prediction settings, landmark
//! mode, camera mount) comes from its header; what belongs to the filter and the integrity
//! design (filter period, integrity thresholds, state indices, screen settings) from
//! [`ReplaySettings`]. Truth records are compared with the nominal solution when they
//! arrive (horizontal error in [`ReplayCounts`]).
//!
//! A log whose header gives the initial clock with sigmas (a first fix) should start the
//! filter with that clock prior: [`apply_clock_prior`] on the generated filter's initial
//! packed covariance, then `Filter::from_parts`. f32 filters need it: from the shipped
//! models' 1e5 m clock sigma (P = 1e10 m^2) the first pseudorange update shrinks P to ~10 m^2,
//! which 7 digits cannot represent (the first update fails with a non-positive innovation
//! variance, measured on the cortex-m7 filter); tests/f32_stability.rs starts its f32 filter
//! from a warmed-up f64 one for the same reason.

use crate::filter::{GnssFilter, InsErrorFilter, LandmarkFilter, NavSnapshot};
use crate::geodesy::{ecef_to_enu, geodetic_to_ecef, Geodetic};
use crate::gnss::satellite_at_transmit_from_pseudorange;
use crate::integrity::IntegrityConfig;
use crate::landmarks::LandmarkMap;
use crate::log::{Header, LogError, LogErrorKind, LogReader, Record, SatelliteSource, TruthRecord};
use crate::math::Real;
use crate::navigator::{
    FrameReport, GnssObservation, GnssReport, ImageObservation, NavError, Navigator,
    NavigatorConfig, MAX_OBSERVATIONS, MAX_SATELLITES,
};
use crate::rest::RestThresholds;

/// The navigator settings a log does not carry: they belong to the filter and the
/// integrity design.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplaySettings {
    /// Filter (predict) period, s.
    pub filter_period_s: f64,
    /// Integrity thresholds (the generated filter's `INTEGRITY`).
    pub integrity: IntegrityConfig,
    /// Run GNSS fault detection and exclusion.
    pub gnss_fde: bool,
    /// Screen landmarks for moving objects.
    pub screen_landmarks: bool,
    /// Landmark tracks unseen for more frames than this are recycled.
    pub max_unseen_frames: u32,
    /// First landmark error state and states per slot (`None`: no landmarks).
    pub landmark_states: Option<(usize, usize)>,
    /// East and north position error states.
    pub position_states: [usize; 2],
    /// Camera lever arm, body axes, m (the model's camera block).
    pub camera_lever_m: [f64; 3],
    /// Map building by triangulation (minimum parallax, rad); `None`: on the terrain.
    pub triangulation_min_parallax_rad: Option<f64>,
    /// Zero-velocity updates at rest; `None`: never.
    pub rest_detection: Option<RestThresholds>,
}

impl ReplaySettings {
    /// The settings of the simulator's closed loop (10 Hz, FDE and screen on, tracks
    /// recycled after 5 unseen frames) for a filter with these integrity thresholds and
    /// state indices.
    pub fn closed_loop(
        integrity: IntegrityConfig,
        position_states: [usize; 2],
        landmark_states: Option<(usize, usize)>,
    ) -> Self {
        Self {
            filter_period_s: 0.1,
            integrity,
            gnss_fde: true,
            screen_landmarks: true,
            max_unseen_frames: 5,
            landmark_states,
            position_states,
            camera_lever_m: [0.0; 3],
            triangulation_min_parallax_rad: None,
            rest_detection: None,
        }
    }

    /// The navigator configuration for a log with `header`.
    pub fn navigator_config(&self, header: &Header) -> NavigatorConfig {
        NavigatorConfig {
            filter_period_s: self.filter_period_s,
            origin_ecef: header.origin_ecef,
            prediction: header.prediction,
            integrity: self.integrity,
            pseudorange_sigma_m: header.pseudorange_sigma_m,
            gnss_fde: self.gnss_fde,
            landmark_mode: header.landmark_mode,
            camera_to_body: header.camera_to_body,
            max_unseen_frames: self.max_unseen_frames,
            landmark_states: self.landmark_states,
            position_states: self.position_states,
            screen_landmarks: self.screen_landmarks,
            camera_lever_m: self.camera_lever_m,
            triangulation_min_parallax_rad: self.triangulation_min_parallax_rad,
            rest_detection: self.rest_detection,
        }
    }
}

/// Why a clock prior could not be applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BadClockStates;

/// Sets the clock states `clock_states` (offset, drift) of packed covariance `p` (entry
/// `(i, j)` at `cov_index(i, j)`, `n_states` states) to the variances of `sigma` (m, m/s),
/// uncorrelated with every other state: the prior of a first fix.
///
/// Errors (nothing changed): a clock state without a diagonal entry, or a non-finite or
/// non-positive sigma.
pub fn apply_clock_prior<T: Real>(
    p: &mut [T],
    n_states: usize,
    cov_index: fn(usize, usize) -> Option<usize>,
    clock_states: [usize; 2],
    sigma: (f64, f64),
) -> Result<(), BadClockStates> {
    let valid = [sigma.0, sigma.1].iter().all(|s| s.is_finite() && *s > 0.0)
        && clock_states
            .iter()
            .all(|&c| c < n_states && cov_index(c, c).is_some_and(|k| k < p.len()));
    if !valid {
        return Err(BadClockStates);
    }
    for (c, s) in clock_states.into_iter().zip([sigma.0, sigma.1]) {
        for j in 0..n_states {
            if let Some(v) = cov_index(c, j).and_then(|k| p.get_mut(k)) {
                *v = if j == c { T::from_f64(s * s) } else { T::ZERO };
            }
        }
    }
    Ok(())
}

/// Why a record could not be replayed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ReplayErrorKind {
    /// The log is corrupt or truncated there.
    Log(LogErrorKind),
    /// The navigator refused the record (its state is unchanged, see [`NavError`]).
    Navigation(NavError),
    /// A camera track has no terrain height and the header no flat terrain.
    NoTerrain,
}

/// A replay error with the record's index (`None`: the header) and byte offset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplayError {
    /// Record index, `None` for the header.
    pub record: Option<u32>,
    /// Byte offset of the record.
    pub offset: usize,
    /// What went wrong.
    pub kind: ReplayErrorKind,
}

impl From<LogError> for ReplayError {
    fn from(e: LogError) -> Self {
        Self {
            record: e.record,
            offset: e.offset,
            kind: ReplayErrorKind::Log(e.kind),
        }
    }
}

impl core::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.kind {
            ReplayErrorKind::Log(kind) => LogError {
                record: self.record,
                offset: self.offset,
                kind,
            }
            .fmt(f),
            ReplayErrorKind::Navigation(e) => match self.record {
                Some(r) => write!(
                    f,
                    "replay of record {r} (byte {}): the navigator refused it: {e}",
                    self.offset
                ),
                None => write!(f, "replay: the navigator refused the log's header: {e}"),
            },
            ReplayErrorKind::NoTerrain => write!(
                f,
                "replay of record {} (byte {}): a camera track has no terrain height and the \
                 header no flat terrain; write each track's terrain height or a flat terrain",
                self.record.unwrap_or(0),
                self.offset
            ),
        }
    }
}

#[cfg(any(feature = "std", test))]
impl std::error::Error for ReplayError {}

/// What a replay did so far.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReplayCounts {
    /// Records of each kind: IMU, altimeter, GNSS epochs, camera frames, truth, unknown.
    pub imu: u32,
    /// Altimeter records.
    pub altimeter: u32,
    /// GNSS epochs.
    pub gnss_epochs: u32,
    /// Camera frames.
    pub camera_frames: u32,
    /// Truth records.
    pub truth: u32,
    /// Records of unknown kinds (skipped).
    pub unknown: u32,
    /// Filter predictions.
    pub predicts: u32,
    /// Zero-velocity updates accepted (at rest, for models with the measurement).
    pub zero_velocity_accepted: u64,
    /// Pseudorange updates accepted by the gate.
    pub gnss_accepted: u32,
    /// Pseudorange updates rejected by the gate.
    pub gnss_rejected: u32,
    /// Satellites excluded by fault detection.
    pub gnss_excluded: u32,
    /// Satellites dropped: ephemeris not evaluable at the transmit time, or beyond the
    /// navigator's [`MAX_SATELLITES`].
    pub gnss_dropped: u32,
    /// Landmark updates accepted.
    pub landmark_accepted: u32,
    /// Landmark updates rejected by the gate.
    pub landmark_rejected: u32,
    /// Landmark slots initialised.
    pub landmark_initialised: u32,
    /// Tracks banned as moving.
    pub landmark_banned: u32,
    /// Landmarks dropped because their update's innovation covariance was not positive
    /// definite (see `FrameReport::unusable`).
    pub landmark_unusable: u32,
    /// Observations skipped by the landmark manager, or beyond [`MAX_OBSERVATIONS`].
    pub landmark_skipped: u32,
    /// Horizontal error (east, north, m) of the nominal against the last truth record.
    pub last_truth_error_m: Option<(f64, f64)>,
    /// Largest horizontal error (m) against a truth record.
    pub max_truth_error_m: f64,
}

/// What one replayed record did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Step {
    /// An IMU increment; `predicted`: the filter predicted after it.
    Imu {
        /// The filter predicted.
        predicted: bool,
    },
    /// An altimeter sample.
    Altimeter,
    /// A GNSS epoch.
    Gnss(GnssReport),
    /// A camera frame.
    Camera(FrameReport),
    /// A truth record, with the nominal's horizontal error (east, north, m) against it.
    Truth(TruthRecord, (f64, f64)),
    /// A record of an unknown kind, skipped.
    Skipped,
}

/// A navigator driven by a log.
pub struct Replay<'a, F: LandmarkFilter, M, const N: usize> {
    reader: LogReader<'a>,
    navigator: Navigator<F, N>,
    map: M,
    counts: ReplayCounts,
}

impl<'a, F, M, const N: usize> Replay<'a, F, M, N>
where
    F: InsErrorFilter + GnssFilter + LandmarkFilter,
    for<'b> F::Inputs: From<&'b NavSnapshot<F::Real>>,
    M: LandmarkMap<F::Real>,
{
    /// A replay of `log` through `filter` (at its initial covariance), with the landmark
    /// `map` (`NoMap` for map building).
    pub fn new(
        log: &'a [u8],
        filter: F,
        settings: &ReplaySettings,
        map: M,
    ) -> Result<Self, ReplayError> {
        let reader = LogReader::new(log)?;
        let header = *reader.header();
        let navigator = Navigator::new(
            &header.ins_init,
            filter,
            settings.navigator_config(&header),
            header.clock,
        )
        .map_err(|e| ReplayError {
            record: None,
            offset: 0,
            kind: ReplayErrorKind::Navigation(e),
        })?;
        Ok(Self {
            reader,
            navigator,
            map,
            counts: ReplayCounts::default(),
        })
    }

    /// The log's header.
    pub fn header(&self) -> &Header {
        self.reader.header()
    }

    /// The navigator.
    pub fn navigator(&self) -> &Navigator<F, N> {
        &self.navigator
    }

    /// The counts so far.
    pub fn counts(&self) -> &ReplayCounts {
        &self.counts
    }

    /// Replays the next record (`None` at the end of the log). After an error the next call
    /// goes on with the following record (unless the log was truncated there).
    pub fn step(&mut self) -> Option<Result<Step, ReplayError>> {
        let (index, offset) = (self.reader.index(), self.reader.offset());
        let record = match self.reader.next()? {
            Ok(r) => r,
            Err(e) => return Some(Err(e.into())),
        };
        Some(self.apply(&record).map_err(|kind| ReplayError {
            record: Some(index),
            offset,
            kind,
        }))
    }

    /// Replays every remaining record; stops at the first error.
    pub fn run(&mut self) -> Result<ReplayCounts, ReplayError> {
        while let Some(step) = self.step() {
            step?;
        }
        Ok(self.counts)
    }

    fn apply(&mut self, record: &Record<'_>) -> Result<Step, ReplayErrorKind> {
        let nav = |e: NavError| ReplayErrorKind::Navigation(e);
        let c = &mut self.counts;
        match record {
            Record::Imu(r) => {
                let before = self.navigator.predicts();
                self.navigator.imu(&r.increment).map_err(nav)?;
                c.imu += 1;
                let predicted = self.navigator.predicts() != before;
                c.predicts += u32::from(predicted);
                c.zero_velocity_accepted = self.navigator.zero_velocity_updates();
                Ok(Step::Imu { predicted })
            }
            Record::Altimeter(r) => {
                self.navigator
                    .altimeter(r.height_m, r.vertical_speed_mps)
                    .map_err(nav)?;
                c.altimeter += 1;
                Ok(Step::Altimeter)
            }
            Record::Gnss(epoch) => {
                let mut list = [EMPTY_OBSERVATION; MAX_SATELLITES];
                let mut n = 0;
                let mut dropped = 0;
                for s in epoch.satellites() {
                    let satellite = match s.source {
                        SatelliteSource::State(state) => Ok(state),
                        SatelliteSource::Ephemeris(e) => {
                            satellite_at_transmit_from_pseudorange(&e, epoch.tow_s, s.pseudorange_m)
                        }
                    };
                    match (satellite, list.get_mut(n)) {
                        (Ok(satellite), Some(slot)) => {
                            *slot = GnssObservation {
                                satellite,
                                pseudorange_m: s.pseudorange_m,
                                pseudorange_rate_mps: s.pseudorange_rate_mps,
                            };
                            n += 1;
                        }
                        _ => dropped += 1,
                    }
                }
                let r = self.navigator.gnss(&list[..n]).map_err(nav)?;
                c.gnss_epochs += 1;
                c.gnss_accepted += r.accepted as u32;
                c.gnss_rejected += r.rejected as u32;
                c.gnss_excluded += r.excluded as u32;
                c.gnss_dropped += dropped;
                Ok(Step::Gnss(r))
            }
            Record::Camera(frame) => {
                let flat = self.reader.header().flat_terrain_height_m;
                let empty = ImageObservation {
                    track_id: 0,
                    z: [0.0; 2],
                    terrain_height_m: 0.0,
                    terrain_slope: [0.0; 2],
                };
                let mut list = [empty; MAX_OBSERVATIONS];
                let mut n = 0;
                for t in frame.tracks() {
                    let terrain = t
                        .terrain_height_m
                        .or(flat)
                        .ok_or(ReplayErrorKind::NoTerrain)?;
                    if let Some(slot) = list.get_mut(n) {
                        *slot = ImageObservation {
                            track_id: t.track_id,
                            z: t.z,
                            terrain_height_m: terrain,
                            // The log carries heights only: level ground under each track.
                            terrain_slope: [0.0; 2],
                        };
                        n += 1;
                    }
                }
                let beyond = (frame.len() - n) as u32;
                let r = self.navigator.camera(&list[..n], &self.map).map_err(nav)?;
                c.camera_frames += 1;
                c.landmark_accepted += r.accepted as u32;
                c.landmark_rejected += r.rejected as u32;
                c.landmark_initialised += r.initialised as u32;
                c.landmark_banned += r.banned as u32;
                c.landmark_unusable += r.unusable as u32;
                c.landmark_skipped += r.skipped as u32 + beyond;
                Ok(Step::Camera(r))
            }
            Record::Truth(t) => {
                let error = horizontal_error_m(&self.navigator, t).map_err(nav)?;
                c.truth += 1;
                c.last_truth_error_m = Some(error);
                c.max_truth_error_m = c.max_truth_error_m.max(libm::hypot(error.0, error.1));
                Ok(Step::Truth(*t, error))
            }
            Record::Unknown { .. } => {
                c.unknown += 1;
                Ok(Step::Skipped)
            }
        }
    }
}

/// A placeholder for the unused tail of the observation buffer.
const EMPTY_OBSERVATION: GnssObservation = GnssObservation {
    satellite: crate::gnss::SatelliteState {
        prn: 0,
        time_s: 0.0,
        position_ecef_m: crate::math::Vec3::new(0.0, 0.0, 0.0),
        velocity_ecef_mps: crate::math::Vec3::new(0.0, 0.0, 0.0),
        clock_bias_s: 0.0,
        clock_drift_s_per_s: 0.0,
        relativistic_s: 0.0,
        tgd_s: 0.0,
    },
    pseudorange_m: 0.0,
    pseudorange_rate_mps: None,
};

/// East and north error (m) of the navigator's nominal position against `truth`, at the
/// truth's height (horizontal only: the height comes from the altimeter).
fn horizontal_error_m<F, const N: usize>(
    navigator: &Navigator<F, N>,
    truth: &TruthRecord,
) -> Result<(f64, f64), NavError>
where
    F: InsErrorFilter + GnssFilter + LandmarkFilter,
    for<'b> F::Inputs: From<&'b NavSnapshot<F::Real>>,
{
    let s = navigator.solution();
    let at = |latitude_rad, longitude_rad| {
        geodetic_to_ecef(&Geodetic {
            latitude_rad,
            longitude_rad,
            height_m: truth.height_m,
        })
    };
    let d = at(s.latitude, s.longitude)? - at(truth.latitude_rad, truth.longitude_rad)?;
    let enu = ecef_to_enu(d, truth.latitude_rad, truth.longitude_rad);
    Ok((enu.x, enu.y))
}

#[cfg(test)]
mod tests;
