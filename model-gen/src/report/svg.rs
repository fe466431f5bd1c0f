//! The mechanism drawn at its reference pose (`mechanism.svg`): links as lines from each body's
//! joint to the points it carries, joints as circles named by their coordinate (ground pivots
//! with a base), cut joints as double circles named by their closure, task points as squares,
//! centroids as dots. Positions are the model's own symbolic kinematics evaluated at the pose;
//! spatial specs are drawn projected onto the x–y plane.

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
    let joints = linkage
        .joints
        .iter()
        .enumerate()
        .map(|(j, joint)| GeoJoint {
            label: joint.coordinate.clone(),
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
    Geometry {
        bodies,
        joints,
        cuts,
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
    let mut placed: Vec<(f64, f64)> = Vec::new();
    let mut right = width;
    let mut bottom = height;
    let mut label = |x: f64, y: f64, text: &str, class: &'static str| {
        // Coincident points (a cut joint, its two ends, a task point) would print their names
        // on top of each other: stack them instead.
        let mut y = y;
        while placed
            .iter()
            .any(|(px, py)| (px - x).abs() < 60.0 && (py - y).abs() < 13.0)
        {
            y += 14.0;
        }
        placed.push((x, y));
        // About 7 px per character at 12 px: grow the canvas to hold the text.
        right = right.max(x + 7.0 * text.chars().count() as f64 + 10.0);
        bottom = bottom.max(y + 40.0);
        labels.push(Label {
            x: num(x),
            y: num(y),
            text: xml_text(text),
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
                let (mx, my) = ((x1 + x2) / 2.0, (y1 + y2) / 2.0);
                let (nx, ny) = (-(y2 - y1) / len, (x2 - x1) / len);
                label(mx + 14.0 * nx, my + 14.0 * ny + 4.0, &b.name, "body");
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
                label(ox - 16.0, oy - 16.0, &b.name, "body");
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
                label(x + 8.0, y + 16.0, name, "point");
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
        let text = if j.actuated {
            format!("{} (actuated)", j.label)
        } else {
            j.label.clone()
        };
        label(x + 10.0, y - 10.0, &text, "joint");
    }
    for (name, p) in &cuts {
        let (x, y) = px(*p);
        for r in ["9.0", "5.0"] {
            circles.push(Circle {
                cx: num(x),
                cy: num(y),
                r: r.into(),
                class: "cut",
            });
        }
        label(x + 12.0, y + 4.0, &format!("cut joint {name}"), "cut");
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
        label(x - 12.0, y - 12.0, &format!("task point {name}"), "task");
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
