//! The parameter-expression parser: precedence and associativity, numbers and functions,
//! errors located at the right byte, the nesting bound, and printing back (`to_source`) that
//! parses to the identical tree.

use model_spec::expr::{MAX_DEPTH, parse, parse_with_names};
use model_spec::{Expr, Func};
use proptest::prelude::*;
use std::collections::BTreeMap;

fn p(s: &str) -> Expr {
    parse(s).unwrap_or_else(|e| panic!("{s:?}: {e}"))
}
fn num(v: f64) -> Box<Expr> {
    Box::new(Expr::Num(v))
}
fn var(n: &str) -> Box<Expr> {
    Box::new(Expr::Param(n.into()))
}
fn eval(s: &str, vars: &[(&str, f64)]) -> f64 {
    let values: BTreeMap<String, f64> = vars.iter().map(|(k, v)| (k.to_string(), *v)).collect();
    p(s).eval(&values)
}
/// The error's byte range for `s`.
fn err_span(s: &str) -> std::ops::Range<usize> {
    match parse(s) {
        Ok(e) => panic!("{s:?} parsed as {e:?}"),
        Err(e) => e.span,
    }
}

#[test]
fn precedence_and_associativity() {
    assert_eq!(
        p("1 + 2 * 3"),
        Expr::Add(num(1.0), Box::new(Expr::Mul(num(2.0), num(3.0))))
    );
    assert_eq!(
        p("2 * 3 ^ 2"),
        Expr::Mul(num(2.0), Box::new(Expr::Pow(num(3.0), 2)))
    );
    assert_eq!(
        p("a - b - c"),
        Expr::Sub(Box::new(Expr::Sub(var("a"), var("b"))), var("c"))
    );
    assert_eq!(
        p("a / b / c"),
        Expr::Div(Box::new(Expr::Div(var("a"), var("b"))), var("c"))
    );
    assert_eq!(
        p("(a + b) * c"),
        Expr::Mul(Box::new(Expr::Add(var("a"), var("b"))), var("c"))
    );
    // Unary minus binds tighter than `^` (the format's precedence): -x^2 = (-x)^2.
    assert_eq!(p("-x^2"), Expr::Pow(Box::new(Expr::Neg(var("x"))), 2));
    assert_eq!(eval("-x^2", &[("x", 3.0)]), 9.0);
    assert_eq!(eval("-(x^2)", &[("x", 3.0)]), -9.0);
    // `^` is right-associative over integer exponents: 2^3^2 = 2^9.
    assert_eq!(p("2^3^2"), Expr::Pow(num(2.0), 9));
    assert_eq!(p("x^-1"), Expr::Pow(var("x"), -1));
    assert_eq!(eval("2 * -x", &[("x", 1.5)]), -3.0);
    assert_eq!(eval("a - -b", &[("a", 1.0), ("b", 2.0)]), 3.0);
    assert_eq!(eval("1 + 2 * 3 - 4 / 2", &[]), 5.0);
}

#[test]
fn minus_on_a_literal_folds_into_it() {
    assert_eq!(p("-0.5"), Expr::Num(-0.5));
    assert_eq!(p("--2"), Expr::Num(2.0));
    assert_eq!(p("-g"), Expr::Neg(var("g")));
    assert_eq!(p("-2^2"), Expr::Pow(num(-2.0), 2));
}

#[test]
fn numbers_functions_and_constants() {
    assert_eq!(p("1e-3"), Expr::Num(1e-3));
    assert_eq!(p(".5"), Expr::Num(0.5));
    assert_eq!(p("2."), Expr::Num(2.0));
    assert_eq!(p("1E3"), Expr::Num(1000.0));
    assert_eq!(p("pi"), Expr::Pi);
    assert_eq!(p("sin(x)"), Expr::Call(Func::Sin, var("x")));
    assert!((eval("sin(pi / 2)", &[]) - 1.0).abs() < 1e-15);
    assert!((eval("cos(pi)", &[]) + 1.0).abs() < 1e-15);
    assert_eq!(eval("sqrt(abs(-4))", &[]), 2.0);
    assert_eq!(eval("  x\t+ 1 ", &[("x", 1.0)]), 2.0);
    let parsed = parse_with_names("x + thigh_length + shank_length * x").unwrap();
    let names: Vec<(&str, std::ops::Range<usize>)> = parsed
        .names
        .iter()
        .map(|n| (n.name.as_str(), n.span.clone()))
        .collect();
    assert_eq!(
        names,
        [
            ("x", 0..1),
            ("thigh_length", 4..16),
            ("shank_length", 19..31),
            ("x", 34..35)
        ]
    );
    assert_eq!(p("a + b * a").references(), ["a", "b"]);
}

#[test]
fn errors_point_at_the_offending_bytes() {
    assert_eq!(err_span(""), 0..0);
    assert_eq!(err_span("   "), 3..3);
    assert_eq!(err_span("L1 + "), 5..5);
    assert_eq!(err_span("L1 ** 2"), 4..5);
    assert_eq!(err_span("tan(x)"), 0..3);
    assert_eq!(err_span("x^y"), 2..3);
    assert_eq!(err_span("x^0.5"), 2..5);
    assert_eq!(err_span("(a + b"), 0..1);
    assert_eq!(err_span("a b"), 2..3);
    assert_eq!(err_span("a)"), 1..2);
    assert_eq!(err_span("2 * 1e"), 4..6);
    assert_eq!(err_span("2e400"), 0..5);
    assert_eq!(err_span("sin + 1"), 0..3);
    assert_eq!(err_span("pi(2)"), 0..2);
    assert_eq!(err_span("sin(a, b)"), 5..6);
    assert_eq!(err_span("x + é"), 4..6);
    assert_eq!(err_span("x ^ 99999999999"), 4..15);
    assert_eq!(err_span("x ^ 10 ^ 10"), 4..6);
    let e = parse("L1 ** 2").unwrap_err();
    assert!(e.message.contains("`*`"), "{}", e.message);
    assert!(!e.label.is_empty());
}

