//! Bounded, deterministic algebraic simplification of graph roots with egg (equality
//! saturation), returning cheaper roots in the same [`Graph`] or the original ones.
//!
//! Pipeline: the DAG below the roots is copied into an egg `EGraph` (shared nodes stay shared),
//! a fixed rule set runs under [`Limits`] on iterations and e-nodes, the cheapest form of each
//! root under a weighted op count ([`node_cost`]) is extracted and rebuilt through the graph's
//! smart constructors. The result is kept only if its DAG cost is strictly lower; otherwise, or
//! (by default) when a limit stopped the run, the original roots come back unchanged and the
//! [`SimplifyReport`] says why.
//!
//! Determinism: egg's runner has a wall-clock limit (5 s by default) that would make results
//! depend on machine speed and load; it is set to ten years here, so only the iteration and
//! e-node limits, which are counted, can stop a run. egg itself hashes with a fixed hasher and
//! iterates in insertion order, and this module never iterates a hash map, so the same input
//! always gives the same output.
//!
//! Soundness: every rule holds for finite reals wherever the input expression is defined.
//! `x/x = 1` is deliberately absent (false at `x = 0`, and the rule set has no way to prove
//! `x != 0`); `0/x = 0` is guarded so it never fires on a literal zero divisor.

use std::time::Duration;

use egg::{
    define_language, rewrite, Analysis, CostFunction, DidMerge, EGraph, Extractor, Id, Language,
    Rewrite, Runner, StopReason, Subst,
};

use crate::graph::{BinaryOp, FastMap, Graph, Node, NodeId, UnaryOp, VarId};

/// Bounds on one equality-saturation run. Both are counted (never timed), so a run stops at
/// the same point on every machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Maximum rewrite iterations.
    pub iterations: usize,
    /// Maximum e-nodes in the e-graph.
    pub nodes: usize,
}

impl Default for Limits {
    /// 12 iterations and 20 000 e-nodes: enough to saturate typical Jacobian entries in a few
    /// milliseconds.
    fn default() -> Self {
        Limits {
            iterations: 12,
            nodes: 20_000,
        }
    }
}

/// What to do with the extracted result when a limit stopped the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum OnLimit {
    /// Return the original roots (the conservative default).
    #[default]
    FallBack,
    /// Still use the best form found if it is cheaper. Sound (an interrupted e-graph only holds
    /// proven equalities) and still deterministic (limits are counted).
    UseBest,
}

/// Options of a simplification run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct SimplifyOptions {
    /// Bounds of the run.
    pub limits: Limits,
    /// Policy when a bound is reached.
    pub on_limit: OnLimit,
}

/// Why the egg run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopKind {
    /// No rule could add anything new: the e-graph holds every form the rules reach.
    Saturated,
    /// [`Limits::iterations`] was reached.
    IterationLimit,
    /// [`Limits::nodes`] was reached.
    NodeLimit,
    /// egg was not run (all roots were leaves).
    NotRun,
}

/// What was returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// New, strictly cheaper roots were returned.
    Simplified,
    /// A limit stopped the run and [`OnLimit::FallBack`] returned the original roots.
    FellBackOnLimit,
    /// The best extracted form was not cheaper; the original roots were returned.
    NotCheaper,
    /// Nothing to do (all roots were constants or variables).
    Trivial,
}

/// Account of one simplification run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimplifyReport {
    /// What was returned.
    pub outcome: Outcome,
    /// Why egg stopped.
    pub stop: StopKind,
    /// Iterations egg ran.
    pub iterations: usize,
    /// E-nodes in the final e-graph.
    pub egraph_nodes: usize,
    /// Weighted DAG cost ([`dag_cost`]) of the input roots.
    pub cost_before: f64,
    /// Weighted DAG cost of the returned roots (equals `cost_before` on fallback).
    pub cost_after: f64,
}

/// Cost of one unary op in the weighted op count: add-like ops 1, division and square root
/// 4, transcendental functions 8 (rough relative latencies on an FPU-less microcontroller's
/// soft-float library, where a division costs several multiplies and `sin` tens).
pub fn unary_cost(op: UnaryOp) -> f64 {
    match op {
        UnaryOp::Neg | UnaryOp::Abs => 1.0,
        UnaryOp::Sqrt => 4.0,
        UnaryOp::Sin
        | UnaryOp::Cos
        | UnaryOp::Tan
        | UnaryOp::Asin
        | UnaryOp::Acos
        | UnaryOp::Atan
        | UnaryOp::Exp
        | UnaryOp::Ln => 8.0,
    }
}

