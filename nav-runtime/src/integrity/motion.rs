//! Rejection of landmarks on moving objects without neural networks: track consistency over
//! time. Two signals per landmark slot, over its last `landmark_window` frames:
//! - apparent ground motion: the least-squares velocity of the point where the landmark's ray
//!   meets the terrain, minus the median velocity of all tracked landmarks (the common part is
//!   INS drift, not object motion), tested as chi-square with 2 degrees of freedom;
//! - persistent innovations: the sum of the track's last NIS values, chi-square with `2 n`.
//!
//! A flagged track is rejected, but never more than `landmark_max_reject_share` of the epoch's
//! usable landmarks: beyond that share the most consistent flagged ones are kept, so the filter
//! cannot starve. Every threshold is a field of the model's [`IntegrityConfig`].

// Negated comparisons are deliberate: a NaN must fail every range check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::chi_square::chi_square_upper_quantile;
use super::{IntegrityConfig, IntegrityError};

/// Fewest ground-position samples the velocity fit needs.
const MIN_FIT_SAMPLES: usize = 3;
/// Fewest candidates whose median velocity is taken as the common (INS drift) motion; with
/// fewer, the common motion is taken as zero.
const MIN_CONSENSUS: usize = 3;

/// One landmark measurement offered to the screen in an epoch.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LandmarkCandidate {
    /// The landmark slot.
    pub slot: usize,
    /// Apparent ground position (east, north) in a fixed local frame, m.
    pub ground_position: [f64; 2],
    /// Output: the filter should be updated with this measurement.
    pub use_measurement: bool,
    /// Output: the track is inconsistent (moving); rejected unless the cap kept it.
    pub flagged: bool,
    /// Output: the track is rejected; the caller drops its slot.
    pub rejected: bool,
    /// Output: worst of the two test statistics over its threshold (> 1 means flagged).
    pub score: f64,
}

/// The outcome of screening one epoch's landmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ScreenReport {
    /// Candidates old enough to be used (seen for at least `landmark_min_track` frames).
    pub eligible: usize,
    /// Candidates marked for use.
    pub used: usize,
    /// Candidates rejected as moving.
    pub rejected: usize,
    /// Flagged candidates kept because the reject share was reached.
    pub kept_by_cap: usize,
    /// Candidates too young to be used yet.
    pub young: usize,
}

/// Per-slot history: the last `W` (time, east, north) samples and the last `W` NIS values.
#[derive(Clone, Copy, Debug)]
struct SlotHistory<const W: usize> {
    samples: [[f64; 3]; W],
    sample_count: usize,
    nis: [f64; W],
    nis_count: usize,
    frames_seen: u32,
}

impl<const W: usize> SlotHistory<W> {
    const EMPTY: Self = Self {
        samples: [[0.0; 3]; W],
        sample_count: 0,
        nis: [0.0; W],
        nis_count: 0,
        frames_seen: 0,
    };
}

/// Track-consistency monitor for `N` landmark slots with `W` frames of history each (fixed
/// memory, no heap).
#[derive(Clone, Debug)]
pub struct MotionMonitor<const N: usize, const W: usize> {
    slots: [SlotHistory<W>; N],
}

impl<const N: usize, const W: usize> Default for MotionMonitor<N, W> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize, const W: usize> MotionMonitor<N, W> {
    /// An empty monitor.
    pub const fn new() -> Self {
        Self {
            slots: [SlotHistory::EMPTY; N],
        }
    }

    /// Forget slot `slot`'s history (its track ended or was dropped). Out of range: no-op.
    pub fn forget(&mut self, slot: usize) {
        if let Some(s) = self.slots.get_mut(slot) {
            *s = SlotHistory::EMPTY;
        }
    }

    /// Record the NIS of the filter update of `slot` (accepted or gate-rejected).
    ///
    /// Errors: unknown slot or a non-finite / negative NIS (nothing recorded).
    pub fn record_nis(&mut self, slot: usize, nis: f64) -> Result<(), IntegrityError> {
        if !nis.is_finite() {
            return Err(IntegrityError::NonFinite);
        }
        let s = self.slots.get_mut(slot).ok_or(IntegrityError::OutOfRange)?;
        if nis < 0.0 || W == 0 {
            return Err(IntegrityError::OutOfRange);
        }
        s.nis[s.nis_count % W] = nis;
        s.nis_count += 1;
        Ok(())
    }

    /// Frames slot `slot` was screened in since it was last forgotten.
    pub fn frames_seen(&self, slot: usize) -> u32 {
        self.slots.get(slot).map_or(0, |s| s.frames_seen)
    }

