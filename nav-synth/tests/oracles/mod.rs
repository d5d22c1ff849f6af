//! Hand-derived textbook oracles for the matrices nav-synth derives: the 19-state INS error
//! dynamics `F`, the pseudorange and pseudorange-rate rows `H`, and the landmark (collinearity
//! equation) rows `H`.
//!
//! Everything here is written straight from the physics (Titterton & Weston, *Strapdown Inertial
//! Navigation Technology*, 2nd ed., ch. 12; Groves, *Principles of GNSS, Inertial and Multisensor
//! Integrated Navigation Systems*, 2nd ed., ch. 14; the source's optical error model restated in
//! `docs/method.md`), never from the model files' expressions, so that a comparison between
//! nav-synth and these functions is a comparison between two independent derivations.
//! `tests/oracle_selfcheck.rs` proves every oracle against central finite differences of
//! separately written nonlinear physical functions.
//!
//! Conventions (project-wide, see `models/blocks/ins-19.ron`):
//! - local level ENU, body FRD, ECEF for GNSS and landmarks; matrices are row-major
//!   `[[f64; 3]; 3]`, `m[row][column]`;
//! - INS errors are computed - true; `phi = [alpha, beta, gamma]` with
//!   `C_ins = (I - skew(phi)) C_true`;
//! - sensor errors are measured - true: `dw_b = dOmega + diag(w_b) dKOmega`,
//!   `df_b = dn + diag(f_b) dKn`;
//! - clock states: true = nominal + error; landmark errors `dR = reference - true` (ECEF).
//!
//! State order (indices are the `*_INDEX` constants below): 19 INS states
//! `x1 x2 x3 x4 alpha beta gamma dOx dOy dOz dKOx dKOy dKOz dnx dny dnz dKnx dKny dKnz`,
//! then `d_clk d_clkd`, then `dR1 dR2 dR3` of one landmark slot.

// Each integration test that includes this module uses only some of the oracles.
#![allow(dead_code)]

/// Number of INS error states.
pub const INS_STATES: usize = 19;
/// Number of INS plus GNSS clock states (the width of the pseudorange rows).
pub const INS_CLOCK_STATES: usize = 21;
/// Number of INS plus clock plus one landmark slot's states (the width of the landmark rows).
pub const LANDMARK_ROW_STATES: usize = 24;

/// Index of `x1`, the east position error (m).
pub const X1: usize = 0;
/// Index of `x2`, the north position error (m).
pub const X2: usize = 1;
/// Index of `x3`, the east ground-velocity error (m/s).
pub const X3: usize = 2;
/// Index of `x4`, the north ground-velocity error (m/s).
pub const X4: usize = 3;
/// Index of `alpha`, the first attitude error (about east, rad).
pub const ALPHA: usize = 4;
/// Index of the first gyro bias `dOx` (rad/s); `dOy`, `dOz` follow.
pub const GYRO_BIAS: usize = 7;
/// Index of the first gyro scale-factor error `dKOx`; `dKOy`, `dKOz` follow.
pub const GYRO_SF: usize = 10;
/// Index of the first accelerometer bias `dnx` (m/s^2); `dny`, `dnz` follow.
pub const ACCEL_BIAS: usize = 13;
/// Index of the first accelerometer scale-factor error `dKnx`; `dKny`, `dKnz` follow.
pub const ACCEL_SF: usize = 16;
/// Index of `d_clk`, the range error from the receiver clock offset (m).
pub const D_CLK: usize = 19;
/// Index of `d_clkd`, the range-rate error from the oscillator frequency offset (m/s).
pub const D_CLKD: usize = 20;
/// Index of `dR1`, the first ECEF component of the landmark reference error (m).
pub const D_R: usize = 21;

