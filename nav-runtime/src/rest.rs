//! At-rest detection from the IMU, for zero-velocity updates
//! ([`crate::filter::InsErrorFilter::update_zero_velocity`]): the vehicle is taken to be at
//! rest while, over the last [`REST_WINDOW`] IMU samples, the magnitude of the specific force
//! varies little (no manoeuvre, only vibration) and the compensated angular rate stays small.
//! Both thresholds belong to the vehicle (its vibration with the motors running), so they are
//! settings, not constants.

/// IMU samples the detector looks back over (0.32 s at 200 Hz).
pub const REST_WINDOW: usize = 64;

/// The detector's thresholds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RestThresholds {
    /// Largest standard deviation of the specific-force magnitude over the window, m/s^2.
    pub specific_force_std_mps2: f64,
    /// Largest RMS of the compensated angular rate over the window, rad/s.
    pub angular_rate_rms_radps: f64,
}

impl RestThresholds {
    /// Whether both thresholds are positive and finite.
    pub fn is_valid(&self) -> bool {
        [self.specific_force_std_mps2, self.angular_rate_rms_radps]
            .iter()
            .all(|v| *v > 0.0 && v.is_finite())
    }
}

/// The last [`REST_WINDOW`] samples and the verdict on them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RestDetector {
    thresholds: RestThresholds,
    force: [f64; REST_WINDOW],
    rate_squared: [f64; REST_WINDOW],
    next: usize,
    filled: usize,
}

impl RestDetector {
    /// An empty detector (not at rest until a full window has been seen); `None` for invalid
    /// thresholds.
    pub fn new(thresholds: RestThresholds) -> Option<Self> {
        thresholds.is_valid().then_some(Self {
            thresholds,
            force: [0.0; REST_WINDOW],
            rate_squared: [0.0; REST_WINDOW],
            next: 0,
            filled: 0,
        })
    }

    /// Add one IMU sample: specific force (m/s^2) and compensated angular rate (rad/s), body
    /// axes. A non-finite sample empties the window (nothing can be said across it).
    pub fn push(&mut self, specific_force: [f64; 3], angular_rate: [f64; 3]) {
        let norm2 = |v: [f64; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        let (f, w2) = (libm::sqrt(norm2(specific_force)), norm2(angular_rate));
        if !(f.is_finite() && w2.is_finite()) {
            self.filled = 0;
            self.next = 0;
            return;
        }
        self.force[self.next] = f;
        self.rate_squared[self.next] = w2;
        self.next = (self.next + 1) % REST_WINDOW;
        self.filled = (self.filled + 1).min(REST_WINDOW);
    }

    /// Whether the last full window says the vehicle is at rest.
    pub fn at_rest(&self) -> bool {
        if self.filled < REST_WINDOW {
            return false;
        }
        let n = REST_WINDOW as f64;
        let mean = self.force.iter().sum::<f64>() / n;
        let variance = self
            .force
            .iter()
            .map(|f| (f - mean) * (f - mean))
            .sum::<f64>()
            / n;
        let rate_rms = libm::sqrt(self.rate_squared.iter().sum::<f64>() / n);
        let t = &self.thresholds;
        libm::sqrt(variance) < t.specific_force_std_mps2 && rate_rms < t.angular_rate_rms_radps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn detector() -> RestDetector {
        RestDetector::new(RestThresholds {
            specific_force_std_mps2: 0.5,
            angular_rate_rms_radps: 0.1,
        })
        .unwrap()
    }

    /// Vibration of +-0.3 m/s^2 and 0.02 rad/s is rest; a manoeuvre of +-2 m/s^2, or a turn
    /// at 0.3 rad/s, is not; a partial window, or one broken by a NaN, says nothing.
    #[test]
    fn vibration_is_rest_and_manoeuvres_are_not() {
        let mut d = detector();
        let shake = |k: usize, a: f64| {
            [
                0.0,
                0.0,
                9.8 + a * if k.is_multiple_of(2) { 1.0 } else { -1.0 },
            ]
        };
        for k in 0..REST_WINDOW - 1 {
            d.push(shake(k, 0.3), [0.02, 0.0, 0.0]);
        }
        assert!(!d.at_rest(), "partial window");
        d.push(shake(0, 0.3), [0.02, 0.0, 0.0]);
        assert!(d.at_rest());
        let mut moving = d;
        for k in 0..REST_WINDOW / 2 {
            moving.push(shake(k, 2.0), [0.02, 0.0, 0.0]);
        }
        assert!(!moving.at_rest());
        let mut turning = d;
        for k in 0..REST_WINDOW {
            turning.push(shake(k, 0.3), [0.0, 0.0, 0.3]);
        }
        assert!(!turning.at_rest());
        let mut broken = d;
        broken.push([f64::NAN, 0.0, 9.8], [0.0; 3]);
        assert!(!broken.at_rest());
        assert!(RestDetector::new(RestThresholds {
            specific_force_std_mps2: 0.0,
            angular_rate_rms_radps: 0.1,
        })
        .is_none());
    }
}
