//! Printers to plain text and LaTeX. Terms are ordered for reading (numbers last, then by
//! length and text), not by id, so that the same expression always reads the same way.
//! Printing is bottom-up over the DAG in id order with memoised strings (no recursion); nodes
//! named in `names` (SSA temporaries) print as their names.

use super::arena::{Arena, ExprId, Node, SymbolId};
use super::number::Number;
use std::collections::HashMap;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Plain,
    Latex,
    /// A Rust expression over `f64` with math through `libm` (used by `emit::rust`).
    Rust,
}

/// Precedence of a printed fragment: how tightly it binds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Prec {
    Sum,
    Product,
    Atom,
}

/// How symbols and (optionally) whole nodes are named in the output.
pub struct Naming<'a> {
    /// A symbol's printed name; `None` uses the symbol's own name (LaTeX: with subscripts).
    pub symbol: &'a dyn Fn(SymbolId) -> Option<String>,
    /// A node printed as a name instead of its structure (SSA temps, `C_{13}` for cos(Q1+Q3)).
    pub node: &'a dyn Fn(ExprId) -> Option<String>,
}

impl Naming<'_> {
    pub fn plain() -> Naming<'static> {
        Naming {
            symbol: &|_| None,
            node: &|_| None,
        }
    }
}

/// `m3` → `m_{3}`, `lc3` → `l_{c3}`, `thigh_length` → `\mathrm{thigh\_length}`, `rho1` → `\rho_{1}`.
pub fn latex_symbol(name: &str) -> String {
    const GREEK: [&str; 12] = [
        "alpha", "beta", "gamma", "delta", "theta", "phi", "rho", "sigma", "tau", "omega",
        "lambda", "psi",
    ];
    let (base, sub) = match name.find(|c: char| c.is_ascii_digit()) {
        Some(i) if !name[i..].contains('_') => (&name[..i], &name[i..]),
        _ => (name, ""),
    };
    let (head, rest) = if base.len() > 1 && !GREEK.contains(&base) && !base.contains('_') {
        // `lc3` → L with subscript c3, like the paper's L_{c3}.
        (&base[..1], &base[1..])
    } else {
        (base, "")
    };
    let head = if GREEK.contains(&head) {
        format!("\\{head}")
    } else if head.contains('_') || head.len() > 1 {
        format!("\\mathrm{{{}}}", head.replace('_', "\\_"))
    } else {
        head.to_string()
    };
    let sub = format!("{rest}{sub}");
    if sub.is_empty() {
        head
    } else {
        format!("{head}_{{{sub}}}")
    }
}

fn number_text(n: Number, style: Style) -> String {
    match (n, style) {
        // Always a float literal (`1.0`, not `1`), the shortest that round-trips.
        (n, Style::Rust) => format!("{:?}", n.to_f64()),
        (Number::Rational(r), Style::Latex) if !r.is_integer() => {
            let sign = if r.numer() < 0 { "-" } else { "" };
            format!("{sign}\\frac{{{}}}{{{}}}", r.numer().abs(), r.denom())
        }
        _ => n.to_string(),
    }
}

impl Arena {
    /// Prints `e` in the given style.
    pub fn print(&self, e: ExprId, style: Style, naming: &Naming) -> String {
        let mut done: HashMap<ExprId, (String, Prec)> = HashMap::new();
        for n in self.reachable(&[e]) {
            let p = if n != e
                && let Some(name) = (naming.node)(n)
            {
                (name, Prec::Atom)
            } else {
                self.print_node(n, style, naming, &done)
            };
            done.insert(n, p);
        }
        done.remove(&e).map(|p| p.0).unwrap_or_default()
    }

    /// A Rust expression as a token stream (`proc_macro2`), for emitters that splice
    /// expressions into `quote!` output. Errors only if a symbol name is not a Rust token.
    pub fn rust_tokens(
        &self,
        e: ExprId,
        naming: &Naming,
    ) -> Result<proc_macro2::TokenStream, proc_macro2::LexError> {
        self.print(e, Style::Rust, naming).parse()
    }

    /// Plain text with the symbols' own names.
    pub fn to_plain(&self, e: ExprId) -> String {
        self.print(e, Style::Plain, &Naming::plain())
    }

