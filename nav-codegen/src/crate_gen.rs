//! Assembling the generated filter crate's `lib.rs` (or its `include!`-able module form) from a
//! [`Synthesis`]: constants, state indices, input structs, the packed-covariance filter struct,
//! one method per filter program, slot dispatchers and the nav-runtime trait impls.

use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt::Write as _;

use nav_model::expr::Shape;
use nav_model::{InputInfo, Model, Target};
use nav_synth::program::Operand;
use nav_synth::{FilterFunction, FunctionKind, Synthesis};
use proc_macro2::{Ident, TokenStream};
use quote::quote;

use crate::emit::{emit, EmitSettings, EmittedBody, InputRead, RealKind};
use crate::layout::CovLayout;
use crate::names::{
    camel, doc_text, ident, lit, parse_input, parse_output, snake, upper, OutputName, Variable,
};
use crate::CodegenError;

mod compact;

/// Figures about the generated code, for the README and reports.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct CodeStats {
    /// Error states.
    pub states: usize,
    /// Stored covariance entries.
    pub cov_entries: usize,
    /// Per generated method: (name, arithmetic operations, fused multiply-adds); for the
    /// compact form, of the straight-line part only (the covariance loops come on top).
    pub functions: Vec<(String, usize, usize)>,
    /// `true` for the compact form (covariance algebra in `nav_runtime::packed`).
    pub compact: bool,
    /// Compact form: states spanned by the block of grouped updates (0: none).
    pub grouped_states: usize,
    /// Sine and cosine memos on the filter (`nav_runtime::math::SinCosMemo`, one per input
    /// angle the methods take them of).
    pub trig_memos: usize,
}

/// Generated source of the filter.
pub struct FilterSource {
    /// The crate root (`lib.rs`).
    pub lib_rs: String,
    /// The same items without inner attributes, for `include!` into a module.
    pub module_rs: String,
    /// Figures.
    pub stats: CodeStats,
    /// Traits implemented, by name.
    pub traits: Vec<String>,
}

/// A struct of named inputs (the per-step `Inputs`, or one per measurement kind).
struct InputStruct {
    name: Ident,
    fields: Vec<(InputInfo, Ident)>,
}

impl InputStruct {
    fn new(name: &str, inputs: &[InputInfo]) -> Result<Self, CodegenError> {
        let mut fields = Vec::new();
        let mut seen: BTreeMap<String, String> = BTreeMap::new();
        for input in inputs {
            let field = snake(&input.name);
            if let Some(other) = seen.insert(field.clone(), input.name.clone()) {
                return Err(CodegenError::NameCollision {
                    what: format!("fields of `{name}`"),
                    first: other,
                    second: input.name.clone(),
                    rust: field,
                });
            }
            fields.push((input.clone(), ident(&field)));
        }
        Ok(Self {
            name: ident(name),
            fields,
        })
    }

    fn field(&self, base: &str) -> Option<&(InputInfo, Ident)> {
        self.fields.iter().find(|(info, _)| info.name == base)
    }

