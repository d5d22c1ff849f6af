//! The GNSS-only solution loop around a generated filter without INS (models/static-gnss.ron,
//! models/gnss-pv.ron): per epoch, propagate the filter and the nominal solution, predict every
//! satellite in f64 ([`nav_runtime::gnss`]), screen the epoch with fault detection and
//! exclusion ([`nav_runtime::integrity::raim`]), then update the filter satellite by satellite
//! with closed-loop feedback after every accepted update (each innovation is formed at the
//! corrected nominal, so the generated innovation-form updates always start from a zero error
//! state; `nav_runtime::navigator`, with an INS, instead predicts each satellite at the
//! current estimate and feeds back once per epoch).
//!
//! The filter is generic: any generated filter with the GNSS clock block and position error
//! states named `dE`, `dN`, `dU` (and, for a moving receiver, velocity errors `dVE`, `dVN`,
//! `dVU`), f64 or f32. Positions handed to the filter are relative to a local origin near the
//! receiver, so an f32 filter keeps its precision.

use crate::measurement::{GnssEpoch, SatelliteId};
use crate::spp::{single_point_fix, SppError};
use crate::time::GpsTime;
use nav_runtime::filter::{FilterError, GnssFilter, NavSnapshot};
use nav_runtime::geodesy::{ecef_to_geodetic, enu_to_ecef, Geodetic};
use nav_runtime::gnss::{
    predict_measurement, GnssError, PredictedMeasurement, PredictionConfig, ReceiverEpoch,
    SatelliteState,
};
use nav_runtime::integrity::{
    detect_and_exclude, filter_horizontal_protection_level, state_index, IntegrityConfig,
    PseudorangeResidual,
};
use nav_runtime::math::{Real, Vec3};

/// Settings of the loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolverConfig {
    /// Mask and atmosphere models applied to every prediction (logs that supply their own
    /// delays turn the models off and subtract the delays in the importer).
    pub prediction: PredictionConfig,
    /// Integrity thresholds (the generated filter's `INTEGRITY`).
    pub integrity: IntegrityConfig,
    /// Pseudorange sigma of the residual test, m (the model's `sigma_pr`).
    pub pseudorange_sigma_m: f64,
    /// Run fault detection and exclusion on every epoch.
    pub fde: bool,
    /// Largest time step the filter's `predict` accepts (its `MAX_DT`), s.
    pub max_dt_s: f64,
    /// An epoch whose median innovation exceeds this (m) is a receiver clock jump (receivers
    /// steer their clock in millisecond steps, 300 km): the nominal clock takes the jump,
    /// reported, before any update.
    pub clock_jump_m: f64,
}

/// Why an epoch was refused; the solver is unchanged.
#[derive(Clone, Debug, PartialEq)]
pub enum SolverError {
    /// The epoch is not after the previous one.
    OutOfOrder {
        /// The previous epoch's time.
        previous: GpsTime,
        /// This epoch's time.
        this: GpsTime,
    },
    /// The filter refused the propagation.
    Filter(FilterError),
    /// The first epochs give no single-point fix to start from.
    NoInitialFix(SppError),
    /// The generated filter lacks the states this loop needs.
    MissingState(&'static str),
    /// The nominal solution became unusable (non-finite or not near the Earth).
    Geodesy(String),
}

impl std::fmt::Display for SolverError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::OutOfOrder { previous, this } => write!(
                f,
                "epoch at GPS time {:.3} s is not after the previous one ({:.3} s): records out of time order",
                this.0, previous.0
            ),
            Self::Filter(e) => write!(f, "filter: {e}"),
            Self::NoInitialFix(e) => write!(f, "no single-point fix from the first epochs to start from: {e}"),
            Self::MissingState(s) => write!(f, "the filter has no state `{s}`: use a model with blocks/receiver-static.ron or receiver-pv.ron"),
            Self::Geodesy(m) => write!(f, "nominal solution: {m}"),
        }
    }
}

impl std::error::Error for SolverError {}

