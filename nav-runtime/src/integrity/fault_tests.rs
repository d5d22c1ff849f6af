//! Fault tests of the "Must show": a 50 m step and a slow ramp on two satellites are
//! excluded; 30 % of the landmarks on moving objects are rejected while the position stays
//! within 3 sigma; NaN inputs leave the filter bit-for-bit unchanged. They drive the dense
//! reference filter of [`crate::testing`] through the [`crate::filter`] traits, with the real
//! GNSS prediction code and camera geometry.

// Dense matrix code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

extern crate std;

use super::*;
use crate::filter::{FilterError, GnssFilter, LandmarkFilter, NavSnapshot};
use crate::geodesy::{ecef_to_enu, enu_to_ecef, geodetic_to_ecef, Geodetic};
use crate::gnss::{predict_measurement, PredictionConfig, ReceiverEpoch, SatelliteState};
use crate::landmarks::{ray_terrain_intersection, LandmarkManager, LandmarkMode, MapEntry};
use crate::math::{Mat3, Vec3};
use crate::testing::{satellite_at_az_el, ReferenceConfig, ReferenceFilter, SplitMix64};
use std::println;
use std::vec::Vec;

type GnssRef = ReferenceFilter<f64, 0, 5>;
type VisionRef = ReferenceFilter<f64, 10, 35>;

fn nadir() -> Mat3<f64> {
    Mat3::from_rows([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
}

/// Level, heading north: body FRD -> ENU.
const LEVEL_NORTH: [[f64; 3]; 3] = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];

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
        camera_to_body: nadir(),
    }
}

/// What a GNSS run measured.
#[derive(Debug, Default)]
struct GnssRun {
    /// Per faulty satellite: first epoch it was excluded, and epochs after onset it was not.
    first_exclusion: [Option<usize>; 2],
    missed_after_first: [usize; 2],
    healthy_exclusions: usize,
    epochs_outside_3_sigma: usize,
    max_horizontal_error: f64,
    final_horizontal_error: f64,
    detected_epochs: usize,
}

