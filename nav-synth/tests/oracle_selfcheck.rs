//! Proves the hand-derived oracles in `tests/oracles` against central finite differences of
//! independently written nonlinear physical functions, at many random operating points.
//!
//! The physical functions here evaluate the true quantity from a true state built as nominal
//! combined with error (geodetic-to-ECEF positions, a proper rotation for the attitude error,
//! WGS-84 frames built from unit vectors), so they share no algebra with the oracles. Two
//! tolerances are checked: the brief's (every entry within 1e-6 of its row's norm) and a
//! stricter entrywise one (every entry within 1e-6 of itself plus the finite-difference rounding
//! floor), which is what proves the tiny Earth-rate and frame-rotation terms too. Negative
//! controls show both checks reject a slightly wrong oracle.

mod oracles;

use oracles::{
    enu_to_ecef, ins_f, landmark_h, pseudorange_h, pseudorange_rate_h, InsOperatingPoint,
    ACCEL_BIAS, ACCEL_SF, ALPHA, D_CLK, D_CLKD, D_R, GYRO_BIAS, GYRO_SF, X1, X2, X3, X4,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;

type Vec3 = [f64; 3];
type Mat3 = [[f64; 3]; 3];

/// Random operating points per oracle (the brief asks for at least 50).
const POINTS: usize = 200;
/// The brief's tolerance: error over row norm, and the stricter entrywise relative tolerance.
const TOLERANCE: f64 = 1e-6;
/// Fixed seed so every run checks the same points.
const SEED: u64 = 0x5eed_0ac1;

const WGS84_A: f64 = 6378137.0;
const WGS84_E2: f64 = 0.00669437999014;
const WGS84_OMEGA: f64 = 7.292115e-5;
/// Altitude of a GPS satellite above the ellipsoid's equatorial radius (m).
const GPS_ALTITUDE: f64 = 20_200_000.0;

// ---------------------------------------------------------------------------------------------
// Small explicit 3-vector and 3x3 helpers (row-major), written for this test only.

fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn scale(s: f64, a: Vec3) -> Vec3 {
    [s * a[0], s * a[1], s * a[2]]
}
fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}
fn mv(m: &Mat3, v: Vec3) -> Vec3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}
fn tr(m: &Mat3) -> Mat3 {
    [
        [m[0][0], m[1][0], m[2][0]],
        [m[0][1], m[1][1], m[2][1]],
        [m[0][2], m[1][2], m[2][2]],
    ]
}
fn mm(a: &Mat3, b: &Mat3) -> Mat3 {
    let bt = tr(b);
    [
        [dot(a[0], bt[0]), dot(a[0], bt[1]), dot(a[0], bt[2])],
        [dot(a[1], bt[0]), dot(a[1], bt[1]), dot(a[1], bt[2])],
        [dot(a[2], bt[0]), dot(a[2], bt[1]), dot(a[2], bt[2])],
    ]
}
fn mat_add(a: &Mat3, b: &Mat3) -> Mat3 {
    [add(a[0], b[0]), add(a[1], b[1]), add(a[2], b[2])]
}
fn mat_sub(a: &Mat3, b: &Mat3) -> Mat3 {
    [sub(a[0], b[0]), sub(a[1], b[1]), sub(a[2], b[2])]
}
fn skew(a: Vec3) -> Mat3 {
    [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
}
fn from_columns(c0: Vec3, c1: Vec3, c2: Vec3) -> Mat3 {
    tr(&[c0, c1, c2])
}
/// Proper rotation `exp(skew(phi))` (Rodrigues), so the true attitude stays orthonormal.
fn rotation(phi: Vec3) -> Mat3 {
    let angle = norm(phi);
    let k = skew(phi);
    let k2 = mm(&k, &k);
    let (a, b) = if angle < 1e-8 {
        (1.0 - angle * angle / 6.0, 0.5 - angle * angle / 24.0)
    } else {
        (angle.sin() / angle, (1.0 - angle.cos()) / (angle * angle))
    };
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = if i == j { 1.0 } else { 0.0 } + a * k[i][j] + b * k2[i][j];
        }
    }
    r
}