/// What one epoch gave.
#[derive(Clone, Debug, PartialEq)]
pub struct EpochSolution {
    /// Receiver time tag.
    pub time: GpsTime,
    /// Antenna position after the epoch's updates, ECEF m.
    pub position_ecef: Vec3<f64>,
    /// The same, geodetic.
    pub geodetic: Geodetic,
    /// Velocity, ENU m/s (zero for the static model).
    pub velocity_enu: Vec3<f64>,
    /// Receiver clock offset times c, m, and drift, m/s.
    pub clock: (f64, f64),
    /// One-sigma position uncertainty, ENU m, from the filter covariance.
    pub sigma_enu: [f64; 3],
    /// Horizontal protection level, m.
    pub hpl_m: Option<f64>,
    /// Satellites predicted above the mask.
    pub predicted: usize,
    /// Below the elevation mask.
    pub masked: usize,
    /// Predictions that failed for another reason (with the reason).
    pub failed: Vec<(SatelliteId, String)>,
    /// Pseudoranges the filter accepted.
    pub used: usize,
    /// Excluded by fault detection.
    pub excluded: Vec<SatelliteId>,
    /// Rejected by the filter's own gate.
    pub gate_rejected: Vec<SatelliteId>,
    /// Pseudorange rates accepted.
    pub rates_used: usize,
    /// The residual test flagged the epoch.
    pub fault_detected: bool,
    /// The flagged fault could not be isolated: no pseudorange of the epoch was used.
    pub fault_unresolved: bool,
    /// The receiver clock jumped by this much (m) before the epoch.
    pub clock_jump_m: Option<f64>,
    /// The filter's position disagreed with the epoch's single-point fix over the satellites
    /// fault detection kept by more than the protection factor times both uncertainties: the
    /// filter, not the satellites, had gone wrong (it followed a fault its geometry hid, or a
    /// manoeuvre beyond its model), so it was restarted from that fix.
    pub reinitialised: bool,
}

struct StateIndex {
    position: [usize; 3],
    velocity: Option<[usize; 3]>,
}

/// The loop: a generated filter `F` and the nominal solution it corrects.
pub struct GnssSolver<F: GnssFilter> {
    filter: F,
    config: SolverConfig,
    index: StateIndex,
    origin: Vec3<f64>,
    position: Vec3<f64>,
    velocity_enu: Vec3<f64>,
    clock: (f64, f64),
    /// Time the nominal solution refers to.
    time: GpsTime,
    /// Whether an epoch at `time` was processed already (the next must be later).
    processed: bool,
    protection_factor: f64,
}

/// One satellite's prediction at the nominal solution.
struct Predicted {
    id: SatelliteId,
    index: usize,
    prediction: PredictedMeasurement,
    innovation: f64,
}