    /// Least-squares velocity (east, north) of the slot's last `window` ground samples and
    /// the variance factor `1 / Σ (t - t̄)²`; `None` with too few samples or no time spread.
    fn fit_velocity(&self, slot: usize, window: usize) -> Option<([f64; 2], f64)> {
        let s = &self.slots[slot];
        let n = s.sample_count.min(window).min(W);
        if n < MIN_FIT_SAMPLES {
            return None;
        }
        let newest = s.sample_count;
        let sample = |k: usize| s.samples[(newest - 1 - k) % W];
        let mut mean = [0.0; 3];
        for k in 0..n {
            for (m, v) in mean.iter_mut().zip(sample(k)) {
                *m += v / n as f64;
            }
        }
        let (mut stt, mut ste, mut stn) = (0.0, 0.0, 0.0);
        for k in 0..n {
            let p = sample(k);
            let dt = p[0] - mean[0];
            stt += dt * dt;
            ste += dt * (p[1] - mean[1]);
            stn += dt * (p[2] - mean[2]);
        }
        (stt > 0.0).then(|| ([ste / stt, stn / stt], 1.0 / stt))
    }

    /// Screen one epoch's landmark candidates at time `time_s`: record their ground positions,
    /// test each track, and mark which to use and which to reject.
    ///
    /// Errors (nothing recorded, candidates untouched): non-finite input, a slot out of range
    /// or listed twice, more than 64 candidates, a time not after the slot's previous sample,
    /// or invalid settings.
    pub fn screen(
        &mut self,
        time_s: f64,
        candidates: &mut [LandmarkCandidate],
        config: &IntegrityConfig,
    ) -> Result<ScreenReport, IntegrityError> {
        config.validate()?;
        if !time_s.is_finite() {
            return Err(IntegrityError::NonFinite);
        }
        let window = (config.landmark_window as usize).min(W);
        if window < MIN_FIT_SAMPLES {
            // The monitor's own history is too short for the velocity fit.
            return Err(IntegrityError::OutOfRange);
        }
        if candidates.len() > 64 {
            return Err(IntegrityError::TooManyMeasurements);
        }
        let mut seen: u64 = 0;
        for c in candidates.iter() {
            if !c.ground_position.iter().all(|v| v.is_finite()) {
                return Err(IntegrityError::NonFinite);
            }
            if c.slot >= N || c.slot >= 64 || seen & (1u64 << c.slot) != 0 {
                return Err(IntegrityError::OutOfRange);
            }
            seen |= 1u64 << c.slot;
            let s = &self.slots[c.slot];
            if s.sample_count > 0 && !(time_s > s.samples[(s.sample_count - 1) % W][0]) {
                return Err(IntegrityError::OutOfRange);
            }
        }
        let velocity_threshold = chi_square_upper_quantile(config.landmark_false_alarm, 2)?;
        // All inputs are valid: record.
        for c in candidates.iter() {
            let s = &mut self.slots[c.slot];
            s.samples[s.sample_count % W] = [time_s, c.ground_position[0], c.ground_position[1]];
            s.sample_count += 1;
            s.frames_seen = s.frames_seen.saturating_add(1);
        }
        // Common motion: component-wise median of the fitted velocities.
        let mut ve = [0.0f64; 64];
        let mut vn = [0.0f64; 64];
        let mut fitted = 0;
        for c in candidates.iter() {
            if let Some((v, _)) = self.fit_velocity(c.slot, window) {
                ve[fitted] = v[0];
                vn[fitted] = v[1];
                fitted += 1;
            }
        }
        let common = if fitted >= MIN_CONSENSUS {
            [median(&mut ve[..fitted]), median(&mut vn[..fitted])]
        } else {
            [0.0, 0.0]
        };
        let sigma2 = config.landmark_ground_sigma_m * config.landmark_ground_sigma_m;
        let mut report = ScreenReport::default();
        for c in candidates.iter_mut() {
            let mut score: f64 = 0.0;
            if let Some((v, factor)) = self.fit_velocity(c.slot, window) {
                let (de, dn) = (v[0] - common[0], v[1] - common[1]);
                score = score.max((de * de + dn * dn) / (sigma2 * factor) / velocity_threshold);
            }
            let s = &self.slots[c.slot];
            let n_nis = s.nis_count.min(window);
            if n_nis > 0 {
                let sum: f64 = (0..n_nis).map(|k| s.nis[(s.nis_count - 1 - k) % W]).sum();
                let threshold =
                    chi_square_upper_quantile(config.landmark_false_alarm, 2 * n_nis as u32)?;
                score = score.max(sum / threshold);
            }
            c.score = score;
            c.flagged = score > 1.0;
            c.rejected = false;
            c.use_measurement = false;
            if s.frames_seen < config.landmark_min_track {
                report.young += 1;
            } else {
                report.eligible += 1;
                c.use_measurement = true;
            }
        }
        // Reject flagged eligible candidates, worst first, up to the share.
        let allowed =
            libm::floor(config.landmark_max_reject_share * report.eligible as f64) as usize;
        loop {
            let worst = candidates
                .iter_mut()
                .filter(|c| c.use_measurement && c.flagged)
                .max_by(|a, b| a.score.total_cmp(&b.score));
            match worst {
                Some(c) if report.rejected < allowed => {
                    c.use_measurement = false;
                    c.rejected = true;
                    report.rejected += 1;
                }
                _ => break,
            }
        }
        report.kept_by_cap = candidates
            .iter()
            .filter(|c| c.use_measurement && c.flagged)
            .count();
        report.used = candidates.iter().filter(|c| c.use_measurement).count();
        Ok(report)
    }
}

