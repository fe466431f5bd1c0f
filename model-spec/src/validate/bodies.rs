//! Bodies: names (unique, `ground` reserved), masses that are positive, centres of mass and
//! named points of the spec's dimension, and inertias that a real body can have. Also the
//! index that resolves body and point names for the rest of validation.

use super::Cx;
use super::inertia::{InertiaFault, check_tensor};
use super::names::{Namespace, check_identifier, unknown};
use super::tree::Node;
use crate::diagnostic::{Problem, Problems};
use crate::document::{RawBody, RawInertia, Sp, closest};
use crate::expr::Expr;
use crate::linkage::{Body, BodyRef, Inertia, Kind, Vec3};
use std::collections::BTreeMap;

/// Resolves body names (and the points on each body).
#[derive(Debug, Default)]
pub(crate) struct BodyIndex {
    by_name: BTreeMap<String, usize>,
    pub nodes: Vec<Node>,
    points: Vec<BTreeMap<String, Vec3>>,
}

impl BodyIndex {
    /// Resolves a body reference written in `role` ("parent", "child", ...). `ground` resolves
    /// when `allow_ground`, otherwise it is reported with `ground_hint`.
    pub fn resolve(
        &self,
        name: &Sp<String>,
        allow_ground: bool,
        ground_hint: &str,
        problems: &mut Problems,
    ) -> Option<BodyRef> {
        if name.value == "ground" {
            if allow_ground {
                return Some(BodyRef::Ground);
            }
            problems.push(Problem::new(
                name.span.clone(),
                format!("`ground` cannot be used here: {ground_hint}"),
                "the ground is not a body",
            ));
            return None;
        }
        match self.by_name.get(&name.value) {
            Some(&i) => Some(BodyRef::Body(i)),
            None => {
                problems.push(unknown(
                    name.span.clone(),
                    "body",
                    &name.value,
                    self.by_name.keys().map(String::as_str),
                ));
                None
            }
        }
    }

    /// Like [`BodyIndex::resolve`] for a place that needs a body, not the ground.
    pub fn body(&self, name: &Sp<String>, hint: &str, problems: &mut Problems) -> Option<usize> {
        match self.resolve(name, false, hint, problems)? {
            BodyRef::Body(i) => Some(i),
            BodyRef::Ground => None,
        }
    }

    pub fn name(&self, body: usize) -> &str {
        self.nodes.get(body).map(|n| n.name.as_str()).unwrap_or("?")
    }

    /// The named point `point` of `body`, or a report.
    pub fn point(&self, body: usize, point: &Sp<String>, problems: &mut Problems) -> Option<Vec3> {
        let points = self.points.get(body)?;
        match points.get(&point.value) {
            Some(p) => Some(p.clone()),
            None => {
                let body_name = self.name(body);
                let mut p = Problem::new(
                    point.span.clone(),
                    format!("body `{body_name}` has no point `{}`", point.value),
                    "no such point on this body",
                );
                p = match closest(&point.value, points.keys().map(String::as_str)) {
                    Some(c) => p.note(format!("did you mean `{c}`?")),
                    None if points.is_empty() => p.note(format!("`{body_name}` defines no points")),
                    None => {
                        let names: Vec<&str> = points.keys().map(String::as_str).collect();
                        p.note(format!("its points are: {}", names.join(", ")))
                    }
                };
                problems.push(p);
                None
            }
        }
    }
}

pub(crate) fn check(cx: &Cx, raw: &[RawBody], problems: &mut Problems) -> (Vec<Body>, BodyIndex) {
    let mut names = Namespace::default();
    let mut index = BodyIndex::default();
    let mut bodies = Vec::with_capacity(raw.len());
    // Bodies whose name is duplicated or reserved: references to the name cannot tell them
    // apart, so the tree does not blame them for a missing or extra parent joint (the name is
    // the problem, and it is reported).
    let mut count: BTreeMap<&str, usize> = BTreeMap::new();
    for b in raw {
        if let Some(n) = &b.name {
            *count.entry(n.value.as_str()).or_default() += 1;
        }
    }
    for (i, b) in raw.iter().enumerate() {
        let name = b.name.as_ref().map(|n| n.value.clone()).unwrap_or_default();
        let what = format!("body `{name}`");
        if let Some(n) = &b.name {
            if n.value == "ground" {
                problems.push(
                    Problem::new(
                        n.span.clone(),
                        "`ground` is reserved for the fixed world frame",
                        "cannot name a body",
                    )
                    .note("joints attach to it with `parent = \"ground\"`"),
                );
            } else if check_identifier(n, "body name", problems)
                && names.declare(n, "body", problems)
            {
                index.by_name.insert(n.value.clone(), i);
            }
        }
        index.nodes.push(Node {
            ambiguous: name == "ground" || count.get(name.as_str()).is_some_and(|c| *c > 1),
            name: name.clone(),
            span: b
                .name
                .as_ref()
                .map(|n| n.span.clone())
                .unwrap_or(b.header.clone()),
        });

        // `mass = 0` written as a number: a massless body (a U-joint's cross, a frame of a
        // URDF link without `<inertial>`), which must then have no inertia either.
        let massless = b
            .mass
            .as_ref()
            .is_some_and(|m| matches!(m.expr, Expr::Num(v) if v == 0.0));
        let mass = match &b.mass {
            Some(m) if massless => m.expr.clone(),
            Some(m) => {
                let (e, v) = cx.scalar(m, &format!("the mass of {what}"), problems);
                if let Some(v) = v
                    && v <= 0.0
                {
                    problems.push(Problem::new(
                        m.span.clone(),
                        format!("the mass of {what} must be positive, is {v}"),
                        "must be > 0 (at the parameter defaults)",
                    ));
                }
                e
            }
            None => Expr::Num(0.0),
        };
        let com = cx
            .vector_or_zero(b.com.as_ref(), &format!("`com` of {what}"), problems)
            .0;
        let inertia = inertia(cx, b, &what, problems);

        let mut points = BTreeMap::new();
        let mut point_names = Namespace::default();
        for (pname, v) in &b.points {
            if check_identifier(pname, "point name", problems) {
                point_names.declare(pname, "point", problems);
            }
            let (p, _) = cx.vector(v, &format!("point `{}` of {what}", pname.value), problems);
            points.insert(pname.value.clone(), p);
        }
        index.points.push(points.clone());
        bodies.push(Body {
            name,
            mass,
            com,
            inertia,
            points,
        });
    }
    (bodies, index)
}

