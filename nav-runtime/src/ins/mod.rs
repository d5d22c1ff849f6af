//! Strapdown inertial navigation: integrates IMU increments into a nominal position, velocity and
//! attitude in the local-level ENU frame, compensates the sensors with the filter's estimates and
//! applies the filter's closed-loop corrections. [`align`] finds the initial attitude of a
//! stationary IMU (levelling and gyrocompassing) for [`InsInit`].
//!
//! # Conventions (fixed project-wide)
//! - Navigation frame `n`: local-level, wander-free ENU (x east, y north, z up) at the current
//!   geodetic latitude φ, longitude λ (rad) and ellipsoidal height h (m).
//! - Body frame `b`: FRD (x forward, y right, z down).
//! - Attitude: the body→ENU rotation `C_bn` (kept as a unit quaternion). Euler angles roll γ,
//!   pitch θ, yaw ψ (heading from north, clockwise) with `C_bn = T·Rz(ψ)·Ry(θ)·Rx(γ)` and
//!   `T = [[0,1,0],[1,0,0],[0,0,-1]]` (NED→ENU); see [`crate::quat`].
//! - Velocity `v_enu = (v_e, v_n, v_u)` in m/s, relative to the Earth.
//! - Only the horizontal channels are integrated. Height and vertical speed come from an external
//!   source (barometric altimeter in the source document) through [`Ins::set_vertical`] or
//!   [`Ins::step_with_vertical`]; [`Ins::step`] holds their last external values.
//!
//! # Algorithm (one step from t_{k-1} to t_k, Savage's two-speed structure at one speed)
//! With compensated increments Δθ_k, Δv_k and the previous step's Δθ_{k-1}, Δv_{k-1}:
//! - Coning (two-sample, Savage / Ignagni, using the previous increment):
//!   `φ_b = Δθ_k + (1/12) Δθ_{k-1} × Δθ_k`, the rotation vector of `b(k)` relative to `b(k-1)`.
//! - Rotation + sculling (two-sample, same family):
//!   `Δv_b = Δv_k + ½ Δθ_k × Δv_k + (1/12)(Δθ_{k-1} × Δv_k + Δv_{k-1} × Δθ_k)`, the specific-force
//!   velocity change resolved in `b(k-1)`.
//! - Velocity: `v_k = v_{k-1} + (I − ½[ζ×]) C_bn(k-1) Δv_b + (g − (2ω_ie + ω_en) × v) Δt` with
//!   `ζ = (ω_ie + ω_en) Δt` and the nav-frame terms evaluated at the step's midpoint (a
//!   predictor-corrector pass: first at t_{k-1}, then at the predicted midpoint). `g` is WGS-84
//!   normal gravity at (φ, h), pointing down.
//! - Position: trapezoidal rule on the velocity with radii of curvature at the mid latitude.
//!   Latitude, longitude and time are accumulated with compensated (two-sum) summation, so that an
//!   `f32` INS does not lose the ~1e-8 rad per-step increments in the rounding of φ ≈ 1 rad.
//! - Attitude: `q_bn(k) = exp(−ζ) ⊗ q_bn(k-1) ⊗ exp(φ_b)` with exact quaternion exponentials.
//!
//! The first step after [`Ins::new`] or [`Ins::clear_increment_history`] has no previous
//! increment and skips the two-sample terms (exact for constant rates).
//!
//! # Sensor compensation
//! Raw sensor model, per axis: `raw = (1 + s)·true + b·Δt` (increments). The INS inverts it
//! exactly: `Δθ_c = (Δθ_raw − b_g Δt) / (1 + s_g)`, `Δv_c = (Δv_raw − b_a Δt) / (1 + s_a)`
//! (component-wise), see [`SensorCompensation`].
//!
//! # Closed-loop correction ([`Ins::apply_correction`])
//! All [`Correction`] fields are the filter's estimates of **INS errors, computed − true**.
//!
//! | field | meaning | applied as |
//! |---|---|---|
//! | `position_east`, `position_north` (m) | δr = r_ins − r_true | φ −= δr_n/(R_M+h), λ −= δr_e/((R_N+h) cos φ) |
//! | `velocity_east`, `velocity_north` (m/s) | δv = v_ins − v_true | v_e −= δv_e, v_n −= δv_n |
//! | `attitude` φ (rad, ENU) | `C_true = (I + [φ×]) C_ins` | `q ← exp(φ) ⊗ q` (exact rotation) |
//! | `gyro_bias` ΔΩ (rad/s), `gyro_scale` ΔKΩ | compensated rate `ω_c = (1 + ΔKΩ) ω + ΔΩ` | `b_g ← b_g + (1+s_g) ΔΩ`, `s_g ← s_g + ΔKΩ + s_g ΔKΩ` |
//! | `accel_bias` Δn (m/s²), `accel_scale` ΔKn | compensated force `f_c = (1 + ΔKn) f + Δn` | `b_a ← b_a + (1+s_a) Δn`, `s_a ← s_a + ΔKn + s_a ΔKn` |
//!
//! The sensor rows are the exact composition of the filter's error model
//! `δω = ΔΩ + diag(ω)·ΔKΩ` (and likewise for the accelerometers) with the current compensation,
//! so a perfect estimate removes the error exactly, not only to first order.
//!
//! **After a successful `apply_correction` the caller must reset the corresponding error-state
//! estimates in the filter to zero** (x̂ ← 0 for every field that was applied; the covariance is
//! left as it is, which is exact to first order). On `Err` nothing was applied, so the
//! filter must keep its estimates.
//!
//! # Errors are values
//! Every fallible method validates its inputs first and computes the new state into a local copy;
//! on `Err` the INS state is bit-for-bit unchanged.

