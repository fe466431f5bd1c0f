//! The mechanism drawn at its reference pose (`mechanism.svg`): links as lines from each body's
//! joint to the points it carries, joints as circles named by their coordinate (ground pivots
//! with a base), cut joints as double circles named by their closure, task points as squares,
//! centroids as dots. Positions are the model's own symbolic kinematics evaluated at the pose;
//! spatial specs are drawn projected onto the x–y plane. The paper's device also names its
//! points A1, A2, B1, B2, E as the equations do (`points.rs`).
//!
//! Labels are placed after everything else is drawn, each at the first of a ring of candidate
//! positions around its anchor whose text box meets no placed label, no link and no joint
//! marker (widening the ring until one does), so that a mechanism with many bodies stays
//! readable; `tests/report_svg.rs` checks the boxes of every shipped spec and a Watt six-bar.

use crate::mechanics::Model;
use crate::sym::{Arena, ExprId};
use model_spec::{BodyRef, JointType, Kind};

/// A point to draw, symbolic in the coordinates and parameters.
#[derive(Debug, Clone)]
pub struct GeoPoint {
    pub label: String,
    pub at: [ExprId; 2],
}

/// A body: where its frame is and what it carries.
#[derive(Debug, Clone)]
pub struct GeoBody {
    pub name: String,
    pub origin: [ExprId; 2],
    /// Child joints, named points, closure ends on this body (lines are drawn to them).
    pub carries: Vec<GeoPoint>,
    pub com: [ExprId; 2],
}

#[derive(Debug, Clone)]
pub struct GeoJoint {
    pub label: String,
    /// The point's name in the equations, when it has a letter of the paper (`A1`).
    pub letter: Option<String>,
    pub at: [ExprId; 2],
    pub on_ground: bool,
    pub prismatic: bool,
    pub actuated: bool,
    /// For a prismatic joint: where its body's frame is (the slide is drawn to it).
    pub slides_to: Option<[ExprId; 2]>,
}

/// Everything to draw, symbolic.
#[derive(Debug, Clone)]
pub struct Geometry {
    pub bodies: Vec<GeoBody>,
    pub joints: Vec<GeoJoint>,
    pub cuts: Vec<GeoPoint>,
    /// Per cut joint: its point's letter of the paper (`E`), if any.
    pub cut_letters: Vec<Option<String>>,
    pub tasks: Vec<GeoPoint>,
    pub projected: bool,
}

fn xy(p: [ExprId; 3]) -> [ExprId; 2] {
    [p[0], p[1]]
}

fn point_on(
    arena: &mut Arena,
    model: &Model,
    body: usize,
    local: &model_spec::Vec3,
) -> [ExprId; 2] {
    let l = crate::mechanics::kinematics::vec3(arena, local);
    xy(model.tree.point(arena, body, &l))
}

/// The symbolic geometry of `model`.
pub fn geometry(model: &mut Model) -> Geometry {
    let linkage = model.linkage.clone();
    let tree = model.tree.clone();
    let mut arena = std::mem::take(&mut model.arena);
    let mut bodies = Vec::new();
    for (b, body) in linkage.bodies.iter().enumerate() {
        let mut carries = Vec::new();
        for (j, joint) in linkage.joints.iter().enumerate() {
            if joint.parent == BodyRef::Body(b) {
                carries.push(GeoPoint {
                    label: joint.coordinate.clone(),
                    at: xy(tree.joint_frames[j].position),
                });
            }
        }
        for (name, local) in &body.points {
            let at = point_on(&mut arena, model, b, local);
            carries.push(GeoPoint {
                label: format!("{}.{name}", body.name),
                at,
            });
        }
        for c in &linkage.closures {
            for end in [&c.a, &c.b] {
                if end.body == b && end.point.is_none() {
                    let at = point_on(&mut arena, model, b, &end.position);
                    carries.push(GeoPoint {
                        label: format!("{} ({})", c.name, body.name),
                        at,
                    });
                }
            }
        }
        let com = point_on(&mut arena, model, b, &body.com);
        bodies.push(GeoBody {
            name: body.name.clone(),
            origin: xy(tree.bodies[b].position),
            carries,
            com,
        });
    }
    let paper = super::points::is_paper_model(model);
    let names = super::points::points(model);
    let letter = |p: &super::points::PointName| paper.then(|| p.label.clone());
    let joints = linkage
        .joints
        .iter()
        .enumerate()
        .map(|(j, joint)| GeoJoint {
            label: joint.coordinate.clone(),
            letter: letter(&names.joints[j]),
            at: xy(tree.joint_frames[j].position),
            on_ground: joint.parent == BodyRef::Ground,
            prismatic: joint.joint_type == JointType::Prismatic,
            actuated: joint.actuated,
            slides_to: (joint.joint_type == JointType::Prismatic)
                .then(|| xy(tree.bodies[joint.child].position)),
        })
        .collect();
    let cuts = linkage
        .closures
        .iter()
        .map(|c| GeoPoint {
            label: c.name.clone(),
            at: point_on(&mut arena, model, c.a.body, &c.a.position),
        })
        .collect();
    let tasks = linkage
        .task_points
        .iter()
        .map(|t| GeoPoint {
            label: t.name.clone(),
            at: point_on(&mut arena, model, t.at.body, &t.at.position),
        })
        .collect();
    model.arena = arena;
    let mut cut_letters: Vec<Option<String>> = names.closures.iter().map(letter).collect();
    // Cut joints pinning one point (the paper's foot and heel) name it once.
    for k in 1..cut_letters.len() {
        if cut_letters[..k].contains(&cut_letters[k]) {
            cut_letters[k] = None;
        }
    }
    Geometry {
        bodies,
        joints,
        cuts,
        cut_letters,
        tasks,
        projected: linkage.kind == Kind::Spatial,
    }
}