/// Cost of one binary op in the weighted op count (see [`unary_cost`]).
pub fn binary_cost(op: BinaryOp) -> f64 {
    match op {
        BinaryOp::Add | BinaryOp::Sub | BinaryOp::Mul => 1.0,
        BinaryOp::Div => 4.0,
        BinaryOp::Pow | BinaryOp::Atan2 => 8.0,
    }
}

/// Weighted cost of one graph node; leaves are free.
pub fn node_cost(node: Node) -> f64 {
    match node {
        Node::Const(_) | Node::Var(_) => 0.0,
        Node::Unary(op, _) => unary_cost(op),
        Node::Binary(op, _, _) => binary_cost(op),
    }
}

/// Weighted op count of computing all `roots` once, each shared node counted once: the cost
/// of the straight-line program that computes them.
pub fn dag_cost(graph: &Graph, roots: &[NodeId]) -> f64 {
    graph
        .reachable(roots)
        .into_iter()
        .map(|id| node_cost(graph.node(id)))
        .sum()
}

/// A finite f64 literal stored by its bits, so it can be an ordered, hashable egg leaf.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
struct Literal(u64);

impl Literal {
    /// `None` unless `value` is finite; `-0.0` is stored as `0.0` like in [`Graph`].
    fn new(value: f64) -> Option<Literal> {
        value.is_finite().then(|| Literal((value + 0.0).to_bits()))
    }

    fn value(self) -> f64 {
        f64::from_bits(self.0)
    }
}

impl std::fmt::Display for Literal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.value())
    }
}

impl std::str::FromStr for Literal {
    type Err = ();
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let value: f64 = text.parse().map_err(|_| ())?;
        Literal::new(value).ok_or(())
    }
}

/// A graph variable as an egg leaf, written `$index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
struct VarLeaf(u32);

impl std::fmt::Display for VarLeaf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "${}", self.0)
    }
}

impl std::str::FromStr for VarLeaf {
    type Err = ();
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let digits = text.strip_prefix('$').ok_or(())?;
        digits.parse().map(VarLeaf).map_err(|_| ())
    }
}

define_language! {
    /// The graph's op set as an egg language.
    enum Math {
        "+" = Add([Id; 2]),
        "-" = Sub([Id; 2]),
        "*" = Mul([Id; 2]),
        "/" = Div([Id; 2]),
        "pow" = Pow([Id; 2]),
        "atan2" = Atan2([Id; 2]),
        "neg" = Neg([Id; 1]),
        "sqrt" = Sqrt([Id; 1]),
        "sin" = Sin([Id; 1]),
        "cos" = Cos([Id; 1]),
        "tan" = Tan([Id; 1]),
        "asin" = Asin([Id; 1]),
        "acos" = Acos([Id; 1]),
        "atan" = Atan([Id; 1]),
        "abs" = Abs([Id; 1]),
        "exp" = Exp([Id; 1]),
        "ln" = Ln([Id; 1]),
        Num(Literal),
        Var(VarLeaf),
    }
}

impl Math {
    /// The graph op of an operator e-node, with its operands.
    fn as_graph_op(&self) -> Option<(GraphOp, [Id; 2])> {
        use BinaryOp as B;
        use UnaryOp as U;
        let unary = |op, [a]: [Id; 1]| Some((GraphOp::Unary(op), [a, a]));
        let binary = |op, ids: [Id; 2]| Some((GraphOp::Binary(op), ids));
        match *self {
            Math::Add(ids) => binary(B::Add, ids),
            Math::Sub(ids) => binary(B::Sub, ids),
            Math::Mul(ids) => binary(B::Mul, ids),
            Math::Div(ids) => binary(B::Div, ids),
            Math::Pow(ids) => binary(B::Pow, ids),
            Math::Atan2(ids) => binary(B::Atan2, ids),
            Math::Neg(ids) => unary(U::Neg, ids),
            Math::Sqrt(ids) => unary(U::Sqrt, ids),
            Math::Sin(ids) => unary(U::Sin, ids),
            Math::Cos(ids) => unary(U::Cos, ids),
            Math::Tan(ids) => unary(U::Tan, ids),
            Math::Asin(ids) => unary(U::Asin, ids),
            Math::Acos(ids) => unary(U::Acos, ids),
            Math::Atan(ids) => unary(U::Atan, ids),
            Math::Abs(ids) => unary(U::Abs, ids),
            Math::Exp(ids) => unary(U::Exp, ids),
            Math::Ln(ids) => unary(U::Ln, ids),
            Math::Num(_) | Math::Var(_) => None,
        }
    }

