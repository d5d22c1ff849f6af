//! The syntax tree of an expression, with symbol listing and renaming.

use super::{Func, Span};

/// A binary operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BinOp {
    /// `a + b`.
    Add,
    /// `a - b`.
    Sub,
    /// `a * b`.
    Mul,
    /// `a / b`.
    Div,
    /// `a ^ b`.
    Pow,
}

impl BinOp {
    /// The operator as written in source.
    pub fn symbol(self) -> &'static str {
        match self {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
            BinOp::Pow => "^",
        }
    }
}

/// An expression node: what it is, and where it came from in the source.
///
/// Equality compares structure only and ignores spans, so a parsed expression equals one built
/// by hand or re-parsed from its `Display` text.
#[derive(Debug, Clone)]
pub struct Expr {
    /// What the node is.
    pub kind: ExprKind,
    /// Its source range (for hand-built nodes, usually `Span::default()`).
    pub span: Span,
}

impl PartialEq for Expr {
    fn eq(&self, other: &Self) -> bool {
        self.kind == other.kind
    }
}

/// The kinds of expression node; one concept per variant.
#[derive(Debug, Clone, PartialEq)]
pub enum ExprKind {
    /// A number literal. The parser only produces finite, non-negative numbers.
    Number(f64),
    /// A reference to a named quantity of the model.
    Symbol(String),
    /// Unary minus.
    Neg(Box<Expr>),
    /// A binary operation.
    Binary(BinOp, Box<Expr>, Box<Expr>),
    /// A call to a built-in function.
    Call(Func, Vec<Expr>),
    /// Element access: one index (`v[i]`, or `A[i]` for a row) or two (`A[i, j]`).
    Index(Box<Expr>, Vec<usize>),
    /// A bracket literal `[a, b, c]`: three scalars make a 3-vector, three 3-vectors make a
    /// 3x3 matrix whose rows they are.
    Literal(Vec<Expr>),
}

impl Expr {
    /// A node of `kind` with an empty span, for building expressions in code.
    pub fn unspanned(kind: ExprKind) -> Expr {
        Expr {
            kind,
            span: Span::default(),
        }
    }

    /// The direct sub-expressions, in source order.
    pub fn children(&self) -> Vec<&Expr> {
        match &self.kind {
            ExprKind::Number(_) | ExprKind::Symbol(_) => Vec::new(),
            ExprKind::Neg(inner) | ExprKind::Index(inner, _) => vec![inner],
            ExprKind::Binary(_, lhs, rhs) => vec![lhs, rhs],
            ExprKind::Call(_, items) | ExprKind::Literal(items) => items.iter().collect(),
        }
    }

    /// Every identifier the expression references, with its span, in source order
    /// (duplicates kept).
    pub fn symbols(&self) -> Vec<(&str, Span)> {
        let mut out = Vec::new();
        self.collect_symbols(&mut out);
        out
    }

    fn collect_symbols<'a>(&'a self, out: &mut Vec<(&'a str, Span)>) {
        if let ExprKind::Symbol(name) = &self.kind {
            out.push((name.as_str(), self.span));
        }
        for child in self.children() {
            child.collect_symbols(out);
        }
    }

    /// A copy with every symbol `s` for which `f(s)` is `Some(new)` renamed to `new`; spans are
    /// kept. Used for per-slot states, e.g. `dR` -> `dR_3`.
    pub fn rename(&self, f: &dyn Fn(&str) -> Option<String>) -> Expr {
        let boxed = |e: &Expr| Box::new(e.rename(f));
        let all = |items: &[Expr]| items.iter().map(|e| e.rename(f)).collect();
        let kind = match &self.kind {
            ExprKind::Number(x) => ExprKind::Number(*x),
            ExprKind::Symbol(name) => ExprKind::Symbol(f(name).unwrap_or_else(|| name.clone())),
            ExprKind::Neg(inner) => ExprKind::Neg(boxed(inner)),
            ExprKind::Binary(op, lhs, rhs) => ExprKind::Binary(*op, boxed(lhs), boxed(rhs)),
            ExprKind::Call(func, args) => ExprKind::Call(*func, all(args)),
            ExprKind::Index(base, idx) => ExprKind::Index(boxed(base), idx.clone()),
            ExprKind::Literal(items) => ExprKind::Literal(all(items)),
        };
        Expr {
            kind,
            span: self.span,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::parse;
    use super::*;

    #[test]
    fn symbols_are_in_source_order_with_spans_and_duplicates() {
        let src = "-skew(phi) * f_n + C * df_b + phi[0] * [x, y, phi[1]]";
        let e = parse(src).unwrap();
        let syms = e.symbols();
        let names: Vec<&str> = syms.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, ["phi", "f_n", "C", "df_b", "phi", "x", "y", "phi"]);
        for (name, span) in syms {
            assert_eq!(&src[span.start..span.end], name);
        }
    }

    #[test]
    fn function_names_are_not_symbols() {
        let e = parse("rot_enu_to_ecef(lat_t, lon_t) * eye()").unwrap();
        let names: Vec<&str> = e.symbols().iter().map(|(n, _)| *n).collect();
        assert_eq!(names, ["lat_t", "lon_t"]);
    }

    #[test]
    fn rename_rewrites_only_selected_symbols_and_keeps_spans() {
        let src = "dR - dR_x + cross(dR, v)";
        let e = parse(src).unwrap();
        let renamed = e.rename(&|s| (s == "dR").then(|| "dR_3".to_string()));
        assert_eq!(renamed, parse("dR_3 - dR_x + cross(dR_3, v)").unwrap());
        let spans: Vec<Span> = renamed.symbols().iter().map(|(_, s)| *s).collect();
        let original: Vec<Span> = e.symbols().iter().map(|(_, s)| *s).collect();
        assert_eq!(spans, original);
    }

    #[test]
    fn equality_ignores_spans() {
        assert_eq!(parse("a+b").unwrap(), parse("  a  +  b ").unwrap());
        assert_ne!(parse("a+b").unwrap(), parse("b+a").unwrap());
    }
}