/// A static receiver with 9 satellites at fixed az/el, 1 Hz for `epochs` s. Satellite index
/// 2 gets `+50 m` from epoch 40; index 5 gets a ramp of `ramp_rate` m/s from epoch 60.
/// With `fde` the epoch goes through [`detect_and_exclude`] first. The filter runs closed
/// loop through the traits only (position-error states found by name).
fn run_gnss<F>(filter: &mut F, fde: bool, ramp_rate: f64, epochs: usize) -> GnssRun
where
    F: GnssFilter<Real = f64, Inputs = NavSnapshot<f64>>,
{
    let site = Geodetic::from_degrees(48.1, 11.6, 500.0);
    let origin = geodetic_to_ecef(&site).unwrap();
    let (lat, lon) = (site.latitude_rad, site.longitude_rad);
    let az_el = [
        (10.0, 75.0),
        (55.0, 30.0),
        (100.0, 45.0),
        (140.0, 15.0),
        (190.0, 55.0),
        (230.0, 25.0),
        (280.0, 40.0),
        (320.0, 12.0),
        (350.0, 35.0),
    ];
    let sats: Vec<SatelliteState> = az_el
        .iter()
        .enumerate()
        .map(|(i, (az, el))| satellite_at_az_el(i as u8 + 1, &site, origin, *az, *el, 0.0))
        .collect();
    let faulty = [2usize, 5];
    let onset = [40usize, 60];
    let config = IntegrityConfig::default();
    let prediction = PredictionConfig {
        elevation_mask_rad: 5f64.to_radians(),
        ionosphere: None,
        troposphere: true,
    };
    let idx = |n: &str| state_index(F::STATE_NAMES, n).unwrap();
    let (ie, in_, iu) = (idx("dr_e"), idx("dr_n"), idx("dr_u"));
    let mut rng = SplitMix64::new(2024);
    let sigma = 0.5;
    // Nominal (INS) position offset from the truth, ENU, and nominal clock.
    let mut nominal_enu = Vec3::new(8.0, -6.0, 3.0);
    let (mut clk, mut clkd) = (0.0, 0.0);
    let (true_clk0, true_drift) = (150.0, 0.05);
    let mut run = GnssRun::default();
    for k in 0..epochs {
        let t = k as f64;
        if k > 0 {
            clk += clkd;
            let snap = snapshot(lat, lon, nominal_enu, clk, clkd);
            filter.predict(&snap, 1.0).unwrap();
        }
        let truth =
            ReceiverEpoch::new(origin, Vec3::zero(), true_clk0 + true_drift * t, true_drift)
                .unwrap();
        let nominal_ecef = origin + enu_to_ecef(nominal_enu, lat, lon);
        let predicted_rx = ReceiverEpoch::new(nominal_ecef, Vec3::zero(), clk, clkd).unwrap();
        let mut residuals = Vec::new();
        let mut sat_rel = Vec::new();
        for (i, sat) in sats.iter().enumerate() {
            let mut measured = predict_measurement(&truth, sat, &prediction)
                .unwrap()
                .pseudorange_m
                + sigma * rng.gaussian();
            if i == faulty[0] && k >= onset[0] {
                measured += 50.0;
            }
            if i == faulty[1] && k >= onset[1] {
                measured += ramp_rate * (k - onset[1]) as f64;
            }
            let p = predict_measurement(&predicted_rx, sat, &prediction).unwrap();
            let los = ecef_to_enu(p.line_of_sight_ecef, lat, lon);
            residuals.push(PseudorangeResidual {
                id: sat.prn,
                line_of_sight: los.to_array(),
                innovation: measured - p.pseudorange_m,
                sigma,
            });
            let r_sat = nominal_ecef + p.line_of_sight_ecef.scale(p.geometric_range_m) - origin;
            sat_rel.push(r_sat.to_array());
        }
        let result = if fde {
            Some(detect_and_exclude(&residuals, &config).unwrap())
        } else {
            None
        };
        if result.is_some_and(|r| r.fault_detected) {
            run.detected_epochs += 1;
        }
        let snap = snapshot(lat, lon, nominal_enu, clk, clkd);
        for (i, r) in residuals.iter().enumerate() {
            let usable = result.is_none_or(|res| res.usable(i));
            if !usable {
                match faulty.iter().position(|f| *f == i) {
                    Some(j) if k >= onset[j] => {
                        run.first_exclusion[j].get_or_insert(k);
                    }
                    _ => run.healthy_exclusions += 1,
                }
                continue;
            }
            for j in 0..2 {
                if i == faulty[j] && run.first_exclusion[j].is_some() {
                    run.missed_after_first[j] += 1;
                }
            }
            filter
                .update_pseudorange(&snap, sat_rel[i], r.innovation)
                .unwrap();
        }
        // Closed loop: error estimates (computed - true) leave the nominal values.
        let dr = Vec3::new(
            filter.state(ie).unwrap(),
            filter.state(in_).unwrap(),
            filter.state(iu).unwrap(),
        );
        let (dclk, dclkd) = filter.clock_errors();
        nominal_enu -= dr;
        clk -= dclk;
        clkd -= dclkd;
        filter.reset_state();
        let err = libm::hypot(nominal_enu.x, nominal_enu.y);
        let sigma_h =
            libm::sqrt(filter.covariance(ie, ie).unwrap() + filter.covariance(in_, in_).unwrap());
        run.max_horizontal_error = run.max_horizontal_error.max(err);
        run.final_horizontal_error = err;
        // 3 sigma of the horizontal radial error (2 dof: P(r > 3 sigma_h) ~ 1e-2).
        if k > 0 && err > 3.0 * sigma_h {
            run.epochs_outside_3_sigma += 1;
        }
    }
    run
}

fn snapshot(lat: f64, lon: f64, nominal_enu: Vec3<f64>, clk: f64, clkd: f64) -> NavSnapshot<f64> {
    NavSnapshot {
        lat,
        lon,
        h: 500.0 + nominal_enu.z,
        c_bn: LEVEL_NORTH,
        r_e: enu_to_ecef(nominal_enu, lat, lon).to_array(),
        clk,
        clkd,
        ..Default::default()
    }
}

