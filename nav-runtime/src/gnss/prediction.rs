//! Predicted GNSS pseudorange and pseudorange rate from the navigation solution: the
//! "measurement prediction" block of the tightly coupled scheme. Also the signal travel-time
//! iteration that finds where the satellite was when it transmitted.
//!
//! All `f64`: pseudoranges are ~2.2e7 m and the innovation `predicted - measured` must be good
//! to millimetres before the filter (possibly `f32`) sees it.

use super::atmosphere::{saastamoinen_delay, KlobucharParameters};
use super::ephemeris::{GpsEphemeris, SatelliteState};
use super::{GnssError, GPS_OMEGA_E, SPEED_OF_LIGHT};
use crate::geodesy::{ecef_to_geodetic, look_angles, Geodetic};
use crate::math::Vec3;

/// Shortest plausible GPS pseudorange, m: a satellite at the zenith is 20 200 km away, and a
/// receiver clock offset of up to a few milliseconds shifts every pseudorange by ~1e6 m.
pub const MIN_PSEUDORANGE_M: f64 = 1.0e7;
/// Longest plausible GPS pseudorange, m (horizon range 25 800 km plus clock offset).
pub const MAX_PSEUDORANGE_M: f64 = 5.0e7;

/// The receiver's state for one epoch, as the INS and the filter's clock states give it, with
/// its geodetic coordinates computed once for all satellites of the epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReceiverEpoch {
    /// Antenna position, ECEF metres.
    pub position_ecef_m: Vec3<f64>,
    /// Antenna velocity in ECEF, m/s.
    pub velocity_ecef_mps: Vec3<f64>,
    /// Receiver clock offset times c, m (positive: the receiver clock is ahead).
    pub clock_bias_m: f64,
    /// Receiver clock drift times c, m/s.
    pub clock_drift_mps: f64,
    /// Geodetic coordinates of `position_ecef_m`.
    pub geodetic: Geodetic,
}

impl ReceiverEpoch {
    /// Validate the inputs and compute the geodetic position.
    ///
    /// Errors: non-finite input, or a position the geodetic conversion refuses.
    pub fn new(
        position_ecef_m: Vec3<f64>,
        velocity_ecef_mps: Vec3<f64>,
        clock_bias_m: f64,
        clock_drift_mps: f64,
    ) -> Result<Self, GnssError> {
        if !(position_ecef_m.is_finite()
            && velocity_ecef_mps.is_finite()
            && clock_bias_m.is_finite()
            && clock_drift_mps.is_finite())
        {
            return Err(GnssError::NonFinite);
        }
        Ok(Self {
            position_ecef_m,
            velocity_ecef_mps,
            clock_bias_m,
            clock_drift_mps,
            geodetic: ecef_to_geodetic(position_ecef_m)?,
        })
    }
}

/// Which corrections a prediction applies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PredictionConfig {
    /// Satellites below this elevation (radians) are refused with
    /// [`GnssError::BelowElevationMask`].
    pub elevation_mask_rad: f64,
    /// Broadcast ionosphere parameters; `None` applies no ionospheric delay (dual-frequency
    /// or ionosphere-free measurements).
    pub ionosphere: Option<KlobucharParameters>,
    /// Apply the Saastamoinen standard-atmosphere troposphere.
    pub troposphere: bool,
}

impl PredictionConfig {
    /// A configuration with an elevation mask in degrees and both atmospheric models on.
    pub fn with_mask_deg(elevation_mask_deg: f64, ionosphere: KlobucharParameters) -> Self {
        Self {
            elevation_mask_rad: elevation_mask_deg.to_radians(),
            ionosphere: Some(ionosphere),
            troposphere: true,
        }
    }
}

