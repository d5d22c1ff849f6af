//! Importers for the Android GNSS logs of the Google Smartphone Decimeter Challenge: the 2021
//! "derived" CSV (`*_derived.csv`: one row per signal with the satellite's ECEF position,
//! velocity and clock at transmit time, the raw pseudorange and the delays the organisers
//! computed) and its ground-truth CSV (`*_ground_truth.csv`), and the 2022 `device_gnss.csv`
//! (the phone's raw `GnssMeasurement` fields, pseudorange rates among them, with the same
//! satellite states and delays) and its `ground_truth.csv`.
//!
//! The pseudorange the solver gets is `rawPrM - isrbM - ionoDelayM - tropoDelayM` with the
//! satellite clock `satClkBiasM` in the satellite state, i.e. the challenge's own correction
//! `rawPrM + satClkBiasM - isrbM - ionoDelayM - tropoDelayM`; so the replay of these logs runs
//! with the runtime's atmosphere models off. One signal per satellite is used, the one in the
//! L1/E1/B1/G1 band; the others (L5, E5a) are counted as skipped. The file carries no Doppler,
//! so there are no pseudorange rates.

use crate::measurement::{GnssEpoch, SatelliteId, SatelliteMeasurement, SkippedMeasurement};
use crate::time::GpsTime;
use nav_runtime::gnss::{SatelliteState, SPEED_OF_LIGHT};
use nav_runtime::math::Vec3;
use std::path::Path;

/// What the importer read.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AndroidLog {
    /// Epochs in time order.
    pub epochs: Vec<GnssEpoch>,
    /// Signals not used, with the reason.
    pub skipped: Vec<SkippedMeasurement>,
    /// Rows whose epoch time was earlier than the previous epoch's (skipped), by line.
    pub out_of_order_lines: Vec<usize>,
}

const COLUMNS: [&str; 15] = [
    "millisSinceGpsEpoch",
    "constellationType",
    "svid",
    "signalType",
    "xSatPosM",
    "ySatPosM",
    "zSatPosM",
    "xSatVelMps",
    "ySatVelMps",
    "zSatVelMps",
    "satClkBiasM",
    "satClkDriftMps",
    "rawPrM",
    "rawPrUncM",
    "isrbM",
];
const DELAY_COLUMNS: [&str; 2] = ["ionoDelayM", "tropoDelayM"];

/// The RINEX system letter of an Android `constellationType` (GnssStatus constants).
fn system_of(constellation: i64) -> Option<char> {
    Some(match constellation {
        1 => 'G',
        2 => 'S',
        3 => 'R',
        4 => 'J',
        5 => 'C',
        6 => 'E',
        7 => 'I',
        _ => return None,
    })
}

/// Whether a `signalType` is the satellite's first-band (L1/E1/B1/G1) signal.
fn first_band(signal: &str) -> bool {
    matches!(
        signal,
        "GPS_L1" | "GAL_E1" | "BDS_B1I" | "GLO_G1" | "QZS_J1" | "SBS_L1"
    )
}

fn csv_error(path: &Path, line: usize, message: impl std::fmt::Display) -> String {
    format!("{}:{line}: {message}", path.display())
}

