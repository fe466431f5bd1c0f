//! Expressions of the engine as Rust tokens: identifiers come from the module's [`Namespace`]
//! (never from text), numbers are float literal tokens, functions are `::libm` paths, and
//! operator precedence is resolved here with explicit parentheses. Nothing is parsed back from
//! text, so no name or number can change the structure of the code it appears in.
//!
//! [`Namespace`]: super::namespace::Namespace

use crate::sym::{Arena, ExprId, Node, Number, SymbolId};
use proc_macro2::{Literal, TokenStream};
use quote::quote;
use std::collections::HashMap;

/// How an expression binds, loosest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Prec {
    Sum,
    Product,
    Atom,
}

/// A constant that is not finite cannot be written (the model folded to an overflow).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("a constant of the generated code is not finite ({value})")]
pub struct NonFiniteConstant {
    pub value: f64,
}

/// A finite float as an unsuffixed literal token (`0.5`, `2.0`); the sign is separate.
pub fn float(v: f64) -> Result<TokenStream, NonFiniteConstant> {
    if !v.is_finite() {
        return Err(NonFiniteConstant { value: v });
    }
    let lit = Literal::f64_unsuffixed(v.abs());
    Ok(if v.is_sign_negative() && v != 0.0 {
        quote!(-#lit)
    } else {
        quote!(#lit)
    })
}

/// Names of what an expression refers to: symbols (coordinates, parameters, trig values) and
/// SSA temporaries.
pub struct Names<'a> {
    pub symbol: &'a dyn Fn(SymbolId) -> Option<TokenStream>,
    pub temp: &'a HashMap<ExprId, TokenStream>,
    /// Single precision: `libm`'s `f32` functions (`sinf`, …).
    pub single: bool,
    /// When a symbol's value is ready, in the cycles of [`ready_time`]'s model (0 for inputs).
    pub symbol_ready: &'a dyn Fn(SymbolId) -> u32,
}

/// Latencies, in cycles, of a simple model of a pipelined FPU (about a current x86 or
/// Cortex-M7): what [`ready_time`] adds per operation.
const ADD: u32 = 3;
const MUL: u32 = 3;
const DIV: u32 = 13;
const SQRT: u32 = 20;
const CALL: u32 = 40;

/// When `e` is ready if every operation starts as soon as its operands are: the length of its
/// longest dependent chain, evaluated the way [`expr`] writes it (sums as the trees of
/// [`sum_order`], products with their latest factor last). Ids below `e` are created before
/// it, so ascending id order is an evaluation order.
pub fn ready_time(
    arena: &Arena,
    e: ExprId,
    symbol_ready: &dyn Fn(SymbolId) -> u32,
    memo: &mut HashMap<ExprId, u32>,
) -> u32 {
    if let Some(r) = memo.get(&e) {
        return *r;
    }
    for n in arena.reachable(&[e]) {
        if memo.contains_key(&n) {
            continue;
        }
        let r = node_ready(arena, n, symbol_ready, memo);
        memo.insert(n, r);
    }
    memo[&e]
}

fn node_ready(
    arena: &Arena,
    n: ExprId,
    symbol_ready: &dyn Fn(SymbolId) -> u32,
    memo: &HashMap<ExprId, u32>,
) -> u32 {
    let of = |c: &ExprId| memo[c];
    match arena.node(n) {
        Node::Num(_) => 0,
        Node::Sym(s) => symbol_ready(*s),
        Node::Add(ts) => {
            let ready: Vec<u32> = ts.iter().map(of).collect();
            sum_order(&ready).1
        }
        Node::Mul(fs) => {
            let (mut num, mut den): (Vec<u32>, Vec<u32>) = (Vec::new(), Vec::new());
            for f in fs.iter() {
                match arena.node(*f) {
                    Node::Pow(b, k) if *k < 0 => den.push(of(b) + MUL * (k.unsigned_abs() - 1)),
                    _ => num.push(of(f)),
                }
            }
            let numer = product_ready(&mut num);
            match den.is_empty() {
                true => numer,
                false => numer.max(product_ready(&mut den)) + DIV,
            }
        }
        Node::Pow(b, k) if *k < 0 => of(b) + MUL * (k.unsigned_abs() - 1) + DIV,
        Node::Pow(b, k) => of(b) + MUL * (k.unsigned_abs().max(1) - 1),
        Node::Sin(a) | Node::Cos(a) => of(a) + CALL,
        Node::Atan2([y, x]) => of(y).max(of(x)) + CALL,
        Node::Sqrt(a) => of(a) + SQRT,
        Node::Abs(a) => of(a) + 1,
    }
}

/// A chain of multiplications with its factors in ready order.
fn product_ready(factors: &mut [u32]) -> u32 {
    factors.sort_unstable();
    let mut it = factors.iter();
    let first = it.next().copied().unwrap_or(0);
    it.fold(first, |acc, r| acc.max(*r) + MUL)
}

/// The order in which a sum adds its terms, given when each is ready: repeatedly the two
/// earliest (ties by position; a pair takes the next position). Returns the pairs, as indices
/// into the terms followed by the pairs formed so far, and when the sum is ready. The latest
/// term then meets the rest in one addition, and n terms ready together form a balanced tree
/// (about log₂ n deep instead of the n − 1 of a chain).
fn sum_order(ready: &[u32]) -> (Vec<(usize, usize)>, u32) {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let mut open: BinaryHeap<Reverse<(u32, usize)>> =
        ready.iter().copied().zip(0..).map(Reverse).collect();
    let mut pairs = Vec::with_capacity(ready.len().saturating_sub(1));
    let mut next = ready.len();
    loop {
        match (open.pop(), open.pop()) {
            (Some(Reverse((ra, a))), Some(Reverse((rb, b)))) => {
                pairs.push((a, b));
                open.push(Reverse((ra.max(rb) + ADD, next)));
                next += 1;
            }
            (Some(Reverse((r, _))), None) => return (pairs, r),
            _ => return (pairs, 0),
        }
    }
}

/// The tokens of `e`; a bound temporary (other than `e` itself) prints as its name.
pub fn expr(arena: &Arena, e: ExprId, names: &Names) -> Result<TokenStream, ExprTokensError> {
    let mut done: HashMap<ExprId, (TokenStream, Prec)> = HashMap::new();
    let mut ready: HashMap<ExprId, u32> = HashMap::new();
    ready_time(arena, e, names.symbol_ready, &mut ready);
    for n in arena.reachable(&[e]) {
        let printed = match names.temp.get(&n) {
            Some(t) if n != e => (t.clone(), Prec::Atom),
            _ => node(arena, n, names, &done, &ready)?,
        };
        done.insert(n, printed);
    }
    Ok(done.remove(&e).map(|p| p.0).unwrap_or_default())
}

/// Why an expression could not be written.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExprTokensError {
    #[error(transparent)]
    NonFinite(#[from] NonFiniteConstant),
    #[error("the symbol `{0}` has no name in the generated code")]
    Unnamed(String),
}

fn wrap(done: &HashMap<ExprId, (TokenStream, Prec)>, c: ExprId, min: Prec) -> TokenStream {
    let (t, p) = &done[&c];
    if *p < min { quote!((#t)) } else { t.clone() }
}

/// Coefficient and other factors of a term.
fn split(arena: &Arena, e: ExprId) -> (Number, Vec<ExprId>) {
    match arena.node(e) {
        Node::Num(n) => (*n, vec![]),
        Node::Mul(fs) => match arena.as_number(fs[0]) {
            Some(c) => (c, fs[1..].to_vec()),
            None => (Number::ONE, fs.to_vec()),
        },
        _ => (Number::ONE, vec![e]),
    }
}

fn node(
    arena: &Arena,
    n: ExprId,
    names: &Names,
    done: &HashMap<ExprId, (TokenStream, Prec)>,
    ready: &HashMap<ExprId, u32>,
) -> Result<(TokenStream, Prec), ExprTokensError> {
    let call = |f: &str, args: &[ExprId]| -> (TokenStream, Prec) {
        let f = if names.single {
            proc_macro2::Ident::new(&format!("{f}f"), proc_macro2::Span::call_site())
        } else {
            proc_macro2::Ident::new(f, proc_macro2::Span::call_site())
        };
        let args: Vec<&TokenStream> = args.iter().map(|a| &done[a].0).collect();
        (quote!(::libm::#f(#(#args),*)), Prec::Atom)
    };
    Ok(match arena.node(n) {
        Node::Num(v) => {
            let prec = if v.is_negative() {
                Prec::Sum
            } else {
                Prec::Atom
            };
            (float(v.to_f64())?, prec)
        }
        Node::Sym(s) => match (names.symbol)(*s) {
            Some(t) => (t, Prec::Atom),
            None => return Err(ExprTokensError::Unnamed(arena.symbol(*s).name.clone())),
        },
        Node::Add(ts) => {
            // Numbers last, then shorter terms first, then by text: a stable reading order,
            // which also breaks ties in the order of addition.
            let mut parts: Vec<(bool, String, TokenStream, bool, u32)> =
                Vec::with_capacity(ts.len());
            for t in ts.iter() {
                let named = names.temp.contains_key(t);
                let negative =
                    !named && arena.reads_negative(*t) && !matches!(arena.node(*t), Node::Add(_));
                let tokens = if negative {
                    let (c, rest) = split(arena, *t);
                    term(arena, c.neg(), &rest, names, done, ready)?
                } else {
                    wrap(done, *t, Prec::Product)
                };
                let key = tokens.to_string();
                let r = ready[t];
                parts.push((arena.as_number(*t).is_some(), key, tokens, negative, r));
            }
            parts.sort_by(|a, b| (a.0, a.1.len(), &a.1).cmp(&(b.0, b.1.len(), &b.1)));
            let times: Vec<u32> = parts.iter().map(|p| p.4).collect();
            let (pairs, _) = sum_order(&times);
            let terms: Vec<(TokenStream, bool)> = parts
                .into_iter()
                .map(|(_, _, t, negative, _)| (t, negative))
                .collect();
            (sum_tokens(terms, &pairs), Prec::Sum)
        }
        Node::Mul(_) => {
            let (c, rest) = split(arena, n);
            let prec = if c.is_negative() {
                Prec::Sum
            } else {
                Prec::Product
            };
            (term(arena, c, &rest, names, done, ready)?, prec)
        }
        Node::Pow(b, k) => {
            let base = wrap(done, *b, Prec::Atom);
            (power(&base, *k), Prec::Product)
        }
        Node::Sin(a) => call("sin", &[*a]),
        Node::Cos(a) => call("cos", &[*a]),
        Node::Sqrt(a) => call("sqrt", &[*a]),
        Node::Abs(a) => call("fabs", &[*a]),
        // atan2(+0, x), the angle of a point on a link's own x axis: 0 for x > 0 without the
        // call, bit for bit what the call returns (and the call for any other x, NaN included).
        Node::Atan2([y, x])
            if arena
                .as_number(*y)
                .is_some_and(|v| v.is_zero() && v.to_f64().is_sign_positive()) =>
        {
            let (atan2, _) = call("atan2", &[*y, *x]);
            let x = &done[x].0;
            (quote!(if #x > 0.0 { 0.0 } else { #atan2 }), Prec::Sum)
        }
        Node::Atan2([y, x]) => call("atan2", &[*y, *x]),
    })
}

/// A sum's tokens, added in the order of [`sum_order`]'s pairs: `a + b` or `a - b`, the right
/// operand in parentheses when it is a sum itself. Two subtracted items become `-a - b` when
/// one of them is a single term (its minus folds into its coefficient), else they stay
/// subtracted as a whole (`-(a + b)` folds into the next addition as `c - (a + b)`), so a
/// unary minus is left only where no coefficient can take it.
fn sum_tokens(terms: Vec<(TokenStream, bool)>, pairs: &[(usize, usize)]) -> TokenStream {
    // Each item: its tokens, whether it is subtracted, whether it is a sum itself.
    let mut items: Vec<Option<(TokenStream, bool, bool)>> = terms
        .into_iter()
        .map(|(t, n)| Some((t, n, false)))
        .collect();
    let operand = |t: TokenStream, compound: bool| if compound { quote!((#t)) } else { t };
    for (a, b) in pairs {
        let (Some((ta, na, ca)), Some((tb, nb, cb))) = (items[*a].take(), items[*b].take()) else {
            break; // not reached: sum_order forms and uses every index once
        };
        items.push(Some(match (na, nb) {
            (false, false) => {
                let tb = operand(tb, cb);
                (quote!(#ta + #tb), false, true)
            }
            (false, true) => {
                let tb = operand(tb, cb);
                (quote!(#ta - #tb), false, true)
            }
            (true, false) => {
                let ta = operand(ta, ca);
                (quote!(#tb - #ta), false, true)
            }
            // Both subtracted: `-a - b` when one of them is a single term (its minus then
            // folds into its coefficient), else `-(a + b)`, one negation later.
            (true, true) if !ca => {
                let tb = operand(tb, cb);
                (quote!(-#ta - #tb), false, true)
            }
            (true, true) if !cb => (quote!(-#tb - (#ta)), false, true),
            (true, true) => (quote!(#ta + (#tb)), true, true),
        }));
    }
    match items.into_iter().flatten().next() {
        Some((t, true, compound)) => {
            let t = operand(t, compound);
            quote!(-#t)
        }
        Some((t, false, _)) => t,
        None => quote!(0.0),
    }
}

/// `x * x * x` for a positive power, `1.0 / (x * x)` for a negative one.
fn power(base: &TokenStream, k: i32) -> TokenStream {
    let m = k.unsigned_abs().max(1);
    let mut product = base.clone();
    for _ in 1..m {
        product = quote!(#product * #base);
    }
    match (k < 0, m) {
        (false, _) => product,
        (true, 1) => quote!(1.0 / #product),
        (true, _) => quote!(1.0 / (#product)),
    }
}

/// `c · f1 · f2 … / (d1 · d2 …)` with negative powers as the denominator.
fn term(
    arena: &Arena,
    c: Number,
    factors: &[ExprId],
    names: &Names,
    done: &HashMap<ExprId, (TokenStream, Prec)>,
    ready: &HashMap<ExprId, u32>,
) -> Result<TokenStream, ExprTokensError> {
    let mut num: Vec<(u32, String, TokenStream)> = Vec::new();
    let mut den: Vec<TokenStream> = Vec::new();
    for f in factors {
        match arena.node(*f) {
            Node::Pow(b, k) if *k < 0 && !names.temp.contains_key(f) => {
                let base = wrap(done, *b, Prec::Atom);
                let m = -k;
                if m == 1 {
                    den.push(base);
                } else {
                    den.push(power(&base, m));
                }
            }
            _ => {
                let t = wrap(done, *f, Prec::Product);
                num.push((ready[f], t.to_string(), t));
            }
        }
    }
    // The factor ready last is multiplied in last (one multiplication after it is ready);
    // ties in reading order.
    num.sort_by(|a, b| (a.0, a.1.len(), &a.1).cmp(&(b.0, b.1.len(), &b.1)));
    let negative = c.is_negative();
    let mag = if negative { c.neg() } else { c };
    let mut head: Vec<TokenStream> = Vec::new();
    if !mag.is_one() || num.is_empty() {
        head.push(float(mag.to_f64())?);
    }
    head.extend(num.into_iter().map(|(_, _, t)| t));
    let mut it = head.into_iter();
    let first = it.next().unwrap_or_default();
    let numer = it.fold(first, |acc, f| quote!(#acc * #f));
    let body = match den.len() {
        0 => numer,
        1 if den[0].clone().into_iter().count() == 1 => {
            let d = &den[0];
            quote!(#numer / #d)
        }
        _ => {
            let mut it = den.into_iter();
            let first = it.next().unwrap_or_default();
            let d = it.fold(first, |acc, f| quote!(#acc * #f));
            quote!(#numer / (#d))
        }
    };
    Ok(if negative { quote!(-#body) } else { body })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sym::SymbolKind;

    #[test]
    fn prints_with_precedence_and_named_symbols() {
        let mut a = Arena::new();
        let x = a.var("x", SymbolKind::Parameter);
        let y = a.var("y", SymbolKind::Parameter);
        let sx = a.as_symbol(x).unwrap();
        let s = a.add2(x, y);
        let three = a.int(3);
        let neg = a.neg(three);
        let prod = a.mul(&[neg, s, y]);
        let inv = a.pow(x, -2);
        let e = a.add2(prod, inv);
        let temps = HashMap::new();
        let sym = |id: SymbolId| -> Option<TokenStream> {
            Some(if id == sx {
                quote!(p.x)
            } else {
                quote!(y_local)
            })
        };
        let names = Names {
            symbol: &sym,
            temp: &temps,
            single: false,
            symbol_ready: &|_| 0,
        };
        let t = expr(&a, e, &names).unwrap();
        let parsed: syn::Expr = syn::parse2(t.clone()).unwrap();
        let text = quote!(#parsed).to_string();
        assert!(text.contains("p . x + y_local"), "{text}");
        assert!(text.contains("3.0"), "{text}");
        assert!(float(f64::INFINITY).is_err());
    }
}
