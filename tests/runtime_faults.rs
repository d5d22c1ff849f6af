//! The fault cases ("[4/7] nav-runtime", Must show) on a GENERATED filter: the
//! scenario drivers of `nav_runtime::testing::faults` (the same ones nav-runtime's unit tests
//! run on its dense reference filter) driving `generated::tactical_host` (f64, 45 states:
//! 19 INS + 2 clock + 8 landmark slots of 3) closed loop through the filter traits and a
//! real strapdown INS. Also: the integrity thresholds the model language accepts are exactly
//! those the runtime accepts, and every shipped model's generated `INTEGRITY` is valid.
//!
//! Differences from the reference runs, all from the model rather than the scenario:
//! - the GNSS case runs twice: with the reference's 0.5 m receiver noise (every reference
//!   assertion holds unchanged) and with the model's own `sigma_pr` = 3 m (see that test for
//!   what differs and why); the vision case simulates the model's image noise
//!   `sigma_px / focal_px` = 1 / 458.654 instead of 1/800;
//! - the scenario's initial errors are in units of each filter's initial sigma (3 m here, no
//!   vertical state: the model takes the height from an external source);
//! - the generated filter has 8 landmark slots for the 10 landmarks of the vision scenario:
//!   the last two tracks get a slot only after a rejected mover frees one.

use nav_model::load_model_str;
use nav_runtime::integrity::{IntegrityConfig, IntegrityError};
use nav_runtime::testing::faults::{
    check_nan_inputs, nadir_camera, run_gnss_faults, run_vision_faults, GnssScenario,
    VisionScenario, GNSS_ONSET,
};
use navsynth_tests::generated;

type Tactical = generated::tactical_host::Filter;

/// `sigma_pr` of models/tactical.ron, m.
const TACTICAL_SIGMA_PR: f64 = 3.0;
/// `sigma_px / focal_px` of models/tactical.ron.
const TACTICAL_IMAGE_SIGMA: f64 = 1.0 / 458.654;

/// The reference's GNSS case on the generated filter, with the reference's receiver noise
/// (0.5 m, which the model's `sigma_pr` = 3 m overbounds): the 50 m step is excluded from its
/// onset epoch on and never re-admitted, the 0.3 m/s ramp is excluded before it reaches
/// 10 m, at most 2 healthy exclusions, and the horizontal error stays within 3 sigma (at
/// most 1 epoch in 50 outside): the reference's assertions, unchanged.
#[test]
fn generated_filter_excludes_gnss_step_and_ramp() {
    let scenario = GnssScenario::must_show(0.5);
    let mut filter = Tactical::new();
    let run = run_gnss_faults(&mut filter, &scenario).expect("scenario runs");
    println!("FDE run, 0.5 m noise: {run:?}");
    assert_eq!(run.first_exclusion[0], Some(GNSS_ONSET[0]), "{run:?}");
    assert_eq!(run.missed_after_first[0], 0, "{run:?}");
    let ramp_first = run.first_exclusion[1].expect("the ramp is excluded");
    let ramp_m = scenario.ramp_rate_mps * (ramp_first - GNSS_ONSET[1]) as f64;
    println!("ramp excluded at epoch {ramp_first}: {ramp_m:.1} m");
    assert!(ramp_m < 10.0, "{run:?}");
    assert!(run.missed_after_first[1] <= 3, "{run:?}");
    assert!(run.healthy_exclusions <= 2, "{run:?}");
    assert!(
        run.epochs_outside_3_sigma <= scenario.epochs / 50,
        "{run:?}"
    );
    assert!(run.final_horizontal_error < 1.5, "{run:?}");
}