    fn from_unary(op: UnaryOp, a: Id) -> Math {
        let ids = [a];
        match op {
            UnaryOp::Neg => Math::Neg(ids),
            UnaryOp::Sqrt => Math::Sqrt(ids),
            UnaryOp::Sin => Math::Sin(ids),
            UnaryOp::Cos => Math::Cos(ids),
            UnaryOp::Tan => Math::Tan(ids),
            UnaryOp::Asin => Math::Asin(ids),
            UnaryOp::Acos => Math::Acos(ids),
            UnaryOp::Atan => Math::Atan(ids),
            UnaryOp::Abs => Math::Abs(ids),
            UnaryOp::Exp => Math::Exp(ids),
            UnaryOp::Ln => Math::Ln(ids),
        }
    }

    fn from_binary(op: BinaryOp, a: Id, b: Id) -> Math {
        let ids = [a, b];
        match op {
            BinaryOp::Add => Math::Add(ids),
            BinaryOp::Sub => Math::Sub(ids),
            BinaryOp::Mul => Math::Mul(ids),
            BinaryOp::Div => Math::Div(ids),
            BinaryOp::Pow => Math::Pow(ids),
            BinaryOp::Atan2 => Math::Atan2(ids),
        }
    }
}

/// A graph op, for translating e-nodes back.
#[derive(Clone, Copy)]
enum GraphOp {
    Unary(UnaryOp),
    Binary(BinaryOp),
}

/// egg analysis that folds constants: a class whose value is known gets a literal e-node,
/// computed with the same f64 ops as [`Graph`] evaluation.
#[derive(Default)]
struct ConstantFolding;

impl Analysis<Math> for ConstantFolding {
    type Data = Option<Literal>;

    fn make(egraph: &mut EGraph<Math, Self>, enode: &Math, _id: Id) -> Self::Data {
        match enode {
            Math::Num(literal) => Some(*literal),
            Math::Var(_) => None,
            _ => {
                let (op, [a, b]) = enode.as_graph_op()?;
                let value_of = |id: Id| egraph[id].data.map(Literal::value);
                let value = match op {
                    GraphOp::Unary(op) => op.apply(value_of(a)?),
                    GraphOp::Binary(op) => op.apply(value_of(a)?, value_of(b)?),
                };
                Literal::new(value)
            }
        }
    }

    fn merge(&mut self, to: &mut Self::Data, from: Self::Data) -> DidMerge {
        match (*to, from) {
            (None, Some(value)) => {
                *to = Some(value);
                DidMerge(true, false)
            }
            (Some(_), None) => DidMerge(false, true),
            (None, None) => DidMerge(false, false),
            // Two foldings of one class can differ in the last bit (reassociation changes
            // rounding); keep the first, deterministically.
            (Some(kept), Some(other)) => DidMerge(false, kept != other),
        }
    }

    fn modify(egraph: &mut EGraph<Math, Self>, id: Id) {
        if let Some(literal) = egraph[id].data {
            let literal_id = egraph.add(Math::Num(literal));
            egraph.union(id, literal_id);
            // A known constant needs no other form: pruning keeps the e-graph small.
            let id = egraph.find(id);
            egraph[id].nodes.retain(|node| node.is_leaf());
        }
    }
}

type MathGraph = EGraph<Math, ConstantFolding>;

/// Condition for `0/x = 0`: `x` is not the literal zero.
fn divisor_not_literal_zero(var: &'static str) -> impl Fn(&mut MathGraph, Id, &Subst) -> bool {
    let var: egg::Var = var.parse().expect("pattern variable");
    move |egraph, _, subst| egraph[subst[var]].data != Literal::new(0.0)
}

