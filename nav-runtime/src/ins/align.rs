//! Coarse static alignment: the initial attitude of a stationary IMU from its averaged outputs,
//! with the attitude uncertainty its sensor errors imply.
//!
//! # Method (Titterton & Weston §10.2, Groves §5.6)
//! A body at rest on the Earth measures, in body axes, the specific force `f_b = C_bnᵀ (0, 0, g)`
//! (straight up, the reaction to gravity) and the angular rate `ω_b = C_bnᵀ Ω (0, cos L, sin L)`
//! (the Earth rate, whose horizontal part points north). Averaging the increments over a window
//! removes the sensor noise; then
//! - **leveling**: the mean specific force gives "up" in body axes, hence roll and pitch:
//!   `γ = atan2(−f_y, −f_z)`, `θ = atan2(f_x, √(f_y² + f_z²))` (FRD body);
//! - **gyrocompassing**: the mean rate, levelled with γ and θ, has the horizontal components
//!   `(Ω cos L cos ψ, −Ω cos L sin ψ)`, hence the heading `ψ = atan2(−ω_y^h, ω_x^h)`.
//!
//! The attitude itself is built without Euler angles (so it also works pitched by 90°), by the
//! TRIAD construction that is equivalent to the two steps above: `up_b = f̄/|f̄|`,
//! `east_b = ω̄ × up_b / |…|`, `north_b = up_b × east_b`, and the rows of `C_bn` are
//! `(east_b, north_b, up_b)`. [`level`] and [`gyrocompass_heading`] give the Euler-angle form.
//!
//! # Error budget (first order, ENU attitude error φ with `C_true = (I + [φ×]) C_aligned`)
//! With the accelerometer and gyro errors `b_a`, `b_g` resolved in ENU:
//! - tilt: `φ_E = −b_a,N / g`, `φ_N = b_a,E / g` (so `δθ = b/g` for a bias along the nose);
//! - heading (`δψ = φ_U`): `φ_U = −b_g,E / (Ω cos L) + (b_a,E / g) tan L` — the gyro error
//!   competes with the horizontal Earth rate, and the tilt about north leaks the vertical Earth
//!   rate into the horizontal plane.
//!
//! [`AlignmentSensorErrors`] turns per-axis bias sigmas and white-noise densities (averaged over
//! the window: `σ²/T`) into the 3x3 covariance of φ, including the tilt-heading correlation.
//! Gyrocompassing fails near the poles (`cos L → 0`) and with gyros whose bias rivals the Earth
//! rate (most MEMS): [`StaticAlignment::align`] reports that as an error, and
//! [`StaticAlignment::align_with_heading`] levels only, taking the heading from elsewhere.
//!
//! # Errors are values
//! A rejected increment leaves the accumulator unchanged; an alignment that fails a check
//! returns an [`AlignError`] and changes nothing.

// Negated comparisons are deliberate: a NaN must fail every range check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::{check_latitude, Accumulator, ImuIncrement, InsError, InsInit, SensorCompensation};
use crate::geodesy::{normal_gravity, WGS84_OMEGA_E};
use crate::math::{Mat3, Real, Vec3};
use crate::quat::{euler_from_dcm, Quat};

/// Why an alignment step was refused. Nothing changes when one is returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AlignError {
    /// The IMU increment failed [`ImuIncrement::validate`].
    Increment(InsError),
    /// A site value, sensor error or setting was NaN or infinite.
    NonFinite,
    /// A sensor error or setting was outside its valid range (negative sigma, zero duration...),
    /// or the compensation was invalid.
    BadSettings,
    /// The latitude exceeds the INS's limit ([`MAX_ABS_LATITUDE`](super::MAX_ABS_LATITUDE)).
    LatitudeOutOfRange,
    /// Fewer seconds of data than [`AlignmentConfig::min_duration_s`].
    TooShort,
    /// The data do not look like a body at rest (see [`StationarityCheck`]).
    NotStationary(StationarityCheck),
    /// The latitude exceeds [`AlignmentConfig::max_gyrocompass_latitude`]: the horizontal Earth
    /// rate is too small to find north.
    NearPole,
    /// The horizontal Earth-rate component is not measurable: the measured rate is parallel to
    /// the vertical, or the predicted heading sigma exceeds
    /// [`AlignmentConfig::max_heading_sigma`] (gyro bias comparable with `Ω cos L`).
    HeadingUnobservable,
    /// The computation produced a non-finite attitude (not returned).
    NonFiniteResult,
}

