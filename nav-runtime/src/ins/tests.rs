//! Tests of the strapdown mechanisation against exact reference trajectories, analytic error
//! dynamics (Schuler), the analytic coning motion, and the error/sign contracts.

use super::truth::{attitude_error, horizontal_error, Path, Trajectory};
use super::*;
use crate::geodesy::Geodetic;
use core::f64::consts::PI;

const DT: f64 = 0.01;

fn origin() -> Geodetic {
    Geodetic::from_degrees(45.0, 10.0, 100.0)
}

/// Run an INS along `traj` for `steps` IMU steps, feeding the truth vertical each step and
/// adding `accel_bias` (m/s², body) to the raw increments. Calls `check(t, ins, truth)` every
/// `every` steps.
fn fly<F: FnMut(f64, &Ins<f64>, &super::truth::TruthSample)>(
    traj: &Trajectory,
    steps: usize,
    accel_bias: Vec3<f64>,
    every: usize,
    mut check: F,
) -> Ins<f64> {
    let mut ins = Ins::new(&traj.init(0.0)).unwrap();
    for k in 1..=steps {
        let (t0, t1) = ((k - 1) as f64 * DT, k as f64 * DT);
        let mut inc = traj.increment(t0, t1);
        inc.dv += accel_bias.scale(DT);
        let truth = traj.sample(t1);
        ins.step_with_vertical(&inc, truth.position.height_m, truth.velocity_enu.z)
            .unwrap();
        if k % every == 0 {
            check(t1, &ins, &truth);
        }
    }
    ins
}

#[test]
fn stationary_ins_stays_put_for_an_hour() {
    let traj = Trajectory::new(origin(), Path::Stationary { yaw: 0.5 });
    let inc = traj.increment(0.0, DT);
    // The truth is time invariant, so its increments are constant: feed the same one.
    let later = traj.increment(1234.0, 1234.0 + DT);
    let rate = |i: &ImuIncrement<f64>| (i.dtheta.scale(1.0 / i.dt), i.dv.scale(1.0 / i.dt));
    let ((w0, f0), (w1, f1)) = (rate(&inc), rate(&later));
    assert!((w0 - w1).norm() < 1e-18 && (f0 - f1).norm() < 1e-12);
    let truth = traj.sample(0.0);
    let mut ins = Ins::new(&traj.init(0.0)).unwrap();
    for _ in 0..360_000 {
        ins.step(&inc).unwrap();
    }
    let sol = ins.solution();
    let (de, dn) = horizontal_error(sol.latitude, sol.longitude, sol.height, &truth);
    let drift = (de * de + dn * dn).sqrt();
    std::println!("stationary 1 h drift: {drift:.3e} m");
    assert!(drift < 0.01, "drift {drift} m");
    assert!((sol.time - 3600.0).abs() < 1e-9);
    assert!(sol.velocity_enu.norm() < 1e-6);
    assert!(attitude_error(sol.attitude, truth.attitude) < 1e-9);
    // Outputs: specific force balances gravity, the rate is the Earth rate.
    assert!((sol.specific_force_enu - Vec3::new(0.0, 0.0, 9.806)).norm() < 2e-3);
    assert!((sol.angular_rate_body.norm() - crate::geodesy::WGS84_OMEGA_E).abs() < 1e-15);
}

#[test]
fn accelerometer_bias_drifts_like_the_schuler_formula() {
    // Heading north, bias along body x: the north channel sees it. Textbook (Titterton &
    // Weston §12.3): δr_n(t) = b/ω_s² (1 − cos ω_s t), ω_s² = g/(R_M + h).
    let o = origin();
    let traj = Trajectory::new(o, Path::Stationary { yaw: 0.0 });
    let bias = 1e-3;
    let g = normal_gravity(o.latitude_rad, o.height_m);
    let ws2 = g / (meridian_radius(o.latitude_rad) + o.height_m);
    let expected = |t: f64| bias / ws2 * (1.0 - (ws2.sqrt() * t).cos());
    let peak = 2.0 * bias / ws2;
    let mut worst: f64 = 0.0;
    let mut at_end = (0.0, 0.0);
    fly(
        &traj,
        180_000,
        Vec3::new(bias, 0.0, 0.0),
        30_000,
        |t, ins, truth| {
            let s = ins.solution();
            let (de, dn) = horizontal_error(s.latitude, s.longitude, s.height, truth);
            let mag = (de * de + dn * dn).sqrt();
            worst = worst.max((mag - expected(t)).abs() / peak);
            at_end = (mag, expected(t));
            assert!(dn > 0.0, "bias pushes north");
        },
    );
    let rel = (at_end.0 - at_end.1).abs() / at_end.1;
    std::println!(
        "Schuler 30 min: INS {:.2} m, formula {:.2} m, rel {rel:.3e}, worst/peak {worst:.3e}",
        at_end.0,
        at_end.1
    );
    assert!(rel < 0.03, "relative error {rel}");
    assert!(worst < 0.03, "shape error {worst}");
}

