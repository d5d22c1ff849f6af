//! A hash-consed scalar expression DAG: the one representation every symbolic step of
//! nav-synth (differentiation, simplification, program emission) reads and writes.
//!
//! Design points:
//! - Nodes live in one arena ([`Graph`]) and are addressed by [`NodeId`], a `u32` index.
//!   A node's operands always have smaller ids, so **id order is a topological order**; every
//!   traversal in this crate exploits that instead of recursing (graphs may be 10^5 deep).
//! - Hash-consing: building a structurally equal node twice returns the same id. Operands of
//!   commutative ops (`+`, `*`) are sorted by id first, so `a*b` and `b*a` are one node.
//! - The smart constructors ([`Graph::add`], [`Graph::mul`], ...) fold constants and apply a few
//!   cheap identities that hold for all *finite* operands (`x*0 = 0`, `x-x = 0`, `0/x = 0` for
//!   symbolic `x`, ...). Navigation models are finite by construction (a model whose values
//!   become infinite or NaN is already broken), and this is what makes structural zeros of
//!   Jacobians come out as the literal constant 0, so [`Graph::is_zero`] is exact structure.
//! - Each node records the sorted set of variables it depends on (its *support*), interned so
//!   that the many nodes sharing a support share one allocation. Support queries are O(1).

use std::collections::HashMap;
use std::fmt;
use std::hash::{BuildHasherDefault, Hash, Hasher};

/// Index of a node in a [`Graph`]. Small and `Copy`; only meaningful for the graph that made it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(u32);

impl NodeId {
    /// The position of this node in its graph (also its topological rank).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// Index of an interned variable name in a [`Graph`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct VarId(u32);

impl VarId {
    /// The position of this variable in interning order; environments given as slices are
    /// indexed by it.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// Scalar functions of one argument.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum UnaryOp {
    /// `-x`
    Neg,
    /// `sqrt(x)`
    Sqrt,
    /// `sin(x)` (radians)
    Sin,
    /// `cos(x)` (radians)
    Cos,
    /// `tan(x)` (radians)
    Tan,
    /// `asin(x)`
    Asin,
    /// `acos(x)`
    Acos,
    /// `atan(x)`
    Atan,
    /// `|x|`
    Abs,
    /// `e^x`
    Exp,
    /// Natural logarithm.
    Ln,
}

impl UnaryOp {
    /// Every unary op, for exhaustive tests and tables.
    pub const ALL: [UnaryOp; 11] = [
        UnaryOp::Neg,
        UnaryOp::Sqrt,
        UnaryOp::Sin,
        UnaryOp::Cos,
        UnaryOp::Tan,
        UnaryOp::Asin,
        UnaryOp::Acos,
        UnaryOp::Atan,
        UnaryOp::Abs,
        UnaryOp::Exp,
        UnaryOp::Ln,
    ];

    /// Evaluates the op in f64 (std's correctly-rounded-or-close libm functions).
    #[inline]
    pub fn apply(self, x: f64) -> f64 {
        match self {
            UnaryOp::Neg => -x,
            UnaryOp::Sqrt => x.sqrt(),
            UnaryOp::Sin => x.sin(),
            UnaryOp::Cos => x.cos(),
            UnaryOp::Tan => x.tan(),
            UnaryOp::Asin => x.asin(),
            UnaryOp::Acos => x.acos(),
            UnaryOp::Atan => x.atan(),
            UnaryOp::Abs => x.abs(),
            UnaryOp::Exp => x.exp(),
            UnaryOp::Ln => x.ln(),
        }
    }

    /// The function name used by [`Graph::display`] (`-` for negation).
    pub fn name(self) -> &'static str {
        match self {
            UnaryOp::Neg => "-",
            UnaryOp::Sqrt => "sqrt",
            UnaryOp::Sin => "sin",
            UnaryOp::Cos => "cos",
            UnaryOp::Tan => "tan",
            UnaryOp::Asin => "asin",
            UnaryOp::Acos => "acos",
            UnaryOp::Atan => "atan",
            UnaryOp::Abs => "abs",
            UnaryOp::Exp => "exp",
            UnaryOp::Ln => "ln",
        }
    }
}

/// Scalar functions of two arguments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum BinaryOp {
    /// `a + b` (commutative: operands stored in id order)
    Add,
    /// `a - b`
    Sub,
    /// `a * b` (commutative: operands stored in id order)
    Mul,
    /// `a / b`
    Div,
    /// `a ^ b` (`f64::powf`)
    Pow,
    /// `atan2(a, b)`: the angle of the point (x = b, y = a)
    Atan2,
}

impl BinaryOp {
    /// Every binary op, for exhaustive tests and tables.
    pub const ALL: [BinaryOp; 6] = [
        BinaryOp::Add,
        BinaryOp::Sub,
        BinaryOp::Mul,
        BinaryOp::Div,
        BinaryOp::Pow,
        BinaryOp::Atan2,
    ];

    /// Evaluates the op in f64.
    #[inline]
    pub fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            BinaryOp::Add => a + b,
            BinaryOp::Sub => a - b,
            BinaryOp::Mul => a * b,
            BinaryOp::Div => a / b,
            BinaryOp::Pow => a.powf(b),
            BinaryOp::Atan2 => a.atan2(b),
        }
    }

    /// Whether swapping the operands never changes the value (then hash-consing sorts them).
    pub fn is_commutative(self) -> bool {
        matches!(self, BinaryOp::Add | BinaryOp::Mul)
    }

    /// The infix symbol or function name used by [`Graph::display`].
    pub fn name(self) -> &'static str {
        match self {
            BinaryOp::Add => "+",
            BinaryOp::Sub => "-",
            BinaryOp::Mul => "*",
            BinaryOp::Div => "/",
            BinaryOp::Pow => "^",
            BinaryOp::Atan2 => "atan2",
        }
    }
}

/// One node of the DAG. Constants are finite and never `-0.0` (normalised to `0.0`), so
/// comparing their bits is comparing their values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Node {
    /// A finite f64 literal.
    Const(f64),
    /// A named input.
    Var(VarId),
    /// `op(arg)`
    Unary(UnaryOp, NodeId),
    /// `op(lhs, rhs)`
    Binary(BinaryOp, NodeId, NodeId),
}

// Constants are never NaN, so `==` on them is reflexive.
impl Eq for Node {}

impl Hash for Node {
    fn hash<H: Hasher>(&self, state: &mut H) {
        match *self {
            Node::Const(value) => {
                state.write_u8(0);
                state.write_u64(value.to_bits());
            }
            Node::Var(var) => {
                state.write_u8(1);
                state.write_u32(var.0);
            }
            Node::Unary(op, arg) => {
                state.write_u8(2);
                state.write_u8(op as u8);
                state.write_u32(arg.0);
            }
            Node::Binary(op, lhs, rhs) => {
                state.write_u8(3);
                state.write_u8(op as u8);
                state.write_u32(lhs.0);
                state.write_u32(rhs.0);
            }
        }
    }
}

