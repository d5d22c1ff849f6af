//! Lowering: model expressions (scalars, 3-vectors, 3x3 matrices, definitions) to scalar nodes
//! of the hash-consed [`Graph`].
//!
//! Every vector or matrix operation is expanded componentwise here, once; what remains is
//! scalar arithmetic that differentiation, simplification and codegen share. Variable names
//! follow `docs/filter-ir.md`: `x<i>` for error state `i`, `<input>.<k>` / `<input>.<r>.<c>`
//! for vector and matrix inputs, `w:<noise>.<k>` for white-noise inputs.

use std::collections::HashMap;

use nav_model::expr::{BinOp, Expr, ExprKind, Func, Shape};
use nav_model::{InputInfo, Model};

use crate::graph::{Graph, NodeId};

/// A lowered value: one node per component.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lowered {
    /// A scalar.
    Scalar(NodeId),
    /// A 3-vector.
    Vector([NodeId; 3]),
    /// A 3x3 matrix, row-major.
    Matrix([[NodeId; 3]; 3]),
}

impl Lowered {
    /// The components, row-major.
    pub fn components(&self) -> Vec<NodeId> {
        match *self {
            Lowered::Scalar(s) => vec![s],
            Lowered::Vector(v) => v.to_vec(),
            Lowered::Matrix(m) => m.iter().flatten().copied().collect(),
        }
    }
    /// The scalar, if it is one.
    pub fn scalar(&self) -> Option<NodeId> {
        match *self {
            Lowered::Scalar(s) => Some(s),
            _ => None,
        }
    }
}

/// A lowering failure (the model was shape-checked, so these mean an internal inconsistency).
#[derive(Clone, Debug, PartialEq)]
pub struct LowerError(pub String);

impl std::fmt::Display for LowerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Name of the graph variable for error state `i`.
pub fn state_var(i: usize) -> String {
    format!("x{i}")
}

/// Graph variable names of an input's components.
pub fn input_var_names(name: &str, shape: Shape) -> Vec<String> {
    match shape {
        Shape::Scalar => vec![name.to_string()],
        Shape::Vector => (0..3).map(|k| format!("{name}.{k}")).collect(),
        Shape::Matrix => (0..3)
            .flat_map(|r| (0..3).map(move |c| format!("{name}.{r}.{c}")))
            .collect(),
    }
}

/// Name of the graph variable of noise component `k`.
pub fn noise_var(name: &str, k: usize, shape: Shape) -> String {
    match shape {
        Shape::Scalar => format!("w:{name}"),
        _ => format!("w:{name}.{k}"),
    }
}

/// Symbol table from names to lowered values.
#[derive(Clone, Default)]
pub struct Scope {
    values: HashMap<String, Lowered>,
}

impl Scope {
    /// Bind a name.
    pub fn bind(&mut self, name: &str, v: Lowered) {
        self.values.insert(name.to_string(), v);
    }
    /// Look a name up.
    pub fn get(&self, name: &str) -> Option<Lowered> {
        self.values.get(name).copied()
    }
}

/// Bind an input's components to fresh graph variables.
pub fn bind_input(graph: &mut Graph, scope: &mut Scope, input: &InputInfo) {
    let names = input_var_names(&input.name, input.shape);
    let nodes: Vec<NodeId> = names.iter().map(|n| graph.var(n)).collect();
    scope.bind(&input.name, pack(input.shape, &nodes));
}

fn pack(shape: Shape, n: &[NodeId]) -> Lowered {
    match shape {
        Shape::Scalar => Lowered::Scalar(n[0]),
        Shape::Vector => Lowered::Vector([n[0], n[1], n[2]]),
        Shape::Matrix => {
            Lowered::Matrix([[n[0], n[1], n[2]], [n[3], n[4], n[5]], [n[6], n[7], n[8]]])
        }
    }
}

