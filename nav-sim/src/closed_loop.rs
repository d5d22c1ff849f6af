//! The closed loop: a scenario's sensor stream driving nav-runtime's [`Navigator`] (strapdown
//! INS, a navsynth-generated filter at 10 Hz, GNSS with fault detection, camera landmarks with
//! the moving-object screen, closed-loop feedback), compared with the truth at every filter
//! step.

use nav_runtime::camera::Pixel;
use nav_runtime::filter::{
    ErrorStateFilter, GnssFilter, InsErrorFilter, LandmarkFilter, NavSnapshot,
};
use nav_runtime::geodesy::{
    ecef_to_geodetic, geodetic_to_ecef, meridian_radius, prime_vertical_radius, Geodetic,
};
use nav_runtime::integrity::IntegrityConfig;
use nav_runtime::landmarks::ray_terrain_intersection;
use nav_runtime::landmarks::{LandmarkMode, MapEntry};
use nav_runtime::math::Vec3;
use nav_runtime::navigator::{
    GnssObservation, ImageObservation, Navigator, NavigatorConfig, MAX_OBSERVATIONS,
};

use crate::camera::mount_matrix;
use crate::filters;
use crate::integrity_score::IntegrityScore;
use crate::metrics::{horizontal_error_m, normalized_squared_error, percent_of_distance};
use crate::scenario::{MapMode, Scenario};
use crate::stream::{SensorEvent, SensorStream};
use crate::{SensorProfile, SimError};

/// The class profiles with a generated filter built in (`build.rs`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterClass {
    /// models/navigation.ron.
    Navigation,
    /// models/tactical.ron.
    Tactical,
    /// models/mems.ron.
    Mems,
}

impl FilterClass {
    /// The state names of the built-in filter (to check that a model is the one it was
    /// generated from).
    pub fn state_names(self) -> &'static [&'static str] {
        match self {
            Self::Navigation => &filters::navigation::STATE_NAMES,
            Self::Tactical => &filters::tactical::STATE_NAMES,
            Self::Mems => &filters::mems::STATE_NAMES,
        }
    }

    /// [`nav_model::Model::fingerprint`] of the model file the built-in filter was generated
    /// from (by this build): a model that differs from it would be simulated with a filter
    /// that is not its own.
    pub fn model_fingerprint(self) -> u64 {
        match self {
            Self::Navigation => filters::navigation::MODEL_FINGERPRINT,
            Self::Tactical => filters::tactical::MODEL_FINGERPRINT,
            Self::Mems => filters::mems::MODEL_FINGERPRINT,
        }
    }

    /// The class of a shipped model by its name (`navigation`, `tactical`, `mems`).
    pub fn from_model_name(name: &str) -> Option<Self> {
        match name {
            "navigation" => Some(Self::Navigation),
            "tactical" => Some(Self::Tactical),
            "mems" => Some(Self::Mems),
            _ => None,
        }
    }
}

/// The state at one filter step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub time_s: f64,
    /// Distance flown, m.
    pub distance_m: f64,
    /// True horizontal position (east, north) relative to the start, m.
    pub truth_en_m: (f64, f64),
    /// Horizontal position error (east, north), m, estimate - truth.
    pub error_en_m: (f64, f64),
    /// Horizontal velocity error (east, north), m/s, estimate - truth.
    pub velocity_error_en_mps: (f64, f64),
    /// Filter horizontal sigma, m: `sqrt(sigma_east^2 + sigma_north^2)`.
    pub sigma_h_m: f64,
    /// Filter sigma of the east and north position errors, m.
    pub sigma_en_m: (f64, f64),
    /// NEES of the horizontal position and velocity errors against the filter's covariance of
    /// its four states (chi-square with 4 dof for a consistent filter); `None` when that
    /// covariance block is not positive definite.
    pub nees: Option<f64>,
    /// GNSS measurements were available at the last epoch.
    pub gnss: bool,
    /// Landmark slots in use.
    pub slots_in_use: usize,
}

