//! The written log replays (nav_runtime::replay) to exactly the closed loop's run, is
//! deterministic, and navigates against the truth over uneven terrain too.

use super::*;
use crate::closed_loop::{run, FilterClass};
use crate::filters::tactical;
use crate::metrics::horizontal_error_m;
use nav_runtime::geodesy::Geodetic;
use nav_runtime::landmarks::NoMap;
use nav_runtime::log::{LogReader, Record};
use nav_runtime::replay::{Replay, ReplaySettings, Step};

fn workspace(path: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(path)
}

/// The demo flight (spoofed satellite from 120 s: not reached), cut to `seconds`.
fn demo(seconds: f64) -> (Scenario, SensorProfile) {
    let mut s = Scenario::load(workspace("scenarios/tactical-demo.ron")).expect("scenario");
    s.duration_s = Some(seconds);
    let p = SensorProfile::load(workspace("models/tactical.ron")).expect("profile");
    (s, p)
}

fn settings() -> ReplaySettings {
    ReplaySettings::closed_loop(
        tactical::INTEGRITY,
        [tactical::idx::X1, tactical::idx::X2],
        Some((tactical::idx::DR1_1, 3)),
    )
}

/// Time, east/north error (m), horizontal sigma (m) at one filter step.
type Sample = (f64, (f64, f64), f64);

/// Replays `log` with the tactical filter; per filter step: (time, east/north error against
/// the trajectory's truth, horizontal sigma).
fn replay_samples(
    log: &[u8],
    trajectory: &crate::Trajectory,
) -> (Vec<Sample>, nav_runtime::replay::ReplayCounts) {
    let mut replay: Replay<'_, tactical::Filter, NoMap, 8> =
        Replay::new(log, tactical::Filter::new(), &settings(), NoMap).expect("replay");
    let mut samples = Vec::new();
    let mut time = 0.0;
    let mut reader = LogReader::new(log).unwrap();
    while let Some(step) = replay.step() {
        let record = reader.next().unwrap().unwrap();
        time = match record {
            Record::Imu(r) => r.time_s,
            _ => time,
        };
        if let Step::Imu { predicted: true } = step.expect("step") {
            let truth = trajectory.truth(time).unwrap();
            let sol = replay.navigator().solution();
            let estimate = Geodetic {
                latitude_rad: sol.latitude,
                longitude_rad: sol.longitude,
                height_m: truth.position.height_m,
            };
            samples.push((
                time,
                horizontal_error_m(&estimate, &truth.position).unwrap(),
                replay.navigator().horizontal_sigma(),
            ));
        }
    }
    (samples, *replay.counts())
}

#[test]
fn a_flat_terrain_flight_replays_to_exactly_the_closed_loop_run() {
    let (scenario, profile) = demo(40.0);
    // The closed loop starts its clock at zero with the filter's covariance: no first fix.
    let options = LogOptions {
        first_fix_sigma: None,
        ..LogOptions::default()
    };
    let (log, stats) = write_flight(&scenario, &profile, 7, Vec::new(), &options).unwrap();
    assert_eq!(stats.bytes, log.len());
    assert_eq!((stats.imu, stats.gnss, stats.truth), (8000, 41, 41));
    let stream = SensorStream::new(&scenario, &profile, 7).unwrap();
    let (samples, counts) = replay_samples(&log, stream.trajectory());
    let reference = run(FilterClass::Tactical, &scenario, &profile, 7).unwrap();
    assert_eq!(samples.len(), reference.samples.len());
    for (s, r) in samples.iter().zip(&reference.samples) {
        assert_eq!(
            (s.0, s.1, s.2),
            (r.time_s, r.error_en_m, r.sigma_h_m),
            "at {} s",
            r.time_s
        );
    }
    assert_eq!(counts.gnss_accepted as usize, reference.gnss_accepted);
    assert_eq!(
        counts.landmark_accepted as usize,
        reference.landmark_accepted
    );
    assert_eq!(
        counts.landmark_initialised as usize,
        reference.landmark_initialised
    );
    assert!(
        counts.gnss_accepted > 300 && counts.landmark_accepted > 200,
        "{counts:?}"
    );
    // The truth records agree with the trajectory oracle at their times.
    assert_eq!(counts.truth, 41);
    let last = samples.last().unwrap();
    let (e, n) = counts.last_truth_error_m.unwrap();
    assert!(
        (e - last.1 .0).abs() < 0.05 && (n - last.1 .1).abs() < 0.05,
        "{counts:?} {last:?}"
    );
}

