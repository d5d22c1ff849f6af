//! GPS broadcast (LNAV) ephemeris: the Keplerian elements and clock polynomial a satellite
//! broadcasts, and their evaluation to ECEF position, velocity, clock offset and clock drift
//! following IS-GPS-200 table 20-IV and section 20.3.3.3.3.
//!
//! Everything is `f64`: the orbit radius is 2.66e7 m and the clock offset must be known to
//! well under a nanosecond (0.3 m).

use super::{
    wrap_week_seconds, GnssError, GPS_MU, GPS_OMEGA_E, GPS_RELATIVISTIC_F, SPEED_OF_LIGHT,
};
use crate::math::Vec3;

/// Largest |t - toe| (s) at which an ephemeris is evaluated. The broadcast fit interval is 4 h
/// around toe (IS-GPS-200, fit interval flag 0), i.e. +-2 h; beyond that the orbit
/// error grows quickly, so a stale ephemeris is refused rather than silently extrapolated.
pub const MAX_EPHEMERIS_AGE_S: f64 = 7_200.0;

/// One GPS broadcast ephemeris: subframes 1-3 as stored in a RINEX navigation record.
///
/// Angles are in radians and rates in rad/s (RINEX already converted the broadcast
/// semicircles). Times are GPS seconds of week.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GpsEphemeris {
    /// Satellite PRN number.
    pub prn: u8,
    /// GPS week of the reference time (full week number, informational: times are wrapped).
    pub week: u16,
    /// Clock reference time `toc`, s of week.
    pub toc_s: f64,
    /// Clock bias `af0`, s.
    pub af0: f64,
    /// Clock drift `af1`, s/s.
    pub af1: f64,
    /// Clock drift rate `af2`, s/s^2.
    pub af2: f64,
    /// Issue of data, ephemeris.
    pub iode: u16,
    /// Amplitude of the sine harmonic correction to the orbit radius `Crs`, m.
    pub crs: f64,
    /// Mean motion difference from the computed value `delta n`, rad/s.
    pub delta_n: f64,
    /// Mean anomaly at reference time `M0`, rad.
    pub m0: f64,
    /// Amplitude of the cosine harmonic correction to the argument of latitude `Cuc`, rad.
    pub cuc: f64,
    /// Eccentricity `e`.
    pub eccentricity: f64,
    /// Amplitude of the sine harmonic correction to the argument of latitude `Cus`, rad.
    pub cus: f64,
    /// Square root of the semi-major axis, m^(1/2).
    pub sqrt_a: f64,
    /// Ephemeris reference time `toe`, s of week.
    pub toe_s: f64,
    /// Amplitude of the cosine harmonic correction to the inclination `Cic`, rad.
    pub cic: f64,
    /// Longitude of the ascending node at the weekly epoch `Omega0`, rad.
    pub omega0: f64,
    /// Amplitude of the sine harmonic correction to the inclination `Cis`, rad.
    pub cis: f64,
    /// Inclination at reference time `i0`, rad.
    pub i0: f64,
    /// Amplitude of the cosine harmonic correction to the orbit radius `Crc`, m.
    pub crc: f64,
    /// Argument of perigee `omega`, rad.
    pub argument_of_perigee: f64,
    /// Rate of right ascension `Omega dot`, rad/s.
    pub omega_dot: f64,
    /// Rate of inclination `IDOT`, rad/s.
    pub idot: f64,
    /// L1/L2 group delay differential `T_GD`, s.
    pub tgd_s: f64,
    /// SV health word (0 = healthy).
    pub health: u16,
}

