//! GNSS simulation: a nominal GPS constellation (the 24 baseline slots of the GPS SPS
//! Performance Standard, Table 3-1: 6 planes 60 deg apart, 55 deg inclination, semi-major axis
//! 26 559.7 km, plus up to 7 extra satellites), broadcast as nav-runtime [`GpsEphemeris`]
//! records; the receiver clock (bias + drift random walk from h0 / h-2); and pseudoranges and
//! rates from the truth with noise, optional multipath, outages and spoofing.
//!
//! Measurements are built with nav-runtime's own prediction from the *true* receiver state and
//! then corrupted, so `measured - predicted(truth)` is exactly the injected error. Epochs are
//! tagged with true GPS time; the clock bias enters the pseudorange only.

use std::collections::HashMap;

use nav_runtime::gnss::{
    predict_measurement, satellite_at_transmit_from_receiver, GnssError, GpsEphemeris,
    KlobucharParameters, PredictionConfig, ReceiverEpoch, SatelliteState, GPS_MU, GPS_OMEGA_E,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

pub use nav_runtime::gnss::SECONDS_PER_WEEK;

use crate::error::SimError;
use crate::profile::ClockModel;
use crate::random::{gaussian, normal};
use crate::scenario::{GnssConfig, SpoofKind};
use crate::trajectory::TruthState;

/// Nominal semi-major axis (m), GPS SPS Performance Standard Table 3-1.
pub const NOMINAL_SEMI_MAJOR_AXIS_M: f64 = 26_559_700.0;
/// Nominal inclination (deg).
pub const NOMINAL_INCLINATION_DEG: f64 = 55.0;
/// Nominal rate of right ascension (rad/s), typical of broadcast GPS ephemerides.
pub const NOMINAL_OMEGA_DOT: f64 = -8.0e-9;
/// Spacing of the broadcast ephemerides' reference times (s): a fresh record every 2 h keeps
/// every evaluation within nav-runtime's fit interval.
pub const EPHEMERIS_INTERVAL_S: f64 = 7_200.0;

/// The 24 baseline slots (RAAN deg, argument of latitude deg), GPS SPS Performance Standard
/// (2008) Table 3-1, planes A-F.
pub const BASELINE_SLOTS: [(f64, f64); 24] = [
    (272.847, 268.126),
    (272.847, 161.786),
    (272.847, 11.676),
    (272.847, 41.806),
    (332.847, 80.956),
    (332.847, 173.336),
    (332.847, 309.976),
    (332.847, 204.376),
    (32.847, 111.876),
    (32.847, 11.796),
    (32.847, 339.666),
    (32.847, 241.556),
    (92.847, 135.226),
    (92.847, 265.446),
    (92.847, 35.156),
    (92.847, 167.356),
    (152.847, 197.046),
    (152.847, 302.596),
    (152.847, 66.066),
    (152.847, 333.686),
    (212.847, 238.886),
    (212.847, 345.226),
    (212.847, 105.206),
    (212.847, 135.346),
];

/// Orbit and clock of one satellite at the constellation epoch (the start week's t = 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SatelliteOrbit {
    /// PRN.
    pub prn: u8,
    /// Semi-major axis (m).
    pub semi_major_axis_m: f64,
    /// Eccentricity.
    pub eccentricity: f64,
    /// Argument of perigee (rad).
    pub argument_of_perigee: f64,
    /// Inclination (rad).
    pub inclination: f64,
    /// Longitude of the ascending node at the epoch (rad).
    pub node_at_epoch: f64,
    /// Mean anomaly at the epoch (rad).
    pub mean_anomaly_at_epoch: f64,
    /// Satellite clock offset at the epoch (s).
    pub clock_bias_s: f64,
    /// Satellite clock drift (s/s).
    pub clock_drift: f64,
}

