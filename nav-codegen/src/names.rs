//! Naming: parsing the program variable names of `docs/filter-ir.md` into what they refer to,
//! and turning model names into Rust identifiers of the generated crate.

use proc_macro2::{Ident, Literal, Span};

/// What a program input or output name refers to, before it is tied to a model.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Variable {
    /// Error state `x<i>`.
    State(usize),
    /// Covariance entry `P<i>_<j>` (the name's order; callers normalise to `i <= j`).
    Covariance(usize, usize),
    /// The time step `dt`.
    TimeStep,
    /// Measured value `z.<k>`.
    Measured(usize),
    /// A named input, possibly a component: `name`, `name.<k>` or `name.<r>.<c>`.
    Named {
        /// The base name.
        base: String,
        /// Component indices (0, 1 or 2 of them).
        components: Vec<usize>,
    },
}

/// Parses a program input name.
pub fn parse_input(name: &str) -> Option<Variable> {
    if name == "dt" {
        return Some(Variable::TimeStep);
    }
    if let Some(k) = name.strip_prefix("z.") {
        return k.parse().ok().map(Variable::Measured);
    }
    if let Some(i) = name.strip_prefix('x').and_then(parse_index) {
        return Some(Variable::State(i));
    }
    if let Some((i, j)) = name.strip_prefix('P').and_then(parse_pair) {
        return Some(Variable::Covariance(i, j));
    }
    let mut parts = name.split('.');
    let base = parts.next()?.to_owned();
    if base.is_empty() {
        return None;
    }
    let components: Option<Vec<usize>> = parts.map(parse_index).collect();
    let components = components?;
    (components.len() <= 2).then_some(Variable::Named { base, components })
}

/// A plain decimal index (no sign, no leading `+`).
fn parse_index(text: &str) -> Option<usize> {
    if text.is_empty() || !text.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    text.parse().ok()
}

/// `<i>_<j>` with plain decimal indices.
fn parse_pair(text: &str) -> Option<(usize, usize)> {
    let (i, j) = text.split_once('_')?;
    Some((parse_index(i)?, parse_index(j)?))
}

/// What a program output name asks to be done with its value.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum OutputName {
    /// `new.x<i>`.
    NewState(usize),
    /// `new.P<i>_<j>`.
    NewCovariance(usize, usize),
    /// `innovation.<k>`.
    Innovation(usize),
    /// `variance.<k>`.
    Variance(usize),
    /// `nis`.
    Nis,
    /// `predicted.<k>` (not stored; informational).
    Predicted(usize),
}

/// Parses a program output name.
pub fn parse_output(name: &str) -> Option<OutputName> {
    if name == "nis" {
        return Some(OutputName::Nis);
    }
    if let Some(rest) = name.strip_prefix("new.") {
        if let Some(i) = rest.strip_prefix('x').and_then(parse_index) {
            return Some(OutputName::NewState(i));
        }
        return rest
            .strip_prefix('P')
            .and_then(parse_pair)
            .map(|(i, j)| OutputName::NewCovariance(i, j));
    }
    let (head, k) = name.split_once('.')?;
    let k = parse_index(k)?;
    match head {
        "innovation" => Some(OutputName::Innovation(k)),
        "variance" => Some(OutputName::Variance(k)),
        "predicted" => Some(OutputName::Predicted(k)),
        _ => None,
    }
}

/// Rust keywords (strict and reserved) that cannot be plain identifiers.
const KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "crate", "dyn", "else", "enum", "extern",
    "false", "fn", "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub",
    "ref", "return", "self", "Self", "static", "struct", "super", "trait", "true", "type",
    "unsafe", "use", "where", "while", "abstract", "become", "box", "do", "final", "macro",
    "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen",
];

/// Keeps ASCII letters, digits and `_`; anything else becomes `_`; a leading digit gets a
/// prefix; a keyword gets a trailing `_`.
fn sanitise(name: &str, prefix_for_digit: &str) -> String {
    let mut out: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.is_empty() || out.starts_with(|c: char| c.is_ascii_digit()) {
        out.insert_str(0, prefix_for_digit);
    }
    if KEYWORDS.contains(&out.as_str()) || out == "_" {
        out.push('_');
    }
    out
}