/// A satellite's state at one GPS time, as evaluated from its ephemeris.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SatelliteState {
    /// Satellite PRN number.
    pub prn: u8,
    /// GPS time of week (s) of this state.
    pub time_s: f64,
    /// Position of the broadcast orbit (the satellite's antenna phase centre for LNAV), ECEF
    /// (WGS-84) metres, in the Earth-fixed frame at `time_s`.
    pub position_ecef_m: Vec3<f64>,
    /// Velocity in the rotating ECEF frame, m/s (analytic derivative of the position).
    pub velocity_ecef_mps: Vec3<f64>,
    /// Satellite clock offset `dt_sv` (s), including the relativistic correction, excluding the
    /// group delay `T_GD` (the dual-frequency ionosphere-free offset).
    pub clock_bias_s: f64,
    /// Satellite clock drift (s/s), including the rate of the relativistic correction.
    pub clock_drift_s_per_s: f64,
    /// The relativistic part of `clock_bias_s`, `F e sqrt(A) sin(E)`, s.
    pub relativistic_s: f64,
    /// Group delay `T_GD` (s) copied from the ephemeris.
    pub tgd_s: f64,
}

impl SatelliteState {
    /// Clock offset that applies to L1 C/A single-frequency pseudoranges:
    /// `dt_sv - T_GD` (IS-GPS-200 20.3.3.3.3.2), s.
    pub fn l1_clock_bias_s(&self) -> f64 {
        self.clock_bias_s - self.tgd_s
    }

    /// The L1 clock offset expressed in metres, `c (dt_sv - T_GD)`.
    pub fn l1_clock_bias_m(&self) -> f64 {
        SPEED_OF_LIGHT * self.l1_clock_bias_s()
    }
}

/// Solve Kepler's equation `E - e sin(E) = M` by Newton's method.
///
/// Newton from `E0 = M` (or `pi` for high eccentricity, where it is the safe start) converges
/// monotonically for `0 <= e < 1`; 30 iterations are far more than the 3-4 that GPS orbits
/// (`e < 0.03`) need to reach 1e-15 rad.
pub fn solve_kepler(mean_anomaly: f64, eccentricity: f64) -> Result<f64, GnssError> {
    if !(mean_anomaly.is_finite() && eccentricity.is_finite()) {
        return Err(GnssError::NonFinite);
    }
    if !(0.0..1.0).contains(&eccentricity) {
        return Err(GnssError::InvalidEphemeris);
    }
    let m = libm::remainder(mean_anomaly, 2.0 * core::f64::consts::PI);
    let mut e_anom = if eccentricity < 0.8 {
        m
    } else {
        core::f64::consts::PI.copysign(m)
    };
    for _ in 0..30 {
        let f = e_anom - eccentricity * libm::sin(e_anom) - m;
        let step = f / (1.0 - eccentricity * libm::cos(e_anom));
        e_anom -= step;
        if step.abs() < 1e-15 {
            // Return in the caller's revolution: E - M is periodic, so add back what was removed.
            return Ok(e_anom + (mean_anomaly - m));
        }
    }
    Err(GnssError::KeplerNoConvergence)
}

impl GpsEphemeris {
    fn validate(&self) -> Result<(), GnssError> {
        let all = [
            self.toc_s,
            self.af0,
            self.af1,
            self.af2,
            self.crs,
            self.delta_n,
            self.m0,
            self.cuc,
            self.eccentricity,
            self.cus,
            self.sqrt_a,
            self.toe_s,
            self.cic,
            self.omega0,
            self.cis,
            self.i0,
            self.crc,
            self.argument_of_perigee,
            self.omega_dot,
            self.idot,
            self.tgd_s,
        ];
        if all.iter().any(|v| !v.is_finite()) {
            return Err(GnssError::NonFinite);
        }
        if !(self.sqrt_a > 0.0 && (0.0..1.0).contains(&self.eccentricity)) {
            return Err(GnssError::InvalidEphemeris);
        }
        Ok(())
    }