/// The scope of a whole model: parameters as constants, inputs, states, noises, and every
/// definition (in the model's dependency order).
pub fn model_scope(graph: &mut Graph, model: &Model) -> Result<Scope, LowerError> {
    let mut scope = Scope::default();
    for p in &model.parameters {
        let c = graph
            .constant(p.value)
            .map_err(|e| LowerError(format!("parameter {}: {e:?}", p.name)))?;
        scope.bind(&p.name, Lowered::Scalar(c));
    }
    for i in &model.inputs {
        bind_input(graph, &mut scope, i);
    }
    for s in &model.states {
        let v = graph.var(&state_var(s.index));
        scope.bind(&s.name, Lowered::Scalar(v));
    }
    for g in &model.groups {
        if g.shape == Shape::Vector {
            let n: Vec<NodeId> = g.states.iter().map(|&i| graph.var(&state_var(i))).collect();
            scope.bind(&g.name, Lowered::Vector([n[0], n[1], n[2]]));
        }
    }
    for w in &model.noises {
        let comps = if w.shape == Shape::Scalar { 1 } else { 3 };
        let n: Vec<NodeId> = (0..comps)
            .map(|k| graph.var(&noise_var(&w.name, k, w.shape)))
            .collect();
        scope.bind(&w.name, pack(w.shape, &n));
    }
    for d in &model.definitions {
        let v = lower(graph, &scope, &d.expr)?;
        scope.bind(&d.name, v);
    }
    Ok(scope)
}

/// Lower one expression in `scope`.
pub fn lower(graph: &mut Graph, scope: &Scope, e: &Expr) -> Result<Lowered, LowerError> {
    use Lowered::*;
    Ok(match &e.kind {
        ExprKind::Number(v) => Scalar(
            graph
                .constant(*v)
                .map_err(|err| LowerError(format!("{err:?}")))?,
        ),
        ExprKind::Symbol(name) => scope
            .get(name)
            .ok_or_else(|| LowerError(format!("unbound symbol `{name}`")))?,
        ExprKind::Neg(a) => {
            let a = lower(graph, scope, a)?;
            map(graph, a, |g, x| g.neg(x))
        }
        ExprKind::Binary(op, a, b) => {
            let a = lower(graph, scope, a)?;
            let b = lower(graph, scope, b)?;
            binary(graph, *op, a, b)?
        }
        ExprKind::Index(a, idx) => {
            let a = lower(graph, scope, a)?;
            index(a, idx)?
        }
        ExprKind::Literal(items) => {
            let items: Vec<Lowered> = items
                .iter()
                .map(|i| lower(graph, scope, i))
                .collect::<Result<_, _>>()?;
            match items.as_slice() {
                [Scalar(a), Scalar(b), Scalar(c)] => Vector([*a, *b, *c]),
                [Vector(a), Vector(b), Vector(c)] => Matrix([*a, *b, *c]),
                _ => return Err(LowerError("literal of mixed shapes".into())),
            }
        }
        ExprKind::Call(f, args) => {
            let args: Vec<Lowered> = args
                .iter()
                .map(|a| lower(graph, scope, a))
                .collect::<Result<_, _>>()?;
            call(graph, *f, &args)?
        }
    })
}

fn map(graph: &mut Graph, v: Lowered, f: impl Fn(&mut Graph, NodeId) -> NodeId) -> Lowered {
    match v {
        Lowered::Scalar(s) => Lowered::Scalar(f(graph, s)),
        Lowered::Vector(a) => Lowered::Vector(a.map(|x| f(graph, x))),
        Lowered::Matrix(m) => Lowered::Matrix(m.map(|r| r.map(|x| f(graph, x)))),
    }
}

fn zip(
    graph: &mut Graph,
    a: Lowered,
    b: Lowered,
    f: impl Fn(&mut Graph, NodeId, NodeId) -> NodeId,
) -> Result<Lowered, LowerError> {
    use Lowered::*;
    Ok(match (a, b) {
        (Scalar(x), Scalar(y)) => Scalar(f(graph, x, y)),
        (Vector(x), Vector(y)) => Vector([
            f(graph, x[0], y[0]),
            f(graph, x[1], y[1]),
            f(graph, x[2], y[2]),
        ]),
        (Matrix(x), Matrix(y)) => {
            let mut m = x;
            for r in 0..3 {
                for c in 0..3 {
                    m[r][c] = f(graph, x[r][c], y[r][c]);
                }
            }
            Matrix(m)
        }
        _ => return Err(LowerError("operands of different shapes".into())),
    })
}

