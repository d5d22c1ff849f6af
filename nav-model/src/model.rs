//! A resolved, checked model: every include flattened, every slot replicated, every expression
//! parsed and shape-checked, every parameter in SI. This is what nav-synth consumes.

use crate::expr::{Expr, Shape};
use crate::schema::{FilterSettings, IntegritySettings};
use crate::source::Loc;

/// A checked model.
#[derive(Clone, Debug)]
pub struct Model {
    /// Model name.
    pub name: String,
    /// Description.
    pub doc: String,
    /// Named constants, SI values.
    pub parameters: Vec<ParameterInfo>,
    /// Runtime-supplied signals of every step.
    pub inputs: Vec<InputInfo>,
    /// Named sub-expressions and true quantities, in dependency order (each refers only to
    /// earlier ones).
    pub definitions: Vec<Definition>,
    /// Scalar error states in state-vector order.
    pub states: Vec<StateInfo>,
    /// State groups (scalar or 3-vector) with their dynamics.
    pub groups: Vec<StateGroup>,
    /// White-noise inputs, including those implied by the state groups' noise models.
    pub noises: Vec<NoiseInput>,
    /// Measurement models (slot measurements replicated per slot).
    pub measurements: Vec<MeasurementInfo>,
    /// Repeated blocks.
    pub slots: Vec<SlotBlock>,
    /// Filter-wide settings.
    pub filter: FilterSettings,
    /// Integrity thresholds.
    pub integrity: IntegritySettings,
}

/// A parameter.
#[derive(Clone, Debug)]
pub struct ParameterInfo {
    /// Name.
    pub name: String,
    /// Value in SI.
    pub value: f64,
    /// Value and unit as written (after the class profile's setting).
    pub written: String,
    /// Description.
    pub doc: String,
    /// Where the figure comes from.
    pub source: String,
    /// Block declaring it.
    pub block: String,
    /// Where it was given its value.
    pub loc: Option<Loc>,
}

/// An input signal.
#[derive(Clone, Debug)]
pub struct InputInfo {
    /// Name.
    pub name: String,
    /// Shape.
    pub shape: Shape,
    /// Unit.
    pub unit: String,
    /// Description.
    pub doc: String,
    /// Block declaring it.
    pub block: String,
}

/// What a named expression is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DefinitionKind {
    /// A plain named sub-expression.
    Plain,
    /// A true quantity: `nominal (+) error`, equal to the named nominal input at zero error.
    Truth {
        /// The nominal input it corrects.
        nominal: String,
    },
}

/// A named sub-expression.
#[derive(Clone, Debug)]
pub struct Definition {
    /// Name (slot definitions carry the slot suffix).
    pub name: String,
    /// Value.
    pub expr: Expr,
    /// Shape.
    pub shape: Shape,
    /// Plain or truth.
    pub kind: DefinitionKind,
    /// Block declaring it.
    pub block: String,
    /// Description.
    pub doc: String,
}

/// One scalar error state.
#[derive(Clone, Debug)]
pub struct StateInfo {
    /// Position in the state vector.
    pub index: usize,
    /// Name (slot states carry the slot suffix).
    pub name: String,
    /// SI unit.
    pub unit: String,
    /// Block.
    pub block: String,
    /// Slot number (1-based) for repeated blocks.
    pub slot: Option<u32>,
    /// Index into [`Model::groups`].
    pub group: usize,
    /// Initial standard deviation, SI.
    pub sigma: f64,
}

/// A group of states sharing one dynamics expression.
#[derive(Clone, Debug)]
pub struct StateGroup {
    /// Name (a vector in expressions when it has three components).
    pub name: String,
    /// Scalar or vector.
    pub shape: Shape,
    /// Indices of its states.
    pub states: Vec<usize>,
    /// Time derivative, including the noise model's terms (`-x/tau`, `+ w_<name>`).
    pub dynamics: Expr,
    /// Block.
    pub block: String,
    /// Slot number for repeated blocks.
    pub slot: Option<u32>,
    /// Description and sign convention.
    pub doc: String,
}

/// A white-noise input of the continuous model.
#[derive(Clone, Debug)]
pub struct NoiseInput {
    /// Name used in dynamics.
    pub name: String,
    /// Scalar or vector.
    pub shape: Shape,
    /// Density of each component (unit/sqrt(s)); the spectral density is its square.
    pub density: f64,
    /// Block.
    pub block: String,
}