use crate::geodesy::{
    earth_rate_enu, meridian_radius, normal_gravity, prime_vertical_radius, transport_rate_enu,
};
use crate::math::{Mat3, Real, Vec3};
use crate::quat::{euler_from_dcm, Quat};

pub mod align;
#[cfg(test)]
mod truth;

pub use align::{
    Alignment, AlignmentConfig, AlignmentSensorErrors, AlignmentSite, StaticAlignment,
};

/// Longest accepted IMU interval (s). The two-sample coning/sculling algorithms assume small
/// increments at a steady IMU rate; 0.1 s (10 Hz) is a generous lower bound on IMU rates.
pub const MAX_DT: f64 = 0.1;
/// Largest accepted rotation increment |Δθ| per step (rad). Beyond it the coning series is
/// meaningless and the input is almost certainly corrupt.
pub const MAX_ANGLE_INCREMENT: f64 = 0.5;
/// Largest accepted specific force |Δv|/Δt (m/s², about 100 g).
pub const MAX_SPECIFIC_FORCE: f64 = 1000.0;
/// Largest accepted |latitude| (rad, 89.9°): the wander-free ENU frame is singular at the poles.
pub const MAX_ABS_LATITUDE: f64 = 89.9 * core::f64::consts::PI / 180.0;
/// Smallest accepted sensor gain `1 + s` of the compensation (a scale-factor error of −90 %).
pub const MIN_SENSOR_GAIN: f64 = 0.1;
/// Largest accepted sensor gain `1 + s` of the compensation (a scale-factor error of +900 %).
pub const MAX_SENSOR_GAIN: f64 = 10.0;

/// Why an INS operation was refused. The INS state is unchanged whenever one is returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InsError {
    /// An input was NaN or infinite.
    NonFinite,
    /// The IMU interval Δt was zero or negative.
    NonPositiveDt,
    /// The IMU interval exceeded [`MAX_DT`].
    DtTooLarge,
    /// |Δθ| exceeded [`MAX_ANGLE_INCREMENT`].
    AngleIncrementTooLarge,
    /// |Δv|/Δt exceeded [`MAX_SPECIFIC_FORCE`].
    SpecificForceTooLarge,
    /// A latitude (given, or produced by a step or correction) beyond [`MAX_ABS_LATITUDE`].
    LatitudeOutOfRange,
    /// A sensor gain `1 + s` outside `[MIN_SENSOR_GAIN, MAX_SENSOR_GAIN]`.
    ScaleFactorOutOfRange,
    /// The attitude quaternion was zero or not finite.
    InvalidAttitude,
    /// The computation produced a non-finite state (not committed).
    NonFiniteResult,
}

