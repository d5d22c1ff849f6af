//! The table of built-in functions: names, signatures, lookup and "did you mean" suggestions.

use std::fmt;

use super::Shape;

/// A built-in function of the expression language.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Func {
    /// `sin(x)`.
    Sin,
    /// `cos(x)`.
    Cos,
    /// `tan(x)`.
    Tan,
    /// `asin(x)`.
    Asin,
    /// `acos(x)`.
    Acos,
    /// `atan(x)`.
    Atan,
    /// `sqrt(x)`.
    Sqrt,
    /// `abs(x)`.
    Abs,
    /// `exp(x)`.
    Exp,
    /// `ln(x)`, the natural logarithm.
    Ln,
    /// `atan2(y, x)`.
    Atan2,
    /// `pow(x, y)`, the same as `x ^ y`.
    Pow,
    /// `dot(a, b)` of two 3-vectors.
    Dot,
    /// `cross(a, b)` of two 3-vectors.
    Cross,
    /// `skew(v)`: the cross-product matrix, `skew(a) * b == cross(a, b)`.
    Skew,
    /// `transpose(A)`.
    Transpose,
    /// `norm(v)`: Euclidean length of a 3-vector.
    Norm,
    /// `diag(v)` or `diag(a, b, c)`: a diagonal matrix.
    Diag,
    /// `eye()`: the identity matrix.
    Eye,
    /// `trace(A)`.
    Trace,
    /// `rot_x(a)`: active rotation about x.
    RotX,
    /// `rot_y(a)`: active rotation about y.
    RotY,
    /// `rot_z(a)`: active rotation about z.
    RotZ,
    /// `rot_body_to_enu(roll, pitch, yaw)`: FRD body to ENU attitude matrix.
    RotBodyToEnu,
    /// `rot_enu_to_ecef(lat, lon)`: ENU to ECEF rotation.
    RotEnuToEcef,
}

/// One parameter of a function signature.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Param {
    /// The name used in documentation and messages.
    pub name: &'static str,
    /// The required shape.
    pub shape: Shape,
}

/// One accepted argument list of a function and the shape it returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Signature {
    /// The parameters, in order.
    pub params: &'static [Param],
    /// The shape of the result.
    pub result: Shape,
}

/// Why a call's arguments do not fit any signature of its function.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CallMismatch {
    /// No signature takes this many arguments.
    Arity,
    /// The signature with the right arity wants a different shape at `index` (0-based).
    Argument {
        index: usize,
        expected: Param,
        found: Shape,
    },
}

const S: Shape = Shape::Scalar;
const V: Shape = Shape::Vector;
const M: Shape = Shape::Matrix;

const fn p(name: &'static str, shape: Shape) -> Param {
    Param { name, shape }
}

static SCALAR_FN: [Signature; 1] = [Signature {
    params: &[p("x", S)],
    result: S,
}];
static ATAN2: [Signature; 1] = [Signature {
    params: &[p("y", S), p("x", S)],
    result: S,
}];
static POW: [Signature; 1] = [Signature {
    params: &[p("x", S), p("y", S)],
    result: S,
}];
static DOT: [Signature; 1] = [Signature {
    params: &[p("a", V), p("b", V)],
    result: S,
}];
static CROSS: [Signature; 1] = [Signature {
    params: &[p("a", V), p("b", V)],
    result: V,
}];
static SKEW: [Signature; 1] = [Signature {
    params: &[p("v", V)],
    result: M,
}];
static TRANSPOSE: [Signature; 1] = [Signature {
    params: &[p("A", M)],
    result: M,
}];
static NORM: [Signature; 1] = [Signature {
    params: &[p("v", V)],
    result: S,
}];
static DIAG: [Signature; 2] = [
    Signature {
        params: &[p("v", V)],
        result: M,
    },
    Signature {
        params: &[p("a", S), p("b", S), p("c", S)],
        result: M,
    },
];
static EYE: [Signature; 1] = [Signature {
    params: &[],
    result: M,
}];
static TRACE: [Signature; 1] = [Signature {
    params: &[p("A", M)],
    result: S,
}];
static ROT_AXIS: [Signature; 1] = [Signature {
    params: &[p("angle", S)],
    result: M,
}];
static ROT_BODY_TO_ENU: [Signature; 1] = [Signature {
    params: &[p("roll", S), p("pitch", S), p("yaw", S)],
    result: M,
}];
static ROT_ENU_TO_ECEF: [Signature; 1] = [Signature {
    params: &[p("lat", S), p("lon", S)],
    result: M,
}];