/// The same faults with the model's own receiver noise (3 m). Fault detection scales with the
/// noise: the step is still excluded at onset and never re-admitted, no healthy satellite is
/// excluded, and the ramp is excluded, but only once it has grown to about 6 pseudorange
/// sigmas (18.9 m measured; the reference needs 5.4 sigmas, 2.7 m at 0.5 m noise), so the
/// bound asserted is 10 sigmas.
///
/// NOT asserted here, and why: at this noise the 45-state filter is not within 3 sigma.
/// Measured: 52 of 180 epochs outside 3 sigma (max 7.9 sigma) over the full run, and even in
/// the first 60 epochs (step only, excluded by FDE) 4 epochs outside (max 3.5 sigma) with 48
/// of ~530 pseudoranges rejected by the model's own 1e-3 gate, where about 0.5 are expected.
/// The same scenario at 0.5 m noise (above) is consistent, so the filter looks overconfident
/// when its pseudorange noise is as large as its model says: an open finding about the
/// generated filter (or the tactical model), not about fault exclusion.
#[test]
fn generated_filter_excludes_gnss_faults_at_model_noise() {
    let scenario = GnssScenario::must_show(TACTICAL_SIGMA_PR);
    let mut filter = Tactical::new();
    let run = run_gnss_faults(&mut filter, &scenario).expect("scenario runs");
    println!("FDE run, 3 m noise: {run:?}");
    assert_eq!(run.first_exclusion[0], Some(GNSS_ONSET[0]), "{run:?}");
    assert_eq!(run.missed_after_first[0], 0, "{run:?}");
    let ramp_first = run.first_exclusion[1].expect("the ramp is excluded");
    let ramp_m = scenario.ramp_rate_mps * (ramp_first - GNSS_ONSET[1]) as f64;
    println!("ramp excluded at epoch {ramp_first}: {ramp_m:.1} m");
    assert!(ramp_m < 10.0 * TACTICAL_SIGMA_PR, "{run:?}");
    assert!(run.missed_after_first[1] <= 3, "{run:?}");
    assert_eq!(run.healthy_exclusions, 0, "{run:?}");
}

/// The three movers (30 %) are rejected, no static landmark is, the filter keeps enough
/// landmarks, and the horizontal position stays within 3 sigma.
#[test]
fn generated_filter_rejects_moving_landmarks_within_3_sigma() {
    let scenario = VisionScenario::must_show(TACTICAL_IMAGE_SIGMA);
    let mut filter = Tactical::new();
    let run = run_vision_faults::<_, 8>(&mut filter, &scenario).expect("scenario runs");
    println!("screened: {run:?}");
    assert_eq!(run.movers_rejected, 3, "{run:?}");
    assert_eq!(run.static_rejected, 0, "{run:?}");
    assert_eq!(run.frames_outside_3_sigma, 0, "{run:?}");
    assert!(run.min_used >= 4, "{run:?}");

    let mut filter = Tactical::new();
    let control = run_vision_faults::<_, 8>(
        &mut filter,
        &VisionScenario {
            monitor: false,
            ..scenario
        },
    )
    .expect("scenario runs");
    println!("unscreened: {control:?}");
}

/// Every NaN/Inf input leaves the generated filter bit-for-bit unchanged.
#[test]
fn generated_filter_ignores_nan_inputs_bit_for_bit() {
    let mut filter = Tactical::new();
    let passed = check_nan_inputs(&mut filter, nadir_camera()).expect("every check passes");
    assert_eq!(passed, 17);
}

/// Every generated module's `INTEGRITY` (every shipped model, every target) passes the
/// runtime's validation.
#[test]
fn every_generated_integrity_config_is_valid() {
    let all = [
        ("tactical_host", generated::tactical_host::INTEGRITY),
        (
            "tactical_host_compact",
            generated::tactical_host_compact::INTEGRITY,
        ),
        (
            "tactical_cortex_m4f",
            generated::tactical_cortex_m4f::INTEGRITY,
        ),
        ("navigation_host", generated::navigation_host::INTEGRITY),
        (
            "navigation_cortex_m4f",
            generated::navigation_cortex_m4f::INTEGRITY,
        ),
        ("mems_host", generated::mems_host::INTEGRITY),
        ("mems_cortex_m4f", generated::mems_cortex_m4f::INTEGRITY),
    ];
    for (name, config) in all {
        assert_eq!(config.validate(), Ok(()), "{name}: {config:?}");
    }
}

/// The runtime config a model's integrity settings become (the codegen's `INTEGRITY`).
fn runtime_config(s: &nav_model::schema::IntegritySettings) -> IntegrityConfig {
    IntegrityConfig {
        gnss_false_alarm: s.gnss_false_alarm,
        gnss_min_satellites: s.gnss_min_satellites,
        missed_detection: s.missed_detection,
        horizontal_alert_limit_m: s.horizontal_alert_limit_m,
        gate_reject_share_alarm: s.gate_reject_share_alarm,
        landmark_min_track: s.landmark_min_track,
        landmark_max_reject_share: s.landmark_max_reject_share,
        landmark_min_used: s.landmark_min_used,
        landmark_window: s.landmark_window,
        landmark_ground_sigma_m: s.landmark_ground_sigma_m,
        landmark_false_alarm: s.landmark_false_alarm,
    }
}

