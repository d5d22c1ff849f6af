//! Test-only proptest strategies generating random well-shaped expression trees.

use proptest::prelude::*;
use proptest::strategy::Union;

use super::{BinOp, Expr, ExprKind, Func, Shape};

/// Shapes of the symbols the generated trees use.
pub(crate) fn shape_env(name: &str) -> Option<Shape> {
    match name {
        "x" | "lat_t" | "dt" => Some(Shape::Scalar),
        "v" | "phi" | "f_n" => Some(Shape::Vector),
        "C" | "M_cb" => Some(Shape::Matrix),
        _ => None,
    }
}

fn node(kind: ExprKind) -> Expr {
    Expr::unspanned(kind)
}

fn bin(op: BinOp, a: Expr, b: Expr) -> Expr {
    node(ExprKind::Binary(op, Box::new(a), Box::new(b)))
}

fn call(f: Func, args: Vec<Expr>) -> Expr {
    node(ExprKind::Call(f, args))
}

/// Non-negative finite numbers of very different magnitudes, as the parser produces them.
fn number() -> BoxedStrategy<Expr> {
    prop_oneof![
        (0u32..100).prop_map(f64::from),
        (1u32..1000, -30i32..30).prop_map(|(m, e)| f64::from(m) * 10f64.powi(e)),
        any::<f64>()
            .prop_filter("finite", |x| x.is_finite())
            .prop_map(f64::abs),
    ]
    .prop_map(|x| node(ExprKind::Number(x)))
    .boxed()
}

fn symbol(names: &'static [&'static str]) -> BoxedStrategy<Expr> {
    prop::sample::select(names)
        .prop_map(|n| node(ExprKind::Symbol(n.to_string())))
        .boxed()
}

/// Strategies for the three shapes, one level taller than `prev` (scalar, vector, matrix).
fn grow(prev: [BoxedStrategy<Expr>; 3]) -> [BoxedStrategy<Expr>; 3] {
    let [s, v, m] = prev;
    let scalar_fn = prop::sample::select(&Func::ALL[..10]);
    let idx = || 0usize..3;
    let same_shape_ops = || prop::sample::select(&[BinOp::Add, BinOp::Sub][..]);

    let scalar = Union::new(vec![
        s.clone(),
        s.clone()
            .prop_map(|a| node(ExprKind::Neg(Box::new(a))))
            .boxed(),
        (
            prop::sample::select(&[BinOp::Add, BinOp::Sub, BinOp::Mul, BinOp::Div, BinOp::Pow][..]),
            s.clone(),
            s.clone(),
        )
            .prop_map(|(op, a, b)| bin(op, a, b))
            .boxed(),
        (scalar_fn, s.clone())
            .prop_map(|(f, a)| call(f, vec![a]))
            .boxed(),
        (
            prop::sample::select(&[Func::Atan2, Func::Pow][..]),
            s.clone(),
            s.clone(),
        )
            .prop_map(|(f, a, b)| call(f, vec![a, b]))
            .boxed(),
        (v.clone(), v.clone())
            .prop_map(|(a, b)| call(Func::Dot, vec![a, b]))
            .boxed(),
        v.clone().prop_map(|a| call(Func::Norm, vec![a])).boxed(),
        m.clone().prop_map(|a| call(Func::Trace, vec![a])).boxed(),
        (v.clone(), idx())
            .prop_map(|(a, i)| node(ExprKind::Index(Box::new(a), vec![i])))
            .boxed(),
        (m.clone(), idx(), idx())
            .prop_map(|(a, i, j)| node(ExprKind::Index(Box::new(a), vec![i, j])))
            .boxed(),
    ])
    .boxed();

    let vector = Union::new(vec![
        v.clone(),
        v.clone()
            .prop_map(|a| node(ExprKind::Neg(Box::new(a))))
            .boxed(),
        (same_shape_ops(), v.clone(), v.clone())
            .prop_map(|(op, a, b)| bin(op, a, b))
            .boxed(),
        (s.clone(), v.clone())
            .prop_map(|(a, b)| bin(BinOp::Mul, a, b))
            .boxed(),
        (v.clone(), s.clone())
            .prop_map(|(a, b)| bin(BinOp::Mul, a, b))
            .boxed(),
        (v.clone(), s.clone())
            .prop_map(|(a, b)| bin(BinOp::Div, a, b))
            .boxed(),
        (m.clone(), v.clone())
            .prop_map(|(a, b)| bin(BinOp::Mul, a, b))
            .boxed(),
        (v.clone(), v.clone())
            .prop_map(|(a, b)| call(Func::Cross, vec![a, b]))
            .boxed(),
        (s.clone(), s.clone(), s.clone())
            .prop_map(|(a, b, c)| node(ExprKind::Literal(vec![a, b, c])))
            .boxed(),
        (m.clone(), idx())
            .prop_map(|(a, i)| node(ExprKind::Index(Box::new(a), vec![i])))
            .boxed(),
    ])
    .boxed();

    let rot_axis = prop::sample::select(&[Func::RotX, Func::RotY, Func::RotZ][..]);
    let matrix = Union::new(vec![
        m.clone(),
        m.clone()
            .prop_map(|a| node(ExprKind::Neg(Box::new(a))))
            .boxed(),
        (same_shape_ops(), m.clone(), m.clone())
            .prop_map(|(op, a, b)| bin(op, a, b))
            .boxed(),
        (m.clone(), m.clone())
            .prop_map(|(a, b)| bin(BinOp::Mul, a, b))
            .boxed(),
        (s.clone(), m.clone())
            .prop_map(|(a, b)| bin(BinOp::Mul, a, b))
            .boxed(),
        (m.clone(), s.clone())
            .prop_map(|(a, b)| bin(BinOp::Div, a, b))
            .boxed(),
        v.clone().prop_map(|a| call(Func::Skew, vec![a])).boxed(),
        m.clone()
            .prop_map(|a| call(Func::Transpose, vec![a]))
            .boxed(),
        v.clone().prop_map(|a| call(Func::Diag, vec![a])).boxed(),
        (s.clone(), s.clone(), s.clone())
            .prop_map(|(a, b, c)| call(Func::Diag, vec![a, b, c]))
            .boxed(),
        (rot_axis, s.clone())
            .prop_map(|(f, a)| call(f, vec![a]))
            .boxed(),
        (s.clone(), s.clone(), s.clone())
            .prop_map(|(a, b, c)| call(Func::RotBodyToEnu, vec![a, b, c]))
            .boxed(),
        (s.clone(), s.clone())
            .prop_map(|(a, b)| call(Func::RotEnuToEcef, vec![a, b]))
            .boxed(),
        (v.clone(), v.clone(), v)
            .prop_map(|(a, b, c)| node(ExprKind::Literal(vec![a, b, c])))
            .boxed(),
    ])
    .boxed();

    [scalar, vector, matrix]
}

/// Random well-shaped expressions of `shape`, up to five levels of constructs deep.
pub(crate) fn arb_expr(shape: Shape) -> BoxedStrategy<Expr> {
    let mut levels = [
        prop_oneof![number(), symbol(&["x", "lat_t", "dt"])].boxed(),
        symbol(&["v", "phi", "f_n"]),
        prop_oneof![symbol(&["C", "M_cb"]), Just(call(Func::Eye, vec![])),].boxed(),
    ];
    for _ in 0..5 {
        levels = grow(levels);
    }
    let [s, v, m] = levels;
    match shape {
        Shape::Scalar => s,
        Shape::Vector => v,
        Shape::Matrix => m,
    }
}
