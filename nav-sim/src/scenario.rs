//! The scenario schema (RON): trajectory, terrain, landmark field, GNSS, camera, altimeter, IMU
//! rate, initial alignment errors, duration and seed, plus the validation that rejects
//! impossible scenarios with a message naming the field and the fix.
//!
//! Units are in the field names (`_deg`, `_m`, `_s`, `_mps`, `_hz`, `_px`). Heights are
//! ellipsoidal. Times are seconds from the scenario start. Optional sections are written with
//! `Some(...)`, or plainly when the file starts with `#![enable(implicit_some)]`.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// The largest accepted coordinated-turn bank angle (deg): beyond it a UAV is not cruising.
pub const MAX_BANK_DEG: f64 = 60.0;
/// The largest accepted climb/descent angle (deg).
pub const MAX_FLIGHT_PATH_DEG: f64 = 30.0;
/// The smallest accepted leg speed (m/s): heading and pitch are taken from the velocity.
pub const MIN_SPEED_MPS: f64 = 1.0;
/// The largest accepted |latitude| of the start (deg).
pub const MAX_START_LATITUDE_DEG: f64 = 85.0;
/// The longest accepted flight (s, two days): the truth is tabulated every 50 ms.
pub const MAX_DURATION_S: f64 = 172_800.0;
/// The farthest accepted camera range (m): the landmark search grows with its square.
pub const MAX_CAMERA_RANGE_M: f64 = 10_000.0;

/// A complete simulation scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (used in reports).
    pub name: String,
    /// What the scenario exercises.
    #[serde(default)]
    pub doc: String,
    /// Seed of the scenario's fixed content (landmark field, satellite clocks); the per-run
    /// sensor noise has its own seed (see [`crate::stream::SensorStream::new`]).
    pub seed: u64,
    /// Simulated time (s); `None` flies all legs.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Where and how the flight starts.
    pub start: Start,
    /// The flight plan, flown in order.
    pub legs: Vec<Leg>,
    /// Width (s) of the smooth blend between legs (clipped to the legs' own durations).
    #[serde(default = "default_blend_s")]
    pub blend_s: f64,
    /// Ground surface.
    #[serde(default)]
    pub terrain: Terrain,
    /// Errors of the terrain model the navigator reads landmark heights from; `None`: the
    /// model is the true terrain.
    #[serde(default)]
    pub terrain_model_error: Option<TerrainModelError>,
    /// Landmarks the camera can see; `None` for no landmarks.
    #[serde(default)]
    pub landmarks: Option<LandmarkField>,
    /// GNSS; `None` for no receiver.
    #[serde(default)]
    pub gnss: Option<GnssConfig>,
    /// Camera; `None` for no camera.
    #[serde(default)]
    pub camera: Option<CameraConfig>,
    /// Barometric altimeter (the INS's vertical channel).
    #[serde(default)]
    pub altimeter: AltimeterConfig,
    /// IMU sampling.
    #[serde(default)]
    pub imu: ImuConfig,
    /// Errors of the initial alignment handed to the INS.
    #[serde(default)]
    pub alignment: AlignmentErrors,
}

fn default_blend_s() -> f64 {
    4.0
}

/// Start of the flight: position, heading; the speed is the first leg's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Start {
    /// Geodetic latitude (deg).
    pub latitude_deg: f64,
    /// Longitude (deg).
    pub longitude_deg: f64,
    /// Ellipsoidal height (m).
    pub height_m: f64,
    /// Heading, clockwise from north (deg).
    pub heading_deg: f64,
}

/// How long a leg lasts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Length {
    /// Seconds.
    Duration(f64),
    /// Metres of horizontal ground distance (at the leg's speed).
    Distance(f64),
}

/// How tight a turn is.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum TurnRate {
    /// Heading rate in deg/s.
    DegPerS(f64),
    /// Turn radius in metres (rate = speed / radius).
    RadiusM(f64),
}

/// Turn direction seen from above.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Direction {
    /// Counter-clockwise (heading decreases).
    Left,
    /// Clockwise (heading increases).
    Right,
}

/// One leg of the flight plan. Speeds are horizontal ground speeds (no wind).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Leg {
    /// Take-off climb-out or climb to `to_height_m` at `rate_mps`.
    Climb {
        /// Target ellipsoidal height (m).
        to_height_m: f64,
        /// Vertical speed (m/s, > 0).
        rate_mps: f64,
        /// Ground speed (m/s).
        speed_mps: f64,
    },
    /// Descent to `to_height_m` at `rate_mps`.
    Descent {
        /// Target ellipsoidal height (m).
        to_height_m: f64,
        /// Sink rate (m/s, > 0).
        rate_mps: f64,
        /// Ground speed (m/s).
        speed_mps: f64,
    },
    /// Straight and level flight.
    Cruise {
        /// Duration or distance.
        length: Length,
        /// Ground speed (m/s).
        speed_mps: f64,
    },
    /// Level coordinated turn by `heading_change_deg` (positive = right/clockwise).
    Turn {
        /// Signed heading change (deg).
        heading_change_deg: f64,
        /// Rate or radius.
        rate: TurnRate,
        /// Ground speed (m/s).
        speed_mps: f64,
    },
    /// Level loiter circle(s).
    Loiter {
        /// Circle radius (m).
        radius_m: f64,
        /// Number of full circles (may be fractional).
        turns: f64,
        /// Direction of the circle.
        direction: Direction,
        /// Ground speed (m/s).
        speed_mps: f64,
    },
}

/// The ground surface.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Terrain {
    /// A constant ellipsoidal height.
    Flat {
        /// Ground height (m).
        height_m: f64,
    },
    /// Gentle hills: `base + amplitude sin(2 pi e / wavelength) cos(2 pi n / wavelength)`,
    /// with `e`, `n` the east/north distance from the start (m).
    Undulating {
        /// Mean ground height (m).
        base_height_m: f64,
        /// Hill amplitude (m, >= 0).
        amplitude_m: f64,
        /// Hill wavelength (m, > 0).
        wavelength_m: f64,
    },
}

/// A smooth random error field of the navigator's terrain model (its height and so its
/// slope): a stationary Gaussian field with a Gaussian correlation `exp(-r^2 / (2 L^2))`,
/// drawn afresh for every run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainModelError {
    /// Height error (1 sigma, m).
    pub sigma_m: f64,
    /// Correlation length `L` (m).
    pub correlation_m: f64,
}

