//! Writes a simulated flight as a navlog (docs/replay-log.md, `nav_runtime::log`): the
//! scenario's sensor stream, one record per sample, with the navigator's starting point (the
//! drawn alignment, the local origin, the GNSS prediction settings, landmark mode, camera
//! mount) in the header and, optionally, truth records. Replaying the log
//! (`nav_runtime::replay`) feeds the navigator what `closed_loop::run` feeds it: over flat
//! terrain and without a first-fix clock the replay reproduces the closed loop's run bit for
//! bit (tested).
//!
//! Camera tracks carry normalised image points (the calibrated camera's
//! `pixel_to_normalized`). Terrain: over flat terrain the header's flat height serves every
//! track (exactly the closed loop's terrain lookup); over other terrain each track carries
//! the terrain height under its landmark (the simulator's landmarks sit on the terrain, so
//! this is a perfect terrain model sampled at the landmark, where the closed loop samples it
//! at the ray's estimated ground point).
//!
//! Initial clock: with [`LogOptions::first_fix_sigma`] the header carries the receiver clock
//! of a first fix, as a receiver reports it with its first solution: the mean residual of the
//! epoch at t = 0 (offset from pseudoranges, drift from their rates) at the INS's initial
//! position and velocity, with the given sigmas. Without it the clock starts at zero with the
//! filter's own initial covariance (as `closed_loop::run` starts).

use nav_runtime::camera::Pixel;
use nav_runtime::geodesy::{ecef_to_geodetic, enu_to_ecef, geodetic_to_ecef, Geodetic};
use nav_runtime::gnss::{predict_measurement, PredictionConfig, ReceiverEpoch};
use nav_runtime::landmarks::LandmarkMode;
use nav_runtime::log::{
    AltimeterRecord, Header, ImuRecord, LogError, LogWriter, SatelliteRecord, SatelliteSource,
    Sink, TrackRecord, TruthRecord,
};
use nav_runtime::math::Mat3;

use crate::camera::mount_matrix;
use crate::gnss::GnssEpoch;
use crate::scenario::{MapMode, Scenario, Terrain};
use crate::stream::{SensorEvent, SensorStream};
use crate::{SensorProfile, SimError};

/// Why a flight could not be written.
#[derive(Debug, thiserror::Error)]
pub enum LogWriteError {
    /// The simulation failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The log could not be encoded or its sink refused the bytes.
    #[error(transparent)]
    Log(#[from] LogError),
}

/// What goes into the log besides the sensors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogOptions {
    /// Write a truth record after the IMU sample at every multiple of this period (s);
    /// `None`: no truth.
    pub truth_period_s: Option<f64>,
    /// Sigmas (m, m/s) of the first-fix clock written to the header; `None`: the clock
    /// starts at zero with the filter's own initial covariance.
    pub first_fix_sigma: Option<(f64, f64)>,
}

impl Default for LogOptions {
    /// Truth at 1 Hz; a first-fix clock with sigmas 10 m and 0.5 m/s (a few times the
    /// spread the initial position error and the pseudorange noise give it).
    fn default() -> Self {
        Self {
            truth_period_s: Some(1.0),
            first_fix_sigma: Some((10.0, 0.5)),
        }
    }
}

/// Records written, per kind, and the log's length.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LogStats {
    /// IMU records.
    pub imu: u32,
    /// Altimeter records.
    pub altimeter: u32,
    /// GNSS epochs.
    pub gnss: u32,
    /// Camera frames.
    pub camera: u32,
    /// Truth records.
    pub truth: u32,
    /// Bytes written.
    pub bytes: usize,
}

/// The header of a log of `stream` (a flight of `scenario` with `profile`'s sensors): the
/// same navigator starting point as `closed_loop::run`.
pub fn header(
    scenario: &Scenario,
    stream: &SensorStream,
    profile: &SensorProfile,
) -> Result<Header, SimError> {
    let alignment = stream.initial_alignment();
    let prediction = stream
        .gnss()
        .map(|g| g.prediction_config())
        .unwrap_or(PredictionConfig {
            elevation_mask_rad: 10f64.to_radians(),
            ionosphere: None,
            troposphere: true,
        });
    let (camera_to_body, landmark_mode) = match &scenario.camera {
        Some(c) => (
            mount_matrix(c.mount_roll_deg, c.mount_pitch_deg, c.mount_yaw_deg),
            match scenario.landmarks.as_ref().map(|l| l.mode) {
                Some(MapMode::KnownMap) => LandmarkMode::Combined,
                _ => LandmarkMode::MapBuilding,
            },
        ),
        None => (Mat3::identity(), LandmarkMode::MapBuilding),
    };
    let flat_terrain_height_m = match scenario.terrain {
        Terrain::Flat { height_m } => Some(height_m),
        Terrain::Undulating { .. } => None,
    };
    Ok(Header {
        origin_ecef: geodetic_to_ecef(&alignment.truth.position)?,
        ins_init: alignment.ins_init,
        clock: (0.0, 0.0),
        clock_sigma: None,
        prediction,
        pseudorange_sigma_m: profile.pseudorange_sigma_m,
        pseudorange_rate_sigma_mps: profile.pseudorange_rate_sigma_mps,
        landmark_mode,
        camera_to_body,
        flat_terrain_height_m,
    })
}

