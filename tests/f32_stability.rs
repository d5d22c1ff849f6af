//! Proves that the f32 (cortex-m4f) generated filter stays within a documented bound of the
//! f64 (host) one and keeps P symmetric positive definite over 10^5 steps (10 Hz, 2.8 h of
//! flight) of each class profile: navigation, tactical and mems.
//!
//! The run, per class: both filters see the same 10 Hz flight (a 30 m/s circle of 600 s at
//! 45 deg N with gentle altitude, roll and pitch motion, so every input varies slowly and
//! stays realistic); each step is one predict, 8 pseudorange and 8 pseudorange-rate updates
//! (through the `_innovation` entry points, as f32 firmware must: a 2e7 m pseudorange does not
//! fit an f32 to the metre), and one landmark update per active slot (2 slots; each landmark
//! lives 3 s, then is dropped and re-referenced by a map-building init at a new first sight).
//! Innovations are drawn consistent with P: N(0, s) clamped to 2.5 sigma, with s the f64
//! filter's innovation variance (for GNSS, of its previous update of that satellite; for a
//! landmark, the measured image point is the f64 filter's prediction, probed on a copy, plus
//! such noise). Both filters get the same numbers, rounded to f32 for the f32 one.
//!
//! P is symmetric by construction (packed, stored once). Positive definiteness: a Cholesky
//! factorisation (in f64) of the unpacked f32 P every 1000 steps and at the end, and of the f64
//! P at the same times.
//!
//! Departure bound (measured first, then set with margin; see the report of each class printed
//! by the test): for every state i, over every check,
//! - |sigma_f32 - sigma_f64| / sigma_f64 <= [`SIGMA_BOUND`], and
//! - |x_f32 - x_f64| <= [`STATE_BOUND`] sigma_f64.
//!
//! Measured (10^5 steps, test profile; Rust does not reassociate or fuse float arithmetic, so
//! release computes the same numbers): worst sigma departure 1.2e-3 (navigation, dKny), 2.0e-3 (tactical, dKOx, growing
//! slowly to the end of the run), 1.3e-3 (mems, dKOx); worst state departure 3.1e-4,
//! 3.7e-4, 2.8e-4 sigma (landmark states); no gate decision differed; both P positive
//! definite at all 101 checks, smallest correlation-matrix eigenvalue at the end 0.032, 0.025,
//! 0.0089. The bounds below keep a margin of 5x (sigma) and 13x (state).
//!
//! Closed loop: after each step's updates both filters' error states are compared, then reset
//! to zero (`ErrorStateFilter::reset_state`), as firmware does once the INS, clock and
//! landmark references absorb the correction; so the state departure is that of one cycle's
//! estimate, the covariance departure that of the whole run.
//!
//! Run time: the 10^5 steps take a few seconds per class in release and well under a minute
//! in the test profile (opt-level 1).

#[path = "common/mod.rs"]
mod common;

use std::collections::HashMap;
use std::f64::consts::PI;