impl Node {
    /// The operands of this node (empty for leaves), in order.
    pub fn operands(&self) -> impl Iterator<Item = NodeId> {
        let (first, second) = match *self {
            Node::Const(_) | Node::Var(_) => (None, None),
            Node::Unary(_, arg) => (Some(arg), None),
            Node::Binary(_, lhs, rhs) => (Some(lhs), Some(rhs)),
        };
        first.into_iter().chain(second)
    }

    /// Whether this node is a constant or a variable.
    pub fn is_leaf(&self) -> bool {
        matches!(self, Node::Const(_) | Node::Var(_))
    }
}

/// Errors raised while building or evaluating a graph.
#[derive(Clone, Debug, PartialEq)]
pub enum GraphError {
    /// A constant was NaN or infinite; models are finite.
    NonFiniteConstant(f64),
    /// Evaluation needed a variable the environment does not provide.
    MissingVariable(String),
}

impl fmt::Display for GraphError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GraphError::NonFiniteConstant(value) => {
                write!(
                    f,
                    "constant {value} is not finite; model constants must be finite"
                )
            }
            GraphError::MissingVariable(name) => {
                write!(f, "no value given for variable `{name}`")
            }
        }
    }
}

impl std::error::Error for GraphError {}

/// Values of variables for evaluation.
pub trait Env {
    /// The value of `var`, or `None` if this environment does not define it.
    fn value(&self, var: VarId) -> Option<f64>;
}

/// A slice is indexed by [`VarId::index`].
impl Env for [f64] {
    fn value(&self, var: VarId) -> Option<f64> {
        self.get(var.index()).copied()
    }
}

impl Env for Vec<f64> {
    fn value(&self, var: VarId) -> Option<f64> {
        self.as_slice().value(var)
    }
}

/// Adapts a closure `Fn(VarId) -> Option<f64>` into an [`Env`].
pub struct FnEnv<F>(pub F);

impl<F: Fn(VarId) -> Option<f64>> Env for FnEnv<F> {
    fn value(&self, var: VarId) -> Option<f64> {
        (self.0)(var)
    }
}

/// A fast, deterministic hasher (the multiply-rotate scheme used by rustc) for the node table:
/// keys are a few small integers, and std's DoS-resistant SipHash would dominate build time.
#[derive(Default, Clone, Copy)]
pub(crate) struct FastHasher {
    hash: u64,
}

impl FastHasher {
    const SEED: u64 = 0x51_7c_c1_b7_27_22_0a_95;

    #[inline]
    fn mix(&mut self, word: u64) {
        self.hash = (self.hash.rotate_left(5) ^ word).wrapping_mul(Self::SEED);
    }
}

impl Hasher for FastHasher {
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.mix(u64::from_le_bytes(word));
        }
    }
    fn write_u8(&mut self, i: u8) {
        self.mix(u64::from(i));
    }
    fn write_u32(&mut self, i: u32) {
        self.mix(u64::from(i));
    }
    fn write_u64(&mut self, i: u64) {
        self.mix(i);
    }
    fn write_usize(&mut self, i: usize) {
        self.mix(i as u64);
    }
    fn finish(&self) -> u64 {
        self.hash
    }
}

/// Hash map with [`FastHasher`]; only ever used for lookups, never iterated, so its order
/// cannot leak into results.
pub(crate) type FastMap<K, V> = HashMap<K, V, BuildHasherDefault<FastHasher>>;

/// Interned sorted variable sets: `sets[i]` is the support with id `i`; id 0 is the empty set.
#[derive(Clone, Debug)]
struct SupportTable {
    sets: Vec<Vec<VarId>>,
    by_contents: FastMap<Vec<VarId>, u32>,
    unions: FastMap<(u32, u32), u32>,
}

impl SupportTable {
    fn new() -> Self {
        let mut by_contents = FastMap::default();
        by_contents.insert(Vec::new(), 0);
        SupportTable {
            sets: vec![Vec::new()],
            by_contents,
            unions: FastMap::default(),
        }
    }

    fn intern(&mut self, set: Vec<VarId>) -> u32 {
        if let Some(&id) = self.by_contents.get(&set) {
            return id;
        }
        let id = self.sets.len() as u32;
        self.sets.push(set.clone());
        self.by_contents.insert(set, id);
        id
    }

    fn union(&mut self, a: u32, b: u32) -> u32 {
        if a == b || b == 0 {
            return a;
        }
        if a == 0 {
            return b;
        }
        let key = (a.min(b), a.max(b));
        if let Some(&id) = self.unions.get(&key) {
            return id;
        }
        let merged = merge_sorted(&self.sets[a as usize], &self.sets[b as usize]);
        // A subset union returns the larger set without re-hashing it.
        let id = if merged.len() == self.sets[a as usize].len() {
            a
        } else if merged.len() == self.sets[b as usize].len() {
            b
        } else {
            self.intern(merged)
        };
        self.unions.insert(key, id);
        id
    }
}

/// Union of two sorted, duplicate-free slices.
fn merge_sorted(a: &[VarId], b: &[VarId]) -> Vec<VarId> {
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => {
                out.push(a[i]);
                i += 1;
            }
            std::cmp::Ordering::Greater => {
                out.push(b[j]);
                j += 1;
            }
            std::cmp::Ordering::Equal => {
                out.push(a[i]);
                i += 1;
                j += 1;
            }
        }
    }
    out.extend_from_slice(&a[i..]);
    out.extend_from_slice(&b[j..]);
    out
}

/// The arena of hash-consed nodes plus interned variable names.
///
/// All constructors take operands that were made by this same graph; ids from another graph
/// are a programming error (they index out of range and panic, like a stale slice index).
#[derive(Clone, Debug)]
pub struct Graph {
    nodes: Vec<Node>,
    support_of: Vec<u32>,
    table: FastMap<Node, NodeId>,
    supports: SupportTable,
    var_names: Vec<String>,
    var_by_name: HashMap<String, VarId>,
    var_nodes: Vec<NodeId>,
    pub(crate) derivative_cache: FastMap<(NodeId, VarId), NodeId>,
}

impl Default for Graph {
    fn default() -> Self {
        Self::new()
    }
}

impl Graph {
    /// An empty graph.
    pub fn new() -> Self {
        Graph {
            nodes: Vec::new(),
            support_of: Vec::new(),
            table: FastMap::default(),
            supports: SupportTable::new(),
            var_names: Vec::new(),
            var_by_name: HashMap::new(),
            var_nodes: Vec::new(),
            derivative_cache: FastMap::default(),
        }
    }