impl Default for Terrain {
    fn default() -> Self {
        Self::Flat { height_m: 0.0 }
    }
}

impl Terrain {
    /// The highest ground anywhere (m).
    pub fn max_height_m(&self) -> f64 {
        match *self {
            Self::Flat { height_m } => height_m,
            Self::Undulating {
                base_height_m,
                amplitude_m,
                ..
            } => base_height_m + amplitude_m.abs(),
        }
    }

    /// Ground gradient (dh/dE, dh/dN, m per m) at `east_m`, `north_m` from the start.
    pub fn slope(&self, east_m: f64, north_m: f64) -> [f64; 2] {
        match *self {
            Self::Flat { .. } => [0.0, 0.0],
            Self::Undulating {
                amplitude_m,
                wavelength_m,
                ..
            } => {
                let k = 2.0 * std::f64::consts::PI / wavelength_m;
                let (se, ce) = (k * east_m).sin_cos();
                let (sn, cn) = (k * north_m).sin_cos();
                [amplitude_m * k * ce * cn, -amplitude_m * k * se * sn]
            }
        }
    }

    /// Ground height (m) at `east_m`, `north_m` from the start.
    pub fn height_m(&self, east_m: f64, north_m: f64) -> f64 {
        match *self {
            Self::Flat { height_m } => height_m,
            Self::Undulating {
                base_height_m,
                amplitude_m,
                wavelength_m,
            } => {
                let k = 2.0 * std::f64::consts::PI / wavelength_m;
                base_height_m + amplitude_m * (k * east_m).sin() * (k * north_m).cos()
            }
        }
    }
}

/// How densely landmarks cover the ground.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Density {
    /// Poisson-distributed landmarks, this many per km^2.
    PerKm2(f64),
    /// A regular grid with this spacing (m).
    SpacingM(f64),
}

/// Whether the filter is meant to use the map positions or build the map itself.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum MapMode {
    /// Landmarks are referenced from the INS at first sight (SLAM-like, the source's Table 1).
    #[default]
    MapBuilding,
    /// Only landmarks of the a-priori map (errors `map_sigma_m`) are used: map-based mode.
    KnownMap,
    /// Map positions for the landmarks the map knows, map building for the others.
    Combined,
}

impl MapMode {
    /// The navigator's landmark mode for this scenario setting.
    pub fn landmark_mode(self) -> nav_runtime::landmarks::LandmarkMode {
        use nav_runtime::landmarks::LandmarkMode;
        match self {
            Self::MapBuilding => LandmarkMode::MapBuilding,
            Self::KnownMap => LandmarkMode::MapBased,
            Self::Combined => LandmarkMode::Combined,
        }
    }
}

/// The landmark field on the terrain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LandmarkField {
    /// Density or spacing.
    pub density: Density,
    /// Error (1 sigma, m, per axis) of the map positions handed out with observations.
    #[serde(default)]
    pub map_sigma_m: f64,
    /// How the filter uses the landmarks.
    #[serde(default)]
    pub mode: MapMode,
    /// Share of the static landmarks the a-priori map holds, [0, 1] (objects that move are
    /// never in it).
    #[serde(default = "default_map_share")]
    pub map_share: f64,
}

fn default_map_share() -> f64 {
    1.0
}

impl LandmarkField {
    /// Whether the a-priori map holds landmark `landmark_id` (a fixed draw per id, so
    /// `map_share` of them).
    pub fn in_map(&self, landmark_id: u64) -> bool {
        // splitmix64 finaliser: a well-mixed 64-bit value per id.
        let mut z = landmark_id.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        ((z >> 11) as f64) / ((1u64 << 53) as f64) < self.map_share
    }
}

/// A GNSS outage: no epochs in `[start_s, end_s)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outage {
    /// Start (s).
    pub start_s: f64,
    /// End (s); may lie beyond the scenario's end ("denied for the rest of the flight").
    pub end_s: f64,
}

/// The shape of a spoofing attack on pseudoranges.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum SpoofKind {
    /// A constant pseudorange offset (m) from the start.
    Step {
        /// Offset (m).
        offset_m: f64,
    },
    /// A pseudorange growing at `rate_mps` from the start (the rate is consistent).
    Ramp {
        /// Pseudorange drift (m/s).
        rate_mps: f64,
    },
}

/// Spoofing of chosen satellites.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spoofing {
    /// Affected PRNs.
    pub prns: Vec<u8>,
    /// Start (s).
    pub start_s: f64,
    /// End (s); `None` lasts to the end.
    #[serde(default)]
    pub end_s: Option<f64>,
    /// Step or ramp.
    pub kind: SpoofKind,
}

/// Multipath: a first-order Gauss-Markov error per satellite, `sigma_m / sin(elevation)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Multipath {
    /// Zenith multipath sigma (m).
    pub sigma_m: f64,
    /// Correlation time (s, > 0).
    pub tau_s: f64,
}

/// Broadcast Klobuchar ionosphere coefficients (as in a RINEX header).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ionosphere {
    /// alpha_0..3 (written as a tuple in RON: `(a0, a1, a2, a3)`).
    pub alpha: [f64; 4],
    /// beta_0..3 (a tuple in RON).
    pub beta: [f64; 4],
}

/// The GNSS receiver and constellation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssConfig {
    /// GPS week of the start.
    pub start_week: u16,
    /// GPS time of week of the start (s).
    pub start_tow_s: f64,
    /// Number of satellites (24 nominal slots plus up to 7 extra).
    #[serde(default = "default_satellites")]
    pub satellites: u8,
    /// Elevation mask (deg).
    #[serde(default = "default_mask_deg")]
    pub mask_deg: f64,
    /// Epoch rate (Hz).
    #[serde(default = "default_gnss_rate")]
    pub rate_hz: f64,
    /// Receiver clock offset at the start, times c (m).
    #[serde(default)]
    pub clock_bias0_m: f64,
    /// Receiver clock drift at the start, times c (m/s).
    #[serde(default)]
    pub clock_drift0_mps: f64,
    /// Outages.
    #[serde(default)]
    pub outages: Vec<Outage>,
    /// Spoofing attacks.
    #[serde(default)]
    pub spoofing: Vec<Spoofing>,
    /// Multipath; `None` for none.
    #[serde(default)]
    pub multipath: Option<Multipath>,
    /// Broadcast ionosphere applied to the pseudoranges; `None` for an ionosphere-free receiver.
    #[serde(default)]
    pub ionosphere: Option<Ionosphere>,
    /// Apply the Saastamoinen troposphere.
    #[serde(default)]
    pub troposphere: bool,
}