/// A whole run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Run {
    /// One sample per filter step (10 Hz).
    pub samples: Vec<Sample>,
    /// GNSS epochs processed, satellites excluded, pseudorange updates accepted / rejected.
    pub gnss_epochs: usize,
    /// Satellites excluded by fault detection.
    pub gnss_excluded: usize,
    /// Pseudorange updates accepted.
    pub gnss_accepted: usize,
    /// Pseudorange updates rejected by the gate.
    pub gnss_rejected: usize,
    /// Landmark updates accepted.
    pub landmark_accepted: usize,
    /// Landmark updates rejected by the gate.
    pub landmark_rejected: usize,
    /// Landmark slots initialised.
    pub landmark_initialised: usize,
    /// Tracks banned as moving.
    pub landmark_banned: usize,
    /// The integrity monitor's decisions scored against the injected faults.
    pub integrity: IntegrityScore,
    /// The gyro biases the simulated IMU drew for this run (body axes, at the first sample),
    /// in units of the profile's gyro bias sigma. A GNSS-denied map-building flight cannot
    /// observe heading, so the vertical (z) one sets how far its error drifts: a run that ends
    /// outside 3 sigma is judged against this draw.
    pub gyro_bias_draw_sigmas: [f64; 3],
}

impl Run {
    /// Final horizontal error, m.
    pub fn final_error_m(&self) -> f64 {
        self.samples
            .last()
            .map_or(f64::NAN, |s| libm::hypot(s.error_en_m.0, s.error_en_m.1))
    }

    /// Final error in % of the distance flown.
    pub fn final_percent_of_distance(&self) -> Option<f64> {
        let s = self.samples.last()?;
        percent_of_distance(libm::hypot(s.error_en_m.0, s.error_en_m.1), s.distance_m)
    }

    /// The first sample at or after `distance_m` flown.
    pub fn at_distance(&self, distance_m: f64) -> Option<&Sample> {
        self.samples.iter().find(|s| s.distance_m >= distance_m)
    }

