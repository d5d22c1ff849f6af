//! Importer for the EuRoC MAV sequence V1_01_easy as shipped in ../shared/data/euroc-v1_01
//! (ASL/ETH Zurich, Burri et al., IJRR 2016): the 200 Hz ADIS16448 IMU (`imu` rows of
//! `eqvio_processed_30s.csv`), the cam0 feature tracks of the same file (`vision_feature`
//! rows: track id, normalised image point) and the Vicon ground truth (`V1_01_easy.csv`), into
//! navlog records (IMU increments, camera frames, altimeter, truth).
//!
//! Frames, documented because the data are indoors:
//! - the Vicon world frame (z up, gravity-aligned) is taken as the local ENU frame at an
//!   assumed place, [`ORIGIN`] (ETH Zurich); its x axis is not east (the heading of the room is
//!   unknown), which only misresolves the Earth rate (7e-5 rad/s) and is irrelevant over 30 s;
//! - the body frame is the IMU's own frame `S` (x up when the MAV is level), not FRD: the INS
//!   takes any right-handed body frame, and the truth attitude is given for it;
//! - the camera-to-body rotation is `T_BS` of `kimera_micro_cam0_sensor.yaml` (the meta rows
//!   `T_ci_q*`);
//! - altitude: the truth height plus white noise of [`ALTIMETER_SIGMA_M`] (a barometer-like
//!   source; the map-building mode), drawn from a seeded ChaCha8 generator.

use nav_runtime::geodesy::{enu_to_ecef, geodetic_to_ecef, Geodetic};
use nav_runtime::ins::ImuIncrement;
use nav_runtime::math::{Mat3, Vec3};
use nav_runtime::quat::Quat;
use std::path::Path;

/// Assumed geodetic place of the Vicon room's origin: ETH Zurich main building, 47.3765 N,
/// 8.5480 E, 500 m ellipsoidal.
pub const ORIGIN: (f64, f64, f64) = (47.3765, 8.5480, 500.0);
/// Standard deviation of the synthetic altimeter, m.
pub const ALTIMETER_SIGMA_M: f64 = 0.1;

/// One IMU sample: time (s, the file's clock), angular rate (rad/s), specific force (m/s^2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    /// Time, s.
    pub time_s: f64,
    /// Angular rate, IMU frame, rad/s.
    pub gyro: Vec3<f64>,
    /// Specific force, IMU frame, m/s^2.
    pub accel: Vec3<f64>,
}

/// One camera frame: time and (track id, normalised image point) per tracked feature.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Time, s.
    pub time_s: f64,
    /// Tracks.
    pub tracks: Vec<(u32, [f64; 2])>,
}

/// One Vicon truth sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TruthSample {
    /// Time, s.
    pub time_s: f64,
    /// Position, Vicon world frame, m.
    pub position: Vec3<f64>,
    /// Attitude, IMU frame to world.
    pub attitude: Quat<f64>,
    /// Velocity, world, m/s.
    pub velocity: Vec3<f64>,
    /// Gyro bias, rad/s (the dataset's estimate).
    pub gyro_bias: Vec3<f64>,
    /// Accelerometer bias, m/s^2.
    pub accel_bias: Vec3<f64>,
}

/// The contents of the EuRoC files.
#[derive(Clone, Debug, PartialEq)]
pub struct EurocLog {
    /// IMU samples in time order.
    pub imu: Vec<ImuSample>,
    /// Camera frames in time order.
    pub frames: Vec<Frame>,
    /// Camera-to-IMU rotation (`T_ci` of the meta rows).
    pub camera_to_body: Mat3<f64>,
}

fn err(path: &Path, line: usize, m: impl std::fmt::Display) -> String {
    format!("{}:{line}: {m}", path.display())
}