#[test]
fn nesting_is_bounded() {
    let nested = |n: usize| format!("{}x{}", "(".repeat(n), ")".repeat(n));
    assert!(parse(&nested(MAX_DEPTH - 2)).is_ok());
    assert!(parse(&nested(MAX_DEPTH + 1)).is_err());
    // A flat sum of n terms is n levels deep.
    let sum = |n: usize| vec!["x"; n].join(" + ");
    assert!(parse(&sum(MAX_DEPTH)).is_ok());
    assert_eq!(p(&sum(MAX_DEPTH)).depth(), MAX_DEPTH);
    assert!(parse(&sum(MAX_DEPTH + 1)).is_err());
    let negs = |n: usize| format!("{}x", "-".repeat(n));
    assert!(parse(&negs(MAX_DEPTH - 2)).is_ok());
    assert!(parse(&negs(MAX_DEPTH + 1)).is_err());
    // Far beyond the bound: rejected quickly, no stack overflow.
    for huge in [
        nested(1_000_000),
        negs(1_000_000),
        sum(200_000),
        "sin(".repeat(100_000),
    ] {
        let e = parse(&huge).unwrap_err();
        assert!(e.message.contains("nested too deeply"), "{}", e.message);
    }
    assert!(parse(&format!("x{}", "^2".repeat(1000))).is_err());
}

#[test]
fn to_source_reads_back_identically() {
    for s in [
        "x + thigh_length + shank_length",
        "-g",
        "L1 / 2",
        "m1 * L1^2 / 12",
        "a - (b - c)",
        "a / (b * c)",
        "(a + b)^2",
        "-x^2",
        "-(x^2)",
        "2^-3",
        "-2^2",
        "a * -2.5",
        "sin(pi / 2) * sqrt(abs(-x))",
        "1e-7 * x + 1e300",
        "-0.0 + x",
        "((a))",
        "--x",
    ] {
        let e = p(s);
        let printed = e.to_source();
        assert_eq!(p(&printed), e, "{s:?} printed as {printed:?}");
    }
    assert_eq!(p("L1 / 2").to_source(), "L1 / 2");
    assert_eq!(p("(a + b) * c").to_source(), "(a + b) * c");
    assert_eq!(p("a + (b * c)").to_source(), "a + b * c");
}

/// Trees as the parser makes them: no minus directly on a literal (it folds into the literal).
fn tree() -> impl Strategy<Value = Expr> {
    let leaf = prop_oneof![
        prop_oneof![
            Just(0.0),
            Just(1.0),
            Just(-2.0),
            Just(0.1),
            Just(-1e-9),
            Just(6.02e23),
            Just(-0.0),
            any::<f64>().prop_filter("finite", |v| v.is_finite()),
        ]
        .prop_map(Expr::Num),
        Just(Expr::Pi),
        prop_oneof![Just("x"), Just("L1"), Just("thigh_length"), Just("_a9")]
            .prop_map(|n| Expr::Param(n.into())),
    ];
    leaf.prop_recursive(6, 48, 2, |inner| {
        prop_oneof![
            inner
                .clone()
                .prop_filter("no minus on a literal", |e| !matches!(e, Expr::Num(_)))
                .prop_map(|e| Expr::Neg(Box::new(e))),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| Expr::Add(Box::new(a), Box::new(b))),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| Expr::Sub(Box::new(a), Box::new(b))),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| Expr::Mul(Box::new(a), Box::new(b))),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| Expr::Div(Box::new(a), Box::new(b))),
            (inner.clone(), -5i32..6).prop_map(|(a, n)| Expr::Pow(Box::new(a), n)),
            (
                inner,
                prop_oneof![
                    Just(Func::Sin),
                    Just(Func::Cos),
                    Just(Func::Sqrt),
                    Just(Func::Abs)
                ]
            )
                .prop_map(|(a, f)| Expr::Call(f, Box::new(a))),
        ]
    })
}

/// 256 cases per property (fast enough for every test run); `MODEL_SPEC_FUZZ_CASES` raises it
/// for a longer search.
fn cases() -> u32 {
    std::env::var("MODEL_SPEC_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(256)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), ..ProptestConfig::default() })]

    #[test]
    fn random_trees_print_and_parse_back(e in tree()) {
        let printed = e.to_source();
        let back = parse(&printed).map_err(|err| TestCaseError::fail(format!("{printed:?}: {err}")))?;
        prop_assert_eq!(back, e, "printed as {:?}", printed);
    }

    #[test]
    fn arbitrary_text_never_panics(s in "[-+*/^().0-9a-z_ eE]{0,80}") {
        if let Err(e) = parse(&s) {
            prop_assert!(e.span.start <= e.span.end && e.span.end <= s.len());
            prop_assert!(s.is_char_boundary(e.span.start) && s.is_char_boundary(e.span.end));
        }
    }
}
