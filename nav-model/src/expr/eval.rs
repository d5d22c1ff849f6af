//! Numeric `f64` evaluation of expressions (the independent oracle for symbolic derivatives).

use super::linalg::{self, Mat3, Vec3};
use super::shape::{binary_shape, call_shape, index_shape, literal_shape, unknown_symbol};
use super::{BinOp, Expr, ExprError, ExprKind, Func, Value};

impl Expr {
    /// Evaluates the expression with symbol values from `env`.
    ///
    /// Shape mismatches and unknown symbols give the same errors as [`Expr::shape`]. A node whose
    /// operands are all finite but whose result is not (division by zero, `sqrt` of a negative,
    /// `ln` of zero, ...) is an error at that node; non-finite values supplied by `env` propagate.
    pub fn eval(&self, env: &dyn Fn(&str) -> Option<Value>) -> Result<Value, ExprError> {
        eval_checked(self, env).map(|(value, _)| value)
    }
}

/// The value and whether it is finite.
fn eval_checked(
    node: &Expr,
    env: &dyn Fn(&str) -> Option<Value>,
) -> Result<(Value, bool), ExprError> {
    let children = node.children();
    let mut values = Vec::with_capacity(children.len());
    let mut operands_finite = true;
    for child in &children {
        let (value, finite) = eval_checked(child, env)?;
        operands_finite &= finite;
        values.push(value);
    }
    let value = match &node.kind {
        ExprKind::Number(x) => Value::Scalar(*x),
        ExprKind::Symbol(name) => {
            let value = env(name).ok_or_else(|| unknown_symbol(node, name))?;
            // Values from the environment are taken as given, finite or not.
            let finite = value.is_finite();
            return Ok((value, finite));
        }
        ExprKind::Neg(_) => negate(values[0]),
        ExprKind::Binary(op, ..) => {
            let (lhs, rhs) = (values[0], values[1]);
            match apply_binary(*op, lhs, rhs) {
                Some(v) => v,
                None => return Err(mismatch(binary_shape(*op, lhs.shape(), rhs.shape()), node)),
            }
        }
        ExprKind::Call(func, _) => match apply_call(*func, &values) {
            Some(v) => v,
            None => {
                let shapes: Vec<_> = values.iter().map(Value::shape).collect();
                return Err(mismatch(call_shape(*func, &shapes), node));
            }
        },
        ExprKind::Index(_, indices) => match apply_index(values[0], indices) {
            Some(v) => v,
            None => return Err(mismatch(index_shape(values[0].shape(), indices), node)),
        },
        ExprKind::Literal(_) => match build_literal(&values) {
            Some(v) => v,
            None => {
                let shapes: Vec<_> = values.iter().map(Value::shape).collect();
                return Err(mismatch(literal_shape(&shapes), node));
            }
        },
    };
    let finite = value.is_finite();
    if operands_finite && !finite {
        return Err(ExprError::new(
            node.span,
            "this evaluates to a non-finite value (NaN or infinity)",
        )
        .with_help(
            "an operand is outside the operation's domain, e.g. division by zero, `sqrt` of a \
             negative number, `ln` of zero, `asin` beyond [-1, 1], or overflow",
        ));
    }
    Ok((value, finite))
}

/// The error for operands that `apply_*` rejected, taken from the shape rules.
fn mismatch(rule: Result<super::Shape, super::shape::RuleError>, node: &Expr) -> ExprError {
    match rule {
        Err(e) => e.locate(node),
        // The rules accepted shapes the evaluator rejected: a bug here, reported, not panicked.
        Ok(_) => ExprError::new(
            node.span,
            "internal error: the evaluator and the shape rules disagree",
        ),
    }
}

fn negate(v: Value) -> Value {
    match v {
        Value::Scalar(x) => Value::Scalar(-x),
        Value::Vector(a) => Value::Vector(linalg::scale_vec(-1.0, a)),
        Value::Matrix(m) => Value::Matrix(linalg::scale_mat(-1.0, m)),
    }
}

