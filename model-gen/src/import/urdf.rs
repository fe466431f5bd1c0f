//! URDF import: a robot description (`<robot>` with `<link>` and `<joint>` elements, read by
//! `roxmltree`) becomes a spatial linkage. Revolute, continuous and prismatic joints become
//! actuated joints with their origin (`xyz`, `rpy`: URDF's fixed-axis roll–pitch–yaw,
//! Rz·Ry·Rx, the spec's own convention), axis and limits; a fixed joint's child is lumped into
//! its parent (mass, centre of mass and inertia combined by the parallel-axis theorem) and its
//! frame kept as a named point of the parent; the root link is the ground; a link without
//! `<inertial>` is massless. Each leaf link's frame becomes a task point. Names (which URDF
//! allows to be any text) are made identifiers, distinct from each other and from the spec's
//! reserved names; the original robot name reaches the description only as plain text. Every refusal names the element and its `line:col`.

use model_spec::{
    Body, BodyPoint, BodyRef, Expr, Inertia, Joint, JointType, Kind, Linkage, NameSpans, ParamKind,
    Parameter, Precision, TaskPoint,
};
use nalgebra::{Matrix3, Rotation3, Vector3};
use std::collections::{BTreeMap, BTreeSet};

/// Why a URDF could not be imported: where (`line:col` in the file) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}:{col}: error: {message}")]
pub struct ImportError {
    pub file: String,
    pub line: usize,
    pub col: usize,
    pub message: String,
}

/// A rigid transform: rotation then translation (x ↦ R x + p).
#[derive(Debug, Clone, Copy)]
struct Pose {
    r: Matrix3<f64>,
    p: Vector3<f64>,
}

impl Pose {
    fn identity() -> Self {
        Pose {
            r: Matrix3::identity(),
            p: Vector3::zeros(),
        }
    }

    /// URDF's `<origin xyz rpy>`: R = Rz(yaw) Ry(pitch) Rx(roll).
    fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        let r = Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        Pose {
            r: *r.matrix(),
            p: Vector3::from(xyz),
        }
    }

    /// `self` then `inner` (a frame given in `self`'s frame).
    fn then(&self, inner: &Pose) -> Pose {
        Pose {
            r: self.r * inner.r,
            p: self.r * inner.p + self.p,
        }
    }

    fn rpy(&self) -> [f64; 3] {
        let (roll, pitch, yaw) = Rotation3::from_matrix_unchecked(self.r).euler_angles();
        [roll, pitch, yaw]
    }
}

/// Mass, centre of mass and inertia about it, in some frame.
#[derive(Debug, Clone, Copy)]
struct MassProperties {
    mass: f64,
    com: Vector3<f64>,
    inertia: Matrix3<f64>,
}

impl MassProperties {
    fn none() -> Self {
        MassProperties {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        }
    }

    /// The same body seen from a frame in which its own frame is `pose`.
    fn moved(&self, pose: &Pose) -> Self {
        MassProperties {
            mass: self.mass,
            com: pose.r * self.com + pose.p,
            inertia: pose.r * self.inertia * pose.r.transpose(),
        }
    }

    /// Two bodies rigidly joined, both in one frame: the parallel-axis theorem about the
    /// combined centre of mass.
    fn combined(&self, other: &Self) -> Self {
        let mass = self.mass + other.mass;
        if mass == 0.0 {
            return MassProperties {
                mass,
                com: Vector3::zeros(),
                inertia: self.inertia + other.inertia,
            };
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shifted = |b: &Self| {
            let d = b.com - com;
            b.inertia + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * b.mass
        };
        MassProperties {
            mass,
            com,
            inertia: shifted(self) + shifted(other),
        }
    }
}

/// A `<link>` as read.
struct LinkRead {
    name: String,
    at: usize,
    inertial: MassProperties,
}

/// A `<joint>` as read.
struct JointRead {
    name: String,
    at: usize,
    kind: JointKind,
    parent: String,
    child: String,
    origin: Pose,
    axis: Vector3<f64>,
    limits: Option<(f64, f64)>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum JointKind {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
}

/// The importer's reading of one file.
struct Reader<'a> {
    file: &'a str,
    text: &'a str,
}

impl Reader<'_> {
    fn error(&self, at: usize, message: impl Into<String>) -> ImportError {
        let at = at.min(self.text.len());
        let before = &self.text[..at];
        let line = before.matches('\n').count() + 1;
        let col = before[before.rfind('\n').map_or(0, |i| i + 1)..]
            .chars()
            .count()
            + 1;
        ImportError {
            file: self.file.to_string(),
            line,
            col,
            message: message.into(),
        }
    }

