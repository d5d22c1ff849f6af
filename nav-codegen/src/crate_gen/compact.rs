//! The compact form of the generated methods (target profiles with `unroll: Compact`): the
//! model-specific arithmetic from nav-synth's compact programs stays straight-line, the
//! covariance algebra is a call into `nav_runtime::packed`, and identical landmark slots share
//! one function (the per-slot methods are one-line wrappers). On targets with an FPU the
//! predict's `Phi P Phi^T` is written out too (loops over the columns of P, Phi's nonzeros as
//! literals: see `transition_code`), as no runtime loop over sparse rows matches it there.

use std::collections::BTreeMap;

use nav_synth::compact::{Compact, CompactInit, CompactUpdate};
use nav_synth::program::Program;
use nav_synth::{FilterFunction, FunctionKind};
use proc_macro2::TokenStream;
use quote::quote;

use super::Gen;
use crate::emit::{emit, EmitSettings, EmittedBody};
use crate::layout::CovLayout;
use crate::names::{doc_text, ident, lit, upper};
use crate::CodegenError;

/// The methods of a compact filter.
pub(super) struct CompactMethods {
    /// Method items, in order.
    pub methods: Vec<TokenStream>,
    /// (name, operations, fused multiply-adds) of the straight-line part of each method.
    pub stats: Vec<(String, usize, usize)>,
    /// Update functions that also got an innovation form.
    pub innovation_forms: Vec<String>,
}

/// Where a rolled slot function finds its slot's columns: slot 1's states are
/// `first..first + per_slot`, slot `k` (0-based) is `k * per_slot` later.
#[derive(Clone, Copy)]
struct Rolled {
    first: usize,
    per_slot: usize,
    count: usize,
}

impl Rolled {
    fn in_slot_one(&self, c: usize) -> bool {
        c >= self.first && c < self.first + self.per_slot
    }
    fn in_block(&self, c: usize) -> bool {
        c >= self.first && c < self.first + self.per_slot * self.count
    }
}

