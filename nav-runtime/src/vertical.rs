//! Baro-inertial vertical channel: the INS's vertical acceleration integrated and held to a
//! barometric altimeter by a third-order complementary loop, so that the altitude the
//! two-channel INS error models take as given (`h`) is the barometer's long-term level with
//! the accelerometers' short-term smoothness, not the barometer's sample-to-sample noise.
//!
//! The loop (Widnall and Sinha, "Optimizing the gains of the baro-inertial vertical channel",
//! J. Guidance and Control 3(2), 1980; Titterton and Weston, 2nd ed., section 4.5) has its
//! three poles at `-1/tau`: with `e = h_baro - h`,
//!
//! ```text
//! b'  = -k3 e              (vertical accelerometer bias estimate)
//! vz' = a_up - b + k2 e
//! h'  = vz + k1 e,         k1 = 3/tau, k2 = 3/tau^2, k3 = 1/tau^3
//! ```
//!
//! White barometer noise of sigma `s` sampled every `T` comes out as noise of about
//! `s sqrt(T / tau)`, correlated over `tau`; a constant accelerometer bias and a steady climb
//! leave no steady-state height error.

/// The loop's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaroInertial {
    /// Height, m (the barometer's datum).
    pub height: f64,
    /// Vertical speed, m/s, up.
    pub vertical_speed: f64,
    /// Estimated bias of the vertical acceleration, m/s^2.
    pub acceleration_bias: f64,
    tau: f64,
}

/// Why a loop could not be made or stepped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VerticalError {
    /// The time constant was not positive and finite.
    BadTimeConstant,
    /// An input was NaN or infinite, or the step not positive.
    BadInput,
}

impl BaroInertial {
    /// A loop with time constant `tau` (s), started at `height` and `vertical_speed`.
    pub fn new(tau: f64, height: f64, vertical_speed: f64) -> Result<Self, VerticalError> {
        if !(tau > 0.0 && tau.is_finite()) {
            return Err(VerticalError::BadTimeConstant);
        }
        if !(height.is_finite() && vertical_speed.is_finite()) {
            return Err(VerticalError::BadInput);
        }
        Ok(Self {
            height,
            vertical_speed,
            acceleration_bias: 0.0,
            tau,
        })
    }

    /// Advance by `dt` (s) with the INS's vertical acceleration `acceleration_up` (m/s^2:
    /// specific force resolved up, minus gravity) and the latest barometric `height_baro` (m).
    /// Errors leave the loop unchanged.
    pub fn step(
        &mut self,
        acceleration_up: f64,
        height_baro: f64,
        dt: f64,
    ) -> Result<(), VerticalError> {
        if !(acceleration_up.is_finite() && height_baro.is_finite() && dt > 0.0 && dt.is_finite()) {
            return Err(VerticalError::BadInput);
        }
        let w = 1.0 / self.tau;
        let e = height_baro - self.height;
        self.acceleration_bias -= w * w * w * e * dt;
        self.vertical_speed += (acceleration_up - self.acceleration_bias + 3.0 * w * w * e) * dt;
        self.height += (self.vertical_speed + 3.0 * w * e) * dt;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tiny deterministic normal generator (Box-Muller on an LCG).
    struct Noise(u64);
    impl Noise {
        fn uniform(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (a, b) = (self.uniform(), self.uniform());
            (-2.0 * a.ln()).sqrt() * (2.0 * core::f64::consts::PI * b).cos()
        }
    }

    /// Climbing at 0.5 m/s with an accelerometer bias of 0.05 m/s^2 and a 20 Hz barometer
    /// with 0.1 m white noise, IMU at 200 Hz, tau 3 s: after the loop settles its height stays
    /// within a few centimetres of the truth (the oracle), far below the barometer's noise,
    /// and it has learnt the bias.
    #[test]
    fn the_loop_smooths_the_barometer_and_learns_the_accelerometer_bias() {
        let (dt, tau, bias, climb) = (0.005, 3.0, 0.05, 0.5);
        let mut l = BaroInertial::new(tau, 0.0, 0.0).unwrap();
        let mut noise = Noise(7);
        let (mut baro, mut sum2, mut raw2, mut n) = (0.0, 0.0, 0.0, 0);
        for k in 1..=(120.0 / dt) as usize {
            let t = k as f64 * dt;
            let truth = climb * t;
            if k % 10 == 0 {
                let w = 0.1 * noise.normal();
                baro = truth + w;
                if t > 60.0 {
                    raw2 += w * w;
                }
            }
            l.step(bias, baro, dt).unwrap();
            if t > 60.0 {
                sum2 += (l.height - truth).powi(2);
                n += 1;
            }
        }
        let rms = (sum2 / n as f64).sqrt();
        let raw = (raw2 / (n / 10) as f64).sqrt();
        assert!(raw > 0.09 && rms < 0.03, "loop {rms} m, barometer {raw} m");
        assert!(
            (l.acceleration_bias - bias).abs() < 0.01,
            "{}",
            l.acceleration_bias
        );
        assert!(
            (l.vertical_speed - climb).abs() < 0.05,
            "{}",
            l.vertical_speed
        );
    }

    #[test]
    fn bad_input_is_refused_and_changes_nothing() {
        assert_eq!(
            BaroInertial::new(0.0, 0.0, 0.0),
            Err(VerticalError::BadTimeConstant)
        );
        assert_eq!(
            BaroInertial::new(3.0, f64::NAN, 0.0),
            Err(VerticalError::BadInput)
        );
        let mut l = BaroInertial::new(3.0, 10.0, 0.0).unwrap();
        let before = l;
        assert_eq!(l.step(f64::NAN, 10.0, 0.01), Err(VerticalError::BadInput));
        assert_eq!(l.step(0.0, 10.0, 0.0), Err(VerticalError::BadInput));
        assert_eq!(
            l.step(0.0, f64::INFINITY, 0.01),
            Err(VerticalError::BadInput)
        );
        assert_eq!(l, before);
    }
}