/// A predicted pseudorange and pseudorange rate with the pieces they were built from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PredictedMeasurement {
    /// Satellite PRN.
    pub prn: u8,
    /// Predicted L1 C/A pseudorange, m:
    /// `geometric_range_m + clock_bias_m - satellite_clock_m + ionosphere_m + troposphere_m`.
    pub pseudorange_m: f64,
    /// Predicted pseudorange rate, m/s:
    /// `los . (v_sat - v_rx) + clock_drift_mps - c * satellite clock drift`.
    pub pseudorange_rate_mps: f64,
    /// Distance from the receiver at reception to the satellite at transmission, both in the
    /// Earth-fixed frame of the reception time (so it includes the Sagnac effect), m.
    pub geometric_range_m: f64,
    /// The Earth-rotation (Sagnac) part of `geometric_range_m`: rotated minus unrotated
    /// distance, m (|value| up to ~40 m).
    pub sagnac_m: f64,
    /// Unit vector from receiver to satellite in ECEF (reception-time frame). The pseudorange's
    /// gradient with respect to the receiver position is `-line_of_sight_ecef`.
    pub line_of_sight_ecef: Vec3<f64>,
    /// Satellite azimuth, radians clockwise from north.
    pub azimuth_rad: f64,
    /// Satellite elevation, radians.
    pub elevation_rad: f64,
    /// Satellite L1 clock offset times c, `c (dt_sv - T_GD)`, m.
    pub satellite_clock_m: f64,
    /// Ionospheric delay applied, m.
    pub ionosphere_m: f64,
    /// Tropospheric delay applied, m.
    pub troposphere_m: f64,
}

/// Rotate an ECEF vector about the z axis by the Earth's rotation during `travel_time_s`:
/// coordinates in the transmit-time frame become coordinates in the reception-time frame.
fn earth_rotation(v: Vec3<f64>, travel_time_s: f64) -> Vec3<f64> {
    let theta = GPS_OMEGA_E * travel_time_s;
    let (s, c) = (libm::sin(theta), libm::cos(theta));
    Vec3::new(c * v.x + s * v.y, -s * v.x + c * v.y, v.z)
}

/// Predict the L1 C/A pseudorange and its rate for one satellite.
///
/// `satellite` is the satellite's state at its transmit time (from
/// [`satellite_at_transmit_from_pseudorange`] or [`satellite_at_transmit_from_receiver`]),
/// given in the Earth-fixed frame of that time; this function rotates it into the frame of
/// the reception time using the travel time `range / c` (Sagnac correction). The ionosphere
/// is evaluated at the satellite state's time (0.07 s from reception: irrelevant for it).
///
/// The rate neglects the change of the travel time during the measurement (a relative effect
/// of `range_rate / c`, below 1 cm/s) and the Sagnac rotation rate (below 1 cm/s).
///
/// Errors: non-finite inputs, the satellite below the elevation mask
/// ([`GnssError::BelowElevationMask`]), or the receiver outside the troposphere model's height
/// range when the troposphere is enabled.
pub fn predict_measurement(
    receiver: &ReceiverEpoch,
    satellite: &SatelliteState,
    config: &PredictionConfig,
) -> Result<PredictedMeasurement, GnssError> {
    let sat_finite = satellite.position_ecef_m.is_finite()
        && satellite.velocity_ecef_mps.is_finite()
        && satellite.clock_bias_s.is_finite()
        && satellite.clock_drift_s_per_s.is_finite()
        && satellite.tgd_s.is_finite()
        && satellite.time_s.is_finite();
    if !(sat_finite && config.elevation_mask_rad.is_finite()) {
        return Err(GnssError::NonFinite);
    }
    let rx = receiver.position_ecef_m;
    let unrotated = (satellite.position_ecef_m - rx).norm();
    // Two passes: the travel time from the unrotated distance, then from the rotated one
    // (the second changes the rotation angle by < 1e-9 rad: converged).
    let mut travel = unrotated / SPEED_OF_LIGHT;
    let mut sat_pos = earth_rotation(satellite.position_ecef_m, travel);
    for _ in 0..2 {
        travel = (sat_pos - rx).norm() / SPEED_OF_LIGHT;
        sat_pos = earth_rotation(satellite.position_ecef_m, travel);
    }
    let sat_vel = earth_rotation(satellite.velocity_ecef_mps, travel);

    let look = look_angles(&receiver.geodetic, rx, sat_pos)?;
    if look.elevation_rad < config.elevation_mask_rad {
        return Err(GnssError::BelowElevationMask {
            elevation_rad: look.elevation_rad,
        });
    }
    let g = &receiver.geodetic;
    let line_of_sight = (sat_pos - rx).scale(1.0 / look.range_m);

    let ionosphere = match &config.ionosphere {
        Some(k) => k.delay_m(
            g.latitude_rad,
            g.longitude_rad,
            look.azimuth_rad,
            look.elevation_rad,
            satellite.time_s,
        )?,
        None => 0.0,
    };
    let troposphere = if config.troposphere {
        saastamoinen_delay(g.latitude_rad, g.height_m, look.elevation_rad)?
    } else {
        0.0
    };
    let satellite_clock = satellite.l1_clock_bias_m();
    let pseudorange =
        look.range_m + receiver.clock_bias_m - satellite_clock + ionosphere + troposphere;
    let rate = line_of_sight.dot(sat_vel - receiver.velocity_ecef_mps) + receiver.clock_drift_mps
        - SPEED_OF_LIGHT * satellite.clock_drift_s_per_s;
    Ok(PredictedMeasurement {
        prn: satellite.prn,
        pseudorange_m: pseudorange,
        pseudorange_rate_mps: rate,
        geometric_range_m: look.range_m,
        sagnac_m: look.range_m - unrotated,
        line_of_sight_ecef: line_of_sight,
        azimuth_rad: look.azimuth_rad,
        elevation_rad: look.elevation_rad,
        satellite_clock_m: satellite_clock,
        ionosphere_m: ionosphere,
        troposphere_m: troposphere,
    })
}