    fn tokens(&self, doc: &str, real: &TokenStream) -> TokenStream {
        let name = &self.name;
        let struct_doc = doc_text(doc);
        let fields = self.fields.iter().map(|(info, field)| {
            let ty = match info.shape {
                Shape::Scalar => quote!(#real),
                Shape::Vector => quote!([#real; 3]),
                Shape::Matrix => quote!([[#real; 3]; 3]),
            };
            let mut doc = if info.doc.is_empty() {
                format!("`{}`", info.name)
            } else {
                format!("{} (`{}`)", info.doc, info.name)
            };
            if !info.unit.is_empty() && info.unit != "1" {
                let _ = write!(doc, ", {}", info.unit);
            }
            if info.shape == Shape::Matrix {
                doc.push_str(", row-major");
            }
            doc.push('.');
            let doc = doc_text(&doc);
            quote!(#[doc = #doc] pub #field: #ty,)
        });
        quote! {
            #[doc = #struct_doc]
            #[derive(Clone, Copy, Debug, Default, PartialEq)]
            pub struct #name { #(#fields)* }
        }
    }
}

/// The parameters a generated method takes besides `&mut self`.
#[derive(Clone, Debug, Default)]
struct Params {
    inputs: bool,
    /// Measurement input struct.
    meas: Option<Ident>,
    /// Initialisation input struct.
    init: Option<Ident>,
    /// `z: [Real; D]` (or `innovation` for the innovation form).
    z: Option<usize>,
    dt: bool,
    sigma_map: bool,
}

/// A slot dispatcher's doc, its per-slot methods `(slot, name)`, and its parameters.
type Family = (String, Vec<(u32, String)>, Params);

/// One generated method, planned.
struct Method {
    name: Ident,
    doc: String,
    params: Params,
    body: EmittedBody,
    /// For updates: measurement index and component count.
    update: Option<(usize, usize)>,
    /// (output position, write target) of the stored values.
    writes: Vec<(usize, TokenStream)>,
    innovation: Vec<usize>,
    variance: Vec<usize>,
    nis: Option<usize>,
    innovation_form: bool,
}

/// Everything the generator knows while building one crate.
struct Gen<'a> {
    /// The `SinCosMemo` fields the emitted methods use (see `EmitSettings::memoize_trig`).
    trig_memos: RefCell<BTreeSet<String>>,
    synthesis: &'a Synthesis,
    model: &'a Model,
    real: RealKind,
    real_ty: TokenStream,
    settings: EmitSettings,
    layout: CovLayout,
    inputs: InputStruct,
    /// Measurement input struct per measurement kind.
    meas_structs: BTreeMap<String, InputStruct>,
    /// Initialisation input struct per slot block.
    init_structs: BTreeMap<usize, InputStruct>,
    /// The compact form, when the target asks for it.
    compact: Option<&'a nav_synth::compact::Compact>,
    /// Compact form: covariance downdates held before one pass applies them.
    held_downdates: usize,
    /// Compact form: the predict's `Phi P Phi^T` written out with Phi's nonzeros as literals
    /// (targets with an FPU), instead of `nav_runtime::packed::Transition`'s loops over sparse
    /// rows (soft float, where each operation is a call and flash is scarce: the written-out
    /// form is some 30 KiB larger there).
    literal_transition: bool,
    /// Compact form: the states the measurements outside landmark slots depend on, when
    /// they are few enough to group those updates (`nav_runtime::packed::gated_update_grouped`);
    /// empty otherwise.
    grouped_states: Vec<usize>,
}

/// Most states a block of grouped updates spans: its columns of P are copied (`G x n`
/// values) and every grouped update works in `G x G` arithmetic.
const MAX_GROUPED_STATES: usize = 8;

/// The union of the Jacobian supports of the measurements outside landmark slots, when it
/// has at most [`MAX_GROUPED_STATES`] states, at most half of the filter's and fewer than the
/// `held` downdates (empty otherwise: a block over most of the states, or one closed after
/// fewer components than it has states, costs more passes than it saves).
fn grouped_states(model: &Model, compact: &nav_synth::compact::Compact, held: usize) -> Vec<usize> {
    let mut states: Vec<usize> = compact
        .updates
        .iter()
        .filter(|u| {
            model
                .measurements
                .get(u.measurement)
                .is_some_and(|m| m.slot.is_none())
        })
        .flat_map(|u| u.support.iter().flatten().copied())
        .collect();
    states.sort_unstable();
    states.dedup();
    if states.len() > MAX_GROUPED_STATES
        || 2 * states.len() > model.states.len()
        || states.len() >= held
    {
        states.clear();
    }
    states
}

/// Generates the filter source.
pub fn filter_source(
    synthesis: &Synthesis,
    target: &Target,
    fma: bool,
    max_dt: f64,
    command: &str,
) -> Result<FilterSource, CodegenError> {
    let model = &synthesis.model;
    let real = match target.float {
        nav_model::target::FloatType::F32 => RealKind::F32,
        nav_model::target::FloatType::F64 => RealKind::F64,
    };
    let real_ty = match real {
        RealKind::F32 => quote!(f32),
        RealKind::F64 => quote!(f64),
    };
    if synthesis.n != model.n_states() {
        return Err(CodegenError::Internal {
            message: format!(
                "synthesis has {} states, its model {}",
                synthesis.n,
                model.n_states()
            ),
        });
    }
    let compact = match (target.unroll, &synthesis.compact) {
        (nav_model::target::Unroll::Full, _) => None,
        (nav_model::target::Unroll::Compact, Ok(c)) => Some(c),
        (nav_model::target::Unroll::Compact, Err(reason)) => {
            return Err(CodegenError::CompactUnavailable {
                target: target.name.clone(),
                reason: reason.clone(),
            })
        }
    };
    // The compact form's loops address the full packed triangle.
    let layout = match compact {
        Some(_) => CovLayout::from_pattern(&nav_synth::structure::Pattern::full(synthesis.n)),
        None => CovLayout::from_pattern(&synthesis.structure.p),
    };
    if layout.n() != synthesis.n {
        return Err(CodegenError::Internal {
            message: format!(
                "P pattern is {}x{}, expected {}",
                layout.n(),
                layout.n(),
                synthesis.n
            ),
        });
    }
    if synthesis.n > u16::MAX as usize || layout.len() > u16::MAX as usize {
        return Err(CodegenError::TooLarge {
            states: synthesis.n,
            entries: layout.len(),
        });
    }
    let mut meas_structs = BTreeMap::new();
    for m in &model.measurements {
        if !m.inputs.is_empty() && !meas_structs.contains_key(&m.kind) {
            let name = format!("{}Inputs", camel(&m.kind));
            meas_structs.insert(m.kind.clone(), InputStruct::new(&name, &m.inputs)?);
        }
    }
    let mut init_structs = BTreeMap::new();
    for (bi, b) in model.slots.iter().enumerate() {
        if let Some(init) = &b.init {
            if !init.inputs.is_empty() {
                let name = format!("{}InitInputs", camel(&b.slot));
                init_structs.insert(bi, InputStruct::new(&name, &init.inputs)?);
            }
        }
    }
    let gen = Gen {
        synthesis,
        model,
        real,
        real_ty,
        settings: EmitSettings {
            real,
            fma,
            memoize_trig: false,
        },
        trig_memos: RefCell::new(BTreeSet::new()),
        layout,
        inputs: InputStruct::new("Inputs", &model.inputs)?,
        meas_structs,
        init_structs,
        compact,
        held_downdates: target.held_downdates.max(1),
        literal_transition: target.fpu != nav_model::target::Fpu::None,
        grouped_states: compact
            .map(|c| grouped_states(model, c, target.held_downdates.max(1)))
            .unwrap_or_default(),
    };
    gen.build(target, max_dt, command)
}

impl Gen<'_> {
    fn zero(&self) -> TokenStream {
        match self.real {
            RealKind::F32 => quote!(0.0_f32),
            RealKind::F64 => quote!(0.0_f64),
        }
    }

    /// State `i` as a reader sees it: in the compact form the stored `x` lacks the held state
    /// step of a block of grouped updates (`nav_runtime::packed::Pending::state`).
    fn state_read(&self, i: &TokenStream) -> TokenStream {
        if self.compact.is_some() {
            quote!(self.pending.state(&self.x, #i))
        } else {
            quote!(self.x[#i])
        }
    }

    /// States `indices` as an array, read as [`Gen::state_read`] reads one (the held step
    /// looked at once for all of them).
    fn states_read(&self, indices: &[&TokenStream]) -> TokenStream {
        if self.compact.is_some() {
            quote!(self.pending.states(&self.x, [#(#indices),*]))
        } else {
            quote!([#(self.x[#indices]),*])
        }
    }

    /// The whole state as a reader sees it (see [`Gen::state_read`]).
    fn state_vector(&self) -> TokenStream {
        if self.compact.is_some() {
            quote!(self.pending.settled(&self.x))
        } else {
            quote!(self.x)
        }
    }

    /// What a method that writes states of `x` does first: in the compact form, the held
    /// state step goes into `x` (`nav_runtime::packed::Pending::settle`).
    fn settle_state(&self) -> TokenStream {
        if self.compact.is_some() {
            quote!(self.pending.settle(&mut self.x);)
        } else {
            TokenStream::new()
        }
    }

    /// How a program input of function `f` is read, or why it cannot be.
    fn read_of(&self, f: &FilterFunction, name: &str) -> Result<InputRead, CodegenError> {
        let unknown = || CodegenError::UnknownInput {
            function: f.name.clone(),
            name: name.to_owned(),
        };
        let var = parse_input(name).ok_or_else(unknown)?;
        let internal = |local: String, read: TokenStream| InputRead {
            local,
            read,
            external: false,
            direct: false,
            holder: "self",
        };
        let external = |local: String, read: TokenStream, holder: &'static str| InputRead {
            local,
            read,
            external: true,
            direct: false,
            holder,
        };
        match var {
            Variable::State(i) if i < self.synthesis.n => Ok(internal(format!("x{i}"), {
                let i = lit(i);
                quote!(self.x[#i])
            })),
            Variable::Covariance(i, j) => {
                let k = self
                    .layout
                    .index(i, j)
                    .ok_or_else(|| CodegenError::OutsidePattern {
                        function: f.name.clone(),
                        name: name.to_owned(),
                    })?;
                Ok(internal(format!("p{i}_{j}"), {
                    let k = lit(k);
                    quote!(self.p[#k])
                }))
            }
            Variable::TimeStep if f.kind == FunctionKind::Predict => Ok(InputRead {
                local: "dt".into(),
                read: TokenStream::new(),
                external: true,
                direct: true,
                holder: "dt",
            }),
            Variable::Measured(k) if matches!(f.kind, FunctionKind::Update { .. }) => Ok(external(
                format!("z_{k}"),
                {
                    let k = lit(k);
                    quote!(z[#k])
                },
                "z",
            )),
            Variable::Named { base, components } => {
                if base == "sigma_map" && matches!(f.kind, FunctionKind::InitMapBased { .. }) {
                    return Ok(InputRead {
                        local: "sigma_map".into(),
                        read: TokenStream::new(),
                        external: true,
                        direct: true,
                        holder: "sigma_map",
                    });
                }
                let (holder_name, field) = if let Some(found) = self
                    .function_struct(f)
                    .and_then(|(h, s)| s.field(&base).map(|fl| (h, fl)))
                {
                    found
                } else if let Some(field) = self.inputs.field(&base) {
                    ("inputs", field)
                } else {
                    return Err(unknown());
                };
                let holder = ident(holder_name);
                let (info, field_ident) = field;
                let read = match (info.shape, components.as_slice()) {
                    (Shape::Scalar, []) => quote!(#holder.#field_ident),
                    (Shape::Vector, [k]) if *k < 3 => {
                        let k = lit(*k);
                        quote!(#holder.#field_ident[#k])
                    }
                    (Shape::Matrix, [r, c]) if *r < 3 && *c < 3 => {
                        quote!(#holder.#field_ident[#r][#c])
                    }
                    _ => return Err(unknown()),
                };
                let mut local = field_ident.to_string();
                for c in &components {
                    let _ = write!(local, "_{c}");
                }
                Ok(external(local, read, holder_name))
            }
            _ => Err(unknown()),
        }
    }

    /// The measurement or initialisation struct a function's extra inputs live in, with the
    /// name of the parameter holding it.
    fn function_struct(&self, f: &FilterFunction) -> Option<(&'static str, &InputStruct)> {
        match f.kind {
            FunctionKind::Update { measurement } => {
                let m = self.model.measurements.get(measurement)?;
                self.meas_structs.get(&m.kind).map(|s| ("m", s))
            }
            FunctionKind::InitMapBuilding { block, .. } => {
                self.init_structs.get(&block).map(|s| ("init", s))
            }
            _ => None,
        }
    }

    /// Plans one method from a filter function (`innovation_form`: the caller passes the
    /// innovation instead of the measured value).
    fn method(&self, f: &FilterFunction, innovation_form: bool) -> Result<Method, CodegenError> {
        let program = &f.program;
        let reads: Vec<InputRead> = program
            .inputs
            .iter()
            .map(|input| self.read_of(f, &input.name))
            .collect::<Result<_, _>>()?;
        let mut keep = vec![false; program.outputs.len()];
        let mut writes = Vec::new();
        let mut innovation = BTreeMap::new();
        let mut variance = BTreeMap::new();
        let mut nis = None;
        for (position, output) in program.outputs.iter().enumerate() {
            let parsed = parse_output(&output.name).ok_or_else(|| CodegenError::UnknownOutput {
                function: f.name.clone(),
                name: output.name.clone(),
            })?;
            // A stored value that is the entry itself is no change: skip it.
            let unchanged = |expected: &str| match output.source {
                Operand::Input(i) => program
                    .inputs
                    .get(i as usize)
                    .is_some_and(|inp| inp.name == expected),
                _ => false,
            };
            match parsed {
                OutputName::NewState(i) => {
                    if i >= self.synthesis.n {
                        return Err(CodegenError::UnknownOutput {
                            function: f.name.clone(),
                            name: output.name.clone(),
                        });
                    }
                    if !unchanged(&format!("x{i}")) {
                        keep[position] = true;
                        writes.push((position, {
                            let i = lit(i);
                            quote!(self.x[#i])
                        }));
                    }
                }
                OutputName::NewCovariance(i, j) => {
                    let k =
                        self.layout
                            .index(i, j)
                            .ok_or_else(|| CodegenError::OutsidePattern {
                                function: f.name.clone(),
                                name: output.name.clone(),
                            })?;
                    if !unchanged(&format!("P{}_{}", i.min(j), i.max(j))) {
                        keep[position] = true;
                        writes.push((position, {
                            let k = lit(k);
                            quote!(self.p[#k])
                        }));
                    }
                }
                OutputName::Innovation(k) => {
                    innovation.insert(k, position);
                }
                OutputName::Variance(k) => {
                    keep[position] = true;
                    variance.insert(k, position);
                }
                OutputName::Nis => {
                    keep[position] = true;
                    nis = Some(position);
                }
                OutputName::Predicted(_) => {}
            }
        }
        let mut params = Params::default();
        let mut update = None;
        let mut overrides = HashMap::new();
        let doc;
        let name;
        match f.kind {
            FunctionKind::Update { measurement } => {
                let m = self.model.measurements.get(measurement).ok_or_else(|| {
                    CodegenError::Internal {
                        message: format!(
                            "{} names measurement {measurement}, which does not exist",
                            f.name
                        ),
                    }
                })?;
                let dim = m.h.len();
                for k in 0..dim {
                    let missing = |what: &str| CodegenError::MissingOutput {
                        function: f.name.clone(),
                        name: format!("{what}.{k}"),
                    };
                    let &position = innovation.get(&k).ok_or_else(|| missing("innovation"))?;
                    variance.get(&k).ok_or_else(|| missing("variance"))?;
                    keep[position] = true;
                    if innovation_form {
                        // The innovation is given: its temporary becomes `innovation[k]`
                        // and whatever only served to predict the measurement disappears.
                        let given = ident(&format!("innovation_{k}"));
                        match program.outputs[position].source {
                            Operand::Temp(t) => {
                                overrides.insert(t, quote!(#given));
                            }
                            _ => {
                                return Err(CodegenError::MissingOutput {
                                    function: f.name.clone(),
                                    name: format!("computed innovation.{k}"),
                                })
                            }
                        }
                    }
                }
                if nis.is_none() {
                    return Err(CodegenError::MissingOutput {
                        function: f.name.clone(),
                        name: "nis".into(),
                    });
                }
                params.inputs = true;
                params.meas = self.meas_structs.get(&m.kind).map(|s| s.name.clone());
                params.z = Some(dim);
                update = Some((measurement, dim));
                let what = if innovation_form {
                    "the innovations (measured minus predicted) computed by the caller"
                } else {
                    "the measured values `z`"
                };
                doc = format!(
                    "Sequential scalar update with measurement `{}` ({}) from {what}; the joint normalised innovation is gated at `gate::{}`. A rejected or failed update changes nothing.",
                    m.name,
                    m.doc,
                    upper(&m.name)
                );
                name = if innovation_form {
                    format!("{}_innovation", f.name)
                } else {
                    f.name.clone()
                };
            }
            FunctionKind::Predict => {
                params.inputs = true;
                params.dt = true;
                doc = "Propagates the error state and the covariance over `dt` seconds (`0 < dt <= MAX_DT`).".into();
                name = f.name.clone();
            }
            FunctionKind::InitMapBuilding { block, slot } => {
                params.inputs = true;
                params.init = self.init_structs.get(&block).map(|s| s.name.clone());
                doc = format!("Map-building initialisation of landmark slot {slot} at first sight: its states and covariance follow from the INS solution through the initialisation Jacobian.");
                name = f.name.clone();
            }
            FunctionKind::InitMapBased { slot, .. } => {
                params.sigma_map = true;
                doc = format!("Map-based initialisation of slot {slot}: a landmark from an a-priori map with accuracy `sigma_map` (m, per axis), uncorrelated with the other states.");
                name = f.name.clone();
            }
            FunctionKind::Drop { slot, .. } => {
                doc = format!("Forgets slot {slot}: its states become zero and uncorrelated, with the variance of an unused slot.");
                name = f.name.clone();
            }
        }
        let body = emit(program, &reads, &keep, &overrides, self.settings)?;
        if innovation_form && body.holders.contains("z") {
            return Err(CodegenError::MissingOutput {
                function: f.name.clone(),
                name: "an innovation that is the only use of `z`".into(),
            });
        }
        Ok(Method {
            name: ident(&name),
            doc,
            params,
            body,
            update,
            writes,
            innovation: innovation.values().copied().collect(),
            variance: variance.values().copied().collect(),
            nis,
            innovation_form,
        })
    }

    /// The tokens of one method.
    fn method_tokens(&self, method: &Method) -> TokenStream {
        let real = &self.real_ty;
        let zero = self.zero();
        let body = &method.body;
        let used = |holder: &str| body.holders.contains(holder);
        let mut params = Vec::new();
        if method.params.inputs {
            let name = if used("inputs") {
                quote!(inputs)
            } else {
                quote!(_inputs)
            };
            params.push(quote!(#name: &Inputs));
        }
        if let Some(s) = &method.params.meas {
            let name = if used("m") { quote!(m) } else { quote!(_m) };
            params.push(quote!(#name: &#s));
        }
        if let Some(s) = &method.params.init {
            let name = if used("init") {
                quote!(init)
            } else {
                quote!(_init)
            };
            params.push(quote!(#name: &#s));
        }
        let mut given = Vec::new();
        if let Some(d) = method.params.z {
            if method.innovation_form {
                let locals: Vec<Ident> =
                    (0..d).map(|k| ident(&format!("innovation_{k}"))).collect();
                let dl = lit(d);
                params.push(quote!(innovation: [#real; #dl]));
                given.push(quote!(let [#(#locals),*] = innovation;));
                let mut checks = locals.iter().map(|l| quote!(#l.is_finite()));
                let first = checks.next();
                given.push(
                    quote!(if !(#first #(&& #checks)*) { return Err(FilterError::NonFinite); }),
                );
            } else {
                let name = if used("z") { quote!(z) } else { quote!(_z) };
                let dl = lit(d);
                params.push(quote!(#name: [#real; #dl]));
            }
        }
        if method.params.dt {
            params.push(quote!(dt: #real));
        }
        if method.params.sigma_map {
            let name = if used("sigma_map") {
                quote!(sigma_map)
            } else {
                quote!(_sigma_map)
            };
            params.push(quote!(#name: #real));
        }
        let temporaries = if body.temporaries > 0 {
            let size = lit(body.temporaries);
            quote!(let mut t = [#zero; #size];)
        } else {
            TokenStream::new()
        };
        let mut checks = Vec::new();
        for chunk in body.external.chunks(64) {
            let terms = chunk.iter().map(|e| quote!(#e.is_finite()));
            let mut terms = terms.peekable();
            if terms.peek().is_some() {
                let first = terms.next();
                checks.push(
                    quote!(if !(#first #(&& #terms)*) { return Err(FilterError::NonFinite); }),
                );
            }
        }
        if method.params.dt {
            checks.push(
                quote!(if dt <= #zero || dt > MAX_DT { return Err(FilterError::BadTimeStep); }),
            );
        }
        let statements = &body.statements;
        let value = |position: usize| {
            body.outputs
                .get(position)
                .cloned()
                .flatten()
                .unwrap_or_else(|| zero.clone())
        };
        // Every stored value must be finite before anything is written.
        let mut stored: Vec<String> = Vec::new();
        let mut finite_checks = Vec::new();
        let mut stored_values = Vec::new();
        for (position, _) in &method.writes {
            let v = value(*position);
            let text = v.to_string();
            // Literals are finite by construction; check each temporary once.
            let is_name = text.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                && !text.ends_with("f32")
                && !text.ends_with("f64");
            if is_name && !stored.contains(&text) {
                stored.push(text);
                stored_values.push(v);
            }
        }
        for chunk in stored_values.chunks(64) {
            let mut terms = chunk.iter().map(|e| quote!(#e.is_finite()));
            let first = terms.next();
            finite_checks
                .push(quote!(if !(#first #(&& #terms)*) { return Err(FilterError::Diverged); }));
        }
        let writes = method.writes.iter().map(|(position, target)| {
            let v = value(*position);
            quote!(#target = #v;)
        });
        let name = &method.name;
        let doc = doc_text(&method.doc);
        let outcome;
        let ret;
        if let Some((measurement, dim)) = method.update {
            let m = &self.model.measurements[measurement];
            let gate = ident(&upper(&m.name));
            let innovation = method.innovation.iter().map(|&p| value(p));
            let variance = method.variance.iter().map(|&p| value(p));
            let nis = method.nis.map(value).unwrap_or_else(|| zero.clone());
            let positive =
                (0..dim).map(|k| quote!(!variance[#k].is_finite() || variance[#k] <= #zero));
            outcome = quote! {
                let innovation: [#real; #dim] = [#(#innovation),*];
                let variance: [#real; #dim] = [#(#variance),*];
                let nis: #real = #nis;
                if #(#positive)||* { return Err(FilterError::NotPositive); }
                if !nis.is_finite() { return Err(FilterError::Diverged); }
                if nis > gate::#gate {
                    return Ok(Outcome { innovation, variance, nis, accepted: false });
                }
            };
            ret = quote!(Ok(Outcome {
                innovation,
                variance,
                nis,
                accepted: true
            }));
        } else {
            outcome = TokenStream::new();
            ret = quote!(Ok(()));
        }
        let ret_ty = match method.update {
            Some((_, dim)) => {
                let dim = lit(dim);
                quote!(Result<Outcome<#real, #dim>, FilterError>)
            }
            None => quote!(Result<(), FilterError>),
        };
        quote! {
            #[doc = #doc]
            pub fn #name(&mut self, #(#params),*) -> #ret_ty {
                #(#given)*
                #temporaries
                #(#checks)*
                #(#statements)*
                #outcome
                #(#finite_checks)*
                #(#writes)*
                #ret
            }
        }
    }

    fn build(
        &self,
        target: &Target,
        max_dt: f64,
        command: &str,
    ) -> Result<FilterSource, CodegenError> {
        let model = self.model;
        let real = &self.real_ty;
        let n = lit(self.synthesis.n);
        let np = lit(self.layout.len());
        let zero = self.zero();

        // State index constants.
        let mut const_names: BTreeMap<String, String> = BTreeMap::new();
        let mut idx_items = Vec::new();
        for s in &model.states {
            let c = upper(&s.name);
            if let Some(other) = const_names.insert(c.clone(), s.name.clone()) {
                return Err(CodegenError::NameCollision {
                    what: "state index constants".into(),
                    first: other,
                    second: s.name.clone(),
                    rust: c,
                });
            }
            let c = ident(&c);
            let i = lit(s.index);
            let doc = format!(
                "`{}` ({}, {}, block `{}`).",
                s.name,
                if s.unit.is_empty() { "1" } else { &s.unit },
                group_doc(model, s.group),
                s.block
            );
            let doc = doc_text(&doc);
            idx_items.push(quote!(#[doc = #doc] pub const #c: usize = #i;));
        }
        let names = model.states.iter().map(|s| s.name.as_str());

        // Packed covariance tables and the initial covariance.
        let row_start = self.layout.row_start().iter().map(|&k| k as u16);
        let cols = self.layout.entries().iter().map(|&(_, j)| j as u16);
        let mut initial = Vec::with_capacity(self.layout.len());
        for &(i, j) in self.layout.entries() {
            if i == j {
                let sigma = model.states[i].sigma;
                initial.push(self.real.literal(sigma * sigma)?.standalone());
            } else {
                initial.push(zero.clone());
            }
        }
        for s in &model.states {
            if s.sigma != 0.0 && self.layout.index(s.index, s.index).is_none() {
                return Err(CodegenError::OutsidePattern {
                    function: "new".into(),
                    name: format!("P{0}_{0}", s.index),
                });
            }
        }
        let max_dt_lit = self.real.literal(max_dt)?.standalone();

        // Gates.
        let gates = model.measurements.iter().map(|m| {
            let c = ident(&upper(&m.name));
            let doc = format!(
                "Gate of `{}`: reject when the normalised innovation squared exceeds this (chi-square, {} degrees of freedom{}).",
                m.name,
                m.gate.dof,
                m.gate.false_alarm.map(|p| format!(", false-alarm probability {p}")).unwrap_or_default()
            );
            let value = if m.gate.threshold.is_finite() {
                self.real.literal(m.gate.threshold).map(|l| l.standalone())
            } else {
                Ok(quote!(#real::INFINITY))
            };
            let doc = doc_text(&doc);
            value.map(|v| quote!(#[doc = #doc] pub const #c: super::Real = #v;))
        });
        let gates: Vec<TokenStream> = gates.collect::<Result<_, _>>()?;

        // Input structs.
        let inputs_struct = self.inputs.tokens(
            "Per-step inputs of the model (the INS solution and friends), in SI units.",
            real,
        );
        let snapshot_impl = self.snapshot_impl();
        let meas_structs = self.meas_structs.iter().map(|(kind, s)| {
            s.tokens(
                &format!("Inputs supplied with each `{kind}` measurement."),
                real,
            )
        });
        let init_structs = self.init_structs.iter().map(|(&bi, s)| {
            s.tokens(
                &format!(
                    "Inputs of the map-building initialisation of a `{}` slot.",
                    model.slots[bi].slot
                ),
                real,
            )
        });
        let meas_structs: Vec<TokenStream> = meas_structs.collect();
        let init_structs: Vec<TokenStream> = init_structs.collect();

        // Methods.
        let mut stats = CodeStats {
            states: self.synthesis.n,
            cov_entries: self.layout.len(),
            functions: Vec::new(),
            compact: self.compact.is_some(),
            grouped_states: self.grouped_states.len(),
            trig_memos: 0,
        };
        let mut methods = Vec::new();
        let mut innovation_forms = Vec::new();
        if let Some(c) = self.compact {
            let compact = self.compact_methods(c)?;
            methods = compact.methods;
            stats.functions = compact.stats;
            innovation_forms = compact.innovation_forms;
        }
        for f in self
            .synthesis
            .functions
            .iter()
            .filter(|_| self.compact.is_none())
        {
            let method = self.method(f, false)?;
            stats.functions.push((
                method.name.to_string(),
                method.body.operations,
                method.body.fused,
            ));
            methods.push(self.method_tokens(&method));
            // Non-slot measurements also get an innovation form (the runtime predicts
            // pseudoranges in f64, which an f32 filter could not do accurately).
            if let FunctionKind::Update { measurement } = f.kind {
                if model.measurements[measurement].slot.is_none() {
                    if let Ok(method) = self.method(f, true) {
                        stats.functions.push((
                            method.name.to_string(),
                            method.body.operations,
                            method.body.fused,
                        ));
                        methods.push(self.method_tokens(&method));
                        innovation_forms.push(f.name.clone());
                    }
                }
            }
        }
        let dispatchers = self.slot_dispatchers()?;
        if !self
            .synthesis
            .functions
            .iter()
            .any(|f| f.kind == FunctionKind::Predict)
        {
            return Err(CodegenError::MissingFunction {
                name: "predict".into(),
            });
        }

        // Trait impls.
        let mut traits = vec!["ErrorStateFilter".to_owned()];
        let ins = self.ins_impl();
        if !ins.is_empty() {
            traits.push("InsErrorFilter".into());
        }
        let gnss = self.gnss_impl(&innovation_forms);
        if !gnss.is_empty() {
            traits.push("GnssFilter".into());
        }
        let landmark = self.landmark_impl();
        let integrity = self.integrity_const()?;
        if !landmark.is_empty() {
            traits.push("LandmarkFilter".into());
        }
        // Lints that straight-line generated code trips by its nature: functions of thousands
        // of lines, constants printed with every digit the model gave (some close to pi),
        // `t[k] = t[k] op v` from reusing temporary slots, and `x * -1.0` when a product
        // with a negative constant is emitted as it is.
        let lints = quote!(#[allow(clippy::too_many_lines, clippy::excessive_precision, clippy::approx_constant, clippy::unreadable_literal, clippy::neg_multiply, clippy::assign_op_pattern)]);

        let packed_use = if self.compact.is_some() {
            quote!(
                use nav_runtime::packed;
            )
        } else {
            TokenStream::new()
        };
        // The compact form holds accepted covariance downdates and applies them in one pass
        // (nav_runtime::packed::Pending): every reader of P sees them.
        let (held_const, pending_field, pending_init, packed_covariance, covariance_entry) = if self
            .compact
            .is_some()
        {
            let k = lit(self.held_downdates);
            let g = lit(self.grouped_states.len());
            let grouped = self.grouped_states.iter().map(|&i| lit(i));
            let names = self
                .grouped_states
                .iter()
                .filter_map(|&i| self.model.states.get(i))
                .map(|s| format!("`{}`", s.name))
                .collect::<Vec<_>>()
                .join(", ");
            let grouped_doc = doc_text(&if self.grouped_states.is_empty() {
                "States of the grouped measurements: none (grouping needs the measurements outside landmark slots to depend on at most 8 states, at most half of the filter's, and fewer than `HELD_DOWNDATES`).".to_owned()
            } else {
                format!("States the measurements outside landmark slots depend on ({names}): their updates, one after another, are held as one block of rank `N_GROUPED` (`nav_runtime::packed::gated_update_grouped`), so a run of them (a GNSS epoch, say) subtracts at most `N_GROUPED` rank-one terms from P instead of one per scalar.")
            });
            (
                quote! {
                    /// Scalar covariance downdates the filter holds before one pass over P
                    /// applies them (target profile's `held_downdates`).
                    pub const HELD_DOWNDATES: usize = #k;
                    /// Number of grouped states (see [`GROUPED_STATES`]).
                    pub const N_GROUPED: usize = #g;
                    #[doc = #grouped_doc]
                    pub const GROUPED_STATES: [u16; N_GROUPED] = [#(#grouped),*];
                },
                quote!(pending: packed::Pending<Real, N_STATES, HELD_DOWNDATES, N_GROUPED>,),
                quote!(, pending: packed::Pending::new()),
                quote! {
                    /// The packed covariance (see [`cov_index`]), with the held downdates
                    /// applied.
                    pub fn packed_covariance(&self) -> [Real; N_COV] {
                        let mut p = self.p;
                        self.pending.apply(&mut p);
                        p
                    }
                },
                quote!(Some(self.pending.entry(&self.p, i, j))),
            )
        } else {
            (
                TokenStream::new(),
                TokenStream::new(),
                TokenStream::new(),
                quote! {
                    /// The packed covariance (see [`cov_index`]).
                    pub const fn packed_covariance(&self) -> [Real; N_COV] {
                        self.p
                    }
                },
                quote!(Some(cov_index(i, j).and_then(|k| self.p.get(k).copied()).unwrap_or(#zero))),
            )
        };
        // The sine and cosine memos the methods use (already emitted: the set is complete).
        let memos = self.trig_memos.borrow().clone();
        stats.trig_memos = memos.len();
        let memo_fields = memos.iter().map(|name| {
            let doc = doc_text(&format!(
                "Sine and cosine of the last `inputs.{}` the updates took them of (a cache: equality ignores it).",
                name.trim_start_matches("sin_cos_")
            ));
            let field = ident(name);
            quote!(#[doc = #doc] #field: nav_runtime::math::SinCosMemo<Real>,)
        });
        let memo_inits: Vec<TokenStream> = memos
            .iter()
            .map(|name| {
                let field = ident(name);
                quote!(, #field: nav_runtime::math::SinCosMemo::new())
            })
            .collect();
        let (error_state, state_i, clear_step, settle_state) = if self.compact.is_some() {
            (
                self.state_vector(),
                self.state_read(&quote!(i)),
                quote!(self.pending.clear_state_step();),
                quote! {
                    fn settle_state(&mut self) {
                        self.pending.settle(&mut self.x);
                    }
                },
            )
        } else {
            (
                self.state_vector(),
                self.state_read(&quote!(i)),
                TokenStream::new(),
                TokenStream::new(),
            )
        };
        let items = quote! {
            use nav_runtime::filter::{ErrorStateFilter, FilterError, Outcome};
            #packed_use
            #[allow(unused_imports)]
            use nav_runtime::filter::{GnssFilter, InsErrorFilter, LandmarkFilter, NavSnapshot};

            /// The scalar type of this filter (per target profile).
            pub type Real = #real;
            /// Number of error states.
            pub const N_STATES: usize = #n;
            /// State names, in state-vector order.
            pub const STATE_NAMES: [&str; N_STATES] = [#(#names),*];
            /// Number of stored covariance entries (structural nonzeros of the upper triangle).
            pub const N_COV: usize = #np;
            /// Largest time step `predict` accepts, seconds.
            pub const MAX_DT: Real = #max_dt_lit;
            /// Packed covariance map: row `i`'s stored entries are
            /// `COV_ROW_START[i]..COV_ROW_START[i + 1]` of the packed array.
            pub const COV_ROW_START: [u16; N_STATES + 1] = [#(#row_start),*];
            /// Packed covariance map: the column of each stored entry (ascending within a row).
            pub const COV_COLS: [u16; N_COV] = [#(#cols),*];
            /// The initial covariance (diagonal, from the model's initial sigmas), packed.
            #lints
            pub const INITIAL_P: [Real; N_COV] = [#(#initial),*];

            #integrity

            /// Named indices of the error states.
            pub mod idx {
                #(#idx_items)*
            }

            /// Gate thresholds on the normalised innovation squared, per measurement.
            pub mod gate {
                #(#gates)*
            }

            /// Packed index of covariance entry (i, j) in either order; `None` when the entry is
            /// structurally zero (never stored) or out of range.
            pub fn cov_index(i: usize, j: usize) -> Option<usize> {
                let (i, j) = if i <= j { (i, j) } else { (j, i) };
                let start = usize::from(*COV_ROW_START.get(i)?);
                let end = usize::from(*COV_ROW_START.get(i.checked_add(1)?)?);
                let row = COV_COLS.get(start..end)?;
                let j = u16::try_from(j).ok()?;
                row.binary_search(&j).ok().map(|k| start + k)
            }

            #inputs_struct
            #snapshot_impl
            #(#meas_structs)*
            #(#init_structs)*

            #held_const
            /// The error-state Kalman filter: the error state and the packed covariance.
            #[derive(Clone, Debug, PartialEq)]
            pub struct Filter {
                x: [Real; N_STATES],
                p: [Real; N_COV],
                #pending_field
                #(#memo_fields)*
            }

            impl Default for Filter {
                fn default() -> Self {
                    Self::new()
                }
            }

            #lints
            impl Filter {
                /// A filter at zero error with the model's initial covariance.
                pub const fn new() -> Self {
                    Self { x: [#zero; N_STATES], p: INITIAL_P #pending_init #(#memo_inits)* }
                }
                /// A filter with the given error state and packed covariance (see [`cov_index`]).
                pub const fn from_parts(x: [Real; N_STATES], p: [Real; N_COV]) -> Self {
                    Self { x, p #pending_init #(#memo_inits)* }
                }
                /// The error state.
                pub fn error_state(&self) -> [Real; N_STATES] {
                    #error_state
                }
                #packed_covariance
                #(#methods)*
                #dispatchers
            }

            impl ErrorStateFilter for Filter {
                type Real = Real;
                type Inputs = Inputs;
                const N_STATES: usize = N_STATES;
                const STATE_NAMES: &'static [&'static str] = &STATE_NAMES;
                fn predict(&mut self, inputs: &Inputs, dt: Real) -> Result<(), FilterError> {
                    Filter::predict(self, inputs, dt)
                }
                fn state(&self, i: usize) -> Option<Real> {
                    (i < N_STATES).then(|| #state_i)
                }
                fn covariance(&self, i: usize, j: usize) -> Option<Real> {
                    if i >= N_STATES || j >= N_STATES {
                        return None;
                    }
                    #covariance_entry
                }
                fn reset_state(&mut self) {
                    self.x = [#zero; N_STATES];
                    #clear_step
                }
                #settle_state
            }
            #ins
            #gnss
            #landmark
        };
        let items_text = format_items(items)?;
        let doc = self.crate_doc(target, command, &traits, &stats);
        let mut lib_rs = String::new();
        for line in doc.lines() {
            if line.is_empty() {
                lib_rs.push_str("//!\n");
            } else {
                let _ = writeln!(lib_rs, "//! {line}");
            }
        }
        lib_rs.push_str("#![no_std]\n#![forbid(unsafe_code)]\n#![deny(missing_docs)]\n\n");
        lib_rs.push_str(&items_text);
        let mut module_rs = String::new();
        let _ = writeln!(
            module_rs,
            "// Generated by navsynth: filter for model `{}`, target `{}`. Do not edit.\n// Include it as a module: `mod filter {{ include!(concat!(env!(\"OUT_DIR\"), \"/filter.rs\")); }}`.\n",
            model.name, target.name
        );
        module_rs.push_str(&items_text);
        Ok(FilterSource {
            lib_rs,
            module_rs,
            stats,
            traits,
        })
    }

    fn snapshot_impl(&self) -> TokenStream {
        // NavSnapshot's fields and shapes; `C_bn` is spelled `c_bn` there.
        const FIELDS: &[(&str, Shape)] = &[
            ("lat", Shape::Scalar),
            ("lon", Shape::Scalar),
            ("h", Shape::Scalar),
            ("v_n", Shape::Vector),
            ("c_bn", Shape::Matrix),
            ("f_b", Shape::Vector),
            ("w_b", Shape::Vector),
            ("r_e", Shape::Vector),
            ("clk", Shape::Scalar),
            ("clkd", Shape::Scalar),
        ];
        let all_known = self.inputs.fields.iter().all(|(info, field)| {
            FIELDS
                .iter()
                .any(|(name, shape)| field == name && *shape == info.shape)
        });
        if !all_known {
            return TokenStream::new();
        }
        let real = &self.real_ty;
        let fields = self.inputs.fields.iter().map(|(_, f)| quote!(#f: s.#f,));
        quote! {
            impl From<&NavSnapshot<#real>> for Inputs {
                fn from(s: &NavSnapshot<#real>) -> Self {
                    Self { #(#fields)* }
                }
            }
        }
    }

    fn state_const(&self, name: &str) -> Option<TokenStream> {
        self.model.state_index(name).map(|_| {
            let c = ident(&upper(name));
            quote!(idx::#c)
        })
    }

    fn ins_impl(&self) -> TokenStream {
        const NAMES: [&str; 19] = [
            "x1", "x2", "x3", "x4", "alpha", "beta", "gamma", "dOx", "dOy", "dOz", "dKOx", "dKOy",
            "dKOz", "dnx", "dny", "dnz", "dKnx", "dKny", "dKnz",
        ];
        let Some(c) = NAMES
            .iter()
            .map(|n| self.state_const(n))
            .collect::<Option<Vec<_>>>()
        else {
            return TokenStream::new();
        };
        let real = &self.real_ty;
        let zero = self.zero();
        let v = |a: usize| {
            let (x, y, z) = (&c[a], &c[a + 1], &c[a + 2]);
            quote!(Vec3::new(x[#x], x[#y], x[#z]))
        };
        let settle = self.settle_state();
        let state = self.state_vector();
        let (p0, p1, v0, v1) = (&c[0], &c[1], &c[2], &c[3]);
        let horizontal = self.states_read(&[p0, p1, v0, v1]);
        let (att, gb, gs, ab, asf) = (v(4), v(7), v(10), v(13), v(16));
        // A model with the zero-velocity measurement (blocks/zero-velocity.ron: no inputs, the
        // two horizontal components) overrides the trait's no-op default.
        let zero_velocity = self
            .model
            .measurements
            .iter()
            .any(|m| {
                m.name == "zero_velocity" && m.slot.is_none() && m.inputs.is_empty() && m.h.len() == 2
            })
            .then(|| {
                quote! {
                    fn update_zero_velocity(&mut self, inputs: &Inputs) -> Result<Option<Outcome<#real, 2>>, FilterError> {
                        Filter::update_zero_velocity(self, inputs, [#zero; 2]).map(Some)
                    }
                }
            });
        // A model with the vertical channel (blocks/vertical-channel.ron: states x5, x6 and the
        // one-component `altimeter` measurement without inputs) overrides its defaults too.
        let altimeter = self.model.measurements.iter().any(|m| {
            m.name == "altimeter" && m.slot.is_none() && m.inputs.is_empty() && m.h.len() == 1
        });
        let vertical = match (self.state_const("x5"), self.state_const("x6")) {
            (Some(h), Some(vu)) if altimeter => {
                let vertical_errors = self.states_read(&[&h, &vu]);
                quote! {
                const VERTICAL_CHANNEL: bool = true;
                fn update_altimeter(&mut self, inputs: &Inputs, height: #real) -> Result<Option<Outcome<#real, 1>>, FilterError> {
                    Filter::update_altimeter(self, inputs, [height]).map(Some)
                }
                fn vertical_errors(&self) -> (#real, #real) {
                    let [h, vu] = #vertical_errors;
                    (h, vu)
                }
                }
            }
            _ => TokenStream::new(),
        };
        quote! {
            impl InsErrorFilter for Filter {
                fn ins_correction(&self) -> nav_runtime::ins::Correction<#real> {
                    use nav_runtime::math::Vec3;
                    let x = #state;
                    nav_runtime::ins::Correction {
                        position_east: x[#p0],
                        position_north: x[#p1],
                        velocity_east: x[#v0],
                        velocity_north: x[#v1],
                        attitude: #att,
                        gyro_bias: #gb,
                        gyro_scale: #gs,
                        accel_bias: #ab,
                        accel_scale: #asf,
                    }
                }
                fn horizontal_errors(&self) -> [#real; 4] {
                    #horizontal
                }
                fn reset_ins_errors(&mut self) {
                    #settle
                    for i in [#(#c),*] {
                        self.x[i] = #zero;
                    }
                }
                #zero_velocity
                #vertical
            }
        }
    }

    fn gnss_impl(&self, innovation_forms: &[String]) -> TokenStream {
        let (Some(clk), Some(clkd)) = (self.state_const("d_clk"), self.state_const("d_clkd"))
        else {
            return TokenStream::new();
        };
        let find = |kind: &str, inputs: &[&str]| {
            self.model.measurements.iter().find(|m| {
                m.kind == kind
                    && m.slot.is_none()
                    && m.h.len() == 1
                    && m.inputs.len() == inputs.len()
                    && m.inputs
                        .iter()
                        .zip(inputs)
                        .all(|(i, n)| i.name == *n && i.shape == Shape::Vector)
                    && innovation_forms
                        .iter()
                        .any(|f| *f == format!("update_{}", m.name))
            })
        };
        let (Some(pr), Some(prr)) = (
            find("pseudorange", &["r_sat"]),
            find("pseudorange_rate", &["r_sat", "v_sat"]),
        ) else {
            return TokenStream::new();
        };
        let (Some(pr_struct), Some(prr_struct)) = (
            self.meas_structs.get(&pr.kind),
            self.meas_structs.get(&prr.kind),
        ) else {
            return TokenStream::new();
        };
        let real = &self.real_ty;
        let zero = self.zero();
        let (clock_errors, settle) = (self.states_read(&[&clk, &clkd]), self.settle_state());
        let pr_fn = ident(&format!("update_{}_innovation", pr.name));
        let prr_fn = ident(&format!("update_{}_innovation", prr.name));
        let pr_s = &pr_struct.name;
        let prr_s = &prr_struct.name;
        let (pr_r, prr_r, prr_v) = (
            &pr_struct.fields[0].1,
            &prr_struct.fields[0].1,
            &prr_struct.fields[1].1,
        );
        quote! {
            impl GnssFilter for Filter {
                fn update_pseudorange(&mut self, inputs: &Inputs, #pr_r: [#real; 3], innovation: #real) -> Result<Outcome<#real, 1>, FilterError> {
                    self.#pr_fn(inputs, &#pr_s { #pr_r }, [innovation])
                }
                fn update_pseudorange_rate(&mut self, inputs: &Inputs, #prr_r: [#real; 3], #prr_v: [#real; 3], innovation: #real) -> Result<Outcome<#real, 1>, FilterError> {
                    self.#prr_fn(inputs, &#prr_s { #prr_r, #prr_v }, [innovation])
                }
                fn clock_errors(&self) -> (#real, #real) {
                    let [clock, drift] = #clock_errors;
                    (clock, drift)
                }
                fn reset_clock_errors(&mut self) {
                    #settle
                    self.x[#clk] = #zero;
                    self.x[#clkd] = #zero;
                }
            }
        }
    }

    /// Per slot block: `update_<kind>(slot, ..)`, `init_<slot>_map_building(slot, ..)`,
    /// `init_<slot>_map_based(slot, ..)` and `drop_<slot>(slot)` dispatching on a 0-based
    /// slot index to the per-slot methods.
    fn slot_dispatchers(&self) -> Result<TokenStream, CodegenError> {
        let real = &self.real_ty;
        let mut out = TokenStream::new();
        // Families: (dispatcher name, doc, per-slot function names in slot order, params).
        let mut families: BTreeMap<String, Family> = BTreeMap::new();
        for f in &self.synthesis.functions {
            let (family, doc, params, slot) = match f.kind {
                FunctionKind::Update { measurement } => {
                    let m = &self.model.measurements[measurement];
                    let Some(slot) = m.slot else { continue };
                    let params = Params {
                        inputs: true,
                        meas: self.meas_structs.get(&m.kind).map(|s| s.name.clone()),
                        z: Some(m.h.len()),
                        ..Params::default()
                    };
                    (format!("update_{}", m.kind), format!("Update with measurement `{}` of slot `slot` (0-based: slot 0 is the model's slot 1).", m.kind), params, slot)
                }
                FunctionKind::InitMapBuilding { block, slot } => {
                    let b = &self.model.slots[block];
                    let params = Params {
                        inputs: true,
                        init: self.init_structs.get(&block).map(|s| s.name.clone()),
                        ..Params::default()
                    };
                    (
                        format!("init_{}_map_building", b.slot),
                        "Map-building initialisation of slot `slot` (0-based).".into(),
                        params,
                        slot,
                    )
                }
                FunctionKind::InitMapBased { block, slot } => {
                    let b = &self.model.slots[block];
                    let params = Params {
                        sigma_map: true,
                        ..Params::default()
                    };
                    (
                        format!("init_{}_map_based", b.slot),
                        "Map-based initialisation of slot `slot` (0-based).".into(),
                        params,
                        slot,
                    )
                }
                FunctionKind::Drop { block, slot } => {
                    let b = &self.model.slots[block];
                    (
                        format!("drop_{}", b.slot),
                        "Forgets slot `slot` (0-based).".into(),
                        Params::default(),
                        slot,
                    )
                }
                FunctionKind::Predict => continue,
            };
            let entry = families
                .entry(family)
                .or_insert_with(|| (doc, Vec::new(), params));
            entry.1.push((slot, f.name.clone()));
        }
        for (family, (doc, mut members, params)) in families {
            members.sort();
            let mut decl = vec![quote!(slot: usize)];
            let mut args = Vec::new();
            if params.inputs {
                decl.push(quote!(inputs: &Inputs));
                args.push(quote!(inputs));
            }
            if let Some(s) = &params.meas {
                decl.push(quote!(m: &#s));
                args.push(quote!(m));
            }
            if let Some(s) = &params.init {
                decl.push(quote!(init: &#s));
                args.push(quote!(init));
            }
            if let Some(d) = params.z {
                let d = lit(d);
                decl.push(quote!(z: [#real; #d]));
                args.push(quote!(z));
            }
            if params.sigma_map {
                decl.push(quote!(sigma_map: #real));
                args.push(quote!(sigma_map));
            }
            let ret = match params.z.map(lit) {
                Some(d) => quote!(Result<Outcome<#real, #d>, FilterError>),
                None => quote!(Result<(), FilterError>),
            };
            let arms = members.iter().map(|(slot, name)| {
                let index = lit((*slot as usize).saturating_sub(1));
                let f = ident(name);
                quote!(#index => self.#f(#(#args),*),)
            });
            let name = ident(&family);
            let doc = doc_text(&doc);
            out.extend(quote! {
                #[doc = #doc]
                pub fn #name(&mut self, #(#decl),*) -> #ret {
                    match slot {
                        #(#arms)*
                        _ => Err(FilterError::BadSlot),
                    }
                }
            });
        }
        Ok(out)
    }

    /// `LandmarkFilter` when the model's landmark slots fit the trait: a slot block of kind
    /// `landmark` whose 2-component `landmark` measurement takes the single vector input `P`
    /// (the trait's `p_ref`), whose map-building initialisation takes the scalar inputs `u`,
    /// `v` (the trait's `z`) and `h_ground` (the trait's `h_ground`), optionally with
    /// `slope_e` and `slope_n` (the trait's `slope`), and whose
    /// every slot has its update, both initialisations and drop. Anything else gets no impl
    /// (the inherent methods remain).
    fn landmark_impl(&self) -> TokenStream {
        let Some((bi, block)) = self
            .model
            .slots
            .iter()
            .enumerate()
            .find(|(_, b)| b.slot == "landmark")
        else {
            return TokenStream::new();
        };
        let Some(m) = self
            .model
            .measurements
            .iter()
            .find(|m| m.kind == "landmark" && m.block == block.block && m.slot.is_some())
        else {
            return TokenStream::new();
        };
        let Some(meas) = self.meas_structs.get(&m.kind) else {
            return TokenStream::new();
        };
        let [(p_info, p_field)] = meas.fields.as_slice() else {
            return TokenStream::new();
        };
        if m.h.len() != 2 || p_info.name != "P" || p_info.shape != Shape::Vector {
            return TokenStream::new();
        }
        let Some(init_struct) = self.init_structs.get(&bi) else {
            return TokenStream::new();
        };
        let Some((init_fields, reads_slope)) = landmark_init_fields(init_struct) else {
            return TokenStream::new();
        };
        // A model without the slope inputs treats the terrain as level under each landmark.
        let slope = if reads_slope {
            quote!(slope)
        } else {
            quote!(_slope)
        };
        let has = |name: String| self.synthesis.functions.iter().any(|f| f.name == name);
        let complete = (1..=block.count).all(|k| {
            has(format!("update_{}_{k}", m.kind))
                && has(format!("init_{}_{k}_map_building", block.slot))
                && has(format!("init_{}_{k}_map_based", block.slot))
                && has(format!("drop_{}_{k}", block.slot))
        });
        if block.count == 0 || !complete {
            return TokenStream::new();
        }
        let real = &self.real_ty;
        let slots = lit(block.count as usize);
        let meas_name = &meas.name;
        let init_name = &init_struct.name;
        quote! {
            impl LandmarkFilter for Filter {
                const SLOTS: usize = #slots;
                fn update_landmark(&mut self, slot: usize, inputs: &Inputs, p_ref: [#real; 3], z: [#real; 2]) -> Result<Outcome<#real, 2>, FilterError> {
                    Filter::update_landmark(self, slot, inputs, &#meas_name { #p_field: p_ref }, z)
                }
                fn init_landmark_map_building(&mut self, slot: usize, inputs: &Inputs, z: [#real; 2], h_ground: #real, #slope: [#real; 2]) -> Result<(), FilterError> {
                    Filter::init_landmark_map_building(self, slot, inputs, &#init_name { #(#init_fields),* })
                }
                fn init_landmark_map_based(&mut self, slot: usize, sigma_map: #real) -> Result<(), FilterError> {
                    Filter::init_landmark_map_based(self, slot, sigma_map)
                }
                fn drop_landmark(&mut self, slot: usize) -> Result<(), FilterError> {
                    Filter::drop_landmark(self, slot)
                }
            }
        }
    }

    /// `pub const INTEGRITY`: the model's integrity thresholds as nav-runtime's
    /// `IntegrityConfig`, so runtime code takes them from the model. The settings are
    /// destructured field by field: a field added to `IntegritySettings` fails to compile
    /// here, and one added to `IntegrityConfig` fails to compile in the generated crate,
    /// rather than either being silently defaulted.
    fn integrity_const(&self) -> Result<TokenStream, CodegenError> {
        let nav_model::schema::IntegritySettings {
            gnss_false_alarm,
            gnss_min_satellites,
            missed_detection,
            landmark_min_track,
            landmark_max_reject_share,
            horizontal_alert_limit_m,
            gate_reject_share_alarm,
            landmark_min_used,
            landmark_window,
            landmark_ground_sigma_m,
            landmark_false_alarm,
        } = &self.model.integrity;
        // The config's reals are f64 on every target (they are thresholds, not filter math).
        let real = |v: f64| RealKind::F64.literal(v).map(|l| l.standalone());
        let count = |v: u32| proc_macro2::Literal::u32_unsuffixed(v);
        let (gnss_false_alarm, missed_detection, landmark_max_reject_share) = (
            real(*gnss_false_alarm)?,
            real(*missed_detection)?,
            real(*landmark_max_reject_share)?,
        );
        let (horizontal_alert_limit_m, gate_reject_share_alarm) = (
            real(*horizontal_alert_limit_m)?,
            real(*gate_reject_share_alarm)?,
        );
        let (landmark_ground_sigma_m, landmark_false_alarm) = (
            real(*landmark_ground_sigma_m)?,
            real(*landmark_false_alarm)?,
        );
        let (gnss_min_satellites, landmark_min_track, landmark_min_used, landmark_window) = (
            count(*gnss_min_satellites),
            count(*landmark_min_track),
            count(*landmark_min_used),
            count(*landmark_window),
        );
        let doc = doc_text(&format!(
            "Integrity-monitoring thresholds of model `{}` (its `integrity` settings), for nav-runtime's RAIM, gate and landmark monitors.",
            self.model.name
        ));
        Ok(quote! {
            #[doc = #doc]
            pub const INTEGRITY: nav_runtime::integrity::IntegrityConfig = nav_runtime::integrity::IntegrityConfig {
                gnss_false_alarm: #gnss_false_alarm,
                gnss_min_satellites: #gnss_min_satellites,
                missed_detection: #missed_detection,
                horizontal_alert_limit_m: #horizontal_alert_limit_m,
                gate_reject_share_alarm: #gate_reject_share_alarm,
                landmark_min_track: #landmark_min_track,
                landmark_max_reject_share: #landmark_max_reject_share,
                landmark_min_used: #landmark_min_used,
                landmark_window: #landmark_window,
                landmark_ground_sigma_m: #landmark_ground_sigma_m,
                landmark_false_alarm: #landmark_false_alarm,
            };
        })
    }

    fn crate_doc(
        &self,
        target: &Target,
        command: &str,
        traits: &[String],
        stats: &CodeStats,
    ) -> String {
        let model = self.model;
        let n = self.synthesis.n;
        let mut d = String::new();
        let _ = writeln!(
            d,
            "# Error-state Kalman filter for model `{}`, target `{}`",
            model.name, target.name
        );
        let _ = writeln!(d);
        let _ = writeln!(d, "{}", model.doc);
        let _ = writeln!(d);
        let _ = writeln!(
            d,
            "Generated by navsynth (`{command}`); do not edit. Scalar type `{}`; {} error states; {} of the {} entries of the upper triangle of P are stored ({}). Implements: {}.",
            match self.real {
                RealKind::F32 => "f32",
                RealKind::F64 => "f64",
            },
            n,
            stats.cov_entries,
            n * (n + 1) / 2,
            if stats.compact {
                "the compact form stores the full triangle"
            } else {
                "the rest are structurally zero"
            },
            traits.join(", ")
        );
        let _ = writeln!(d);
        let _ = writeln!(d, "{}", code_form(stats.compact));
        let _ = writeln!(d);
        let _ = writeln!(d, "| index | state | unit | block | initial sigma |");
        let _ = writeln!(d, "|---|---|---|---|---|");
        for s in &model.states {
            let _ = writeln!(
                d,
                "| {} | `{}` | {} | {} | {:e} |",
                s.index,
                s.name,
                if s.unit.is_empty() { "1" } else { &s.unit },
                s.block,
                s.sigma
            );
        }
        d
    }
}

/// One sentence on the code form, for the crate doc and README.
pub(crate) fn code_form(compact: bool) -> &'static str {
    if compact {
        "Code form: compact. The model-specific arithmetic (Phi, Qd, the H rows and predicted measurements, the slot initialisation Jacobian) is straight-line code; the covariance algebra runs in the loops of `nav_runtime::packed` over the packed triangle; identical landmark slots share one function, which the per-slot methods call."
    } else {
        "Code form: unrolled. Every function is straight-line code over the structural nonzeros of P only."
    }
}

/// The field initialisers of a landmark init-input struct from the trait's `z`, `h_ground`
/// and `slope`, and whether the model reads the slope: its inputs must be the scalars `u`,
/// `v` and `h_ground`, optionally with both `slope_e` and `slope_n` (any order); `None` for
/// any other input set.
fn landmark_init_fields(init: &InputStruct) -> Option<(Vec<TokenStream>, bool)> {
    let mut seen = [false; 5];
    let mut fields = Vec::new();
    for (info, field) in &init.fields {
        if info.shape != Shape::Scalar {
            return None;
        }
        let (k, value) = match info.name.as_str() {
            "u" => (0, quote!(z[0])),
            "v" => (1, quote!(z[1])),
            "h_ground" => (2, quote!(h_ground)),
            "slope_e" => (3, quote!(slope[0])),
            "slope_n" => (4, quote!(slope[1])),
            _ => return None,
        };
        if std::mem::replace(&mut seen[k], true) {
            return None;
        }
        // Shorthand when the field is spelled like the value (clippy: redundant_field_names).
        fields.push(if *field == value.to_string() {
            quote!(#field)
        } else {
            quote!(#field: #value)
        });
    }
    let required = seen[..3].iter().all(|s| *s);
    (required && seen[3] == seen[4]).then_some((fields, seen[3]))
}

fn group_doc(model: &Model, group: usize) -> String {
    model
        .groups
        .get(group)
        .map(|g| g.doc.lines().next().unwrap_or("").trim().to_owned())
        .filter(|d| !d.is_empty())
        .unwrap_or_else(|| "error state".into())
}

/// Formats items with prettyplease.
fn format_items(items: TokenStream) -> Result<String, CodegenError> {
    let file: syn::File = syn::parse2(items).map_err(|e| CodegenError::Internal {
        message: format!("generated code does not parse: {e}"),
    })?;
    Ok(prettyplease::unparse(&file))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn init_struct(inputs: &[(&str, Shape)]) -> InputStruct {
        let inputs: Vec<InputInfo> = inputs
            .iter()
            .map(|(name, shape)| InputInfo {
                name: (*name).into(),
                shape: *shape,
                unit: String::new(),
                doc: String::new(),
                block: "landmarks".into(),
            })
            .collect();
        InputStruct::new("LandmarkInitInputs", &inputs).unwrap()
    }

    fn fields(inputs: &[(&str, Shape)]) -> Option<(Vec<String>, bool)> {
        landmark_init_fields(&init_struct(inputs)).map(|(f, slope)| {
            let f = f.iter().map(|t| t.to_string().replace(' ', "")).collect();
            (f, slope)
        })
    }

    /// The scalars u, v, h_ground (any order), optionally with both slope_e and slope_n, map
    /// onto the trait's `z`, `h_ground` and `slope`; any other input set means no trait impl.
    #[test]
    fn only_the_u_v_h_ground_init_fits_the_trait() {
        use Shape::{Scalar, Vector};
        assert_eq!(
            fields(&[("u", Scalar), ("v", Scalar), ("h_ground", Scalar)]),
            Some((
                vec!["u:z[0]".into(), "v:z[1]".into(), "h_ground".into()],
                false
            ))
        );
        assert_eq!(
            fields(&[("h_ground", Scalar), ("v", Scalar), ("u", Scalar)]),
            Some((
                vec!["h_ground".into(), "v:z[1]".into(), "u:z[0]".into()],
                false
            ))
        );
        assert_eq!(
            fields(&[
                ("u", Scalar),
                ("slope_n", Scalar),
                ("v", Scalar),
                ("h_ground", Scalar),
                ("slope_e", Scalar),
            ]),
            Some((
                vec![
                    "u:z[0]".into(),
                    "slope_n:slope[1]".into(),
                    "v:z[1]".into(),
                    "h_ground".into(),
                    "slope_e:slope[0]".into(),
                ],
                true
            ))
        );
        for other in [
            &[
                ("u", Scalar),
                ("v", Scalar),
                ("h_ground", Scalar),
                ("slope_e", Scalar),
            ][..],
            &[
                ("u", Scalar),
                ("v", Scalar),
                ("slope_e", Scalar),
                ("slope_n", Scalar),
            ][..],
            &[("u", Scalar), ("v", Scalar)][..],
            &[("u", Scalar), ("v", Scalar), ("depth", Scalar)][..],
            &[
                ("u", Scalar),
                ("v", Scalar),
                ("h_ground", Scalar),
                ("w", Scalar),
            ][..],
            &[("u", Scalar), ("v", Scalar), ("h_ground", Vector)][..],
            &[][..],
        ] {
            assert_eq!(fields(other), None, "{other:?}");
        }
    }
}
