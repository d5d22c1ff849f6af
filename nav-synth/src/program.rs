//! Straight-line SSA program for a set of named outputs of a [`Graph`]: the form codegen
//! prints and the filter-step op counts are measured on.
//!
//! One instruction per reachable non-leaf node, in id (= topological) order. Because the
//! graph is hash-consed, every shared subexpression across *all* outputs is computed exactly
//! once (global CSE for free), and since only reachable nodes are emitted there is no dead
//! code. Temporary `i` is the result of instruction `i` (SSA); liveness ([`LastUse`]) is
//! provided so codegen can reuse temporaries.

use std::fmt;

use crate::graph::{BinaryOp, FastMap, Graph, Node, NodeId, UnaryOp, VarId};

/// Where an instruction operand or an output value comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Operand {
    /// Declared input number `i` (position in [`Program::inputs`]).
    Input(u32),
    /// Constant number `i` in [`Program::constants`].
    Const(u32),
    /// The result of instruction number `i`.
    Temp(u32),
}

/// One SSA instruction; its result is the temporary with its own index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Instruction {
    /// `op(arg)`
    Unary {
        /// The function.
        op: UnaryOp,
        /// Its argument.
        arg: Operand,
    },
    /// `op(lhs, rhs)`
    Binary {
        /// The function.
        op: BinaryOp,
        /// First operand.
        lhs: Operand,
        /// Second operand.
        rhs: Operand,
    },
}

impl Instruction {
    /// The operands read, in order.
    pub fn operands(&self) -> impl Iterator<Item = Operand> {
        let (first, second) = match *self {
            Instruction::Unary { arg, .. } => (arg, None),
            Instruction::Binary { lhs, rhs, .. } => (lhs, Some(rhs)),
        };
        std::iter::once(first).chain(second)
    }
}

/// A declared input.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Input {
    /// Variable name in the graph.
    pub name: String,
    /// The graph variable.
    pub var: VarId,
}

/// A named output.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Output {
    /// Output name.
    pub name: String,
    /// Its value: usually a temporary; an input or a constant for pass-through outputs.
    pub source: Operand,
}

/// The last reader of a temporary, after which its storage can be reused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LastUse {
    /// Last read by instruction number `i`.
    Instruction(usize),
    /// Read by an output, so live until the end of the program.
    Output,
}

/// Errors building or running a [`Program`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ProgramError {
    /// An input variable was declared twice.
    DuplicateInput(String),
    /// Two outputs have the same name.
    DuplicateOutput(String),
    /// An output depends on a variable that is not among the declared inputs.
    UndeclaredVariable(String),
    /// `interpret` got the wrong number of input values.
    WrongInputCount {
        /// Declared inputs.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

impl fmt::Display for ProgramError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ProgramError::DuplicateInput(name) => write!(f, "input `{name}` declared twice"),
            ProgramError::DuplicateOutput(name) => write!(f, "two outputs named `{name}`"),
            ProgramError::UndeclaredVariable(name) => {
                write!(
                    f,
                    "outputs depend on `{name}`, which is not a declared input"
                )
            }
            ProgramError::WrongInputCount { expected, got } => {
                write!(f, "program takes {expected} inputs, got {got}")
            }
        }
    }
}

impl std::error::Error for ProgramError {}

/// Instruction counts by kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OpCounts {
    /// Additions.
    pub add: usize,
    /// Subtractions.
    pub sub: usize,
    /// Multiplications.
    pub mul: usize,
    /// Divisions.
    pub div: usize,
    /// Negations.
    pub neg: usize,
    /// Square roots.
    pub sqrt: usize,
    /// sin, cos, tan, asin, acos, atan, atan2.
    pub trig: usize,
    /// abs, exp, ln, pow.
    pub other: usize,
}

impl OpCounts {
    /// All instructions.
    pub fn total(&self) -> usize {
        self.add + self.sub + self.mul + self.div + self.neg + self.sqrt + self.trig + self.other
    }

    fn count(&mut self, instruction: &Instruction) {
        let slot = match *instruction {
            Instruction::Unary { op, .. } => match op {
                UnaryOp::Neg => &mut self.neg,
                UnaryOp::Sqrt => &mut self.sqrt,
                UnaryOp::Sin
                | UnaryOp::Cos
                | UnaryOp::Tan
                | UnaryOp::Asin
                | UnaryOp::Acos
                | UnaryOp::Atan => &mut self.trig,
                UnaryOp::Abs | UnaryOp::Exp | UnaryOp::Ln => &mut self.other,
            },
            Instruction::Binary { op, .. } => match op {
                BinaryOp::Add => &mut self.add,
                BinaryOp::Sub => &mut self.sub,
                BinaryOp::Mul => &mut self.mul,
                BinaryOp::Div => &mut self.div,
                BinaryOp::Atan2 => &mut self.trig,
                BinaryOp::Pow => &mut self.other,
            },
        };
        *slot += 1;
    }
}