impl<F> GnssSolver<F>
where
    F: GnssFilter + Clone + Default,
    F::Inputs: for<'a> From<&'a NavSnapshot<F::Real>>,
{
    /// Start from single-point fixes of the first two epochs that have one: position and
    /// clock of the first, clock drift from the two clocks (a receiver clock drifts by up to
    /// hundreds of m/s, far outside a cold-start filter's linear range). `filter` is the
    /// generated filter in its initial state; the first fix's position is the local origin.
    pub fn start(
        filter: F,
        config: SolverConfig,
        epochs: &[GnssEpoch],
    ) -> Result<Self, SolverError> {
        let names = F::STATE_NAMES;
        let find = |n: &'static str| state_index(names, n).ok_or(SolverError::MissingState(n));
        let position = [find("dE")?, find("dN")?, find("dU")?];
        let velocity = match (
            state_index(names, "dVE"),
            state_index(names, "dVN"),
            state_index(names, "dVU"),
        ) {
            (Some(e), Some(n), Some(u)) => Some([e, n, u]),
            _ => None,
        };
        let mut last_error = SppError::TooFewSatellites(0);
        let mut fixes = Vec::new();
        for e in epochs {
            match single_point_fix(e, Vec3::zero(), &config.prediction) {
                Ok(f) => fixes.push((e.time, f)),
                Err(err) => last_error = err,
            }
            if fixes.len() == 2 {
                break;
            }
        }
        let Some(&(t0, first)) = fixes.first() else {
            return Err(SolverError::NoInitialFix(last_error));
        };
        let drift = fixes
            .get(1)
            .map(|(t1, second)| (second.clock_bias_m - first.clock_bias_m) / (t1.0 - t0.0))
            .unwrap_or(0.0);
        Ok(Self {
            filter,
            config,
            index: StateIndex { position, velocity },
            origin: first.position_ecef,
            position: first.position_ecef,
            velocity_enu: Vec3::zero(),
            clock: (first.clock_bias_m, drift),
            time: t0,
            processed: false,
            protection_factor: config.integrity.protection_factor().unwrap_or(5.33),
        })
    }

    /// The filter (for its covariance and state).
    pub fn filter(&self) -> &F {
        &self.filter
    }

    /// The satellite's measurement predicted at the current nominal (position, velocity,
    /// clock), with the nominal's geodetic position; `None` when the receiver state or the
    /// satellite is unusable (below the mask, ...).
    fn predict_now(
        &self,
        satellite: &SatelliteState,
    ) -> Result<Option<(Geodetic, PredictedMeasurement)>, SolverError> {
        let g = self.geodetic()?;
        let Ok(rx) = ReceiverEpoch::new(
            self.position,
            self.velocity_ecef(&g),
            self.clock.0,
            self.clock.1,
        ) else {
            return Ok(None);
        };
        Ok(predict_measurement(&rx, satellite, &self.config.prediction)
            .ok()
            .map(|now| (g, now)))
    }

    fn geodetic(&self) -> Result<Geodetic, SolverError> {
        ecef_to_geodetic(self.position).map_err(|e| SolverError::Geodesy(format!("{e:?}")))
    }

    fn snapshot(&self, g: &Geodetic) -> NavSnapshot<F::Real> {
        let c = F::Real::from_f64;
        let v = |a: Vec3<f64>| [c(a.x), c(a.y), c(a.z)];
        let mut identity = [[c(0.0); 3]; 3];
        for (i, row) in identity.iter_mut().enumerate() {
            row[i] = c(1.0);
        }
        NavSnapshot {
            lat: c(g.latitude_rad),
            lon: c(g.longitude_rad),
            h: c(g.height_m),
            v_n: v(self.velocity_enu),
            c_bn: identity,
            f_b: [c(0.0); 3],
            w_b: [c(0.0); 3],
            r_e: v(self.position - self.origin),
            clk: c(self.clock.0),
            clkd: c(self.clock.1),
        }
    }

    /// Move the filter's estimate into the nominal solution and zero it.
    fn feed_back(&mut self, g: &Geodetic) {
        let x = |i: usize| self.filter.state(i).map(Real::to_f64).unwrap_or(0.0);
        let [e, n, u] = self.index.position;
        let d_enu = Vec3::new(x(e), x(n), x(u));
        // Errors are computed - true: true = nominal - error.
        self.position -= enu_to_ecef(d_enu, g.latitude_rad, g.longitude_rad);
        if let Some([e, n, u]) = self.index.velocity {
            self.velocity_enu -= Vec3::new(x(e), x(n), x(u));
        }
        let (d_clk, d_clkd) = self.filter.clock_errors();
        self.clock.0 -= d_clk.to_f64();
        self.clock.1 -= d_clkd.to_f64();
        self.filter.reset_state();
    }

    fn predict_all(
        &self,
        epoch: &GnssEpoch,
        g: &Geodetic,
    ) -> (Vec<Predicted>, usize, Vec<(SatelliteId, String)>) {
        let mut out = Vec::with_capacity(epoch.satellites.len());
        let (mut masked, mut failed) = (0, Vec::new());
        let rx = match ReceiverEpoch::new(
            self.position,
            self.velocity_ecef(g),
            self.clock.0,
            self.clock.1,
        ) {
            Ok(rx) => rx,
            Err(e) => {
                return (
                    out,
                    0,
                    vec![(
                        SatelliteId {
                            system: '-',
                            number: 0,
                        },
                        e.to_string(),
                    )],
                )
            }
        };
        for (index, m) in epoch.satellites.iter().enumerate() {
            match predict_measurement(&rx, &m.satellite, &self.config.prediction) {
                Ok(prediction) => out.push(Predicted {
                    id: m.id,
                    index,
                    prediction,
                    innovation: m.pseudorange_m - prediction.pseudorange_m,
                }),
                Err(GnssError::BelowElevationMask { .. }) => masked += 1,
                Err(e) => failed.push((m.id, e.to_string())),
            }
        }
        (out, masked, failed)
    }

    fn velocity_ecef(&self, g: &Geodetic) -> Vec3<f64> {
        enu_to_ecef(self.velocity_enu, g.latitude_rad, g.longitude_rad)
    }

    /// Propagate filter and nominal solution to `time` in steps the filter accepts.
    fn propagate(&mut self, time: GpsTime) -> Result<(), SolverError> {
        let dt = time.0 - self.time.0;
        if dt < 0.0 || (dt == 0.0 && self.processed) || !dt.is_finite() {
            return Err(SolverError::OutOfOrder {
                previous: self.time,
                this: time,
            });
        }
        if dt == 0.0 {
            return Ok(());
        }
        let steps = (dt / self.config.max_dt_s).ceil().max(1.0);
        let step = dt / steps;
        for _ in 0..steps as u64 {
            let g = self.geodetic()?;
            let inputs = F::Inputs::from(&self.snapshot(&g));
            self.filter
                .predict(&inputs, F::Real::from_f64(step))
                .map_err(SolverError::Filter)?;
            self.position += self.velocity_ecef(&g).scale(step);
            self.clock.0 += self.clock.1 * step;
        }
        self.time = time;
        Ok(())
    }

    /// Process one epoch. On error the solver is unchanged (the epoch is not used).
    pub fn process(&mut self, epoch: &GnssEpoch) -> Result<EpochSolution, SolverError> {
        let saved = (
            self.filter.clone(),
            self.position,
            self.velocity_enu,
            self.clock,
            self.time,
            self.processed,
        );
        match self.process_inner(epoch) {
            Ok(s) => Ok(s),
            Err(e) => {
                (
                    self.filter,
                    self.position,
                    self.velocity_enu,
                    self.clock,
                    self.time,
                    self.processed,
                ) = saved;
                Err(e)
            }
        }
    }

    fn process_inner(&mut self, epoch: &GnssEpoch) -> Result<EpochSolution, SolverError> {
        self.propagate(epoch.time)?;
        self.processed = true;
        let g = self.geodetic()?;
        let (mut predicted, masked, failed) = self.predict_all(epoch, &g);

        // A clock jump moves every innovation by the same amount: take it into the nominal.
        let mut clock_jump_m = None;
        if !predicted.is_empty() {
            let mut innovations: Vec<f64> = predicted.iter().map(|p| p.innovation).collect();
            innovations.sort_by(f64::total_cmp);
            let median = innovations[innovations.len() / 2];
            if median.abs() > self.config.clock_jump_m {
                self.clock.0 += median;
                for p in &mut predicted {
                    p.innovation -= median;
                }
                clock_jump_m = Some(median);
            }
        }

        // Fault detection and exclusion on the epoch's innovations at the nominal.
        let mut fault_detected = false;
        let mut fault_unresolved = false;
        let mut excluded = Vec::new();
        let mut usable = vec![true; predicted.len()];
        if self.config.fde && predicted.len() > 4 {
            let residuals: Vec<PseudorangeResidual> = predicted
                .iter()
                .map(|p| PseudorangeResidual {
                    id: p.index as u8,
                    line_of_sight: p.prediction.line_of_sight_ecef.to_array(),
                    innovation: p.innovation,
                    sigma: self.config.pseudorange_sigma_m,
                })
                .collect();
            if let Ok(fde) = detect_and_exclude(&residuals, &self.config.integrity) {
                fault_detected = fde.fault_detected;
                fault_unresolved = fde.fault_detected && !fde.consistent;
                for (k, p) in predicted.iter().enumerate() {
                    if !fde.usable(k) {
                        usable[k] = false;
                        excluded.push(p.id);
                    }
                }
            }
        }

        let mut used = 0;
        let mut rates_used = 0;
        let mut gate_rejected = Vec::new();
        if !fault_unresolved {
            for (k, p) in predicted.iter().enumerate() {
                if !usable[k] {
                    continue;
                }
                let m = &epoch.satellites[p.index];
                // Re-predict at the nominal corrected by the previous updates.
                let Some((g, now)) = self.predict_now(&m.satellite)? else {
                    continue;
                };
                let c = F::Real::from_f64;
                let sat_rot = self.position + now.line_of_sight_ecef.scale(now.geometric_range_m);
                let rel = sat_rot - self.origin;
                let r_sat = [c(rel.x), c(rel.y), c(rel.z)];
                let inputs = F::Inputs::from(&self.snapshot(&g));
                let innovation = m.pseudorange_m - now.pseudorange_m;
                match self
                    .filter
                    .update_pseudorange(&inputs, r_sat, c(innovation))
                {
                    Ok(o) if o.accepted => {
                        used += 1;
                        self.feed_back(&g);
                    }
                    Ok(_) => gate_rejected.push(p.id),
                    Err(_) => gate_rejected.push(p.id),
                }
                if let Some(rate) = m.pseudorange_rate_mps {
                    let Some((g, now)) = self.predict_now(&m.satellite)? else {
                        continue;
                    };
                    let v = m.satellite.velocity_ecef_mps;
                    let inputs = F::Inputs::from(&self.snapshot(&g));
                    let innovation = rate - now.pseudorange_rate_mps;
                    if let Ok(o) = self.filter.update_pseudorange_rate(
                        &inputs,
                        r_sat,
                        [c(v.x), c(v.y), c(v.z)],
                        c(innovation),
                    ) {
                        if o.accepted {
                            rates_used += 1;
                            self.feed_back(&g);
                        }
                    }
                }
            }
        }

        // Restart when the filter disagrees with the epoch's own single-point fix (over the
        // satellites fault detection kept) beyond both uncertainties times the protection
        // factor: it followed a fault its geometry hid, or a manoeuvre beyond its model, and
        // its gate now refuses the clean satellites.
        let mut reinitialised = false;
        if !fault_unresolved && predicted.len() >= 5 {
            let kept = GnssEpoch {
                time: epoch.time,
                satellites: predicted
                    .iter()
                    .zip(&usable)
                    .filter(|(_, u)| **u)
                    .map(|(p, _)| epoch.satellites[p.index])
                    .collect(),
            };
            if let Ok(fix) = single_point_fix(&kept, self.position, &self.config.prediction) {
                let [e, n, u] = self.index.position;
                let var = |i: usize| {
                    self.filter
                        .covariance(i, i)
                        .map(|v| v.to_f64())
                        .unwrap_or(0.0)
                };
                let filter_var = var(e) + var(n) + var(u);
                let fix_var = (self.config.pseudorange_sigma_m * fix.pdop).powi(2);
                let distance = (fix.position_ecef - self.position).norm();
                if distance > self.protection_factor * (filter_var + fix_var).sqrt() {
                    self.filter = F::default();
                    self.position = fix.position_ecef;
                    self.velocity_enu = Vec3::zero();
                    self.clock.0 = fix.clock_bias_m;
                    reinitialised = true;
                }
            }
        }

        let g = self.geodetic()?;
        let sigma = |i: usize| {
            self.filter
                .covariance(i, i)
                .map(|v| v.to_f64().max(0.0).sqrt())
                .unwrap_or(f64::NAN)
        };
        let [e, n, u] = self.index.position;
        Ok(EpochSolution {
            time: epoch.time,
            position_ecef: self.position,
            geodetic: g,
            velocity_enu: self.velocity_enu,
            clock: self.clock,
            sigma_enu: [sigma(e), sigma(n), sigma(u)],
            hpl_m: filter_horizontal_protection_level(&self.filter, e, n, self.protection_factor)
                .ok(),
            predicted: predicted.len(),
            masked,
            failed,
            used,
            excluded,
            gate_rejected,
            rates_used,
            fault_detected,
            fault_unresolved,
            clock_jump_m,
            reinitialised,
        })
    }
}