/// Which stationarity test an alignment window failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StationarityCheck {
    /// A per-axis standard deviation of the per-sample specific force exceeded
    /// [`AlignmentConfig::max_specific_force_std`] (vibration or manoeuvres).
    SpecificForceSpread,
    /// A per-axis standard deviation of the per-sample angular rate exceeded
    /// [`AlignmentConfig::max_angular_rate_std`].
    AngularRateSpread,
    /// `| |f̄| − g |` exceeded [`AlignmentConfig::max_gravity_mismatch`]: the body accelerates on
    /// average, or the accelerometers are badly off.
    GravityMismatch,
    /// `|ω̄|` exceeded the Earth rate by more than [`AlignmentConfig::max_rate_excess`]: the body
    /// turns.
    RotationRate,
}

impl core::fmt::Display for AlignError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Increment(e) => write!(f, "alignment increment rejected: {e}"),
            Self::NonFinite => f.write_str("alignment input is NaN or infinite"),
            Self::BadSettings => f.write_str("alignment sensor errors or settings out of range"),
            Self::LatitudeOutOfRange => f.write_str("latitude beyond +-89.9 degrees"),
            Self::TooShort => f.write_str("alignment window shorter than min_duration_s"),
            Self::NotStationary(c) => write!(f, "the IMU is not stationary ({c:?})"),
            Self::NearPole => f.write_str("too close to the pole for gyrocompassing"),
            Self::HeadingUnobservable => {
                f.write_str("the horizontal Earth rate is not measurable with these gyros")
            }
            Self::NonFiniteResult => f.write_str("alignment produced a non-finite attitude"),
        }
    }
}

impl core::error::Error for AlignError {}

/// Limits that decide whether a window is usable. [`Default`] suits a vehicle on the ground with
/// its motors off or idling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AlignmentConfig<T> {
    /// Shortest accepted window (s). Default 10 s.
    pub min_duration_s: T,
    /// Largest accepted per-axis standard deviation of one sample's specific force, m/s².
    /// Default 0.5 m/s².
    pub max_specific_force_std: T,
    /// Largest accepted per-axis standard deviation of one sample's angular rate, rad/s.
    /// Default 0.02 rad/s.
    pub max_angular_rate_std: T,
    /// Largest accepted `| |f̄| − g |`, m/s². Default 0.3 m/s².
    pub max_gravity_mismatch: T,
    /// Largest accepted `|ω̄| − Ω`, rad/s (gyro bias plus slow turning). Default 0.01 rad/s.
    pub max_rate_excess: T,
    /// Largest |latitude| at which gyrocompassing is attempted (rad). Default 85°.
    pub max_gyrocompass_latitude: T,
    /// Largest accepted predicted heading sigma (rad) of gyrocompassing. Default 0.2 rad.
    pub max_heading_sigma: T,
}

impl<T: Real> Default for AlignmentConfig<T> {
    fn default() -> Self {
        Self {
            min_duration_s: T::from_f64(10.0),
            max_specific_force_std: T::from_f64(0.5),
            max_angular_rate_std: T::from_f64(0.02),
            max_gravity_mismatch: T::from_f64(0.3),
            max_rate_excess: T::from_f64(0.01),
            max_gyrocompass_latitude: T::from_f64(85f64.to_radians()),
            max_heading_sigma: T::from_f64(0.2),
        }
    }
}

impl<T: Real> AlignmentConfig<T> {
    fn validate(&self) -> Result<(), AlignError> {
        let all = [
            self.min_duration_s,
            self.max_specific_force_std,
            self.max_angular_rate_std,
            self.max_gravity_mismatch,
            self.max_rate_excess,
            self.max_gyrocompass_latitude,
            self.max_heading_sigma,
        ];
        if !all.iter().all(|v| v.is_finite()) {
            return Err(AlignError::NonFinite);
        }
        if all.iter().all(|v| *v > T::ZERO) {
            Ok(())
        } else {
            Err(AlignError::BadSettings)
        }
    }
}