/// The classic coning motion (Savage, Strapdown Analytics §7.1.1.1.1): body attitude
/// `q(t) = [cos(a/2), 0, sin(a/2) cos Wt, sin(a/2) sin Wt]`, body rate
/// `ω = [−2 sin²(a/2) W, −sin(a) W sin Wt, sin(a) W cos Wt]`. Integrates the body attitude with
/// and without the coning term and compares with the exact `q(t)`.
fn coning_error(corrected: bool, a: f64, w: f64, dt: f64, steps: usize) -> f64 {
    let exact = |t: f64| {
        let (s, c) = ((a / 2.0).sin(), (a / 2.0).cos());
        Quat::new(c, 0.0, s * (w * t).cos(), s * (w * t).sin())
    };
    // Analytic integrals of ω over [t0, t1].
    let increment = |t0: f64, t1: f64| {
        Vec3::new(
            -2.0 * (a / 2.0).sin().powi(2) * w * (t1 - t0),
            a.sin() * ((w * t1).cos() - (w * t0).cos()),
            a.sin() * ((w * t1).sin() - (w * t0).sin()),
        )
    };
    let mut q = exact(0.0);
    // The IMU was running before t = 0: the first step has a previous increment too.
    let mut previous = increment(-dt, 0.0);
    for k in 1..=steps {
        let d = increment((k - 1) as f64 * dt, k as f64 * dt);
        let phi = if corrected {
            coning_rotation_vector(previous, d)
        } else {
            d
        };
        q = (q * Quat::from_rotation_vector(phi)).normalized().unwrap();
        previous = d;
    }
    attitude_error(q, exact(steps as f64 * dt))
}

#[test]
fn coning_correction_beats_plain_integration_by_orders_of_magnitude() {
    let (a, w, dt, steps) = (0.1, 2.0 * PI, DT, 6000);
    let plain = coning_error(false, a, w, dt, steps);
    let coned = coning_error(true, a, w, dt, steps);
    // Drift rate of the plain (one-sample) algorithm for this motion (Savage, Strapdown
    // Analytics §7.1.1.1.1; Ignagni 1990): ½ sin²a W (1 − sin λ / λ), λ = W Δt (≈ a² W λ²/12).
    // The two-sample term removes (1/12)|Δθ_{k-1} × Δθ_k| per step, which for coning is
    // (1/3) sin²a sin²(λ/2) sin λ; the residual rate is ≈ a² W λ⁴ / 60.
    let lambda = w * dt;
    let t = steps as f64 * dt;
    let s2 = a.sin().powi(2);
    let plain_rate = 0.5 * s2 * w * (1.0 - lambda.sin() / lambda);
    let term_rate = s2 * (lambda / 2.0).sin().powi(2) * lambda.sin() / 3.0 / dt;
    let predicted_plain = plain_rate * t;
    let predicted_coned = (plain_rate - term_rate) * t;
    std::println!(
        "coning 60 s: plain {plain:.4e} rad (formula {predicted_plain:.4e}), \
         corrected {coned:.4e} rad (formula {predicted_coned:.4e})"
    );
    assert!((plain - predicted_plain).abs() < 0.01 * predicted_plain);
    assert!((coned - predicted_coned).abs() < 0.05 * predicted_coned);
    assert!(coned * 1000.0 < plain, "ratio {}", plain / coned);
}