impl core::fmt::Display for InsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let msg = match self {
            Self::NonFinite => "INS input is NaN or infinite",
            Self::NonPositiveDt => "IMU interval dt must be positive",
            Self::DtTooLarge => "IMU interval dt exceeds MAX_DT (0.1 s)",
            Self::AngleIncrementTooLarge => "delta-angle exceeds MAX_ANGLE_INCREMENT (0.5 rad)",
            Self::SpecificForceTooLarge => "specific force exceeds MAX_SPECIFIC_FORCE (1000 m/s^2)",
            Self::LatitudeOutOfRange => "latitude beyond +-89.9 degrees",
            Self::ScaleFactorOutOfRange => "sensor gain 1 + scale factor outside [0.1, 10]",
            Self::InvalidAttitude => "attitude quaternion is zero or not finite",
            Self::NonFiniteResult => "INS update produced a non-finite state",
        };
        f.write_str(msg)
    }
}

impl core::error::Error for InsError {}

/// One IMU output sample: integrated angular rate and specific force over `dt`, body frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuIncrement<T> {
    /// Delta-angle ∫ω_ib dt (rad), body FRD.
    pub dtheta: Vec3<T>,
    /// Delta-velocity ∫f dt (m/s), body FRD.
    pub dv: Vec3<T>,
    /// Interval length (s), in `(0, MAX_DT]`.
    pub dt: T,
}

impl<T: Real> ImuIncrement<T> {
    /// Check finiteness and the documented limits.
    pub fn validate(&self) -> Result<(), InsError> {
        if !(self.dtheta.is_finite() && self.dv.is_finite() && self.dt.is_finite()) {
            return Err(InsError::NonFinite);
        }
        if self.dt <= T::ZERO {
            return Err(InsError::NonPositiveDt);
        }
        if self.dt > T::from_f64(MAX_DT) {
            return Err(InsError::DtTooLarge);
        }
        if self.dtheta.norm() > T::from_f64(MAX_ANGLE_INCREMENT) {
            return Err(InsError::AngleIncrementTooLarge);
        }
        if self.dv.norm() > T::from_f64(MAX_SPECIFIC_FORCE) * self.dt {
            return Err(InsError::SpecificForceTooLarge);
        }
        Ok(())
    }
}

/// The INS's current estimates of the inertial sensors' errors, used to compensate raw
/// increments. Biases are rates (rad/s, m/s²); scale factors are dimensionless (`0.001` = 1000 ppm).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensorCompensation<T> {
    /// Gyro bias b_g (rad/s), body axes.
    pub gyro_bias: Vec3<T>,
    /// Gyro scale-factor error s_g, body axes.
    pub gyro_scale: Vec3<T>,
    /// Accelerometer bias b_a (m/s²), body axes.
    pub accel_bias: Vec3<T>,
    /// Accelerometer scale-factor error s_a, body axes.
    pub accel_scale: Vec3<T>,
}

fn gain_in_range<T: Real>(s: Vec3<T>) -> bool {
    let (lo, hi) = (T::from_f64(MIN_SENSOR_GAIN), T::from_f64(MAX_SENSOR_GAIN));
    s.to_array().iter().all(|&c| {
        let g = T::ONE + c;
        g >= lo && g <= hi
    })
}

/// Component-wise `(raw − bias·dt) / (1 + scale)`.
fn compensate_axis<T: Real>(raw: Vec3<T>, bias: Vec3<T>, scale: Vec3<T>, dt: T) -> Vec3<T> {
    Vec3::new(
        (raw.x - bias.x * dt) / (T::ONE + scale.x),
        (raw.y - bias.y * dt) / (T::ONE + scale.y),
        (raw.z - bias.z * dt) / (T::ONE + scale.z),
    )
}