    /// Number of nodes in the arena (reachable or not).
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the arena has no nodes.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Whether `id` belongs to this graph's range.
    pub fn contains(&self, id: NodeId) -> bool {
        id.index() < self.nodes.len()
    }

    /// The node behind `id`.
    pub fn node(&self, id: NodeId) -> Node {
        self.nodes[id.index()]
    }

    /// All node ids in topological (creation) order.
    pub fn ids(&self) -> impl Iterator<Item = NodeId> {
        (0..self.nodes.len() as u32).map(NodeId)
    }

    /// Inserts `node` unless an equal node exists; returns the (possibly existing) id.
    /// Callers guarantee operands exist and commutative operands are sorted.
    fn intern(&mut self, node: Node) -> NodeId {
        if let Some(&id) = self.table.get(&node) {
            return id;
        }
        let support = match node {
            Node::Const(_) => 0,
            Node::Var(var) => self.supports.intern(vec![var]),
            Node::Unary(_, arg) => self.support_of[arg.index()],
            Node::Binary(_, lhs, rhs) => {
                let (a, b) = (self.support_of[lhs.index()], self.support_of[rhs.index()]);
                self.supports.union(a, b)
            }
        };
        let id = NodeId(
            u32::try_from(self.nodes.len()).expect("graph exceeds 2^32 nodes (out of memory)"),
        );
        self.nodes.push(node);
        self.support_of.push(support);
        self.table.insert(node, id);
        id
    }

    /// The constant `value`; `-0.0` becomes `0.0`. Errors on NaN and infinities.
    pub fn constant(&mut self, value: f64) -> Result<NodeId, GraphError> {
        if !value.is_finite() {
            return Err(GraphError::NonFiniteConstant(value));
        }
        Ok(self.finite_constant(value))
    }

    /// Interns a value already known to be finite (folds, literals in rules).
    pub(crate) fn finite_constant(&mut self, value: f64) -> NodeId {
        debug_assert!(value.is_finite());
        // `+ 0.0` maps -0.0 to 0.0 and leaves every other value unchanged.
        self.intern(Node::Const(value + 0.0))
    }

    /// The constant 0.
    pub fn zero(&mut self) -> NodeId {
        self.finite_constant(0.0)
    }

    /// The constant 1.
    pub fn one(&mut self) -> NodeId {
        self.finite_constant(1.0)
    }

    /// The variable called `name`, interning the name on first use.
    pub fn var(&mut self, name: &str) -> NodeId {
        if let Some(&var) = self.var_by_name.get(name) {
            return self.var_nodes[var.index()];
        }
        let var = VarId(self.var_names.len() as u32);
        self.var_names.push(name.to_owned());
        self.var_by_name.insert(name.to_owned(), var);
        let node = self.intern(Node::Var(var));
        self.var_nodes.push(node);
        node
    }

    /// The id of the variable called `name`, if it was ever created.
    pub fn var_id(&self, name: &str) -> Option<VarId> {
        self.var_by_name.get(name).copied()
    }

    /// The name of `var`.
    pub fn var_name(&self, var: VarId) -> &str {
        &self.var_names[var.index()]
    }

    /// The variable with interning index `index`, if there is one.
    pub fn var_from_index(&self, index: usize) -> Option<VarId> {
        (index < self.var_names.len()).then_some(VarId(index as u32))
    }

    /// The node of `var`.
    pub fn var_node(&self, var: VarId) -> NodeId {
        self.var_nodes[var.index()]
    }

    /// Number of interned variables; slices used as [`Env`] need this length.
    pub fn var_count(&self) -> usize {
        self.var_names.len()
    }

    /// All variables in interning order.
    pub fn vars(&self) -> impl Iterator<Item = VarId> {
        (0..self.var_names.len() as u32).map(VarId)
    }

    /// The value of `id` if it is a constant node.
    pub fn as_const(&self, id: NodeId) -> Option<f64> {
        match self.node(id) {
            Node::Const(value) => Some(value),
            _ => None,
        }
    }

    /// The variable of `id` if it is a variable node.
    pub fn as_var(&self, id: NodeId) -> Option<VarId> {
        match self.node(id) {
            Node::Var(var) => Some(var),
            _ => None,
        }
    }

    /// Whether `id` is literally the constant 0. Exact: the smart constructors turn every
    /// structurally-zero expression they can see (`x*0`, `0/x`, `x-x`, folds) into that node.
    pub fn is_zero(&self, id: NodeId) -> bool {
        self.as_const(id) == Some(0.0)
    }

    /// Whether `id` is literally the constant 1.
    pub fn is_one(&self, id: NodeId) -> bool {
        self.as_const(id) == Some(1.0)
    }

    /// The sorted set of variables `id` depends on. O(1).
    pub fn support(&self, id: NodeId) -> &[VarId] {
        &self.supports.sets[self.support_of[id.index()] as usize]
    }

    /// Whether `id` depends on `var`. O(log |support|).
    pub fn depends_on(&self, id: NodeId, var: VarId) -> bool {
        self.support(id).binary_search(&var).is_ok()
    }

    /// The sorted union of the supports of `roots`.
    pub fn support_many(&self, roots: &[NodeId]) -> Vec<VarId> {
        let mut all: Vec<VarId> = roots
            .iter()
            .flat_map(|&r| self.support(r).iter().copied())
            .collect();
        all.sort_unstable();
        all.dedup();
        all
    }

    /// Every node reachable from `roots` (roots included), in ascending id (= topological)
    /// order, each once.
    pub fn reachable(&self, roots: &[NodeId]) -> Vec<NodeId> {
        let mut seen = vec![false; self.nodes.len()];
        let mut stack: Vec<NodeId> = Vec::new();
        let mut out = Vec::new();
        for &root in roots {
            if !seen[root.index()] {
                seen[root.index()] = true;
                stack.push(root);
            }
        }
        while let Some(id) = stack.pop() {
            out.push(id);
            for operand in self.node(id).operands() {
                if !seen[operand.index()] {
                    seen[operand.index()] = true;
                    stack.push(operand);
                }
            }
        }
        out.sort_unstable();
        out
    }

    /// Number of distinct nodes (leaves included) reachable from `roots`: the DAG size.
    pub fn size(&self, roots: &[NodeId]) -> usize {
        self.reachable(roots).len()
    }

    // ----- smart constructors -------------------------------------------------------------

    /// `op(arg)` through the matching smart constructor.
    pub fn unary(&mut self, op: UnaryOp, arg: NodeId) -> NodeId {
        match op {
            UnaryOp::Neg => self.neg(arg),
            UnaryOp::Abs => self.abs(arg),
            _ => self.plain_unary(op, arg),
        }
    }

