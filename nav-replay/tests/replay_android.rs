//! End to end: Android phones of the Google Smartphone Decimeter Challenge 2021 and 2022
//! through the generated moving-receiver filter (models/gnss-pv.ron), f64 and the cortex-m4f
//! f32 code.

use nav_replay::android::{
    read_derived, read_device_gnss, read_ground_truth, read_ground_truth_2022,
};
use nav_replay::report::truth_stats;
use nav_replay::run::{departure, run, Precision, ReceiverModel, RunSettings};
use nav_replay::source::Truth;
use nav_runtime::gnss::PredictionConfig;
use std::path::PathBuf;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/android-gnss/google_decimeter_2021")
        .join(name)
}

fn settings() -> RunSettings {
    RunSettings {
        // The derived file's delays are applied by the importer: the runtime's models stay off.
        prediction: PredictionConfig {
            elevation_mask_rad: 15f64.to_radians(),
            ionosphere: None,
            troposphere: false,
        },
        pseudorange_sigma_m: 5.0,
        fde: true,
    }
}

/// The moving-receiver filter over `epochs`, f64.
fn run_f64(epochs: &[nav_replay::measurement::GnssEpoch]) -> nav_replay::run::RunOutput {
    run(ReceiverModel::Moving, Precision::F64, &settings(), epochs).unwrap()
}

/// Pixel 4 XL, 1430 s of strong multipath: every epoch is solved, fault detection excludes
/// satellites (reported), the filter's gate refuses under 5 % of what is left, the f32 code
/// stays within a centimetre of the f64 run, and the replay is far faster than real time.
#[test]
fn pixel4xl_completes_and_reports_exclusions() {
    let log = read_derived(&data("Pixel4XL_derived.csv")).unwrap();
    let out = run_f64(&log.epochs);
    assert_eq!(out.solutions.len(), 286);
    assert!(out.refused.is_empty());
    let excluded: usize = out.solutions.iter().map(|s| s.excluded.len()).sum();
    let gated: usize = out.solutions.iter().map(|s| s.gate_rejected.len()).sum();
    let used: usize = out.solutions.iter().map(|s| s.used).sum();
    let flagged = out.solutions.iter().filter(|s| s.fault_detected).count();
    println!(
        "Pixel 4 XL: {used} pseudoranges used, {excluded} excluded in {flagged} flagged epochs, {gated} refused by the gate, {:.4} s",
        out.elapsed_s
    );
    assert!(excluded > 0 && flagged > 0);
    assert!(
        (gated as f64) < 0.05 * (used + gated) as f64,
        "{gated} of {}",
        used + gated
    );
    let f32_run = run(
        ReceiverModel::Moving,
        Precision::F32,
        &settings(),
        &log.epochs,
    )
    .unwrap();
    let d = departure(&out.solutions, &f32_run.solutions);
    println!("f32 vs f64: {d:?}");
    assert!(d.max_position_m < 0.01, "{d:?}");
    assert!(1430.0 / out.elapsed_s > 100.0);
}

/// The short Pixel 4 log with its 1 Hz truth: the horizontal error figure. (The truth's
/// height disagrees with the phone's own fix in Pixel4_GnssLog.txt, -29.2 m ellipsoidal, by
/// 62 m, and every constellation's single-point fix sits 55-80 m below it: the vertical figure
/// is not meaningful for this file.)
#[test]
fn pixel4_horizontal_error_against_truth() {
    let log = read_derived(&data("Pixel4_derived.csv")).unwrap();
    let truth = read_ground_truth(&data("Pixel4_ground_truth.csv")).unwrap();
    let out = run_f64(&log.epochs);
    let track = Truth::Track(truth.iter().map(|t| (t.time, t.position_ecef)).collect());
    let s = truth_stats(&out.solutions, &track).unwrap();
    println!("Pixel 4: {s:?}");
    assert_eq!(s.epochs, 7);
    assert!(s.horizontal_rms_m < 10.0, "{s:?}");
}

/// The 2022 excerpt (raw GnssMeasurement fields, 6 epochs of a phone standing still, with
/// truth): the pseudorange rates are used, the solution's speed ends under 0.5 m/s (measured:
/// 0.27 m/s; the truth's is 2 mm/s, and models/gnss-pv.ron lets a car accelerate at 3 m/s^2 per
/// sqrt(Hz)), and the horizontal error has a figure.
#[test]
fn device_gnss_2022_uses_rates_against_truth() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/android-gnss/google_decimeter_2022");
    let log = read_device_gnss(&dir.join("device_gnss.csv")).unwrap();
    let truth = read_ground_truth_2022(&dir.join("ground_truth.csv")).unwrap();
    let out = run_f64(&log.epochs);
    assert_eq!(out.solutions.len(), 6);
    let rates: usize = out.solutions.iter().map(|s| s.rates_used).sum();
    assert!(rates > 60, "{rates} rates used");
    let track = Truth::Track(truth.iter().map(|t| (t.time, t.position_ecef)).collect());
    let s = truth_stats(&out.solutions, &track).unwrap();
    let last = out.solutions.last().unwrap();
    let speed = last.velocity_enu.x.hypot(last.velocity_enu.y);
    println!("2022 excerpt: {s:?}, {rates} rates, final speed {speed:.3} m/s");
    assert_eq!(s.epochs, 6);
    assert!(s.horizontal_rms_m < 10.0, "{s:?}");
    assert!(speed < 0.5, "the phone stands still: {speed} m/s");
}
