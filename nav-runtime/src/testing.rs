//! Test support: a seeded PRNG and a small dense reference error-state EKF that implements the
//! [`crate::filter`] traits, so landmark-manager and integrity tests run before (and later
//! against) generated filters. Not for flight: it is dense and O(n^3) per update.
//!
//! # The reference model (hovering receiver, attitude known)
//! State `x = [dr_e, dr_n, dr_u, dclk, dclkd, dR_1 (3), ..., dR_L (3)]`, all **computed − true**
//! (the crate's [`crate::ins::Correction`] convention):
//! - `dr` (m, ENU): INS position error, random walk with `position_random_walk` m/sqrt(s);
//! - `dclk` (m), `dclkd` (m/s): receiver clock offset / drift errors (nominal − true), the
//!   usual two-state clock with white noise on both;
//! - `dR_l` (m, ECEF): error of landmark `l`'s reference position `p_ref − P_true`, constant.
//!
//! Measurements (innovation = measured − predicted from the nominal values):
//! - pseudorange: `u·dr_ecef − dclk`, `u` the unit vector receiver → satellite;
//! - pseudorange rate: `−dclkd` (the receiver is static);
//! - landmark: the normalised image point `proj(Aᵀ(P − S))`, `A = C1·C·M`, linearised
//!   analytically: `H_dr = J Aᵀ C1`, `H_dR = −J Aᵀ` with `J = (1/q_z)[[1,0,−x],[0,1,−y]]`.
//!
//! Updates use the residual `innovation − H x̂`, so the estimate need not be reset between
//! updates; the covariance update is Joseph's form.

// Dense matrix code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]
// Negated comparisons are deliberate: a NaN must fail every range check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::filter::{
    ErrorStateFilter, FilterError, GnssFilter, LandmarkFilter, NavSnapshot, Outcome,
};
use crate::geodesy::rotation_enu_to_ecef;
use crate::integrity::chi_square_upper_quantile;
use crate::math::{Mat3, Real, Vec3};

pub mod faults;

/// SplitMix64 (Steele, Lea, Flood 2014): a tiny seeded generator for deterministic tests.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// Seeded generator.
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `(0, 1)` (never exactly 0, so its logarithm is finite).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// Standard normal (Box-Muller, one of the pair).
    pub fn gaussian(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(2.0 * core::f64::consts::PI * u2)
    }
}

/// States before the landmark slots.
pub const BASE_STATES: usize = 5;
/// Most landmark slots [`ReferenceFilter`] supports (limited by its state-name table).
pub const MAX_REFERENCE_SLOTS: usize = 12;

const ALL_STATE_NAMES: [&str; BASE_STATES + 3 * MAX_REFERENCE_SLOTS] = [
    "dr_e", "dr_n", "dr_u", "dclk", "dclkd", "dR0_x", "dR0_y", "dR0_z", "dR1_x", "dR1_y", "dR1_z",
    "dR2_x", "dR2_y", "dR2_z", "dR3_x", "dR3_y", "dR3_z", "dR4_x", "dR4_y", "dR4_z", "dR5_x",
    "dR5_y", "dR5_z", "dR6_x", "dR6_y", "dR6_z", "dR7_x", "dR7_y", "dR7_z", "dR8_x", "dR8_y",
    "dR8_z", "dR9_x", "dR9_y", "dR9_z", "dR10_x", "dR10_y", "dR10_z", "dR11_x", "dR11_y", "dR11_z",
];

/// Noise and gate settings of [`ReferenceFilter`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceConfig<T> {
    /// Initial standard deviation of each position-error component, m.
    pub initial_position_sigma: T,
    /// Initial clock offset / drift error sigmas, m and m/s.
    pub initial_clock_sigma: [T; 2],
    /// Position random walk, m/sqrt(s).
    pub position_random_walk: T,
    /// Clock white-noise intensities (offset m/sqrt(s), drift m/s/sqrt(s)).
    pub clock_noise: [T; 2],
    /// Pseudorange and pseudorange-rate noise sigmas, m and m/s.
    pub gnss_sigma: [T; 2],
    /// Image-point noise sigma in normalised image units (pixels over focal length).
    pub image_sigma: T,
    /// Terrain-height sigma used by map-building initialisation, m.
    pub terrain_sigma: T,
    /// Gate false-alarm probability (chi-square with the measurement's dimension).
    pub gate_false_alarm: f64,
    /// Largest accepted time step, s.
    pub max_dt: T,
    /// Camera → body rotation `M`.
    pub camera_to_body: Mat3<T>,
}

/// A dense reference error-state EKF with `L` landmark slots and `S = 5 + 3 L` states.
/// `S` must equal `BASE_STATES + 3 * L` (checked at compile time in [`Self::new`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceFilter<T, const L: usize, const S: usize> {
    x: [T; S],
    p: [[T; S]; S],
    in_use: [bool; L],
    config: ReferenceConfig<T>,
    gate: [T; 2],
}