    /// A summary table: error figures at the end, at 10 km and 100 km, and the counters.
    pub fn summary(&self) -> String {
        use std::fmt::Write as _;
        let mut t = String::new();
        let err = |s: &Sample| libm::hypot(s.error_en_m.0, s.error_en_m.1);
        let (mut max, mut sum2) = (0.0_f64, 0.0);
        for s in &self.samples {
            max = max.max(err(s));
            sum2 += err(s) * err(s);
        }
        let rms = (sum2 / self.samples.len().max(1) as f64).sqrt();
        let _ = writeln!(t, "{:<34} {:>12}", "figure", "value");
        if let Some(last) = self.samples.last() {
            let _ = writeln!(t, "{:<34} {:>12.1}", "duration (s)", last.time_s);
            let _ = writeln!(t, "{:<34} {:>12.0}", "distance flown (m)", last.distance_m);
            let _ = writeln!(
                t,
                "{:<34} {:>12.2}",
                "final horizontal error (m)",
                err(last)
            );
            let _ = writeln!(
                t,
                "{:<34} {:>12.2}",
                "final horizontal sigma (m)", last.sigma_h_m
            );
        }
        for km in [10.0, 100.0] {
            if let Some(s) = self.at_distance(km * 1000.0) {
                let _ = writeln!(
                    t,
                    "{:<34} {:>12.3}",
                    format!("error at {km:.0} km (% of distance)"),
                    100.0 * err(s) / s.distance_m
                );
            }
        }
        let _ = writeln!(t, "{:<34} {:>12.2}", "max horizontal error (m)", max);
        let _ = writeln!(t, "{:<34} {:>12.2}", "RMS horizontal error (m)", rms);
        let _ = writeln!(t, "{:<34} {:>12}", "GNSS epochs", self.gnss_epochs);
        let _ = writeln!(
            t,
            "{:<34} {:>12}",
            "pseudoranges accepted / rejected",
            format!("{} / {}", self.gnss_accepted, self.gnss_rejected)
        );
        let _ = writeln!(
            t,
            "{:<34} {:>12}",
            "satellites excluded (FDE)", self.gnss_excluded
        );
        let _ = writeln!(
            t,
            "{:<34} {:>12}",
            "landmark updates accepted / rej.",
            format!("{} / {}", self.landmark_accepted, self.landmark_rejected)
        );
        let _ = writeln!(
            t,
            "{:<34} {:>12}",
            "landmark slots initialised", self.landmark_initialised
        );
        let _ = writeln!(
            t,
            "{:<34} {:>12}",
            "tracks banned as moving", self.landmark_banned
        );
        let nees: Vec<f64> = self.samples.iter().filter_map(|s| s.nees).collect();
        if !nees.is_empty() {
            let _ = writeln!(
                t,
                "{:<34} {:>12.2}",
                "mean NEES (4 dof: E,N pos+vel)",
                nees.iter().sum::<f64>() / nees.len() as f64
            );
        }
        if let Some(last) = self.samples.last() {
            let _ = writeln!(
                t,
                "{:<34} {:>12.2}",
                "final error / sigma (horizontal)",
                libm::hypot(last.error_en_m.0, last.error_en_m.1) / last.sigma_h_m
            );
        }
        let i = &self.integrity;
        let pct = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{:.1} %", 100.0 * v));
        if i.spoofed > 0 {
            let _ = writeln!(
                t,
                "{:<34} {:>12}",
                "spoofed pseudoranges refused",
                format!("{} / {}", i.spoofed_refused, i.spoofed)
            );
            let _ = writeln!(
                t,
                "{:<34} {:>12}",
                format!(
                    "  of those > {:.0} m",
                    crate::integrity_score::SPOOF_DETECTABLE_M
                ),
                format!(
                    "{} / {}",
                    i.spoofed_detectable_refused, i.spoofed_detectable
                )
            );
            let first = match (i.first_spoof_refusal_s, i.spoof_error_at_refusal_m) {
                (Some(t), Some(e)) => format!("{t:.0} s, {e:.1} m"),
                _ => "never".into(),
            };
            let _ = writeln!(
                t,
                "{:<34} {:>12}",
                "first spoof refusal (time, error)", first
            );
        }
        let _ = writeln!(
            t,
            "{:<34} {:>12}",
            "healthy excluded / gated (rate)",
            format!(
                "{} / {} ({})",
                i.healthy_excluded,
                i.healthy_rejected,
                pct(i.false_exclusion_rate())
            )
        );
        let tr = i.track_rates();
        if tr.moving + tr.fixed > 0 {
            let share = |banned: usize, of: usize, rate: Option<f64>| {
                format!("{banned} / {of} ({})", pct(rate))
            };
            let rows = [
                (
                    "moving tracks banned",
                    share(tr.moving_banned, tr.moving, tr.detection_rate()),
                ),
                (
                    "static tracks banned",
                    share(tr.fixed_banned, tr.fixed, tr.false_alarm_rate()),
                ),
                (
                    "  moving / static, slot holders",
                    format!(
                        "{}, {}",
                        share(
                            tr.moving_slotted_banned,
                            tr.moving_slotted,
                            tr.slotted_detection_rate()
                        ),
                        share(
                            tr.fixed_slotted_banned,
                            tr.fixed_slotted,
                            tr.slotted_false_alarm_rate()
                        )
                    ),
                ),
            ];
            for (label, value) in rows {
                let _ = writeln!(t, "{label:<34} {value:>12}");
            }
        }
        t
    }

