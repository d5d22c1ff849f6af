//! Camera simulation: a procedurally generated landmark field over the terrain, and frames of
//! landmark observations through nav-runtime's collinearity prediction `P' = (1/N) A^T (P - S)`
//! from the true pose, with visibility, pixel noise, finite-lifetime track ids, landmarks on
//! moving objects and false matches.
//!
//! The field is cut into square cells of [`CELL_M`] in a grid anchored at the start point (east
//! and north metres along the start's meridian and parallel); each cell's landmarks come from a
//! generator seeded by the cell index alone, so the field is the same however it is visited.

use std::collections::HashMap;

use nav_runtime::camera::{
    Camera, CameraMount, CameraPose, Distortion, Intrinsics, Pixel, Visibility,
};
use nav_runtime::geodesy::{
    enu_to_ecef, geodetic_to_ecef, meridian_radius, prime_vertical_radius, Geodetic,
};
use nav_runtime::math::{Mat3, Vec3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp, Poisson};

use crate::error::SimError;
use crate::random::{cell_stream, gaussian};
use crate::scenario::{CameraConfig, Density, LandmarkField, Terrain};
use crate::trajectory::TruthState;

/// Side of a landmark cell (m).
pub const CELL_M: f64 = 250.0;
/// Closest landmark depth accepted (m).
pub const MIN_RANGE_M: f64 = 1.0;
/// Largest number of landmarks generated in one cell (guards against absurd densities).
pub const MAX_PER_CELL: u64 = 5000;

