//! Robustness of `parse_str` on hostile input: random byte mutations, truncations, huge and
//! non-finite numbers, wrong-typed values and deeply nested expressions spliced into every
//! shipped spec. It never panics, returns within a bounded time, fails only with located
//! diagnostics, and whatever it accepts writes back (`to_toml`) to an equal linkage.

use model_spec::{Diagnostics, parse_str, shipped_specs, to_toml};
use proptest::prelude::*;
use proptest::sample::Index;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn sources() -> &'static [String] {
    static SOURCES: OnceLock<Vec<String>> = OnceLock::new();
    SOURCES.get_or_init(|| {
        shipped_specs()
            .iter()
            .map(|p| std::fs::read_to_string(p).unwrap())
            .collect()
    })
}

/// Generous for a debug build on a loaded machine; a spec parses in about a millisecond.
const TIME_BOUND: Duration = Duration::from_secs(5);

fn located(d: &Diagnostics, source: &str) -> Result<(), TestCaseError> {
    prop_assert!(!d.is_empty());
    let lines: Vec<&str> = source.split('\n').collect();
    for diag in d {
        prop_assert!(
            diag.line >= 1 && diag.line <= lines.len(),
            "{}",
            diag.one_line()
        );
        let width = lines[diag.line - 1].chars().count();
        prop_assert!(
            diag.col >= 1 && diag.col <= width + 1,
            "{}",
            diag.one_line()
        );
        prop_assert!(diag.span.start <= diag.span.end && diag.span.end <= source.len());
        prop_assert!(!diag.message.contains('\n'));
    }
    // Rendering must not panic either.
    prop_assert!(!d.render().is_empty());
    Ok(())
}

fn check(source: &str) -> Result<(), TestCaseError> {
    let start = Instant::now();
    let result = parse_str(source, "mutated.toml");
    prop_assert!(start.elapsed() < TIME_BOUND, "took {:?}", start.elapsed());
    match result {
        Err(d) => located(&d, source),
        Ok(linkage) => {
            let written = to_toml(&linkage);
            let again = parse_str(&written, "mutated.toml").map_err(|d| {
                TestCaseError::fail(format!("accepted, but its write-back fails:\n{d}"))
            })?;
            prop_assert_eq!(again, linkage);
            Ok(())
        }
    }
}

/// Bytes a mutation inserts: mostly TOML punctuation, digits and letters.
const ALPHABET: &[u8] = b"[]{}=\",.'#\n -+_0123456789aeinfxyz\\\t";

/// Byte ranges of number literals (outside or inside strings).
fn numbers(s: &str) -> Vec<std::ops::Range<usize>> {
    let b = s.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit() && (i == 0 || !b[i - 1].is_ascii_alphanumeric());
        if starts {
            let start = i;
            while i < b.len() && (b[i].is_ascii_digit() || b"._eE".contains(&b[i])) {
                i += 1;
            }
            out.push(start..i);
        } else {
            i += 1;
        }
    }
    out
}

/// Byte ranges of the values of `key = value` lines.
fn values(s: &str) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut offset = 0;
    for line in s.split_inclusive('\n') {
        if !line.starts_with('#')
            && let Some(eq) = line.find(" = ")
        {
            let end = line.trim_end_matches('\n').len();
            out.push(offset + eq + 3..offset + end);
        }
        offset += line.len();
    }
    out
}

fn splice(s: &str, range: std::ops::Range<usize>, with: &str) -> String {
    format!("{}{}{}", &s[..range.start], with, &s[range.end..])
}