/// Read `eqvio_processed_30s.csv`: IMU rows, feature rows, the camera mount.
pub fn read_eqvio(path: &Path) -> Result<EurocLog, String> {
    let text = std::fs::read_to_string(path).map_err(|e| err(path, 0, e))?;
    let mut imu = Vec::new();
    let mut frames: Vec<Frame> = Vec::new();
    let mut q = [f64::NAN; 4];
    for (k, line) in text.lines().enumerate().skip(1) {
        let n = k + 1;
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < 22 {
            return Err(err(
                path,
                n,
                format!(
                    "{} columns, the file has 22: truncated or corrupt row",
                    f.len()
                ),
            ));
        }
        let num = |i: usize| -> Result<f64, String> {
            f[i].parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    err(
                        path,
                        n,
                        format!("column {} = {:?} is not a number", i + 1, f[i]),
                    )
                })
        };
        match f[0] {
            "meta" => {
                let key = ["T_ci_qw", "T_ci_qx", "T_ci_qy", "T_ci_qz"]
                    .iter()
                    .position(|k| *k == f[20]);
                if let Some(i) = key {
                    q[i] = num(21)?;
                }
            }
            "imu" => {
                let time_s = num(1)?;
                if imu.last().is_some_and(|p: &ImuSample| p.time_s >= time_s) {
                    return Err(err(
                        path,
                        n,
                        "IMU sample not after the previous one: records out of time order",
                    ));
                }
                imu.push(ImuSample {
                    time_s,
                    gyro: Vec3::new(num(6)?, num(7)?, num(8)?),
                    accel: Vec3::new(num(9)?, num(10)?, num(11)?),
                });
            }
            "vision_feature" => {
                let time_s = num(1)?;
                let id = f[5]
                    .parse::<u32>()
                    .map_err(|_| err(path, n, format!("landmark id {:?}", f[5])))?;
                let z = [num(18)?, num(19)?];
                match frames.last_mut() {
                    Some(fr) if fr.time_s == time_s => fr.tracks.push((id, z)),
                    Some(fr) if fr.time_s > time_s => {
                        return Err(err(path, n, "camera frame out of time order"));
                    }
                    _ => frames.push(Frame {
                        time_s,
                        tracks: vec![(id, z)],
                    }),
                }
            }
            other => return Err(err(path, n, format!("unknown row type {other:?}"))),
        }
    }
    let quat = Quat::new(q[0], q[1], q[2], q[3])
        .normalized()
        .filter(|_| q.iter().all(|v| v.is_finite()))
        .ok_or_else(|| {
            err(
                path,
                0,
                "no T_ci_qw..qz meta rows: the camera mount is unknown",
            )
        })?;
    Ok(EurocLog {
        imu,
        frames,
        camera_to_body: quat.to_dcm(),
    })
}

/// Read the Vicon truth `V1_01_easy.csv` (time ns, p, q w x y z, v, gyro bias, accel bias).
pub fn read_truth(path: &Path) -> Result<Vec<TruthSample>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| err(path, 0, e))?;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split(',')
            .map(|s| s.trim().parse::<f64>().unwrap_or(f64::NAN))
            .collect();
        if v.len() != 17 || v.iter().any(|x| !x.is_finite()) {
            return Err(err(
                path,
                k + 1,
                "not 17 numbers (time ns, p, q, v, bw, ba)",
            ));
        }
        let attitude = Quat::new(v[4], v[5], v[6], v[7])
            .normalized()
            .ok_or_else(|| err(path, k + 1, "zero quaternion"))?;
        out.push(TruthSample {
            time_s: v[0] * 1e-9,
            position: Vec3::new(v[1], v[2], v[3]),
            attitude,
            velocity: Vec3::new(v[8], v[9], v[10]),
            gyro_bias: Vec3::new(v[11], v[12], v[13]),
            accel_bias: Vec3::new(v[14], v[15], v[16]),
        });
    }
    Ok(out)
}

/// Geodetic position of a Vicon-frame point (Vicon axes taken as ENU at [`ORIGIN`]).
pub fn geodetic_of(p: Vec3<f64>) -> Geodetic {
    let o = Geodetic::from_degrees(ORIGIN.0, ORIGIN.1, ORIGIN.2);
    let origin = geodetic_to_ecef(&o).expect("origin on the Earth");
    let ecef = origin + enu_to_ecef(p, o.latitude_rad, o.longitude_rad);
    nav_runtime::geodesy::ecef_to_geodetic(ecef).expect("a point near the origin")
}

/// The increments between consecutive IMU samples (trapezoidal integration of rate and
/// specific force over each interval, time stamped at its end).
pub fn increments(imu: &[ImuSample]) -> Vec<(f64, ImuIncrement<f64>)> {
    imu.windows(2)
        .map(|w| {
            let dt = w[1].time_s - w[0].time_s;
            (
                w[1].time_s,
                ImuIncrement {
                    dtheta: (w[0].gyro + w[1].gyro).scale(0.5 * dt),
                    dv: (w[0].accel + w[1].accel).scale(0.5 * dt),
                    dt,
                },
            )
        })
        .collect()
}