/// The rule set. Every rule holds for finite reals wherever its left side is defined.
fn rules() -> Vec<Rewrite<Math, ConstantFolding>> {
    let mut rules: Vec<Rewrite<Math, ConstantFolding>> = vec![
        rewrite!("add-comm"; "(+ ?a ?b)" => "(+ ?b ?a)"),
        rewrite!("mul-comm"; "(* ?a ?b)" => "(* ?b ?a)"),
        rewrite!("add-zero"; "(+ ?a 0)" => "?a"),
        rewrite!("sub-zero"; "(- ?a 0)" => "?a"),
        rewrite!("mul-one"; "(* ?a 1)" => "?a"),
        rewrite!("div-one"; "(/ ?a 1)" => "?a"),
        // Exact for finite `a` (models are finite).
        rewrite!("mul-zero"; "(* ?a 0)" => "0"),
        rewrite!("sub-self"; "(- ?a ?a)" => "0"),
        rewrite!("zero-div"; "(/ 0 ?a)" => "0" if divisor_not_literal_zero("?a")),
        rewrite!("neg-neg"; "(neg (neg ?a))" => "?a"),
        rewrite!("add-self"; "(+ ?a ?a)" => "(* 2 ?a)"),
        rewrite!("add-neg-self"; "(+ ?a (neg ?a))" => "0"),
        rewrite!("factor-one"; "(+ (* ?a ?b) ?a)" => "(* ?a (+ ?b 1))"),
        rewrite!("square"; "(pow ?a 2)" => "(* ?a ?a)"),
        rewrite!("pythagoras"; "(+ (* (sin ?a) (sin ?a)) (* (cos ?a) (cos ?a)))" => "1"),
        rewrite!("sin-odd"; "(sin (neg ?a))" => "(neg (sin ?a))"),
        rewrite!("cos-even"; "(cos (neg ?a))" => "(cos ?a)"),
        rewrite!("div-add"; "(+ (/ ?a ?c) (/ ?b ?c))" => "(/ (+ ?a ?b) ?c)"),
        rewrite!("div-sub"; "(- (/ ?a ?c) (/ ?b ?c))" => "(/ (- ?a ?b) ?c)"),
        rewrite!("neg-div"; "(/ (neg ?a) ?b)" => "(neg (/ ?a ?b))"),
        rewrite!("div-neg"; "(/ ?a (neg ?b))" => "(neg (/ ?a ?b))"),
    ];
    rules.extend(rewrite!("add-assoc"; "(+ ?a (+ ?b ?c))" <=> "(+ (+ ?a ?b) ?c)"));
    rules.extend(rewrite!("mul-assoc"; "(* ?a (* ?b ?c))" <=> "(* (* ?a ?b) ?c)"));
    rules.push(rewrite!("factor"; "(+ (* ?a ?b) (* ?a ?c))" => "(* ?a (+ ?b ?c))"));
    rules.push(rewrite!("factor-sub"; "(- (* ?a ?b) (* ?a ?c))" => "(* ?a (- ?b ?c))"));
    rules.extend(rewrite!("sub-as-add"; "(- ?a ?b)" <=> "(+ ?a (neg ?b))"));
    rules.extend(rewrite!("neg-mul"; "(* (neg ?a) ?b)" <=> "(neg (* ?a ?b))"));
    rules.push(rewrite!("neg-add"; "(+ (neg ?a) (neg ?b))" => "(neg (+ ?a ?b))"));
    rules.extend(rewrite!("mul-div"; "(* ?a (/ ?b ?c))" <=> "(/ (* ?a ?b) ?c)"));
    rules
}

/// Extraction cost: the weighted op count of the tree (shared subtrees counted per use, which
/// is what egg's extractor can compute; the final keep-or-fall-back decision uses the true
/// DAG cost).
struct WeightedCost;

impl CostFunction<Math> for WeightedCost {
    type Cost = f64;

    fn cost<C>(&mut self, enode: &Math, mut costs: C) -> f64
    where
        C: FnMut(Id) -> f64,
    {
        let own = match enode.as_graph_op() {
            None => 0.0,
            Some((GraphOp::Unary(op), _)) => unary_cost(op),
            Some((GraphOp::Binary(op), _)) => binary_cost(op),
        };
        enode.fold(own, |sum, child| sum + costs(child))
    }
}