fn apply_binary(op: BinOp, lhs: Value, rhs: Value) -> Option<Value> {
    use Value::*;
    Some(match (op, lhs, rhs) {
        (BinOp::Add, Scalar(a), Scalar(b)) => Scalar(a + b),
        (BinOp::Add, Vector(a), Vector(b)) => Vector(linalg::add_vec(a, b)),
        (BinOp::Add, Matrix(a), Matrix(b)) => Matrix(linalg::add_mat(a, b)),
        (BinOp::Sub, Scalar(a), Scalar(b)) => Scalar(a - b),
        (BinOp::Sub, Vector(a), Vector(b)) => Vector(linalg::sub_vec(a, b)),
        (BinOp::Sub, Matrix(a), Matrix(b)) => Matrix(linalg::sub_mat(a, b)),
        (BinOp::Mul, Scalar(k), other) | (BinOp::Mul, other, Scalar(k)) => scale(k, other),
        (BinOp::Mul, Matrix(m), Vector(v)) => Vector(linalg::mat_vec(m, v)),
        (BinOp::Mul, Matrix(a), Matrix(b)) => Matrix(linalg::mat_mul(a, b)),
        (BinOp::Div, other, Scalar(k)) => divide(other, k),
        (BinOp::Pow, Scalar(a), Scalar(b)) => Scalar(a.powf(b)),
        _ => return None,
    })
}

fn scale(k: f64, v: Value) -> Value {
    match v {
        Value::Scalar(x) => Value::Scalar(k * x),
        Value::Vector(a) => Value::Vector(linalg::scale_vec(k, a)),
        Value::Matrix(m) => Value::Matrix(linalg::scale_mat(k, m)),
    }
}

/// Element-wise division (not multiplication by `1/k`, which would round differently).
fn divide(v: Value, k: f64) -> Value {
    match v {
        Value::Scalar(x) => Value::Scalar(x / k),
        Value::Vector(a) => Value::Vector(a.map(|x| x / k)),
        Value::Matrix(m) => Value::Matrix(m.map(|row| row.map(|x| x / k))),
    }
}

fn apply_call(func: Func, args: &[Value]) -> Option<Value> {
    use Value::*;
    let scalar_fn = |f: fn(f64) -> f64| match args {
        [Scalar(x)] => Some(Scalar(f(*x))),
        _ => None,
    };
    let rotation = |f: fn(f64) -> Mat3| match args {
        [Scalar(a)] => Some(Matrix(f(*a))),
        _ => None,
    };
    match func {
        Func::Sin => scalar_fn(f64::sin),
        Func::Cos => scalar_fn(f64::cos),
        Func::Tan => scalar_fn(f64::tan),
        Func::Asin => scalar_fn(f64::asin),
        Func::Acos => scalar_fn(f64::acos),
        Func::Atan => scalar_fn(f64::atan),
        Func::Sqrt => scalar_fn(f64::sqrt),
        Func::Abs => scalar_fn(f64::abs),
        Func::Exp => scalar_fn(f64::exp),
        Func::Ln => scalar_fn(f64::ln),
        Func::RotX => rotation(linalg::rot_x),
        Func::RotY => rotation(linalg::rot_y),
        Func::RotZ => rotation(linalg::rot_z),
        _ => apply_structured(func, args),
    }
}

/// The functions whose arguments are not a single scalar.
fn apply_structured(func: Func, args: &[Value]) -> Option<Value> {
    use Value::*;
    let vectors = |a: &Value, b: &Value| -> Option<(Vec3, Vec3)> {
        match (a, b) {
            (Vector(a), Vector(b)) => Some((*a, *b)),
            _ => None,
        }
    };
    Some(match (func, args) {
        (Func::Atan2, [Scalar(y), Scalar(x)]) => Scalar(y.atan2(*x)),
        (Func::Pow, [Scalar(x), Scalar(y)]) => Scalar(x.powf(*y)),
        (Func::Dot, [a, b]) => {
            let (a, b) = vectors(a, b)?;
            Scalar(linalg::dot(a, b))
        }
        (Func::Cross, [a, b]) => {
            let (a, b) = vectors(a, b)?;
            Vector(linalg::cross(a, b))
        }
        (Func::Skew, [Vector(v)]) => Matrix(linalg::skew(*v)),
        (Func::Transpose, [Matrix(m)]) => Matrix(linalg::transpose(*m)),
        (Func::Norm, [Vector(v)]) => Scalar(linalg::norm(*v)),
        (Func::Diag, [Vector(v)]) => Matrix(linalg::diag(*v)),
        (Func::Diag, [Scalar(a), Scalar(b), Scalar(c)]) => Matrix(linalg::diag([*a, *b, *c])),
        (Func::Eye, []) => Matrix(linalg::eye()),
        (Func::Trace, [Matrix(m)]) => Scalar(linalg::trace(*m)),
        (Func::RotBodyToEnu, [Scalar(roll), Scalar(pitch), Scalar(yaw)]) => {
            Matrix(linalg::rot_body_to_enu(*roll, *pitch, *yaw))
        }
        (Func::RotEnuToEcef, [Scalar(lat), Scalar(lon)]) => {
            Matrix(linalg::rot_enu_to_ecef(*lat, *lon))
        }
        _ => return None,
    })
}

