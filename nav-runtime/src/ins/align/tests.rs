//! Tests of the static alignment: exact increments of a body at rest (computed in ECEF, and from
//! the INS tests' reference trajectory) recover the attitude; sensor biases produce the analytic
//! tilt and heading errors; a Monte Carlo over random biases and noise reproduces the predicted
//! covariance; bad inputs are errors that change nothing.

// Covariance checks read best with explicit indices.
#![allow(clippy::needless_range_loop)]

use super::*;
use crate::geodesy::{rotation_enu_to_ecef, Geodetic};
use crate::ins::truth::{attitude_error, Path, Trajectory};
use crate::ins::Ins;
use crate::testing::SplitMix64;
use core::f64::consts::PI;
use std::println;

const DT: f64 = 0.01;

fn site(lat_deg: f64) -> AlignmentSite<f64> {
    AlignmentSite {
        latitude: lat_deg.to_radians(),
        longitude: 0.3,
        height: 250.0,
    }
}

/// True attitude body→ENU and the exact (constant) rate and specific force of a body at rest,
/// computed in ECEF: ω_b = C_beᵀ (0, 0, Ω), f_b = C_beᵀ (C_en (0, 0, g)). Only the gravity
/// magnitude is shared with the code under test.
fn at_rest(
    site: &AlignmentSite<f64>,
    roll: f64,
    pitch: f64,
    yaw: f64,
) -> (Quat<f64>, Vec3<f64>, Vec3<f64>) {
    let c_en = rotation_enu_to_ecef(site.latitude, site.longitude);
    let q_en = Quat::from_dcm(&c_en).unwrap();
    let q_nb = Quat::from_euler(roll, pitch, yaw);
    let q_eb = q_en * q_nb;
    let rate = q_eb.conj().rotate(Vec3::new(0.0, 0.0, WGS84_OMEGA_E));
    let up_e = c_en * Vec3::new(0.0, 0.0, normal_gravity(site.latitude, site.height));
    (q_nb, rate, q_eb.conj().rotate(up_e))
}

/// An accumulator fed `seconds` of constant increments `(rate + gyro_bias, force + accel_bias)`.
fn accumulate(rate: Vec3<f64>, force: Vec3<f64>, seconds: f64) -> StaticAlignment<f64> {
    let mut a = StaticAlignment::new(SensorCompensation::default()).unwrap();
    let inc = ImuIncrement {
        dtheta: rate.scale(DT),
        dv: force.scale(DT),
        dt: DT,
    };
    for _ in 0..(seconds / DT).round() as usize {
        a.add(&inc).unwrap();
    }
    a
}

fn exact() -> AlignmentSensorErrors<f64> {
    AlignmentSensorErrors::default()
}

/// Attitude error φ (ENU) with `C_true = exp(φ) C_aligned`.
fn phi(truth: Quat<f64>, aligned: Quat<f64>) -> Vec3<f64> {
    (truth * aligned.conj()).to_rotation_vector()
}

/// An angle difference brought into (−π, π].
fn wrapped(d: f64) -> f64 {
    libm::remainder(d, 2.0 * PI)
}

const ATTITUDES: [(f64, f64, f64); 7] = [
    (0.0, 0.0, 0.0),
    (0.1, -0.05, 1.0),
    (-0.4, 0.3, 2.5),
    (3.0, 0.2, 4.0),  // upside down
    (0.2, 1.45, 5.5), // nose up 83°
    (0.0, -0.7, 3.2),
    (1.2, 0.1, 6.2),
];
const LATITUDES: [f64; 7] = [-70.0, -33.0, 0.0, 12.0, 45.0, 60.0, 84.0];

