//! Which importer a log needs, by its content: navlog (magic `NAVLOG`), RINEX observations
//! (with their navigation file), an Android derived CSV (2021) or device_gnss CSV (2022); plus
//! the truth file, if any.

use crate::android::{
    read_derived, read_device_gnss, read_ground_truth, read_ground_truth_2022, TruthSample,
};
use crate::measurement::{GnssEpoch, SkippedMeasurement};
use crate::navlog::read_gnss_log;
use crate::rinex::{epochs::gnss_epochs, nav::read_navigation, obs::read_observations};
use crate::summary::read_truth_ecef;
use crate::time::GpsTime;
use nav_runtime::gnss::PredictionConfig;
use nav_runtime::math::Vec3;
use std::path::{Path, PathBuf};

/// The truth a log comes with.
#[derive(Clone, Debug, PartialEq)]
pub enum Truth {
    /// None: no error figures.
    None,
    /// A surveyed static position, ECEF m.
    Static(Vec3<f64>),
    /// A trajectory: (GPS time, ECEF m), compared at matching epoch times.
    Track(Vec<(GpsTime, Vec3<f64>)>),
}

/// A loaded log, ready for the solver.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedLog {
    /// What it was read as.
    pub kind: &'static str,
    /// The GNSS epochs.
    pub epochs: Vec<GnssEpoch>,
    /// Measurements the importer could not use.
    pub skipped: Vec<SkippedMeasurement>,
    /// Mask and atmosphere settings this log needs.
    pub prediction: PredictionConfig,
    /// Truth.
    pub truth: Truth,
    /// Things the user should know (counted skips, gaps).
    pub notes: Vec<String>,
}

/// The navigation file next to a RINEX 2 observation file (`xxxxDDDS.YYo` -> `.YYn`).
fn sibling_navigation(obs: &Path) -> Option<PathBuf> {
    let name = obs.file_name()?.to_str()?;
    let last = name.chars().last()?;
    let nav = match last {
        'o' => 'n',
        'O' => 'N',
        _ => return None,
    };
    let p = obs.with_file_name(format!("{}{nav}", &name[..name.len() - 1]));
    p.exists().then_some(p)
}

/// A reader of a truth track file.
type TrackReader = fn(&Path) -> Result<Vec<TruthSample>, String>;

/// An Android log as the solver takes it. The file's delays are applied by the importer, so
/// the runtime's atmosphere models stay off.
fn android_log(
    kind: &'static str,
    a: crate::android::AndroidLog,
    mask_rad: f64,
    notes: &mut Vec<String>,
) -> LoadedLog {
    if !a.out_of_order_lines.is_empty() {
        notes.push(format!(
            "rows out of time order skipped at lines {:?}",
            a.out_of_order_lines
        ));
    }
    LoadedLog {
        kind,
        epochs: a.epochs,
        skipped: a.skipped,
        prediction: PredictionConfig {
            elevation_mask_rad: mask_rad,
            ionosphere: None,
            troposphere: false,
        },
        truth: Truth::None,
        notes: Vec::new(),
    }
}

