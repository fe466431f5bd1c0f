//! Validation: from the raw spec (as written) to the [`Linkage`] (what it means), checking every
//! rule of the spec format and collecting every violation. The checks run in dependency order
//! (parameters, then what refers to them; bodies, then joints, then the tree, then what hangs
//! on it), each working on whatever the earlier ones could make sense of, so one mistake is
//! reported once rather than as a cascade.

mod attach;
mod bodies;
mod drives;
pub(crate) mod inertia;
mod joints;
mod names;
mod params;
mod tree;

use crate::diagnostic::{Problem, Problems};
use crate::document::{Num, RawSpec, Span, Vector};
use crate::expr::Expr;
use crate::linkage::{CutJoint, Kind, Linkage, Vec3};
use names::check_identifier;
use params::ParamEnv;

/// The rule a drive key's value follows (`Linkage::parameter_values` holds overrides to it).
pub(crate) fn drive_rule(key: &str) -> drives::Rule {
    drives::RULES
        .iter()
        .find(|(k, _)| *k == key)
        .map_or(drives::Rule::NotNegative, |(_, r)| *r)
}

/// What the checks share: the spec kind (if it is valid) and the parameter environment.
pub(crate) struct Cx {
    pub kind: Option<Kind>,
    pub env: ParamEnv,
}

fn zero() -> Vec3 {
    [Expr::Num(0.0), Expr::Num(0.0), Expr::Num(0.0)]
}

impl Cx {
    /// Components of a vector for this kind: planar 2 (`[x, y]`), spatial 3.
    fn components(&self) -> Option<(usize, &'static str)> {
        self.kind.map(|k| match k {
            Kind::Planar => (2, "a planar spec takes [x, y]"),
            Kind::Spatial => (3, "a spatial spec takes [x, y, z]"),
        })
    }

    /// A scalar: its expression and its value at the defaults (if computable).
    fn scalar(&self, num: &Num, what: &str, problems: &mut Problems) -> (Expr, Option<f64>) {
        let v = self.env.evaluate(num, what, problems);
        (num.expr.clone(), v)
    }

    /// A point or direction of the spec's dimension, as a `Vec3` (planar: z = 0), with its
    /// values at the defaults when computable.
    fn vector(&self, v: &Vector, what: &str, problems: &mut Problems) -> (Vec3, Option<[f64; 3]>) {
        let mut ok = true;
        if let Some((n, hint)) = self.components()
            && v.items.len() != n
        {
            problems.push(Problem::new(
                v.span.clone(),
                format!(
                    "{what} has {} component{}, expected {n}",
                    v.items.len(),
                    if v.items.len() == 1 { "" } else { "s" }
                ),
                hint,
            ));
            ok = false;
        }
        let mut exprs = zero();
        let mut values = [0.0; 3];
        for (i, item) in v.items.iter().enumerate() {
            let (e, val) = self.scalar(item, what, problems);
            if i < 3 {
                exprs[i] = e;
                match val {
                    Some(x) => values[i] = x,
                    None => ok = false,
                }
            }
        }
        (exprs, ok.then_some(values))
    }

    fn vector_or_zero(
        &self,
        v: Option<&Vector>,
        what: &str,
        problems: &mut Problems,
    ) -> (Vec3, Option<[f64; 3]>) {
        match v {
            Some(v) => self.vector(v, what, problems),
            None => (zero(), Some([0.0; 3])),
        }
    }
}

/// Checks `raw` and builds the linkage, or reports why not (every reason in `problems`).
pub(crate) fn validate(raw: &RawSpec, problems: &mut Problems) -> Option<Linkage> {
    let (parameters, env) = params::check(&raw.parameters, problems);
    let kind = raw
        .model
        .as_ref()
        .and_then(|m| m.kind.as_ref().map(|k| k.value));
    let cx = Cx { kind, env };

    let mut name = String::new();
    let mut description = String::new();
    let mut gravity = zero();
    let mut precision = crate::linkage::Precision::default();
    let mut model_span: Span = 0..0;
    if let Some(m) = &raw.model {
        model_span = m.header.clone();
        if let Some(n) = &m.name {
            model_span = n.span.clone();
            check_identifier(n, "model name", problems);
            name = n.value.clone();
        }
        description = m
            .description
            .as_ref()
            .map(|d| d.value.clone())
            .unwrap_or_default();
        gravity = cx
            .vector_or_zero(m.gravity.as_ref(), "`gravity`", problems)
            .0;
        if let Some(p) = &m.precision {
            precision = p.value;
        }
    }

    let (bodies, index) = bodies::check(&cx, &raw.bodies, problems);
    if raw.bodies.is_empty() {
        problems.push(Problem::new(
            model_span.clone(),
            "the spec has no bodies",
            "a mechanism needs at least one [[bodies]] entry",
        ));
    }
    let joints = joints::check(&cx, &raw.joints, &index, problems);
    let tree = tree::check(&index.nodes, &joints.edges, problems);
    let (closures, closures_resolved) =
        attach::closures(&cx, &raw.closures, &index, &tree, problems);
    let pinning = closures_resolved.then_some(closures.as_slice());
    let task_points = attach::task_points(&cx, &raw.task_points, &index, &tree, pinning, problems);
    let sensors = attach::sensors(&raw.sensors, &index, problems);

    // An `actuated` flag that did not read (reported) leaves the count of actuated coordinates
    // unknown: a mobility report would only repeat that problem.
    let actuation_known = raw
        .joints
        .iter()
        .all(|j| j.actuated.is_some() || !j.keys.has("actuated"));
    if let Some(kind) = kind
        && actuation_known
    {
        mobility(kind, &joints.joints, &closures, &model_span, problems);
    }

    if problems.is_empty() && closures.is_empty() {
        massless_subtrees(&bodies, &joints.joints, &raw.joints, problems);
    }
    if !problems.is_empty() {
        return None;
    }
    let kind = kind?;
    let mut ordered = Vec::with_capacity(joints.joints.len());
    for &j in &tree.order {
        ordered.push(joints.joints[j].clone());
    }
    Some(Linkage {
        name,
        description,
        source: String::new(),
        kind,
        precision,
        gravity,
        parameters,
        bodies,
        joints: ordered,
        closures,
        task_points,
        sensors,
        name_spans: names::spans(raw),
    })
}