#[test]
fn exact_increments_recover_the_attitude_everywhere() {
    let mut worst: f64 = 0.0;
    for lat in LATITUDES {
        let s = site(lat);
        for (roll, pitch, yaw) in ATTITUDES {
            let (truth, rate, force) = at_rest(&s, roll, pitch, yaw);
            let acc = accumulate(rate, force, 10.0);
            let a = acc
                .align(&s, &exact(), &AlignmentConfig::default())
                .unwrap();
            let err = attitude_error(a.attitude, truth);
            worst = worst.max(err);
            assert!(err < 1e-6, "lat {lat} attitude {roll},{pitch},{yaw}: {err}");
            // The Euler-angle form (levelling, then gyrocompassing) agrees with TRIAD.
            let (r, p) = level(acc.mean_specific_force());
            let y = gyrocompass_heading(acc.mean_angular_rate(), r, p);
            let euler = Quat::from_euler(r, p, y);
            assert!(
                attitude_error(euler, truth) < 1e-6,
                "euler form at lat {lat}"
            );
            assert!((a.duration - 10.0).abs() < 1e-9 && acc.samples() == 1000);
            assert_eq!(a.mean_angular_rate, acc.mean_angular_rate());
        }
    }
    println!("static alignment, exact increments: worst attitude error {worst:.2e} rad");
}

/// The INS tests' reference trajectory (independent ECEF oracle) at rest gives the same answer,
/// and an INS started from the alignment stays put.
#[test]
fn reference_trajectory_at_rest_aligns_and_the_ins_stays_put() {
    let origin = Geodetic::from_degrees(47.0, 8.5, 430.0);
    for yaw in [0.0, 0.9, 2.0, 3.5, 5.9] {
        let traj = Trajectory::new(origin, Path::Stationary { yaw });
        let truth = traj.sample(0.0).attitude;
        let mut acc = StaticAlignment::new(SensorCompensation::default()).unwrap();
        for k in 0..1500 {
            acc.add(&traj.increment(k as f64 * DT, (k + 1) as f64 * DT))
                .unwrap();
        }
        let s = AlignmentSite {
            latitude: origin.latitude_rad,
            longitude: origin.longitude_rad,
            height: origin.height_m,
        };
        let a = acc
            .align(&s, &exact(), &AlignmentConfig::default())
            .unwrap();
        assert!(attitude_error(a.attitude, truth) < 1e-6, "yaw {yaw}");
        assert!(wrapped(a.yaw - yaw).abs() < 1e-6, "yaw {yaw}: {}", a.yaw);
        assert!(a.roll.abs() < 1e-6 && a.pitch.abs() < 1e-6);
        let mut ins = Ins::new(&a.ins_init(15.0)).unwrap();
        let inc = traj.increment(0.0, DT);
        for _ in 0..6000 {
            ins.step(&inc).unwrap();
        }
        let sol = ins.solution();
        let drift = Vec3::new(
            (sol.latitude - origin.latitude_rad) * 6.37e6,
            (sol.longitude - origin.longitude_rad) * 6.37e6 * origin.latitude_rad.cos(),
            0.0,
        )
        .norm();
        assert!(
            drift < 1e-3,
            "yaw {yaw}: INS from the alignment drifted {drift} m in 60 s"
        );
        assert!((sol.time - 75.0).abs() < 1e-9);
    }
}

/// Leveling: a bias `b` along the nose tilts the pitch by b/g, along the right wing the roll
/// by −b/g; in general φ_E = −b_N/g, φ_N = b_E/g and the heading gains (b_E/g) tan L.
#[test]
fn accelerometer_bias_tilts_by_b_over_g() {
    let b = 2e-3; // m/s², a tactical-grade accelerometer bias
    let s = site(45.0);
    let g = normal_gravity(s.latitude, s.height);
    let (_, rate, force) = at_rest(&s, 0.0, 0.0, 0.0);
    for (axis, expect_pitch, expect_roll) in [(0usize, b / g, 0.0), (1, 0.0, -b / g)] {
        let mut bias = [0.0; 3];
        bias[axis] = b;
        let acc = accumulate(rate, force + Vec3::from_array(bias), 10.0);
        let a = acc
            .align(&s, &exact(), &AlignmentConfig::default())
            .unwrap();
        let (dp, dr) = (a.pitch - 0.0, a.roll - 0.0);
        assert!(
            (dp - expect_pitch).abs() < 0.01 * b / g,
            "axis {axis}: pitch {dp}"
        );
        assert!(
            (dr - expect_roll).abs() < 0.01 * b / g,
            "axis {axis}: roll {dr}"
        );
    }
    // Arbitrary attitude, latitude and bias direction: the full first-order error vector.
    let mut worst_rel: f64 = 0.0;
    for lat in [-50.0, 10.0, 45.0, 70.0] {
        let s = site(lat);
        let g = normal_gravity(s.latitude, s.height);
        for (roll, pitch, yaw) in ATTITUDES {
            let (truth, rate, force) = at_rest(&s, roll, pitch, yaw);
            let bias_body = Vec3::new(1.5e-3, -1.0e-3, 0.7e-3);
            let bias_enu = truth.rotate(bias_body);
            let acc = accumulate(rate, force + bias_body, 10.0);
            let a = acc
                .align(&s, &exact(), &AlignmentConfig::default())
                .unwrap();
            let got = phi(truth, a.attitude);
            let want = Vec3::new(
                -bias_enu.y / g,
                bias_enu.x / g,
                bias_enu.x / g * s.latitude.tan(),
            );
            let rel = (got - want).norm() / want.norm();
            worst_rel = worst_rel.max(rel);
            assert!(
                rel < 0.02,
                "lat {lat} att {roll},{pitch},{yaw}: {got:?} vs {want:?}"
            );
        }
    }
    println!("accelerometer bias: worst relative deviation from b/g analytic {worst_rel:.2e}");
}

