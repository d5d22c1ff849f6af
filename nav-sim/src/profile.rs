//! Sensor class profiles: the IMU error model, receiver clock and measurement noises of one INS
//! class, read from a navsynth model (models/tactical.ron, ...) so the simulator draws errors
//! from exactly the statistics the generated filter assumes.

use std::path::Path;

use crate::error::SimError;

/// Error statistics of one inertial sensor triad (same on every axis), SI units.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TriadErrors {
    /// Constant (turn-on to turn-on) bias, 1 sigma (rad/s or m/s^2).
    pub turn_on_bias_sigma: f64,
    /// Bias instability: stationary sigma of a first-order Gauss-Markov bias.
    pub bias_instability_sigma: f64,
    /// Correlation time of the bias instability (s).
    pub bias_tau_s: f64,
    /// Scale-factor error, stationary 1 sigma (dimensionless) of a Gauss-Markov process.
    pub scale_factor_sigma: f64,
    /// Correlation time of the scale-factor error (s); `f64::INFINITY` keeps it constant.
    pub scale_factor_tau_s: f64,
    /// White-noise density: angle random walk (rad/sqrt(s)) or velocity random walk
    /// (m/s/sqrt(s)).
    pub white_noise_density: f64,
}

/// The IMU's error model.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuErrors {
    /// Gyroscopes.
    pub gyro: TriadErrors,
    /// Accelerometers.
    pub accel: TriadErrors,
}

/// Receiver clock model: Allan-variance coefficients of the oscillator.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ClockModel {
    /// White frequency noise coefficient h0 (s).
    pub h0: f64,
    /// Random-walk frequency noise coefficient h-2 (1/s).
    pub h_minus2: f64,
}

impl ClockModel {
    /// Spectral density of the clock-offset noise times c, `c^2 h0 / 2` (m^2/s).
    pub fn bias_density(&self) -> f64 {
        let c = nav_runtime::gnss::SPEED_OF_LIGHT;
        c * c * self.h0 / 2.0
    }
    /// Spectral density of the clock-drift noise times c, `2 pi^2 c^2 h-2` (m^2/s^3).
    pub fn drift_density(&self) -> f64 {
        let c = nav_runtime::gnss::SPEED_OF_LIGHT;
        2.0 * std::f64::consts::PI.powi(2) * c * c * self.h_minus2
    }
}

/// Everything a class of UAV contributes to the sensor errors.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorProfile {
    /// The class name (the model's name).
    pub name: String,
    /// IMU errors.
    pub imu: ImuErrors,
    /// Receiver oscillator.
    pub clock: ClockModel,
    /// Pseudorange white noise, 1 sigma (m).
    pub pseudorange_sigma_m: f64,
    /// Pseudorange-rate white noise, 1 sigma (m/s).
    pub pseudorange_rate_sigma_mps: f64,
    /// Image-point noise, 1 sigma (px).
    pub pixel_sigma_px: f64,
    /// The class's alignment errors (the model's initial sigmas), for scenarios that ask for
    /// them (`AlignmentErrors(from_model: true)`).
    pub alignment: crate::scenario::AlignmentErrors,
}

impl SensorProfile {
    /// Perfect sensors: no IMU errors, a perfect clock, no measurement noise.
    pub fn perfect() -> Self {
        Self {
            name: "perfect".into(),
            imu: ImuErrors::default(),
            clock: ClockModel::default(),
            pseudorange_sigma_m: 0.0,
            pseudorange_rate_sigma_mps: 0.0,
            pixel_sigma_px: 0.0,
            alignment: crate::scenario::AlignmentErrors::default(),
        }
    }