    /// The samples as CSV, one row per filter step: time, distance, true east/north (m from
    /// the start), position and velocity errors, horizontal sigma, NEES (empty when undefined),
    /// GNSS in use, landmark slots in use.
    pub fn csv(&self) -> String {
        use std::fmt::Write as _;
        let mut t = String::from(
            "time_s,distance_m,truth_east_m,truth_north_m,error_east_m,error_north_m,\
             velocity_error_east_mps,velocity_error_north_mps,sigma_east_m,sigma_north_m,sigma_h_m,nees,gnss,slots\n",
        );
        for s in &self.samples {
            let nees = s.nees.map_or(String::new(), |n| format!("{n:.3}"));
            let _ = writeln!(
                t,
                "{:.2},{:.1},{:.2},{:.2},{:.4},{:.4},{:.5},{:.5},{:.4},{:.4},{:.4},{},{},{}",
                s.time_s,
                s.distance_m,
                s.truth_en_m.0,
                s.truth_en_m.1,
                s.error_en_m.0,
                s.error_en_m.1,
                s.velocity_error_en_mps.0,
                s.velocity_error_en_mps.1,
                s.sigma_en_m.0,
                s.sigma_en_m.1,
                s.sigma_h_m,
                nees,
                u8::from(s.gnss),
                s.slots_in_use
            );
        }
        t
    }
}

/// Runs `scenario` with the generated filter of `class`, sensor errors from `profile`,
/// noise seed `seed`.
pub fn run(
    class: FilterClass,
    scenario: &Scenario,
    profile: &SensorProfile,
    seed: u64,
) -> Result<Run, SimError> {
    macro_rules! with {
        ($m:ident) => {{
            use filters::$m as f;
            run_with::<f::Filter, 8>(
                scenario,
                profile,
                seed,
                f::Filter::new(),
                f::INTEGRITY,
                [f::idx::X1, f::idx::X2, f::idx::X3, f::idx::X4],
                (f::idx::DR1_1, 3),
            )
        }};
    }
    match class {
        FilterClass::Navigation => with!(navigation),
        FilterClass::Tactical => with!(tactical),
        FilterClass::Mems => with!(mems),
    }
}

/// The filter's sigma of state `i` (NaN when out of range).
fn sigma_of<F: ErrorStateFilter<Real = f64>>(filter: &F, i: usize) -> f64 {
    filter.covariance(i, i).map_or(f64::NAN, f64::sqrt)
}

/// NEES of the horizontal position and velocity `error` (east, north position; east, north
/// velocity) against the filter's covariance of `states` (the same four quantities).
fn horizontal_nees<F: ErrorStateFilter<Real = f64>>(
    filter: &F,
    states: &[usize; 4],
    error: [f64; 4],
) -> Option<f64> {
    let mut cov = [0.0; 16];
    for (a, &i) in states.iter().enumerate() {
        for (b, &j) in states.iter().enumerate() {
            cov[4 * a + b] = filter.covariance(i, j)?;
        }
    }
    normalized_squared_error(&error, &cov).ok()
}

/// Refinements of a camera ray's intersection with the terrain model: each moves the ground
/// point by the slope times the previous height error, so the error shrinks by the slope times
/// the ray's tangent per step (0.04 x 1 on the steepest Table 1 hills: 4 steps leave 3e-6 of
/// the first error).
const TERRAIN_REFINEMENTS: usize = 4;

/// Plane waves in a terrain-model error field: enough for a near-Gaussian field (the sum's
/// excess kurtosis is -1.5 / this).
const TERRAIN_ERROR_WAVES: usize = 64;

/// A smooth random field with a Gaussian correlation, as a sum of random plane waves
/// (random Fourier features): `sigma sqrt(2 / K) sum cos(k_i . x + phi_i)` with each
/// wavenumber component drawn from N(0, 1 / L^2), which makes the correlation
/// `exp(-r^2 / (2 L^2))`.
struct ErrorField {
    scale: f64,
    waves: Vec<([f64; 2], f64)>,
}

impl ErrorField {
    fn new(e: &crate::scenario::TerrainModelError, seed: u64) -> Self {
        let mut rng = crate::random::stream(seed, crate::random::Purpose::TerrainModel);
        let waves = (0..TERRAIN_ERROR_WAVES)
            .map(|_| {
                let k = [
                    crate::random::gaussian(&mut rng, 1.0 / e.correlation_m),
                    crate::random::gaussian(&mut rng, 1.0 / e.correlation_m),
                ];
                let phase = 2.0 * std::f64::consts::PI * rand::Rng::random::<f64>(&mut rng);
                (k, phase)
            })
            .collect();
        Self {
            scale: e.sigma_m * (2.0 / TERRAIN_ERROR_WAVES as f64).sqrt(),
            waves,
        }
    }

