//! Canonical text for expressions: minimal parentheses, re-parses to an equal tree.

use std::fmt;

use super::{BinOp, Expr, ExprKind};

/// Binding strength used to decide where parentheses are needed (higher binds tighter).
const SUM: u8 = 1;
const PRODUCT: u8 = 2;
const UNARY: u8 = 3;
const POWER: u8 = 4;
const ATOM: u8 = 5;

fn precedence(e: &Expr) -> u8 {
    match &e.kind {
        ExprKind::Binary(BinOp::Add | BinOp::Sub, ..) => SUM,
        ExprKind::Binary(BinOp::Mul | BinOp::Div, ..) => PRODUCT,
        ExprKind::Neg(_) => UNARY,
        ExprKind::Binary(BinOp::Pow, ..) => POWER,
        _ => ATOM,
    }
}

impl fmt::Display for Expr {
    /// Writes the canonical text; see the module documentation of `expr` for the format.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            ExprKind::Number(x) => write_number(*x, f),
            ExprKind::Symbol(name) => f.write_str(name),
            ExprKind::Neg(inner) => {
                f.write_str("-")?;
                write_operand(inner, precedence(inner) < UNARY, f)
            }
            ExprKind::Binary(BinOp::Pow, base, exponent) => {
                // Right associative, and the exponent may be a unary minus: `a^-b`, `a^b^c`.
                write_operand(base, precedence(base) <= POWER, f)?;
                f.write_str("^")?;
                write_operand(exponent, precedence(exponent) < UNARY, f)
            }
            ExprKind::Binary(op, lhs, rhs) => {
                // Left associative: the right operand needs parentheses at equal precedence.
                let own = precedence(self);
                write_operand(lhs, precedence(lhs) < own, f)?;
                write!(f, " {} ", op.symbol())?;
                write_operand(rhs, precedence(rhs) <= own, f)
            }
            ExprKind::Call(func, args) => {
                write!(f, "{}(", func.name())?;
                write_list(args, f)?;
                f.write_str(")")
            }
            ExprKind::Index(base, indices) => {
                write_operand(base, precedence(base) < ATOM, f)?;
                f.write_str("[")?;
                for (i, index) in indices.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "{index}")?;
                }
                f.write_str("]")
            }
            ExprKind::Literal(items) => {
                f.write_str("[")?;
                write_list(items, f)?;
                f.write_str("]")
            }
        }
    }
}

fn write_operand(e: &Expr, parenthesize: bool, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    if parenthesize {
        write!(f, "({e})")
    } else {
        write!(f, "{e}")
    }
}

fn write_list(items: &[Expr], f: &mut fmt::Formatter<'_>) -> fmt::Result {
    for (i, item) in items.iter().enumerate() {
        if i > 0 {
            f.write_str(", ")?;
        }
        write!(f, "{item}")?;
    }
    Ok(())
}

/// Writes a number so that it lexes back to the same `f64`: integers plainly, others in Rust's
/// shortest round-trip form (which uses an exponent for very large or small magnitudes).
/// Negative numbers, which the parser never produces, are written as `(-x)` so the text at least
/// evaluates to the same value; NaN and infinities have no source form and print as `NaN`/`inf`.
fn write_number(x: f64, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    if x == 0.0 {
        // Covers -0.0, which compares equal to 0.0 and so still round-trips.
        f.write_str("0")
    } else if x < 0.0 {
        f.write_str("(-")?;
        write_number(-x, f)?;
        f.write_str(")")
    } else if x.fract() == 0.0 && x < 1e16 {
        write!(f, "{x}")
    } else {
        write!(f, "{x:?}")
    }
}

#[cfg(test)]
mod tests {
    use super::super::arb::arb_expr;
    use super::super::{parse, Shape};
    use super::*;
    use proptest::prelude::*;

    fn canon(src: &str) -> String {
        parse(src).unwrap().to_string()
    }

    #[test]
    fn canonical_text_drops_redundant_parentheses() {
        assert_eq!(canon("((a))+(b*c)"), "a + b * c");
        assert_eq!(canon("(a+b)*c"), "(a + b) * c");
        assert_eq!(canon("a-(b-c)"), "a - (b - c)");
        assert_eq!(canon("(a-b)-c"), "a - b - c");
        assert_eq!(canon("a/(b*c)"), "a / (b * c)");
        assert_eq!(canon("a^(b^c)"), "a^b^c");
        assert_eq!(canon("(a^b)^c"), "(a^b)^c");
        assert_eq!(canon("-(x^2)"), "-x^2");
        assert_eq!(canon("(-x)^2"), "(-x)^2");
        assert_eq!(canon("x^(-2)"), "x^-2");
        assert_eq!(canon("-(a+b)"), "-(a + b)");
        assert_eq!(canon("a*(-b)"), "a * -b");
        assert_eq!(canon("(a*b)[0]"), "(a * b)[0]");
        assert_eq!(canon("(-v)[0]"), "(-v)[0]");
        assert_eq!(canon("A[1,2]"), "A[1, 2]");
        assert_eq!(canon("diag( a,b ,c)"), "diag(a, b, c)");
        assert_eq!(
            canon("[[1,0,0],[0,1,0],[0,0,1]]"),
            "[[1, 0, 0], [0, 1, 0], [0, 0, 1]]"
        );
    }

    #[test]
    fn numbers_print_in_shortest_exact_form() {
        assert_eq!(canon("2.0"), "2");
        assert_eq!(canon("1e-6"), "1e-6");
        assert_eq!(canon(".5"), "0.5");
        assert_eq!(canon("1e300"), "1e300");
        assert_eq!(canon("0.1"), "0.1");
        let neg = Expr::unspanned(ExprKind::Number(-2.5));
        assert_eq!(neg.to_string(), "(-2.5)");
        assert_eq!(Expr::unspanned(ExprKind::Number(-0.0)).to_string(), "0");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        /// Display -> parse gives back the same tree, and the tree keeps its shape.
        #[test]
        fn display_then_parse_round_trips((shape, e) in prop_oneof![
            arb_expr(Shape::Scalar).prop_map(|e| (Shape::Scalar, e)),
            arb_expr(Shape::Vector).prop_map(|e| (Shape::Vector, e)),
            arb_expr(Shape::Matrix).prop_map(|e| (Shape::Matrix, e)),
        ]) {
            let text = e.to_string();
            let back = parse(&text).map_err(|err| TestCaseError::fail(format!("{text}: {err}")))?;
            prop_assert_eq!(&back, &e, "text: {}", text);
            prop_assert_eq!(back.shape(&super::super::arb::shape_env), Ok(shape));
            // Every sub-expression's span holds text that parses to that sub-expression.
            let mut stack = vec![&back];
            while let Some(node) = stack.pop() {
                let piece = &text[node.span.start..node.span.end];
                let reparsed = parse(piece).ok();
                prop_assert_eq!(reparsed.as_ref(), Some(node), "piece {}", piece);
                stack.extend(node.children());
            }
        }
    }
}