/// The INS solution and sensor readings the error model is linearised about, with the
/// WGS-84 constants and the Gauss-Markov correlation times of the sensor-error states.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InsOperatingPoint {
    /// INS geodetic latitude (rad).
    pub lat: f64,
    /// INS longitude (rad).
    pub lon: f64,
    /// Altitude above the ellipsoid (m), from the external source.
    pub h: f64,
    /// INS ground velocity, ENU (m/s); the vertical component comes from the external source.
    pub v_n: [f64; 3],
    /// INS attitude: body (FRD) to ENU, row-major.
    pub c_bn: [[f64; 3]; 3],
    /// Compensated specific force, body axes (m/s^2).
    pub f_b: [f64; 3],
    /// Compensated angular rate, body axes (rad/s).
    pub w_b: [f64; 3],
    /// Ellipsoid semi-major axis (m); WGS-84: 6378137.
    pub a: f64,
    /// Ellipsoid first eccentricity squared; WGS-84: 0.00669437999014.
    pub e2: f64,
    /// Earth rotation rate (rad/s); WGS-84: 7.292115e-5.
    pub omega_ie: f64,
    /// Correlation time of the gyro biases (s).
    pub gyro_bias_tau: f64,
    /// Correlation time of the accelerometer biases (s).
    pub accel_bias_tau: f64,
    /// Correlation time of the gyro and accelerometer scale-factor errors (s).
    pub sf_tau: f64,
}

impl InsOperatingPoint {
    /// Meridian radius of curvature `R_M = a (1 - e2) / (1 - e2 sin^2 L)^(3/2)` (m).
    pub fn meridian_radius(&self) -> f64 {
        let s = self.lat.sin();
        self.a * (1.0 - self.e2) / (1.0 - self.e2 * s * s).powf(1.5)
    }

    /// Transverse (prime vertical) radius of curvature `R_N = a / sqrt(1 - e2 sin^2 L)` (m).
    pub fn transverse_radius(&self) -> f64 {
        let s = self.lat.sin();
        self.a / (1.0 - self.e2 * s * s).sqrt()
    }
}

/// The ENU-to-ECEF rotation `C1(lat, lon)`: its columns are the east, north and up unit vectors
/// expressed in ECEF (Groves eq. 2.150, transposed).
pub fn enu_to_ecef(lat: f64, lon: f64) -> [[f64; 3]; 3] {
    let (sl, cl) = lat.sin_cos();
    let (so, co) = lon.sin_cos();
    [
        [-so, -sl * co, cl * co],
        [co, -sl * so, cl * so],
        [0.0, cl, sl],
    ]
}

