//! Importers into navsynth's replay log (navlog, `docs/replay-log.md`, `nav_runtime::log`) and
//! back: the GNSS epochs of any source become navlog GNSS records (satellite-state entries),
//! and the GNSS and truth records of any navlog (an import, a simulated flight written by
//! nav-sim) become [`GnssEpoch`]s for the GNSS-only replay.
//!
//! Gaps of navlog version 1 for GNSS-only logs, handled here: a satellite entry carries a PRN
//! (`u8`) but no constellation, so multi-GNSS epochs read back as `G` + number (fault
//! exclusion works on indices and is unaffected; reports name the wrong system); there is no
//! field for a receiver-reported pseudorange sigma; and no INS state exists for a receiver
//! without IMU, so the header's INS block holds the first fix at rest with identity attitude.

use crate::measurement::{GnssEpoch, SatelliteId, SatelliteMeasurement, SkippedMeasurement};
use crate::time::GpsTime;
use nav_runtime::geodesy::{ecef_to_geodetic, geodetic_to_ecef, Geodetic};
use nav_runtime::gnss::{satellite_at_transmit_from_pseudorange, PredictionConfig};
use nav_runtime::ins::{InsInit, SensorCompensation};
use nav_runtime::landmarks::LandmarkMode;
use nav_runtime::log::{Header, LogReader, LogWriter, Record, SatelliteRecord, SatelliteSource};
use nav_runtime::math::{Mat3, Vec3};
use nav_runtime::quat::Quat;

/// The navlog of `epochs`: a header with `origin_ecef` (a first fix), the clock and the
/// prediction settings, then one GNSS record per epoch, log time = GPS time since the first
/// epoch.
pub fn write_gnss_log(
    epochs: &[GnssEpoch],
    origin_ecef: Vec3<f64>,
    prediction: PredictionConfig,
    pseudorange_sigma_m: f64,
) -> Result<Vec<u8>, String> {
    let t0 = epochs
        .first()
        .map(|e| e.time)
        .ok_or("no GNSS epoch to write")?;
    let g = ecef_to_geodetic(origin_ecef).map_err(|e| format!("origin: {e:?}"))?;
    let header = Header {
        origin_ecef,
        ins_init: InsInit {
            time: 0.0,
            latitude: g.latitude_rad,
            longitude: g.longitude_rad,
            height: g.height_m,
            velocity_enu: Vec3::zero(),
            attitude: Quat::identity(),
            compensation: SensorCompensation {
                gyro_bias: Vec3::zero(),
                gyro_scale: Vec3::zero(),
                accel_bias: Vec3::zero(),
                accel_scale: Vec3::zero(),
            },
        },
        clock: (0.0, 0.0),
        clock_sigma: None,
        prediction,
        pseudorange_sigma_m,
        pseudorange_rate_sigma_mps: 0.1,
        landmark_mode: LandmarkMode::MapBuilding,
        camera_to_body: Mat3::identity(),
        flat_terrain_height_m: None,
    };
    let mut w = LogWriter::new(Vec::new(), &header).map_err(|e| e.to_string())?;
    for e in epochs {
        let sats: Vec<SatelliteRecord> = e
            .satellites
            .iter()
            .map(|s| SatelliteRecord {
                source: SatelliteSource::State(s.satellite),
                pseudorange_m: s.pseudorange_m,
                pseudorange_rate_mps: s.pseudorange_rate_mps,
            })
            .collect();
        let week = u16::try_from(e.time.week())
            .map_err(|_| format!("GPS week {} beyond u16", e.time.week()))?;
        w.gnss(e.time.0 - t0.0, week, e.time.time_of_week(), &sats)
            .map_err(|e| e.to_string())?;
    }
    Ok(w.finish())
}

/// A navlog's GNSS content.
#[derive(Clone, Debug, PartialEq)]
pub struct GnssLog {
    /// The header.
    pub header: Header,
    /// GNSS epochs (ephemeris entries evaluated at their transmit time).
    pub epochs: Vec<GnssEpoch>,
    /// Truth records as (GPS time, ECEF position), when the log has them (log time mapped to
    /// GPS time through the first GNSS record).
    pub truth: Vec<(GpsTime, Vec3<f64>)>,
    /// Satellites whose ephemeris could not be evaluated.
    pub skipped: Vec<SkippedMeasurement>,
    /// Records that could not be decoded (index, message): the reader went on.
    pub bad_records: Vec<String>,
    /// Records of other kinds (IMU, camera, altimeter) this GNSS-only replay does not use.
    pub unused_records: usize,
}