use nalgebra::DMatrix;
use nav_model::expr::Value;
use nav_model::Model;
use nav_runtime::filter::ErrorStateFilter;
use navsynth_tests::generated;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Steps per class: 10^5 (10 Hz, 2.8 h), in release and in debug builds alike (the test
/// profile's opt-level 1 runs them in well under a minute).
const STEPS: usize = 100_000;

/// Bound on |sigma_f32 - sigma_f64| / sigma_f64, every state, every check (measured worst:
/// 2.0e-3, tactical).
const SIGMA_BOUND: f64 = 1e-2;

/// Bound on |x_f32 - x_f64| / sigma_f64, every state, every check (measured worst: 3.7e-4,
/// tactical).
const STATE_BOUND: f64 = 5e-3;

/// Steps between departure checks.
const DEPARTURE_EVERY: usize = 10;

/// Steps between positive-definiteness checks.
const CHOLESKY_EVERY: usize = 1000;

/// Active landmark slots.
const ACTIVE_SLOTS: usize = 2;

/// Steps a landmark lives before it is dropped and re-referenced.
const LANDMARK_LIFE: usize = 30;
/// Terrain gradient (dh/dE, dh/dN) under every new landmark: gentle hills, so the
/// initialisation's slope terms run in f32 too.
const TERRAIN_SLOPE: [f64; 2] = [0.03, -0.02];

/// Filter period, s.
const DT: f64 = 0.1;

/// Steps the f64 filter runs alone before the f32 one starts from its state (rounded to f32).
/// Why: the model's initial clock sigma is 1e5 m (P = 1e10 m^2); the first pseudorange update
/// shrinks it to ~10 m^2, and in f32 (7 digits) that cancellation can leave P indefinite.
/// Measured: started from `Filter::new()`, the mems f32 P failed the Cholesky check at step 0.
/// Firmware initialises the clock from a first GNSS fix before running in f32, as this does.
const WARMUP_STEPS: usize = 50;

/// Innovations are clamped to this many sigma, so neither filter's gate ever rejects them
/// (1 dof: 6.25 < 10.8; 2 dof: at most 12.5 < 13.8 for uncorrelated components).
const CLAMP_SIGMA: f64 = 2.5;

// ---- the flight -----------------------------------------------------------------------------

/// One sample of the flight: every model input (f64) and the satellites.
#[derive(Clone, Debug)]
struct Sample {
    lat: f64,
    lon: f64,
    h: f64,
    v_n: [f64; 3],
    c_bn: [[f64; 3]; 3],
    f_b: [f64; 3],
    w_b: [f64; 3],
    r_e: [f64; 3],
    clk: f64,
    clkd: f64,
    /// Satellites: (position, velocity) relative to the local origin, ECEF.
    satellites: Vec<([f64; 3], [f64; 3])>,
}

fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for (r, row) in c.iter_mut().enumerate() {
        for (k, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|j| a[r][j] * b[j][k]).sum();
        }
    }
    c
}

fn mat_t_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|c| m[0][c] * v[0] + m[1][c] * v[1] + m[2][c] * v[2])
}

fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

/// The 10 Hz flight: a circle of 600 s at 30 m/s around a point at 45 deg N, 10 deg E, with
/// slow altitude, roll and pitch motion; 8 satellites on slowly rotating orbits.
struct Flight {
    origin: [f64; 3],
    centre: (f64, f64),
    satellites: Vec<([f64; 3], [f64; 3])>,
}

/// Period of the circle, s.
const CIRCLE_PERIOD: f64 = 600.0;
/// Ground speed, m/s.
const SPEED: f64 = 30.0;

impl Flight {
    fn new(rng: &mut ChaCha8Rng) -> Self {
        let centre = (45f64.to_radians(), 10f64.to_radians());
        let origin = common::geodetic_to_ecef(centre.0, centre.1, 0.0);
        let rx = common::geodetic_to_ecef(centre.0, centre.1, 500.0);
        let c1 = common::enu_to_ecef(centre.0, centre.1);
        let satellites = (0..8)
            .map(|i| {
                let az = 2.0 * PI * i as f64 / 8.0 + rng.random_range(-0.3..0.3);
                let el = rng.random_range(15f64..80.0).to_radians();
                let los = mat_vec(&c1, [el.cos() * az.sin(), el.cos() * az.cos(), el.sin()]);
                let b = dot(rx, los);
                let c = dot(rx, rx) - common::GPS_ORBIT_RADIUS.powi(2);
                let rho = -b + (b * b - c).sqrt();
                let sat = [0, 1, 2].map(|k| rx[k] + rho * los[k]);
                (sat, [0.0; 3])
            })
            .collect();
        Flight {
            origin,
            centre,
            satellites,
        }
    }