/// The continuous INS error dynamics matrix `F` (19 x 19), phi-angle form, horizontal channels.
///
/// Equations (Titterton & Weston sec. 12.3; Groves sec. 14.2), with `L` the latitude,
/// `R_m = R_M + h`, `R_n = R_N + h`, `W` the Earth rate, `v = [ve, vn, vu]`, `f_n = C f_b`:
/// ```text
/// d(x1, x2)/dt = (x3, x4)
/// d(dv)/dt     = skew(f_n) phi + C df_b - (2 w_ie + w_en) x dv - (2 dw_ie + dw_en) x v  (E, N rows)
/// d(phi)/dt    = -w_in x phi + dw_ie + dw_en - C dw_b
/// d(b)/dt      = -b / tau   for every sensor-error state b
/// w_ie  = [0, W cos L, W sin L],  w_en = [-vn / R_m, ve / R_n, ve tan L / R_n]
/// dlat  = x2 / R_m,  dw_ie = [0, -W sin L dlat, W cos L dlat]
/// dw_en = [-x4 / R_m, x3 / R_n, x3 tan L / R_n + ve dlat / (cos^2 L R_n)]
/// ```
/// `dv = [x3, x4, 0]`: the vertical channel is external. Every cross product is written out
/// componentwise below (`a x b = [a1 b2 - a2 b1, a2 b0 - a0 b2, a0 b1 - a1 b0]`), so this
/// function shares no vector machinery with the code it checks. `R_M`, `R_N` are treated as
/// constants of the operating point, as in the textbook model.
pub fn ins_f(op: &InsOperatingPoint) -> [[f64; 19]; 19] {
    let mut f = [[0.0; 19]; 19];
    let (sl, cl) = op.lat.sin_cos();
    let tl = sl / cl;
    let w = op.omega_ie;
    let rm = op.meridian_radius() + op.h;
    let rn = op.transverse_radius() + op.h;
    let [ve, vn, vu] = op.v_n;
    let c = op.c_bn;

    // f_n = C f_b, row by row.
    let f_e = c[0][0] * op.f_b[0] + c[0][1] * op.f_b[1] + c[0][2] * op.f_b[2];
    let f_nn = c[1][0] * op.f_b[0] + c[1][1] * op.f_b[1] + c[1][2] * op.f_b[2];
    let f_u = c[2][0] * op.f_b[0] + c[2][1] * op.f_b[1] + c[2][2] * op.f_b[2];

    // w_in = w_ie + w_en.
    let w_in_e = -vn / rm;
    let w_in_n = w * cl + ve / rn;
    let w_in_u = w * sl + ve * tl / rn;

    // Position rows: d(x1)/dt = x3, d(x2)/dt = x4.
    f[X1][X3] = 1.0;
    f[X2][X4] = 1.0;

    // Velocity rows.
    // skew(f_n) phi: E = fN gamma - fU beta, N = fU alpha - fE gamma.
    f[X3][ALPHA + 1] = -f_u;
    f[X3][ALPHA + 2] = f_nn;
    f[X4][ALPHA] = f_u;
    f[X4][ALPHA + 2] = -f_e;
    // -(2 w_ie + w_en) x [x3, x4, 0] with a2 = 2 W sin L + ve tan L / R_n (a0, a1 multiply the
    // zero vertical error): E = a2 x4, N = -a2 x3.
    let a2 = 2.0 * w * sl + ve * tl / rn;
    // -(2 dw_ie + dw_en) x v with b = 2 dw_ie + dw_en:
    //   b0 = -x4 / R_m, b1 = -2 W sin L x2 / R_m + x3 / R_n,
    //   b2 = (2 W cos L + ve / (R_n cos^2 L)) x2 / R_m + x3 tan L / R_n;
    //   E = b2 vn - b1 vu, N = b0 vu - b2 ve.
    let b2_per_x2 = (2.0 * w * cl + ve / (rn * cl * cl)) / rm;
    f[X3][X2] = vn * b2_per_x2 + 2.0 * w * sl * vu / rm;
    f[X3][X3] = (vn * tl - vu) / rn;
    f[X3][X4] = a2;
    f[X4][X2] = -ve * b2_per_x2;
    f[X4][X3] = -a2 - ve * tl / rn;
    f[X4][X4] = -vu / rm;
    // C df_b = C dn + C diag(f_b) dKn (E and N rows of C).
    for row in 0..2 {
        for axis in 0..3 {
            f[X3 + row][ACCEL_BIAS + axis] = c[row][axis];
            f[X3 + row][ACCEL_SF + axis] = c[row][axis] * op.f_b[axis];
        }
    }

    // Attitude rows.
    // -w_in x phi = phi x w_in: alpha' = beta wU - gamma wN, beta' = gamma wE - alpha wU,
    // gamma' = alpha wN - beta wE.
    f[ALPHA][ALPHA + 1] = w_in_u;
    f[ALPHA][ALPHA + 2] = -w_in_n;
    f[ALPHA + 1][ALPHA] = -w_in_u;
    f[ALPHA + 1][ALPHA + 2] = w_in_e;
    f[ALPHA + 2][ALPHA] = w_in_n;
    f[ALPHA + 2][ALPHA + 1] = -w_in_e;
    // dw_ie + dw_en, componentwise.
    f[ALPHA][X4] = -1.0 / rm;
    f[ALPHA + 1][X2] = -w * sl / rm;
    f[ALPHA + 1][X3] = 1.0 / rn;
    f[ALPHA + 2][X2] = (w * cl + ve / (rn * cl * cl)) / rm;
    f[ALPHA + 2][X3] = tl / rn;
    // -C dw_b = -C dOmega - C diag(w_b) dKOmega.
    for row in 0..3 {
        for axis in 0..3 {
            f[ALPHA + row][GYRO_BIAS + axis] = -c[row][axis];
            f[ALPHA + row][GYRO_SF + axis] = -c[row][axis] * op.w_b[axis];
        }
    }

    // First-order Gauss-Markov sensor errors (a non-positive tau gives a non-finite entry,
    // which any comparison reports rather than hides).
    for axis in 0..3 {
        f[GYRO_BIAS + axis][GYRO_BIAS + axis] = -1.0 / op.gyro_bias_tau;
        f[GYRO_SF + axis][GYRO_SF + axis] = -1.0 / op.sf_tau;
        f[ACCEL_BIAS + axis][ACCEL_BIAS + axis] = -1.0 / op.accel_bias_tau;
        f[ACCEL_SF + axis][ACCEL_SF + axis] = -1.0 / op.sf_tau;
    }
    f
}

