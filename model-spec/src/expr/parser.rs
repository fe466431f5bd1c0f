//! The parser of parameter expressions: text such as `"x + thigh_length + shank_length"` into an
//! [`Expr`], with byte offsets on every error and on every parameter name so that a diagnostic
//! can point at the exact column inside the spec file.
//!
//! Grammar (highest precedence first, as the spec format fixes it):
//!
//! ```text
//! sum      := product (("+" | "-") product)*
//! product  := power (("*" | "/") power)*
//! power    := unary ("^" exponent)?            // exponent: an integer literal, right-assoc
//! unary    := "-" unary | atom                  // so `-x^2` is `(-x)^2`
//! exponent := "-"? INTEGER ("^" exponent)?
//! atom     := NUMBER | "pi" | NAME | FUNC "(" sum ")" | "(" sum ")"
//! FUNC     := "sin" | "cos" | "sqrt" | "abs"
//! ```
//!
//! A minus applied to a numeric literal is folded into the literal (`-2` is `Num(-2.0)`), so
//! that a number written as a TOML float and the same number written inside an expression give
//! the same tree. Both the parser's recursion and the depth of the resulting tree are bounded by
//! [`MAX_DEPTH`]: no input can overflow the stack, here or in the recursive consumers of the tree
//! (evaluation, printing, dropping).

use super::{Expr, Func};
use std::ops::Range;

/// Deepest nesting accepted, both of the parser's recursion (parentheses, unary minus, calls)
/// and of the syntax tree it builds (a flat sum of 100 terms is 100 levels deep).
pub const MAX_DEPTH: usize = 64;

/// The largest |n| of a power `x^n`: the generated code writes it as n − 1 multiplications
/// and the engine expands it, so `r^2000000000` would exhaust memory instead of failing.
pub const MAX_EXPONENT: u32 = 64;

/// Names an expression may not use for a parameter: they mean something else in the grammar.
pub const RESERVED_NAMES: [&str; 5] = ["pi", "sin", "cos", "sqrt", "abs"];

/// Why an expression did not parse, and where: `span` is a byte range inside the expression
/// text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message} (at byte {})", span.start)]
pub struct ExprError {
    /// One line: what is wrong.
    pub message: String,
    /// A short label for the offending text (`expected `)``).
    pub label: String,
    /// Byte range inside the expression text.
    pub span: Range<usize>,
}

/// A reference to a parameter inside an expression: its name and its byte range in the text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NameRef {
    pub name: String,
    pub span: Range<usize>,
}

/// A parsed expression and the parameter names it mentions, in order of appearance (with
/// repetitions, so that each occurrence can be located).
#[derive(Debug, Clone, PartialEq)]
pub struct ParsedExpr {
    pub expr: Expr,
    pub names: Vec<NameRef>,
}

/// Parses a parameter expression.
pub fn parse(text: &str) -> Result<Expr, ExprError> {
    parse_with_names(text).map(|p| p.expr)
}

/// Parses a parameter expression and reports where each parameter name occurs.
pub fn parse_with_names(text: &str) -> Result<ParsedExpr, ExprError> {
    let tokens = lex(text)?;
    let mut parser = Parser {
        tokens,
        pos: 0,
        recursion: 0,
        names: Vec::new(),
        text_len: text.len(),
    };
    if parser.peek().kind == Tok::End {
        return Err(ExprError {
            message: "empty expression".into(),
            label: "expected a number, a parameter name or `(`".into(),
            span: parser.peek().span.clone(),
        });
    }
    let (expr, _) = parser.sum()?;
    let next = parser.peek();
    if next.kind != Tok::End {
        let message = match next.kind {
            Tok::RParen => "unmatched `)`".to_string(),
            _ => format!(
                "unexpected {} after a complete expression",
                next.kind.describe()
            ),
        };
        return Err(ExprError {
            message,
            label: "expected an operator (`+ - * / ^`) or the end".into(),
            span: next.span.clone(),
        });
    }
    Ok(ParsedExpr {
        expr,
        names: parser.names,
    })
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    /// A numeric literal; `integer` when it is written with digits only (usable as exponent).
    Num {
        value: f64,
        integer: bool,
    },
    Name(String),
    Plus,
    Minus,
    Star,
    Slash,
    Caret,
    LParen,
    RParen,
    End,
}

