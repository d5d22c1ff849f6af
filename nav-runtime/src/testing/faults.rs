//! The fault scenarios of the "Must show", as drivers generic over the filter traits:
//! a 50 m step and a slow ramp on two satellites ([`run_gnss_faults`]), 30 % of the landmarks
//! on moving objects ([`run_vision_faults`]) and NaN/Inf inputs ([`check_nan_inputs`]). They
//! run on the dense [`super::ReferenceFilter`] in this crate's unit tests and on generated
//! filters in the end-to-end tests, with the real GNSS prediction, camera geometry, landmark
//! manager, integrity monitors and strapdown INS.
//!
//! The nominal solution is a real [`Ins`] fed by a perfect IMU at rest (truth: a static
//! receiver at a fixed site, level, heading north); it starts with a position error, and the
//! filter's estimates are fed back after every epoch through [`ClosedLoop`] and
//! [`Ins::apply_correction`], the way firmware would. Scenario settings are written in units
//! of the filter's own initial sigma where they depend on it, so the same scenario is
//! equally hard for filters with different initial uncertainty.

// Negated comparisons are deliberate: a NaN must fail every range check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::{satellite_at_az_el, ReferenceFilter, SplitMix64};
use crate::filter::{
    ErrorStateFilter, FilterError, GnssFilter, InsErrorFilter, LandmarkFilter, NavSnapshot,
};
use crate::geodesy::{
    earth_rate_enu, ecef_to_enu, geodetic_to_ecef, meridian_radius, normal_gravity,
    prime_vertical_radius, rotation_enu_to_ecef, GeodesyError, Geodetic,
};
use crate::gnss::{
    predict_measurement, GnssError, PredictionConfig, ReceiverEpoch, SatelliteState,
};
use crate::ins::{Correction, ImuIncrement, Ins, InsError, InsInit, SensorCompensation};
use crate::integrity::{
    detect_and_exclude, state_index, IntegrityConfig, IntegrityError, LandmarkCandidate,
    MotionMonitor, PseudorangeResidual,
};
use crate::landmarks::{
    ray_terrain_intersection, LandmarkError, LandmarkManager, LandmarkMode, MapEntry, NoMap,
    TerrainSample,
};
use crate::math::{Mat3, Vec3};
use crate::quat::Quat;

/// Why a scenario could not run to its end (a scenario never panics).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ScenarioError {
    /// A filter call failed where the scenario expected success.
    Filter(FilterError),
    /// The INS refused a step or a correction.
    Ins(InsError),
    /// GNSS measurement prediction failed.
    Gnss(GnssError),
    /// A geodetic conversion failed.
    Geodesy(GeodesyError),
    /// Fault detection or the moving-object screen failed.
    Integrity(IntegrityError),
    /// The landmark manager failed (other than a full slot table, which the scenario expects).
    Landmark(LandmarkError),
    /// The filter has no state of this name.
    MissingState(&'static str),
}

error_from!(
    ScenarioError:
    Filter(FilterError),
    Ins(InsError),
    Gnss(GnssError),
    Geodesy(GeodesyError),
    Integrity(IntegrityError),
    Landmark(LandmarkError),
);

/// A filter a scenario can run closed loop: it reads the estimated INS errors, moves them
/// into the nominal solution and zeroes them. Implemented for every [`InsErrorFilter`] (the
/// generated filters: position, velocity, attitude and sensor errors) and for
/// [`ReferenceFilter`] (position errors only, including the vertical one).
pub trait ClosedLoop: ErrorStateFilter<Real = f64> {
    /// The filter's per-step inputs from the nominal solution (generated filters implement
    /// `From<&NavSnapshot<f64>>` for their `Inputs`).
    fn inputs(snapshot: &NavSnapshot<f64>) -> Self::Inputs;
    /// The estimated INS errors (computed − true) to apply with [`Ins::apply_correction`].
    fn estimated_ins_errors(&self) -> Correction<f64>;
    /// The estimated vertical position error (m, computed − true); zero for filters whose
    /// model takes the height from an external source.
    fn estimated_up_error(&self) -> f64;
    /// Zero the states [`Self::estimated_ins_errors`] and [`Self::estimated_up_error`] read,
    /// after they were applied.
    fn reset_fed_back_errors(&mut self);
    /// Indices of the east and north position-error states (for the covariance).
    fn horizontal_position_states() -> Result<[usize; 2], ScenarioError>;
}

