//! Static shape rules for every construct, and the shape checker built on them.
//!
//! The rules are plain functions of operand shapes so that evaluation reports exactly the same
//! errors as static checking.

use super::func::CallMismatch;
use super::{BinOp, Expr, ExprError, ExprKind, Func, Shape};

/// A broken shape rule: the message, optional help, and which operand (0-based child index) to
/// blame, or `None` for the whole node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct RuleError {
    pub message: String,
    pub help: Option<String>,
    pub blame: Option<usize>,
}

impl RuleError {
    fn new(message: String, help: Option<String>, blame: Option<usize>) -> Self {
        RuleError {
            message,
            help,
            blame,
        }
    }

    /// The error located in `node`: at the blamed child if any, else at the node.
    pub(crate) fn locate(self, node: &Expr) -> ExprError {
        let children = node.children();
        let span = self
            .blame
            .and_then(|i| children.get(i))
            .map_or(node.span, |child| child.span);
        ExprError {
            span,
            message: self.message,
            help: self.help,
        }
    }
}

/// Result shape of `lhs op rhs`.
pub(crate) fn binary_shape(op: BinOp, lhs: Shape, rhs: Shape) -> Result<Shape, RuleError> {
    use Shape::*;
    let (l, r) = (lhs.with_article(), rhs.with_article());
    match op {
        BinOp::Add | BinOp::Sub if lhs == rhs => Ok(lhs),
        BinOp::Add | BinOp::Sub => {
            let verb = if op == BinOp::Add {
                format!("cannot add {l} and {r}")
            } else {
                format!("cannot subtract {r} from {l}")
            };
            Err(RuleError::new(
                verb,
                Some(format!(
                    "both sides of `{}` must have the same shape; here the left is {l} and the right is {r}",
                    op.symbol()
                )),
                None,
            ))
        }
        BinOp::Mul => match (lhs, rhs) {
            (Scalar, other) | (other, Scalar) => Ok(other),
            (Matrix, Vector) => Ok(Vector),
            (Matrix, Matrix) => Ok(Matrix),
            (Vector, Vector) => Err(RuleError::new(
                "cannot multiply a 3-vector by a 3-vector".to_string(),
                Some("use dot(a, b) or cross(a, b)".to_string()),
                None,
            )),
            (Vector, Matrix) => Err(RuleError::new(
                "cannot multiply a 3-vector by a 3x3 matrix on its right".to_string(),
                Some(
                    "vectors are columns: write `transpose(A) * v` for the row-vector product"
                        .to_string(),
                ),
                None,
            )),
        },
        BinOp::Div if rhs == Scalar => Ok(lhs),
        BinOp::Div => Err(RuleError::new(
            format!("cannot divide by {r}"),
            Some("only division by a scalar is defined".to_string()),
            Some(1),
        )),
        BinOp::Pow if lhs == Scalar && rhs == Scalar => Ok(Scalar),
        BinOp::Pow => Err(RuleError::new(
            format!("`^` needs scalars on both sides, found {l} ^ {r}"),
            Some("for a matrix power multiply explicitly, e.g. `A * A`".to_string()),
            None,
        )),
    }
}

/// Result shape of calling `func` with arguments of shapes `args`.
pub(crate) fn call_shape(func: Func, args: &[Shape]) -> Result<Shape, RuleError> {
    let help = Some(format!("signature: {}", func.signature_text()));
    func.result_shape(args).map_err(|mismatch| match mismatch {
        CallMismatch::Arity => RuleError::new(
            format!(
                "`{}` takes {}, found {}",
                func.name(),
                func.arity_text(),
                args.len()
            ),
            help,
            None,
        ),
        CallMismatch::Argument {
            index,
            expected,
            found,
        } => RuleError::new(
            format!(
                "`{}` expects argument {} (`{}`) to be {}, found {}",
                func.name(),
                index + 1,
                expected.name,
                expected.shape.with_article(),
                found.with_article()
            ),
            help,
            Some(index),
        ),
    })
}

/// Result shape of indexing a `base` with `indices`.
pub(crate) fn index_shape(base: Shape, indices: &[usize]) -> Result<Shape, RuleError> {
    let usage =
        "write `v[i]` for a vector element, `A[i]` for a matrix row or `A[i, j]` for a matrix element";
    if let Some(bad) = indices.iter().find(|&&i| i >= 3) {
        return Err(RuleError::new(
            format!("index {bad} is out of range"),
            Some("3-vectors and 3x3 matrices have indices 0, 1 and 2".to_string()),
            None,
        ));
    }
    match (base, indices.len()) {
        (Shape::Vector, 1) => Ok(Shape::Scalar),
        (Shape::Matrix, 1) => Ok(Shape::Vector),
        (Shape::Matrix, 2) => Ok(Shape::Scalar),
        (Shape::Scalar, _) => Err(RuleError::new(
            "a scalar cannot be indexed".to_string(),
            Some(usage.to_string()),
            Some(0),
        )),
        (_, count) => Err(RuleError::new(
            format!("{} cannot take {count} indices", base.with_article()),
            Some(usage.to_string()),
            None,
        )),
    }
}

