//! The replay driver on a recording mock filter: records reach the navigator in order, an
//! ephemeris satellite is evaluated at its transmit time like a given state, errors carry
//! their place and the replay goes on after them.

extern crate std;
use std::vec::Vec;

use super::*;
use crate::filter::{ErrorStateFilter, FilterError, Outcome};
use crate::geodesy::{ecef_to_enu, geodetic_to_ecef, Geodetic};
use crate::gnss::{GpsEphemeris, PredictionConfig, SatelliteState};
use crate::ins::{Correction, ImuIncrement, InsInit, SensorCompensation};
use crate::landmarks::{LandmarkMode, NoMap};
use crate::log::{
    AltimeterRecord, ImuRecord, LogWriter, SatelliteRecord, SatelliteSource, TrackRecord,
};
use crate::math::{Mat3, Vec3};
use crate::quat::Quat;

/// A filter with 24 states that records every update's arguments and accepts everything
/// (or, with `landmarks_fail`, fails every landmark update as a numerically spent slot does).
#[derive(Default)]
struct Mock {
    calls: Vec<(&'static str, [f64; 4])>,
    landmarks_fail: bool,
}

struct MockInputs;

impl From<&NavSnapshot<f64>> for MockInputs {
    fn from(_: &NavSnapshot<f64>) -> Self {
        MockInputs
    }
}

fn accepted<const D: usize>(innovation: [f64; D]) -> Outcome<f64, D> {
    Outcome {
        innovation,
        variance: [1.0; D],
        nis: 0.0,
        accepted: true,
    }
}

impl ErrorStateFilter for Mock {
    type Real = f64;
    type Inputs = MockInputs;
    const N_STATES: usize = 24;
    const STATE_NAMES: &'static [&'static str] = &[];

    fn predict(&mut self, _: &MockInputs, dt: f64) -> Result<(), FilterError> {
        self.calls.push(("predict", [dt, 0.0, 0.0, 0.0]));
        Ok(())
    }
    fn state(&self, i: usize) -> Option<f64> {
        (i < 24).then_some(0.0)
    }
    fn covariance(&self, i: usize, j: usize) -> Option<f64> {
        (i < 24 && j < 24).then_some(if i == j { 1.0 } else { 0.0 })
    }
    fn reset_state(&mut self) {}
}

impl InsErrorFilter for Mock {
    fn ins_correction(&self) -> Correction<f64> {
        Correction::default()
    }
    fn reset_ins_errors(&mut self) {}
}

impl GnssFilter for Mock {
    fn update_pseudorange(
        &mut self,
        _: &MockInputs,
        r_sat: [f64; 3],
        innovation: f64,
    ) -> Result<Outcome<f64, 1>, FilterError> {
        self.calls
            .push(("pseudorange", [r_sat[0], r_sat[1], r_sat[2], innovation]));
        Ok(accepted([innovation]))
    }
    fn update_pseudorange_rate(
        &mut self,
        _: &MockInputs,
        _: [f64; 3],
        v_sat: [f64; 3],
        innovation: f64,
    ) -> Result<Outcome<f64, 1>, FilterError> {
        self.calls
            .push(("rate", [v_sat[0], v_sat[1], v_sat[2], innovation]));
        Ok(accepted([innovation]))
    }
    fn clock_errors(&self) -> (f64, f64) {
        (0.0, 0.0)
    }
    fn reset_clock_errors(&mut self) {}
}

impl LandmarkFilter for Mock {
    const SLOTS: usize = 1;
    fn update_landmark(
        &mut self,
        _: usize,
        _: &MockInputs,
        _: [f64; 3],
        z: [f64; 2],
    ) -> Result<Outcome<f64, 2>, FilterError> {
        self.calls.push(("landmark", [z[0], z[1], 0.0, 0.0]));
        if self.landmarks_fail {
            return Err(FilterError::NotPositive);
        }
        Ok(accepted([0.0; 2]))
    }
    fn init_landmark_map_building(
        &mut self,
        _: usize,
        _: &MockInputs,
        z: [f64; 2],
        h: f64,
        slope: [f64; 2],
    ) -> Result<(), FilterError> {
        self.calls.push(("init", [z[0], z[1], h, slope[0]]));
        Ok(())
    }
    fn init_landmark_map_based(&mut self, _: usize, _: f64) -> Result<(), FilterError> {
        Ok(())
    }
    fn drop_landmark(&mut self, slot: usize) -> Result<(), FilterError> {
        self.calls.push(("drop", [slot as f64, 0.0, 0.0, 0.0]));
        Ok(())
    }
}