    /// `op(lhs, rhs)` through the matching smart constructor.
    pub fn binary(&mut self, op: BinaryOp, lhs: NodeId, rhs: NodeId) -> NodeId {
        match op {
            BinaryOp::Add => self.add(lhs, rhs),
            BinaryOp::Sub => self.sub(lhs, rhs),
            BinaryOp::Mul => self.mul(lhs, rhs),
            BinaryOp::Div => self.div(lhs, rhs),
            BinaryOp::Pow => self.pow(lhs, rhs),
            BinaryOp::Atan2 => self.atan2(lhs, rhs),
        }
    }

    /// Folds a unary op on a constant when the result is finite (`sqrt(-1)` stays symbolic so
    /// evaluation reports the NaN honestly); otherwise interns the node.
    fn plain_unary(&mut self, op: UnaryOp, arg: NodeId) -> NodeId {
        if let Some(value) = self.as_const(arg) {
            let folded = op.apply(value);
            if folded.is_finite() {
                return self.finite_constant(folded);
            }
        }
        self.intern(Node::Unary(op, arg))
    }

    /// Folds a binary op on two constants when the result is finite.
    fn fold_binary(&mut self, op: BinaryOp, lhs: NodeId, rhs: NodeId) -> Option<NodeId> {
        let (a, b) = (self.as_const(lhs)?, self.as_const(rhs)?);
        let folded = op.apply(a, b);
        folded.is_finite().then(|| self.finite_constant(folded))
    }

    /// Interns a binary node, sorting commutative operands.
    fn plain_binary(&mut self, op: BinaryOp, lhs: NodeId, rhs: NodeId) -> NodeId {
        let (lhs, rhs) = if op.is_commutative() && rhs < lhs {
            (rhs, lhs)
        } else {
            (lhs, rhs)
        };
        self.intern(Node::Binary(op, lhs, rhs))
    }

    /// The negated operand if `id` is `-x`.
    fn negated(&self, id: NodeId) -> Option<NodeId> {
        match self.node(id) {
            Node::Unary(UnaryOp::Neg, inner) => Some(inner),
            _ => None,
        }
    }

    /// `-x`, with `-(-x) = x`, `-(a-b) = b-a` and constant folding.
    pub fn neg(&mut self, x: NodeId) -> NodeId {
        if let Some(value) = self.as_const(x) {
            return self.finite_constant(-value);
        }
        if let Some(inner) = self.negated(x) {
            return inner;
        }
        if let Node::Binary(BinaryOp::Sub, a, b) = self.node(x) {
            return self.sub(b, a);
        }
        self.intern(Node::Unary(UnaryOp::Neg, x))
    }

    /// `a + b`, with `x+0 = x`, `a+(-b) = a-b` and constant folding.
    pub fn add(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let Some(folded) = self.fold_binary(BinaryOp::Add, a, b) {
            return folded;
        }
        if self.is_zero(a) {
            return b;
        }
        if self.is_zero(b) {
            return a;
        }
        if let Some(inner) = self.negated(b) {
            return self.sub(a, inner);
        }
        if let Some(inner) = self.negated(a) {
            return self.sub(b, inner);
        }
        self.plain_binary(BinaryOp::Add, a, b)
    }

    /// `a - b`, with `x-0 = x`, `0-x = -x`, `x-x = 0`, `a-(-b) = a+b` and constant folding.
    pub fn sub(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let Some(folded) = self.fold_binary(BinaryOp::Sub, a, b) {
            return folded;
        }
        if a == b {
            // Exact for finite operands (models are finite).
            return self.zero();
        }
        if self.is_zero(b) {
            return a;
        }
        if self.is_zero(a) {
            return self.neg(b);
        }
        if let Some(inner) = self.negated(b) {
            return self.add(a, inner);
        }
        self.plain_binary(BinaryOp::Sub, a, b)
    }

    /// `a * b`, with `x*0 = 0` (models are finite, so `inf*0` cannot arise), `x*1 = x`,
    /// `x*(-1) = -x`, `(-a)*(-b) = a*b` and constant folding.
    pub fn mul(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let Some(folded) = self.fold_binary(BinaryOp::Mul, a, b) {
            return folded;
        }
        if self.is_zero(a) || self.is_zero(b) {
            return self.zero();
        }
        if self.is_one(a) {
            return b;
        }
        if self.is_one(b) {
            return a;
        }
        if self.as_const(a) == Some(-1.0) {
            return self.neg(b);
        }
        if self.as_const(b) == Some(-1.0) {
            return self.neg(a);
        }
        if let (Some(x), Some(y)) = (self.negated(a), self.negated(b)) {
            return self.mul(x, y);
        }
        self.plain_binary(BinaryOp::Mul, a, b)
    }

    /// `a / b`, with `x/1 = x`, `x/(-1) = -x`, `0/x = 0` for any `x` other than the constant
    /// 0 (a model dividing by a symbolic zero is already broken), and constant folding.
    pub fn div(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let Some(folded) = self.fold_binary(BinaryOp::Div, a, b) {
            return folded;
        }
        if self.is_zero(a) && !self.is_zero(b) {
            return self.zero();
        }
        if self.is_one(b) {
            return a;
        }
        if self.as_const(b) == Some(-1.0) {
            return self.neg(a);
        }
        self.plain_binary(BinaryOp::Div, a, b)
    }

    /// `a ^ b`, with `x^1 = x`, `x^0 = 1` (as `powf`, also for `x = 0`), `x^2 = x*x`,
    /// `x^3`, `x^0.5 = sqrt(x)`, `x^1.5 = x*sqrt(x)`, `x^-1 = 1/x`, and constant folding.
    pub fn pow(&mut self, base: NodeId, exponent: NodeId) -> NodeId {
        if let Some(folded) = self.fold_binary(BinaryOp::Pow, base, exponent) {
            return folded;
        }
        if self.is_one(exponent) {
            return base;
        }
        if self.is_zero(exponent) {
            return self.one();
        }
        // Small constant exponents become products and roots: exact rewrites (a square root and
        // a product are correctly rounded, powf is not even required to be), and far cheaper
        // than a powf call on a microcontroller.
        match self.as_const(exponent) {
            Some(2.0) => return self.mul(base, base),
            Some(3.0) => {
                let sq = self.mul(base, base);
                return self.mul(sq, base);
            }
            Some(0.5) => return self.sqrt(base),
            Some(1.5) => {
                let root = self.sqrt(base);
                return self.mul(base, root);
            }
            Some(-1.0) => {
                let one = self.one();
                return self.div(one, base);
            }
            _ => {}
        }
        self.plain_binary(BinaryOp::Pow, base, exponent)
    }