impl<T: Real, const L: usize, const S: usize> ReferenceFilter<T, L, S> {
    const SIZE_OK: () = assert!(
        S == BASE_STATES + 3 * L && L <= MAX_REFERENCE_SLOTS,
        "ReferenceFilter needs S = 5 + 3 L and L <= MAX_REFERENCE_SLOTS"
    );

    /// A filter with zero state and the configured initial covariance.
    ///
    /// Errors: a non-finite or non-positive setting, or a gate probability not in (0, 0.5).
    pub fn new(config: ReferenceConfig<T>) -> Result<Self, FilterError> {
        let () = Self::SIZE_OK;
        let positive = [
            config.initial_position_sigma,
            config.initial_clock_sigma[0],
            config.initial_clock_sigma[1],
            config.position_random_walk,
            config.clock_noise[0],
            config.clock_noise[1],
            config.gnss_sigma[0],
            config.gnss_sigma[1],
            config.image_sigma,
            config.terrain_sigma,
            config.max_dt,
        ];
        if !(positive.iter().all(|v| v.is_finite()) && config.camera_to_body.is_finite()) {
            return Err(FilterError::NonFinite);
        }
        if !positive.iter().all(|v| *v > T::ZERO) {
            return Err(FilterError::NotPositive);
        }
        let gate1 = chi_square_upper_quantile(config.gate_false_alarm, 1)
            .map_err(|_| FilterError::NotPositive)?;
        let gate2 = chi_square_upper_quantile(config.gate_false_alarm, 2)
            .map_err(|_| FilterError::NotPositive)?;
        let mut p = [[T::ZERO; S]; S];
        let sp = config.initial_position_sigma;
        for (i, row) in p.iter_mut().enumerate().take(3) {
            row[i] = sp * sp;
        }
        p[3][3] = config.initial_clock_sigma[0] * config.initial_clock_sigma[0];
        p[4][4] = config.initial_clock_sigma[1] * config.initial_clock_sigma[1];
        Ok(Self {
            x: [T::ZERO; S],
            p,
            in_use: [false; L],
            config,
            gate: [T::from_f64(gate1), T::from_f64(gate2)],
        })
    }

    /// Estimated INS position error (ENU, computed − true), m.
    pub fn position_error(&self) -> [T; 3] {
        [self.x[0], self.x[1], self.x[2]]
    }

    /// Zero the position-error estimate after it was fed back into the nominal position.
    pub fn reset_position_errors(&mut self) {
        self.x[0] = T::ZERO;
        self.x[1] = T::ZERO;
        self.x[2] = T::ZERO;
    }

    /// Estimated reference error `p_ref − P_true` of `slot` (ECEF, m), `None` out of range.
    pub fn landmark_error(&self, slot: usize) -> Option<[T; 3]> {
        (slot < L).then(|| {
            let b = BASE_STATES + 3 * slot;
            [self.x[b], self.x[b + 1], self.x[b + 2]]
        })
    }

    /// Whether `slot` holds a landmark.
    pub fn slot_in_use(&self, slot: usize) -> bool {
        self.in_use.get(slot).copied().unwrap_or(false)
    }

    /// Camera → ECEF rotation `A = C1·C·M` at the inputs' pose.
    fn camera_to_ecef(&self, inputs: &NavSnapshot<T>) -> Mat3<T> {
        rotation_enu_to_ecef(inputs.lat, inputs.lon)
            .mul_mat(&Mat3::from_rows(inputs.c_bn))
            .mul_mat(&self.config.camera_to_body)
    }

