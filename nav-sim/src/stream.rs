//! The time-ordered sensor stream of one run: IMU increments, altimeter samples, GNSS epochs and
//! camera frames for a scenario, a sensor profile and a run seed, deterministic for that seed.
//!
//! Event times are `k / rate` from the start (no accumulated rounding). At equal times the order
//! is IMU, altimeter, GNSS, camera: a measurement at `t` arrives after the IMU step that brings
//! the INS to `t`. The scenario's seed fixes the world (landmark field, satellite clocks and
//! orbit shapes); the run seed draws the sensor errors, so a Monte Carlo batch flies the same
//! world with independent noise.

use nav_runtime::geodesy::{meridian_radius, prime_vertical_radius};
use nav_runtime::ins::{InsInit, SensorCompensation};
use nav_runtime::math::Vec3;
use nav_runtime::quat::Quat;

use crate::altimeter::{AltimeterSample, AltimeterSimulator};
use crate::camera::{CameraFrame, CameraSimulator, LandmarkGenerator};
use crate::error::SimError;
use crate::gnss::{GnssEpoch, GnssSimulator};
use crate::imu::{ImuSample, ImuSimulator};
use crate::profile::SensorProfile;
use crate::random::{gaussian, stream, Purpose};
use crate::scenario::{AlignmentErrors, CameraConfig, Scenario};
use crate::trajectory::{Trajectory, TruthState};

/// One sensor output.
#[derive(Clone, Debug, PartialEq)]
pub enum SensorEvent {
    /// IMU increments over the interval ending at `time_s`.
    Imu(ImuSample),
    /// Barometric height and vertical speed.
    Altimeter(AltimeterSample),
    /// A GNSS epoch (not emitted during outages).
    Gnss(GnssEpoch),
    /// A camera frame.
    Camera(CameraFrame),
}

impl SensorEvent {
    /// The event's time (s).
    pub fn time_s(&self) -> f64 {
        match self {
            Self::Imu(s) => s.time_s,
            Self::Altimeter(s) => s.time_s,
            Self::Gnss(e) => e.time_s,
            Self::Camera(f) => f.time_s,
        }
    }
}

/// The initial state handed to the INS and the alignment errors in it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InitialAlignment {
    /// The INS's initial state (truth + errors).
    pub ins_init: InsInit<f64>,
    /// The truth at t = 0.
    pub truth: TruthState,
    /// East, north position errors (m), computed - true.
    pub position_error_m: (f64, f64),
    /// East, north velocity errors (m/s), computed - true.
    pub velocity_error_mps: (f64, f64),
    /// Attitude error phi (rad, ENU) with `C_true = (I + [phi x]) C_ins`.
    pub attitude_error_rad: Vec3<f64>,
}

/// Which sensor fires next.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Source {
    Imu,
    Altimeter,
    Gnss,
    Camera,
}

/// The sensor stream of one run.
#[derive(Debug)]
pub struct SensorStream {
    trajectory: Trajectory,
    imu: ImuSimulator,
    altimeter: AltimeterSimulator,
    gnss: Option<GnssSimulator>,
    camera: Option<CameraSimulator>,
    camera_config: Option<CameraConfig>,
    initial: InitialAlignment,
    finished: bool,
}

/// Slack on the end time, absorbing the rounding of `k / rate`.
const END_SLACK_S: f64 = 1e-9;

impl SensorStream {
    /// Build the world of `scenario`, the sensors of `profile`, and draw the run `run_seed`'s
    /// errors.
    pub fn new(
        scenario: &Scenario,
        profile: &SensorProfile,
        run_seed: u64,
    ) -> Result<Self, SimError> {
        let trajectory = Trajectory::new(scenario)?;
        let imu = ImuSimulator::new(
            profile.imu,
            scenario.imu.rate_hz,
            stream(run_seed, Purpose::Imu),
        );
        let altimeter = AltimeterSimulator::new(
            scenario.altimeter.clone(),
            stream(run_seed, Purpose::Altimeter),
        );
        let gnss = match &scenario.gnss {
            Some(g) => Some(GnssSimulator::new(
                g.clone(),
                profile.clock,
                profile.pseudorange_sigma_m,
                profile.pseudorange_rate_sigma_mps,
                &mut stream(scenario.seed, Purpose::Constellation),
                stream(run_seed, Purpose::Gnss),
            )?),
            None => None,
        };
        let start = trajectory.truth(0.0)?;
        let camera = match (&scenario.camera, &scenario.landmarks) {
            (Some(c), Some(field)) => {
                let mut origin = start.position;
                origin.height_m = 0.0;
                let generator = LandmarkGenerator::new(
                    field.clone(),
                    scenario.terrain.clone(),
                    origin,
                    scenario.seed,
                    c.moving_share,
                    c.moving_speed_mps,
                );
                Some(CameraSimulator::new(
                    c.clone(),
                    generator,
                    c.pixel_sigma_px.unwrap_or(profile.pixel_sigma_px),
                    stream(run_seed, Purpose::Camera),
                )?)
            }
            _ => None,
        };
        let alignment = if scenario.alignment.from_model {
            &profile.alignment
        } else {
            &scenario.alignment
        };
        let initial = draw_alignment(alignment, &start, run_seed);
        Ok(Self {
            trajectory,
            imu,
            altimeter,
            gnss,
            camera,
            camera_config: scenario.camera.clone(),
            initial,
            finished: false,
        })
    }