/// Flies `scenario` with `profile`'s sensors and run seed `seed`, writing every sensor event
/// to `sink` as a navlog; returns the sink and what was written.
pub fn write_flight<S: Sink>(
    scenario: &Scenario,
    profile: &SensorProfile,
    seed: u64,
    sink: S,
    options: &LogOptions,
) -> Result<(S, LogStats), LogWriteError> {
    let mut stream = SensorStream::new(scenario, profile, seed)?;
    let mut header = header(scenario, &stream, profile)?;
    if let Some(sigma) = options.first_fix_sigma {
        // The same run again (deterministic per seed), up to its epoch at t = 0.
        let first = SensorStream::new(scenario, profile, seed)?
            .take_while(|e| e.as_ref().is_ok_and(|e| e.time_s() <= 0.0))
            .find_map(|e| match e {
                Ok(SensorEvent::Gnss(g)) => Some(g),
                _ => None,
            });
        if let Some(epoch) = first {
            header.clock = first_fix_clock(&header, &epoch)?;
            header.clock_sigma = Some(sigma);
        }
    }
    let trajectory = stream.trajectory().clone();
    let camera = stream.camera().map(|c| *c.camera());
    let mut log = LogWriter::new(sink, &header)?;
    let mut stats = LogStats::default();
    let mut next_truth = options.truth_period_s.map(|_| 0.0);
    let mut tracks = Vec::new();
    let mut satellites = Vec::new();
    for event in &mut stream {
        match event? {
            SensorEvent::Imu(s) => {
                log.imu(&ImuRecord {
                    time_s: s.time_s,
                    increment: s.increment,
                })?;
                stats.imu += 1;
                if let (Some(t), Some(period)) = (next_truth, options.truth_period_s) {
                    if s.time_s >= t - 1e-9 {
                        let truth = trajectory.truth(s.time_s)?;
                        log.truth(&TruthRecord {
                            time_s: s.time_s,
                            latitude_rad: truth.position.latitude_rad,
                            longitude_rad: truth.position.longitude_rad,
                            height_m: truth.position.height_m,
                            velocity_enu_mps: truth.velocity_enu,
                            attitude: truth.attitude,
                        })?;
                        stats.truth += 1;
                        next_truth = Some(t + period);
                    }
                }
            }
            SensorEvent::Altimeter(a) => {
                log.altimeter(&AltimeterRecord {
                    time_s: a.time_s,
                    height_m: a.height_m,
                    vertical_speed_mps: a.vertical_speed_mps,
                })?;
                stats.altimeter += 1;
            }
            SensorEvent::Gnss(epoch) => {
                satellites.clear();
                satellites.extend(epoch.measurements.iter().map(|m| SatelliteRecord {
                    source: SatelliteSource::State(m.satellite),
                    pseudorange_m: m.pseudorange_m,
                    pseudorange_rate_mps: Some(m.pseudorange_rate_mps),
                }));
                log.gnss(epoch.time_s, epoch.week, epoch.tow_s, &satellites)?;
                stats.gnss += 1;
            }
            SensorEvent::Camera(frame) => {
                let Some(cam) = camera.as_ref() else { continue };
                tracks.clear();
                for o in &frame.observations {
                    let p = cam
                        .intrinsics
                        .pixel_to_normalized(Pixel {
                            u: o.pixel.u,
                            v: o.pixel.v,
                        })
                        .map_err(SimError::from)?;
                    let terrain_height_m = match header.flat_terrain_height_m {
                        Some(_) => None,
                        None => Some(
                            ecef_to_geodetic(o.truth.position_ecef)
                                .map_err(SimError::from)?
                                .height_m,
                        ),
                    };
                    tracks.push(TrackRecord {
                        // Track ids are unique per run; the navigator keys on 32 bits.
                        track_id: (o.track_id & 0xffff_ffff) as u32,
                        z: [p.x, p.y],
                        terrain_height_m,
                    });
                }
                log.camera(frame.time_s, &tracks)?;
                stats.camera += 1;
            }
        }
    }
    stats.bytes = log.len();
    Ok((log.finish(), stats))
}

/// The receiver clock (offset m, drift m/s) of a first fix from `epoch` at the header's
/// initial INS position and velocity: the mean pseudorange and rate residuals of the
/// satellites above the mask.
fn first_fix_clock(header: &Header, epoch: &GnssEpoch) -> Result<(f64, f64), SimError> {
    let i = &header.ins_init;
    let position = geodetic_to_ecef(&Geodetic {
        latitude_rad: i.latitude,
        longitude_rad: i.longitude,
        height_m: i.height,
    })?;
    let velocity = enu_to_ecef(i.velocity_enu, i.latitude, i.longitude);
    let rx = ReceiverEpoch::new(position, velocity, 0.0, 0.0)?;
    let (mut offset, mut drift, mut n) = (0.0, 0.0, 0.0);
    for m in &epoch.measurements {
        let Ok(p) = predict_measurement(&rx, &m.satellite, &header.prediction) else {
            continue; // below the mask
        };
        offset += m.pseudorange_m - p.pseudorange_m;
        drift += m.pseudorange_rate_mps - p.pseudorange_rate_mps;
        n += 1.0;
    }
    if n == 0.0 {
        return Ok((0.0, 0.0));
    }
    Ok((offset / n, drift / n))
}

#[cfg(test)]
mod tests;