fn inertia(cx: &Cx, b: &RawBody, what: &str, problems: &mut Problems) -> Inertia {
    let placeholder = Inertia::Planar(Expr::Num(0.0));
    let Some(raw) = &b.inertia else {
        return placeholder;
    };
    match (cx.kind, raw) {
        (Some(Kind::Planar) | None, RawInertia::Scalar(n)) => {
            let (e, v) = cx.scalar(n, &format!("the inertia of {what}"), problems);
            if let Some(v) = v
                && v < 0.0
            {
                problems.push(Problem::new(
                    n.span.clone(),
                    format!("the inertia Izz of {what} must not be negative, is {v}"),
                    "must be >= 0 (at the parameter defaults)",
                ));
            }
            Inertia::Planar(e)
        }
        (Some(Kind::Planar), RawInertia::Components(v)) => {
            problems.push(Problem::new(
                v.span.clone(),
                format!("the inertia of {what} must be a single number in a planar spec"),
                "expected Izz about the centre of mass",
            ));
            placeholder
        }
        (Some(Kind::Spatial), RawInertia::Scalar(n)) => {
            problems.push(Problem::new(
                n.span.clone(),
                format!("the inertia of {what} must be a tensor in a spatial spec"),
                "expected [ixx, iyy, izz, ixy, ixz, iyz]",
            ));
            placeholder
        }
        (Some(Kind::Spatial) | None, RawInertia::Components(v)) => {
            if v.items.len() != 6 {
                problems.push(Problem::new(
                    v.span.clone(),
                    format!(
                        "the inertia of {what} has {} components, expected 6",
                        v.items.len()
                    ),
                    "expected [ixx, iyy, izz, ixy, ixz, iyz]",
                ));
            }
            let mut exprs: [Expr; 6] = std::array::from_fn(|_| Expr::Num(0.0));
            let mut values = [0.0; 6];
            let mut complete = v.items.len() == 6;
            for (i, item) in v.items.iter().enumerate() {
                let (e, val) = cx.scalar(item, &format!("the inertia of {what}"), problems);
                if i < 6 {
                    exprs[i] = e;
                    match val {
                        Some(x) => values[i] = x,
                        None => complete = false,
                    }
                }
            }
            if complete && let Some(fault) = check_tensor(values) {
                let (message, label) = match fault {
                    InertiaFault::NotPositiveSemidefinite { principal } => (
                        format!(
                            "the inertia of {what} is not positive semidefinite: principal moments {}",
                            fmt3(principal)
                        ),
                        "a real body has no negative principal moment",
                    ),
                    InertiaFault::Triangle { principal } => (
                        format!(
                            "the inertia of {what} violates the triangle inequality: principal moments {}",
                            fmt3(principal)
                        ),
                        "the largest principal moment exceeds the sum of the other two",
                    ),
                };
                problems.push(Problem::new(v.span.clone(), message, label).note(
                    "components are [ixx, iyy, izz, ixy, ixz, iyz] about the centre of mass",
                ));
            }
            Inertia::Full(exprs)
        }
    }
}

fn fmt3(v: [f64; 3]) -> String {
    format!("{:.4e}, {:.4e}, {:.4e}", v[0], v[1], v[2])
}

/// Whether every inertia component is the literal 0.
pub(crate) fn inertia_is_zero(inertia: &Inertia) -> bool {
    let zero = |e: &Expr| matches!(e, Expr::Num(v) if *v == 0.0);
    match inertia {
        Inertia::Planar(e) => zero(e),
        Inertia::Full(es) => es.iter().all(zero),
    }
}