// ---------------------------------------------------------------------------------------------
// Physical functions.

/// Geodetic latitude, longitude, height to ECEF on the WGS-84 ellipsoid (Groves eq. 2.112).
fn geodetic_to_ecef(lat: f64, lon: f64, h: f64) -> Vec3 {
    let s = lat.sin();
    let rn = WGS84_A / (1.0 - WGS84_E2 * s * s).sqrt();
    [
        (rn + h) * lat.cos() * lon.cos(),
        (rn + h) * lat.cos() * lon.sin(),
        (rn * (1.0 - WGS84_E2) + h) * s,
    ]
}

/// ENU axes in ECEF built geometrically: up is the ellipsoid normal, east is the Earth axis
/// crossed with up, north completes the right-handed triad. Columns are east, north, up.
fn local_level_axes(lat: f64, lon: f64) -> Mat3 {
    let up = [lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin()];
    let axis_cross_up = cross([0.0, 0.0, 1.0], up);
    let east = scale(1.0 / norm(axis_cross_up), axis_cross_up);
    let north = cross(up, east);
    from_columns(east, north, up)
}

/// Radii of curvature `(R_M + h, R_N + h)` at the nominal point; the textbook error model
/// treats them as constants, so the physical dynamics freeze them too.
fn radii(op: &InsOperatingPoint) -> (f64, f64) {
    let s = op.lat.sin();
    let w = 1.0 - op.e2 * s * s;
    (
        op.a * (1.0 - op.e2) / (w * w.sqrt()) + op.h,
        op.a / w.sqrt() + op.h,
    )
}

/// Angular rate of ENU relative to inertial space, `w_ie + w_en`, for a latitude and ground
/// velocity (Groves eqs. 5.41, 5.44 in ENU).
fn w_in(op: &InsOperatingPoint, lat: f64, v: Vec3) -> (Vec3, Vec3) {
    let (rm, rn) = radii(op);
    let w_ie = [0.0, op.omega_ie * lat.cos(), op.omega_ie * lat.sin()];
    let w_en = [-v[1] / rm, v[0] / rn, v[0] * lat.tan() / rn];
    (w_ie, w_en)
}

/// The INS navigation state a full error vector implies: the computed one is the nominal, the
/// true one is reconstructed from the errors (computed - true for INS and sensors).
struct TrueIns {
    lat: f64,
    lon: f64,
    v: Vec3,
    c_bn: Mat3,
    f_b: Vec3,
    w_b: Vec3,
}

fn true_ins(op: &InsOperatingPoint, x: &[f64]) -> TrueIns {
    let (rm, rn) = radii(op);
    let phi = [x[ALPHA], x[ALPHA + 1], x[ALPHA + 2]];
    let mut f_b = op.f_b;
    let mut w_b = op.w_b;
    for axis in 0..3 {
        w_b[axis] -= x[GYRO_BIAS + axis] + op.w_b[axis] * x[GYRO_SF + axis];
        f_b[axis] -= x[ACCEL_BIAS + axis] + op.f_b[axis] * x[ACCEL_SF + axis];
    }
    TrueIns {
        lat: op.lat - x[X2] / rm,
        lon: op.lon - x[X1] / (rn * op.lat.cos()),
        v: sub(op.v_n, [x[X3], x[X4], 0.0]),
        c_bn: mm(&rotation(phi), &op.c_bn),
        f_b,
        w_b,
    }
}

/// Ground-velocity derivative in ENU without gravity (which is the same for both solutions):
/// `C f_b - (2 w_ie + w_en) x v`.
fn velocity_rate(op: &InsOperatingPoint, lat: f64, v: Vec3, c_bn: &Mat3, f_b: Vec3) -> Vec3 {
    let (w_ie, w_en) = w_in(op, lat, v);
    sub(mv(c_bn, f_b), cross(add(scale(2.0, w_ie), w_en), v))
}