    /// The inputs at time `t` (s).
    fn sample(&self, t: f64) -> Sample {
        let omega = 2.0 * PI / CIRCLE_PERIOD;
        let radius = SPEED / omega;
        let phase = omega * t;
        // Position on the circle (east, north), course tangent to it.
        let (east, north) = (radius * phase.cos(), radius * phase.sin());
        let course = phase + PI / 2.0; // direction of motion, from east counter-clockwise
        let h = 500.0 + 50.0 * (t / 97.0).sin();
        let lat = self.centre.0 + north / common::WGS84_A;
        let lon = self.centre.1 + east / (common::WGS84_A * self.centre.0.cos());
        let v_n = [
            SPEED * course.cos(),
            SPEED * course.sin(),
            50.0 / 97.0 * (t / 97.0).cos(),
        ];
        // Attitude: yaw along the course (FRD body x forward), a bank for the turn, gentle
        // pitch oscillation. Level, heading north: body x = north, y = east, z = down.
        let yaw = PI / 2.0 - course; // from north, clockwise
        let roll = (SPEED * omega / common::GRAVITY).atan() + 0.02 * (t / 13.0).sin();
        let pitch = 0.03 * (t / 29.0).sin();
        let c_yaw = [
            [yaw.cos(), yaw.sin(), 0.0],
            [-yaw.sin(), yaw.cos(), 0.0],
            [0.0, 0.0, 1.0],
        ];
        let base = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];
        let (sr, cr, sp, cp) = (roll.sin(), roll.cos(), pitch.sin(), pitch.cos());
        // Body rotation: pitch about body y, then roll about body x.
        let r_pitch = [[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]];
        let r_roll = [[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]];
        let c_bn = mat_mul(&mat_mul(&c_yaw, &base), &mat_mul(&r_pitch, &r_roll));
        // Specific force: gravity reaction plus the centripetal acceleration of the turn.
        let a_c = SPEED * omega;
        let f_enu = [
            a_c * (course + PI / 2.0).cos(),
            a_c * (course + PI / 2.0).sin(),
            common::GRAVITY,
        ];
        let f_b = mat_t_vec(&c_bn, f_enu);
        let w_b = mat_t_vec(&c_bn, [0.0, 0.0, omega]);
        let r_rx = common::geodetic_to_ecef(lat, lon, h);
        let r_e = [0, 1, 2].map(|k| r_rx[k] - self.origin[k]);
        // Satellites: each orbit turns about the Earth's axis at 2 pi / 12 h (slowly).
        let w_orbit = 2.0 * PI / 43_082.0;
        let satellites = self
            .satellites
            .iter()
            .map(|(s0, _)| {
                let a = w_orbit * t;
                let s = [
                    s0[0] * a.cos() - s0[1] * a.sin(),
                    s0[0] * a.sin() + s0[1] * a.cos(),
                    s0[2],
                ];
                let v = [-w_orbit * s[1], w_orbit * s[0], 0.0];
                ([0, 1, 2].map(|k| s[k] - self.origin[k]), v)
            })
            .collect();
        Sample {
            lat,
            lon,
            h,
            v_n,
            c_bn,
            f_b,
            w_b,
            r_e,
            clk: 3.0e4 + 0.5 * t,
            clkd: 0.5,
            satellites,
        }
    }

    /// The model inputs by name, for the AST evaluator.
    fn named(&self, s: &Sample) -> HashMap<String, Value> {
        let mut m = HashMap::new();
        for (name, v) in [
            ("lat", Value::Scalar(s.lat)),
            ("lon", Value::Scalar(s.lon)),
            ("h", Value::Scalar(s.h)),
            ("v_n", Value::Vector(s.v_n)),
            ("C_bn", Value::Matrix(s.c_bn)),
            ("f_b", Value::Vector(s.f_b)),
            ("w_b", Value::Vector(s.w_b)),
            ("r_e", Value::Vector(s.r_e)),
            ("clk", Value::Scalar(s.clk)),
            ("clkd", Value::Scalar(s.clkd)),
        ] {
            m.insert(name.to_string(), v);
        }
        m
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A new landmark at first sight: the ray (u, v), its ground height, and its position (the
/// camera position plus 100-250 m along the ray, from the model's own camera definitions).
fn new_landmark(
    model: &Model,
    flight: &Flight,
    s: &Sample,
    rng: &mut ChaCha8Rng,
) -> ((f64, f64, f64), [f64; 3]) {
    let env = common::model_values(
        model,
        &flight.named(s),
        &vec![0.0; model.n_states()],
        &vec![0.0; common::noise_names(model).len()],
    )
    .unwrap_or_else(|e| panic!("the model evaluates on the flight: {e}"));
    let (Some(Value::Matrix(a_t)), Some(Value::Vector(s_t))) = (env.get("A_t"), env.get("S_t"))
    else {
        panic!("camera definitions A_t and S_t missing")
    };
    let up = [
        s.lat.cos() * s.lon.cos(),
        s.lat.cos() * s.lon.sin(),
        s.lat.sin(),
    ];
    loop {
        let (u, v) = (rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3));
        let ray = mat_vec(a_t, [u, v, 1.0]);
        let ray_up = dot(ray, up);
        if ray_up < -0.5 {
            let range = rng.random_range(100.0..250.0);
            let p = [0, 1, 2].map(|k| s_t[k] + range * ray[k]);
            // Camera height is the INS height plus the lever arm (zero in the shipped camera
            // block up to centimetres), so the ground is `range * ray_up` below it.
            return ((u, v, s.h + range * ray_up), p);
        }
    }
}

// ---- the run --------------------------------------------------------------------------------

/// Departure of the f32 filter from the f64 one, and what the run did.
#[derive(Debug, Default)]
struct Report {
    class: &'static str,
    steps: usize,
    /// Worst |sigma32 - sigma64| / sigma64 and the state it occurred in.
    worst_sigma: (f64, String),
    /// Worst |x32 - x64| / sigma64 and the state it occurred in.
    worst_state: (f64, String),
    /// Cholesky checks done (f32 P and f64 P each).
    cholesky_checks: usize,
    /// Updates where the two filters' gates disagreed, and the first step where one did.
    gate_disagreements: usize,
    first_gate_disagreement: Option<usize>,
    /// First step where some sigma departed by more than 1%.
    first_sigma_departure_1pc: Option<usize>,
    updates: usize,
    landmark_inits: usize,
    /// Smallest eigenvalue ratio min/max of the correlation matrix of the f32 P at the end.
    final_min_correlation_eigen: f64,
}

/// f64 Cholesky of a covariance read through `cov`: whether it is positive definite.
fn positive_definite(n: usize, cov: impl Fn(usize, usize) -> f64) -> bool {
    let p = DMatrix::from_fn(n, n, cov);
    p.iter().all(|v| v.is_finite()) && p.cholesky().is_some()
}

/// Smallest eigenvalue of the correlation matrix D^-1/2 P D^-1/2 (1 = uncorrelated, 0 =
/// singular), a scale-free measure of how far from indefinite P is.
fn min_correlation_eigen(n: usize, cov: impl Fn(usize, usize) -> f64) -> f64 {
    let d: Vec<f64> = (0..n).map(|i| cov(i, i).sqrt()).collect();
    let c = DMatrix::from_fn(n, n, |i, j| cov(i, j) / (d[i] * d[j]));
    c.symmetric_eigenvalues().min()
}

fn normal_clamped(rng: &mut ChaCha8Rng) -> f64 {
    let z: f64 = StandardNormal.sample(rng);
    z.clamp(-CLAMP_SIGMA, CLAMP_SIGMA)
}

/// Defines the run of one class over its (f64 host, f32 cortex-m4f) generated pair.
macro_rules! class_run {
    ($name:ident, $class:literal, $host:ident, $m4f:ident) => {
        fn $name(steps: usize, seed: u64, model: &Model) -> Report {
            use generated::$host as h;
            use generated::$m4f as m;
            assert_eq!(h::N_STATES, m::N_STATES);
            assert_eq!(h::N_COV, m::N_COV);
            let n = h::N_STATES;
            let slots = model.slots.first().expect("landmark slots");
            assert!(slots.count as usize >= ACTIVE_SLOTS);
            // Through the trait: the compact filters answer with their held downdates applied.
            let cov64 = |f: &h::Filter, i: usize, j: usize| {
                nav_runtime::filter::ErrorStateFilter::covariance(f, i, j).unwrap_or(0.0)
            };
            let cov32 = |f: &m::Filter, i: usize, j: usize| {
                nav_runtime::filter::ErrorStateFilter::covariance(f, i, j).map_or(0.0, f64::from)
            };
            let inputs64 = |s: &Sample| h::Inputs {
                lat: s.lat,
                lon: s.lon,
                h: s.h,
                v_n: s.v_n,
                c_bn: s.c_bn,
                f_b: s.f_b,
                w_b: s.w_b,
                r_e: s.r_e,
                clk: s.clk,
                clkd: s.clkd,
            };
            let f32_of = |v: [f64; 3]| v.map(|x| x as f32);
            let inputs32 = |s: &Sample| m::Inputs {
                lat: s.lat as f32,
                lon: s.lon as f32,
                h: s.h as f32,
                v_n: f32_of(s.v_n),
                c_bn: s.c_bn.map(f32_of),
                f_b: f32_of(s.f_b),
                w_b: f32_of(s.w_b),
                r_e: f32_of(s.r_e),
                clk: s.clk as f32,
                clkd: s.clkd as f32,
            };
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let flight = Flight::new(&mut rng);
            let mut f64f = h::Filter::new();
            let mut f32f = m::Filter::new();
            let mut report = Report {
                class: $class,
                steps,
                final_min_correlation_eigen: f64::NAN,
                ..Report::default()
            };
            // Last innovation variance of each satellite's pseudorange and rate (f64 filter);
            // before the first update, the measurement noise alone.
            let mut pr_var = [9.0f64; 8];
            let mut prr_var = [0.01f64; 8];
            // Each active slot's landmark position.
            let mut landmarks: Vec<Option<[f64; 3]>> = vec![None; ACTIVE_SLOTS];
            for step in 0..steps {
                let t = step as f64 * DT;
                let s = flight.sample(t);
                let (in64, in32) = (inputs64(&s), inputs32(&s));
                let f32_on = step >= WARMUP_STEPS;
                if step == WARMUP_STEPS {
                    f32f = m::Filter::from_parts(
                        f64f.error_state().map(|v| v as f32),
                        f64f.packed_covariance().map(|v| v as f32),
                    );
                }
                f64f.predict(&in64, DT)
                    .unwrap_or_else(|e| panic!("{} step {step}: f64 predict: {e}", $class));
                if f32_on {
                    f32f.predict(&in32, DT as f32)
                        .unwrap_or_else(|e| panic!("{} step {step}: f32 predict: {e}", $class));
                }

                for (k, &(r_sat, v_sat)) in s.satellites.iter().enumerate() {
                    let y = pr_var[k].sqrt() * normal_clamped(&mut rng);
                    let a = f64f
                        .update_pseudorange_innovation(&in64, &h::PseudorangeInputs { r_sat }, [y])
                        .unwrap_or_else(|e| panic!("{} step {step}: f64 pseudorange: {e}", $class));
                    let b = f32_on.then(|| {
                        f32f.update_pseudorange_innovation(
                            &in32,
                            &m::PseudorangeInputs {
                                r_sat: f32_of(r_sat),
                            },
                            [y as f32],
                        )
                        .unwrap_or_else(|e| panic!("{} step {step}: f32 pseudorange: {e}", $class))
                    });
                    pr_var[k] = a.variance[0];
                    if b.is_some_and(|b| a.accepted != b.accepted) {
                        report.gate_disagreements += 1;
                        report.first_gate_disagreement.get_or_insert(step);
                    }
                    let y = prr_var[k].sqrt() * normal_clamped(&mut rng);
                    let a = f64f
                        .update_pseudorange_rate_innovation(
                            &in64,
                            &h::PseudorangeRateInputs { r_sat, v_sat },
                            [y],
                        )
                        .unwrap_or_else(|e| panic!("{} step {step}: f64 rate: {e}", $class));
                    let b = f32_on.then(|| {
                        f32f.update_pseudorange_rate_innovation(
                            &in32,
                            &m::PseudorangeRateInputs {
                                r_sat: f32_of(r_sat),
                                v_sat: f32_of(v_sat),
                            },
                            [y as f32],
                        )
                        .unwrap_or_else(|e| panic!("{} step {step}: f32 rate: {e}", $class))
                    });
                    prr_var[k] = a.variance[0];
                    if b.is_some_and(|b| a.accepted != b.accepted) {
                        report.gate_disagreements += 1;
                        report.first_gate_disagreement.get_or_insert(step);
                    }
                    report.updates += 2;
                }

                for (slot, landmark) in landmarks.iter_mut().enumerate() {
                    // Staggered lifetimes, so slots are re-referenced at different steps.
                    if (step + slot * LANDMARK_LIFE / ACTIVE_SLOTS) % LANDMARK_LIFE == 0 {
                        let ((u, v, h_ground), p) = new_landmark(model, &flight, &s, &mut rng);
                        f64f.drop_landmark(slot).expect("f64 drop");
                        if f32_on {
                            f32f.drop_landmark(slot).expect("f32 drop");
                        }
                        f64f.init_landmark_map_building(
                            slot,
                            &in64,
                            &h::LandmarkInitInputs {
                                u,
                                v,
                                h_ground,
                                slope_e: TERRAIN_SLOPE[0],
                                slope_n: TERRAIN_SLOPE[1],
                            },
                        )
                        .unwrap_or_else(|e| panic!("{} step {step}: f64 init: {e}", $class));
                        if f32_on {
                            f32f.init_landmark_map_building(
                                slot,
                                &in32,
                                &m::LandmarkInitInputs {
                                    u: u as f32,
                                    v: v as f32,
                                    h_ground: h_ground as f32,
                                    slope_e: TERRAIN_SLOPE[0] as f32,
                                    slope_n: TERRAIN_SLOPE[1] as f32,
                                },
                            )
                            .unwrap_or_else(|e| panic!("{} step {step}: f32 init: {e}", $class));
                        }
                        *landmark = Some(p);
                        report.landmark_inits += 1;
                        continue;
                    }
                    let Some(p) = *landmark else { continue };
                    // The f64 filter's prediction h + H x: its innovation for z = 0, negated.
                    let probe = f64f
                        .clone()
                        .update_landmark(slot, &in64, &h::LandmarkInputs { p }, [0.0, 0.0])
                        .unwrap_or_else(|e| panic!("{} step {step}: probe: {e}", $class));
                    let z = [0, 1].map(|c| {
                        -probe.innovation[c] + probe.variance[c].sqrt() * normal_clamped(&mut rng)
                    });
                    let a = f64f
                        .update_landmark(slot, &in64, &h::LandmarkInputs { p }, z)
                        .unwrap_or_else(|e| panic!("{} step {step}: f64 landmark: {e}", $class));
                    let b = f32_on.then(|| {
                        f32f.update_landmark(
                            slot,
                            &in32,
                            &m::LandmarkInputs { p: f32_of(p) },
                            z.map(|v| v as f32),
                        )
                        .unwrap_or_else(|e| panic!("{} step {step}: f32 landmark: {e}", $class))
                    });
                    if b.is_some_and(|b| a.accepted != b.accepted) {
                        report.gate_disagreements += 1;
                        report.first_gate_disagreement.get_or_insert(step);
                    }
                    report.updates += 1;
                }

                if f32_on && (step % DEPARTURE_EVERY == 0 || step + 1 == steps) {
                    for i in 0..n {
                        let s64 = cov64(&f64f, i, i).sqrt();
                        let s32 = cov32(&f32f, i, i).sqrt();
                        let ds = (s32 - s64).abs() / s64;
                        if ds.is_nan() || ds > 0.01 {
                            report.first_sigma_departure_1pc.get_or_insert(step);
                        }
                        if ds.is_nan() || ds > report.worst_sigma.0 {
                            report.worst_sigma =
                                (ds, format!("{} at step {step}", h::STATE_NAMES[i]));
                        }
                        let dx =
                            (f64::from(f32f.error_state()[i]) - f64f.error_state()[i]).abs() / s64;
                        if dx.is_nan() || dx > report.worst_state.0 {
                            report.worst_state =
                                (dx, format!("{} at step {step}", h::STATE_NAMES[i]));
                        }
                    }
                }
                if f32_on
                    && (step % CHOLESKY_EVERY == 0 || step + 1 == steps || step == WARMUP_STEPS)
                {
                    assert!(
                        positive_definite(n, |i, j| cov32(&f32f, i, j)),
                        "{} step {step}: the f32 P is not positive definite (diagonal {:?})",
                        $class,
                        (0..n).map(|i| cov32(&f32f, i, i)).collect::<Vec<_>>()
                    );
                    assert!(
                        positive_definite(n, |i, j| cov64(&f64f, i, j)),
                        "{} step {step}: the f64 P is not positive definite",
                        $class
                    );
                    report.cholesky_checks += 1;
                }
                f64f.reset_state();
                f32f.reset_state();
            }
            report.final_min_correlation_eigen =
                min_correlation_eigen(n, |i, j| cov32(&f32f, i, j));
            report
        }
    };
}

class_run!(
    run_navigation,
    "navigation",
    navigation_host,
    navigation_cortex_m4f
);
class_run!(run_tactical, "tactical", tactical_host, tactical_cortex_m4f);
class_run!(run_mems, "mems", mems_host, mems_cortex_m4f);

/// Checks one class's report against the documented bounds.
fn check(report: &Report) {
    println!("{report:#?}");
    assert!(
        report.worst_sigma.0 <= SIGMA_BOUND,
        "{}: sigma departure {:?} above {SIGMA_BOUND}",
        report.class,
        report.worst_sigma
    );
    assert!(
        report.worst_state.0 <= STATE_BOUND,
        "{}: state departure {:?} above {STATE_BOUND}",
        report.class,
        report.worst_state
    );
    assert_eq!(report.gate_disagreements, 0, "{}", report.class);
    assert!(report.cholesky_checks >= report.steps / CHOLESKY_EVERY);
    assert!(report.final_min_correlation_eigen > 0.0, "{}", report.class);
}

#[test]
fn f32_tracks_f64_navigation() {
    check(&run_navigation(
        STEPS,
        0xf32_0001,
        &common::load("navigation"),
    ));
}

#[test]
fn f32_tracks_f64_tactical() {
    check(&run_tactical(STEPS, 0xf32_0002, &common::load("tactical")));
}

#[test]
fn f32_tracks_f64_mems() {
    check(&run_mems(STEPS, 0xf32_0003, &common::load("mems")));
}

/// Negative control: the positive-definiteness check rejects an indefinite symmetric matrix
/// and a NaN one, and accepts a definite one.
#[test]
fn cholesky_check_rejects_indefinite() {
    let definite = |i: usize, j: usize| if i == j { 2.0 } else { 0.5 };
    assert!(positive_definite(3, definite));
    // All correlations -0.9: the all-ones direction has eigenvalue 1 - 2 * 0.9 < 0.
    let indefinite = |i: usize, j: usize| if i == j { 1.0 } else { -0.9 };
    assert!(!positive_definite(3, indefinite));
    assert!(!positive_definite(2, |_, _| f64::NAN));
    assert!((min_correlation_eigen(3, definite) - 0.75).abs() < 1e-12);
}