    /// Kalman update with `D` scalar components: rows `h`, `residual` measured − predicted at
    /// the nominal values, noise variances `r`. Changes nothing unless the update succeeds.
    fn update<const D: usize>(
        &mut self,
        h: &[[T; S]; D],
        residual: [T; D],
        r: [T; D],
    ) -> Result<Outcome<T, D>, FilterError> {
        let mut nu = residual;
        for (k, n) in nu.iter_mut().enumerate() {
            let hx: T = dot(&h[k], &self.x);
            *n -= hx;
        }
        // PH^T (S x D) and the innovation covariance HPH^T + R (D x D).
        let mut pht = [[T::ZERO; D]; S];
        for (i, row) in pht.iter_mut().enumerate() {
            for (k, e) in row.iter_mut().enumerate() {
                *e = dot(&self.p[i], &h[k]);
            }
        }
        let mut s = [[T::ZERO; D]; D];
        for a in 0..D {
            for b in 0..D {
                let mut v = T::ZERO;
                for i in 0..S {
                    v += h[a][i] * pht[i][b];
                }
                s[a][b] = v;
            }
            s[a][a] += r[a];
        }
        let s_inv = invert(s).ok_or(FilterError::NotPositive)?;
        let mut nis = T::ZERO;
        for a in 0..D {
            for b in 0..D {
                nis += nu[a] * s_inv[a][b] * nu[b];
            }
        }
        let mut variance = [T::ZERO; D];
        for (a, v) in variance.iter_mut().enumerate() {
            *v = s[a][a];
        }
        if !(nis.is_finite() && variance.iter().all(|v| v.is_finite())) {
            return Err(FilterError::Diverged);
        }
        if !variance.iter().all(|v| *v > T::ZERO) || nis < T::ZERO {
            return Err(FilterError::NotPositive);
        }
        let mut outcome = Outcome {
            innovation: nu,
            variance,
            nis,
            accepted: false,
        };
        if D == 0 || nis > self.gate[D.clamp(1, 2) - 1] {
            return Ok(outcome);
        }
        // Gain K = PH^T S^-1.
        let mut gain = [[T::ZERO; D]; S];
        for i in 0..S {
            for b in 0..D {
                let mut v = T::ZERO;
                for a in 0..D {
                    v += pht[i][a] * s_inv[a][b];
                }
                gain[i][b] = v;
            }
        }
        let mut x = self.x;
        for (i, xi) in x.iter_mut().enumerate() {
            for b in 0..D {
                *xi += gain[i][b] * nu[b];
            }
        }
        // Joseph form: (I - KH) P (I - KH)^T + K R K^T.
        let mut a_mat = [[T::ZERO; S]; S];
        for i in 0..S {
            for j in 0..S {
                let mut v = if i == j { T::ONE } else { T::ZERO };
                for b in 0..D {
                    v -= gain[i][b] * h[b][j];
                }
                a_mat[i][j] = v;
            }
        }
        let mut ap = [[T::ZERO; S]; S];
        for i in 0..S {
            for j in 0..S {
                let mut v = T::ZERO;
                for k in 0..S {
                    v += a_mat[i][k] * self.p[k][j];
                }
                ap[i][j] = v;
            }
        }
        let mut p = [[T::ZERO; S]; S];
        for i in 0..S {
            for j in i..S {
                let mut v = T::ZERO;
                for k in 0..S {
                    v += ap[i][k] * a_mat[j][k];
                }
                for b in 0..D {
                    v += gain[i][b] * r[b] * gain[j][b];
                }
                p[i][j] = v;
                p[j][i] = v;
            }
        }
        if !(x.iter().all(|v| v.is_finite()) && p.iter().flatten().all(|v| v.is_finite())) {
            return Err(FilterError::Diverged);
        }
        self.x = x;
        self.p = p;
        outcome.accepted = true;
        Ok(outcome)
    }
}

fn dot<T: Real, const S: usize>(a: &[T; S], b: &[T; S]) -> T {
    let mut s = T::ZERO;
    for i in 0..S {
        s += a[i] * b[i];
    }
    s
}

/// Inverse of a 1x1 or 2x2 symmetric positive matrix (`None` if not positive definite).
fn invert<T: Real, const D: usize>(s: [[T; D]; D]) -> Option<[[T; D]; D]> {
    let mut out = [[T::ZERO; D]; D];
    match D {
        1 => {
            if !(s[0][0] > T::ZERO) {
                return None;
            }
            out[0][0] = T::ONE / s[0][0];
        }
        2 => {
            let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
            if !(det > T::ZERO && s[0][0] > T::ZERO) {
                return None;
            }
            out[0][0] = s[1][1] / det;
            out[1][1] = s[0][0] / det;
            out[0][1] = -s[0][1] / det;
            out[1][0] = -s[1][0] / det;
        }
        _ => return None,
    }
    Some(out)
}

fn all_finite<T: Real>(values: &[T]) -> bool {
    values.iter().all(|v| v.is_finite())
}