impl fmt::Display for OpCounts {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} ops: {} add, {} sub, {} mul, {} div, {} neg, {} sqrt, {} trig, {} other",
            self.total(),
            self.add,
            self.sub,
            self.mul,
            self.div,
            self.neg,
            self.sqrt,
            self.trig,
            self.other
        )
    }
}

/// A straight-line SSA program computing named outputs from declared inputs.
#[derive(Clone, Debug, PartialEq)]
pub struct Program {
    /// Declared inputs, in call order.
    pub inputs: Vec<Input>,
    /// Constant pool (each distinct constant once).
    pub constants: Vec<f64>,
    /// Instructions in execution order; instruction `i` defines temporary `i`.
    pub instructions: Vec<Instruction>,
    /// Outputs in the order given.
    pub outputs: Vec<Output>,
    last_use: Vec<LastUse>,
}

impl Program {
    /// Emits the program for `outputs` of `graph` taking `inputs` in that order. Every variable
    /// the outputs depend on must be declared; declared inputs may go unused.
    pub fn new(
        graph: &Graph,
        inputs: &[VarId],
        outputs: &[(String, NodeId)],
    ) -> Result<Program, ProgramError> {
        let mut input_of: FastMap<VarId, u32> = FastMap::default();
        for (position, &var) in inputs.iter().enumerate() {
            if input_of.insert(var, position as u32).is_some() {
                return Err(ProgramError::DuplicateInput(graph.var_name(var).to_owned()));
            }
        }
        let mut names: Vec<&str> = outputs.iter().map(|(name, _)| name.as_str()).collect();
        names.sort_unstable();
        if let Some(pair) = names.windows(2).find(|pair| pair[0] == pair[1]) {
            return Err(ProgramError::DuplicateOutput(pair[0].to_owned()));
        }

        let roots: Vec<NodeId> = outputs.iter().map(|&(_, id)| id).collect();
        let mut operand_of: FastMap<NodeId, Operand> = FastMap::default();
        let mut constants = Vec::new();
        let mut instructions = Vec::new();
        for id in graph.reachable(&roots) {
            let operand = match graph.node(id) {
                Node::Const(value) => {
                    constants.push(value);
                    Operand::Const(constants.len() as u32 - 1)
                }
                Node::Var(var) => match input_of.get(&var) {
                    Some(&position) => Operand::Input(position),
                    None => {
                        return Err(ProgramError::UndeclaredVariable(
                            graph.var_name(var).to_owned(),
                        ))
                    }
                },
                Node::Unary(op, arg) => {
                    instructions.push(Instruction::Unary {
                        op,
                        arg: operand_of[&arg],
                    });
                    Operand::Temp(instructions.len() as u32 - 1)
                }
                Node::Binary(op, lhs, rhs) => {
                    instructions.push(Instruction::Binary {
                        op,
                        lhs: operand_of[&lhs],
                        rhs: operand_of[&rhs],
                    });
                    Operand::Temp(instructions.len() as u32 - 1)
                }
            };
            operand_of.insert(id, operand);
        }

        let outputs: Vec<Output> = outputs
            .iter()
            .map(|(name, id)| Output {
                name: name.clone(),
                source: operand_of[id],
            })
            .collect();
        // Every temporary is reachable, hence read by a later instruction or an output.
        let mut last_use = vec![LastUse::Output; instructions.len()];
        for (index, instruction) in instructions.iter().enumerate() {
            for operand in instruction.operands() {
                if let Operand::Temp(temp) = operand {
                    last_use[temp as usize] = LastUse::Instruction(index);
                }
            }
        }
        for output in &outputs {
            if let Operand::Temp(temp) = output.source {
                last_use[temp as usize] = LastUse::Output;
            }
        }
        Ok(Program {
            inputs: inputs
                .iter()
                .map(|&var| Input {
                    name: graph.var_name(var).to_owned(),
                    var,
                })
                .collect(),
            constants,
            instructions,
            outputs,
            last_use,
        })
    }

    /// Counts of instructions by kind.
    pub fn op_counts(&self) -> OpCounts {
        let mut counts = OpCounts::default();
        for instruction in &self.instructions {
            counts.count(instruction);
        }
        counts
    }

    /// The last reader of each temporary, indexed by temporary.
    pub fn last_uses(&self) -> &[LastUse] {
        &self.last_use
    }

