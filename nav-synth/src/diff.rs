//! Symbolic differentiation on the hash-consed [`Graph`] by the chain rule.
//!
//! Derivatives are memoised per `(node, variable)` inside the graph, so the Jacobian of many
//! outputs with respect to many variables shares all common work, and differentiating twice
//! returns the same id. A node whose support does not contain the variable gets the literal
//! constant 0 without being visited: structural zeros are exact.
//!
//! The traversal is iterative (operands have smaller ids than their users), so 10^5-deep
//! expressions differentiate without recursion.
//!
//! Domain notes, stated once here:
//! - `d|u| = (u/|u|) du`: the sign of `u` written as `u/|u|`. At the kink `u = 0` this
//!   evaluates to NaN (0/0); a model whose linearisation point sits on a kink of `|.|` has no
//!   derivative there, and the NaN makes that visible instead of silently picking a side.
//! - `d(u^v)` for a `v` that does not depend on the variable is `v u^(v-1) du` (valid for any
//!   base where `powf` is); otherwise `u^v (dv ln u + v du / u)`, valid for `u > 0`, which is
//!   also the domain where a non-constant real exponent is defined.
//! - `d atan2(y, x) = (x dy - y dx) / (x^2 + y^2)`, undefined only at the origin.

use crate::graph::{BinaryOp, Graph, Node, NodeId, UnaryOp, VarId};

/// `d root / d var`, memoised. Exactly the constant 0 when `root` does not depend on `var`.
pub fn diff(graph: &mut Graph, root: NodeId, var: VarId) -> NodeId {
    if !graph.depends_on(root, var) {
        return graph.zero();
    }
    if let Some(&known) = graph.derivative_cache.get(&(root, var)) {
        return known;
    }
    // Collect every node below `root` that depends on `var` and has no cached derivative;
    // differentiating them in ascending id order guarantees operands are done first.
    let mut pending = Vec::new();
    let mut stack = vec![root];
    let mut queued = crate::graph::FastMap::<NodeId, ()>::default();
    queued.insert(root, ());
    while let Some(id) = stack.pop() {
        pending.push(id);
        for operand in graph.node(id).operands() {
            if graph.depends_on(operand, var)
                && !graph.derivative_cache.contains_key(&(operand, var))
                && queued.insert(operand, ()).is_none()
            {
                stack.push(operand);
            }
        }
    }
    pending.sort_unstable();
    for id in pending {
        let derivative = derivative_of_node(graph, id, var);
        graph.derivative_cache.insert((id, var), derivative);
    }
    graph.derivative_cache[&(root, var)]
}

/// The derivative of an operand that is already known: cached, or 0 if independent of `var`.
fn known_derivative(graph: &mut Graph, id: NodeId, var: VarId) -> NodeId {
    if !graph.depends_on(id, var) {
        return graph.zero();
    }
    // Invariant of `diff`: operands depending on `var` were differentiated before their users.
    *graph
        .derivative_cache
        .get(&(id, var))
        .expect("operand derivative computed before its user")
}

/// One chain-rule step for node `id`, whose operands' derivatives are known.
fn derivative_of_node(graph: &mut Graph, id: NodeId, var: VarId) -> NodeId {
    match graph.node(id) {
        Node::Const(_) => graph.zero(),
        Node::Var(v) if v == var => graph.one(),
        Node::Var(_) => graph.zero(),
        Node::Unary(op, u) => {
            let du = known_derivative(graph, u, var);
            unary_derivative(graph, id, op, u, du)
        }
        Node::Binary(op, u, v) => {
            let du = known_derivative(graph, u, var);
            let dv = known_derivative(graph, v, var);
            binary_derivative(graph, id, op, u, v, du, dv)
        }
    }
}