/// Gyrocompassing: a gyro bias with east component b_E turns the heading by −b_E/(Ω cos L)
/// and leaves the tilt alone.
#[test]
fn gyro_bias_turns_the_heading_by_b_east_over_earth_rate_cos_latitude() {
    let mut worst_rel: f64 = 0.0;
    for lat in [-60.0, -20.0, 0.0, 30.0, 55.0, 75.0] {
        let s = site(lat);
        for (roll, pitch, yaw) in ATTITUDES {
            let (truth, rate, force) = at_rest(&s, roll, pitch, yaw);
            // 0.02 °/h per axis: a navigation-to-tactical-grade gyro.
            let bias_body = Vec3::new(1.0, -0.6, 0.8).scale(0.02 * PI / 180.0 / 3600.0);
            let b_east = truth.rotate(bias_body).x;
            let acc = accumulate(rate + bias_body, force, 10.0);
            let a = acc
                .align(&s, &exact(), &AlignmentConfig::default())
                .unwrap();
            let got = phi(truth, a.attitude);
            let want = -b_east / (WGS84_OMEGA_E * s.latitude.cos());
            let rel = (got.z - want).abs() / want.abs();
            worst_rel = worst_rel.max(rel);
            assert!(
                rel < 0.03,
                "lat {lat} att {roll},{pitch},{yaw}: {} vs {want}",
                got.z
            );
            assert!(
                got.x.abs() < 1e-9 && got.y.abs() < 1e-9,
                "tilt moved: {got:?}"
            );
            // A rotation about the vertical moves only the yaw, by the same angle.
            let dyaw = wrapped(a.yaw - yaw);
            assert!(
                (dyaw - want).abs() < 0.03 * want.abs(),
                "yaw moved by {dyaw}, want {want}"
            );
        }
    }
    println!("gyro bias: worst relative deviation from b_E/(W cos L) analytic {worst_rel:.2e}");
}

/// Monte Carlo: random biases and white noise reproduce the predicted covariance of φ,
/// including the correlation of the north tilt with the heading.
#[test]
fn monte_carlo_errors_match_the_predicted_covariance() {
    // Tactical-grade gyros (heading dominated by the gyro) and navigation-grade gyros (heading
    // dominated by the north tilt leaking the vertical Earth rate: strong correlation).
    let tactical = AlignmentSensorErrors {
        accel_bias_sigma: 1e-3,
        gyro_bias_sigma: 2e-7,
        velocity_random_walk: 2e-3,
        angle_random_walk: 2e-6,
    };
    let navigation = AlignmentSensorErrors {
        gyro_bias_sigma: 3e-9,
        angle_random_walk: 1e-8,
        ..tactical
    };
    monte_carlo(&tactical, false);
    monte_carlo(&navigation, true);
}