/// Attitude derivative `dC/dt = C skew(w_b) - skew(w_in) C`.
fn attitude_rate(op: &InsOperatingPoint, lat: f64, v: Vec3, c_bn: &Mat3, w_b: Vec3) -> Mat3 {
    let (w_ie, w_en) = w_in(op, lat, v);
    mat_sub(&mm(c_bn, &skew(w_b)), &mm(&skew(add(w_ie, w_en)), c_bn))
}

/// Physical error dynamics: computed-minus-true rates of position and velocity, the attitude
/// error rate from `d/dt (C_true C_ins^T) = skew(d phi / dt)` at first order, and the
/// Gauss-Markov law of the sensor errors.
fn physical_error_rates(op: &InsOperatingPoint, x: &[f64; 19]) -> [f64; 19] {
    let t = true_ins(op, x);
    let mut rates = [0.0; 19];
    rates[X1] = op.v_n[0] - t.v[0];
    rates[X2] = op.v_n[1] - t.v[1];
    let dv = sub(
        velocity_rate(op, op.lat, op.v_n, &op.c_bn, op.f_b),
        velocity_rate(op, t.lat, t.v, &t.c_bn, t.f_b),
    );
    rates[X3] = dv[0];
    rates[X4] = dv[1];
    let c_dot = attitude_rate(op, op.lat, op.v_n, &op.c_bn, op.w_b);
    let c_t_dot = attitude_rate(op, t.lat, t.v, &t.c_bn, t.w_b);
    let e_dot = mat_add(&mm(&c_t_dot, &tr(&op.c_bn)), &mm(&t.c_bn, &tr(&c_dot)));
    rates[ALPHA] = 0.5 * (e_dot[2][1] - e_dot[1][2]);
    rates[ALPHA + 1] = 0.5 * (e_dot[0][2] - e_dot[2][0]);
    rates[ALPHA + 2] = 0.5 * (e_dot[1][0] - e_dot[0][1]);
    for axis in 0..3 {
        rates[GYRO_BIAS + axis] = -x[GYRO_BIAS + axis] / op.gyro_bias_tau;
        rates[GYRO_SF + axis] = -x[GYRO_SF + axis] / op.sf_tau;
        rates[ACCEL_BIAS + axis] = -x[ACCEL_BIAS + axis] / op.accel_bias_tau;
        rates[ACCEL_SF + axis] = -x[ACCEL_SF + axis] / op.sf_tau;
    }
    rates
}

/// The brief's linear error dynamics in vector form (cross products and matrix products
/// through the helpers above), finite-differenced to check the oracle's hand expansion.
fn vector_error_rates(op: &InsOperatingPoint, x: &[f64; 19]) -> [f64; 19] {
    let (rm, rn) = radii(op);
    let (sl, cl) = op.lat.sin_cos();
    let w = op.omega_ie;
    let (w_ie, w_en) = w_in(op, op.lat, op.v_n);
    let f_n = mv(&op.c_bn, op.f_b);
    let dv = [x[X3], x[X4], 0.0];
    let phi = [x[ALPHA], x[ALPHA + 1], x[ALPHA + 2]];
    let pick = |base: usize| [x[base], x[base + 1], x[base + 2]];
    let df_b = add(pick(ACCEL_BIAS), mul_elementwise(op.f_b, pick(ACCEL_SF)));
    let dw_b = add(pick(GYRO_BIAS), mul_elementwise(op.w_b, pick(GYRO_SF)));
    let dlat = x[X2] / rm;
    let dw_ie = [0.0, -w * sl * dlat, w * cl * dlat];
    let dw_en = [
        -x[X4] / rm,
        x[X3] / rn,
        x[X3] * op.lat.tan() / rn + op.v_n[0] * dlat / (cl * cl * rn),
    ];
    let dv_dot = sub(
        sub(
            add(mv(&skew(f_n), phi), mv(&op.c_bn, df_b)),
            cross(add(scale(2.0, w_ie), w_en), dv),
        ),
        cross(add(scale(2.0, dw_ie), dw_en), op.v_n),
    );
    let phi_dot = sub(
        add(scale(-1.0, cross(add(w_ie, w_en), phi)), add(dw_ie, dw_en)),
        mv(&op.c_bn, dw_b),
    );
    let mut rates = [0.0; 19];
    rates[X1] = x[X3];
    rates[X2] = x[X4];
    rates[X3] = dv_dot[0];
    rates[X4] = dv_dot[1];
    for axis in 0..3 {
        rates[ALPHA + axis] = phi_dot[axis];
        rates[GYRO_BIAS + axis] = -x[GYRO_BIAS + axis] / op.gyro_bias_tau;
        rates[GYRO_SF + axis] = -x[GYRO_SF + axis] / op.sf_tau;
        rates[ACCEL_BIAS + axis] = -x[ACCEL_BIAS + axis] / op.accel_bias_tau;
        rates[ACCEL_SF + axis] = -x[ACCEL_SF + axis] / op.sf_tau;
    }
    rates
}