impl Tok {
    fn describe(&self) -> String {
        match self {
            Tok::Num { .. } => "a number".into(),
            Tok::Name(n) => format!("`{n}`"),
            Tok::Plus => "`+`".into(),
            Tok::Minus => "`-`".into(),
            Tok::Star => "`*`".into(),
            Tok::Slash => "`/`".into(),
            Tok::Caret => "`^`".into(),
            Tok::LParen => "`(`".into(),
            Tok::RParen => "`)`".into(),
            Tok::End => "the end of the expression".into(),
        }
    }
}

#[derive(Debug, Clone)]
struct Token {
    kind: Tok,
    span: Range<usize>,
}

fn lex(text: &str) -> Result<Vec<Token>, ExprError> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        let start = i;
        let single = match c {
            b' ' | b'\t' => {
                i += 1;
                continue;
            }
            b'+' => Some(Tok::Plus),
            b'-' => Some(Tok::Minus),
            b'*' => Some(Tok::Star),
            b'/' => Some(Tok::Slash),
            b'^' => Some(Tok::Caret),
            b'(' => Some(Tok::LParen),
            b')' => Some(Tok::RParen),
            _ => None,
        };
        if let Some(kind) = single {
            i += 1;
            out.push(Token {
                kind,
                span: start..i,
            });
            continue;
        }
        if c.is_ascii_digit() || c == b'.' {
            i = lex_number(text, start, &mut out)?;
            continue;
        }
        if c.is_ascii_alphabetic() || c == b'_' {
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            out.push(Token {
                kind: Tok::Name(text[start..i].to_string()),
                span: start..i,
            });
            continue;
        }
        // Not ASCII or not part of the grammar: report the whole character.
        let ch = text[start..].chars().next().unwrap_or('?');
        let end = start + ch.len_utf8();
        let hint = if ch == ',' {
            " (functions take one argument)"
        } else {
            ""
        };
        return Err(ExprError {
            message: format!(
                "unexpected character `{}` in expression{hint}",
                ch.escape_debug()
            ),
            label: "not part of an expression".into(),
            span: start..end,
        });
    }
    out.push(Token {
        kind: Tok::End,
        span: text.len()..text.len(),
    });
    Ok(out)
}

/// Lexes `digits [. digits] [e [+-] digits]` (or `. digits ...`) starting at `start`; returns
/// the index after the literal.
fn lex_number(text: &str, start: usize, out: &mut Vec<Token>) -> Result<usize, ExprError> {
    let bytes = text.as_bytes();
    let digits = |mut i: usize| {
        while i < bytes.len() && bytes[i].is_ascii_digit() {
            i += 1;
        }
        i
    };
    let int_end = digits(start);
    let mut i = int_end;
    let mut integer = true;
    if i < bytes.len() && bytes[i] == b'.' {
        integer = false;
        let frac_end = digits(i + 1);
        if frac_end == i + 1 && int_end == start {
            return Err(ExprError {
                message: "malformed number `.`".into(),
                label: "expected digits".into(),
                span: start..i + 1,
            });
        }
        i = frac_end;
    }
    if i < bytes.len() && (bytes[i] == b'e' || bytes[i] == b'E') {
        integer = false;
        let mut j = i + 1;
        if j < bytes.len() && (bytes[j] == b'+' || bytes[j] == b'-') {
            j += 1;
        }
        let exp_end = digits(j);
        if exp_end == j {
            return Err(ExprError {
                message: format!("malformed number `{}`", &text[start..j]),
                label: "expected the digits of an exponent".into(),
                span: start..j,
            });
        }
        i = exp_end;
    }
    let literal = &text[start..i];
    let value: f64 = literal.parse().map_err(|_| ExprError {
        message: format!("malformed number `{literal}`"),
        label: "not a number".into(),
        span: start..i,
    })?;
    if !value.is_finite() {
        return Err(ExprError {
            message: format!("number `{literal}` is too large"),
            label: "does not fit in a 64-bit float".into(),
            span: start..i,
        });
    }
    out.push(Token {
        kind: Tok::Num { value, integer },
        span: start..i,
    });
    Ok(i)
}