fn monte_carlo(sensors: &AlignmentSensorErrors<f64>, correlated: bool) {
    let sensors = *sensors;
    let s = site(50.0);
    let (truth, rate, force) = at_rest(&s, 0.05, -0.03, 1.3);
    let seconds = 20.0;
    let dt = 0.05;
    let steps = (seconds / dt) as usize;
    let config = AlignmentConfig::default();
    let mut rng = SplitMix64::new(2024);
    let draws = 2000;
    let mut sum = [[0.0f64; 3]; 3];
    let mut predicted = Mat3::zero();
    for _ in 0..draws {
        let gauss3 = |rng: &mut SplitMix64, s: f64| {
            Vec3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()).scale(s)
        };
        let ba = gauss3(&mut rng, sensors.accel_bias_sigma);
        let bg = gauss3(&mut rng, sensors.gyro_bias_sigma);
        let mut acc = StaticAlignment::new(SensorCompensation::default()).unwrap();
        for _ in 0..steps {
            let inc = ImuIncrement {
                dtheta: (rate + bg).scale(dt)
                    + gauss3(&mut rng, sensors.angle_random_walk * dt.sqrt()),
                dv: (force + ba).scale(dt)
                    + gauss3(&mut rng, sensors.velocity_random_walk * dt.sqrt()),
                dt,
            };
            acc.add(&inc).unwrap();
        }
        let a = acc.align(&s, &sensors, &config).unwrap();
        predicted = a.attitude_covariance;
        let e = phi(truth, a.attitude).to_array();
        for (row, ei) in sum.iter_mut().zip(e) {
            for (cell, ej) in row.iter_mut().zip(e) {
                *cell += ei * ej / draws as f64;
            }
        }
    }
    for i in 0..3 {
        let rel = sum[i][i] / predicted.m[i][i] - 1.0;
        println!(
            "axis {i}: MC variance {:.3e}, predicted {:.3e} ({rel:+.3})",
            sum[i][i], predicted.m[i][i]
        );
        // Sampling error of a variance from 2000 draws is sqrt(2/2000) = 3.2 %.
        assert!(rel.abs() < 0.12, "axis {i}: {rel}");
    }
    let rho_mc = sum[1][2] / (sum[1][1] * sum[2][2]).sqrt();
    let rho = predicted.m[1][2] / (predicted.m[1][1] * predicted.m[2][2]).sqrt();
    println!("N-U correlation: MC {rho_mc:.3}, predicted {rho:.3}");
    assert!((rho_mc - rho).abs() < 0.08, "{rho_mc} vs {rho}");
    if correlated {
        assert!(
            rho > 0.5,
            "this case must exercise the correlation, rho = {rho}"
        );
    }
    assert!(sum[0][1].abs() / (sum[0][0] * sum[1][1]).sqrt() < 0.1);
}

/// The predicted sigmas are the textbook ones: tilt σ_a/g, heading σ_g/(Ω cos L) at the equator.
#[test]
fn predicted_sigmas_are_the_textbook_ones() {
    let g = 9.8;
    let p = attitude_error_covariance(1e-3, 1e-7, g, 0.0, true);
    assert!((p.m[0][0].sqrt() - 1e-3 / g).abs() < 1e-15);
    assert!((p.m[1][1].sqrt() - 1e-3 / g).abs() < 1e-15);
    assert!((p.m[2][2].sqrt() - 1e-7 / WGS84_OMEGA_E).abs() < 1e-12);
    assert_eq!(p.m[1][2], 0.0); // tan 0 = 0: no coupling at the equator
    let p = attitude_error_covariance(1e-3, 0.0, g, 60f64.to_radians(), true);
    assert!((p.m[2][2].sqrt() - 1e-3 / g * 3f64.sqrt()).abs() < 1e-12);
    let level_only = attitude_error_covariance(1e-3, 1e-7, g, 0.5, false);
    assert_eq!(level_only.m[2], [0.0; 3]);
}