fn mat_vec(graph: &mut Graph, m: [[NodeId; 3]; 3], v: [NodeId; 3]) -> [NodeId; 3] {
    [
        graph.dot(&m[0], &v),
        graph.dot(&m[1], &v),
        graph.dot(&m[2], &v),
    ]
}

fn mat_mat(graph: &mut Graph, a: [[NodeId; 3]; 3], b: [[NodeId; 3]; 3]) -> [[NodeId; 3]; 3] {
    let mut out = a;
    for r in 0..3 {
        for c in 0..3 {
            let col = [b[0][c], b[1][c], b[2][c]];
            out[r][c] = graph.dot(&a[r], &col);
        }
    }
    out
}

fn transpose(m: [[NodeId; 3]; 3]) -> [[NodeId; 3]; 3] {
    [
        [m[0][0], m[1][0], m[2][0]],
        [m[0][1], m[1][1], m[2][1]],
        [m[0][2], m[1][2], m[2][2]],
    ]
}

fn binary(graph: &mut Graph, op: BinOp, a: Lowered, b: Lowered) -> Result<Lowered, LowerError> {
    use Lowered::*;
    Ok(match op {
        BinOp::Add => zip(graph, a, b, |g, x, y| g.add(x, y))?,
        BinOp::Sub => zip(graph, a, b, |g, x, y| g.sub(x, y))?,
        BinOp::Mul => match (a, b) {
            (Scalar(s), other) | (other, Scalar(s)) => map(graph, other, |g, x| g.mul(s, x)),
            (Matrix(m), Vector(v)) => Vector(mat_vec(graph, m, v)),
            (Matrix(m), Matrix(n)) => Matrix(mat_mat(graph, m, n)),
            _ => return Err(LowerError("invalid product".into())),
        },
        BinOp::Div => match b {
            Scalar(s) => map(graph, a, |g, x| g.div(x, s)),
            _ => return Err(LowerError("division by a non-scalar".into())),
        },
        BinOp::Pow => match (a, b) {
            (Scalar(x), Scalar(y)) => Scalar(graph.pow(x, y)),
            _ => return Err(LowerError("power of non-scalars".into())),
        },
    })
}

fn index(a: Lowered, idx: &[usize]) -> Result<Lowered, LowerError> {
    use Lowered::*;
    let bad = || LowerError("index out of range".into());
    Ok(match (a, idx) {
        (Vector(v), [i]) => Scalar(*v.get(*i).ok_or_else(bad)?),
        (Matrix(m), [i]) => Vector(*m.get(*i).ok_or_else(bad)?),
        (Matrix(m), [i, j]) => Scalar(*m.get(*i).and_then(|r| r.get(*j)).ok_or_else(bad)?),
        _ => return Err(bad()),
    })
}

fn rot(graph: &mut Graph, axis: usize, a: NodeId) -> [[NodeId; 3]; 3] {
    let (c, s) = (graph.cos(a), graph.sin(a));
    let (o, z) = (graph.one(), graph.zero());
    let ns = graph.neg(s);
    match axis {
        0 => [[o, z, z], [z, c, ns], [z, s, c]],
        1 => [[c, z, s], [z, o, z], [ns, z, c]],
        _ => [[c, ns, z], [s, c, z], [z, z, o]],
    }
}

