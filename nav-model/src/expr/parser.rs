//! Recursive-descent parser from tokens to the syntax tree, with depth limits.

use super::lexer::{describe, tokenize, Token, TokenKind};
use super::{BinOp, Expr, ExprError, ExprKind, Func, Span};

/// Most levels of parentheses, brackets, calls, unary minus and powers that may nest.
pub const MAX_NESTING: usize = 64;

/// Tallest syntax tree the parser builds (long operator chains count one level per operator).
/// Keeps every later recursive walk (shape, eval, display, drop) far from stack exhaustion.
pub const MAX_HEIGHT: usize = 256;

/// A parsed node together with the height of its tree.
type Node = (Expr, usize);

type PResult<T> = Result<T, ExprError>;

/// Parses `src` into an expression.
///
/// Errors point at the offending token and say what to do; this never panics.
pub fn parse(src: &str) -> Result<Expr, ExprError> {
    let tokens = tokenize(src)?;
    let mut parser = Parser {
        src,
        tokens,
        pos: 0,
        nesting: 0,
    };
    if parser.peek().kind == TokenKind::End {
        return Err(ExprError::new(Span::new(0, src.len()), "empty expression")
            .with_help("write a formula such as `-skew(phi) * f_n`"));
    }
    let (expr, _) = parser.parse_sum()?;
    let tok = parser.peek();
    let err = match tok.kind {
        TokenKind::End => return Ok(expr),
        TokenKind::RParen => ExprError::new(tok.span, "unmatched `)`")
            .with_help("remove it or add the matching `(` before it"),
        TokenKind::RBracket => ExprError::new(tok.span, "unmatched `]`")
            .with_help("remove it or add the matching `[` before it"),
        TokenKind::Comma => ExprError::new(tok.span, "unexpected `,` outside a call or literal")
            .with_help("commas separate function arguments and literal elements"),
        _ => ExprError::new(
            tok.span,
            format!(
                "unexpected {} after a complete expression",
                describe(&tok, src)
            ),
        )
        .with_help("did you forget an operator, e.g. `*`?"),
    };
    Err(err)
}