fn mul_elementwise(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}

/// Everything a measurement needs besides the INS operating point.
struct Scene {
    op: InsOperatingPoint,
    r_e: Vec3,
    r_sat: Vec3,
    v_sat: Vec3,
    clk: f64,
    clkd: f64,
    p_ref: Vec3,
    m_cb: Mat3,
    lever_b: Vec3,
}

/// True pseudorange `|r_sat - r_true| + clk - d_clk`, with the true position on the ellipsoid.
fn physical_pseudorange(scene: &Scene, x: &[f64; 21]) -> [f64; 1] {
    let t = true_ins(&scene.op, x);
    let r_true = geodetic_to_ecef(t.lat, t.lon, scene.op.h);
    [norm(sub(scene.r_sat, r_true)) + scene.clk - x[D_CLK]]
}

/// True pseudorange rate `(v_sat - v_true_ecef) . u_true + clkd - d_clkd`.
fn physical_pseudorange_rate(scene: &Scene, x: &[f64; 21]) -> [f64; 1] {
    let t = true_ins(&scene.op, x);
    let r_true = geodetic_to_ecef(t.lat, t.lon, scene.op.h);
    let los = sub(scene.r_sat, r_true);
    let u = scale(1.0 / norm(los), los);
    let v_true_ecef = mv(&local_level_axes(t.lat, t.lon), t.v);
    [dot(sub(scene.v_sat, v_true_ecef), u) + scene.clkd - x[D_CLKD]]
}

/// True normalised image point of the landmark: the collinearity equation solved for `P'`.
fn physical_image_point(scene: &Scene, x: &[f64; 24]) -> [f64; 2] {
    let t = true_ins(&scene.op, x);
    let c1_t = local_level_axes(t.lat, t.lon);
    let body_to_ecef = mm(&c1_t, &t.c_bn);
    let camera_to_ecef = mm(&body_to_ecef, &scene.m_cb);
    let camera_true = add(
        geodetic_to_ecef(t.lat, t.lon, scene.op.h),
        mv(&body_to_ecef, scene.lever_b),
    );
    let landmark_true = sub(scene.p_ref, [x[D_R], x[D_R + 1], x[D_R + 2]]);
    let q = mv(&tr(&camera_to_ecef), sub(landmark_true, camera_true));
    [q[0] / q[2], q[1] / q[2]]
}

// ---------------------------------------------------------------------------------------------
// Finite differences and comparison.

/// Fourth-order central differences (stencil -2h, -h, +h, +2h) of `f` at zero error.
fn central_jacobian<const N: usize, const M: usize>(
    f: impl Fn(&[f64; N]) -> [f64; M],
    steps: &[f64; N],
) -> [[f64; N]; M] {
    let mut jac = [[0.0; N]; M];
    for j in 0..N {
        let at = |k: f64| {
            let mut x = [0.0; N];
            x[j] = k * steps[j];
            f(&x)
        };
        let (m2, m1, p1, p2) = (at(-2.0), at(-1.0), at(1.0), at(2.0));
        for i in 0..M {
            // Symmetric differences first: a state the function ignores then gives exactly 0.
            jac[i][j] = (8.0 * (p1[i] - m1[i]) - (p2[i] - m2[i])) / (12.0 * steps[j]);
        }
    }
    jac
}