/// Classic sculling motion in a non-rotating frame: angular oscillation `θ_x = A sin Wt` in phase
/// with a body-y specific force `B sin Wt`. The reference-frame velocity after whole periods is
/// exactly `v = (0, 0, B T J1(A))` (Bessel J1, since ⟨sin Wt · sin(A sin Wt)⟩ = J1(A)). Returns
/// the velocity error of the integrated solution with or without the sculling terms.
fn sculling_error(with_sculling: bool, a: f64, w: f64, b: f64, dt: f64, steps: usize) -> f64 {
    let increment = |t0: f64, t1: f64| ImuIncrement {
        dtheta: Vec3::new(a * ((w * t1).sin() - (w * t0).sin()), 0.0, 0.0),
        dv: Vec3::new(0.0, -b / w * ((w * t1).cos() - (w * t0).cos()), 0.0),
        dt: t1 - t0,
    };
    let mut q = Quat::identity();
    let mut v = Vec3::zero();
    let mut previous = increment(-dt, 0.0);
    for k in 1..=steps {
        let inc = increment((k - 1) as f64 * dt, k as f64 * dt);
        let dv_body = if with_sculling {
            sculling_velocity_change(&previous, &inc)
        } else {
            // Rotation compensation only (first-order algorithm).
            inc.dv + inc.dtheta.cross(inc.dv).scale(0.5)
        };
        v += q.rotate(dv_body);
        let phi = coning_rotation_vector(previous.dtheta, inc.dtheta);
        q = (q * Quat::from_rotation_vector(phi)).normalized().unwrap();
        previous = inc;
    }
    let exact = Vec3::new(0.0, 0.0, b * steps as f64 * dt * libm::j1(a));
    (v - exact).norm()
}

#[test]
fn sculling_correction_beats_rotation_compensation_alone() {
    // 2 Hz for 60 s: 120 whole periods, so the Bessel closed form applies.
    let (a, w, b, dt, steps) = (0.1, 4.0 * PI, 1.0, DT, 6000);
    let plain = sculling_error(false, a, w, b, dt, steps);
    let sculled = sculling_error(true, a, w, b, dt, steps);
    std::println!(
        "sculling 60 s: rotation-compensation only {plain:.3e} m/s, with sculling {sculled:.3e} m/s \
         (of {:.3} m/s rectified)",
        b * 60.0 * libm::j1(a)
    );
    assert!(sculled * 100.0 < plain, "ratio {}", plain / sculled);
    assert!(sculled < 1e-4, "{sculled}");
}

#[test]
fn full_ins_under_coning_on_the_rotating_earth() {
    // The coning motion of the attitude test, now through the whole mechanisation: superposed on
    // a stationary body on the rotating Earth (Earth rate in the nav frame, gravity rotating in
    // the wobbling body, so coning, sculling and the nav-frame terms all act at once).
    let (a, w) = (0.1, 2.0 * PI);
    let traj = Trajectory::new(origin(), Path::Stationary { yaw: 0.3 }).with_coning(a, w);
    // The truth's rate is the analytic derivative of its attitude: check it by differences.
    let (t, h) = (0.37, 1e-5);
    let (q0, q1) = (traj.sample(t - h).attitude, traj.sample(t + h).attitude);
    let numeric = (q0.conj() * q1).to_rotation_vector().scale(0.5 / h);
    let s = traj.sample(t);
    let earth_in_body = s
        .attitude
        .conj()
        .rotate(crate::geodesy::earth_rate_enu(s.position.latitude_rad));
    // ω_nb = ω_ib − C_nb ω_ie (the nav frame of a stationary body turns at the Earth rate only).
    assert!((numeric - (s.angular_rate_body - earth_in_body)).norm() < 1e-8);
    let mut worst_att: f64 = 0.0;
    let mut worst_pos: f64 = 0.0;
    fly(&traj, 6000, Vec3::zero(), 10, |_, ins, truth| {
        let s = ins.solution();
        worst_att = worst_att.max(attitude_error(s.attitude, truth.attitude));
        let (de, dn) = horizontal_error(s.latitude, s.longitude, s.height, truth);
        worst_pos = worst_pos.max((de * de + dn * dn).sqrt());
    });
    // The attitude-only test leaves ≈ 1e-6 rad after 60 s for this motion (≈ 1.2e-3 rad without
    // the coning term); the INS must match that order.
    std::println!("coning in full INS 60 s: att {worst_att:.3e} rad, pos {worst_pos:.3e} m");
    assert!(worst_att < 3e-6, "attitude {worst_att}");
    assert!(worst_pos < 0.05, "position {worst_pos}");
}

#[test]
fn circle_track_is_followed_tightly() {
    let traj = Trajectory::new(
        origin(),
        Path::Circle {
            radius: 100.0,
            speed: 10.0,
        },
    );
    let mut worst_pos: f64 = 0.0;
    let mut worst_vel: f64 = 0.0;
    let mut worst_att: f64 = 0.0;
    fly(&traj, 18_000, Vec3::zero(), 10, |_, ins, truth| {
        let s = ins.solution();
        let (de, dn) = horizontal_error(s.latitude, s.longitude, s.height, truth);
        worst_pos = worst_pos.max((de * de + dn * dn).sqrt());
        worst_vel = worst_vel.max((s.velocity_enu - truth.velocity_enu).norm());
        worst_att = worst_att.max(attitude_error(s.attitude, truth.attitude));
    });
    std::println!(
        "circle 180 s f64: pos {worst_pos:.3e} m, vel {worst_vel:.3e} m/s, att {worst_att:.3e} rad"
    );
    assert!(worst_pos < 1e-3, "position {worst_pos}");
    assert!(worst_vel < 1e-4, "velocity {worst_vel}");
    assert!(worst_att < 1e-7, "attitude {worst_att}");
}