/// The residual sensor errors after compensation, per body axis (isotropic: the same sigma on
/// every axis), that set the alignment's accuracy.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AlignmentSensorErrors<T> {
    /// Accelerometer bias sigma, m/s².
    pub accel_bias_sigma: T,
    /// Gyro bias sigma, rad/s.
    pub gyro_bias_sigma: T,
    /// Accelerometer white noise (velocity random walk), m/s/√s.
    pub velocity_random_walk: T,
    /// Gyro white noise (angle random walk), rad/√s.
    pub angle_random_walk: T,
}

impl<T: Real> AlignmentSensorErrors<T> {
    fn validate(&self) -> Result<(), AlignError> {
        let all = [
            self.accel_bias_sigma,
            self.gyro_bias_sigma,
            self.velocity_random_walk,
            self.angle_random_walk,
        ];
        if !all.iter().all(|v| v.is_finite()) {
            return Err(AlignError::NonFinite);
        }
        if all.iter().all(|v| *v >= T::ZERO) {
            Ok(())
        } else {
            Err(AlignError::BadSettings)
        }
    }

    /// Effective per-axis sigmas of the *averaged* specific force and rate over `duration` s:
    /// bias and white noise averaged over the window (`q / T`), added in quadrature.
    fn effective_sigmas(&self, duration: T) -> (T, T) {
        let a2 = self.accel_bias_sigma * self.accel_bias_sigma
            + self.velocity_random_walk * self.velocity_random_walk / duration;
        let g2 = self.gyro_bias_sigma * self.gyro_bias_sigma
            + self.angle_random_walk * self.angle_random_walk / duration;
        (a2.sqrt(), g2.sqrt())
    }
}

/// Covariance (rad², ENU, rows/cols E, N, U) of the alignment's attitude error φ, to first order
/// (module docs): `σ_a`, `σ_g` are the per-axis sigmas of the averaged specific force and rate,
/// `g` the gravity magnitude, `latitude` in rad. `heading` selects whether the heading comes
/// from gyrocompassing (true) or from outside (false: the U row and column are zero and the
/// caller adds its own heading variance).
pub fn attitude_error_covariance<T: Real>(
    sigma_accel: T,
    sigma_gyro: T,
    gravity: T,
    latitude: T,
    heading: bool,
) -> Mat3<T> {
    let tilt2 = sigma_accel * sigma_accel / (gravity * gravity);
    let mut p = Mat3::diag(Vec3::new(tilt2, tilt2, T::ZERO));
    if heading {
        let tan_l = latitude.tan();
        let horizontal_rate = T::from_f64(WGS84_OMEGA_E) * latitude.cos();
        // φ_U = −b_gE/(Ω cos L) + φ_N tan L: φ_N and φ_U share the east accelerometer error.
        let from_gyro = sigma_gyro / horizontal_rate;
        p.m[1][2] = tilt2 * tan_l;
        p.m[2][1] = tilt2 * tan_l;
        p.m[2][2] = tilt2 * tan_l * tan_l + from_gyro * from_gyro;
    }
    p
}

/// Roll γ and pitch θ (rad) of a body at rest from its mean specific force `f` (body FRD, m/s²):
/// `γ = atan2(−f_y, −f_z)`, `θ = atan2(f_x, √(f_y² + f_z²))`. Roll is undefined at θ = ±90°.
pub fn level<T: Real>(f: Vec3<T>) -> (T, T) {
    let roll = (-f.y).atan2(-f.z);
    let pitch = f.x.atan2((f.y * f.y + f.z * f.z).sqrt());
    (roll, pitch)
}

/// Heading ψ (rad, clockwise from north, `[0, 2π)`) of a body at rest with roll `roll` and
/// pitch `pitch` from its mean angular rate `w` (body FRD, rad/s): the rate levelled into the
/// heading frame is `(Ω cos L cos ψ, −Ω cos L sin ψ, −Ω sin L)`.
pub fn gyrocompass_heading<T: Real>(w: Vec3<T>, roll: T, pitch: T) -> T {
    let (sr, cr) = (roll.sin(), roll.cos());
    let (sp, cp) = (pitch.sin(), pitch.cos());
    let level_x = cp * w.x + sp * (sr * w.y + cr * w.z);
    let level_y = cr * w.y - sr * w.z;
    let mut yaw = (-level_y).atan2(level_x);
    if yaw < T::ZERO {
        yaw += T::from_f64(2.0 * core::f64::consts::PI);
    }
    yaw
}

