//! Free text only as text: the spec's free-text fields (the model's `description`, a
//! parameter's `unit` and `doc`, a sensor's `kind`) reach generated code as string literals, so
//! control characters (but newline and tab), bidirectional controls and line/paragraph
//! separators are refused there, each field with one located problem naming the character and
//! its position. Ordinary text, non-ASCII included, is accepted unchanged.

use model_spec::{Diagnostic, Linkage, parse_str, to_toml};
use std::ops::Range;

/// A valid spec whose free-text values are `{description}`, `{unit}`, `{doc}` and `{kind}`
/// (TOML values, quotes included).
const TEMPLATE: &str = r#"[model]
name = "pendulum"
description = {description}
kind = "planar"
gravity = [0.0, -9.81]

[parameters.L]
value = 0.5
unit = {unit}
doc = {doc}

[[bodies]]
name = "link"
mass = 1.0
com = ["L / 2", 0.0]
inertia = 0.02
points = { tip = ["L", 0.0] }

[[joints]]
coordinate = "q"
type = "revolute"
parent = "ground"
child = "link"
actuated = true

[[sensors]]
name = "imu"
kind = {kind}
body = "link"
"#;

/// A free-text field: its key, how messages name it, and its placeholder.
struct Field {
    key: &'static str,
    what: &'static str,
    placeholder: &'static str,
}

const FIELDS: [Field; 4] = [
    Field {
        key: "description",
        what: "`description` of `[model]`",
        placeholder: "{description}",
    },
    Field {
        key: "unit",
        what: "`unit` of parameter `L`",
        placeholder: "{unit}",
    },
    Field {
        key: "doc",
        what: "`doc` of parameter `L`",
        placeholder: "{doc}",
    },
    Field {
        key: "kind",
        what: "`kind` of sensor `imu`",
        placeholder: "{kind}",
    },
];

/// The spec with `value` (a TOML value) for `field` and plain text everywhere else.
fn spec_with(field: &Field, value: &str) -> String {
    let mut s = TEMPLATE.to_string();
    for f in &FIELDS {
        let v = if f.key == field.key {
            value
        } else {
            "\"plain\""
        };
        s = s.replace(f.placeholder, v);
    }
    s
}

/// Byte range of the value on the line `key = value` (the only such line for a free-text key
/// in the template, `kind` apart: the sensor's is the last).
fn value_span(source: &str, key: &str) -> Range<usize> {
    let prefix = format!("\n{key} = ");
    let at = source.rfind(&prefix).unwrap() + prefix.len();
    let end = source[at..].find('\n').map_or(source.len(), |i| at + i);
    at..end
}

fn only_problem(source: &str) -> Diagnostic {
    match parse_str(source, "hostile.toml") {
        Ok(_) => panic!("accepted:\n{source}"),
        Err(d) => {
            assert_eq!(d.len(), 1, "{}", d.one_line());
            d.items[0].clone()
        }
    }
}

/// The refused characters of the issue, as (character, its description, the note's theme).
const HOSTILE: [(char, &str, &str); 7] = [
    ('\r', "U+000D carriage return", "line-based output"),
    (
        '\u{202E}',
        "U+202E right-to-left override",
        "read differently",
    ),
    (
        '\u{2066}',
        "U+2066 left-to-right isolate",
        "read differently",
    ),
    ('\0', "U+0000 null", "line-based output"),
    ('\u{1B}', "U+001B escape", "line-based output"),
    ('\u{2028}', "U+2028 line separator", "line breaks"),
    ('\u{85}', "U+0085 next line", "line-based output"),
];

/// Whether TOML allows `c` unescaped in a string (it refuses most C0 controls and DEL).
fn toml_allows_raw(c: char) -> bool {
    !matches!(c, '\0'..='\u{8}' | '\u{A}'..='\u{1F}' | '\u{7F}')
}

/// The ways `ab{c}cd` can be written as a TOML value: escaped in a basic string, and where TOML
/// allows it, raw in a basic, a literal and a multi-line string.
fn spellings(c: char) -> Vec<String> {
    let mut out = vec![format!("\"ab\\u{:04X}cd\"", c as u32)];
    if c == '\r' {
        out.push("\"ab\\rcd\"".into());
    }
    if toml_allows_raw(c) {
        out.push(format!("\"ab{c}cd\""));
        out.push(format!("'ab{c}cd'"));
        out.push(format!("\"\"\"ab{c}cd\"\"\""));
    }
    out
}

#[test]
fn the_template_is_valid() {
    for f in &FIELDS {
        parse_str(&spec_with(f, "\"plain\""), "t.toml").unwrap_or_else(|d| panic!("{d}"));
    }
}