/// `x <- Phi x` and `P <- Phi P Phi^T` over the packed P of `n` states, with Phi the identity
/// except rows `cp.rows` (values `phi_<row>[k]` for the row's `k`-th nonzero column).
///
/// Every row and nonzero column of Phi lies below `b` (the dynamic states; the rest, landmark
/// slots say, are constant), so:
/// - the dynamic rows' columns `b..n` (rows of the packed triangle, one column index apart)
///   become `Phi` times themselves, column by column, in place;
/// - the dynamic block `P[..b][..b]` becomes `A Phi^T` with `A = Phi P`, from a dense copy of it;
/// - everything else is unchanged.
fn transition_code(
    cp: &nav_synth::compact::CompactPredict,
    layout: &CovLayout,
    state: &dyn Fn(usize) -> TokenStream,
) -> Result<TokenStream, CodegenError> {
    let n = layout.n();
    let packed_index = |i: usize, j: usize| packed_at(layout, i, j);
    let b = cp
        .rows
        .iter()
        .zip(&cp.cols)
        .map(|(&i, cols)| cols.iter().copied().chain([i]).max().unwrap_or(i) + 1)
        .max()
        .unwrap_or(0);
    let bl = lit(b);
    let phi = |i: usize| ident(&format!("phi_{i}"));
    // sum_k phi_i[k] * v(c_k)
    let sum = |i: usize, cols: &[usize], v: &dyn Fn(usize) -> TokenStream| {
        let f = phi(i);
        let terms = cols.iter().enumerate().map(|(k, &c)| {
            let (k, v) = (lit(k), v(c));
            quote!(#f[#k] * #v)
        });
        quote!(#(#terms)+*)
    };
    let listed: Vec<(usize, &[usize])> = cp
        .rows
        .iter()
        .zip(&cp.cols)
        .map(|(&i, c)| (i, c.as_slice()))
        .collect();
    // State: every new value from the old x.
    let x_new = listed.iter().map(|&(i, cols)| {
        let v = ident(&format!("x_{i}"));
        let s = sum(i, cols, &|c| {
            let c = state(c);
            quote!(self.x[#c])
        });
        quote!(let #v = #s;)
    });
    let x_set = listed.iter().map(|&(i, _)| {
        let (v, il) = (ident(&format!("x_{i}")), state(i));
        quote!(self.x[#il] = #v;)
    });
    // Dense copy of the dynamic block.
    let dense_rows = (0..b)
        .map(|i| {
            let row = (0..b)
                .map(|j| packed_index(i, j).map(lit))
                .collect::<Result<Vec<_>, _>>()?;
            Ok(quote!([#(p[#row]),*]))
        })
        .collect::<Result<Vec<_>, CodegenError>>()?;
    // Columns b..n of the dynamic rows: (k, j), k < b <= j, is packed entry offset(k) + j.
    let offsets = (0..b)
        .map(|k| packed_index(k, k).map(|d| d - k))
        .collect::<Result<Vec<_>, _>>()?;
    let at_j = |k: usize| match offsets.get(k).copied().unwrap_or(0) {
        0 => quote!(j),
        o => {
            let o = lit(o);
            quote!(#o + j)
        }
    };
    let column = (0..b).map(|k| {
        let at = at_j(k);
        quote!(p[#at])
    });
    let cross = listed.iter().map(|&(i, cols)| {
        let at = at_j(i);
        let s = sum(i, cols, &|c| {
            let c = lit(c);
            quote!(c[#c])
        });
        quote!(p[#at] = #s;)
    });
    // A^T, column j of A = Phi P per entry: at[j][i] = A(i, j).
    let a_column = (0..b).map(|i| match listed.iter().find(|&&(r, _)| r == i) {
        Some(&(_, cols)) => sum(i, cols, &|c| {
            let c = lit(c);
            quote!(d[#c][j])
        }),
        None => {
            let il = lit(i);
            quote!(d[#il][j])
        }
    });
    // New (i, l), i <= l < b: (A Phi^T)(i, l).
    let block = (0..b).map(|l| {
        let ll = lit(l);
        let value = match listed.iter().find(|&&(r, _)| r == l) {
            Some(&(_, cols)) => sum(l, cols, &|c| {
                let c = lit(c);
                quote!(at[#c][i])
            }),
            None => quote!(at[#ll][i]),
        };
        if l == 0 {
            quote! {
                if i == 0 {
                    if let Some(e) = self.p.get_mut(row) {
                        *e = #value;
                    }
                }
            }
        } else {
            quote! {
                if i <= #ll {
                    if let Some(e) = self.p.get_mut(row + (#ll - i)) {
                        *e = #value;
                    }
                }
            }
        }
    });
    let starts = (0..b)
        .map(|i| packed_index(i, i).map(lit))
        .collect::<Result<Vec<_>, _>>()?;
    let nl = lit(n);
    let cross_loop = if b < n {
        quote! {
            for j in #bl..#nl {
                let c = [#(#column),*];
                #(#cross)*
            }
        }
    } else {
        TokenStream::new()
    };
    if b == 0 {
        // Phi is the identity: nothing moves.
        return Ok(TokenStream::new());
    }
    Ok(quote! {
        #(#x_new)*
        #(#x_set)*
        let p = &mut self.p;
        let d: [[Real; #bl]; #bl] = [#(#dense_rows),*];
        #cross_loop
        let at: [[Real; #bl]; #bl] = core::array::from_fn(|j| [#(#a_column),*]);
        // row: the packed index of (i, i).
        for (i, row) in [#(#starts),*].into_iter().enumerate() {
            #(#block)*
        }
    })
}

/// Packed index of `(i, j)` in `layout` (the compact form's full triangle, so every entry is
/// there; an error otherwise, not a wrong index).
fn packed_at(layout: &CovLayout, i: usize, j: usize) -> Result<usize, CodegenError> {
    layout.index(i, j).ok_or_else(|| CodegenError::Internal {
        message: format!("the compact form's covariance layout has no entry ({i}, {j})"),
    })
}

/// The same arithmetic: instructions, constants, inputs and output sources (names aside).
fn same_program(a: &Program, b: &Program) -> bool {
    a.constants == b.constants
        && a.instructions == b.instructions
        && a.inputs.len() == b.inputs.len()
        && a.inputs
            .iter()
            .zip(&b.inputs)
            .all(|(x, y)| x.name == y.name)
        && a.outputs.len() == b.outputs.len()
        && a.outputs
            .iter()
            .zip(&b.outputs)
            .all(|(x, y)| x.source == y.source)
}

impl Gen<'_> {
    /// Emits a compact program as the given kind of function, keeping the outputs `keep`
    /// says.
    fn compact_body(
        &self,
        name: &str,
        kind: FunctionKind,
        program: &Program,
        keep: impl Fn(&str) -> bool,
    ) -> Result<(EmittedBody, BTreeMap<String, TokenStream>), CodegenError> {
        let f = FilterFunction {
            name: name.to_owned(),
            kind,
            program: program.clone(),
        };
        let reads = program
            .inputs
            .iter()
            .map(|input| self.read_of(&f, &input.name))
            .collect::<Result<Vec<_>, _>>()?;
        let keep_flags: Vec<bool> = program.outputs.iter().map(|o| keep(&o.name)).collect();
        // Every compact method takes `&mut self`: sines and cosines of inputs go through
        // the filter's memos.
        let settings = EmitSettings {
            memoize_trig: true,
            ..self.settings
        };
        let body = emit(program, &reads, &keep_flags, &Default::default(), settings)?;
        self.trig_memos
            .borrow_mut()
            .extend(body.memos.iter().cloned());
        let mut values = BTreeMap::new();
        for (o, v) in program.outputs.iter().zip(&body.outputs) {
            if let Some(v) = v {
                values.insert(o.name.clone(), v.clone());
            }
        }
        Ok((body, values))
    }

    /// `let mut t = ...;` and the finiteness checks of the external inputs.
    fn compact_prologue(&self, body: &EmittedBody) -> TokenStream {
        let zero = self.zero();
        let mut out = TokenStream::new();
        if body.temporaries > 0 {
            let size = lit(body.temporaries);
            out.extend(quote!(let mut t = [#zero; #size];));
        }
        for chunk in body.external.chunks(64) {
            let mut terms = chunk.iter().map(|e| quote!(#e.is_finite()));
            if let Some(first) = terms.next() {
                out.extend(
                    quote!(if !(#first #(&& #terms)*) { return Err(FilterError::NonFinite); }),
                );
            }
        }
        out
    }

    fn value(
        values: &BTreeMap<String, TokenStream>,
        function: &str,
        name: &str,
    ) -> Result<TokenStream, CodegenError> {
        values
            .get(name)
            .cloned()
            .ok_or_else(|| CodegenError::MissingOutput {
                function: function.to_owned(),
                name: name.to_owned(),
            })
    }

    /// Everything of a compact filter.
    pub(super) fn compact_methods(&self, c: &Compact) -> Result<CompactMethods, CodegenError> {
        let mut out = CompactMethods {
            methods: Vec::new(),
            stats: Vec::new(),
            innovation_forms: Vec::new(),
        };
        self.compact_predict(c, &mut out)?;

        // Measurements: non-slot ones directly, slot families rolled when identical.
        let mut families: BTreeMap<String, Vec<(u32, usize)>> = BTreeMap::new();
        for (mi, m) in self.model.measurements.iter().enumerate() {
            match m.slot {
                Some(k) => families.entry(m.kind.clone()).or_default().push((k, mi)),
                None => {
                    let cu = self.compact_update_of(c, mi)?;
                    for innovation_form in [false, true] {
                        let name = if innovation_form {
                            format!("update_{}_innovation", m.name)
                        } else {
                            format!("update_{}", m.name)
                        };
                        let (tokens, ops, fused) =
                            self.compact_update(&name, cu, None, innovation_form, true)?;
                        out.methods.push(tokens);
                        out.stats.push((name, ops, fused));
                    }
                    out.innovation_forms.push(format!("update_{}", m.name));
                }
            }
        }
        for (kind, mut members) in families {
            members.sort_unstable();
            let rolled = self.rollable_updates(c, &members)?;
            match rolled {
                Some(r) => {
                    let (_, mi) = members[0];
                    let cu = self.compact_update_of(c, mi)?;
                    let name = format!("update_{kind}_rolled");
                    let (tokens, ops, fused) =
                        self.compact_update(&name, cu, Some(r), false, false)?;
                    out.methods.push(tokens);
                    out.stats.push((name.clone(), ops, fused));
                    let rolled_fn = ident(&name);
                    for &(k, mi) in &members {
                        let m = &self.model.measurements[mi];
                        let wrapper = ident(&format!("update_{}", m.name));
                        let meas = self
                            .meas_structs
                            .get(&m.kind)
                            .map(|s| s.name.clone())
                            .ok_or_else(|| CodegenError::Internal {
                                message: format!("no input struct for `{}`", m.kind),
                            })?;
                        let index = lit((k as usize).saturating_sub(1));
                        let real = &self.real_ty;
                        let dim = lit(m.h.len());
                        let doc = doc_text(&format!(
                            "Sequential scalar update with measurement `{}` ({}) of slot {k}, gated at `gate::{}`. A rejected or failed update changes nothing.",
                            m.name,
                            m.doc,
                            upper(&m.name)
                        ));
                        out.methods.push(quote! {
                            #[doc = #doc]
                            pub fn #wrapper(&mut self, inputs: &Inputs, m: &#meas, z: [#real; #dim]) -> Result<Outcome<#real, #dim>, FilterError> {
                                self.#rolled_fn(#index, inputs, m, z)
                            }
                        });
                    }
                }
                None => {
                    for &(_, mi) in &members {
                        let m = &self.model.measurements[mi];
                        let cu = self.compact_update_of(c, mi)?;
                        let name = format!("update_{}", m.name);
                        let (tokens, ops, fused) =
                            self.compact_update(&name, cu, None, false, true)?;
                        out.methods.push(tokens);
                        out.stats.push((name, ops, fused));
                    }
                }
            }
        }
        self.compact_slots(c, &mut out)?;
        Ok(out)
    }

    fn compact_update_of<'c>(
        &self,
        c: &'c Compact,
        mi: usize,
    ) -> Result<&'c CompactUpdate, CodegenError> {
        c.updates
            .iter()
            .find(|u| u.measurement == mi)
            .ok_or_else(|| CodegenError::Internal {
                message: format!("no compact program for measurement {mi}"),
            })
    }

    /// The slot geometry when every member of a slot family has slot 1's arithmetic with its
    /// own slot's columns, `None` when they differ (then each slot gets its own function).
    fn rollable_updates(
        &self,
        c: &Compact,
        members: &[(u32, usize)],
    ) -> Result<Option<Rolled>, CodegenError> {
        let Some(&(1, first_mi)) = members.first() else {
            return Ok(None);
        };
        let m = &self.model.measurements[first_mi];
        let Some(block) = self.model.slots.iter().find(|b| b.block == m.block) else {
            return Ok(None);
        };
        let r = Rolled {
            first: block.first_state,
            per_slot: block.states_per_slot,
            count: block.count as usize,
        };
        if members.len() != r.count {
            return Ok(None);
        }
        let one = self.compact_update_of(c, first_mi)?;
        for (k, mi) in members {
            let cu = self.compact_update_of(c, *mi)?;
            let offset = (*k as usize - 1) * r.per_slot;
            if !same_program(&one.program, &cu.program) || one.r != cu.r {
                return Ok(None);
            }
            let mapped = one.support.iter().map(|row| {
                row.iter()
                    .map(|&col| {
                        if r.in_slot_one(col) {
                            col + offset
                        } else {
                            col
                        }
                    })
                    .collect::<Vec<_>>()
            });
            if !mapped.eq(cu.support.iter().cloned()) {
                return Ok(None);
            }
            // Columns outside the slot must be outside every slot of the block.
            if one
                .support
                .iter()
                .flatten()
                .any(|&col| !r.in_slot_one(col) && r.in_block(col))
            {
                return Ok(None);
            }
        }
        Ok(Some(r))
    }

    /// The column list of a sparse row: literals, or `offset + column` for slot columns of a
    /// rolled function.
    fn cols_tokens(cols: &[usize], rolled: Option<Rolled>) -> TokenStream {
        let items = cols.iter().map(|&c| {
            let l = lit(c);
            match rolled {
                Some(r) if r.in_slot_one(c) => quote!(offset + #l),
                _ => quote!(#l),
            }
        });
        quote!([#(#items),*])
    }

    /// One update method (or its rolled form over `slot`).
    fn compact_update(
        &self,
        name: &str,
        cu: &CompactUpdate,
        rolled: Option<Rolled>,
        innovation_form: bool,
        public: bool,
    ) -> Result<(TokenStream, usize, usize), CodegenError> {
        let m = &self.model.measurements[cu.measurement];
        let real = &self.real_ty;
        let dim = cu.support.len();
        let (body, values) = self.compact_body(
            name,
            FunctionKind::Update {
                measurement: cu.measurement,
            },
            &cu.program,
            |o| !(innovation_form && o.starts_with("pred.")),
        )?;
        let prologue = self.compact_prologue(&body);
        let statements = &body.statements;
        let mut rows = Vec::new();
        let mut lets = Vec::new();
        let mut innovations = Vec::new();
        for (k, support) in cu.support.iter().enumerate() {
            let vals = support
                .iter()
                .map(|j| Self::value(&values, name, &format!("h.{k}_{j}")))
                .collect::<Result<Vec<_>, _>>()?;
            let h = ident(&format!("h_{k}"));
            let cols = ident(&format!("cols_{k}"));
            let len = lit(support.len());
            let col_list = Self::cols_tokens(support, rolled);
            lets.push(quote!(let #h: [#real; #len] = [#(#vals),*];));
            lets.push(quote!(let #cols: [u16; #len] = #col_list;));
            let r = self.real.literal(cu.r[k])?.standalone();
            rows.push(quote!(packed::ScalarMeasurement { h: packed::SparseRow { cols: &#cols, vals: &#h }, r: #r }));
            let kk = lit(k);
            if innovation_form {
                innovations.push(quote!(innovation[#kk]));
            } else {
                // `H x` of the state: the stored x and the state step a block of grouped
                // updates holds (`packed::Pending::dot_state`).
                let pred = Self::value(&values, name, &format!("pred.{k}"))?;
                innovations
                    .push(quote!(z[#kk] - #pred - self.pending.dot_state(&rows[#kk].h, &self.x)));
            }
        }
        let gate = ident(&upper(&m.name));
        let meas_param = self.meas_structs.get(&m.kind).map(|s| {
            let s = &s.name;
            if body.holders.contains("m") {
                quote!(m: &#s,)
            } else {
                quote!(_m: &#s,)
            }
        });
        let inputs_param = if body.holders.contains("inputs") {
            quote!(inputs: &Inputs,)
        } else {
            quote!(_inputs: &Inputs,)
        };
        let dl = lit(dim);
        let last = if innovation_form {
            quote!(innovation: [#real; #dl])
        } else {
            quote!(z: [#real; #dl])
        };
        let (slot_param, slot_check) = match rolled {
            Some(r) => {
                let count = lit(r.count);
                let per = lit(r.per_slot);
                (
                    quote!(slot: usize,),
                    quote! {
                        if slot >= #count { return Err(FilterError::BadSlot); }
                        let offset = u16::try_from(slot * #per).map_err(|_| FilterError::BadSlot)?;
                    },
                )
            }
            None => (TokenStream::new(), TokenStream::new()),
        };
        let what = if innovation_form {
            "the innovations (measured minus predicted) computed by the caller"
        } else {
            "the measured values `z`"
        };
        let doc = match rolled {
            Some(_) => format!(
                "Sequential scalar update with measurement `{}` of slot `slot` (0-based), shared by every slot; gated at the slot's gate.",
                m.kind
            ),
            None => format!(
                "Sequential scalar update with measurement `{}` ({}) from {what}; the joint normalised innovation is gated at `gate::{}`. A rejected or failed update changes nothing.",
                m.name, m.doc, gate
            ),
        };
        let doc = doc_text(&doc);
        let vis = if public {
            quote!(pub)
        } else {
            TokenStream::new()
        };
        let f = ident(name);
        let grouped = m.slot.is_none() && !self.grouped_states.is_empty();
        let call = if grouped {
            quote!(packed::gated_update_grouped(&mut self.p, &mut self.pending, &mut self.x, &rows, innovation, gate::#gate, &GROUPED_STATES))
        } else {
            quote!(packed::gated_update(&mut self.p, &mut self.pending, &mut self.x, &rows, innovation, gate::#gate))
        };
        let tokens = quote! {
            #[doc = #doc]
            #vis fn #f(&mut self, #slot_param #inputs_param #meas_param #last) -> Result<Outcome<#real, #dl>, FilterError> {
                #slot_check
                #prologue
                #(#statements)*
                #(#lets)*
                let rows = [#(#rows),*];
                let innovation = [#(#innovations),*];
                #call
            }
        };
        Ok((tokens, body.operations, body.fused))
    }

    fn compact_predict(&self, c: &Compact, out: &mut CompactMethods) -> Result<(), CodegenError> {
        let cp = &c.predict;
        let real = &self.real_ty;
        let zero = self.zero();
        let (body, values) =
            self.compact_body("predict", FunctionKind::Predict, &cp.program, |_| true)?;
        let prologue = self.compact_prologue(&body);
        let statements = &body.statements;
        let mut lets = Vec::new();
        let mut phis = Vec::new();
        for (i, cols) in cp.rows.iter().zip(&cp.cols) {
            let vals = cols
                .iter()
                .map(|l| Self::value(&values, "predict", &format!("phi.{i}_{l}")))
                .collect::<Result<Vec<_>, _>>()?;
            let v = ident(&format!("phi_{i}"));
            let len = lit(cols.len());
            lets.push(quote!(let #v: [#real; #len] = [#(#vals),*];));
            phis.push(v);
        }
        let qd_vals = cp
            .qd
            .iter()
            .map(|(i, j)| Self::value(&values, "predict", &format!("qd.{i}_{j}")))
            .collect::<Result<Vec<_>, _>>()?;
        let nq = lit(cp.qd.len());
        let inputs_param = if body.holders.contains("inputs") {
            quote!(inputs: &Inputs)
        } else {
            quote!(_inputs: &Inputs)
        };
        let (doc, propagation) = if self.literal_transition {
            let state = |i: usize| {
                let c = ident(&upper(&self.model.states[i].name));
                quote!(idx::#c)
            };
            let propagation = transition_code(cp, &self.layout, &state)?;
            let qd_adds = cp
                .qd
                .iter()
                .enumerate()
                .map(|(k, &(i, j))| {
                    let (at, k) = (lit(packed_at(&self.layout, i, j)?), lit(k));
                    Ok(quote!(self.p[#at] += qd[#k];))
                })
                .collect::<Result<Vec<_>, CodegenError>>()?;
            let phi_finite = if phis.is_empty() {
                quote!(true)
            } else {
                quote!([#(&#phis[..]),*].iter().all(|row| row.iter().all(|v| v.is_finite())))
            };
            let code = quote! {
                if !(#phi_finite && qd.iter().all(|v| v.is_finite())) {
                    return Err(FilterError::Diverged);
                }
                self.pending.flush(&mut self.p, &mut self.x);
                #propagation
                #(#qd_adds)*
            };
            ("Propagates the error state and the covariance over `dt` seconds (`0 < dt <= MAX_DT`): `x <- Phi x`, `P <- Phi P Phi^T + Qd`, with Phi and Qd from the model, after the held downdates are applied. Phi's nonzeros are written out: the loops run over the columns of P.", code)
        } else {
            let rows = cp
                .rows
                .iter()
                .zip(&cp.cols)
                .zip(&phis)
                .map(|((_, cols), v)| {
                    let col_list = cols.iter().map(|&l| lit(l));
                    quote!(packed::SparseRow { cols: &[#(#col_list),*], vals: &#v })
                });
            let row_list = cp.rows.iter().map(|&i| lit(i));
            let qd_entries = cp.qd.iter().map(|&(i, j)| {
                let (i, j) = (lit(i), lit(j));
                quote!((#i, #j))
            });
            let code = quote! {
                let transition = packed::Transition { rows: &[#(#row_list),*], phi: [#(#rows),*] };
                if !(transition.is_finite() && qd.iter().all(|v| v.is_finite())) {
                    return Err(FilterError::Diverged);
                }
                transition.propagate(&mut self.p, &mut self.pending, &mut self.x);
                packed::add_entries::<#real, N_STATES>(&mut self.p, &[#(#qd_entries),*], &qd);
            };
            ("Propagates the error state and the covariance over `dt` seconds (`0 < dt <= MAX_DT`): `x <- Phi x`, `P <- Phi P Phi^T + Qd`, with Phi and Qd from the model and the covariance algebra in `nav_runtime::packed`.", code)
        };
        let doc = doc_text(doc);
        out.methods.push(quote! {
            #[doc = #doc]
            pub fn predict(&mut self, #inputs_param, dt: #real) -> Result<(), FilterError> {
                if !dt.is_finite() { return Err(FilterError::NonFinite); }
                if dt <= #zero || dt > MAX_DT { return Err(FilterError::BadTimeStep); }
                #prologue
                #(#statements)*
                #(#lets)*
                let qd: [#real; #nq] = [#(#qd_vals),*];
                #propagation
                Ok(())
            }
        });
        out.stats
            .push(("predict".into(), body.operations, body.fused));
        Ok(())
    }

    /// Slot initialisation (map-building rolled when identical) and the small per-slot
    /// map-based initialisation and drop.
    fn compact_slots(&self, c: &Compact, out: &mut CompactMethods) -> Result<(), CodegenError> {
        let real = &self.real_ty;
        for (bi, b) in self.model.slots.iter().enumerate() {
            let per = b.states_per_slot;
            let pl = lit(per);
            let inits: Vec<&CompactInit> = c.inits.iter().filter(|i| i.block == bi).collect();
            let rolled = Rolled {
                first: b.first_state,
                per_slot: per,
                count: b.count as usize,
            };
            let one = inits.iter().find(|i| i.slot == 1);
            let roll = one.is_some_and(|one| {
                inits.len() == rolled.count
                    && inits
                        .iter()
                        .all(|i| same_program(&one.program, &i.program) && i.support == one.support)
                    && one
                        .support
                        .iter()
                        .flatten()
                        .all(|&col| !rolled.in_block(col))
            });
            let init_struct = self.init_structs.get(&bi).map(|s| s.name.clone());
            let emit_init = |name: &str,
                             init: &CompactInit,
                             slot: Option<usize>,
                             public: bool|
             -> Result<(TokenStream, usize, usize), CodegenError> {
                let (body, values) = self.compact_body(
                    name,
                    FunctionKind::InitMapBuilding {
                        block: bi,
                        slot: init.slot,
                    },
                    &init.program,
                    |_| true,
                )?;
                let prologue = self.compact_prologue(&body);
                let statements = &body.statements;
                let mut lets = Vec::new();
                let mut rows = Vec::new();
                for (a, support) in init.support.iter().enumerate() {
                    let vals = support
                        .iter()
                        .map(|l| Self::value(&values, name, &format!("jac.{a}_{l}")))
                        .collect::<Result<Vec<_>, _>>()?;
                    let v = ident(&format!("jac_{a}"));
                    let len = lit(support.len());
                    let cols = support.iter().map(|&l| lit(l));
                    lets.push(quote!(let #v: [#real; #len] = [#(#vals),*];));
                    rows.push(quote!(packed::SparseRow { cols: &[#(#cols),*], vals: &#v }));
                }
                let mut noise_rows = Vec::new();
                for a in 0..per {
                    let row = (0..per)
                        .map(|b2| {
                            let (lo, hi) = (a.min(b2), a.max(b2));
                            Self::value(&values, name, &format!("jn.{lo}_{hi}"))
                        })
                        .collect::<Result<Vec<_>, _>>()?;
                    noise_rows.push(quote!([#(#row),*]));
                }
                let first = lit(rolled.first);
                let (slot_param, first_expr) = match slot {
                    None => {
                        let count = lit(rolled.count);
                        (
                            quote!(slot: usize,),
                            quote! {
                                if slot >= #count { return Err(FilterError::BadSlot); }
                                let first = #first + slot * #pl;
                            },
                        )
                    }
                    Some(k) => {
                        let f = lit(rolled.first + k * per);
                        (TokenStream::new(), quote!(let first = #f;))
                    }
                };
                let inputs_param = if body.holders.contains("inputs") {
                    quote!(inputs: &Inputs,)
                } else {
                    quote!(_inputs: &Inputs,)
                };
                let init_param = init_struct.as_ref().map(|s| {
                    if body.holders.contains("init") {
                        quote!(init: &#s)
                    } else {
                        quote!(_init: &#s)
                    }
                });
                let doc = doc_text(&match slot {
                    None => format!("Map-building initialisation of `{}` slot `slot` (0-based), shared by every slot: its states and covariance follow from the INS solution through the initialisation Jacobian.", b.slot),
                    Some(k) => format!("Map-building initialisation of landmark slot {}: its states and covariance follow from the INS solution through the initialisation Jacobian.", k + 1),
                });
                let vis = if public {
                    quote!(pub)
                } else {
                    TokenStream::new()
                };
                let f = ident(name);
                let tokens = quote! {
                    #[doc = #doc]
                    #vis fn #f(&mut self, #slot_param #inputs_param #init_param) -> Result<(), FilterError> {
                        #first_expr
                        #prologue
                        #(#statements)*
                        #(#lets)*
                        let jacobian = [#(#rows),*];
                        let noise: [[#real; #pl]; #pl] = [#(#noise_rows),*];
                        if !(jacobian.iter().all(|r| r.is_finite()) && noise.iter().flatten().all(|v| v.is_finite())) {
                            return Err(FilterError::Diverged);
                        }
                        packed::SlotStates::<#pl> { first }.initialise(&mut self.p, &mut self.pending, &mut self.x, &jacobian, &noise);
                        Ok(())
                    }
                };
                Ok((tokens, body.operations, body.fused))
            };
            if roll {
                if let Some(one) = one {
                    let name = format!("init_{}_map_building_rolled", b.slot);
                    let (tokens, ops, fused) = emit_init(&name, one, None, false)?;
                    out.methods.push(tokens);
                    out.stats.push((name.clone(), ops, fused));
                    let rolled_fn = ident(&name);
                    for k in 1..=b.count {
                        let wrapper = ident(&format!("init_{}_{k}_map_building", b.slot));
                        let index = lit(k as usize - 1);
                        let doc = doc_text(&format!("Map-building initialisation of landmark slot {k} at first sight: its states and covariance follow from the INS solution through the initialisation Jacobian."));
                        let (param, arg) = match &init_struct {
                            Some(s) => (quote!(, init: &#s), quote!(, init)),
                            None => (TokenStream::new(), TokenStream::new()),
                        };
                        out.methods.push(quote! {
                            #[doc = #doc]
                            pub fn #wrapper(&mut self, inputs: &Inputs #param) -> Result<(), FilterError> {
                                self.#rolled_fn(#index, inputs #arg)
                            }
                        });
                    }
                }
            } else {
                for init in &inits {
                    let name = format!("init_{}_{}_map_building", b.slot, init.slot);
                    let (tokens, ops, fused) =
                        emit_init(&name, init, Some(init.slot as usize - 1), true)?;
                    out.methods.push(tokens);
                    out.stats.push((name, ops, fused));
                }
            }
            // Map-based initialisation and drop: a reset of the slot's rows, one shared function
            // (not inlined: otherwise each slot and each dispatcher arm gets its own copy).
            let unused = b
                .unused_sigma
                .iter()
                .map(|s| self.real.literal(s * s).map(|l| l.standalone()))
                .collect::<Result<Vec<_>, _>>()?;
            let reset = ident(&format!("reset_{}_rolled", b.slot));
            let reset_doc = doc_text(&format!(
                "Resets the `{}` slot whose first state is `first`: states zero, covariance rows zero but the diagonal, which becomes `variance`.",
                b.slot
            ));
            out.methods.push(quote! {
                #[doc = #reset_doc]
                #[inline(never)]
                fn #reset(&mut self, first: usize, variance: [#real; #pl]) {
                    packed::SlotStates::<#pl> { first }.reset(&mut self.p, &mut self.pending, &mut self.x, variance);
                }
            });
            for k in 1..=b.count {
                let first = lit(b.first_state + (k as usize - 1) * per);
                let based = ident(&format!("init_{}_{k}_map_based", b.slot));
                let drop = ident(&format!("drop_{}_{k}", b.slot));
                let based_doc = doc_text(&format!("Map-based initialisation of slot {k}: a landmark from an a-priori map with accuracy `sigma_map` (m, per axis), uncorrelated with the other states."));
                let drop_doc = doc_text(&format!("Forgets slot {k}: its states become zero and uncorrelated, with the variance of an unused slot."));
                out.methods.push(quote! {
                    #[doc = #based_doc]
                    pub fn #based(&mut self, sigma_map: #real) -> Result<(), FilterError> {
                        if !sigma_map.is_finite() { return Err(FilterError::NonFinite); }
                        self.#reset(#first, [sigma_map * sigma_map; #pl]);
                        Ok(())
                    }
                    #[doc = #drop_doc]
                    pub fn #drop(&mut self) -> Result<(), FilterError> {
                        self.#reset(#first, [#(#unused),*]);
                        Ok(())
                    }
                });
            }
        }
        Ok(())
    }
}