/// A snake_case field or local name: `C_bn` -> `c_bn`, `P` -> `p`.
pub fn snake(name: &str) -> String {
    sanitise(&name.to_ascii_lowercase(), "v_")
}

/// An UPPER_CASE constant name: `dOx` -> `DOX`, `d_clk` -> `D_CLK`.
pub fn upper(name: &str) -> String {
    sanitise(&name.to_ascii_uppercase(), "S_")
}

/// A CamelCase type name: `pseudorange_rate` -> `PseudorangeRate`.
pub fn camel(name: &str) -> String {
    let mut out = String::new();
    for part in name.split(|c: char| !c.is_ascii_alphanumeric()) {
        let mut chars = part.chars();
        if let Some(first) = chars.next() {
            out.push(first.to_ascii_uppercase());
            out.extend(chars);
        }
    }
    sanitise(&out, "M")
}

/// An identifier token (the name must come from [`snake`], [`upper`] or [`camel`], or be a
/// fixed name of the generator).
pub fn ident(name: &str) -> Ident {
    Ident::new(name, Span::call_site())
}

/// An unsuffixed integer literal (`3`, not `3usize`).
pub fn lit(value: usize) -> Literal {
    Literal::usize_unsuffixed(value)
}

/// Doc text with the leading space `///` comments have.
pub fn doc_text(text: &str) -> String {
    format!(" {text}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_names_follow_the_ir_contract() {
        assert_eq!(parse_input("x12"), Some(Variable::State(12)));
        assert_eq!(parse_input("P3_17"), Some(Variable::Covariance(3, 17)));
        assert_eq!(parse_input("dt"), Some(Variable::TimeStep));
        assert_eq!(parse_input("z.1"), Some(Variable::Measured(1)));
        assert_eq!(
            parse_input("C_bn.2.0"),
            Some(Variable::Named {
                base: "C_bn".into(),
                components: vec![2, 0]
            })
        );
        // The landmark measurement's input `P` is a vector, not a covariance entry.
        assert_eq!(
            parse_input("P.1"),
            Some(Variable::Named {
                base: "P".into(),
                components: vec![1]
            })
        );
        assert_eq!(
            parse_input("lat"),
            Some(Variable::Named {
                base: "lat".into(),
                components: vec![]
            })
        );
        // `x_ref` is a named input, not a state.
        assert!(matches!(parse_input("x_ref"), Some(Variable::Named { .. })));
        assert_eq!(parse_input("z.a"), None);
        assert_eq!(parse_input("a.1.2.0"), None);
        assert_eq!(parse_input("a.-1"), None);
        assert_eq!(parse_input(""), None);
    }

    #[test]
    fn output_names_follow_the_ir_contract() {
        assert_eq!(parse_output("new.x3"), Some(OutputName::NewState(3)));
        assert_eq!(
            parse_output("new.P0_4"),
            Some(OutputName::NewCovariance(0, 4))
        );
        assert_eq!(
            parse_output("innovation.1"),
            Some(OutputName::Innovation(1))
        );
        assert_eq!(parse_output("variance.0"), Some(OutputName::Variance(0)));
        assert_eq!(parse_output("predicted.0"), Some(OutputName::Predicted(0)));
        assert_eq!(parse_output("nis"), Some(OutputName::Nis));
        assert_eq!(parse_output("new.y3"), None);
        assert_eq!(parse_output("gain.0"), None);
    }

    #[test]
    fn identifiers_are_valid_rust() {
        assert_eq!(snake("C_bn"), "c_bn");
        assert_eq!(snake("P"), "p");
        assert_eq!(snake("type"), "type_");
        assert_eq!(snake("3d"), "v_3d");
        assert_eq!(upper("dOx"), "DOX");
        assert_eq!(upper("d_clk"), "D_CLK");
        assert_eq!(upper("dR1_3"), "DR1_3");
        assert_eq!(camel("pseudorange_rate"), "PseudorangeRate");
        assert_eq!(camel("landmark"), "Landmark");
        for name in ["c_bn", "type_", "DOX", "PseudorangeRate"] {
            assert!(syn::parse_str::<syn::Ident>(name).is_ok(), "{name}");
        }
    }
}