/// Result shape of a bracket literal whose elements have shapes `items`.
pub(crate) fn literal_shape(items: &[Shape]) -> Result<Shape, RuleError> {
    let help = Some(
        "a literal holds 3 scalars (a 3-vector) or 3 3-vectors (the rows of a 3x3 matrix)"
            .to_string(),
    );
    if items.len() != 3 {
        return Err(RuleError::new(
            format!("a literal needs exactly 3 elements, found {}", items.len()),
            help,
            None,
        ));
    }
    if let Some(i) = items.iter().position(|&s| s == Shape::Matrix) {
        return Err(RuleError::new(
            "a literal element cannot be a 3x3 matrix".to_string(),
            help,
            Some(i),
        ));
    }
    if let Some(i) = items.iter().position(|&s| s != items[0]) {
        return Err(RuleError::new(
            format!(
                "literal elements must all have the same shape: element 1 is {}, element {} is {}",
                items[0].with_article(),
                i + 1,
                items[i].with_article()
            ),
            help,
            Some(i),
        ));
    }
    Ok(if items[0] == Shape::Scalar {
        Shape::Vector
    } else {
        Shape::Matrix
    })
}

/// The error for a symbol the environment does not know.
pub(crate) fn unknown_symbol(node: &Expr, name: &str) -> ExprError {
    let err = ExprError::new(node.span, format!("unknown symbol `{name}`"));
    match Func::lookup(name) {
        Some(f) => err.with_help(format!(
            "`{name}` is a function; call it as {}",
            f.signature_text()
        )),
        None => err,
    }
}

impl Expr {
    /// The shape of the expression given the shapes of its symbols.
    ///
    /// An unknown symbol is an error at the symbol's span (callers may add "did you mean");
    /// a shape mismatch is an error naming both shapes and what to write instead.
    pub fn shape(&self, env: &dyn Fn(&str) -> Option<Shape>) -> Result<Shape, ExprError> {
        let shapes_of = |items: &[Expr]| -> Result<Vec<Shape>, ExprError> {
            items.iter().map(|e| e.shape(env)).collect()
        };
        let rule = match &self.kind {
            ExprKind::Number(_) => Ok(Shape::Scalar),
            ExprKind::Symbol(name) => return env(name).ok_or_else(|| unknown_symbol(self, name)),
            ExprKind::Neg(inner) => Ok(inner.shape(env)?),
            ExprKind::Binary(op, lhs, rhs) => binary_shape(*op, lhs.shape(env)?, rhs.shape(env)?),
            ExprKind::Call(func, args) => call_shape(*func, &shapes_of(args)?),
            ExprKind::Index(base, indices) => index_shape(base.shape(env)?, indices),
            ExprKind::Literal(items) => literal_shape(&shapes_of(items)?),
        };
        rule.map_err(|e| e.locate(self))
    }
}

#[cfg(test)]
mod tests {
    use super::super::parse;
    use super::*;
    use Shape::*;

    fn env(name: &str) -> Option<Shape> {
        match name {
            "s" | "t" | "lat" | "lon" => Some(Scalar),
            "v" | "w" | "phi" | "f_n" | "df_b" => Some(Vector),
            "A" | "B" | "C" | "C_bn" | "M" => Some(Matrix),
            _ => None,
        }
    }

    fn shape_of(src: &str) -> Result<Shape, ExprError> {
        parse(src).unwrap().shape(&env)
    }

    #[test]
    fn binary_rule_table() {
        use BinOp::*;
        let table = [
            (Add, Scalar, Scalar, Some(Scalar)),
            (Add, Vector, Vector, Some(Vector)),
            (Add, Matrix, Matrix, Some(Matrix)),
            (Add, Scalar, Vector, None),
            (Sub, Vector, Matrix, None),
            (Mul, Scalar, Scalar, Some(Scalar)),
            (Mul, Scalar, Vector, Some(Vector)),
            (Mul, Vector, Scalar, Some(Vector)),
            (Mul, Scalar, Matrix, Some(Matrix)),
            (Mul, Matrix, Scalar, Some(Matrix)),
            (Mul, Matrix, Vector, Some(Vector)),
            (Mul, Matrix, Matrix, Some(Matrix)),
            (Mul, Vector, Vector, None),
            (Mul, Vector, Matrix, None),
            (Div, Scalar, Scalar, Some(Scalar)),
            (Div, Vector, Scalar, Some(Vector)),
            (Div, Matrix, Scalar, Some(Matrix)),
            (Div, Scalar, Vector, None),
            (Div, Matrix, Matrix, None),
            (Pow, Scalar, Scalar, Some(Scalar)),
            (Pow, Matrix, Scalar, None),
            (Pow, Scalar, Vector, None),
        ];
        for (op, l, r, want) in table {
            assert_eq!(binary_shape(op, l, r).ok(), want, "{l} {} {r}", op.symbol());
        }
    }