/// Read the GNSS epochs and truth of a navlog.
pub fn read_gnss_log(bytes: &[u8]) -> Result<GnssLog, String> {
    let reader = LogReader::new(bytes).map_err(|e| e.to_string())?;
    let header = *reader.header();
    let mut out = GnssLog {
        header,
        epochs: Vec::new(),
        truth: Vec::new(),
        skipped: Vec::new(),
        bad_records: Vec::new(),
        unused_records: 0,
    };
    let mut offset: Option<f64> = None;
    let mut pending_truth = Vec::new();
    for record in reader {
        match record {
            Err(e) => out.bad_records.push(e.to_string()),
            Ok(Record::Gnss(g)) => {
                let time = GpsTime::from_week_tow(u32::from(g.week), g.tow_s);
                offset.get_or_insert(time.0 - g.time_s);
                let mut satellites = Vec::with_capacity(g.len());
                for s in g.satellites() {
                    let id = SatelliteId {
                        system: 'G',
                        number: u16::from(s.source.prn()),
                    };
                    let state = match s.source {
                        SatelliteSource::State(state) => Ok(state),
                        SatelliteSource::Ephemeris(eph) => {
                            satellite_at_transmit_from_pseudorange(&eph, g.tow_s, s.pseudorange_m)
                        }
                    };
                    match state {
                        Ok(satellite) => satellites.push(SatelliteMeasurement {
                            id,
                            satellite,
                            pseudorange_m: s.pseudorange_m,
                            pseudorange_rate_mps: s.pseudorange_rate_mps,
                            reported_sigma_m: None,
                        }),
                        Err(e) => out.skipped.push(SkippedMeasurement {
                            time,
                            id,
                            reason: e.to_string(),
                        }),
                    }
                }
                out.epochs.push(GnssEpoch { time, satellites });
            }
            Ok(Record::Truth(t)) => {
                let g = Geodetic {
                    latitude_rad: t.latitude_rad,
                    longitude_rad: t.longitude_rad,
                    height_m: t.height_m,
                };
                if let Ok(p) = geodetic_to_ecef(&g) {
                    pending_truth.push((t.time_s, p));
                }
            }
            Ok(_) => out.unused_records += 1,
        }
    }
    if let Some(offset) = offset {
        out.truth = pending_truth
            .into_iter()
            .map(|(t, p)| (GpsTime(t + offset), p))
            .collect();
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rinex::{
        epochs::gnss_epochs, nav::read_navigation, obs::read_observations, test_files::geonet,
    };

    /// GEONET through navlog and back: the same epochs, bit for bit (the format stores f64).
    #[test]
    fn rinex_import_round_trips_through_navlog() {
        let obs = read_observations(&geonet("07590920.05o")).unwrap();
        let nav = read_navigation(&geonet("07590920.05n")).unwrap();
        let (epochs, _) = gnss_epochs(&obs, &nav);
        let config = PredictionConfig::with_mask_deg(15.0, nav.klobuchar.unwrap());
        let origin = Vec3::from_array(obs.approx_position_ecef.unwrap());
        let bytes = write_gnss_log(&epochs, origin, config, 3.0).unwrap();
        let back = read_gnss_log(&bytes).unwrap();
        assert_eq!(back.epochs, epochs);
        assert_eq!(back.header.prediction, config);
        assert!(back.bad_records.is_empty() && back.skipped.is_empty());
        // A truncated log keeps the complete records and reports the cut.
        let cut = read_gnss_log(&bytes[..bytes.len() - 10]).unwrap();
        assert_eq!(cut.epochs.len(), epochs.len() - 1);
        assert_eq!(cut.bad_records.len(), 1);
        assert!(read_gnss_log(b"NOTALOG").is_err());
    }
}