    fn print_node(
        &self,
        n: ExprId,
        style: Style,
        naming: &Naming,
        done: &HashMap<ExprId, (String, Prec)>,
    ) -> (String, Prec) {
        let wrap = |c: &ExprId, min: Prec| -> String {
            let (s, p) = &done[c];
            if *p < min {
                match style {
                    Style::Plain | Style::Rust => format!("({s})"),
                    Style::Latex => format!("\\left({s}\\right)"),
                }
            } else {
                s.clone()
            }
        };
        let func = |name: &str, arg: String| -> String {
            match style {
                Style::Plain => format!("{name}({arg})"),
                Style::Rust => format!("libm::{name}({arg})"),
                Style::Latex => format!("\\{name}\\left({arg}\\right)"),
            }
        };
        match self.node(n) {
            Node::Num(v) => {
                let prec = if v.is_negative() || matches!(v, Number::Rational(r) if !r.is_integer())
                {
                    Prec::Sum
                } else {
                    Prec::Atom
                };
                (number_text(*v, style), prec)
            }
            Node::Sym(s) => {
                let name = (naming.symbol)(*s).unwrap_or_else(|| match style {
                    Style::Plain | Style::Rust => self.symbol(*s).name.clone(),
                    Style::Latex => latex_symbol(&self.symbol(*s).name),
                });
                (name, Prec::Atom)
            }
            Node::Add(ts) => {
                // Numbers last, then shorter terms first, then alphabetical.
                let mut parts: Vec<(bool, String, bool)> = ts
                    .iter()
                    .map(|t| {
                        // A term bound to a name (an SSA temp) prints as that name.
                        let named = (naming.node)(*t).is_some();
                        let neg = !named
                            && self.reads_negative(*t)
                            && !matches!(self.node(*t), Node::Add(_));
                        let text = if neg {
                            let (c, rest) = self.split_coefficient_ref(*t);
                            self.term_text(c.neg(), rest, style, naming, done)
                        } else {
                            wrap(t, Prec::Product)
                        };
                        (self.as_number(*t).is_some(), text, neg)
                    })
                    .collect();
                parts.sort_by(|a, b| (a.0, a.1.len(), &a.1).cmp(&(b.0, b.1.len(), &b.1)));
                let mut out = String::new();
                for (i, (_, text, neg)) in parts.iter().enumerate() {
                    match (i, neg) {
                        (0, true) => out.push_str(&format!("-{text}")),
                        (0, false) => out.push_str(text),
                        (_, true) => out.push_str(&format!(" - {text}")),
                        (_, false) => out.push_str(&format!(" + {text}")),
                    }
                }
                (out, Prec::Sum)
            }
            Node::Mul(_) => {
                let (c, rest) = self.split_coefficient_ref(n);
                let text = self.term_text(c, rest, style, naming, done);
                let prec = if c.is_negative() {
                    Prec::Sum
                } else {
                    Prec::Product
                };
                (text, prec)
            }
            Node::Pow(b, k) => {
                let base = wrap(b, Prec::Atom);
                match style {
                    Style::Plain => (format!("{base}^{k}"), Prec::Atom),
                    Style::Rust => (rust_power(&base, *k), Prec::Product),
                    Style::Latex if *k < 0 => (
                        format!(
                            "\\frac{{1}}{{{}}}",
                            if *k == -1 {
                                base
                            } else {
                                format!("{base}^{{{}}}", -k)
                            }
                        ),
                        Prec::Atom,
                    ),
                    Style::Latex => (format!("{base}^{{{k}}}"), Prec::Atom),
                }
            }
            Node::Sin(a) => (func("sin", done[a].0.clone()), Prec::Atom),
            Node::Cos(a) => (func("cos", done[a].0.clone()), Prec::Atom),
            Node::Sqrt(a) => match style {
                Style::Plain => (format!("sqrt({})", done[a].0), Prec::Atom),
                Style::Rust => (format!("libm::sqrt({})", done[a].0), Prec::Atom),
                Style::Latex => (format!("\\sqrt{{{}}}", done[a].0), Prec::Atom),
            },
            Node::Abs(a) => match style {
                Style::Plain => (format!("abs({})", done[a].0), Prec::Atom),
                Style::Rust => (format!("libm::fabs({})", done[a].0), Prec::Atom),
                Style::Latex => (format!("\\left|{}\\right|", done[a].0), Prec::Atom),
            },
            Node::Atan2([y, x]) => match style {
                Style::Plain => (format!("atan2({}, {})", done[y].0, done[x].0), Prec::Atom),
                Style::Rust => (
                    format!("libm::atan2({}, {})", done[y].0, done[x].0),
                    Prec::Atom,
                ),
                Style::Latex => (
                    format!(
                        "\\operatorname{{atan2}}\\left({}, {}\\right)",
                        done[y].0, done[x].0
                    ),
                    Prec::Atom,
                ),
            },
        }
    }

