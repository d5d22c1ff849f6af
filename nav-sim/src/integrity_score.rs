//! Scoring the integrity monitor against the faults the simulation injected: which spoofed
//! pseudoranges it refused and when, which healthy ones it refused anyway (false alarms), and
//! which landmark tracks on moving objects it banned, beside the static ones it banned by
//! mistake. The simulator's truth (`MeasurementTruth::spoof_m`, `ObservationTruth::is_moving`)
//! is the oracle.

use std::collections::HashMap;

use nav_runtime::navigator::GnssReport;

use crate::camera::CameraFrame;
use crate::gnss::GnssEpoch;

/// Frames a track must be seen in before it counts for the moving-object rates: the screen
/// cannot judge a track it saw once. 20 frames is 2 s at the source's 10 Hz.
pub const MIN_TRACK_FRAMES: u32 = 20;

/// A spoofed pseudorange smaller than this (m) is within the noise and not expected to be
/// detected; it is counted apart.
pub const SPOOF_DETECTABLE_M: f64 = 10.0;

/// The integrity events of one run, scored against the truth.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IntegrityScore {
    /// Pseudoranges carrying a spoofing error (satellite-epochs).
    pub spoofed: usize,
    /// Of those, refused (excluded by fault detection or rejected by the gate).
    pub spoofed_refused: usize,
    /// Spoofed pseudoranges whose error exceeded [`SPOOF_DETECTABLE_M`].
    pub spoofed_detectable: usize,
    /// Of those, refused.
    pub spoofed_detectable_refused: usize,
    /// Time (s) of the first refusal of a spoofed pseudorange.
    pub first_spoof_refusal_s: Option<f64>,
    /// The spoofing error (m) at that refusal.
    pub spoof_error_at_refusal_m: Option<f64>,
    /// Epochs with fault detection flagging a fault while no pseudorange was spoofed.
    pub false_fault_epochs: usize,
    /// Healthy pseudoranges (no spoofing error).
    pub healthy: usize,
    /// Healthy pseudoranges excluded by fault detection (false exclusions).
    pub healthy_excluded: usize,
    /// Healthy pseudoranges rejected by the gate.
    pub healthy_rejected: usize,
    tracks: HashMap<u64, TrackRecord>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct TrackRecord {
    moving: bool,
    frames: u32,
    banned: bool,
    /// Held a filter slot in at least one frame (the navigator used it, or could have).
    slotted: bool,
}

/// Moving-object screen figures over the tracks seen at least [`MIN_TRACK_FRAMES`] times.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrackRates {
    /// Tracks on moving objects.
    pub moving: usize,
    /// Of those, banned.
    pub moving_banned: usize,
    /// Tracks on static ground.
    pub fixed: usize,
    /// Of those, banned (false alarms).
    pub fixed_banned: usize,
    /// Moving tracks that held a filter slot (the ones that could mislead the filter; with
    /// more tracks in view than slots, the others are never used and need no ban).
    pub moving_slotted: usize,
    /// Of those, banned.
    pub moving_slotted_banned: usize,
    /// Static tracks that held a filter slot.
    pub fixed_slotted: usize,
    /// Of those, banned.
    pub fixed_slotted_banned: usize,
}

impl TrackRates {
    /// Share of moving tracks banned (`None` without any).
    pub fn detection_rate(&self) -> Option<f64> {
        (self.moving > 0).then(|| self.moving_banned as f64 / self.moving as f64)
    }

    /// Share of static tracks banned (`None` without any).
    pub fn false_alarm_rate(&self) -> Option<f64> {
        (self.fixed > 0).then(|| self.fixed_banned as f64 / self.fixed as f64)
    }

    /// Share of the moving tracks that held a slot which were banned (`None` without any).
    pub fn slotted_detection_rate(&self) -> Option<f64> {
        (self.moving_slotted > 0)
            .then(|| self.moving_slotted_banned as f64 / self.moving_slotted as f64)
    }

