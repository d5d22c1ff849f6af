//! Running a log's GNSS epochs through one of the generated filters built into this crate,
//! f64 or f32, with timing, and comparing two runs (the firmware's f32 arithmetic against the
//! f64 reference).

use crate::filters::{pv_f32, pv_f64, static_f32, static_f64};
use crate::measurement::GnssEpoch;
use crate::solver::{EpochSolution, GnssSolver, SolverConfig, SolverError};
use crate::time::GpsTime;
use nav_runtime::filter::{GnssFilter, NavSnapshot};
use nav_runtime::gnss::PredictionConfig;
use nav_runtime::integrity::IntegrityConfig;
use std::path::PathBuf;
use std::time::Instant;

/// The receiver models whose filters `build.rs` generates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReceiverModel {
    /// models/static-gnss.ron.
    Static,
    /// models/gnss-pv.ron.
    Moving,
}

impl ReceiverModel {
    /// The shipped model file, relative to the repository root.
    pub fn file(self) -> &'static str {
        match self {
            Self::Static => "models/static-gnss.ron",
            Self::Moving => "models/gnss-pv.ron",
        }
    }

    /// The model's name in its file.
    pub fn name(self) -> &'static str {
        match self {
            Self::Static => "static-gnss",
            Self::Moving => "gnss-pv",
        }
    }

    /// The built-in filter for a loaded model: found by name, and refused unless its states
    /// and every parameter value equal those of the shipped file the filter was generated
    /// from (a changed copy would otherwise run the old filter silently).
    pub fn of_model(model: &nav_model::Model) -> Result<Self, String> {
        let Some(m) = [Self::Static, Self::Moving]
            .into_iter()
            .find(|m| m.name() == model.name)
        else {
            return Err(format!(
                "model `{}` has no filter built into the replay; the built-in ones are `static-gnss` \
                 ({}) and `gnss-pv` ({}); add another model to nav-replay/build.rs to replay it",
                model.name,
                Self::Static.file(),
                Self::Moving.file()
            ));
        };
        same_as_shipped(model, m.file())?;
        Ok(m)
    }
}

/// Refuse a loaded model whose states or parameter values differ from those of the shipped
/// file `file` (repository-relative) a built-in filter was generated from: a changed copy
/// would otherwise run the old filter silently.
pub fn same_as_shipped(model: &nav_model::Model, file: &str) -> Result<(), String> {
    {
        let shipped_path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(file);
        let shipped = nav_model::load_model(&shipped_path)
            .map_err(|d| format!("{}: {}", shipped_path.display(), d.render(false)))?;
        let names =
            |x: &nav_model::Model| x.states.iter().map(|s| s.name.clone()).collect::<Vec<_>>();
        if names(model) != names(&shipped) {
            return Err(format!(
                "model `{}` has states {:?}, the built-in filter {:?}: rebuild nav-replay with the changed model",
                model.name,
                names(model),
                names(&shipped)
            ));
        }
        for p in &shipped.parameters {
            if model.parameter(&p.name) != Some(p.value) {
                return Err(format!(
                    "model `{}` sets `{}` to {:?}, the built-in filter was generated with {} (from {}): \
                     rebuild nav-replay with the changed model",
                    model.name,
                    p.name,
                    model.parameter(&p.name),
                    p.value,
                    file
                ));
            }
        }
        Ok(())
    }
}

/// Which generated code runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// `host-compact`: f64, the reference.
    F64,
    /// `cortex-m4f` (any f32 target: the generated arithmetic is the same): f32 on the host.
    F32,
}

/// Settings a run needs beyond the filter's own constants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSettings {
    /// Mask and atmosphere models.
    pub prediction: PredictionConfig,
    /// Pseudorange sigma of the residual test, m (the model's `sigma_pr`).
    pub pseudorange_sigma_m: f64,
    /// Fault detection and exclusion on.
    pub fde: bool,
}

/// The result of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunOutput {
    /// One solution per processed epoch.
    pub solutions: Vec<EpochSolution>,
    /// Epochs the solver refused (out of order, ...) with the reason; the run went on.
    pub refused: Vec<(GpsTime, String)>,
    /// Wall-clock time of the loop (start + every epoch), s.
    pub elapsed_s: f64,
}

