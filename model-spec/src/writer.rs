//! Writing a [`Linkage`] back as a spec file. The output parses back to an equal linkage:
//! numbers are written in their shortest exact form, expressions with the fewest parentheses
//! that read back as the same tree, and everything in the order the linkage holds it
//! (parameters in dependency order, joints in tree order), which validation preserves.

use crate::expr::Expr;
use crate::linkage::{
    AssemblyMode, BodyPoint, BodyRef, CutJoint, Inertia, JointType, Kind, Linkage, ParamKind, Vec3,
};
use std::fmt::Write;

/// The spec text of `linkage`.
pub fn to_toml(linkage: &Linkage) -> String {
    let mut w = Writer {
        out: String::new(),
        planar: linkage.kind == Kind::Planar,
    };
    w.write(linkage);
    w.out
}

struct Writer {
    out: String,
    planar: bool,
}

/// A TOML basic string.
fn string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04X}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// A TOML key: bare when it can be, quoted otherwise.
fn key(s: &str) -> String {
    let bare = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if bare { s.to_string() } else { string(s) }
}

/// The spec's word for an assembly or working mode.
fn mode_word(mode: AssemblyMode) -> &'static str {
    match mode {
        AssemblyMode::Positive => "positive",
        AssemblyMode::Negative => "negative",
    }
}

/// A float literal that reads back as exactly `v` (`{:?}` is Rust's shortest round-trip form
/// and always has a `.` or an exponent, as TOML floats need).
fn float(v: f64) -> String {
    format!("{v:?}")
}

/// A number: a TOML float for a literal, a string for an expression.
fn number(e: &Expr) -> String {
    match e {
        Expr::Num(v) => float(*v),
        other => string(&other.to_source()),
    }
}

fn is_zero(e: &Expr) -> bool {
    matches!(e, Expr::Num(v) if *v == 0.0)
}

impl Writer {
    fn line(&mut self, k: &str, value: impl AsRef<str>) {
        let _ = writeln!(self.out, "{} = {}", key(k), value.as_ref());
    }

    /// `[x, y]` in a planar spec, `[x, y, z]` in a spatial one.
    fn vector(&self, v: &Vec3) -> String {
        let n = if self.planar { 2 } else { 3 };
        let items: Vec<String> = v.iter().take(n).map(number).collect();
        format!("[{}]", items.join(", "))
    }

    fn floats(&self, v: &[f64]) -> String {
        let items: Vec<String> = v.iter().map(|x| float(*x)).collect();
        format!("[{}]", items.join(", "))
    }

    fn body_point(&self, l: &Linkage, p: &BodyPoint) -> String {
        let body = l.bodies.get(p.body).map(|b| b.name.as_str()).unwrap_or("");
        match &p.point {
            Some(name) => format!("{{ body = {}, point = {} }}", string(body), string(name)),
            None => format!(
                "{{ body = {}, position = {} }}",
                string(body),
                self.vector(&p.position)
            ),
        }
    }

    /// A closure end: its point, and the cut joint's axis on that body when it has one.
    fn closure_end(&self, l: &Linkage, p: &BodyPoint, axis: Option<&[f64]>) -> String {
        let point = self.body_point(l, p);
        match axis {
            None => point,
            Some(a) => format!(
                "{}, axis = {} }}",
                point.trim_end_matches(" }"),
                self.floats(a)
            ),
        }
    }