/// `d op(u)` given `du`; `this` is the node `op(u)` itself, reused where the derivative
/// contains it (sqrt, tan, abs, exp).
fn unary_derivative(graph: &mut Graph, this: NodeId, op: UnaryOp, u: NodeId, du: NodeId) -> NodeId {
    let one = graph.one();
    match op {
        UnaryOp::Neg => graph.neg(du),
        UnaryOp::Sqrt => {
            // d sqrt(u) = du / (2 sqrt(u))
            let two = graph.finite_constant(2.0);
            let denominator = graph.mul(two, this);
            graph.div(du, denominator)
        }
        UnaryOp::Sin => {
            let cos = graph.cos(u);
            graph.mul(cos, du)
        }
        UnaryOp::Cos => {
            let sin = graph.sin(u);
            let product = graph.mul(sin, du);
            graph.neg(product)
        }
        UnaryOp::Tan => {
            // d tan(u) = (1 + tan^2 u) du
            let square = graph.mul(this, this);
            let factor = graph.add(one, square);
            graph.mul(factor, du)
        }
        UnaryOp::Asin | UnaryOp::Acos => {
            // d asin(u) = du / sqrt(1 - u^2); acos is its negative.
            let square = graph.mul(u, u);
            let radicand = graph.sub(one, square);
            let root = graph.sqrt(radicand);
            let quotient = graph.div(du, root);
            if op == UnaryOp::Asin {
                quotient
            } else {
                graph.neg(quotient)
            }
        }
        UnaryOp::Atan => {
            let square = graph.mul(u, u);
            let denominator = graph.add(one, square);
            graph.div(du, denominator)
        }
        UnaryOp::Abs => {
            // sign(u) written as u/|u| (NaN at the kink u = 0; see module docs).
            let sign = graph.div(u, this);
            graph.mul(sign, du)
        }
        UnaryOp::Exp => graph.mul(this, du),
        UnaryOp::Ln => graph.div(du, u),
    }
}

/// `d op(u, v)` given `du`, `dv`; `this` is the node `op(u, v)` itself.
fn binary_derivative(
    graph: &mut Graph,
    this: NodeId,
    op: BinaryOp,
    u: NodeId,
    v: NodeId,
    du: NodeId,
    dv: NodeId,
) -> NodeId {
    match op {
        BinaryOp::Add => graph.add(du, dv),
        BinaryOp::Sub => graph.sub(du, dv),
        BinaryOp::Mul => {
            let left = graph.mul(du, v);
            let right = graph.mul(u, dv);
            graph.add(left, right)
        }
        BinaryOp::Div => {
            // d(u/v) = (du - (u/v) dv) / v: reuses the quotient, one division.
            let correction = graph.mul(this, dv);
            let numerator = graph.sub(du, correction);
            graph.div(numerator, v)
        }
        BinaryOp::Pow => {
            if graph.is_zero(dv) {
                // Exponent independent of the variable: v u^(v-1) du.
                let one = graph.one();
                let lowered = graph.sub(v, one);
                let power = graph.pow(u, lowered);
                let scaled = graph.mul(v, power);
                graph.mul(scaled, du)
            } else {
                // u^v (dv ln u + v du / u), valid for u > 0.
                let log = graph.ln(u);
                let exponent_part = graph.mul(dv, log);
                let v_du = graph.mul(v, du);
                let base_part = graph.div(v_du, u);
                let inner = graph.add(exponent_part, base_part);
                graph.mul(this, inner)
            }
        }
        BinaryOp::Atan2 => {
            // atan2(y = u, x = v): (x dy - y dx) / (x^2 + y^2)
            let x_dy = graph.mul(v, du);
            let y_dx = graph.mul(u, dv);
            let numerator = graph.sub(x_dy, y_dx);
            let xx = graph.mul(v, v);
            let yy = graph.mul(u, u);
            let denominator = graph.add(xx, yy);
            graph.div(numerator, denominator)
        }
    }
}

/// `∂ outputs[i] / ∂ vars[j]` as rows per output. Entries whose output does not depend on the
/// variable are exactly the constant 0.
pub fn jacobian(graph: &mut Graph, outputs: &[NodeId], vars: &[VarId]) -> Vec<Vec<NodeId>> {
    outputs
        .iter()
        .map(|&output| vars.iter().map(|&var| diff(graph, output, var)).collect())
        .collect()
}

