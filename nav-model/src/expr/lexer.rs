//! Splits expression source text into tokens with byte spans.

use super::{ExprError, Span};

/// What a token is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum TokenKind {
    /// A number literal and its value.
    Number(f64),
    /// An identifier; its text is the source under the span.
    Ident,
    Plus,
    Minus,
    Star,
    Slash,
    Caret,
    LParen,
    RParen,
    LBracket,
    RBracket,
    Comma,
    /// End of input (always the last token, with an empty span at the end).
    End,
}

/// A token and where it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Token {
    pub kind: TokenKind,
    pub span: Span,
}

/// How to name `tok` in a message, e.g. "`*`", "end of expression", "`phi`".
pub(crate) fn describe(tok: &Token, src: &str) -> String {
    match tok.kind {
        TokenKind::End => "end of expression".to_string(),
        _ => format!("`{}`", &src[tok.span.start..tok.span.end]),
    }
}

/// Tokenizes `src`; the result always ends with a [`TokenKind::End`] token.
pub(crate) fn tokenize(src: &str) -> Result<Vec<Token>, ExprError> {
    let bytes = src.as_bytes();
    let mut tokens = Vec::new();
    let mut pos = 0;
    while pos < bytes.len() {
        let b = bytes[pos];
        let start = pos;
        let single = match b {
            b'+' => Some(TokenKind::Plus),
            b'-' => Some(TokenKind::Minus),
            b'*' => Some(TokenKind::Star),
            b'/' => Some(TokenKind::Slash),
            b'^' => Some(TokenKind::Caret),
            b'(' => Some(TokenKind::LParen),
            b')' => Some(TokenKind::RParen),
            b'[' => Some(TokenKind::LBracket),
            b']' => Some(TokenKind::RBracket),
            b',' => Some(TokenKind::Comma),
            _ => None,
        };
        if let Some(kind) = single {
            pos += 1;
            tokens.push(Token {
                kind,
                span: Span::new(start, pos),
            });
        } else if b.is_ascii_whitespace() {
            pos += 1;
        } else if b.is_ascii_alphabetic() || b == b'_' {
            while pos < bytes.len() && (bytes[pos].is_ascii_alphanumeric() || bytes[pos] == b'_') {
                pos += 1;
            }
            tokens.push(Token {
                kind: TokenKind::Ident,
                span: Span::new(start, pos),
            });
        } else if b.is_ascii_digit() || b == b'.' {
            let (value, end) = lex_number(src, start)?;
            pos = end;
            tokens.push(Token {
                kind: TokenKind::Number(value),
                span: Span::new(start, end),
            });
        } else {
            // Report the whole character, which may be several bytes of UTF-8.
            let ch = src[start..].chars().next().unwrap_or('?');
            let span = Span::new(start, start + ch.len_utf8());
            let mut err = ExprError::new(span, format!("unexpected character `{ch}`"));
            err = match ch {
                '×' | '·' => err.with_help("write products with `*`"),
                '−' | '–' => err.with_help("write minus as the ASCII `-`"),
                '{' | '}' => err.with_help("group with `(` `)`; literals use `[` `]`"),
                c if c.is_alphabetic() => err
                    .with_help("identifiers are ASCII; spell Greek letters out, e.g. `phi` for φ"),
                _ => err.with_help(
                    "expressions use ASCII identifiers, numbers, `+ - * / ^`, `( )`, `[ ]` and `,`",
                ),
            };
            return Err(err);
        }
    }
    tokens.push(Token {
        kind: TokenKind::End,
        span: Span::new(src.len(), src.len()),
    });
    Ok(tokens)
}