/// Read `log` (and `nav`, `truth` where they apply) with elevation mask `mask_deg`.
pub fn load(
    log: &Path,
    nav: Option<&Path>,
    truth: Option<&Path>,
    mask_deg: f64,
) -> Result<LoadedLog, String> {
    let bytes = std::fs::read(log).map_err(|e| format!("{}: {e}", log.display()))?;
    let mask = mask_deg.to_radians();
    let mut notes = Vec::new();
    let mut loaded = if bytes.starts_with(b"NAVLOG") {
        let g = read_gnss_log(&bytes).map_err(|e| format!("{}: {e}", log.display()))?;
        if g.unused_records > 0 {
            notes.push(format!(
                "{} IMU/camera/altimeter records not used by the GNSS-only replay",
                g.unused_records
            ));
        }
        for b in &g.bad_records {
            notes.push(format!("bad record: {b}"));
        }
        let mut prediction = g.header.prediction;
        prediction.elevation_mask_rad = mask;
        LoadedLog {
            kind: "navlog",
            epochs: g.epochs,
            skipped: g.skipped,
            prediction,
            truth: if g.truth.is_empty() {
                Truth::None
            } else {
                Truth::Track(g.truth)
            },
            notes: Vec::new(),
        }
    } else if String::from_utf8_lossy(&bytes[..bytes.len().min(400)])
        .contains("millisSinceGpsEpoch")
    {
        android_log("android-derived-csv", read_derived(log)?, mask, &mut notes)
    } else if String::from_utf8_lossy(&bytes[..bytes.len().min(2000)])
        .lines()
        .next()
        .is_some_and(|l| {
            l.starts_with("MessageType,") && l.contains("ArrivalTimeNanosSinceGpsEpoch")
        })
    {
        android_log(
            "android-device-gnss-csv",
            read_device_gnss(log)?,
            mask,
            &mut notes,
        )
    } else if String::from_utf8_lossy(&bytes[..bytes.len().min(81)]).contains("RINEX") {
        let obs = read_observations(log).map_err(|e| e.to_string())?;
        let nav_path = match nav
            .map(Path::to_path_buf)
            .or_else(|| sibling_navigation(log))
        {
            Some(p) => p,
            None => {
                return Err(format!(
                    "{}: a RINEX observation file needs its navigation file: give --nav FILE",
                    log.display()
                ))
            }
        };
        let navigation = read_navigation(&nav_path).map_err(|e| e.to_string())?;
        let (epochs, skipped) = gnss_epochs(&obs, &navigation);
        let s = &obs.skips;
        if s.other_systems + s.no_pseudorange + s.events > 0 {
            notes.push(format!(
                "RINEX: {} non-GPS satellite records, {} without C/A pseudorange, {} event records skipped",
                s.other_systems, s.no_pseudorange, s.events
            ));
        }
        if !s.out_of_order_lines.is_empty() {
            notes.push(format!(
                "RINEX: epochs out of time order skipped at lines {:?}",
                s.out_of_order_lines
            ));
        }
        let prediction = match navigation.klobuchar {
            Some(k) => PredictionConfig::with_mask_deg(mask_deg, k),
            None => {
                notes.push(format!(
                    "{}: no broadcast ionosphere in the header: no ionospheric correction",
                    nav_path.display()
                ));
                PredictionConfig {
                    elevation_mask_rad: mask,
                    ionosphere: None,
                    troposphere: true,
                }
            }
        };
        LoadedLog {
            kind: "rinex",
            epochs,
            skipped,
            prediction,
            truth: Truth::None,
            notes: Vec::new(),
        }
    } else {
        return Err(format!(
            "{}: not a navlog, a RINEX observation file, an Android *_derived.csv or a device_gnss.csv",
            log.display()
        ));
    };
    if let Some(t) = truth {
        let text = std::fs::read_to_string(t).map_err(|e| format!("{}: {e}", t.display()))?;
        let first_line = text.lines().next().unwrap_or("");
        let track_reader: Option<TrackReader> =
            if text.starts_with("collectionName,") || first_line.contains("millisSinceGpsEpoch") {
                Some(read_ground_truth)
            } else if first_line.contains("UnixTimeMillis") {
                Some(read_ground_truth_2022)
            } else {
                None
            };
        loaded.truth = if let Some(read) = track_reader {
            Truth::Track(
                read(t)?
                    .into_iter()
                    .map(|s| (s.time, s.position_ecef))
                    .collect(),
            )
        } else {
            Truth::Static(read_truth_ecef(t)?)
        };
    }
    loaded.notes.extend(notes);
    if loaded.epochs.is_empty() {
        return Err(format!("{}: no GNSS epoch in the log", log.display()));
    }
    Ok(loaded)
}