/// A drawn line (SVG coordinates).
#[derive(Debug, Clone)]
pub struct Line {
    pub x1: String,
    pub y1: String,
    pub x2: String,
    pub y2: String,
    pub class: &'static str,
}

#[derive(Debug, Clone)]
pub struct Circle {
    pub cx: String,
    pub cy: String,
    pub r: String,
    pub class: &'static str,
}

#[derive(Debug, Clone)]
pub struct Label {
    pub x: String,
    pub y: String,
    pub text: String,
    pub class: &'static str,
}

#[derive(Debug, Clone)]
pub struct Polygon {
    pub points: String,
    pub class: &'static str,
}

/// A numeric drawing ready for the template.
#[derive(Debug, Clone, askama::Template)]
#[template(path = "mechanism.svg", escape = "none")]
pub struct Drawing {
    pub title: String,
    pub caption: String,
    pub width: String,
    pub height: String,
    pub caption_y: String,
    pub lines: Vec<Line>,
    pub circles: Vec<Circle>,
    pub polygons: Vec<Polygon>,
    pub labels: Vec<Label>,
}

/// Escapes text for SVG.
pub fn xml_text(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn num(v: f64) -> String {
    let r = (v * 10.0).round() / 10.0;
    let s = format!("{r:.1}");
    if s == "-0.0" { "0.0".into() } else { s }
}

/// Lays out `geometry` evaluated by `at` (world x, y in m) into an SVG of at most 760×560 px.
pub fn draw(
    geometry: &Geometry,
    at: &dyn Fn([ExprId; 2]) -> Option<[f64; 2]>,
    title: &str,
    caption: &str,
) -> Option<Drawing> {
    let mut all: Vec<[f64; 2]> = Vec::new();
    let mut eval = |p: [ExprId; 2]| -> Option<[f64; 2]> {
        let v = at(p)?;
        if !(v[0].is_finite() && v[1].is_finite()) {
            return None;
        }
        all.push(v);
        Some(v)
    };
    struct B {
        name: String,
        origin: [f64; 2],
        carries: Vec<(String, [f64; 2])>,
        com: [f64; 2],
    }
    let mut bodies = Vec::new();
    for b in &geometry.bodies {
        let origin = eval(b.origin)?;
        let mut carries = Vec::new();
        for c in &b.carries {
            carries.push((c.label.clone(), eval(c.at)?));
        }
        let com = eval(b.com)?;
        bodies.push(B {
            name: b.name.clone(),
            origin,
            carries,
            com,
        });
    }
    let mut joints = Vec::new();
    for j in &geometry.joints {
        let slide = match j.slides_to {
            Some(s) => Some(eval(s)?),
            None => None,
        };
        joints.push((j, eval(j.at)?, slide));
    }
    let mut cuts = Vec::new();
    for c in &geometry.cuts {
        cuts.push((c.label.clone(), eval(c.at)?));
    }
    let mut tasks = Vec::new();
    for t in &geometry.tasks {
        tasks.push((t.label.clone(), eval(t.at)?));
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &all {
        for d in 0..2 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let span = [(hi[0] - lo[0]).max(1e-3), (hi[1] - lo[1]).max(1e-3)];
    let margin = 70.0;
    let scale = (600.0 / span[0]).min(400.0 / span[1]);
    let width = span[0] * scale + 2.0 * margin;
    let height = span[1] * scale + 2.0 * margin + 30.0;
    let px = |p: [f64; 2]| -> (f64, f64) {
        (
            margin + (p[0] - lo[0]) * scale,
            margin + (hi[1] - p[1]) * scale,
        )
    };
    let mut lines = Vec::new();
    let mut circles = Vec::new();
    let mut polygons = Vec::new();
    let mut labels = Vec::new();
    let mut requests: Vec<Request> = Vec::new();
    let mut label = |anchor: Anchor, text: &str, class: &'static str| {
        requests.push(Request {
            anchor,
            text: text.to_string(),
            class,
        });
    };
    for b in &bodies {
        let (ox, oy) = px(b.origin);
        // (length, from, to) of the body's longest segment.
        type Segment = (f64, (f64, f64), (f64, f64));
        let mut longest: Option<Segment> = None;
        let mut drawn: Vec<(String, String)> = Vec::new();
        for (_, p) in &b.carries {
            let (x, y) = px(*p);
            // A child joint and a named point often coincide (the tip): one line.
            let key = (num(x), num(y));
            if drawn.contains(&key) {
                continue;
            }
            drawn.push(key);
            lines.push(Line {
                x1: num(ox),
                y1: num(oy),
                x2: num(x),
                y2: num(y),
                class: "link",
            });
            let len = ((x - ox).powi(2) + (y - oy).powi(2)).sqrt();
            if longest.is_none_or(|l| len > l.0) {
                longest = Some((len, (ox, oy), (x, y)));
            }
        }
        match longest {
            Some((len, (x1, y1), (x2, y2))) if len > 1.0 => {
                // Name the link beside the middle of its longest segment.
                label(Anchor::Segment((x1, y1), (x2, y2)), &b.name, "body");
            }
            _ => {
                // A body with nothing to reach (a slider): a block at its frame.
                polygons.push(Polygon {
                    points: format!(
                        "{},{} {},{} {},{} {},{}",
                        num(ox - 16.0),
                        num(oy - 10.0),
                        num(ox + 16.0),
                        num(oy - 10.0),
                        num(ox + 16.0),
                        num(oy + 10.0),
                        num(ox - 16.0),
                        num(oy + 10.0)
                    ),
                    class: "block",
                });
                label(Anchor::Point(ox, oy, 18.0), &b.name, "body");
            }
        }
        let (cx, cy) = px(b.com);
        circles.push(Circle {
            cx: num(cx),
            cy: num(cy),
            r: "3.0".into(),
            class: "com",
        });
        for (name, p) in &b.carries {
            if name.contains('.') {
                let (x, y) = px(*p);
                circles.push(Circle {
                    cx: num(x),
                    cy: num(y),
                    r: "2.5".into(),
                    class: "point",
                });
                label(Anchor::Point(x, y, 6.0), name, "point");
            }
        }
    }
    for (j, p, slide) in &joints {
        let (x, y) = px(*p);
        if let Some(s) = slide {
            let (sx, sy) = px(*s);
            lines.push(Line {
                x1: num(x),
                y1: num(y),
                x2: num(sx),
                y2: num(sy),
                class: "slide",
            });
        }
        if j.on_ground {
            polygons.push(Polygon {
                points: format!(
                    "{},{} {},{} {},{}",
                    num(x),
                    num(y),
                    num(x - 10.0),
                    num(y + 16.0),
                    num(x + 10.0),
                    num(y + 16.0)
                ),
                class: "ground",
            });
            lines.push(Line {
                x1: num(x - 16.0),
                y1: num(y + 16.0),
                x2: num(x + 16.0),
                y2: num(y + 16.0),
                class: "ground",
            });
        }
        circles.push(Circle {
            cx: num(x),
            cy: num(y),
            r: if j.prismatic { "4.0" } else { "6.0" }.into(),
            class: if j.actuated { "actuated" } else { "joint" },
        });
        let text = match (&j.letter, j.actuated) {
            (Some(l), true) => format!("{} ({l}, actuated)", j.label),
            (Some(l), false) => format!("{} ({l})", j.label),
            (None, true) => format!("{} (actuated)", j.label),
            (None, false) => j.label.clone(),
        };
        label(Anchor::Point(x, y, 10.0), &text, "joint");
    }
    for (k, (name, p)) in cuts.iter().enumerate() {
        let (x, y) = px(*p);
        if let Some(letter) = geometry.cut_letters.get(k).cloned().flatten() {
            label(Anchor::Point(x, y, 12.0), &letter, "letter");
        }
        for r in ["9.0", "5.0"] {
            circles.push(Circle {
                cx: num(x),
                cy: num(y),
                r: r.into(),
                class: "cut",
            });
        }
        label(
            Anchor::Point(x, y, 12.0),
            &format!("cut joint {name}"),
            "cut",
        );
    }
    for (name, p) in &tasks {
        let (x, y) = px(*p);
        polygons.push(Polygon {
            points: format!(
                "{},{} {},{} {},{} {},{}",
                num(x - 5.0),
                num(y - 5.0),
                num(x + 5.0),
                num(y - 5.0),
                num(x + 5.0),
                num(y + 5.0),
                num(x - 5.0),
                num(y + 5.0)
            ),
            class: "task",
        });
        label(
            Anchor::Point(x, y, 8.0),
            &format!("task point {name}"),
            "task",
        );
    }
    // Place the labels: joints and named points first (nearest their anchors), bodies last.
    let rank = |c: &str| match c {
        "letter" => 0,
        "joint" => 1,
        "cut" => 2,
        "task" => 3,
        "point" => 4,
        _ => 5,
    };
    requests.sort_by_key(|r| rank(r.class));
    let segments: Vec<Segment> = lines
        .iter()
        .filter(|l| l.class == "link" || l.class == "slide")
        .map(|l| {
            let v = |s: &str| s.parse::<f64>().unwrap_or(0.0);
            ((v(&l.x1), v(&l.y1)), (v(&l.x2), v(&l.y2)))
        })
        .collect();
    let markers: Vec<TextBox> = circles
        .iter()
        .filter(|c| c.class != "com" && c.class != "point")
        .map(|c| {
            let v = |s: &str| s.parse::<f64>().unwrap_or(0.0);
            let (x, y, r) = (v(&c.cx), v(&c.cy), v(&c.r));
            TextBox {
                x0: x - r,
                y0: y - r,
                x1: x + r,
                y1: y + r,
            }
        })
        .collect();
    // Ground bases, task squares and slider blocks are obstacles too (their bounding boxes).
    let mut markers = markers;
    for p in &polygons {
        let (mut lo, mut hi) = (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for pair in p.points.split(' ') {
            if let Some((x, y)) = pair.split_once(',')
                && let (Ok(x), Ok(y)) = (x.parse::<f64>(), y.parse::<f64>())
            {
                lo = (lo.0.min(x), lo.1.min(y));
                hi = (hi.0.max(x), hi.1.max(y));
            }
        }
        if lo.0.is_finite() {
            // The ground line under a base reaches 6 px beyond its triangle, whose apex is
            // under the joint's circle (already an obstacle).
            let (wide, apex) = if p.class == "ground" {
                (6.0, 6.0)
            } else {
                (0.0, 0.0)
            };
            markers.push(TextBox {
                x0: lo.0 - wide,
                y0: lo.1 + apex,
                x1: hi.0 + wide,
                y1: hi.1,
            });
        }
    }
    let mut placed: Vec<TextBox> = Vec::new();
    let (mut right, mut bottom) = (width, height);
    for r in &requests {
        let (x, y) = place(&r.anchor, &r.text, &placed, &segments, &markers);
        let b = text_box(x, y, &r.text);
        right = right.max(b.x1 + 10.0);
        bottom = bottom.max(b.y1 + 40.0);
        placed.push(b);
        labels.push(Label {
            x: num(x),
            y: num(y),
            text: xml_text(&r.text),
            class: r.class,
        });
    }
    let caption = if geometry.projected {
        format!("{caption} (projected onto the x-y plane)")
    } else {
        caption.to_string()
    };
    Some(Drawing {
        title: xml_text(title),
        caption: xml_text(&caption),
        width: num(right),
        height: num(bottom),
        caption_y: num(bottom - 12.0),
        lines,
        circles,
        polygons,
        labels,
    })
}

/// Where a label goes: beside a point (keeping `gap` px from it, more than the marker drawn
/// there plus the 2 px clearance) or beside a segment's middle.
enum Anchor {
    Point(f64, f64, f64),
    Segment((f64, f64), (f64, f64)),
}

struct Request {
    anchor: Anchor,
    text: String,
    class: &'static str,
}

type Segment = ((f64, f64), (f64, f64));

/// A label's text box in SVG coordinates.
#[derive(Debug, Clone, Copy)]
pub struct TextBox {
    pub x0: f64,
    pub y0: f64,
    pub x1: f64,
    pub y1: f64,
}

/// Width of one character of the 12 px sans-serif labels: a generous estimate (most glyphs are
/// narrower), so that boxes that do not meet here do not meet on screen.
pub const CHAR_WIDTH: f64 = 7.0;
/// Height of a label above and below its baseline.
pub const ASCENT: f64 = 10.0;
pub const DESCENT: f64 = 3.0;

/// The box of `text` written with its baseline starting at (x, y).
pub fn text_box(x: f64, y: f64, text: &str) -> TextBox {
    TextBox {
        x0: x,
        y0: y - ASCENT,
        x1: x + CHAR_WIDTH * text.chars().count() as f64,
        y1: y + DESCENT,
    }
}

impl TextBox {
    pub fn overlaps(&self, o: &TextBox) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }

    fn grown(&self, by: f64) -> TextBox {
        TextBox {
            x0: self.x0 - by,
            y0: self.y0 - by,
            x1: self.x1 + by,
            y1: self.y1 + by,
        }
    }

    /// Whether the segment a–b passes through the box (Liang–Barsky clipping).
    pub fn meets_segment(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for (p, q) in [
            (-dx, a.0 - self.x0),
            (dx, self.x1 - a.0),
            (-dy, a.1 - self.y0),
            (dy, self.y1 - a.1),
        ] {
            if p == 0.0 {
                if q < 0.0 {
                    return false;
                }
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
                if t0 > t1 {
                    return false;
                }
            }
        }
        true
    }
}

/// The baseline start of a label: the first candidate, ring by ring outwards from the anchor,
/// whose box (with a 2 px clearance) meets no placed label, link or joint marker and stays
/// right of and below the canvas's top-left corner; failing all, the candidate meeting fewest.
fn place(
    anchor: &Anchor,
    text: &str,
    placed: &[TextBox],
    segments: &[Segment],
    markers: &[TextBox],
) -> (f64, f64) {
    let w = CHAR_WIDTH * text.chars().count() as f64;
    let h = ASCENT + DESCENT;
    // Candidate box centres: along the segment on both sides, then (or for a point) rings
    // around the point, wider and wider: the canvas grows to the right and down, so one is
    // eventually free.
    let mut centres: Vec<(f64, f64)> = Vec::new();
    let around = |centres: &mut Vec<(f64, f64)>, x: f64, y: f64, gap: f64| {
        for ring in 0..30 {
            let extra = 12.0 * ring as f64;
            let (rx, ry) = (gap + extra + w / 2.0, gap + extra + h / 2.0);
            for (cx, cy) in [
                (1.0, -0.6),
                (1.0, 0.6),
                (0.0, -1.0),
                (0.0, 1.0),
                (-1.0, -0.6),
                (-1.0, 0.6),
                (1.0, 0.0),
                (-1.0, 0.0),
            ] {
                centres.push((x + cx * rx, y + cy * ry));
            }
        }
    };
    match anchor {
        Anchor::Point(x, y, gap) => around(&mut centres, *x, *y, *gap),
        Anchor::Segment((x1, y1), (x2, y2)) => {
            let len = (x2 - x1).hypot(y2 - y1).max(1e-9);
            let (nx, ny) = (-(y2 - y1) / len, (x2 - x1) / len);
            for ring in 0..6 {
                // Clear the line by half the box's extent along the normal.
                let reach = 8.0 + 12.0 * ring as f64 + 0.5 * (w * nx.abs() + h * ny.abs());
                for t in [0.5, 0.35, 0.65, 0.2, 0.8] {
                    let (mx, my) = (x1 + t * (x2 - x1), y1 + t * (y2 - y1));
                    for side in [1.0, -1.0] {
                        centres.push((mx + side * reach * nx, my + side * reach * ny));
                    }
                }
            }
            around(&mut centres, (x1 + x2) / 2.0, (y1 + y2) / 2.0, 20.0);
        }
    }
    let mut best: Option<((f64, f64), usize)> = None;
    for (cx, cy) in centres {
        let (x, y) = (cx - w / 2.0, cy + h / 2.0 - DESCENT);
        let b = text_box(x, y, text);
        if b.x0 < 2.0 || b.y0 < 2.0 {
            continue;
        }
        let c = b.grown(2.0);
        let hits = placed.iter().filter(|p| p.overlaps(&c)).count()
            + markers.iter().filter(|m| m.overlaps(&c)).count()
            + segments
                .iter()
                .filter(|(a, e)| c.meets_segment(*a, *e))
                .count();
        if hits == 0 {
            return (x, y);
        }
        if best.is_none_or(|(_, n)| hits < n) {
            best = Some(((x, y), hits));
        }
    }
    best.map(|(p, _)| p).unwrap_or((2.0, 14.0))
}