    /// The profile of a resolved navsynth model. It reads the parameters of the `ins`, `gnss`
    /// and `camera` blocks (`gyro_bias`, `gyro_bias_tau`, `gyro_sf`, `sf_tau`, `gyro_arw`, the
    /// `accel_*` equivalents, `clock_h0`, `clock_hm2`, `sigma_pr`, `sigma_prr`, `sigma_px`).
    ///
    /// The model treats biases as stationary Gauss-Markov processes (initial sigma = process
    /// sigma), so the profile puts them into `bias_instability_sigma` with no separate turn-on
    /// part. Missing GNSS or camera parameters give zero noise; missing IMU ones are an error.
    pub fn from_model(model: &nav_model::Model) -> Result<Self, SimError> {
        let need = |name: &str| {
            model.parameter(name).ok_or_else(|| {
                SimError::Profile(format!(
                    "model `{}` has no parameter `{name}` (include blocks/ins-19.ron)",
                    model.name
                ))
            })
        };
        let optional = |name: &str| model.parameter(name).unwrap_or(0.0);
        let triad = |prefix: &str, noise: &str| -> Result<TriadErrors, SimError> {
            Ok(TriadErrors {
                turn_on_bias_sigma: 0.0,
                bias_instability_sigma: need(&format!("{prefix}_bias"))?,
                bias_tau_s: need(&format!("{prefix}_bias_tau"))?,
                scale_factor_sigma: need(&format!("{prefix}_sf"))?,
                scale_factor_tau_s: need("sf_tau")?,
                white_noise_density: need(&format!("{prefix}_{noise}"))?,
            })
        };
        Ok(Self {
            name: model.name.clone(),
            imu: ImuErrors {
                gyro: triad("gyro", "arw")?,
                accel: triad("accel", "vrw")?,
            },
            clock: ClockModel {
                h0: optional("clock_h0"),
                h_minus2: optional("clock_hm2"),
            },
            pseudorange_sigma_m: optional("sigma_pr"),
            pseudorange_rate_sigma_mps: optional("sigma_prr"),
            pixel_sigma_px: optional("sigma_px"),
            // Model parameters are SI (rad); the scenario schema speaks degrees.
            alignment: crate::scenario::AlignmentErrors {
                position_sigma_m: optional("sigma_pos0"),
                velocity_sigma_mps: optional("sigma_vel0"),
                tilt_sigma_deg: optional("sigma_tilt0").to_degrees(),
                yaw_sigma_deg: optional("sigma_yaw0").to_degrees(),
                from_model: false,
            },
        })
    }

    /// Load a model file (e.g. models/tactical.ron) and build its profile.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SimError> {
        let model = nav_model::load_model(path.as_ref()).map_err(|d| {
            SimError::Profile(format!("cannot load `{}`: {d}", path.as_ref().display()))
        })?;
        Self::from_model(&model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn models_dir() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../models")
    }

    #[test]
    fn class_profiles_convert_datasheet_units_to_si() {
        let tactical = SensorProfile::load(models_dir().join("tactical.ron")).unwrap();
        let deg = std::f64::consts::PI / 180.0;
        let g0 = 9.80665;
        // HG1700: 1 deg/h, 0.125 deg/sqrt(h), 150 ppm; 1 mg, 65 ug/sqrt(Hz), 300 ppm.
        let gyro = tactical.imu.gyro;
        assert!((gyro.bias_instability_sigma - deg / 3600.0).abs() < 1e-15);
        assert!((gyro.white_noise_density - 0.125 * deg / 60.0).abs() < 1e-15);
        assert!((gyro.scale_factor_sigma - 150e-6).abs() < 1e-15);
        assert_eq!(gyro.bias_tau_s, 3600.0);
        assert_eq!(gyro.scale_factor_tau_s, 36000.0);
        let accel = tactical.imu.accel;
        assert!((accel.bias_instability_sigma - 1e-3 * g0).abs() < 1e-15);
        assert!((accel.white_noise_density - 65e-6 * g0).abs() < 1e-15);
        assert!((accel.scale_factor_sigma - 300e-6).abs() < 1e-15);
        assert_eq!(tactical.pseudorange_sigma_m, 3.0);
        assert_eq!(tactical.clock.h0, 2e-19);
        // MEMS overrides the correlation time and writes VRW in m/s/sqrt(h).
        let mems = SensorProfile::load(models_dir().join("mems.ron")).unwrap();
        assert_eq!(mems.imu.gyro.bias_tau_s, 300.0);
        assert!((mems.imu.accel.white_noise_density - 0.11 / 60.0).abs() < 1e-15);
        let nav = SensorProfile::load(models_dir().join("navigation.ron")).unwrap();
        assert!(nav.imu.gyro.bias_instability_sigma < gyro.bias_instability_sigma / 100.0);
        assert!(SensorProfile::load(models_dir().join("missing.ron")).is_err());
    }

    #[test]
    fn clock_densities_follow_brown_and_hwang() {
        // TCXO h0 = 2e-19, h-2 = 2e-20: S_f = c^2 h0 / 2 = 8.99e-3 m^2/s, S_g = 2 pi^2 c^2 h-2
        // = 3.55e-2 m^2/s^3 (Brown & Hwang, 4th ed., sec. 9.3 and Table 9.1).
        let c = ClockModel {
            h0: 2e-19,
            h_minus2: 2e-20,
        };
        assert!((c.bias_density() - 8.987_551_787e-3).abs() < 1e-12);
        assert!((c.drift_density() - 3.548_143_227e-2).abs() < 1e-11);
    }
}
