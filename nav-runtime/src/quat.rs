//! Unit quaternions for attitude: composition, rotation vectors (exact exponential map),
//! conversion to and from direction-cosine matrices and the project's Euler-angle convention.
//!
//! Convention: a quaternion `q_ab` rotates frame-`b` coordinates into frame `a`
//! (`v_a = q_ab ⊗ v_b ⊗ q_ab*`), matching the DCM `C_ab` returned by [`Quat::to_dcm`].
//! Composition follows the DCM chain: `q_ac = q_ab ⊗ q_bc`. Scalar part first.
//!
//! Euler angles (see [`Quat::from_euler`]): roll γ, pitch θ, yaw ψ (heading from north, clockwise)
//! with `C_body→ENU = T · Rz(ψ) · Ry(θ) · Rx(γ)`, the aerospace body→NED sequence followed by
//! `T = [[0,1,0],[1,0,0],[0,0,-1]]`, which maps NED to ENU.

use crate::math::{Mat3, Real, Vec3};
use core::ops::Mul;

/// A quaternion `w + x i + y j + z k` (Hamilton product, scalar first).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Quat<T> {
    /// Scalar part.
    pub w: T,
    /// `i` component.
    pub x: T,
    /// `j` component.
    pub y: T,
    /// `k` component.
    pub z: T,
}

/// The fixed NED → ENU axis permutation `T` (symmetric and its own inverse).
pub fn ned_to_enu<T: Real>() -> Mat3<T> {
    let (o, z) = (T::ONE, T::ZERO);
    Mat3::from_rows([[z, o, z], [o, z, z], [z, z, -o]])
}

impl<T: Real> Quat<T> {
    /// Build from components (scalar first).
    #[inline]
    pub const fn new(w: T, x: T, y: T, z: T) -> Self {
        Self { w, x, y, z }
    }

    /// The identity rotation.
    #[inline]
    pub fn identity() -> Self {
        Self::new(T::ONE, T::ZERO, T::ZERO, T::ZERO)
    }

    /// Vector part.
    #[inline]
    pub fn vector(self) -> Vec3<T> {
        Vec3::new(self.x, self.y, self.z)
    }

    /// Conjugate (the inverse rotation for a unit quaternion).
    #[inline]
    pub fn conj(self) -> Self {
        Self::new(self.w, -self.x, -self.y, -self.z)
    }

    /// Euclidean norm.
    #[inline]
    pub fn norm(self) -> T {
        (self.w * self.w + self.x * self.x + self.y * self.y + self.z * self.z).sqrt()
    }

    /// `true` when every component is finite.
    #[inline]
    pub fn is_finite(self) -> bool {
        self.w.is_finite() && self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }

    /// Scale to unit norm, choosing the sign with a non-negative scalar part so that equal
    /// rotations compare equal. Returns `None` for a zero or non-finite quaternion.
    pub fn normalized(self) -> Option<Self> {
        let n = self.norm();
        if !n.is_finite() || n <= T::ZERO {
            return None;
        }
        let s = if self.w < T::ZERO {
            -T::ONE / n
        } else {
            T::ONE / n
        };
        Some(Self::new(self.w * s, self.x * s, self.y * s, self.z * s))
    }

    /// Rotate a vector: `q ⊗ v ⊗ q*` (assumes a unit quaternion).
    #[inline]
    pub fn rotate(self, v: Vec3<T>) -> Vec3<T> {
        // v + 2 w (u × v) + 2 u × (u × v), the expanded sandwich product.
        let u = self.vector();
        let two = T::from_f64(2.0);
        let t = u.cross(v).scale(two);
        v + t.scale(self.w) + u.cross(t)
    }

    /// The exact exponential map: the rotation by angle `|r|` about `r/|r|`.
    /// Uses Taylor series for tiny angles so that it stays accurate (and finite) near zero.
    pub fn from_rotation_vector(r: Vec3<T>) -> Self {
        let a2 = r.dot(r);
        let a = a2.sqrt();
        // Below this angle the 4-term series of cos(a/2), sin(a/2)/a is exact to rounding in f64.
        let (c, s_over_a) = if a < T::from_f64(1e-3) {
            let c = T::ONE - a2 / T::from_f64(8.0) + a2 * a2 / T::from_f64(384.0);
            let s = T::from_f64(0.5) - a2 / T::from_f64(48.0) + a2 * a2 / T::from_f64(3840.0);
            (c, s)
        } else {
            let h = a * T::from_f64(0.5);
            (h.cos(), h.sin() / a)
        };
        Self::new(c, r.x * s_over_a, r.y * s_over_a, r.z * s_over_a)
    }