struct Parser {
    tokens: Vec<Token>,
    pos: usize,
    recursion: usize,
    names: Vec<NameRef>,
    text_len: usize,
}

/// A subtree and its depth (a leaf is 1).
type Node = (Expr, usize);

impl Parser {
    fn peek(&self) -> &Token {
        // The token list always ends with `End`, and `bump` never moves past it.
        let last = self.tokens.len().saturating_sub(1);
        &self.tokens[self.pos.min(last)]
    }

    fn bump(&mut self) -> Token {
        let t = self.peek().clone();
        if t.kind != Tok::End {
            self.pos += 1;
        }
        t
    }

    fn too_deep(&self, span: Range<usize>) -> ExprError {
        ExprError {
            message: format!("expression nested too deeply (more than {MAX_DEPTH} levels)"),
            label: "split it into derived parameters".into(),
            span,
        }
    }

    fn enter(&mut self, span: Range<usize>) -> Result<(), ExprError> {
        self.recursion += 1;
        if self.recursion > MAX_DEPTH {
            return Err(self.too_deep(span));
        }
        Ok(())
    }

    fn leave(&mut self) {
        self.recursion -= 1;
    }

    fn combine(&self, depth: usize, op_span: Range<usize>) -> Result<usize, ExprError> {
        let d = depth + 1;
        if d > MAX_DEPTH {
            return Err(self.too_deep(op_span));
        }
        Ok(d)
    }

    fn sum(&mut self) -> Result<Node, ExprError> {
        let here = self.peek().span.clone();
        self.enter(here)?;
        let (mut lhs, mut depth) = self.product()?;
        loop {
            let op = self.peek().clone();
            let make: fn(Box<Expr>, Box<Expr>) -> Expr = match op.kind {
                Tok::Plus => Expr::Add,
                Tok::Minus => Expr::Sub,
                _ => break,
            };
            self.bump();
            let (rhs, rd) = self.product()?;
            depth = self.combine(depth.max(rd), op.span)?;
            lhs = make(Box::new(lhs), Box::new(rhs));
        }
        self.leave();
        Ok((lhs, depth))
    }

    fn product(&mut self) -> Result<Node, ExprError> {
        let (mut lhs, mut depth) = self.power()?;
        loop {
            let op = self.peek().clone();
            let make: fn(Box<Expr>, Box<Expr>) -> Expr = match op.kind {
                Tok::Star => Expr::Mul,
                Tok::Slash => Expr::Div,
                _ => break,
            };
            self.bump();
            let (rhs, rd) = self.power()?;
            depth = self.combine(depth.max(rd), op.span)?;
            lhs = make(Box::new(lhs), Box::new(rhs));
        }
        Ok((lhs, depth))
    }

    fn power(&mut self) -> Result<Node, ExprError> {
        let (base, depth) = self.unary()?;
        if self.peek().kind != Tok::Caret {
            return Ok((base, depth));
        }
        let caret = self.bump();
        let n = self.exponent()?;
        let depth = self.combine(depth, caret.span)?;
        Ok((Expr::Pow(Box::new(base), n), depth))
    }