    fn numbers<const K: usize>(
        &self,
        node: roxmltree::Node,
        attr: &str,
        default: [f64; K],
    ) -> Result<[f64; K], ImportError> {
        let Some(text) = node.attribute(attr) else {
            return Ok(default);
        };
        let values: Vec<&str> = text.split_whitespace().collect();
        let parsed: Vec<Option<f64>> = values
            .iter()
            .map(|v| v.parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect();
        if parsed.len() != K || parsed.iter().any(Option::is_none) {
            return Err(self.error(
                node.range().start,
                format!(
                    "`{attr}` of <{}> must be {K} finite number{}, found {:?}",
                    node.tag_name().name(),
                    if K == 1 { "" } else { "s" },
                    text
                ),
            ));
        }
        Ok(std::array::from_fn(|i| parsed[i].unwrap_or(0.0)))
    }

    fn required<'n>(
        &self,
        node: roxmltree::Node<'n, 'n>,
        attr: &str,
    ) -> Result<&'n str, ImportError> {
        node.attribute(attr).ok_or_else(|| {
            self.error(
                node.range().start,
                format!("<{}> needs `{attr}`", node.tag_name().name()),
            )
        })
    }

    fn origin(&self, node: roxmltree::Node) -> Result<Pose, ImportError> {
        match child(node, "origin") {
            Some(o) => Ok(Pose::from_xyz_rpy(
                self.numbers(o, "xyz", [0.0; 3])?,
                self.numbers(o, "rpy", [0.0; 3])?,
            )),
            None => Ok(Pose::identity()),
        }
    }

    fn link(&self, node: roxmltree::Node) -> Result<LinkRead, ImportError> {
        let name = self.required(node, "name")?.to_string();
        let inertial = match child(node, "inertial") {
            None => MassProperties::none(),
            Some(inertial) => {
                let frame = self.origin(inertial)?;
                let mass = match child(inertial, "mass") {
                    Some(m) => self.numbers(m, "value", [0.0])?[0],
                    None => 0.0,
                };
                if mass < 0.0 {
                    return Err(self.error(
                        inertial.range().start,
                        format!("link `{name}` has a negative mass {mass}"),
                    ));
                }
                let i = match child(inertial, "inertia") {
                    Some(t) => {
                        let get = |a: &str| self.numbers(t, a, [0.0]).map(|v| v[0]);
                        let (ixx, iyy, izz) = (get("ixx")?, get("iyy")?, get("izz")?);
                        let (ixy, ixz, iyz) = (get("ixy")?, get("ixz")?, get("iyz")?);
                        Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz)
                    }
                    None => Matrix3::zeros(),
                };
                // The inertial frame's origin is the centre of mass; its axes may be turned.
                MassProperties {
                    mass,
                    com: Vector3::zeros(),
                    inertia: i,
                }
                .moved(&frame)
            }
        };
        Ok(LinkRead {
            name,
            at: node.range().start,
            inertial,
        })
    }

    fn joint(&self, node: roxmltree::Node) -> Result<JointRead, ImportError> {
        let name = self.required(node, "name")?.to_string();
        let at = node.range().start;
        let kind = match self.required(node, "type")? {
            "revolute" => JointKind::Revolute,
            "continuous" => JointKind::Continuous,
            "prismatic" => JointKind::Prismatic,
            "fixed" => JointKind::Fixed,
            other => {
                return Err(self.error(
                    at,
                    format!(
                        "joint `{name}` is of type `{other}`: only revolute, continuous, prismatic and fixed joints can be imported"
                    ),
                ));
            }
        };
        if let Some(m) = child(node, "mimic") {
            return Err(self.error(
                m.range().start,
                format!("joint `{name}` mimics another: a spec has no coupled joints, remove <mimic> or the joint"),
            ));
        }
        let link_of = |tag: &str| -> Result<String, ImportError> {
            let n = child(node, tag)
                .ok_or_else(|| self.error(at, format!("joint `{name}` has no <{tag}>")))?;
            Ok(self.required(n, "link")?.to_string())
        };
        let parent = link_of("parent")?;
        let child_link = link_of("child")?;
        let axis = match child(node, "axis") {
            Some(a) => Vector3::from(self.numbers(a, "xyz", [1.0, 0.0, 0.0])?),
            None => Vector3::new(1.0, 0.0, 0.0),
        };
        // Not `> 0`: a NaN norm is refused too.
        if kind != JointKind::Fixed
            && axis.norm().partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
        {
            return Err(self.error(at, format!("joint `{name}` has a zero axis")));
        }
        let limits = match (kind, child(node, "limit")) {
            (JointKind::Revolute | JointKind::Prismatic, Some(l)) => {
                let lower = self.numbers(l, "lower", [0.0])?[0];
                let upper = self.numbers(l, "upper", [0.0])?[0];
                // `lower = upper = 0` is how many files leave a joint unlimited.
                (lower < upper).then_some((lower, upper))
            }
            _ => None,
        };
        Ok(JointRead {
            name,
            at,
            kind,
            parent,
            child: child_link,
            origin: self.origin(node)?,
            axis,
            limits,
        })
    }
}