    /// The last reader of temporary `temp`, if it exists.
    pub fn last_use(&self, temp: usize) -> Option<LastUse> {
        self.last_use.get(temp).copied()
    }

    /// Outputs computed by no instruction (a plain input or a constant), with their index.
    pub fn passthrough_outputs(&self) -> impl Iterator<Item = (usize, &Output)> {
        self.outputs
            .iter()
            .enumerate()
            .filter(|(_, output)| !matches!(output.source, Operand::Temp(_)))
    }

    /// The most temporaries alive at once, i.e. the storage a codegen that reuses dead
    /// temporaries needs (output temporaries count as live to the end).
    pub fn peak_live_temporaries(&self) -> usize {
        let mut dying_after = vec![0usize; self.instructions.len()];
        for use_site in &self.last_use {
            if let LastUse::Instruction(index) = *use_site {
                dying_after[index] += 1;
            }
        }
        let (mut live, mut peak) = (0usize, 0usize);
        for dying in dying_after {
            live += 1; // this instruction's result
            peak = peak.max(live);
            live -= dying; // operands whose last use this was
        }
        peak
    }

    /// Runs the program on `inputs` (in declared order) and returns the outputs in order.
    pub fn interpret(&self, inputs: &[f64]) -> Result<Vec<f64>, ProgramError> {
        let mut temps = Vec::with_capacity(self.instructions.len());
        let mut outputs = vec![0.0; self.outputs.len()];
        self.interpret_into(inputs, &mut temps, &mut outputs)?;
        Ok(outputs)
    }