#[test]
fn circle_track_in_f32() {
    let traj = Trajectory::new(
        origin(),
        Path::Circle {
            radius: 100.0,
            speed: 10.0,
        },
    );
    let i = traj.init(0.0);
    let init = InsInit::<f32> {
        time: 0.0,
        latitude: i.latitude as f32,
        longitude: i.longitude as f32,
        height: i.height as f32,
        velocity_enu: i.velocity_enu.cast(),
        attitude: Quat::new(
            i.attitude.w as f32,
            i.attitude.x as f32,
            i.attitude.y as f32,
            i.attitude.z as f32,
        ),
        compensation: SensorCompensation::default(),
    };
    // The f32 start point itself is rounded (≈ 0.3 m in latitude); measure drift from it.
    let start_truth = traj.sample(0.0);
    let mut ins = Ins::new(&init).unwrap();
    let s0 = ins.solution();
    let offset = horizontal_error(
        s0.latitude as f64,
        s0.longitude as f64,
        s0.height as f64,
        &start_truth,
    );
    let mut worst: f64 = 0.0;
    for k in 1..=6000 {
        let (t0, t1) = ((k - 1) as f64 * DT, k as f64 * DT);
        let inc = traj.increment(t0, t1);
        let inc32 = ImuIncrement {
            dtheta: inc.dtheta.cast(),
            dv: inc.dv.cast(),
            dt: DT as f32,
        };
        let truth = traj.sample(t1);
        ins.step_with_vertical(
            &inc32,
            truth.position.height_m as f32,
            truth.velocity_enu.z as f32,
        )
        .unwrap();
        let s = ins.solution();
        let (de, dn) = horizontal_error(
            s.latitude as f64,
            s.longitude as f64,
            s.height as f64,
            &truth,
        );
        worst = worst.max(((de - offset.0).powi(2) + (dn - offset.1).powi(2)).sqrt());
    }
    std::println!("circle 60 s f32: worst drift {worst:.3e} m");
    // Measured 0.195 m. Likely cause (estimated, not isolated): f32 rounding of the attitude
    // quaternion (≈ 6e-8 rad per step) random-walks into tilt, and tilt times g into horizontal
    // acceleration.
    assert!(worst < 0.5, "f32 drift {worst} m");
}