    fn write(&mut self, l: &Linkage) {
        let provenance: String = l.source.chars().filter(|c| !c.is_control()).collect();
        let _ = writeln!(
            self.out,
            "# Linkage `{}`, written back by model-spec::to_toml{}.",
            l.name
                .chars()
                .filter(|c| !c.is_control())
                .collect::<String>(),
            if provenance.is_empty() {
                String::new()
            } else {
                format!(" from {provenance}")
            }
        );
        self.out.push_str("\n[model]\n");
        self.line("name", string(&l.name));
        if !l.description.is_empty() {
            self.line("description", string(&l.description));
        }
        self.line(
            "kind",
            string(if self.planar { "planar" } else { "spatial" }),
        );
        let gravity = self.vector(&l.gravity);
        self.line("gravity", gravity);
        if l.precision == crate::linkage::Precision::F32 {
            self.line("precision", string("f32"));
        }

        for p in &l.parameters {
            let _ = writeln!(self.out, "\n[parameters.{}]", key(&p.name));
            match &p.kind {
                ParamKind::Fixed { value } => self.line("value", float(*value)),
                ParamKind::Runtime { default, min, max } => {
                    self.line("kind", string("runtime"));
                    self.line("value", float(*default));
                    let range = self.floats(&[*min, *max]);
                    self.line("range", range);
                }
                ParamKind::Derived { expr } => self.line("expr", string(&expr.to_source())),
            }
            if !p.unit.is_empty() {
                self.line("unit", string(&p.unit));
            }
            if p.positive {
                self.line("positive", "true");
            }
            if !p.doc.is_empty() {
                self.line("doc", string(&p.doc));
            }
        }

        for b in &l.bodies {
            self.out.push_str("\n[[bodies]]\n");
            self.line("name", string(&b.name));
            self.line("mass", number(&b.mass));
            let com = self.vector(&b.com);
            self.line("com", com);
            match &b.inertia {
                Inertia::Planar(e) => self.line("inertia", number(e)),
                Inertia::Full(c) => {
                    let items: Vec<String> = c.iter().map(number).collect();
                    self.line("inertia", format!("[{}]", items.join(", ")));
                }
            }
            if !b.points.is_empty() {
                let points: Vec<String> = b
                    .points
                    .iter()
                    .map(|(n, p)| format!("{} = {}", key(n), self.vector(p)))
                    .collect();
                self.line("points", format!("{{ {} }}", points.join(", ")));
            }
        }

        for j in &l.joints {
            self.out.push_str("\n[[joints]]\n");
            self.line("coordinate", string(&j.coordinate));
            if j.name != j.coordinate {
                self.line("name", string(&j.name));
            }
            let ty = match j.joint_type {
                JointType::Revolute => "revolute",
                JointType::Prismatic => "prismatic",
            };
            self.line("type", string(ty));
            let parent = match j.parent {
                BodyRef::Ground => "ground",
                BodyRef::Body(i) => l.bodies.get(i).map(|b| b.name.as_str()).unwrap_or(""),
            };
            self.line("parent", string(parent));
            let child = l.bodies.get(j.child).map(|b| b.name.as_str()).unwrap_or("");
            self.line("child", string(child));
            let origin = self.vector(&j.origin);
            self.line("origin", origin);
            if self.planar {
                if !is_zero(&j.rotation[2]) {
                    self.line("angle", number(&j.rotation[2]));
                }
                if j.joint_type == JointType::Prismatic {
                    let axis = self.floats(&j.axis[..2]);
                    self.line("axis", axis);
                }
            } else {
                if !j.rotation.iter().all(is_zero) {
                    let rpy = self.vector(&j.rotation);
                    self.line("rpy", rpy);
                }
                let axis = self.floats(&j.axis);
                self.line("axis", axis);
            }
            if j.actuated {
                self.line("actuated", "true");
            }
            if let Some((min, max)) = j.limits {
                let limits = self.floats(&[min, max]);
                self.line("limits", limits);
            }
            if let Some(d) = &j.drive {
                let mut parts: Vec<String> = [
                    ("gear_ratio", &d.gear_ratio),
                    ("rotor_inertia", &d.rotor_inertia),
                    ("armature", &d.armature),
                    ("viscous", &d.viscous),
                    ("coulomb", &d.coulomb),
                    ("coulomb_velocity", &d.coulomb_velocity),
                ]
                .iter()
                .map(|(k, e)| format!("{k} = {}", number(e)))
                .collect();
                if let Some(k) = &d.stiffness {
                    parts.push(format!("stiffness = {}", number(k)));
                }
                self.line("drive", format!("{{ {} }}", parts.join(", ")));
            }
        }

        for c in &l.closures {
            self.out.push_str("\n[[closures]]\n");
            self.line("name", string(&c.name));
            let (axis_a, axis_b) = match &c.joint {
                CutJoint::Pin => (None, None),
                CutJoint::Slot { axis } => (None, Some(&axis[..2])),
                CutJoint::Revolute { axis_a, axis_b, .. } => (Some(&axis_a[..]), Some(&axis_b[..])),
            };
            if c.joint != CutJoint::Pin {
                self.line("joint", string(c.joint.word(l.kind)));
            }
            let a = self.closure_end(l, &c.a, axis_a);
            self.line("a", a);
            let b = self.closure_end(l, &c.b, axis_b);
            self.line("b", b);
            self.line("assembly_mode", string(mode_word(c.assembly_mode)));
        }

        for t in &l.task_points {
            self.out.push_str("\n[[task_points]]\n");
            self.line("name", string(&t.name));
            let body = l
                .bodies
                .get(t.at.body)
                .map(|b| b.name.as_str())
                .unwrap_or("");
            self.line("body", string(body));
            match &t.at.point {
                Some(p) => self.line("point", string(p)),
                None => {
                    let pos = self.vector(&t.at.position);
                    self.line("position", pos);
                }
            }
            if !t.working_modes.is_empty() {
                let modes: Vec<String> = t
                    .working_modes
                    .iter()
                    .map(|m| string(mode_word(*m)))
                    .collect();
                self.line("working_modes", format!("[{}]", modes.join(", ")));
            }
        }

        for s in &l.sensors {
            self.out.push_str("\n[[sensors]]\n");
            self.line("name", string(&s.name));
            self.line("kind", string(&s.kind));
            let body = l.bodies.get(s.body).map(|b| b.name.as_str()).unwrap_or("");
            self.line("body", string(body));
            if let Some(r) = s.relative_to {
                let rel = l.bodies.get(r).map(|b| b.name.as_str()).unwrap_or("");
                self.line("relative_to", string(rel));
            }
        }
    }
}