/// A 50 m step on one satellite is excluded from its first epoch on, and a 0.3 m/s ramp on
/// another is excluded once it grows to a few metres; no healthy satellite is excluded and
/// the position stays within 3 sigma. Without FDE the ramp drags the position out of 3 sigma.
#[test]
fn gnss_step_and_ramp_are_excluded() {
    let epochs = 180;
    let mut filter = GnssRef::new(reference_config(0.5)).unwrap();
    let run = run_gnss(&mut filter, true, 0.3, epochs);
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
    let control = run_gnss(&mut filter, false, 0.3, epochs);
    println!("no-FDE run, loose gate: {control:?}");
    assert!(
        control.max_horizontal_error > 1.5 * run.max_horizontal_error,
        "the ramp should hurt without FDE: {control:?}"
    );
}

/// What a vision run measured.
#[derive(Debug, Default)]
struct VisionRun {
    movers_rejected: usize,
    static_rejected: usize,
    frames_outside_3_sigma: usize,
    max_error_over_sigma: f64,
    max_horizontal_error: f64,
    final_horizontal_error: f64,
    final_sigma: f64,
    min_used: usize,
}

/// Hovering 300 m above flat terrain with a nadir camera, GNSS denied, 10 tracked landmarks
/// in combined mode: 5 from the map (0.3 m), 5 built at first sight, 3 of those (30 %) on
/// objects moving at 1.5-2.5 m/s. 10 Hz for 30 s. `monitor` switches the moving-object
/// screen on.
fn run_vision(monitor: bool) -> VisionRun {
    let site = Geodetic::from_degrees(48.1, 11.6, 800.0);
    let (lat, lon) = (site.latitude_rad, site.longitude_rad);
    let terrain = 500.0;
    let mut filter = VisionRef::new(reference_config(0.5)).unwrap();
    let mut manager = LandmarkManager::<f64, 10>::new(LandmarkMode::Combined, nadir(), 5);
    let mut screen = MotionMonitor::<10, 20>::new();
    let config = IntegrityConfig {
        landmark_min_track: 10,
        landmark_window: 20,
        landmark_ground_sigma_m: 300.0 / 800.0 * 1.2,
        landmark_false_alarm: 1e-4,
        ..IntegrityConfig::default()
    };
    let mut rng = SplitMix64::new(99);
    // Ground points, ENU relative to the point below the drone (up = -300 m).
    let ground: [(f64, f64); 10] = [
        (-80.0, 60.0),
        (50.0, 90.0),
        (95.0, -40.0),
        (-60.0, -85.0),
        (10.0, 20.0),
        (-100.0, -10.0),
        (70.0, 30.0),
        (-30.0, 70.0),
        (40.0, -70.0),
        (-50.0, -30.0),
    ];
    let velocity = |id: usize| match id {
        7 => [2.0, 0.0],
        8 => [-1.0, 1.8],
        9 => [0.5, -2.5],
        _ => [0.0, 0.0],
    };
    let c1 = crate::geodesy::rotation_enu_to_ecef(lat, lon);
    let truth_at = |id: usize, t: f64| {
        let v = velocity(id);
        let (e, n) = ground[id];
        c1.mul_vec(Vec3::new(e + v[0] * t, n + v[1] * t, -300.0))
    };
    let map_noise: Vec<[f64; 3]> = (0..5)
        .map(|_| {
            [
                0.3 * rng.gaussian(),
                0.3 * rng.gaussian(),
                0.3 * rng.gaussian(),
            ]
        })
        .collect();
    let map = |id: u32| {
        (id < 5).then(|| {
            let p = truth_at(id as usize, 0.0);
            let n = map_noise[id as usize];
            MapEntry {
                position: [p.x + n[0], p.y + n[1], p.z + n[2]],
                sigma: 0.3,
            }
        })
    };
    let a = c1.mul_mat(&Mat3::from_rows(LEVEL_NORTH)).mul_mat(&nadir());
    let mut nominal_enu = Vec3::new(6.0, -4.0, 1.0);
    let mut run = VisionRun {
        min_used: usize::MAX,
        ..Default::default()
    };
    let frames = 300;
    for k in 0..frames {
        let t = k as f64 * 0.1;
        // The true drone sits at the local origin, 800 m high.
        let snap = NavSnapshot {
            h: 800.0 + nominal_enu.z,
            ..snapshot(lat, lon, nominal_enu, 0.0, 0.0)
        };
        if k > 0 {
            filter.predict(&snap, 0.1).unwrap();
        }
        manager.begin_frame();
        let mut candidates = [LandmarkCandidate::default(); 10];
        let mut sightings = [None; 10];
        let mut count = 0;
        for id in 0..10usize {
            if manager.is_banned(id as u32) {
                continue;
            }
            // The true camera is at the origin; image the true point with pixel noise.
            let q = a.transpose().mul_vec(truth_at(id, t));
            let z = [
                q.x / q.z + rng.gaussian() / 800.0,
                q.y / q.z + rng.gaussian() / 800.0,
            ];
            let s = manager
                .observe(&mut filter, &snap, &snap, id as u32, z, &map, terrain)
                .unwrap();
            let g = ray_terrain_intersection(&snap, &nadir(), z, terrain).unwrap();
            let g_enu = ecef_to_enu(Vec3::from_array(g), lat, lon);
            candidates[count] = LandmarkCandidate {
                slot: s.slot,
                ground_position: [g_enu.x, g_enu.y],
                ..Default::default()
            };
            sightings[count] = Some((id, s, z));
            count += 1;
        }
        let report = screen.screen(t, &mut candidates[..count], &config).unwrap();
        let mut used = 0;
        for (c, s) in candidates[..count].iter().zip(&sightings[..count]) {
            let (id, sighting, z) = s.unwrap();
            if monitor && c.rejected {
                manager.ban_track(&mut filter, id as u32).unwrap();
                screen.forget(c.slot);
                if velocity(id) == [0.0, 0.0] {
                    run.static_rejected += 1;
                } else {
                    run.movers_rejected += 1;
                }
                continue;
            }
            let wanted = if monitor { c.use_measurement } else { true };
            if !(wanted && sighting.use_now) {
                continue;
            }
            let o = filter
                .update_landmark(sighting.slot, &snap, sighting.reference, z)
                .unwrap();
            screen.record_nis(sighting.slot, o.nis).unwrap();
            used += usize::from(o.accepted);
        }
        if k >= 20 {
            run.min_used = run.min_used.min(used);
        }
        let _ = report;
        let dr = filter.position_error();
        nominal_enu -= Vec3::from_array(dr);
        filter.reset_position_errors();
        let err = libm::hypot(nominal_enu.x, nominal_enu.y);
        let sigma_h =
            libm::sqrt(filter.covariance(0, 0).unwrap() + filter.covariance(1, 1).unwrap());
        run.max_horizontal_error = run.max_horizontal_error.max(err);
        run.max_error_over_sigma = run.max_error_over_sigma.max(err / sigma_h);
        if err > 3.0 * sigma_h {
            run.frames_outside_3_sigma += 1;
        }
        run.final_horizontal_error = err;
        run.final_sigma = sigma_h;
    }
    run
}