    /// The truth generator (for scoring at any time).
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The initial INS state and its errors.
    pub fn initial_alignment(&self) -> &InitialAlignment {
        &self.initial
    }

    /// The GNSS simulator (constellation, prediction configuration), if any.
    pub fn gnss(&self) -> Option<&GnssSimulator> {
        self.gnss.as_ref()
    }

    fn camera_outage(&self, t: f64) -> bool {
        self.camera_config.as_ref().is_some_and(|c| c.in_outage(t))
    }

    /// The camera simulator (calibrated camera), if any.
    pub fn camera(&self) -> Option<&CameraSimulator> {
        self.camera.as_ref()
    }

    fn next_source(&self) -> Option<(f64, Source)> {
        let mut candidates = vec![
            (self.imu.next_time(), Source::Imu),
            (self.altimeter.next_time(), Source::Altimeter),
        ];
        if let Some(g) = &self.gnss {
            candidates.push((g.next_time(), Source::Gnss));
        }
        if let Some(c) = &self.camera {
            candidates.push((c.next_time(), Source::Camera));
        }
        candidates
            .into_iter()
            .filter(|(t, _)| *t <= self.trajectory.duration() + END_SLACK_S)
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
    }

    fn produce(&mut self) -> Result<Option<SensorEvent>, SimError> {
        loop {
            let Some((t, source)) = self.next_source() else {
                return Ok(None);
            };
            let t = t.min(self.trajectory.duration());
            let event = match source {
                Source::Imu => Some(SensorEvent::Imu(self.imu.next_sample(&self.trajectory)?)),
                Source::Altimeter => {
                    let truth = self.trajectory.truth(t)?;
                    Some(SensorEvent::Altimeter(self.altimeter.next_sample(&truth)))
                }
                Source::Gnss => {
                    let truth = self.trajectory.truth(t)?;
                    match self.gnss.as_mut() {
                        Some(g) => g.next_epoch(&truth)?.map(SensorEvent::Gnss),
                        None => None,
                    }
                }
                Source::Camera => {
                    let truth = self.trajectory.truth(t)?;
                    let blackout = self.camera_outage(t);
                    match self.camera.as_mut() {
                        // A blackout frame is still drawn (the tracker's world moves on)
                        // but never delivered.
                        Some(c) => Some(c.next_frame(&truth)?)
                            .filter(|_| !blackout)
                            .map(SensorEvent::Camera),
                        None => None,
                    }
                }
            };
            // Outage epochs produce nothing: move on to the next source.
            if event.is_some() {
                return Ok(event);
            }
        }
    }
}

impl Iterator for SensorStream {
    type Item = Result<SensorEvent, SimError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.finished {
            return None;
        }
        match self.produce() {
            Ok(Some(e)) => Some(Ok(e)),
            Ok(None) => {
                self.finished = true;
                None
            }
            Err(e) => {
                // An error ends the stream: later events would not be consistent.
                self.finished = true;
                Some(Err(e))
            }
        }
    }
}