/// In a tree, a joint that moves only massless bodies and carries no drive inertia gives M a
/// zero row: nothing resists its acceleration, and forward dynamics has no answer. (In a
/// closed chain the loop may couple such a coordinate to others; there it is allowed.)
fn massless_subtrees(
    bodies: &[crate::linkage::Body],
    joints: &[crate::linkage::Joint],
    raw: &[crate::document::RawJoint],
    problems: &mut Problems,
) {
    use crate::linkage::BodyRef;
    let literal_zero = |e: &Expr| matches!(e, Expr::Num(v) if *v == 0.0);
    // Whether each body's subtree (itself and everything it carries) has mass.
    let mut has_mass: Vec<bool> = bodies
        .iter()
        .map(|b| !literal_zero(&b.mass) || !bodies::inertia_is_zero(&b.inertia))
        .collect();
    // Children before parents: repeat until nothing changes (bounded by the depth).
    for _ in 0..joints.len() {
        let mut changed = false;
        for j in joints {
            if let BodyRef::Body(p) = j.parent
                && has_mass.get(j.child).copied().unwrap_or(false)
                && !has_mass[p]
            {
                has_mass[p] = true;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    for (j, r) in joints.iter().zip(raw) {
        let drive_inertia = j.drive.as_ref().is_some_and(|d| {
            !literal_zero(&d.armature) || (d.stiffness.is_none() && !literal_zero(&d.rotor_inertia))
        });
        if !has_mass.get(j.child).copied().unwrap_or(true) && !drive_inertia {
            problems.push(
                Problem::new(
                    r.header.clone(),
                    format!(
                        "joint `{}` moves only massless bodies: M would have a zero row for `{}`",
                        j.name, j.coordinate
                    ),
                    "nothing with mass or inertia moves with this joint",
                )
                .note(
                    "give a body it carries a mass, or the joint a drive inertia (`armature = …`)",
                ),
            );
        }
    }
}

/// Mobility (coordinates − closure equations) must equal the number of actuated coordinates:
/// each degree of freedom is driven by exactly one actuator. The count here is Grübler's, the
/// closure equations taken to be independent. Fewer degrees of freedom than actuators by that
/// count (over-constrained) is not decided here: a mechanism can move by its geometry (a
/// Bennett linkage: a spatial 4R whose 5 revolute-cut equations have rank 2), which only the
/// closure Jacobian's rank at assembled states shows, and model-gen's derivation finds that
/// rank (mechanics/redundancy.rs), drops the dependent rows, or refuses the spec at its
/// closures. That is done for specs with a spatial `revolute` cut, where the classical
/// over-constrained mechanisms live (Bennett, Goldberg, Bricard); a planar or ball-only spec
/// over-constrained by the count is refused here, as before (a planar four-bar with one
/// actuator too many is the usual cause, and is best said at the spec). More degrees of
/// freedom than actuators is refused here too: dependent rows only lower the rank.
fn mobility(
    kind: Kind,
    joints: &[crate::linkage::Joint],
    closures: &[crate::linkage::Closure],
    at: &Span,
    problems: &mut Problems,
) {
    let per = match kind {
        Kind::Planar => 2,
        Kind::Spatial => 3,
    };
    let coordinates = joints.len() as i64;
    let equations = closures.iter().map(|c| c.equations(kind)).sum::<usize>() as i64;
    let mobility = coordinates - equations;
    let actuated: Vec<&str> = joints
        .iter()
        .filter(|j| j.actuated)
        .map(|j| j.coordinate.as_str())
        .collect();
    let revolute_cut = closures
        .iter()
        .any(|c| matches!(c.joint, CutJoint::Revolute { .. }));
    if mobility == actuated.len() as i64 || (mobility < actuated.len() as i64 && revolute_cut) {
        return;
    }
    let kind_word = match kind {
        Kind::Planar => "planar",
        Kind::Spatial => "spatial",
    };
    let count = if closures.iter().all(|c| c.joint == CutJoint::Pin) {
        format!("{per} per {kind_word} closure")
    } else {
        let each: Vec<String> = closures
            .iter()
            .map(|c| format!("`{}` {} {}", c.name, c.joint.word(kind), c.equations(kind)))
            .collect();
        each.join(", ")
    };
    let problem = Problem::new(
        at.clone(),
        format!(
            "mobility is {mobility} but {} coordinate{} actuated",
            actuated.len(),
            if actuated.len() == 1 { " is" } else { "s are" }
        ),
        format!("this mechanism has {mobility} degree(s) of freedom"),
    )
    .note(format!(
        "mobility = {coordinates} coordinates − {equations} closure equations ({count})"
    ))
    .note(if actuated.is_empty() {
        "no joint has `actuated = true`".to_string()
    } else {
        format!("actuated: {}", actuated.join(", "))
    });
    problems.push(problem);
}