/// egg runs need a time limit; this one is never reached, so results cannot depend on speed.
const EFFECTIVELY_NO_TIME_LIMIT: Duration = Duration::from_secs(10 * 365 * 24 * 3600);

/// A reusable simplifier: holds the compiled rule set so that simplifying thousands of small
/// Jacobian entries does not re-parse the rules each time.
pub struct Simplifier {
    rules: Vec<Rewrite<Math, ConstantFolding>>,
    options: SimplifyOptions,
}

impl Simplifier {
    /// A simplifier with `options`.
    pub fn new(options: SimplifyOptions) -> Self {
        Simplifier {
            rules: rules(),
            options,
        }
    }

    /// The options in force.
    pub fn options(&self) -> SimplifyOptions {
        self.options
    }

    /// Simplifies all `roots` jointly (one e-graph, so shared subexpressions are found and
    /// kept shared). Returns roots in the same order, and the report.
    pub fn simplify(&self, graph: &mut Graph, roots: &[NodeId]) -> (Vec<NodeId>, SimplifyReport) {
        let cost_before = dag_cost(graph, roots);
        let unchanged = |outcome, stop, iterations, egraph_nodes| SimplifyReport {
            outcome,
            stop,
            iterations,
            egraph_nodes,
            cost_before,
            cost_after: cost_before,
        };
        if roots.iter().all(|&r| graph.node(r).is_leaf()) {
            return (
                roots.to_vec(),
                unchanged(Outcome::Trivial, StopKind::NotRun, 0, 0),
            );
        }

        // Copy the DAG into an e-graph in topological order.
        let mut egraph = MathGraph::default();
        let mut class_of: FastMap<NodeId, Id> = FastMap::default();
        for id in graph.reachable(roots) {
            let enode = match graph.node(id) {
                Node::Const(value) => match Literal::new(value) {
                    Some(literal) => Math::Num(literal),
                    None => continue, // unreachable: graph constants are finite
                },
                Node::Var(var) => Math::Var(VarLeaf(var.index() as u32)),
                Node::Unary(op, a) => Math::from_unary(op, class_of[&a]),
                Node::Binary(op, a, b) => Math::from_binary(op, class_of[&a], class_of[&b]),
            };
            class_of.insert(id, egraph.add(enode));
        }
        let root_classes: Vec<Id> = roots.iter().map(|r| class_of[r]).collect();

        let limits = self.options.limits;
        let runner = Runner::default()
            .with_egraph(egraph)
            .with_iter_limit(limits.iterations)
            .with_node_limit(limits.nodes)
            .with_time_limit(EFFECTIVELY_NO_TIME_LIMIT)
            .run(&self.rules);
        let stop = match runner.stop_reason {
            Some(StopReason::Saturated) => StopKind::Saturated,
            Some(StopReason::NodeLimit(_)) => StopKind::NodeLimit,
            // Iteration limit; time limits and hooks cannot occur with this configuration.
            _ => StopKind::IterationLimit,
        };
        let iterations = runner.iterations.len();
        let egraph_nodes = runner.egraph.total_number_of_nodes();
        if stop != StopKind::Saturated && self.options.on_limit == OnLimit::FallBack {
            return (
                roots.to_vec(),
                unchanged(Outcome::FellBackOnLimit, stop, iterations, egraph_nodes),
            );
        }

        let extractor = Extractor::new(&runner.egraph, WeightedCost);
        let mut rebuilt: FastMap<Id, NodeId> = FastMap::default();
        let new_roots: Vec<NodeId> = root_classes
            .iter()
            .map(|&class| rebuild(graph, &runner.egraph, &extractor, class, &mut rebuilt))
            .collect();
        let cost_after = dag_cost(graph, &new_roots);
        if cost_after < cost_before {
            let report = SimplifyReport {
                outcome: Outcome::Simplified,
                stop,
                iterations,
                egraph_nodes,
                cost_before,
                cost_after,
            };
            (new_roots, report)
        } else {
            (
                roots.to_vec(),
                unchanged(Outcome::NotCheaper, stop, iterations, egraph_nodes),
            )
        }
    }

