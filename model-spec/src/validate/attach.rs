//! What hangs on the tree: loop closures (two points on two bodies of different branches, so
//! that each closes a loop), task points (with one working mode per chain reaching them, when
//! given) and sensor mounts.

use super::Cx;
use super::bodies::BodyIndex;
use super::joints::{constant_components, normalise};
use super::names::{Namespace, check_identifier};
use super::tree::Tree;
use crate::diagnostic::{Problem, Problems};
use crate::document::{CutWord, RawBodyPoint, RawClosure, RawSensor, RawTaskPoint, Sp, Vector};
use crate::expr::Expr;
use crate::linkage::{
    AssemblyMode, BodyPoint, Closure, CutJoint, Kind, Sensor, TaskPoint, pinned_points,
};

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

/// The closures, and whether both points of every one resolved (otherwise a placeholder stands
/// in for each point that did not, and what depends on which points coincide is not checked).
pub(crate) fn closures(
    cx: &Cx,
    raw: &[RawClosure],
    bodies: &BodyIndex,
    tree: &Tree,
    problems: &mut Problems,
) -> (Vec<Closure>, bool) {
    let mut names = Namespace::default();
    let mut out = Vec::with_capacity(raw.len());
    let mut resolved = true;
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
        resolved &= a.is_some() && b.is_some();
        let joint = cut_joint(cx, c, &name, problems);
        out.push(Closure {
            name,
            a: a.unwrap_or_else(placeholder_point),
            b: b.unwrap_or_else(placeholder_point),
            assembly_mode: c
                .assembly_mode
                .as_ref()
                .map(|m| m.value)
                .unwrap_or(AssemblyMode::Positive),
            joint,
        });
    }
    (out, resolved)
}

/// The closure's cut joint: `joint` (default the pin or ball of the spec's kind) suited to the
/// spec's kind, with an `axis` in the tables of the ends that need one and in no other.
fn cut_joint(cx: &Cx, c: &RawClosure, name: &str, problems: &mut Problems) -> CutJoint {
    let Some(kind) = cx.kind else {
        return CutJoint::Pin;
    };
    let word = c.joint.as_ref().map(|w| w.value);
    let suits = match word {
        None => true,
        Some(CutWord::Pin | CutWord::Slot) => kind == Kind::Planar,
        Some(CutWord::Ball | CutWord::Revolute) => kind == Kind::Spatial,
    };
    if let (false, Some(w)) = (suits, &c.joint) {
        let (this, other, hint) = match kind {
            Kind::Planar => (
                "spatial",
                "planar",
                "a planar closure is `pin` (the default) or `slot`",
            ),
            Kind::Spatial => (
                "planar",
                "spatial",
                "a spatial closure is `ball` (the default) or `revolute`",
            ),
        };
        problems.push(Problem::new(
            w.span.clone(),
            format!("closure `{name}` is a {this} cut joint in a {other} spec"),
            hint,
        ));
        return CutJoint::Pin;
    }
    let word = word.unwrap_or(match kind {
        Kind::Planar => CutWord::Pin,
        Kind::Spatial => CutWord::Ball,
    });
    // Which ends take an axis: a slot's line is on b; a revolute's axis is on each body.
    let (needs, what) = match word {
        CutWord::Pin | CutWord::Ball => ([false, false], "a point-on-point joint has no axis"),
        CutWord::Slot => ([false, true], "a slot's line is on body `b`"),
        CutWord::Revolute => ([true, true], "each body carries the revolute's axis"),
    };
    let ends = [c.a.as_ref(), c.b.as_ref()];
    let mut axes = [[0.0, 0.0, 1.0]; 2];
    let mut ok = true;
    for (k, end) in ["a", "b"].iter().enumerate() {
        let Some(raw) = ends[k] else {
            ok = false;
            continue;
        };
        let label = format!("point `{end}` of closure `{name}`");
        match (&c.axes[k], needs[k]) {
            (Some(v), false) => {
                problems.push(
                    Problem::new(
                        v.span.clone(),
                        format!(
                            "{label} has an `axis`, which a `{}` closure does not use",
                            cut_name(word)
                        ),
                        "remove it",
                    )
                    .note(what),
                );
                ok = false;
            }
            (None, true) => {
                problems.push(
                    Problem::new(
                        raw.span.clone(),
                        format!("missing `axis` in {label}"),
                        match kind {
                            Kind::Planar => {
                                "the slot's direction, `axis = [ax, ay]` in body b's frame"
                            }
                            Kind::Spatial => {
                                "the revolute's axis, `axis = [x, y, z]` in this body's frame"
                            }
                        },
                    )
                    .note(what),
                );
                ok = false;
            }
            (Some(v), true) => match cut_axis(v, kind, &label, problems) {
                Some(a) => axes[k] = a,
                None => ok = false,
            },
            (None, false) => {}
        }
    }
    match word {
        _ if !ok => CutJoint::Pin,
        CutWord::Pin | CutWord::Ball => CutJoint::Pin,
        CutWord::Slot => CutJoint::Slot { axis: axes[1] },
        CutWord::Revolute => CutJoint::Revolute {
            axis_a: axes[0],
            axis_b: axes[1],
            normals_b: CutJoint::normals_of(axes[1]),
        },
    }
}