/// For each integrity field and a spread of values around its boundaries, models/tactical.ron
/// with that one value loads exactly when the runtime's `IntegrityConfig::validate` accepts
/// the default config with that one value: the model language is neither looser nor
/// stricter than the runtime.
#[test]
fn model_and_runtime_accept_the_same_integrity_settings() {
    let path = navsynth_tests::repo_root().join("models/tactical.ron");
    // The shipped model's own integrity line goes; each case writes its own.
    let shipped = "    integrity: (landmark_ground_sigma_m: 1.0),\n";
    let text = std::fs::read_to_string(&path).expect("tactical.ron");
    assert!(text.contains(shipped));
    let text = text.replacen(shipped, "", 1);
    let anchor = "    filter: (rate_hz: 10.0, discretisation: SecondOrder),\n";
    assert!(text.contains(anchor));
    let probabilities = [
        "0.0", "-1e-3", "1e-300", "1e-5", "0.4999", "0.5", "0.7", "1.0", "NaN", "inf",
    ];
    let shares = ["-0.1", "0.0", "0.5", "1.0", "1.0001", "NaN", "-inf"];
    let lengths = ["-1.0", "0.0", "1e-9", "40.0", "inf", "NaN"];
    let counts = ["0", "1", "2", "3", "4", "5", "6", "100"];
    let mut fields: Vec<(&str, &[&str])> = vec![];
    for f in [
        "gnss_false_alarm",
        "missed_detection",
        "landmark_false_alarm",
    ] {
        fields.push((f, &probabilities));
    }
    for f in ["landmark_max_reject_share", "gate_reject_share_alarm"] {
        fields.push((f, &shares));
    }
    for f in ["horizontal_alert_limit_m", "landmark_ground_sigma_m"] {
        fields.push((f, &lengths));
    }
    for f in [
        "gnss_min_satellites",
        "landmark_min_track",
        "landmark_window",
        "landmark_min_used",
    ] {
        fields.push((f, &counts));
    }
    let (mut accepted, mut rejected) = (0, 0);
    for (field, values) in fields {
        for value in values {
            let setting = format!("{field}: {value}");
            let edited =
                text.replacen(anchor, &format!("{anchor}    integrity: ({setting}),\n"), 1);
            let model = load_model_str("tactical.ron", &path, &edited);
            // The runtime's verdict on the same value, every other field at its default.
            let mut settings = nav_model::schema::IntegritySettings::default();
            let parsed: f64 = value.parse().expect("number");
            match field {
                "gnss_false_alarm" => settings.gnss_false_alarm = parsed,
                "missed_detection" => settings.missed_detection = parsed,
                "landmark_false_alarm" => settings.landmark_false_alarm = parsed,
                "landmark_max_reject_share" => settings.landmark_max_reject_share = parsed,
                "gate_reject_share_alarm" => settings.gate_reject_share_alarm = parsed,
                "horizontal_alert_limit_m" => settings.horizontal_alert_limit_m = parsed,
                "landmark_ground_sigma_m" => settings.landmark_ground_sigma_m = parsed,
                "gnss_min_satellites" => settings.gnss_min_satellites = parsed as u32,
                "landmark_min_track" => settings.landmark_min_track = parsed as u32,
                "landmark_window" => settings.landmark_window = parsed as u32,
                "landmark_min_used" => settings.landmark_min_used = parsed as u32,
                _ => unreachable!("field list above"),
            }
            let runtime = runtime_config(&settings).validate();
            match (&model, runtime) {
                (Ok(m), Ok(())) => {
                    accepted += 1;
                    // The loaded value is the written one (NaN never loads).
                    assert_eq!(
                        runtime_config(&m.integrity),
                        runtime_config(&settings),
                        "{setting}"
                    );
                }
                (Err(d), Err(IntegrityError::OutOfRange | IntegrityError::NonFinite)) => {
                    rejected += 1;
                    let text = d.render_plain();
                    assert!(text.contains("model::bad-integrity"), "{setting}: {text}");
                    assert!(text.contains(field), "{setting}: {text}");
                    assert!(text.contains("tactical.ron:"), "{setting}: {text}");
                }
                (m, r) => panic!(
                    "{setting}: the model {} but the runtime says {r:?}",
                    if m.is_ok() { "loads" } else { "is rejected" }
                ),
            }
        }
    }
    println!("{accepted} settings accepted by both, {rejected} rejected by both");
    assert!(accepted >= 20 && rejected >= 20, "{accepted} / {rejected}");
}
