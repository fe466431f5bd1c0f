//! A MuJoCo MJCF model of a linkage: the kinematic tree as nested `<body>` elements, one
//! `<joint>` per spec joint, each closure as an `<equality><connect>`, and thin capsules between
//! each body's points for viewing. Parameters are evaluated at their defaults or the given
//! overrides.
//!
//! MuJoCo conventions this relies on (MJCF XML reference):
//! - `<compiler angle="radian">`: MJCF angles default to degrees; ours are radians.
//! - A `<body>`'s `pos`/`quat` (w x y z) place its frame in its parent's frame *at the
//!   configuration the model is written in*; a hinge/slide joint's `ref` is the joint value in
//!   that configuration, and at run time the joint moves the body by `qpos − ref` about/along
//!   its `axis` (in the body frame) through `pos`. `range` is in joint values, so the spec's
//!   limits carry over as they are.
//! - `<connect body1 body2 anchor>`: a ball joint outside the tree; `anchor` is in body1's
//!   frame, and the compiler takes body2's point from the configuration the model is written
//!   in (`qpos0`), assuming the constraint holds there. Hence the model is written at an
//!   *assembled* configuration: the reference state of [`crate::eval`] (the actuated limits'
//!   midpoints, or the nearest state where every loop closes in its default assembly mode), with
//!   every joint's `ref` set to its coordinate there, so that MuJoCo's joint values equal the
//!   spec's coordinates. A planar pin becomes a ball joint whose out-of-plane rows are
//!   redundant with the hinges (MuJoCo's soft constraints tolerate that).
//! - `<inertial pos mass diaginertia | fullinertia>`: the centre of mass in the body frame and
//!   the inertia about it; `fullinertia` is `ixx iyy izz ixy ixz iyz`, the spec's own order. With
//!   an explicit `<inertial>` the geoms add no mass. MuJoCo requires each principal moment of a
//!   moving body to exceed mjMINVAL and A + B ≥ C; a planar body's Izz is written as a lamina
//!   (Ixx = Iyy = Izz / 2, so Ixx + Iyy = Izz: nothing changes in the plane), and a moment of
//!   zero is raised to [`MIN_INERTIA`].
//! - `<option gravity>`: the spec's gravity; planar specs live in the x–y plane, z = 0.
//! - Geoms get `contype = conaffinity = 0`: the links of a linkage overlap at their joints and
//!   must not collide. Actuated joints get a `<motor>` (gear 1: ctrl is the joint torque/force).
//! - MuJoCo orders `qpos` by joint in depth-first body order, not in the spec's model order;
//!   a comment in the file lists that order.

use super::ExportError;
use super::xml::XmlWriter;
use crate::eval::Evaluator;
use crate::mechanics::Model;
use model_spec::{BodyRef, Expr, Inertia, JointType, Kind, Linkage, Vec3};
use nalgebra::{Unit, UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// Smallest principal moment of inertia written (kg·m²): MuJoCo refuses zero on moving bodies.
pub const MIN_INERTIA: f64 = 1e-10;

/// The rotation by `angle` about `axis`, which the spec's validation made a unit vector.
fn axis_angle(axis: [f64; 3], angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Unit::new_unchecked(Vector3::from(axis)), angle)
}

/// Numbers for attributes: shortest round-trip form, with round-off dust near zero cleared.
fn num(v: f64) -> String {
    if v.abs() < 1e-15 {
        "0".into()
    } else {
        format!("{v}")
    }
}

fn nums(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| num(*x)).collect();
    parts.join(" ")
}

struct Values<'a> {
    params: &'a BTreeMap<String, f64>,
}

impl Values<'_> {
    fn scalar(&self, e: &Expr, what: &dyn Fn() -> String) -> Result<f64, ExportError> {
        let v = e.eval(self.params);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(ExportError::NotFinite {
                what: what(),
                value: v,
            })
        }
    }

    fn vec3(&self, v: &Vec3, what: &dyn Fn() -> String) -> Result<[f64; 3], ExportError> {
        Ok([
            self.scalar(&v[0], what)?,
            self.scalar(&v[1], what)?,
            self.scalar(&v[2], what)?,
        ])
    }
}