/// Common names from other languages mapped to ours, for suggestions that spelling distance
/// alone would miss.
const ALIASES: [(&str, Func); 10] = [
    ("log", Func::Ln),
    ("arcsin", Func::Asin),
    ("arccos", Func::Acos),
    ("arctan", Func::Atan),
    ("arctan2", Func::Atan2),
    ("identity", Func::Eye),
    ("length", Func::Norm),
    ("magnitude", Func::Norm),
    ("tr", Func::Trace),
    ("skew_symmetric", Func::Skew),
];

impl Func {
    /// Every built-in function, in documentation order.
    pub const ALL: [Func; 25] = [
        Func::Sin,
        Func::Cos,
        Func::Tan,
        Func::Asin,
        Func::Acos,
        Func::Atan,
        Func::Sqrt,
        Func::Abs,
        Func::Exp,
        Func::Ln,
        Func::Atan2,
        Func::Pow,
        Func::Dot,
        Func::Cross,
        Func::Skew,
        Func::Transpose,
        Func::Norm,
        Func::Diag,
        Func::Eye,
        Func::Trace,
        Func::RotX,
        Func::RotY,
        Func::RotZ,
        Func::RotBodyToEnu,
        Func::RotEnuToEcef,
    ];

    /// The name the function is called by in expressions.
    pub fn name(self) -> &'static str {
        match self {
            Func::Sin => "sin",
            Func::Cos => "cos",
            Func::Tan => "tan",
            Func::Asin => "asin",
            Func::Acos => "acos",
            Func::Atan => "atan",
            Func::Sqrt => "sqrt",
            Func::Abs => "abs",
            Func::Exp => "exp",
            Func::Ln => "ln",
            Func::Atan2 => "atan2",
            Func::Pow => "pow",
            Func::Dot => "dot",
            Func::Cross => "cross",
            Func::Skew => "skew",
            Func::Transpose => "transpose",
            Func::Norm => "norm",
            Func::Diag => "diag",
            Func::Eye => "eye",
            Func::Trace => "trace",
            Func::RotX => "rot_x",
            Func::RotY => "rot_y",
            Func::RotZ => "rot_z",
            Func::RotBodyToEnu => "rot_body_to_enu",
            Func::RotEnuToEcef => "rot_enu_to_ecef",
        }
    }

    /// The function called `name`, if there is one (names are case-sensitive).
    pub fn lookup(name: &str) -> Option<Func> {
        Func::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The closest built-in function to a misspelt `name`, if any is close enough to suggest.
    pub fn suggest(name: &str) -> Option<Func> {
        let lower = name.to_ascii_lowercase();
        if let Some(f) = Func::lookup(&lower) {
            return Some(f);
        }
        if let Some((_, f)) = ALIASES.iter().find(|(alias, _)| *alias == lower) {
            return Some(*f);
        }
        // Jaro-Winkler rewards a shared prefix, which suits typos and truncations ("sqr", "transp").
        Func::ALL
            .into_iter()
            .map(|f| (strsim::jaro_winkler(&lower, f.name()), f))
            .filter(|(score, _)| *score >= 0.8)
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, f)| f)
    }

    /// The argument lists this function accepts (`diag` has two, every other function one).
    pub fn signatures(self) -> &'static [Signature] {
        match self {
            Func::Sin
            | Func::Cos
            | Func::Tan
            | Func::Asin
            | Func::Acos
            | Func::Atan
            | Func::Sqrt
            | Func::Abs
            | Func::Exp
            | Func::Ln => &SCALAR_FN,
            Func::Atan2 => &ATAN2,
            Func::Pow => &POW,
            Func::Dot => &DOT,
            Func::Cross => &CROSS,
            Func::Skew => &SKEW,
            Func::Transpose => &TRANSPOSE,
            Func::Norm => &NORM,
            Func::Diag => &DIAG,
            Func::Eye => &EYE,
            Func::Trace => &TRACE,
            Func::RotX | Func::RotY | Func::RotZ => &ROT_AXIS,
            Func::RotBodyToEnu => &ROT_BODY_TO_ENU,
            Func::RotEnuToEcef => &ROT_ENU_TO_ECEF,
        }
    }

    /// Whether some signature takes exactly `count` arguments.
    pub fn accepts_arity(self, count: usize) -> bool {
        self.signatures().iter().any(|s| s.params.len() == count)
    }

    /// The signatures as text, e.g. `atan2(y: scalar, x: scalar) -> scalar`; overloads are
    /// joined with `" or "`.
    pub fn signature_text(self) -> String {
        self.signatures()
            .iter()
            .map(|sig| {
                let params: Vec<String> = sig
                    .params
                    .iter()
                    .map(|p| format!("{}: {}", p.name, p.shape))
                    .collect();
                format!("{}({}) -> {}", self.name(), params.join(", "), sig.result)
            })
            .collect::<Vec<_>>()
            .join(" or ")
    }

    /// A description of the accepted argument counts: "1 argument", "1 or 3 arguments".
    pub(crate) fn arity_text(self) -> String {
        let counts: Vec<String> = self
            .signatures()
            .iter()
            .map(|s| s.params.len().to_string())
            .collect();
        let plural = self.signatures().len() > 1 || self.signatures()[0].params.len() != 1;
        format!(
            "{} argument{}",
            counts.join(" or "),
            if plural { "s" } else { "" }
        )
    }

    /// The result shape for arguments of shapes `args`, or why they do not fit.
    pub(crate) fn result_shape(self, args: &[Shape]) -> Result<Shape, CallMismatch> {
        let sig = self
            .signatures()
            .iter()
            .find(|s| s.params.len() == args.len())
            .ok_or(CallMismatch::Arity)?;
        for (index, (param, found)) in sig.params.iter().zip(args).enumerate() {
            if param.shape != *found {
                return Err(CallMismatch::Argument {
                    index,
                    expected: *param,
                    found: *found,
                });
            }
        }
        Ok(sig.result)
    }
}

