//! The labels of `mechanism.svg` do not collide: for every shipped spec and for a Watt six-bar
//! (a fixture with more bodies, points and cut joints than the knee), no label's text box meets
//! another label's or a link. Boxes are estimated with the drawing's own generous metric (7 px
//! per character of the 12 px font, 10 px above and 3 px below the baseline), so boxes that do
//! not meet here do not meet on screen.

use model_gen::report::render;

struct TextBox {
    x0: f64,
    y0: f64,
    x1: f64,
    y1: f64,
}

fn attribute(element: &str, name: &str) -> f64 {
    let key = format!(" {name}=\"");
    let start = element
        .find(&key)
        .unwrap_or_else(|| panic!("{name} in {element}"))
        + key.len();
    element[start..].split('"').next().unwrap().parse().unwrap()
}

type Segment = ((f64, f64), (f64, f64));

/// The text boxes and link segments of a drawing.
fn parse(svg: &str) -> (Vec<(String, TextBox)>, Vec<Segment>) {
    let mut labels = Vec::new();
    for part in svg.split("<text").skip(1) {
        let (head, rest) = part.split_once('>').unwrap();
        if !head.contains("class=\"label-") {
            continue; // the caption
        }
        let text = rest.split('<').next().unwrap();
        let chars = text
            .replace("&amp;", "&")
            .replace("&lt;", "<")
            .replace("&gt;", ">")
            .replace("&quot;", "\"")
            .chars()
            .count();
        let (x, y) = (attribute(head, "x"), attribute(head, "y"));
        labels.push((
            text.to_string(),
            TextBox {
                x0: x,
                y0: y - 10.0,
                x1: x + 7.0 * chars as f64,
                y1: y + 3.0,
            },
        ));
    }
    let mut links = Vec::new();
    for part in svg.split("<line").skip(1) {
        let head = part.split("/>").next().unwrap();
        if head.contains("class=\"link\"") {
            links.push((
                (attribute(head, "x1"), attribute(head, "y1")),
                (attribute(head, "x2"), attribute(head, "y2")),
            ));
        }
    }
    (labels, links)
}

fn overlap(a: &TextBox, b: &TextBox) -> bool {
    a.x0 < b.x1 && b.x0 < a.x1 && a.y0 < b.y1 && b.y0 < a.y1
}

/// Whether the segment passes through the box (sampled finely: an independent check of the
/// drawing's clipping).
fn crosses(b: &TextBox, (p, q): Segment) -> bool {
    (0..=400).any(|k| {
        let t = k as f64 / 400.0;
        let (x, y) = (p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1));
        b.x0 < x && x < b.x1 && b.y0 < y && y < b.y1
    })
}

fn drawings() -> Vec<(String, String)> {
    let mut specs: Vec<(String, String)> = model_spec::shipped_specs()
        .into_iter()
        .map(|p| {
            let name = p.file_stem().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .collect();
    let watt = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/watt_six_bar.toml"
    );
    specs.push((
        "watt_six_bar".into(),
        std::fs::read_to_string(watt).unwrap(),
    ));
    specs
        .into_iter()
        .map(|(name, source)| {
            // `extends` is read beside the shipped specs (the fixture extends nothing).
            let at = model_spec::shipped_specs_dir().join(format!("{name}.toml"));
            let linkage = model_spec::parse_at(&source, &format!("{name}.toml"), &at).unwrap();
            let files = render(&linkage).unwrap();
            let svg = files
                .into_iter()
                .find(|(f, _)| *f == "mechanism.svg")
                .unwrap()
                .1;
            (name, svg)
        })
        .collect()
}

#[test]
fn labels_meet_neither_each_other_nor_links() {
    let mut problems = Vec::new();
    for (name, svg) in drawings() {
        let (labels, links) = parse(&svg);
        assert!(!labels.is_empty(), "{name}: labels");
        for (i, (a, ba)) in labels.iter().enumerate() {
            for (b, bb) in &labels[i + 1..] {
                if overlap(ba, bb) {
                    problems.push(format!("{name}: \"{a}\" over \"{b}\""));
                }
            }
            for l in &links {
                if crosses(ba, *l) {
                    problems.push(format!("{name}: \"{a}\" across the link {l:?}"));
                }
            }
            assert!(
                ba.x0 >= 0.0 && ba.y0 >= 0.0,
                "{name}: \"{a}\" off the canvas"
            );
        }
    }
    assert!(
        problems.is_empty(),
        "colliding labels:\n  {}",
        problems.join("\n  ")
    );
}

/// The paper's points carry the equations' names in the knee drawings.
#[test]
fn the_knee_drawing_names_the_papers_points() {
    for (name, svg) in drawings() {
        if !name.starts_with("knee_5bar") {
            continue;
        }
        let (labels, _) = parse(&svg);
        let texts: Vec<&str> = labels.iter().map(|(t, _)| t.as_str()).collect();
        for expected in [
            "Q1 (A1, actuated)",
            "Q2 (A2, actuated)",
            "Q3 (B1)",
            "Q4 (B2)",
            "E",
        ] {
            assert!(
                texts.contains(&expected),
                "{name}: `{expected}` in {texts:?}"
            );
        }
    }
}