/// The MJCF document for `model` with `overrides` applied to the parameter defaults.
pub fn to_mjcf(model: &Model, overrides: &BTreeMap<String, f64>) -> Result<String, ExportError> {
    // A `connect` pins points: a slot or a revolute cut would export as the wrong mechanism,
    // so it is refused (before any assembly is searched for) rather than approximated.
    if let Some(c) = model
        .linkage
        .closures
        .iter()
        .find(|c| c.joint != model_spec::CutJoint::Pin)
    {
        return Err(ExportError::Unsupported {
            closure: c.name.clone(),
            joint: c.joint.word(model.linkage.kind),
        });
    }
    let ev = Evaluator::new(model, overrides)?;
    let qa = ev.reference_state()?;
    let assembly = ev.assemble(&qa)?;
    let linkage = &model.linkage;
    let values = Values {
        params: ev.params(),
    };
    // The coordinate of each joint at the written configuration.
    let mut q_ref = vec![0.0; linkage.joints.len()];
    for (i, c) in model.coordinates.iter().enumerate() {
        q_ref[c.joint] = assembly.q[i];
    }
    let radius = capsule_radius(linkage, &values)?;
    let mut w = XmlWriter::new();
    w.comment(&format!(
        "Generated by model-gen export from {} ({}): do not edit; regenerate instead.",
        linkage.source, linkage.name
    ));
    w.open("mujoco", &[("model", linkage.name.clone())]);
    w.comment(&format!(
        "Written at the assembled configuration {} ({}); joint refs hold the spec's coordinates there.",
        ev.describe(&qa),
        if qa == ev.limit_midpoints()[..model.na()] {
            "the midpoints of the actuated joints' limits"
        } else {
            "the assembled state nearest the midpoints of the actuated joints' limits"
        }
    ));
    w.empty(
        "compiler",
        &[("angle", "radian".into()), ("autolimits", "true".into())],
    );
    let g = values.vec3(&linkage.gravity, &|| "gravity".into())?;
    w.empty("option", &[("gravity", nums(&g))]);
    w.open("worldbody", &[]);
    let mut qpos_order = Vec::new();
    // Depth-first over the tree with an explicit stack (no recursion on input depth): an entry
    // is a joint to open, or `None` to close the body opened last.
    let children = |parent: BodyRef| -> Vec<usize> {
        let mut v: Vec<usize> = (0..linkage.joints.len())
            .filter(|j| linkage.joints[*j].parent == parent)
            .collect();
        v.reverse();
        v
    };
    let mut stack: Vec<Option<usize>> = children(BodyRef::Ground).into_iter().map(Some).collect();
    while let Some(entry) = stack.pop() {
        let Some(j) = entry else {
            w.close();
            continue;
        };
        let joint = &linkage.joints[j];
        let b = joint.child;
        write_body(&mut w, linkage, &values, j, q_ref[j], radius)?;
        qpos_order.push(joint.coordinate.clone());
        stack.push(None);
        stack.extend(children(BodyRef::Body(b)).into_iter().map(Some));
    }
    w.close();
    if !linkage.closures.is_empty() {
        w.open("equality", &[]);
        for c in &linkage.closures {
            let anchor = values.vec3(&c.a.position, &|| format!("closure `{}` point a", c.name))?;
            w.empty(
                "connect",
                &[
                    ("name", c.name.clone()),
                    ("body1", linkage.bodies[c.a.body].name.clone()),
                    ("body2", linkage.bodies[c.b.body].name.clone()),
                    ("anchor", nums(&anchor)),
                ],
            );
        }
        w.close();
    }
    let actuated: Vec<&str> = model
        .coordinates
        .iter()
        .filter(|c| c.actuated)
        .map(|c| c.name.as_str())
        .collect();
    if !actuated.is_empty() {
        w.open("actuator", &[]);
        for name in actuated {
            w.empty(
                "motor",
                &[("joint", name.to_string()), ("gear", "1".into())],
            );
        }
        w.close();
    }
    w.comment(&format!("qpos order: {}", qpos_order.join(", ")));
    Ok(w.finish())
}

