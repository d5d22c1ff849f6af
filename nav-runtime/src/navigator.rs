//! The navigation loop around a generated filter: strapdown INS, the filter's predict at its
//! rate, tightly coupled GNSS updates (f64 prediction, fault detection and exclusion), camera
//! landmark updates (slot management, moving-object screen), and the closed-loop feedback of
//! every estimate into the nominal solution. It is the glue a firmware, the simulator and the
//! replay all run, so that they run the same thing.
//!
//! Closed loop after every accepted landmark update and after every GNSS epoch: the INS
//! errors go into the INS and its sensor compensation, the clock errors into the nominal clock,
//! the landmark errors into the slot references, and the filter's error state is zeroed. The
//! next measurement is then predicted from the corrected nominal. Within a GNSS epoch the
//! loop is closed once, after the epoch: each satellite is predicted at the current estimate
//! (the nominal's receiver corrected by the filter's position, velocity and clock errors, as
//! the feedback would correct it), so the innovation the filter gets is relative to its
//! current error state (which is what the generated innovation-form updates assume), and the
//! epoch's updates need not read, feed back and zero the whole error state after each
//! satellite (a compact filter holds the epoch's state step in `N_GROUPED` numbers until
//! then).

use crate::filter::{FilterError, GnssFilter, InsErrorFilter, LandmarkFilter, NavSnapshot};
use crate::geodesy::{
    ecef_to_enu, enu_to_ecef, geodetic_to_ecef, normal_gravity, GeodesyError, Geodetic,
};
use crate::gnss::{
    predict_measurement, GnssError, PredictionConfig, ReceiverEpoch, SatelliteState,
};
use crate::ins::{
    position_error_angles, Correction, ImuIncrement, Ins, InsError, InsInit, NavSolution,
};
use crate::integrity::{
    detect_and_exclude, IntegrityConfig, IntegrityError, LandmarkCandidate, MotionMonitor,
    PseudorangeResidual,
};
use crate::landmarks::{
    ray_level_plane_intersection, ray_terrain_intersection, LandmarkError, LandmarkManager,
    LandmarkMap, LandmarkMode, TerrainSample,
};
use crate::math::{Mat3, Real, Vec3};
use crate::rest::{RestDetector, RestThresholds};

/// Most satellites one epoch may carry.
pub const MAX_SATELLITES: usize = 32;
/// Most landmark observations one frame may carry.
pub const MAX_OBSERVATIONS: usize = 64;
/// Window (frames) of the moving-object screen.
const SCREEN_WINDOW: usize = 20;

/// Why a navigator call failed; the navigator is unchanged unless the variant says otherwise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NavError {
    /// The INS rejected the increment or a correction.
    Ins(InsError),
    /// The filter rejected a call.
    Filter(FilterError),
    /// Geodesy failed (non-finite or degenerate position).
    Geodesy(GeodesyError),
    /// GNSS prediction failed.
    Gnss(GnssError),
    /// Integrity monitoring failed.
    Integrity(IntegrityError),
    /// Landmark management failed.
    Landmark(LandmarkError),
    /// Too many satellites or observations for the fixed buffers.
    TooMany,
    /// A configuration value is out of range.
    BadConfig,
}

error_from!(
    NavError:
    Ins(InsError),
    Filter(FilterError),
    Geodesy(GeodesyError),
    Gnss(GnssError),
    Integrity(IntegrityError),
    Landmark(LandmarkError),
);

impl core::fmt::Display for NavError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Ins(e) => write!(f, "INS: {e}"),
            Self::Filter(e) => write!(f, "filter: {e}"),
            Self::Geodesy(e) => write!(f, "geodesy: {e:?}"),
            Self::Gnss(e) => write!(f, "GNSS: {e:?}"),
            Self::Integrity(e) => write!(f, "integrity: {e:?}"),
            Self::Landmark(e) => write!(f, "landmarks: {e}"),
            Self::TooMany => f.write_str("more satellites or observations than the buffers hold"),
            Self::BadConfig => f.write_str("a navigator setting is out of range"),
        }
    }
}