/// Lexes the number starting at `start` (a digit or `.`); returns its value and end offset.
fn lex_number(src: &str, start: usize) -> Result<(f64, usize), ExprError> {
    let bytes = src.as_bytes();
    let digits_from = |mut i: usize| {
        while i < bytes.len() && bytes[i].is_ascii_digit() {
            i += 1;
        }
        i
    };
    let int_end = digits_from(start);
    let mut end = int_end;
    let mut frac_digits = 0;
    if end < bytes.len() && bytes[end] == b'.' {
        let frac_end = digits_from(end + 1);
        frac_digits = frac_end - (end + 1);
        end = frac_end;
    }
    if int_end == start && frac_digits == 0 {
        return Err(ExprError::new(Span::new(start, end), "unexpected `.`")
            .with_help("a number needs at least one digit, as in `0.5` or `.5`"));
    }
    if end < bytes.len() && (bytes[end] == b'e' || bytes[end] == b'E') {
        let mut exp = end + 1;
        if exp < bytes.len() && (bytes[exp] == b'+' || bytes[exp] == b'-') {
            exp += 1;
        }
        let exp_end = digits_from(exp);
        if exp_end == exp {
            let span = Span::new(start, exp.min(bytes.len()));
            return Err(ExprError::new(
                span,
                format!("malformed number `{}`", &src[span.start..span.end]),
            )
            .with_help("an exponent needs digits, as in `1e-6`; for a product write `2 * e`"));
        }
        end = exp_end;
    }
    let text = &src[start..end];
    let span = Span::new(start, end);
    let value: f64 = text
        .parse()
        .map_err(|_| ExprError::new(span, format!("malformed number `{text}`")))?;
    if !value.is_finite() {
        return Err(
            ExprError::new(span, format!("number `{text}` is too large"))
                .with_help("numbers must fit a 64-bit float (below about 1.8e308)"),
        );
    }
    Ok((value, end))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kinds(src: &str) -> Vec<TokenKind> {
        tokenize(src).unwrap().into_iter().map(|t| t.kind).collect()
    }

    #[test]
    fn numbers_in_every_written_form() {
        use TokenKind::*;
        assert_eq!(
            kinds("1 2.5 1e-6 .5 5. 2.5E+3 007"),
            [
                Number(1.0),
                Number(2.5),
                Number(1e-6),
                Number(0.5),
                Number(5.0),
                Number(2500.0),
                Number(7.0),
                End
            ]
        );
    }

    #[test]
    fn identifiers_operators_and_spans() {
        let src = "dR_3*(x)\t[a,b]^-/";
        let toks = tokenize(src).unwrap();
        use TokenKind::*;
        let got: Vec<TokenKind> = toks.iter().map(|t| t.kind).collect();
        assert_eq!(
            got,
            [
                Ident, Star, LParen, Ident, RParen, LBracket, Ident, Comma, Ident, RBracket, Caret,
                Minus, Slash, End
            ]
        );
        assert_eq!(toks[0].span, Span::new(0, 4));
        assert_eq!(toks[6].span, Span::new(10, 11));
        assert_eq!(toks.last().unwrap().span, Span::new(src.len(), src.len()));
    }

    #[test]
    fn number_then_identifier_splits() {
        use TokenKind::*;
        assert_eq!(kinds("2x"), [Number(2.0), Ident, End]);
    }

    #[test]
    fn bad_characters_are_reported_whole() {
        let err = tokenize("a é b").unwrap_err();
        assert_eq!(err.span, Span::new(2, 4));
        assert_eq!(err.message, "unexpected character `é`");
        let err = tokenize("-skew(φ)").unwrap_err();
        assert_eq!(err.span, Span::new(6, 8));
        assert!(err.help.unwrap().contains("`phi`"));
        let err = tokenize("a × b").unwrap_err();
        assert_eq!(err.help.as_deref(), Some("write products with `*`"));
    }

    #[test]
    fn malformed_numbers() {
        let err = tokenize("1e").unwrap_err();
        assert_eq!(err.message, "malformed number `1e`");
        let err = tokenize("x + 2e+").unwrap_err();
        assert_eq!(err.span, Span::new(4, 7));
        let err = tokenize(" . ").unwrap_err();
        assert_eq!(err.message, "unexpected `.`");
        let err = tokenize("1e999").unwrap_err();
        assert_eq!(err.message, "number `1e999` is too large");
    }
}