impl<F> ClosedLoop for F
where
    F: InsErrorFilter<Real = f64, Inputs: for<'a> From<&'a NavSnapshot<f64>>>,
{
    fn inputs(snapshot: &NavSnapshot<f64>) -> Self::Inputs {
        F::Inputs::from(snapshot)
    }
    fn estimated_ins_errors(&self) -> Correction<f64> {
        self.ins_correction()
    }
    fn estimated_up_error(&self) -> f64 {
        0.0
    }
    fn reset_fed_back_errors(&mut self) {
        self.reset_ins_errors();
    }
    fn horizontal_position_states() -> Result<[usize; 2], ScenarioError> {
        // The source's names (method.md): x1, x2 are the east and north position errors.
        let find =
            |n: &'static str| state_index(F::STATE_NAMES, n).ok_or(ScenarioError::MissingState(n));
        Ok([find("x1")?, find("x2")?])
    }
}

impl<const L: usize, const S: usize> ClosedLoop for ReferenceFilter<f64, L, S> {
    fn inputs(snapshot: &NavSnapshot<f64>) -> NavSnapshot<f64> {
        *snapshot
    }
    fn estimated_ins_errors(&self) -> Correction<f64> {
        let [e, n, _] = self.position_error();
        Correction {
            position_east: e,
            position_north: n,
            ..Correction::default()
        }
    }
    fn estimated_up_error(&self) -> f64 {
        self.position_error()[2]
    }
    fn reset_fed_back_errors(&mut self) {
        self.reset_position_errors();
    }
    fn horizontal_position_states() -> Result<[usize; 2], ScenarioError> {
        Ok([0, 1])
    }
}

/// Level, heading north: body FRD → ENU.
pub const LEVEL_NORTH: [[f64; 3]; 3] = [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];