/// Settings of the loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavigatorConfig {
    /// Filter (predict) period, s: the source's 10 Hz is 0.1.
    pub filter_period_s: f64,
    /// Local origin (ECEF, m) of the filter's relative positions (`r_e`, satellites,
    /// landmarks): anywhere near the flight, so that f32 filters keep their precision.
    pub origin_ecef: Vec3<f64>,
    /// GNSS measurement prediction (mask, atmosphere models).
    pub prediction: PredictionConfig,
    /// Integrity thresholds (from the model's generated `INTEGRITY`).
    pub integrity: IntegrityConfig,
    /// Pseudorange sigma (m) for the fault detection's residual test.
    pub pseudorange_sigma_m: f64,
    /// Run fault detection and exclusion on every GNSS epoch.
    pub gnss_fde: bool,
    /// Landmark mode.
    pub landmark_mode: LandmarkMode,
    /// Camera mount: camera axes to body (FRD).
    pub camera_to_body: Mat3<f64>,
    /// Landmark tracks unseen for more frames than this are recycled.
    pub max_unseen_frames: u32,
    /// Index of the first landmark error state and the states per slot (closed loop of the
    /// references); `None` for a filter without landmarks.
    pub landmark_states: Option<(usize, usize)>,
    /// Indices of the east and north position error states (horizontal sigma).
    pub position_states: [usize; 2],
    /// Screen landmarks for moving objects.
    pub screen_landmarks: bool,
    /// Camera lever arm from the INS reference point, body axes, m (the model's camera
    /// block's `lever`): where triangulation puts the camera.
    pub camera_lever_m: [f64; 3],
    /// Map building by triangulation (minimum parallax, rad) instead of the terrain, see
    /// [`LandmarkManager::with_triangulation`]; `None`: rays meet the terrain.
    pub triangulation_min_parallax_rad: Option<f64>,
    /// Zero-velocity updates while the IMU says the vehicle is at rest ([`crate::rest`]), at
    /// each filter step, for filters whose model has the measurement; `None`: never.
    pub rest_detection: Option<RestThresholds>,
}

/// One satellite of a GNSS epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GnssObservation {
    /// The satellite's state at transmit time (from the broadcast ephemeris).
    pub satellite: SatelliteState,
    /// Measured pseudorange, m.
    pub pseudorange_m: f64,
    /// Measured pseudorange rate, m/s (`None`: no Doppler).
    pub pseudorange_rate_mps: Option<f64>,
}

/// One landmark observation of a camera frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageObservation {
    /// The tracker's id.
    pub track_id: u32,
    /// Normalised image point (x/z, y/z in camera axes).
    pub z: [f64; 2],
    /// Terrain height (m, the INS altitude's datum) under the landmark, for map building
    /// (e.g. a terrain model looked up at the ray's ground point).
    pub terrain_height_m: f64,
    /// The terrain model's gradient (dh/dE, dh/dN) at that point; zero on level ground. It
    /// tells the filter how the height errs when the INS position does.
    pub terrain_slope: [f64; 2],
}

/// What one GNSS epoch did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GnssReport {
    /// Satellites above the mask.
    pub predicted: usize,
    /// Excluded by fault detection.
    pub excluded: usize,
    /// Fault detection flagged the epoch.
    pub fault_detected: bool,
    /// Pseudorange updates accepted / rejected by the gate.
    pub accepted: usize,
    /// Rejected by the gate.
    pub rejected: usize,
    /// The PRNs excluded by fault detection: bit `prn` set (PRNs 1 to 63).
    pub excluded_prns: u64,
    /// The PRNs whose pseudorange the gate rejected, same encoding.
    pub rejected_prns: u64,
}

impl GnssReport {
    /// Whether satellite `prn` was excluded or its pseudorange rejected in this epoch.
    pub fn refused(&self, prn: u8) -> bool {
        (self.excluded_prns | self.rejected_prns) & prn_bit(prn) != 0
    }
}

