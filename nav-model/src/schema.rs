//! The RON schema: what a model file, a block file and a target file may say, as serde types.
//!
//! These types are the file format and nothing more; [`crate::resolve`] turns them into a
//! checked [`crate::Model`]. Every string is a [`Text`] so that errors can point into the file.
//! Files are read with RON's `implicit_some` extension on, so optional fields are written as
//! plain values (`tau: "3600"`, not `tau: Some("3600")`). The user reference is
//! `docs/model-format.md`.

use serde::{Deserialize, Serialize};

use crate::source::Text;

/// A block file (`models/blocks/*.ron`): a reusable piece of a model, typically one sensor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Block {
    /// Short name, unique in a model; appears in the state table.
    pub name: Text,
    /// What the block models and its sign conventions.
    #[serde(default)]
    pub doc: Option<Text>,
    /// Other block files this one builds on, relative to this file.
    #[serde(default)]
    pub includes: Vec<Include>,
    /// When set, the block may be included with `repeat: n`; its states, noises, definitions,
    /// truths and measurements are then replicated per slot with the suffix `_1` .. `_n`.
    #[serde(default)]
    pub slot: Option<Text>,
    /// Named constants with units and default values.
    #[serde(default)]
    pub parameters: Vec<Parameter>,
    /// Signals the runtime supplies every step (INS solution, specific force, ...).
    #[serde(default)]
    pub inputs: Vec<Input>,
    /// Named sub-expressions, each `"name = expression"`.
    #[serde(default)]
    pub definitions: Vec<Text>,
    /// The mapping true = nominal (+) error, declared once per corrected quantity.
    #[serde(default)]
    pub truth: Vec<Truth>,
    /// Error states, in the order they take in the state vector.
    #[serde(default)]
    pub states: Vec<State>,
    /// Named white-noise inputs that dynamics expressions may use (`C * w_a`).
    #[serde(default)]
    pub noises: Vec<Noise>,
    /// Measurement models, each the physical function of the true state.
    #[serde(default)]
    pub measurements: Vec<Measurement>,
    /// For a slot block: how a slot is initialised from the INS at first sight
    /// (map-building mode).
    #[serde(default)]
    pub init: Option<SlotInit>,
}

/// Map-building initialisation of a slot: the slot's states are the error of a reference
/// computed from the nominal solution, `error = position(nominal) - position(true)`, so the
/// initial covariance follows from the Jacobian of `position` with respect to the error states
/// (and to the noisy inputs listed in `noise`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlotInit {
    /// Inputs of the initialisation (the image point, the terrain height, ...).
    #[serde(default)]
    pub inputs: Vec<Input>,
    /// Local sub-expressions, each `"name = expression"`.
    #[serde(default)]
    pub definitions: Vec<Text>,
    /// The referenced position as a function of TRUE quantities and the inputs (3-vector).
    pub position: Text,
    /// Inputs that carry measurement noise, with their standard deviations.
    #[serde(default)]
    pub noise: Vec<InitNoise>,
}

/// A noisy input of a slot initialisation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitNoise {
    /// Name of a scalar input of the initialisation.
    pub input: Text,
    /// Its standard deviation (expression of parameters).
    pub sigma: Text,
}

/// A model file (`models/*.ron`): a class profile composing blocks and setting their parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Model", deny_unknown_fields)]
pub struct ModelFile {
    /// Model name.
    pub name: Text,
    /// What UAV class and sensors this profile describes.
    #[serde(default)]
    pub doc: Option<Text>,
    /// Block files, in state-vector order, relative to this file.
    pub includes: Vec<Include>,
    /// Parameter values of this class, overriding the blocks' defaults.
    #[serde(default)]
    pub set: Vec<Setting>,
    /// Filter-wide settings.
    #[serde(default)]
    pub filter: FilterSettings,
    /// Integrity-monitoring thresholds.
    #[serde(default)]
    pub integrity: IntegritySettings,
}

/// One included block file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Include {
    /// Path relative to the including file.
    pub file: Text,
    /// Number of slots for a block that declares `slot` (1 ..= [`crate::MAX_REPEAT`]).
    #[serde(default)]
    pub repeat: Option<u32>,
}

/// A named constant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Parameter {
    /// Name used in expressions.
    pub name: Text,
    /// Default value in `unit` (a class profile may override it with `set`); required unless
    /// every model sets it.
    #[serde(default)]
    pub value: Option<f64>,
    /// Unit of `value`; converted to SI on load (see [`crate::units`]).
    #[serde(default)]
    pub unit: Option<Text>,
    /// What it is.
    #[serde(default)]
    pub doc: Option<Text>,
    /// Where the figure comes from.
    #[serde(default)]
    pub source: Option<Text>,
}

