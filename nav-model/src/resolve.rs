//! Loading and checking: read a model file and its includes, flatten the blocks, replicate slot
//! blocks, parse and shape-check every expression, and report every problem with its place.
//!
//! Scoping rules (documented in `docs/model-format.md`):
//! - parameters and inputs are global, whichever block declares them;
//! - states, noises, definitions, truths and measurements of an ordinary block are global;
//! - those of a slot block (`slot: "landmark"`) are local to that block: its expressions use the
//!   bare names, and each slot's copy gets the suffix `_1` .. `_n`;
//! - measurement inputs and measurement definitions are local to their measurement.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;
use std::sync::Arc;

use statrs::distribution::{ChiSquared, ContinuousCDF};

use crate::diagnostic::{did_you_mean, Diagnostic, Diagnostics};
use crate::expr::{self, Expr, Shape, Value};
pub use crate::load::{parse_ron, ron_options};
use crate::load::{LoadedBlock, Loader};
use crate::model::*;
use crate::schema::{self, Block, Gate, IntegritySettings, ModelFile, NoiseModel, ShapeName};
use crate::source::{Loc, SourceFile, Text};
use crate::units;

/// Largest number of slots a block may be repeated: 64 landmark slots already make a
/// 213-state filter with 22,791 packed covariance entries, far past any microcontroller's budget.
pub const MAX_REPEAT: u32 = 64;

/// Load, check and resolve a model file.
pub fn load_model(path: impl AsRef<Path>) -> Result<Model, Diagnostics> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| {
        Diagnostic::new(
            "model::unreadable",
            format!("cannot read model file `{}`: {e}", path.display()),
        )
        .help("check the path; models ship in models/ (e.g. models/tactical.ron)")
    })?;
    load_model_str(&path.display().to_string(), path, &text)
}

/// Load a model from its text; `path` is where its includes are resolved from.
pub fn load_model_str(name: &str, path: &Path, text: &str) -> Result<Model, Diagnostics> {
    let file = SourceFile::new(name, path, text);
    let mut diags = Diagnostics::default();
    let model_file: ModelFile = parse_ron(&file, &mut diags).ok_or_else(|| diags.clone())?;
    let mut loader = Loader::default();
    for inc in &model_file.includes {
        loader.include(&file, inc, 0, &mut vec![], &mut diags);
    }
    if !diags.is_empty() {
        return Err(diags);
    }
    let model = Resolver::new(&model_file, &file, loader.blocks, &mut diags).run();
    match model {
        Some(m) if diags.is_empty() => Ok(m),
        _ => Err(diags),
    }
}

/// What a name stands for while checking.
#[derive(Clone, Debug)]
enum Sym {
    Parameter,
    Input(Shape),
    StateGroup(Shape),
    StateComponent,
    Noise(Shape),
    Definition,
}

/// A declared name in a scope, with where it was declared.
#[derive(Clone)]
struct Decl {
    sym: Sym,
    loc: Option<Loc>,
}

/// A parsed named expression waiting for its shape.
struct PendingDef {
    name: String,
    expr: Expr,
    text: Text,
    offset: usize,
    kind: DefinitionKind,
    doc: String,
    block: String,
}

struct Resolver<'a> {
    model_file: &'a ModelFile,
    top: &'a Arc<SourceFile>,
    blocks: Vec<LoadedBlock>,
    diags: &'a mut Diagnostics,
    globals: BTreeMap<String, Decl>,
    shapes: HashMap<String, Shape>,
    params: Vec<ParameterInfo>,
    param_values: HashMap<String, f64>,
}

impl<'a> Resolver<'a> {
    fn new(
        model_file: &'a ModelFile,
        top: &'a Arc<SourceFile>,
        blocks: Vec<LoadedBlock>,
        diags: &'a mut Diagnostics,
    ) -> Self {
        Self {
            model_file,
            top,
            blocks,
            diags,
            globals: BTreeMap::new(),
            shapes: HashMap::new(),
            params: vec![],
            param_values: HashMap::new(),
        }
    }

    fn run(mut self) -> Option<Model> {
        self.check_block_names();
        self.declare_parameters();
        self.declare_inputs();
        // Global declarations of ordinary blocks; slot blocks get their own scopes later.
        let blocks = std::mem::take(&mut self.blocks);
        for b in blocks.iter().filter(|b| b.block.slot.is_none()) {
            let mut scope = std::mem::take(&mut self.globals);
            declare_block_locals(&b.block, &mut scope, &BTreeMap::new(), self.diags);
            self.globals = scope;
        }
        if !self.diags.is_empty() {
            return None;
        }
        for (name, d) in &self.globals {
            if let Some(s) = fixed_shape(&d.sym) {
                self.shapes.insert(name.clone(), s);
            }
        }
        // Global definitions and truths (from ordinary blocks), in dependency order.
        let global_pending: Vec<PendingDef> = blocks
            .iter()
            .filter(|b| b.block.slot.is_none())
            .flat_map(|b| self.parse_definitions(&b.block))
            .collect();
        let globals = self.globals.clone();
        let global_defs = self.order_and_shape(global_pending, &globals, &mut HashMap::new());
        let mut shapes = self.shapes.clone();
        for d in &global_defs {
            shapes.insert(d.name.clone(), d.shape);
        }
        self.shapes = shapes;

        let mut out = ModelBuilder::default();
        out.definitions.extend(global_defs);
        for b in &blocks {
            self.resolve_block(b, &mut out);
        }
        self.blocks = blocks;
        if !self.diags.is_empty() {
            return None;
        }
        self.check_settings();
        if !self.diags.is_empty() {
            return None;
        }
        let mf = self.model_file;
        Some(Model {
            name: mf.name.value.clone(),
            doc: mf.doc.as_ref().map(|d| d.value.clone()).unwrap_or_default(),
            parameters: self.params,
            inputs: out_inputs(&self.blocks, &self.shapes),
            definitions: out.definitions,
            states: out.states,
            groups: out.groups,
            noises: out.noises,
            measurements: out.measurements,
            slots: out.slots,
            filter: mf.filter.clone(),
            integrity: mf.integrity.clone(),
        })
    }

    fn check_block_names(&mut self) {
        let mut seen: HashMap<String, Option<Loc>> = HashMap::new();
        for b in &self.blocks {
            let name = b.block.name.value.clone();
            if let Some(first) = seen.get(&name) {
                self.diags.push(
                    Diagnostic::new(
                        "model::duplicate-block",
                        format!("two blocks are named `{name}`"),
                    )
                    .at(b.block.name.loc())
                    .related(first.clone(), "first block of that name")
                    .help("rename one of the blocks: block names label the state table"),
                );
            } else {
                seen.insert(name, b.block.name.loc());
            }
        }
    }

    fn declare(&mut self, name: &Text, sym: Sym) {
        declare_into(&mut self.globals, name, sym, self.diags);
    }