/// Finite-difference steps per state: large enough for rounding not to matter, small enough
/// for the fourth-order truncation error to vanish.
fn steps<const N: usize>(position: f64) -> [f64; N] {
    let mut s = [1.0; N];
    for (j, step) in s.iter_mut().enumerate() {
        *step = match j {
            X1 | X2 => position,
            X3 | X4 => 0.1,
            j if (ALPHA..ALPHA + 3).contains(&j) => 1e-3,
            j if (GYRO_BIAS..GYRO_BIAS + 3).contains(&j) => 1e-4,
            j if (GYRO_SF..ACCEL_SF + 3).contains(&j) => 1e-3,
            _ => 1.0,
        };
    }
    s
}

/// Worst errors found over one comparison: the brief's row-norm-relative error and the
/// entrywise error relative to `TOLERANCE |entry| + floor`.
#[derive(Clone, Copy, Debug, Default)]
struct Worst {
    row_relative: f64,
    entrywise: f64,
}

impl Worst {
    fn merge(self, other: Worst) -> Worst {
        Worst {
            row_relative: self.row_relative.max(other.row_relative),
            entrywise: self.entrywise.max(other.entrywise),
        }
    }
    fn passes(self) -> bool {
        self.row_relative <= TOLERANCE && self.entrywise <= 1.0
    }
}

/// Compares oracle rows with finite-difference rows. `floor[j]` is the absolute rounding floor
/// of the finite difference in column `j` (function rounding over the step).
fn compare<const N: usize>(oracle: &[[f64; N]], fd: &[[f64; N]], floor: &[f64; N]) -> Worst {
    let mut worst = Worst::default();
    for (o_row, fd_row) in oracle.iter().zip(fd) {
        let row_norm = o_row.iter().map(|v| v * v).sum::<f64>().sqrt();
        for j in 0..N {
            let err = (o_row[j] - fd_row[j]).abs();
            // `f64::max` drops NaN, so a NaN error is mapped to infinity to make it fail.
            let row_rel = if err.is_nan() {
                f64::INFINITY
            } else {
                err / row_norm
            };
            let allowed = TOLERANCE * o_row[j].abs() + floor[j];
            let entry = if err.is_nan() {
                f64::INFINITY
            } else {
                err / allowed
            };
            worst.row_relative = worst.row_relative.max(row_rel);
            worst.entrywise = worst.entrywise.max(entry);
        }
    }
    worst
}

/// Rounding floor of a fourth-order difference of a function whose terms are of size `size`.
fn rounding_floor<const N: usize>(size: f64, steps: &[f64; N]) -> [f64; N] {
    let mut floor = [0.0; N];
    for j in 0..N {
        floor[j] = 100.0 * f64::EPSILON * size / steps[j];
    }
    floor
}

// ---------------------------------------------------------------------------------------------
// Random operating points.

