//! Property tests of the symbolic engine: derivatives agree with num-dual's forward-mode dual
//! numbers at random points for random expressions; expansion (trig linearisation) and CSE keep
//! values; interning gives one id per structure; the trig identities the mechanics relies on
//! fall out.

use model_gen::sym::{Arena, ExprId, Program, SymbolId, SymbolKind};
use num_dual::{Dual64, DualNum};
use proptest::prelude::*;

const ATAN2_OFFSET: f64 = std::f64::consts::SQRT_2 / 10.0;

/// A random expression tree, built as a recipe so proptest can shrink it.
#[derive(Debug, Clone)]
enum Recipe {
    Var(usize),
    Const(i32, i32),
    Add(Box<Recipe>, Box<Recipe>),
    Sub(Box<Recipe>, Box<Recipe>),
    Mul(Box<Recipe>, Box<Recipe>),
    Div(Box<Recipe>, Box<Recipe>),
    Pow(Box<Recipe>, i32),
    Sin(Box<Recipe>),
    Cos(Box<Recipe>),
    Sqrt(Box<Recipe>),
    Atan2(Box<Recipe>, Box<Recipe>),
}

fn recipe() -> impl Strategy<Value = Recipe> {
    let leaf = prop_oneof![
        (0usize..3).prop_map(Recipe::Var),
        (-5i32..6, 1i32..4).prop_map(|(n, d)| Recipe::Const(n, d)),
    ];
    leaf.prop_recursive(5, 48, 2, |inner| {
        prop_oneof![
            (inner.clone(), inner.clone()).prop_map(|(a, b)| Recipe::Add(a.into(), b.into())),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| Recipe::Sub(a.into(), b.into())),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| Recipe::Mul(a.into(), b.into())),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| Recipe::Div(a.into(), b.into())),
            (inner.clone(), -2i32..4).prop_map(|(a, k)| Recipe::Pow(a.into(), k)),
            inner.clone().prop_map(|a| Recipe::Sin(a.into())),
            inner.clone().prop_map(|a| Recipe::Cos(a.into())),
            inner.clone().prop_map(|a| Recipe::Sqrt(a.into())),
            (inner.clone(), inner).prop_map(|(a, b)| Recipe::Atan2(a.into(), b.into())),
        ]
    })
}

fn build(a: &mut Arena, vars: &[ExprId], r: &Recipe) -> ExprId {
    match r {
        Recipe::Var(i) => vars[*i],
        Recipe::Const(n, d) => a.rational(*n as i64, *d as i64),
        Recipe::Add(x, y) => {
            let (x, y) = (build(a, vars, x), build(a, vars, y));
            a.add2(x, y)
        }
        Recipe::Sub(x, y) => {
            let (x, y) = (build(a, vars, x), build(a, vars, y));
            a.sub(x, y)
        }
        Recipe::Mul(x, y) => {
            let (x, y) = (build(a, vars, x), build(a, vars, y));
            a.mul2(x, y)
        }
        Recipe::Div(x, y) => {
            let (x, y) = (build(a, vars, x), build(a, vars, y));
            a.div(x, y)
        }
        Recipe::Pow(x, k) => {
            let x = build(a, vars, x);
            a.pow(x, *k)
        }
        Recipe::Sin(x) => {
            let x = build(a, vars, x);
            a.sin(x)
        }
        Recipe::Cos(x) => {
            let x = build(a, vars, x);
            a.cos(x)
        }
        Recipe::Sqrt(x) => {
            // Keep the radicand positive so values stay real.
            let x = build(a, vars, x);
            let x2 = a.pow(x, 2);
            let one = a.one();
            let r = a.add2(x2, one);
            a.sqrt(r)
        }
        Recipe::Atan2(y, x) => {
            // Offset y by an irrational constant so it is never an exact zero, where the sign
            // of zero (a floating-point artefact, not mathematics) decides between ±π.
            let (y, x) = (build(a, vars, y), build(a, vars, x));
            let off = a.float(ATAN2_OFFSET);
            let y = a.add2(y, off);
            a.atan2(y, x)
        }
    }
}

/// Direct evaluation of the recipe in any dual number type: an oracle independent of the arena.
fn direct<T: DualNum<Primitive = f64> + Copy>(r: &Recipe, x: &[T]) -> T {
    match r {
        Recipe::Var(i) => x[*i],
        Recipe::Const(n, d) => T::from(*n as f64 / *d as f64),
        Recipe::Add(a, b) => direct(a, x) + direct(b, x),
        Recipe::Sub(a, b) => direct(a, x) - direct(b, x),
        Recipe::Mul(a, b) => direct(a, x) * direct(b, x),
        Recipe::Div(a, b) => {
            // Division by an exact zero has no value (its sign of infinity is an artefact of
            // signed zeros): NaN, which `close` does not compare.
            let d = direct(b, x);
            if d.re() == 0.0 {
                T::from(f64::NAN)
            } else {
                direct(a, x) / d
            }
        }
        Recipe::Pow(a, k) => direct(a, x).powi(*k),
        Recipe::Sin(a) => direct(a, x).sin(),
        Recipe::Cos(a) => direct(a, x).cos(),
        Recipe::Sqrt(a) => {
            let v = direct(a, x);
            (v * v + T::from(1.0)).sqrt()
        }
        Recipe::Atan2(a, b) => (direct(a, x) + T::from(ATAN2_OFFSET)).atan2(direct(b, x)),
    }
}