    fn declare_parameters(&mut self) {
        let mut settings: HashMap<&str, &schema::Setting> = HashMap::new();
        for s in &self.model_file.set {
            if let Some(prev) = settings.insert(s.name.as_str(), s) {
                self.diags.push(
                    Diagnostic::new(
                        "model::duplicate-setting",
                        format!("parameter `{}` is set twice", s.name),
                    )
                    .at(s.name.loc())
                    .related(prev.name.loc(), "first set here")
                    .help("keep one `Set` per parameter"),
                );
            }
        }
        let blocks = std::mem::take(&mut self.blocks);
        for b in &blocks {
            for p in &b.block.parameters {
                self.declare(&p.name, Sym::Parameter);
                let setting = settings.get(p.name.as_str());
                let (value, unit, loc, source) = match setting {
                    Some(s) => (
                        Some(s.value),
                        s.unit.as_ref(),
                        s.name.loc(),
                        s.source.as_ref().or(p.source.as_ref()),
                    ),
                    None => (p.value, p.unit.as_ref(), p.name.loc(), p.source.as_ref()),
                };
                let Some(value) = value else {
                    self.diags.push(
                        Diagnostic::new(
                            "model::parameter-unset",
                            format!("parameter `{}` has no value", p.name),
                        )
                        .at(p.name.loc())
                        .help(format!(
                            "set it in the model: `Set(name: \"{}\", value: ..., unit: \"...\")`",
                            p.name
                        )),
                    );
                    continue;
                };
                let unit_text = unit.map(|u| u.as_str()).unwrap_or("");
                let factor = match units::si_factor(unit_text) {
                    Ok(f) => f,
                    Err(e) => {
                        self.diags.push(
                            Diagnostic::new(
                                "model::bad-unit",
                                format!("bad unit `{unit_text}`: {e}"),
                            )
                            .at(unit.and_then(|u| u.loc()).or(loc.clone())),
                        );
                        continue;
                    }
                };
                if !value.is_finite() {
                    self.diags.push(
                        Diagnostic::new(
                            "model::bad-value",
                            format!("parameter `{}` is not a finite number", p.name),
                        )
                        .at(loc.clone()),
                    );
                    continue;
                }
                let si = value * factor;
                self.param_values.insert(p.name.value.clone(), si);
                self.params.push(ParameterInfo {
                    name: p.name.value.clone(),
                    value: si,
                    written: if unit_text.is_empty() {
                        format!("{value:?}")
                    } else {
                        format!("{value:?} {unit_text}")
                    },
                    doc: opt(&p.doc),
                    source: source.map(|s| s.value.clone()).unwrap_or_default(),
                    block: b.block.name.value.clone(),
                    loc,
                });
            }
        }
        self.blocks = blocks;
        for s in &self.model_file.set {
            if !self.globals.contains_key(s.name.as_str()) {
                let names: Vec<&str> = self.globals.keys().map(String::as_str).collect();
                let mut d = Diagnostic::new(
                    "model::unknown-parameter",
                    format!("`{}` is not a parameter of any included block", s.name),
                )
                .at(s.name.loc());
                if let Some(m) = did_you_mean(s.name.as_str(), names) {
                    d = d.help(format!("did you mean `{m}`?"));
                }
                self.diags.push(d);
            }
        }
        let _ = self.top;
    }

    fn declare_inputs(&mut self) {
        let blocks = std::mem::take(&mut self.blocks);
        for b in &blocks {
            for i in &b.block.inputs {
                self.declare(&i.name, Sym::Input(shape_of(i.shape)));
            }
        }
        self.blocks = blocks;
    }

    fn check_settings(&mut self) {
        let f = &self.model_file.filter;
        if !(f.rate_hz.is_finite() && f.rate_hz > 0.0 && f.rate_hz <= 1000.0) {
            self.diags.push(
                Diagnostic::new(
                    "model::bad-rate",
                    format!("filter rate {} Hz is out of range", f.rate_hz),
                )
                .at(self.model_file.name.loc())
                .help("set `filter: (rate_hz: 10.0)` with a rate in (0, 1000] Hz"),
            );
        }
        self.check_integrity();
    }

    /// Check the integrity settings against exactly the ranges the runtime's
    /// `IntegrityConfig::validate` accepts, so that a model that loads never emits an
    /// `INTEGRITY` constant the runtime refuses. One diagnostic per offending field, at the
    /// field's value when it is written in the model file.
    fn check_integrity(&mut self) {
        let i = &self.model_file.integrity;
        let d = IntegritySettings::default();
        let ratios = [
            (
                "gnss_false_alarm",
                i.gnss_false_alarm,
                d.gnss_false_alarm,
                RatioRange::Probability,
            ),
            (
                "missed_detection",
                i.missed_detection,
                d.missed_detection,
                RatioRange::Probability,
            ),
            (
                "landmark_false_alarm",
                i.landmark_false_alarm,
                d.landmark_false_alarm,
                RatioRange::Probability,
            ),
            (
                "landmark_max_reject_share",
                i.landmark_max_reject_share,
                d.landmark_max_reject_share,
                RatioRange::Share,
            ),
            (
                "gate_reject_share_alarm",
                i.gate_reject_share_alarm,
                d.gate_reject_share_alarm,
                RatioRange::Share,
            ),
            (
                "horizontal_alert_limit_m",
                i.horizontal_alert_limit_m,
                d.horizontal_alert_limit_m,
                RatioRange::Positive,
            ),
            (
                "landmark_ground_sigma_m",
                i.landmark_ground_sigma_m,
                d.landmark_ground_sigma_m,
                RatioRange::Positive,
            ),
        ];
        // (field, value, least allowed, default, why the least).
        let counts = [
            ("gnss_min_satellites", i.gnss_min_satellites, 5, d.gnss_min_satellites,
             "fault exclusion needs one satellite more than the four unknowns (position and clock)"),
            ("landmark_min_track", i.landmark_min_track, 1, d.landmark_min_track,
             "a track must have been seen before it is used"),
            ("landmark_window", i.landmark_window, 3, d.landmark_window,
             "the moving-object test fits a velocity to the track, which needs three frames"),
        ];
        let mut found = Vec::new();
        for (field, value, default, range) in ratios {
            if !range.allows(value) {
                let range = range.text();
                found.push((
                    field,
                    format!("integrity setting `{field}` is {value:?}; it must lie in {range}"),
                    format!("set `integrity: ({field}: {default:?})` (the default) or another value in {range}"),
                ));
            }
        }
        for (field, value, least, default, why) in counts {
            if value < least {
                found.push((
                    field,
                    format!("integrity setting `{field}` is {value}; it must be at least {least}"),
                    format!("{why}: set `integrity: ({field}: {default})` (the default) or any value >= {least}"),
                ));
            }
        }
        let model_loc = self.model_file.name.loc();
        for (field, message, help) in found {
            let loc = integrity_field_loc(model_loc.as_ref(), field).or_else(|| model_loc.clone());
            self.diags.push(
                Diagnostic::new("model::bad-integrity", message)
                    .at(loc)
                    .help(help),
            );
        }
    }

    /// Parse a block's definitions and truths.
    fn parse_definitions(&mut self, block: &Block) -> Vec<PendingDef> {
        let mut out = vec![];
        for d in &block.definitions {
            if let Some((name, expr, offset)) = self.parse_named(d) {
                out.push(PendingDef {
                    name,
                    expr,
                    text: d.clone(),
                    offset,
                    kind: DefinitionKind::Plain,
                    doc: String::new(),
                    block: block.name.value.clone(),
                });
            }
        }
        for t in &block.truth {
            if let Some(expr) = self.parse_expr(&t.expr, 0) {
                out.push(PendingDef {
                    name: t.name.value.clone(),
                    expr,
                    text: t.expr.clone(),
                    offset: 0,
                    kind: DefinitionKind::Truth {
                        nominal: t.nominal.value.clone(),
                    },
                    doc: opt(&t.doc),
                    block: block.name.value.clone(),
                });
            }
        }
        out
    }