const SITE: Geodetic = Geodetic {
    latitude_rad: 0.62,
    longitude_rad: 2.43,
    height_m: 100.0,
};
const TOW: f64 = 518_400.0 + 600.0;

fn header(flat_terrain_height_m: Option<f64>) -> Header {
    Header {
        origin_ecef: geodetic_to_ecef(&SITE).unwrap(),
        ins_init: InsInit {
            time: 0.0,
            latitude: SITE.latitude_rad,
            longitude: SITE.longitude_rad,
            height: SITE.height_m,
            velocity_enu: Vec3::zero(),
            attitude: Quat::from_euler(0.0, 0.0, 0.0),
            compensation: SensorCompensation::default(),
        },
        clock: (0.0, 0.0),
        clock_sigma: None,
        prediction: PredictionConfig {
            elevation_mask_rad: 0.1,
            ionosphere: None,
            troposphere: false,
        },
        pseudorange_sigma_m: 3.0,
        pseudorange_rate_sigma_mps: 0.1,
        landmark_mode: LandmarkMode::MapBuilding,
        camera_to_body: Mat3::identity(),
        flat_terrain_height_m,
    }
}

fn settings() -> ReplaySettings {
    ReplaySettings {
        screen_landmarks: false,
        gnss_fde: false,
        ..ReplaySettings::closed_loop(IntegrityConfig::DEFAULT, [0, 1], Some((21, 3)))
    }
}

/// A GPS-like orbit, and the phase at which it is high above the site at `TOW`, with the
/// pseudorange of a receiver there with a zero clock (range minus the satellite clock).
fn visible_satellite() -> (GpsEphemeris, f64, SatelliteState) {
    let rx = geodetic_to_ecef(&SITE).unwrap();
    for step in 0..72 {
        let eph = GpsEphemeris {
            prn: 9,
            week: 2300,
            toc_s: 518_400.0,
            af0: 2e-5,
            af1: 0.0,
            af2: 0.0,
            iode: 1,
            crs: 0.0,
            delta_n: 0.0,
            m0: f64::from(step) * 5f64.to_radians(),
            cuc: 0.0,
            eccentricity: 0.005,
            cus: 0.0,
            sqrt_a: 5153.7,
            toe_s: 518_400.0,
            cic: 0.0,
            omega0: 2.5,
            cis: 0.0,
            i0: 0.96,
            crc: 0.0,
            argument_of_perigee: 0.3,
            omega_dot: 0.0,
            idot: 0.0,
            tgd_s: 0.0,
            health: 0,
        };
        let mut pr = 2.2e7;
        let mut state = satellite_at_transmit_from_pseudorange(&eph, TOW, pr).unwrap();
        for _ in 0..3 {
            pr = (state.position_ecef_m - rx).norm() - 299_792_458.0 * state.clock_bias_s;
            state = satellite_at_transmit_from_pseudorange(&eph, TOW, pr).unwrap();
        }
        let up = ecef_to_enu(
            state.position_ecef_m - rx,
            SITE.latitude_rad,
            SITE.longitude_rad,
        );
        if up.z / up.norm() > 0.5 {
            return (eph, pr, state);
        }
    }
    panic!("no phase puts the orbit above 30 degrees");
}

fn stationary_imu(time_s: f64) -> ImuRecord {
    ImuRecord {
        time_s,
        increment: ImuIncrement {
            dtheta: Vec3::zero(),
            dv: Vec3::new(0.0, 0.0, -9.79 * 0.01),
            dt: 0.01,
        },
    }
}