fn cut_name(word: CutWord) -> &'static str {
    match word {
        CutWord::Pin => "pin",
        CutWord::Ball => "ball",
        CutWord::Slot => "slot",
        CutWord::Revolute => "revolute",
    }
}

/// A closure end's `axis`: constant, 2 components in the plane (z = 0), 3 in space, non-zero;
/// normalised.
fn cut_axis(v: &Vector, kind: Kind, label: &str, problems: &mut Problems) -> Option<[f64; 3]> {
    let what = format!("the axis of {label}");
    let c = constant_components(v, label, problems)?;
    let n = match kind {
        Kind::Planar => 2,
        Kind::Spatial => 3,
    };
    if c.len() != n {
        problems.push(Problem::new(
            v.span.clone(),
            format!("{what} has {} components, expected {n}", c.len()),
            match kind {
                Kind::Planar => "a slot's axis is [ax, ay]",
                Kind::Spatial => "a spatial axis is [x, y, z]",
            },
        ));
        return None;
    }
    let full = [c[0], c[1], c.get(2).copied().unwrap_or(0.0)];
    let unit = normalise(full);
    if unit.is_none() {
        problems.push(Problem::new(
            v.span.clone(),
            format!("{what} is zero"),
            "an axis needs a direction",
        ));
    }
    unit
}

fn placeholder_point() -> BodyPoint {
    BodyPoint {
        body: 0,
        point: None,
        position: [Expr::Num(0.0), Expr::Num(0.0), Expr::Num(0.0)],
    }
}

/// `closures`: the resolved closures, `None` when some did not resolve (then which points
/// coincide is unknown and the working modes are not counted against the chains).
pub(crate) fn task_points(
    cx: &Cx,
    raw: &[RawTaskPoint],
    bodies: &BodyIndex,
    tree: &Tree,
    closures: Option<&[Closure]>,
    problems: &mut Problems,
) -> Vec<TaskPoint> {
    let mut names = Namespace::default();
    raw.iter()
        .map(|t| {
            declare(&t.name, &mut names, "task point", problems);
            let name = t.name.as_ref().map(|n| n.value.clone()).unwrap_or_default();
            let at = body_point(cx, &t.at, bodies, &format!("task point `{name}`"), problems);
            let working_modes = match (&t.working_modes, &at, closures) {
                (Some(modes), Some(at), Some(closures)) if !modes.value.is_empty() => {
                    let chains = pinned_points(closures, at);
                    check_working_modes(cx, &name, modes, &chains, bodies, tree, problems);
                    modes.value.clone()
                }
                (Some(modes), _, _) => modes.value.clone(),
                (None, _, _) => Vec::new(),
            };
            TaskPoint {
                name,
                at: at.unwrap_or_else(placeholder_point),
                working_modes,
            }
        })
        .collect()
}

/// A working mode is the sign of a planar two-joint chain's 2×2 Jacobian determinant: the list
/// needs a planar spec, one entry per chain reaching the point, and chains of two joints.
fn check_working_modes(
    cx: &Cx,
    name: &str,
    modes: &Sp<Vec<AssemblyMode>>,
    chains: &[BodyPoint],
    bodies: &BodyIndex,
    tree: &Tree,
    problems: &mut Problems,
) {
    let order = "the chains, in order: the task point's own body, then the bodies pinned to it \
                 through closures, in closure order";
    if cx.kind == Some(Kind::Spatial) {
        problems.push(
            Problem::new(
                modes.span.clone(),
                format!("task point `{name}` gives working modes in a spatial spec"),
                "working modes are defined for planar specs only",
            )
            .note("a working mode is the sign of a planar chain's 2×2 Jacobian determinant"),
        );
        return;
    }
    let through: Vec<String> = chains
        .iter()
        .map(|c| format!("`{}`", bodies.name(c.body)))
        .collect();
    if modes.value.len() != chains.len() {
        problems.push(
            Problem::new(
                modes.span.clone(),
                format!(
                    "task point `{name}` gives {} working mode{} but {} chain{} reach{} it",
                    modes.value.len(),
                    if modes.value.len() == 1 { "" } else { "s" },
                    chains.len(),
                    if chains.len() == 1 { "" } else { "s" },
                    if chains.len() == 1 { "es" } else { "" },
                ),
                "one working mode per chain",
            )
            .note(format!("{order}: {}", through.join(", "))),
        );
        return;
    }
    for chain in chains {
        if let Some(n) = tree.depth(chain.body)
            && n != 2
        {
            problems.push(
                Problem::new(
                    modes.span.clone(),
                    format!(
                        "task point `{name}`: the chain through `{}` has {n} joint{}, so it has \
                         no working mode",
                        bodies.name(chain.body),
                        if n == 1 { "" } else { "s" }
                    ),
                    "working modes need chains of two joints",
                )
                .note(
                    "a working mode is the sign of a two-joint chain's 2×2 Jacobian \
                     determinant det ∂P/∂(q_proximal, q_distal)",
                ),
            );
        }
    }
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