/// The navlog of the EuRoC log: header at the first IMU sample (INS state and sensor
/// compensation from the truth there, the camera mount, map building, flat terrain at the
/// Vicon floor z = 0 as a height at [`ORIGIN`]), then in time order the IMU increments, an
/// altimeter sample (truth height + N(0, `altimeter_sigma_m`), seeded by `seed`; the
/// documented figure is [`ALTIMETER_SIGMA_M`]) and a truth
/// record at every truth sample, and the camera frames. Log time = file time - first IMU time.
pub fn write_navlog(
    log: &EurocLog,
    truth: &[TruthSample],
    seed: u64,
    altimeter_sigma_m: f64,
) -> Result<Vec<u8>, String> {
    use nav_runtime::gnss::PredictionConfig;
    use nav_runtime::ins::{InsInit, SensorCompensation};
    use nav_runtime::landmarks::LandmarkMode;
    use nav_runtime::log::{
        AltimeterRecord, Header, ImuRecord, LogWriter, TrackRecord, TruthRecord,
    };
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    let first = log.imu.first().ok_or("no IMU sample")?;
    let t0 = first.time_s;
    let nearest = |t: f64| {
        truth
            .iter()
            .min_by(|a, b| (a.time_s - t).abs().total_cmp(&(b.time_s - t).abs()))
    };
    let start = nearest(t0).ok_or("no truth sample")?;
    if (start.time_s - t0).abs() > 0.05 {
        return Err(format!(
            "no truth within 50 ms of the first IMU sample (nearest {:.3} s away)",
            start.time_s - t0
        ));
    }
    let g = geodetic_of(start.position);
    let o = Geodetic::from_degrees(ORIGIN.0, ORIGIN.1, ORIGIN.2);
    let floor = geodetic_of(Vec3::zero()).height_m;
    let header = Header {
        origin_ecef: geodetic_to_ecef(&o).map_err(|e| format!("{e:?}"))?,
        ins_init: InsInit {
            time: 0.0,
            latitude: g.latitude_rad,
            longitude: g.longitude_rad,
            height: g.height_m,
            velocity_enu: start.velocity,
            attitude: start.attitude,
            compensation: SensorCompensation {
                gyro_bias: start.gyro_bias,
                gyro_scale: Vec3::zero(),
                accel_bias: start.accel_bias,
                accel_scale: Vec3::zero(),
            },
        },
        clock: (0.0, 0.0),
        clock_sigma: None,
        prediction: PredictionConfig {
            elevation_mask_rad: 0.0,
            ionosphere: None,
            troposphere: false,
        },
        pseudorange_sigma_m: 3.0,
        pseudorange_rate_sigma_mps: 0.1,
        landmark_mode: LandmarkMode::MapBuilding,
        camera_to_body: log.camera_to_body,
        flat_terrain_height_m: Some(floor),
    };
    let mut w = LogWriter::new(Vec::new(), &header).map_err(|e| e.to_string())?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, altimeter_sigma_m).map_err(|e| e.to_string())?;
    let end = log.imu.last().map_or(t0, |s| s.time_s);
    // Merge the three time-ordered streams; at equal times IMU, altimeter, camera, truth
    // (docs/replay-log.md).
    let incs = increments(&log.imu);
    let truths: Vec<&TruthSample> = truth
        .iter()
        .filter(|s| s.time_s > t0 && s.time_s <= end)
        .collect();
    let (mut i, mut f, mut k) = (0, 0, 0);
    let e = |e: nav_runtime::log::LogError| e.to_string();
    while i < incs.len() || f < log.frames.len() || k < truths.len() {
        let ti = incs.get(i).map_or(f64::INFINITY, |x| x.0);
        let tf = log.frames.get(f).map_or(f64::INFINITY, |x| x.time_s);
        let tk = truths.get(k).map_or(f64::INFINITY, |x| x.time_s);
        if ti <= tf && ti <= tk {
            w.imu(&ImuRecord {
                time_s: ti - t0,
                increment: incs[i].1,
            })
            .map_err(e)?;
            i += 1;
        } else if tk < tf {
            let s = truths[k];
            let gs = geodetic_of(s.position);
            w.altimeter(&AltimeterRecord {
                time_s: tk - t0,
                height_m: gs.height_m + noise.sample(&mut rng),
                vertical_speed_mps: s.velocity.z,
            })
            .map_err(e)?;
            w.truth(&TruthRecord {
                time_s: tk - t0,
                latitude_rad: gs.latitude_rad,
                longitude_rad: gs.longitude_rad,
                height_m: gs.height_m,
                velocity_enu_mps: s.velocity,
                attitude: s.attitude,
            })
            .map_err(e)?;
            k += 1;
        } else {
            let fr = &log.frames[f];
            if fr.time_s > t0 {
                let tracks: Vec<TrackRecord> = fr
                    .tracks
                    .iter()
                    .map(|(id, z)| TrackRecord {
                        track_id: *id,
                        z: *z,
                        terrain_height_m: None,
                    })
                    .collect();
                w.camera(tf - t0, &tracks).map_err(e)?;
            }
            f += 1;
        }
    }
    Ok(w.finish())
}