#[test]
fn every_hostile_character_in_every_free_text_field_is_a_located_error() {
    for field in &FIELDS {
        for (c, name, why) in HOSTILE {
            for value in spellings(c) {
                let source = spec_with(field, &value);
                let d = only_problem(&source);
                let context = format!("{} = {}: {}", field.key, value.escape_debug(), d.one_line());
                assert_eq!(
                    d.message,
                    format!("{} contains {name} at character 3", field.what),
                    "{context}"
                );
                assert_eq!(d.span, value_span(&source, field.key), "{context}");
                assert!(d.notes.iter().any(|n| n.contains(why)), "{context}");
                let rendered = d.render(&source);
                assert!(rendered.contains(name), "{context}");
                // The diagnostic itself never carries the character.
                for text in [&d.message, &d.label, &rendered] {
                    assert!(!text.contains(c), "{context}");
                }
            }
        }
    }
}

#[test]
fn raw_control_characters_are_already_refused_by_toml() {
    for c in ['\r', '\0', '\u{1B}', '\u{7F}'] {
        let source = spec_with(&FIELDS[2], &format!("\"ab{c}cd\""));
        let d = parse_str(&source, "raw.toml").unwrap_err();
        assert!(
            d.iter().all(|x| x.message.starts_with("TOML syntax error")),
            "{}",
            d.one_line()
        );
        assert!(!d.render().contains(c));
    }
}

/// Every refused character, by class: the controls (`char::is_control`) but newline and tab,
/// the bidirectional controls, the line and paragraph separators.
fn refused() -> Vec<char> {
    let controls = (0u32..=0x9F)
        .filter_map(char::from_u32)
        .filter(|c| c.is_control() && !matches!(c, '\n' | '\t'));
    let bidi = [
        0x061C, 0x200E, 0x200F, 0x202A, 0x202B, 0x202C, 0x202D, 0x202E, 0x2066, 0x2067, 0x2068,
        0x2069,
    ];
    let separators = [0x2028, 0x2029];
    controls
        .chain(
            bidi.iter()
                .chain(&separators)
                .map(|&u| char::from_u32(u).unwrap()),
        )
        .collect()
}

#[test]
fn every_refused_character_is_named_by_code_point() {
    let all = refused();
    assert_eq!(all.len(), 63 + 12 + 2);
    for c in all {
        let value = format!("\"x\\u{:04X}\"", c as u32);
        let d = only_problem(&spec_with(&FIELDS[2], &value));
        let code = format!("U+{:04X} ", c as u32);
        assert!(
            d.message.contains(&code) && d.message.ends_with("at character 2"),
            "{}",
            d.message
        );
        assert!(
            !d.message.contains(&format!("{code}character at")),
            "unnamed: {}",
            d.message
        );
    }
}

#[test]
fn neighbours_of_refused_characters_are_text() {
    // Format characters and spaces next to the refused ranges, the zero-width joiner of emoji
    // sequences, the byte order mark: none is a control, a bidi control or a separator.
    for u in [
        0x20, 0x7E, 0xA0, 0xAD, 0x061B, 0x061D, 0x200B, 0x200C, 0x200D, 0x2027, 0x202F, 0x2065,
        0x206A, 0xFEFF,
    ] {
        let value = format!("\"x\\u{u:04X}\"");
        let source = spec_with(&FIELDS[2], &value);
        let l = parse_str(&source, "ok.toml").unwrap_or_else(|d| panic!("U+{u:04X}: {d}"));
        assert_eq!(l.parameters[0].doc.chars().nth(1), char::from_u32(u));
    }
}

#[test]
fn benign_text_is_accepted_unchanged_and_round_trips() {
    let description = "Ein Pendel: Länge in m, Winkel in °\n\tzweite Zeile 🦿 👩‍🔬";
    let unit = "kg·m²";
    let doc = "ρ, density (kg/m³) — see §2\n\t½ of it, ±5 %";
    let kind = "imu (9-axis) ✓";
    let toml = |s: &str| format!("\"{}\"", s.replace('\n', "\\n").replace('\t', "\\t"));
    let source = TEMPLATE
        .replace("{description}", &toml(description))
        .replace("{unit}", &toml(unit))
        .replace("{doc}", &toml(doc))
        .replace("{kind}", &toml(kind));
    let l: Linkage = parse_str(&source, "benign.toml").unwrap_or_else(|d| panic!("{d}"));
    assert_eq!(l.description, description);
    assert_eq!(l.parameters[0].unit, unit);
    assert_eq!(l.parameters[0].doc, doc);
    assert_eq!(l.sensors[0].kind, kind);
    let again = parse_str(&to_toml(&l), "benign.toml").unwrap_or_else(|d| panic!("{d}"));
    assert_eq!(again, l);

    // Raw newlines and tabs in a multi-line string, and non-ASCII written raw.
    let source = spec_with(&FIELDS[0], "\"\"\"\nfirst line\n\tindented ρ °\nlast\"\"\"");
    let l = parse_str(&source, "multi.toml").unwrap_or_else(|d| panic!("{d}"));
    assert_eq!(l.description, "first line\n\tindented ρ °\nlast");
}