/// A GPS constellation.
#[derive(Clone, Debug, PartialEq)]
pub struct Constellation {
    /// The satellites, PRN 1..=n.
    pub satellites: Vec<SatelliteOrbit>,
    /// GPS week of the epoch.
    pub epoch_week: u16,
}

impl Constellation {
    /// `count` (24-31) satellites: the baseline slots, then extra satellites half-way between
    /// the neighbours of the widest gap of planes B, D, F, A, C, E, B (the expandable-slot idea
    /// of the performance standard). Small eccentricities (0.002-0.015), random perigees and
    /// satellite clocks (|af0| ~ 0.1 ms, |af1| ~ 1e-11) come from `rng`.
    pub fn nominal(count: u8, epoch_week: u16, rng: &mut ChaCha8Rng) -> Result<Self, SimError> {
        if !(24..=31).contains(&count) {
            return Err(SimError::Gnss(GnssError::InvalidEphemeris));
        }
        let mut slots: Vec<(f64, f64)> = BASELINE_SLOTS.to_vec();
        for plane in [1usize, 3, 5, 0, 2, 4, 1].iter().take(count as usize - 24) {
            let raan = BASELINE_SLOTS[plane * 4].0;
            let mut args: Vec<f64> = slots.iter().filter(|s| s.0 == raan).map(|s| s.1).collect();
            args.sort_by(f64::total_cmp);
            let (mut best_gap, mut best_mid) = (0.0, 0.0);
            for k in 0..args.len() {
                let next = if k + 1 < args.len() {
                    args[k + 1]
                } else {
                    args[0] + 360.0
                };
                if next - args[k] > best_gap {
                    best_gap = next - args[k];
                    best_mid = (args[k] + 0.5 * best_gap) % 360.0;
                }
            }
            slots.push((raan, best_mid));
        }
        let satellites = slots
            .iter()
            .enumerate()
            .map(|(k, &(raan, arg_lat))| {
                let e = 0.002 + 0.013 * rng.random::<f64>();
                let perigee = 2.0 * std::f64::consts::PI * rng.random::<f64>();
                // For a near-circular orbit the mean anomaly is the argument of latitude minus
                // the perigee (exact at e = 0).
                SatelliteOrbit {
                    prn: k as u8 + 1,
                    semi_major_axis_m: NOMINAL_SEMI_MAJOR_AXIS_M,
                    eccentricity: e,
                    argument_of_perigee: perigee,
                    inclination: NOMINAL_INCLINATION_DEG.to_radians(),
                    node_at_epoch: raan.to_radians(),
                    mean_anomaly_at_epoch: arg_lat.to_radians() - perigee,
                    clock_bias_s: gaussian(rng, 1e-4),
                    clock_drift: gaussian(rng, 1e-11),
                }
            })
            .collect();
        Ok(Self {
            satellites,
            epoch_week,
        })
    }

    /// The broadcast ephemeris of `prn` valid at `seconds_since_epoch` (seconds since the start
    /// of `epoch_week`): reference time on the 2 h grid nearest to it.
    pub fn ephemeris(&self, prn: u8, seconds_since_epoch: f64) -> Option<GpsEphemeris> {
        let sat = self.satellites.get(prn.checked_sub(1)? as usize)?;
        let toe_abs = (seconds_since_epoch / EPHEMERIS_INTERVAL_S).round() * EPHEMERIS_INTERVAL_S;
        let weeks = (toe_abs / SECONDS_PER_WEEK).floor();
        let toe = toe_abs - weeks * SECONDS_PER_WEEK;
        let a = sat.semi_major_axis_m;
        let n = (GPS_MU / (a * a * a)).sqrt();
        Some(GpsEphemeris {
            prn,
            week: self.epoch_week.wrapping_add(weeks as u16),
            toc_s: toe,
            af0: sat.clock_bias_s + sat.clock_drift * toe_abs,
            af1: sat.clock_drift,
            af2: 0.0,
            iode: ((toe_abs / EPHEMERIS_INTERVAL_S) as u64 % 256) as u16,
            m0: sat.mean_anomaly_at_epoch + n * toe_abs,
            eccentricity: sat.eccentricity,
            sqrt_a: a.sqrt(),
            toe_s: toe,
            // The node formula subtracts omega_e * toe (time of week); the Earth's rotation over
            // the whole weeks before is added back so the orbit is continuous across weeks.
            omega0: sat.node_at_epoch + NOMINAL_OMEGA_DOT * toe_abs - GPS_OMEGA_E * (toe_abs - toe),
            i0: sat.inclination,
            argument_of_perigee: sat.argument_of_perigee,
            omega_dot: NOMINAL_OMEGA_DOT,
            ..Default::default()
        })
    }
}