/// IMU to 0.2 s, an altimeter sample, the epoch, a camera frame.
fn log(source: SatelliteSource, pr: f64, flat: Option<f64>, tracks: &[TrackRecord]) -> Vec<u8> {
    let mut w = LogWriter::new(Vec::new(), &header(flat)).unwrap();
    for k in 1..=20 {
        w.imu(&stationary_imu(f64::from(k) * 0.01)).unwrap();
    }
    w.altimeter(&AltimeterRecord {
        time_s: 0.2,
        height_m: 100.0,
        vertical_speed_mps: 0.0,
    })
    .unwrap();
    let sat = SatelliteRecord {
        source,
        pseudorange_m: pr,
        pseudorange_rate_mps: Some(0.5),
    };
    w.gnss(0.2, 2300, TOW, &[sat]).unwrap();
    w.camera(0.2, tracks).unwrap();
    w.finish()
}

fn replay_calls(bytes: &[u8]) -> (Vec<(&'static str, [f64; 4])>, ReplayCounts) {
    let mut r: Replay<'_, Mock, NoMap, 1> =
        Replay::new(bytes, Mock::default(), &settings(), NoMap).unwrap();
    let counts = r.run().unwrap();
    (r.navigator().filter().calls.clone(), counts)
}

const TRACK: TrackRecord = TrackRecord {
    track_id: 4,
    z: [0.01, -0.02],
    terrain_height_m: Some(0.0),
};

#[test]
fn records_reach_the_navigator_in_order_and_ephemerides_are_evaluated_at_transmit() {
    let (eph, pr, state) = visible_satellite();
    let (with_state, counts) =
        replay_calls(&log(SatelliteSource::State(state), pr, None, &[TRACK]));
    let (with_ephemeris, _) =
        replay_calls(&log(SatelliteSource::Ephemeris(eph), pr, None, &[TRACK]));
    assert_eq!(with_state, with_ephemeris);
    let kinds: Vec<&str> = with_state.iter().map(|c| c.0).collect();
    // Two predicts (0.1 s, 0.2 s), the pseudorange and its rate, the landmark's first sight.
    assert_eq!(kinds, ["predict", "predict", "pseudorange", "rate", "init"]);
    assert!((with_state[0].1[0] - 0.1).abs() < 1e-12);
    assert_eq!(with_state[4].1, [0.01, -0.02, 0.0, 0.0]);
    assert_eq!(
        (
            counts.imu,
            counts.altimeter,
            counts.gnss_epochs,
            counts.camera_frames
        ),
        (20, 1, 1, 1)
    );
    assert_eq!(
        (
            counts.predicts,
            counts.gnss_accepted,
            counts.landmark_initialised
        ),
        (2, 1, 1)
    );
}

#[test]
fn an_unusable_ephemeris_is_dropped_and_counted() {
    let (mut eph, pr, _) = visible_satellite();
    eph.eccentricity = 1.5;
    let (calls, counts) = replay_calls(&log(SatelliteSource::Ephemeris(eph), pr, None, &[]));
    assert_eq!(counts.gnss_dropped, 1);
    assert!(calls.iter().all(|c| c.0 == "predict"));
}

#[test]
fn tracks_use_the_flat_terrain_or_fail_with_the_place_and_the_replay_goes_on() {
    let (_, pr, state) = visible_satellite();
    let untagged = TrackRecord {
        terrain_height_m: None,
        ..TRACK
    };
    // Flat terrain in the header: the track's height is taken from it.
    let (calls, _) = replay_calls(&log(
        SatelliteSource::State(state),
        pr,
        Some(12.5),
        &[untagged],
    ));
    assert_eq!(calls.last().unwrap(), &("init", [0.01, -0.02, 12.5, 0.0]));
    // Neither: an error naming the camera record (the last, index 22), nothing applied.
    let bytes = log(SatelliteSource::State(state), pr, None, &[untagged]);
    let mut r: Replay<'_, Mock, NoMap, 1> =
        Replay::new(&bytes, Mock::default(), &settings(), NoMap).unwrap();
    let mut errors = Vec::new();
    while let Some(step) = r.step() {
        if let Err(e) = step {
            errors.push(e);
        }
    }
    assert_eq!(errors.len(), 1);
    assert_eq!(errors[0].kind, ReplayErrorKind::NoTerrain);
    assert_eq!(errors[0].record, Some(22));
    let text = std::format!("{}", errors[0]);
    assert!(
        text.contains("record 22") && text.contains("flat terrain"),
        "{text}"
    );
    assert!(r.navigator().filter().calls.iter().all(|c| c.0 != "init"));
    assert_eq!(r.counts().camera_frames, 0);
}

#[test]
fn a_corrupt_record_is_reported_and_the_next_one_replayed() {
    let mut w = LogWriter::new(Vec::new(), &header(None)).unwrap();
    w.raw(crate::log::kind::IMU, 0.01, &[0; 4]).unwrap();
    w.imu(&stationary_imu(0.01)).unwrap();
    w.raw(77, 0.01, &[1, 2, 3]).unwrap();
    let bytes = w.finish();
    let mut r: Replay<'_, Mock, NoMap, 1> =
        Replay::new(&bytes, Mock::default(), &settings(), NoMap).unwrap();
    let first = r.step().unwrap().unwrap_err();
    assert!(matches!(first.kind, ReplayErrorKind::Log(_)));
    assert_eq!(first.record, Some(0));
    assert_eq!(r.step(), Some(Ok(Step::Imu { predicted: false })));
    assert_eq!(r.step(), Some(Ok(Step::Skipped)));
    assert_eq!(r.step(), None);
    assert_eq!((r.counts().imu, r.counts().unknown), (1, 1));
    // A non-finite IMU sample: the navigator refuses it, the INS is unchanged.
    let mut w = LogWriter::new(Vec::new(), &header(None)).unwrap();
    let mut bad = stationary_imu(0.01);
    bad.increment.dv.x = f64::NAN;
    w.imu(&bad).unwrap();
    let bytes = w.finish();
    let mut r: Replay<'_, Mock, NoMap, 1> =
        Replay::new(&bytes, Mock::default(), &settings(), NoMap).unwrap();
    let before = r.navigator().solution();
    let e = r.step().unwrap().unwrap_err();
    assert!(matches!(e.kind, ReplayErrorKind::Navigation(_)), "{e}");
    assert_eq!(r.navigator().solution(), before);
}

/// One track seen in three frames, 0.1 s apart, by a filter whose landmark updates fail
/// numerically (`NotPositive`, as a slot whose covariance no longer gives a positive definite
/// innovation covariance does) or succeed.
fn three_sightings(landmarks_fail: bool) -> (Vec<(&'static str, [f64; 4])>, ReplayCounts) {
    let mut w = LogWriter::new(Vec::new(), &header(None)).unwrap();
    for frame in 0..3 {
        for k in 1..=10 {
            w.imu(&stationary_imu(f64::from(frame * 10 + k) * 0.01))
                .unwrap();
        }
        w.camera(0.1 * f64::from(frame + 1), &[TRACK]).unwrap();
    }
    let bytes = w.finish();
    let filter = Mock {
        landmarks_fail,
        ..Mock::default()
    };
    let mut r: Replay<'_, Mock, NoMap, 1> =
        Replay::new(&bytes, filter, &settings(), NoMap).unwrap();
    let counts = r.run().unwrap();
    (r.navigator().filter().calls.clone(), counts)
}

#[test]
fn a_landmark_update_that_fails_numerically_drops_the_landmark_and_bans_its_track() {
    let kinds = |calls: &[(&'static str, [f64; 4])]| -> Vec<&'static str> {
        calls
            .iter()
            .map(|c| c.0)
            .filter(|&k| k != "predict")
            .collect()
    };
    // The control: the first sight initialises the slot, the next two update it.
    let (calls, counts) = three_sightings(false);
    assert_eq!(kinds(&calls), ["init", "landmark", "landmark"]);
    assert_eq!((counts.landmark_accepted, counts.landmark_unusable), (2, 0));
    // The second sight's update fails: the slot is dropped and the track banned, the replay
    // goes on (no error), and the third sight of the banned track is used for nothing.
    let (calls, counts) = three_sightings(true);
    assert_eq!(kinds(&calls), ["init", "landmark", "drop"]);
    assert_eq!(calls.iter().find(|c| c.0 == "drop").unwrap().1[0], 0.0);
    assert_eq!(
        (
            counts.camera_frames,
            counts.landmark_accepted,
            counts.landmark_unusable,
            counts.landmark_initialised
        ),
        (3, 0, 1, 1)
    );
    assert_eq!(counts.predicts, 3);
}