impl<T: Real> SensorCompensation<T> {
    /// Check finiteness and that every gain `1 + s` lies in `[MIN_SENSOR_GAIN, MAX_SENSOR_GAIN]`.
    pub fn validate(&self) -> Result<(), InsError> {
        let all = [
            self.gyro_bias,
            self.gyro_scale,
            self.accel_bias,
            self.accel_scale,
        ];
        if !all.iter().all(|v| v.is_finite()) {
            return Err(InsError::NonFinite);
        }
        if !(gain_in_range(self.gyro_scale) && gain_in_range(self.accel_scale)) {
            return Err(InsError::ScaleFactorOutOfRange);
        }
        Ok(())
    }

    /// Compensate a raw increment: `(raw − b Δt) / (1 + s)` per axis, for both sensors.
    pub fn compensate(&self, raw: &ImuIncrement<T>) -> ImuIncrement<T> {
        ImuIncrement {
            dtheta: compensate_axis(raw.dtheta, self.gyro_bias, self.gyro_scale, raw.dt),
            dv: compensate_axis(raw.dv, self.accel_bias, self.accel_scale, raw.dt),
            dt: raw.dt,
        }
    }

    /// Fold the filter's estimated errors of the *compensated* outputs (`c = (1+Δs)·true + Δb`)
    /// into this compensation (exact composition, see the module table).
    fn absorb(
        &self,
        gyro_bias: Vec3<T>,
        gyro_scale: Vec3<T>,
        accel_bias: Vec3<T>,
        accel_scale: Vec3<T>,
    ) -> Self {
        fn bias<T: Real>(b: Vec3<T>, s: Vec3<T>, db: Vec3<T>) -> Vec3<T> {
            Vec3::new(
                b.x + (T::ONE + s.x) * db.x,
                b.y + (T::ONE + s.y) * db.y,
                b.z + (T::ONE + s.z) * db.z,
            )
        }
        fn scale<T: Real>(s: Vec3<T>, ds: Vec3<T>) -> Vec3<T> {
            // (1+s)(1+d) − 1 expanded, so small scale factors keep full precision in f32.
            let c = |s: T, d: T| s + d + s * d;
            Vec3::new(c(s.x, ds.x), c(s.y, ds.y), c(s.z, ds.z))
        }
        Self {
            gyro_bias: bias(self.gyro_bias, self.gyro_scale, gyro_bias),
            gyro_scale: scale(self.gyro_scale, gyro_scale),
            accel_bias: bias(self.accel_bias, self.accel_scale, accel_bias),
            accel_scale: scale(self.accel_scale, accel_scale),
        }
    }
}

/// The filter's estimated INS errors (computed − true) to feed back; see the module table for
/// signs. Fields left at zero change nothing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Correction<T> {
    /// East position error (m).
    pub position_east: T,
    /// North position error (m).
    pub position_north: T,
    /// East velocity error (m/s).
    pub velocity_east: T,
    /// North velocity error (m/s).
    pub velocity_north: T,
    /// Attitude error φ (rad, ENU), `C_true = (I + [φ×]) C_ins`.
    pub attitude: Vec3<T>,
    /// Gyro bias error ΔΩ of the compensated rate (rad/s), body axes.
    pub gyro_bias: Vec3<T>,
    /// Gyro scale-factor error ΔKΩ of the compensated rate, body axes.
    pub gyro_scale: Vec3<T>,
    /// Accelerometer bias error Δn of the compensated force (m/s²), body axes.
    pub accel_bias: Vec3<T>,
    /// Accelerometer scale-factor error ΔKn of the compensated force, body axes.
    pub accel_scale: Vec3<T>,
}

impl<T: Real> Correction<T> {
    fn is_finite(&self) -> bool {
        self.position_east.is_finite()
            && self.position_north.is_finite()
            && self.velocity_east.is_finite()
            && self.velocity_north.is_finite()
            && self.attitude.is_finite()
            && self.gyro_bias.is_finite()
            && self.gyro_scale.is_finite()
            && self.accel_bias.is_finite()
            && self.accel_scale.is_finite()
    }
}