impl<T: Real, const L: usize, const S: usize> ErrorStateFilter for ReferenceFilter<T, L, S> {
    type Real = T;
    type Inputs = NavSnapshot<T>;
    const N_STATES: usize = S;
    const STATE_NAMES: &'static [&'static str] = ALL_STATE_NAMES.split_at(S).0;

    fn predict(&mut self, inputs: &NavSnapshot<T>, dt: T) -> Result<(), FilterError> {
        if !(dt.is_finite() && inputs.is_finite()) {
            return Err(FilterError::NonFinite);
        }
        if !(dt > T::ZERO && dt <= self.config.max_dt) {
            return Err(FilterError::BadTimeStep);
        }
        // F = I except dclk += dt dclkd: P' = F P F^T, then + Q.
        let mut x = self.x;
        x[3] += dt * x[4];
        let mut p = self.p;
        for j in 0..S {
            let v = p[4][j];
            p[3][j] += dt * v;
        }
        for row in p.iter_mut() {
            let v = row[4];
            row[3] += dt * v;
        }
        let q_pos = self.config.position_random_walk * self.config.position_random_walk * dt;
        for (i, row) in p.iter_mut().enumerate().take(3) {
            row[i] += q_pos;
        }
        let (q1, q2) = (
            self.config.clock_noise[0] * self.config.clock_noise[0],
            self.config.clock_noise[1] * self.config.clock_noise[1],
        );
        let half = T::from_f64(0.5);
        let third = T::from_f64(1.0 / 3.0);
        p[3][3] += q1 * dt + q2 * dt * dt * dt * third;
        p[3][4] += q2 * dt * dt * half;
        p[4][3] += q2 * dt * dt * half;
        p[4][4] += q2 * dt;
        if !(all_finite(&x) && p.iter().flatten().all(|v| v.is_finite())) {
            return Err(FilterError::Diverged);
        }
        self.x = x;
        self.p = p;
        Ok(())
    }

    fn state(&self, i: usize) -> Option<T> {
        self.x.get(i).copied()
    }

    fn covariance(&self, i: usize, j: usize) -> Option<T> {
        self.p.get(i).and_then(|r| r.get(j)).copied()
    }

    fn reset_state(&mut self) {
        self.x = [T::ZERO; S];
    }
}

impl<T: Real, const L: usize, const S: usize> GnssFilter for ReferenceFilter<T, L, S> {
    fn update_pseudorange(
        &mut self,
        inputs: &NavSnapshot<T>,
        r_sat: [T; 3],
        innovation: T,
    ) -> Result<Outcome<T, 1>, FilterError> {
        if !(inputs.is_finite() && all_finite(&r_sat) && innovation.is_finite()) {
            return Err(FilterError::NonFinite);
        }
        let d = Vec3::from_array(r_sat) - Vec3::from_array(inputs.r_e);
        let range = d.norm();
        if !(range > T::ZERO) {
            return Err(FilterError::NotPositive);
        }
        let u_enu = rotation_enu_to_ecef(inputs.lat, inputs.lon)
            .transpose()
            .mul_vec(d.scale(T::ONE / range));
        let mut h = [[T::ZERO; S]; 1];
        h[0][0] = u_enu.x;
        h[0][1] = u_enu.y;
        h[0][2] = u_enu.z;
        h[0][3] = -T::ONE;
        let sigma = self.config.gnss_sigma[0];
        self.update(&h, [innovation], [sigma * sigma])
    }

    fn update_pseudorange_rate(
        &mut self,
        inputs: &NavSnapshot<T>,
        r_sat: [T; 3],
        v_sat: [T; 3],
        innovation: T,
    ) -> Result<Outcome<T, 1>, FilterError> {
        if !(inputs.is_finite()
            && all_finite(&r_sat)
            && all_finite(&v_sat)
            && innovation.is_finite())
        {
            return Err(FilterError::NonFinite);
        }
        let mut h = [[T::ZERO; S]; 1];
        h[0][4] = -T::ONE;
        let sigma = self.config.gnss_sigma[1];
        self.update(&h, [innovation], [sigma * sigma])
    }

    fn clock_errors(&self) -> (T, T) {
        (self.x[3], self.x[4])
    }

    fn reset_clock_errors(&mut self) {
        self.x[3] = T::ZERO;
        self.x[4] = T::ZERO;
    }
}

impl<T: Real, const L: usize, const S: usize> LandmarkFilter for ReferenceFilter<T, L, S> {
    const SLOTS: usize = L;

    fn update_landmark(
        &mut self,
        slot: usize,
        inputs: &NavSnapshot<T>,
        p_ref: [T; 3],
        z: [T; 2],
    ) -> Result<Outcome<T, 2>, FilterError> {
        if slot >= L || !self.in_use[slot] {
            return Err(FilterError::BadSlot);
        }
        if !(inputs.is_finite() && all_finite(&p_ref) && all_finite(&z)) {
            return Err(FilterError::NonFinite);
        }
        let a = self.camera_to_ecef(inputs);
        let q = a
            .transpose()
            .mul_vec(Vec3::from_array(p_ref) - Vec3::from_array(inputs.r_e));
        if !(q.z > T::ZERO) {
            // Behind the camera: no valid projection.
            return Err(FilterError::NotPositive);
        }
        let (px, py) = (q.x / q.z, q.y / q.z);
        let inv = T::ONE / q.z;
        let j = [[inv, T::ZERO, -px * inv], [T::ZERO, inv, -py * inv]];
        // J A^T (2 x 3, ECEF columns) and J A^T C1 (ENU columns).
        let at = a.transpose();
        let c1 = rotation_enu_to_ecef(inputs.lat, inputs.lon);
        let mut h = [[T::ZERO; S]; 2];
        let b = BASE_STATES + 3 * slot;
        for r in 0..2 {
            let mut jat = [T::ZERO; 3];
            for (c, e) in jat.iter_mut().enumerate() {
                *e = j[r][0] * at.m[0][c] + j[r][1] * at.m[1][c] + j[r][2] * at.m[2][c];
            }
            for c in 0..3 {
                h[r][c] = jat[0] * c1.m[0][c] + jat[1] * c1.m[1][c] + jat[2] * c1.m[2][c];
                h[r][b + c] = -jat[c];
            }
        }
        let var = self.config.image_sigma * self.config.image_sigma;
        self.update(&h, [z[0] - px, z[1] - py], [var, var])
    }