    /// Simplifies each root on its own (small e-graphs, cheap per Jacobian entry); repeated
    /// roots are simplified once. Returns the new roots and one report per root.
    pub fn simplify_each(
        &self,
        graph: &mut Graph,
        roots: &[NodeId],
    ) -> (Vec<NodeId>, Vec<SimplifyReport>) {
        let mut done: FastMap<NodeId, (NodeId, SimplifyReport)> = FastMap::default();
        let mut new_roots = Vec::with_capacity(roots.len());
        let mut reports = Vec::with_capacity(roots.len());
        for &root in roots {
            let (new_root, report) = match done.get(&root) {
                Some(&known) => known,
                None => {
                    let (new, report) = self.simplify(graph, &[root]);
                    done.insert(root, (new[0], report));
                    (new[0], report)
                }
            };
            new_roots.push(new_root);
            reports.push(report);
        }
        (new_roots, reports)
    }
}

/// Simplifies `roots` jointly with a one-off [`Simplifier`].
pub fn simplify(
    graph: &mut Graph,
    roots: &[NodeId],
    options: &SimplifyOptions,
) -> (Vec<NodeId>, SimplifyReport) {
    Simplifier::new(*options).simplify(graph, roots)
}

/// Rebuilds the extracted form of `class` in `graph` (iteratively: extracted trees can be
/// deep), memoised per e-class so shared classes become shared nodes.
fn rebuild(
    graph: &mut Graph,
    egraph: &MathGraph,
    extractor: &Extractor<'_, WeightedCost, Math, ConstantFolding>,
    class: Id,
    rebuilt: &mut FastMap<Id, NodeId>,
) -> NodeId {
    let class = egraph.find(class);
    let mut stack = vec![class];
    while let Some(&top) = stack.last() {
        if rebuilt.contains_key(&top) {
            stack.pop();
            continue;
        }
        let enode = extractor.find_best_node(top);
        let missing: Vec<Id> = enode
            .children()
            .iter()
            .map(|&child| egraph.find(child))
            .filter(|child| !rebuilt.contains_key(child))
            .collect();
        if !missing.is_empty() {
            stack.extend(missing);
            continue;
        }
        let built = |child: Id| rebuilt[&egraph.find(child)];
        let node = match *enode {
            Math::Num(literal) => graph.finite_constant(literal.value()),
            Math::Var(VarLeaf(index)) => graph.var_node(var_id_from_index(graph, index)),
            ref operator => match operator.as_graph_op() {
                Some((GraphOp::Unary(op), [a, _])) => {
                    let a = built(a);
                    graph.unary(op, a)
                }
                Some((GraphOp::Binary(op), [a, b])) => {
                    let (a, b) = (built(a), built(b));
                    graph.binary(op, a, b)
                }
                None => unreachable!("leaves handled above"),
            },
        };
        rebuilt.insert(top, node);
        stack.pop();
    }
    rebuilt[&class]
}