/// Run `epochs` through `filter`.
pub fn run_filter<F>(
    filter: F,
    config: SolverConfig,
    epochs: &[GnssEpoch],
) -> Result<RunOutput, SolverError>
where
    F: GnssFilter + Clone + Default,
    F::Inputs: for<'a> From<&'a NavSnapshot<F::Real>>,
{
    let clock = Instant::now();
    let mut solver = GnssSolver::start(filter, config, epochs)?;
    let mut solutions = Vec::with_capacity(epochs.len());
    let mut refused = Vec::new();
    for e in epochs {
        match solver.process(e) {
            Ok(s) => solutions.push(s),
            Err(err) => refused.push((e.time, err.to_string())),
        }
    }
    Ok(RunOutput {
        solutions,
        refused,
        elapsed_s: clock.elapsed().as_secs_f64(),
    })
}

fn config(settings: &RunSettings, integrity: IntegrityConfig, max_dt_s: f64) -> SolverConfig {
    SolverConfig {
        prediction: settings.prediction,
        integrity,
        pseudorange_sigma_m: settings.pseudorange_sigma_m,
        fde: settings.fde,
        max_dt_s,
        clock_jump_m: 1000.0,
    }
}

/// Run `epochs` through the generated filter of `model` in `precision`.
pub fn run(
    model: ReceiverModel,
    precision: Precision,
    settings: &RunSettings,
    epochs: &[GnssEpoch],
) -> Result<RunOutput, SolverError> {
    match (model, precision) {
        (ReceiverModel::Static, Precision::F64) => run_filter(
            static_f64::Filter::new(),
            config(settings, static_f64::INTEGRITY, static_f64::MAX_DT),
            epochs,
        ),
        (ReceiverModel::Static, Precision::F32) => run_filter(
            static_f32::Filter::new(),
            config(
                settings,
                static_f32::INTEGRITY,
                f64::from(static_f32::MAX_DT),
            ),
            epochs,
        ),
        (ReceiverModel::Moving, Precision::F64) => run_filter(
            pv_f64::Filter::new(),
            config(settings, pv_f64::INTEGRITY, pv_f64::MAX_DT),
            epochs,
        ),
        (ReceiverModel::Moving, Precision::F32) => run_filter(
            pv_f32::Filter::new(),
            config(settings, pv_f32::INTEGRITY, f64::from(pv_f32::MAX_DT)),
            epochs,
        ),
    }
}

/// How far one run departs from another, epoch by epoch (matched by time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Departure {
    /// Epochs compared.
    pub epochs: usize,
    /// Largest position difference, m.
    pub max_position_m: f64,
    /// RMS position difference, m.
    pub rms_position_m: f64,
    /// Largest difference of the horizontal sigma (east), relative.
    pub max_sigma_relative: f64,
    /// Epochs where the two runs used a different number of pseudoranges or excluded
    /// different satellites.
    pub decisions_differ: usize,
}

/// Compare `other` with the `reference` run.
pub fn departure(reference: &[EpochSolution], other: &[EpochSolution]) -> Departure {
    let (mut n, mut max, mut sum2, mut sig, mut differ) = (0, 0.0f64, 0.0, 0.0f64, 0);
    for r in reference {
        let Some(o) = other.iter().find(|o| o.time == r.time) else {
            continue;
        };
        let d = (r.position_ecef - o.position_ecef).norm();
        max = max.max(d);
        sum2 += d * d;
        sig = sig.max(((o.sigma_enu[0] - r.sigma_enu[0]) / r.sigma_enu[0]).abs());
        if r.used != o.used || r.excluded != o.excluded {
            differ += 1;
        }
        n += 1;
    }
    Departure {
        epochs: n,
        max_position_m: max,
        rms_position_m: if n > 0 { (sum2 / n as f64).sqrt() } else { 0.0 },
        max_sigma_relative: sig,
        decisions_differ: differ,
    }
}
