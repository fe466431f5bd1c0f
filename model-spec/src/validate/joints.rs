//! Joints one by one: coordinate and joint names, the bodies they connect, origin and fixed
//! rotation of the joint frame, the motion axis (planar revolute: z; otherwise non-zero,
//! normalised), and limits. The tree they form together is checked by `tree`.

use super::Cx;
use super::bodies::BodyIndex;
use super::names::{Namespace, check_identifier};
use super::tree::Edge;
use crate::diagnostic::{Problem, Problems};
use crate::document::{RawJoint, Vector};
use crate::expr::Expr;
use crate::linkage::{BodyRef, Joint, JointType, Kind};
use std::collections::BTreeMap;

pub(crate) struct CheckedJoints {
    /// One per raw joint, in spec order (placeholders where a field was invalid).
    pub joints: Vec<Joint>,
    pub edges: Vec<Edge>,
}

pub(crate) fn check(
    cx: &Cx,
    raw: &[RawJoint],
    bodies: &BodyIndex,
    problems: &mut Problems,
) -> CheckedJoints {
    let mut coordinates = Namespace::default();
    // Effective joint names, and whether each was written explicitly.
    let mut joint_names: BTreeMap<String, bool> = BTreeMap::new();
    let mut names_ns = Namespace::default();
    let mut out = CheckedJoints {
        joints: Vec::with_capacity(raw.len()),
        edges: Vec::with_capacity(raw.len()),
    };
    for j in raw {
        let coordinate = j
            .coordinate
            .as_ref()
            .map(|c| c.value.clone())
            .unwrap_or_default();
        if let Some(c) = &j.coordinate
            && check_identifier(c, "coordinate name", problems)
        {
            coordinates.declare(c, "coordinate", problems);
            if cx.env.is_declared(&c.value) {
                problems.push(
                    Problem::new(
                        c.span.clone(),
                        format!("coordinate `{}` has the name of a parameter", c.value),
                        "already a parameter",
                    )
                    .note("generated code names both; give them different names"),
                );
            }
        }
        // The joint's name: `name`, or the coordinate. Two joints sharing a coordinate are
        // reported once, as a duplicate coordinate.
        let name_sp = j.name.as_ref().or(j.coordinate.as_ref());
        let name = name_sp.map(|n| n.value.clone()).unwrap_or_default();
        if let Some(n) = &j.name {
            check_identifier(n, "joint name", problems);
        }
        if let Some(n) = name_sp {
            let explicit = j.name.is_some();
            match joint_names.get(&n.value) {
                Some(&earlier_explicit) if explicit || earlier_explicit => {
                    names_ns.declare(n, "joint", problems);
                }
                Some(_) => {}
                None => {
                    joint_names.insert(n.value.clone(), explicit);
                    names_ns.declare(n, "joint", problems);
                }
            }
        }
        let what = format!("joint `{name}`");

        let parent = j
            .parent
            .as_ref()
            .and_then(|p| bodies.resolve(p, true, "", problems));
        let child = j.child.as_ref().and_then(|c| {
            bodies.body(
                c,
                "a joint's child is the body it moves; the ground never moves",
                problems,
            )
        });
        let joint_type = j
            .joint_type
            .as_ref()
            .map(|t| t.value)
            .unwrap_or(JointType::Revolute);
        let origin = cx
            .vector_or_zero(j.origin.as_ref(), &format!("`origin` of {what}"), problems)
            .0;
        let rotation = rotation(cx, j, &what, problems);
        let axis = axis(cx, j, joint_type, &what, problems);
        let limits = j.limits.as_ref().and_then(|l| {
            if l.min.value < l.max.value {
                Some((l.min.value, l.max.value))
            } else {
                problems.push(Problem::new(
                    l.span.clone(),
                    format!(
                        "limits of {what} are empty: min {} is not below max {}",
                        l.min.value, l.max.value
                    ),
                    "expected `[min, max]` with min < max",
                ));
                None
            }
        });
        let drive = super::drives::check(cx, j, &what, problems);
        let header = j.header.clone();
        out.edges.push(Edge {
            parent,
            child,
            name: name.clone(),
            parent_span: j
                .parent
                .as_ref()
                .map(|p| p.span.clone())
                .unwrap_or(header.clone()),
            child_span: j
                .child
                .as_ref()
                .map(|c| c.span.clone())
                .unwrap_or(header.clone()),
            header,
        });
        out.joints.push(Joint {
            name,
            coordinate,
            joint_type,
            parent: parent.unwrap_or(BodyRef::Ground),
            child: child.unwrap_or(0),
            origin,
            rotation,
            axis,
            actuated: j.actuated.as_ref().is_some_and(|a| a.value),
            limits,
            drive,
        });
    }
    out
}