/// The receiver oscillator: clock offset and drift times c, with the two-state random walk.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReceiverClock {
    /// Clock offset times c (m).
    pub bias_m: f64,
    /// Clock drift times c (m/s).
    pub drift_mps: f64,
    /// The noise model.
    pub model: ClockModel,
}

impl ReceiverClock {
    /// Advance by `dt` with the exact discretisation of `b' = d + w_f`, `d' = w_g`:
    /// `Q = [[S_f dt + S_g dt^3/3, S_g dt^2/2], [S_g dt^2/2, S_g dt]]`.
    pub fn advance(&mut self, dt: f64, rng: &mut ChaCha8Rng) {
        if dt <= 0.0 {
            return;
        }
        let (sf, sg) = (self.model.bias_density(), self.model.drift_density());
        let q11 = sf * dt + sg * dt * dt * dt / 3.0;
        let q12 = sg * dt * dt / 2.0;
        let q22 = sg * dt;
        let l11 = q11.sqrt();
        let l21 = if l11 > 0.0 { q12 / l11 } else { 0.0 };
        let l22 = (q22 - l21 * l21).max(0.0).sqrt();
        let (w1, w2) = (normal(rng), normal(rng));
        self.bias_m += self.drift_mps * dt + l11 * w1;
        self.drift_mps += l21 * w1 + l22 * w2;
    }
}

/// The errors that went into one measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeasurementTruth {
    /// Receiver-to-satellite distance (Sagnac included), m.
    pub geometric_range_m: f64,
    /// The error-free pseudorange nav-runtime predicts from the true state, m.
    pub predicted_pseudorange_m: f64,
    /// The error-free pseudorange rate, m/s.
    pub predicted_rate_mps: f64,
    /// White noise on the pseudorange, m.
    pub noise_m: f64,
    /// White noise on the rate, m/s.
    pub noise_rate_mps: f64,
    /// Multipath error, m.
    pub multipath_m: f64,
    /// Spoofing error on the pseudorange, m.
    pub spoof_m: f64,
    /// Spoofing error on the rate, m/s.
    pub spoof_rate_mps: f64,
}

impl MeasurementTruth {
    /// Everything injected into the pseudorange (m).
    pub fn pseudorange_error_m(&self) -> f64 {
        self.noise_m + self.multipath_m + self.spoof_m
    }
}

/// One satellite's measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GnssMeasurement {
    /// PRN.
    pub prn: u8,
    /// Measured L1 pseudorange, m (including the atmosphere delays if configured).
    pub pseudorange_m: f64,
    /// Measured pseudorange rate, m/s.
    pub pseudorange_rate_mps: f64,
    /// Elevation seen from the true position (rad).
    pub elevation_rad: f64,
    /// The broadcast ephemeris the receiver decoded.
    pub ephemeris: GpsEphemeris,
    /// The satellite's state at the true transmit time (truth; a filter recomputes it).
    pub satellite: SatelliteState,
    /// Truth for scoring.
    pub truth: MeasurementTruth,
}