/// A class profile's value for a parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Set", deny_unknown_fields)]
pub struct Setting {
    /// The parameter's name.
    pub name: Text,
    /// Its value in `unit`.
    pub value: f64,
    /// Unit of `value` (SI when absent).
    #[serde(default)]
    pub unit: Option<Text>,
    /// Where the figure comes from (datasheet, paper).
    #[serde(default)]
    pub source: Option<Text>,
}

/// Shape of an input, noise or expression value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ShapeName {
    /// A scalar.
    Scalar,
    /// A 3-vector.
    Vector,
    /// A 3x3 matrix.
    Matrix,
}

/// A signal the runtime supplies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Input {
    /// Name used in expressions.
    pub name: Text,
    /// Scalar, 3-vector or 3x3 matrix.
    #[serde(default = "scalar")]
    pub shape: ShapeName,
    /// SI unit (documentation).
    #[serde(default)]
    pub unit: Option<Text>,
    /// What it is and in which frame.
    #[serde(default)]
    pub doc: Option<Text>,
}

fn scalar() -> ShapeName {
    ShapeName::Scalar
}

/// true = nominal (+) error for one nominal quantity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Truth {
    /// Name of the true quantity (used by measurement functions).
    pub name: Text,
    /// The nominal input it corrects (the runtime's value).
    pub nominal: Text,
    /// The true value in terms of the nominal and the error states; equals the nominal when
    /// every error is zero.
    pub expr: Text,
    /// Sign convention in words.
    #[serde(default)]
    pub doc: Option<Text>,
}

/// A group of error states: a scalar, or a 3-vector with named components.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct State {
    /// Name of the group (a scalar state's own name).
    pub name: Text,
    /// For a 3-vector group, the names of its three components.
    #[serde(default)]
    pub components: Vec<Text>,
    /// SI unit.
    pub unit: Text,
    /// Initial standard deviation (expression of parameters; scalar, or a 3-vector for a group).
    pub sigma: Text,
    /// Time derivative of the error (expression; same shape as the group). Default `0`.
    #[serde(default)]
    pub dynamics: Option<Text>,
    /// Driving noise of this group.
    #[serde(default)]
    pub noise: NoiseModel,
    /// What it is and its sign convention.
    #[serde(default)]
    pub doc: Option<Text>,
}

/// How a state group is driven by noise.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum NoiseModel {
    /// Deterministic (or driven only through named noises in `dynamics`).
    #[default]
    None,
    /// White noise of the given density (unit/sqrt(s)) added to the derivative.
    White {
        /// Noise density (expression).
        density: Text,
    },
    /// A random walk: no other dynamics, white noise of this density on the derivative.
    RandomWalk {
        /// Noise density (expression).
        density: Text,
    },
    /// First-order Gauss-Markov: `dx/dt = -x/tau + w`, stationary standard deviation `sigma`
    /// (so the density of `w` is `sigma * sqrt(2 / tau)`).
    GaussMarkov {
        /// Stationary standard deviation (expression).
        sigma: Text,
        /// Correlation time in seconds (expression).
        tau: Text,
    },
}

/// A named white-noise input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Noise {
    /// Name used in dynamics expressions.
    pub name: Text,
    /// Scalar or 3-vector (independent components of equal density).
    #[serde(default = "scalar")]
    pub shape: ShapeName,
    /// Density (unit/sqrt(s)), expression of parameters.
    pub density: Text,
    /// What it is.
    #[serde(default)]
    pub doc: Option<Text>,
}

/// A measurement: the physical function of the true state and its noise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measurement {
    /// Name (one update function each).
    pub name: Text,
    /// What is measured.
    #[serde(default)]
    pub doc: Option<Text>,
    /// Inputs that come with each measurement (satellite position, landmark reference...).
    #[serde(default)]
    pub inputs: Vec<Input>,
    /// Sub-expressions local to this measurement, each `"name = expression"`.
    #[serde(default)]
    pub definitions: Vec<Text>,
    /// The measured value(s) as scalar expressions of true quantities; one per component.
    pub h: Vec<Text>,
    /// Names of the components (default `<name>` or `<name>_0..`).
    #[serde(default)]
    pub components: Vec<Text>,
    /// Standard deviation of the white measurement noise: one expression, or one per component.
    pub sigma: Vec<Text>,
    /// Integrity gate on the normalised innovation (all components jointly).
    #[serde(default)]
    pub gate: Gate,
}