fn call(graph: &mut Graph, f: Func, args: &[Lowered]) -> Result<Lowered, LowerError> {
    use Lowered::*;
    let bad = || LowerError(format!("bad arguments to {}", f.name()));
    let s = |i: usize| args.get(i).and_then(|a| a.scalar()).ok_or_else(bad);
    let v = |i: usize| match args.get(i) {
        Some(Vector(v)) => Ok(*v),
        _ => Err(bad()),
    };
    let m = |i: usize| match args.get(i) {
        Some(Matrix(m)) => Ok(*m),
        _ => Err(bad()),
    };
    Ok(match f {
        Func::Sin => Scalar(graph.sin(s(0)?)),
        Func::Cos => Scalar(graph.cos(s(0)?)),
        Func::Tan => Scalar(graph.tan(s(0)?)),
        Func::Asin => Scalar(graph.asin(s(0)?)),
        Func::Acos => Scalar(graph.acos(s(0)?)),
        Func::Atan => Scalar(graph.atan(s(0)?)),
        Func::Sqrt => Scalar(graph.sqrt(s(0)?)),
        Func::Abs => Scalar(graph.abs(s(0)?)),
        Func::Exp => Scalar(graph.exp(s(0)?)),
        Func::Ln => Scalar(graph.ln(s(0)?)),
        Func::Atan2 => Scalar(graph.atan2(s(0)?, s(1)?)),
        Func::Pow => Scalar(graph.pow(s(0)?, s(1)?)),
        Func::Dot => Scalar(graph.dot(&v(0)?, &v(1)?)),
        Func::Cross => {
            let (a, b) = (v(0)?, v(1)?);
            let c = |g: &mut Graph, i: usize, j: usize| {
                let p = g.mul(a[i], b[j]);
                let q = g.mul(a[j], b[i]);
                g.sub(p, q)
            };
            Vector([c(graph, 1, 2), c(graph, 2, 0), c(graph, 0, 1)])
        }
        Func::Skew => {
            let a = v(0)?;
            let z = graph.zero();
            let n: Vec<NodeId> = a.iter().map(|&x| graph.neg(x)).collect();
            Matrix([[z, n[2], a[1]], [a[2], z, n[0]], [n[1], a[0], z]])
        }
        Func::Transpose => Matrix(transpose(m(0)?)),
        Func::Norm => {
            let a = v(0)?;
            let d = graph.dot(&a, &a);
            Scalar(graph.sqrt(d))
        }
        Func::Diag => {
            let d = match args {
                [Vector(a)] => *a,
                [Scalar(a), Scalar(b), Scalar(c)] => [*a, *b, *c],
                _ => return Err(bad()),
            };
            let z = graph.zero();
            Matrix([[d[0], z, z], [z, d[1], z], [z, z, d[2]]])
        }
        Func::Eye => {
            let (o, z) = (graph.one(), graph.zero());
            Matrix([[o, z, z], [z, o, z], [z, z, o]])
        }
        Func::Trace => {
            let a = m(0)?;
            Scalar(graph.sum([a[0][0], a[1][1], a[2][2]]))
        }
        Func::RotX => Matrix(rot(graph, 0, s(0)?)),
        Func::RotY => Matrix(rot(graph, 1, s(0)?)),
        Func::RotZ => Matrix(rot(graph, 2, s(0)?)),
        Func::RotBodyToEnu => {
            // ENU <- NED <- body: T * Rz(yaw) * Ry(pitch) * Rx(roll), T swapping x/y and flipping z.
            let (roll, pitch, yaw) = (s(0)?, s(1)?, s(2)?);
            let rz = rot(graph, 2, yaw);
            let ry = rot(graph, 1, pitch);
            let rx = rot(graph, 0, roll);
            let ryx = mat_mat(graph, ry, rx);
            let ned = mat_mat(graph, rz, ryx);
            let up = ned[2].map(|x| graph.neg(x));
            Matrix([ned[1], ned[0], up])
        }
        Func::RotEnuToEcef => {
            let (lat, lon) = (s(0)?, s(1)?);
            let (sl, cl) = (graph.sin(lat), graph.cos(lat));
            let (so, co) = (graph.sin(lon), graph.cos(lon));
            let z = graph.zero();
            let nso = graph.neg(so);
            let nslco = {
                let t = graph.mul(sl, co);
                graph.neg(t)
            };
            let nslso = {
                let t = graph.mul(sl, so);
                graph.neg(t)
            };
            let clco = graph.mul(cl, co);
            let clso = graph.mul(cl, so);
            // columns east, north, up
            Matrix([[nso, nslco, clco], [co, nslso, clso], [z, cl, sl]])
        }
    })
}