fn setup() -> (Arena, Vec<SymbolId>, Vec<ExprId>) {
    let mut a = Arena::new();
    let syms: Vec<SymbolId> = ["x", "y", "z"]
        .iter()
        .map(|n| a.declare(n, SymbolKind::Other))
        .collect();
    let vars = syms.iter().map(|s| a.sym(*s)).collect();
    (a, syms, vars)
}

fn close(a: f64, b: f64) -> bool {
    if !a.is_finite() || !b.is_finite() {
        // Poles (division by an expression that happens to vanish) are not comparable.
        return true;
    }
    (a - b).abs() <= 1e-8 * (1.0 + a.abs().max(b.abs()))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn derivatives_match_dual_numbers(r in recipe(), p in prop::array::uniform3(-2.0f64..2.0), k in 0usize..3) {
        let (mut a, syms, vars) = setup();
        let e = build(&mut a, &vars, &r);
        let de = a.diff(e, syms[k]);
        let env = |s: SymbolId| syms.iter().position(|t| *t == s).map(|i| p[i]);
        let sym_value = a.eval::<f64>(&[de], &env).unwrap()[0];
        let x: Vec<Dual64> = (0..3)
            .map(|i| if i == k { Dual64::from(p[i]).derivative() } else { Dual64::from(p[i]) })
            .collect();
        let dual_value = direct(&r, &x).eps;
        prop_assert!(close(sym_value, dual_value), "d/d{}: symbolic {} vs dual {}", k, sym_value, dual_value);
    }

    #[test]
    fn arena_value_matches_direct(r in recipe(), p in prop::array::uniform3(-2.0f64..2.0)) {
        let (mut a, syms, vars) = setup();
        let e = build(&mut a, &vars, &r);
        let env = |s: SymbolId| syms.iter().position(|t| *t == s).map(|i| p[i]);
        let v = a.eval::<f64>(&[e], &env).unwrap()[0];
        prop_assert!(close(v, direct::<f64>(&r, &p)));
    }

    #[test]
    fn expansion_keeps_values(r in recipe(), p in prop::array::uniform3(-2.0f64..2.0)) {
        let (mut a, syms, vars) = setup();
        let e = build(&mut a, &vars, &r);
        let x = a.expand(e);
        let env = |s: SymbolId| syms.iter().position(|t| *t == s).map(|i| p[i]);
        let v = a.eval::<f64>(&[e, x], &env).unwrap();
        prop_assert!(close(v[0], v[1]), "{} vs expanded {}", v[0], v[1]);
        // Expansion is idempotent.
        prop_assert_eq!(a.expand(x), x);
    }

    #[test]
    fn cse_keeps_values_and_counts(r in recipe(), s in recipe(), p in prop::array::uniform3(-2.0f64..2.0)) {
        let (mut a, syms, vars) = setup();
        let e1 = build(&mut a, &vars, &r);
        let e2 = build(&mut a, &vars, &s);
        let ssa = a.cse(&[e1, e2]);
        // Evaluate the SSA form by substituting each temp with a fresh symbol in order.
        let env = |sym: SymbolId| syms.iter().position(|t| *t == sym).map(|i| p[i]);
        let direct_values = a.eval::<f64>(&[e1, e2], &env).unwrap();
        let program = Program::new(&a, &ssa.outputs);
        let via = program.run::<f64>(&a, &env).unwrap();
        for (x, y) in direct_values.iter().zip(&via) {
            prop_assert!(close(*x, *y));
        }
        for t in &ssa.temps {
            prop_assert!(a.node(*t).children().iter().all(|c| c < t));
        }
    }

    #[test]
    fn interning_is_structural(r in recipe()) {
        let (mut a, _syms, vars) = setup();
        let e1 = build(&mut a, &vars, &r);
        let n = a.len();
        let e2 = build(&mut a, &vars, &r);
        prop_assert_eq!(e1, e2);
        prop_assert_eq!(a.len(), n);
    }
}

#[test]
fn five_bar_relative_angles_fall_out() {
    let mut a = Arena::new();
    let q1 = a.var("Q1", SymbolKind::Coordinate(0));
    let q3 = a.var("Q3", SymbolKind::Coordinate(2));
    let s13 = a.add2(q1, q3);
    let (c1, s1) = (a.cos(q1), a.sin(q1));
    let (c13, s_13) = (a.cos(s13), a.sin(s13));
    let p1 = a.mul2(c1, c13);
    let p2 = a.mul2(s1, s_13);
    let sum = a.add2(p1, p2);
    let e = a.expand(sum);
    assert_eq!(a.to_plain(e), "cos(Q3)");
    assert_eq!(e, a.cos(q3));
    let c2 = a.pow(c1, 2);
    let s2 = a.pow(s1, 2);
    let pyth = a.add2(c2, s2);
    let e = a.expand(pyth);
    assert!(a.is_one(e));
}

#[test]
fn deep_expressions_do_not_overflow_the_stack() {
    let mut a = Arena::new();
    let x = a.var("x", SymbolKind::Other);
    let mut e = x;
    // sin(x + sin(x + …)): 100 000 levels, each derivative level a sum (no flattening).
    for _ in 0..100_000 {
        let s = a.sin(e);
        e = a.add2(s, x);
    }
    let s = a.declare("x", SymbolKind::Other);
    let d = a.diff(e, s);
    let v = a.eval::<f64>(&[d], &|_| Some(0.1)).unwrap()[0];
    assert!(v.is_finite());
    let ssa = a.cse(&[d]);
    assert!(!ssa.temps.is_empty());
    assert!(a.tree_size(e) > 100_000);
}