/// The receiver epoch at `position` with ENU `velocity` and `clock` (range m, drift m/s).
fn receiver_epoch(
    position: &Geodetic,
    velocity: Vec3<f64>,
    clock: (f64, f64),
) -> Result<ReceiverEpoch, NavError> {
    let r = geodetic_to_ecef(position)?;
    let v = enu_to_ecef(velocity, position.latitude_rad, position.longitude_rad);
    Ok(ReceiverEpoch::new(r, v, clock.0, clock.1)?)
}

/// Bit `prn` of a PRN mask (zero for PRNs that do not fit).
fn prn_bit(prn: u8) -> u64 {
    1u64.checked_shl(u32::from(prn)).unwrap_or(0)
}

/// What one camera frame did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameReport {
    /// Observations that went into the filter and were accepted.
    pub accepted: usize,
    /// Rejected by the gate.
    pub rejected: usize,
    /// Slots initialised this frame.
    pub initialised: usize,
    /// Tracks dropped as moving.
    pub banned: usize,
    /// Observations skipped (table full, banned, ray misses the terrain).
    pub skipped: usize,
    /// Landmarks dropped (and their tracks banned) because their update's innovation
    /// covariance was not positive definite.
    pub unusable: usize,
}

/// The navigation loop with filter `F` and `N` landmark slots.
pub struct Navigator<F: LandmarkFilter, const N: usize> {
    ins: Ins<f64>,
    filter: F,
    config: NavigatorConfig,
    clock: (f64, f64),
    since_predict: f64,
    height: Option<(f64, f64)>,
    rest: Option<RestDetector>,
    zero_velocity_updates: u64,
    altimeter_updates: (u64, u64),
    landmarks: LandmarkManager<F::Real, N>,
    screen: MotionMonitor<N, SCREEN_WINDOW>,
    predicts: u64,
}

/// The filter inputs of INS solution `s`: its position as ECEF relative to `origin_ecef`, the
/// nominal receiver `clock` (offset m, drift m/s).
pub fn snapshot_of(
    s: &NavSolution<f64>,
    origin_ecef: Vec3<f64>,
    clock: (f64, f64),
) -> Result<NavSnapshot<f64>, GeodesyError> {
    let r = geodetic_to_ecef(&Geodetic {
        latitude_rad: s.latitude,
        longitude_rad: s.longitude,
        height_m: s.height,
    })?;
    Ok(NavSnapshot {
        lat: s.latitude,
        lon: s.longitude,
        h: s.height,
        v_n: s.velocity_enu.to_array(),
        c_bn: s.c_bn.m,
        f_b: s.specific_force_body.to_array(),
        w_b: s.angular_rate_body.to_array(),
        r_e: (r - origin_ecef).to_array(),
        clk: clock.0,
        clkd: clock.1,
    })
}

fn real<T: Real>(v: f64) -> T {
    T::from_f64(v)
}