fn default_satellites() -> u8 {
    24
}
fn default_mask_deg() -> f64 {
    10.0
}
fn default_gnss_rate() -> f64 {
    1.0
}

/// The camera: mount, intrinsics and the feature tracker's behaviour.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Mount rotation about body x (deg) applied after the nadir base mount (as in
    /// models/blocks/camera.ron: `M = rot_x(roll) rot_y(pitch) rot_z(yaw) rot_z(90 deg)`).
    #[serde(default)]
    pub mount_roll_deg: f64,
    /// Mount rotation about body y (deg).
    #[serde(default)]
    pub mount_pitch_deg: f64,
    /// Mount rotation about body z (deg).
    #[serde(default)]
    pub mount_yaw_deg: f64,
    /// Lever arm INS -> camera, body FRD (m), a tuple in RON: `(x, y, z)`.
    #[serde(default)]
    pub lever_arm_m: [f64; 3],
    /// Focal length x (px).
    pub fx: f64,
    /// Focal length y (px).
    pub fy: f64,
    /// Principal point x (px).
    pub cx: f64,
    /// Principal point y (px).
    pub cy: f64,
    /// Image width (px).
    pub width: f64,
    /// Image height (px).
    pub height: f64,
    /// Frame rate (Hz).
    pub rate_hz: f64,
    /// Pixel noise (1 sigma, px); `None` takes the sensor profile's.
    #[serde(default)]
    pub pixel_sigma_px: Option<f64>,
    /// Mean track lifetime (s); tracks end after an exponentially distributed time with this
    /// mean (or when the landmark leaves the image). `None`: tracks last while visible.
    #[serde(default)]
    pub track_lifetime_s: Option<f64>,
    /// Share of landmarks on moving objects, [0, 1].
    #[serde(default)]
    pub moving_share: f64,
    /// Speed of moving landmarks (m/s).
    #[serde(default = "default_moving_speed")]
    pub moving_speed_mps: f64,
    /// Share of observations that are false matches, [0, 1].
    #[serde(default)]
    pub false_match_share: f64,
    /// Most observations per frame (the tracker's budget).
    #[serde(default = "default_max_tracks")]
    pub max_tracks: usize,
    /// Farthest landmark considered (m).
    #[serde(default = "default_max_range")]
    pub max_range_m: f64,
    /// Blackouts (lens covered, image unusable): no frames in `[start_s, end_s)`; tracks
    /// seen before do not survive one.
    #[serde(default)]
    pub outages: Vec<Outage>,
}

impl CameraConfig {
    /// Whether `t` falls in a blackout.
    pub fn in_outage(&self, t: f64) -> bool {
        self.outages.iter().any(|o| t >= o.start_s && t < o.end_s)
    }
}

fn default_moving_speed() -> f64 {
    3.0
}
fn default_max_tracks() -> usize {
    40
}
fn default_max_range() -> f64 {
    3000.0
}

/// The barometric altimeter feeding the INS's vertical channel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AltimeterConfig {
    /// Height noise (1 sigma, m).
    pub sigma_m: f64,
    /// Vertical-speed noise (1 sigma, m/s).
    pub vertical_speed_sigma_mps: f64,
    /// Sample rate (Hz).
    pub rate_hz: f64,
}

impl Default for AltimeterConfig {
    fn default() -> Self {
        Self {
            sigma_m: 1.0,
            vertical_speed_sigma_mps: 0.1,
            rate_hz: 10.0,
        }
    }
}

/// IMU sampling.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    /// Sample rate (Hz), at least 10 (nav-runtime's largest step is 0.1 s).
    pub rate_hz: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self { rate_hz: 100.0 }
    }
}

/// Errors (1 sigma) of the initial state handed to the INS.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignmentErrors {
    /// Horizontal position, per axis (m).
    #[serde(default)]
    pub position_sigma_m: f64,
    /// Horizontal velocity, per axis (m/s).
    #[serde(default)]
    pub velocity_sigma_mps: f64,
    /// Tilt about east and north (deg).
    #[serde(default)]
    pub tilt_sigma_deg: f64,
    /// Heading (deg).
    #[serde(default)]
    pub yaw_sigma_deg: f64,
    /// Draw the errors from the model's own initial sigmas (`sigma_pos0`, `sigma_vel0`,
    /// `sigma_tilt0`, `sigma_yaw0`: the class's alignment quality) instead of the four
    /// numbers above, which must then be left out.
    #[serde(default)]
    pub from_model: bool,
}

/// One validation finding: which field, what is wrong, how to fix it.
#[derive(Clone, Debug, PartialEq)]
pub struct Issue {
    /// Path of the field, e.g. `legs[2].speed_mps`.
    pub field: String,
    /// What is wrong.
    pub problem: String,
    /// What to do about it.
    pub fix: String,
}

