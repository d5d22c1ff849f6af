//! End to end: EuRoC V1_01_easy, first 30 s (the real ADIS16448 at 200 Hz, the real cam0
//! feature tracks, map building; altitude from the Vicon truth plus 0.1 m white noise) through
//! the generated EuRoC MAV filter (models/euroc-mav.ron) with nav-runtime's navigator, against
//! the Vicon truth: the goal is a drift of at most 1 % of the distance travelled.

use nav_replay::euroc::{
    camera_lever, read_eqvio, read_truth, replay_settings, run_vio, write_navlog, ALTIMETER_SIGMA_M,
};
use nav_replay::filters::euroc_f64::Filter;
use nav_runtime::landmarks::NoMap;
use nav_runtime::replay::ReplaySettings;
use std::path::PathBuf;

fn path(relative: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(relative)
}

fn navlog(seed: u64) -> Vec<u8> {
    let dir = path("../../shared/data/euroc-v1_01");
    let log = read_eqvio(&dir.join("eqvio_processed_30s.csv")).unwrap();
    let truth = read_truth(&dir.join("V1_01_easy.csv")).unwrap();
    write_navlog(&log, &truth, seed, ALTIMETER_SIGMA_M).unwrap()
}

fn settings() -> ReplaySettings {
    let model = nav_model::load_model(path("../models/euroc-mav.ron")).unwrap();
    replay_settings(camera_lever(&model).unwrap()).unwrap()
}

/// Three barometer noise seeds: the final horizontal error is within 1 % of the 8.2 m
/// travelled and never more than 0.2 m on the way; the MAV's 5 s on the ground gave
/// zero-velocity updates, and the gate took nearly every barometer sample.
#[test]
fn drift_is_within_one_percent_of_the_distance() {
    let settings = settings();
    for seed in 1..=3 {
        let r = run_vio(&navlog(seed), &settings, Filter::new(), NoMap).unwrap();
        let share = r.final_horizontal_m / r.travelled_m;
        println!("seed {seed}: {:?} -> {:.3} %", r.counts, 100.0 * share);
        assert!((8.1..8.4).contains(&r.travelled_m), "{}", r.travelled_m);
        assert!(share <= 0.01, "seed {seed}: {:.2} %", 100.0 * share);
        assert!(r.worst_horizontal_m <= 0.2, "{}", r.worst_horizontal_m);
        assert!(r.final_vertical_m.abs() <= 0.1, "{}", r.final_vertical_m);
        assert!(r.counts.zero_velocity_accepted >= 30, "{:?}", r.counts);
        assert!(r.altimeter_updates.0 >= 590, "{:?}", r.altimeter_updates);
        assert!(r.counts.landmark_accepted >= 2000, "{:?}", r.counts);
    }
}

/// The oracle for the zero-velocity updates' part: without them the INS drifts during the
/// stationary start, before there is parallax, and the run misses the goal by far.
#[test]
fn without_zero_velocity_updates_the_stationary_start_drifts() {
    let settings = ReplaySettings {
        rest_detection: None,
        ..settings()
    };
    let r = run_vio(&navlog(1), &settings, Filter::new(), NoMap).unwrap();
    assert_eq!(r.counts.zero_velocity_accepted, 0);
    assert!(
        r.final_horizontal_m / r.travelled_m > 0.05,
        "{}",
        r.final_horizontal_m
    );
}