    /// Satellite position, velocity and clock at GPS time of week `time_s` (the signal's
    /// transmit time in GPS time, i.e. already corrected for the satellite clock).
    ///
    /// Follows IS-GPS-200 table 20-IV; the velocity is the analytic time derivative of each of
    /// its lines (chain rule through E, nu, u, r, i and Omega), not a finite difference.
    ///
    /// Errors: non-finite time or elements, unphysical elements, or |t - toe| beyond
    /// [`MAX_EPHEMERIS_AGE_S`] after week wrapping.
    pub fn evaluate(&self, time_s: f64) -> Result<SatelliteState, GnssError> {
        if !time_s.is_finite() {
            return Err(GnssError::NonFinite);
        }
        self.validate()?;
        let tk = wrap_week_seconds(time_s - self.toe_s);
        if tk.abs() > MAX_EPHEMERIS_AGE_S {
            return Err(GnssError::EphemerisOutOfFit { age_s: tk });
        }
        let e = self.eccentricity;
        let a = self.sqrt_a * self.sqrt_a;
        let mean_motion = libm::sqrt(GPS_MU / (a * a * a)) + self.delta_n;
        let mean_anomaly = self.m0 + mean_motion * tk;
        let ecc_anomaly = solve_kepler(mean_anomaly, e)?;
        let (sin_e, cos_e) = (libm::sin(ecc_anomaly), libm::cos(ecc_anomaly));
        let one_minus_ecos = 1.0 - e * cos_e;
        let root = libm::sqrt(1.0 - e * e);
        let true_anomaly = libm::atan2(root * sin_e, cos_e - e);
        let arg_lat = true_anomaly + self.argument_of_perigee;
        let (s2, c2) = (libm::sin(2.0 * arg_lat), libm::cos(2.0 * arg_lat));

        // Second-harmonic perturbation corrections.
        let du = self.cus * s2 + self.cuc * c2;
        let dr = self.crs * s2 + self.crc * c2;
        let di = self.cis * s2 + self.cic * c2;
        let u = arg_lat + du;
        let r = a * one_minus_ecos + dr;
        let inc = self.i0 + di + self.idot * tk;
        let node = self.omega0 + (self.omega_dot - GPS_OMEGA_E) * tk - GPS_OMEGA_E * self.toe_s;

        // Rates: dE/dt from Kepler's equation, dnu/dt from the true-anomaly relation.
        let ecc_anomaly_rate = mean_motion / one_minus_ecos;
        let true_anomaly_rate = ecc_anomaly_rate * root / one_minus_ecos;
        let u_rate = true_anomaly_rate * (1.0 + 2.0 * (self.cus * c2 - self.cuc * s2));
        let r_rate = a * e * sin_e * ecc_anomaly_rate
            + 2.0 * true_anomaly_rate * (self.crs * c2 - self.crc * s2);
        let inc_rate = self.idot + 2.0 * true_anomaly_rate * (self.cis * c2 - self.cic * s2);
        let node_rate = self.omega_dot - GPS_OMEGA_E;

        // Position in the orbital plane and its rate.
        let (su, cu) = (libm::sin(u), libm::cos(u));
        let (xp, yp) = (r * cu, r * su);
        let xp_rate = r_rate * cu - r * u_rate * su;
        let yp_rate = r_rate * su + r * u_rate * cu;

        let (sn, cn) = (libm::sin(node), libm::cos(node));
        let (si, ci) = (libm::sin(inc), libm::cos(inc));
        let position = Vec3::new(xp * cn - yp * ci * sn, xp * sn + yp * ci * cn, yp * si);
        let velocity = Vec3::new(
            xp_rate * cn - yp_rate * ci * sn + yp * si * inc_rate * sn - position.y * node_rate,
            xp_rate * sn + yp_rate * ci * cn - yp * si * inc_rate * cn + position.x * node_rate,
            yp_rate * si + yp * ci * inc_rate,
        );

        // Clock: polynomial about toc plus the relativistic term (IS-GPS-200 20.3.3.3.3.1).
        let dtc = wrap_week_seconds(time_s - self.toc_s);
        let relativistic = GPS_RELATIVISTIC_F * e * self.sqrt_a * sin_e;
        let relativistic_rate = GPS_RELATIVISTIC_F * e * self.sqrt_a * cos_e * ecc_anomaly_rate;
        let clock_bias = self.af0 + self.af1 * dtc + self.af2 * dtc * dtc + relativistic;
        let clock_drift = self.af1 + 2.0 * self.af2 * dtc + relativistic_rate;

        Ok(SatelliteState {
            prn: self.prn,
            time_s,
            position_ecef_m: position,
            velocity_ecef_mps: velocity,
            clock_bias_s: clock_bias,
            clock_drift_s_per_s: clock_drift,
            relativistic_s: relativistic,
            tgd_s: self.tgd_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_data::{geonet_navigation, prn3_toe_518400, prn3_toe_525600};
    use super::*;

    #[test]
    fn kepler_solution_satisfies_the_equation() {
        for &e in &[0.0, 0.005, 0.02, 0.3, 0.7, 0.95] {
            for i in -20..=20 {
                let m = 0.37 * i as f64;
                let big_e = solve_kepler(m, e).unwrap();
                assert!((big_e - e * big_e.sin() - m).abs() < 1e-13, "e {e} M {m}");
            }
        }
        assert_eq!(solve_kepler(1.0, 1.0), Err(GnssError::InvalidEphemeris));
        assert_eq!(solve_kepler(f64::NAN, 0.1), Err(GnssError::NonFinite));
    }

    /// Analytic case: an unperturbed circular equatorial orbit. In inertial space the satellite
    /// moves on a circle of radius A at angular rate n; in ECEF its angle advances at
    /// n - omega_e, and its ECEF velocity is (n - omega_e) A.
    #[test]
    fn circular_equatorial_orbit_is_analytic() {
        let sqrt_a = 5153.7f64;
        let a = sqrt_a * sqrt_a;
        let eph = GpsEphemeris {
            sqrt_a,
            toe_s: 0.0,
            toc_s: 0.0,
            m0: 0.4,
            ..Default::default()
        };
        let n = (GPS_MU / (a * a * a)).sqrt();
        for &t in &[0.0, 600.0, -3000.0, 7000.0] {
            let s = eph.evaluate(t).unwrap();
            let angle = 0.4 + (n - GPS_OMEGA_E) * t;
            let expected = Vec3::new(a * angle.cos(), a * angle.sin(), 0.0);
            assert!((s.position_ecef_m - expected).norm() < 1e-6);
            let v = Vec3::new(-angle.sin(), angle.cos(), 0.0).scale(a * (n - GPS_OMEGA_E));
            assert!((s.velocity_ecef_mps - v).norm() < 1e-9);
            assert_eq!(s.relativistic_s, 0.0);
        }
    }

    /// Velocity against a central difference of position, and clock drift against a central
    /// difference of the clock, for every record in the GEONET 0759 navigation file.
    #[test]
    fn velocity_and_drift_match_finite_differences_for_every_broadcast_record() {
        let nav = geonet_navigation();
        assert!(nav.ephemerides.len() > 20);
        let h = 0.5;
        for eph in &nav.ephemerides {
            for &dt in &[-3600.0, 0.0, 1800.0] {
                let t = eph.toe_s + dt;
                let s = eph.evaluate(t).unwrap();
                let sp = eph.evaluate(t + h).unwrap();
                let sm = eph.evaluate(t - h).unwrap();
                let fd = (sp.position_ecef_m - sm.position_ecef_m).scale(1.0 / (2.0 * h));
                // Truncation error of the central difference: |a| h^2 / 6 ~ 1e-4 m/s.
                assert!(
                    (fd - s.velocity_ecef_mps).norm() < 1e-4,
                    "PRN {} {:?} vs {:?}",
                    eph.prn,
                    fd,
                    s.velocity_ecef_mps
                );
                let fd_clock = (sp.clock_bias_s - sm.clock_bias_s) / (2.0 * h);
                assert!((fd_clock - s.clock_drift_s_per_s).abs() < 1e-15);
                // Plausibility of a GPS orbit: semi-major axis ~26 560 km, the radius within
                // a (1 +- e) up to the ~200 m harmonic corrections; ECEF speed below the
                // inertial 3.9 km/s (the frame co-rotates).
                let r = s.position_ecef_m.norm();
                let a = eph.sqrt_a * eph.sqrt_a;
                assert!((a - 26_560e3).abs() < 50e3, "semi-major axis {a}");
                let e = eph.eccentricity;
                assert!(
                    r > a * (1.0 - e) - 1e3 && r < a * (1.0 + e) + 1e3,
                    "radius {r}"
                );
                let v = s.velocity_ecef_mps.norm();
                assert!(v > 2.5e3 && v < 4.0e3, "speed {v}");
                // The inertial speed obeys the vis-viva equation with the broadcast A.
                let inertial =
                    s.velocity_ecef_mps + Vec3::new(0.0, 0.0, GPS_OMEGA_E).cross(s.position_ecef_m);
                let vis_viva = (GPS_MU * (2.0 / r - 1.0 / a)).sqrt();
                // Harmonic corrections (|Crs| ~ 100 m, |Cuc| ~ 1e-5) perturb it by < 1 m/s.
                assert!((inertial.norm() - vis_viva).abs() < 1.0);
                // Relativistic term: |F e sqrt(A)| at most ~ 2.3e-8 s for e = 0.01.
                assert!(s.relativistic_s.abs() <= 4.443e-10 * eph.eccentricity * eph.sqrt_a);
            }
        }
    }

    /// Two independently fitted broadcast ephemerides of PRN 3 (toe 518400 and toe 525600 s,
    /// copied from 07590920.05n) describe the same orbit: where their fit intervals meet (one
    /// hour after the first toe, one before the second) they must agree to a few metres.
    #[test]
    fn consecutive_ephemerides_of_one_satellite_agree() {
        let first = prn3_toe_518400();
        let second = prn3_toe_525600();
        // toe 518400 / 525600 are two hours apart; evaluate at the midpoint.
        let t = 522_000.0;
        let a = first.evaluate(t).unwrap();
        let b = second.evaluate(t).unwrap();
        let dp = (a.position_ecef_m - b.position_ecef_m).norm();
        let dv = (a.velocity_ecef_mps - b.velocity_ecef_mps).norm();
        let dclock = (a.clock_bias_s - b.clock_bias_s).abs() * SPEED_OF_LIGHT;
        assert!(dp < 5.0, "position disagreement {dp} m");
        assert!(dv < 1e-3, "velocity disagreement {dv} m/s");
        assert!(dclock < 1.0, "clock disagreement {dclock} m");
    }

    #[test]
    fn week_crossover_and_staleness() {
        // An ephemeris with toe at the end of the week evaluated early in the next week.
        let mut eph = prn3_toe_518400();
        eph.toe_s = 604_000.0;
        eph.toc_s = 604_000.0;
        let late = eph.evaluate(604_700.0).unwrap();
        let wrapped = eph.evaluate(100.0).unwrap();
        assert!((late.position_ecef_m - wrapped.position_ecef_m).norm() > 1e3);
        // 100 s into the next week is the same instant as 604 900 s of the ephemeris's week.
        let unwrapped = eph.evaluate(604_900.0).unwrap();
        assert_eq!(unwrapped.position_ecef_m, wrapped.position_ecef_m);
        assert_eq!(unwrapped.clock_bias_s, wrapped.clock_bias_s);
        // And one minute later, the satellite has moved by its speed times a minute.
        let later = eph.evaluate(160.0).unwrap();
        let moved = (later.position_ecef_m - wrapped.position_ecef_m).norm();
        assert!((moved / 60.0 - wrapped.velocity_ecef_mps.norm()).abs() < 1.0);
        // Stale or broken ephemerides are errors, not garbage.
        assert!(matches!(
            eph.evaluate(604_000.0 - 7_300.0),
            Err(GnssError::EphemerisOutOfFit { .. })
        ));
        assert_eq!(eph.evaluate(f64::NAN), Err(GnssError::NonFinite));
        let mut bad = eph;
        bad.eccentricity = 1.2;
        assert_eq!(bad.evaluate(604_000.0), Err(GnssError::InvalidEphemeris));
        bad.eccentricity = f64::INFINITY;
        assert_eq!(bad.evaluate(604_000.0), Err(GnssError::NonFinite));
    }
}
