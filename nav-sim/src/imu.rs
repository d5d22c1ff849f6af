//! IMU simulation: delta-angle and delta-velocity increments at the IMU rate, integrated from the
//! true motion by Gauss-Legendre quadrature (sub-stepped), with the errors of a class profile:
//! turn-on bias, Gauss-Markov bias instability, scale factor and white noise (ARW / VRW).
//!
//! Sensor model per axis, matching nav-runtime's compensation (`raw = (1 + s) true + b dt`):
//! `raw = (1 + s) * integral(true) + b * dt + n`, with `b` the bias at the start of the interval
//! and `n ~ N(0, N^2 dt)` for a white-noise density `N`. Gauss-Markov processes are advanced
//! with their exact discretisation `x' = e^(-dt/tau) x + sigma sqrt(1 - e^(-2 dt/tau)) w`.

use nav_runtime::ins::ImuIncrement;
use nav_runtime::math::Vec3;
use rand_chacha::ChaCha8Rng;

use crate::error::SimError;
use crate::profile::{ImuErrors, TriadErrors};
use crate::random::gaussian;
use crate::trajectory::Trajectory;

/// Gauss-Legendre panels per IMU interval (3 nodes each): error ~ dt^7, far below f64 rounding
/// for the trajectory's smooth motion.
pub const QUADRATURE_PANELS: usize = 2;

/// The exact increments of a perfect IMU over `[t0, t1]`.
pub fn true_increment(
    trajectory: &Trajectory,
    t0: f64,
    t1: f64,
) -> Result<ImuIncrement<f64>, SimError> {
    let x = (0.6f64).sqrt();
    let nodes = [-x, 0.0, x];
    let weights = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];
    let h = (t1 - t0) / QUADRATURE_PANELS as f64;
    let mut dtheta = Vec3::zero();
    let mut dv = Vec3::zero();
    for k in 0..QUADRATURE_PANELS {
        let mid = t0 + h * (k as f64 + 0.5);
        for (node, w) in nodes.iter().zip(weights) {
            let s = trajectory.truth(mid + 0.5 * h * node)?;
            dtheta += s.angular_rate_body.scale(0.5 * h * w);
            dv += s.specific_force_body.scale(0.5 * h * w);
        }
    }
    Ok(ImuIncrement {
        dtheta,
        dv,
        dt: t1 - t0,
    })
}

/// The current error state of one triad.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TriadState {
    /// Constant part of the bias.
    pub turn_on_bias: Vec3<f64>,
    /// Gauss-Markov part of the bias.
    pub bias_instability: Vec3<f64>,
    /// Scale-factor error.
    pub scale_factor: Vec3<f64>,
}

impl TriadState {
    /// Total bias (turn-on + instability).
    pub fn bias(&self) -> Vec3<f64> {
        self.turn_on_bias + self.bias_instability
    }
}

/// One IMU output with the truth behind it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    /// Time at the end of the interval (s).
    pub time_s: f64,
    /// What the IMU outputs.
    pub increment: ImuIncrement<f64>,
    /// The perfect increments.
    pub true_increment: ImuIncrement<f64>,
    /// Gyro errors in force during the interval.
    pub gyro: TriadState,
    /// Accelerometer errors in force during the interval.
    pub accel: TriadState,
}

fn random_vec(rng: &mut ChaCha8Rng, sigma: f64) -> Vec3<f64> {
    Vec3::new(
        gaussian(rng, sigma),
        gaussian(rng, sigma),
        gaussian(rng, sigma),
    )
}

/// Advance a stationary Gauss-Markov vector by `dt`.
fn gauss_markov_step(
    rng: &mut ChaCha8Rng,
    x: Vec3<f64>,
    sigma: f64,
    tau: f64,
    dt: f64,
) -> Vec3<f64> {
    if sigma == 0.0 || tau.is_infinite() {
        return x;
    }
    let phi = (-dt / tau).exp();
    let drive = sigma * (1.0 - phi * phi).sqrt();
    x.scale(phi) + random_vec(rng, drive)
}