    /// Share of the static tracks that held a slot which were banned (`None` without any).
    pub fn slotted_false_alarm_rate(&self) -> Option<f64> {
        (self.fixed_slotted > 0)
            .then(|| self.fixed_slotted_banned as f64 / self.fixed_slotted as f64)
    }

    /// Sum of two runs' figures.
    pub fn add(&mut self, other: &TrackRates) {
        self.moving += other.moving;
        self.moving_banned += other.moving_banned;
        self.fixed += other.fixed;
        self.fixed_banned += other.fixed_banned;
        self.moving_slotted += other.moving_slotted;
        self.moving_slotted_banned += other.moving_slotted_banned;
        self.fixed_slotted += other.fixed_slotted;
        self.fixed_slotted_banned += other.fixed_slotted_banned;
    }
}

impl IntegrityScore {
    /// Score one GNSS epoch and what the navigator did with it.
    pub fn gnss_epoch(&mut self, epoch: &GnssEpoch, report: &GnssReport) {
        let injected = epoch
            .measurements
            .iter()
            .map(|m| (m.prn, m.truth.spoof_m, m.truth.spoof_rate_mps));
        self.gnss_injected(epoch.time_s, injected, report);
    }

    /// Score one GNSS epoch at `time_s` given each measured satellite's PRN and injected
    /// spoofing error (m) and rate (m/s).
    pub fn gnss_injected(
        &mut self,
        time_s: f64,
        injected: impl IntoIterator<Item = (u8, f64, f64)>,
        report: &GnssReport,
    ) {
        let mut any_spoofed = false;
        for (prn, error, rate) in injected {
            let refused = report.refused(prn);
            if error != 0.0 || rate != 0.0 {
                any_spoofed = true;
                self.spoofed += 1;
                self.spoofed_refused += usize::from(refused);
                if error.abs() > SPOOF_DETECTABLE_M {
                    self.spoofed_detectable += 1;
                    self.spoofed_detectable_refused += usize::from(refused);
                }
                if refused && self.first_spoof_refusal_s.is_none() {
                    self.first_spoof_refusal_s = Some(time_s);
                    self.spoof_error_at_refusal_m = Some(error);
                }
            } else {
                self.healthy += 1;
                let bit = 1u64.checked_shl(u32::from(prn)).unwrap_or(0);
                self.healthy_excluded += usize::from(report.excluded_prns & bit != 0);
                self.healthy_rejected += usize::from(report.rejected_prns & bit != 0);
            }
        }
        self.false_fault_epochs += usize::from(report.fault_detected && !any_spoofed);
    }

    /// Score one camera frame; `is_banned` says whether the navigator has banned a track,
    /// `in_slot` whether a track holds a filter slot (after the navigator saw the frame).
    pub fn camera_frame(
        &mut self,
        frame: &CameraFrame,
        is_banned: impl Fn(u64) -> bool,
        in_slot: impl Fn(u64) -> bool,
    ) {
        for o in &frame.observations {
            let r = self.tracks.entry(o.track_id).or_insert(TrackRecord {
                moving: o.truth.is_moving,
                frames: 0,
                banned: false,
                slotted: false,
            });
            r.frames += 1;
            r.banned |= is_banned(o.track_id);
            r.slotted |= in_slot(o.track_id);
        }
    }

    /// The moving-object screen's rates.
    pub fn track_rates(&self) -> TrackRates {
        let mut t = TrackRates::default();
        for r in self
            .tracks
            .values()
            .filter(|r| r.frames >= MIN_TRACK_FRAMES)
        {
            if r.moving {
                t.moving += 1;
                t.moving_banned += usize::from(r.banned);
                t.moving_slotted += usize::from(r.slotted);
                t.moving_slotted_banned += usize::from(r.slotted && r.banned);
            } else {
                t.fixed += 1;
                t.fixed_banned += usize::from(r.banned);
                t.fixed_slotted += usize::from(r.slotted);
                t.fixed_slotted_banned += usize::from(r.slotted && r.banned);
            }
        }
        t
    }