/// Read a `*_derived.csv` file.
pub fn read_derived(path: &Path) -> Result<AndroidLog, String> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| csv_error(path, 0, e))?;
    let headers = reader.headers().map_err(|e| csv_error(path, 1, e))?.clone();
    let find = |name: &str| {
        headers.iter().position(|h| h == name).ok_or_else(|| {
            csv_error(
                path,
                1,
                format!("no column `{name}`: is this a Decimeter Challenge 2021 *_derived.csv?"),
            )
        })
    };
    let cols: Vec<usize> = COLUMNS.iter().map(|c| find(c)).collect::<Result<_, _>>()?;
    let delays: Vec<usize> = DELAY_COLUMNS
        .iter()
        .map(|c| find(c))
        .collect::<Result<_, _>>()?;
    let mut log = AndroidLog::default();
    let mut current: Option<GnssEpoch> = None;
    for (k, record) in reader.records().enumerate() {
        let line = k + 2;
        let record =
            record.map_err(|e| csv_error(path, line, format!("{e}: truncated or corrupt row")))?;
        let text = |i: usize| record.get(i).unwrap_or("");
        let num = |i: usize, name: &str| -> Result<f64, String> {
            let t = text(i);
            let v: f64 = t
                .parse()
                .map_err(|_| csv_error(path, line, format!("`{name}` = {t:?} is not a number")))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(csv_error(
                    path,
                    line,
                    format!("`{name}` = {t:?} is not finite"),
                ))
            }
        };
        let v: Vec<f64> = cols
            .iter()
            .zip(COLUMNS)
            .filter(|(_, name)| *name != "signalType")
            .map(|(&i, name)| num(i, name))
            .collect::<Result<_, _>>()?;
        // v: millis, constellation, svid, pos xyz, vel xyz, clk, drift, pr, unc, isrb.
        let time = GpsTime(v[0] / 1000.0);
        let signal = text(cols[3]);
        let number = v[2] as u16;
        let Some(system) = system_of(v[1] as i64) else {
            return Err(csv_error(
                path,
                line,
                format!("unknown constellationType {}", v[1]),
            ));
        };
        let id = SatelliteId { system, number };
        if current.as_ref().is_some_and(|e| e.time != time) {
            let done = current.take().expect("checked");
            log.epochs.push(done);
        }
        if let Some(last) = log.epochs.last() {
            if current.is_none() && time.0 <= last.time.0 {
                log.out_of_order_lines.push(line);
                continue;
            }
        }
        let epoch = current.get_or_insert_with(|| GnssEpoch {
            time,
            satellites: Vec::new(),
        });
        if !first_band(signal) {
            log.skipped.push(SkippedMeasurement {
                time,
                id,
                reason: format!("{signal}: only the L1-band signal is used"),
            });
            continue;
        }
        let delay: f64 = delays
            .iter()
            .zip(DELAY_COLUMNS)
            .map(|(&i, name)| num(i, name))
            .sum::<Result<f64, String>>()?;
        let satellite = SatelliteState {
            prn: number.min(255) as u8,
            time_s: time.time_of_week() - v[11] / SPEED_OF_LIGHT,
            position_ecef_m: Vec3::new(v[3], v[4], v[5]),
            velocity_ecef_mps: Vec3::new(v[6], v[7], v[8]),
            clock_bias_s: v[9] / SPEED_OF_LIGHT,
            clock_drift_s_per_s: v[10] / SPEED_OF_LIGHT,
            relativistic_s: 0.0,
            tgd_s: 0.0,
        };
        epoch.satellites.push(SatelliteMeasurement {
            id,
            satellite,
            pseudorange_m: v[11] - v[13] - delay,
            pseudorange_rate_mps: None,
            reported_sigma_m: Some(v[12]),
        });
    }
    log.epochs.extend(current);
    Ok(log)
}

/// Columns of a 2022 `device_gnss.csv` the importer reads.
const DEVICE_COLUMNS: [&str; 20] = [
    "MessageType",
    "utcTimeMillis",
    "ArrivalTimeNanosSinceGpsEpoch",
    "ConstellationType",
    "Svid",
    "SignalType",
    "RawPseudorangeMeters",
    "RawPseudorangeUncertaintyMeters",
    "PseudorangeRateMetersPerSecond",
    "SvPositionXEcefMeters",
    "SvPositionYEcefMeters",
    "SvPositionZEcefMeters",
    "SvVelocityXEcefMetersPerSecond",
    "SvVelocityYEcefMetersPerSecond",
    "SvVelocityZEcefMetersPerSecond",
    "SvClockBiasMeters",
    "SvClockDriftMetersPerSecond",
    "IsrbMeters",
    "IonosphericDelayMeters",
    "TroposphericDelayMeters",
];