fn random_rotation(rng: &mut ChaCha8Rng) -> Mat3 {
    // Uniform unit quaternion from four normal deviates (Box-Muller), then its matrix.
    let mut q = [0.0; 4];
    for pair in q.chunks_mut(2) {
        let u1: f64 = rng.random_range(1e-12..1.0);
        let u2: f64 = rng.random_range(0.0..1.0);
        let r = (-2.0 * u1.ln()).sqrt();
        pair[0] = r * (2.0 * PI * u2).cos();
        pair[1] = r * (2.0 * PI * u2).sin();
    }
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let [w, x, y, z] = [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn random_vector(rng: &mut ChaCha8Rng, max_norm: f64) -> Vec3 {
    loop {
        let v = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ];
        if norm(v) <= 1.0 {
            return scale(max_norm, v);
        }
    }
}

fn random_scene(rng: &mut ChaCha8Rng, index: usize) -> Scene {
    let lat = rng.random_range(-70.0f64..70.0).to_radians();
    let lon = rng.random_range(-180.0f64..180.0).to_radians();
    let h = rng.random_range(0.0..3000.0);
    let speed = rng.random_range(0.0..60.0);
    let heading = rng.random_range(0.0..2.0 * PI);
    let v_n = [
        speed * heading.sin(),
        speed * heading.cos(),
        rng.random_range(-5.0..5.0),
    ];
    let c_bn = random_rotation(rng);
    // Specific force about 1 g up in ENU plus manoeuvre acceleration, seen in the body.
    let f_n = add([0.0, 0.0, 9.80665], random_vector(rng, 3.0));
    let f_b = mv(&tr(&c_bn), f_n);
    let w_b = random_vector(rng, 1.0);
    let op = InsOperatingPoint {
        lat,
        lon,
        h,
        v_n,
        c_bn,
        f_b,
        w_b,
        a: WGS84_A,
        e2: WGS84_E2,
        omega_ie: WGS84_OMEGA,
        gyro_bias_tau: rng.random_range(100.0..1e5),
        accel_bias_tau: rng.random_range(100.0..1e5),
        sf_tau: rng.random_range(100.0..1e5),
    };
    let r_e = geodetic_to_ecef(lat, lon, h);
    let c1 = local_level_axes(lat, lon);

    // Satellite on the sphere of radius a + 20,200 km, at least 5 degrees above the horizon,
    // moving at circular-orbit speed perpendicular to its radius.
    let elevation = rng.random_range(5.0f64..90.0).to_radians();
    let azimuth = rng.random_range(0.0..2.0 * PI);
    let los = mv(
        &c1,
        [
            elevation.cos() * azimuth.sin(),
            elevation.cos() * azimuth.cos(),
            elevation.sin(),
        ],
    );
    let orbit_radius = WGS84_A + GPS_ALTITUDE;
    let b = dot(r_e, los);
    let range = -b + (b * b - dot(r_e, r_e) + orbit_radius * orbit_radius).sqrt();
    let r_sat = add(r_e, scale(range, los));
    let along = cross(r_sat, random_vector(rng, 1.0));
    let v_sat = scale(3874.0 / norm(along), along);

    // Camera: random mount, lever arm up to 0.5 m (zero at every fifth point), landmark 50 to
    // 500 m in front of the camera inside a +-40 degree field of view.
    let m_cb = random_rotation(rng);
    let lever_b = if matches!(index % 5, 0) {
        [0.0; 3]
    } else {
        random_vector(rng, 0.5)
    };
    let ray = [
        rng.random_range(-0.8..0.8),
        rng.random_range(-0.8..0.8),
        1.0,
    ];
    let distance = rng.random_range(50.0..500.0);
    let q_cam = scale(distance / norm(ray), ray);
    let body_to_ecef = mm(&c1, &c_bn);
    let camera = add(r_e, mv(&body_to_ecef, lever_b));
    let p_ref = add(camera, mv(&mm(&body_to_ecef, &m_cb), q_cam));

    Scene {
        op,
        r_e,
        r_sat,
        v_sat,
        clk: rng.random_range(-1e5..1e5),
        clkd: rng.random_range(-100.0..100.0),
        p_ref,
        m_cb,
        lever_b,
    }
}

fn scenes() -> Vec<Scene> {
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    (0..POINTS).map(|i| random_scene(&mut rng, i)).collect()
}

// ---------------------------------------------------------------------------------------------
// Per-oracle checks, shared by the tests and the negative controls.

fn check_f_vector(op: &InsOperatingPoint, oracle: &[[f64; 19]; 19]) -> Worst {
    let s = steps::<19>(1.0);
    let fd = central_jacobian(|x| vector_error_rates(op, x), &s);
    // Linear in x and evaluated one state at a time: the difference is exact up to rounding
    // of each entry, so the floor can be essentially zero.
    compare(oracle, &fd, &[f64::MIN_POSITIVE; 19])
}

fn check_f_physical(op: &InsOperatingPoint, oracle: &[[f64; 19]; 19]) -> Worst {
    // Position steps of 1 km keep the Earth-rate terms (1e-11 per metre) above rounding.
    let s = steps::<19>(1000.0);
    let fd = central_jacobian(|x| physical_error_rates(op, x), &s);
    // Terms of the velocity rates are up to |f| + |w_b| |v| ~ 100.
    compare(oracle, &fd, &rounding_floor(100.0, &s))
}

fn check_pseudorange(scene: &Scene, oracle: &[f64; 21]) -> Worst {
    let s = steps::<21>(1.0);
    let fd = central_jacobian(|x| physical_pseudorange(scene, x), &s);
    compare(&[*oracle], &fd, &rounding_floor(norm(scene.r_sat), &s))
}

fn check_pseudorange_rate(scene: &Scene, oracle: &[f64; 21]) -> Worst {
    let s = steps::<21>(1.0);
    let fd = central_jacobian(|x| physical_pseudorange_rate(scene, x), &s);
    // The closing speed (~4 km/s) is summed from ECEF components of that size.
    compare(&[*oracle], &fd, &rounding_floor(1e4, &s))
}

fn check_landmark(scene: &Scene, oracle: &[[f64; 24]; 2]) -> Worst {
    // A landmark can be as close as ~40 m: metre steps would leave a 1e-6 truncation error.
    let mut s = steps::<24>(0.1);
    for step in &mut s[D_R..] {
        *step = 0.1;
    }
    let fd = central_jacobian(|x| physical_image_point(scene, x), &s);
    // q is a difference of ECEF positions (~6.4e6 m) divided by N >= ~40 m.
    let n = norm(sub(scene.p_ref, scene.r_e)).max(1.0);
    compare(oracle, &fd, &rounding_floor(norm(scene.r_e) / n, &s))
}

fn landmark_oracle(scene: &Scene) -> [[f64; 24]; 2] {
    landmark_h(
        &scene.op,
        &scene.r_e,
        &scene.p_ref,
        &scene.m_cb,
        &scene.lever_b,
    )
}

fn pseudorange_rate_oracle(scene: &Scene) -> [f64; 21] {
    pseudorange_rate_h(&scene.op, &scene.r_e, &scene.r_sat, &scene.v_sat)
}

/// Runs `check` over all scenes, prints the worst figures and asserts they pass.
fn assert_all(name: &str, check: impl Fn(&Scene) -> Worst) {
    let worst = scenes()
        .iter()
        .map(check)
        .fold(Worst::default(), Worst::merge);
    println!(
        "{name}: {POINTS} points, worst error / row norm = {:.2e}, worst entrywise error / allowed = {:.2e}",
        worst.row_relative, worst.entrywise
    );
    assert!(worst.passes(), "{name}: oracle disagrees: {worst:?}");
}

// ---------------------------------------------------------------------------------------------
// Tests.

#[test]
fn ins_f_matches_vector_form_error_dynamics() {
    assert_all("F vs vector form", |s| check_f_vector(&s.op, &ins_f(&s.op)));
}

#[test]
fn ins_f_matches_physical_computed_minus_true_dynamics() {
    assert_all("F vs physical", |s| check_f_physical(&s.op, &ins_f(&s.op)));
}

#[test]
fn pseudorange_row_matches_physical_range() {
    assert_all("pseudorange", |s| {
        check_pseudorange(s, &pseudorange_h(&s.op, &s.r_e, &s.r_sat))
    });
}

#[test]
fn pseudorange_rate_row_matches_physical_range_rate() {
    assert_all("pseudorange rate", |s| {
        check_pseudorange_rate(s, &pseudorange_rate_oracle(s))
    });
}

#[test]
fn landmark_rows_match_physical_collinearity_equation() {
    assert_all("landmark", |s| check_landmark(s, &landmark_oracle(s)));
}

/// Stationary, level, heading north (body x = north, y = east, z = down): the classic
/// stationary error model (Titterton & Weston sec. 12.3.4) in closed form.
#[test]
fn ins_f_stationary_level_case_matches_closed_form() {
    let g = 9.80665;
    let lat = 0.7;
    let op = InsOperatingPoint {
        lat,
        lon: 0.3,
        h: 0.0,
        v_n: [0.0; 3],
        c_bn: [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
        f_b: [0.0, 0.0, -g],
        w_b: [WGS84_OMEGA * lat.cos(), 0.0, -WGS84_OMEGA * lat.sin()],
        a: WGS84_A,
        e2: WGS84_E2,
        omega_ie: WGS84_OMEGA,
        gyro_bias_tau: 3600.0,
        accel_bias_tau: 3600.0,
        sf_tau: 36000.0,
    };
    let f = ins_f(&op);
    let (rm, _) = radii(&op);
    let (w_sin, w_cos) = (WGS84_OMEGA * lat.sin(), WGS84_OMEGA * lat.cos());
    let expected = [
        (X3, ALPHA + 1, -g),
        (X4, ALPHA, g),
        (X3, X4, 2.0 * w_sin),
        (X4, X3, -2.0 * w_sin),
        (ALPHA, ALPHA + 1, w_sin),
        (ALPHA, ALPHA + 2, -w_cos),
        (ALPHA + 1, ALPHA, -w_sin),
        (ALPHA + 2, ALPHA, w_cos),
        (ALPHA + 1, X2, -w_sin / rm),
        (ALPHA + 2, X2, w_cos / rm),
        // East accelerometer is body y, north is body x, up is minus body z.
        (X3, ACCEL_BIAS + 1, 1.0),
        (X4, ACCEL_BIAS, 1.0),
        (X3, ACCEL_SF + 2, 0.0),
        (ALPHA, GYRO_BIAS + 1, -1.0),
        (ALPHA + 2, GYRO_BIAS + 2, 1.0),
        (ALPHA + 2, GYRO_SF + 2, -w_sin),
        (GYRO_BIAS, GYRO_BIAS, -1.0 / 3600.0),
        (ACCEL_SF, ACCEL_SF, -1.0 / 36000.0),
    ];
    for (row, col, value) in expected {
        let err = (f[row][col] - value).abs();
        assert!(
            err <= 1e-12 * value.abs().max(1e-9),
            "F[{row}][{col}] = {} expected {value}",
            f[row][col]
        );
    }
    // Velocity-dependent entries vanish when stationary.
    assert_eq!(f[X3][X3], 0.0);
    assert_eq!(f[X4][X2], 0.0);
}

#[test]
fn oracle_frames_agree_with_geometric_construction() {
    for scene in scenes() {
        let by_formula = enu_to_ecef(scene.op.lat, scene.op.lon);
        let by_geometry = local_level_axes(scene.op.lat, scene.op.lon);
        for i in 0..3 {
            for j in 0..3 {
                assert!((by_formula[i][j] - by_geometry[i][j]).abs() < 1e-15);
            }
        }
    }
}

/// The checks must reject an oracle that is wrong only in its smallest terms: a sign flip of
/// the 1e-11 Earth-rate coupling in F, a 1e-4 relative error of the landmark x1 entry (about
/// the size of the frame-misorientation term), and a dropped line-of-sight rotation term in the
/// pseudorange-rate row.
#[test]
fn checks_reject_slightly_wrong_oracles() {
    let all = scenes();
    let scene = &all[1];

    let mut f = ins_f(&scene.op);
    assert!(check_f_vector(&scene.op, &f).passes());
    assert!(check_f_physical(&scene.op, &f).passes());
    f[ALPHA + 1][X2] = -f[ALPHA + 1][X2];
    assert!(!check_f_vector(&scene.op, &f).passes());
    assert!(!check_f_physical(&scene.op, &f).passes());

    let mut landmark = landmark_oracle(scene);
    assert!(check_landmark(scene, &landmark).passes());
    landmark[0][X1] *= 1.0 + 1e-4;
    assert!(!check_landmark(scene, &landmark).passes());

    let mut rate = pseudorange_rate_oracle(scene);
    assert!(check_pseudorange_rate(scene, &rate).passes());
    let (u, range) = {
        let d = sub(scene.r_sat, scene.r_e);
        (scale(1.0 / norm(d), d), norm(d))
    };
    let east = [-scene.op.lon.sin(), scene.op.lon.cos(), 0.0];
    let rel = sub(
        scene.v_sat,
        mv(&enu_to_ecef(scene.op.lat, scene.op.lon), scene.op.v_n),
    );
    rate[X1] -= (dot(rel, east) - dot(rel, u) * dot(u, east)) / range;
    assert!(!check_pseudorange_rate(scene, &rate).passes());
}