impl<F, const N: usize> Navigator<F, N>
where
    F: InsErrorFilter + GnssFilter + LandmarkFilter,
    for<'a> F::Inputs: From<&'a NavSnapshot<F::Real>>,
{
    /// A navigator from an aligned INS, a filter at its initial covariance, and the nominal
    /// receiver clock (offset m, drift m/s).
    pub fn new(
        init: &InsInit<f64>,
        filter: F,
        config: NavigatorConfig,
        clock: (f64, f64),
    ) -> Result<Self, NavError> {
        let valid = config.filter_period_s > 0.0
            && config.filter_period_s.is_finite()
            && config.origin_ecef.is_finite()
            && config.pseudorange_sigma_m > 0.0
            && N <= F::SLOTS
            && config.rest_detection.is_none_or(|t| t.is_valid());
        if !valid {
            return Err(NavError::BadConfig);
        }
        config.integrity.validate()?;
        let m = &config.camera_to_body;
        let mount = Mat3::from_rows([0, 1, 2].map(|i| m.row(i).to_array().map(real)));
        Ok(Self {
            ins: Ins::new(init)?,
            filter,
            config,
            clock,
            since_predict: 0.0,
            height: None,
            rest: config.rest_detection.and_then(RestDetector::new),
            zero_velocity_updates: 0,
            altimeter_updates: (0, 0),
            landmarks: {
                let m = LandmarkManager::new(config.landmark_mode, mount, config.max_unseen_frames)
                    .with_camera_lever(Vec3::from_array(config.camera_lever_m.map(real)));
                match config.triangulation_min_parallax_rad {
                    Some(p) => m.with_triangulation(real(p)),
                    None => m,
                }
            },
            screen: MotionMonitor::new(),
            predicts: 0,
        })
    }

    /// Zero-velocity updates the filter accepted so far.
    pub fn zero_velocity_updates(&self) -> u64 {
        self.zero_velocity_updates
    }

    /// The filter.
    pub fn filter(&self) -> &F {
        &self.filter
    }

    /// The nominal (corrected) navigation solution.
    pub fn solution(&self) -> NavSolution<f64> {
        self.ins.solution()
    }

    /// The INS's sensor compensation (the biases and scale factors estimated so far).
    pub fn compensation(&self) -> crate::ins::SensorCompensation<f64> {
        *self.ins.compensation()
    }

    /// The nominal receiver clock (offset m, drift m/s).
    pub fn clock(&self) -> (f64, f64) {
        self.clock
    }

    /// The nominal state as named scalars in a fixed order: time, latitude, longitude, height,
    /// east and north velocity, attitude quaternion, receiver clock offset and drift, then the
    /// sensor compensation (`gb0..2` gyro bias, `gs` gyro scale, `ab` accelerometer bias, `as`
    /// accelerometer scale). What a firmware reports after a replay and what its host test
    /// compares it with.
    pub fn named_state(&self) -> [(&'static str, f64); 24] {
        let s = self.solution();
        let (clk, clkd) = self.clock;
        let q = s.attitude;
        let c = self.compensation();
        let [gb, gs, ab, acs] =
            [c.gyro_bias, c.gyro_scale, c.accel_bias, c.accel_scale].map(|v| v.to_array());
        [
            ("time", s.time),
            ("lat", s.latitude),
            ("lon", s.longitude),
            ("h", s.height),
            ("ve", s.velocity_enu.x),
            ("vn", s.velocity_enu.y),
            ("qw", q.w),
            ("qx", q.x),
            ("qy", q.y),
            ("qz", q.z),
            ("clk", clk),
            ("clkd", clkd),
            ("gb0", gb[0]),
            ("gb1", gb[1]),
            ("gb2", gb[2]),
            ("gs0", gs[0]),
            ("gs1", gs[1]),
            ("gs2", gs[2]),
            ("ab0", ab[0]),
            ("ab1", ab[1]),
            ("ab2", ab[2]),
            ("as0", acs[0]),
            ("as1", acs[1]),
            ("as2", acs[2]),
        ]
    }

    /// Filter predictions so far.
    pub fn predicts(&self) -> u64 {
        self.predicts
    }

    /// Horizontal position sigma (m) from the filter's covariance.
    pub fn horizontal_sigma(&self) -> f64 {
        let [e, n] = self.config.position_states;
        let v = |i| {
            self.filter
                .covariance(i, i)
                .map_or(f64::NAN, |v| v.to_f64())
        };
        libm::sqrt(v(e) + v(n))
    }

    /// The landmark table.
    pub fn landmarks(&self) -> &LandmarkManager<F::Real, N> {
        &self.landmarks
    }

    /// The INS solution as the filter's inputs (f64).
    pub fn snapshot(&self) -> Result<NavSnapshot<f64>, NavError> {
        Ok(snapshot_of(
            &self.ins.solution(),
            self.config.origin_ecef,
            self.clock,
        )?)
    }

    fn filter_snapshot(&self) -> Result<NavSnapshot<F::Real>, NavError> {
        let s = self.snapshot()?;
        Ok(NavSnapshot {
            lat: real(s.lat),
            lon: real(s.lon),
            h: real(s.h),
            v_n: s.v_n.map(real),
            c_bn: s.c_bn.map(|r| r.map(real)),
            f_b: s.f_b.map(real),
            w_b: s.w_b.map(real),
            r_e: s.r_e.map(real),
            clk: real(s.clk),
            clkd: real(s.clkd),
        })
    }

    /// The external vertical source (barometric altitude, m, and vertical speed, m/s) for the
    /// following IMU steps; for a filter with the vertical channel
    /// ([`InsErrorFilter::VERTICAL_CHANNEL`]), an altimeter update of the filter instead (the
    /// vertical speed is not used).
    pub fn altimeter(&mut self, height_m: f64, vertical_speed_mps: f64) -> Result<(), NavError> {
        if !(height_m.is_finite() && vertical_speed_mps.is_finite()) {
            return Err(NavError::Ins(InsError::NonFinite));
        }
        if F::VERTICAL_CHANNEL {
            // A measurement of the filter's vertical channel, not the INS's altitude.
            let snap = self.filter_snapshot()?;
            let inputs = F::Inputs::from(&snap);
            if let Some(o) = self.filter.update_altimeter(&inputs, real(height_m))? {
                if o.accepted {
                    self.altimeter_updates.0 += 1;
                    self.close_loop()?;
                } else {
                    self.altimeter_updates.1 += 1;
                }
            }
            return Ok(());
        }
        self.height = Some((height_m, vertical_speed_mps));
        Ok(())
    }

    /// Altimeter updates of a filter with the vertical channel: (accepted, rejected by the
    /// gate).
    pub fn altimeter_updates(&self) -> (u64, u64) {
        self.altimeter_updates
    }

    /// One IMU increment: the INS steps; when a filter period has passed, the filter predicts.
    pub fn imu(&mut self, increment: &ImuIncrement<f64>) -> Result<(), NavError> {
        if F::VERTICAL_CHANNEL {
            // The filter estimates the vertical: integrate it freely (the increment resolved
            // with the attitude at its start, trapezoidal speed).
            let s = self.ins.solution();
            let dv = self.ins.compensation().compensate(increment).dv;
            let up = s.c_bn.mul_vec(dv).z / increment.dt - normal_gravity(s.latitude, s.height);
            let vu = s.velocity_enu.z + up * increment.dt;
            let h = s.height + 0.5 * (s.velocity_enu.z + vu) * increment.dt;
            self.ins.step_with_vertical(increment, h, vu)?;
        } else {
            // The altimeter's height and vertical speed (held before the first sample).
            match self.height {
                Some((h, vz)) => self.ins.step_with_vertical(increment, h, vz)?,
                None => self.ins.step(increment)?,
            }
        }
        if let Some(rest) = self.rest.as_mut() {
            let s = self.ins.solution();
            rest.push(
                s.specific_force_body.to_array(),
                s.angular_rate_body.to_array(),
            );
        }
        self.clock.0 += self.clock.1 * increment.dt;
        self.since_predict += increment.dt;
        if self.since_predict >= self.config.filter_period_s * (1.0 - 1e-9) {
            let snap = self.filter_snapshot()?;
            let inputs = F::Inputs::from(&snap);
            self.filter.predict(&inputs, real(self.since_predict))?;
            self.since_predict = 0.0;
            self.predicts += 1;
            if self.rest.is_some_and(|r| r.at_rest()) {
                if let Some(o) = self.filter.update_zero_velocity(&inputs)? {
                    if o.accepted {
                        self.zero_velocity_updates += 1;
                        self.close_loop()?;
                    }
                }
            }
        }
        Ok(())
    }

    /// Moves every estimate into the nominal solution and zeroes the filter's error state.
    fn close_loop(&mut self) -> Result<(), NavError> {
        self.filter.settle_state();
        let c = self.filter.ins_correction();
        let v = |x: Vec3<F::Real>| Vec3::new(x.x.to_f64(), x.y.to_f64(), x.z.to_f64());
        let correction = Correction {
            position_east: c.position_east.to_f64(),
            position_north: c.position_north.to_f64(),
            velocity_east: c.velocity_east.to_f64(),
            velocity_north: c.velocity_north.to_f64(),
            attitude: v(c.attitude),
            gyro_bias: v(c.gyro_bias),
            gyro_scale: v(c.gyro_scale),
            accel_bias: v(c.accel_bias),
            accel_scale: v(c.accel_scale),
        };
        self.ins.apply_correction(&correction)?;
        if F::VERTICAL_CHANNEL {
            let (dh, dvu) = self.filter.vertical_errors();
            let s = self.ins.solution();
            self.ins
                .set_vertical(s.height - dh.to_f64(), s.velocity_enu.z - dvu.to_f64())?;
        }
        let (dclk, dclkd) = self.filter.clock_errors();
        self.clock.0 -= dclk.to_f64();
        self.clock.1 -= dclkd.to_f64();
        if let Some((first, per)) = self.config.landmark_states {
            for slot in 0..N {
                if self.landmarks.entry(slot).is_none() {
                    continue;
                }
                let i = first + slot * per;
                let d = [0, 1, 2].map(|k| self.filter.state(i + k).unwrap_or(F::Real::ZERO));
                self.landmarks.correct_reference(slot, d)?;
            }
        }
        self.filter.reset_state();
        Ok(())
    }

    /// One GNSS epoch (every satellite's state at its transmit time): fault detection and
    /// exclusion over the residuals, then one pseudorange (and rate) update per usable
    /// satellite, each predicted at the estimate the ones before left (the nominal corrected by
    /// the filter's errors), and the loop closed once after the epoch.
    pub fn gnss(&mut self, observations: &[GnssObservation]) -> Result<GnssReport, NavError> {
        if observations.len() > MAX_SATELLITES {
            return Err(NavError::TooMany);
        }
        let mut report = GnssReport::default();
        // Residuals at the epoch's nominal, for fault detection.
        let empty = PseudorangeResidual {
            id: 0,
            line_of_sight: [0.0; 3],
            innovation: 0.0,
            sigma: 1.0,
        };
        let mut residuals = [empty; MAX_SATELLITES];
        let mut which = [0usize; MAX_SATELLITES];
        let (rx, lat, lon) = self.receiver()?;
        for (k, obs) in observations.iter().enumerate() {
            let Ok(p) = predict_measurement(&rx, &obs.satellite, &self.config.prediction) else {
                continue; // below the mask or unusable
            };
            let los = ecef_to_enu(p.line_of_sight_ecef, lat, lon);
            residuals[report.predicted] = PseudorangeResidual {
                id: obs.satellite.prn,
                line_of_sight: los.to_array(),
                innovation: obs.pseudorange_m - p.pseudorange_m,
                sigma: self.config.pseudorange_sigma_m,
            };
            which[report.predicted] = k;
            report.predicted += 1;
        }
        let residuals = &residuals[..report.predicted];
        let fde = if self.config.gnss_fde
            && report.predicted >= self.config.integrity.gnss_min_satellites as usize
        {
            Some(detect_and_exclude(residuals, &self.config.integrity)?)
        } else {
            None
        };
        report.fault_detected = fde.is_some_and(|r| r.fault_detected);
        // One feedback after the epoch: each satellite is predicted at the current estimate
        // (the nominal corrected by what the epoch's updates so far estimated, as the closed
        // loop would correct it), and the filter's inputs stay the epoch's nominal.
        let inputs = F::Inputs::from(&self.filter_snapshot()?);
        let mut accepted_any = false;
        let updated = self.gnss_updates(
            observations,
            &which[..report.predicted],
            fde,
            &inputs,
            &mut report,
            &mut accepted_any,
        );
        // Fed back whatever was accepted, also when an update failed part way (the
        // estimates stay in the filter otherwise, and the nominal uncorrected).
        if accepted_any {
            self.close_loop()?;
        }
        updated?;
        Ok(report)
    }

    /// The epoch's updates, satellite by satellite (see [`Self::gnss`]); `accepted_any` is set
    /// when one was accepted.
    fn gnss_updates(
        &mut self,
        observations: &[GnssObservation],
        which: &[usize],
        fde: Option<crate::integrity::FdeResult>,
        inputs: &F::Inputs,
        report: &mut GnssReport,
        accepted_any: &mut bool,
    ) -> Result<(), NavError> {
        for (j, &k) in which.iter().enumerate() {
            let obs = &observations[k];
            if fde.is_some_and(|r| !r.usable(j)) {
                report.excluded += 1;
                report.excluded_prns |= prn_bit(obs.satellite.prn);
                continue;
            }
            let rx = self.receiver_at_estimate()?;
            let p = predict_measurement(&rx, &obs.satellite, &self.config.prediction)?;
            let r_sat = rx.position_ecef_m + p.line_of_sight_ecef.scale(p.geometric_range_m)
                - self.config.origin_ecef;
            let r_sat = r_sat.to_array().map(real);
            let o = self.filter.update_pseudorange(
                inputs,
                r_sat,
                real(obs.pseudorange_m - p.pseudorange_m),
            )?;
            if o.accepted {
                report.accepted += 1;
                *accepted_any = true;
            } else {
                report.rejected += 1;
                report.rejected_prns |= prn_bit(obs.satellite.prn);
            }
            if let Some(rate) = obs.pseudorange_rate_mps {
                let rx = self.receiver_at_estimate()?;
                let p = predict_measurement(&rx, &obs.satellite, &self.config.prediction)?;
                let v_sat = obs.satellite.velocity_ecef_mps.to_array().map(real);
                let o = self.filter.update_pseudorange_rate(
                    inputs,
                    r_sat,
                    v_sat,
                    real(rate - p.pseudorange_rate_mps),
                )?;
                *accepted_any |= o.accepted;
            }
        }
        Ok(())
    }

    /// The receiver at the current estimate: the nominal corrected by the filter's position,
    /// velocity and clock errors the way [`Self::close_loop`] would correct it, nothing
    /// corrected (the same receiver as the nominal's after the closed loop).
    fn receiver_at_estimate(&self) -> Result<ReceiverEpoch, NavError> {
        let s = self.ins.solution();
        let [de, dn, dve, dvn] = self.filter.horizontal_errors().map(|v| v.to_f64());
        let (dh, dvu) = if F::VERTICAL_CHANNEL {
            let (dh, dvu) = self.filter.vertical_errors();
            (dh.to_f64(), dvu.to_f64())
        } else {
            (0.0, 0.0)
        };
        let (dclk, dclkd) = self.filter.clock_errors();
        let (dlat, dlon) = position_error_angles(s.latitude, s.height, de, dn);
        let position = Geodetic {
            latitude_rad: s.latitude - dlat,
            longitude_rad: s.longitude - dlon,
            height_m: s.height - dh,
        };
        let velocity = Vec3::new(
            s.velocity_enu.x - dve,
            s.velocity_enu.y - dvn,
            s.velocity_enu.z - dvu,
        );
        let clock = (self.clock.0 - dclk.to_f64(), self.clock.1 - dclkd.to_f64());
        receiver_epoch(&position, velocity, clock)
    }

    /// The receiver at the nominal: ECEF position and velocity, clock; and its latitude and
    /// longitude.
    fn receiver(&self) -> Result<(ReceiverEpoch, f64, f64), NavError> {
        let s = self.ins.solution();
        let position = Geodetic {
            latitude_rad: s.latitude,
            longitude_rad: s.longitude,
            height_m: s.height,
        };
        let rx = receiver_epoch(&position, s.velocity_enu, self.clock)?;
        Ok((rx, s.latitude, s.longitude))
    }

    /// One camera frame at the current INS time: each observation is matched to its slot
    /// (new tracks initialised from the map or by map building on the terrain at its
    /// `terrain_height_m`), screened for moving objects, and used for a landmark update.
    pub fn camera<M: LandmarkMap<F::Real>>(
        &mut self,
        observations: &[ImageObservation],
        map: &M,
    ) -> Result<FrameReport, NavError> {
        if observations.len() > MAX_OBSERVATIONS {
            return Err(NavError::TooMany);
        }
        let mut report = FrameReport::default();
        // A recycled slot starts a new track: its screening history belongs to the old one.
        let freed = self.landmarks.expire_stale(&mut self.filter)?;
        for slot in (0..N.min(64)).filter(|i| freed & (1u64 << i) != 0) {
            self.screen.forget(slot);
        }
        self.landmarks.begin_frame();
        let snap = self.filter_snapshot()?;
        let inputs = F::Inputs::from(&snap);
        let mut candidates = [LandmarkCandidate::default(); MAX_OBSERVATIONS];
        let mut sightings = [None; MAX_OBSERVATIONS];
        let mut count = 0;
        // A fixed local frame for the screen's ground positions: east/north from the origin.
        let origin_geo = crate::geodesy::ecef_to_geodetic(self.config.origin_ecef)?;
        let (lat, lon) = (origin_geo.latitude_rad, origin_geo.longitude_rad);
        let site_ecef = self.config.origin_ecef;
        let m = &self.config.camera_to_body;
        let mount: Mat3<F::Real> =
            Mat3::from_rows([0, 1, 2].map(|i| m.row(i).to_array().map(real)));
        let lever = Vec3::from_array(self.config.camera_lever_m.map(real));
        for obs in observations {
            let z = obs.z.map(real);
            let Ok(s) = self.landmarks.observe(
                &mut self.filter,
                &inputs,
                &snap,
                obs.track_id,
                z,
                map,
                TerrainSample {
                    height: real(obs.terrain_height_m),
                    slope: obs.terrain_slope.map(real),
                },
            ) else {
                report.skipped += 1;
                continue;
            };
            report.initialised += usize::from(s.initialised);
            if s.initialised {
                // A new landmark in this slot (its previous track may have ended without
                // expiring, e.g. banned or dropped): judge it on its own history only.
                self.screen.forget(s.slot);
            }
            // The screen judges where this sighting puts the landmark on the ground now (a
            // static landmark stays put, a moving one drifts), not the slot's fixed reference.
            let ground = if self.landmarks.triangulates() {
                // A triangulated landmark is judged on the level plane through its reference.
                self.landmarks
                    .reference_height(s.slot, &snap)
                    .ok_or(LandmarkError::UnknownTrack)
                    .and_then(|h| ray_level_plane_intersection(&snap, &mount, lever, z, h))
            } else {
                ray_terrain_intersection(&snap, &mount, z, real(obs.terrain_height_m))
            };
            let Ok(g) = ground else {
                report.skipped += 1;
                continue;
            };
            let g =
                Vec3::new(g[0].to_f64(), g[1].to_f64(), g[2].to_f64()) + self.config.origin_ecef;
            let g = ecef_to_enu(g - site_ecef, lat, lon);
            candidates[count] = LandmarkCandidate {
                slot: s.slot,
                ground_position: [g.x, g.y],
                ..LandmarkCandidate::default()
            };
            sightings[count] = Some((obs.track_id, s.slot, z));
            count += 1;
        }
        if self.config.screen_landmarks && count > 0 {
            let t = self.ins.solution().time;
            self.screen
                .screen(t, &mut candidates[..count], &self.config.integrity)?;
        }
        for (c, s) in candidates[..count].iter().zip(&sightings[..count]) {
            let Some((track, slot, z)) = *s else { continue };
            if self.config.screen_landmarks && c.rejected {
                self.landmarks.ban_track(&mut self.filter, track)?;
                self.screen.forget(c.slot);
                report.banned += 1;
                continue;
            }
            if self.config.screen_landmarks && !c.use_measurement {
                continue;
            }
            let Some(entry) = self.landmarks.entry(slot) else {
                continue;
            };
            if entry.first_frame == self.landmarks.frame()
                && entry.source == crate::landmarks::ReferenceSource::Built
            {
                continue; // that sighting defined the reference
            }
            let snap = self.filter_snapshot()?;
            let inputs = F::Inputs::from(&snap);
            let o = match self
                .filter
                .update_landmark(slot, &inputs, entry.reference, z)
            {
                Ok(o) => o,
                // The slot's covariance no longer gives a positive definite innovation
                // covariance (in f32, a landmark seen along a degenerate geometry can get
                // there): the filter is untouched, so drop the landmark and its track and
                // navigate on rather than fail the frame.
                Err(FilterError::NotPositive | FilterError::Diverged) => {
                    self.landmarks.ban_track(&mut self.filter, track)?;
                    self.screen.forget(slot);
                    report.unusable += 1;
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            self.screen.record_nis(slot, o.nis.to_f64())?;
            if o.accepted {
                report.accepted += 1;
                self.close_loop()?;
            } else {
                report.rejected += 1;
            }
        }
        Ok(report)
    }
}