/// Initial state of an INS (after alignment).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InsInit<T> {
    /// Time of the state (s).
    pub time: T,
    /// Geodetic latitude (rad).
    pub latitude: T,
    /// Longitude (rad).
    pub longitude: T,
    /// Ellipsoidal height (m).
    pub height: T,
    /// Ground velocity (m/s), ENU.
    pub velocity_enu: Vec3<T>,
    /// Attitude body→ENU (normalised on construction).
    pub attitude: Quat<T>,
    /// Initial sensor compensation.
    pub compensation: SensorCompensation<T>,
}

/// The nominal navigation solution at the INS's current time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavSolution<T> {
    /// Time (s).
    pub time: T,
    /// Geodetic latitude (rad).
    pub latitude: T,
    /// Longitude (rad), in `(-π, π]`.
    pub longitude: T,
    /// Ellipsoidal height (m), from the external vertical source.
    pub height: T,
    /// Ground velocity (m/s), ENU; `z` is the external vertical speed.
    pub velocity_enu: Vec3<T>,
    /// Attitude body→ENU as a unit quaternion.
    pub attitude: Quat<T>,
    /// Attitude body→ENU as a DCM.
    pub c_bn: Mat3<T>,
    /// Roll γ (rad), `(-π, π]`.
    pub roll: T,
    /// Pitch θ (rad), `[-π/2, π/2]`.
    pub pitch: T,
    /// Yaw / heading ψ (rad), clockwise from north, `[0, 2π)`.
    pub yaw: T,
    /// Compensated specific force (m/s²), body, averaged over the last step (zero before any).
    pub specific_force_body: Vec3<T>,
    /// The same specific force resolved in ENU with the current attitude.
    pub specific_force_enu: Vec3<T>,
    /// Compensated angular rate ω_ib (rad/s), body, averaged over the last step (zero before any).
    pub angular_rate_body: Vec3<T>,
}

/// A value accumulated with compensated summation: `hi + lo` carries about twice the precision
/// of `T`, so tiny per-step increments are not rounded away.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Accumulator<T> {
    hi: T,
    lo: T,
}

impl<T: Real> Accumulator<T> {
    fn new(v: T) -> Self {
        Self { hi: v, lo: T::ZERO }
    }
    fn value(self) -> T {
        self.hi + self.lo
    }
    fn add(self, d: T) -> Self {
        // Knuth's two-sum: s + e == hi + d exactly.
        let s = self.hi + d;
        let bb = s - self.hi;
        let e = (self.hi - (s - bb)) + (d - bb);
        let lo = self.lo + e;
        // Renormalise so |lo| stays below half an ulp of hi.
        let hi = s + lo;
        Self {
            hi,
            lo: lo - (hi - s),
        }
    }
    /// Bring a longitude that stepped at most one turn out of `(-π, π]` back, keeping `lo`.
    fn wrapped_longitude(self) -> Self {
        let pi = T::from_f64(core::f64::consts::PI);
        let v = self.value();
        if v > pi {
            self.add(T::from_f64(-2.0 * core::f64::consts::PI))
        } else if v <= -pi {
            self.add(T::from_f64(2.0 * core::f64::consts::PI))
        } else {
            self
        }
    }
}

/// A strapdown INS in the local-level ENU frame (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Ins<T> {
    time: Accumulator<T>,
    latitude: Accumulator<T>,
    longitude: Accumulator<T>,
    height: T,
    velocity: Vec3<T>,
    attitude: Quat<T>,
    compensation: SensorCompensation<T>,
    /// Previous *raw* increment: re-compensated with the current estimates at each step so that
    /// a correction between steps also applies to the two-sample terms.
    previous_raw: Option<ImuIncrement<T>>,
    rate_body: Vec3<T>,
    specific_force_body: Vec3<T>,
}