    /// `"-"? INTEGER ("^" exponent)?`, evaluated right to left as an integer.
    fn exponent(&mut self) -> Result<i32, ExprError> {
        let first_span = self.peek().span.clone();
        let mut chain: Vec<(i64, Range<usize>)> = Vec::new();
        loop {
            let first = self.peek().clone();
            let negative = first.kind == Tok::Minus;
            if negative {
                self.bump();
            }
            let tok = self.bump();
            let span = if negative {
                first.span.start..tok.span.end
            } else {
                tok.span.clone()
            };
            let magnitude = match tok.kind {
                Tok::Num {
                    value,
                    integer: true,
                } if value <= i32::MAX as f64 => value as i64,
                Tok::Num { integer: true, .. } => {
                    return Err(ExprError {
                        message: "exponent too large".into(),
                        label: "exponents must fit in a 32-bit integer".into(),
                        span,
                    });
                }
                _ => {
                    return Err(ExprError {
                        message: format!(
                            "the exponent of `^` must be an integer literal, found {}",
                            tok.kind.describe()
                        ),
                        label: "expected an integer such as `2` or `-1` (use sqrt() for roots)"
                            .into(),
                        span: tok.span,
                    });
                }
            };
            chain.push((if negative { -magnitude } else { magnitude }, span));
            if self.peek().kind != Tok::Caret {
                break;
            }
            let caret = self.bump();
            if chain.len() >= MAX_DEPTH {
                return Err(self.too_deep(caret.span));
            }
        }
        // Right-associative: a^b^c = a^(b^c).
        let mut iter = chain.into_iter().rev();
        let Some((mut acc, _)) = iter.next() else {
            return Err(ExprError {
                message: "missing exponent".into(),
                label: "expected an integer".into(),
                span: self.text_len..self.text_len,
            });
        };
        for (base, span) in iter {
            let exp = u32::try_from(acc).map_err(|_| ExprError {
                message: "an exponent of an exponent must not be negative".into(),
                label: "this power would not be an integer".into(),
                span: span.clone(),
            })?;
            acc = base
                .checked_pow(exp)
                .filter(|v| i32::try_from(*v).is_ok())
                .ok_or_else(|| ExprError {
                    message: "exponent too large".into(),
                    label: "exponents must fit in a 32-bit integer".into(),
                    span: span.clone(),
                })?;
        }
        let whole = first_span.start..self.peek().span.start.max(first_span.end);
        match i32::try_from(acc) {
            Ok(n) if n.unsigned_abs() <= MAX_EXPONENT => Ok(n),
            _ => Err(ExprError {
                message: format!("exponent too large ({acc})"),
                label: format!(
                    "at most {MAX_EXPONENT} in magnitude: a mechanism's quantities need small powers, and the generated code multiplies them out"
                ),
                span: whole,
            }),
        }
    }

    fn unary(&mut self) -> Result<Node, ExprError> {
        if self.peek().kind != Tok::Minus {
            return self.atom();
        }
        let minus = self.bump();
        self.enter(minus.span.clone())?;
        let (inner, depth) = self.unary()?;
        self.leave();
        Ok(match inner {
            Expr::Num(v) => (Expr::Num(-v), depth),
            other => (Expr::Neg(Box::new(other)), self.combine(depth, minus.span)?),
        })
    }

    fn atom(&mut self) -> Result<Node, ExprError> {
        let tok = self.bump();
        match tok.kind {
            Tok::Num { value, .. } => Ok((Expr::Num(value), 1)),
            Tok::Name(name) => {
                let func = match name.as_str() {
                    "sin" => Some(Func::Sin),
                    "cos" => Some(Func::Cos),
                    "sqrt" => Some(Func::Sqrt),
                    "abs" => Some(Func::Abs),
                    _ => None,
                };
                let called = self.peek().kind == Tok::LParen;
                match (func, called) {
                    (Some(f), true) => {
                        let open = self.bump();
                        let (arg, depth) = self.parenthesised(open.span)?;
                        Ok((Expr::Call(f, Box::new(arg)), self.combine(depth, tok.span)?))
                    }
                    (Some(_), false) => Err(ExprError {
                        message: format!("`{name}` is a function and needs an argument"),
                        label: format!("write `{name}(...)`"),
                        span: tok.span,
                    }),
                    (None, true) if name == "pi" => Err(ExprError {
                        message: "`pi` is a constant, not a function".into(),
                        label: "not callable".into(),
                        span: tok.span,
                    }),
                    (None, true) => Err(ExprError {
                        message: format!("unknown function `{name}`"),
                        label: "available functions: sin, cos, sqrt, abs".into(),
                        span: tok.span,
                    }),
                    (None, false) if name == "pi" => Ok((Expr::Pi, 1)),
                    (None, false) => {
                        self.names.push(NameRef {
                            name: name.clone(),
                            span: tok.span,
                        });
                        Ok((Expr::Param(name), 1))
                    }
                }
            }
            Tok::LParen => self.parenthesised(tok.span),
            other => Err(ExprError {
                message: format!(
                    "expected a number, a parameter name or `(`, found {}",
                    other.describe()
                ),
                label: "expected an operand here".into(),
                span: tok.span,
            }),
        }
    }