fn spec() -> impl Strategy<Value = &'static str> {
    (0..sources().len()).prop_map(|i| sources()[i].as_str())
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
    fn byte_mutations(
        source in spec(),
        edits in prop::collection::vec((any::<Index>(), 0u8..3, any::<Index>()), 1..6),
    ) {
        let mut bytes = source.as_bytes().to_vec();
        for (at, op, with) in edits {
            let pos = at.index(bytes.len() + 1);
            let c = ALPHABET[with.index(ALPHABET.len())];
            match op {
                0 if pos < bytes.len() => bytes[pos] = c,
                1 if pos < bytes.len() => {
                    bytes.remove(pos);
                }
                _ => bytes.insert(pos, c),
            }
        }
        check(&String::from_utf8_lossy(&bytes))?;
    }

    #[test]
    fn truncations(source in spec(), cut in any::<Index>()) {
        let mut at = cut.index(source.len() + 1);
        while !source.is_char_boundary(at) {
            at -= 1;
        }
        check(&source[..at])?;
    }

    #[test]
    fn huge_and_non_finite_numbers(
        source in spec(),
        which in any::<Index>(),
        value in prop_oneof![
            Just("1e400"), Just("-1e400"), Just("inf"), Just("-inf"), Just("nan"),
            Just("1e308"), Just("-1e308"), Just("5e-324"), Just("0"), Just("-0.0"),
            Just("9223372036854775808"), Just("0x7FFFFFFFFFFFFFFF"), Just("1_000"),
            Just("123456789012345678901234567890"), Just("1e-320"),
        ],
    ) {
        let spots = numbers(source);
        let spot = spots[which.index(spots.len())].clone();
        check(&splice(source, spot, value))?;
    }

    #[test]
    fn wrong_types(
        source in spec(),
        which in any::<Index>(),
        value in prop_oneof![
            Just("\"text\""), Just("{ a = 1 }"), Just("[1, 2, 3]"), Just("true"),
            Just("1979-05-27"), Just("[]"), Just("[[1.0]]"), Just("{}"), Just("\"\""),
            Just("\"1 / 0\""), Just("\"sqrt(-1)\""), Just("\"((((\""), Just("[\"a\", {}]"),
            Just("\"ground\""), Just("-1"), Just("0.0"), Just("\"L1\""), Just("\"pi\""),
        ],
    ) {
        let spots = values(source);
        let spot = spots[which.index(spots.len())].clone();
        check(&splice(source, spot, value))?;
    }

    #[test]
    fn deep_expressions(
        source in spec(),
        which in any::<Index>(),
        depth in 0usize..3000,
        shape in 0u8..4,
    ) {
        let expr = match shape {
            0 => format!("{}x{}", "(".repeat(depth), ")".repeat(depth)),
            1 => format!("{}x", "-".repeat(depth)),
            2 => vec!["1"; depth + 1].join(" + "),
            _ => format!("{}1{}", "sqrt(".repeat(depth), ")".repeat(depth)),
        };
        let spots = values(source);
        let spot = spots[which.index(spots.len())].clone();
        check(&splice(source, spot, &format!("\"{expr}\"")))?;
    }
}

#[test]
fn deeply_nested_toml_is_rejected_not_overflowed() {
    for text in [
        format!("a = {}", "[".repeat(100_000)),
        format!("a = {}", "{ b = ".repeat(50_000)),
        "[[bodies]]\n".repeat(20_000),
    ] {
        let start = Instant::now();
        let d = parse_str(&text, "deep.toml").unwrap_err();
        assert!(start.elapsed() < TIME_BOUND);
        assert!(!d.is_empty());
    }
}

#[test]
fn messages_stay_on_one_line_whatever_the_file_quotes() {
    let source = "[model]\nname = \"a\\nb\"\nkind = \"plan\\nar\"\n\"odd\\tkey\" = 1\n";
    let d = parse_str(source, "quoted.toml").unwrap_err();
    assert!(d.len() >= 3, "{}", d.one_line());
    for diag in &d {
        assert!(
            !diag.message.chars().any(char::is_control),
            "{:?}",
            diag.message
        );
        assert!(
            !diag.label.chars().any(char::is_control),
            "{:?}",
            diag.label
        );
    }
    assert_eq!(d.one_line().lines().count(), d.len());
}
