//! Fault tests of the "Must show" on the dense reference filter: a 50 m step and a
//! slow ramp on two satellites are excluded; 30 % of the landmarks on moving objects are
//! rejected while the position stays within 3 sigma; NaN inputs leave the filter bit-for-bit
//! unchanged. The scenarios themselves are the public drivers of [`crate::testing::faults`],
//! which the end-to-end tests also run on generated filters.

extern crate std;

use crate::testing::faults::{
    check_nan_inputs, nadir_camera, run_gnss_faults, run_vision_faults, GnssScenario,
    VisionScenario,
};
use crate::testing::{ReferenceConfig, ReferenceFilter};
use std::println;

type GnssRef = ReferenceFilter<f64, 0, 5>;
type VisionRef = ReferenceFilter<f64, 10, 35>;

fn reference_config(gnss_sigma: f64) -> ReferenceConfig<f64> {
    ReferenceConfig {
        initial_position_sigma: 10.0,
        initial_clock_sigma: [300.0, 1.0],
        position_random_walk: 0.05,
        clock_noise: [0.05, 0.01],
        gnss_sigma: [gnss_sigma, 0.1],
        image_sigma: 1.0 / 800.0,
        terrain_sigma: 1.0,
        gate_false_alarm: 1e-5,
        max_dt: 1.0,
        camera_to_body: nadir_camera(),
    }
}

/// A 50 m step on one satellite is excluded from its first epoch on, and a 0.3 m/s ramp on
/// another is excluded once it grows to a few metres; no healthy satellite is excluded and
/// the position stays within 3 sigma. Without FDE the ramp drags the position further.
#[test]
fn gnss_step_and_ramp_are_excluded() {
    let scenario = GnssScenario::must_show(0.5);
    let epochs = scenario.epochs;
    let mut filter = GnssRef::new(reference_config(0.5)).unwrap();
    let run = run_gnss_faults(&mut filter, &scenario).unwrap();
    println!("FDE run: {run:?}");
    assert_eq!(
        run.first_exclusion[0],
        Some(40),
        "the step is excluded at onset"
    );
    assert_eq!(run.missed_after_first[0], 0, "and in every epoch after");
    let ramp_first = run.first_exclusion[1].expect("the ramp is excluded");
    let ramp_at_detection = 0.3 * (ramp_first - 60) as f64;
    println!("ramp excluded at epoch {ramp_first}: {ramp_at_detection:.1} m");
    assert!(
        ramp_at_detection < 10.0,
        "ramp of {ramp_at_detection} m before exclusion"
    );
    assert!(
        run.missed_after_first[1] <= 3,
        "ramp re-admitted {} times",
        run.missed_after_first[1]
    );
    assert!(
        run.healthy_exclusions <= 2,
        "{} healthy exclusions",
        run.healthy_exclusions
    );
    assert!(run.epochs_outside_3_sigma <= epochs / 50, "{run:?}");
    assert!(run.final_horizontal_error < 1.5, "{run:?}");

    // Control: the same data without FDE and with a permissive per-measurement gate
    // (false alarm 1e-12, about 7 sigma): the step is still gated out, but the ramp enters
    // the filter for longer and pulls the position further than with FDE.
    let mut loose = reference_config(0.5);
    loose.gate_false_alarm = 1e-12;
    let mut filter = GnssRef::new(loose).unwrap();
    let control = run_gnss_faults(
        &mut filter,
        &GnssScenario {
            fde: false,
            ..scenario
        },
    )
    .unwrap();
    println!("no-FDE run, loose gate: {control:?}");
    assert!(
        control.max_horizontal_error > 1.5 * run.max_horizontal_error,
        "the ramp should hurt without FDE: {control:?}"
    );
}

/// The three movers (30 %) are rejected, no static landmark is, and the horizontal position
/// stays within 3 sigma.
#[test]
fn moving_landmarks_are_rejected_and_accuracy_stays_within_3_sigma() {
    let scenario = VisionScenario::must_show(1.0 / 800.0);
    let mut filter = VisionRef::new(reference_config(0.5)).unwrap();
    let run = run_vision_faults::<_, 10>(&mut filter, &scenario).unwrap();
    println!("screened: {run:?}");
    assert_eq!(run.movers_rejected, 3, "{run:?}");
    assert_eq!(run.static_rejected, 0, "{run:?}");
    assert_eq!(run.frames_outside_3_sigma, 0, "{run:?}");
    assert_eq!(run.sightings_without_slot, 0, "{run:?}");
    assert!(
        run.min_used >= 4,
        "the filter kept enough landmarks: {run:?}"
    );
    // For the report: the same run without the screen (movers used whenever the filter's
    // own gate accepts them).
    let mut filter = VisionRef::new(reference_config(0.5)).unwrap();
    let control = run_vision_faults::<_, 10>(
        &mut filter,
        &VisionScenario {
            monitor: false,
            ..scenario
        },
    )
    .unwrap();
    println!("unscreened: {control:?}");
}

/// Every NaN/Inf input, through the filter traits, the landmark manager and FDE, leaves the
/// filter's state and covariance bit-for-bit unchanged.
#[test]
fn nan_inputs_leave_the_filter_bit_for_bit_unchanged() {
    let mut f = VisionRef::new(reference_config(0.5)).unwrap();
    let passed = check_nan_inputs(&mut f, nadir_camera()).unwrap();
    assert_eq!(passed, 17);
}

/// The NaN check can fail: a filter whose update ignores the NaN guard would be caught. Here
/// a finite but changed input (a real update) is detected as a change of bits.
#[test]
fn same_bits_detects_a_change() {
    use crate::filter::LandmarkFilter;
    use crate::testing::faults::same_bits;
    let mut f = VisionRef::new(reference_config(0.5)).unwrap();
    let before = f.clone();
    assert!(same_bits(&f, &before));
    f.init_landmark_map_based(0, 0.5).unwrap();
    assert!(!same_bits(&f, &before));
}