    /// Parse `"name = expression"`.
    fn parse_named(&mut self, text: &Text) -> Option<(String, Expr, usize)> {
        let s = text.as_str();
        let Some(eq) = s.find('=') else {
            self.diags.push(
                Diagnostic::new(
                    "model::definition-form",
                    "a definition must read `name = expression`",
                )
                .at(text.loc())
                .help("for example \"A = C1 * C * M\""),
            );
            return None;
        };
        let name = s[..eq].trim();
        if !is_identifier(name) {
            self.diags.push(
                Diagnostic::new(
                    "model::definition-name",
                    format!("`{name}` is not a valid name"),
                )
                .at(text.sub_loc(0, eq))
                .help("names start with a letter or `_` and contain letters, digits and `_`"),
            );
            return None;
        }
        let expr = self.parse_expr(text, eq + 1)?;
        Some((name.to_string(), expr, eq + 1))
    }

    /// Parse the expression in `text[offset..]`.
    fn parse_expr(&mut self, text: &Text, offset: usize) -> Option<Expr> {
        match expr::parse(&text.as_str()[offset..]) {
            Ok(e) => Some(e),
            Err(e) => {
                self.push_expr_error(text, offset, &e, "model::expression");
                None
            }
        }
    }

    fn push_expr_error(
        &mut self,
        text: &Text,
        offset: usize,
        e: &expr::ExprError,
        code: &'static str,
    ) {
        let mut d = Diagnostic::new(code, e.message.clone())
            .at(text.sub_loc(offset + e.span.start, offset + e.span.end.max(e.span.start)));
        if let Some(h) = &e.help {
            d = d.help(h.clone());
        }
        self.diags.push(d);
    }

    /// Order definitions by dependency (reporting cycles), then shape-check them in that order.
    fn order_and_shape(
        &mut self,
        pending: Vec<PendingDef>,
        scope: &BTreeMap<String, Decl>,
        extra_shapes: &mut HashMap<String, Shape>,
    ) -> Vec<Definition> {
        // Duplicates among the definitions themselves and against the scope.
        let mut index: HashMap<String, usize> = HashMap::new();
        let mut keep = vec![];
        for (i, p) in pending.iter().enumerate() {
            if let Some(&j) = index.get(&p.name) {
                self.diags.push(
                    Diagnostic::new(
                        "model::duplicate-name",
                        format!("`{}` is defined twice", p.name),
                    )
                    .at(p.text.sub_loc(0, p.text.value.len()))
                    .related(pending[j].text.loc(), "first definition")
                    .help("rename one of them"),
                );
                continue;
            }
            if let Some(d) = scope.get(&p.name) {
                if !matches!(d.sym, Sym::Definition) {
                    self.diags.push(
                        Diagnostic::new(
                            "model::duplicate-name",
                            format!("`{}` is already declared", p.name),
                        )
                        .at(p.text.loc())
                        .related(d.loc.clone(), "declared here")
                        .help("rename the definition"),
                    );
                    continue;
                }
            }
            index.insert(p.name.clone(), i);
            keep.push(i);
        }
        // Depth-first topological order; a back edge is a cycle.
        let mut state = vec![0u8; pending.len()]; // 0 new, 1 on stack, 2 done
        let mut order = vec![];
        let mut reported = false;
        for &i in &keep {
            self.visit(
                i,
                &pending,
                &index,
                &mut state,
                &mut order,
                &mut vec![],
                &mut reported,
            );
        }
        let mut out = vec![];
        let mut shapes = extra_shapes.clone();
        for i in order {
            let p = &pending[i];
            let visible = |n: &str| {
                scope.contains_key(n)
                    || index.contains_key(n)
                    || shapes.contains_key(n)
                    || self.shapes.contains_key(n)
            };
            let names = || all_names(scope, &index, &shapes, &self.shapes);
            let visible_ok = {
                let v = &visible;
                let c = &names;
                // Re-borrow self mutably only for reporting.
                let unknown: Vec<(String, expr::Span)> = p
                    .expr
                    .symbols()
                    .into_iter()
                    .filter(|(n, _)| !v(n))
                    .map(|(n, s)| (n.to_string(), s))
                    .collect();
                let cands = c();
                for (n, span) in &unknown {
                    let mut d =
                        Diagnostic::new("model::unknown-symbol", format!("unknown symbol `{n}`"))
                            .at(p.text.sub_loc(p.offset + span.start, p.offset + span.end))
                            .label("not declared");
                    d = match did_you_mean(n, cands.iter().map(String::as_str)) {
                        Some(m) => d.help(format!("did you mean `{m}`?")),
                        None => {
                            d.help("declare it as a parameter, input, state, noise or definition")
                        }
                    };
                    self.diags.push(d);
                }
                unknown.is_empty()
            };
            if !visible_ok {
                continue;
            }
            let lookup = |n: &str| {
                shapes
                    .get(n)
                    .copied()
                    .or_else(|| self.shapes.get(n).copied())
            };
            if uses_failed(&p.expr, &lookup) {
                // A definition it uses was already reported; say nothing more.
                continue;
            }
            match p.expr.shape(&lookup) {
                Ok(shape) => {
                    if let DefinitionKind::Truth { nominal } = &p.kind {
                        match self.shapes.get(nominal.as_str()).copied() {
                            Some(ns) if matches!(scope.get(nominal.as_str()).map(|d| &d.sym), Some(Sym::Input(_))) => {
                                if ns != shape {
                                    self.diags.push(
                                        Diagnostic::new(
                                            "model::truth-shape",
                                            format!(
                                                "true `{}` is a {shape} but its nominal `{nominal}` is a {ns}",
                                                p.name
                                            ),
                                        )
                                        .at(p.text.loc())
                                        .help("a true quantity has the shape of the nominal it corrects"),
                                    );
                                }
                            }
                            _ => self.diags.push(
                                Diagnostic::new(
                                    "model::truth-nominal",
                                    format!("the nominal `{nominal}` of `{}` is not an input", p.name),
                                )
                                .at(p.text.loc())
                                .help("`nominal` names the input the runtime supplies (the INS's value)"),
                            ),
                        }
                    }
                    shapes.insert(p.name.clone(), shape);
                    out.push(Definition {
                        name: p.name.clone(),
                        expr: p.expr.clone(),
                        shape,
                        kind: p.kind.clone(),
                        block: p.block.clone(),
                        doc: p.doc.clone(),
                    });
                }
                Err(e) => self.push_expr_error(&p.text, p.offset, &e, "model::shape"),
            }
        }
        *extra_shapes = shapes;
        out
    }