/// The latitude and longitude (rad) of horizontal position errors `east`, `north` (m) at
/// `latitude`, `height`: the closed loop subtracts them from the nominal
/// ([`Ins::apply_correction`]), and so does a prediction at the current estimate.
pub fn position_error_angles<T: Real>(latitude: T, height: T, east: T, north: T) -> (T, T) {
    (
        north / (meridian_radius(latitude) + height),
        east / ((prime_vertical_radius(latitude) + height) * latitude.cos()),
    )
}

fn check_latitude<T: Real>(lat: T) -> Result<(), InsError> {
    if lat.abs() > T::from_f64(MAX_ABS_LATITUDE) {
        Err(InsError::LatitudeOutOfRange)
    } else {
        Ok(())
    }
}

/// Nav-frame rates and gravity at one point: (ω_ie, ω_en, g vector).
fn nav_terms<T: Real>(lat: T, h: T, v: Vec3<T>) -> (Vec3<T>, Vec3<T>, Vec3<T>) {
    let w_ie = earth_rate_enu(lat);
    let w_en = transport_rate_enu(v.x, v.y, lat, h);
    let g = Vec3::new(T::ZERO, T::ZERO, -normal_gravity(lat, h));
    (w_ie, w_en, g)
}

/// The body rotation vector of one step with the two-sample coning correction
/// `Δθ_k + (1/12) Δθ_{k-1} × Δθ_k` (Savage 1998, eq. 7.1.1.1-11 family; Ignagni 1990).
pub(crate) fn coning_rotation_vector<T: Real>(previous: Vec3<T>, current: Vec3<T>) -> Vec3<T> {
    current + previous.cross(current).scale(T::from_f64(1.0 / 12.0))
}

/// The specific-force velocity change resolved in the body frame at the start of the step:
/// `Δv_k + ½ Δθ_k × Δv_k + (1/12)(Δθ_{k-1} × Δv_k + Δv_{k-1} × Δθ_k)` (rotation compensation plus
/// two-sample sculling).
pub(crate) fn sculling_velocity_change<T: Real>(
    previous: &ImuIncrement<T>,
    current: &ImuIncrement<T>,
) -> Vec3<T> {
    let rotation = current.dtheta.cross(current.dv).scale(T::from_f64(0.5));
    let sculling = (previous.dtheta.cross(current.dv) + previous.dv.cross(current.dtheta))
        .scale(T::from_f64(1.0 / 12.0));
    current.dv + rotation + sculling
}

impl<T: Real> Ins<T> {
    /// Start an INS from an aligned state. Errors: non-finite values, latitude out of range,
    /// a zero attitude quaternion, or an invalid compensation.
    pub fn new(init: &InsInit<T>) -> Result<Self, InsError> {
        if !(init.time.is_finite()
            && init.latitude.is_finite()
            && init.longitude.is_finite()
            && init.height.is_finite()
            && init.velocity_enu.is_finite()
            && init.attitude.is_finite())
        {
            return Err(InsError::NonFinite);
        }
        check_latitude(init.latitude)?;
        init.compensation.validate()?;
        let attitude = init
            .attitude
            .normalized()
            .ok_or(InsError::InvalidAttitude)?;
        Ok(Self {
            time: Accumulator::new(init.time),
            latitude: Accumulator::new(init.latitude),
            longitude: Accumulator::new(wrap_longitude(init.longitude)),
            height: init.height,
            velocity: init.velocity_enu,
            attitude,
            compensation: init.compensation,
            previous_raw: None,
            rate_body: Vec3::zero(),
            specific_force_body: Vec3::zero(),
        })
    }

    /// Overwrite height (m) and vertical speed (m/s) from the external vertical source.
    pub fn set_vertical(&mut self, height: T, vertical_speed: T) -> Result<(), InsError> {
        if !(height.is_finite() && vertical_speed.is_finite()) {
            return Err(InsError::NonFinite);
        }
        self.height = height;
        self.velocity.z = vertical_speed;
        Ok(())
    }

    /// The sensor compensation in use.
    pub fn compensation(&self) -> &SensorCompensation<T> {
        &self.compensation
    }

