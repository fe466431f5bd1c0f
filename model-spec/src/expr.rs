//! Parameter expressions: the small arithmetic language a spec uses wherever a number may
//! depend on parameters (`"x + thigh_length + shank_length"`, `"-g"`, `"L1 / 2"`).
//!
//! This crate knows nothing of symbols: an [`Expr`] is a plain syntax tree that can be evaluated
//! numerically here (for validation, `eval`, and the independent numeric Lagrangian in `tests/`)
//! and is translated into the symbolic engine by `model-gen`.

use std::collections::BTreeMap;

mod parser;

pub use parser::{
    ExprError, MAX_DEPTH, NameRef, ParsedExpr, RESERVED_NAMES, parse, parse_with_names,
};

/// Functions a parameter expression may call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Func {
    Sin,
    Cos,
    Sqrt,
    Abs,
}

/// A parsed parameter expression.
#[derive(Debug, Clone, PartialEq)]
pub enum Expr {
    /// A numeric literal.
    Num(f64),
    /// The constant π (`pi`).
    Pi,
    /// A reference to a parameter by name.
    Param(String),
    Neg(Box<Expr>),
    Add(Box<Expr>, Box<Expr>),
    Sub(Box<Expr>, Box<Expr>),
    Mul(Box<Expr>, Box<Expr>),
    Div(Box<Expr>, Box<Expr>),
    /// `a ^ n` with an integer exponent.
    Pow(Box<Expr>, i32),
    Call(Func, Box<Expr>),
}

impl Expr {
    /// Parses a parameter expression (see [`parse`]).
    pub fn parse(text: &str) -> Result<Expr, ExprError> {
        parse(text)
    }

    /// The expression in the spec's own syntax, with the fewest parentheses, such that
    /// [`Expr::parse`] gives back this very tree (unlike `Display`, which parenthesises fully).
    pub fn to_source(&self) -> String {
        let mut out = String::new();
        parser::write_source(self, &mut out);
        out
    }

    /// Depth of the tree (a leaf is 1). The parser accepts at most [`MAX_DEPTH`].
    pub fn depth(&self) -> usize {
        match self {
            Expr::Num(_) | Expr::Pi | Expr::Param(_) => 1,
            Expr::Neg(a) | Expr::Pow(a, _) | Expr::Call(_, a) => 1 + a.depth(),
            Expr::Add(a, b) | Expr::Sub(a, b) | Expr::Mul(a, b) | Expr::Div(a, b) => {
                1 + a.depth().max(b.depth())
            }
        }
    }

    /// A literal.
    pub fn num(v: f64) -> Expr {
        Expr::Num(v)
    }

    /// Evaluates the expression with the given parameter values. A reference to a parameter
    /// missing from `values` evaluates to NaN: validation guarantees every reference resolves.
    pub fn eval(&self, values: &BTreeMap<String, f64>) -> f64 {
        // Parameter expressions are short (a spec author writes them by hand) and the parser
        // bounds their nesting depth, so plain recursion is safe here.
        match self {
            Expr::Num(v) => *v,
            Expr::Pi => std::f64::consts::PI,
            Expr::Param(name) => values.get(name).copied().unwrap_or(f64::NAN),
            Expr::Neg(a) => -a.eval(values),
            Expr::Add(a, b) => a.eval(values) + b.eval(values),
            Expr::Sub(a, b) => a.eval(values) - b.eval(values),
            Expr::Mul(a, b) => a.eval(values) * b.eval(values),
            Expr::Div(a, b) => a.eval(values) / b.eval(values),
            Expr::Pow(a, n) => a.eval(values).powi(*n),
            Expr::Call(f, a) => {
                let x = a.eval(values);
                match f {
                    Func::Sin => x.sin(),
                    Func::Cos => x.cos(),
                    Func::Sqrt => x.sqrt(),
                    Func::Abs => x.abs(),
                }
            }
        }
    }

    /// The literal value, when the expression is a plain number.
    pub fn as_num(&self) -> Option<f64> {
        match self {
            Expr::Num(v) => Some(*v),
            Expr::Neg(a) => a.as_num().map(|v| -v),
            _ => None,
        }
    }

    /// True when the expression is the literal zero.
    pub fn is_zero(&self) -> bool {
        self.as_num() == Some(0.0)
    }

    /// Names of the parameters this expression refers to, in order of first appearance.
    pub fn references(&self) -> Vec<String> {
        let mut out = Vec::new();
        let mut stack = vec![self];
        while let Some(e) = stack.pop() {
            match e {
                Expr::Num(_) | Expr::Pi => {}
                Expr::Param(n) => {
                    if !out.contains(n) {
                        out.push(n.clone());
                    }
                }
                Expr::Neg(a) | Expr::Pow(a, _) | Expr::Call(_, a) => stack.push(a),
                Expr::Add(a, b) | Expr::Sub(a, b) | Expr::Mul(a, b) | Expr::Div(a, b) => {
                    stack.push(b);
                    stack.push(a);
                }
            }
        }
        out
    }
}

impl std::fmt::Display for Expr {
    /// Prints the expression back in the spec's own syntax, fully parenthesised where needed.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Expr::Num(v) => write!(f, "{v}"),
            Expr::Pi => write!(f, "pi"),
            Expr::Param(n) => write!(f, "{n}"),
            Expr::Neg(a) => write!(f, "-({a})"),
            Expr::Add(a, b) => write!(f, "({a} + {b})"),
            Expr::Sub(a, b) => write!(f, "({a} - {b})"),
            Expr::Mul(a, b) => write!(f, "({a} * {b})"),
            Expr::Div(a, b) => write!(f, "({a} / {b})"),
            Expr::Pow(a, n) => write!(f, "({a})^{n}"),
            Expr::Call(func, a) => {
                let name = match func {
                    Func::Sin => "sin",
                    Func::Cos => "cos",
                    Func::Sqrt => "sqrt",
                    Func::Abs => "abs",
                };
                write!(f, "{name}({a})")
            }
        }
    }
}