/// A measurement model.
#[derive(Clone, Debug)]
pub struct MeasurementInfo {
    /// Name (slot measurements carry the slot suffix).
    pub name: String,
    /// Name as declared in the block (the measurement kind).
    pub kind: String,
    /// Description.
    pub doc: String,
    /// Block.
    pub block: String,
    /// Slot number for repeated blocks.
    pub slot: Option<u32>,
    /// Inputs supplied with each measurement.
    pub inputs: Vec<InputInfo>,
    /// Local definitions, in dependency order.
    pub definitions: Vec<Definition>,
    /// Physical measurement function, one scalar expression per component.
    pub h: Vec<Expr>,
    /// Component names.
    pub components: Vec<String>,
    /// Noise standard deviation per component, SI.
    pub sigma: Vec<f64>,
    /// Integrity gate.
    pub gate: GateInfo,
    /// Indices of the states the measurement depends on (through definitions and truths).
    pub states: Vec<usize>,
}

/// A resolved integrity gate: reject when the normalised innovation squared exceeds
/// `threshold` (chi-square with `dof` degrees of freedom).
#[derive(Clone, Debug, PartialEq)]
pub struct GateInfo {
    /// Threshold on the normalised innovation squared; `f64::INFINITY` for no gate.
    pub threshold: f64,
    /// Degrees of freedom (the measurement's dimension).
    pub dof: usize,
    /// Probability of false alarm, when the gate was given as one.
    pub false_alarm: Option<f64>,
}

/// A repeated block.
#[derive(Clone, Debug)]
pub struct SlotBlock {
    /// Block name.
    pub block: String,
    /// Slot kind (`landmark`).
    pub slot: String,
    /// Number of slots.
    pub count: u32,
    /// States per slot.
    pub states_per_slot: usize,
    /// Index of slot 1's first state; slot `k` starts `states_per_slot * (k-1)` later.
    pub first_state: usize,
    /// Map-building initialisation, when the block declares one.
    pub init: Option<SlotInitInfo>,
    /// Initial standard deviation of each state of an unused slot.
    pub unused_sigma: Vec<f64>,
}

/// A checked slot initialisation (expressed for slot 1; rename `_1` to `_k` for slot k).
#[derive(Clone, Debug)]
pub struct SlotInitInfo {
    /// Inputs supplied with the initialisation.
    pub inputs: Vec<InputInfo>,
    /// Local definitions in dependency order (names unsuffixed).
    pub definitions: Vec<Definition>,
    /// The referenced position as a function of true quantities (3-vector), with the block's
    /// own names unsuffixed: lower it with the slot's names bound.
    pub position: Expr,
    /// Noisy scalar inputs and their standard deviations (SI).
    pub noise: Vec<(String, f64)>,
}

impl Model {
    /// A fingerprint of everything the model declares: a 64-bit hash of its resolved form
    /// (what it says, not how the file is laid out or where it lies), so that a filter
    /// generated from a model can later be matched with a model file. Stable for one build of
    /// the toolchain (std's hasher), which is how the simulator uses it.
    pub fn fingerprint(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        // Source locations name the files (and hold their text): not part of what it says.
        let mut model = self.clone();
        for p in &mut model.parameters {
            p.loc = None;
        }
        let mut hasher = std::hash::DefaultHasher::new();
        format!("{model:?}").hash(&mut hasher);
        hasher.finish()
    }

    /// Number of error states.
    pub fn n_states(&self) -> usize {
        self.states.len()
    }
    /// A parameter's SI value.
    pub fn parameter(&self, name: &str) -> Option<f64> {
        self.parameters
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.value)
    }
    /// A state's index by name.
    pub fn state_index(&self, name: &str) -> Option<usize> {
        self.states.iter().position(|s| s.name == name)
    }
    /// A measurement by name.
    pub fn measurement(&self, name: &str) -> Option<&MeasurementInfo> {
        self.measurements.iter().find(|m| m.name == name)
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    fn models() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models")
    }

    #[test]
    fn fingerprint_follows_what_the_model_says_not_where_it_lies() {
        let shipped = crate::load_model(models().join("tactical.ron")).expect("shipped model");
        let blocks = models().join("blocks");
        let text = std::fs::read_to_string(models().join("tactical.ron"))
            .expect("text")
            .replace("\"blocks/", &format!("\"{}/", blocks.display()));
        let dir = tempfile::tempdir().expect("temp dir");
        let copy = dir.path().join("copy.ron");
        std::fs::write(&copy, &text).expect("write");
        let same = crate::load_model(&copy).expect("copy");
        assert_eq!(same.fingerprint(), shipped.fingerprint());
        let edited_text = text.replace(
            "integrity: (landmark_ground_sigma_m: 1.0)",
            "integrity: (landmark_ground_sigma_m: 1.0, landmark_window: 20)",
        );
        assert_ne!(edited_text, text);
        let edited_path = dir.path().join("edited.ron");
        std::fs::write(&edited_path, &edited_text).expect("write");
        let edited = crate::load_model(&edited_path).expect("edited");
        assert_ne!(edited.fingerprint(), shipped.fingerprint());
    }
}