fn child<'a>(node: roxmltree::Node<'a, 'a>, tag: &str) -> Option<roxmltree::Node<'a, 'a>> {
    node.children()
        .find(|c| c.is_element() && c.tag_name().name() == tag)
}

/// Distinct identifiers for arbitrary names: characters outside `[A-Za-z0-9_]` become `_`, a
/// leading digit gets a `_`, and a name taken (or reserved) gets `_2`, `_3`, ….
struct Names {
    taken: BTreeSet<String>,
}

impl Names {
    fn new() -> Self {
        Names {
            taken: ["ground", "g", "pi"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
        }
    }

    fn make(&mut self, raw: &str) -> String {
        let mut base: String = raw
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        if base.is_empty() || base.starts_with(|c: char| c.is_ascii_digit()) {
            base.insert(0, '_');
        }
        let mut name = base.clone();
        let mut k = 2;
        while self.taken.contains(&name)
            || model_spec::expr::RESERVED_NAMES.contains(&name.as_str())
        {
            name = format!("{base}_{k}");
            k += 1;
        }
        self.taken.insert(name.clone());
        name
    }
}

fn number(v: f64) -> Expr {
    // Rounding residue of a rotation (1e-17 for 0) reads as noise in a spec.
    Expr::Num(if v.abs() < 1e-15 { 0.0 } else { v })
}

fn vec3(v: &Vector3<f64>) -> [Expr; 3] {
    [number(v[0]), number(v[1]), number(v[2])]
}

/// Imports the URDF `text` (named `file` in errors) as a spatial linkage named `name`.
pub fn import(text: &str, file: &str, name: &str) -> Result<Linkage, ImportError> {
    let r = Reader { file, text };
    let doc = roxmltree::Document::parse(text).map_err(|e| {
        let p = e.pos();
        ImportError {
            file: file.to_string(),
            line: p.row as usize,
            col: p.col as usize,
            message: format!("not well-formed XML: {e}"),
        }
    })?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(r.error(robot.range().start, "a URDF's root element is <robot>"));
    }
    let mut links = Vec::new();
    let mut joints = Vec::new();
    for node in robot.children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "link" => links.push(r.link(node)?),
            "joint" => joints.push(r.joint(node)?),
            // Materials, transmissions, gazebo and ros2_control blocks carry no mechanics.
            _ => {}
        }
    }
    let mut by_name: BTreeMap<&str, usize> = BTreeMap::new();
    for (i, l) in links.iter().enumerate() {
        if by_name.insert(l.name.as_str(), i).is_some() {
            return Err(r.error(l.at, format!("link `{}` is defined twice", l.name)));
        }
    }
    // The joint that moves each link.
    let mut parent_joint: Vec<Option<usize>> = vec![None; links.len()];
    for (ji, j) in joints.iter().enumerate() {
        for end in [&j.parent, &j.child] {
            if !by_name.contains_key(end.as_str()) {
                return Err(r.error(
                    j.at,
                    format!(
                        "joint `{}` names the link `{end}`, which the file does not define",
                        j.name
                    ),
                ));
            }
        }
        let c = by_name[j.child.as_str()];
        if parent_joint[c].replace(ji).is_some() {
            return Err(r.error(
                j.at,
                format!(
                    "link `{}` is the child of two joints: a URDF is a tree",
                    j.child
                ),
            ));
        }
    }
    let roots: Vec<usize> = (0..links.len())
        .filter(|i| parent_joint[*i].is_none())
        .collect();
    let [root] = roots[..] else {
        let at = roots.get(1).map_or(robot.range().start, |i| links[*i].at);
        let names: Vec<&str> = roots.iter().map(|i| links[*i].name.as_str()).collect();
        return Err(r.error(
            at,
            format!(
                "a URDF has one root link; found {}: {}",
                roots.len(),
                names.join(", ")
            ),
        ));
    };
    // Children of each link, in file order; then walk from the root (which also finds cycles:
    // a link on a cycle is never reached).
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); links.len()];
    for (ji, j) in joints.iter().enumerate() {
        children[by_name[j.parent.as_str()]].push(ji);
    }
    // Each link: the body it belongs to (None: the ground) and its frame in that body's frame.
    let mut home: Vec<Option<(Option<usize>, Pose)>> = vec![None; links.len()];
    home[root] = Some((None, Pose::identity()));
    let mut names = Names::new();
    let mut bodies: Vec<Body> = Vec::new();
    let mut mass_props: Vec<MassProperties> = Vec::new();
    let mut spec_joints: Vec<Joint> = Vec::new();
    let mut stack = vec![root];
    let mut order = Vec::new();
    while let Some(l) = stack.pop() {
        order.push(l);
        let (body, frame) = home[l].expect("placed before it is pushed");
        for &ji in children[l].iter().rev() {
            let j = &joints[ji];
            let c = by_name[j.child.as_str()];
            let joint_frame = frame.then(&j.origin);
            if j.kind == JointKind::Fixed {
                home[c] = Some((body, joint_frame));
            } else {
                let b = bodies.len();
                bodies.push(Body {
                    name: names.make(&links[c].name),
                    mass: Expr::Num(0.0),
                    com: vec3(&Vector3::zeros()),
                    inertia: Inertia::Full(std::array::from_fn(|_| Expr::Num(0.0))),
                    points: BTreeMap::new(),
                });
                mass_props.push(MassProperties::none());
                let axis = j.axis / j.axis.norm();
                spec_joints.push(Joint {
                    name: String::new(),
                    coordinate: String::new(),
                    joint_type: if j.kind == JointKind::Prismatic {
                        JointType::Prismatic
                    } else {
                        JointType::Revolute
                    },
                    parent: body.map_or(BodyRef::Ground, BodyRef::Body),
                    child: b,
                    origin: vec3(&joint_frame.p),
                    rotation: joint_frame.rpy().map(number),
                    axis: [axis[0], axis[1], axis[2]],
                    actuated: true,
                    limits: j.limits,
                    drive: None,
                });
                // The coordinate's name after the body's, so names stay in file order.
                let coordinate = names.make(&j.name);
                let last = spec_joints.len() - 1;
                spec_joints[last].name = coordinate.clone();
                spec_joints[last].coordinate = coordinate;
                home[c] = Some((Some(b), Pose::identity()));
            }
            stack.push(c);
        }
    }
    if let Some(l) = (0..links.len()).find(|l| home[*l].is_none()) {
        return Err(r.error(
            links[l].at,
            format!(
                "link `{}` is not reachable from the root link: the joints form a cycle",
                links[l].name
            ),
        ));
    }
    // Mass properties (lumped through fixed joints) and the frames of lumped links as points.
    let mut task_points = Vec::new();
    for &l in &order {
        let (body, frame) = home[l].expect("every link placed");
        let Some(b) = body else { continue };
        mass_props[b] = mass_props[b].combined(&links[l].inertial.moved(&frame));
        let mut point = None;
        if frame_is_lumped(&home, &by_name, &joints, l) {
            let name = names.make(&links[l].name);
            bodies[b].points.insert(name.clone(), vec3(&frame.p));
            point = Some(name);
        }
        if children[l].is_empty() {
            task_points.push(TaskPoint {
                name: names.make(&format!("{}_point", links[l].name)),
                at: BodyPoint {
                    body: b,
                    point,
                    position: vec3(&frame.p),
                },
                working_modes: Vec::new(),
            });
        }
    }
    for (body, m) in bodies.iter_mut().zip(&mass_props) {
        body.mass = number(m.mass);
        body.com = vec3(&m.com);
        let i = &m.inertia;
        body.inertia = Inertia::Full([
            number(i[(0, 0)]),
            number(i[(1, 1)]),
            number(i[(2, 2)]),
            number(i[(0, 1)]),
            number(i[(0, 2)]),
            number(i[(1, 2)]),
        ]);
    }
    let robot_name = robot.attribute("name").unwrap_or(name);
    let printable = plain_text(robot_name);
    let shown = plain_text(file);
    Ok(Linkage {
        name: Names::new().make(name),
        description: format!(
            "Imported by model-gen import from the URDF robot `{printable}` ({shown})"
        ),
        source: file.to_string(),
        kind: Kind::Spatial,
        precision: Precision::F64,
        gravity: [
            Expr::Num(0.0),
            Expr::Num(0.0),
            Expr::Neg(Box::new(Expr::Param("g".into()))),
        ],
        parameters: vec![Parameter {
            name: "g".into(),
            kind: ParamKind::Fixed { value: 9.81 },
            unit: "m/s^2".into(),
            doc: "Gravitational acceleration (URDF leaves it to the simulator: -z, 9.81)".into(),
            positive: true,
        }],
        bodies,
        joints: spec_joints,
        closures: Vec::new(),
        task_points,
        sensors: Vec::new(),
        name_spans: NameSpans::default(),
    })
}

/// `s` without the characters a spec's free text refuses (controls, bidirectional
/// embeddings, overrides, isolates and marks, line and paragraph separators).
fn plain_text(s: &str) -> String {
    s.chars()
        .filter(|c| {
            !(c.is_control()
                || matches!(
                    c,
                    '\u{061C}' | '\u{200E}' | '\u{200F}' | '\u{2028}' | '\u{2029}'
                )
                || ('\u{202A}'..='\u{202E}').contains(c)
                || ('\u{2066}'..='\u{2069}').contains(c))
        })
        .collect()
}

/// Whether link `l` reached its body through a fixed joint (its frame is then a point).
fn frame_is_lumped(
    home: &[Option<(Option<usize>, Pose)>],
    by_name: &BTreeMap<&str, usize>,
    joints: &[JointRead],
    l: usize,
) -> bool {
    joints
        .iter()
        .find(|j| by_name.get(j.child.as_str()) == Some(&l))
        .is_some_and(|j| j.kind == JointKind::Fixed && home[l].is_some_and(|(b, _)| b.is_some()))
}