/// `∂ output / ∂ vars[j]` for each variable.
pub fn gradient(graph: &mut Graph, output: NodeId, vars: &[VarId]) -> Vec<NodeId> {
    vars.iter().map(|&var| diff(graph, output, var)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A constant that is known finite in tests.
    fn c(g: &mut Graph, value: f64) -> NodeId {
        g.constant(value).unwrap()
    }

    /// `e*e + offset`: a strictly positive wrapper so that ln, sqrt, general pow and
    /// denominators stay inside their domains at every point.
    fn positive(g: &mut Graph, e: NodeId, offset: f64) -> NodeId {
        let square = g.mul(e, e);
        let offset = c(g, offset);
        g.add(square, offset)
    }

    /// A random expression of depth at most `depth` that uses every op (each guarded to stay
    /// in its domain and away from kinks and branch cuts, so the derivative exists).
    fn random_expr(g: &mut Graph, rng: &mut ChaCha8Rng, vars: &[NodeId], depth: u32) -> NodeId {
        if depth == 0 || rng.random_bool(0.15) {
            return if rng.random_bool(0.75) {
                vars[rng.random_range(0..vars.len())]
            } else {
                c(g, rng.random_range(-2.0..2.0))
            };
        }
        let a = random_expr(g, rng, vars, depth - 1);
        match rng.random_range(0..18) {
            0 => g.neg(a),
            1 => {
                let p = positive(g, a, 0.5);
                g.sqrt(p)
            }
            2 => g.sin(a),
            3 => g.cos(a),
            4 => {
                // |0.7 sin a| < pi/2
                let s = g.sin(a);
                let k = c(g, 0.7);
                let arg = g.mul(k, s);
                g.tan(arg)
            }
            5 => {
                let s = g.sin(a);
                let k = c(g, 0.8);
                let arg = g.mul(k, s);
                g.asin(arg)
            }
            6 => {
                let s = g.cos(a);
                let k = c(g, 0.8);
                let arg = g.mul(k, s);
                g.acos(arg)
            }
            7 => g.atan(a),
            8 => {
                // sin a ± 1.5 never vanishes: both signs of |.| are exercised off the kink.
                let s = g.sin(a);
                let shift = c(g, if rng.random_bool(0.5) { 1.5 } else { -1.5 });
                let arg = g.add(s, shift);
                g.abs(arg)
            }
            9 => {
                let s = g.sin(a);
                g.exp(s)
            }
            10 => {
                let p = positive(g, a, 0.5);
                g.ln(p)
            }
            11 => {
                let b = random_expr(g, rng, vars, depth - 1);
                g.add(a, b)
            }
            12 => {
                let b = random_expr(g, rng, vars, depth - 1);
                g.sub(a, b)
            }
            13 => {
                let b = random_expr(g, rng, vars, depth - 1);
                g.mul(a, b)
            }
            14 => {
                let b = random_expr(g, rng, vars, depth - 1);
                let d = positive(g, b, 0.5);
                g.div(a, d)
            }
            15 => {
                // Constant exponent; integer exponents also on signed bases.
                let exponents = [2.0, 3.0, 0.5, -1.5, 2.7];
                let k = exponents[rng.random_range(0..exponents.len())];
                let base = if k == 2.0 || k == 3.0 {
                    a
                } else {
                    positive(g, a, 0.5)
                };
                let k = c(g, k);
                g.pow(base, k)
            }
            16 => {
                let b = random_expr(g, rng, vars, depth - 1);
                let base = positive(g, a, 0.5);
                let exponent = g.sin(b);
                g.pow(base, exponent)
            }
            _ => {
                // y > 0 keeps atan2 away from its branch cut on the negative x axis.
                let b = random_expr(g, rng, vars, depth - 1);
                let y = positive(g, a, 0.5);
                g.atan2(y, b)
            }
        }
    }

    /// Richardson-extrapolated central difference of `f` along coordinate `k` at `point`.
    fn central_difference(f: &mut dyn FnMut(&[f64]) -> f64, point: &[f64], k: usize) -> f64 {
        let h = 1e-3 * point[k].abs().max(1.0);
        let mut central = |step: f64| {
            let mut plus = point.to_vec();
            let mut minus = point.to_vec();
            plus[k] += step;
            minus[k] -= step;
            (f(&plus) - f(&minus)) / (2.0 * step)
        };
        let coarse = central(h);
        let fine = central(h / 2.0);
        (4.0 * fine - coarse) / 3.0
    }

    #[test]
    fn derivatives_of_random_expressions_match_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        let mut checked = 0;
        let mut worst: f64 = 0.0;
        for _ in 0..300 {
            let mut g = Graph::new();
            let vars: Vec<NodeId> = ["x", "y", "z"].iter().map(|n| g.var(n)).collect();
            let var_ids: Vec<VarId> = vars.iter().map(|&v| g.as_var(v).unwrap()).collect();
            let f = random_expr(&mut g, &mut rng, &vars, 4);
            let gradient = gradient(&mut g, f, &var_ids);
            let mut value = g.evaluator(&[f]);
            let mut slopes = g.evaluator(&gradient);
            for _ in 0..3 {
                let point: Vec<f64> = (0..3).map(|_| rng.random_range(-1.5..1.5)).collect();
                let symbolic = slopes.eval(&point).unwrap();
                for (k, &d) in symbolic.iter().enumerate() {
                    let numeric = central_difference(&mut |p| value.eval(p).unwrap()[0], &point, k);
                    let error = (d - numeric).abs() / d.abs().max(1.0);
                    assert!(
                        error <= 1e-6,
                        "d/d{} of {} at {point:?}: symbolic {d}, numeric {numeric}",
                        ["x", "y", "z"][k],
                        g.display(f)
                    );
                    worst = worst.max(error);
                    checked += 1;
                }
            }
        }
        eprintln!("{checked} derivative checks, worst relative error {worst:e}");
        assert_eq!(checked, 300 * 3 * 3);
    }

    #[test]
    fn each_op_has_the_textbook_derivative() {
        // Closed forms at x = 0.3 (y = 1.7 where needed), computed by hand.
        let (x0, y0) = (0.3f64, 1.7f64);
        let mut g = Graph::new();
        let x = g.var("x");
        let y = g.var("y");
        let vx = g.as_var(x).unwrap();
        let env = [x0, y0];
        let check = |g: &mut Graph, f: NodeId, expected: f64| {
            let d = diff(g, f, vx);
            let got = g.eval(d, &env[..]).unwrap();
            assert!(
                (got - expected).abs() <= 1e-14 * expected.abs().max(1.0),
                "{}: {got} vs {expected}",
                g.display(f)
            );
        };
        let f = g.neg(x);
        check(&mut g, f, -1.0);
        let f = g.sqrt(x);
        check(&mut g, f, 0.5 / x0.sqrt());
        let f = g.sin(x);
        check(&mut g, f, x0.cos());
        let f = g.cos(x);
        check(&mut g, f, -x0.sin());
        let f = g.tan(x);
        check(&mut g, f, 1.0 / (x0.cos() * x0.cos()));
        let f = g.asin(x);
        check(&mut g, f, 1.0 / (1.0 - x0 * x0).sqrt());
        let f = g.acos(x);
        check(&mut g, f, -1.0 / (1.0 - x0 * x0).sqrt());
        let f = g.atan(x);
        check(&mut g, f, 1.0 / (1.0 + x0 * x0));
        let f = g.neg(x);
        let f = g.abs(f);
        check(&mut g, f, 1.0);
        let f = g.exp(x);
        check(&mut g, f, x0.exp());
        let f = g.ln(x);
        check(&mut g, f, 1.0 / x0);
        let f = g.mul(x, y);
        check(&mut g, f, y0);
        let f = g.div(y, x);
        check(&mut g, f, -y0 / (x0 * x0));
        let three = g.constant(3.0).unwrap();
        let f = g.pow(x, three);
        check(&mut g, f, 3.0 * x0 * x0);
        let f = g.pow(y, x);
        check(&mut g, f, y0.powf(x0) * y0.ln());
        let f = g.pow(x, y);
        check(&mut g, f, y0 * x0.powf(y0 - 1.0));
        let f = g.pow(x, x);
        check(&mut g, f, x0.powf(x0) * (x0.ln() + 1.0));
        let f = g.atan2(y, x);
        check(&mut g, f, -y0 / (x0 * x0 + y0 * y0));
        let f = g.atan2(x, y);
        check(&mut g, f, y0 / (x0 * x0 + y0 * y0));
    }

    #[test]
    fn abs_derivative_is_nan_at_the_kink() {
        let mut g = Graph::new();
        let x = g.var("x");
        let f = g.abs(x);
        let vx = g.as_var(x).unwrap();
        let d = diff(&mut g, f, vx);
        assert!(g.eval(d, &[0.0][..]).unwrap().is_nan());
        assert_eq!(g.eval(d, &[-2.0][..]).unwrap(), -1.0);
    }

    #[test]
    fn structural_zeros_are_the_constant_zero() {
        let mut g = Graph::new();
        let x = g.var("x");
        let y = g.var("y");
        let z = g.var("z");
        let (vx, vy, vz) = (
            g.as_var(x).unwrap(),
            g.as_var(y).unwrap(),
            g.as_var(z).unwrap(),
        );
        let s = g.sin(x);
        let f1 = g.mul(s, y);
        let f2 = g.exp(z);
        // x*y - y*x is one node minus itself: structurally 0, so its derivative is 0 too.
        let xy = g.mul(x, y);
        let yx = g.mul(y, x);
        let f3 = g.sub(xy, yx);
        let j = jacobian(&mut g, &[f1, f2, f3], &[vx, vy, vz]);
        let pattern: Vec<Vec<bool>> = j
            .iter()
            .map(|row| row.iter().map(|&e| !g.is_zero(e)).collect())
            .collect();
        assert_eq!(
            pattern,
            vec![
                vec![true, true, false],
                vec![false, false, true],
                vec![false, false, false]
            ]
        );
        // A linear function has constant derivatives, folded to literals.
        let two = g.constant(2.0).unwrap();
        let twice_x = g.mul(two, x);
        let lin = g.sub(twice_x, y);
        let t = diff(&mut g, lin, vx);
        assert_eq!(g.as_const(t), Some(2.0));
        let t = diff(&mut g, lin, vy);
        assert_eq!(g.as_const(t), Some(-1.0));
        // Second derivative of a linear function is exactly 0.
        let d = diff(&mut g, lin, vx);
        let t = diff(&mut g, d, vx);
        assert!(g.is_zero(t));
    }

    #[test]
    fn memoisation_returns_the_same_id_without_growing_the_graph() {
        let mut g = Graph::new();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let vars: Vec<NodeId> = ["x", "y", "z"].iter().map(|n| g.var(n)).collect();
        let var_ids: Vec<VarId> = vars.iter().map(|&v| g.as_var(v).unwrap()).collect();
        let outputs: Vec<NodeId> = (0..10)
            .map(|_| random_expr(&mut g, &mut rng, &vars, 5))
            .collect();
        let first = jacobian(&mut g, &outputs, &var_ids);
        let len_after_first = g.len();
        let second = jacobian(&mut g, &outputs, &var_ids);
        assert_eq!(first, second);
        assert_eq!(g.len(), len_after_first);
    }

    #[test]
    fn differentiating_a_1e5_node_graph_is_fast() {
        // A chain of 10^5 nodes mixing all variables, like a long filter computation.
        let mut g = Graph::new();
        let vars: Vec<NodeId> = (0..45).map(|i| g.var(&format!("x{i}"))).collect();
        let var_ids: Vec<VarId> = vars.iter().map(|&v| g.as_var(v).unwrap()).collect();
        let start = std::time::Instant::now();
        let mut acc = vars[0];
        let mut outputs = Vec::new();
        let mut i = 0usize;
        while g.len() < 100_000 {
            let v = vars[i % vars.len()];
            let w = vars[(i * 7 + 3) % vars.len()];
            let vw = g.mul(v, w);
            let s = g.sin(acc);
            let t = g.mul(s, vw);
            acc = g.add(t, v);
            if i % 1000 == 999 {
                outputs.push(acc);
            }
            i += 1;
        }
        let built = start.elapsed();
        // Three variables: the Jacobian of every output w.r.t. all 45 would be a 10^7-node
        // graph, which is not what this checks (speed of one pass over 10^5 nodes).
        let var_ids = &var_ids[..3];
        let j = jacobian(&mut g, &outputs, var_ids);
        let total = start.elapsed();
        eprintln!(
            "built {} nodes in {built:?}; Jacobian {}x{} -> graph of {} nodes, total {total:?}",
            100_000,
            outputs.len(),
            var_ids.len(),
            g.len()
        );
        assert_eq!(j.len(), outputs.len());
        // Spot-check one entry against finite differences.
        let point: Vec<f64> = (0..45).map(|k| 0.01 * k as f64 - 0.2).collect();
        let mut value = g.evaluator(&[outputs[0]]);
        let symbolic = g.eval(j[0][2], &point).unwrap();
        let numeric = central_difference(&mut |p| value.eval(p).unwrap()[0], &point, 2);
        assert!((symbolic - numeric).abs() <= 1e-6 * symbolic.abs().max(1.0));
    }
}
