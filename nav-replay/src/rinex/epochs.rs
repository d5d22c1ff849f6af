//! RINEX observations + navigation to [`GnssEpoch`]s: each GPS C/A pseudorange gets its
//! satellite's state at transmit time from the nearest healthy broadcast ephemeris; a missing
//! or stale ephemeris is a counted, reported skip.

use super::nav::{EphemerisLookup, Navigation};
use super::obs::Observations;
use crate::measurement::{
    GnssEpoch, SatelliteId, SatelliteMeasurement, SkippedMeasurement, GPS_L1_WAVELENGTH_M,
};
use nav_runtime::gnss::satellite_at_transmit_from_pseudorange;

/// The epochs of `obs` with satellite states from `nav`, and what had to be skipped.
pub fn gnss_epochs(
    obs: &Observations,
    nav: &Navigation,
) -> (Vec<GnssEpoch>, Vec<SkippedMeasurement>) {
    let mut epochs = Vec::with_capacity(obs.epochs.len());
    let mut skipped = Vec::new();
    for e in &obs.epochs {
        let tow = e.time.time_of_week();
        let mut satellites = Vec::with_capacity(e.satellites.len());
        for s in &e.satellites {
            let id = SatelliteId {
                system: 'G',
                number: u16::from(s.prn),
            };
            let skip = |reason: String| SkippedMeasurement {
                time: e.time,
                id,
                reason,
            };
            let record = match nav.select(s.prn, e.time) {
                Ok(r) => r,
                Err(EphemerisLookup::NoRecord) => {
                    skipped.push(skip("no ephemeris in the navigation file".into()));
                    continue;
                }
                Err(EphemerisLookup::NoneInFit { nearest_s }) => {
                    skipped.push(skip(format!(
                        "no healthy ephemeris within 2 h (nearest {nearest_s:.0} s away)"
                    )));
                    continue;
                }
            };
            match satellite_at_transmit_from_pseudorange(&record.ephemeris, tow, s.pseudorange_m) {
                Ok(satellite) => satellites.push(SatelliteMeasurement {
                    id,
                    satellite,
                    pseudorange_m: s.pseudorange_m,
                    pseudorange_rate_mps: s.doppler_hz.map(|d| -d * GPS_L1_WAVELENGTH_M),
                    reported_sigma_m: None,
                }),
                Err(err) => skipped.push(skip(format!("satellite state: {err}"))),
            }
        }
        epochs.push(GnssEpoch {
            time: e.time,
            satellites,
        });
    }
    (epochs, skipped)
}

#[cfg(test)]
mod tests {
    use super::super::nav::read_navigation;
    use super::super::obs::read_observations;
    use super::super::test_files::geonet;
    use super::*;
    use crate::spp::single_point_fix;
    use nav_runtime::geodesy::{ecef_to_enu, ecef_to_geodetic};
    use nav_runtime::gnss::PredictionConfig;
    use nav_runtime::math::Vec3;

    /// The GEONET hour: every C1 pseudorange gets a satellite (the file pair is complete), and
    /// the first epoch's single-point fix lands within 10 m of the surveyed station and within
    /// 1 m of RTKLIB's fix for that epoch (35.160874723, 139.613828338, 70.5181 m).
    #[test]
    fn geonet_epochs_and_first_fix() {
        let obs = read_observations(&geonet("07590920.05o")).unwrap();
        let mut nav = read_navigation(&geonet("07590920.05n")).unwrap();
        let (epochs, skipped) = gnss_epochs(&obs, &nav);
        assert_eq!(epochs.len(), 120);
        assert!(skipped.is_empty(), "{skipped:?}");
        let config = PredictionConfig::with_mask_deg(15.0, nav.klobuchar.unwrap());
        let fix = single_point_fix(&epochs[0], Vec3::zero(), &config).unwrap();
        let truth = Vec3::new(-3976219.2580, 3382371.4347, 3652511.3469);
        let g = ecef_to_geodetic(truth).unwrap();
        let enu = ecef_to_enu(fix.position_ecef - truth, g.latitude_rad, g.longitude_rad);
        assert!(enu.norm() < 10.0, "{enu:?}");
        let rtklib = nav_runtime::geodesy::geodetic_to_ecef(
            &nav_runtime::geodesy::Geodetic::from_degrees(35.160874723, 139.613828338, 70.5181),
        )
        .unwrap();
        assert!((fix.position_ecef - rtklib).norm() < 1.0);
        assert_eq!(fix.used, 7);
        // Without PRN 3's records, its measurements are reported, not silently lost.
        nav.ephemerides.retain(|r| r.ephemeris.prn != 3);
        let (_, skipped) = gnss_epochs(&obs, &nav);
        let prn3 = obs
            .epochs
            .iter()
            .filter(|e| e.satellites.iter().any(|s| s.prn == 3))
            .count();
        assert_eq!(skipped.len(), prn3);
        assert!(skipped[0].reason.contains("no ephemeris"));
        assert_eq!(skipped[0].id.to_string(), "G03");
    }
}