    /// The error and its gradient at (`east`, `north`).
    fn at(&self, east: f64, north: f64) -> (f64, [f64; 2]) {
        let (mut h, mut g) = (0.0, [0.0; 2]);
        for (k, phase) in &self.waves {
            let (s, c) = (k[0] * east + k[1] * north + phase).sin_cos();
            h += c;
            g[0] -= k[0] * s;
            g[1] -= k[1] * s;
        }
        (self.scale * h, [self.scale * g[0], self.scale * g[1]])
    }
}

/// The navigator's terrain model over geodetic positions: the scenario's terrain plus the
/// scenario's terrain-model error, if any (the same east/north grid as the landmark
/// generator: metres from the start along the meridian and the parallel).
struct Dem<'a> {
    scenario: &'a Scenario,
    error: Option<ErrorField>,
    lat0: f64,
    lon0: f64,
    north_scale: f64,
    east_scale: f64,
}

impl<'a> Dem<'a> {
    fn new(scenario: &'a Scenario, start: &Geodetic, seed: u64) -> Self {
        let lat = start.latitude_rad;
        Self {
            scenario,
            error: scenario
                .terrain_model_error
                .as_ref()
                .map(|e| ErrorField::new(e, seed)),
            lat0: lat,
            lon0: start.longitude_rad,
            north_scale: meridian_radius(lat),
            east_scale: prime_vertical_radius(lat) * lat.cos(),
        }
    }

    /// East and north of the start, m, on the grid.
    fn grid(&self, lat: f64, lon: f64) -> (f64, f64) {
        let dlon = libm::remainder(lon - self.lon0, 2.0 * std::f64::consts::PI);
        (dlon * self.east_scale, (lat - self.lat0) * self.north_scale)
    }

    /// The height and the gradient (dh/dE, dh/dN), the error field evaluated once; the grid's
    /// metres are the local ones to the grid's own distortion (1e-3 over 100 km), which is far
    /// below what the slope term needs.
    fn sample(&self, lat: f64, lon: f64) -> (f64, [f64; 2]) {
        let (e, n) = self.grid(lat, lon);
        let (h, slope) = (
            self.scenario.terrain.height_m(e, n),
            self.scenario.terrain.slope(e, n),
        );
        let (dh, dslope) = self.error.as_ref().map_or((0.0, [0.0; 2]), |f| f.at(e, n));
        (h + dh, [slope[0] + dslope[0], slope[1] + dslope[1]])
    }
}