#[test]
fn f32_alignment_is_accurate_to_a_microradian() {
    let s = site(38.0);
    let s32 = AlignmentSite {
        latitude: s.latitude as f32,
        longitude: s.longitude as f32,
        height: s.height as f32,
    };
    let mut worst: f64 = 0.0;
    for (roll, pitch, yaw) in ATTITUDES {
        let (truth, rate, force) = at_rest(&s, roll, pitch, yaw);
        let mut acc = StaticAlignment::<f32>::new(SensorCompensation::default()).unwrap();
        let inc = ImuIncrement {
            dtheta: rate.scale(DT).cast::<f32>(),
            dv: force.scale(DT).cast::<f32>(),
            dt: DT as f32,
        };
        for _ in 0..6000 {
            acc.add(&inc).unwrap();
        }
        let a = acc
            .align(
                &s32,
                &AlignmentSensorErrors::default(),
                &AlignmentConfig::default(),
            )
            .unwrap();
        let q = Quat::new(
            f64::from(a.attitude.w),
            f64::from(a.attitude.x),
            f64::from(a.attitude.y),
            f64::from(a.attitude.z),
        );
        worst = worst.max(attitude_error(q, truth));
    }
    println!("f32 static alignment (60 s at 100 Hz): worst attitude error {worst:.2e} rad");
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn external_heading_levels_only() {
    for lat in [45.0, 87.0] {
        let s = site(lat);
        let (truth, rate, force) = at_rest(&s, 0.2, -0.1, 2.2);
        let acc = accumulate(rate, force, 10.0);
        let a = acc
            .align_with_heading(&s, &exact(), &AlignmentConfig::default(), 2.2, 0.05)
            .unwrap();
        assert!(attitude_error(a.attitude, truth) < 1e-9, "lat {lat}");
        assert!((a.heading_sigma - 0.05).abs() < 1e-15);
        assert_eq!(a.attitude_covariance.m[1][2], 0.0);
    }
}

#[test]
fn failures_are_values_and_change_nothing() {
    let s = site(45.0);
    let (_, rate, force) = at_rest(&s, 0.1, 0.1, 1.0);
    let config = AlignmentConfig::default();
    let mut acc = accumulate(rate, force, 10.0);
    let before = acc;

    // A bad increment is refused and leaves the accumulator as it was.
    let mut bad = ImuIncrement {
        dtheta: rate.scale(DT),
        dv: force.scale(DT),
        dt: DT,
    };
    bad.dv.y = f64::NAN;
    assert_eq!(
        acc.add(&bad),
        Err(AlignError::Increment(InsError::NonFinite))
    );
    bad.dv.y = 0.0;
    bad.dt = 0.0;
    assert_eq!(
        acc.add(&bad),
        Err(AlignError::Increment(InsError::NonPositiveDt))
    );
    assert_eq!(acc, before);

    // Site, sensor and settings validation.
    let nan_site = AlignmentSite {
        latitude: f64::NAN,
        ..s
    };
    assert_eq!(
        acc.align(&nan_site, &exact(), &config),
        Err(AlignError::NonFinite)
    );
    let polar = AlignmentSite {
        latitude: 89.95f64.to_radians(),
        ..s
    };
    assert_eq!(
        acc.align(&polar, &exact(), &config),
        Err(AlignError::LatitudeOutOfRange)
    );
    let negative = AlignmentSensorErrors {
        gyro_bias_sigma: -1.0,
        ..exact()
    };
    assert_eq!(
        acc.align(&s, &negative, &config),
        Err(AlignError::BadSettings)
    );
    let zero_window = AlignmentConfig {
        min_duration_s: 0.0,
        ..config
    };
    assert_eq!(
        acc.align(&s, &exact(), &zero_window),
        Err(AlignError::BadSettings)
    );
    assert_eq!(
        acc.align_with_heading(&s, &exact(), &config, f64::NAN, 0.1),
        Err(AlignError::NonFinite)
    );
    let bad_comp = SensorCompensation {
        gyro_scale: Vec3::new(-0.95, 0.0, 0.0),
        ..SensorCompensation::default()
    };
    assert_eq!(StaticAlignment::new(bad_comp), Err(AlignError::BadSettings));

    // Too short a window.
    let short = accumulate(rate, force, 2.0);
    assert_eq!(
        short.align(&s, &exact(), &config),
        Err(AlignError::TooShort)
    );

    // Near the pole the horizontal Earth rate is too small.
    let north = site(86.0);
    let (_, rate_n, force_n) = at_rest(&north, 0.0, 0.0, 0.5);
    let acc_n = accumulate(rate_n, force_n, 10.0);
    assert_eq!(
        acc_n.align(&north, &exact(), &config),
        Err(AlignError::NearPole)
    );

    // MEMS gyros (bias 10 °/h) cannot find north at 45°: heading sigma ~ 1 rad.
    let mems = AlignmentSensorErrors {
        gyro_bias_sigma: 10.0 * PI / 180.0 / 3600.0,
        ..exact()
    };
    assert_eq!(
        acc.align(&s, &mems, &config),
        Err(AlignError::HeadingUnobservable)
    );
    assert!(acc.align_with_heading(&s, &mems, &config, 1.0, 0.1).is_ok());

    // Not stationary: vibration, a mean acceleration, a turn.
    let mut shaken = StaticAlignment::new(SensorCompensation::default()).unwrap();
    for k in 0..1000 {
        let shake = if k % 2 == 0 { 1.0 } else { -1.0 };
        let inc = ImuIncrement {
            dtheta: rate.scale(DT),
            dv: (force + Vec3::new(shake, 0.0, 0.0)).scale(DT),
            dt: DT,
        };
        shaken.add(&inc).unwrap();
    }
    assert_eq!(
        shaken.align(&s, &exact(), &config),
        Err(AlignError::NotStationary(
            StationarityCheck::SpecificForceSpread
        ))
    );
    let mut wobbling = StaticAlignment::new(SensorCompensation::default()).unwrap();
    for k in 0..1000 {
        let wobble = if k % 2 == 0 { 0.05 } else { -0.05 };
        let inc = ImuIncrement {
            dtheta: (rate + Vec3::new(0.0, wobble, 0.0)).scale(DT),
            dv: force.scale(DT),
            dt: DT,
        };
        wobbling.add(&inc).unwrap();
    }
    assert_eq!(
        wobbling.align(&s, &exact(), &config),
        Err(AlignError::NotStationary(
            StationarityCheck::AngularRateSpread
        ))
    );
    let accelerating = accumulate(rate, force + Vec3::new(0.0, 0.0, -0.5), 10.0);
    assert_eq!(
        accelerating.align(&s, &exact(), &config),
        Err(AlignError::NotStationary(
            StationarityCheck::GravityMismatch
        ))
    );
    let turning = accumulate(rate + Vec3::new(0.0, 0.0, 0.02), force, 10.0);
    assert_eq!(
        turning.align(&s, &exact(), &config),
        Err(AlignError::NotStationary(StationarityCheck::RotationRate))
    );

    // Reset forgets the data but keeps the compensation.
    acc.reset();
    assert_eq!((acc.samples(), acc.duration()), (0, 0.0));
    assert_eq!(acc.mean_specific_force(), Vec3::zero());
    assert_eq!(acc.align(&s, &exact(), &config), Err(AlignError::TooShort));
}

/// The accumulator compensates raw increments with the calibration it was given, and carries it
/// into the INS initial state.
#[test]
fn calibration_is_applied_and_carried_into_the_ins_init() {
    let s = site(30.0);
    let (truth, rate, force) = at_rest(&s, -0.2, 0.15, 0.7);
    let comp = SensorCompensation {
        gyro_bias: Vec3::new(3e-5, -2e-5, 1e-5),
        gyro_scale: Vec3::new(1e-3, -2e-3, 5e-4),
        accel_bias: Vec3::new(0.05, -0.02, 0.03),
        accel_scale: Vec3::new(2e-3, 1e-3, -1e-3),
    };
    let raw = |v: Vec3<f64>, s: Vec3<f64>, b: Vec3<f64>| {
        Vec3::new(
            (1.0 + s.x) * v.x + b.x,
            (1.0 + s.y) * v.y + b.y,
            (1.0 + s.z) * v.z + b.z,
        )
    };
    let mut acc = StaticAlignment::new(comp).unwrap();
    let inc = ImuIncrement {
        dtheta: raw(rate, comp.gyro_scale, comp.gyro_bias).scale(DT),
        dv: raw(force, comp.accel_scale, comp.accel_bias).scale(DT),
        dt: DT,
    };
    for _ in 0..1000 {
        acc.add(&inc).unwrap();
    }
    let a = acc
        .align(&s, &exact(), &AlignmentConfig::default())
        .unwrap();
    assert!(attitude_error(a.attitude, truth) < 1e-6);
    let init = a.ins_init(3.0);
    assert_eq!(init.compensation, comp);
    assert_eq!(init.velocity_enu, Vec3::zero());
    assert_eq!(
        (init.latitude, init.height, init.time),
        (s.latitude, s.height, 3.0)
    );
}