    #[allow(clippy::too_many_arguments)]
    fn visit(
        &mut self,
        i: usize,
        pending: &[PendingDef],
        index: &HashMap<String, usize>,
        state: &mut [u8],
        order: &mut Vec<usize>,
        path: &mut Vec<usize>,
        reported: &mut bool,
    ) -> bool {
        match state[i] {
            2 => return true,
            1 => {
                if !*reported {
                    *reported = true;
                    let start = path.iter().position(|&p| p == i).unwrap_or(0);
                    let mut names: Vec<&str> = path[start..]
                        .iter()
                        .map(|&p| pending[p].name.as_str())
                        .collect();
                    names.push(&pending[i].name);
                    self.diags.push(
                        Diagnostic::new(
                            "model::cyclic-definition",
                            format!("cyclic definition: {}", names.join(" -> ")),
                        )
                        .at(pending[i].text.loc())
                        .help("a definition may use only definitions that do not use it back"),
                    );
                }
                return false;
            }
            _ => {}
        }
        state[i] = 1;
        path.push(i);
        let mut ok = true;
        for (name, _) in pending[i].expr.symbols() {
            if let Some(&j) = index.get(name) {
                if j == i {
                    if !*reported {
                        *reported = true;
                        self.diags.push(
                            Diagnostic::new(
                                "model::cyclic-definition",
                                format!("`{name}` is defined in terms of itself"),
                            )
                            .at(pending[i].text.loc())
                            .help("a definition may not use its own name"),
                        );
                    }
                    ok = false;
                    continue;
                }
                ok &= self.visit(j, pending, index, state, order, path, reported);
            }
        }
        path.pop();
        state[i] = 2;
        if ok {
            order.push(i);
        }
        ok
    }