    /// Replace the sensor compensation (e.g. from a calibration). Errors leave it unchanged.
    pub fn set_compensation(
        &mut self,
        compensation: SensorCompensation<T>,
    ) -> Result<(), InsError> {
        compensation.validate()?;
        self.compensation = compensation;
        Ok(())
    }

    /// Forget the previous increment, so the next step skips the two-sample terms. Call after an
    /// IMU data gap, when the previous sample no longer borders the next one.
    pub fn clear_increment_history(&mut self) {
        self.previous_raw = None;
    }

    /// Advance by one IMU increment, holding height and vertical speed at their last values.
    pub fn step(&mut self, raw: &ImuIncrement<T>) -> Result<(), InsError> {
        let (h, vu) = (self.height, self.velocity.z);
        self.step_with_vertical(raw, h, vu)
    }

    /// Advance by one IMU increment; `height` (m) and `vertical_speed` (m/s) are the external
    /// vertical source's values at the *end* of the step (the midpoint uses their average).
    pub fn step_with_vertical(
        &mut self,
        raw: &ImuIncrement<T>,
        height: T,
        vertical_speed: T,
    ) -> Result<(), InsError> {
        raw.validate()?;
        if !(height.is_finite() && vertical_speed.is_finite()) {
            return Err(InsError::NonFinite);
        }
        let next = self.propagate(raw, height, vertical_speed)?;
        *self = next;
        Ok(())
    }

    /// Compute the state after one step without touching `self`.
    fn propagate(&self, raw: &ImuIncrement<T>, h_end: T, vu_end: T) -> Result<Self, InsError> {
        let half = T::from_f64(0.5);
        let inc = self.compensation.compensate(raw);
        let prev = match &self.previous_raw {
            Some(p) => self.compensation.compensate(p),
            // No history: zero previous increments remove the two-sample terms.
            None => ImuIncrement {
                dtheta: Vec3::zero(),
                dv: Vec3::zero(),
                dt: inc.dt,
            },
        };
        let dt = inc.dt;
        let phi_body = coning_rotation_vector(prev.dtheta, inc.dtheta);
        let dv_body = sculling_velocity_change(&prev, &inc);
        let dv_nav_start = self.attitude.rotate(dv_body); // resolved in n(k-1)

        let lat0 = self.latitude.value();
        let h0 = self.height;
        let v0 = self.velocity;
        let h_mid = (h0 + h_end) * half;

        // Velocity update at given nav-frame terms; the vertical is replaced by the external one.
        let velocity_update = |lat: T, h: T, v_mid: Vec3<T>| -> (Vec3<T>, Vec3<T>) {
            let (w_ie, w_en, g) = nav_terms(lat, h, v_mid);
            let zeta = (w_ie + w_en).scale(dt);
            let sf = dv_nav_start - zeta.cross(dv_nav_start).scale(half);
            let coriolis = (w_ie.scale(T::from_f64(2.0)) + w_en).cross(v_mid);
            let mut v = v0 + sf + (g - coriolis).scale(dt);
            v.z = vu_end;
            (v, zeta)
        };
        let lat_step = |v_avg_north: T, lat: T, h: T| v_avg_north * dt / (meridian_radius(lat) + h);

        // Predictor at t_{k-1}, corrector at the predicted midpoint.
        let (v_pred, _) = velocity_update(lat0, h0, v0);
        let v_mid = (v0 + v_pred).scale(half);
        let lat_mid = lat0 + lat_step(v_mid.y, lat0, h_mid) * half;
        let (v1, zeta) = velocity_update(lat_mid, h_mid, v_mid);

        // Position: trapezoidal velocity, radii at the mid latitude.
        let v_avg = (v0 + v1).scale(half);
        let dlat = lat_step(v_avg.y, lat_mid, h_mid);
        let lat_mid = lat0 + dlat * half;
        let dlat = lat_step(v_avg.y, lat_mid, h_mid);
        let dlon = v_avg.x * dt / ((prime_vertical_radius(lat_mid) + h_mid) * lat_mid.cos());
        let latitude = self.latitude.add(dlat);
        check_latitude(latitude.value())?;
        let longitude = self.longitude.add(dlon).wrapped_longitude();

        // Attitude: nav-frame rotation on the left, body rotation on the right.
        let attitude = (Quat::from_rotation_vector(-zeta)
            * self.attitude
            * Quat::from_rotation_vector(phi_body))
        .normalized()
        .ok_or(InsError::NonFiniteResult)?;

        let next = Self {
            time: self.time.add(dt),
            latitude,
            longitude,
            height: h_end,
            velocity: v1,
            attitude,
            compensation: self.compensation,
            previous_raw: Some(*raw),
            rate_body: inc.dtheta.scale(T::ONE / dt),
            specific_force_body: inc.dv.scale(T::ONE / dt),
        };
        if next.is_finite() {
            Ok(next)
        } else {
            Err(InsError::NonFiniteResult)
        }
    }