    /// `atan2(y, x)` with constant folding.
    pub fn atan2(&mut self, y: NodeId, x: NodeId) -> NodeId {
        if let Some(folded) = self.fold_binary(BinaryOp::Atan2, y, x) {
            return folded;
        }
        self.plain_binary(BinaryOp::Atan2, y, x)
    }

    /// `sqrt(x)`.
    pub fn sqrt(&mut self, x: NodeId) -> NodeId {
        self.plain_unary(UnaryOp::Sqrt, x)
    }

    /// `sin(x)`.
    pub fn sin(&mut self, x: NodeId) -> NodeId {
        self.plain_unary(UnaryOp::Sin, x)
    }

    /// `cos(x)`.
    pub fn cos(&mut self, x: NodeId) -> NodeId {
        self.plain_unary(UnaryOp::Cos, x)
    }

    /// `tan(x)`.
    pub fn tan(&mut self, x: NodeId) -> NodeId {
        self.plain_unary(UnaryOp::Tan, x)
    }

    /// `asin(x)`.
    pub fn asin(&mut self, x: NodeId) -> NodeId {
        self.plain_unary(UnaryOp::Asin, x)
    }

    /// `acos(x)`.
    pub fn acos(&mut self, x: NodeId) -> NodeId {
        self.plain_unary(UnaryOp::Acos, x)
    }

    /// `atan(x)`.
    pub fn atan(&mut self, x: NodeId) -> NodeId {
        self.plain_unary(UnaryOp::Atan, x)
    }

    /// `|x|`, with `|-x| = |x|` and `||x|| = |x|`.
    pub fn abs(&mut self, x: NodeId) -> NodeId {
        let x = self.negated(x).unwrap_or(x);
        if matches!(self.node(x), Node::Unary(UnaryOp::Abs, _)) {
            return x;
        }
        self.plain_unary(UnaryOp::Abs, x)
    }

    /// `e^x`.
    pub fn exp(&mut self, x: NodeId) -> NodeId {
        self.plain_unary(UnaryOp::Exp, x)
    }

    /// `ln(x)`.
    pub fn ln(&mut self, x: NodeId) -> NodeId {
        self.plain_unary(UnaryOp::Ln, x)
    }

    /// `x^2` as `x*x` (one multiply, no `powf`).
    pub fn square(&mut self, x: NodeId) -> NodeId {
        self.mul(x, x)
    }

    /// Sum of `terms` (0 for none), skipping structural zeros.
    pub fn sum(&mut self, terms: impl IntoIterator<Item = NodeId>) -> NodeId {
        let mut acc = self.zero();
        for term in terms {
            acc = self.add(acc, term);
        }
        acc
    }

    /// `Σ a_i b_i` over the shorter of the two slices; zero products vanish structurally.
    pub fn dot(&mut self, a: &[NodeId], b: &[NodeId]) -> NodeId {
        let mut acc = self.zero();
        for (&x, &y) in a.iter().zip(b) {
            let product = self.mul(x, y);
            acc = self.add(acc, product);
        }
        acc
    }

    // ----- evaluation ---------------------------------------------------------------------

    /// Evaluates `id` at `env`.
    pub fn eval<E: Env + ?Sized>(&self, id: NodeId, env: &E) -> Result<f64, GraphError> {
        Ok(self.eval_many(&[id], env)?[0])
    }

    /// Evaluates many roots at once; shared subexpressions are computed once.
    pub fn eval_many<E: Env + ?Sized>(
        &self,
        roots: &[NodeId],
        env: &E,
    ) -> Result<Vec<f64>, GraphError> {
        let mut evaluator = self.evaluator(roots);
        let mut out = vec![0.0; roots.len()];
        evaluator.eval_into(env, &mut out)?;
        Ok(out)
    }

    /// Compiles `roots` into a reusable [`Evaluator`]: do this once, then evaluate at many
    /// points without re-traversing the graph.
    pub fn evaluator(&self, roots: &[NodeId]) -> Evaluator {
        let order = self.reachable(roots);
        // Slot layout: leaves first, then one slot per step in order, so a step's destination
        // is implicit and the hot loop only reads operands.
        let leaf_count = order.iter().filter(|&&id| self.node(id).is_leaf()).count();
        let mut slot_of: FastMap<NodeId, u32> = FastMap::default();
        slot_of.reserve(order.len());
        let mut slots = vec![0.0; order.len()];
        let mut vars = Vec::new();
        let mut next_leaf = 0u32;
        for &id in &order {
            match self.node(id) {
                Node::Const(value) => slots[next_leaf as usize] = value,
                Node::Var(var) => vars.push((next_leaf, var, self.var_name(var).to_owned())),
                _ => continue,
            }
            slot_of.insert(id, next_leaf);
            next_leaf += 1;
        }
        let mut steps = Vec::with_capacity(order.len() - leaf_count);
        for &id in &order {
            let step = match self.node(id) {
                Node::Const(_) | Node::Var(_) => continue,
                Node::Unary(op, arg) => Step::Unary(op, slot_of[&arg]),
                Node::Binary(op, lhs, rhs) => Step::Binary(op, slot_of[&lhs], slot_of[&rhs]),
            };
            slot_of.insert(id, (leaf_count + steps.len()) as u32);
            steps.push(step);
        }
        let outputs = roots.iter().map(|r| slot_of[r]).collect();
        Evaluator {
            slots,
            leaf_count,
            steps,
            vars,
            outputs,
        }
    }

    // ----- rewriting ----------------------------------------------------------------------

    /// Replaces variables by nodes in `root` (see [`Graph::substitute_many`]).
    pub fn substitute(&mut self, root: NodeId, map: &[(VarId, NodeId)]) -> NodeId {
        self.substitute_many(&[root], map)[0]
    }