fn perturbed_pair() -> (Ins<f64>, Ins<f64>, Correction<f64>) {
    let traj = Trajectory::new(
        origin(),
        Path::Circle {
            radius: 100.0,
            speed: 10.0,
        },
    );
    let mut init = traj.init(3.0);
    init.compensation = SensorCompensation {
        gyro_bias: Vec3::new(1e-4, -2e-4, 3e-4),
        gyro_scale: Vec3::new(1e-3, 2e-3, -1e-3),
        accel_bias: Vec3::new(0.01, -0.02, 0.03),
        accel_scale: Vec3::new(-2e-3, 1e-3, 3e-3),
    };
    let truth = Ins::new(&init).unwrap();
    let err = Correction {
        position_east: 12.0,
        position_north: -7.0,
        velocity_east: 0.3,
        velocity_north: -0.2,
        attitude: Vec3::new(2e-3, -1e-3, 5e-3),
        gyro_bias: Vec3::new(2e-5, 1e-5, -3e-5),
        gyro_scale: Vec3::new(-5e-4, 4e-4, 1e-4),
        accel_bias: Vec3::new(-3e-3, 2e-3, 1e-3),
        accel_scale: Vec3::new(2e-4, -3e-4, 5e-4),
    };
    // Build the erroneous INS independently of apply_correction: r_ins = r_true + δr through
    // ECEF, v_ins = v_true + δv, C_ins = exp(−φ) C_true, and a compensation whose outputs are
    // (1 + ΔK)·true + Δb.
    let sol = truth.solution();
    let up = crate::geodesy::rotation_enu_to_ecef(sol.latitude, sol.longitude);
    let r_true = crate::geodesy::geodetic_to_ecef(&Geodetic {
        latitude_rad: sol.latitude,
        longitude_rad: sol.longitude,
        height_m: sol.height,
    })
    .unwrap();
    let r_bad = r_true + up * Vec3::new(err.position_east, err.position_north, 0.0);
    let g_bad = crate::geodesy::ecef_to_geodetic(r_bad).unwrap();
    let mut bad_init = init;
    bad_init.latitude = g_bad.latitude_rad;
    bad_init.longitude = g_bad.longitude_rad;
    bad_init.velocity_enu.x += err.velocity_east;
    bad_init.velocity_enu.y += err.velocity_north;
    bad_init.attitude = Quat::from_rotation_vector(-err.attitude) * init.attitude;
    // raw = (1+s)·c + b with c = (1+Δs)·true + Δb ⇒ the erroneous compensation (s̃, b̃) solves
    // (1+s̃)·c + b̃ = raw for the true (s, b).
    let c = &init.compensation;
    let wrong = |s: f64, b: f64, ds: f64, db: f64| {
        // (1+s)true + b = (1+s̃)((1+ds)true + db) + b̃  for all true.
        let gain = (1.0 + s) / (1.0 + ds);
        (gain - 1.0, b - gain * db)
    };
    let mut comp = *c;
    for i in 0..3 {
        let gs = c.gyro_scale.to_array()[i];
        let gb = c.gyro_bias.to_array()[i];
        let (s, b) = wrong(
            gs,
            gb,
            err.gyro_scale.to_array()[i],
            err.gyro_bias.to_array()[i],
        );
        let as_ = c.accel_scale.to_array()[i];
        let ab = c.accel_bias.to_array()[i];
        let (s2, b2) = wrong(
            as_,
            ab,
            err.accel_scale.to_array()[i],
            err.accel_bias.to_array()[i],
        );
        let set = |v: &mut Vec3<f64>, x: f64| match i {
            0 => v.x = x,
            1 => v.y = x,
            _ => v.z = x,
        };
        set(&mut comp.gyro_scale, s);
        set(&mut comp.gyro_bias, b);
        set(&mut comp.accel_scale, s2);
        set(&mut comp.accel_bias, b2);
    }
    bad_init.compensation = comp;
    (truth, Ins::new(&bad_init).unwrap(), err)
}

#[test]
fn correction_round_trip_recovers_the_truth() {
    let (truth, mut bad, err) = perturbed_pair();
    let t = truth.solution();
    // The perturbation really is a perturbation (the check below is not vacuous).
    assert!(attitude_error(bad.solution().attitude, t.attitude) > 5e-3);
    bad.apply_correction(&err).unwrap();
    let s = bad.solution();
    let traj_truth = super::truth::TruthSample {
        position: Geodetic {
            latitude_rad: t.latitude,
            longitude_rad: t.longitude,
            height_m: t.height,
        },
        position_ecef: crate::geodesy::geodetic_to_ecef(&Geodetic {
            latitude_rad: t.latitude,
            longitude_rad: t.longitude,
            height_m: t.height,
        })
        .unwrap(),
        velocity_enu: t.velocity_enu,
        attitude: t.attitude,
        angular_rate_body: Vec3::zero(),
        specific_force_body: Vec3::zero(),
    };
    let (de, dn) = horizontal_error(s.latitude, s.longitude, s.height, &traj_truth);
    std::println!("round trip residual: east {de:.2e} m, north {dn:.2e} m");
    // Metre-to-radian conversion at the erroneous latitude: second order, ~δr²/R ≈ 1e-5 m.
    assert!((de * de + dn * dn).sqrt() < 1e-4);
    assert!((s.velocity_enu - t.velocity_enu).norm() < 1e-12);
    assert!(attitude_error(s.attitude, t.attitude) < 1e-12);
    let (a, b) = (bad.compensation(), truth.compensation());
    for (x, y) in [
        (a.gyro_bias, b.gyro_bias),
        (a.gyro_scale, b.gyro_scale),
        (a.accel_bias, b.accel_bias),
        (a.accel_scale, b.accel_scale),
    ] {
        assert!((x - y).norm() < 1e-15, "{x:?} vs {y:?}");
    }
}