    fn init_landmark_map_building(
        &mut self,
        slot: usize,
        inputs: &NavSnapshot<T>,
        z: [T; 2],
        h_ground: T,
        slope: [T; 2],
    ) -> Result<(), FilterError> {
        if slot >= L || self.in_use[slot] {
            return Err(FilterError::BadSlot);
        }
        if !(inputs.is_finite() && all_finite(&z) && h_ground.is_finite() && all_finite(&slope)) {
            return Err(FilterError::NonFinite);
        }
        let a = self.camera_to_ecef(inputs);
        let c1 = rotation_enu_to_ecef(inputs.lat, inputs.lon);
        let up = c1.col(2);
        let ray = a.mul_vec(Vec3::new(z[0], z[1], T::ONE));
        let up_ray = up.dot(ray);
        if !(up_ray < T::ZERO) {
            return Err(FilterError::NotPositive);
        }
        // Ray parameter of the reference the runtime builds from this sighting
        // (`ray_terrain_intersection`): P = S + t ray meets the terrain plane at h_ground.
        let t = (h_ground - inputs.h) / up_ray;
        if !(t > T::ZERO) {
            // Camera at or below the terrain: the ray never meets it in front of the camera.
            return Err(FilterError::NotPositive);
        }
        // G = I - ray up^T / (up . ray): moves a camera displacement along the ray onto the plane.
        let mut g = Mat3::identity();
        for r in 0..3 {
            for c in 0..3 {
                g.m[r][c] -= ray.to_array()[r] * up.to_array()[c] / up_ray;
            }
        }
        let mut m = g.mul_mat(&c1); // d(dR)/d(dr_enu)
        let terrain = ray.scale(T::ONE / up_ray); // d(dR)/d(terrain height error)
                                                  // The terrain height was read where the INS puts the ground point: its error is the
                                                  // slope times the horizontal position error, moving the reference along the ray.
        for r in 0..3 {
            m.m[r][0] += terrain.to_array()[r] * slope[0];
            m.m[r][1] += terrain.to_array()[r] * slope[1];
        }
        let ga = g.mul_mat(&a); // columns 0, 1 times t: d(dR)/d(z)
        let b = BASE_STATES + 3 * slot;
        let mut x = self.x;
        let mut p = self.p;
        for r in 0..3 {
            x[b + r] = m.m[r][0] * x[0] + m.m[r][1] * x[1] + m.m[r][2] * x[2];
        }
        // Cross-covariances with every other state: rows of M times the position rows.
        for j in 0..S {
            if (b..b + 3).contains(&j) {
                continue;
            }
            for r in 0..3 {
                let v =
                    m.m[r][0] * self.p[0][j] + m.m[r][1] * self.p[1][j] + m.m[r][2] * self.p[2][j];
                p[b + r][j] = v;
                p[j][b + r] = v;
            }
        }
        let (st, si) = (self.config.terrain_sigma, self.config.image_sigma);
        for r in 0..3 {
            for c in 0..3 {
                let mut v = T::ZERO;
                for k in 0..3 {
                    for l in 0..3 {
                        v += m.m[r][k] * self.p[k][l] * m.m[c][l];
                    }
                }
                v += st * st * terrain.to_array()[r] * terrain.to_array()[c];
                v += si * si * t * t * (ga.m[r][0] * ga.m[c][0] + ga.m[r][1] * ga.m[c][1]);
                p[b + r][b + c] = v;
            }
        }
        if !(all_finite(&x) && p.iter().flatten().all(|v| v.is_finite())) {
            return Err(FilterError::Diverged);
        }
        self.x = x;
        self.p = p;
        self.in_use[slot] = true;
        Ok(())
    }

    fn init_landmark_map_based(&mut self, slot: usize, sigma_map: T) -> Result<(), FilterError> {
        if slot >= L || self.in_use[slot] {
            return Err(FilterError::BadSlot);
        }
        if !sigma_map.is_finite() {
            return Err(FilterError::NonFinite);
        }
        if !(sigma_map > T::ZERO) {
            return Err(FilterError::NotPositive);
        }
        self.clear_slot(slot);
        let b = BASE_STATES + 3 * slot;
        for r in 0..3 {
            self.p[b + r][b + r] = sigma_map * sigma_map;
        }
        self.in_use[slot] = true;
        Ok(())
    }