fn run_with<F, const N: usize>(
    scenario: &Scenario,
    profile: &SensorProfile,
    seed: u64,
    filter: F,
    integrity: IntegrityConfig,
    horizontal_states: [usize; 4],
    landmark_states: (usize, usize),
) -> Result<Run, SimError>
where
    F: InsErrorFilter<Real = f64> + GnssFilter + LandmarkFilter,
    for<'a> F::Inputs: From<&'a NavSnapshot<f64>>,
{
    let mut stream = SensorStream::new(scenario, profile, seed)?;
    let alignment = *stream.initial_alignment();
    let origin = geodetic_to_ecef(&alignment.truth.position)?;
    let prediction = stream.gnss().map(|g| g.prediction_config()).unwrap_or(
        nav_runtime::gnss::PredictionConfig {
            elevation_mask_rad: 10f64.to_radians(),
            ionosphere: None,
            troposphere: true,
        },
    );
    let camera = stream.camera().map(|c| *c.camera());
    let (mount, mode) = match &scenario.camera {
        Some(c) => (
            mount_matrix(c.mount_roll_deg, c.mount_pitch_deg, c.mount_yaw_deg),
            scenario
                .landmarks
                .as_ref()
                .map_or(LandmarkMode::MapBuilding, |l| l.mode.landmark_mode()),
        ),
        None => (
            nav_runtime::math::Mat3::identity(),
            LandmarkMode::MapBuilding,
        ),
    };
    let config = NavigatorConfig {
        filter_period_s: 0.1,
        origin_ecef: origin,
        prediction,
        integrity,
        pseudorange_sigma_m: profile.pseudorange_sigma_m,
        gnss_fde: true,
        landmark_mode: mode,
        camera_to_body: mount,
        max_unseen_frames: 5,
        landmark_states: Some(landmark_states),
        position_states: [horizontal_states[0], horizontal_states[1]],
        screen_landmarks: true,
        // The simulated camera sits at the INS and looks at the terrain.
        camera_lever_m: [0.0; 3],
        triangulation_min_parallax_rad: None,
        rest_detection: None,
    };
    let mut nav: Navigator<F, N> = Navigator::new(&alignment.ins_init, filter, config, (0.0, 0.0))
        .map_err(|e| SimError::Navigation(e.to_string()))?;
    let trajectory = stream.trajectory().clone();
    let dem = Dem::new(scenario, &alignment.truth.position, seed);
    let start = alignment.truth.position;
    let mut out = Run::default();
    let mut gyro_draw: Option<[f64; 3]> = None;
    let mut last_predicts = 0;
    let mut gnss_now = false;
    let nav_err = |e: nav_runtime::navigator::NavError| SimError::Navigation(e.to_string());
    for event in &mut stream {
        match event? {
            SensorEvent::Imu(s) => {
                if gyro_draw.is_none() {
                    let g = &profile.imu.gyro;
                    let sigma = libm::hypot(g.turn_on_bias_sigma, g.bias_instability_sigma);
                    let b = s.gyro.bias();
                    gyro_draw =
                        Some([b.x, b.y, b.z].map(|v| if sigma > 0.0 { v / sigma } else { 0.0 }));
                }
                nav.imu(&s.increment).map_err(nav_err)?;
                if nav.predicts() != last_predicts {
                    last_predicts = nav.predicts();
                    let truth = trajectory.truth(s.time_s)?;
                    let sol = nav.solution();
                    let estimate = Geodetic {
                        latitude_rad: sol.latitude,
                        longitude_rad: sol.longitude,
                        height_m: truth.position.height_m,
                    };
                    let error_en_m = horizontal_error_m(&estimate, &truth.position)?;
                    let velocity_error_en_mps = (
                        sol.velocity_enu.x - truth.velocity_enu.x,
                        sol.velocity_enu.y - truth.velocity_enu.y,
                    );
                    let nees = horizontal_nees(
                        nav.filter(),
                        &horizontal_states,
                        [
                            error_en_m.0,
                            error_en_m.1,
                            velocity_error_en_mps.0,
                            velocity_error_en_mps.1,
                        ],
                    );
                    out.samples.push(Sample {
                        time_s: s.time_s,
                        distance_m: truth.distance_m,
                        truth_en_m: horizontal_error_m(&truth.position, &start)?,
                        error_en_m,
                        velocity_error_en_mps,
                        nees,
                        sigma_h_m: nav.horizontal_sigma(),
                        sigma_en_m: (
                            sigma_of(nav.filter(), horizontal_states[0]),
                            sigma_of(nav.filter(), horizontal_states[1]),
                        ),
                        gnss: gnss_now,
                        slots_in_use: nav.landmarks().occupied(),
                    });
                }
            }
            SensorEvent::Altimeter(a) => {
                nav.altimeter(a.height_m, a.vertical_speed_mps)
                    .map_err(nav_err)?;
            }
            SensorEvent::Gnss(epoch) => {
                let obs: Vec<GnssObservation> = epoch
                    .measurements
                    .iter()
                    .map(|m| GnssObservation {
                        satellite: m.satellite,
                        pseudorange_m: m.pseudorange_m,
                        pseudorange_rate_mps: Some(m.pseudorange_rate_mps),
                    })
                    .collect();
                gnss_now = !obs.is_empty();
                let r = nav.gnss(&obs).map_err(nav_err)?;
                out.gnss_epochs += 1;
                out.gnss_excluded += r.excluded;
                out.gnss_accepted += r.accepted;
                out.gnss_rejected += r.rejected;
                out.integrity.gnss_epoch(&epoch, &r);
            }
            SensorEvent::Camera(frame) => {
                let Some(cam) = camera.as_ref() else { continue };
                let snap = nav.snapshot().map_err(nav_err)?;
                let (nadir_height, nadir_slope) = dem.sample(snap.lat, snap.lon);
                let mut obs = Vec::with_capacity(frame.observations.len());
                for o in frame.observations.iter().take(MAX_OBSERVATIONS) {
                    let p = cam
                        .intrinsics
                        .pixel_to_normalized(Pixel {
                            u: o.pixel.u,
                            v: o.pixel.v,
                        })
                        .map_err(|e| SimError::Navigation(format!("camera: {e}")))?;
                    // The terrain model at the ray's ground point, where the INS puts it:
                    // the ray meets the plane at the last height, the model is read there.
                    let mut terrain_height_m = nadir_height;
                    let mut terrain_slope = nadir_slope;
                    for _ in 0..TERRAIN_REFINEMENTS {
                        let Some(g) =
                            ray_terrain_intersection(&snap, &mount, [p.x, p.y], terrain_height_m)
                                .ok()
                                .and_then(|g| ecef_to_geodetic(origin + Vec3::from_array(g)).ok())
                        else {
                            break;
                        };
                        (terrain_height_m, terrain_slope) =
                            dem.sample(g.latitude_rad, g.longitude_rad);
                    }
                    obs.push(ImageObservation {
                        // Track ids are unique per run; the manager keys on 32 bits.
                        track_id: (o.track_id & 0xffff_ffff) as u32,
                        z: [p.x, p.y],
                        terrain_height_m,
                        terrain_slope,
                    });
                }
                // The a-priori map: the static landmarks it holds, keyed like the observations.
                let known: Vec<(u32, MapEntry<f64>)> = match &scenario.landmarks {
                    Some(field) if field.mode != MapMode::MapBuilding => frame
                        .observations
                        .iter()
                        .take(MAX_OBSERVATIONS)
                        .filter(|o| !o.truth.is_moving && field.in_map(o.landmark_id))
                        .map(|o| {
                            let p = o.map_position_ecef - origin;
                            let entry = MapEntry {
                                position: p.to_array(),
                                sigma: field.map_sigma_m,
                            };
                            ((o.track_id & 0xffff_ffff) as u32, entry)
                        })
                        .collect(),
                    _ => Vec::new(),
                };
                let map = |id: u32| known.iter().find(|(k, _)| *k == id).map(|(_, e)| *e);
                let r = nav.camera(&obs, &map).map_err(nav_err)?;
                out.landmark_accepted += r.accepted;
                out.landmark_rejected += r.rejected;
                out.landmark_initialised += r.initialised;
                out.landmark_banned += r.banned;
                let landmarks = nav.landmarks();
                out.integrity.camera_frame(
                    &frame,
                    |id| landmarks.is_banned((id & 0xffff_ffff) as u32),
                    |id| landmarks.slot_of((id & 0xffff_ffff) as u32).is_some(),
                );
            }
        }
    }
    out.gyro_bias_draw_sigmas = gyro_draw.unwrap_or_default();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn workspace(path: &str) -> std::path::PathBuf {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(path)
    }

    /// The demo flight (GNSS + landmarks, a pseudorange ramp on one satellite) through the
    /// generated tactical filter: the truth oracle says the error stays at the metre level and
    /// within a few sigma, GNSS and landmark updates are used, and the run is deterministic.
    #[test]
    fn tactical_demo_navigates_with_gnss_and_landmarks() {
        let scenario = Scenario::load(workspace("scenarios/tactical-demo.ron")).expect("scenario");
        let profile = SensorProfile::load(workspace("models/tactical.ron")).expect("profile");
        let r = run(FilterClass::Tactical, &scenario, &profile, 7).expect("run");
        assert!(r.samples.len() > 2900, "{} filter steps", r.samples.len());
        assert!(r.gnss_accepted > 2000, "{r:?}");
        assert!(r.landmark_accepted > 5000, "{r:?}");
        let after_convergence = &r.samples[300..];
        let max = after_convergence
            .iter()
            .map(|s| libm::hypot(s.error_en_m.0, s.error_en_m.1))
            .fold(0.0, f64::max);
        assert!(max < 5.0, "max horizontal error {max} m");
        let worst_ratio = after_convergence
            .iter()
            .map(|s| libm::hypot(s.error_en_m.0, s.error_en_m.1) / s.sigma_h_m)
            .fold(0.0, f64::max);
        assert!(worst_ratio < 6.0, "error / sigma reached {worst_ratio}");
        let again = run(FilterClass::Tactical, &scenario, &profile, 7).expect("run");
        assert_eq!(
            again.samples.last(),
            r.samples.last(),
            "deterministic per seed"
        );
    }

    /// With sensor errors exactly as modelled, the truth says the filter is consistent (mean
    /// NEES of the 4 horizontal states near 4) and the moving-object screen leaves static
    /// landmarks alone. Before the screen forgot a recycled slot's history, a new track was
    /// judged on its predecessor's ground positions and about half were banned.
    #[test]
    fn as_modelled_errors_give_consistency_and_few_false_bans() {
        let scenario =
            Scenario::load(workspace("scenarios/consistency-gnss.ron")).expect("scenario");
        let profile = SensorProfile::load(workspace("models/tactical.ron")).expect("profile");
        let r = run(FilterClass::Tactical, &scenario, &profile, 3003).expect("run");
        let nees: Vec<f64> = r.samples[600..].iter().filter_map(|s| s.nees).collect();
        let mean = nees.iter().sum::<f64>() / nees.len() as f64;
        assert!((3.0..5.5).contains(&mean), "mean NEES {mean}");
        let tracks = r.integrity.track_rates();
        assert!(tracks.fixed > 1000, "{tracks:?}");
        let false_bans = tracks.false_alarm_rate().expect("static tracks");
        assert!(
            false_bans < 0.05,
            "{:.1} % of static tracks banned",
            100.0 * false_bans
        );
    }

    /// The terrain-model error field has the declared sigma and correlation, and its gradient
    /// is the derivative of its height (central differences).
    #[test]
    fn terrain_model_error_field_has_its_sigma_correlation_and_gradient() {
        let e = crate::scenario::TerrainModelError {
            sigma_m: 2.0,
            correlation_m: 50.0,
        };
        // Statistics over many independent fields at two points 50 m apart.
        let (mut s2, mut c, n) = (0.0, 0.0, 2000);
        for seed in 0..n {
            let f = ErrorField::new(&e, seed);
            let (a, b) = (f.at(100.0, 200.0).0, f.at(130.0, 240.0).0);
            s2 += a * a;
            c += a * b;
        }
        let sigma = (s2 / n as f64).sqrt();
        let correlation = c / s2;
        assert!((sigma - 2.0).abs() < 0.1, "sigma {sigma}");
        assert!(
            (correlation - (-0.5f64).exp()).abs() < 0.06,
            "correlation {correlation}"
        );
        let f = ErrorField::new(&e, 7);
        let (x, y, d) = (37.0, -12.0, 1e-3);
        let (_, g) = f.at(x, y);
        let de = (f.at(x + d, y).0 - f.at(x - d, y).0) / (2.0 * d);
        let dn = (f.at(x, y + d).0 - f.at(x, y - d).0) / (2.0 * d);
        assert!(
            (g[0] - de).abs() < 1e-8 && (g[1] - dn).abs() < 1e-8,
            "{g:?} {de} {dn}"
        );
    }

    #[test]
    fn shipped_model_names_have_filters() {
        for (name, class) in [
            ("navigation", FilterClass::Navigation),
            ("tactical", FilterClass::Tactical),
            ("mems", FilterClass::Mems),
        ] {
            assert_eq!(FilterClass::from_model_name(name), Some(class));
        }
        assert_eq!(FilterClass::from_model_name("tactical-1"), None);
    }
}
