//! # The navsynth expression language
//!
//! Model files hold formulas as strings, for example
//! `dynamics: "-skew(phi) * f_n + C * df_b"` or
//! `"rot_enu_to_ecef(lat_t, lon_t) * (eye() + skew(phi)) * C_bn * M"`.
//! This module parses them ([`parse`]), checks their shapes statically ([`Expr::shape`]),
//! evaluates them in `f64` ([`Expr::eval`], an independent oracle for symbolic derivatives),
//! renames symbols ([`Expr::rename`]) and prints them back in canonical form (`Display`).
//!
//! ## Values and shapes
//! Every expression has one of three shapes, known before evaluation:
//! a **scalar**, a **3-vector** (a column) or a **3x3 matrix**. Matrices are row-major:
//! `A[i, j]` is row `i`, column `j`.
//!
//! ## Lexical rules
//! - Whitespace (spaces, tabs, newlines) is ignored between tokens. There are no comments.
//! - Numbers: `1`, `2.5`, `.5`, `5.`, `1e-6`, `2.5E+3`. Numbers are never negative; `-2` is the
//!   unary minus applied to `2`. A number that overflows `f64` is an error.
//! - Identifiers: `[A-Za-z_][A-Za-z0-9_]*`, for example `phi`, `f_n`, `dR_3`. An identifier
//!   followed by `(` is a function call; otherwise it is a symbol whose shape comes from the model.
//!
//! ## Operators, from loosest to tightest binding
//! | operator | meaning | associativity |
//! |---|---|---|
//! | `a + b`, `a - b` | sum, difference; both sides must have the same shape | left |
//! | `a * b` | product, see below | left |
//! | `a / b` | division; `b` must be a scalar | left |
//! | `-a` | negation (any shape) | prefix |
//! | `a ^ b` | power, scalars only | right: `a^b^c == a^(b^c)` |
//! | `v[i]`, `A[i]`, `A[i, j]` | element access | postfix |
//!
//! Power binds tighter than unary minus, so `-x^2 == -(x^2)`; the exponent may itself start
//! with a minus: `x^-2 == x^(-2)`. Parentheses group as usual.
//!
//! Products `a * b` are defined for: scalar * anything, anything * scalar,
//! 3x3 matrix * 3-vector (a 3-vector) and 3x3 matrix * 3x3 matrix. A 3-vector * 3-vector is an
//! error: write `dot(a, b)` or `cross(a, b)`. Vectors are columns, so a 3-vector * 3x3 matrix is
//! an error too: write `transpose(A) * v`.
//!
//! ## Literals
//! `[a, b, c]` holds exactly three elements. Three scalars make a 3-vector; three 3-vectors make
//! a 3x3 matrix whose **rows** they are, so `[[a, b, c], [d, e, f], [g, h, i]]` is a matrix and
//! so is `[u, v, w]` when `u`, `v`, `w` are 3-vectors. Mixing shapes, or matrix elements, is an
//! error.
//!
//! ## Element access
//! Indices are 0-based integer literals `0`, `1` or `2` (no symbols, no arithmetic).
//! `v[i]` is element `i` of a 3-vector; `A[i]` is row `i` of a matrix as a 3-vector;
//! `A[i, j]` is the element in row `i`, column `j`. Any postfix operand works: `f(x)[0]`,
//! `(a + b)[2]`, `A[0][1]`.
//!
//! ## Functions
//! | call | result | meaning |
//! |---|---|---|
//! | `sin cos tan asin acos atan sqrt abs exp ln` `(x)` | scalar | the usual functions of a scalar (`ln` is the natural log) |
//! | `atan2(y, x)` | scalar | angle of the point `(x, y)`, in `(-pi, pi]` |
//! | `pow(x, y)` | scalar | same as `x ^ y` |
//! | `dot(a, b)` | scalar | dot product of 3-vectors |
//! | `cross(a, b)` | 3-vector | cross product; `skew(a) * b == cross(a, b)` |
//! | `skew(v)` | 3x3 matrix | `[[0, -v2, v1], [v2, 0, -v0], [-v1, v0, 0]]` |
//! | `transpose(A)` | 3x3 matrix | transpose |
//! | `norm(v)` | scalar | Euclidean length |
//! | `diag(v)`, `diag(a, b, c)` | 3x3 matrix | diagonal matrix |
//! | `eye()` | 3x3 matrix | identity |
//! | `trace(A)` | scalar | sum of the diagonal |
//! | `rot_x(a)`, `rot_y(a)`, `rot_z(a)` | 3x3 matrix | active right-handed rotation by angle `a` (radians) about the axis |
//! | `rot_body_to_enu(roll, pitch, yaw)` | 3x3 matrix | body-to-local-level attitude matrix, see below |
//! | `rot_enu_to_ecef(lat, lon)` | 3x3 matrix | local-level (ENU) to Earth-fixed (ECEF) rotation, see below |
//!
//! The active rotations are
//! `rot_x(a) = [[1, 0, 0], [0, cos a, -sin a], [0, sin a, cos a]]`,
//! `rot_y(a) = [[cos a, 0, sin a], [0, 1, 0], [-sin a, 0, cos a]]`,
//! `rot_z(a) = [[cos a, -sin a, 0], [sin a, cos a, 0], [0, 0, 1]]`.
//!
//! ### `rot_body_to_enu(roll, pitch, yaw)`
//! Frames: body is aircraft **FRD** (x forward out of the nose, y out of the right wing, z down);
//! the local level frame is **ENU** (x east, y north, z up). Angles in radians:
//! yaw `psi` is the heading, measured from north towards east (clockwise seen from above);
//! pitch `theta` is positive nose up; roll `gamma` is positive right wing down.
//! The matrix maps body coordinates to ENU coordinates: `v_enu = rot_body_to_enu(..) * v_body`.
//! It is built through NED: `C_b^ned = rot_z(psi) * rot_y(theta) * rot_x(gamma)` (the usual
//! aerospace 3-2-1 sequence), then `C_b^enu = T * C_b^ned` with `T = [[0,1,0],[1,0,0],[0,0,-1]]`
//! swapping north/east and flipping down to up. Written out (`c`/`s` = cos/sin):
//!
//! ```text
//! [[ c(th) s(psi),  s(ga) s(th) s(psi) + c(ga) c(psi),  c(ga) s(th) s(psi) - s(ga) c(psi)],
//!  [ c(th) c(psi),  s(ga) s(th) c(psi) - c(ga) s(psi),  c(ga) s(th) c(psi) + s(ga) s(psi)],
//!  [ s(th),        -s(ga) c(th),                       -c(ga) c(th)                     ]]
//! ```
//! Checks: yaw 90 degrees points the nose east; positive pitch raises the nose (positive up
//! component); positive roll lowers the right wing.
//!
//! ### `rot_enu_to_ecef(lat, lon)`
//! Its columns are the east, north and up unit vectors expressed in ECEF (geodetic latitude and
//! longitude in radians): east `[-sin lon, cos lon, 0]`,
//! north `[-sin lat cos lon, -sin lat sin lon, cos lat]`,
//! up `[cos lat cos lon, cos lat sin lon, sin lat]`.
//!
//! A call with the wrong number of arguments, or an argument of the wrong shape, is an error
//! naming the function and its signature; an unknown function name gets a "did you mean".
//!
//! ## Limits
//! Parentheses, brackets, calls, unary minus and powers may nest at most [`MAX_NESTING`] levels,
//! and the syntax tree may be at most [`MAX_HEIGHT`] levels tall; beyond that `parse` reports
//! "expression nested too deeply". Parsing, shape checking and evaluation never panic; every
//! failure is an [`ExprError`] whose [`Span`] points at the offending token or subexpression.
//!
//! ## Canonical text
//! `Display` prints an expression with single spaces around `+ - * /`, none around `^`, and only
//! the parentheses the grammar needs; `parse(&e.to_string()) == e` for every expression the
//! parser can produce (equality ignores spans).