/// Median of a non-empty slice (sorts it in place; insertion sort: at most 64 entries).
fn median(values: &mut [f64]) -> f64 {
    for i in 1..values.len() {
        let mut j = i;
        while j > 0 && values[j - 1] > values[j] {
            values.swap(j - 1, j);
            j -= 1;
        }
    }
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tests' settings: 10 frames, 0.4 m ground noise, 1e-3 false alarms.
    fn config() -> IntegrityConfig {
        IntegrityConfig {
            landmark_window: 10,
            landmark_ground_sigma_m: 0.4,
            landmark_false_alarm: 1e-3,
            ..IntegrityConfig::DEFAULT
        }
    }

    /// Ten tracks share a common drift (INS error growth); three move on their own at
    /// 2-3 m/s. After the window fills, exactly the movers are rejected.
    #[test]
    fn movers_are_rejected_and_common_drift_is_not() {
        let mut mon = MotionMonitor::<10, 10>::new();
        let config = config();
        let own_velocity = |slot: usize| match slot {
            2 => [2.0, 0.0],
            5 => [0.0, -2.5],
            8 => [1.5, 2.0],
            _ => [0.0, 0.0],
        };
        let mut rng = crate::testing::SplitMix64::new(7);
        let mut last = ScreenReport::default();
        let mut cands = [LandmarkCandidate::default(); 10];
        for frame in 0..12 {
            let t = frame as f64 * 0.1;
            for (slot, c) in cands.iter_mut().enumerate() {
                let v = own_velocity(slot);
                let drift = [0.8 * t, -0.5 * t]; // common: INS drift
                c.slot = slot;
                c.ground_position = [
                    10.0 * slot as f64 + v[0] * t + drift[0] + 0.4 * rng.gaussian(),
                    -5.0 * slot as f64 + v[1] * t + drift[1] + 0.4 * rng.gaussian(),
                ];
            }
            last = mon.screen(t, &mut cands, &config).unwrap();
        }
        assert_eq!(last.rejected, 3, "{last:?}");
        for c in &cands {
            let mover = matches!(c.slot, 2 | 5 | 8);
            assert_eq!(c.rejected, mover, "slot {} score {}", c.slot, c.score);
            assert_eq!(c.use_measurement, !mover);
        }
    }

    /// When most tracks are flagged, only the share is rejected and the most consistent
    /// flagged tracks are kept.
    #[test]
    fn reject_share_caps_rejections_and_keeps_the_best() {
        let mut mon = MotionMonitor::<4, 8>::new();
        let config = config(); // share 0.5
        let mut cands = [LandmarkCandidate::default(); 4];
        for frame in 0..6 {
            let t = frame as f64 * 0.1;
            for (slot, c) in cands.iter_mut().enumerate() {
                c.slot = slot;
                c.ground_position = [0.0, 0.0];
            }
            mon.screen(t, &mut cands, &config).unwrap();
            // Slots 1..4 keep large innovations, growing with the slot number.
            for slot in 1..4 {
                mon.record_nis(slot, 20.0 * slot as f64).unwrap();
            }
            mon.record_nis(0, 1.0).unwrap();
        }
        let report = mon.screen(0.6, &mut cands, &config).unwrap();
        assert_eq!(report.eligible, 4);
        assert_eq!(report.rejected, 2);
        assert_eq!(report.kept_by_cap, 1);
        assert_eq!(report.used, 2);
        assert!(cands[3].rejected && cands[2].rejected);
        assert!(cands[1].use_measurement && cands[1].flagged);
        assert!(cands[0].use_measurement && !cands[0].flagged);
    }

    #[test]
    fn young_tracks_are_not_used_and_bad_input_changes_nothing() {
        let mut mon = MotionMonitor::<4, 8>::new();
        let config = config();
        let mut c = [LandmarkCandidate {
            slot: 1,
            ..Default::default()
        }];
        let r = mon.screen(0.0, &mut c, &config).unwrap();
        assert_eq!((r.young, r.used), (1, 0));
        assert_eq!(mon.frames_seen(1), 1);
        let before = mon.slots[1].sample_count;
        c[0].ground_position[0] = f64::NAN;
        assert_eq!(
            mon.screen(0.1, &mut c, &config),
            Err(IntegrityError::NonFinite)
        );
        c[0].ground_position[0] = 0.0;
        // Time must advance.
        assert_eq!(
            mon.screen(0.0, &mut c, &config),
            Err(IntegrityError::OutOfRange)
        );
        let mut dup = [c[0], c[0]];
        assert_eq!(
            mon.screen(0.2, &mut dup, &config),
            Err(IntegrityError::OutOfRange)
        );
        assert_eq!(mon.slots[1].sample_count, before);
        assert_eq!(mon.record_nis(9, 1.0), Err(IntegrityError::OutOfRange));
        assert_eq!(mon.record_nis(1, f64::NAN), Err(IntegrityError::NonFinite));
    }
}