/// Read a Decimeter Challenge 2022 `device_gnss.csv` (`Raw` rows).
///
/// As for the 2021 files, the pseudorange is `RawPseudorangeMeters - IsrbMeters -
/// IonosphericDelayMeters - TroposphericDelayMeters` with the satellite clock in the satellite
/// state, and one L1-band signal per satellite is used. `PseudorangeRateMetersPerSecond` (from
/// Doppler; it still holds both clocks' drifts, as the runtime's rate model expects) becomes the
/// pseudorange rate. Rows without a pseudorange (signals the phone listed but did not track)
/// are skipped and counted. The epoch time is the row's `ArrivalTimeNanosSinceGpsEpoch`;
/// `utcTimeMillis` groups the rows into epochs.
pub fn read_device_gnss(path: &Path) -> Result<AndroidLog, String> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| csv_error(path, 0, e))?;
    let headers = reader.headers().map_err(|e| csv_error(path, 1, e))?.clone();
    let col: Vec<usize> = DEVICE_COLUMNS
        .iter()
        .map(|name| {
            headers.iter().position(|h| h == *name).ok_or_else(|| {
                csv_error(
                    path,
                    1,
                    format!(
                        "no column `{name}`: is this a Decimeter Challenge 2022 device_gnss.csv?"
                    ),
                )
            })
        })
        .collect::<Result<_, _>>()?;
    let mut log = AndroidLog::default();
    let mut current: Option<(String, GnssEpoch)> = None;
    for (k, record) in reader.records().enumerate() {
        let line = k + 2;
        let record =
            record.map_err(|e| csv_error(path, line, format!("{e}: truncated or corrupt row")))?;
        let text = |c: usize| record.get(col[c]).unwrap_or("").trim();
        let num = |c: usize| -> Result<f64, String> {
            let t = text(c);
            t.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    csv_error(
                        path,
                        line,
                        format!("`{}` = {t:?} is not a finite number", DEVICE_COLUMNS[c]),
                    )
                })
        };
        if text(0) != "Raw" {
            continue; // other message kinds carry no measurement
        }
        let epoch_key = text(1).to_owned();
        let constellation = num(3)?;
        let Some(system) = system_of(constellation as i64) else {
            return Err(csv_error(
                path,
                line,
                format!("unknown ConstellationType {constellation}"),
            ));
        };
        let number = num(4)? as u16;
        let id = SatelliteId { system, number };
        let signal = text(5);
        if signal.is_empty() || text(6).is_empty() {
            // Such rows carry no arrival time either: date them by their UTC time tag.
            let utc_s = num(1)? / 1000.0;
            let leap = gps_minus_utc_s(utc_s).unwrap_or(0.0);
            log.skipped.push(SkippedMeasurement {
                time: GpsTime(utc_s - UNIX_AT_GPS_EPOCH_S + leap),
                id,
                reason: "no pseudorange: the signal was listed but not tracked".into(),
            });
            continue;
        }
        let time = GpsTime(num(2)? * 1e-9);
        if current.as_ref().is_some_and(|(key, _)| *key != epoch_key) {
            let (_, done) = current.take().expect("checked");
            log.epochs.push(done);
        }
        if let Some(last) = log.epochs.last() {
            if current.is_none() && time.0 <= last.time.0 {
                log.out_of_order_lines.push(line);
                continue;
            }
        }
        let (_, epoch) = current.get_or_insert_with(|| {
            (
                epoch_key,
                GnssEpoch {
                    time,
                    satellites: Vec::new(),
                },
            )
        });
        if !first_band(signal) {
            log.skipped.push(SkippedMeasurement {
                time: epoch.time,
                id,
                reason: format!("{signal}: only the L1-band signal is used"),
            });
            continue;
        }
        let pseudorange = num(6)?;
        let rate = if text(8).is_empty() {
            None
        } else {
            Some(num(8)?)
        };
        let satellite = SatelliteState {
            prn: number.min(255) as u8,
            time_s: epoch.time.time_of_week() - pseudorange / SPEED_OF_LIGHT,
            position_ecef_m: Vec3::new(num(9)?, num(10)?, num(11)?),
            velocity_ecef_mps: Vec3::new(num(12)?, num(13)?, num(14)?),
            clock_bias_s: num(15)? / SPEED_OF_LIGHT,
            clock_drift_s_per_s: num(16)? / SPEED_OF_LIGHT,
            relativistic_s: 0.0,
            tgd_s: 0.0,
        };
        epoch.satellites.push(SatelliteMeasurement {
            id,
            satellite,
            pseudorange_m: pseudorange - num(17)? - num(18)? - num(19)?,
            pseudorange_rate_mps: rate,
            reported_sigma_m: Some(num(7)?),
        });
    }
    log.epochs.extend(current.map(|(_, e)| e));
    Ok(log)
}