    fn drop_landmark(&mut self, slot: usize) -> Result<(), FilterError> {
        if slot >= L {
            return Err(FilterError::BadSlot);
        }
        self.clear_slot(slot);
        self.in_use[slot] = false;
        Ok(())
    }
}

impl<T: Real, const L: usize, const S: usize> ReferenceFilter<T, L, S> {
    /// Zero slot `slot`'s states and their covariance rows and columns (`slot < L`).
    fn clear_slot(&mut self, slot: usize) {
        let b = BASE_STATES + 3 * slot;
        for k in b..b + 3 {
            self.x[k] = T::ZERO;
            for j in 0..S {
                self.p[k][j] = T::ZERO;
                self.p[j][k] = T::ZERO;
            }
        }
    }
}

/// A satellite state at azimuth `az_deg`, elevation `el_deg` seen from `receiver_ecef`, at
/// GPS altitude (20 200 km above the WGS-84 equatorial radius), with zero velocity and clock:
/// a realistic, controllable geometry for integrity tests.
pub fn satellite_at_az_el(
    prn: u8,
    receiver: &crate::geodesy::Geodetic,
    receiver_ecef: Vec3<f64>,
    az_deg: f64,
    el_deg: f64,
    time_s: f64,
) -> crate::gnss::SatelliteState {
    let (az, el) = (az_deg.to_radians(), el_deg.to_radians());
    let u_enu = Vec3::new(
        libm::cos(el) * libm::sin(az),
        libm::cos(el) * libm::cos(az),
        libm::sin(el),
    );
    let u = rotation_enu_to_ecef(receiver.latitude_rad, receiver.longitude_rad).mul_vec(u_enu);
    // |r + s u| = R_orbit: s = -r.u + sqrt((r.u)^2 - |r|^2 + R^2).
    let orbit = crate::geodesy::WGS84_A + 20_200_000.0;
    let ru = receiver_ecef.dot(u);
    let s = -ru + libm::sqrt(ru * ru - receiver_ecef.dot(receiver_ecef) + orbit * orbit);
    crate::gnss::SatelliteState {
        prn,
        time_s,
        position_ecef_m: receiver_ecef + u.scale(s),
        velocity_ecef_mps: Vec3::zero(),
        clock_bias_s: 0.0,
        clock_drift_s_per_s: 0.0,
        relativistic_s: 0.0,
        tgd_s: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) type Ref3 = ReferenceFilter<f64, 3, 14>;

    fn nadir() -> Mat3<f64> {
        Mat3::from_rows([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    }

    fn config() -> ReferenceConfig<f64> {
        ReferenceConfig {
            initial_position_sigma: 10.0,
            initial_clock_sigma: [100.0, 1.0],
            position_random_walk: 0.1,
            clock_noise: [0.1, 0.01],
            gnss_sigma: [1.0, 0.1],
            image_sigma: 1.0 / 800.0,
            terrain_sigma: 2.0,
            gate_false_alarm: 1e-4,
            max_dt: 1.0,
            camera_to_body: nadir(),
        }
    }

    fn snapshot() -> NavSnapshot<f64> {
        NavSnapshot {
            lat: 0.84,
            lon: 0.2,
            h: 800.0,
            c_bn: [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]],
            r_e: [3.0, -2.0, 1.0],
            ..Default::default()
        }
    }

    /// Nonlinear landmark measurement from the full state, as a finite-difference oracle.
    fn image_of(
        f: &Ref3,
        s: &NavSnapshot<f64>,
        p_ref: [f64; 3],
        dx: &[f64; 14],
        slot: usize,
    ) -> [f64; 2] {
        let c1 = rotation_enu_to_ecef(s.lat, s.lon);
        let dr = c1.mul_vec(Vec3::new(dx[0], dx[1], dx[2]));
        let b = BASE_STATES + 3 * slot;
        let d_lm = Vec3::new(dx[b], dx[b + 1], dx[b + 2]);
        // True = computed - error.
        let p_true = Vec3::from_array(p_ref) - d_lm;
        let s_true = Vec3::from_array(s.r_e) - dr;
        let q = f.camera_to_ecef(s).transpose().mul_vec(p_true - s_true);
        [q.x / q.z, q.y / q.z]
    }

    /// The analytic landmark Jacobian matches central differences of the full projection;
    /// the pseudorange row matches differences of the range.
    #[test]
    fn jacobians_match_finite_differences() {
        let mut f = Ref3::new(config()).unwrap();
        let s = snapshot();
        f.init_landmark_map_based(1, 1.0).unwrap();
        let c1 = rotation_enu_to_ecef(s.lat, s.lon);
        let p_ref =
            (Vec3::from_array(s.r_e) + c1.mul_vec(Vec3::new(40.0, -25.0, -300.0))).to_array();
        // Recover H through the update's residual: with x = e_k, residual = z - h0 - H e_k.
        let zero = [0.0; 14];
        let h0 = image_of(&f, &s, p_ref, &zero, 1);
        for k in (0..3).chain(8..11) {
            let mut plus = zero;
            plus[k] = 1e-3;
            let mut minus = zero;
            minus[k] = -1e-3;
            let fp = image_of(&f, &s, p_ref, &plus, 1);
            let fm = image_of(&f, &s, p_ref, &minus, 1);
            let mut g = f.clone();
            g.x[k] = 1.0;
            // Innovation equals measurement: residual nu = z - h0 - H x = -H[:, k].
            let o = {
                let mut gg = g.clone();
                gg.gate = [1e30, 1e30];
                gg.update_landmark(1, &s, p_ref, h0).unwrap()
            };
            for r in 0..2 {
                let fd = (fp[r] - fm[r]) / 2e-3;
                assert!(
                    (-o.innovation[r] - fd).abs() < 1e-9,
                    "state {k} row {r}: {} vs {fd}",
                    -o.innovation[r]
                );
            }
        }
        // Pseudorange: d|s - r_true| / d dr = u . C1 (true = computed - dr).
        let r_sat = (Vec3::from_array(s.r_e) + c1.mul_vec(Vec3::new(1e7, 5e6, 1.5e7))).to_array();
        let range = |dx: [f64; 3]| {
            let rt = Vec3::from_array(s.r_e) - c1.mul_vec(Vec3::from_array(dx));
            (Vec3::from_array(r_sat) - rt).norm()
        };
        for k in 0..3 {
            let mut e = [0.0; 3];
            e[k] = 1.0;
            let fd = range(e) - range([-e[0], -e[1], -e[2]]);
            let mut g = f.clone();
            g.x[k] = 1.0;
            g.gate = [1e30, 1e30];
            let o = g.update_pseudorange(&s, r_sat, 0.0).unwrap();
            assert!((-o.innovation[0] - fd / 2.0).abs() < 1e-6);
        }
    }

    /// Map-building initialisation: the slot's cross-covariance with the position equals
    /// G C1 P_rr, and a position error moves the built reference exactly as the geometry says:
    /// shifting the camera by d moves the ray's terrain intersection by G d.
    #[test]
    fn map_building_init_follows_the_geometry() {
        let mut f = Ref3::new(config()).unwrap();
        let s = snapshot();
        let z = [0.05, -0.08];
        let a = f.camera_to_ecef(&s);
        let c1 = rotation_enu_to_ecef(s.lat, s.lon);
        let up = c1.col(2);
        let ray = a.mul_vec(Vec3::new(z[0], z[1], 1.0));
        let intersect = |cam: Vec3<f64>| {
            // Terrain plane 300 m below the nominal camera.
            let t = (-300.0 - up.dot(cam - Vec3::from_array(s.r_e))) / up.dot(ray);
            cam + ray.scale(t)
        };
        let p_ref = intersect(Vec3::from_array(s.r_e)).to_array();
        f.init_landmark_map_building(0, &s, z, s.h - 300.0, [0.0, 0.0])
            .unwrap();
        // Oracle: a camera error of 1 m east moves the intersection by ...
        let shifted = intersect(Vec3::from_array(s.r_e) + c1.col(0));
        let expected = shifted - Vec3::from_array(p_ref);
        let b = BASE_STATES;
        for r in 0..3 {
            // Cov(dR_r, dr_e) = (G C1)_{r0} * var(dr_e) with a diagonal P_rr.
            let got = f.covariance(b + r, 0).unwrap() / 100.0;
            assert!((got - expected.to_array()[r]).abs() < 1e-9, "{r}: {got}");
        }
        assert_eq!(
            f.init_landmark_map_building(0, &s, z, s.h - 300.0, [0.0, 0.0]),
            Err(FilterError::BadSlot)
        );
        // Terrain above the camera: refused, nothing changes.
        let before = f.clone();
        assert_eq!(
            f.init_landmark_map_building(1, &s, z, s.h + 10.0, [0.0, 0.0]),
            Err(FilterError::NotPositive)
        );
        assert_eq!(f, before);
        // A non-finite slope: refused, nothing changes.
        assert_eq!(
            f.init_landmark_map_building(1, &s, z, s.h - 300.0, [f64::NAN, 0.0]),
            Err(FilterError::NonFinite)
        );
        assert_eq!(f, before);
    }

    /// The whole initial covariance of a built slot equals the first-order propagation of
    /// the position, image-point and terrain-height uncertainties through the runtime's own
    /// reference computation, `ray_terrain_intersection`, differentiated by central
    /// differences (independent of the filter's analytic G matrix). The terrain slopes: a
    /// position error also moves the point where the terrain model is read, so the height
    /// the reference is built on moves by the slope times that error.
    #[test]
    fn map_building_covariance_matches_differences_of_the_runtime_reference() {
        use crate::landmarks::ray_terrain_intersection;
        let cfg = config();
        let mut f = Ref3::new(cfg).unwrap();
        let s = snapshot();
        let (z, h_ground, slope) = ([0.05, -0.08], 512.0, [0.03, -0.05]);
        f.init_landmark_map_building(2, &s, z, h_ground, slope)
            .unwrap();
        let reference = |pose: &NavSnapshot<f64>, z: [f64; 2], hg: f64| {
            Vec3::from_array(ray_terrain_intersection(pose, &cfg.camera_to_body, z, hg).unwrap())
        };
        let c1 = rotation_enu_to_ecef(s.lat, s.lon);
        // Columns of the Jacobian: d(reference)/d(source), one per uncertain source, scaled
        // by that source's standard deviation.
        let mut columns: Vec<Vec3<f64>> = Vec::new();
        let step = 1e-3;
        for k in 0..3 {
            // A position error moves the camera along ENU axis k; the height moves with it.
            let shift = |sign: f64| {
                let mut p = s;
                let d = c1.col(k).scale(sign * step);
                p.r_e = (Vec3::from_array(s.r_e) + d).to_array();
                if k == 2 {
                    p.h += sign * step;
                }
                let read_at = if k < 2 { slope[k] } else { 0.0 };
                reference(&p, z, h_ground + sign * step * read_at)
            };
            let d = (shift(1.0) - shift(-1.0)).scale(1.0 / (2.0 * step));
            columns.push(d.scale(cfg.initial_position_sigma));
        }
        for k in 0..2 {
            let (mut zp, mut zm) = (z, z);
            zp[k] += 1e-6;
            zm[k] -= 1e-6;
            let d = (reference(&s, zp, h_ground) - reference(&s, zm, h_ground)).scale(1.0 / 2e-6);
            columns.push(d.scale(cfg.image_sigma));
        }
        let dh = (reference(&s, z, h_ground + step) - reference(&s, z, h_ground - step))
            .scale(1.0 / (2.0 * step));
        columns.push(dh.scale(cfg.terrain_sigma));
        let b = BASE_STATES + 3 * 2;
        for r in 0..3 {
            for c in 0..3 {
                let expected: f64 = columns
                    .iter()
                    .map(|col| col.to_array()[r] * col.to_array()[c])
                    .sum();
                let got = f.covariance(b + r, b + c).unwrap();
                assert!(
                    (got - expected).abs() < 1e-6 * expected.abs().max(1.0),
                    "P[{r}][{c}]: {got} vs {expected}"
                );
            }
            // Cross-covariance with the position errors: only the position columns.
            for k in 0..3 {
                let expected = columns[k].to_array()[r] * cfg.initial_position_sigma;
                let got = f.covariance(b + r, k).unwrap();
                assert!(
                    (got - expected).abs() < 1e-6,
                    "P[{r}][dr{k}]: {got} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn errors_change_nothing() {
        let mut f = Ref3::new(config()).unwrap();
        f.init_landmark_map_based(0, 1.0).unwrap();
        let before = f.clone();
        let s = snapshot();
        assert_eq!(f.predict(&s, 0.0), Err(FilterError::BadTimeStep));
        assert_eq!(f.predict(&s, 5.0), Err(FilterError::BadTimeStep));
        assert_eq!(f.predict(&s, f64::NAN), Err(FilterError::NonFinite));
        assert_eq!(
            f.update_landmark(2, &s, [0.0; 3], [0.0; 2]),
            Err(FilterError::BadSlot)
        );
        assert_eq!(
            f.update_landmark(9, &s, [0.0; 3], [0.0; 2]),
            Err(FilterError::BadSlot)
        );
        assert_eq!(
            f.init_landmark_map_based(1, -1.0),
            Err(FilterError::NotPositive)
        );
        assert_eq!(f, before);
        assert_eq!(Ref3::STATE_NAMES.len(), 14);
        assert_eq!(Ref3::STATE_NAMES[13], "dR2_z");
    }

    #[test]
    fn prng_is_deterministic_and_roughly_normal() {
        let mut a = SplitMix64::new(42);
        let mut b = SplitMix64::new(42);
        assert_eq!(a.next_u64(), b.next_u64());
        let n = 20_000;
        let (mut m, mut v) = (0.0, 0.0);
        for _ in 0..n {
            let g = a.gaussian();
            m += g / n as f64;
            v += g * g / n as f64;
        }
        assert!(m.abs() < 0.03 && (v - 1.0).abs() < 0.05, "{m} {v}");
    }
}