/// Integrity gate of a measurement.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Gate {
    /// Accept everything.
    #[default]
    None,
    /// Reject when the normalised innovation squared exceeds this chi-square threshold.
    ChiSquare(f64),
    /// Reject with this probability of false alarm (threshold from the chi-square quantile with
    /// the measurement's dimension as degrees of freedom).
    FalseAlarm(f64),
}

/// Discretisation of the continuous error model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Discretisation {
    /// Phi = I + F dt, Qd = G Q G^T dt.
    FirstOrder,
    /// Phi = I + F dt + F^2 dt^2 / 2, Qd with the matching second-order term.
    #[default]
    SecondOrder,
    /// Van Loan's matrix-exponential method (series to high order).
    VanLoan,
}

/// Filter-wide settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterSettings {
    /// Correction rate (Hz); predict runs at this rate.
    pub rate_hz: f64,
    /// Discretisation method.
    pub discretisation: Discretisation,
}

impl Default for FilterSettings {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            discretisation: Discretisation::SecondOrder,
        }
    }
}

/// Integrity-monitoring thresholds used by the runtime.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegritySettings {
    /// Probability of false alarm of the per-epoch GNSS residual (fault detection) test.
    pub gnss_false_alarm: f64,
    /// Fewest satellites fault exclusion may leave.
    pub gnss_min_satellites: u32,
    /// Probability of missed detection behind the horizontal protection level.
    pub missed_detection: f64,
    /// Frames a landmark track must be consistent over before it is used.
    pub landmark_min_track: u32,
    /// Largest share of an epoch's landmark measurements that may be rejected before the
    /// gate is relaxed so the filter cannot starve.
    pub landmark_max_reject_share: f64,
    /// Horizontal alert limit the protection level is compared with, m.
    pub horizontal_alert_limit_m: f64,
    /// Share of gate rejections in an epoch that raises the alarm flag.
    pub gate_reject_share_alarm: f64,
    /// Fewest landmarks per epoch before vision is flagged degraded.
    pub landmark_min_used: u32,
    /// Frames of a track's history the moving-object screen looks at (>= 3).
    pub landmark_window: u32,
    /// Standard deviation of a static landmark's apparent ground position, m.
    pub landmark_ground_sigma_m: f64,
    /// Probability of false alarm of the moving-object screen.
    pub landmark_false_alarm: f64,
}

impl Default for IntegritySettings {
    fn default() -> Self {
        Self {
            gnss_false_alarm: 1e-5,
            gnss_min_satellites: 5,
            missed_detection: 1e-7,
            landmark_min_track: 3,
            landmark_max_reject_share: 0.5,
            horizontal_alert_limit_m: 40.0,
            gate_reject_share_alarm: 0.5,
            landmark_min_used: 3,
            landmark_window: 10,
            landmark_ground_sigma_m: 0.5,
            landmark_false_alarm: 1e-3,
        }
    }
}

/// A target profile file (`models/targets/*.ron`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename = "Target", deny_unknown_fields)]
pub struct TargetFile {
    /// Name used on the command line (`cortex-m7`).
    pub name: Text,
    /// What chip family this is.
    #[serde(default)]
    pub doc: Option<Text>,
    /// Rust target triple (`thumbv7em-none-eabihf`), or `host`.
    pub rust_target: Text,
    /// Floating-point type of the generated filter.
    pub float: FloatType,
    /// Hardware floating point.
    pub fpu: Fpu,
    /// Whether fused multiply-add is a single instruction for `float`.
    pub fma: bool,
    /// Core clock, MHz.
    pub clock_mhz: f64,
    /// Flash available to the filter, KiB.
    pub flash_kib: u32,
    /// RAM available to the filter, KiB.
    pub ram_kib: u32,
    /// Code shape: everything unrolled (fastest), or the compact form (smallest).
    pub unroll: Unroll,
    /// Compact form: how many scalar covariance downdates are held and then applied to P in
    /// one pass (RAM: this many state vectors). Default 16.
    #[serde(default)]
    pub held_downdates: Option<u32>,
}

/// Floating-point type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum FloatType {
    /// `f32`.
    F32,
    /// `f64`.
    F64,
}

/// Hardware floating-point support.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Fpu {
    /// Soft float.
    None,
    /// Single precision only.
    Single,
    /// Single and double precision.
    Double,
}

/// Unroll policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Unroll {
    /// Straight-line code over every structural nonzero of P, for every slot: fastest,
    /// largest (flash grows with `n^2` times the number of measurement kinds and slots).
    Full,
    /// The model-specific arithmetic (Phi, Qd, H, the initialisation Jacobian) stays
    /// straight-line; the covariance algebra runs as loops (`nav_runtime::packed`) over the
    /// full packed triangle, and identical landmark slots share one function: for small flash.
    Compact,
}