mod ast;
mod display;
mod eval;
mod func;
mod lexer;
mod linalg;
mod parser;
mod shape;

#[cfg(test)]
mod arb;

use std::fmt;

pub use ast::{BinOp, Expr, ExprKind};
pub use func::{Func, Param, Signature};
pub use parser::{parse, MAX_HEIGHT, MAX_NESTING};

/// A byte range `start..end` in the expression source text.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Span {
    /// Offset of the first byte.
    pub start: usize,
    /// Offset one past the last byte.
    pub end: usize,
}

impl Span {
    /// The span `start..end`.
    pub fn new(start: usize, end: usize) -> Self {
        Span { start, end }
    }

    /// The smallest span covering both `self` and `other`.
    pub fn to(self, other: Span) -> Span {
        Span {
            start: self.start.min(other.start),
            end: self.end.max(other.end),
        }
    }
}

/// The static shape of an expression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Shape {
    /// A single number.
    Scalar,
    /// A 3-element column vector.
    Vector,
    /// A 3x3 matrix.
    Matrix,
}

impl Shape {
    /// The shape with an indefinite article, for messages: "a scalar", "a 3-vector", ...
    pub(crate) fn with_article(self) -> &'static str {
        match self {
            Shape::Scalar => "a scalar",
            Shape::Vector => "a 3-vector",
            Shape::Matrix => "a 3x3 matrix",
        }
    }
}