/// Where the IMU stands (from GNSS, a survey or the launch-site database).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AlignmentSite<T> {
    /// Geodetic latitude (rad).
    pub latitude: T,
    /// Longitude (rad).
    pub longitude: T,
    /// Ellipsoidal height (m).
    pub height: T,
}

/// The result of an alignment: an attitude ready for [`InsInit`] and its uncertainty.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Alignment<T> {
    /// Attitude body (FRD) → ENU.
    pub attitude: Quat<T>,
    /// Roll γ (rad), `(-π, π]`.
    pub roll: T,
    /// Pitch θ (rad), `[-π/2, π/2]`.
    pub pitch: T,
    /// Yaw ψ (rad), clockwise from north, `[0, 2π)`.
    pub yaw: T,
    /// Covariance of the attitude error φ (rad², ENU, `C_true = (I + [φ×]) C`), see
    /// [`attitude_error_covariance`]. With an external heading its U row/column is the given
    /// heading variance.
    pub attitude_covariance: Mat3<T>,
    /// Tilt sigma per horizontal axis (rad): `σ_a / g`.
    pub tilt_sigma: T,
    /// Heading sigma (rad): `√P_UU`.
    pub heading_sigma: T,
    /// Mean specific force used (body, m/s²).
    pub mean_specific_force: Vec3<T>,
    /// Mean angular rate used (body, rad/s).
    pub mean_angular_rate: Vec3<T>,
    /// Window length (s).
    pub duration: T,
    /// The site.
    pub site: AlignmentSite<T>,
    /// The compensation the increments were corrected with (carried into [`InsInit`]).
    pub compensation: SensorCompensation<T>,
}

impl<T: Real> Alignment<T> {
    /// The INS initial state at `time`: the site, zero velocity, the aligned attitude and the
    /// compensation used during alignment.
    pub fn ins_init(&self, time: T) -> InsInit<T> {
        InsInit {
            time,
            latitude: self.site.latitude,
            longitude: self.site.longitude,
            height: self.site.height,
            velocity_enu: Vec3::zero(),
            attitude: self.attitude,
            compensation: self.compensation,
        }
    }
}

/// Running means and spreads of one vector signal (Welford), plus its time integral.
#[derive(Clone, Copy, Debug, PartialEq)]
struct SignalStats<T> {
    /// ∫ signal dt per axis, compensated sums (the increments themselves).
    integral: [Accumulator<T>; 3],
    /// Welford mean and sum of squared deviations of the per-sample value (increment / dt).
    mean: Vec3<T>,
    m2: Vec3<T>,
}

impl<T: Real> SignalStats<T> {
    fn new() -> Self {
        Self {
            integral: [Accumulator::new(T::ZERO); 3],
            mean: Vec3::zero(),
            m2: Vec3::zero(),
        }
    }

    /// Add one increment `delta` over `dt`; `n` is the sample count including this one.
    fn add(&self, delta: Vec3<T>, dt: T, n: T) -> Self {
        let d = delta.to_array();
        let sample = delta.scale(T::ONE / dt);
        let dev = sample - self.mean;
        let mean = self.mean + dev.scale(T::ONE / n);
        let after = sample - mean;
        Self {
            integral: [
                self.integral[0].add(d[0]),
                self.integral[1].add(d[1]),
                self.integral[2].add(d[2]),
            ],
            mean,
            m2: self.m2 + Vec3::new(dev.x * after.x, dev.y * after.y, dev.z * after.z),
        }
    }

    fn time_average(&self, duration: T) -> Vec3<T> {
        let s = |i: usize| self.integral[i].value() / duration;
        Vec3::new(s(0), s(1), s(2))
    }

    /// Largest per-axis sample standard deviation (0 with fewer than two samples).
    fn max_std(&self, n: u32) -> T {
        if n < 2 {
            return T::ZERO;
        }
        let var = self.m2.scale(T::ONE / T::from_f64(f64::from(n - 1)));
        let mut worst = var.x;
        for v in [var.y, var.z] {
            if v > worst {
                worst = v;
            }
        }
        worst.sqrt()
    }
}

/// What a checked window provides: the mean specific force and rate (body), the gravity
/// magnitude at the site and the effective per-axis sigmas of the two means.
struct WindowMeans<T> {
    force: Vec3<T>,
    rate: Vec3<T>,
    gravity: T,
    sigma_accel: T,
    sigma_gyro: T,
}