    /// Share of detectable spoofed pseudoranges refused (`None` without any).
    pub fn spoof_detection_rate(&self) -> Option<f64> {
        (self.spoofed_detectable > 0)
            .then(|| self.spoofed_detectable_refused as f64 / self.spoofed_detectable as f64)
    }

    /// Share of healthy pseudoranges excluded by fault detection (`None` without any).
    pub fn false_exclusion_rate(&self) -> Option<f64> {
        (self.healthy > 0).then(|| self.healthy_excluded as f64 / self.healthy as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Observation, ObservationTruth};
    use nav_runtime::camera::Pixel;
    use nav_runtime::math::Vec3;

    #[test]
    fn spoofed_and_healthy_pseudoranges_are_scored_apart() {
        let mut s = IntegrityScore::default();
        // PRN 3 carries `spoof` (m), PRN 7 is healthy.
        let epoch = |spoof: f64| [(3u8, spoof, 0.0), (7u8, 0.0, 0.0)];
        // Epoch 1: a 2 m spoof not refused; PRN 7 rejected by the gate (a false alarm).
        let r1 = GnssReport {
            rejected_prns: 1 << 7,
            ..Default::default()
        };
        s.gnss_injected(1.0, epoch(2.0), &r1);
        // Epoch 2: a 30 m spoof excluded by fault detection.
        let r2 = GnssReport {
            fault_detected: true,
            excluded_prns: 1 << 3,
            ..Default::default()
        };
        s.gnss_injected(2.0, epoch(30.0), &r2);
        // Epoch 3: nothing spoofed, fault detection flags anyway and excludes PRN 7.
        let r3 = GnssReport {
            fault_detected: true,
            excluded_prns: 1 << 7,
            ..Default::default()
        };
        s.gnss_injected(3.0, epoch(0.0), &r3);
        assert_eq!((s.spoofed, s.spoofed_refused), (2, 1));
        assert_eq!((s.spoofed_detectable, s.spoofed_detectable_refused), (1, 1));
        assert_eq!(s.first_spoof_refusal_s, Some(2.0));
        assert_eq!(s.spoof_error_at_refusal_m, Some(30.0));
        assert_eq!(
            (s.healthy, s.healthy_excluded, s.healthy_rejected),
            (4, 1, 1)
        );
        assert_eq!(s.false_fault_epochs, 1);
        assert_eq!(s.spoof_detection_rate(), Some(1.0));
        assert_eq!(s.false_exclusion_rate(), Some(0.25));
    }

    #[test]
    fn tracks_count_once_seen_long_enough() {
        let obs = |id, moving| Observation {
            track_id: id,
            landmark_id: id,
            pixel: Pixel { u: 1.0, v: 1.0 },
            map_position_ecef: Vec3::new(0.0, 0.0, 0.0),
            truth: ObservationTruth {
                position_ecef: Vec3::new(0.0, 0.0, 0.0),
                pixel: Pixel { u: 1.0, v: 1.0 },
                is_moving: moving,
                is_false_match: false,
            },
        };
        let mut s = IntegrityScore::default();
        for k in 0..MIN_TRACK_FRAMES {
            let mut observations = vec![obs(1, true), obs(2, false)];
            if k == 0 {
                observations.push(obs(3, false)); // seen once: not counted
            }
            let frame = CameraFrame {
                time_s: f64::from(k),
                observations,
            };
            // Track 1 (moving) is banned from frame 5 on, track 3 at once; track 2 never
            // gets a slot.
            s.camera_frame(&frame, |id| (id == 1 && k >= 5) || id == 3, |id| id != 2);
        }
        let r = s.track_rates();
        assert_eq!(
            (r.moving, r.moving_banned, r.fixed, r.fixed_banned),
            (1, 1, 1, 0)
        );
        assert_eq!(
            (
                r.moving_slotted,
                r.moving_slotted_banned,
                r.fixed_slotted,
                r.fixed_slotted_banned
            ),
            (1, 1, 0, 0)
        );
        assert_eq!(r.detection_rate(), Some(1.0));
        assert_eq!(r.false_alarm_rate(), Some(0.0));
    }
}