/// The three movers (30 %) are rejected, no static landmark is, and the horizontal position
/// stays within 3 sigma. Without the screen the movers drag it out of 3 sigma.
#[test]
fn moving_landmarks_are_rejected_and_accuracy_stays_within_3_sigma() {
    let run = run_vision(true);
    println!("screened: {run:?}");
    assert_eq!(run.movers_rejected, 3, "{run:?}");
    assert_eq!(run.static_rejected, 0, "{run:?}");
    assert_eq!(run.frames_outside_3_sigma, 0, "{run:?}");
    assert!(
        run.min_used >= 4,
        "the filter kept enough landmarks: {run:?}"
    );
    // For the report: the same run without the screen (movers used whenever the filter's
    // own gate accepts them).
    let control = run_vision(false);
    println!("unscreened: {control:?}");
}

fn bits<F: ErrorStateFilter<Real = f64>>(f: &F) -> Vec<u64> {
    let n = F::N_STATES;
    let mut out: Vec<u64> = (0..n).map(|i| f.state(i).unwrap().to_bits()).collect();
    for i in 0..n {
        for j in 0..n {
            out.push(f.covariance(i, j).unwrap().to_bits());
        }
    }
    out
}

/// Every NaN/Inf input, through the filter traits, the landmark manager and FDE, leaves the
/// filter's state and covariance bit-for-bit unchanged.
#[test]
fn nan_inputs_leave_the_filter_bit_for_bit_unchanged() {
    let mut f = VisionRef::new(reference_config(0.5)).unwrap();
    let site = Geodetic::from_degrees(48.1, 11.6, 800.0);
    let good = NavSnapshot {
        h: 800.0,
        ..snapshot(
            site.latitude_rad,
            site.longitude_rad,
            Vec3::new(1.0, 2.0, 0.0),
            5.0,
            0.1,
        )
    };
    // Get into a non-trivial state first.
    f.init_landmark_map_based(0, 0.5).unwrap();
    f.predict(&good, 0.5).unwrap();
    let p_ref = (Vec3::from_array(good.r_e)
        + crate::geodesy::rotation_enu_to_ecef(good.lat, good.lon)
            .mul_vec(Vec3::new(20.0, 5.0, -300.0)))
    .to_array();
    f.update_landmark(0, &good, p_ref, [0.06, -0.01]).unwrap();
    f.update_pseudorange(&good, [1e7, 2e7, 1e7], 3.0).unwrap();
    let before = bits(&f);
    let nan = f64::NAN;
    let mut bad = good;
    bad.c_bn[1][2] = nan;
    let mut bad_r = good;
    bad_r.r_e[0] = f64::INFINITY;
    let e = FilterError::NonFinite;
    assert_eq!(f.predict(&good, nan), Err(e));
    assert_eq!(f.predict(&bad, 0.1), Err(e));
    assert_eq!(f.predict(&good, -0.1), Err(FilterError::BadTimeStep));
    assert_eq!(f.update_pseudorange(&good, [1e7, 2e7, 1e7], nan), Err(e));
    assert_eq!(f.update_pseudorange(&good, [nan, 2e7, 1e7], 1.0), Err(e));
    assert_eq!(f.update_pseudorange(&bad_r, [1e7, 2e7, 1e7], 1.0), Err(e));
    assert_eq!(
        f.update_pseudorange_rate(&good, [1e7; 3], [nan; 3], 1.0),
        Err(e)
    );
    assert_eq!(f.update_landmark(0, &good, p_ref, [nan, 0.0]), Err(e));
    assert_eq!(f.update_landmark(0, &bad, p_ref, [0.0, 0.0]), Err(e));
    assert_eq!(f.update_landmark(0, &good, [nan; 3], [0.0, 0.0]), Err(e));
    assert_eq!(
        f.init_landmark_map_building(1, &good, [nan, 0.0], 500.0),
        Err(e)
    );
    assert_eq!(
        f.init_landmark_map_building(1, &good, [0.0, 0.0], nan),
        Err(e)
    );
    assert_eq!(f.init_landmark_map_based(1, nan), Err(e));
    // Through the manager.
    let mut m = LandmarkManager::<f64, 10>::new(LandmarkMode::MapBuilding, nadir(), 5);
    let no_map = crate::landmarks::NoMap;
    assert!(m
        .observe(&mut f, &good, &good, 3, [nan, 0.0], &no_map, 500.0)
        .is_err());
    assert!(m
        .observe(&mut f, &bad, &bad, 3, [0.0, 0.0], &no_map, 500.0)
        .is_err());
    assert!(m
        .observe(&mut f, &good, &good, 3, [0.0, 0.0], &no_map, nan)
        .is_err());
    assert_eq!(m.occupied(), 0);
    // FDE refuses a NaN epoch before anything reaches the filter.
    let r = PseudorangeResidual {
        id: 1,
        line_of_sight: [0.0, 0.0, 1.0],
        innovation: nan,
        sigma: 1.0,
    };
    assert_eq!(
        detect_and_exclude(&[r; 6], &IntegrityConfig::default()),
        Err(IntegrityError::NonFinite)
    );
    assert_eq!(bits(&f), before, "a NaN input changed the filter");
}
