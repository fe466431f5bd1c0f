//! Readable forms of the model's expressions, for printing only (the emitted code is untouched):
//!
//! - positivity: |k| → k, √(k² …) → k …, atan2(k sin θ, k cos θ) → θ and atan2(0, k) → 0 when k
//!   is a product of parameters the spec declares positive (validation guarantees them > 0);
//!   the angles are wrapped by the solve anyway, so θ modulo 2π is exact;
//! - collection: the terms of a sum are grouped by their state-dependent part (trig factors,
//!   velocities, coordinates) with the parameter polynomial as coefficient, and terms that share
//!   a trig factor and a coefficient are merged: −L₁L_c3 m₃ S₃ (Q̇₁ + Q̇₃) instead of two terms.
//!
//! The result is a new expression of the same arena; the tests evaluate that very expression
//! against the generated code, so a wrong rewrite cannot go unnoticed.

use crate::sym::{Arena, ExprId, Node, Number, SymbolId, SymbolKind};
use std::collections::{BTreeMap, HashMap, HashSet};

/// Terms per merged group above which a product with a parenthesised sum is not formed (it
/// could not be broken across lines).
const MAX_MERGED_TERMS: usize = 6;

/// The readable form of `e`.
pub fn readable(arena: &mut Arena, e: ExprId, positive: &HashSet<SymbolId>) -> ExprId {
    let e = drop_positive(arena, e, positive);
    collect(arena, e)
}

/// A term as coefficient × Π base^exponent.
type Monomial = (Number, Vec<(ExprId, i32)>);

fn monomial(arena: &Arena, t: ExprId) -> Monomial {
    let factor = |f: ExprId| -> (ExprId, i32) {
        match arena.node(f) {
            Node::Pow(b, k) => (*b, *k),
            _ => (f, 1),
        }
    };
    match arena.node(t) {
        Node::Num(n) => (*n, vec![]),
        Node::Mul(fs) => {
            let (c, rest) = match arena.as_number(fs[0]) {
                Some(c) => (c, &fs[1..]),
                None => (Number::ONE, &fs[..]),
            };
            (c, rest.iter().map(|f| factor(*f)).collect())
        }
        _ => (Number::ONE, vec![factor(t)]),
    }
}

fn build(arena: &mut Arena, m: &Monomial) -> ExprId {
    let mut fs = vec![arena.num(m.0)];
    for (b, k) in &m.1 {
        fs.push(arena.pow(*b, *k));
    }
    arena.mul(&fs)
}

/// True when `e` is a positive number times powers of positive symbols.
fn positive_monomial(arena: &Arena, e: ExprId, positive: &HashSet<SymbolId>) -> bool {
    let (c, fs) = monomial(arena, e);
    !c.is_negative()
        && !c.is_zero()
        && fs
            .iter()
            .all(|(b, _)| arena.as_symbol(*b).is_some_and(|s| positive.contains(&s)))
}

/// `k` and `a` when `e` is `k · f(a)` for the given trig node kind (`want_sin`), with `k` free of
/// that factor; the sign of a sine is folded into `negated`.
fn scaled_trig(arena: &mut Arena, e: ExprId, want_sin: bool) -> Option<(ExprId, ExprId)> {
    let (c, fs) = monomial(arena, e);
    let mut arg = None;
    let mut rest: Vec<(ExprId, i32)> = Vec::new();
    for (b, k) in fs {
        match arena.node(b) {
            Node::Sin(a) if want_sin && k == 1 && arg.is_none() => arg = Some(*a),
            Node::Cos(a) if !want_sin && k == 1 && arg.is_none() => arg = Some(*a),
            _ => rest.push((b, k)),
        }
    }
    let scale = build(arena, &(c, rest));
    arg.map(|a| (scale, a))
}