impl fmt::Display for Shape {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Shape::Scalar => "scalar",
            Shape::Vector => "3-vector",
            Shape::Matrix => "3x3 matrix",
        })
    }
}

/// A numeric value of one of the three shapes; matrices are row-major (`m[row][col]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A scalar.
    Scalar(f64),
    /// A 3-vector.
    Vector([f64; 3]),
    /// A 3x3 matrix, `m[row][col]`.
    Matrix([[f64; 3]; 3]),
}

impl Value {
    /// The shape of this value.
    pub fn shape(&self) -> Shape {
        match self {
            Value::Scalar(_) => Shape::Scalar,
            Value::Vector(_) => Shape::Vector,
            Value::Matrix(_) => Shape::Matrix,
        }
    }

    /// Whether every element is finite (neither NaN nor infinite).
    pub fn is_finite(&self) -> bool {
        match self {
            Value::Scalar(x) => x.is_finite(),
            Value::Vector(v) => v.iter().all(|x| x.is_finite()),
            Value::Matrix(m) => m.iter().flatten().all(|x| x.is_finite()),
        }
    }
}

/// Why an expression could not be parsed, shape-checked or evaluated.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExprError {
    /// Where in the expression source the problem is.
    pub span: Span,
    /// What is wrong, as one sentence without a trailing period.
    pub message: String,
    /// What to do about it, when there is something specific to suggest.
    pub help: Option<String>,
}

impl ExprError {
    /// An error at `span` with no help text.
    pub(crate) fn new(span: Span, message: impl Into<String>) -> Self {
        ExprError {
            span,
            message: message.into(),
            help: None,
        }
    }

    /// The same error with `help` attached.
    pub(crate) fn with_help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }
}

impl fmt::Display for ExprError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)?;
        if let Some(help) = &self.help {
            write!(f, " (help: {help})")?;
        }
        Ok(())
    }
}

impl std::error::Error for ExprError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shape_display_names_match_the_reference() {
        assert_eq!(Shape::Scalar.to_string(), "scalar");
        assert_eq!(Shape::Vector.to_string(), "3-vector");
        assert_eq!(Shape::Matrix.to_string(), "3x3 matrix");
    }

    #[test]
    fn span_join_covers_both() {
        assert_eq!(Span::new(4, 6).to(Span::new(1, 2)), Span::new(1, 6));
    }

    #[test]
    fn value_finiteness_checks_every_element() {
        assert!(Value::Matrix([[1.0; 3]; 3]).is_finite());
        let mut m = [[1.0; 3]; 3];
        m[2][1] = f64::NAN;
        assert!(!Value::Matrix(m).is_finite());
        assert!(!Value::Vector([0.0, f64::INFINITY, 0.0]).is_finite());
        assert_eq!(Value::Vector([0.0; 3]).shape(), Shape::Vector);
    }

    #[test]
    fn error_display_includes_help() {
        let e = ExprError::new(Span::new(0, 1), "bad").with_help("fix it");
        assert_eq!(e.to_string(), "bad (help: fix it)");
    }
}
