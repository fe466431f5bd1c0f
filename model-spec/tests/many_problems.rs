//! One spec with many independent problems: every one is reported, each once, in file order.

use model_spec::parse_str;

#[test]
fn every_problem_of_a_spec_is_reported_at_once() {
    let source = include_str!("many_problems.toml");
    let d = parse_str(source, "tests/many_problems.toml").unwrap_err();
    let expected = [
        (4, "invalid model name `many problems`"),
        (4, "mobility is 1 but 2 coordinates are actuated"),
        (6, "unknown key `gravty` in `[model]`"),
        (9, "parameter `L1` is marked positive but is -0.5"),
        (20, "default 2 of `x` is outside its range [0, 1]"),
        (24, "parameters refer to each other in a cycle"),
        (30, "invalid expression in `expr` of parameter `c`"),
        (34, "the mass of body `upper` must be positive, is 0"),
        (42, "`com` of body `lower` has 3 components, expected 2"),
        (43, "unknown parameter `m3`"),
        (57, "limits of joint `q1` are empty"),
        (60, "duplicate coordinate name `q1`"),
        (61, "invalid `type` \"hinge\" in joint `q1`"),
        (77, "closure `pin` has both points on body `lower`"),
        (83, "body `lower` has no point `tpi`"),
        (88, "sensor `imu` measures body `lower` relative to itself"),
    ];
    let got: Vec<(usize, &str)> = d.iter().map(|x| (x.line, x.message.as_str())).collect();
    assert_eq!(got.len(), expected.len(), "{}", d.one_line());
    for ((line, message), (want_line, want)) in got.iter().zip(expected) {
        assert_eq!(*line, want_line, "{message}");
        assert!(
            message.starts_with(want),
            "{message:?} does not start with {want:?}"
        );
    }
    insta::assert_snapshot!(d.render());
}

/// Thousands of problems in one large file: each reported, and each rendered snippet numbered
/// from its own line (the renderer is handed the located lines, not left to count the newlines
/// before each one, which made reporting quadratic in the file's size: 4000 bodies took 25 s
/// here, now 1.5 s for `model-gen check`).
#[test]
fn thousands_of_problems_are_located_and_rendered() {
    let n = 3000;
    let mut source =
        String::from("[model]\nname = \"many\"\nkind = \"planar\"\ngravity = [0.0, -9.81]\n");
    for i in 0..n {
        source.push_str(&format!(
            "\n[[bodies]]\nname = \"b{i}\"\nmass = 1.0\ncom = [0.0, 0.0]\ninertia = 0.01\n\n[[joints]]\ncoordinate = \"q{i}\"\ntype = \"revolute\"\nparent = \"nobody{i}\"\nchild = \"b{i}\"\n"
        ));
    }
    let d = parse_str(&source, "many.toml").unwrap_err();
    let unknown: Vec<_> = d
        .iter()
        .filter(|x| x.message.starts_with("unknown body `nobody"))
        .collect();
    assert_eq!(unknown.len(), n, "{}", d.one_line());
    let lines: Vec<&str> = source.lines().collect();
    for x in unknown.iter().step_by(97) {
        assert!(lines[x.line - 1].contains("parent = \"nobody"), "{x:?}");
        let rendered = model_spec::Diagnostics {
            items: vec![(*x).clone()],
            ..d.clone()
        }
        .render();
        let shown = format!("{} | {}", x.line, lines[x.line - 1]);
        assert!(rendered.contains(&shown), "{rendered}\nwants {shown:?}");
    }
}