/// The satellite's state at the transmit time of a measured pseudorange.
///
/// By definition `pseudorange = c (receiver time of reception - satellite time of
/// transmission)`, so the satellite's clock read `t_sv = receive_time_s - pseudorange / c`
/// when it sent the signal, whatever the receiver clock error; the GPS transmit time is
/// `t = t_sv - dt_sv(t)` (IS-GPS-200 20.3.3.3.3.1), solved by fixed-point iteration (the
/// satellite clock drift is ~1e-11, so each pass gains 11 digits). `receive_time_s` is the
/// receiver's time tag (GPS seconds of week, receiver clock).
///
/// Errors: non-finite input, a pseudorange outside
/// [[`MIN_PSEUDORANGE_M`], [`MAX_PSEUDORANGE_M`]], or an ephemeris that cannot be evaluated.
pub fn satellite_at_transmit_from_pseudorange(
    ephemeris: &GpsEphemeris,
    receive_time_s: f64,
    pseudorange_m: f64,
) -> Result<SatelliteState, GnssError> {
    if !(receive_time_s.is_finite() && pseudorange_m.is_finite()) {
        return Err(GnssError::NonFinite);
    }
    if !(MIN_PSEUDORANGE_M..=MAX_PSEUDORANGE_M).contains(&pseudorange_m) {
        return Err(GnssError::ImplausiblePseudorange);
    }
    let satellite_time = receive_time_s - pseudorange_m / SPEED_OF_LIGHT;
    let mut t = satellite_time;
    for _ in 0..3 {
        let clock = ephemeris.evaluate(t)?.l1_clock_bias_s();
        t = satellite_time - clock;
    }
    ephemeris.evaluate(t)
}