/// A nadir camera with the image's top towards the nose (camera x = body y, camera y =
/// −body x), the mount `M` of `models/blocks/camera.ron` without misalignment.
pub fn nadir_camera() -> Mat3<f64> {
    Mat3::from_rows([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
}

/// IMU interval of the simulated strapdown INS, s.
pub const IMU_DT: f64 = 0.05;

/// A static vehicle (truth) at a fixed site and its nominal solution: a strapdown INS fed by
/// a perfect IMU, an external height with an error, and a nominal receiver clock.
#[derive(Clone, Debug)]
pub struct StaticVehicle {
    site: Geodetic,
    origin: Vec3<f64>,
    ins: Ins<f64>,
    /// Nominal minus true height, m (the external height source's error).
    height_error: f64,
    /// Nominal receiver clock offset times c, m.
    pub clk: f64,
    /// Nominal receiver clock drift times c, m/s.
    pub clkd: f64,
}

impl StaticVehicle {
    /// The truth at `site`, level and heading north; the nominal solution starts
    /// `initial_error_enu` (m, computed − true) away, at rest, with the true attitude.
    pub fn new(site: Geodetic, initial_error_enu: [f64; 3]) -> Result<Self, ScenarioError> {
        let origin = geodetic_to_ecef(&site)?;
        let lat = site.latitude_rad;
        let h = site.height_m;
        let [e, n, u] = initial_error_enu;
        let attitude = Quat::from_dcm(&Mat3::from_rows(LEVEL_NORTH))
            .ok_or(ScenarioError::Ins(InsError::InvalidAttitude))?;
        let ins = Ins::new(&InsInit {
            time: 0.0,
            latitude: lat + n / (meridian_radius(lat) + h),
            longitude: site.longitude_rad + e / ((prime_vertical_radius(lat) + h) * libm::cos(lat)),
            height: h + u,
            velocity_enu: Vec3::zero(),
            attitude,
            compensation: SensorCompensation::default(),
        })?;
        Ok(Self {
            site,
            origin,
            ins,
            height_error: u,
            clk: 0.0,
            clkd: 0.0,
        })
    }

    /// The site (true position).
    pub fn site(&self) -> Geodetic {
        self.site
    }

    /// ECEF of the site: the local origin every `r_e` is relative to.
    pub fn origin(&self) -> Vec3<f64> {
        self.origin
    }

    /// Advance the INS by `duration` s of perfect IMU data at rest (gyros sense the Earth
    /// rate, accelerometers the reaction to normal gravity) and the nominal clock by its
    /// drift.
    pub fn propagate(&mut self, duration: f64) -> Result<(), ScenarioError> {
        let steps = libm::round(duration / IMU_DT).max(1.0) as usize;
        let dt = duration / steps as f64;
        let to_body = Mat3::from_rows(LEVEL_NORTH).transpose();
        let lat = self.site.latitude_rad;
        let rate = to_body.mul_vec(earth_rate_enu(lat));
        let force = to_body.mul_vec(Vec3::new(0.0, 0.0, normal_gravity(lat, self.site.height_m)));
        let raw = ImuIncrement {
            dtheta: rate.scale(dt),
            dv: force.scale(dt),
            dt,
        };
        let height = self.site.height_m + self.height_error;
        for _ in 0..steps {
            self.ins.step_with_vertical(&raw, height, 0.0)?;
        }
        self.clk += self.clkd * duration;
        Ok(())
    }

    /// The nominal solution as the filters' per-step inputs.
    pub fn snapshot(&self) -> Result<NavSnapshot<f64>, ScenarioError> {
        Ok(crate::navigator::snapshot_of(
            &self.ins.solution(),
            self.origin,
            (self.clk, self.clkd),
        )?)
    }

    /// Nominal minus true position, ENU at the site, m.
    pub fn position_error_enu(&self) -> Result<Vec3<f64>, ScenarioError> {
        let r = Vec3::from_array(self.snapshot()?.r_e);
        Ok(ecef_to_enu(
            r,
            self.site.latitude_rad,
            self.site.longitude_rad,
        ))
    }

    /// Closed loop: apply the filter's estimated INS (and vertical) errors to the nominal
    /// solution, then zero them in the filter. On error nothing changes in either.
    pub fn feed_back<F: ClosedLoop>(&mut self, filter: &mut F) -> Result<(), ScenarioError> {
        self.ins.apply_correction(&filter.estimated_ins_errors())?;
        self.height_error -= filter.estimated_up_error();
        self.ins
            .set_vertical(self.site.height_m + self.height_error, 0.0)?;
        filter.reset_fed_back_errors();
        Ok(())
    }

    /// Closed loop of the receiver clock: move the filter's clock errors into the nominal clock.
    pub fn feed_back_clock<F: GnssFilter<Real = f64>>(&mut self, filter: &mut F) {
        let (dclk, dclkd) = filter.clock_errors();
        self.clk -= dclk;
        self.clkd -= dclkd;
        filter.reset_clock_errors();
    }
}

/// `sqrt(P_ee + P_nn)`: the horizontal position sigma of a filter.
fn horizontal_sigma<F: ClosedLoop>(filter: &F) -> Result<f64, ScenarioError> {
    let [e, n] = F::horizontal_position_states()?;
    let var = |i| {
        filter
            .covariance(i, i)
            .ok_or(ScenarioError::Filter(FilterError::BadSlot))
    };
    Ok(libm::sqrt(var(e)? + var(n)?))
}

/// Initial position sigmas (east, north, up) of a filter, m; up is zero when the filter does
/// not estimate it.
fn initial_sigmas<F: ClosedLoop>(filter: &F) -> Result<[f64; 3], ScenarioError> {
    let [e, n] = F::horizontal_position_states()?;
    let sd = |i| filter.covariance(i, i).map(libm::sqrt).unwrap_or(0.0);
    let up = state_index(F::STATE_NAMES, "dr_u").map_or(0.0, sd);
    Ok([sd(e), sd(n), up])
}

/// Satellites of the GNSS scenario: azimuth and elevation, degrees.
pub const GNSS_AZ_EL: [(f64, f64); 9] = [
    (10.0, 75.0),
    (55.0, 30.0),
    (100.0, 45.0),
    (140.0, 15.0),
    (190.0, 55.0),
    (230.0, 25.0),
    (280.0, 40.0),
    (320.0, 12.0),
    (350.0, 35.0),
];
/// Indices (into [`GNSS_AZ_EL`]) of the satellite with the step and the one with the ramp.
pub const GNSS_FAULTY: [usize; 2] = [2, 5];
/// Epochs at which the step and the ramp start.
pub const GNSS_ONSET: [usize; 2] = [40, 60];

/// Settings of [`run_gnss_faults`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GnssScenario {
    /// White pseudorange noise of the simulated receiver, m, also the sigma fault detection
    /// uses; set it to the filter's modelled pseudorange sigma.
    pub pseudorange_sigma: f64,
    /// Size of the step on satellite [`GNSS_FAULTY`]`[0]`, m.
    pub step_m: f64,
    /// Rate of the ramp on satellite [`GNSS_FAULTY`]`[1]`, m/s.
    pub ramp_rate_mps: f64,
    /// Number of 1 Hz epochs.
    pub epochs: usize,
    /// Run fault detection and exclusion before the updates.
    pub fde: bool,
    /// Thresholds of fault detection.
    pub integrity: IntegrityConfig,
}

impl GnssScenario {
    /// The case: a 50 m step and a 0.3 m/s ramp, 180 s, with FDE.
    pub fn must_show(pseudorange_sigma: f64) -> Self {
        Self {
            pseudorange_sigma,
            step_m: 50.0,
            ramp_rate_mps: 0.3,
            epochs: 180,
            fde: true,
            integrity: IntegrityConfig::DEFAULT,
        }
    }
}

/// What a GNSS run measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GnssRun {
    /// Per faulty satellite: the first epoch at or after onset it was excluded.
    pub first_exclusion: [Option<usize>; 2],
    /// Per faulty satellite: epochs after its first exclusion in which it was used again.
    pub missed_after_first: [usize; 2],
    /// Exclusions of healthy satellites (or of a faulty one before its onset).
    pub healthy_exclusions: usize,
    /// Epochs after the first whose horizontal error exceeded 3 sigma of the filter.
    pub epochs_outside_3_sigma: usize,
    /// Largest horizontal error, m.
    pub max_horizontal_error: f64,
    /// Horizontal error at the last epoch, m.
    pub final_horizontal_error: f64,
    /// Largest ratio of horizontal error to the filter's horizontal sigma (after epoch 0).
    pub max_error_over_sigma: f64,
    /// Epochs in which fault detection fired.
    pub detected_epochs: usize,
    /// Pseudoranges the filter's own gate rejected.
    pub gate_rejections: usize,
}