/// One receiver epoch.
#[derive(Clone, Debug, PartialEq)]
pub struct GnssEpoch {
    /// Scenario time (s).
    pub time_s: f64,
    /// GPS week.
    pub week: u16,
    /// GPS time of week (s).
    pub tow_s: f64,
    /// True receiver clock offset times c (m).
    pub clock_bias_m: f64,
    /// True receiver clock drift times c (m/s).
    pub clock_drift_mps: f64,
    /// Measurements of the satellites above the mask, by PRN.
    pub measurements: Vec<GnssMeasurement>,
}

/// Produces GNSS epochs from the truth.
#[derive(Clone, Debug)]
pub struct GnssSimulator {
    config: GnssConfig,
    constellation: Constellation,
    clock: ReceiverClock,
    clock_time_s: f64,
    pseudorange_sigma_m: f64,
    rate_sigma_mps: f64,
    prediction: PredictionConfig,
    multipath: HashMap<u8, (f64, f64)>,
    rng: ChaCha8Rng,
    index: u64,
}

impl GnssSimulator {
    /// A receiver per `config` with the profile's clock and noise; the constellation comes
    /// from `constellation_rng` (the scenario's fixed content), the noise from `rng` (the run).
    pub fn new(
        config: GnssConfig,
        clock: ClockModel,
        pseudorange_sigma_m: f64,
        rate_sigma_mps: f64,
        constellation_rng: &mut ChaCha8Rng,
        rng: ChaCha8Rng,
    ) -> Result<Self, SimError> {
        let constellation =
            Constellation::nominal(config.satellites, config.start_week, constellation_rng)?;
        let prediction = PredictionConfig {
            elevation_mask_rad: config.mask_deg.to_radians(),
            ionosphere: config.ionosphere.map(|i| KlobucharParameters {
                alpha: i.alpha,
                beta: i.beta,
            }),
            troposphere: config.troposphere,
        };
        Ok(Self {
            clock: ReceiverClock {
                bias_m: config.clock_bias0_m,
                drift_mps: config.clock_drift0_mps,
                model: clock,
            },
            clock_time_s: 0.0,
            config,
            constellation,
            pseudorange_sigma_m,
            rate_sigma_mps,
            prediction,
            multipath: HashMap::new(),
            rng,
            index: 0,
        })
    }

    /// The constellation.
    pub fn constellation(&self) -> &Constellation {
        &self.constellation
    }

    /// The corrections applied to the measurements: a filter predicting with the same
    /// configuration sees only the injected errors.
    pub fn prediction_config(&self) -> PredictionConfig {
        self.prediction
    }

    /// Time of the next epoch (s), outages included.
    pub fn next_time(&self) -> f64 {
        self.index as f64 / self.config.rate_hz
    }

    /// Whether `t` falls in an outage.
    pub fn in_outage(&self, t: f64) -> bool {
        self.config
            .outages
            .iter()
            .any(|o| t >= o.start_s && t < o.end_s)
    }

    /// Seconds since the constellation epoch at scenario time `t`.
    fn since_epoch(&self, t: f64) -> f64 {
        self.config.start_tow_s + t
    }

    /// Satellites above the mask at `truth`: (PRN, elevation rad).
    pub fn visible(&self, truth: &TruthState) -> Result<Vec<(u8, f64)>, SimError> {
        let mut out = Vec::new();
        for sat in &self.constellation.satellites {
            if let Some(m) = self.predict(sat.prn, truth)? {
                out.push((sat.prn, m.0.elevation_rad));
            }
        }
        Ok(out)
    }