impl TriadState {
    fn draw(rng: &mut ChaCha8Rng, e: &TriadErrors) -> Self {
        Self {
            turn_on_bias: random_vec(rng, e.turn_on_bias_sigma),
            bias_instability: random_vec(rng, e.bias_instability_sigma),
            scale_factor: random_vec(rng, e.scale_factor_sigma),
        }
    }
    fn advance(&mut self, rng: &mut ChaCha8Rng, e: &TriadErrors, dt: f64) {
        self.bias_instability = gauss_markov_step(
            rng,
            self.bias_instability,
            e.bias_instability_sigma,
            e.bias_tau_s,
            dt,
        );
        self.scale_factor = gauss_markov_step(
            rng,
            self.scale_factor,
            e.scale_factor_sigma,
            e.scale_factor_tau_s,
            dt,
        );
    }
    /// `(1 + s) true + b dt + n`.
    fn corrupt(&self, rng: &mut ChaCha8Rng, truth: Vec3<f64>, density: f64, dt: f64) -> Vec3<f64> {
        let s = self.scale_factor;
        let scaled = Vec3::new(
            (1.0 + s.x) * truth.x,
            (1.0 + s.y) * truth.y,
            (1.0 + s.z) * truth.z,
        );
        scaled + self.bias().scale(dt) + random_vec(rng, density * dt.sqrt())
    }
}

/// Generates the IMU samples of one run.
#[derive(Clone, Debug)]
pub struct ImuSimulator {
    errors: ImuErrors,
    rate_hz: f64,
    gyro: TriadState,
    accel: TriadState,
    rng: ChaCha8Rng,
    /// Index of the next sample (its interval ends at `index / rate`).
    index: u64,
}

impl ImuSimulator {
    /// A simulator at `rate_hz` whose turn-on errors are drawn from `errors` with `rng`.
    pub fn new(errors: ImuErrors, rate_hz: f64, mut rng: ChaCha8Rng) -> Self {
        let gyro = TriadState::draw(&mut rng, &errors.gyro);
        let accel = TriadState::draw(&mut rng, &errors.accel);
        Self {
            errors,
            rate_hz,
            gyro,
            accel,
            rng,
            index: 1,
        }
    }

    /// Time at the end of the next sample (s).
    pub fn next_time(&self) -> f64 {
        self.index as f64 / self.rate_hz
    }

    /// The sensors' current errors (gyro, accelerometer).
    pub fn errors(&self) -> (TriadState, TriadState) {
        (self.gyro, self.accel)
    }

