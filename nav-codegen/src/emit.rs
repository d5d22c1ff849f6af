//! Turning one straight-line [`Program`] into the statements of a generated Rust function:
//! input reads bound to `let` locals, one `let tN = ...;` per live instruction, optional fused
//! multiply-adds, and the expression of every output the caller keeps.
//!
//! The emitter never decides what a function does with its outputs; it only guarantees that
//! every local it binds is read (no unused-variable warnings) and that nothing is computed
//! that no kept output needs (dead code after substitutions is dropped).

use std::collections::{BTreeSet, HashMap};

use nav_synth::graph::{BinaryOp, UnaryOp};
use nav_synth::program::{Instruction, Operand, Program};
use proc_macro2::TokenStream;
use quote::quote;

use crate::names::ident;
use crate::CodegenError;

/// The scalar type of the generated code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RealKind {
    /// Single precision.
    F32,
    /// Double precision.
    F64,
}

impl RealKind {
    /// The function for `base`: libm's (`sqrt` -> `sqrtf` in single precision), except the
    /// single-precision square root, `nav_runtime::math::sqrtf` (the FPU's instruction on
    /// targets that have one, libm's result bit for bit).
    fn libm(self, base: &str) -> TokenStream {
        if self == RealKind::F32 && base == "sqrt" {
            return quote!(nav_runtime::math::sqrtf);
        }
        let name = match self {
            RealKind::F32 => ident(&format!("{base}f")),
            RealKind::F64 => ident(base),
        };
        quote!(libm::#name)
    }

    /// A literal of this type for `value`, or an error when it does not fit.
    pub fn literal(self, value: f64) -> Result<Literal, CodegenError> {
        let (finite, negative, repr) = match self {
            RealKind::F32 => {
                let v = value as f32;
                (
                    v.is_finite(),
                    v.is_sign_negative() && v != 0.0,
                    format!("{:?}", v.abs()),
                )
            }
            RealKind::F64 => (
                value.is_finite(),
                value.is_sign_negative() && value != 0.0,
                format!("{:?}", value.abs()),
            ),
        };
        if !finite {
            return Err(CodegenError::ConstantOutOfRange { value });
        }
        let suffix = match self {
            RealKind::F32 => "f32",
            RealKind::F64 => "f64",
        };
        let text = format!("{repr}_{suffix}");
        let magnitude: TokenStream = text
            .parse()
            .map_err(|_| CodegenError::ConstantOutOfRange { value })?;
        Ok(Literal {
            magnitude,
            negative,
        })
    }
}

/// A float literal split into sign and magnitude, so it can be printed with or without
/// parentheses depending on where it stands.
#[derive(Clone, Debug)]
pub struct Literal {
    magnitude: TokenStream,
    negative: bool,
}

impl Literal {
    /// As a standalone expression (`-2.5_f32`).
    pub fn standalone(&self) -> TokenStream {
        let m = &self.magnitude;
        if self.negative {
            quote!(-#m)
        } else {
            quote!(#m)
        }
    }

    /// As an operand of an operator (`(-2.5_f32)`), so `a - -2.5` never appears.
    fn operand(&self) -> TokenStream {
        let m = &self.magnitude;
        if self.negative {
            quote!((-#m))
        } else {
            quote!(#m)
        }
    }

    /// The negated literal.
    fn negated(&self) -> Literal {
        Literal {
            magnitude: self.magnitude.clone(),
            negative: !self.negative,
        }
    }
}

/// How one program input is read by the generated function.
#[derive(Clone, Debug)]
pub struct InputRead {
    /// Preferred local name (made unique by the emitter).
    pub local: String,
    /// The read expression (`self.p[12]`, `inputs.lat`, `m.r_sat[0]`), unused when `direct`.
    pub read: TokenStream,
    /// `true` for values from outside the filter (inputs, measurements, `dt`): they are
    /// checked for finiteness before anything is computed.
    pub external: bool,
    /// `true` when the input is a function parameter used as it is (`dt`, `sigma_map`): no
    /// `let` is bound and `local` is the parameter's name.
    pub direct: bool,
    /// The parameter or field the value comes from (`self`, `inputs`, `m`, `z`, ...), so the
    /// caller can tell which parameters are read.
    pub holder: &'static str,
}

/// Emitter settings.
#[derive(Clone, Copy, Debug)]
pub struct EmitSettings {
    /// Scalar type.
    pub real: RealKind,
    /// Fuse `a * b + c` into `libm::fma` where the product has a single use.
    pub fma: bool,
    /// Take `sin` and `cos` of an `inputs` field through a memo on the filter
    /// (`nav_runtime::math::SinCosMemo`, field `sin_cos_<input>`): only for methods that
    /// take `&mut self`.
    pub memoize_trig: bool,
}

/// The emitted pieces of one function.
#[derive(Clone, Debug, Default)]
pub struct EmittedBody {
    /// Size of the temporaries array `t` (0: no array needed).
    pub temporaries: usize,
    /// External values that are read (read expressions or parameters), to check for
    /// finiteness.
    pub external: Vec<TokenStream>,
    /// Holders ([`InputRead::holder`]) of the inputs that are read.
    pub holders: BTreeSet<&'static str>,
    /// `t[slot] = ...;`, in order.
    pub statements: Vec<TokenStream>,
    /// The value of each kept output (`None` for outputs not kept).
    pub outputs: Vec<Option<TokenStream>>,
    /// Arithmetic operations emitted (a fused multiply-add counts as one).
    pub operations: usize,
    /// Multiply-adds fused.
    pub fused: usize,
    /// The filter's `SinCosMemo` fields the statements use ([`EmitSettings::memoize_trig`]).
    pub memos: BTreeSet<String>,
}

/// How an instruction is printed: as it is, fused into a multiply-add, or not at all.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Plan {
    Dead,
    Plain,
    /// Consumed by the multiply-add of a later instruction.
    FusedAway,
    /// `fma(±x, y, ±c)` of the product instruction `mul` and the addend `addend`.
    Fma {
        mul: u32,
        addend: Operand,
        negate_product: bool,
        negate_addend: bool,
    },
}

/// Emits `program` keeping the outputs flagged in `keep`. `reads[i]` says how input `i` is
/// read; `overrides` replaces the value of a temporary with an expression (a local or
/// parameter name), which makes the instructions feeding only that temporary dead.
pub fn emit(
    program: &Program,
    reads: &[InputRead],
    keep: &[bool],
    overrides: &HashMap<u32, TokenStream>,
    settings: EmitSettings,
) -> Result<EmittedBody, CodegenError> {
    let n = program.instructions.len();
    // Liveness, backwards from the kept outputs; overridden temporaries read nothing.
    let mut live = vec![false; n];
    let mut input_used = vec![false; program.inputs.len()];
    let mut uses = vec![0usize; n];
    let mark =
        |operand: Operand, live: &mut [bool], input_used: &mut [bool], uses: &mut [usize]| {
            match operand {
                Operand::Temp(t) => {
                    if let Some(slot) = live.get_mut(t as usize) {
                        *slot = true;
                    }
                    if let Some(count) = uses.get_mut(t as usize) {
                        *count += 1;
                    }
                }
                Operand::Input(i) => {
                    if let Some(slot) = input_used.get_mut(i as usize) {
                        *slot = true;
                    }
                }
                Operand::Const(_) => {}
            }
        };
    for (output, &kept) in program.outputs.iter().zip(keep) {
        if kept {
            mark(output.source, &mut live, &mut input_used, &mut uses);
        }
    }
    for index in (0..n).rev() {
        if live[index] && !overrides.contains_key(&(index as u32)) {
            for operand in program.instructions[index].operands() {
                mark(operand, &mut live, &mut input_used, &mut uses);
            }
        }
    }

    // Plans: plain, dead, or fused.
    let mut plan: Vec<Plan> = (0..n)
        .map(|i| {
            if !live[i] || overrides.contains_key(&(i as u32)) {
                Plan::Dead
            } else {
                Plan::Plain
            }
        })
        .collect();
    if settings.fma {
        let is_fusable_mul = |operand: Operand, plan: &[Plan]| match operand {
            Operand::Temp(t) => {
                let t = t as usize;
                plan[t] == Plan::Plain
                    && uses[t] == 1
                    && matches!(
                        program.instructions[t],
                        Instruction::Binary {
                            op: BinaryOp::Mul,
                            ..
                        }
                    )
            }
            _ => false,
        };
        for index in 0..n {
            if plan[index] != Plan::Plain {
                continue;
            }
            let Instruction::Binary { op, lhs, rhs } = program.instructions[index] else {
                continue;
            };
            let fused = match op {
                BinaryOp::Add if is_fusable_mul(lhs, &plan) => Some((lhs, rhs, false, false)),
                BinaryOp::Add if is_fusable_mul(rhs, &plan) => Some((rhs, lhs, false, false)),
                BinaryOp::Sub if is_fusable_mul(lhs, &plan) => Some((lhs, rhs, false, true)),
                BinaryOp::Sub if is_fusable_mul(rhs, &plan) => Some((rhs, lhs, true, false)),
                _ => None,
            };
            if let Some((Operand::Temp(mul), addend, negate_product, negate_addend)) = fused {
                plan[mul as usize] = Plan::FusedAway;
                plan[index] = Plan::Fma {
                    mul,
                    addend,
                    negate_product,
                    negate_addend,
                };
            }
        }
    }

    let mut body = EmittedBody::default();
    // Inputs are read where they are used (no `let` per input): thousands of nested `let`
    // scopes overflow the compiler's debug-info recursion, and reads of `self` stay valid
    // because nothing is written before every value is computed.
    let mut input_expr: Vec<Option<TokenStream>> = vec![None; program.inputs.len()];
    for (i, used) in input_used.iter().enumerate() {
        if !used {
            continue;
        }
        let read = reads.get(i).ok_or_else(|| CodegenError::Internal {
            message: format!("no read given for input {i}"),
        })?;
        body.holders.insert(read.holder);
        let expr = if read.direct {
            let name = ident(&read.local);
            quote!(#name)
        } else {
            read.read.clone()
        };
        if read.external {
            body.external.push(expr.clone());
        }
        input_expr[i] = Some(expr);
    }

    // Temporaries live in one array `t`, slots reused once a value is dead (the same
    // reason as above, and it bounds the stack to the peak number of live values).
    let mut slot_of: Vec<Option<usize>> = vec![None; n];
    {
        let mut last_read = vec![usize::MAX; n]; // usize::MAX: read by an output (kept to the end)
        let mut read_by_output = vec![false; n];
        for (output, &kept) in program.outputs.iter().zip(keep) {
            if let (true, Operand::Temp(t)) = (kept, output.source) {
                if let Some(flag) = read_by_output.get_mut(t as usize) {
                    *flag = true;
                }
            }
        }
        let emitted = |i: usize, plan: &[Plan]| matches!(plan[i], Plan::Plain | Plan::Fma { .. });
        for i in 0..n {
            if !emitted(i, &plan) {
                continue;
            }
            let mut reads_of = |operand: Operand| {
                if let Operand::Temp(t) = operand {
                    if !overrides.contains_key(&t) {
                        last_read[t as usize] = i;
                    }
                }
            };
            match plan[i] {
                Plan::Fma { mul, addend, .. } => {
                    for operand in program.instructions[mul as usize].operands() {
                        reads_of(operand);
                    }
                    reads_of(addend);
                }
                _ => {
                    for operand in program.instructions[i].operands() {
                        reads_of(operand);
                    }
                }
            }
        }
        let mut free: Vec<usize> = Vec::new();
        let mut slots = 0usize;
        let mut dying: Vec<Vec<usize>> = vec![Vec::new(); n];
        for i in 0..n {
            if emitted(i, &plan) && !read_by_output[i] && last_read[i] != usize::MAX {
                dying[last_read[i]].push(i);
            }
        }
        for i in 0..n {
            if !emitted(i, &plan) {
                continue;
            }
            // Operands dying here free their slots before the result takes one: `t[3] =
            // t[3] * t[4]` reads before it writes, so reuse is safe.
            for &d in &dying[i] {
                if let Some(slot) = slot_of[d] {
                    free.push(slot);
                }
            }
            // Lowest free slot first, for stable, readable numbering.
            free.sort_unstable_by(|a, b| b.cmp(a));
            let slot = free.pop().unwrap_or_else(|| {
                slots += 1;
                slots - 1
            });
            slot_of[i] = Some(slot);
        }
        body.temporaries = slots;
    }

    let constants: Vec<Literal> = program
        .constants
        .iter()
        .map(|&c| settings.real.literal(c))
        .collect::<Result<_, _>>()?;

    // Operand rendering: `operand_ctx` puts negative literals in parentheses.
    let render =
        |operand: Operand, operand_ctx: bool, negate: bool| -> Result<TokenStream, CodegenError> {
            let missing = || CodegenError::Internal {
                message: format!("operand {operand:?} has no value"),
            };
            match operand {
                Operand::Const(c) => {
                    let lit = constants.get(c as usize).ok_or_else(missing)?;
                    let lit = if negate { lit.negated() } else { lit.clone() };
                    Ok(if operand_ctx {
                        lit.operand()
                    } else {
                        lit.standalone()
                    })
                }
                Operand::Input(i) => {
                    let e = input_expr
                        .get(i as usize)
                        .cloned()
                        .flatten()
                        .ok_or_else(missing)?;
                    Ok(if negate { quote!(-#e) } else { e })
                }
                Operand::Temp(t) => {
                    let e = match overrides.get(&t) {
                        Some(e) => e.clone(),
                        None => {
                            let slot = slot_of
                                .get(t as usize)
                                .copied()
                                .flatten()
                                .ok_or_else(missing)?;
                            let slot = proc_macro2::Literal::usize_unsuffixed(slot);
                            quote!(t[#slot])
                        }
                    };
                    Ok(if negate { quote!(-#e) } else { e })
                }
            }
        };

    for (index, instruction) in program.instructions.iter().enumerate() {
        let value = match plan[index] {
            Plan::Dead | Plan::FusedAway => continue,
            Plan::Plain => match *instruction {
                Instruction::Unary { op, arg } => match op {
                    UnaryOp::Neg => {
                        let a = render(arg, true, false)?;
                        quote!(-#a)
                    }
                    _ => {
                        let a = render(arg, false, false)?;
                        match trig_memo(op, arg, reads, settings) {
                            Some((field, part)) => {
                                let memo = ident(&field);
                                body.memos.insert(field);
                                let part = proc_macro2::Literal::usize_unsuffixed(part);
                                quote!(self.#memo.of(#a).#part)
                            }
                            None => {
                                let f = settings.real.libm(unary_libm(op));
                                quote!(#f(#a))
                            }
                        }
                    }
                },
                Instruction::Binary { op, lhs, rhs } => {
                    let infix = |a: TokenStream, b: TokenStream| match op {
                        BinaryOp::Add => Some(quote!(#a + #b)),
                        BinaryOp::Sub => Some(quote!(#a - #b)),
                        BinaryOp::Mul => Some(quote!(#a * #b)),
                        BinaryOp::Div => Some(quote!(#a / #b)),
                        BinaryOp::Pow | BinaryOp::Atan2 => None,
                    };
                    match infix(render(lhs, true, false)?, render(rhs, true, false)?) {
                        Some(e) => e,
                        None => {
                            let name = if op == BinaryOp::Pow { "pow" } else { "atan2" };
                            let f = settings.real.libm(name);
                            let a = render(lhs, false, false)?;
                            let b = render(rhs, false, false)?;
                            quote!(#f(#a, #b))
                        }
                    }
                }
            },
            Plan::Fma {
                mul,
                addend,
                negate_product,
                negate_addend,
            } => {
                let Some(Instruction::Binary { lhs, rhs, .. }) =
                    program.instructions.get(mul as usize).copied()
                else {
                    return Err(CodegenError::Internal {
                        message: format!("fused product t{mul} is not a binary instruction"),
                    });
                };
                let f = settings.real.libm("fma");
                let a = render(lhs, false, negate_product)?;
                let b = render(rhs, false, false)?;
                let c = render(addend, false, negate_addend)?;
                body.fused += 1;
                quote!(#f(#a, #b, #c))
            }
        };
        let slot = slot_of[index].ok_or_else(|| CodegenError::Internal {
            message: format!("instruction {index} has no slot"),
        })?;
        let slot = proc_macro2::Literal::usize_unsuffixed(slot);
        body.statements.push(quote!(t[#slot] = #value;));
        body.operations += 1;
    }

    for (output, &kept) in program.outputs.iter().zip(keep) {
        body.outputs.push(if kept {
            Some(render(output.source, false, false)?)
        } else {
            None
        });
    }
    Ok(body)
}

/// The memo field and tuple index for `op(arg)` when it goes through a `SinCosMemo`: `sin`
/// or `cos` of an `inputs` field, with [`EmitSettings::memoize_trig`].
fn trig_memo(
    op: UnaryOp,
    arg: Operand,
    reads: &[InputRead],
    settings: EmitSettings,
) -> Option<(String, usize)> {
    let part = match op {
        UnaryOp::Sin => 0,
        UnaryOp::Cos => 1,
        _ => return None,
    };
    let Operand::Input(i) = arg else {
        return None;
    };
    let read = reads.get(i as usize)?;
    (settings.memoize_trig && read.holder == "inputs" && !read.direct)
        .then(|| (format!("sin_cos_{}", read.local), part))
}

/// The libm base name of a unary function.
fn unary_libm(op: UnaryOp) -> &'static str {
    match op {
        // Negation is printed as an operator; the name is never used for it.
        UnaryOp::Neg => "neg",
        UnaryOp::Sqrt => "sqrt",
        UnaryOp::Sin => "sin",
        UnaryOp::Cos => "cos",
        UnaryOp::Tan => "tan",
        UnaryOp::Asin => "asin",
        UnaryOp::Acos => "acos",
        UnaryOp::Atan => "atan",
        UnaryOp::Abs => "fabs",
        UnaryOp::Exp => "exp",
        UnaryOp::Ln => "log",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nav_synth::graph::Graph;

    fn reads(program: &Program) -> Vec<InputRead> {
        program
            .inputs
            .iter()
            .map(|input| {
                // Direct reads print as the bare name, which keeps the expectations short.
                InputRead {
                    local: input.name.clone(),
                    read: TokenStream::new(),
                    external: true,
                    direct: true,
                    holder: "src",
                }
            })
            .collect()
    }

    fn text(body: &EmittedBody) -> String {
        let mut s = String::new();
        for t in &body.statements {
            s.push_str(&t.to_string());
            s.push('\n');
        }
        for o in body.outputs.iter().flatten() {
            s.push_str(&format!("out {o}\n"));
        }
        s
    }

    /// (a*b + c, a*b) — the product has two uses in the second program.
    fn fma_programs() -> (Program, Program) {
        let mut g = Graph::new();
        let a = g.var("a");
        let b = g.var("b");
        let c = g.var("c");
        let ab = g.mul(a, b);
        let f = g.add(ab, c);
        let vars: Vec<_> = [a, b, c].iter().map(|&v| g.as_var(v).unwrap()).collect();
        let single = Program::new(&g, &vars, &[("f".into(), f)]).unwrap();
        let double = Program::new(&g, &vars, &[("f".into(), f), ("ab".into(), ab)]).unwrap();
        (single, double)
    }

    #[test]
    fn fuses_only_single_use_products() {
        let (single, double) = fma_programs();
        let fused = EmitSettings {
            real: RealKind::F64,
            fma: true,
            memoize_trig: false,
        };
        let body = emit(&single, &reads(&single), &[true], &HashMap::new(), fused).unwrap();
        assert_eq!(body.fused, 1);
        assert_eq!(body.statements.len(), 1);
        assert!(
            text(&body).contains("libm :: fma (a , b , c)"),
            "{}",
            text(&body)
        );

        let body = emit(
            &double,
            &reads(&double),
            &[true, true],
            &HashMap::new(),
            fused,
        )
        .unwrap();
        assert_eq!(body.fused, 0, "{}", text(&body));
        assert_eq!(body.statements.len(), 2);

        let plain = EmitSettings {
            real: RealKind::F32,
            fma: false,
            memoize_trig: false,
        };
        let body = emit(&single, &reads(&single), &[true], &HashMap::new(), plain).unwrap();
        assert_eq!(body.fused, 0);
        assert!(text(&body).contains("a * b"), "{}", text(&body));
    }

    #[test]
    fn subtraction_fuses_with_the_right_signs() {
        let mut g = Graph::new();
        let a = g.var("a");
        let b = g.var("b");
        let c = g.var("c");
        let ab = g.mul(a, b);
        let left = g.sub(ab, c); // a*b - c = fma(a, b, -c)
        let right = g.sub(c, ab); // c - a*b = fma(-a, b, c)
        let vars: Vec<_> = [a, b, c].iter().map(|&v| g.as_var(v).unwrap()).collect();
        let settings = EmitSettings {
            real: RealKind::F32,
            fma: true,
            memoize_trig: false,
        };
        let p = Program::new(&g, &vars, &[("f".into(), left)]).unwrap();
        let t = text(&emit(&p, &reads(&p), &[true], &HashMap::new(), settings).unwrap());
        assert!(t.contains("libm :: fmaf (a , b , - c)"), "{t}");
        let p = Program::new(&g, &vars, &[("f".into(), right)]).unwrap();
        let t = text(&emit(&p, &reads(&p), &[true], &HashMap::new(), settings).unwrap());
        assert!(t.contains("libm :: fmaf (- a , b , c)"), "{t}");
    }

    #[test]
    fn unread_inputs_and_dropped_outputs_bind_nothing() {
        let mut g = Graph::new();
        let a = g.var("a");
        let b = g.var("b");
        let s = g.sin(a);
        let two = g.constant(-2.0).unwrap();
        let scaled = g.mul(b, two);
        let vars: Vec<_> = [a, b].iter().map(|&v| g.as_var(v).unwrap()).collect();
        let p = Program::new(&g, &vars, &[("s".into(), s), ("k".into(), scaled)]).unwrap();
        let settings = EmitSettings {
            real: RealKind::F64,
            fma: false,
            memoize_trig: false,
        };
        let body = emit(&p, &reads(&p), &[true, false], &HashMap::new(), settings).unwrap();
        let t = text(&body);
        assert_eq!(body.external.len(), 1, "{t}");
        assert!(t.contains("libm :: sin (a)"), "{t}");
        assert_eq!(body.external[0].to_string(), "a", "only `a` is read");
        let body = emit(&p, &reads(&p), &[false, true], &HashMap::new(), settings).unwrap();
        let t = text(&body);
        assert!(!t.contains("sin"), "{t}");
        assert!(
            t.contains("b * (- 2.0_f64)") || t.contains("(- 2.0_f64) * b"),
            "{t}"
        );
    }

    #[test]
    fn overriding_a_temporary_removes_what_only_it_needed() {
        // innovation = z - sqrt(a), gain = innovation * a: with the innovation given, sqrt
        // and z disappear.
        let mut g = Graph::new();
        let a = g.var("a");
        let z = g.var("z");
        let r = g.sqrt(a);
        let innovation = g.sub(z, r);
        let gain = g.mul(innovation, a);
        let vars: Vec<_> = [a, z].iter().map(|&v| g.as_var(v).unwrap()).collect();
        let p = Program::new(&g, &vars, &[("i".into(), innovation), ("g".into(), gain)]).unwrap();
        let Operand::Temp(t) = p.outputs[0].source else {
            panic!("innovation is computed")
        };
        let overrides = HashMap::from([(t, quote!(given))]);
        let settings = EmitSettings {
            real: RealKind::F64,
            fma: false,
            memoize_trig: false,
        };
        let body = emit(&p, &reads(&p), &[false, true], &overrides, settings).unwrap();
        let t = text(&body);
        assert!(!t.contains("sqrt") && !t.contains('z'), "{t}");
        assert!(t.contains("given * a") || t.contains("a * given"), "{t}");
    }

    #[test]
    fn literals_carry_their_type() {
        let t = |k: RealKind, v: f64| k.literal(v).unwrap().standalone().to_string();
        assert_eq!(t(RealKind::F32, 0.1), "0.1_f32");
        assert_eq!(t(RealKind::F64, 1e-20), "1e-20_f64");
        assert_eq!(t(RealKind::F64, -3.0), "- 3.0_f64");
        assert_eq!(t(RealKind::F32, 6378137.0), "6378137.0_f32");
        assert!(matches!(
            RealKind::F32.literal(1e300),
            Err(CodegenError::ConstantOutOfRange { .. })
        ));
        // Round trip: the printed value parses back to the same bits.
        for v in [0.1f64, 7.292115e-5, 1.0 / 3.0, 299792458.0] {
            let s = RealKind::F64.literal(v).unwrap().standalone().to_string();
            let back: f64 = s.trim_end_matches("_f64").parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits());
        }
    }
}