    /// After an opening parenthesis at `open`: `sum ")"`.
    fn parenthesised(&mut self, open: Range<usize>) -> Result<Node, ExprError> {
        // `sum` counts this level of nesting.
        let inner = self.sum()?;
        let close = self.bump();
        if close.kind != Tok::RParen {
            return Err(ExprError {
                message: format!(
                    "unclosed `(`: expected `)`, found {}",
                    close.kind.describe()
                ),
                label: "this `(` is never closed".into(),
                span: open,
            });
        }
        Ok(inner)
    }
}

/// Binding strength of an expression's outermost operator, in the grammar above: an operand
/// printed where a stronger one is required needs parentheses.
fn strength(e: &Expr) -> u8 {
    match e {
        Expr::Add(..) | Expr::Sub(..) => 1,
        Expr::Mul(..) | Expr::Div(..) => 2,
        Expr::Pow(..) => 3,
        Expr::Neg(..) => 4,
        Expr::Num(v) if v.is_sign_negative() => 4,
        Expr::Num(_) | Expr::Pi | Expr::Param(_) | Expr::Call(..) => 5,
    }
}

/// Writes `e` in the spec's syntax with the fewest parentheses such that [`parse`] gives back
/// the identical tree (numbers use the shortest representation that reads back exactly).
pub(crate) fn write_source(e: &Expr, out: &mut String) {
    let operand = |e: &Expr, min: u8, out: &mut String| {
        if strength(e) < min {
            out.push('(');
            write_source(e, out);
            out.push(')');
        } else {
            write_source(e, out);
        }
    };
    let binary = |a: &Expr, op: &str, b: &Expr, level: u8, out: &mut String| {
        // Left-associative: the left operand may be of the same level, the right one not.
        operand(a, level, out);
        out.push_str(op);
        operand(b, level + 1, out);
    };
    match e {
        // Whole numbers without `.0` read better ("L1 / 2") and parse back the same.
        Expr::Num(v) if v.fract() == 0.0 && v.abs() < 1e15 && *v != 0.0 => {
            out.push_str(&format!("{}", *v as i64))
        }
        Expr::Num(v) => out.push_str(&format!("{v:?}")),
        Expr::Pi => out.push_str("pi"),
        Expr::Param(n) => out.push_str(n),
        // A minus straight on a literal would be folded into it by the parser; parentheses
        // cannot prevent that, so such a tree (never produced by `parse`) prints as its value.
        Expr::Neg(a) => {
            out.push('-');
            operand(a, 4, out);
        }
        Expr::Add(a, b) => binary(a, " + ", b, 1, out),
        Expr::Sub(a, b) => binary(a, " - ", b, 1, out),
        Expr::Mul(a, b) => binary(a, " * ", b, 2, out),
        Expr::Div(a, b) => binary(a, " / ", b, 2, out),
        Expr::Pow(a, n) => {
            operand(a, 4, out);
            out.push_str(&format!("^{n}"));
        }
        Expr::Call(f, a) => {
            out.push_str(match f {
                Func::Sin => "sin",
                Func::Cos => "cos",
                Func::Sqrt => "sqrt",
                Func::Abs => "abs",
            });
            out.push('(');
            write_source(a, out);
            out.push(')');
        }
    }
}