/// The positivity rewrites, bottom-up over the DAG.
fn drop_positive(arena: &mut Arena, e: ExprId, positive: &HashSet<SymbolId>) -> ExprId {
    let mut done: HashMap<ExprId, ExprId> = HashMap::new();
    for n in arena.reachable(&[e]) {
        let kids: Vec<ExprId> = arena.node(n).children().iter().map(|k| done[k]).collect();
        let rebuilt = if kids.is_empty() || kids == arena.node(n).children() {
            n
        } else {
            arena.rebuild(n, &kids)
        };
        let r = match arena.node(rebuilt).clone() {
            Node::Abs(x) if positive_monomial(arena, x, positive) => x,
            Node::Sqrt(x) if positive_monomial(arena, x, positive) => {
                let (c, fs) = monomial(arena, x);
                let even = fs.iter().all(|(_, k)| k % 2 == 0);
                let root_c = {
                    let cn = arena.num(c);
                    arena.sqrt(cn)
                };
                if even && arena.as_number(root_c).is_some() {
                    let mut parts = vec![root_c];
                    for (b, k) in fs {
                        parts.push(arena.pow(b, k / 2));
                    }
                    arena.mul(&parts)
                } else {
                    rebuilt
                }
            }
            Node::Atan2([y, x]) => {
                if arena.is_zero(y) && positive_monomial(arena, x, positive) {
                    arena.zero()
                } else {
                    match (scaled_trig(arena, y, true), scaled_trig(arena, x, false)) {
                        (Some((ky, a)), Some((kx, b)))
                            if a == b && positive_monomial(arena, kx, positive) =>
                        {
                            if ky == kx {
                                a
                            } else if arena.neg(ky) == kx {
                                // sin is odd, cos even: atan2(−k sin a, k cos a) = −a.
                                arena.neg(a)
                            } else {
                                rebuilt
                            }
                        }
                        _ => rebuilt,
                    }
                }
            }
            _ => rebuilt,
        };
        done.insert(n, r);
    }
    done[&e]
}

/// Whether a factor depends on the state (coordinates, velocities, accelerations, or the
/// report's own unknowns such as a dyad's point).
fn is_state(arena: &Arena, e: ExprId) -> bool {
    arena
        .free_symbols(&[e])
        .into_iter()
        .any(|s| !matches!(arena.symbol(s).kind, SymbolKind::Parameter))
}

fn is_trig(arena: &Arena, e: ExprId) -> bool {
    !matches!(arena.node(e), Node::Sym(_) | Node::Num(_))
}

/// The largest common monomial of `ms` (common bases at their smallest positive exponent; the
/// coefficient when every term has the same magnitude, its sign when all are negative).
fn common(ms: &[Monomial]) -> Monomial {
    let mut bases: BTreeMap<ExprId, i32> =
        ms[0].1.iter().filter(|(_, k)| *k > 0).copied().collect();
    for m in &ms[1..] {
        let here: BTreeMap<ExprId, i32> = m.1.iter().copied().collect();
        bases = bases
            .into_iter()
            .filter_map(|(b, k)| here.get(&b).filter(|j| **j > 0).map(|j| (b, k.min(*j))))
            .collect();
    }
    let first = ms[0].0;
    let magnitude = |n: Number| if n.is_negative() { n.neg() } else { n };
    let coefficient = if ms.iter().all(|m| magnitude(m.0) == magnitude(first)) {
        if ms.iter().all(|m| m.0.is_negative()) {
            first
        } else {
            magnitude(first)
        }
    } else if ms.iter().all(|m| m.0.is_negative()) {
        Number::int(-1)
    } else {
        Number::ONE
    };
    (coefficient, bases.into_iter().collect())
}

fn divide(m: &Monomial, d: &Monomial) -> Monomial {
    let mut bases: BTreeMap<ExprId, i32> = m.1.iter().copied().collect();
    for (b, k) in &d.1 {
        *bases.entry(*b).or_insert(0) -= k;
    }
    let c = match d.0.powi(-1) {
        inv if inv.to_f64().is_finite() => m.0.mul(inv),
        _ => m.0,
    };
    (c, bases.into_iter().filter(|(_, k)| *k != 0).collect())
}

/// The terms as (number, common factor × sum of the rest): the number is kept apart so that
/// the caller can multiply it with other factors (a number times a lone sum would distribute).
fn factored(arena: &mut Arena, ms: &[Monomial]) -> (Number, ExprId) {
    if ms.len() == 1 {
        let rest = build(arena, &(Number::ONE, ms[0].1.clone()));
        return (ms[0].0, rest);
    }
    let g = common(ms);
    let rest: Vec<ExprId> = ms
        .iter()
        .map(|m| {
            let q = divide(m, &g);
            build(arena, &q)
        })
        .collect();
    let sum = arena.add(&rest);
    let gcd = build(arena, &(Number::ONE, g.1));
    (g.0, arena.mul(&[gcd, sum]))
}