    /// Resolve one block's states, noises and measurements (and, for a slot block, its local
    /// definitions), appending them to the model, replicated per slot.
    fn resolve_block(&mut self, lb: &LoadedBlock, out: &mut ModelBuilder) {
        let block = &lb.block;
        let block_name = block.name.value.clone();
        let is_slot = block.slot.is_some();
        // The block's scope: globals, plus its own locals for a slot block.
        let mut scope = self.globals.clone();
        let mut local_names: BTreeMap<String, Decl> = BTreeMap::new();
        if is_slot {
            declare_block_locals(block, &mut local_names, &self.globals, self.diags);
            for (k, v) in &local_names {
                scope.insert(k.clone(), v.clone());
            }
        }
        let mut shapes = HashMap::new();
        for (name, d) in &local_names {
            if let Some(s) = fixed_shape(&d.sym) {
                shapes.insert(name.clone(), s);
            }
        }
        let local_defs = if is_slot {
            let pending = self.parse_definitions(block);
            self.order_and_shape(pending, &scope, &mut shapes)
        } else {
            vec![]
        };
        // States.
        struct GroupDraft {
            name: String,
            shape: Shape,
            components: Vec<String>,
            unit: String,
            sigma: Vec<f64>,
            dynamics: Expr,
            noise: Option<(String, Shape, f64)>,
            doc: String,
        }
        let mut drafts = vec![];
        for st in &block.states {
            let shape = if st.components.is_empty() {
                Shape::Scalar
            } else {
                Shape::Vector
            };
            if !st.components.is_empty() && st.components.len() != 3 {
                self.diags.push(
                    Diagnostic::new(
                        "model::components",
                        format!("state group `{}` has {} components", st.name, st.components.len()),
                    )
                    .at(st.name.loc())
                    .help("a group has exactly three components (a 3-vector), or none (a scalar state)"),
                );
                continue;
            }
            let components: Vec<String> = if st.components.is_empty() {
                vec![st.name.value.clone()]
            } else {
                st.components.iter().map(|c| c.value.clone()).collect()
            };
            let sigma = self.constant(&st.sigma, shape, "initial sigma", Positivity::Positive);
            let dyn_text = st.dynamics.clone();
            let user_dyn = match &dyn_text {
                Some(t) => {
                    let Some((e, s)) = self.checked_expr(t, &scope, &shapes) else {
                        continue;
                    };
                    if s != shape {
                        self.diags.push(
                            Diagnostic::new(
                                "model::shape",
                                format!(
                                    "dynamics of `{}` is a {s}, but the state is a {shape}",
                                    st.name
                                ),
                            )
                            .at(t.loc())
                            .help("the time derivative has the shape of its state"),
                        );
                        continue;
                    }
                    Some(e)
                }
                None => None,
            };
            // The noise model adds its terms to the dynamics.
            let mut text = user_dyn
                .as_ref()
                .map(|e| format!("({e})"))
                .unwrap_or_default();
            let mut noise = None;
            let wname = format!("w_{}", st.name);
            match &st.noise {
                NoiseModel::None => {}
                NoiseModel::White { density } => {
                    let d = self.constant(
                        density,
                        Shape::Scalar,
                        "noise density",
                        Positivity::NonNegative,
                    );
                    noise = d.map(|d| (wname.clone(), shape, d[0]));
                }
                NoiseModel::RandomWalk { density } => {
                    if user_dyn.is_some() {
                        self.diags.push(
                            Diagnostic::new(
                                "model::random-walk-dynamics",
                                format!("`{}` is a random walk but also has dynamics", st.name),
                            )
                            .at(dyn_text.as_ref().and_then(|t| t.loc()))
                            .help("drop `dynamics`, or use `White(density: ...)` noise"),
                        );
                    }
                    let d = self.constant(
                        density,
                        Shape::Scalar,
                        "noise density",
                        Positivity::NonNegative,
                    );
                    noise = d.map(|d| (wname.clone(), shape, d[0]));
                }
                NoiseModel::GaussMarkov { sigma, tau } => {
                    let s = self.constant(
                        sigma,
                        Shape::Scalar,
                        "Gauss-Markov sigma",
                        Positivity::Positive,
                    );
                    let t =
                        self.constant(tau, Shape::Scalar, "correlation time", Positivity::Positive);
                    if let (Some(s), Some(t)) = (s, t) {
                        let tau = t[0];
                        if !text.is_empty() {
                            text.push_str(" - ");
                        } else {
                            text.push('-');
                        }
                        text.push_str(&format!("{} / {}", st.name, fmt_num(tau)));
                        noise = Some((wname.clone(), shape, s[0] * (2.0 / tau).sqrt()));
                    }
                }
            }
            if noise.is_some() {
                if !text.is_empty() {
                    text.push_str(" + ");
                }
                text.push_str(&wname);
            }
            if text.is_empty() {
                text = match shape {
                    Shape::Scalar => "0".into(),
                    _ => "[0, 0, 0]".into(),
                };
            }
            let dynamics = match expr::parse(&text) {
                Ok(e) => e,
                Err(e) => {
                    self.diags.push(Diagnostic::new(
                        "model::internal",
                        format!(
                            "composed dynamics `{text}` of `{}` failed to parse: {}",
                            st.name, e.message
                        ),
                    ));
                    continue;
                }
            };
            let Some(sigma) = sigma else { continue };
            drafts.push(GroupDraft {
                name: st.name.value.clone(),
                shape,
                components,
                unit: st.unit.value.clone(),
                sigma,
                dynamics,
                noise,
                doc: opt(&st.doc),
            });
        }
        // Named noises.
        let mut named_noises = vec![];
        for n in &block.noises {
            let shape = shape_of(n.shape);
            if let Some(d) = self.constant(
                &n.density,
                Shape::Scalar,
                "noise density",
                Positivity::NonNegative,
            ) {
                named_noises.push((n.name.value.clone(), shape, d[0]));
            }
        }
        // Measurements.
        struct MeasDraft {
            name: String,
            doc: String,
            inputs: Vec<InputInfo>,
            defs: Vec<Definition>,
            h: Vec<Expr>,
            components: Vec<String>,
            sigma: Vec<f64>,
            gate: GateInfo,
        }
        let mut meas = vec![];
        for m in &block.measurements {
            let (mscope, mshapes, inputs, defs) =
                self.local_scope(&scope, &shapes, &m.inputs, &m.definitions, &block_name);
            if m.h.is_empty() {
                self.diags.push(
                    Diagnostic::new(
                        "model::no-components",
                        format!("measurement `{}` has no `h`", m.name),
                    )
                    .at(m.name.loc())
                    .help("give the measured value(s): h: [\"norm(r_sat - r_t) + clk_t\"]"),
                );
                continue;
            }
            let mut h = vec![];
            let mut ok = true;
            for t in &m.h {
                match self.checked_expr(t, &mscope, &mshapes) {
                    Some((e, Shape::Scalar)) => h.push(e),
                    Some((_, s)) => {
                        ok = false;
                        self.diags.push(
                            Diagnostic::new("model::shape", format!("a measurement component must be a scalar, this is a {s}"))
                                .at(t.loc())
                                .help("list one scalar expression per component, e.g. h: [\"q[0] / q[2]\", \"q[1] / q[2]\"]"),
                        )
                    }
                    None => ok = false,
                }
            }
            if !ok {
                continue;
            }
            let dim = h.len();
            let components: Vec<String> = if m.components.is_empty() {
                if dim == 1 {
                    vec![m.name.value.clone()]
                } else {
                    (0..dim).map(|k| format!("{}_{k}", m.name)).collect()
                }
            } else if m.components.len() == dim {
                m.components.iter().map(|c| c.value.clone()).collect()
            } else {
                self.diags.push(
                    Diagnostic::new(
                        "model::components",
                        format!(
                            "measurement `{}` names {} components but has {dim}",
                            m.name,
                            m.components.len()
                        ),
                    )
                    .at(m.name.loc()),
                );
                continue;
            };
            let mut sigma = vec![];
            if m.sigma.len() != 1 && m.sigma.len() != dim {
                self.diags.push(
                    Diagnostic::new(
                        "model::sigma-count",
                        format!(
                            "measurement `{}` has {dim} components but {} sigmas",
                            m.name,
                            m.sigma.len()
                        ),
                    )
                    .at(m.name.loc())
                    .help("give one sigma for all components, or one per component"),
                );
                continue;
            }
            for s in &m.sigma {
                if let Some(v) =
                    self.constant(s, Shape::Scalar, "measurement sigma", Positivity::Positive)
                {
                    sigma.push(v[0]);
                }
            }
            if sigma.len() != m.sigma.len() {
                continue;
            }
            if sigma.len() == 1 {
                sigma = vec![sigma[0]; dim];
            }
            let gate = match m.gate {
                Gate::None => GateInfo {
                    threshold: f64::INFINITY,
                    dof: dim,
                    false_alarm: None,
                },
                Gate::ChiSquare(t) if t.is_finite() && t > 0.0 => GateInfo {
                    threshold: t,
                    dof: dim,
                    false_alarm: None,
                },
                Gate::FalseAlarm(p) if p.is_finite() && p > 0.0 && p < 1.0 => {
                    let chi = ChiSquared::new(dim as f64).map(|c| c.inverse_cdf(1.0 - p));
                    match chi {
                        Ok(t) => GateInfo {
                            threshold: t,
                            dof: dim,
                            false_alarm: Some(p),
                        },
                        Err(_) => continue,
                    }
                }
                ref g => {
                    self.diags.push(
                        Diagnostic::new(
                            "model::bad-gate",
                            format!("gate {g:?} of `{}` is out of range", m.name),
                        )
                        .at(m.name.loc())
                        .help("use ChiSquare(threshold > 0) or FalseAlarm(probability in (0, 1))"),
                    );
                    continue;
                }
            };
            meas.push(MeasDraft {
                name: m.name.value.clone(),
                doc: opt(&m.doc),
                inputs,
                defs,
                h,
                components,
                sigma,
                gate,
            });
        }
        // Slot initialisation (map-building).
        let mut init_draft: Option<SlotInitInfo> = None;
        if let Some(init) = &block.init {
            if !is_slot {
                self.diags.push(
                    Diagnostic::new("model::init-not-slot", format!("block `{}` has `init` but no `slot`", block.name))
                        .at(block.name.loc())
                        .help("only slot blocks are initialised per slot; add `slot: \"...\"` or remove `init`"),
                );
            }
            let (iscope, ishapes, inputs, defs) = self.local_scope(
                &scope,
                &shapes,
                &init.inputs,
                &init.definitions,
                &block_name,
            );
            let mut noise = vec![];
            for n in &init.noise {
                match ishapes.get(n.input.as_str()) {
                    Some(Shape::Scalar) if init.inputs.iter().any(|i| i.name == n.input) => {
                        if let Some(v) = self.constant(
                            &n.sigma,
                            Shape::Scalar,
                            "initialisation noise sigma",
                            Positivity::Positive,
                        ) {
                            noise.push((n.input.value.clone(), v[0]));
                        }
                    }
                    _ => self.diags.push(
                        Diagnostic::new(
                            "model::init-noise",
                            format!("`{}` is not a scalar input of `init`", n.input),
                        )
                        .at(n.input.loc())
                        .help("list noisy scalar inputs declared under init.inputs"),
                    ),
                }
            }
            match self.checked_expr(&init.position, &iscope, &ishapes) {
                Some((e, Shape::Vector)) if states_per_slot_of(block) == 3 => {
                    init_draft = Some(SlotInitInfo {
                        inputs,
                        definitions: defs,
                        position: e,
                        noise,
                    });
                }
                Some((_, Shape::Vector)) => self.diags.push(
                    Diagnostic::new(
                        "model::init-states",
                        "`init.position` gives 3 values but the slot does not have 3 states",
                    )
                    .at(init.position.loc())
                    .help("a slot initialised from a position has one 3-vector state group"),
                ),
                Some((_, other)) => self.diags.push(
                    Diagnostic::new(
                        "model::shape",
                        format!("`init.position` is a {other}, not a 3-vector"),
                    )
                    .at(init.position.loc()),
                ),
                None => {}
            }
        }
        if !self.diags.is_empty() {
            return;
        }

        // Replicate and emit.
        let count = if is_slot { lb.repeat } else { 1 };
        let states_per_slot: usize = drafts.iter().map(|g| g.components.len()).sum();
        let first_state = out.states.len();
        let locals: HashSet<String> = local_names
            .keys()
            .cloned()
            .chain(local_defs.iter().map(|d| d.name.clone()))
            .collect();
        for k in 1..=count {
            let slot = is_slot.then_some(k);
            let rename = |n: &str| -> Option<String> {
                if slot.is_some() && locals.contains(n) {
                    Some(format!("{n}_{k}"))
                } else {
                    None
                }
            };
            let suffix = |n: &str| rename(n).unwrap_or_else(|| n.to_string());
            for d in &local_defs {
                out.definitions.push(Definition {
                    name: suffix(&d.name),
                    expr: d.expr.rename(&rename),
                    shape: d.shape,
                    kind: d.kind.clone(),
                    block: block_name.clone(),
                    doc: d.doc.clone(),
                });
            }
            for g in &drafts {
                let group = out.groups.len();
                let mut idx = vec![];
                for (c, comp) in g.components.iter().enumerate() {
                    let index = out.states.len();
                    idx.push(index);
                    out.states.push(StateInfo {
                        index,
                        name: suffix(comp),
                        unit: g.unit.clone(),
                        block: block_name.clone(),
                        slot,
                        group,
                        sigma: if g.sigma.len() == 3 {
                            g.sigma[c]
                        } else {
                            g.sigma[0]
                        },
                    });
                }
                out.groups.push(StateGroup {
                    name: suffix(&g.name),
                    shape: g.shape,
                    states: idx,
                    dynamics: g.dynamics.rename(&rename),
                    block: block_name.clone(),
                    slot,
                    doc: g.doc.clone(),
                });
                if let Some((w, shape, density)) = &g.noise {
                    out.noises.push(NoiseInput {
                        name: if slot.is_some() {
                            format!("{w}_{k}")
                        } else {
                            w.clone()
                        },
                        shape: *shape,
                        density: *density,
                        block: block_name.clone(),
                    });
                }
            }
            for (w, shape, density) in &named_noises {
                out.noises.push(NoiseInput {
                    name: suffix(w),
                    shape: *shape,
                    density: *density,
                    block: block_name.clone(),
                });
            }
            for m in &meas {
                let mlocal: HashSet<&str> = m
                    .inputs
                    .iter()
                    .map(|i| i.name.as_str())
                    .chain(m.defs.iter().map(|d| d.name.as_str()))
                    .collect();
                let mrename = |n: &str| if mlocal.contains(n) { None } else { rename(n) };
                out.measurements.push(MeasurementInfo {
                    name: if slot.is_some() {
                        format!("{}_{k}", m.name)
                    } else {
                        m.name.clone()
                    },
                    kind: m.name.clone(),
                    doc: m.doc.clone(),
                    block: block_name.clone(),
                    slot,
                    inputs: m.inputs.clone(),
                    definitions: m
                        .defs
                        .iter()
                        .map(|d| Definition {
                            expr: d.expr.rename(&mrename),
                            ..d.clone()
                        })
                        .collect(),
                    h: m.h.iter().map(|e| e.rename(&mrename)).collect(),
                    components: m.components.clone(),
                    sigma: m.sigma.clone(),
                    gate: m.gate.clone(),
                    states: vec![],
                });
            }
        }
        if let (true, Some(slot)) = (is_slot, &block.slot) {
            let unused_sigma = drafts.iter().flat_map(|g| {
                (0..g.components.len()).map(move |c| {
                    if g.sigma.len() == 3 {
                        g.sigma[c]
                    } else {
                        g.sigma[0]
                    }
                })
            });
            out.slots.push(SlotBlock {
                block: block_name.clone(),
                slot: slot.value.clone(),
                count,
                states_per_slot,
                first_state,
                init: init_draft,
                unused_sigma: unused_sigma.collect(),
            });
        }
        // Every measurement must touch a state.
        let start = out.measurements.len() - meas.len() * count as usize;
        for mi in start..out.measurements.len() {
            let states = measurement_states(
                &out.measurements[mi],
                &out.definitions,
                &out.states,
                &out.groups,
            );
            if states.is_empty() {
                let m = &block.measurements[(mi - start) % meas.len()];
                self.diags.push(
                    Diagnostic::new(
                        "model::measurement-touches-no-state",
                        format!("measurement `{}` does not depend on any error state", m.name),
                    )
                    .at(m.name.loc())
                    .help("write h as the physical function of the TRUE quantities (truth entries such as `r_t`), not the nominal inputs"),
                );
            }
            out.measurements[mi].states = states;
        }
        // Definitions/truth names of a slot block must not collide with globals (checked by
        // order_and_shape against `scope`).
    }