    /// The error-free prediction for `prn` from the true state, or `None` below the mask.
    fn predict(
        &self,
        prn: u8,
        truth: &TruthState,
    ) -> Result<
        Option<(
            nav_runtime::gnss::PredictedMeasurement,
            GpsEphemeris,
            SatelliteState,
        )>,
        SimError,
    > {
        let since = self.since_epoch(truth.time_s);
        let Some(eph) = self.constellation.ephemeris(prn, since) else {
            return Ok(None);
        };
        let tow = since.rem_euclid(SECONDS_PER_WEEK);
        let sat = satellite_at_transmit_from_receiver(&eph, tow, truth.position_ecef)?;
        let rx = ReceiverEpoch::new(
            truth.position_ecef,
            truth.velocity_ecef,
            self.clock.bias_m,
            self.clock.drift_mps,
        )?;
        match predict_measurement(&rx, &sat, &self.prediction) {
            Ok(p) => Ok(Some((p, eph, sat))),
            Err(GnssError::BelowElevationMask { .. }) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }

    /// Spoofing (pseudorange m, rate m/s) on `prn` at `t`.
    fn spoofing(&self, prn: u8, t: f64) -> (f64, f64) {
        let mut out = (0.0, 0.0);
        for s in &self.config.spoofing {
            let active = t >= s.start_s && s.end_s.is_none_or(|end| t < end);
            if active && s.prns.contains(&prn) {
                match s.kind {
                    SpoofKind::Step { offset_m } => out.0 += offset_m,
                    SpoofKind::Ramp { rate_mps } => {
                        out.0 += rate_mps * (t - s.start_s);
                        out.1 += rate_mps;
                    }
                }
            }
        }
        out
    }

    /// Multipath (m) of `prn` at `t` and elevation `el`: a unit Gauss-Markov state per
    /// satellite scaled by `sigma / sin(el)`.
    fn multipath(&mut self, prn: u8, t: f64, el: f64) -> f64 {
        let Some(mp) = self.config.multipath else {
            return 0.0;
        };
        let x = match self.multipath.get(&prn) {
            Some(&(t_last, x)) => {
                let phi = (-(t - t_last) / mp.tau_s).exp();
                phi * x + (1.0 - phi * phi).sqrt() * normal(&mut self.rng)
            }
            None => normal(&mut self.rng),
        };
        self.multipath.insert(prn, (t, x));
        mp.sigma_m / el.sin().max(0.05) * x
    }

    /// Produce the epoch at [`Self::next_time`] from `truth` (which must be at that time);
    /// `None` during an outage (the clock still runs).
    pub fn next_epoch(&mut self, truth: &TruthState) -> Result<Option<GnssEpoch>, SimError> {
        let t = truth.time_s;
        self.index += 1;
        self.clock.advance(t - self.clock_time_s, &mut self.rng);
        self.clock_time_s = t;
        if self.in_outage(t) {
            return Ok(None);
        }
        let mut measurements = Vec::new();
        let prns: Vec<u8> = self
            .constellation
            .satellites
            .iter()
            .map(|s| s.prn)
            .collect();
        for prn in prns {
            let Some((p, ephemeris, satellite)) = self.predict(prn, truth)? else {
                continue;
            };
            let noise_m = gaussian(&mut self.rng, self.pseudorange_sigma_m);
            let noise_rate_mps = gaussian(&mut self.rng, self.rate_sigma_mps);
            let multipath_m = self.multipath(prn, t, p.elevation_rad);
            let (spoof_m, spoof_rate_mps) = self.spoofing(prn, t);
            let truth = MeasurementTruth {
                geometric_range_m: p.geometric_range_m,
                predicted_pseudorange_m: p.pseudorange_m,
                predicted_rate_mps: p.pseudorange_rate_mps,
                noise_m,
                noise_rate_mps,
                multipath_m,
                spoof_m,
                spoof_rate_mps,
            };
            measurements.push(GnssMeasurement {
                prn,
                pseudorange_m: p.pseudorange_m + truth.pseudorange_error_m(),
                pseudorange_rate_mps: p.pseudorange_rate_mps + noise_rate_mps + spoof_rate_mps,
                elevation_rad: p.elevation_rad,
                ephemeris,
                satellite,
                truth,
            });
        }
        let since = self.since_epoch(t);
        Ok(Some(GnssEpoch {
            time_s: t,
            week: self
                .config
                .start_week
                .wrapping_add((since / SECONDS_PER_WEEK).floor() as u16),
            tow_s: since.rem_euclid(SECONDS_PER_WEEK),
            clock_bias_m: self.clock.bias_m,
            clock_drift_mps: self.clock.drift_mps,
            measurements,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::{stream, Purpose};
    use crate::scenario::{Multipath, Outage, Spoofing};
    use nav_runtime::gnss::SPEED_OF_LIGHT;
    use nav_runtime::math::Vec3;

    fn config() -> GnssConfig {
        ron::from_str("GnssConfig(start_week: 2300, start_tow_s: 345600.0)").unwrap()
    }

    fn simulator(cfg: GnssConfig, sigma: f64) -> GnssSimulator {
        GnssSimulator::new(
            cfg,
            ClockModel {
                h0: 2e-19,
                h_minus2: 2e-20,
            },
            sigma,
            0.1 * sigma,
            &mut stream(1, Purpose::Constellation),
            stream(2, Purpose::Gnss),
        )
        .unwrap()
    }

    fn static_truth(lat_deg: f64, t: f64) -> TruthState {
        let traj_scenario = {
            let mut s = crate::scenario::tests::minimal();
            s.start.latitude_deg = lat_deg;
            s.legs = vec![crate::scenario::Leg::Cruise {
                length: crate::scenario::Length::Duration(1e5),
                speed_mps: 1.0,
            }];
            s.duration_s = Some(t.max(1.0) + 1.0);
            s
        };
        crate::trajectory::Trajectory::new(&traj_scenario)
            .unwrap()
            .truth(t)
            .unwrap()
    }

    #[test]
    fn constellation_has_gps_geometry() {
        let c = Constellation::nominal(31, 2300, &mut stream(1, Purpose::Constellation)).unwrap();
        assert_eq!(c.satellites.len(), 31);
        let mut nodes = Vec::new();
        for sat in &c.satellites {
            let eph = c.ephemeris(sat.prn, 400_000.0).unwrap();
            let s = eph.evaluate(eph.toe_s + 100.0).unwrap();
            let r = s.position_ecef_m;
            assert!((r.norm() / NOMINAL_SEMI_MAJOR_AXIS_M - 1.0).abs() < 0.016);
            // Orbit normal from the inertial velocity: 55 deg from the Earth's axis.
            let v_inertial = s.velocity_ecef_mps + Vec3::new(0.0, 0.0, GPS_OMEGA_E).cross(r);
            let h = r.cross(v_inertial);
            let inclination = (h.z / h.norm()).acos().to_degrees();
            // The node's regression (omega_dot r / v = 5.5e-5 rad) tilts the osculating normal.
            assert!((inclination - 55.0).abs() < 5e-3, "{inclination}");
            nodes.push(h.x.atan2(-h.y).to_degrees());
        }
        // Six planes, 60 deg apart.
        for n in &nodes {
            let rel = (n - nodes[0]).rem_euclid(60.0);
            assert!(!(0.01..=59.99).contains(&rel), "{rel}");
        }
        // Extra satellites fill gaps: no two satellites share a slot.
        for (a, sa) in c.satellites.iter().enumerate() {
            for sb in &c.satellites[a + 1..] {
                let same_plane = sa.node_at_epoch == sb.node_at_epoch;
                let ua = sa.mean_anomaly_at_epoch + sa.argument_of_perigee;
                let ub = sb.mean_anomaly_at_epoch + sb.argument_of_perigee;
                let d = (ua - ub).rem_euclid(2.0 * std::f64::consts::PI);
                assert!(!same_plane || (d > 0.05 && d < 6.23));
            }
        }
        assert!(Constellation::nominal(23, 2300, &mut stream(1, Purpose::Constellation)).is_err());
    }

    #[test]
    fn consecutive_ephemerides_describe_one_orbit_even_across_weeks() {
        let c = Constellation::nominal(24, 2300, &mut stream(1, Purpose::Constellation)).unwrap();
        for boundary in [
            3.0 * EPHEMERIS_INTERVAL_S + 3600.0,
            SECONDS_PER_WEEK + 3600.0,
        ] {
            for prn in [1u8, 7, 24] {
                let before = c.ephemeris(prn, boundary - 1.0).unwrap();
                let after = c.ephemeris(prn, boundary + 1.0).unwrap();
                assert_ne!(before.toe_s, after.toe_s);
                let tow = boundary.rem_euclid(SECONDS_PER_WEEK);
                let (a, b) = (before.evaluate(tow).unwrap(), after.evaluate(tow).unwrap());
                assert!((a.position_ecef_m - b.position_ecef_m).norm() < 1e-4);
                assert!((a.clock_bias_s - b.clock_bias_s).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn six_to_twelve_satellites_are_visible_at_mid_latitudes() {
        let sim = simulator(config(), 0.0);
        let mut counts = Vec::new();
        for lat in [35.0, 45.0, 55.0] {
            // Every 20 min over a day.
            for k in 0..72 {
                let truth = static_truth(lat, 1.0);
                let mut truth = truth;
                truth.time_s = k as f64 * 1200.0;
                counts.push(sim.visible(&truth).unwrap().len());
            }
        }
        let (min, max) = (*counts.iter().min().unwrap(), *counts.iter().max().unwrap());
        let mean = counts.iter().sum::<usize>() as f64 / counts.len() as f64;
        println!("visible above 10 deg at 35-55 N: min {min}, mean {mean:.1}, max {max}");
        assert!(min >= 5 && max <= 12, "{min} {max}");
        assert!((6.0..=12.0).contains(&mean), "{mean}");
    }

    /// Independent light-time solution: bisection on `c tau = |R_z(omega tau) r_sat(t - tau) - r|`.
    fn independent_range(eph: &GpsEphemeris, tow: f64, rx: Vec3<f64>) -> f64 {
        let residual = |tau: f64| {
            let s = eph.evaluate(tow - tau).unwrap().position_ecef_m;
            let th = GPS_OMEGA_E * tau;
            let rotated = Vec3::new(
                th.cos() * s.x + th.sin() * s.y,
                -th.sin() * s.x + th.cos() * s.y,
                s.z,
            );
            (
                (rotated - rx).norm() - SPEED_OF_LIGHT * tau,
                (rotated - rx).norm(),
            )
        };
        let (mut lo, mut hi) = (0.05, 0.1);
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if residual(mid).0 > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        residual(0.5 * (lo + hi)).1
    }

    #[test]
    fn pseudorange_minus_range_minus_clocks_is_the_injected_error() {
        let mut cfg = config();
        cfg.clock_bias0_m = 12_345.0;
        cfg.clock_drift0_mps = 3.0;
        cfg.multipath = Some(Multipath {
            sigma_m: 0.5,
            tau_s: 20.0,
        });
        cfg.spoofing = vec![Spoofing {
            prns: vec![3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16],
            start_s: 0.0,
            end_s: None,
            kind: SpoofKind::Ramp { rate_mps: 2.0 },
        }];
        let mut sim = simulator(cfg, 3.0);
        let mut checked = 0;
        for k in 0..5 {
            let truth = static_truth(45.0, k as f64 + 1.0);
            sim.index = k + 1;
            let epoch = sim.next_epoch(&truth).unwrap().unwrap();
            for m in &epoch.measurements {
                let range = independent_range(&m.ephemeris, epoch.tow_s, truth.position_ecef);
                let sat_clock = m.satellite.l1_clock_bias_m();
                let residual = m.pseudorange_m - range - epoch.clock_bias_m + sat_clock;
                assert!(
                    (residual - m.truth.pseudorange_error_m()).abs() < 1e-3,
                    "PRN {} residual {residual} vs {}",
                    m.prn,
                    m.truth.pseudorange_error_m()
                );
                assert!((range - m.truth.geometric_range_m).abs() < 1e-3);
                let rate_error = m.pseudorange_rate_mps - m.truth.predicted_rate_mps;
                assert!(
                    (rate_error - m.truth.noise_rate_mps - m.truth.spoof_rate_mps).abs() < 1e-9
                );
                if (3..=16).contains(&m.prn) {
                    assert!((m.truth.spoof_m - 2.0 * epoch.time_s).abs() < 1e-9);
                    assert_eq!(m.truth.spoof_rate_mps, 2.0);
                } else {
                    assert_eq!(m.truth.spoof_m, 0.0);
                }
                checked += 1;
            }
        }
        assert!(checked >= 25, "{checked}");
    }

    #[test]
    fn outages_suppress_epochs_and_steps_offset_chosen_prns() {
        let mut cfg = config();
        cfg.outages = vec![Outage {
            start_s: 2.0,
            end_s: 4.0,
        }];
        let mut sim = simulator(cfg.clone(), 0.0);
        let mut present = Vec::new();
        for k in 0..6 {
            let truth = static_truth(45.0, k as f64);
            present.push(sim.next_epoch(&truth).unwrap().is_some());
        }
        assert_eq!(present, [true, true, false, false, true, true]);

        let visible = simulator(config(), 0.0)
            .visible(&static_truth(45.0, 3.0))
            .unwrap();
        let target = visible[0].0;
        cfg.outages.clear();
        cfg.spoofing = vec![Spoofing {
            prns: vec![target],
            start_s: 2.5,
            end_s: Some(4.5),
            kind: SpoofKind::Step { offset_m: 150.0 },
        }];
        let mut sim = simulator(cfg, 0.0);
        for k in 0..6 {
            let truth = static_truth(45.0, k as f64);
            let epoch = sim.next_epoch(&truth).unwrap().unwrap();
            for m in &epoch.measurements {
                let expected = if m.prn == target && (3..=4).contains(&k) {
                    150.0
                } else {
                    0.0
                };
                assert_eq!(m.truth.spoof_m, expected);
                assert!(
                    (m.pseudorange_m - m.truth.predicted_pseudorange_m - expected).abs() < 1e-6
                );
            }
        }
    }

    #[test]
    fn receiver_clock_random_walk_matches_h0_and_h_minus2() {
        let model = ClockModel {
            h0: 2e-19,
            h_minus2: 2e-20,
        };
        let dt = 1.0;
        let n = 40_000;
        let mut rng = stream(3, Purpose::Gnss);
        let (mut s_bb, mut s_dd, mut s_bd) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let mut c = ReceiverClock {
                bias_m: 0.0,
                drift_mps: 0.0,
                model,
            };
            c.advance(dt, &mut rng);
            s_bb += c.bias_m * c.bias_m;
            s_dd += c.drift_mps * c.drift_mps;
            s_bd += c.bias_m * c.drift_mps;
        }
        let (sf, sg) = (model.bias_density(), model.drift_density());
        let q11 = sf * dt + sg * dt.powi(3) / 3.0;
        let q22 = sg * dt;
        let q12 = sg * dt * dt / 2.0;
        let nf = n as f64;
        // Relative standard error of a variance from 40 000 samples: 0.7 %.
        assert!((s_bb / nf / q11 - 1.0).abs() < 0.03);
        assert!((s_dd / nf / q22 - 1.0).abs() < 0.03);
        assert!((s_bd / nf / q12 - 1.0).abs() < 0.05);
        // A drift carries the bias forward deterministically.
        let mut c = ReceiverClock {
            bias_m: 10.0,
            drift_mps: 2.0,
            model: ClockModel::default(),
        };
        c.advance(5.0, &mut rng);
        assert_eq!((c.bias_m, c.drift_mps), (20.0, 2.0));
    }
}