#[test]
fn each_offending_field_is_one_problem_in_file_order() {
    let source = TEMPLATE
        .replace("{description}", "\"a\\u202Eb\"")
        .replace("{unit}", "\"m\"")
        .replace("{doc}", "\"\\u0000\\u0000\\u0000\"")
        .replace("{kind}", "\"imu\\u001B[2J\"");
    let d = parse_str(&source, "many.toml").unwrap_err();
    let got: Vec<(usize, &str)> = d.iter().map(|x| (x.line, x.message.as_str())).collect();
    assert_eq!(
        got,
        [
            (
                3,
                "`description` of `[model]` contains U+202E right-to-left override at character 2"
            ),
            (
                10,
                "`doc` of parameter `L` contains U+0000 null at character 1"
            ),
            (
                28,
                "`kind` of sensor `imu` contains U+001B escape at character 4"
            ),
        ],
        "{}",
        d.one_line()
    );
}

#[test]
fn one_field_with_many_refused_characters_lists_them_once() {
    // Characters are counted as characters, not bytes: `ρ°` are two.
    let value = "\"ρ°\\u2066x\\u2069\\r\\u2028\"";
    let d = only_problem(&spec_with(&FIELDS[2], value));
    assert_eq!(
        d.message,
        "`doc` of parameter `L` contains U+2066 left-to-right isolate at character 3"
    );
    assert_eq!(
        d.label,
        "4 refused characters in this text, the first at character 3"
    );
    let notes = d.notes.join("\n");
    for part in [
        "read differently",
        "line-based output",
        "line breaks",
        "also refused: U+2069 pop directional isolate (character 5), U+000D carriage return \
         (character 6), U+2028 line separator (character 7)",
    ] {
        assert!(notes.contains(part), "{part:?} not in:\n{notes}");
    }

    let value = format!("\"{}\"", "\\u0007".repeat(9));
    let d = only_problem(&spec_with(&FIELDS[2], &value));
    assert!(
        d.notes
            .iter()
            .any(|n| n.ends_with("(character 6), and 3 more")),
        "{:?}",
        d.notes
    );
}

#[test]
fn crlf_line_endings_in_a_multi_line_string_are_explained() {
    let source = spec_with(&FIELDS[2], "\"\"\"first\nsecond\"\"\"").replace('\n', "\r\n");
    let d = only_problem(&source);
    assert!(
        d.message.ends_with("U+000D carriage return at character 6"),
        "{}",
        d.message
    );
    assert!(d.notes.iter().any(|n| n.contains("CRLF")), "{:?}", d.notes);
}

#[test]
fn names_quoted_in_messages_are_escaped_too() {
    // A reference is not free text (it must resolve to a name, and names are identifiers),
    // but a message quoting an unresolved one must not carry its bidi control either.
    let source = spec_with(&FIELDS[0], "\"plain\"")
        .replace("body = \"link\"\n", "body = \"li\u{202E}nk\u{2028}\"\n");
    let d = parse_str(&source, "names.toml").unwrap_err();
    assert_eq!(d.len(), 1, "{}", d.one_line());
    assert!(
        d.items[0].message.contains("li\\u{202e}nk\\u{2028}"),
        "{}",
        d.items[0].message
    );
    for text in [&d.one_line(), &d.render()] {
        assert!(!text.contains('\u{202E}') && !text.contains('\u{2028}'));
    }
}

#[test]
fn rendered_snippets_never_print_what_a_terminal_would_obey() {
    // An invalid point name made of raw C1 and bidi characters (TOML allows them in a quoted
    // key), and, after it on the same line, a point with one component: the snippet of the
    // second problem shows the first, with the characters replaced and its underline still
    // under `[1.0]`.
    let source = spec_with(&FIELDS[0], "\"plain\"").replace(
        "points = { tip = [\"L\", 0.0] }",
        "points = { \"\u{9B}\u{85}\u{61C}\u{200E}\u{2029}\" = [0.0, 0.0], bad = [1.0] }",
    );
    let d = parse_str(&source, "raw.toml").unwrap_err();
    assert_eq!(d.len(), 2, "{}", d.one_line());
    let rendered = d.render();
    for c in ['\u{9B}', '\u{85}', '\u{61C}', '\u{200E}', '\u{2029}'] {
        assert!(!rendered.contains(c), "{c:?} printed:\n{rendered}");
    }
    let shown = d.items[1].render(&source);
    let lines: Vec<&str> = shown.lines().collect();
    let code = lines
        .iter()
        .position(|l| l.contains("bad = [1.0]"))
        .unwrap();
    let column = |line: &str, pat: &str| {
        line.chars().count() - line[line.find(pat).unwrap()..].chars().count()
    };
    assert_eq!(
        column(lines[code], "[1.0]"),
        column(lines[code + 1], "^^^^^"),
        "{shown}"
    );
    assert!(lines[code].contains("\"�����\""), "{shown}");
}