/// The graph variable with interning index `index` (it exists: it came from this graph).
fn var_id_from_index(graph: &Graph, index: u32) -> VarId {
    graph
        .var_from_index(index as usize)
        .expect("e-graph variables come from this graph")
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn simplify_default(g: &mut Graph, roots: &[NodeId]) -> (Vec<NodeId>, SimplifyReport) {
        simplify(g, roots, &SimplifyOptions::default())
    }

    #[test]
    fn factors_common_terms() {
        let mut g = Graph::new();
        let a = g.var("a");
        let b = g.var("b");
        let c = g.var("c");
        let ab = g.mul(a, b);
        let ac = g.mul(a, c);
        let sum = g.add(ab, ac);
        let (new, report) = simplify_default(&mut g, &[sum]);
        assert_eq!(report.outcome, Outcome::Simplified, "{report:?}");
        assert_eq!(report.stop, StopKind::Saturated);
        let bc = g.add(b, c);
        assert_eq!(new[0], g.mul(a, bc));
        assert_eq!(report.cost_before, 3.0);
        assert_eq!(report.cost_after, 2.0);
    }

    #[test]
    fn pythagoras_and_cancellation() {
        let mut g = Graph::new();
        let x = g.var("x");
        let y = g.var("y");
        let s = g.sin(x);
        let c = g.cos(x);
        let ss = g.mul(s, s);
        let cc = g.mul(c, c);
        let one_ish = g.add(ss, cc);
        let scaled = g.mul(one_ish, y);
        let (new, report) = simplify_default(&mut g, &[scaled]);
        assert_eq!(report.outcome, Outcome::Simplified);
        assert_eq!(report.stop, StopKind::Saturated);
        assert_eq!(new[0], y);
        // (x + y) - x = y. Cancellation under associativity never saturates (the e-graph
        // keeps growing x + x + ... + y forms), so the default policy falls back and only
        // `OnLimit::UseBest` returns the cancelled form.
        let xy = g.add(x, y);
        let back = g.sub(xy, x);
        let (new, report) = simplify_default(&mut g, &[back]);
        assert_eq!(new[0], back);
        assert_eq!(report.outcome, Outcome::FellBackOnLimit);
        let use_best = SimplifyOptions {
            on_limit: OnLimit::UseBest,
            ..SimplifyOptions::default()
        };
        let (new, report) = simplify(&mut g, &[back], &use_best);
        assert_eq!(new[0], y);
        assert_eq!(report.outcome, Outcome::Simplified);
    }

    #[test]
    fn leaves_are_trivial_and_division_by_self_is_kept() {
        let mut g = Graph::new();
        let x = g.var("x");
        let (new, report) = simplify_default(&mut g, &[x]);
        assert_eq!((new[0], report.outcome), (x, Outcome::Trivial));
        // x/x is not 1 at x = 0: the rule set must not "simplify" it.
        let q = g.div(x, x);
        let (new, report) = simplify_default(&mut g, &[q]);
        assert_eq!(new[0], q);
        assert_eq!(report.outcome, Outcome::NotCheaper);
    }

    #[test]
    fn tiny_limits_fall_back_to_the_original() {
        let mut g = Graph::new();
        let vars: Vec<NodeId> = (0..6).map(|i| g.var(&format!("x{i}"))).collect();
        // A sum of six terms: commutativity applies at once (no saturation in one iteration)
        // and associativity explores far more than 30 e-nodes.
        let p = g.sum(vars.iter().copied());
        let tiny = SimplifyOptions {
            limits: Limits {
                iterations: 1,
                nodes: 10_000,
            },
            on_limit: OnLimit::FallBack,
        };
        let (new, report) = simplify(&mut g, &[p], &tiny);
        assert_eq!(new, vec![p]);
        assert_eq!(report.outcome, Outcome::FellBackOnLimit);
        assert_eq!(report.stop, StopKind::IterationLimit);
        assert_eq!(report.cost_after, report.cost_before);
        let few_nodes = SimplifyOptions {
            limits: Limits {
                iterations: 100,
                nodes: 30,
            },
            on_limit: OnLimit::FallBack,
        };
        let (new, report) = simplify(&mut g, &[p], &few_nodes);
        assert_eq!(new, vec![p]);
        assert_eq!(report.stop, StopKind::NodeLimit);
        // With UseBest the run is still stopped, but no sum of six terms is cheaper than
        // five additions, so the original comes back as NotCheaper.
        let use_best = SimplifyOptions {
            on_limit: OnLimit::UseBest,
            ..few_nodes
        };
        let (new, report) = simplify(&mut g, &[p], &use_best);
        assert_eq!(new, vec![p]);
        assert_eq!(report.outcome, Outcome::NotCheaper);
    }

    /// Random arithmetic-heavy expression, finite everywhere (denominators kept positive).
    fn random_expr(g: &mut Graph, rng: &mut ChaCha8Rng, vars: &[NodeId], depth: u32) -> NodeId {
        if depth == 0 || rng.random_bool(0.2) {
            return if rng.random_bool(0.7) {
                vars[rng.random_range(0..vars.len())]
            } else {
                // Small integers make factoring and folding opportunities likely.
                g.constant(rng.random_range(-3..=3) as f64).unwrap()
            };
        }
        let a = random_expr(g, rng, vars, depth - 1);
        let b = random_expr(g, rng, vars, depth - 1);
        match rng.random_range(0..9) {
            0 | 1 => g.add(a, b),
            2 => g.sub(a, b),
            3 | 4 => g.mul(a, b),
            5 => g.neg(a),
            6 => {
                let bb = g.mul(b, b);
                let one = g.one();
                let d = g.add(bb, one);
                g.div(a, d)
            }
            7 => g.sin(a),
            _ => g.cos(b),
        }
    }

    #[test]
    fn simplified_roots_are_numerically_equal_and_never_dearer() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut g = Graph::new();
        let vars: Vec<NodeId> = ["x", "y", "z"].iter().map(|n| g.var(n)).collect();
        let roots: Vec<NodeId> = (0..60)
            .map(|_| random_expr(&mut g, &mut rng, &vars, 4))
            .collect();
        for on_limit in [OnLimit::FallBack, OnLimit::UseBest] {
            let options = SimplifyOptions {
                on_limit,
                ..SimplifyOptions::default()
            };
            check_equivalent_and_not_dearer(&mut g, &roots, &Simplifier::new(options), &mut rng);
        }
    }

    fn check_equivalent_and_not_dearer(
        g: &mut Graph,
        roots: &[NodeId],
        simplifier: &Simplifier,
        rng: &mut ChaCha8Rng,
    ) {
        let (each, reports) = simplifier.simplify_each(g, roots);
        let (joint, joint_report) = simplifier.simplify(g, roots);
        let simplified = reports
            .iter()
            .filter(|r| r.outcome == Outcome::Simplified)
            .count();
        eprintln!(
            "{:?}: {simplified}/{} roots simplified alone; joint: {:?}, cost {} -> {}",
            simplifier.options().on_limit,
            roots.len(),
            joint_report.outcome,
            joint_report.cost_before,
            joint_report.cost_after
        );
        let saturated = reports
            .iter()
            .filter(|r| r.stop == StopKind::Saturated)
            .count();
        eprintln!("{saturated}/{} saturated alone", roots.len());
        assert!(simplified > 0);
        for (report, (&old, &new)) in reports.iter().zip(roots.iter().zip(&each)) {
            assert!(report.cost_after <= report.cost_before);
            assert!(dag_cost(g, &[new]) <= dag_cost(g, &[old]));
        }
        assert!(dag_cost(g, &joint) <= dag_cost(g, roots));
        let total_before: f64 = reports.iter().map(|r| r.cost_before).sum();
        let total_after: f64 = reports.iter().map(|r| r.cost_after).sum();
        eprintln!("summed per-root cost {total_before} -> {total_after}");
        let mut original = g.evaluator(roots);
        let mut alone = g.evaluator(&each);
        let mut together = g.evaluator(&joint);
        for _ in 0..50 {
            let point: Vec<f64> = (0..3).map(|_| rng.random_range(-2.0..2.0)).collect();
            let want = original.eval(&point).unwrap();
            for got in [alone.eval(&point).unwrap(), together.eval(&point).unwrap()] {
                for (k, (&w, &h)) in want.iter().zip(&got).enumerate() {
                    assert!(
                        (w - h).abs() <= 1e-9 * w.abs().max(1.0),
                        "root {k}: {} = {w} but simplified {} = {h}",
                        g.display(roots[k]),
                        g.display(each[k])
                    );
                }
            }
        }
    }

    #[test]
    fn same_input_gives_the_same_output() {
        let build = || {
            let mut rng = ChaCha8Rng::seed_from_u64(99);
            let mut g = Graph::new();
            let vars: Vec<NodeId> = ["x", "y", "z"].iter().map(|n| g.var(n)).collect();
            let roots: Vec<NodeId> = (0..20)
                .map(|_| random_expr(&mut g, &mut rng, &vars, 4))
                .collect();
            (g, roots)
        };
        let run = || {
            let (mut g, roots) = build();
            let (new, report) = simplify_default(&mut g, &roots);
            let rendered: Vec<String> = new.iter().map(|&r| g.display(r).to_string()).collect();
            let ops: Vec<Node> = g.reachable(&new).into_iter().map(|id| g.node(id)).collect();
            (new, rendered, ops, report)
        };
        let first = run();
        let second = run();
        assert_eq!(first.0, second.0);
        assert_eq!(first.1, second.1);
        assert_eq!(first.2, second.2);
        assert_eq!(first.3, second.3);
        // Re-simplifying in the same graph is stable too.
        let (mut g, roots) = build();
        let (a, _) = simplify_default(&mut g, &roots);
        let (b, _) = simplify_default(&mut g, &roots);
        assert_eq!(a, b);
    }
}
