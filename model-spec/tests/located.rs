//! Problems found after validation, located in the spec: a consumer (a code generator) asks a
//! linkage where each name is declared ([`Linkage::name_span`]) and reports what it finds about
//! the names it derives with [`located_diagnostics`], rendered like validation's own.

use model_spec::{Located, NameKind, located_diagnostics, parse_str, to_toml};
use std::ops::Range;

/// Two task points, `tip` and `TIP`, that a generator would both turn into `tip_position`.
const SOURCE: &str = r#"[model]
name = "pendulum"
kind = "planar"
gravity = [0.0, "-g"]

[parameters.g]
value = 9.81

[[bodies]]
name = "upper"
mass = 1.0
inertia = 0.1
points = { tip = [0.5, 0.0] }

[[bodies]]
name = "lower"
mass = 1.0
inertia = 0.1
points = { tip = [0.4, 0.0], mid = [0.2, 0.0] }

[[joints]]
coordinate = "q1"
type = "revolute"
parent = "ground"
child = "upper"
actuated = true

[[joints]]
coordinate = "q2"
name = "elbow"
type = "revolute"
parent = "upper"
child = "lower"
origin = [0.5, 0.0]
actuated = true

[[task_points]]
name = "tip"
body = "lower"
point = "tip"

[[task_points]]
name = "TIP"
body = "upper"
point = "tip"

[[sensors]]
name = "imu"
body = "lower"
"#;

fn source() -> String {
    SOURCE.to_string()
}

/// 1-based line and column (in characters) of byte `at`.
fn line_col(source: &str, at: usize) -> (usize, usize) {
    let before = &source[..at];
    let line = before.matches('\n').count() + 1;
    let col = before[before.rfind('\n').map_or(0, |i| i + 1)..]
        .chars()
        .count()
        + 1;
    (line, col)
}

fn text(source: &str, span: Range<usize>) -> &str {
    &source[span]
}

#[test]
fn name_span_locates_every_kind_of_name() {
    let source = source();
    let l = parse_str(&source, "spec.toml").unwrap_or_else(|d| panic!("{d}"));
    let at = |kind, name| {
        let span = l
            .name_span(kind, name)
            .unwrap_or_else(|| panic!("no span for {kind:?} {name}"));
        (line_col(&source, span.start), text(&source, span))
    };
    assert_eq!(at(NameKind::Model, "pendulum"), ((2, 8), "\"pendulum\""));
    assert_eq!(at(NameKind::Parameter, "g"), ((6, 13), "g"));
    assert_eq!(at(NameKind::Body, "upper"), ((10, 8), "\"upper\""));
    assert_eq!(at(NameKind::Body, "lower"), ((16, 8), "\"lower\""));
    assert_eq!(at(NameKind::Point, "upper.tip"), ((13, 12), "tip"));
    assert_eq!(at(NameKind::Point, "lower.tip"), ((19, 12), "tip"));
    assert_eq!(at(NameKind::Point, "lower.mid"), ((19, 30), "mid"));
    assert_eq!(at(NameKind::Coordinate, "q1"), ((22, 14), "\"q1\""));
    // A joint without `name` is named by its coordinate, and located there.
    assert_eq!(at(NameKind::Joint, "q1"), ((22, 14), "\"q1\""));
    assert_eq!(at(NameKind::Coordinate, "q2"), ((29, 14), "\"q2\""));
    assert_eq!(at(NameKind::Joint, "elbow"), ((30, 8), "\"elbow\""));
    assert_eq!(at(NameKind::TaskPoint, "tip"), ((38, 8), "\"tip\""));
    assert_eq!(at(NameKind::TaskPoint, "TIP"), ((43, 8), "\"TIP\""));
    assert_eq!(at(NameKind::Sensor, "imu"), ((48, 8), "\"imu\""));

    // Unknown names, names of another kind, unqualified points.
    assert_eq!(l.name_span(NameKind::Body, "ground"), None);
    assert_eq!(l.name_span(NameKind::Joint, "q2"), None);
    assert_eq!(l.name_span(NameKind::Body, "tip"), None);
    assert_eq!(l.name_span(NameKind::Point, "tip"), None);
    assert_eq!(l.name_span(NameKind::Closure, "tip"), None);

    // Every name the linkage has is known, and nothing else.
    let mut names: Vec<(NameKind, String)> = vec![(NameKind::Model, l.name.clone())];
    names.extend(
        l.parameters
            .iter()
            .map(|p| (NameKind::Parameter, p.name.clone())),
    );
    for b in &l.bodies {
        names.push((NameKind::Body, b.name.clone()));
        for p in b.points.keys() {
            names.push((NameKind::Point, format!("{}.{p}", b.name)));
        }
    }
    for j in &l.joints {
        names.push((NameKind::Joint, j.name.clone()));
        names.push((NameKind::Coordinate, j.coordinate.clone()));
    }
    names.extend(
        l.closures
            .iter()
            .map(|c| (NameKind::Closure, c.name.clone())),
    );
    names.extend(
        l.task_points
            .iter()
            .map(|t| (NameKind::TaskPoint, t.name.clone())),
    );
    names.extend(l.sensors.iter().map(|s| (NameKind::Sensor, s.name.clone())));
    names.sort();
    let known: Vec<(NameKind, String)> = l
        .name_spans
        .iter()
        .map(|(k, n, _)| (k, n.to_string()))
        .collect();
    assert_eq!(known, names);
}