#[test]
fn writing_is_deterministic_per_seed() {
    let (scenario, profile) = demo(3.0);
    let write = |seed| {
        write_flight(
            &scenario,
            &profile,
            seed,
            Vec::new(),
            &LogOptions::default(),
        )
        .unwrap()
        .0
    };
    let a = write(7);
    assert_eq!(a, write(7));
    assert_ne!(a, write(8));
    // Same length: the same world, other noise (every record has a fixed layout here).
    assert_eq!(a.len(), write(8).len());
}

#[test]
fn uneven_terrain_tracks_carry_their_height_and_the_replay_navigates() {
    let (mut scenario, profile) = demo(30.0);
    scenario.terrain = Terrain::Undulating {
        base_height_m: 420.0,
        amplitude_m: 30.0,
        wavelength_m: 800.0,
    };
    let (log, _) =
        write_flight(&scenario, &profile, 3, Vec::new(), &LogOptions::default()).unwrap();
    let reader = LogReader::new(&log).unwrap();
    assert_eq!(reader.header().flat_terrain_height_m, None);
    let mut heights = Vec::new();
    for r in reader {
        if let Record::Camera(c) = r.unwrap() {
            heights.extend(
                c.tracks()
                    .map(|t| t.terrain_height_m.expect("a height per track")),
            );
        }
    }
    let (lo, hi) = heights
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &h| (lo.min(h), hi.max(h)));
    assert!(
        heights.len() > 500 && lo >= 390.0 - 1e-6 && hi <= 450.0 + 1e-6,
        "{lo} {hi}"
    );
    assert!(
        hi - lo > 10.0,
        "the terrain varies under the tracks: {lo}..{hi}"
    );
    let stream = SensorStream::new(&scenario, &profile, 3).unwrap();
    let (samples, counts) = replay_samples(&log, stream.trajectory());
    let worst = samples[100..]
        .iter()
        .map(|s| libm::hypot(s.1 .0, s.1 .1))
        .fold(0.0, f64::max);
    eprintln!("worst {worst} m, {counts:?}");
    assert!(worst < 5.0, "worst horizontal error {worst} m");
    assert!(counts.landmark_accepted > 100, "{counts:?}");
}

#[test]
fn the_first_fix_clock_is_near_the_true_clock() {
    let (scenario, profile) = demo(1.0);
    let (log, _) =
        write_flight(&scenario, &profile, 7, Vec::new(), &LogOptions::default()).unwrap();
    let header = *LogReader::new(&log).unwrap().header();
    assert_eq!(header.clock_sigma, Some((10.0, 0.5)));
    // The truth: the scenario's initial receiver clock (15 km, 0.8 m/s), up to what the
    // 3 m position error and the pseudorange noise move the mean residual.
    let g = scenario.gnss.as_ref().unwrap();
    let (offset, drift) = header.clock;
    assert!((offset - g.clock_bias0_m).abs() < 10.0, "{offset}");
    assert!((drift - g.clock_drift0_mps).abs() < 0.5, "{drift}");
}

/// The firmware example's committed log is what its command writes (README.md of
/// examples/firmware: `cargo run --release -p nav-sim --example write_log --
/// examples/firmware/scenario.ron models/tactical.ron 7 examples/firmware/replay.navlog`).
#[test]
fn the_committed_firmware_log_regenerates_to_the_same_bytes() {
    let scenario = Scenario::load(workspace("examples/firmware/scenario.ron")).expect("scenario");
    let profile = SensorProfile::load(workspace("models/tactical.ron")).expect("profile");
    let (log, _) =
        write_flight(&scenario, &profile, 7, Vec::new(), &LogOptions::default()).unwrap();
    let committed = std::fs::read(workspace("examples/firmware/replay.navlog")).expect("log");
    assert_eq!(log.len(), committed.len());
    assert!(
        log == committed,
        "examples/firmware/replay.navlog is stale: regenerate it with the command above"
    );
}