    /// Produce the next sample from the truth.
    pub fn next_sample(&mut self, trajectory: &Trajectory) -> Result<ImuSample, SimError> {
        let t0 = (self.index - 1) as f64 / self.rate_hz;
        let t1 = self.next_time();
        let truth = true_increment(trajectory, t0, t1)?;
        let dt = truth.dt;
        let (gyro, accel) = (self.gyro, self.accel);
        let increment = ImuIncrement {
            dtheta: gyro.corrupt(
                &mut self.rng,
                truth.dtheta,
                self.errors.gyro.white_noise_density,
                dt,
            ),
            dv: accel.corrupt(
                &mut self.rng,
                truth.dv,
                self.errors.accel.white_noise_density,
                dt,
            ),
            dt,
        };
        self.gyro.advance(&mut self.rng, &self.errors.gyro, dt);
        self.accel.advance(&mut self.rng, &self.errors.accel, dt);
        self.index += 1;
        Ok(ImuSample {
            time_s: t1,
            increment,
            true_increment: truth,
            gyro,
            accel,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::{stream, Purpose};
    use crate::scenario::{Leg, Length, TurnRate};
    use nav_runtime::geodesy::{ecef_to_enu, geodetic_to_ecef, Geodetic};
    use nav_runtime::ins::{Ins, InsInit, SensorCompensation};

    fn turning_flight() -> Trajectory {
        let mut s = crate::scenario::tests::minimal();
        s.legs = vec![
            Leg::Cruise {
                length: Length::Duration(10.0),
                speed_mps: 40.0,
            },
            Leg::Turn {
                heading_change_deg: 90.0,
                rate: TurnRate::DegPerS(6.0),
                speed_mps: 45.0,
            },
            Leg::Climb {
                to_height_m: 560.0,
                rate_mps: 3.0,
                speed_mps: 40.0,
            },
            Leg::Turn {
                heading_change_deg: -60.0,
                rate: TurnRate::RadiusM(400.0),
                speed_mps: 40.0,
            },
            Leg::Cruise {
                length: Length::Duration(30.0),
                speed_mps: 40.0,
            },
        ];
        s.duration_s = Some(60.0);
        Trajectory::new(&s).unwrap()
    }

    fn horizontal_error(ins: &Ins<f64>, truth: &crate::trajectory::TruthState) -> f64 {
        let sol = ins.solution();
        let p = geodetic_to_ecef(&Geodetic {
            latitude_rad: sol.latitude,
            longitude_rad: sol.longitude,
            height_m: sol.height,
        })
        .unwrap();
        let d = ecef_to_enu(
            p - truth.position_ecef,
            truth.position.latitude_rad,
            truth.position.longitude_rad,
        );
        d.x.hypot(d.y)
    }

    #[test]
    fn perfect_increments_drive_the_runtime_ins_along_the_truth() {
        let traj = turning_flight();
        let start = traj.truth(0.0).unwrap();
        let mut ins = Ins::new(&InsInit {
            time: 0.0,
            latitude: start.position.latitude_rad,
            longitude: start.position.longitude_rad,
            height: start.position.height_m,
            velocity_enu: start.velocity_enu,
            attitude: start.attitude,
            compensation: SensorCompensation::default(),
        })
        .unwrap();
        let mut imu = ImuSimulator::new(ImuErrors::default(), 100.0, stream(1, Purpose::Imu));
        let mut worst: f64 = 0.0;
        while imu.next_time() <= traj.duration() + 1e-9 {
            let sample = imu.next_sample(&traj).unwrap();
            assert_eq!(sample.increment, sample.true_increment);
            let truth = traj.truth(sample.time_s).unwrap();
            ins.step_with_vertical(
                &sample.increment,
                truth.position.height_m,
                truth.velocity_enu.z,
            )
            .unwrap();
            worst = worst.max(horizontal_error(&ins, &truth));
        }
        let end = traj.truth(traj.duration()).unwrap();
        let sol = ins.solution();
        let dv = (sol.velocity_enu - end.velocity_enu).norm();
        let att = (sol.attitude.conj() * end.attitude)
            .to_rotation_vector()
            .norm();
        println!("perfect IMU, 60 s turning flight: max horizontal error {worst:.2e} m, final velocity error {dv:.2e} m/s, attitude {att:.2e} rad");
        assert!(worst < 1.0, "{worst}");
        // The budget is far larger than what the algorithms leave (mm level).
        assert!(worst < 0.05, "{worst}");
        assert!(dv < 1e-3 && att < 1e-6, "{dv} {att}");
    }

    fn noisy_errors() -> ImuErrors {
        let triad = |density: f64| TriadErrors {
            turn_on_bias_sigma: 0.0,
            bias_instability_sigma: 0.0,
            bias_tau_s: 1.0,
            scale_factor_sigma: 0.0,
            scale_factor_tau_s: f64::INFINITY,
            white_noise_density: density,
        };
        ImuErrors {
            gyro: triad(1e-3),
            accel: triad(2e-2),
        }
    }

    #[test]
    fn white_noise_matches_arw_and_vrw() {
        let traj = turning_flight();
        let rate = 100.0;
        let mut imu = ImuSimulator::new(noisy_errors(), rate, stream(5, Purpose::Imu));
        let (mut sg, mut sa, mut n) = (0.0, 0.0, 0usize);
        while imu.next_time() <= traj.duration() {
            let s = imu.next_sample(&traj).unwrap();
            let eg = s.increment.dtheta - s.true_increment.dtheta;
            let ea = s.increment.dv - s.true_increment.dv;
            sg += eg.dot(eg);
            sa += ea.dot(ea);
            n += 3;
        }
        let dt: f64 = 1.0 / rate;
        let (std_g, std_a) = ((sg / n as f64).sqrt(), (sa / n as f64).sqrt());
        // 18 000 samples: the std estimate has a relative standard error of 0.5 %.
        assert!((std_g / (1e-3 * dt.sqrt()) - 1.0).abs() < 0.03, "{std_g}");
        assert!((std_a / (2e-2 * dt.sqrt()) - 1.0).abs() < 0.03, "{std_a}");
    }

    #[test]
    fn class_profile_noise_reaches_the_increments() {
        // The MEMS class (ADIS16448): once the drawn bias and scale factor are removed, what is
        // left of the increments is the profile's ARW / VRW.
        let profile = crate::profile::SensorProfile::load(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/mems.ron"),
        )
        .unwrap();
        let traj = turning_flight();
        let rate = 100.0;
        let mut imu = ImuSimulator::new(profile.imu, rate, stream(21, Purpose::Imu));
        let (mut sg, mut sa, mut n) = (0.0, 0.0, 0.0);
        let mut max_bias: f64 = 0.0;
        while imu.next_time() <= traj.duration() {
            let s = imu.next_sample(&traj).unwrap();
            let dt = s.increment.dt;
            let comp = SensorCompensation {
                gyro_bias: s.gyro.bias(),
                gyro_scale: s.gyro.scale_factor,
                accel_bias: s.accel.bias(),
                accel_scale: s.accel.scale_factor,
            };
            let back = comp.compensate(&s.increment);
            let (eg, ea) = (
                back.dtheta - s.true_increment.dtheta,
                back.dv - s.true_increment.dv,
            );
            // Compensation divides the noise by (1 + s); undo that to compare with the density.
            sg += eg.dot(eg) * (1.0 + s.gyro.scale_factor.x).powi(2) / dt;
            sa += ea.dot(ea) * (1.0 + s.accel.scale_factor.x).powi(2) / dt;
            n += 3.0;
            max_bias = max_bias.max(s.gyro.bias().norm());
        }
        let g = profile.imu.gyro.white_noise_density;
        let a = profile.imu.accel.white_noise_density;
        assert!(
            ((sg / n).sqrt() / g - 1.0).abs() < 0.03,
            "{} vs {g}",
            (sg / n).sqrt()
        );
        assert!(
            ((sa / n).sqrt() / a - 1.0).abs() < 0.03,
            "{} vs {a}",
            (sa / n).sqrt()
        );
        // The bias was drawn (14.5 deg/h class): non-zero and within 5 sigma per axis.
        let sigma = profile.imu.gyro.bias_instability_sigma;
        assert!(max_bias > 0.0 && max_bias < 5.0 * 3f64.sqrt() * sigma);
    }

    #[test]
    fn gauss_markov_bias_has_the_profile_variance_and_correlation() {
        let (sigma, tau, dt) = (2e-4, 0.5, 0.01);
        let mut rng = stream(9, Purpose::Imu);
        let mut x = random_vec(&mut rng, sigma);
        let n = 400_000;
        let (mut var, mut lag) = (0.0, 0.0);
        for _ in 0..n {
            let next = gauss_markov_step(&mut rng, x, sigma, tau, dt);
            var += x.x * x.x;
            lag += x.x * next.x;
            x = next;
        }
        let (var, lag) = (var / n as f64, lag / n as f64);
        // 4000 s of data over tau = 0.5 s: ~4000 independent stretches, ~2-3 % error.
        assert!((var.sqrt() / sigma - 1.0).abs() < 0.06, "{}", var.sqrt());
        assert!(
            (lag / var - (-dt / tau).exp()).abs() < 0.002,
            "{}",
            lag / var
        );
    }

    #[test]
    fn biases_and_scale_factors_enter_as_the_runtime_compensates_them() {
        let traj = turning_flight();
        let triad = |bias: f64, sf: f64| TriadErrors {
            turn_on_bias_sigma: bias,
            bias_instability_sigma: 0.0,
            bias_tau_s: 1.0,
            scale_factor_sigma: sf,
            scale_factor_tau_s: f64::INFINITY,
            white_noise_density: 0.0,
        };
        let errors = ImuErrors {
            gyro: triad(1e-4, 1e-3),
            accel: triad(1e-2, 2e-3),
        };
        let mut imu = ImuSimulator::new(errors, 100.0, stream(11, Purpose::Imu));
        let (g, a) = imu.errors();
        let comp = SensorCompensation {
            gyro_bias: g.bias(),
            gyro_scale: g.scale_factor,
            accel_bias: a.bias(),
            accel_scale: a.scale_factor,
        };
        for _ in 0..500 {
            let s = imu.next_sample(&traj).unwrap();
            let back = comp.compensate(&s.increment);
            assert!((back.dtheta - s.true_increment.dtheta).norm() < 1e-15);
            assert!((back.dv - s.true_increment.dv).norm() < 1e-13);
        }
        // Turn-on biases over many runs have the profile's spread.
        let draws: Vec<f64> = (0..2000)
            .map(|seed| {
                ImuSimulator::new(errors, 100.0, stream(seed, Purpose::Imu))
                    .errors()
                    .0
                    .turn_on_bias
                    .x
            })
            .collect();
        let std = (draws.iter().map(|x| x * x).sum::<f64>() / draws.len() as f64).sqrt();
        assert!((std / 1e-4 - 1.0).abs() < 0.06, "{std}");
    }
}