/// Groups the terms of a sum; anything else is returned as is.
fn collect(arena: &mut Arena, e: ExprId) -> ExprId {
    let terms: Vec<ExprId> = match arena.node(e) {
        Node::Add(ts) => ts.to_vec(),
        _ => return e,
    };
    // Pass 1: by the whole state part; the coefficient is a parameter polynomial.
    let mut by_state: BTreeMap<Vec<(ExprId, i32)>, Vec<Monomial>> = BTreeMap::new();
    for t in terms {
        let (c, fs) = monomial(arena, t);
        let (state, params): (Vec<_>, Vec<_>) =
            fs.into_iter().partition(|(b, _)| is_state(arena, *b));
        by_state.entry(state).or_default().push((c, params));
    }
    // Pass 2: by trig part and coefficient polynomial (numbers apart); the non-trig state
    // parts are summed.
    type Key = (Vec<(ExprId, i32)>, ExprId);
    let mut by_trig: BTreeMap<Key, Vec<Monomial>> = BTreeMap::new();
    let mut keys: Vec<Key> = Vec::new();
    for (state, coefficient_terms) in by_state {
        let (c, p) = if coefficient_terms.len() <= MAX_MERGED_TERMS {
            factored(arena, &coefficient_terms)
        } else {
            // Too long to parenthesise: keep the terms apart.
            let ts: Vec<ExprId> = coefficient_terms.iter().map(|m| build(arena, m)).collect();
            (Number::ONE, arena.add(&ts))
        };
        let (trig, other): (Vec<_>, Vec<_>) =
            state.into_iter().partition(|(b, _)| is_trig(arena, *b));
        let key = (trig, p);
        if !by_trig.contains_key(&key) {
            keys.push(key.clone());
        }
        by_trig.entry(key).or_default().push((c, other));
    }
    let mut out = Vec::new();
    for key in keys {
        let (trig, p) = &key;
        let vel = &by_trig[&key];
        let trig_factor = build(arena, &(Number::ONE, trig.clone()));
        let poly_is_sum = matches!(arena.node(*p), Node::Add(_));
        if vel.len() == 1 || vel.len() > MAX_MERGED_TERMS || poly_is_sum {
            for (c, v) in vel {
                let c = arena.num(*c);
                let v = build(arena, &(Number::ONE, v.clone()));
                out.push(arena.mul(&[c, *p, trig_factor, v]));
            }
        } else {
            let (c, s) = factored(arena, vel);
            let c = arena.num(c);
            out.push(arena.mul(&[c, *p, trig_factor, s]));
        }
    }
    arena.add(&out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(arena: &Arena, e: ExprId, values: &[(&str, f64)]) -> f64 {
        let map: HashMap<String, f64> = values.iter().map(|(k, v)| (k.to_string(), *v)).collect();
        arena.eval_f64(e, &map).unwrap()
    }

    #[test]
    fn collection_keeps_the_value_and_groups_terms() {
        let mut a = Arena::new();
        let l1 = a.var("L1", SymbolKind::Parameter);
        let lc3 = a.var("lc3", SymbolKind::Parameter);
        let m3 = a.var("m3", SymbolKind::Parameter);
        let q3 = a.var("Q3", SymbolKind::Coordinate(2));
        let v1 = a.var("Q1_dot", SymbolKind::Velocity(0));
        let v3 = a.var("Q3_dot", SymbolKind::Velocity(2));
        let s3 = a.sin(q3);
        let m1 = a.int(-1);
        let t1 = a.mul(&[m1, l1, lc3, m3, s3, v1]);
        let t2 = a.mul(&[m1, l1, lc3, m3, s3, v3]);
        let e = a.add(&[t1, t2]);
        let positive = HashSet::new();
        let r = readable(&mut a, e, &positive);
        assert_ne!(r, e);
        let text = a.to_plain(r);
        assert_eq!(text.matches("sin(Q3)").count(), 1, "{text}");
        let vals = [
            ("L1", 0.6),
            ("lc3", 0.3),
            ("m3", 0.07),
            ("Q3", 0.4),
            ("Q1_dot", 1.3),
            ("Q3_dot", -0.7),
        ];
        assert!((env(&a, r, &vals) - env(&a, e, &vals)).abs() < 1e-15);
    }

    #[test]
    fn positive_parameters_drop_abs_sqrt_and_atan2() {
        let mut a = Arena::new();
        let l = a.var("L3", SymbolKind::Parameter);
        let q = a.var("Q1", SymbolKind::Coordinate(0));
        let positive: HashSet<SymbolId> = [a.lookup("L3").unwrap()].into_iter().collect();
        let l2 = a.pow(l, 2);
        let r = a.sqrt(l2);
        assert_eq!(drop_positive(&mut a, r, &positive), l);
        let (s, c) = (a.sin(q), a.cos(q));
        let (ys, xc) = (a.mul2(l, s), a.mul2(l, c));
        let at = a.atan2(ys, xc);
        assert_eq!(drop_positive(&mut a, at, &positive), q);
        let z = a.zero();
        let at0 = a.atan2(z, l);
        let dropped = drop_positive(&mut a, at0, &positive);
        assert!(a.is_zero(dropped));
        // Not positive: untouched.
        let none = HashSet::new();
        assert_eq!(drop_positive(&mut a, at, &none), at);
    }
}