    /// The logarithm map: rotation vector of a unit quaternion, angle in `[0, π]`.
    pub fn to_rotation_vector(self) -> Vec3<T> {
        // Use the representative with w >= 0 so the angle is at most π.
        let q = if self.w < T::ZERO {
            self.scaled(-T::ONE)
        } else {
            self
        };
        let v = q.vector();
        let s = v.norm();
        if s < T::from_f64(1e-9) {
            // sin(a/2) ≈ a/2 for tiny angles: r ≈ 2 v / w.
            return v.scale(T::from_f64(2.0) / q.w);
        }
        let angle = T::from_f64(2.0) * s.atan2(q.w);
        v.scale(angle / s)
    }

    fn scaled(self, s: T) -> Self {
        Self::new(self.w * s, self.x * s, self.y * s, self.z * s)
    }

    /// The direction-cosine matrix `C` with `C · v == self.rotate(v)` (assumes unit norm).
    pub fn to_dcm(self) -> Mat3<T> {
        let (w, x, y, z) = (self.w, self.x, self.y, self.z);
        let two = T::from_f64(2.0);
        Mat3::from_rows([
            [
                T::ONE - two * (y * y + z * z),
                two * (x * y - w * z),
                two * (x * z + w * y),
            ],
            [
                two * (x * y + w * z),
                T::ONE - two * (x * x + z * z),
                two * (y * z - w * x),
            ],
            [
                two * (x * z - w * y),
                two * (y * z + w * x),
                T::ONE - two * (x * x + y * y),
            ],
        ])
    }

    /// Quaternion of a rotation matrix (Shepperd's method: pivot on the largest of the four
    /// candidate squares, which avoids the cancellation of the trace-only formula).
    /// Returns `None` if `c` is not finite.
    pub fn from_dcm(c: &Mat3<T>) -> Option<Self> {
        if !c.is_finite() {
            return None;
        }
        let m = &c.m;
        let one = T::ONE;
        let quarter = T::from_f64(0.25);
        let tr = m[0][0] + m[1][1] + m[2][2];
        let cands = [
            one + tr,
            one + m[0][0] - m[1][1] - m[2][2],
            one - m[0][0] + m[1][1] - m[2][2],
            one - m[0][0] - m[1][1] + m[2][2],
        ];
        let mut k = 0;
        for i in 1..4 {
            if cands[i] > cands[k] {
                k = i;
            }
        }
        let s = cands[k].sqrt() * T::from_f64(2.0); // s = 4 * |component k|
        if s <= T::ZERO {
            return None;
        }
        let q = match k {
            0 => Self::new(
                quarter * s,
                (m[2][1] - m[1][2]) / s,
                (m[0][2] - m[2][0]) / s,
                (m[1][0] - m[0][1]) / s,
            ),
            1 => Self::new(
                (m[2][1] - m[1][2]) / s,
                quarter * s,
                (m[0][1] + m[1][0]) / s,
                (m[0][2] + m[2][0]) / s,
            ),
            2 => Self::new(
                (m[0][2] - m[2][0]) / s,
                (m[0][1] + m[1][0]) / s,
                quarter * s,
                (m[1][2] + m[2][1]) / s,
            ),
            _ => Self::new(
                (m[1][0] - m[0][1]) / s,
                (m[0][2] + m[2][0]) / s,
                (m[1][2] + m[2][1]) / s,
                quarter * s,
            ),
        };
        q.normalized()
    }

    /// Body→ENU attitude from roll γ, pitch θ, yaw ψ (rad):
    /// `C = T · Rz(ψ) · Ry(θ) · Rx(γ)`.
    pub fn from_euler(roll: T, pitch: T, yaw: T) -> Self {
        let half = T::from_f64(0.5);
        let (sr, cr) = ((roll * half).sin(), (roll * half).cos());
        let (sp, cp) = ((pitch * half).sin(), (pitch * half).cos());
        let (sy, cy) = ((yaw * half).sin(), (yaw * half).cos());
        // Body→NED quaternion of the z-y-x sequence.
        let q_nedb = Self::new(
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        );
        // T is the rotation by π about (1, 1, 0)/√2: quaternion (0, 1/√2, 1/√2, 0).
        let r = T::from_f64(core::f64::consts::FRAC_1_SQRT_2);
        Self::new(T::ZERO, r, r, T::ZERO) * q_nedb
    }

    /// Roll γ, pitch θ, yaw ψ (rad) of a body→ENU attitude; yaw in `[0, 2π)`, roll in `(-π, π]`,
    /// pitch in `[-π/2, π/2]`. At pitch ±90° roll and yaw are not separable; yaw absorbs both.
    pub fn to_euler(self) -> (T, T, T) {
        euler_from_dcm(&self.to_dcm())
    }
}

/// Hamilton product `self ⊗ o` (composes like DCMs: `q_ab * q_bc = q_ac`).
impl<T: Real> Mul for Quat<T> {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        Self::new(
            self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        )
    }
}