/// GPS - UTC (s) at a Unix time (s): the leap seconds since 1980. Only the range the logs need
/// (2006 on) is tabulated.
fn gps_minus_utc_s(unix_s: f64) -> Option<f64> {
    // (first Unix second with the new offset, GPS - UTC from then on)
    const STEPS: [(f64, f64); 5] = [
        (1_136_073_600.0, 14.0), // 2006-01-01
        (1_230_768_000.0, 15.0), // 2009-01-01
        (1_341_100_800.0, 16.0), // 2012-07-01
        (1_435_708_800.0, 17.0), // 2015-07-01
        (1_483_228_800.0, 18.0), // 2017-01-01
    ];
    STEPS
        .iter()
        .rev()
        .find(|(from, _)| unix_s >= *from)
        .map(|(_, offset)| *offset)
}

/// Unix seconds at the GPS epoch (1980-01-06 00:00:00 UTC).
const UNIX_AT_GPS_EPOCH_S: f64 = 315_964_800.0;

/// Read a Decimeter Challenge 2022 `ground_truth.csv` (`LatitudeDegrees`, `LongitudeDegrees`,
/// `AltitudeMeters` above the WGS-84 ellipsoid, `UnixTimeMillis` in UTC).
pub fn read_ground_truth_2022(path: &Path) -> Result<Vec<TruthSample>, String> {
    let names = [
        "UnixTimeMillis",
        "LatitudeDegrees",
        "LongitudeDegrees",
        "AltitudeMeters",
    ];
    read_truth_rows(
        path,
        names,
        "a Decimeter Challenge 2022 ground_truth.csv",
        |v| {
            let unix_s = v / 1000.0;
            let leap = gps_minus_utc_s(unix_s).ok_or_else(|| {
                format!("UnixTimeMillis {v} is before 2006: no leap-second entry")
            })?;
            Ok(GpsTime(unix_s - UNIX_AT_GPS_EPOCH_S + leap))
        },
    )
}

/// The rows of a truth CSV whose columns `names` are the time, latitude and longitude (deg) and
/// ellipsoidal height (m); `time` turns the first column into GPS time. `what` names the file
/// kind in the missing-column error.
fn read_truth_rows(
    path: &Path,
    names: [&str; 4],
    what: &str,
    time: impl Fn(f64) -> Result<GpsTime, String>,
) -> Result<Vec<TruthSample>, String> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| csv_error(path, 0, e))?;
    let headers = reader.headers().map_err(|e| csv_error(path, 1, e))?.clone();
    let cols: Vec<usize> = names
        .iter()
        .map(|n| {
            headers
                .iter()
                .position(|h| h == *n)
                .ok_or_else(|| csv_error(path, 1, format!("no column `{n}`: is this {what}?")))
        })
        .collect::<Result<_, _>>()?;
    let mut out = Vec::new();
    for (k, record) in reader.records().enumerate() {
        let line = k + 2;
        let record = record.map_err(|e| csv_error(path, line, e))?;
        let v: Vec<f64> = cols
            .iter()
            .zip(names)
            .map(|(&i, n)| {
                record
                    .get(i)
                    .and_then(|t| t.trim().parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| csv_error(path, line, format!("`{n}` is not a number")))
            })
            .collect::<Result<_, _>>()?;
        let time = time(v[0]).map_err(|e| csv_error(path, line, e))?;
        let g = nav_runtime::geodesy::Geodetic::from_degrees(v[1], v[2], v[3]);
        let position_ecef = nav_runtime::geodesy::geodetic_to_ecef(&g)
            .map_err(|e| csv_error(path, line, format!("{e:?}")))?;
        out.push(TruthSample {
            time,
            position_ecef,
        });
    }
    Ok(out)
}