/// Minimum parallax (degrees) of the EuRoC replay's map building by triangulation. Drift of
/// the 30 s (seed 1, `--example euroc` with the constant changed): 0.5 degrees 0.94 %, 2
/// degrees 0.59 %, 5 degrees 0.61 %, 10 degrees 1.14 %, 30 degrees 144 % (hardly a track turns
/// that far before it ends).
pub const MIN_PARALLAX_DEG: f64 = 5.0;

/// At rest on the EuRoC MAV with its motors running, over 64-sample windows of the first 4.5 s
/// (take-off at 5.0 s): specific-force magnitude std 0.07-0.95 m/s^2, compensated rate RMS
/// 0.01-0.12 rad/s; in flight the std is 1.3-2.7 m/s^2 (README).
pub const REST: nav_runtime::rest::RestThresholds = nav_runtime::rest::RestThresholds {
    specific_force_std_mps2: 1.0,
    angular_rate_rms_radps: 0.15,
};

/// The camera lever arm (body axes, m) the model declares (`lever_x`, `lever_y`, `lever_z`).
pub fn camera_lever(model: &nav_model::Model) -> Result<[f64; 3], String> {
    let p = |n: &str| {
        model
            .parameter(n)
            .ok_or_else(|| format!("model `{}` has no parameter `{n}`", model.name))
    };
    Ok([p("lever_x")?, p("lever_y")?, p("lever_z")?])
}

/// The replay settings of the EuRoC MAV's filter (models/euroc-mav.ron, [`crate::filters::euroc_f64`]):
/// the simulator's closed loop with the camera's lever arm, map building by triangulation
/// ([`MIN_PARALLAX_DEG`]), zero-velocity updates at rest ([`REST`]), and without the
/// moving-object screen: it is made for terrain hundreds of metres below (a landmark's ground
/// point must stay within `landmark_ground_sigma_m`), and in the room it bans static tracks:
/// with it the drift was 1.04 % instead of 0.61 % (seed 1, measured); the gate remains.
pub fn replay_settings(
    camera_lever_m: [f64; 3],
) -> Result<nav_runtime::replay::ReplaySettings, String> {
    use crate::filters::euroc_f64 as filter;
    let index = |n: &str| {
        filter::STATE_NAMES
            .iter()
            .position(|s| *s == n)
            .ok_or_else(|| format!("the EuRoC filter has no state `{n}`"))
    };
    let mut settings = nav_runtime::replay::ReplaySettings::closed_loop(
        filter::INTEGRITY,
        [index("x1")?, index("x2")?],
        Some((index("dR1_1")?, 3)),
    );
    settings.camera_lever_m = camera_lever_m;
    settings.triangulation_min_parallax_rad = Some(MIN_PARALLAX_DEG.to_radians());
    settings.rest_detection = Some(REST);
    settings.screen_landmarks = false;
    Ok(settings)
}

/// One truth sample of a EuRoC replay: the INS against the Vicon.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VioSample {
    /// Log time, s.
    pub time_s: f64,
    /// INS minus truth, east, north, up, m.
    pub error_enu_m: [f64; 3],
    /// The filter's horizontal position sigma, m.
    pub horizontal_sigma_m: f64,
}