/// The frame misorientation `[alpha1, beta1, gamma1]` (ENU, rad per unit state) that the
/// position errors cause through `C1`: `C1(lat_t, lon_t) = C1(lat, lon) (I + skew(eps))` to first
/// order, with `eps = d_lat [-1, 0, 0] + d_lon [0, cos L, sin L]` (a latitude change rotates ENU
/// about its east axis by `-d_lat`, a longitude change about the Earth axis, which is
/// `[0, cos L, sin L]` in ENU). With `d_lat = lat_t - lat = -x2 / R_m` and
/// `d_lon = -x1 / (R_n cos L)`: `eps = [x2 / R_m, -x1 / R_n, -x1 tan L / R_n]`.
///
/// Returns `(d eps / d x1, d eps / d x2)`.
pub fn frame_misorientation(op: &InsOperatingPoint) -> ([f64; 3], [f64; 3]) {
    let rm = op.meridian_radius() + op.h;
    let rn = op.transverse_radius() + op.h;
    let tl = op.lat.tan();
    ([0.0, -1.0 / rn, -tl / rn], [1.0 / rm, 0.0, 0.0])
}

/// Row of `H` (over the 21 INS and clock states) for the pseudorange
/// `rho = |r_sat - r_true| + clk_true`, with `r_true = r_e - C1 [x1, x2, 0]` and
/// `clk_true = clk - d_clk` (Groves sec. 14.3.3; errors are computed - true, so the clock
/// error enters with -1).
///
/// With the unit line of sight `u = (r_sat - r_e) / |r_sat - r_e|`:
/// `d rho / d x1 = u . east`, `d rho / d x2 = u . north`, `d rho / d d_clk = -1`.
/// `r_e` and `r_sat` are ECEF positions relative to the same origin; coinciding positions give
/// non-finite entries (no panic).
pub fn pseudorange_h(op: &InsOperatingPoint, r_e: &[f64; 3], r_sat: &[f64; 3]) -> [f64; 21] {
    let c1 = enu_to_ecef(op.lat, op.lon);
    let (u, _) = unit_line_of_sight(r_e, r_sat);
    let u_enu = transpose_times(&c1, &u);
    let mut row = [0.0; 21];
    row[X1] = u_enu[0];
    row[X2] = u_enu[1];
    row[D_CLK] = -1.0;
    row
}