/// Accumulates the increments of a stationary IMU and computes the alignment from them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StaticAlignment<T> {
    compensation: SensorCompensation<T>,
    force: SignalStats<T>,
    rate: SignalStats<T>,
    duration: Accumulator<T>,
    samples: u32,
}

impl<T: Real> StaticAlignment<T> {
    /// An empty accumulator whose raw increments are corrected with `compensation` (e.g. the
    /// factory calibration; `SensorCompensation::default()` for none).
    pub fn new(compensation: SensorCompensation<T>) -> Result<Self, AlignError> {
        compensation
            .validate()
            .map_err(|_| AlignError::BadSettings)?;
        Ok(Self {
            compensation,
            force: SignalStats::new(),
            rate: SignalStats::new(),
            duration: Accumulator::new(T::ZERO),
            samples: 0,
        })
    }

    /// Add one raw IMU increment. Errors (invalid increment) change nothing.
    pub fn add(&mut self, raw: &ImuIncrement<T>) -> Result<(), AlignError> {
        raw.validate().map_err(AlignError::Increment)?;
        let inc = self.compensation.compensate(raw);
        let samples = self.samples.saturating_add(1);
        let n = T::from_f64(f64::from(samples));
        *self = Self {
            force: self.force.add(inc.dv, inc.dt, n),
            rate: self.rate.add(inc.dtheta, inc.dt, n),
            duration: self.duration.add(inc.dt),
            samples,
            ..*self
        };
        Ok(())
    }

    /// Forget every increment (keep the compensation).
    pub fn reset(&mut self) {
        *self = Self {
            force: SignalStats::new(),
            rate: SignalStats::new(),
            duration: Accumulator::new(T::ZERO),
            samples: 0,
            ..*self
        };
    }

    /// Increments accumulated.
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// Seconds accumulated.
    pub fn duration(&self) -> T {
        self.duration.value()
    }

    /// Time-averaged compensated specific force (body, m/s²); zero before any increment.
    pub fn mean_specific_force(&self) -> Vec3<T> {
        self.average(&self.force)
    }

    /// Time-averaged compensated angular rate (body, rad/s); zero before any increment.
    pub fn mean_angular_rate(&self) -> Vec3<T> {
        self.average(&self.rate)
    }

    fn average(&self, stats: &SignalStats<T>) -> Vec3<T> {
        let d = self.duration();
        if d > T::ZERO {
            stats.time_average(d)
        } else {
            Vec3::zero()
        }
    }

    /// Checks shared by both alignments: inputs, window length, stationarity.
    fn checked_means(
        &self,
        site: &AlignmentSite<T>,
        sensors: &AlignmentSensorErrors<T>,
        config: &AlignmentConfig<T>,
    ) -> Result<WindowMeans<T>, AlignError> {
        if !(site.latitude.is_finite() && site.longitude.is_finite() && site.height.is_finite()) {
            return Err(AlignError::NonFinite);
        }
        check_latitude(site.latitude).map_err(|_| AlignError::LatitudeOutOfRange)?;
        sensors.validate()?;
        config.validate()?;
        let duration = self.duration();
        if !(duration >= config.min_duration_s) {
            return Err(AlignError::TooShort);
        }
        let not_stationary = |c| Err(AlignError::NotStationary(c));
        if self.force.max_std(self.samples) > config.max_specific_force_std {
            return not_stationary(StationarityCheck::SpecificForceSpread);
        }
        if self.rate.max_std(self.samples) > config.max_angular_rate_std {
            return not_stationary(StationarityCheck::AngularRateSpread);
        }
        let f = self.mean_specific_force();
        let w = self.mean_angular_rate();
        let g = normal_gravity(site.latitude, site.height);
        if !((f.norm() - g).abs() <= config.max_gravity_mismatch) {
            return not_stationary(StationarityCheck::GravityMismatch);
        }
        if !(w.norm() - T::from_f64(WGS84_OMEGA_E) <= config.max_rate_excess) {
            return not_stationary(StationarityCheck::RotationRate);
        }
        let (sigma_accel, sigma_gyro) = sensors.effective_sigmas(duration);
        Ok(WindowMeans {
            force: f,
            rate: w,
            gravity: g,
            sigma_accel,
            sigma_gyro,
        })
    }