/// Roll γ, pitch θ, yaw ψ of a body→ENU DCM (same ranges as [`Quat::to_euler`]).
pub fn euler_from_dcm<T: Real>(c_enu: &Mat3<T>) -> (T, T, T) {
    let c = ned_to_enu::<T>().mul_mat(c_enu).m; // body→NED
    let mut s = -c[2][0];
    // Clamp: rounding may push |s| slightly above 1.
    if s > T::ONE {
        s = T::ONE;
    }
    if s < -T::ONE {
        s = -T::ONE;
    }
    let pitch = s.asin();
    let roll = c[2][1].atan2(c[2][2]);
    let mut yaw = c[1][0].atan2(c[0][0]);
    if yaw < T::ZERO {
        yaw += T::from_f64(2.0 * core::f64::consts::PI);
    }
    (roll, pitch, yaw)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rx(a: f64) -> Mat3<f64> {
        let (s, c) = (a.sin(), a.cos());
        Mat3::from_rows([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    }
    fn ry(a: f64) -> Mat3<f64> {
        let (s, c) = (a.sin(), a.cos());
        Mat3::from_rows([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    }
    fn rz(a: f64) -> Mat3<f64> {
        let (s, c) = (a.sin(), a.cos());
        Mat3::from_rows([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    }
    fn max_diff(a: &Mat3<f64>, b: &Mat3<f64>) -> f64 {
        let mut d: f64 = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                d = d.max((a.m[i][j] - b.m[i][j]).abs());
            }
        }
        d
    }

    #[test]
    fn euler_matches_matrix_product_and_inverts() {
        let (r, p, y) = (0.3, -0.4, 2.5);
        let expected = ned_to_enu::<f64>() * rz(y) * ry(p) * rx(r);
        let q = Quat::from_euler(r, p, y);
        assert!(max_diff(&q.to_dcm(), &expected) < 1e-15);
        let (r2, p2, y2) = q.to_euler();
        assert!((r2 - r).abs() < 1e-14 && (p2 - p).abs() < 1e-14 && (y2 - y).abs() < 1e-14);
    }

    #[test]
    fn level_north_heading_maps_forward_to_north() {
        // Yaw 0, level: body x (forward) → north, body y (right) → east, body z (down) → -up.
        let c = Quat::from_euler(0.0, 0.0, 0.0).to_dcm();
        assert!(max_diff(&c, &ned_to_enu()) < 1e-15);
        // Yaw 90°: forward → east.
        let q = Quat::from_euler(0.0, 0.0, core::f64::consts::FRAC_PI_2);
        let f = q.rotate(Vec3::new(1.0, 0.0, 0.0));
        assert!((f - Vec3::new(1.0, 0.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn rotation_vector_exp_log_round_trip_and_rodrigues() {
        for r in [
            Vec3::new(0.3, -1.2, 0.7),
            Vec3::new(1e-5, 2e-5, -3e-6),
            Vec3::new(0.0, 0.0, 3.0),
        ] {
            let q = Quat::from_rotation_vector(r);
            assert!((q.norm() - 1.0).abs() < 1e-15);
            assert!((q.to_rotation_vector() - r).norm() < 1e-14);
            // Rodrigues' formula as an independent oracle.
            let a = r.norm();
            let k = Mat3::skew(r.scale(1.0 / a));
            let rod = Mat3::identity()
                .add(&k.scale(a.sin()))
                .add(&(k * k).scale(1.0 - a.cos()));
            assert!(max_diff(&q.to_dcm(), &rod) < 1e-14);
        }
    }

    #[test]
    fn product_matches_dcm_product_and_rotate() {
        let a = Quat::from_euler(0.1, 0.2, 0.3);
        let b = Quat::from_rotation_vector(Vec3::new(-0.5, 0.4, 1.1));
        let ab = a * b;
        assert!(max_diff(&ab.to_dcm(), &(a.to_dcm() * b.to_dcm())) < 1e-15);
        let v = Vec3::new(1.0, -2.0, 3.0);
        assert!((ab.rotate(v) - ab.to_dcm() * v).norm() < 1e-14);
    }

    #[test]
    fn dcm_round_trip_all_pivots() {
        // Angles near π about each axis force each Shepperd branch.
        for r in [
            Vec3::new(0.2, 0.1, -0.3),
            Vec3::new(3.0, 0.1, 0.0),
            Vec3::new(0.1, 3.0, 0.0),
            Vec3::new(0.0, 0.1, 3.0),
        ] {
            let q = Quat::from_rotation_vector(r).normalized().unwrap();
            let back = Quat::from_dcm(&q.to_dcm()).unwrap();
            assert!((back.w - q.w).abs() < 1e-14);
            assert!((back.vector() - q.vector()).norm() < 1e-14);
        }
        assert!(Quat::from_dcm(&Mat3::from_rows([[f64::NAN; 3]; 3])).is_none());
        assert!(Quat::<f64>::new(0.0, 0.0, 0.0, 0.0).normalized().is_none());
    }
}