/// Row of `H` (over the 21 INS and clock states) for the pseudorange rate
/// `rho_dot = (v_sat - v_true) . u_true + clkd_true`, with
/// `v_true = C1(lat_t, lon_t) (v_n - [x3, x4, 0])`, `lat_t = lat - x2 / R_m`,
/// `lon_t = lon - x1 / (R_n cos L)`, `u_true` the unit vector from `r_true` (as in
/// [`pseudorange_h`]) to the satellite and `clkd_true = clkd - d_clkd`.
///
/// Two first-order perturbations (Groves sec. 14.3.3, extended to the frame rotation):
/// - velocity: `d v_true = C1 (eps x v_n - [x3, x4, 0])` with `eps` from
///   [`frame_misorientation`], entering as `-(d v_true) . u`;
/// - line of sight: `d u = (I - u u^T) d(r_sat - r_true) / rho` with
///   `d(r_sat - r_true) = C1 [x1, x2, 0]`, entering as `(v_sat - v_e) . d u`.
pub fn pseudorange_rate_h(
    op: &InsOperatingPoint,
    r_e: &[f64; 3],
    r_sat: &[f64; 3],
    v_sat: &[f64; 3],
) -> [f64; 21] {
    let c1 = enu_to_ecef(op.lat, op.lon);
    let (u, range) = unit_line_of_sight(r_e, r_sat);
    let u_enu = transpose_times(&c1, &u);
    let rm = op.meridian_radius() + op.h;
    let rn = op.transverse_radius() + op.h;
    let tl = op.lat.tan();
    let [ve, vn, vu] = op.v_n;

    // Relative velocity in ENU: C1^T v_sat - v_n.
    let v_sat_enu = transpose_times(&c1, v_sat);
    let rel = [v_sat_enu[0] - ve, v_sat_enu[1] - vn, v_sat_enu[2] - vu];
    let closing = rel[0] * u_enu[0] + rel[1] * u_enu[1] + rel[2] * u_enu[2];

    // eps x v_n, eps = [x2 / R_m, -x1 / R_n, -x1 tan L / R_n], written out per state:
    //   E = eps1 vu - eps2 vn = x1 (vn tan L - vu) / R_n
    //   N = eps2 ve - eps0 vu = -x1 ve tan L / R_n - x2 vu / R_m
    //   U = eps0 vn - eps1 ve = x2 vn / R_m + x1 ve / R_n
    let rot_x1 = [(vn * tl - vu) / rn, -ve * tl / rn, ve / rn];
    let rot_x2 = [0.0, -vu / rm, vn / rm];

    let mut row = [0.0; 21];
    row[X1] = -(rot_x1[0] * u_enu[0] + rot_x1[1] * u_enu[1] + rot_x1[2] * u_enu[2])
        + (rel[0] - closing * u_enu[0]) / range;
    row[X2] = -(rot_x2[0] * u_enu[0] + rot_x2[1] * u_enu[1] + rot_x2[2] * u_enu[2])
        + (rel[1] - closing * u_enu[1]) / range;
    // -(-[x3, x4, 0]) . u.
    row[X3] = u_enu[0];
    row[X4] = u_enu[1];
    row[D_CLKD] = -1.0;
    row
}

