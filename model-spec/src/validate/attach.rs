//! What hangs on the tree: loop closures (two points on two bodies of different branches, so
//! that each closes a loop), task points and sensor mounts.

use super::Cx;
use super::bodies::BodyIndex;
use super::names::{Namespace, check_identifier};
use super::tree::Tree;
use crate::diagnostic::{Problem, Problems};
use crate::document::{RawBodyPoint, RawClosure, RawSensor, RawTaskPoint, Sp};
use crate::expr::Expr;
use crate::linkage::{AssemblyMode, BodyPoint, Closure, Sensor, TaskPoint};

/// Resolves `{ body, point | position }`; `what` is e.g. "point `a` of closure `foot`".
fn body_point(
    cx: &Cx,
    raw: &RawBodyPoint,
    bodies: &BodyIndex,
    what: &str,
    problems: &mut Problems,
) -> Option<BodyPoint> {
    let body = raw.body.as_ref().and_then(|b| {
        bodies.body(
            b,
            "points are taken on bodies; attach to the ground with a joint instead",
            problems,
        )
    });
    let position = match (&raw.point, &raw.position) {
        (Some(p), _) => body.and_then(|b| bodies.point(b, p, problems)),
        (None, Some(v)) => Some(cx.vector(v, &format!("`position` of {what}"), problems).0),
        (None, None) => None,
    };
    Some(BodyPoint {
        body: body?,
        point: raw.point.as_ref().map(|p| p.value.clone()),
        position: position?,
    })
}

fn declare(name: &Option<Sp<String>>, ns: &mut Namespace, what: &str, problems: &mut Problems) {
    if let Some(n) = name
        && check_identifier(n, &format!("{what} name"), problems)
    {
        ns.declare(n, what, problems);
    }
}

pub(crate) fn closures(
    cx: &Cx,
    raw: &[RawClosure],
    bodies: &BodyIndex,
    tree: &Tree,
    problems: &mut Problems,
) -> Vec<Closure> {
    let mut names = Namespace::default();
    let mut out = Vec::with_capacity(raw.len());
    for c in raw {
        declare(&c.name, &mut names, "closure", problems);
        let name = c.name.as_ref().map(|n| n.value.clone()).unwrap_or_default();
        let a = c.a.as_ref().and_then(|p| {
            body_point(
                cx,
                p,
                bodies,
                &format!("point `a` of closure `{name}`"),
                problems,
            )
        });
        let b = c.b.as_ref().and_then(|p| {
            body_point(
                cx,
                p,
                bodies,
                &format!("point `b` of closure `{name}`"),
                problems,
            )
        });
        if let (Some(a), Some(b), Some(ra), Some(rb)) = (&a, &b, &c.a, &c.b) {
            let span_a = ra
                .body
                .as_ref()
                .map(|s| s.span.clone())
                .unwrap_or(ra.span.clone());
            let span_b = rb
                .body
                .as_ref()
                .map(|s| s.span.clone())
                .unwrap_or(rb.span.clone());
            if a.body == b.body {
                problems.push(
                    Problem::new(
                        span_b,
                        format!(
                            "closure `{name}` has both points on body `{}`",
                            bodies.name(a.body)
                        ),
                        "the same body as point `a`",
                    )
                    .related(span_a, "point `a`")
                    .note("a closure pins a point of one body to a point of another"),
                );
            } else if tree.grounded(a.body) && tree.grounded(b.body) {
                let (anc, desc, span_anc, span_desc) = if tree.is_ancestor(a.body, b.body) {
                    (a.body, b.body, span_a, span_b)
                } else if tree.is_ancestor(b.body, a.body) {
                    (b.body, a.body, span_b, span_a)
                } else {
                    (usize::MAX, 0, 0..0, 0..0)
                };
                if anc != usize::MAX {
                    problems.push(
                        Problem::new(
                            span_desc,
                            format!(
                                "closure `{name}` closes no loop: `{}` is an ancestor of `{}` in the joint tree",
                                bodies.name(anc),
                                bodies.name(desc)
                            ),
                            format!("`{}` hangs below `{}`", bodies.name(desc), bodies.name(anc)),
                        )
                        .related(span_anc, "on the same branch")
                        .note("a closure must join bodies on two different branches of the tree"),
                    );
                }
            }
        }
        out.push(Closure {
            name,
            a: a.unwrap_or_else(placeholder_point),
            b: b.unwrap_or_else(placeholder_point),
            assembly_mode: c
                .assembly_mode
                .as_ref()
                .map(|m| m.value)
                .unwrap_or(AssemblyMode::Positive),
        });
    }
    out
}

fn placeholder_point() -> BodyPoint {
    BodyPoint {
        body: 0,
        point: None,
        position: [Expr::Num(0.0), Expr::Num(0.0), Expr::Num(0.0)],
    }
}

pub(crate) fn task_points(
    cx: &Cx,
    raw: &[RawTaskPoint],
    bodies: &BodyIndex,
    problems: &mut Problems,
) -> Vec<TaskPoint> {
    let mut names = Namespace::default();
    raw.iter()
        .map(|t| {
            declare(&t.name, &mut names, "task point", problems);
            let name = t.name.as_ref().map(|n| n.value.clone()).unwrap_or_default();
            let at = body_point(cx, &t.at, bodies, &format!("task point `{name}`"), problems);
            TaskPoint {
                name,
                at: at.unwrap_or_else(placeholder_point),
            }
        })
        .collect()
}

pub(crate) fn sensors(
    raw: &[RawSensor],
    bodies: &BodyIndex,
    problems: &mut Problems,
) -> Vec<Sensor> {
    let mut names = Namespace::default();
    raw.iter()
        .map(|s| {
            declare(&s.name, &mut names, "sensor", problems);
            let name = s.name.as_ref().map(|n| n.value.clone()).unwrap_or_default();
            let body = s.body.as_ref().and_then(|b| {
                bodies.body(
                    b,
                    "a sensor rides on a body; the ground does not move",
                    problems,
                )
            });
            let relative_to = match &s.relative_to {
                Some(r) if r.value == "ground" => None,
                Some(r) => {
                    let other = bodies.body(r, "", problems);
                    if other.is_some() && other == body {
                        problems.push(Problem::new(
                            r.span.clone(),
                            format!(
                                "sensor `{name}` measures body `{}` relative to itself",
                                r.value
                            ),
                            "the same body as `body`",
                        ));
                    }
                    other
                }
                None => None,
            };
            Sensor {
                name,
                kind: s
                    .kind
                    .as_ref()
                    .map(|k| k.value.clone())
                    .unwrap_or_else(|| "imu".into()),
                body: body.unwrap_or(0),
                relative_to,
            }
        })
        .collect()
}