/// Capsule radius for viewing: 2 % of the longest segment drawn, at least 1 mm.
fn capsule_radius(linkage: &Linkage, values: &Values) -> Result<f64, ExportError> {
    let mut longest: f64 = 0.0;
    for (b, _) in linkage.bodies.iter().enumerate() {
        for p in segment_ends(linkage, values, b)? {
            longest = longest.max((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt());
        }
    }
    Ok((0.02 * longest).max(1e-3))
}

/// The points of a body to draw segments to from its origin: named points, closure points and
/// the origins of its child joints, without repeats.
fn segment_ends(
    linkage: &Linkage,
    values: &Values,
    body: usize,
) -> Result<Vec<[f64; 3]>, ExportError> {
    let name = &linkage.bodies[body].name;
    let mut out: Vec<[f64; 3]> = Vec::new();
    let mut add = |p: [f64; 3]| {
        if !out
            .iter()
            .any(|o| (0..3).all(|k| (o[k] - p[k]).abs() < 1e-12))
        {
            out.push(p);
        }
    };
    for (point, v) in &linkage.bodies[body].points {
        add(values.vec3(v, &|| format!("point `{point}` of body `{name}`"))?);
    }
    for c in &linkage.closures {
        for end in [&c.a, &c.b] {
            if end.body == body {
                add(values.vec3(&end.position, &|| format!("closure `{}` point", c.name))?);
            }
        }
    }
    for j in &linkage.joints {
        if j.parent == BodyRef::Body(body) {
            add(values.vec3(&j.origin, &|| format!("origin of joint `{}`", j.name))?);
        }
    }
    Ok(out)
}

fn write_body(
    w: &mut XmlWriter,
    linkage: &Linkage,
    values: &Values,
    j: usize,
    q: f64,
    radius: f64,
) -> Result<(), ExportError> {
    let joint = &linkage.joints[j];
    let body = &linkage.bodies[joint.child];
    let jname = || format!("joint `{}`", joint.name);
    let origin = values.vec3(&joint.origin, &|| format!("origin of {}", jname()))?;
    let r = values.vec3(&joint.rotation, &|| format!("rotation of {}", jname()))?;
    // The fixed joint-frame rotation Rz(rz) Ry(ry) Rx(rx) (planar: rz only).
    let fixed = axis_angle([0.0, 0.0, 1.0], r[2])
        * axis_angle([0.0, 1.0, 0.0], r[1])
        * axis_angle([1.0, 0.0, 0.0], r[0]);
    let (pos, quat, kind) = match joint.joint_type {
        JointType::Revolute => (origin, fixed * axis_angle(joint.axis, q), "hinge"),
        JointType::Prismatic => {
            let pos = Vector3::from(origin) + fixed * Vector3::from(joint.axis) * q;
            (pos.into(), fixed, "slide")
        }
    };
    // MJCF's order: w x y z.
    let quat = [quat.w, quat.i, quat.j, quat.k];
    w.open(
        "body",
        &[
            ("name", body.name.clone()),
            ("pos", nums(&pos)),
            ("quat", nums(&quat)),
        ],
    );
    let mut attrs = vec![
        ("name", joint.coordinate.clone()),
        ("type", kind.to_string()),
        ("pos", "0 0 0".to_string()),
        ("axis", nums(&joint.axis)),
        ("ref", num(q)),
    ];
    if let Some((lo, hi)) = joint.limits {
        attrs.push(("limited", "true".into()));
        attrs.push(("range", nums(&[lo, hi])));
    }
    w.empty("joint", &attrs);
    let bname = || format!("body `{}`", body.name);
    let mass = values.scalar(&body.mass, &|| format!("mass of {}", bname()))?;
    let com = values.vec3(&body.com, &|| format!("centre of mass of {}", bname()))?;
    let what = || format!("inertia of {}", bname());
    let inertia = match &body.inertia {
        Inertia::Planar(izz) => {
            let izz = values.scalar(izz, &what)?.max(MIN_INERTIA);
            ("diaginertia", nums(&[0.5 * izz, 0.5 * izz, izz]))
        }
        Inertia::Full(v) => {
            let mut i = [0.0; 6];
            for (k, e) in v.iter().enumerate() {
                i[k] = values.scalar(e, &what)?;
            }
            for d in &mut i[..3] {
                *d = d.max(MIN_INERTIA);
            }
            if i[3..].iter().all(|x| *x == 0.0) {
                ("diaginertia", nums(&i[..3]))
            } else {
                ("fullinertia", nums(&i))
            }
        }
    };
    w.empty(
        "inertial",
        &[
            ("pos", nums(&com)),
            ("mass", num(mass)),
            (inertia.0, inertia.1),
        ],
    );
    let ends = segment_ends(linkage, values, joint.child)?;
    let mut drawn = false;
    for p in &ends {
        if (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() > radius {
            let mut fromto = vec![0.0; 3];
            fromto.extend_from_slice(p);
            w.empty(
                "geom",
                &[
                    ("type", "capsule".into()),
                    ("fromto", nums(&fromto)),
                    ("size", num(radius)),
                    ("contype", "0".into()),
                    ("conaffinity", "0".into()),
                ],
            );
            drawn = true;
        }
    }
    if !drawn || linkage.kind == Kind::Spatial {
        // A point-like body (or a spatial joint) still gets a marker at its origin.
        w.empty(
            "geom",
            &[
                ("type", "sphere".into()),
                ("size", num(1.5 * radius)),
                ("contype", "0".into()),
                ("conaffinity", "0".into()),
            ],
        );
    }
    Ok(())
}