impl fmt::Display for Func {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_looks_up_to_its_function() {
        for f in Func::ALL {
            assert_eq!(Func::lookup(f.name()), Some(f));
        }
        assert_eq!(Func::lookup("Sin"), None);
        assert_eq!(Func::lookup("min"), None);
    }

    #[test]
    fn names_are_unique_identifiers() {
        let mut names: Vec<&str> = Func::ALL.iter().map(|f| f.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), Func::ALL.len());
        for n in names {
            assert!(n
                .chars()
                .all(|c| c.is_ascii_lowercase() || c == '_' || c.is_ascii_digit()));
        }
    }

    #[test]
    fn suggestions_cover_typos_case_and_aliases() {
        assert_eq!(Func::suggest("sine"), Some(Func::Sin));
        assert_eq!(Func::suggest("sqr"), Some(Func::Sqrt));
        assert_eq!(Func::suggest("crosss"), Some(Func::Cross));
        assert_eq!(Func::suggest("transp"), Some(Func::Transpose));
        assert_eq!(Func::suggest("rot_body_to_ned"), Some(Func::RotBodyToEnu));
        assert_eq!(Func::suggest("rot_enu_to_ecf"), Some(Func::RotEnuToEcef));
        assert_eq!(Func::suggest("COS"), Some(Func::Cos));
        assert_eq!(Func::suggest("log"), Some(Func::Ln));
        assert_eq!(Func::suggest("identity"), Some(Func::Eye));
        assert_eq!(Func::suggest("quaternion_from_everything"), None);
    }

    #[test]
    fn signature_text_names_params_and_overloads() {
        assert_eq!(
            Func::Atan2.signature_text(),
            "atan2(y: scalar, x: scalar) -> scalar"
        );
        assert_eq!(
            Func::Diag.signature_text(),
            "diag(v: 3-vector) -> 3x3 matrix or diag(a: scalar, b: scalar, c: scalar) -> 3x3 matrix"
        );
        assert_eq!(Func::Eye.signature_text(), "eye() -> 3x3 matrix");
        assert_eq!(Func::Sin.arity_text(), "1 argument");
        assert_eq!(Func::Eye.arity_text(), "0 arguments");
        assert_eq!(Func::Diag.arity_text(), "1 or 3 arguments");
        assert_eq!(Func::Cross.arity_text(), "2 arguments");
    }

    #[test]
    fn result_shape_matches_by_arity_then_shape() {
        use Shape::*;
        assert_eq!(Func::Diag.result_shape(&[Vector]), Ok(Matrix));
        assert_eq!(
            Func::Diag.result_shape(&[Scalar, Scalar, Scalar]),
            Ok(Matrix)
        );
        assert_eq!(
            Func::Diag.result_shape(&[Scalar, Scalar]),
            Err(CallMismatch::Arity)
        );
        match Func::Cross.result_shape(&[Vector, Scalar]) {
            Err(CallMismatch::Argument {
                index,
                expected,
                found,
            }) => {
                assert_eq!(index, 1);
                assert_eq!(expected.shape, Vector);
                assert_eq!(found, Scalar);
            }
            other => panic!("unexpected {other:?}"),
        }
        assert_eq!(Func::Eye.result_shape(&[]), Ok(Matrix));
    }
}