/// A static receiver with 9 satellites at fixed azimuth/elevation, 1 Hz for `epochs` s, the
/// nominal position starting (0.8, −0.6, 0.3) initial sigmas off. Satellite
/// [`GNSS_FAULTY`]`[0]` gets `+step_m` from epoch 40, satellite [`GNSS_FAULTY`]`[1]` a ramp of
/// `ramp_rate_mps` from epoch 60. With `fde` each epoch goes through [`detect_and_exclude`]
/// first; the filter runs closed loop (INS and clock) through the traits only.
pub fn run_gnss_faults<F>(filter: &mut F, scenario: &GnssScenario) -> Result<GnssRun, ScenarioError>
where
    F: ClosedLoop + GnssFilter,
{
    let site = Geodetic::from_degrees(48.1, 11.6, 500.0);
    let (lat, lon) = (site.latitude_rad, site.longitude_rad);
    let [se, sn, su] = initial_sigmas(filter)?;
    let mut vehicle = StaticVehicle::new(site, [0.8 * se, -0.6 * sn, 0.3 * su])?;
    let origin = vehicle.origin();
    let sats: [SatelliteState; GNSS_AZ_EL.len()] = core::array::from_fn(|i| {
        let (az, el) = GNSS_AZ_EL[i];
        satellite_at_az_el(i as u8 + 1, &site, origin, az, el, 0.0)
    });
    let prediction = PredictionConfig {
        elevation_mask_rad: 5f64.to_radians(),
        ionosphere: None,
        troposphere: true,
    };
    let mut rng = SplitMix64::new(2024);
    let sigma = scenario.pseudorange_sigma;
    let (true_clk0, true_drift) = (150.0, 0.05);
    let mut run = GnssRun::default();
    for k in 0..scenario.epochs {
        let t = k as f64;
        if k > 0 {
            let inputs = F::inputs(&vehicle.snapshot()?);
            vehicle.propagate(1.0)?;
            filter.predict(&inputs, 1.0)?;
        }
        let snap = vehicle.snapshot()?;
        let truth =
            ReceiverEpoch::new(origin, Vec3::zero(), true_clk0 + true_drift * t, true_drift)?;
        let nominal_ecef = origin + Vec3::from_array(snap.r_e);
        let predicted_rx = ReceiverEpoch::new(nominal_ecef, Vec3::zero(), snap.clk, snap.clkd)?;
        let mut residuals = [PseudorangeResidual {
            id: 0,
            line_of_sight: [0.0, 0.0, 1.0],
            innovation: 0.0,
            sigma,
        }; GNSS_AZ_EL.len()];
        let mut sat_rel = [[0.0; 3]; GNSS_AZ_EL.len()];
        for (i, sat) in sats.iter().enumerate() {
            let mut measured = predict_measurement(&truth, sat, &prediction)?.pseudorange_m
                + sigma * rng.gaussian();
            if i == GNSS_FAULTY[0] && k >= GNSS_ONSET[0] {
                measured += scenario.step_m;
            }
            if i == GNSS_FAULTY[1] && k >= GNSS_ONSET[1] {
                measured += scenario.ramp_rate_mps * (k - GNSS_ONSET[1]) as f64;
            }
            let p = predict_measurement(&predicted_rx, sat, &prediction)?;
            residuals[i] = PseudorangeResidual {
                id: sat.prn,
                line_of_sight: ecef_to_enu(p.line_of_sight_ecef, lat, lon).to_array(),
                innovation: measured - p.pseudorange_m,
                sigma,
            };
            sat_rel[i] = (nominal_ecef + p.line_of_sight_ecef.scale(p.geometric_range_m) - origin)
                .to_array();
        }
        let result = if scenario.fde {
            Some(detect_and_exclude(&residuals, &scenario.integrity)?)
        } else {
            None
        };
        if result.is_some_and(|r| r.fault_detected) {
            run.detected_epochs += 1;
        }
        let inputs = F::inputs(&snap);
        for (i, r) in residuals.iter().enumerate() {
            if !result.is_none_or(|res| res.usable(i)) {
                match GNSS_FAULTY.iter().position(|f| *f == i) {
                    Some(j) if k >= GNSS_ONSET[j] => {
                        run.first_exclusion[j].get_or_insert(k);
                    }
                    _ => run.healthy_exclusions += 1,
                }
                continue;
            }
            for j in 0..2 {
                if i == GNSS_FAULTY[j] && run.first_exclusion[j].is_some() {
                    run.missed_after_first[j] += 1;
                }
            }
            let outcome = filter.update_pseudorange(&inputs, sat_rel[i], r.innovation)?;
            run.gate_rejections += usize::from(!outcome.accepted);
        }
        vehicle.feed_back(filter)?;
        vehicle.feed_back_clock(filter);
        let d = vehicle.position_error_enu()?;
        let err = libm::hypot(d.x, d.y);
        let sigma_h = horizontal_sigma(filter)?;
        run.max_horizontal_error = run.max_horizontal_error.max(err);
        run.final_horizontal_error = err;
        // 3 sigma of the horizontal radial error (2 dof: P(r > 3 sigma_h) ~ 1e-2).
        if k > 0 {
            run.max_error_over_sigma = run.max_error_over_sigma.max(err / sigma_h);
            if err > 3.0 * sigma_h {
                run.epochs_outside_3_sigma += 1;
            }
        }
    }
    Ok(run)
}