/// The camera -> body mount of models/blocks/camera.ron:
/// `M = rot_x(roll) rot_y(pitch) rot_z(yaw) rot_z(90 deg)`, angles in degrees. With zero angles
/// it is a nadir camera with the image top towards the nose.
pub fn mount_matrix(roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Mat3<f64> {
    let rx = |a: f64| {
        let (s, c) = a.to_radians().sin_cos();
        Mat3::from_rows([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    };
    let ry = |a: f64| {
        let (s, c) = a.to_radians().sin_cos();
        Mat3::from_rows([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    };
    let rz = |a: f64| {
        let (s, c) = a.to_radians().sin_cos();
        Mat3::from_rows([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    };
    rx(roll_deg)
        .mul_mat(&ry(pitch_deg))
        .mul_mat(&rz(yaw_deg))
        .mul_mat(&rz(90.0))
}

/// A ground landmark.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Landmark {
    /// Unique id (cell and index packed).
    pub id: u64,
    /// True position at t = 0, ECEF (m).
    pub position_ecef: Vec3<f64>,
    /// Geodetic position at t = 0.
    pub position: Geodetic,
    /// The map's position (true + map error), ECEF (m).
    pub map_position_ecef: Vec3<f64>,
    /// Velocity (ENU, m/s); zero unless the landmark sits on a moving object.
    pub velocity_enu: Vec3<f64>,
}

impl Landmark {
    /// Whether the landmark moves.
    pub fn is_moving(&self) -> bool {
        self.velocity_enu.norm() > 0.0
    }

    /// True position at time `t` (s), ECEF.
    pub fn position_at(&self, t: f64) -> Vec3<f64> {
        let p = &self.position;
        self.position_ecef
            + enu_to_ecef(self.velocity_enu.scale(t), p.latitude_rad, p.longitude_rad)
    }
}

/// The landmark field of a scenario.
#[derive(Clone, Debug)]
pub struct LandmarkGenerator {
    field: LandmarkField,
    terrain: Terrain,
    seed: u64,
    origin_lat: f64,
    origin_lon: f64,
    /// Metres per radian of latitude and longitude at the origin.
    north_scale: f64,
    east_scale: f64,
    moving_share: f64,
    moving_speed: f64,
    cache: HashMap<(i64, i64), Vec<Landmark>>,
}

impl LandmarkGenerator {
    /// A field anchored at `origin` (the scenario start); `moving_share` of its landmarks move at
    /// `moving_speed_mps` in random horizontal directions.
    pub fn new(
        field: LandmarkField,
        terrain: Terrain,
        origin: Geodetic,
        seed: u64,
        moving_share: f64,
        moving_speed_mps: f64,
    ) -> Self {
        let lat = origin.latitude_rad;
        Self {
            field,
            terrain,
            seed,
            origin_lat: lat,
            origin_lon: origin.longitude_rad,
            north_scale: meridian_radius(lat),
            east_scale: prime_vertical_radius(lat) * lat.cos(),
            moving_share,
            moving_speed: moving_speed_mps,
            cache: HashMap::new(),
        }
    }

    /// Grid coordinates (east, north metres) of a geodetic position.
    pub fn grid_of(&self, lat: f64, lon: f64) -> (f64, f64) {
        let dlon = libm_remainder(lon - self.origin_lon);
        (
            dlon * self.east_scale,
            (lat - self.origin_lat) * self.north_scale,
        )
    }

    fn geodetic_of(&self, east: f64, north: f64, height: f64) -> Geodetic {
        Geodetic {
            latitude_rad: self.origin_lat + north / self.north_scale,
            longitude_rad: self.origin_lon + east / self.east_scale,
            height_m: height,
        }
    }

    /// The landmarks of cell `(i, j)` (east index, north index).
    pub fn cell(&mut self, i: i64, j: i64) -> Result<&[Landmark], SimError> {
        if !self.cache.contains_key(&(i, j)) {
            let generated = self.generate(i, j)?;
            self.cache.insert((i, j), generated);
        }
        Ok(self.cache.get(&(i, j)).map(Vec::as_slice).unwrap_or(&[]))
    }

    fn generate(&self, i: i64, j: i64) -> Result<Vec<Landmark>, SimError> {
        let mut rng = cell_stream(self.seed, i, j);
        let (e0, n0) = (i as f64 * CELL_M, j as f64 * CELL_M);
        let offsets: Vec<(f64, f64)> = match self.field.density {
            Density::PerKm2(d) => {
                let mean = d * CELL_M * CELL_M / 1e6;
                let count = Poisson::new(mean)
                    .map(|p| p.sample(&mut rng) as u64)
                    .unwrap_or(0)
                    .min(MAX_PER_CELL);
                (0..count)
                    .map(|_| (rng.random::<f64>() * CELL_M, rng.random::<f64>() * CELL_M))
                    .collect()
            }
            Density::SpacingM(s) => {
                // Grid points k * s that fall in this cell.
                let first = |o: f64| (o / s).ceil() as i64;
                let last = |o: f64| ((o + CELL_M) / s).ceil() as i64 - 1;
                let mut v = Vec::new();
                for a in first(e0)..=last(e0) {
                    for b in first(n0)..=last(n0) {
                        v.push((a as f64 * s - e0, b as f64 * s - n0));
                    }
                }
                v.truncate(MAX_PER_CELL as usize);
                v
            }
        };
        let mut out = Vec::with_capacity(offsets.len());
        for (k, (de, dn)) in offsets.into_iter().enumerate() {
            let (east, north) = (e0 + de, n0 + dn);
            let position = self.geodetic_of(east, north, self.terrain.height_m(east, north));
            let position_ecef = geodetic_to_ecef(&position)?;
            let sigma = self.field.map_sigma_m;
            let map_error = Vec3::new(
                gaussian(&mut rng, sigma),
                gaussian(&mut rng, sigma),
                gaussian(&mut rng, sigma),
            );
            let moving = rng.random::<f64>() < self.moving_share;
            let direction = rng.random::<f64>() * 2.0 * std::f64::consts::PI;
            let velocity_enu = if moving && self.moving_speed > 0.0 {
                Vec3::new(direction.sin(), direction.cos(), 0.0).scale(self.moving_speed)
            } else {
                Vec3::zero()
            };
            out.push(Landmark {
                id: pack_id(i, j, k as u64),
                position_ecef,
                position,
                map_position_ecef: position_ecef
                    + enu_to_ecef(map_error, position.latitude_rad, position.longitude_rad),
                velocity_enu,
            });
        }
        Ok(out)
    }
}

/// Wrap a longitude difference into (-pi, pi].
fn libm_remainder(x: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    x - two_pi * (x / two_pi).round()
}

/// 24 bits of east index, 24 of north index, 16 of landmark index.
fn pack_id(i: i64, j: i64, k: u64) -> u64 {
    let bias = 1i64 << 23;
    let (a, b) = ((i + bias) as u64 & 0xFF_FFFF, (j + bias) as u64 & 0xFF_FFFF);
    (a << 40) | (b << 16) | (k & 0xFFFF)
}

/// What the simulator knows about an observation (not for the filter).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObservationTruth {
    /// The landmark's true position at the frame time, ECEF (m).
    pub position_ecef: Vec3<f64>,
    /// The noise-free pixel of the true landmark.
    pub pixel: Pixel<f64>,
    /// The landmark sits on a moving object.
    pub is_moving: bool,
    /// The reported pixel belongs to another point (false match).
    pub is_false_match: bool,
}

/// One tracked image point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// Track id: the same while the tracker follows the point.
    pub track_id: u64,
    /// Landmark id (for map look-up and bookkeeping).
    pub landmark_id: u64,
    /// Measured pixel (noise applied; distortion-free camera).
    pub pixel: Pixel<f64>,
    /// The map position (true + map error), ECEF (m).
    pub map_position_ecef: Vec3<f64>,
    /// Truth for scoring.
    pub truth: ObservationTruth,
}

/// All observations of one image.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraFrame {
    /// Exposure time (s).
    pub time_s: f64,
    /// The observations, sorted by track id.
    pub observations: Vec<Observation>,
}

#[derive(Clone, Copy, Debug)]
struct Track {
    id: u64,
    ends_s: f64,
}

/// Produces camera frames from the truth.
#[derive(Clone, Debug)]
pub struct CameraSimulator {
    config: CameraConfig,
    camera: Camera<f64>,
    pixel_sigma: f64,
    field: LandmarkGenerator,
    rng: ChaCha8Rng,
    tracks: HashMap<u64, Track>,
    next_track: u64,
    index: u64,
}

impl CameraSimulator {
    /// A camera per `config` looking at `field`; `pixel_sigma_px` is the noise to apply.
    pub fn new(
        config: CameraConfig,
        field: LandmarkGenerator,
        pixel_sigma_px: f64,
        rng: ChaCha8Rng,
    ) -> Result<Self, SimError> {
        let intrinsics = Intrinsics::new(
            config.fx,
            config.fy,
            config.cx,
            config.cy,
            config.width,
            config.height,
            Distortion::default(),
        )?;
        let m = mount_matrix(
            config.mount_roll_deg,
            config.mount_pitch_deg,
            config.mount_yaw_deg,
        );
        let mount = CameraMount::new(m, Vec3::from_array(config.lever_arm_m))?;
        Ok(Self {
            camera: Camera { intrinsics, mount },
            pixel_sigma: pixel_sigma_px,
            config,
            field,
            rng,
            tracks: HashMap::new(),
            next_track: 1,
            index: 1,
        })
    }

    /// The calibrated camera (for the filter's prediction).
    pub fn camera(&self) -> &Camera<f64> {
        &self.camera
    }

    /// Time of the next frame (s).
    pub fn next_time(&self) -> f64 {
        self.index as f64 / self.config.rate_hz
    }

    /// The landmark field.
    pub fn field_mut(&mut self) -> &mut LandmarkGenerator {
        &mut self.field
    }

    /// The true camera pose of a truth state.
    pub fn pose(&self, truth: &TruthState) -> Result<CameraPose<f64>, SimError> {
        Ok(CameraPose::from_ins(
            truth.position_ecef,
            truth.position.latitude_rad,
            truth.position.longitude_rad,
            &truth.attitude.to_dcm(),
            &self.camera.mount,
        )?)
    }

    /// Grid cells that may hold visible landmarks: the bounding box of the image corners' rays
    /// hitting the lowest ground (or `max_range_m` out), plus one cell of margin.
    fn candidate_cells(&self, truth: &TruthState) -> Vec<(i64, i64)> {
        let c = &self.config;
        let c_bn = truth.attitude.to_dcm();
        let m = self.camera.mount.camera_to_body();
        let ground = match self.field.terrain {
            Terrain::Flat { height_m } => height_m,
            Terrain::Undulating {
                base_height_m,
                amplitude_m,
                ..
            } => base_height_m - amplitude_m,
        };
        let depth = (truth.position.height_m - ground).max(1.0);
        let (e, n) = self
            .field
            .grid_of(truth.position.latitude_rad, truth.position.longitude_rad);
        let (mut lo_e, mut hi_e, mut lo_n, mut hi_n) = (e, e, n, n);
        for &(u, v) in &[
            (0.0, 0.0),
            (c.width, 0.0),
            (0.0, c.height),
            (c.width, c.height),
        ] {
            let ray =
                c_bn.mul_mat(&m)
                    .mul_vec(Vec3::new((u - c.cx) / c.fx, (v - c.cy) / c.fy, 1.0));
            let horizontal = ray.x.hypot(ray.y).max(1e-12);
            let reach = if ray.z < -1e-9 {
                (depth / -ray.z * horizontal).min(c.max_range_m)
            } else {
                c.max_range_m
            };
            let (pe, pn) = (
                e + ray.x / horizontal * reach,
                n + ray.y / horizontal * reach,
            );
            lo_e = lo_e.min(pe);
            hi_e = hi_e.max(pe);
            lo_n = lo_n.min(pn);
            hi_n = hi_n.max(pn);
        }
        let idx = |x: f64| (x / CELL_M).floor() as i64;
        let mut cells = Vec::new();
        for i in idx(lo_e) - 1..=idx(hi_e) + 1 {
            for j in idx(lo_n) - 1..=idx(hi_n) + 1 {
                cells.push((i, j));
            }
        }
        cells
    }

    /// Observe the landmarks at the next frame time from `truth` (which must be at that time).
    pub fn next_frame(&mut self, truth: &TruthState) -> Result<CameraFrame, SimError> {
        let t = truth.time_s;
        let pose = self.pose(truth)?;
        let mut visible = Vec::new();
        for (i, j) in self.candidate_cells(truth) {
            for lm in self.field.cell(i, j)?.iter() {
                let p = lm.position_at(t);
                if (p - pose.position_ecef).norm() > self.config.max_range_m {
                    continue;
                }
                let projection = self.camera.predict(p, &pose, MIN_RANGE_M)?;
                if let (Visibility::Visible, Some(pixel)) =
                    (projection.visibility, projection.pixel)
                {
                    visible.push((*lm, p, pixel));
                }
            }
        }
        // Existing tracks keep their budget first, then new landmarks in id order.
        visible.sort_by_key(|(lm, _, _)| {
            (
                self.tracks.get(&lm.id).map(|tr| tr.id).unwrap_or(u64::MAX),
                lm.id,
            )
        });
        visible.truncate(self.config.max_tracks);
        let mut tracks = HashMap::with_capacity(visible.len());
        let mut observations = Vec::with_capacity(visible.len());
        for (lm, p, pixel) in visible {
            let track = match self.tracks.get(&lm.id) {
                Some(tr) if tr.ends_s > t => *tr,
                _ => self.new_track(t),
            };
            tracks.insert(lm.id, track);
            let false_match = self.rng.random::<f64>() < self.config.false_match_share;
            let measured = if false_match {
                Pixel {
                    u: self.rng.random::<f64>() * self.config.width - 0.5,
                    v: self.rng.random::<f64>() * self.config.height - 0.5,
                }
            } else {
                Pixel {
                    u: pixel.u + gaussian(&mut self.rng, self.pixel_sigma),
                    v: pixel.v + gaussian(&mut self.rng, self.pixel_sigma),
                }
            };
            observations.push(Observation {
                track_id: track.id,
                landmark_id: lm.id,
                pixel: measured,
                map_position_ecef: lm.map_position_ecef,
                truth: ObservationTruth {
                    position_ecef: p,
                    pixel,
                    is_moving: lm.is_moving(),
                    is_false_match: false_match,
                },
            });
        }
        self.tracks = tracks;
        observations.sort_by_key(|o| o.track_id);
        self.index += 1;
        Ok(CameraFrame {
            time_s: t,
            observations,
        })
    }

    fn new_track(&mut self, t: f64) -> Track {
        let id = self.next_track;
        self.next_track += 1;
        let life = match self.config.track_lifetime_s {
            Some(mean) => Exp::new(1.0 / mean)
                .map(|d| d.sample(&mut self.rng))
                .unwrap_or(f64::INFINITY),
            None => f64::INFINITY,
        };
        Track {
            id,
            ends_s: t + life,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::random::{stream, Purpose};
    use crate::scenario::MapMode;
    use nav_runtime::quat::Quat;

    pub(crate) fn nadir_config() -> CameraConfig {
        ron::from_str(
            "CameraConfig(fx: 400.0, fy: 400.0, cx: 320.0, cy: 240.0, width: 640.0, height: 480.0, rate_hz: 5.0)",
        )
        .unwrap()
    }

    fn origin() -> Geodetic {
        Geodetic::from_degrees(46.0, 7.0, 0.0)
    }

    fn field(density: Density) -> LandmarkGenerator {
        LandmarkGenerator::new(
            LandmarkField {
                density,
                map_sigma_m: 0.0,
                mode: MapMode::MapBuilding,
                map_share: 1.0,
            },
            Terrain::Flat { height_m: 0.0 },
            origin(),
            42,
            0.0,
            0.0,
        )
    }

    /// A level truth state at `height` heading `yaw_deg`, above the origin.
    fn hover(height: f64, yaw_deg: f64) -> TruthState {
        let mut p = origin();
        p.height_m = height;
        TruthState {
            time_s: 0.2,
            position: p,
            position_ecef: geodetic_to_ecef(&p).unwrap(),
            velocity_enu: Vec3::zero(),
            velocity_ecef: Vec3::zero(),
            acceleration_enu: Vec3::zero(),
            attitude: Quat::from_euler(0.0, 0.0, yaw_deg.to_radians()),
            roll: 0.0,
            pitch: 0.0,
            yaw: yaw_deg.to_radians(),
            angular_rate_body: Vec3::zero(),
            body_rate_nav: Vec3::zero(),
            specific_force_body: Vec3::zero(),
            distance_m: 0.0,
        }
    }

    #[test]
    fn nadir_projection_matches_a_hand_computation() {
        let sim = CameraSimulator::new(
            nadir_config(),
            field(Density::SpacingM(50.0)),
            0.0,
            stream(1, Purpose::Camera),
        )
        .unwrap();
        // Heading north at 400 m: image right = east, image down = south, depth = 400 m.
        let truth = hover(400.0, 0.0);
        let pose = sim.pose(&truth).unwrap();
        let (lat, lon) = (origin().latitude_rad, origin().longitude_rad);
        let ground = |e: f64, n: f64| {
            let up = geodetic_to_ecef(&origin()).unwrap();
            up + enu_to_ecef(Vec3::new(e, n, 0.0), lat, lon)
        };
        // 60 m east, 30 m north: u = 320 + 400 * 60/400 = 380, v = 240 - 400 * 30/400 = 210.
        // (The ground point is 400 m below along the ellipsoid normal, exact to the curvature
        // drop of 60^2 / 2R = 0.3 mm.)
        let px = sim
            .camera()
            .predict(ground(60.0, 30.0), &pose, 1.0)
            .unwrap()
            .pixel
            .unwrap();
        assert!(
            (px.u - 380.0).abs() < 1e-3 && (px.v - 210.0).abs() < 1e-3,
            "{px:?}"
        );
        // Heading east: image right = south, image down = west.
        let truth = hover(400.0, 90.0);
        let pose = sim.pose(&truth).unwrap();
        let px = sim
            .camera()
            .predict(ground(60.0, 30.0), &pose, 1.0)
            .unwrap()
            .pixel
            .unwrap();
        assert!(
            (px.u - (320.0 - 30.0)).abs() < 1e-3 && (px.v - (240.0 - 60.0)).abs() < 1e-3,
            "{px:?}"
        );
        // A 10 deg mount pitch about body y tilts the view: a point straight below the camera
        // moves by fy tan(10 deg) along the image's vertical axis.
        let mut cfg = nadir_config();
        cfg.mount_pitch_deg = 10.0;
        let tilted = CameraSimulator::new(
            cfg,
            field(Density::SpacingM(50.0)),
            0.0,
            stream(1, Purpose::Camera),
        )
        .unwrap();
        let truth = hover(400.0, 0.0);
        let pose = tilted.pose(&truth).unwrap();
        let px = tilted
            .camera()
            .predict(ground(0.0, 0.0), &pose, 1.0)
            .unwrap()
            .pixel
            .unwrap();
        let shift = 400.0 * 10f64.to_radians().tan();
        assert!((px.u - 320.0).abs() < 1e-3, "{px:?}");
        assert!(((px.v - 240.0).abs() - shift).abs() < 1e-3, "{px:?}");
    }

    #[test]
    fn frames_hold_only_visible_landmarks_with_the_requested_noise() {
        let mut cfg = nadir_config();
        cfg.max_tracks = 10_000;
        let mut sim = CameraSimulator::new(
            cfg.clone(),
            field(Density::SpacingM(20.0)),
            0.0,
            stream(2, Purpose::Camera),
        )
        .unwrap();
        let truth = hover(200.0, 0.0);
        let frame = sim.next_frame(&truth).unwrap();
        // Footprint 320 m x 240 m at 200 m height on a 20 m grid: 16 x 12 = 192 points.
        let n = frame.observations.len();
        assert!((170..=210).contains(&n), "{n}");
        for o in &frame.observations {
            assert!(
                o.pixel.u >= -0.5 && o.pixel.u <= 639.5 && o.pixel.v >= -0.5 && o.pixel.v <= 479.5
            );
            assert_eq!(o.pixel, o.truth.pixel);
        }
        // With noise: the residuals have the requested spread.
        let mut noisy = CameraSimulator::new(
            cfg,
            field(Density::SpacingM(10.0)),
            0.7,
            stream(3, Purpose::Camera),
        )
        .unwrap();
        let frame = noisy.next_frame(&truth).unwrap();
        let r: Vec<f64> = frame
            .observations
            .iter()
            .flat_map(|o| [o.pixel.u - o.truth.pixel.u, o.pixel.v - o.truth.pixel.v])
            .collect();
        let std = (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt();
        assert!((std / 0.7 - 1.0).abs() < 0.06, "{std} over {}", r.len());
    }

    #[test]
    fn density_moving_share_and_false_matches_follow_the_config() {
        let mut gen = LandmarkGenerator::new(
            LandmarkField {
                density: Density::PerKm2(400.0),
                map_sigma_m: 2.0,
                mode: MapMode::KnownMap,
                map_share: 1.0,
            },
            Terrain::Undulating {
                base_height_m: 300.0,
                amplitude_m: 20.0,
                wavelength_m: 1500.0,
            },
            origin(),
            5,
            0.25,
            4.0,
        );
        let (mut count, mut moving, mut err2) = (0usize, 0usize, 0.0);
        for i in -10..10 {
            for j in -10..10 {
                for lm in gen.cell(i, j).unwrap() {
                    count += 1;
                    moving += lm.is_moving() as usize;
                    err2 += (lm.map_position_ecef - lm.position_ecef)
                        .dot(lm.map_position_ecef - lm.position_ecef);
                    assert!((lm.position.height_m - 300.0).abs() <= 20.0 + 1e-9);
                    if lm.is_moving() {
                        assert!((lm.velocity_enu.norm() - 4.0).abs() < 1e-12);
                    }
                }
            }
        }
        // 25 km^2 at 400 / km^2 = 10 000 expected (Poisson sd 100).
        assert!((9_600..10_400).contains(&count), "{count}");
        assert!((moving as f64 / count as f64 - 0.25).abs() < 0.02);
        assert!(((err2 / (3.0 * count as f64)).sqrt() - 2.0).abs() < 0.05);
        // The same cell is the same however it is reached.
        let again = field(Density::PerKm2(400.0)).cell(3, -2).unwrap().to_vec();
        let other = field(Density::PerKm2(400.0)).cell(3, -2).unwrap().to_vec();
        assert_eq!(again, other);

        let mut cfg = nadir_config();
        cfg.max_tracks = 10_000;
        cfg.false_match_share = 0.2;
        let mut sim = CameraSimulator::new(
            cfg,
            field(Density::SpacingM(8.0)),
            0.0,
            stream(4, Purpose::Camera),
        )
        .unwrap();
        let frame = sim.next_frame(&hover(200.0, 0.0)).unwrap();
        let share = frame
            .observations
            .iter()
            .filter(|o| o.truth.is_false_match)
            .count() as f64
            / frame.observations.len() as f64;
        assert!(
            (share - 0.2).abs() < 0.04,
            "{share} of {}",
            frame.observations.len()
        );
    }

    #[test]
    fn tracks_persist_while_visible_and_end_after_their_lifetime() {
        let mut cfg = nadir_config();
        cfg.max_tracks = 10_000;
        cfg.track_lifetime_s = Some(2.0);
        let mut sim = CameraSimulator::new(
            cfg,
            field(Density::SpacingM(40.0)),
            0.0,
            stream(6, Purpose::Camera),
        )
        .unwrap();
        let mut first_seen: HashMap<u64, f64> = HashMap::new();
        let mut longest: f64 = 0.0;
        let mut ids_per_landmark: HashMap<u64, std::collections::HashSet<u64>> = HashMap::new();
        for k in 0..100 {
            let mut truth = hover(300.0, 0.0);
            truth.time_s = k as f64 * 0.2;
            let frame = sim.next_frame(&truth).unwrap();
            for o in &frame.observations {
                let t0 = *first_seen.entry(o.track_id).or_insert(truth.time_s);
                longest = longest.max(truth.time_s - t0);
                ids_per_landmark
                    .entry(o.landmark_id)
                    .or_default()
                    .insert(o.track_id);
            }
        }
        // Exponential lifetimes with a 2 s mean over 20 s: every landmark got new tracks, and
        // no track outlived the longest draw (a few means).
        assert!(longest < 20.0);
        let mean_tracks = ids_per_landmark.values().map(|s| s.len()).sum::<usize>() as f64
            / ids_per_landmark.len() as f64;
        // About 20 s / 2 s = 10 tracks per landmark (at least 5, at most 15).
        assert!((5.0..15.0).contains(&mean_tracks), "{mean_tracks}");
        // Without a lifetime, a hovering camera keeps every track.
        let mut cfg = nadir_config();
        cfg.max_tracks = 10_000;
        let mut sim = CameraSimulator::new(
            cfg,
            field(Density::SpacingM(40.0)),
            0.0,
            stream(6, Purpose::Camera),
        )
        .unwrap();
        let a = sim.next_frame(&hover(300.0, 0.0)).unwrap();
        let b = sim.next_frame(&hover(300.0, 0.0)).unwrap();
        let ids = |f: &CameraFrame| {
            f.observations
                .iter()
                .map(|o| o.track_id)
                .collect::<Vec<_>>()
        };
        assert_eq!(ids(&a), ids(&b));
    }
}