fn apply_index(base: Value, indices: &[usize]) -> Option<Value> {
    match (base, indices) {
        (Value::Vector(v), [i]) => v.get(*i).map(|x| Value::Scalar(*x)),
        (Value::Matrix(m), [i]) => m.get(*i).map(|row| Value::Vector(*row)),
        (Value::Matrix(m), [i, j]) => m.get(*i)?.get(*j).map(|x| Value::Scalar(*x)),
        _ => None,
    }
}

fn build_literal(items: &[Value]) -> Option<Value> {
    match items {
        [Value::Scalar(a), Value::Scalar(b), Value::Scalar(c)] => Some(Value::Vector([*a, *b, *c])),
        [Value::Vector(a), Value::Vector(b), Value::Vector(c)] => Some(Value::Matrix([*a, *b, *c])),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::super::{parse, Shape, Span};
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn env(name: &str) -> Option<Value> {
        Some(match name {
            "x" => Value::Scalar(0.5),
            "y" => Value::Scalar(-2.0),
            "a" => Value::Vector([1.0, 2.0, 3.0]),
            "b" => Value::Vector([4.0, 5.0, 6.0]),
            "A" => Value::Matrix([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 10.0]]),
            "nan" => Value::Scalar(f64::NAN),
            _ => return None,
        })
    }

    fn ev(src: &str) -> Value {
        parse(src)
            .unwrap()
            .eval(&env)
            .unwrap_or_else(|e| panic!("{src}: {e}"))
    }

    fn scalar(src: &str) -> f64 {
        match ev(src) {
            Value::Scalar(x) => x,
            other => panic!("{src} gave {other:?}"),
        }
    }

    fn assert_close(got: f64, want: f64) {
        assert!((got - want).abs() < 1e-12, "got {got}, want {want}");
    }

    #[test]
    fn scalar_arithmetic_by_hand() {
        assert_close(scalar("1 + 2 * 3"), 7.0);
        assert_close(scalar("(1 + 2) * 3"), 9.0);
        assert_close(scalar("2 ^ 3 ^ 2"), 512.0);
        assert_close(scalar("-2 ^ 2"), -4.0);
        assert_close(scalar("2 ^ -1"), 0.5);
        assert_close(scalar("7 / 2 / 2"), 1.75);
        assert_close(scalar("10 - 4 - 3"), 3.0);
        assert_close(scalar("x * y"), -1.0);
        assert_close(scalar("pow(y, 2)"), 4.0);
    }

    #[test]
    fn scalar_functions_by_hand() {
        assert_close(scalar("sin(3.141592653589793 / 6)"), 0.5);
        assert_close(scalar("cos(0)"), 1.0);
        assert_close(scalar("tan(atan(0.25))"), 0.25);
        assert_close(scalar("asin(1)"), FRAC_PI_2);
        assert_close(scalar("acos(-1)"), PI);
        assert_close(scalar("sqrt(16)"), 4.0);
        assert_close(scalar("abs(y)"), 2.0);
        assert_close(scalar("ln(exp(2))"), 2.0);
        assert_close(scalar("atan2(1, -1)"), 3.0 * PI / 4.0);
        assert_close(scalar("atan2(-1, 0)"), -FRAC_PI_2);
    }

    #[test]
    fn vector_and_matrix_operations_by_hand() {
        assert_eq!(ev("a + b"), Value::Vector([5.0, 7.0, 9.0]));
        assert_eq!(ev("b - a"), Value::Vector([3.0, 3.0, 3.0]));
        assert_eq!(ev("2 * a"), Value::Vector([2.0, 4.0, 6.0]));
        assert_eq!(ev("a * 2"), Value::Vector([2.0, 4.0, 6.0]));
        assert_eq!(ev("b / 2"), Value::Vector([2.0, 2.5, 3.0]));
        assert_eq!(ev("-a"), Value::Vector([-1.0, -2.0, -3.0]));
        assert_eq!(ev("dot(a, b)"), Value::Scalar(32.0));
        assert_eq!(ev("cross(a, b)"), Value::Vector([-3.0, 6.0, -3.0]));
        assert_eq!(ev("norm([3, 4, 12])"), Value::Scalar(13.0));
        assert_eq!(ev("A * [1, 0, -1]"), Value::Vector([-2.0, -2.0, -3.0]));
        assert_eq!(ev("trace(A)"), Value::Scalar(16.0));
        assert_eq!(ev("A[2]"), Value::Vector([7.0, 8.0, 10.0]));
        assert_eq!(ev("A[1, 2]"), Value::Scalar(6.0));
        assert_eq!(ev("transpose(A)[0]"), Value::Vector([1.0, 4.0, 7.0]));
        assert_eq!(ev("a[2]"), Value::Scalar(3.0));
        assert_eq!(
            ev("diag(a)"),
            Value::Matrix([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
        );
        assert_eq!(ev("diag(1, 2, 3)"), ev("diag(a)"));
        assert_eq!(ev("eye() * a"), ev("a"));
        assert_eq!(
            ev("[a, b, a]"),
            Value::Matrix([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [1.0, 2.0, 3.0]])
        );
        assert_eq!(ev("[[1, 2, 3], [4, 5, 6], [7, 8, 10]]"), ev("A"));
        assert_eq!(ev("A * eye() - A"), Value::Matrix([[0.0; 3]; 3]));
        assert_eq!(
            ev("skew(a)"),
            Value::Matrix([[0.0, -3.0, 2.0], [3.0, 0.0, -1.0], [-2.0, 1.0, 0.0]])
        );
    }

    #[test]
    fn skew_times_b_equals_cross_through_the_language() {
        assert_eq!(ev("skew(a) * b"), ev("cross(a, b)"));
        assert_eq!(ev("skew(a) * b + skew(b) * a"), Value::Vector([0.0; 3]));
    }

    #[test]
    fn rotations_through_the_language_are_proper() {
        let det = |m: Value| match m {
            Value::Matrix(m) => super::super::linalg::det(m),
            _ => f64::NAN,
        };
        for src in [
            "rot_body_to_enu(0.1, -0.4, 2.0)",
            "rot_enu_to_ecef(0.9, -1.7)",
            "rot_x(x) * rot_y(y) * rot_z(1)",
        ] {
            assert_close(det(ev(src)), 1.0);
            let Value::Matrix(orth) = ev(&format!("{src} * transpose({src}) - eye()")) else {
                panic!("not a matrix")
            };
            assert!(orth.iter().flatten().all(|e| e.abs() < 1e-12), "{src}");
        }
        // Heading 90 degrees points the nose east.
        let Value::Vector(nose) = ev("rot_body_to_enu(0, 0, 3.141592653589793 / 2) * [1, 0, 0]")
        else {
            panic!("not a vector")
        };
        assert!((nose[0] - 1.0).abs() < 1e-12 && nose[1].abs() < 1e-12 && nose[2].abs() < 1e-12);
    }

    #[test]
    fn domain_errors_point_at_the_failing_node() {
        let src = "x + sqrt(y)";
        let e = parse(src).unwrap().eval(&env).unwrap_err();
        assert_eq!(&src[e.span.start..e.span.end], "sqrt(y)");
        assert!(e.message.contains("non-finite"));
        let src = "a / (x - 0.5)";
        let e = parse(src).unwrap().eval(&env).unwrap_err();
        assert_eq!(e.span, Span::new(0, src.len()));
        assert!(parse("ln(0)").unwrap().eval(&env).is_err());
        assert!(parse("asin(2)").unwrap().eval(&env).is_err());
        assert!(parse("exp(1000)").unwrap().eval(&env).is_err());
        // Non-finite inputs propagate rather than fail.
        let Value::Scalar(v) = parse("nan + 1").unwrap().eval(&env).unwrap() else {
            panic!("not a scalar")
        };
        assert!(v.is_nan());
    }

    #[test]
    fn shape_errors_match_the_static_checker() {
        let shape_env = |name: &str| env(name).map(|v| v.shape());
        for src in [
            "a * b",
            "a + x",
            "A / a",
            "x[0]",
            "dot(a, x)",
            "[x, a, x]",
            "A ^ 2",
            "missing",
        ] {
            let e = parse(src).unwrap();
            assert_eq!(
                e.eval(&env).unwrap_err(),
                e.shape(&shape_env).unwrap_err(),
                "{src}"
            );
        }
        assert_eq!(
            parse("a * b")
                .unwrap()
                .eval(&env)
                .unwrap_err()
                .help
                .as_deref(),
            Some("use dot(a, b) or cross(a, b)")
        );
        assert_eq!(parse("A[1]").unwrap().shape(&shape_env), Ok(Shape::Vector));
    }
}