/// Landmarks in the vision scenario (a generated filter may have fewer slots).
pub const VISION_LANDMARKS: usize = 10;
/// Landmarks of the scenario that the map holds (track ids `0..VISION_MAPPED`).
pub const VISION_MAPPED: usize = 5;

/// Ground points of the vision scenario: east, north of the point under the vehicle, m.
const GROUND: [(f64, f64); VISION_LANDMARKS] = [
    (-80.0, 60.0),
    (50.0, 90.0),
    (95.0, -40.0),
    (-60.0, -85.0),
    (10.0, 20.0),
    (-100.0, -10.0),
    (70.0, 30.0),
    (-30.0, 70.0),
    (40.0, -70.0),
    (-50.0, -30.0),
];

/// Ground velocity (east, north, m/s) of landmark `id`: ids 7, 8, 9 (30 %) sit on moving
/// objects at 1.5 to 2.5 m/s.
pub fn vision_landmark_velocity(id: usize) -> [f64; 2] {
    match id {
        7 => [2.0, 0.0],
        8 => [-1.0, 1.8],
        9 => [0.5, -2.5],
        _ => [0.0, 0.0],
    }
}

/// Settings of [`run_vision_faults`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VisionScenario {
    /// Image-point noise of the simulated tracker (normalised image units); set it to the
    /// filter's modelled image sigma.
    pub image_sigma: f64,
    /// Accuracy of the a-priori map, m per axis.
    pub map_sigma: f64,
    /// 10 Hz camera frames.
    pub frames: usize,
    /// Screen for moving objects (and ban the tracks it rejects).
    pub monitor: bool,
    /// Camera → body mount `M` (the filter model's).
    pub camera_to_body: Mat3<f64>,
}

impl VisionScenario {
    /// The case: 30 s, 0.3 m map, a nadir camera, screening on.
    pub fn must_show(image_sigma: f64) -> Self {
        Self {
            image_sigma,
            map_sigma: 0.3,
            frames: 300,
            monitor: true,
            camera_to_body: nadir_camera(),
        }
    }
}

