//! Barometric altimeter: the external height and vertical speed the INS's vertical channel uses,
//! true values plus white noise.

use rand_chacha::ChaCha8Rng;

use crate::random::gaussian;
use crate::scenario::AltimeterConfig;
use crate::trajectory::TruthState;

/// One altimeter output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AltimeterSample {
    /// Time (s).
    pub time_s: f64,
    /// Measured ellipsoidal height (m).
    pub height_m: f64,
    /// Measured vertical speed (m/s, up).
    pub vertical_speed_mps: f64,
    /// True height (m).
    pub true_height_m: f64,
    /// True vertical speed (m/s).
    pub true_vertical_speed_mps: f64,
}

/// Produces altimeter samples.
#[derive(Clone, Debug)]
pub struct AltimeterSimulator {
    config: AltimeterConfig,
    rng: ChaCha8Rng,
    index: u64,
}

impl AltimeterSimulator {
    /// An altimeter per `config`, noise from `rng`.
    pub fn new(config: AltimeterConfig, rng: ChaCha8Rng) -> Self {
        Self {
            config,
            rng,
            index: 0,
        }
    }

    /// Time of the next sample (s).
    pub fn next_time(&self) -> f64 {
        self.index as f64 / self.config.rate_hz
    }

    /// The sample at [`Self::next_time`] from `truth` (which must be at that time).
    pub fn next_sample(&mut self, truth: &TruthState) -> AltimeterSample {
        self.index += 1;
        let (h, vu) = (truth.position.height_m, truth.velocity_enu.z);
        AltimeterSample {
            time_s: truth.time_s,
            height_m: h + gaussian(&mut self.rng, self.config.sigma_m),
            vertical_speed_mps: vu + gaussian(&mut self.rng, self.config.vertical_speed_sigma_mps),
            true_height_m: h,
            true_vertical_speed_mps: vu,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::{stream, Purpose};

    #[test]
    fn noise_has_the_configured_spread() {
        let traj =
            crate::trajectory::Trajectory::new(&crate::trajectory::tests::all_legs()).unwrap();
        let config = AltimeterConfig {
            sigma_m: 1.5,
            vertical_speed_sigma_mps: 0.2,
            rate_hz: 20.0,
        };
        let mut alt = AltimeterSimulator::new(config, stream(1, Purpose::Altimeter));
        let (mut sh, mut sv, mut n) = (0.0, 0.0, 0.0);
        while alt.next_time() <= traj.duration() {
            let truth = traj.truth(alt.next_time()).unwrap();
            let s = alt.next_sample(&truth);
            assert_eq!(s.true_height_m, truth.position.height_m);
            sh += (s.height_m - s.true_height_m).powi(2);
            sv += (s.vertical_speed_mps - s.true_vertical_speed_mps).powi(2);
            n += 1.0;
        }
        assert!(n > 4000.0, "{n}");
        assert!(((sh / n).sqrt() / 1.5 - 1.0).abs() < 0.04);
        assert!(((sv / n).sqrt() / 0.2 - 1.0).abs() < 0.04);
    }
}