    /// Parse and check one expression of a block: every symbol visible in `scope` / `shapes`
    /// (or the globals), none a definition that already failed, and a shape. Every problem is
    /// reported; `None` means it was (or, for a failed dependency, already had been).
    fn checked_expr(
        &mut self,
        text: &Text,
        scope: &BTreeMap<String, Decl>,
        shapes: &HashMap<String, Shape>,
    ) -> Option<(Expr, Shape)> {
        let e = self.parse_expr(text, 0)?;
        let vis = |n: &str| {
            scope.contains_key(n) || shapes.contains_key(n) || self.shapes.contains_key(n)
        };
        let cands = || {
            scope
                .keys()
                .cloned()
                .chain(shapes.keys().cloned())
                .collect::<Vec<_>>()
        };
        let unknown = unknown_symbols(&e, text, 0, &vis, &cands);
        if !unknown.is_empty() {
            unknown.into_iter().for_each(|d| self.diags.push(d));
            return None;
        }
        let lookup = |n: &str| {
            shapes
                .get(n)
                .copied()
                .or_else(|| self.shapes.get(n).copied())
        };
        if uses_failed(&e, &lookup) {
            return None;
        }
        match e.shape(&lookup) {
            Ok(s) => Some((e, s)),
            Err(err) => {
                self.push_expr_error(text, 0, &err, "model::shape");
                None
            }
        }
    }

    /// The scope of a measurement or a slot initialisation: the block's scope plus its own
    /// inputs and definitions (checked and in dependency order).
    #[allow(clippy::type_complexity)]
    fn local_scope(
        &mut self,
        scope: &BTreeMap<String, Decl>,
        shapes: &HashMap<String, Shape>,
        inputs: &[schema::Input],
        definitions: &[Text],
        block_name: &str,
    ) -> (
        BTreeMap<String, Decl>,
        HashMap<String, Shape>,
        Vec<InputInfo>,
        Vec<Definition>,
    ) {
        let mut lscope = scope.clone();
        let mut lshapes = shapes.clone();
        let mut infos = vec![];
        for i in inputs {
            declare_into(
                &mut lscope,
                &i.name,
                Sym::Input(shape_of(i.shape)),
                self.diags,
            );
            lshapes.insert(i.name.value.clone(), shape_of(i.shape));
            infos.push(InputInfo {
                name: i.name.value.clone(),
                shape: shape_of(i.shape),
                unit: opt(&i.unit),
                doc: opt(&i.doc),
                block: block_name.to_string(),
            });
        }
        for d in definitions {
            if let Some(eq) = d.as_str().find('=') {
                let name = d.as_str()[..eq].trim();
                if is_identifier(name) {
                    declare_into(
                        &mut lscope,
                        &d.with_value(name),
                        Sym::Definition,
                        self.diags,
                    );
                }
            }
        }
        let mut pending = vec![];
        for d in definitions {
            if let Some((name, expr, offset)) = self.parse_named(d) {
                pending.push(PendingDef {
                    name,
                    expr,
                    text: d.clone(),
                    offset,
                    kind: DefinitionKind::Plain,
                    doc: String::new(),
                    block: block_name.to_string(),
                });
            }
        }
        let defs = self.order_and_shape(pending, &lscope, &mut lshapes);
        (lscope, lshapes, infos, defs)
    }