    #[test]
    fn construct_rule_table() {
        let table = [
            ("2.5", Some(Scalar)),
            ("-v", Some(Vector)),
            ("-A", Some(Matrix)),
            ("v[0]", Some(Scalar)),
            ("A[1]", Some(Vector)),
            ("A[1, 2]", Some(Scalar)),
            ("A[1][2]", Some(Scalar)),
            ("s[0]", None),
            ("v[0, 1]", None),
            ("[s, 1, t]", Some(Vector)),
            ("[v, w, phi]", Some(Matrix)),
            ("[[1, 0, 0], [0, 1, 0], [0, 0, 1]]", Some(Matrix)),
            ("[s, v, t]", None),
            ("[A, A, A]", None),
            (
                "sin(s) + atan2(s, t) + pow(s, 2) + ln(abs(s))",
                Some(Scalar),
            ),
            ("dot(v, w) + norm(v) + trace(A)", Some(Scalar)),
            ("cross(v, w)", Some(Vector)),
            (
                "skew(v) + transpose(A) + diag(v) + diag(s, t, 1) + eye()",
                Some(Matrix),
            ),
            ("rot_x(s) * rot_y(s) * rot_z(s)", Some(Matrix)),
            (
                "rot_body_to_enu(s, t, 1) * rot_enu_to_ecef(lat, lon)",
                Some(Matrix),
            ),
            ("sin(v)", None),
            ("dot(v, s)", None),
            ("skew(A)", None),
            ("-skew(phi) * f_n + C * df_b", Some(Vector)),
            (
                "rot_enu_to_ecef(lat, lon) * (eye() + skew(phi)) * C_bn * M",
                Some(Matrix),
            ),
            ("transpose(M) * (v - w) / norm(v - w)", Some(Vector)),
        ];
        for (src, want) in table {
            assert_eq!(shape_of(src).ok(), want, "{src}");
        }
    }

    #[test]
    fn vector_times_vector_suggests_dot_or_cross() {
        let src = "s + v * w";
        let e = shape_of(src).unwrap_err();
        assert_eq!(e.message, "cannot multiply a 3-vector by a 3-vector");
        assert_eq!(e.help.as_deref(), Some("use dot(a, b) or cross(a, b)"));
        assert_eq!(&src[e.span.start..e.span.end], "v * w");
    }

    #[test]
    fn mismatches_name_both_shapes_and_point_at_the_culprit() {
        let src = "v + A";
        let e = shape_of(src).unwrap_err();
        assert_eq!(e.message, "cannot add a 3-vector and a 3x3 matrix");
        assert_eq!(e.span, parse(src).unwrap().span);
        let src = "A / (v + w)";
        let e = shape_of(src).unwrap_err();
        assert_eq!(e.message, "cannot divide by a 3-vector");
        assert_eq!(&src[e.span.start..e.span.end], "(v + w)");
        let src = "cross(v, s * 2)";
        let e = shape_of(src).unwrap_err();
        assert_eq!(
            e.message,
            "`cross` expects argument 2 (`b`) to be a 3-vector, found a scalar"
        );
        assert_eq!(
            e.help.as_deref(),
            Some("signature: cross(a: 3-vector, b: 3-vector) -> 3-vector")
        );
        assert_eq!(&src[e.span.start..e.span.end], "s * 2");
        let src = "[s, v, t]";
        let e = shape_of(src).unwrap_err();
        assert_eq!(&src[e.span.start..e.span.end], "v");
        let src = "v * A";
        assert!(shape_of(src)
            .unwrap_err()
            .help
            .unwrap()
            .contains("transpose(A) * v"));
        let e = shape_of("A ^ 2").unwrap_err();
        assert_eq!(
            e.message,
            "`^` needs scalars on both sides, found a 3x3 matrix ^ a scalar"
        );
    }

    #[test]
    fn unknown_symbols_are_errors_at_their_span() {
        let src = "v + phii";
        let e = shape_of(src).unwrap_err();
        assert_eq!(e.message, "unknown symbol `phii`");
        assert_eq!(&src[e.span.start..e.span.end], "phii");
        assert_eq!(e.help, None);
        let e = shape_of("A * eye").unwrap_err();
        assert_eq!(
            e.help.as_deref(),
            Some("`eye` is a function; call it as eye() -> 3x3 matrix")
        );
    }

    #[test]
    fn hand_built_trees_with_bad_arity_or_indices_are_errors() {
        let sym = |s: &str| Expr::unspanned(ExprKind::Symbol(s.to_string()));
        let call = Expr::unspanned(ExprKind::Call(Func::Sin, vec![sym("s"), sym("t")]));
        assert_eq!(
            call.shape(&env).unwrap_err().message,
            "`sin` takes 1 argument, found 2"
        );
        let index = Expr::unspanned(ExprKind::Index(Box::new(sym("v")), vec![7]));
        assert_eq!(
            index.shape(&env).unwrap_err().message,
            "index 7 is out of range"
        );
        let index = Expr::unspanned(ExprKind::Index(Box::new(sym("A")), vec![]));
        assert_eq!(
            index.shape(&env).unwrap_err().message,
            "a 3x3 matrix cannot take 0 indices"
        );
        let lit = Expr::unspanned(ExprKind::Literal(vec![sym("s")]));
        assert!(lit.shape(&env).is_err());
    }
}