/// What one EuRoC replay gave against the Vicon truth.
#[derive(Clone, Debug, PartialEq)]
pub struct VioRun {
    /// Distance travelled (3-D, along the truth), m.
    pub travelled_m: f64,
    /// Horizontal error at the last truth sample, m.
    pub final_horizontal_m: f64,
    /// Largest horizontal error, m.
    pub worst_horizontal_m: f64,
    /// Height error (INS minus truth) at the last truth sample, m.
    pub final_vertical_m: f64,
    /// Altimeter updates accepted and rejected by the gate.
    pub altimeter_updates: (u64, u64),
    /// The replay's counts.
    pub counts: nav_runtime::replay::ReplayCounts,
    /// Every truth sample.
    pub samples: Vec<VioSample>,
}

/// Replay a navlog made by [`write_navlog`] through `filter` (the EuRoC MAV's, f64 or f32)
/// with `settings` and the landmark `map` (`NoMap` for map building).
pub fn run_vio<F, M>(
    navlog: &[u8],
    settings: &nav_runtime::replay::ReplaySettings,
    filter: F,
    map: M,
) -> Result<VioRun, String>
where
    F: nav_runtime::filter::InsErrorFilter
        + nav_runtime::filter::GnssFilter
        + nav_runtime::filter::LandmarkFilter,
    for<'b> F::Inputs: From<&'b nav_runtime::filter::NavSnapshot<F::Real>>,
    M: nav_runtime::landmarks::LandmarkMap<F::Real>,
{
    use nav_runtime::replay::{Replay, Step};
    let mut replay: Replay<_, _, 8> =
        Replay::new(navlog, filter, settings, map).map_err(|e| e.to_string())?;
    let (mut travelled_m, mut previous, mut samples) = (0.0, None, Vec::new());
    while let Some(step) = replay.step() {
        if let Step::Truth(t, (e, n)) = step.map_err(|e| e.to_string())? {
            let p = geodetic_to_ecef(&Geodetic {
                latitude_rad: t.latitude_rad,
                longitude_rad: t.longitude_rad,
                height_m: t.height_m,
            })
            .map_err(|e| format!("{e:?}"))?;
            if let Some(q) = previous {
                travelled_m += (p - q).norm();
            }
            previous = Some(p);
            let nav = replay.navigator();
            samples.push(VioSample {
                time_s: t.time_s,
                error_enu_m: [e, n, nav.solution().height - t.height_m],
                horizontal_sigma_m: nav.horizontal_sigma(),
            });
        }
    }
    let counts = *replay.counts();
    let last = samples.last().map_or([0.0; 3], |s| s.error_enu_m);
    Ok(VioRun {
        travelled_m,
        final_horizontal_m: last[0].hypot(last[1]),
        worst_horizontal_m: counts.max_truth_error_m,
        final_vertical_m: last[2],
        altimeter_updates: replay.navigator().altimeter_updates(),
        counts,
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nav_runtime::ins::{Ins, InsInit, SensorCompensation};
    use std::path::PathBuf;

    fn data(name: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/data/euroc-v1_01")
            .join(name)
    }

    /// The counts of the data README: 6,001 IMU rows at 200 Hz, 601 frames, 13,316 feature
    /// rows, 12 to 38 tracks per frame; the camera mount equals T_BS of the YAML.
    #[test]
    fn eqvio_file() {
        let log = read_eqvio(&data("eqvio_processed_30s.csv")).unwrap();
        assert_eq!(log.imu.len(), 6001);
        assert_eq!(log.frames.len(), 601);
        assert_eq!(
            log.frames.iter().map(|f| f.tracks.len()).sum::<usize>(),
            13_316
        );
        assert!(log
            .frames
            .iter()
            .all(|f| (12..=38).contains(&f.tracks.len())));
        let dt = log.imu[1].time_s - log.imu[0].time_s;
        assert!((dt - 0.005).abs() < 1e-4);
        // T_BS rotation of kimera_micro_cam0_sensor.yaml, first row: 0.0148655429818,
        // -0.999880929698, 0.00414029679422.
        let r = log.camera_to_body.m[0];
        assert!(
            (r[0] - 0.0148655429818).abs() < 1e-5 && (r[1] + 0.999880929698).abs() < 1e-5,
            "{r:?}"
        );
    }

    /// Oracle of frames and signs: the imported increments, bias-compensated with the truth's
    /// bias estimates and integrated by nav-runtime's strapdown INS from the truth state (with
    /// the truth's height and vertical speed as the external vertical source), stay on the
    /// Vicon trajectory over 2 s. A wrong axis or sign would leave it by metres (gravity alone
    /// is 20 m over 2 s).
    #[test]
    fn imported_imu_integrates_onto_the_vicon_truth() {
        let log = read_eqvio(&data("eqvio_processed_30s.csv")).unwrap();
        let truth = read_truth(&data("V1_01_easy.csv")).unwrap();
        let t0 = log.imu[0].time_s;
        let at = |t: f64| {
            *truth
                .iter()
                .min_by(|a, b| (a.time_s - t).abs().total_cmp(&(b.time_s - t).abs()))
                .unwrap()
        };
        let start = at(t0);
        assert!((start.time_s - t0).abs() < 1e-3);
        let g = geodetic_of(start.position);
        let mut ins = Ins::new(&InsInit {
            time: t0,
            latitude: g.latitude_rad,
            longitude: g.longitude_rad,
            height: g.height_m,
            velocity_enu: start.velocity,
            attitude: start.attitude,
            compensation: SensorCompensation {
                gyro_bias: start.gyro_bias,
                gyro_scale: Vec3::zero(),
                accel_bias: start.accel_bias,
                accel_scale: Vec3::zero(),
            },
        })
        .unwrap();
        let mut worst: f64 = 0.0;
        for (t, inc) in increments(&log.imu)
            .into_iter()
            .take_while(|(t, _)| *t <= t0 + 2.0)
        {
            let tr = at(t);
            let h = geodetic_of(tr.position).height_m;
            ins.step_with_vertical(&inc, h, tr.velocity.z).unwrap();
            if (tr.time_s - t).abs() < 1e-3 {
                let s = ins.solution();
                let p = geodetic_to_ecef(&Geodetic {
                    latitude_rad: s.latitude,
                    longitude_rad: s.longitude,
                    height_m: s.height,
                })
                .unwrap();
                let q = geodetic_to_ecef(&geodetic_of(tr.position)).unwrap();
                worst = worst.max((p - q).norm());
            }
        }
        println!("worst INS-vs-Vicon distance over 2 s: {worst:.3} m");
        assert!(worst < 0.2, "{worst}");
    }

    /// The navlog of the 30 s: every IMU interval, frame and truth sample is there, in time
    /// order, readable by nav-runtime's decoder; the altimeter's noise has the documented sigma.
    #[test]
    fn navlog_of_the_30_seconds() {
        use nav_runtime::log::{LogReader, Record};
        let log = read_eqvio(&data("eqvio_processed_30s.csv")).unwrap();
        let truth = read_truth(&data("V1_01_easy.csv")).unwrap();
        let bytes = write_navlog(&log, &truth, 1, ALTIMETER_SIGMA_M).unwrap();
        let reader = LogReader::new(&bytes).unwrap();
        assert_eq!(reader.header().camera_to_body, log.camera_to_body);
        let (mut imu, mut cam, mut tracks, mut tru, mut alt) = (0, 0, 0, 0, Vec::new());
        let mut last = f64::NEG_INFINITY;
        let mut truth_h = Vec::new();
        for r in reader {
            let r = r.unwrap();
            assert!(r.time_s() >= last);
            last = r.time_s();
            match r {
                Record::Imu(_) => imu += 1,
                Record::Camera(c) => {
                    cam += 1;
                    tracks += c.len();
                }
                Record::Truth(t) => {
                    tru += 1;
                    truth_h.push(t.height_m);
                }
                Record::Altimeter(a) => alt.push(a.height_m),
                _ => panic!("unexpected record"),
            }
        }
        assert_eq!(imu, 6000);
        assert_eq!(cam, 600, "the frame at the first IMU time is the INS start");
        assert!(tracks > 13_000);
        assert_eq!(tru, alt.len());
        let n = alt.len() as f64;
        let sd = (alt
            .iter()
            .zip(&truth_h)
            .map(|(a, t)| (a - t) * (a - t))
            .sum::<f64>()
            / n)
            .sqrt();
        assert!((sd - ALTIMETER_SIGMA_M).abs() < 0.02, "{sd}");
    }
}