/// Rows of `H` (2 x 24, over 19 INS, 2 clock and the slot's 3 `dR` states) for the normalised
/// image point `(q0 / q2, q1 / q2)` of a landmark, the source's linearised collinearity
/// equation `P = S + N A P'` (method.md eq. (1)).
///
/// True quantities: `A_t = C1(lat_t, lon_t) (I + skew(phi)) C M` (camera to ECEF; `m_cb` is
/// camera to body), `S_t = r_true + C1_t C_t lever_b`, `P_t = p_ref - dR`,
/// `q = A_t^T (P_t - S_t)`, `N = q2`. Because `A_t^T C1_t C_t lever = M^T lever`, the lever arm
/// only shifts `q` and drops out of the derivative, and with `g = C1^T (p_ref - r_e)` (INS to
/// landmark, ENU) the source's four kinds of terms are
/// ```text
/// binding minus INS position:   dq = A^T (dR^I - dR^O),  dR^I = C1 [x1, x2, 0],  dR^O = dR
/// attitude (I + skew(phi)):     dq = M^T C^T skew(g) phi
/// frame misorientation via C1:  dq = M^T C^T skew(g) eps(x1, x2)     (alpha1, beta1, gamma1)
/// scale N = q2 (quotient rule): d(q_i / N) = (dq_i - (q_i / N) dq2) / N
/// ```
/// (the source writes the binding term as `(1/N) A^T (dR^O - dR^I)` for its predicted-minus-
/// measured sign; here the rows are the derivative of the true-state image point).
/// `r_e`, `p_ref` are ECEF positions relative to the same origin; a landmark in the camera's
/// image plane (`N = 0`) gives non-finite entries (no panic).
pub fn landmark_h(
    op: &InsOperatingPoint,
    r_e: &[f64; 3],
    p_ref: &[f64; 3],
    m_cb: &[[f64; 3]; 3],
    lever_b: &[f64; 3],
) -> [[f64; 24]; 2] {
    let c1 = enu_to_ecef(op.lat, op.lon);
    // B = M^T C^T maps ENU to camera; A^T = B C1^T maps ECEF to camera.
    let b = mat_mul(&transpose(m_cb), &transpose(&op.c_bn));
    let a_t = mat_mul(&b, &transpose(&c1));

    // Nominal q = A^T (P - S) with S = r_e + C1 C lever.
    let lever_ecef = mat_vec(&mat_mul(&c1, &op.c_bn), lever_b);
    let los = [
        p_ref[0] - r_e[0] - lever_ecef[0],
        p_ref[1] - r_e[1] - lever_ecef[1],
        p_ref[2] - r_e[2] - lever_ecef[2],
    ];
    let q = mat_vec(&a_t, &los);
    let scale = q[2];

    // g = C1^T (P - r_e); B skew(g) is how a small rotation of ENU (attitude or frame) moves q.
    let g = transpose_times(
        &c1,
        &[p_ref[0] - r_e[0], p_ref[1] - r_e[1], p_ref[2] - r_e[2]],
    );
    let skew_g = [[0.0, -g[2], g[1]], [g[2], 0.0, -g[0]], [-g[1], g[0], 0.0]];
    let b_skew_g = mat_mul(&b, &skew_g);
    let (eps_x1, eps_x2) = frame_misorientation(op);
    let frame_x1 = mat_vec(&b_skew_g, &eps_x1);
    let frame_x2 = mat_vec(&b_skew_g, &eps_x2);

    // dq / d(state), one column per state; zero for velocity, sensor and clock states.
    let mut dq = [[0.0; 24]; 3];
    for k in 0..3 {
        // Binding term, INS part: A^T C1 [x1, x2, 0] = B [x1, x2, 0]; plus the frame term.
        dq[k][X1] = b[k][0] + frame_x1[k];
        dq[k][X2] = b[k][1] + frame_x2[k];
        // Attitude term.
        for axis in 0..3 {
            dq[k][ALPHA + axis] = b_skew_g[k][axis];
        }
        // Binding term, landmark part: -A^T dR.
        for axis in 0..3 {
            dq[k][D_R + axis] = -a_t[k][axis];
        }
    }

    // Scale term: quotient rule on q_i / N with N = q2.
    let mut rows = [[0.0; 24]; 2];
    for (i, row) in rows.iter_mut().enumerate() {
        let image = q[i] / scale;
        for (state, entry) in row.iter_mut().enumerate() {
            *entry = (dq[i][state] - image * dq[2][state]) / scale;
        }
    }
    rows
}

/// Unit vector from `from` to `to` and the distance between them.
fn unit_line_of_sight(from: &[f64; 3], to: &[f64; 3]) -> ([f64; 3], f64) {
    let d = [to[0] - from[0], to[1] - from[1], to[2] - from[2]];
    let range = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    ([d[0] / range, d[1] / range, d[2] / range], range)
}

/// `m^T v`.
fn transpose_times(m: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

/// `m v`.
fn mat_vec(m: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// `m^T`.
fn transpose(m: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    [
        [m[0][0], m[1][0], m[2][0]],
        [m[0][1], m[1][1], m[2][1]],
        [m[0][2], m[1][2], m[2][2]],
    ]
}

/// `l r`.
fn mat_mul(l: &[[f64; 3]; 3], r: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for (i, out_row) in out.iter_mut().enumerate() {
        for (j, entry) in out_row.iter_mut().enumerate() {
            *entry = l[i][0] * r[0][j] + l[i][1] * r[1][j] + l[i][2] * r[2][j];
        }
    }
    out
}