    /// Coefficient and rest of a term without interning anything (the printer borrows `self`).
    fn split_coefficient_ref(&self, e: ExprId) -> (Number, Vec<ExprId>) {
        match self.node(e) {
            Node::Num(n) => (*n, vec![]),
            Node::Mul(fs) => match self.as_number(fs[0]) {
                Some(c) => (c, fs[1..].to_vec()),
                None => (Number::ONE, fs.to_vec()),
            },
            _ => (Number::ONE, vec![e]),
        }
    }

    /// `c · f1 · f2 …` with negative powers as a denominator.
    fn term_text(
        &self,
        c: Number,
        factors: Vec<ExprId>,
        style: Style,
        naming: &Naming,
        done: &HashMap<ExprId, (String, Prec)>,
    ) -> String {
        let text = |e: &ExprId| -> String {
            let (s, p) = &done[e];
            if *p < Prec::Product {
                match style {
                    Style::Plain | Style::Rust => format!("({s})"),
                    Style::Latex => format!("\\left({s}\\right)"),
                }
            } else {
                s.clone()
            }
        };
        let (mut num, mut den): (Vec<String>, Vec<String>) = (vec![], vec![]);
        for f in &factors {
            match self.node(*f) {
                Node::Pow(b, k) if *k < 0 && (naming.node)(*f).is_none() => {
                    let base = {
                        let (s, p) = &done[b];
                        // A power's base is never a product (powers distribute over
                        // products), so anything below an atom is a sum: parenthesise it.
                        if *p < Prec::Atom {
                            format!("({s})")
                        } else {
                            s.clone()
                        }
                    };
                    den.push(if *k == -1 {
                        base
                    } else {
                        match style {
                            Style::Plain => format!("{base}^{}", -k),
                            Style::Rust => rust_power(&base, -k),
                            Style::Latex => format!("{base}^{{{}}}", -k),
                        }
                    });
                }
                _ => num.push(text(f)),
            }
        }
        num.sort_by(|a, b| (a.len(), a).cmp(&(b.len(), b)));
        let (sign, mag) = if c.is_negative() {
            ("-", c.neg())
        } else {
            ("", c)
        };
        let sep = match style {
            Style::Plain => "*",
            Style::Rust => " * ",
            Style::Latex => " ",
        };
        let mut head: Vec<String> = Vec::new();
        if !mag.is_one() || num.is_empty() {
            head.push(number_text(mag, style));
        }
        head.extend(num);
        let numer = head.join(sep);
        if den.is_empty() {
            format!("{sign}{numer}")
        } else {
            match style {
                Style::Plain | Style::Rust => {
                    let (times, over) = if style == Style::Rust {
                        (" * ", " / ")
                    } else {
                        ("*", "/")
                    };
                    let d = if den.len() == 1 && !den[0].contains(' ') {
                        den[0].clone()
                    } else {
                        format!("({})", den.join(times))
                    };
                    format!("{sign}{numer}{over}{d}")
                }
                Style::Latex => format!("{sign}\\frac{{{numer}}}{{{}}}", den.join(" ")),
            }
        }
    }
}

/// `x * x * x` for a positive power, `1.0 / (x * x)` for a negative one.
fn rust_power(base: &str, k: i32) -> String {
    let m = k.unsigned_abs() as usize;
    let product = vec![base; m].join(" * ");
    if k < 0 {
        if m == 1 {
            format!("1.0 / {product}")
        } else {
            format!("1.0 / ({product})")
        }
    } else {
        product
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sym::SymbolKind;

    #[test]
    fn prints_plain_and_latex() {
        let mut a = Arena::new();
        let m3 = a.var("m3", SymbolKind::Parameter);
        let lc3 = a.var("lc3", SymbolKind::Parameter);
        let q3 = a.var("Q3", SymbolKind::Coordinate(2));
        let c = a.cos(q3);
        let two = a.int(2);
        let t = a.mul(&[two, m3, lc3, c]);
        let j = a.var("J3", SymbolKind::Parameter);
        let e = a.sub(j, t);
        assert_eq!(a.to_plain(e), "J3 - 2*m3*lc3*cos(Q3)");
        let l = a.print(e, Style::Latex, &Naming::plain());
        assert_eq!(l, "J_{3} - 2 m_{3} l_{c3} \\cos\\left(Q_{3}\\right)");
        let tokens = a.rust_tokens(e, &Naming::plain()).unwrap();
        assert_eq!(tokens.to_string(), "J3 - 2.0 * m3 * lc3 * libm :: cos (Q3)");
    }
}