    /// Evaluate a constant expression (parameters and numbers only) of the given shape.
    fn constant(
        &mut self,
        text: &Text,
        shape: Shape,
        what: &str,
        positivity: Positivity,
    ) -> Option<Vec<f64>> {
        let e = self.parse_expr(text, 0)?;
        let mut ok = true;
        for (name, span) in e.symbols() {
            if !self.param_values.contains_key(name) {
                ok = false;
                let params: Vec<&str> = self.param_values.keys().map(String::as_str).collect();
                let mut d = Diagnostic::new(
                    "model::not-constant",
                    format!("the {what} may use only parameters and numbers, and `{name}` is not a parameter"),
                )
                .at(text.sub_loc(span.start, span.end));
                if let Some(m) = did_you_mean(name, params) {
                    d = d.help(format!("did you mean `{m}`?"));
                } else {
                    d = d.help("declare it under `parameters`");
                }
                self.diags.push(d);
            }
        }
        if !ok {
            return None;
        }
        let lookup = |n: &str| self.param_values.get(n).map(|v| Value::Scalar(*v));
        let value = match e.eval(&lookup) {
            Ok(v) => v,
            Err(err) => {
                self.push_expr_error(text, 0, &err, "model::expression");
                return None;
            }
        };
        let values: Vec<f64> = match (value, shape) {
            (Value::Scalar(v), _) => vec![v],
            (Value::Vector(v), Shape::Vector) => v.to_vec(),
            (other, _) => {
                self.diags.push(
                    Diagnostic::new(
                        "model::shape",
                        format!(
                            "the {what} must be a scalar{}, not {}",
                            if shape == Shape::Vector {
                                " or a 3-vector"
                            } else {
                                ""
                            },
                            value_shape(&other)
                        ),
                    )
                    .at(text.loc()),
                );
                return None;
            }
        };
        for v in &values {
            let good = v.is_finite()
                && match positivity {
                    Positivity::Positive => *v > 0.0,
                    Positivity::NonNegative => *v >= 0.0,
                };
            if !good {
                let want = match positivity {
                    Positivity::Positive => "positive",
                    Positivity::NonNegative => "zero or positive",
                };
                let origins: Vec<String> = e
                    .symbols()
                    .iter()
                    .filter_map(|(n, _)| self.params.iter().find(|p| p.name == *n))
                    .map(|p| {
                        let at = p
                            .loc
                            .as_ref()
                            .map(|l| format!(" at {}", l.display()))
                            .unwrap_or_default();
                        format!("`{}` = {}{at}", p.name, p.written)
                    })
                    .collect();
                let mut help = format!(
                    "use a {want} value (standard deviations and densities are magnitudes)"
                );
                if !origins.is_empty() {
                    help.push_str("; its value comes from ");
                    help.push_str(&origins.join(", "));
                }
                self.diags.push(
                    Diagnostic::new(
                        "model::bad-sigma",
                        format!("the {what} `{text}` is {v}; it must be {want} and finite"),
                    )
                    .at(text.loc())
                    .help(help),
                );
                return None;
            }
        }
        Some(values)
    }
}

#[derive(Clone, Copy)]
enum Positivity {
    Positive,
    NonNegative,
}

#[derive(Default)]
struct ModelBuilder {
    definitions: Vec<Definition>,
    states: Vec<StateInfo>,
    groups: Vec<StateGroup>,
    noises: Vec<NoiseInput>,
    measurements: Vec<MeasurementInfo>,
    slots: Vec<SlotBlock>,
}

/// Declare a block's own names (states, components, noises, definition and truth names are
/// declared later by the definition pass) into `scope`, checking against `outer` too.
fn declare_block_locals(
    block: &Block,
    scope: &mut BTreeMap<String, Decl>,
    outer: &BTreeMap<String, Decl>,
    diags: &mut Diagnostics,
) {
    let check_outer = |name: &Text, diags: &mut Diagnostics| -> bool {
        if let Some(d) = outer.get(name.as_str()) {
            diags.push(
                Diagnostic::new(
                    "model::duplicate-name",
                    format!("`{name}` is already declared"),
                )
                .at(name.loc())
                .related(d.loc.clone(), "declared here")
                .help("choose another name"),
            );
            return false;
        }
        true
    };
    for st in &block.states {
        let shape = if st.components.is_empty() {
            Shape::Scalar
        } else {
            Shape::Vector
        };
        if check_outer(&st.name, diags) {
            declare_into(scope, &st.name, Sym::StateGroup(shape), diags);
        }
        for c in &st.components {
            if check_outer(c, diags) {
                declare_into(scope, c, Sym::StateComponent, diags);
            }
        }
    }
    for n in &block.noises {
        if check_outer(&n.name, diags) {
            declare_into(scope, &n.name, Sym::Noise(shape_of(n.shape)), diags);
        }
    }
    for st in &block.states {
        if !matches!(st.noise, NoiseModel::None) {
            let w = st.name.with_value(format!("w_{}", st.name));
            declare_into(
                scope,
                &w,
                Sym::Noise(if st.components.is_empty() {
                    Shape::Scalar
                } else {
                    Shape::Vector
                }),
                diags,
            );
        }
    }
    for d in &block.definitions {
        if let Some(eq) = d.as_str().find('=') {
            let name = d.as_str()[..eq].trim();
            if is_identifier(name) {
                let t = d.with_value(name);
                if check_outer(&t, diags) {
                    declare_into(scope, &t, Sym::Definition, diags);
                }
            }
        }
    }
    for t in &block.truth {
        if check_outer(&t.name, diags) {
            declare_into(scope, &t.name, Sym::Definition, diags);
        }
    }
    for m in &block.measurements {
        let mname = m.name.with_value(format!("measurement {}", m.name));
        declare_into(scope, &mname, Sym::Definition, diags);
    }
}

fn declare_into(
    scope: &mut BTreeMap<String, Decl>,
    name: &Text,
    sym: Sym,
    diags: &mut Diagnostics,
) {
    if !name.as_str().starts_with("measurement ") && !is_identifier(name.as_str()) {
        diags.push(
            Diagnostic::new("model::bad-name", format!("`{name}` is not a valid name"))
                .at(name.loc())
                .help("names start with a letter or `_` and contain letters, digits and `_`"),
        );
        return;
    }
    if crate::expr::Func::lookup(name.as_str()).is_some() {
        diags.push(
            Diagnostic::new(
                "model::reserved-name",
                format!("`{name}` is a built-in function"),
            )
            .at(name.loc())
            .help("choose another name"),
        );
        return;
    }
    if let Some(prev) = scope.get(name.as_str()) {
        let what = if name.as_str().starts_with("measurement ") {
            "measurement name"
        } else {
            "name"
        };
        diags.push(
            Diagnostic::new(
                "model::duplicate-name",
                format!(
                    "{what} `{}` is declared twice",
                    name.as_str().trim_start_matches("measurement ")
                ),
            )
            .at(name.loc())
            .related(prev.loc.clone(), "first declared here")
            .help("every name in a model is unique; rename one of them"),
        );
        return;
    }
    scope.insert(
        name.value.clone(),
        Decl {
            sym,
            loc: name.loc(),
        },
    );
}

fn fixed_shape(sym: &Sym) -> Option<Shape> {
    match sym {
        Sym::Parameter | Sym::StateComponent => Some(Shape::Scalar),
        Sym::Input(s) | Sym::StateGroup(s) | Sym::Noise(s) => Some(*s),
        Sym::Definition => None,
    }
}