/// What a vision run measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VisionRun {
    /// Moving-object tracks rejected (banned).
    pub movers_rejected: usize,
    /// Static tracks rejected (false alarms).
    pub static_rejected: usize,
    /// Frames whose horizontal error exceeded 3 sigma of the filter.
    pub frames_outside_3_sigma: usize,
    /// Largest ratio of horizontal error to the filter's horizontal sigma.
    pub max_error_over_sigma: f64,
    /// Largest horizontal error, m.
    pub max_horizontal_error: f64,
    /// Horizontal error at the last frame, m.
    pub final_horizontal_error: f64,
    /// Filter horizontal sigma at the last frame, m.
    pub final_sigma: f64,
    /// Fewest landmark updates the filter accepted in a frame, from frame 20 on.
    pub min_used: usize,
    /// Sightings that found no free slot (the filter has fewer slots than landmarks).
    pub sightings_without_slot: usize,
    /// Moving-object updates the filter accepted (before or without rejection).
    pub mover_updates_accepted: usize,
}

/// Hovering 300 m above flat terrain with a nadir camera, GNSS denied, 10 tracked landmarks
/// in combined mode: 5 from the map, 5 built at first sight, 3 of those (30 %) on objects
/// moving at 1.5-2.5 m/s; 10 Hz. The nominal position starts (0.6, −0.4, 0.1) initial sigmas
/// off. `N` is the landmark manager's table size (at most the filter's slots): with fewer
/// than 10 slots the later tracks wait for a slot that a rejected mover frees.
pub fn run_vision_faults<F, const N: usize>(
    filter: &mut F,
    scenario: &VisionScenario,
) -> Result<VisionRun, ScenarioError>
where
    F: ClosedLoop + LandmarkFilter,
{
    let site = Geodetic::from_degrees(48.1, 11.6, 800.0);
    let (lat, lon) = (site.latitude_rad, site.longitude_rad);
    let terrain = 500.0;
    let m = scenario.camera_to_body;
    let mut manager = LandmarkManager::<f64, N>::new(LandmarkMode::Combined, m, 5);
    let mut screen = MotionMonitor::<N, 20>::new();
    let config = IntegrityConfig {
        landmark_min_track: 10,
        landmark_window: 20,
        // Image noise times range, with margin for the INS's frame-to-frame noise.
        landmark_ground_sigma_m: 300.0 * scenario.image_sigma * 1.2,
        landmark_false_alarm: 1e-4,
        ..IntegrityConfig::default()
    };
    let mut rng = SplitMix64::new(99);
    let c1 = rotation_enu_to_ecef(lat, lon);
    let truth_at = |id: usize, t: f64| {
        let v = vision_landmark_velocity(id);
        let (e, n) = GROUND[id];
        c1.mul_vec(Vec3::new(e + v[0] * t, n + v[1] * t, -300.0))
    };
    let mut map_noise = [[0.0; 3]; VISION_MAPPED];
    for n in map_noise.iter_mut() {
        for c in n.iter_mut() {
            *c = scenario.map_sigma * rng.gaussian();
        }
    }
    let map = |id: u32| {
        let i = id as usize;
        (i < VISION_MAPPED).then(|| {
            let p = truth_at(i, 0.0);
            let n = map_noise[i];
            MapEntry {
                position: [p.x + n[0], p.y + n[1], p.z + n[2]],
                sigma: scenario.map_sigma,
            }
        })
    };
    // True camera → ECEF rotation (the truth is level, heading north, at the origin).
    let a = c1.mul_mat(&Mat3::from_rows(LEVEL_NORTH)).mul_mat(&m);
    let [se, sn, su] = initial_sigmas(filter)?;
    let mut vehicle = StaticVehicle::new(site, [0.6 * se, -0.4 * sn, 0.1 * su])?;
    let mut run = VisionRun {
        min_used: usize::MAX,
        ..Default::default()
    };
    for k in 0..scenario.frames {
        let t = k as f64 * 0.1;
        if k > 0 {
            let inputs = F::inputs(&vehicle.snapshot()?);
            vehicle.propagate(0.1)?;
            filter.predict(&inputs, 0.1)?;
        }
        let snap = vehicle.snapshot()?;
        let inputs = F::inputs(&snap);
        manager.begin_frame();
        let mut candidates = [LandmarkCandidate::default(); VISION_LANDMARKS];
        let mut sightings = [None; VISION_LANDMARKS];
        let mut count = 0;
        for id in 0..VISION_LANDMARKS {
            if manager.is_banned(id as u32) {
                continue;
            }
            // The true camera is at the origin; image the true point with pixel noise.
            let q = a.transpose().mul_vec(truth_at(id, t));
            let z = [
                q.x / q.z + scenario.image_sigma * rng.gaussian(),
                q.y / q.z + scenario.image_sigma * rng.gaussian(),
            ];
            let level = TerrainSample::level(terrain);
            let s = match manager.observe(filter, &inputs, &snap, id as u32, z, &map, level) {
                Ok(s) => s,
                Err(LandmarkError::TableFull) => {
                    run.sightings_without_slot += 1;
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            let g = ray_terrain_intersection(&snap, &m, z, terrain)?;
            let g_enu = ecef_to_enu(Vec3::from_array(g), lat, lon);
            candidates[count] = LandmarkCandidate {
                slot: s.slot,
                ground_position: [g_enu.x, g_enu.y],
                ..Default::default()
            };
            sightings[count] = Some((id, s, z));
            count += 1;
        }
        screen.screen(t, &mut candidates[..count], &config)?;
        let mut used = 0;
        for (c, s) in candidates[..count].iter().zip(&sightings[..count]) {
            let Some((id, sighting, z)) = *s else {
                continue;
            };
            let moving = vision_landmark_velocity(id) != [0.0, 0.0];
            if scenario.monitor && c.rejected {
                manager.ban_track(filter, id as u32)?;
                screen.forget(c.slot);
                if moving {
                    run.movers_rejected += 1;
                } else {
                    run.static_rejected += 1;
                }
                continue;
            }
            let wanted = !scenario.monitor || c.use_measurement;
            if !(wanted && sighting.use_now) {
                continue;
            }
            let o = filter.update_landmark(sighting.slot, &inputs, sighting.reference, z)?;
            screen.record_nis(sighting.slot, o.nis)?;
            used += usize::from(o.accepted);
            run.mover_updates_accepted += usize::from(o.accepted && moving);
        }
        if k >= 20 {
            run.min_used = run.min_used.min(used);
        }
        vehicle.feed_back(filter)?;
        let d = vehicle.position_error_enu()?;
        let err = libm::hypot(d.x, d.y);
        let sigma_h = horizontal_sigma(filter)?;
        run.max_horizontal_error = run.max_horizontal_error.max(err);
        run.max_error_over_sigma = run.max_error_over_sigma.max(err / sigma_h);
        if err > 3.0 * sigma_h {
            run.frames_outside_3_sigma += 1;
        }
        run.final_horizontal_error = err;
        run.final_sigma = sigma_h;
    }
    Ok(run)
}

/// A NaN/Inf check whose outcome was not the expected one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NanCheckFailure {
    /// Which call.
    pub check: &'static str,
    /// The filter's state or covariance changed (bit-for-bit) during it.
    pub filter_changed: bool,
}

/// Whether two filters hold bit-for-bit the same state and covariance.
pub fn same_bits<F: ErrorStateFilter<Real = f64>>(a: &F, b: &F) -> bool {
    let n = F::N_STATES;
    let bits = |v: Option<f64>| v.map(f64::to_bits);
    (0..n).all(|i| bits(a.state(i)) == bits(b.state(i)))
        && (0..n).all(|i| (0..n).all(|j| bits(a.covariance(i, j)) == bits(b.covariance(i, j))))
}

/// Bring `filter` into a non-trivial state (a map-based landmark in slot 0, a prediction, a
/// landmark and a pseudorange update), then feed every kind of NaN/Inf input through the
/// filter traits, the landmark manager (mount `camera_to_body`) and fault detection. Each
/// call must return its error value and leave the filter bit-for-bit unchanged. Returns the
/// number of checks passed.
pub fn check_nan_inputs<F>(
    filter: &mut F,
    camera_to_body: Mat3<f64>,
) -> Result<usize, ScenarioFailure>
where
    F: ClosedLoop + GnssFilter + LandmarkFilter + Clone,
{
    let vehicle = StaticVehicle::new(Geodetic::from_degrees(48.1, 11.6, 800.0), [1.0, 2.0, 0.0])
        .map_err(ScenarioFailure::Setup)?;
    let mut good = vehicle.snapshot().map_err(ScenarioFailure::Setup)?;
    good.clk = 5.0;
    good.clkd = 0.1;
    let g = F::inputs(&good);
    let setup = |r: Result<(), FilterError>| r.map_err(|e| ScenarioFailure::Setup(e.into()));
    setup(filter.init_landmark_map_based(0, 0.5))?;
    setup(filter.predict(&g, 0.5))?;
    let p_ref = (Vec3::from_array(good.r_e)
        + rotation_enu_to_ecef(good.lat, good.lon).mul_vec(Vec3::new(20.0, 5.0, -300.0)))
    .to_array();
    setup(
        filter
            .update_landmark(0, &g, p_ref, [0.06, -0.01])
            .map(|_| ()),
    )?;
    setup(
        filter
            .update_pseudorange(&g, [1e7, 2e7, 1e7], 3.0)
            .map(|_| ()),
    )?;
    let before = filter.clone();
    let nan = f64::NAN;
    let mut bad = good;
    bad.c_bn[1][2] = nan;
    let mut bad_r = good;
    bad_r.r_e[0] = f64::INFINITY;
    let (b, br) = (F::inputs(&bad), F::inputs(&bad_r));
    let e = Err(FilterError::NonFinite);
    let mut passed = 0;
    let mut check = |name: &'static str, ok: bool, f: &F| {
        let changed = !same_bits(f, &before);
        if ok && !changed {
            passed += 1;
            Ok(())
        } else {
            Err(ScenarioFailure::Nan(NanCheckFailure {
                check: name,
                filter_changed: changed,
            }))
        }
    };
    let r = filter.predict(&g, nan);
    check("predict, dt NaN", r == e, filter)?;
    let r = filter.predict(&b, 0.1);
    check("predict, C_bn NaN", r == e, filter)?;
    let r = filter.predict(&g, -0.1);
    check(
        "predict, dt < 0",
        r == Err(FilterError::BadTimeStep),
        filter,
    )?;
    let r = filter
        .update_pseudorange(&g, [1e7, 2e7, 1e7], nan)
        .map(|_| ());
    check("pseudorange, innovation NaN", r == e, filter)?;
    let r = filter
        .update_pseudorange(&g, [nan, 2e7, 1e7], 1.0)
        .map(|_| ());
    check("pseudorange, r_sat NaN", r == e, filter)?;
    let r = filter
        .update_pseudorange(&br, [1e7, 2e7, 1e7], 1.0)
        .map(|_| ());
    check("pseudorange, r_e Inf", r == e, filter)?;
    let r = filter
        .update_pseudorange_rate(&g, [1e7; 3], [nan; 3], 1.0)
        .map(|_| ());
    check("pseudorange rate, v_sat NaN", r == e, filter)?;
    let r = filter.update_landmark(0, &g, p_ref, [nan, 0.0]).map(|_| ());
    check("landmark, z NaN", r == e, filter)?;
    let r = filter.update_landmark(0, &b, p_ref, [0.0, 0.0]).map(|_| ());
    check("landmark, C_bn NaN", r == e, filter)?;
    let r = filter
        .update_landmark(0, &g, [nan; 3], [0.0, 0.0])
        .map(|_| ());
    check("landmark, p_ref NaN", r == e, filter)?;
    let r = filter.init_landmark_map_building(1, &g, [nan, 0.0], 500.0, [0.0; 2]);
    check("map building, z NaN", r == e, filter)?;
    let r = filter.init_landmark_map_building(1, &g, [0.0, 0.0], nan, [0.0; 2]);
    check("map building, h_ground NaN", r == e, filter)?;
    let r = filter.init_landmark_map_based(1, nan);
    check("map based, sigma NaN", r == e, filter)?;
    // Through the manager: refused, and no slot taken.
    let mut m = LandmarkManager::<f64, 1>::new(LandmarkMode::MapBuilding, camera_to_body, 5);
    let r = m.observe(
        filter,
        &g,
        &good,
        3,
        [nan, 0.0],
        &NoMap,
        TerrainSample::level(500.0),
    );
    check("manager, z NaN", r.is_err() && m.occupied() == 0, filter)?;
    let r = m.observe(
        filter,
        &b,
        &bad,
        3,
        [0.0, 0.0],
        &NoMap,
        TerrainSample::level(500.0),
    );
    check("manager, pose NaN", r.is_err() && m.occupied() == 0, filter)?;
    let r = m.observe(
        filter,
        &g,
        &good,
        3,
        [0.0, 0.0],
        &NoMap,
        TerrainSample::level(nan),
    );
    check(
        "manager, terrain NaN",
        r.is_err() && m.occupied() == 0,
        filter,
    )?;
    // Fault detection refuses a NaN epoch before anything reaches the filter.
    let residual = PseudorangeResidual {
        id: 1,
        line_of_sight: [0.0, 0.0, 1.0],
        innovation: nan,
        sigma: 1.0,
    };
    let r = detect_and_exclude(&[residual; 6], &IntegrityConfig::default());
    check(
        "FDE, innovation NaN",
        r == Err(IntegrityError::NonFinite),
        filter,
    )?;
    Ok(passed)
}

/// Why [`check_nan_inputs`] failed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ScenarioFailure {
    /// Bringing the filter into its starting state failed.
    Setup(ScenarioError),
    /// A NaN/Inf check had the wrong outcome.
    Nan(NanCheckFailure),
}