#[test]
fn closed_loop_correction_stops_the_drift() {
    // A biased accelerometer drives the INS off; after 10 s the "filter" (here: the exact errors
    // read from the truth) corrects position, velocity, attitude and the bias; afterwards the
    // INS stays on the truth although the sensor is still biased.
    let traj = Trajectory::new(origin(), Path::Stationary { yaw: 0.8 });
    let bias = Vec3::new(1e-3, -2e-3, 5e-4);
    let mut ins = Ins::new(&traj.init(0.0)).unwrap();
    let raw = |k: usize| {
        let mut inc = traj.increment((k - 1) as f64 * DT, k as f64 * DT);
        inc.dv += bias.scale(DT);
        inc
    };
    let truth = traj.sample(0.0);
    for k in 1..=1000 {
        ins.step(&raw(k)).unwrap();
    }
    let s = ins.solution();
    let (de, dn) = horizontal_error(s.latitude, s.longitude, s.height, &truth);
    assert!(
        (de * de + dn * dn).sqrt() > 0.05,
        "the bias must have moved the INS"
    );
    let dv = s.velocity_enu - truth.velocity_enu;
    // φ with C_true = (I + [φ×]) C_ins, i.e. the rotation vector of q_true ⊗ q_ins*.
    let phi = (truth.attitude * s.attitude.conj()).to_rotation_vector();
    ins.apply_correction(&Correction {
        position_east: de,
        position_north: dn,
        velocity_east: dv.x,
        velocity_north: dv.y,
        attitude: phi,
        accel_bias: bias, // compensated output = true + bias (compensation was zero)
        ..Default::default()
    })
    .unwrap();
    let mut worst: f64 = 0.0;
    for k in 1001..=7000 {
        ins.step(&raw(k)).unwrap();
        let s = ins.solution();
        let (de, dn) = horizontal_error(s.latitude, s.longitude, s.height, &truth);
        worst = worst.max((de * de + dn * dn).sqrt());
    }
    std::println!("after closed-loop correction, 60 s: worst {worst:.3e} m");
    // Uncorrected, the bias alone would add ½·2.2e-3·60² ≈ 4 m.
    assert!(worst < 1e-3, "{worst}");
}

#[test]
fn correction_signs_follow_the_table() {
    let traj = Trajectory::new(origin(), Path::Stationary { yaw: 1.0 });
    let base = Ins::new(&traj.init(0.0)).unwrap();
    let b = base.solution();
    let lat = b.latitude;
    let h = b.height;
    // +1 m north error ⇒ latitude decreases by 1/(R_M + h).
    let mut ins = base.clone();
    ins.apply_correction(&Correction {
        position_north: 1.0,
        ..Default::default()
    })
    .unwrap();
    let d = ins.solution().latitude - lat;
    assert!((d + 1.0 / (meridian_radius(lat) + h)).abs() < 1e-15);
    // +1 m east error ⇒ longitude decreases by 1/((R_N + h) cos φ).
    let mut ins = base.clone();
    ins.apply_correction(&Correction {
        position_east: 1.0,
        ..Default::default()
    })
    .unwrap();
    let d = ins.solution().longitude - b.longitude;
    assert!((d + 1.0 / ((prime_vertical_radius(lat) + h) * lat.cos())).abs() < 1e-15);
    // Velocity error subtracts.
    let mut ins = base.clone();
    ins.apply_correction(&Correction {
        velocity_east: 0.5,
        velocity_north: -0.25,
        ..Default::default()
    })
    .unwrap();
    let v = ins.solution().velocity_enu - b.velocity_enu;
    assert!((v - Vec3::new(-0.5, 0.25, 0.0)).norm() < 1e-15);
    // φ about up (counter-clockwise from above): the true heading is smaller by φ_z.
    let mut ins = base.clone();
    ins.apply_correction(&Correction {
        attitude: Vec3::new(0.0, 0.0, 0.01),
        ..Default::default()
    })
    .unwrap();
    assert!((ins.solution().yaw - (b.yaw - 0.01)).abs() < 1e-12);
    // First-order check of C_true = (I + [φ×]) C_ins for a general small φ.
    let phi = Vec3::new(1e-6, -2e-6, 3e-6);
    let mut ins = base.clone();
    ins.apply_correction(&Correction {
        attitude: phi,
        ..Default::default()
    })
    .unwrap();
    let expected = Mat3::identity().add(&Mat3::skew(phi)).mul_mat(&b.c_bn);
    let got = ins.solution().c_bn;
    for i in 0..3 {
        for j in 0..3 {
            assert!((got.m[i][j] - expected.m[i][j]).abs() < 1e-11);
        }
    }
    // A gyro bias error estimate is added to the compensation.
    let mut ins = base.clone();
    ins.apply_correction(&Correction {
        gyro_bias: Vec3::new(1e-5, 0.0, 0.0),
        accel_scale: Vec3::new(0.0, 1e-3, 0.0),
        ..Default::default()
    })
    .unwrap();
    assert_eq!(ins.compensation().gyro_bias.x, 1e-5);
    assert!((ins.compensation().accel_scale.y - 1e-3).abs() < 1e-18);
}