    fn is_finite(&self) -> bool {
        self.time.value().is_finite()
            && self.latitude.value().is_finite()
            && self.longitude.value().is_finite()
            && self.height.is_finite()
            && self.velocity.is_finite()
            && self.attitude.is_finite()
            && self.rate_body.is_finite()
            && self.specific_force_body.is_finite()
    }

    /// Apply the filter's estimated INS errors (signs in the module table). On `Ok` the caller
    /// resets those error states to zero; on `Err` (non-finite fields, a latitude leaving the
    /// valid range, a sensor gain leaving its range) nothing changes.
    pub fn apply_correction(&mut self, correction: &Correction<T>) -> Result<(), InsError> {
        if !correction.is_finite() {
            return Err(InsError::NonFinite);
        }
        let (dlat, dlon) = position_error_angles(
            self.latitude.value(),
            self.height,
            correction.position_east,
            correction.position_north,
        );
        let latitude = self.latitude.add(-dlat);
        check_latitude(latitude.value())?;
        let longitude = self.longitude.add(-dlon).wrapped_longitude();
        let compensation = self.compensation.absorb(
            correction.gyro_bias,
            correction.gyro_scale,
            correction.accel_bias,
            correction.accel_scale,
        );
        compensation.validate()?;
        let attitude = (Quat::from_rotation_vector(correction.attitude) * self.attitude)
            .normalized()
            .ok_or(InsError::NonFiniteResult)?;
        let mut velocity = self.velocity;
        velocity.x -= correction.velocity_east;
        velocity.y -= correction.velocity_north;

        let next = Self {
            latitude,
            longitude,
            velocity,
            attitude,
            compensation,
            ..self.clone()
        };
        if !next.is_finite() {
            return Err(InsError::NonFiniteResult);
        }
        *self = next;
        Ok(())
    }

    /// The attitude body→ENU.
    pub fn attitude(&self) -> Quat<T> {
        self.attitude
    }

    /// The current nominal solution.
    pub fn solution(&self) -> NavSolution<T> {
        let c_bn = self.attitude.to_dcm();
        let (roll, pitch, yaw) = euler_from_dcm(&c_bn);
        NavSolution {
            time: self.time.value(),
            latitude: self.latitude.value(),
            longitude: self.longitude.value(),
            height: self.height,
            velocity_enu: self.velocity,
            attitude: self.attitude,
            c_bn,
            roll,
            pitch,
            yaw,
            specific_force_body: self.specific_force_body,
            specific_force_enu: c_bn.mul_vec(self.specific_force_body),
            angular_rate_body: self.rate_body,
        }
    }
}

/// Wrap a longitude into `(-π, π]` (inputs are finite and at most a few turns away).
fn wrap_longitude<T: Real>(lon: T) -> T {
    let pi = T::from_f64(core::f64::consts::PI);
    let two_pi = T::from_f64(2.0 * core::f64::consts::PI);
    let mut l = lon;
    // Bounded loop: finite inputs only, and `new` refuses non-finite ones.
    for _ in 0..64 {
        if l > pi {
            l -= two_pi;
        } else if l <= -pi {
            l += two_pi;
        } else {
            break;
        }
    }
    l
}

#[cfg(test)]
mod tests;