fn all_names(
    scope: &BTreeMap<String, Decl>,
    index: &HashMap<String, usize>,
    a: &HashMap<String, Shape>,
    b: &HashMap<String, Shape>,
) -> Vec<String> {
    let mut v: Vec<String> = scope
        .keys()
        .filter(|k| !k.starts_with("measurement "))
        .cloned()
        .chain(index.keys().cloned())
        .chain(a.keys().cloned())
        .chain(b.keys().cloned())
        .collect();
    v.sort();
    v.dedup();
    v
}

/// States a measurement depends on, through its definitions and the model's.
fn measurement_states(
    m: &MeasurementInfo,
    defs: &[Definition],
    states: &[StateInfo],
    groups: &[StateGroup],
) -> Vec<usize> {
    let by_name: HashMap<&str, &Definition> = defs
        .iter()
        .chain(m.definitions.iter())
        .map(|d| (d.name.as_str(), d))
        .collect();
    let mut state_of: HashMap<&str, Vec<usize>> = HashMap::new();
    for s in states {
        state_of.entry(s.name.as_str()).or_default().push(s.index);
    }
    for g in groups {
        state_of
            .entry(g.name.as_str())
            .or_default()
            .extend(g.states.iter().copied());
    }
    let mut found = std::collections::BTreeSet::new();
    let mut seen = HashSet::new();
    let mut stack: Vec<&Expr> = m.h.iter().collect();
    while let Some(e) = stack.pop() {
        for (name, _) in e.symbols() {
            if !seen.insert(name.to_string()) {
                continue;
            }
            if let Some(ix) = state_of.get(name) {
                found.extend(ix.iter().copied());
            } else if let Some(d) = by_name.get(name) {
                stack.push(&d.expr);
            }
        }
    }
    found.into_iter().collect()
}

fn out_inputs(blocks: &[LoadedBlock], _shapes: &HashMap<String, Shape>) -> Vec<InputInfo> {
    blocks
        .iter()
        .flat_map(|b| {
            b.block.inputs.iter().map(|i| InputInfo {
                name: i.name.value.clone(),
                shape: shape_of(i.shape),
                unit: opt(&i.unit),
                doc: opt(&i.doc),
                block: b.block.name.value.clone(),
            })
        })
        .collect()
}

fn shape_of(s: ShapeName) -> Shape {
    match s {
        ShapeName::Scalar => Shape::Scalar,
        ShapeName::Vector => Shape::Vector,
        ShapeName::Matrix => Shape::Matrix,
    }
}

fn value_shape(v: &Value) -> &'static str {
    match v {
        Value::Scalar(_) => "a scalar",
        Value::Vector(_) => "a 3-vector",
        Value::Matrix(_) => "a 3x3 matrix",
    }
}

fn opt(t: &Option<Text>) -> String {
    t.as_ref().map(|t| t.value.clone()).unwrap_or_default()
}

fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// A number in a form the expression parser reads back exactly.
fn fmt_num(v: f64) -> String {
    let s = format!("{v:?}");
    if s.contains('e') || s.contains('.') {
        s
    } else {
        format!("{s}.0")
    }
}

/// Diagnostics for every symbol of `expr` not visible in its scope, with a suggestion.
fn unknown_symbols(
    expr: &Expr,
    text: &Text,
    offset: usize,
    visible: &dyn Fn(&str) -> bool,
    candidates: &dyn Fn() -> Vec<String>,
) -> Vec<Diagnostic> {
    let mut out = vec![];
    for (name, span) in expr.symbols() {
        if visible(name) {
            continue;
        }
        let cands = candidates();
        let d = Diagnostic::new("model::unknown-symbol", format!("unknown symbol `{name}`"))
            .at(text.sub_loc(offset + span.start, offset + span.end))
            .label("not declared");
        out.push(match did_you_mean(name, cands.iter().map(String::as_str)) {
            Some(m) => d.help(format!("did you mean `{m}`?")),
            None => d.help("declare it as a parameter, input, state, noise or definition"),
        });
    }
    out
}

/// `true` when the expression uses a declared name that has no shape: a definition whose own
/// error was already reported. Checking further would only repeat that error.
fn uses_failed(expr: &Expr, lookup: &dyn Fn(&str) -> Option<Shape>) -> bool {
    expr.symbols().iter().any(|(n, _)| lookup(n).is_none())
}

/// Scalar states per slot of a block.
fn states_per_slot_of(block: &Block) -> usize {
    block
        .states
        .iter()
        .map(|s| {
            if s.components.is_empty() {
                1
            } else {
                s.components.len()
            }
        })
        .sum()
}

/// The value ranges of the real-valued integrity settings, as the runtime checks them.
#[derive(Clone, Copy)]
enum RatioRange {
    /// A probability of false alarm or missed detection: `(0, 0.5)` (above one half a test
    /// is worse than a coin toss, and the runtime's quantile functions refuse it).
    Probability,
    /// A share of an epoch's measurements: `[0, 1]`.
    Share,
    /// A length (alert limit, ground sigma): positive and finite.
    Positive,
}

impl RatioRange {
    /// Whether `v` is in range (NaN and infinities never are).
    fn allows(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Self::Probability => v > 0.0 && v < 0.5,
                Self::Share => (0.0..=1.0).contains(&v),
                Self::Positive => v > 0.0,
            }
    }
    /// The range as the diagnostics print it.
    fn text(self) -> &'static str {
        match self {
            Self::Probability => "(0, 0.5)",
            Self::Share => "[0, 1]",
            Self::Positive => "(0, inf) (positive and finite)",
        }
    }
}

/// Where `field: value` of the model's `integrity: (...)` section is written, found in the text
/// of the file that holds `model_loc` (the model's name). The schema keeps these settings as
/// plain numbers, which carry no position, so the diagnostic finds the value by scanning the
/// section; `None` when the field is not written there (it then has its default).
fn integrity_field_loc(model_loc: Option<&Loc>, field: &str) -> Option<Loc> {
    let file = &model_loc?.file;
    let text = file.text.as_str();
    let section = find_key(text, 0, "integrity")?;
    let open = section + text[section..].find('(')?;
    let key = find_key(text, open, field)?;
    let colon = key + text[key..].find(':')?;
    let value_start = colon + 1 + (text[colon + 1..].len() - text[colon + 1..].trim_start().len());
    let value_len = text[value_start..]
        .find(|c: char| c == ',' || c == ')' || c.is_whitespace())
        .unwrap_or(text.len() - value_start);
    Some(Loc {
        file: file.clone(),
        start: value_start,
        end: value_start + value_len.max(1).min(text.len() - value_start),
    })
}

/// Byte offset of the first `key` at or after `from` that stands as a whole identifier followed
/// (after optional whitespace) by `:`, skipping `//` comments.
fn find_key(text: &str, from: usize, key: &str) -> Option<usize> {
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let mut at = from;
    while let Some(rel) = text.get(at..)?.find(key) {
        let start = at + rel;
        let end = start + key.len();
        let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
        let in_comment = text[line_start..start].contains("//");
        let before_ok = !text[..start].chars().next_back().is_some_and(ident);
        let after = text[end..].trim_start();
        if !in_comment && before_ok && after.starts_with(':') && !text[end..].starts_with(ident) {
            return Some(start);
        }
        at = end;
    }
    None
}