    /// Replaces each variable in `map` by its node in all `roots`, rebuilding through the
    /// smart constructors (so substituting constants folds). Memoised across roots; subgraphs
    /// that do not mention a mapped variable are returned unchanged without being visited.
    /// If a variable appears twice in `map`, the last entry wins.
    pub fn substitute_many(&mut self, roots: &[NodeId], map: &[(VarId, NodeId)]) -> Vec<NodeId> {
        let mut replacement: FastMap<VarId, NodeId> = FastMap::default();
        for &(var, node) in map {
            replacement.insert(var, node);
        }
        let mut mapped_vars: Vec<VarId> = replacement.keys().copied().collect();
        mapped_vars.sort_unstable();
        let touches = |graph: &Graph, id: NodeId| {
            let support = graph.support(id);
            mapped_vars.iter().any(|v| support.binary_search(v).is_ok())
        };
        // Collect the affected nodes (those whose support meets the map), then rebuild them
        // in id order so operands are always rebuilt first.
        let mut seen: FastMap<NodeId, ()> = FastMap::default();
        let mut stack: Vec<NodeId> = roots
            .iter()
            .copied()
            .filter(|&r| touches(self, r))
            .collect();
        let mut affected = Vec::new();
        while let Some(id) = stack.pop() {
            if seen.insert(id, ()).is_some() {
                continue;
            }
            affected.push(id);
            for operand in self.node(id).operands() {
                if touches(self, operand) {
                    stack.push(operand);
                }
            }
        }
        affected.sort_unstable();
        let mut rebuilt: FastMap<NodeId, NodeId> = FastMap::default();
        for id in affected {
            let look = |x: NodeId| rebuilt.get(&x).copied().unwrap_or(x);
            let new_id = match self.node(id) {
                Node::Const(_) => id,
                Node::Var(var) => replacement.get(&var).copied().unwrap_or(id),
                Node::Unary(op, arg) => {
                    let arg = look(arg);
                    self.unary(op, arg)
                }
                Node::Binary(op, lhs, rhs) => {
                    let (lhs, rhs) = (look(lhs), look(rhs));
                    self.binary(op, lhs, rhs)
                }
            };
            rebuilt.insert(id, new_id);
        }
        roots
            .iter()
            .map(|r| rebuilt.get(r).copied().unwrap_or(*r))
            .collect()
    }

    // ----- display ------------------------------------------------------------------------

    /// A readable infix rendering of `id` (the DAG is printed as a tree, so shared
    /// subexpressions repeat). Output is cut with `…` after about 4000 characters so that huge
    /// expressions stay printable.
    pub fn display(&self, id: NodeId) -> DisplayNode<'_> {
        DisplayNode {
            graph: self,
            root: id,
            budget: 4000,
        }
    }
}

/// One compiled step: `op` applied to operand slots; the result goes to the next free slot.
#[derive(Clone, Copy, Debug)]
enum Step {
    Unary(UnaryOp, u32),
    Binary(BinaryOp, u32, u32),
}

/// A set of roots compiled for repeated f64 evaluation (see [`Graph::evaluator`]).
#[derive(Clone, Debug)]
pub struct Evaluator {
    /// Value of every reachable node; constants are filled at compile time.
    slots: Vec<f64>,
    /// Slots `0..leaf_count` hold constants and variables; step `i` writes `leaf_count + i`.
    leaf_count: usize,
    steps: Vec<Step>,
    /// (slot, variable, name for error messages)
    vars: Vec<(u32, VarId, String)>,
    outputs: Vec<u32>,
}

impl Evaluator {
    /// Number of roots this evaluator produces.
    pub fn output_count(&self) -> usize {
        self.outputs.len()
    }

    /// Evaluates all roots at `env` into `out` (its length must equal
    /// [`Evaluator::output_count`]; extra entries are left untouched, missing ones skipped).
    pub fn eval_into<E: Env + ?Sized>(
        &mut self,
        env: &E,
        out: &mut [f64],
    ) -> Result<(), GraphError> {
        for (slot, var, name) in &self.vars {
            self.slots[*slot as usize] = env
                .value(*var)
                .ok_or_else(|| GraphError::MissingVariable(name.clone()))?;
        }
        let slots = &mut self.slots;
        for (i, step) in self.steps.iter().enumerate() {
            let value = match *step {
                Step::Binary(BinaryOp::Add, a, b) => slots[a as usize] + slots[b as usize],
                Step::Binary(BinaryOp::Sub, a, b) => slots[a as usize] - slots[b as usize],
                Step::Binary(BinaryOp::Mul, a, b) => slots[a as usize] * slots[b as usize],
                Step::Binary(op, a, b) => op.apply(slots[a as usize], slots[b as usize]),
                Step::Unary(UnaryOp::Neg, a) => -slots[a as usize],
                Step::Unary(op, a) => op.apply(slots[a as usize]),
            };
            slots[self.leaf_count + i] = value;
        }
        let slots = &self.slots;
        for (target, &slot) in out.iter_mut().zip(&self.outputs) {
            *target = slots[slot as usize];
        }
        Ok(())
    }

    /// Evaluates all roots at `env`.
    pub fn eval<E: Env + ?Sized>(&mut self, env: &E) -> Result<Vec<f64>, GraphError> {
        let mut out = vec![0.0; self.outputs.len()];
        self.eval_into(env, &mut out)?;
        Ok(out)
    }
}

/// Infix rendering of one node; made by [`Graph::display`].
pub struct DisplayNode<'a> {
    graph: &'a Graph,
    root: NodeId,
    budget: usize,
}

/// Binding strength used to place parentheses.
fn precedence(graph: &Graph, id: NodeId) -> u8 {
    match graph.node(id) {
        // Negations bind like a sum so `a*(-b)` and `(-2)*a` keep their parentheses.
        Node::Const(value) if value < 0.0 => 1,
        Node::Const(_) | Node::Var(_) => 5,
        Node::Unary(UnaryOp::Neg, _) => 1,
        Node::Unary(_, _) => 5,
        Node::Binary(BinaryOp::Add | BinaryOp::Sub, _, _) => 1,
        Node::Binary(BinaryOp::Mul | BinaryOp::Div, _, _) => 2,
        Node::Binary(BinaryOp::Pow, _, _) => 4,
        Node::Binary(BinaryOp::Atan2, _, _) => 5,
    }
}