/// The fixed rotation `[rx, ry, rz]`: planar specs write `angle` (rz), spatial ones `rpy`.
fn rotation(cx: &Cx, j: &RawJoint, what: &str, problems: &mut Problems) -> [Expr; 3] {
    let zero = || [Expr::Num(0.0), Expr::Num(0.0), Expr::Num(0.0)];
    match cx.kind {
        Some(Kind::Planar) => {
            if let Some(span) = j.keys.span("rpy") {
                problems.push(Problem::new(
                    span,
                    format!("`rpy` of {what}: a planar joint takes `angle` (about z)"),
                    "only for spatial specs",
                ));
            }
            let mut r = zero();
            if let Some(a) = &j.angle {
                r[2] = cx.scalar(a, &format!("`angle` of {what}"), problems).0;
            }
            r
        }
        Some(Kind::Spatial) => {
            if let Some(span) = j.keys.span("angle") {
                problems.push(Problem::new(
                    span,
                    format!("`angle` of {what}: a spatial joint takes `rpy = [rx, ry, rz]`"),
                    "only for planar specs",
                ));
            }
            cx.vector_or_zero(j.rpy.as_ref(), &format!("`rpy` of {what}"), problems)
                .0
        }
        None => zero(),
    }
}

/// Axis components are constants: the generated code treats the axis as fixed.
pub(crate) fn constant_components(
    v: &Vector,
    what: &str,
    problems: &mut Problems,
) -> Option<Vec<f64>> {
    let mut out = Vec::with_capacity(v.items.len());
    let mut ok = true;
    for item in &v.items {
        if let Some(r) = item.names.first() {
            problems.push(Problem::new(
                r.span.clone(),
                format!(
                    "the axis of {what} must be constant, but refers to `{}`",
                    r.name
                ),
                "parameters are not allowed in an axis",
            ));
            ok = false;
            continue;
        }
        let x = item.expr.eval(&BTreeMap::new());
        if !x.is_finite() {
            problems.push(Problem::new(
                item.span.clone(),
                format!("the axis of {what} has a non-finite component ({x})"),
                "not a finite number",
            ));
            ok = false;
        }
        out.push(x);
    }
    ok.then_some(out)
}

/// A unit axis; an axis already of unit length (to rounding) is kept bit for bit, so that a
/// written-back spec reads back identical.
pub(crate) fn normalise(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if n.is_nan() || n <= 1e-12 || !n.is_finite() {
        return None;
    }
    if (n - 1.0).abs() <= 4.0 * f64::EPSILON {
        return Some(v);
    }
    Some(v.map(|c| c / n))
}

fn axis(cx: &Cx, j: &RawJoint, jt: JointType, what: &str, problems: &mut Problems) -> [f64; 3] {
    let z = [0.0, 0.0, 1.0];
    let zero_axis = |span, problems: &mut Problems| {
        problems.push(Problem::new(
            span,
            format!("the axis of {what} is zero"),
            "an axis needs a direction",
        ));
    };
    match (cx.kind, jt) {
        (None, _) => z,
        (Some(Kind::Planar), JointType::Revolute) => {
            let Some(v) = &j.axis else { return z };
            let Some(c) = constant_components(v, what, problems) else {
                return z;
            };
            if c.len() == 3 && c[0] == 0.0 && c[1] == 0.0 && c[2] > 0.0 {
                return z;
            }
            if c.iter().all(|x| *x == 0.0) {
                zero_axis(v.span.clone(), problems);
                return z;
            }
            problems.push(
                Problem::new(
                    v.span.clone(),
                    format!("{what} is a planar revolute joint, so its axis must be z"),
                    "expected [0, 0, 1] (or no `axis`)",
                )
                .note("planar mechanisms rotate about the z axis, normal to the x–y plane"),
            );
            z
        }
        (Some(Kind::Planar), JointType::Prismatic) => {
            let Some(v) = &j.axis else {
                return [1.0, 0.0, 0.0];
            };
            let Some(c) = constant_components(v, what, problems) else {
                return [1.0, 0.0, 0.0];
            };
            if c.len() != 2 {
                problems.push(Problem::new(
                    v.span.clone(),
                    format!("the axis of {what} has {} components, expected 2", c.len()),
                    "a planar prismatic axis is [ax, ay]",
                ));
                return [1.0, 0.0, 0.0];
            }
            match normalise([c[0], c[1], 0.0]) {
                Some(a) => a,
                None => {
                    zero_axis(v.span.clone(), problems);
                    [1.0, 0.0, 0.0]
                }
            }
        }
        (Some(Kind::Spatial), _) => {
            let Some(v) = &j.axis else {
                problems.push(Problem::new(
                    j.header.clone(),
                    format!("missing `axis` in {what}"),
                    "a spatial joint needs `axis = [x, y, z]`",
                ));
                return z;
            };
            let Some(c) = constant_components(v, what, problems) else {
                return z;
            };
            if c.len() != 3 {
                problems.push(Problem::new(
                    v.span.clone(),
                    format!("the axis of {what} has {} components, expected 3", c.len()),
                    "a spatial spec takes [x, y, z]",
                ));
                return z;
            }
            match normalise([c[0], c[1], c[2]]) {
                Some(a) => a,
                None => {
                    zero_axis(v.span.clone(), problems);
                    z
                }
            }
        }
    }
}