/// One truth sample: time and geodetic position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthSample {
    /// GPS time.
    pub time: GpsTime,
    /// Position, ECEF m.
    pub position_ecef: Vec3<f64>,
}

/// Read a `*_ground_truth.csv` file (`millisSinceGpsEpoch`, `latDeg`, `lngDeg`,
/// `heightAboveWgs84EllipsoidM`).
pub fn read_ground_truth(path: &Path) -> Result<Vec<TruthSample>, String> {
    let names = [
        "millisSinceGpsEpoch",
        "latDeg",
        "lngDeg",
        "heightAboveWgs84EllipsoidM",
    ];
    read_truth_rows(path, names, "a *_ground_truth.csv", |v| {
        Ok(GpsTime(v / 1000.0))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rinex::test_files::temp_file;
    use std::path::PathBuf;

    fn data(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/data/android-gnss/google_decimeter_2021")
            .join(name)
    }

    /// The Pixel 4 XL log: 286 epochs over 1430 s (data README); the first row's numbers read
    /// off the file (G04: rawPrM 21354299.384, satClkBiasM -51078.935, isrbM 0, iono 2.594,
    /// tropo 3.233).
    #[test]
    fn pixel4xl_derived() {
        let log = read_derived(&data("Pixel4XL_derived.csv")).unwrap();
        assert_eq!(log.epochs.len(), 286);
        let span = log.epochs.last().unwrap().time.0 - log.epochs[0].time.0;
        assert!((span - 1430.0).abs() < 10.0, "{span}");
        let first = &log.epochs[0].satellites[0];
        assert_eq!(first.id.to_string(), "G04");
        assert!((first.pseudorange_m - (21354299.384 - 0.0 - 2.594 - 3.233)).abs() < 1e-6);
        assert!((first.satellite.l1_clock_bias_m() - -51078.935).abs() < 1e-6);
        // Transmit time: the epoch's time of week less the signal's travel time.
        let travel = log.epochs[0].time.time_of_week() - first.satellite.time_s;
        assert!(
            (travel - 21354299.384 / SPEED_OF_LIGHT).abs() < 1e-9,
            "{travel}"
        );
        assert!(log.out_of_order_lines.is_empty());
        assert!(log.skipped.iter().all(|s| s.reason.contains("L1-band")));
        let rows = std::fs::read_to_string(data("Pixel4XL_derived.csv"))
            .unwrap()
            .lines()
            .count()
            - 1;
        let used: usize = log.epochs.iter().map(|e| e.satellites.len()).sum();
        assert_eq!(used + log.skipped.len(), rows);
    }

    fn data_2022(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/data/android-gnss/google_decimeter_2022")
            .join(name)
    }

    /// The 2022 excerpt: 6 epochs of 39 rows (data README; counted with a CSV reader), 80 of
    /// them without a pseudorange; the first row read off the file (G02: RawPseudorangeMeters
    /// 21431744.012356177, PseudorangeRateMetersPerSecond 444.4679862981659,
    /// ArrivalTimeNanosSinceGpsEpoch 1.3037709439996923e18, iono 4.037668727351694, tropo
    /// 2.8177994911074267, ISRB 0).
    #[test]
    fn device_gnss_2022() {
        let log = read_device_gnss(&data_2022("device_gnss.csv")).unwrap();
        assert_eq!(log.epochs.len(), 6);
        let first = &log.epochs[0].satellites[0];
        assert_eq!(first.id.to_string(), "G02");
        assert!((log.epochs[0].time.0 - 1_303_770_943.999_692_3).abs() < 1e-6);
        let pr = 21431744.012356177 - 0.0 - 4.037668727351694 - 2.8177994911074267;
        assert!((first.pseudorange_m - pr).abs() < 1e-6);
        assert_eq!(first.pseudorange_rate_mps, Some(444.4679862981659));
        let travel = log.epochs[0].time.time_of_week() - first.satellite.time_s;
        assert!(
            (travel - 21431744.012356177 / SPEED_OF_LIGHT).abs() < 1e-9,
            "{travel}"
        );
        let untracked = log
            .skipped
            .iter()
            .filter(|s| s.reason.contains("not tracked"))
            .count();
        assert_eq!(untracked, 80);
        let used: usize = log.epochs.iter().map(|e| e.satellites.len()).sum();
        assert_eq!(used + log.skipped.len(), 234);
        assert!(log.epochs.iter().all(|e| e
            .satellites
            .iter()
            .all(|m| m.pseudorange_rate_mps.is_some())));
        assert!(log.out_of_order_lines.is_empty());
    }

    /// GPS time from the truth's UTC: the device log's own pair (`utcTimeMillis`
    /// 1619735725999 with `ArrivalTimeNanosSinceGpsEpoch` 1.3037709439996923e18) is 18 leap
    /// seconds apart, to the receiver's sub-millisecond offset.
    #[test]
    fn ground_truth_2022_times_are_gps() {
        let truth = read_ground_truth_2022(&data_2022("ground_truth.csv")).unwrap();
        assert_eq!(truth.len(), 200);
        assert!((truth[0].time.0 - 1_303_770_943.999).abs() < 1e-6);
        assert_eq!(gps_minus_utc_s(1_000_000_000.0), None);
        assert_eq!(gps_minus_utc_s(1_483_228_800.0), Some(18.0));
        assert_eq!(gps_minus_utc_s(1_483_228_799.0), Some(17.0));
        let e = read_ground_truth_2022(&data("Pixel4_ground_truth.csv")).unwrap_err();
        assert!(e.contains("no column `UnixTimeMillis`"), "{e}");
    }

    #[test]
    fn device_gnss_bad_rows_are_errors_naming_line_and_column() {
        let text = std::fs::read_to_string(data_2022("device_gnss.csv")).unwrap();
        let bad = text.replacen("444.4679862981659", "44x.4679862981659", 1);
        let path = temp_file("device_bad.csv", &bad);
        let e = read_device_gnss(&path).unwrap_err();
        assert!(
            e.contains(":2:") && e.contains("`PseudorangeRateMetersPerSecond`"),
            "{e}"
        );
        let path = temp_file("device_nocol.csv", "MessageType,utcTimeMillis\nRaw,1\n");
        let e = read_device_gnss(&path).unwrap_err();
        assert!(
            e.contains("no column `ArrivalTimeNanosSinceGpsEpoch`"),
            "{e}"
        );
    }

    #[test]
    fn pixel4_truth() {
        let truth = read_ground_truth(&data("Pixel4_ground_truth.csv")).unwrap();
        assert_eq!(truth.len(), 199);
        assert_eq!(truth[0].time, GpsTime(1273529463.442));
    }

    #[test]
    fn bad_rows_are_errors_naming_line_and_column() {
        let text = std::fs::read_to_string(data("Pixel4_derived.csv")).unwrap();
        let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
        lines[3] = lines[3].replacen(",GAL_E1,", ",GAL_E1,x", 1);
        let broken = lines[3].split(',').take(8).collect::<Vec<_>>().join(",");
        lines[3] = broken;
        let path = temp_file("short.csv", &lines.join("\n"));
        let e = read_derived(&path).unwrap_err();
        assert!(e.contains(":4:"), "{e}");
        let path = temp_file("nocol.csv", "a,b\n1,2\n");
        let e = read_derived(&path).unwrap_err();
        assert!(e.contains("no column `millisSinceGpsEpoch`"), "{e}");
        let bad = text.replacen("23794983.727", "2379x983.727", 1);
        let path = temp_file("nan.csv", &bad);
        let e = read_derived(&path).unwrap_err();
        assert!(e.contains("`rawPrM`") && e.contains(":2:"), "{e}");
    }
}