    /// Like [`Program::interpret`], reusing caller-owned buffers for repeated runs (`out`
    /// must have one entry per output; extra entries are left untouched).
    pub fn interpret_into(
        &self,
        inputs: &[f64],
        temps: &mut Vec<f64>,
        out: &mut [f64],
    ) -> Result<(), ProgramError> {
        if inputs.len() != self.inputs.len() {
            return Err(ProgramError::WrongInputCount {
                expected: self.inputs.len(),
                got: inputs.len(),
            });
        }
        temps.clear();
        let read = |operand: Operand, temps: &[f64]| match operand {
            Operand::Input(i) => inputs[i as usize],
            Operand::Const(i) => self.constants[i as usize],
            Operand::Temp(i) => temps[i as usize],
        };
        for instruction in &self.instructions {
            let value = match *instruction {
                Instruction::Unary { op, arg } => op.apply(read(arg, temps)),
                Instruction::Binary { op, lhs, rhs } => {
                    op.apply(read(lhs, temps), read(rhs, temps))
                }
            };
            temps.push(value);
        }
        for (target, output) in out.iter_mut().zip(&self.outputs) {
            *target = read(output.source, temps);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn named(outputs: &[NodeId]) -> Vec<(String, NodeId)> {
        outputs
            .iter()
            .enumerate()
            .map(|(i, &id)| (format!("out{i}"), id))
            .collect()
    }

    #[test]
    fn hand_built_example_has_exact_op_counts_and_liveness() {
        let mut g = Graph::new();
        let a = g.var("a");
        let b = g.var("b");
        let s = g.add(a, b);
        let square = g.mul(s, s);
        let sine = g.sin(s);
        let f = g.add(square, sine);
        let vars = [g.as_var(a).unwrap(), g.as_var(b).unwrap()];
        let program = Program::new(&g, &vars, &named(&[f])).unwrap();
        let counts = program.op_counts();
        assert_eq!(
            counts,
            OpCounts {
                add: 2,
                mul: 1,
                trig: 1,
                ..OpCounts::default()
            }
        );
        assert_eq!(counts.total(), 4);
        assert_eq!(
            counts.to_string(),
            "4 ops: 2 add, 0 sub, 1 mul, 0 div, 0 neg, 0 sqrt, 1 trig, 0 other"
        );
        // t0 = a + b; t1 = t0 * t0; t2 = sin(t0); t3 = t1 + t2
        assert_eq!(
            program.last_uses(),
            &[
                LastUse::Instruction(2),
                LastUse::Instruction(3),
                LastUse::Instruction(3),
                LastUse::Output
            ]
        );
        assert_eq!(program.peak_live_temporaries(), 3);
        let (av, bv) = (0.4f64, -1.1f64);
        let expected = (av + bv) * (av + bv) + (av + bv).sin();
        assert_eq!(program.interpret(&[av, bv]).unwrap(), vec![expected]);
    }

    #[test]
    fn shared_subexpressions_are_computed_once_across_outputs() {
        let mut g = Graph::new();
        let x = g.var("x");
        let y = g.var("y");
        let xy = g.mul(x, y);
        let c = g.cos(xy);
        let o1 = g.add(c, x);
        let o2 = g.sub(c, y);
        let vars = [g.as_var(x).unwrap(), g.as_var(y).unwrap()];
        let program = Program::new(&g, &vars, &named(&[o1, o2])).unwrap();
        // x*y and cos once, then one add and one sub.
        assert_eq!(program.instructions.len(), 4);
        assert_eq!(program.instructions.len(), g.size(&[o1, o2]) - 2);
    }

    #[test]
    fn passthrough_outputs_need_no_instruction() {
        let mut g = Graph::new();
        let a = g.var("a");
        let k = g.constant(2.5).unwrap();
        let vars = [g.as_var(a).unwrap()];
        let program =
            Program::new(&g, &vars, &[("same".to_owned(), a), ("gain".to_owned(), k)]).unwrap();
        assert!(program.instructions.is_empty());
        let passthrough: Vec<usize> = program.passthrough_outputs().map(|(i, _)| i).collect();
        assert_eq!(passthrough, vec![0, 1]);
        assert_eq!(program.outputs[0].source, Operand::Input(0));
        assert_eq!(program.outputs[1].source, Operand::Const(0));
        assert_eq!(program.interpret(&[7.0]).unwrap(), vec![7.0, 2.5]);
        assert_eq!(program.peak_live_temporaries(), 0);
    }

    #[test]
    fn bad_declarations_and_inputs_are_errors() {
        let mut g = Graph::new();
        let a = g.var("a");
        let b = g.var("b");
        let f = g.mul(a, b);
        let va = g.as_var(a).unwrap();
        let vb = g.as_var(b).unwrap();
        assert_eq!(
            Program::new(&g, &[va], &named(&[f])),
            Err(ProgramError::UndeclaredVariable("b".into()))
        );
        assert_eq!(
            Program::new(&g, &[va, va, vb], &named(&[f])),
            Err(ProgramError::DuplicateInput("a".into()))
        );
        assert_eq!(
            Program::new(&g, &[va, vb], &[("z".into(), f), ("z".into(), a)]),
            Err(ProgramError::DuplicateOutput("z".into()))
        );
        let program = Program::new(&g, &[va, vb], &named(&[f])).unwrap();
        assert_eq!(
            program.interpret(&[1.0]),
            Err(ProgramError::WrongInputCount {
                expected: 2,
                got: 1
            })
        );
    }

    /// Random DAG over all ops (values may be NaN outside domains; both sides must agree
    /// bit for bit, NaN included, since they run the same f64 operations).
    fn random_graph(g: &mut Graph, rng: &mut ChaCha8Rng, vars: usize, n: usize) -> Vec<NodeId> {
        let mut pool: Vec<NodeId> = (0..vars).map(|i| g.var(&format!("v{i}"))).collect();
        for _ in 0..n {
            let window = pool.len().min(30);
            let a = pool[pool.len() - 1 - rng.random_range(0..window)];
            let b = pool[pool.len() - 1 - rng.random_range(0..window)];
            let node = if rng.random_bool(0.15) {
                let k = g.constant(rng.random_range(-2.0..2.0)).unwrap();
                g.mul(a, k)
            } else if rng.random_bool(0.5) {
                let op = UnaryOp::ALL[rng.random_range(0..UnaryOp::ALL.len())];
                g.unary(op, a)
            } else {
                let op = BinaryOp::ALL[rng.random_range(0..BinaryOp::ALL.len())];
                g.binary(op, a, b)
            };
            pool.push(node);
        }
        pool
    }

    #[test]
    fn interpreter_matches_graph_evaluation_on_random_graphs() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for trial in 0..20 {
            let mut g = Graph::new();
            let pool = random_graph(&mut g, &mut rng, 5, 300);
            let outputs: Vec<NodeId> = (0..8)
                .map(|_| pool[rng.random_range(0..pool.len())])
                .collect();
            let inputs: Vec<VarId> = g.vars().collect();
            let program = Program::new(&g, &inputs, &named(&outputs)).unwrap();
            // Dead-code free: one instruction per reachable non-leaf node.
            let non_leaves = g
                .reachable(&outputs)
                .into_iter()
                .filter(|&id| !g.node(id).is_leaf())
                .count();
            assert_eq!(program.instructions.len(), non_leaves);
            assert_eq!(program.op_counts().total(), non_leaves);
            for _ in 0..10 {
                let point: Vec<f64> = (0..5).map(|_| rng.random_range(-1.5..1.5)).collect();
                let want = g.eval_many(&outputs, &point).unwrap();
                let got = program.interpret(&point).unwrap();
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&want), bits(&got), "trial {trial} at {point:?}");
            }
        }
    }
}