impl fmt::Display for Issue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`: {}; fix: {}", self.field, self.problem, self.fix)
    }
}

/// Why a scenario was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("cannot read scenario `{path}`: {message}")]
    Io {
        /// The path.
        path: String,
        /// The OS message.
        message: String,
    },
    /// The text is not valid RON for the schema.
    #[error("scenario is not valid RON: {0}")]
    Parse(String),
    /// The scenario parsed but describes something impossible.
    #[error("invalid scenario:\n{}", .0.iter().map(|i| format!("  - {i}")).collect::<Vec<_>>().join("\n"))]
    Invalid(Vec<Issue>),
}

impl Scenario {
    /// Parse RON text and validate it.
    pub fn from_ron_str(text: &str) -> Result<Self, ScenarioError> {
        let scenario: Self =
            ron::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Read, parse and validate a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_ron_str(&text)
    }

    /// Check that the scenario can be flown and sensed; lists every problem found.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let mut v = Validator::default();
        self.check_start_and_legs(&mut v);
        self.check_terrain(&mut v);
        self.check_sensors(&mut v);
        if v.issues.is_empty() {
            Ok(())
        } else {
            Err(ScenarioError::Invalid(v.issues))
        }
    }

    /// Total time of the legs (s), with distances converted at the legs' speeds; `None` when a
    /// leg is malformed (validation reports which).
    pub fn legs_duration_s(&self) -> Option<f64> {
        let mut height = self.start.height_m;
        let mut total = 0.0;
        for leg in &self.legs {
            let d = leg_duration_s(leg, height)?;
            if let Leg::Climb { to_height_m, .. } | Leg::Descent { to_height_m, .. } = leg {
                height = *to_height_m;
            }
            total += d;
        }
        Some(total)
    }

    /// The simulated time (s): `duration_s`, or all legs.
    pub fn duration(&self) -> f64 {
        self.duration_s
            .or_else(|| self.legs_duration_s())
            .unwrap_or(0.0)
    }

    fn check_start_and_legs(&self, v: &mut Validator) {
        let s = &self.start;
        v.finite("start.latitude_deg", s.latitude_deg);
        if s.latitude_deg.abs() > MAX_START_LATITUDE_DEG {
            v.push(
                "start.latitude_deg",
                format!("{} deg is too close to a pole", s.latitude_deg),
                format!("use a latitude within +-{MAX_START_LATITUDE_DEG} deg"),
            );
        }
        v.finite("start.longitude_deg", s.longitude_deg);
        v.finite("start.height_m", s.height_m);
        v.finite("start.heading_deg", s.heading_deg);
        v.positive("blend_s", self.blend_s, "use a few seconds, e.g. 4.0");
        if self.legs.is_empty() {
            v.push(
                "legs",
                "the flight plan is empty".into(),
                "add at least one leg, e.g. Cruise(length: Duration(60.0), speed_mps: 30.0)".into(),
            );
        }
        let mut height = s.height_m;
        for (i, leg) in self.legs.iter().enumerate() {
            check_leg(v, i, leg, height);
            if let Leg::Climb { to_height_m, .. } | Leg::Descent { to_height_m, .. } = leg {
                height = *to_height_m;
            }
        }
        if let Some(total) = self.legs_duration_s() {
            if total > MAX_DURATION_S {
                v.push(
                    "legs",
                    format!("the legs last {total:.0} s, more than {MAX_DURATION_S} s"),
                    "shorten the flight plan or split it into several scenarios".into(),
                );
            }
        }
        if let Some(d) = self.duration_s {
            v.positive(
                "duration_s",
                d,
                "give a positive time, or omit it to fly all legs",
            );
            if let Some(total) = self.legs_duration_s() {
                if d > total + 1e-9 {
                    v.push(
                        "duration_s",
                        format!("{d} s is longer than the legs ({total:.1} s)"),
                        "add a leg or shorten duration_s".into(),
                    );
                }
            }
        }
    }

    fn check_terrain(&self, v: &mut Validator) {
        if let Terrain::Undulating {
            amplitude_m,
            wavelength_m,
            base_height_m,
        } = self.terrain
        {
            v.finite("terrain.base_height_m", base_height_m);
            if !(amplitude_m >= 0.0 && amplitude_m.is_finite()) {
                v.push(
                    "terrain.amplitude_m",
                    format!("must be >= 0 (got {amplitude_m})"),
                    "use 0 for flat ground or a positive hill height".into(),
                );
            }
            v.positive(
                "terrain.wavelength_m",
                wavelength_m,
                "use the hill spacing in metres, e.g. 2000.0",
            );
        }
        if let Some(e) = self.terrain_model_error {
            if !(e.sigma_m >= 0.0 && e.sigma_m.is_finite()) {
                v.push(
                    "terrain_model_error.sigma_m",
                    format!("must be >= 0 (got {})", e.sigma_m),
                    "use the terrain model's height error in metres, e.g. 1.0".into(),
                );
            }
            v.positive(
                "terrain_model_error.correlation_m",
                e.correlation_m,
                "use the distance over which the model's errors change, e.g. 100.0",
            );
        }
        // The aircraft must stay above the ground at every leg end (heights change monotonically
        // within a leg, so the ends bound the leg).
        let ground = self.terrain.max_height_m();
        let mut heights = vec![("start.height_m".to_string(), self.start.height_m)];
        for (i, leg) in self.legs.iter().enumerate() {
            if let Leg::Climb { to_height_m, .. } | Leg::Descent { to_height_m, .. } = leg {
                heights.push((format!("legs[{i}].to_height_m"), *to_height_m));
            }
        }
        for (field, h) in heights {
            if h < ground {
                v.push(
                    &field,
                    format!("{h} m is below the highest terrain ({ground} m)"),
                    "fly higher or lower the terrain".into(),
                );
            }
        }
    }

    fn check_sensors(&self, v: &mut Validator) {
        v.at_least(
            "imu.rate_hz",
            self.imu.rate_hz,
            1.0 / nav_runtime::ins::MAX_DT,
            "use an IMU rate of at least 10 Hz, e.g. 100.0",
        );
        let a = &self.altimeter;
        v.positive("altimeter.rate_hz", a.rate_hz, "use e.g. 10.0");
        v.non_negative("altimeter.sigma_m", a.sigma_m);
        v.non_negative(
            "altimeter.vertical_speed_sigma_mps",
            a.vertical_speed_sigma_mps,
        );
        let al = &self.alignment;
        v.non_negative("alignment.position_sigma_m", al.position_sigma_m);
        v.non_negative("alignment.velocity_sigma_mps", al.velocity_sigma_mps);
        v.non_negative("alignment.tilt_sigma_deg", al.tilt_sigma_deg);
        v.non_negative("alignment.yaw_sigma_deg", al.yaw_sigma_deg);
        let given = [
            al.position_sigma_m,
            al.velocity_sigma_mps,
            al.tilt_sigma_deg,
            al.yaw_sigma_deg,
        ];
        if al.from_model && given.iter().any(|&x| x != 0.0) {
            v.push(
                "alignment.from_model",
                "the errors are taken from the model but the scenario gives its own too".into(),
                "leave out the sigmas, or drop `from_model: true`".into(),
            );
        }
        if let Some(l) = &self.landmarks {
            match l.density {
                Density::PerKm2(d) => v.positive(
                    "landmarks.density",
                    d,
                    "give a positive density, e.g. PerKm2(200.0), or remove the landmark field",
                ),
                Density::SpacingM(s) => v.at_least(
                    "landmarks.density",
                    s,
                    5.0,
                    "give a spacing of at least 5 m, e.g. SpacingM(50.0)",
                ),
            }
            v.non_negative("landmarks.map_sigma_m", l.map_sigma_m);
            if l.mode != MapMode::MapBuilding && (l.map_sigma_m.is_nan() || l.map_sigma_m <= 0.0) {
                v.push(
                    "landmarks.map_sigma_m",
                    format!(
                        "{} m: a map without errors cannot be weighed",
                        l.map_sigma_m
                    ),
                    "give the map's accuracy, e.g. 1.0, or use mode: MapBuilding".into(),
                );
            }
            if !(0.0..=1.0).contains(&l.map_share) {
                v.push(
                    "landmarks.map_share",
                    format!("{} is not a share", l.map_share),
                    "give a value in [0, 1]".into(),
                );
            }
        }
        if let Some(g) = &self.gnss {
            check_gnss(v, g, self.imu.rate_hz);
        }
        if let Some(c) = &self.camera {
            check_camera(v, c, self.imu.rate_hz);
            if self.landmarks.is_none() {
                v.push(
                    "landmarks",
                    "a camera is configured but there are no landmarks to see".into(),
                    "add a landmark field or remove the camera".into(),
                );
            }
        }
    }
}

/// Duration of a leg flown from `height_m`, or `None` when its numbers are unusable.
pub fn leg_duration_s(leg: &Leg, height_m: f64) -> Option<f64> {
    let d = match *leg {
        Leg::Climb {
            to_height_m,
            rate_mps,
            ..
        }
        | Leg::Descent {
            to_height_m,
            rate_mps,
            ..
        } => (to_height_m - height_m).abs() / rate_mps,
        Leg::Cruise {
            length: Length::Duration(t),
            ..
        } => t,
        Leg::Cruise {
            length: Length::Distance(d),
            speed_mps,
        } => d / speed_mps,
        Leg::Turn {
            heading_change_deg,
            rate,
            speed_mps,
        } => heading_change_deg.abs().to_radians() / turn_rate_rad_s(rate, speed_mps),
        Leg::Loiter {
            radius_m,
            turns,
            speed_mps,
            ..
        } => turns * 2.0 * std::f64::consts::PI * radius_m / speed_mps,
    };
    (d.is_finite() && d > 0.0).then_some(d)
}

/// Magnitude of a turn rate (rad/s) at `speed_mps`.
pub fn turn_rate_rad_s(rate: TurnRate, speed_mps: f64) -> f64 {
    match rate {
        TurnRate::DegPerS(r) => r.abs().to_radians(),
        TurnRate::RadiusM(r) => speed_mps / r,
    }
}

fn leg_speed(leg: &Leg) -> f64 {
    match *leg {
        Leg::Climb { speed_mps, .. }
        | Leg::Descent { speed_mps, .. }
        | Leg::Cruise { speed_mps, .. }
        | Leg::Turn { speed_mps, .. }
        | Leg::Loiter { speed_mps, .. } => speed_mps,
    }
}

fn check_leg(v: &mut Validator, i: usize, leg: &Leg, height_m: f64) {
    let field = |name: &str| format!("legs[{i}].{name}");
    let speed = leg_speed(leg);
    v.at_least(
        &field("speed_mps"),
        speed,
        MIN_SPEED_MPS,
        "give a ground speed of at least 1 m/s (the sim flies, it does not hover)",
    );
    let g = crate::trajectory::BANK_GRAVITY;
    match *leg {
        Leg::Climb {
            to_height_m,
            rate_mps,
            ..
        }
        | Leg::Descent {
            to_height_m,
            rate_mps,
            ..
        } => {
            let climbing = matches!(leg, Leg::Climb { .. });
            v.positive(
                &field("rate_mps"),
                rate_mps,
                "give a positive vertical rate, e.g. 3.0",
            );
            v.finite(&field("to_height_m"), to_height_m);
            let wrong_way = if climbing {
                to_height_m <= height_m
            } else {
                to_height_m >= height_m
            };
            if wrong_way {
                v.push(
                    &field("to_height_m"),
                    format!(
                        "{to_height_m} m does not {} from the leg's start height {height_m} m",
                        if climbing { "climb" } else { "descend" }
                    ),
                    format!(
                        "use a target {} {height_m} m or change the leg type",
                        if climbing { "above" } else { "below" }
                    ),
                );
            }
            if rate_mps > 0.0 && speed >= MIN_SPEED_MPS {
                let angle = (rate_mps / speed).atan().to_degrees();
                if angle > MAX_FLIGHT_PATH_DEG {
                    v.push(
                        &field("rate_mps"),
                        format!(
                            "flight-path angle {angle:.1} deg exceeds {MAX_FLIGHT_PATH_DEG} deg"
                        ),
                        "lower the vertical rate or raise the speed".into(),
                    );
                }
            }
        }
        Leg::Cruise { length, .. } => match length {
            Length::Duration(t) => v.positive(&field("length"), t, "give a positive duration"),
            Length::Distance(d) => v.positive(&field("length"), d, "give a positive distance"),
        },
        Leg::Turn {
            heading_change_deg,
            rate,
            speed_mps,
        } => {
            if !(heading_change_deg.is_finite() && heading_change_deg != 0.0) {
                v.push(
                    &field("heading_change_deg"),
                    format!("must be a non-zero angle (got {heading_change_deg})"),
                    "give the signed heading change, positive to the right".into(),
                );
            }
            let ok = match rate {
                TurnRate::DegPerS(r) => r.is_finite() && r > 0.0,
                TurnRate::RadiusM(r) => r.is_finite() && r > 0.0,
            };
            if !ok {
                v.push(
                    &field("rate"),
                    "turn rate or radius must be positive".into(),
                    "use e.g. DegPerS(3.0) or RadiusM(500.0)".into(),
                );
            } else {
                check_bank(
                    v,
                    &field("rate"),
                    speed_mps,
                    turn_rate_rad_s(rate, speed_mps),
                    g,
                );
            }
        }
        Leg::Loiter {
            radius_m,
            turns,
            speed_mps,
            ..
        } => {
            v.positive(
                &field("radius_m"),
                radius_m,
                "give the circle radius in metres",
            );
            v.positive(
                &field("turns"),
                turns,
                "give the number of circles, e.g. 1.0",
            );
            if radius_m > 0.0 {
                check_bank(v, &field("radius_m"), speed_mps, speed_mps / radius_m, g);
            }
        }
    }
}

fn check_bank(v: &mut Validator, field: &str, speed: f64, rate: f64, g: f64) {
    let bank = (speed * rate / g).atan().to_degrees();
    if bank > MAX_BANK_DEG {
        v.push(
            field,
            format!("coordinated-turn bank {bank:.1} deg exceeds {MAX_BANK_DEG} deg"),
            "turn more gently (lower rate, larger radius) or fly slower".into(),
        );
    }
}

fn check_gnss(v: &mut Validator, g: &GnssConfig, imu_rate: f64) {
    if !(24..=31).contains(&g.satellites) {
        v.push(
            "gnss.satellites",
            format!(
                "{} satellites is outside the GPS constellation's 24-31",
                g.satellites
            ),
            "use a number from 24 to 31".into(),
        );
    }
    if !(g.start_tow_s.is_finite() && (0.0..crate::gnss::SECONDS_PER_WEEK).contains(&g.start_tow_s))
    {
        v.push(
            "gnss.start_tow_s",
            format!("{} is not a GPS time of week", g.start_tow_s),
            "use seconds in [0, 604800)".into(),
        );
    }
    if !(g.mask_deg.is_finite() && (0.0..90.0).contains(&g.mask_deg)) {
        v.push(
            "gnss.mask_deg",
            format!("{} deg is not an elevation mask", g.mask_deg),
            "use an angle in [0, 90), typically 5-15 deg".into(),
        );
    }
    v.positive("gnss.rate_hz", g.rate_hz, "use e.g. 1.0");
    if g.rate_hz > imu_rate {
        v.push(
            "gnss.rate_hz",
            format!("{} Hz is faster than the IMU ({imu_rate} Hz)", g.rate_hz),
            "lower the GNSS rate or raise imu.rate_hz".into(),
        );
    }
    v.finite("gnss.clock_bias0_m", g.clock_bias0_m);
    v.finite("gnss.clock_drift0_mps", g.clock_drift0_mps);
    check_outages(v, "gnss.outages", &g.outages);
    for (i, s) in g.spoofing.iter().enumerate() {
        let f = format!("gnss.spoofing[{i}]");
        if s.prns.is_empty() || s.prns.iter().any(|&p| p == 0 || p > g.satellites) {
            v.push(
                &format!("{f}.prns"),
                format!("{:?} names no satellite of the constellation", s.prns),
                format!("use PRNs from 1 to {}", g.satellites),
            );
        }
        v.non_negative(&format!("{f}.start_s"), s.start_s);
        if let Some(end) = s.end_s {
            if end.is_nan() || end <= s.start_s {
                v.push(
                    &format!("{f}.end_s"),
                    format!("{end} is not after start_s {}", s.start_s),
                    "give an end after the start, or None".into(),
                );
            }
        }
        let size = match s.kind {
            SpoofKind::Step { offset_m } => offset_m,
            SpoofKind::Ramp { rate_mps } => rate_mps,
        };
        v.finite(&format!("{f}.kind"), size);
    }
    if let Some(m) = g.multipath {
        v.non_negative("gnss.multipath.sigma_m", m.sigma_m);
        v.positive(
            "gnss.multipath.tau_s",
            m.tau_s,
            "use a correlation time, e.g. 30.0",
        );
    }
    if let Some(iono) = g.ionosphere {
        if !iono
            .alpha
            .iter()
            .chain(iono.beta.iter())
            .all(|x| x.is_finite())
        {
            v.push(
                "gnss.ionosphere",
                "coefficients must be finite".into(),
                "copy them from a RINEX navigation header".into(),
            );
        }
    }
}

fn check_outages(v: &mut Validator, field: &str, outages: &[Outage]) {
    for (i, o) in outages.iter().enumerate() {
        if !(o.start_s.is_finite()
            && o.end_s.is_finite()
            && o.start_s >= 0.0
            && o.end_s > o.start_s)
        {
            v.push(
                &format!("{field}[{i}]"),
                format!("[{}, {}] is not a time interval", o.start_s, o.end_s),
                "give 0 <= start_s < end_s".into(),
            );
        }
    }
}

fn check_camera(v: &mut Validator, c: &CameraConfig, imu_rate: f64) {
    check_outages(v, "camera.outages", &c.outages);
    v.positive("camera.fx", c.fx, "give the focal length in pixels");
    v.positive("camera.fy", c.fy, "give the focal length in pixels");
    v.positive("camera.width", c.width, "give the image width in pixels");
    v.positive("camera.height", c.height, "give the image height in pixels");
    if !(c.cx.is_finite() && c.cx >= 0.0 && c.cx <= c.width) {
        v.push(
            "camera.cx",
            format!("{} px lies outside the image width {}", c.cx, c.width),
            "use a principal point inside the image, typically width / 2".into(),
        );
    }
    if !(c.cy.is_finite() && c.cy >= 0.0 && c.cy <= c.height) {
        v.push(
            "camera.cy",
            format!("{} px lies outside the image height {}", c.cy, c.height),
            "use a principal point inside the image, typically height / 2".into(),
        );
    }
    v.positive("camera.rate_hz", c.rate_hz, "use e.g. 10.0");
    if c.rate_hz > imu_rate {
        v.push(
            "camera.rate_hz",
            format!("{} Hz is faster than the IMU ({imu_rate} Hz)", c.rate_hz),
            "lower the camera rate or raise imu.rate_hz".into(),
        );
    }
    if let Some(s) = c.pixel_sigma_px {
        v.non_negative("camera.pixel_sigma_px", s);
    }
    if let Some(l) = c.track_lifetime_s {
        v.positive(
            "camera.track_lifetime_s",
            l,
            "give a mean lifetime in seconds, or None",
        );
    }
    for (name, share) in [
        ("camera.moving_share", c.moving_share),
        ("camera.false_match_share", c.false_match_share),
    ] {
        if !(share.is_finite() && (0.0..=1.0).contains(&share)) {
            v.push(
                name,
                format!("{share} is not a share"),
                "use a value in [0, 1]".into(),
            );
        }
    }
    v.non_negative("camera.moving_speed_mps", c.moving_speed_mps);
    if c.max_tracks == 0 {
        v.push(
            "camera.max_tracks",
            "a tracker with no tracks sees nothing".into(),
            "use a positive number, e.g. 40".into(),
        );
    }
    v.positive("camera.max_range_m", c.max_range_m, "use e.g. 3000.0");
    if c.max_range_m > MAX_CAMERA_RANGE_M {
        v.push(
            "camera.max_range_m",
            format!("{} m is beyond {MAX_CAMERA_RANGE_M} m", c.max_range_m),
            "features that far are not tracked; use a few km".into(),
        );
    }
    let angles = [c.mount_roll_deg, c.mount_pitch_deg, c.mount_yaw_deg];
    if !angles
        .iter()
        .chain(c.lever_arm_m.iter())
        .all(|x| x.is_finite())
    {
        v.push(
            "camera.mount_roll_deg",
            "mount angles and lever arm must be finite".into(),
            "give numbers".into(),
        );
        return;
    }
    // In level flight some ray of the field of view must point below the horizon.
    if c.fx > 0.0 && c.fy > 0.0 && c.width > 0.0 && c.height > 0.0 {
        let m = crate::camera::mount_matrix(c.mount_roll_deg, c.mount_pitch_deg, c.mount_yaw_deg);
        let corners = [
            (0.0, 0.0),
            (c.width, 0.0),
            (0.0, c.height),
            (c.width, c.height),
        ];
        let sees_ground = corners.iter().any(|&(u, px_v)| {
            let ray = nav_runtime::math::Vec3::new((u - c.cx) / c.fx, (px_v - c.cy) / c.fy, 1.0);
            // Body z (FRD) points down: a positive z component looks at the ground.
            m.mul_vec(ray).z > 1e-6
        });
        if !sees_ground {
            v.push(
                "camera.mount_pitch_deg",
                "no ray of the field of view points below the horizon in level flight, so the \
                 camera can never see the ground"
                    .into(),
                "tilt the camera down (mount angles 0 give a nadir camera)".into(),
            );
        }
    }
}

/// Collects issues.
#[derive(Default)]
struct Validator {
    issues: Vec<Issue>,
}

impl Validator {
    fn push(&mut self, field: &str, problem: String, fix: String) {
        self.issues.push(Issue {
            field: field.to_string(),
            problem,
            fix,
        });
    }
    fn finite(&mut self, field: &str, x: f64) {
        if !x.is_finite() {
            self.push(
                field,
                format!("must be a finite number (got {x})"),
                "give a number".into(),
            );
        }
    }
    fn positive(&mut self, field: &str, x: f64, fix: &str) {
        if !(x.is_finite() && x > 0.0) {
            self.push(field, format!("must be positive (got {x})"), fix.into());
        }
    }
    fn non_negative(&mut self, field: &str, x: f64) {
        if !(x.is_finite() && x >= 0.0) {
            self.push(
                field,
                format!("must be >= 0 (got {x})"),
                "use 0 to switch the error off, or a positive sigma".into(),
            );
        }
    }
    fn at_least(&mut self, field: &str, x: f64, min: f64, fix: &str) {
        if !(x.is_finite() && x >= min) {
            self.push(
                field,
                format!("must be at least {min} (got {x})"),
                fix.into(),
            );
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn scenarios_dir() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
    }

    pub(crate) fn minimal() -> Scenario {
        Scenario::from_ron_str(
            r#"Scenario(
                name: "minimal",
                seed: 1,
                start: Start(latitude_deg: 45.0, longitude_deg: 7.0, height_m: 500.0, heading_deg: 0.0),
                legs: [Cruise(length: Duration(30.0), speed_mps: 40.0)],
            )"#,
        )
        .unwrap()
    }

    fn issues(s: &Scenario) -> Vec<Issue> {
        match s.validate() {
            Err(ScenarioError::Invalid(v)) => v,
            other => panic!("expected issues, got {other:?}"),
        }
    }

    #[test]
    fn shipped_scenarios_load_and_validate() {
        let mut shipped = Vec::new();
        for dir in [scenarios_dir(), scenarios_dir().join("faults")] {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.extension().is_some_and(|e| e == "ron") {
                    shipped.push(path);
                }
            }
        }
        assert!(shipped.len() >= 11, "{shipped:?}");
        for path in &shipped {
            let s = Scenario::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(s.duration() > 0.0);
        }
        let t1 = Scenario::load(scenarios_dir().join("table1.ron")).unwrap();
        // Table 1 flies 100 km and loses GNSS after alignment.
        let distance: f64 = {
            let traj = crate::trajectory::Trajectory::new(&t1).unwrap();
            traj.truth(traj.duration()).unwrap().distance_m
        };
        assert!((95e3..110e3).contains(&distance), "{distance}");
        let g = t1.gnss.as_ref().unwrap();
        assert!(g.outages.iter().any(|o| o.end_s >= t1.duration()));
        let demo = Scenario::load(scenarios_dir().join("tactical-demo.ron")).unwrap();
        assert!(demo.duration() <= 600.0);
        for spoofed in [
            "tactical-demo.ron",
            "faults/spoof-step.ron",
            "faults/spoof-ramp.ron",
        ] {
            spoofed_satellite_is_in_view(&Scenario::load(scenarios_dir().join(spoofed)).unwrap());
        }
    }

    /// A scenario's first spoofing attack hits a satellite that is actually in view while it
    /// lasts.
    fn spoofed_satellite_is_in_view(demo: &Scenario) {
        let gnss = demo.gnss.clone().unwrap();
        let fault = &gnss.spoofing[0];
        let traj = crate::trajectory::Trajectory::new(demo).unwrap();
        let sim = crate::gnss::GnssSimulator::new(
            gnss.clone(),
            crate::profile::ClockModel::default(),
            0.0,
            0.0,
            &mut crate::random::stream(demo.seed, crate::random::Purpose::Constellation),
            crate::random::stream(0, crate::random::Purpose::Gnss),
        )
        .unwrap();
        for t in [fault.start_s, fault.end_s.unwrap() - 1.0] {
            let visible = sim.visible(&traj.truth(t).unwrap()).unwrap();
            let prns: Vec<u8> = visible.iter().map(|v| v.0).collect();
            assert!(prns.contains(&fault.prns[0]), "visible at {t}: {prns:?}");
        }
    }

    #[test]
    fn durations_follow_the_legs() {
        let mut s = minimal();
        s.legs = vec![
            Leg::Climb {
                to_height_m: 800.0,
                rate_mps: 3.0,
                speed_mps: 30.0,
            },
            Leg::Cruise {
                length: Length::Distance(6000.0),
                speed_mps: 40.0,
            },
            Leg::Turn {
                heading_change_deg: -90.0,
                rate: TurnRate::DegPerS(3.0),
                speed_mps: 40.0,
            },
            Leg::Loiter {
                radius_m: 400.0,
                turns: 1.0,
                direction: Direction::Left,
                speed_mps: 40.0,
            },
            Leg::Descent {
                to_height_m: 600.0,
                rate_mps: 2.0,
                speed_mps: 40.0,
            },
        ];
        s.validate().unwrap();
        let expected = 100.0 + 150.0 + 30.0 + 2.0 * std::f64::consts::PI * 400.0 / 40.0 + 100.0;
        assert!((s.legs_duration_s().unwrap() - expected).abs() < 1e-9);
        assert_eq!(s.duration(), s.legs_duration_s().unwrap());
    }

    #[test]
    fn impossible_scenarios_name_the_field_and_the_fix() {
        let mut s = minimal();
        s.duration_s = Some(0.0);
        let found = issues(&s);
        assert_eq!(found[0].field, "duration_s");
        assert!(found[0].problem.contains("positive"));

        let mut s = minimal();
        s.imu.rate_hz = 0.0;
        assert_eq!(issues(&s)[0].field, "imu.rate_hz");

        let mut s = minimal();
        s.legs = vec![Leg::Cruise {
            length: Length::Duration(1e7),
            speed_mps: 30.0,
        }];
        assert_eq!(issues(&s)[0].field, "legs");

        let mut s = minimal();
        s.legs = vec![Leg::Cruise {
            length: Length::Duration(-5.0),
            speed_mps: 30.0,
        }];
        assert_eq!(issues(&s)[0].field, "legs[0].length");

        let mut s = minimal();
        s.landmarks = Some(LandmarkField {
            density: Density::PerKm2(0.0),
            map_sigma_m: 0.0,
            mode: MapMode::MapBuilding,
            map_share: 1.0,
        });
        assert_eq!(issues(&s)[0].field, "landmarks.density");

        // A camera looking straight up never sees the ground.
        let mut s = minimal();
        s.landmarks = Some(LandmarkField {
            density: Density::PerKm2(100.0),
            map_sigma_m: 0.0,
            mode: MapMode::MapBuilding,
            map_share: 1.0,
        });
        let mut cam = crate::camera::tests::nadir_config();
        cam.mount_pitch_deg = 180.0;
        s.camera = Some(cam);
        let found = issues(&s);
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!(found[0].field, "camera.mount_pitch_deg");
        assert!(found[0].problem.contains("never see the ground"));
        assert!(found[0].fix.contains("tilt the camera down"));

        // A turn needing an 80 deg bank, a climb that descends, flying underground.
        let mut s = minimal();
        s.terrain = Terrain::Flat { height_m: 600.0 };
        s.legs = vec![
            Leg::Turn {
                heading_change_deg: 90.0,
                rate: TurnRate::RadiusM(30.0),
                speed_mps: 40.0,
            },
            Leg::Climb {
                to_height_m: 400.0,
                rate_mps: 2.0,
                speed_mps: 30.0,
            },
        ];
        let found = issues(&s);
        let fields: Vec<&str> = found.iter().map(|i| i.field.as_str()).collect();
        assert!(fields.contains(&"legs[0].rate"), "{fields:?}");
        assert!(fields.contains(&"legs[1].to_height_m"), "{fields:?}");
        assert!(fields.contains(&"start.height_m"), "{fields:?}");
        // The rendered error lists every issue with its fix.
        let text = s.validate().unwrap_err().to_string();
        assert!(
            text.contains("legs[0].rate") && text.contains("fix:"),
            "{text}"
        );
    }

    #[test]
    fn gnss_and_camera_ranges_are_checked() {
        let mut s = minimal();
        let mut g: GnssConfig =
            ron::from_str("GnssConfig(start_week: 2300, start_tow_s: 1000.0)").unwrap();
        g.satellites = 40;
        g.outages = vec![Outage {
            start_s: 10.0,
            end_s: 5.0,
        }];
        g.spoofing = vec![Spoofing {
            prns: vec![0],
            start_s: 1.0,
            end_s: None,
            kind: SpoofKind::Step { offset_m: 100.0 },
        }];
        s.gnss = Some(g);
        let fields: Vec<String> = issues(&s).into_iter().map(|i| i.field).collect();
        assert!(fields.contains(&"gnss.satellites".to_string()));
        assert!(fields.contains(&"gnss.outages[0]".to_string()));
        assert!(fields.contains(&"gnss.spoofing[0].prns".to_string()));

        let mut s = minimal();
        let mut cam = crate::camera::tests::nadir_config();
        cam.false_match_share = 1.5;
        cam.rate_hz = -1.0;
        s.camera = Some(cam);
        let fields: Vec<String> = issues(&s).into_iter().map(|i| i.field).collect();
        assert!(fields.contains(&"camera.false_match_share".to_string()));
        assert!(fields.contains(&"camera.rate_hz".to_string()));
        assert!(fields.contains(&"landmarks".to_string()));
    }

    #[test]
    fn bad_ron_is_a_parse_error_not_a_panic() {
        assert!(matches!(
            Scenario::from_ron_str("Scenario(name: 3)"),
            Err(ScenarioError::Parse(_))
        ));
        assert!(matches!(
            Scenario::load("/nonexistent/scenario.ron"),
            Err(ScenarioError::Io { .. })
        ));
    }
}