#[test]
fn compensation_inverts_the_sensor_model_exactly() {
    let comp = SensorCompensation {
        gyro_bias: Vec3::new(1e-3, -2e-3, 5e-4),
        gyro_scale: Vec3::new(2e-3, -1e-3, 4e-3),
        accel_bias: Vec3::new(0.05, -0.1, 0.02),
        accel_scale: Vec3::new(-3e-3, 1e-3, 2e-3),
    };
    let truth = ImuIncrement {
        dtheta: Vec3::new(0.01, -0.02, 0.005),
        dv: Vec3::new(0.1, 0.02, -0.098),
        dt: 0.01,
    };
    let model = |t: Vec3<f64>, s: Vec3<f64>, b: Vec3<f64>, dt: f64| {
        Vec3::new(
            (1.0 + s.x) * t.x + b.x * dt,
            (1.0 + s.y) * t.y + b.y * dt,
            (1.0 + s.z) * t.z + b.z * dt,
        )
    };
    let raw = ImuIncrement {
        dtheta: model(truth.dtheta, comp.gyro_scale, comp.gyro_bias, 0.01),
        dv: model(truth.dv, comp.accel_scale, comp.accel_bias, 0.01),
        dt: 0.01,
    };
    let c = comp.compensate(&raw);
    assert!((c.dtheta - truth.dtheta).norm() < 1e-17);
    assert!((c.dv - truth.dv).norm() < 1e-16);
}

/// Snapshot of every bit of the INS state (Debug prints f64 round-trippably).
fn snapshot(ins: &Ins<f64>) -> std::string::String {
    std::format!("{ins:?}")
}

#[test]
fn bad_inputs_are_errors_and_change_nothing() {
    let traj = Trajectory::new(
        origin(),
        Path::Circle {
            radius: 100.0,
            speed: 10.0,
        },
    );
    let mut ins = Ins::new(&traj.init(0.0)).unwrap();
    ins.step(&traj.increment(0.0, DT)).unwrap();
    let before = snapshot(&ins);
    let good = traj.increment(DT, 2.0 * DT);
    let with = |f: &dyn Fn(&mut ImuIncrement<f64>)| {
        let mut i = good;
        f(&mut i);
        i
    };
    let cases: [(ImuIncrement<f64>, InsError); 7] = [
        (with(&|i| i.dtheta.y = f64::NAN), InsError::NonFinite),
        (with(&|i| i.dv.z = f64::INFINITY), InsError::NonFinite),
        (with(&|i| i.dt = 0.0), InsError::NonPositiveDt),
        (with(&|i| i.dt = -0.01), InsError::NonPositiveDt),
        (with(&|i| i.dt = 0.2), InsError::DtTooLarge),
        (
            with(&|i| i.dtheta.x = 0.6),
            InsError::AngleIncrementTooLarge,
        ),
        (with(&|i| i.dv.x = 20.0), InsError::SpecificForceTooLarge),
    ];
    for (inc, expected) in cases {
        assert_eq!(ins.step(&inc), Err(expected));
        assert_eq!(snapshot(&ins), before);
    }
    assert_eq!(
        ins.step_with_vertical(&good, f64::NAN, 0.0),
        Err(InsError::NonFinite)
    );
    assert_eq!(ins.set_vertical(100.0, f64::NAN), Err(InsError::NonFinite));
    let nan_corr = Correction {
        attitude: Vec3::new(0.0, f64::NAN, 0.0),
        ..Default::default()
    };
    assert_eq!(ins.apply_correction(&nan_corr), Err(InsError::NonFinite));
    let wild_scale = Correction {
        position_north: 5.0, // would apply, but the whole correction is refused
        gyro_scale: Vec3::new(-0.95, 0.0, 0.0),
        ..Default::default()
    };
    assert_eq!(
        ins.apply_correction(&wild_scale),
        Err(InsError::ScaleFactorOutOfRange)
    );
    let to_pole = Correction {
        position_north: -1e7,
        ..Default::default()
    };
    assert_eq!(
        ins.apply_correction(&to_pole),
        Err(InsError::LatitudeOutOfRange)
    );
    assert_eq!(snapshot(&ins), before);
    // And the INS still works after all the refusals.
    ins.step(&good).unwrap();
}