#[test]
fn closures_are_located_too() {
    // Four bars: the closure is needed for mobility 1.
    let path = model_spec::shipped_specs_dir().join("four_bar.toml");
    let source = std::fs::read_to_string(&path).unwrap();
    let l = model_spec::load(&path).unwrap_or_else(|e| panic!("{}", e.render()));
    let c = &l.closures[0];
    let span = l.name_span(NameKind::Closure, &c.name).unwrap();
    assert_eq!(text(&source, span), format!("\"{}\"", c.name));
}

#[test]
fn spans_do_not_take_part_in_equality() {
    let source = source();
    let l = parse_str(&source, "spec.toml").unwrap();
    // The same spec, formatted differently: every name moves.
    let moved = format!("# a comment\n\n{}", source.replace(" = ", "   =   "));
    let m = parse_str(&moved, "spec.toml").unwrap_or_else(|d| panic!("{d}"));
    assert_ne!(
        l.name_span(NameKind::TaskPoint, "TIP"),
        m.name_span(NameKind::TaskPoint, "TIP")
    );
    assert_eq!(l, m);
    // And its write-back, which `==` must find equal (the round-trip tests rely on it).
    let w = parse_str(&to_toml(&l), "spec.toml").unwrap();
    assert_eq!(w, l);
    assert!(w.name_span(NameKind::TaskPoint, "TIP").is_some());
    // A linkage built by hand knows no spans.
    let mut hand = l.clone();
    hand.name_spans = Default::default();
    assert_eq!(hand, l);
    assert_eq!(hand.name_span(NameKind::TaskPoint, "TIP"), None);
    assert!(hand.name_spans.is_empty());
}

#[test]
fn located_diagnostics_point_at_both_names() {
    let source = source();
    let l = parse_str(&source, "specs/pendulum.toml").unwrap();
    // What a generator does: two task points whose derived function names collide.
    let first = l.name_span(NameKind::TaskPoint, "tip").unwrap();
    let second = l.name_span(NameKind::TaskPoint, "TIP").unwrap();
    let problem = Located::new(
        second.clone(),
        "task points `tip` and `TIP` both become the Rust function `tip_position`",
        "the second one",
    )
    .related(first.clone(), "the first one")
    .note("generated names are lower case: rename one of the task points");
    let d = located_diagnostics(&source, "specs/pendulum.toml", vec![problem]);
    assert_eq!(d.len(), 1);
    let diag = &d.items[0];
    let (line, col) = line_col(&source, second.start);
    let (rline, rcol) = line_col(&source, first.start);
    assert_eq!((line, col), (43, 8));
    assert_eq!((rline, rcol), (38, 8));
    assert_eq!((diag.line, diag.col), (line, col));
    assert_eq!((diag.related[0].line, diag.related[0].col), (rline, rcol));
    assert_eq!(diag.related[0].span, first);
    assert_eq!(
        d.one_line(),
        format!(
            "specs/pendulum.toml:{line}:{col}: error: task points `tip` and `TIP` both become \
             the Rust function `tip_position`"
        )
    );
    let rendered = d.render();
    assert!(
        rendered.contains(&format!("--> specs/pendulum.toml:{line}:{col}")),
        "{rendered}"
    );
    // The related place, with its line number in the gutter and its label.
    assert!(
        rendered.contains(&format!("{rline} | name = \"tip\"")),
        "{rendered}"
    );
    assert!(rendered.contains("the first one"), "{rendered}");
    assert_eq!(rendered, diag.render(&source));
    insta::assert_snapshot!(format!("{}\n\n{rendered}", d.one_line()));
}

#[test]
fn located_diagnostics_order_deduplicate_and_clamp_like_validation() {
    let source = source();
    let l = parse_str(&source, "spec.toml").unwrap();
    let imu = l.name_span(NameKind::Sensor, "imu").unwrap();
    let model = l.name_span(NameKind::Model, "pendulum").unwrap();
    let d = located_diagnostics(
        &source,
        "spec.toml",
        vec![
            Located::new(imu.clone(), "later in the file", "here"),
            Located::new(model.clone(), "earlier\nin the file", "and\there"),
            Located::new(imu.clone(), "later in the file", "here"),
            // A span past the end of the source renders anyway, on the last line.
            Located::new(source.len() + 10..source.len() + 20, "past the end", "end"),
        ],
    );
    let got: Vec<(usize, &str)> = d.iter().map(|x| (x.line, x.message.as_str())).collect();
    assert_eq!(
        got,
        [
            (2, "earlier\\nin the file"),
            (48, "later in the file"),
            (49, "past the end")
        ]
    );
    assert_eq!(d.items[0].label, "and\\there");
    assert!(!d.render().is_empty());
    assert!(located_diagnostics(&source, "spec.toml", Vec::new()).is_empty());

    // A problem made the way validation makes its own renders the same as validation's.
    let invalid = source.replace("name = \"TIP\"", "name = \"tip\"");
    let from_validation = parse_str(&invalid, "spec.toml").unwrap_err();
    assert_eq!(from_validation.len(), 1, "{}", from_validation.one_line());
    let v = &from_validation.items[0];
    let again = located_diagnostics(
        &invalid,
        "spec.toml",
        vec![Located {
            span: v.span.clone(),
            message: v.message.clone(),
            label: v.label.clone(),
            related: v
                .related
                .iter()
                .map(|r| (r.span.clone(), r.label.clone()))
                .collect(),
            notes: v.notes.clone(),
        }],
    );
    assert_eq!(again, from_validation);
}