/// Truth at t = 0 perturbed by the scenario's alignment errors (run seed's alignment stream).
fn draw_alignment(a: &AlignmentErrors, truth: &TruthState, run_seed: u64) -> InitialAlignment {
    let mut rng = stream(run_seed, Purpose::Alignment);
    let de = gaussian(&mut rng, a.position_sigma_m);
    let dn = gaussian(&mut rng, a.position_sigma_m);
    let dve = gaussian(&mut rng, a.velocity_sigma_mps);
    let dvn = gaussian(&mut rng, a.velocity_sigma_mps);
    let phi = Vec3::new(
        gaussian(&mut rng, a.tilt_sigma_deg.to_radians()),
        gaussian(&mut rng, a.tilt_sigma_deg.to_radians()),
        gaussian(&mut rng, a.yaw_sigma_deg.to_radians()),
    );
    let p = &truth.position;
    let lat = p.latitude_rad + dn / (meridian_radius(p.latitude_rad) + p.height_m);
    let lon = p.longitude_rad
        + de / ((prime_vertical_radius(p.latitude_rad) + p.height_m) * p.latitude_rad.cos());
    // C_ins = (I + [phi x])^-1 C_true, exactly: rotate the truth by -phi.
    let attitude = Quat::from_rotation_vector(-phi) * truth.attitude;
    let mut velocity = truth.velocity_enu;
    velocity.x += dve;
    velocity.y += dvn;
    InitialAlignment {
        ins_init: InsInit {
            time: 0.0,
            latitude: lat,
            longitude: lon,
            height: p.height_m,
            velocity_enu: velocity,
            attitude,
            compensation: SensorCompensation::default(),
        },
        truth: *truth,
        position_error_m: (de, dn),
        velocity_error_mps: (dve, dvn),
        attitude_error_rad: phi,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Density, LandmarkField, MapMode};

    fn scenario() -> Scenario {
        let mut s = crate::trajectory::tests::all_legs();
        s.duration_s = Some(20.0);
        s.gnss = Some(ron::from_str("GnssConfig(start_week: 2300, start_tow_s: 100000.0, outages: [Outage(start_s: 5.0, end_s: 8.0)])").unwrap());
        s.landmarks = Some(LandmarkField {
            density: Density::PerKm2(300.0),
            map_sigma_m: 1.0,
            mode: MapMode::MapBuilding,
            map_share: 1.0,
        });
        s.camera = Some(crate::camera::tests::nadir_config());
        s.alignment.position_sigma_m = 3.0;
        s.alignment.yaw_sigma_deg = 0.5;
        s.validate().unwrap();
        s
    }

    fn profile() -> SensorProfile {
        SensorProfile::load(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/tactical.ron"),
        )
        .unwrap()
    }

    #[test]
    fn events_are_time_ordered_complete_and_deterministic() {
        let s = scenario();
        let events: Vec<SensorEvent> = SensorStream::new(&s, &profile(), 7)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        let count = |f: fn(&SensorEvent) -> bool| events.iter().filter(|e| f(e)).count();
        assert_eq!(count(|e| matches!(e, SensorEvent::Imu(_))), 2000);
        assert_eq!(count(|e| matches!(e, SensorEvent::Altimeter(_))), 201);
        // 21 epochs at 1 Hz minus the three at 5, 6, 7 s.
        assert_eq!(count(|e| matches!(e, SensorEvent::Gnss(_))), 18);
        assert_eq!(count(|e| matches!(e, SensorEvent::Camera(_))), 100);
        for w in events.windows(2) {
            assert!(w[0].time_s() <= w[1].time_s());
            // At a tie the IMU comes first.
            if w[0].time_s() == w[1].time_s() {
                assert!(!matches!(w[1], SensorEvent::Imu(_)));
            }
        }
        let frames_with_points = events
            .iter()
            .filter(|e| matches!(e, SensorEvent::Camera(f) if !f.observations.is_empty()))
            .count();
        assert!(frames_with_points > 90);
        // Same seed, same stream; another seed, other noise on the same world.
        let again: Vec<SensorEvent> = SensorStream::new(&s, &profile(), 7)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(events, again);
        let other: Vec<SensorEvent> = SensorStream::new(&s, &profile(), 8)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_ne!(events, other);
        let first_frame = |v: &[SensorEvent]| {
            v.iter()
                .find_map(|e| match e {
                    SensorEvent::Camera(f) => Some(
                        f.observations
                            .iter()
                            .map(|o| o.landmark_id)
                            .collect::<Vec<_>>(),
                    ),
                    _ => None,
                })
                .unwrap()
        };
        assert_eq!(first_frame(&events), first_frame(&other));
    }

    #[test]
    fn alignment_errors_are_what_the_ins_starts_with() {
        let s = scenario();
        let stream = SensorStream::new(&s, &profile(), 3).unwrap();
        let a = stream.initial_alignment();
        let est = nav_runtime::geodesy::Geodetic {
            latitude_rad: a.ins_init.latitude,
            longitude_rad: a.ins_init.longitude,
            height_m: a.ins_init.height,
        };
        let (e, n) = crate::metrics::horizontal_error_m(&est, &a.truth.position).unwrap();
        assert!((e - a.position_error_m.0).abs() < 1e-3 && (n - a.position_error_m.1).abs() < 1e-3);
        // phi recovered from the two attitudes: C_true C_ins^T = I + [phi x].
        let c = a
            .truth
            .attitude
            .to_dcm()
            .mul_mat(&a.ins_init.attitude.to_dcm().transpose());
        let phi = Vec3::new(c.m[2][1], c.m[0][2], c.m[1][0]);
        assert!((phi - a.attitude_error_rad).norm() < 1e-6);
        assert!(a.attitude_error_rad.z.abs() > 0.0 && a.attitude_error_rad.x == 0.0);
    }
}