    /// Level and gyrocompass: the full attitude from the window (module docs).
    ///
    /// Errors: bad site/sensors/settings, a window shorter than the minimum or not stationary,
    /// a latitude beyond [`AlignmentConfig::max_gyrocompass_latitude`] ([`AlignError::NearPole`]),
    /// or an unobservable heading ([`AlignError::HeadingUnobservable`]).
    pub fn align(
        &self,
        site: &AlignmentSite<T>,
        sensors: &AlignmentSensorErrors<T>,
        config: &AlignmentConfig<T>,
    ) -> Result<Alignment<T>, AlignError> {
        let WindowMeans {
            force: f,
            rate: w,
            gravity: g,
            sigma_accel: sigma_a,
            sigma_gyro: sigma_g,
        } = self.checked_means(site, sensors, config)?;
        if site.latitude.abs() > config.max_gyrocompass_latitude {
            return Err(AlignError::NearPole);
        }
        let covariance = attitude_error_covariance(sigma_a, sigma_g, g, site.latitude, true);
        let heading_sigma = covariance.m[2][2].sqrt();
        if !(heading_sigma <= config.max_heading_sigma) {
            return Err(AlignError::HeadingUnobservable);
        }
        let up = f.scale(T::ONE / f.norm());
        let east = w.cross(up);
        // The horizontal part of the measured rate must be a clear fraction of what the Earth
        // gives here, or its direction is rounding noise.
        let horizontal = T::from_f64(WGS84_OMEGA_E) * site.latitude.cos();
        if !(east.norm() > T::from_f64(1e-3) * horizontal) {
            return Err(AlignError::HeadingUnobservable);
        }
        let east = east.scale(T::ONE / east.norm());
        let north = up.cross(east);
        let c_bn = Mat3::from_rows([east.to_array(), north.to_array(), up.to_array()]);
        self.finish(c_bn, covariance, f, w, site)
    }

    /// Level only, with the heading `yaw` (rad, clockwise from north) and its sigma
    /// `yaw_sigma` (rad) from another source (magnetometer, GNSS baseline, a known pad
    /// orientation): for gyros too coarse for gyrocompassing, or near the poles.
    pub fn align_with_heading(
        &self,
        site: &AlignmentSite<T>,
        sensors: &AlignmentSensorErrors<T>,
        config: &AlignmentConfig<T>,
        yaw: T,
        yaw_sigma: T,
    ) -> Result<Alignment<T>, AlignError> {
        if !(yaw.is_finite() && yaw_sigma.is_finite()) {
            return Err(AlignError::NonFinite);
        }
        if yaw_sigma < T::ZERO {
            return Err(AlignError::BadSettings);
        }
        let WindowMeans {
            force: f,
            rate: w,
            gravity: g,
            sigma_accel: sigma_a,
            sigma_gyro: sigma_g,
        } = self.checked_means(site, sensors, config)?;
        let (roll, pitch) = level(f);
        let mut covariance = attitude_error_covariance(sigma_a, sigma_g, g, site.latitude, false);
        covariance.m[2][2] = yaw_sigma * yaw_sigma;
        let c_bn = Quat::from_euler(roll, pitch, yaw).to_dcm();
        self.finish(c_bn, covariance, f, w, site)
    }

    fn finish(
        &self,
        c_bn: Mat3<T>,
        covariance: Mat3<T>,
        f: Vec3<T>,
        w: Vec3<T>,
        site: &AlignmentSite<T>,
    ) -> Result<Alignment<T>, AlignError> {
        if !(c_bn.is_finite() && covariance.is_finite()) {
            return Err(AlignError::NonFiniteResult);
        }
        let attitude = Quat::from_dcm(&c_bn)
            .and_then(Quat::normalized)
            .ok_or(AlignError::NonFiniteResult)?;
        let (roll, pitch, yaw) = euler_from_dcm(&attitude.to_dcm());
        Ok(Alignment {
            attitude,
            roll,
            pitch,
            yaw,
            attitude_covariance: covariance,
            tilt_sigma: covariance.m[0][0].sqrt(),
            heading_sigma: covariance.m[2][2].sqrt(),
            mean_specific_force: f,
            mean_angular_rate: w,
            duration: self.duration(),
            site: *site,
            compensation: self.compensation,
        })
    }
}

#[cfg(test)]
mod tests;