struct Parser<'a> {
    src: &'a str,
    tokens: Vec<Token>,
    pos: usize,
    nesting: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Token {
        // The token list always ends with `End` and `bump` never moves past it.
        self.tokens[self.pos.min(self.tokens.len() - 1)]
    }

    fn bump(&mut self) -> Token {
        let tok = self.peek();
        if tok.kind != TokenKind::End {
            self.pos += 1;
        }
        tok
    }

    fn text(&self, tok: &Token) -> &str {
        &self.src[tok.span.start..tok.span.end]
    }

    fn too_deep(span: Span, help: &str) -> ExprError {
        ExprError::new(span, "expression nested too deeply").with_help(help.to_string())
    }

    /// Enters one nesting level at `at`, failing beyond [`MAX_NESTING`].
    fn enter(&mut self, at: Span) -> PResult<()> {
        self.nesting += 1;
        if self.nesting > MAX_NESTING {
            return Err(Self::too_deep(
                at,
                "at most 64 levels of parentheses, brackets, calls, unary minus and powers may \
                 nest; name intermediate quantities in the model instead",
            ));
        }
        Ok(())
    }

    fn leave(&mut self) {
        self.nesting -= 1;
    }

    fn node(kind: ExprKind, span: Span, height: usize) -> PResult<Node> {
        if height > MAX_HEIGHT {
            return Err(Self::too_deep(
                span,
                "the expression is more than 256 operators deep; split it into named \
                 intermediate quantities",
            ));
        }
        Ok((Expr { kind, span }, height))
    }

    fn binary(op: BinOp, lhs: Node, rhs: Node) -> PResult<Node> {
        let span = lhs.0.span.to(rhs.0.span);
        let height = 1 + lhs.1.max(rhs.1);
        Self::node(
            ExprKind::Binary(op, Box::new(lhs.0), Box::new(rhs.0)),
            span,
            height,
        )
    }

    /// `sum := product (("+" | "-") product)*`
    fn parse_sum(&mut self) -> PResult<Node> {
        let mut lhs = self.parse_product()?;
        loop {
            let op = match self.peek().kind {
                TokenKind::Plus => BinOp::Add,
                TokenKind::Minus => BinOp::Sub,
                _ => return Ok(lhs),
            };
            self.bump();
            let rhs = self.parse_product()?;
            lhs = Self::binary(op, lhs, rhs)?;
        }
    }

    /// `product := unary (("*" | "/") unary)*`
    fn parse_product(&mut self) -> PResult<Node> {
        let mut lhs = self.parse_unary()?;
        loop {
            let op = match self.peek().kind {
                TokenKind::Star => BinOp::Mul,
                TokenKind::Slash => BinOp::Div,
                _ => return Ok(lhs),
            };
            let op_tok = self.bump();
            if op == BinOp::Mul && self.peek().kind == TokenKind::Star {
                let second = self.peek();
                return Err(
                    ExprError::new(op_tok.span.to(second.span), "`**` is not an operator")
                        .with_help("write powers with `^`, e.g. `x^2`"),
                );
            }
            let rhs = self.parse_unary()?;
            lhs = Self::binary(op, lhs, rhs)?;
        }
    }

    /// `unary := "-" unary | power`
    fn parse_unary(&mut self) -> PResult<Node> {
        let tok = self.peek();
        match tok.kind {
            TokenKind::Minus => {
                self.bump();
                self.enter(tok.span)?;
                let (operand, height) = self.parse_unary()?;
                self.leave();
                let span = tok.span.to(operand.span);
                Self::node(ExprKind::Neg(Box::new(operand)), span, height + 1)
            }
            TokenKind::Plus => {
                Err(ExprError::new(tok.span, "unary `+` is not supported")
                    .with_help("remove the `+`"))
            }
            _ => self.parse_power(),
        }
    }

    /// `power := postfix ("^" unary)?` — right associative because the exponent is a `unary`.
    fn parse_power(&mut self) -> PResult<Node> {
        let base = self.parse_postfix()?;
        let tok = self.peek();
        if tok.kind != TokenKind::Caret {
            return Ok(base);
        }
        self.bump();
        self.enter(tok.span)?;
        let exponent = self.parse_unary()?;
        self.leave();
        Self::binary(BinOp::Pow, base, exponent)
    }

    /// `postfix := primary ("[" index ("," index)? "]")*`
    fn parse_postfix(&mut self) -> PResult<Node> {
        let mut node = self.parse_primary()?;
        while self.peek().kind == TokenKind::LBracket {
            let open = self.bump();
            let mut indices = Vec::new();
            loop {
                let tok = self.bump();
                indices.push(self.index_value(&tok)?);
                let sep = self.peek();
                match sep.kind {
                    TokenKind::Comma if indices.len() < 2 => {
                        self.bump();
                    }
                    TokenKind::Comma => {
                        return Err(ExprError::new(sep.span, "too many indices")
                            .with_help("write `v[i]` for a vector element, `A[i]` for a matrix row or `A[i, j]` for a matrix element"));
                    }
                    TokenKind::RBracket => {
                        self.bump();
                        break;
                    }
                    _ => return Err(self.unclosed(open, "]", &sep)),
                }
            }
            let span = node.0.span.to(self.tokens[self.pos - 1].span);
            let height = node.1 + 1;
            node = Self::node(ExprKind::Index(Box::new(node.0), indices), span, height)?;
        }
        Ok(node)
    }

    /// The value of an index token, which must be the integer literal 0, 1 or 2.
    fn index_value(&self, tok: &Token) -> PResult<usize> {
        let text = self.text(tok);
        let is_integer =
            matches!(tok.kind, TokenKind::Number(_)) && text.bytes().all(|b| b.is_ascii_digit());
        if !is_integer {
            let found = describe(tok, self.src);
            return Err(ExprError::new(
                tok.span,
                format!("expected an index 0, 1 or 2, found {found}"),
            )
            .with_help("indices are integer literals; symbols and arithmetic are not allowed"));
        }
        match text.parse::<usize>() {
            Ok(i) if i < 3 => Ok(i),
            _ => Err(
                ExprError::new(tok.span, format!("index {text} is out of range"))
                    .with_help("3-vectors and 3x3 matrices have indices 0, 1 and 2"),
            ),
        }
    }

    /// The error for a bracket `open` that was not closed by `close` where `found` is.
    fn unclosed(&self, open: Token, close: &str, found: &Token) -> ExprError {
        let opener = self.text(&open);
        ExprError::new(
            found.span,
            format!(
                "expected `{close}` to close `{opener}` opened at offset {}, found {}",
                open.span.start,
                describe(found, self.src)
            ),
        )
    }

    /// The error for a missing operand where `found` is.
    fn expected_operand(&self, found: &Token) -> ExprError {
        let found_text = describe(found, self.src);
        let previous = self.pos.checked_sub(1).map(|i| self.tokens[i]);
        let after_operator = previous.filter(|t| {
            matches!(
                t.kind,
                TokenKind::Plus
                    | TokenKind::Minus
                    | TokenKind::Star
                    | TokenKind::Slash
                    | TokenKind::Caret
            )
        });
        match after_operator {
            Some(op) => {
                let span = if found.kind == TokenKind::End {
                    op.span
                } else {
                    found.span
                };
                ExprError::new(
                    span,
                    format!(
                        "expected an operand after `{}`, found {found_text}",
                        self.text(&op)
                    ),
                )
                .with_help("every operator needs a value on both sides")
            }
            None => ExprError::new(
                found.span,
                format!("expected an expression, found {found_text}"),
            ),
        }
    }

    /// `primary := number | ident | ident "(" args ")" | "(" sum ")" | "[" items "]"`
    fn parse_primary(&mut self) -> PResult<Node> {
        let tok = self.peek();
        match tok.kind {
            TokenKind::Number(value) => {
                self.bump();
                Self::node(ExprKind::Number(value), tok.span, 1)
            }
            TokenKind::Ident => {
                self.bump();
                if self.peek().kind == TokenKind::LParen {
                    self.parse_call(tok)
                } else {
                    let name = self.text(&tok).to_string();
                    Self::node(ExprKind::Symbol(name), tok.span, 1)
                }
            }
            TokenKind::LParen => {
                self.bump();
                self.enter(tok.span)?;
                let (mut inner, height) = self.parse_sum()?;
                self.leave();
                let close = self.peek();
                if close.kind != TokenKind::RParen {
                    return Err(self.unclosed(tok, ")", &close));
                }
                self.bump();
                // The span covers the parentheses so enclosing spans stay contiguous.
                inner.span = tok.span.to(close.span);
                Ok((inner, height))
            }
            TokenKind::LBracket => self.parse_literal(tok),
            _ => Err(self.expected_operand(&tok)),
        }
    }

    /// Parses comma-separated expressions up to `close`, after the opening token `open`.
    fn parse_list(
        &mut self,
        open: Token,
        close: TokenKind,
        close_text: &str,
    ) -> PResult<(Vec<Expr>, usize, Token)> {
        self.enter(open.span)?;
        let mut items = Vec::new();
        let mut height = 0;
        if self.peek().kind != close {
            loop {
                let (item, h) = self.parse_sum()?;
                height = height.max(h);
                items.push(item);
                if self.peek().kind == TokenKind::Comma {
                    self.bump();
                } else {
                    break;
                }
            }
        }
        self.leave();
        let end = self.peek();
        if end.kind != close {
            return Err(self.unclosed(open, close_text, &end));
        }
        self.bump();
        Ok((items, height, end))
    }

    fn parse_call(&mut self, name_tok: Token) -> PResult<Node> {
        let name = self.text(&name_tok);
        let Some(func) = Func::lookup(name) else {
            let err = ExprError::new(name_tok.span, format!("unknown function `{name}`"));
            return Err(match Func::suggest(name) {
                Some(f) => err.with_help(format!(
                    "did you mean `{}`? ({})",
                    f.name(),
                    f.signature_text()
                )),
                None => {
                    let names: Vec<&str> = Func::ALL.iter().map(|f| f.name()).collect();
                    err.with_help(format!("the functions are: {}", names.join(", ")))
                }
            });
        };
        let open = self.bump();
        let (args, height, close) = self.parse_list(open, TokenKind::RParen, ")")?;
        let span = name_tok.span.to(close.span);
        if !func.accepts_arity(args.len()) {
            return Err(ExprError::new(
                span,
                format!(
                    "`{}` takes {}, found {}",
                    func.name(),
                    func.arity_text(),
                    args.len()
                ),
            )
            .with_help(format!("signature: {}", func.signature_text())));
        }
        Self::node(ExprKind::Call(func, args), span, height + 1)
    }

    fn parse_literal(&mut self, open: Token) -> PResult<Node> {
        self.bump();
        let (items, height, close) = self.parse_list(open, TokenKind::RBracket, "]")?;
        let span = open.span.to(close.span);
        if items.len() != 3 {
            return Err(ExprError::new(
                span,
                format!("a literal needs exactly 3 elements, found {}", items.len()),
            )
            .with_help(
                "write a 3-vector as `[x, y, z]` and a 3x3 matrix as its rows, \
                 `[[a, b, c], [d, e, f], [g, h, i]]`",
            ));
        }
        Self::node(ExprKind::Literal(items), span, height + 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn num(x: f64) -> Expr {
        Expr::unspanned(ExprKind::Number(x))
    }
    fn sym(s: &str) -> Expr {
        Expr::unspanned(ExprKind::Symbol(s.to_string()))
    }
    fn bin(op: BinOp, a: Expr, b: Expr) -> Expr {
        Expr::unspanned(ExprKind::Binary(op, Box::new(a), Box::new(b)))
    }
    fn neg(a: Expr) -> Expr {
        Expr::unspanned(ExprKind::Neg(Box::new(a)))
    }
    fn call(f: Func, args: Vec<Expr>) -> Expr {
        Expr::unspanned(ExprKind::Call(f, args))
    }
    fn index(a: Expr, idx: &[usize]) -> Expr {
        Expr::unspanned(ExprKind::Index(Box::new(a), idx.to_vec()))
    }
    fn lit(items: Vec<Expr>) -> Expr {
        Expr::unspanned(ExprKind::Literal(items))
    }
    fn p(src: &str) -> Expr {
        parse(src).unwrap_or_else(|e| panic!("{src:?}: {e}"))
    }
    fn err(src: &str) -> ExprError {
        match parse(src) {
            Ok(e) => panic!("{src:?} parsed as {e:?}"),
            Err(e) => e,
        }
    }
    fn at(src: &str, e: &ExprError) -> String {
        src[e.span.start..e.span.end].to_string()
    }

    #[test]
    fn every_construct_parses() {
        use BinOp::*;
        assert_eq!(p("2.5"), num(2.5));
        assert_eq!(p("phi"), sym("phi"));
        assert_eq!(p("-x"), neg(sym("x")));
        assert_eq!(p("a - b"), bin(Sub, sym("a"), sym("b")));
        assert_eq!(p("a / 2"), bin(Div, sym("a"), num(2.0)));
        assert_eq!(p("eye()"), call(Func::Eye, vec![]));
        assert_eq!(
            p("atan2(y, x)"),
            call(Func::Atan2, vec![sym("y"), sym("x")])
        );
        assert_eq!(p("v[2]"), index(sym("v"), &[2]));
        assert_eq!(p("A[1, 0]"), index(sym("A"), &[1, 0]));
        assert_eq!(p("A[0][1]"), index(index(sym("A"), &[0]), &[1]));
        assert_eq!(
            p("cross(a, b)[1]"),
            index(call(Func::Cross, vec![sym("a"), sym("b")]), &[1])
        );
        assert_eq!(p("[a, 1, b]"), lit(vec![sym("a"), num(1.0), sym("b")]));
        assert_eq!(
            p("[[1,0,0],[0,1,0],[0,0,1]]"),
            lit(vec![
                lit(vec![num(1.0), num(0.0), num(0.0)]),
                lit(vec![num(0.0), num(1.0), num(0.0)]),
                lit(vec![num(0.0), num(0.0), num(1.0)]),
            ])
        );
        assert_eq!(p("(a + b)[2]"), index(bin(Add, sym("a"), sym("b")), &[2]));
    }

    #[test]
    fn precedence_and_associativity() {
        use BinOp::*;
        let (a, b, c) = (sym("a"), sym("b"), sym("c"));
        assert_eq!(
            p("a + b * c"),
            bin(Add, a.clone(), bin(Mul, b.clone(), c.clone()))
        );
        assert_eq!(
            p("a * b + c"),
            bin(Add, bin(Mul, a.clone(), b.clone()), c.clone())
        );
        assert_eq!(
            p("a - b - c"),
            bin(Sub, bin(Sub, a.clone(), b.clone()), c.clone())
        );
        assert_eq!(
            p("a / b / c"),
            bin(Div, bin(Div, a.clone(), b.clone()), c.clone())
        );
        assert_eq!(
            p("a / b * c"),
            bin(Mul, bin(Div, a.clone(), b.clone()), c.clone())
        );
        assert_eq!(
            p("a ^ b ^ c"),
            bin(Pow, a.clone(), bin(Pow, b.clone(), c.clone()))
        );
        assert_eq!(p("-a ^ 2"), neg(bin(Pow, a.clone(), num(2.0))));
        assert_eq!(p("a ^ -b"), bin(Pow, a.clone(), neg(b.clone())));
        assert_eq!(p("(-a) ^ 2"), bin(Pow, neg(a.clone()), num(2.0)));
        assert_eq!(p("-a * b"), bin(Mul, neg(a.clone()), b.clone()));
        assert_eq!(p("a * -b"), bin(Mul, a.clone(), neg(b.clone())));
        assert_eq!(p("a - -b"), bin(Sub, a.clone(), neg(b.clone())));
        assert_eq!(
            p("2 * a ^ 2"),
            bin(Mul, num(2.0), bin(Pow, a.clone(), num(2.0)))
        );
        assert_eq!(p("v[0] ^ 2"), bin(Pow, index(sym("v"), &[0]), num(2.0)));
        assert_eq!(p("a * (b + c)"), bin(Mul, a, bin(Add, b, c)));
    }

    #[test]
    fn the_brief_examples_parse() {
        for src in [
            "-skew(phi) * f_n + C * df_b",
            "f * q[0] / q[2]",
            "rot_enu_to_ecef(lat_t, lon_t) * (eye() + skew(phi)) * C_bn * M",
        ] {
            p(src);
        }
    }

    #[test]
    fn spans_cover_subexpressions_including_parentheses() {
        let src = "(a + b) * sin(c)";
        let e = p(src);
        assert_eq!(e.span, Span::new(0, src.len()));
        let ExprKind::Binary(_, lhs, rhs) = &e.kind else {
            panic!("not binary")
        };
        assert_eq!(&src[lhs.span.start..lhs.span.end], "(a + b)");
        assert_eq!(&src[rhs.span.start..rhs.span.end], "sin(c)");
        let src = "-v[1]";
        assert_eq!(p(src).span, Span::new(0, 5));
    }

    #[test]
    fn missing_operands() {
        let src = "a +";
        let e = err(src);
        assert_eq!(
            e.message,
            "expected an operand after `+`, found end of expression"
        );
        assert_eq!(at(src, &e), "+");
        let src = "a * / b";
        let e = err(src);
        assert_eq!(e.message, "expected an operand after `*`, found `/`");
        assert_eq!(at(src, &e), "/");
        let e = err("* a");
        assert_eq!(e.message, "expected an expression, found `*`");
        let e = err("sin(x,)");
        assert_eq!(e.message, "expected an expression, found `)`");
    }

    #[test]
    fn unbalanced_brackets() {
        let src = "2 * (a + b";
        let e = err(src);
        assert_eq!(
            e.message,
            "expected `)` to close `(` opened at offset 4, found end of expression"
        );
        assert_eq!(e.span, Span::new(src.len(), src.len()));
        let src = "a + b)";
        let e = err(src);
        assert_eq!(e.message, "unmatched `)`");
        assert_eq!(at(src, &e), ")");
        let e = err("[a, b, c");
        assert!(e
            .message
            .starts_with("expected `]` to close `[` opened at offset 0"));
        let e = err("sin(x");
        assert!(e
            .message
            .starts_with("expected `)` to close `(` opened at offset 3"));
        let e = err("v[1");
        assert!(e
            .message
            .starts_with("expected `]` to close `[` opened at offset 1"));
        assert_eq!(err("a]").message, "unmatched `]`");
        assert_eq!(
            err("a, b").message,
            "unexpected `,` outside a call or literal"
        );
    }

    #[test]
    fn unknown_function_suggests_a_close_name() {
        let src = "2 * sine(x)";
        let e = err(src);
        assert_eq!(e.message, "unknown function `sine`");
        assert_eq!(at(src, &e), "sine");
        assert_eq!(
            e.help.as_deref(),
            Some("did you mean `sin`? (sin(x: scalar) -> scalar)")
        );
        let e = err("frobnicate(x)");
        assert!(e.help.unwrap().starts_with("the functions are: sin, cos"));
        let e = err("f(x)[0]");
        assert_eq!(e.message, "unknown function `f`");
    }

    #[test]
    fn wrong_arity_names_the_signature() {
        let src = "1 + cross(a)";
        let e = err(src);
        assert_eq!(e.message, "`cross` takes 2 arguments, found 1");
        assert_eq!(
            e.help.as_deref(),
            Some("signature: cross(a: 3-vector, b: 3-vector) -> 3-vector")
        );
        assert_eq!(at(src, &e), "cross(a)");
        assert_eq!(err("eye(1)").message, "`eye` takes 0 arguments, found 1");
        assert_eq!(
            err("diag(a, b)").message,
            "`diag` takes 1 or 3 arguments, found 2"
        );
        assert_eq!(err("sin()").message, "`sin` takes 1 argument, found 0");
    }

    #[test]
    fn bad_indices() {
        let src = "v[3]";
        let e = err(src);
        assert_eq!(e.message, "index 3 is out of range");
        assert_eq!(at(src, &e), "3");
        assert_eq!(
            err("v[99999999999999999999999]").message,
            "index 99999999999999999999999 is out of range"
        );
        let e = err("v[i]");
        assert_eq!(e.message, "expected an index 0, 1 or 2, found `i`");
        assert_eq!(
            err("v[1.0]").message,
            "expected an index 0, 1 or 2, found `1.0`"
        );
        assert_eq!(
            err("v[-1]").message,
            "expected an index 0, 1 or 2, found `-`"
        );
        assert_eq!(err("v[]").message, "expected an index 0, 1 or 2, found `]`");
        assert_eq!(err("A[0, 1, 2]").message, "too many indices");
    }

    #[test]
    fn literal_arity() {
        let src = "x + [a, b]";
        let e = err(src);
        assert_eq!(e.message, "a literal needs exactly 3 elements, found 2");
        assert_eq!(at(src, &e), "[a, b]");
        assert_eq!(
            err("[]").message,
            "a literal needs exactly 3 elements, found 0"
        );
    }

    #[test]
    fn typical_slips_get_specific_help() {
        let e = err("x ** 2");
        assert_eq!(e.message, "`**` is not an operator");
        assert_eq!(e.help.as_deref(), Some("write powers with `^`, e.g. `x^2`"));
        let e = err("2x");
        assert_eq!(e.message, "unexpected `x` after a complete expression");
        assert_eq!(err("+x").message, "unary `+` is not supported");
        assert_eq!(err("   ").message, "empty expression");
        assert_eq!(err("").message, "empty expression");
    }

    #[test]
    fn deep_nesting_is_an_error_not_a_crash() {
        let deep = format!("{}x{}", "(".repeat(10_000), ")".repeat(10_000));
        assert_eq!(err(&deep).message, "expression nested too deeply");
        let e = err(&"-".repeat(100_000));
        assert_eq!(e.message, "expression nested too deeply");
        let e = err(&format!("{}x", "sin(".repeat(5_000)));
        assert_eq!(e.message, "expression nested too deeply");
        let e = err(&["x"; 5_000].join("^"));
        assert_eq!(e.message, "expression nested too deeply");
        let e = err(&["x"; 100_000].join(" + "));
        assert_eq!(e.message, "expression nested too deeply");
        // Exactly at the limits still parses.
        let ok = format!("{}x{}", "(".repeat(MAX_NESTING), ")".repeat(MAX_NESTING));
        assert_eq!(p(&ok), sym("x"));
        p(&["x"; MAX_HEIGHT].join(" + "));
    }

    /// Token soup that often forms valid expressions, to reach shape and eval from parse.
    fn token_soup() -> impl Strategy<Value = String> {
        let tokens = prop::sample::select(vec![
            "x",
            "v",
            "A",
            "phi",
            "1",
            "2.5",
            "0",
            "3",
            "1e-3",
            "+",
            "-",
            "*",
            "/",
            "^",
            "(",
            ")",
            "[",
            "]",
            ",",
            "sin",
            "dot",
            "cross",
            "skew",
            "eye",
            "diag",
            "rot_body_to_enu",
            "norm",
            "é",
            " ",
            "**",
            ".",
            "e",
        ]);
        prop::collection::vec(tokens, 0..40).prop_map(|t| t.concat())
    }

    fn exercise(src: &str) {
        if let Ok(e) = parse(src) {
            let shape_env = |name: &str| match name {
                "x" | "phi" => Some(super::super::Shape::Scalar),
                "v" => Some(super::super::Shape::Vector),
                "A" => Some(super::super::Shape::Matrix),
                _ => None,
            };
            let value_env = |name: &str| {
                use super::super::Value;
                match name {
                    "x" | "phi" => Some(Value::Scalar(0.3)),
                    "v" => Some(Value::Vector([1.0, -2.0, 0.5])),
                    "A" => Some(Value::Matrix([
                        [1.0, 2.0, 0.0],
                        [0.0, 1.0, 3.0],
                        [4.0, 0.0, 1.0],
                    ])),
                    _ => None,
                }
            };
            let shape = e.shape(&shape_env);
            let value = e.eval(&value_env);
            // Shape checking and evaluation agree on every well-shaped, finite expression.
            if let Ok(v) = &value {
                assert_eq!(shape.as_ref().ok(), Some(&v.shape()), "{src}");
            }
            if shape.is_err() {
                assert!(value.is_err(), "{src}");
            }
            let reparsed = parse(&e.to_string());
            assert_eq!(reparsed.as_ref().ok(), Some(&e), "{src} -> {}", e);
        }
    }

    proptest! {
        #[test]
        fn arbitrary_strings_never_panic(src in any::<String>()) {
            exercise(&src);
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..64)) {
            exercise(&String::from_utf8_lossy(&bytes));
        }

        #[test]
        fn token_soup_never_panics(src in token_soup()) {
            exercise(&src);
        }
    }
}