/// Work items of the iterative printer (an explicit stack: expressions can be 10^5 deep).
enum PrintTask {
    Text(&'static str),
    Node { id: NodeId, min_precedence: u8 },
}

impl fmt::Display for DisplayNode<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let graph = self.graph;
        let mut written = 0usize;
        let mut stack = vec![PrintTask::Node {
            id: self.root,
            min_precedence: 0,
        }];
        while let Some(task) = stack.pop() {
            if written > self.budget {
                return f.write_str("…");
            }
            let id = match task {
                PrintTask::Text(text) => {
                    written += text.len();
                    f.write_str(text)?;
                    continue;
                }
                PrintTask::Node { id, min_precedence } => {
                    if precedence(graph, id) < min_precedence {
                        written += 1;
                        f.write_str("(")?;
                        stack.push(PrintTask::Text(")"));
                        stack.push(PrintTask::Node {
                            id,
                            min_precedence: 0,
                        });
                        continue;
                    }
                    id
                }
            };
            // Children are pushed in reverse so they pop in reading order.
            match graph.node(id) {
                Node::Const(value) => {
                    let text = format!("{value}");
                    written += text.len();
                    f.write_str(&text)?;
                }
                Node::Var(var) => {
                    let name = graph.var_name(var);
                    written += name.len();
                    f.write_str(name)?;
                }
                Node::Unary(UnaryOp::Neg, arg) => {
                    written += 1;
                    f.write_str("-")?;
                    stack.push(PrintTask::Node {
                        id: arg,
                        min_precedence: 4,
                    });
                }
                Node::Unary(op, arg) => {
                    written += op.name().len() + 1;
                    f.write_str(op.name())?;
                    f.write_str("(")?;
                    stack.push(PrintTask::Text(")"));
                    stack.push(PrintTask::Node {
                        id: arg,
                        min_precedence: 0,
                    });
                }
                Node::Binary(BinaryOp::Atan2, y, x) => {
                    written += 6;
                    f.write_str("atan2(")?;
                    stack.push(PrintTask::Text(")"));
                    stack.push(PrintTask::Node {
                        id: x,
                        min_precedence: 0,
                    });
                    stack.push(PrintTask::Text(", "));
                    stack.push(PrintTask::Node {
                        id: y,
                        min_precedence: 0,
                    });
                }
                Node::Binary(op, lhs, rhs) => {
                    let (left_min, right_min, symbol) = match op {
                        BinaryOp::Add => (1, 1, " + "),
                        BinaryOp::Sub => (1, 2, " - "),
                        BinaryOp::Mul => (2, 2, "*"),
                        BinaryOp::Div => (2, 3, "/"),
                        // Right-associative: a^b^c is a^(b^c).
                        _ => (5, 4, "^"),
                    };
                    stack.push(PrintTask::Node {
                        id: rhs,
                        min_precedence: right_min,
                    });
                    stack.push(PrintTask::Text(symbol));
                    stack.push(PrintTask::Node {
                        id: lhs,
                        min_precedence: left_min,
                    });
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn hash_consing_returns_same_id_and_commutes() {
        let mut g = Graph::new();
        let a = g.var("a");
        let b = g.var("b");
        let ab = g.mul(a, b);
        let ba = g.mul(b, a);
        assert_eq!(ab, ba);
        assert_eq!(g.add(a, b), g.add(b, a));
        // Non-commutative ops keep operand order.
        assert_ne!(g.sub(a, b), g.sub(b, a));
        assert_ne!(g.div(a, b), g.div(b, a));
        assert_eq!(g.var("a"), a);
        let before = g.len();
        let _ = g.sin(ab);
        let _ = g.sin(ba);
        assert_eq!(g.len(), before + 1);
    }

    #[test]
    fn constants_normalise_negative_zero_and_reject_non_finite() {
        let mut g = Graph::new();
        assert_eq!(g.constant(-0.0), g.constant(0.0));
        let normalised = g.constant(-0.0).unwrap();
        assert_eq!(g.as_const(normalised).unwrap().to_bits(), 0);
        assert!(matches!(
            g.constant(f64::NAN),
            Err(GraphError::NonFiniteConstant(_))
        ));
        assert!(g.constant(f64::INFINITY).is_err());
        let x = g.var("x");
        let zero = g.zero();
        // -0.0 arising from folding is normalised too.
        let neg_zero = g.neg(zero);
        assert_eq!(neg_zero, zero);
        let _ = x;
    }

    #[test]
    fn smart_constructors_apply_identities() {
        let mut g = Graph::new();
        let x = g.var("x");
        let y = g.var("y");
        let zero = g.zero();
        let one = g.one();
        let two = g.constant(2.0).unwrap();
        let minus_one = g.constant(-1.0).unwrap();
        assert_eq!(g.add(x, zero), x);
        assert_eq!(g.add(zero, x), x);
        assert_eq!(g.sub(x, zero), x);
        let t = g.sub(x, x);
        assert!(g.is_zero(t));
        let t = g.mul(x, zero);
        assert!(g.is_zero(t));
        let t = g.mul(zero, x);
        assert!(g.is_zero(t));
        assert_eq!(g.mul(x, one), x);
        assert_eq!(g.div(x, one), x);
        let t = g.div(zero, x);
        assert!(g.is_zero(t));
        let nx = g.neg(x);
        assert_eq!(g.neg(nx), x);
        assert_eq!(g.mul(x, minus_one), nx);
        assert_eq!(g.sub(zero, x), nx);
        assert_eq!(g.pow(x, one), x);
        let t = g.pow(x, zero);
        assert!(g.is_one(t));
        let sum = g.add(two, two);
        assert_eq!(g.as_const(sum), Some(4.0));
        let s = g.sin(two);
        assert_eq!(g.as_const(s), Some(2f64.sin()));
        // x + (-y) = x - y
        let ny = g.neg(y);
        assert_eq!(g.add(x, ny), g.sub(x, y));
        // 0/0 and sqrt(-1) are not folded (their values are not finite).
        let zz = g.div(zero, zero);
        assert!(g.as_const(zz).is_none());
        let m1 = g.sqrt(minus_one);
        assert!(g.as_const(m1).is_none());
        assert!(g.eval(m1, &[0.0, 0.0][..]).unwrap().is_nan());
    }

    #[test]
    fn support_tracks_variables() {
        let mut g = Graph::new();
        let x = g.var("x");
        let y = g.var("y");
        let z = g.var("z");
        let xy = g.mul(x, y);
        let e = g.sin(xy);
        let f = g.add(e, z);
        let (vx, vy, vz) = (
            g.var_id("x").unwrap(),
            g.var_id("y").unwrap(),
            g.var_id("z").unwrap(),
        );
        assert_eq!(g.support(e), &[vx, vy]);
        assert_eq!(g.support(f), &[vx, vy, vz]);
        assert!(g.depends_on(f, vz));
        assert!(!g.depends_on(e, vz));
        let c = g.constant(3.0).unwrap();
        assert!(g.support(c).is_empty());
        assert_eq!(g.support_many(&[e, z]), vec![vx, vy, vz]);
    }

    #[test]
    fn eval_many_matches_direct_formula() {
        let mut g = Graph::new();
        let x = g.var("x");
        let y = g.var("y");
        let xy = g.mul(x, y);
        let s = g.sin(xy);
        let q = g.atan2(y, x);
        let d = g.div(s, q);
        let values = g.eval_many(&[s, q, d], &[0.3, -1.7][..]).unwrap();
        let (xv, yv) = (0.3f64, -1.7f64);
        assert_eq!(values[0], (xv * yv).sin());
        assert_eq!(values[1], yv.atan2(xv));
        assert_eq!(values[2], (xv * yv).sin() / yv.atan2(xv));
        // A closure environment gives the same result.
        let env = FnEnv(|v: VarId| Some(if v.index() == 0 { xv } else { yv }));
        assert_eq!(g.eval(d, &env).unwrap(), values[2]);
        // Missing variables are reported as errors, not panics.
        assert_eq!(
            g.eval(d, &[0.3][..]),
            Err(GraphError::MissingVariable("y".into()))
        );
    }

    #[test]
    fn size_counts_shared_nodes_once() {
        let mut g = Graph::new();
        let a = g.var("a");
        let b = g.var("b");
        let s = g.add(a, b);
        let p = g.mul(s, s);
        let t = g.sin(s);
        let r = g.add(p, t);
        // a, b, a+b, (a+b)^2, sin(a+b), sum
        assert_eq!(g.size(&[r]), 6);
        assert_eq!(g.size(&[p, t]), 5);
        assert!(g.reachable(&[r]).windows(2).all(|w| w[0] < w[1]));
    }

    #[test]
    fn substitute_replaces_and_folds() {
        let mut g = Graph::new();
        let x = g.var("x");
        let y = g.var("y");
        let z = g.var("z");
        let vx = g.var_id("x").unwrap();
        let vy = g.var_id("y").unwrap();
        let xy = g.mul(x, y);
        let e = g.add(xy, z);
        let zero = g.zero();
        // y := 0 collapses x*y to 0 and the sum to z.
        assert_eq!(g.substitute(e, &[(vy, zero)]), z);
        // x := y + 1
        let one = g.one();
        let y1 = g.add(y, one);
        let sub = g.substitute(e, &[(vx, y1)]);
        let env = [5.0, 2.0, 0.5];
        let expected = (2.0 + 1.0) * 2.0 + 0.5;
        assert_eq!(g.eval(sub, &env[..]).unwrap(), expected);
        // Untouched subgraphs keep their ids.
        assert_eq!(g.substitute_many(&[z, xy], &[(vx, y1)])[0], z);
    }

    #[test]
    fn display_is_infix_with_minimal_parentheses() {
        let mut g = Graph::new();
        let a = g.var("a");
        let b = g.var("b");
        let c = g.var("c");
        let s = g.add(a, b);
        let p = g.mul(s, c);
        // `c` was created before `a + b`, so commutative sorting puts it first.
        assert_eq!(g.display(p).to_string(), "c*(a + b)");
        let d = g.sub(c, s);
        assert_eq!(g.display(d).to_string(), "c - (a + b)");
        let n = g.neg(p);
        assert_eq!(g.display(n).to_string(), "-(c*(a + b))");
        let e = g.constant(2.5).unwrap();
        let q = g.pow(s, e);
        let t = g.atan2(q, a);
        assert_eq!(g.display(t).to_string(), "atan2((a + b)^2.5, a)");
        // Small constant exponents are products and roots.
        let two = g.constant(2.0).unwrap();
        let sq = g.pow(s, two);
        assert_eq!(sq, g.mul(s, s));
        let m2 = g.constant(-2.0).unwrap();
        let m = g.mul(m2, a);
        assert_eq!(g.display(m).to_string(), "a*(-2)");
    }

    #[test]
    fn deep_chains_do_not_overflow_the_stack() {
        let mut g = Graph::new();
        let x = g.var("x");
        let mut acc = x;
        for i in 0..200_000 {
            let c = g.constant(1.0 + (i % 7) as f64).unwrap();
            let t = g.mul(x, c);
            acc = g.add(acc, t);
        }
        let text = g.display(acc).to_string();
        assert!(text.ends_with('…'));
        let value = g.eval(acc, &[1.0][..]).unwrap();
        // Σ (1 + i mod 7) over 200000 terms, plus the initial x = 1.
        let expected: f64 = 1.0 + (0..200_000).map(|i| 1.0 + (i % 7) as f64).sum::<f64>();
        assert!((value - expected).abs() <= 1e-9 * expected);
        let y = g.var("y");
        let vx = g.var_id("x").unwrap();
        let replaced = g.substitute(acc, &[(vx, y)]);
        assert_eq!(g.eval(replaced, &[0.0, 1.0][..]).unwrap(), value);
    }

    /// Random DAG of `n` nodes over `vars` variables using only ops defined everywhere, so
    /// evaluation stays finite. Mostly arithmetic with some trig, like covariance maths.
    fn random_dag(g: &mut Graph, rng: &mut ChaCha8Rng, vars: usize, n: usize) -> Vec<NodeId> {
        let mut pool: Vec<NodeId> = (0..vars).map(|i| g.var(&format!("v{i}"))).collect();
        for _ in 0..n {
            // Prefer recent nodes so the DAG is deep and nearly all of it is reachable.
            let window = pool.len().min(40);
            let a = pool[pool.len() - 1 - rng.random_range(0..window)];
            let b = pool[pool.len() - 1 - rng.random_range(0..window)];
            // Halved sums and differences, products and sines keep every value in [-1, 1].
            let half = g.constant(0.5).unwrap();
            let node = match rng.random_range(0..20) {
                0..=4 => {
                    let s = g.add(a, b);
                    g.mul(half, s)
                }
                5..=8 => {
                    let d = g.sub(a, b);
                    g.mul(half, d)
                }
                9..=13 => {
                    // 0.5 + 0.5ab: stays away from zero, so no run into subnormal floats
                    // (which are ~100x slower and would make this a benchmark of the FPU).
                    let p = g.mul(a, b);
                    let hp = g.mul(half, p);
                    g.add(hp, half)
                }
                14 => {
                    let p = g.mul(a, b);
                    g.sin(p)
                }
                15 => g.cos(a),
                _ => {
                    let c = g.constant(rng.random_range(-1.0..1.0)).unwrap();
                    g.mul(a, c)
                }
            };
            pool.push(node);
        }
        pool
    }

    #[test]
    fn evaluator_runs_1e5_points_of_a_1e4_node_graph() {
        let mut g = Graph::new();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let pool = random_dag(&mut g, &mut rng, 8, 6_500);
        let roots: Vec<NodeId> = pool[pool.len() - 20..].to_vec();
        let reachable = g.size(&roots);
        assert!((9_000..=12_000).contains(&reachable), "{reachable}");
        let mut evaluator = g.evaluator(&roots);
        let mut out = vec![0.0; roots.len()];
        let mut env = vec![0.0; g.var_count()];
        let start = std::time::Instant::now();
        let mut checksum = 0.0;
        for k in 0..100_000 {
            for (i, v) in env.iter_mut().enumerate() {
                *v = ((k * 31 + i * 17) % 1000) as f64 * 1e-3 - 0.5;
            }
            evaluator.eval_into(&env, &mut out).unwrap();
            checksum += out[0];
        }
        let elapsed = start.elapsed();
        assert!(checksum.is_finite());
        eprintln!(
            "1e5 evaluations of {} reachable nodes: {:?}",
            g.size(&roots),
            elapsed
        );
        // Cross-check the compiled evaluator against the one-shot path at one point.
        let direct = g.eval_many(&roots, &env).unwrap();
        assert_eq!(direct, out);
    }
}