/// The satellite's state at the transmit time of a signal received at true GPS time
/// `receive_time_s` by a receiver at `receiver_ecef_m`: solves `tau = |R(omega tau)
/// r_sat(t - tau) - r_rx| / c` by fixed-point iteration (contraction factor ~1e-5, the
/// satellite's speed over c). For simulation, or when no pseudorange is available.
///
/// Errors: non-finite input, an ephemeris that cannot be evaluated, or no convergence.
pub fn satellite_at_transmit_from_receiver(
    ephemeris: &GpsEphemeris,
    receive_time_s: f64,
    receiver_ecef_m: Vec3<f64>,
) -> Result<SatelliteState, GnssError> {
    if !(receive_time_s.is_finite() && receiver_ecef_m.is_finite()) {
        return Err(GnssError::NonFinite);
    }
    // 0.075 s is the typical GPS travel time: a start within 0.02 s of the answer.
    let mut travel = 0.075;
    for _ in 0..10 {
        let state = ephemeris.evaluate(receive_time_s - travel)?;
        let rotated = earth_rotation(state.position_ecef_m, travel);
        let next = (rotated - receiver_ecef_m).norm() / SPEED_OF_LIGHT;
        if (next - travel).abs() < 1e-12 {
            return ephemeris.evaluate(receive_time_s - next);
        }
        travel = next;
    }
    Err(GnssError::TravelTimeNoConvergence)
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::super::test_data::{
        geonet_navigation, geonet_observations, geonet_truth_ecef, prn3_toe_518400,
        rtklib_solutions,
    };
    use super::*;
    use crate::geodesy::{ecef_to_enu, geodetic_to_ecef, rotation_enu_to_ecef};
    use std::vec::Vec;

    fn no_atmosphere(mask_deg: f64) -> PredictionConfig {
        PredictionConfig {
            elevation_mask_rad: mask_deg.to_radians(),
            ionosphere: None,
            troposphere: false,
        }
    }

    fn station() -> Vec3<f64> {
        Vec3::from_array(geonet_truth_ecef())
    }

    /// The exact rotation agrees with the textbook first-order Sagnac term
    /// `omega_e (x_s y_r - y_s x_r) / c` (the form most single-point codes, RTKLIB's `geodist`
    /// among them, use) to well under a centimetre.
    #[test]
    fn sagnac_matches_first_order_formula() {
        let eph = prn3_toe_518400();
        let rx_pos = station();
        let rx = ReceiverEpoch::new(rx_pos, Vec3::zero(), 0.0, 0.0).unwrap();
        let sat = satellite_at_transmit_from_receiver(&eph, 518_400.0, rx_pos).unwrap();
        let p = predict_measurement(&rx, &sat, &no_atmosphere(-90.0)).unwrap();
        let s = sat.position_ecef_m;
        let linear = GPS_OMEGA_E * (s.x * rx_pos.y - s.y * rx_pos.x) / SPEED_OF_LIGHT;
        assert!(
            (p.sagnac_m - linear).abs() < 5e-3,
            "{} vs {}",
            p.sagnac_m,
            linear
        );
        assert!(
            p.sagnac_m.abs() > 1.0,
            "this geometry has a sizeable Sagnac term"
        );
        // Without atmosphere or clocks the pseudorange is geometry minus the satellite clock.
        assert!((p.pseudorange_m - (p.geometric_range_m - p.satellite_clock_m)).abs() < 1e-9);
        // The line of sight is a unit vector pointing at the (rotated) satellite.
        assert!((p.line_of_sight_ecef.norm() - 1.0).abs() < 1e-12);
    }

    /// The predicted rate is the time derivative of the predicted pseudorange: central
    /// differences over +-0.5 s of a full re-prediction (new transmit time, new receiver
    /// position, new clock) for a receiver flying at 50 m/s with a drifting clock.
    #[test]
    fn pseudorange_rate_matches_finite_difference() {
        let nav = geonet_navigation();
        let config = PredictionConfig::with_mask_deg(0.0, nav.klobuchar);
        let g = crate::geodesy::Geodetic::from_degrees(35.16, 139.61, 500.0);
        let base = geodetic_to_ecef(&g).unwrap();
        let r = rotation_enu_to_ecef(g.latitude_rad, g.longitude_rad);
        let velocity = r.mul_vec(Vec3::new(30.0, -40.0, 2.0));
        let (bias0, drift) = (1234.5, -17.25);
        let t0 = 519_000.0;
        let predict_at = |dt: f64, prn: u8| {
            let pos = base + velocity.scale(dt);
            let rx = ReceiverEpoch::new(pos, velocity, bias0 + drift * dt, drift).unwrap();
            let eph = nav.nearest(prn, t0).unwrap();
            let sat = satellite_at_transmit_from_receiver(eph, t0 + dt, pos).unwrap();
            predict_measurement(&rx, &sat, &config)
        };
        let mut checked = 0;
        let mut worst: f64 = 0.0;
        for prn in [3u8, 7, 8, 11, 19, 20, 24, 28] {
            let Ok(p0) = predict_at(0.0, prn) else {
                continue;
            };
            let plus = predict_at(0.5, prn).unwrap();
            let minus = predict_at(-0.5, prn).unwrap();
            // Atmospheric delays change by < 1e-4 m/s; remove them to compare geometry+clocks.
            let strip =
                |p: &PredictedMeasurement| p.pseudorange_m - p.ionosphere_m - p.troposphere_m;
            let fd = (strip(&plus) - strip(&minus)) / 1.0;
            let err = (fd - p0.pseudorange_rate_mps).abs();
            worst = worst.max(err);
            // The neglected travel-time rate terms are bounded by 1 cm/s; measured: 1.5 mm/s.
            assert!(
                err < 0.005,
                "PRN {prn}: fd {fd} vs {}",
                p0.pseudorange_rate_mps
            );
            assert!(p0.pseudorange_rate_mps.abs() < 1000.0);
            checked += 1;
        }
        assert!(checked >= 5, "only {checked} satellites visible");
        assert!(worst > 0.0);
    }

    /// A pseudorange synthesised from the geometric travel time maps back to the same transmit
    /// time through the pseudorange-based helper, even with a large receiver clock offset.
    #[test]
    fn both_transmit_time_helpers_agree() {
        let eph = prn3_toe_518400();
        let rx_pos = station();
        let bias = 2.5e5; // ~0.83 ms receiver clock offset
        let t_true = 518_460.0;
        let sat = satellite_at_transmit_from_receiver(&eph, t_true, rx_pos).unwrap();
        let rx = ReceiverEpoch::new(rx_pos, Vec3::zero(), bias, 0.0).unwrap();
        let p = predict_measurement(&rx, &sat, &no_atmosphere(-90.0)).unwrap();
        let receiver_time_tag = t_true + bias / SPEED_OF_LIGHT;
        let back = satellite_at_transmit_from_pseudorange(&eph, receiver_time_tag, p.pseudorange_m)
            .unwrap();
        assert!((back.time_s - sat.time_s).abs() < 1e-9);
        assert!((back.position_ecef_m - sat.position_ecef_m).norm() < 1e-5);
        // Travel time is the familiar 65-90 ms.
        let tau = t_true - sat.time_s;
        assert!(tau > 0.064 && tau < 0.09, "{tau}");
    }

    #[test]
    fn bad_inputs_and_mask_are_error_values() {
        let eph = prn3_toe_518400();
        let rx_pos = station();
        assert_eq!(
            ReceiverEpoch::new(Vec3::new(f64::NAN, 0.0, 0.0), Vec3::zero(), 0.0, 0.0),
            Err(GnssError::NonFinite)
        );
        assert_eq!(
            ReceiverEpoch::new(rx_pos, Vec3::zero(), f64::INFINITY, 0.0),
            Err(GnssError::NonFinite)
        );
        let rx = ReceiverEpoch::new(rx_pos, Vec3::zero(), 0.0, 0.0).unwrap();
        let mut sat = satellite_at_transmit_from_receiver(&eph, 518_400.0, rx_pos).unwrap();
        let p = predict_measurement(&rx, &sat, &no_atmosphere(0.0)).unwrap();
        // A mask just above the satellite's elevation rejects it, with the elevation reported.
        let above = no_atmosphere(p.elevation_rad.to_degrees() + 0.1);
        match predict_measurement(&rx, &sat, &above) {
            Err(GnssError::BelowElevationMask { elevation_rad }) => {
                assert!((elevation_rad - p.elevation_rad).abs() < 1e-12)
            }
            other => panic!("expected mask error, got {other:?}"),
        }
        sat.clock_drift_s_per_s = f64::NAN;
        assert_eq!(
            predict_measurement(&rx, &sat, &no_atmosphere(0.0)),
            Err(GnssError::NonFinite)
        );
        assert_eq!(
            satellite_at_transmit_from_pseudorange(&eph, 518_400.0, f64::NAN),
            Err(GnssError::NonFinite)
        );
        assert_eq!(
            satellite_at_transmit_from_pseudorange(&eph, 518_400.0, 1.0e5),
            Err(GnssError::ImplausiblePseudorange)
        );
        assert_eq!(
            satellite_at_transmit_from_receiver(&eph, f64::NAN, rx_pos),
            Err(GnssError::NonFinite)
        );
        assert!(matches!(
            satellite_at_transmit_from_receiver(&eph, 518_400.0 + 10_000.0, rx_pos),
            Err(GnssError::EphemerisOutOfFit { .. })
        ));
    }

    /// Solve the 4x4 normal equations of a single-point fix (Gaussian elimination with partial
    /// pivoting; test helper).
    fn solve4(mut a: [[f64; 4]; 4], mut b: [f64; 4]) -> [f64; 4] {
        for col in 0..4 {
            let pivot = (col..4)
                .max_by(|&i, &j| a[i][col].abs().partial_cmp(&a[j][col].abs()).unwrap())
                .unwrap();
            a.swap(col, pivot);
            b.swap(col, pivot);
            for row in col + 1..4 {
                let f = a[row][col] / a[col][col];
                let pivot_row = a[col];
                for (target, source) in a[row].iter_mut().zip(pivot_row.iter()).skip(col) {
                    *target -= f * source;
                }
                b[row] -= f * b[col];
            }
        }
        let mut x = [0.0; 4];
        for row in (0..4).rev() {
            let s: f64 = (row + 1..4).map(|k| a[row][k] * x[k]).sum();
            x[row] = (b[row] - s) / a[row][row];
        }
        x
    }

    /// Unweighted least-squares single-point position from one epoch of C1 pseudoranges,
    /// starting at the Earth's centre: plain geometry until the fix is within 1 km (the
    /// geodetic frame, mask and atmosphere mean nothing far from the surface), then the full
    /// prediction model. Returns (ECEF position, clock bias m, satellites used).
    fn single_point(
        nav: &super::super::test_data::Navigation,
        epoch: &super::super::test_data::ObservationEpoch,
        config: &PredictionConfig,
    ) -> (Vec3<f64>, f64, usize) {
        let sats: Vec<(f64, SatelliteState)> = epoch
            .c1
            .iter()
            .map(|&(prn, pr)| {
                let eph = nav.nearest(prn, epoch.time_s).unwrap();
                (
                    pr,
                    satellite_at_transmit_from_pseudorange(eph, epoch.time_s, pr).unwrap(),
                )
            })
            .collect();
        let mut x = [0.0f64; 4];
        let mut used = 0;
        let mut geometry_only = true;
        for _ in 0..30 {
            let pos = Vec3::new(x[0], x[1], x[2]);
            let mut ata = [[0.0; 4]; 4];
            let mut atb = [0.0; 4];
            used = 0;
            let near_centre = geometry_only;
            for (pr, sat) in &sats {
                // Far from the surface the geodetic frame is meaningless: plain geometry first.
                let (row, residual) = if near_centre {
                    let d = sat.position_ecef_m - pos;
                    let los = d.scale(1.0 / d.norm());
                    (los, pr - (d.norm() + x[3] - sat.l1_clock_bias_m()))
                } else {
                    let rx = ReceiverEpoch::new(pos, Vec3::zero(), x[3], 0.0).unwrap();
                    match predict_measurement(&rx, sat, config) {
                        Ok(p) => (p.line_of_sight_ecef, pr - p.pseudorange_m),
                        Err(GnssError::BelowElevationMask { .. }) => continue,
                        Err(e) => panic!("prediction failed: {e}"),
                    }
                };
                let h = [-row.x, -row.y, -row.z, 1.0];
                for i in 0..4 {
                    for j in 0..4 {
                        ata[i][j] += h[i] * h[j];
                    }
                    atb[i] += h[i] * residual;
                }
                used += 1;
            }
            assert!(used >= 4);
            let dx = solve4(ata, atb);
            for i in 0..4 {
                x[i] += dx[i];
            }
            let step = (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]).sqrt();
            if geometry_only && step < 1e3 {
                geometry_only = false;
            } else if !geometry_only && step < 1e-4 {
                break;
            }
        }
        (Vec3::new(x[0], x[1], x[2]), x[3], used)
    }

    fn enu_error(estimate: Vec3<f64>) -> Vec3<f64> {
        let truth = station();
        let g = ecef_to_geodetic(truth).unwrap();
        ecef_to_enu(estimate - truth, g.latitude_rad, g.longitude_rad)
    }

    /// End-to-end oracle: the ephemeris, satellite clock, relativistic and group-delay terms,
    /// Sagnac, Klobuchar and Saastamoinen together must put a plain least-squares fix from the
    /// first epoch's C1 pseudoranges within 10 m of the surveyed station, and near RTKLIB's
    /// own solution for that epoch (spp_brdc_saas_0759.pos: 35.160874723, 139.613828338,
    /// 70.5181 m; RTKLIB weights by elevation, this fix does not, so metres, not millimetres).
    #[test]
    fn single_point_fix_from_real_pseudoranges_lands_on_the_station() {
        let nav = geonet_navigation();
        let obs = geonet_observations();
        let config = PredictionConfig::with_mask_deg(15.0, nav.klobuchar);
        let (pos, clock, used) = single_point(&nav, &obs[0], &config);
        let err = enu_error(pos);
        std::println!("first epoch: {used} sats, ENU error {err:?} m, clock {clock} m");
        assert!(err.norm() < 10.0, "fix is {} m from truth", err.norm());
        assert_eq!(used, 7, "RTKLIB used 7 satellites above 15 deg");
        let rtklib = geodetic_to_ecef(&crate::geodesy::Geodetic::from_degrees(
            35.160874723,
            139.613828338,
            70.5181,
        ))
        .unwrap();
        let to_rtklib = (pos - rtklib).norm();
        std::println!("distance to RTKLIB's fix: {to_rtklib} m");
        assert!(to_rtklib < 1.0, "{to_rtklib} m from RTKLIB");
    }

    /// All 120 epochs: the atmospheric corrections must make the fix better (they have the
    /// right sign and size), and the statistics must be of RTKLIB's order (its README figures:
    /// horizontal RMS 1.23 m, vertical RMS 2.14 m with corrections; vertical RMS 15.5 m
    /// without).
    #[test]
    fn whole_hour_statistics_match_rtklib_order_of_magnitude() {
        let nav = geonet_navigation();
        let obs = geonet_observations();
        let corrected = PredictionConfig::with_mask_deg(15.0, nav.klobuchar);
        let bare = no_atmosphere(15.0);
        let stats = |config: &PredictionConfig| {
            let (mut h2, mut v2) = (0.0, 0.0);
            for epoch in &obs {
                let e = enu_error(single_point(&nav, epoch, config).0);
                h2 += e.x * e.x + e.y * e.y;
                v2 += e.z * e.z;
            }
            let n = obs.len() as f64;
            ((h2 / n).sqrt(), (v2 / n).sqrt())
        };
        let (h_rms, v_rms) = stats(&corrected);
        let (h_bare, v_bare) = stats(&bare);
        std::println!(
            "corrected: horizontal RMS {h_rms:.2} m, vertical RMS {v_rms:.2} m; \
             uncorrected: {h_bare:.2} m, {v_bare:.2} m"
        );
        assert!(h_rms < 3.0 && v_rms < 5.0);
        // Epoch by epoch against RTKLIB's solutions (it kept 115 of the 120 epochs).
        let mut distances: Vec<f64> = rtklib_solutions()
            .iter()
            .map(|&(t, lat, lon, h)| {
                let epoch = obs
                    .iter()
                    .find(|e| (e.time_s - t).abs() < 0.5)
                    .expect("RTKLIB epoch in the observation file");
                let ours = single_point(&nav, epoch, &corrected).0;
                let theirs = geodetic_to_ecef(&crate::geodesy::Geodetic::from_degrees(lat, lon, h));
                (ours - theirs.unwrap()).norm()
            })
            .collect();
        distances.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let median = distances[distances.len() / 2];
        let worst = distances[distances.len() - 1];
        std::println!(
            "distance to RTKLIB over {} epochs: median {median:.3} m, worst {worst:.3} m",
            distances.len()
        );
        assert!(median < 0.5, "median distance to RTKLIB {median} m");
        assert!(worst < 2.0, "worst distance to RTKLIB {worst} m");
        assert!(
            v_bare > 8.0,
            "without atmosphere the height is biased by metres"
        );
        assert!(v_rms < v_bare / 2.0);
    }
}