#[test]
fn step_refuses_to_cross_the_polar_limit() {
    let lat = MAX_ABS_LATITUDE - 2e-6; // ≈ 13 m short of the limit
    let mut ins = Ins::new(&InsInit {
        time: 0.0,
        latitude: lat,
        longitude: 0.0,
        height: 0.0,
        velocity_enu: Vec3::new(0.0, 100.0, 0.0),
        attitude: Quat::from_euler(0.0, 0.0, 0.0),
        compensation: SensorCompensation::default(),
    })
    .unwrap();
    // Level body, specific force balancing gravity (Earth rate ignored: still a valid input).
    let inc = ImuIncrement {
        dtheta: Vec3::zero(),
        dv: Vec3::new(0.0, 0.0, -9.83 * 0.01),
        dt: 0.01,
    };
    let mut refused = false;
    for _ in 0..100 {
        let before = snapshot(&ins);
        match ins.step(&inc) {
            Ok(()) => {}
            Err(e) => {
                assert_eq!(e, InsError::LatitudeOutOfRange);
                assert_eq!(snapshot(&ins), before);
                refused = true;
                break;
            }
        }
    }
    assert!(refused);
}

#[test]
fn longitude_wraps_across_the_antimeridian() {
    // Start 1e-6 rad (≈ 4.5 m at 45°) west of the antimeridian, fly east at 100 m/s for 0.1 s.
    let lat = 0.25 * PI;
    let mut ins = Ins::new(&InsInit {
        time: 0.0,
        latitude: lat,
        longitude: PI - 1e-6,
        height: 0.0,
        velocity_enu: Vec3::new(100.0, 0.0, 0.0),
        attitude: Quat::from_euler(0.0, 0.0, 0.5 * PI),
        compensation: SensorCompensation::default(),
    })
    .unwrap();
    let inc = ImuIncrement {
        dtheta: Vec3::zero(),
        dv: Vec3::new(0.0, 0.0, -9.806 * DT),
        dt: DT,
    };
    for _ in 0..10 {
        ins.step(&inc).unwrap();
    }
    let lon = ins.solution().longitude;
    assert!(lon > -PI && lon < -PI + 1e-5, "{lon}");
    // 10 m east ≈ 10/((R_N) cos φ) rad past the start; the wrap must not lose it.
    let travelled = (lon + 2.0 * PI - (PI - 1e-6)) * prime_vertical_radius(lat) * lat.cos();
    assert!((travelled - 10.0).abs() < 1e-3, "{travelled}");
}

#[test]
fn construction_validates() {
    let traj = Trajectory::new(origin(), Path::Stationary { yaw: 0.0 });
    let good = traj.init(0.0);
    let mut i = good;
    i.latitude = f64::NAN;
    assert_eq!(Ins::new(&i).unwrap_err(), InsError::NonFinite);
    let mut i = good;
    i.latitude = 1.6;
    assert_eq!(Ins::new(&i).unwrap_err(), InsError::LatitudeOutOfRange);
    let mut i = good;
    i.attitude = Quat::new(0.0, 0.0, 0.0, 0.0);
    assert_eq!(Ins::new(&i).unwrap_err(), InsError::InvalidAttitude);
    let mut i = good;
    i.compensation.accel_scale.z = -1.0;
    assert_eq!(Ins::new(&i).unwrap_err(), InsError::ScaleFactorOutOfRange);
    // Longitude is wrapped into (−π, π].
    let mut i = good;
    i.longitude = 3.0 * PI + 0.5;
    let lon = Ins::new(&i).unwrap().solution().longitude;
    assert!((lon - (-PI + 0.5)).abs() < 1e-12);
}

#[test]
fn euler_output_matches_the_initial_attitude() {
    let traj = Trajectory::new(origin(), Path::Stationary { yaw: 0.0 });
    let mut init = traj.init(0.0);
    init.attitude = Quat::from_euler(0.1, -0.2, 4.0);
    let s = Ins::new(&init).unwrap().solution();
    assert!((s.roll - 0.1).abs() < 1e-14);
    assert!((s.pitch + 0.2).abs() < 1e-14);
    assert!((s.yaw - 4.0).abs() < 1e-14);
}

#[test]
fn compensated_summation_keeps_tiny_f32_increments() {
    // 1e-8 rad steps on φ ≈ 0.8 rad vanish in plain f32 (ulp ≈ 6e-8) but not here.
    let mut acc = Accumulator::new(0.8f32);
    let mut plain = 0.8f32;
    for _ in 0..100_000 {
        acc = acc.add(1e-8);
        plain += 1e-8;
    }
    assert_eq!(plain, 0.8f32);
    assert!(((acc.value() as f64) - (0.8f32 as f64 + 1e-3)).abs() < 1e-7);
}
