//! The validated linkage: what every downstream consumer (the symbolic mechanics in `model-gen`,
//! the numeric Lagrangian in `tests/`, the runtime) reads. Constructed only by validation, so its
//! invariants hold: names resolve, the joint tree is rooted at the ground and listed parent
//! before child, every closure closes a loop, and mobility equals the number of actuated
//! coordinates. It also remembers where each name was declared, so that a consumer can report
//! a problem with a name in the spec itself.

use crate::expr::Expr;
use crate::validate::inertia::{InertiaFault, check_tensor};
use std::collections::BTreeMap;
use std::ops::Range;

/// Whether the mechanism moves in the x–y plane (rotations about z) or in space.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Planar,
    Spatial,
}

/// The floating-point type the generated code computes in (`[model] precision`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// Double precision (the default).
    #[default]
    F64,
    /// Single precision, for controllers on microcontrollers with a single-precision FPU.
    F32,
}

/// A 3-vector of parameter expressions. Planar specs give two components; z is then zero.
pub type Vec3 = [Expr; 3];

/// How a parameter gets its value.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamKind {
    /// Folded into generated code as a constant.
    Fixed { value: f64 },
    /// A field of the generated `Params` struct, set by the controller within `[min, max]`.
    Runtime { default: f64, min: f64, max: f64 },
    /// Defined by an expression over other parameters (evaluated, never a field of its own).
    Derived { expr: Expr },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Parameter {
    pub name: String,
    pub kind: ParamKind,
    /// SI unit as written in the spec ("m", "kg", "kg m^2", "rad", "m/s^2"); empty if none given.
    pub unit: String,
    pub doc: String,
    /// Marked `positive = true` in the spec: validation requires a value (or the whole range of a
    /// runtime parameter) greater than zero.
    pub positive: bool,
}

/// The inertia tensor about the centre of mass, in the body frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Inertia {
    /// Planar specs: the moment about the z axis through the centre of mass.
    Planar(Expr),
    /// Spatial specs: `[ixx, iyy, izz, ixy, ixz, iyz]` of the symmetric tensor.
    Full([Expr; 6]),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    pub name: String,
    pub mass: Expr,
    /// Centre of mass in the body frame.
    pub com: Vec3,
    pub inertia: Inertia,
    /// Named points in the body frame (e.g. `tip`), ordered by name.
    pub points: BTreeMap<String, Vec3>,
}

/// A body reference: the ground (the fixed world frame) or an index into [`Linkage::bodies`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum BodyRef {
    Ground,
    Body(usize),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointType {
    Revolute,
    Prismatic,
}

/// A joint of the kinematic tree. The child frame is
/// `parent ∘ Trans(origin) ∘ Rot(rotation) ∘ Motion(axis, q)`, where `Motion` is a rotation by
/// `q` about `axis` (revolute) or a translation by `q` along it (prismatic), `axis` being
/// expressed in the joint frame (after the fixed rotation).
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    pub name: String,
    /// The generalized coordinate this joint introduces (e.g. `Q1`).
    pub coordinate: String,
    pub joint_type: JointType,
    pub parent: BodyRef,
    /// Index into [`Linkage::bodies`].
    pub child: usize,
    /// Position of the joint in the parent frame.
    pub origin: Vec3,
    /// Fixed rotation of the joint frame relative to the parent frame, as roll–pitch–yaw angles
    /// `[rx, ry, rz]` applied as `Rz(rz) Ry(ry) Rx(rx)`. Planar specs set only `rz` (`angle`).
    pub rotation: Vec3,
    /// Unit axis in the joint frame. Planar revolute joints: `[0, 0, 1]`; planar prismatic
    /// joints: in the x–y plane.
    pub axis: [f64; 3],
    pub actuated: bool,
    /// Allowed coordinate range `[min, max]` (rad or m), if given.
    pub limits: Option<(f64, f64)>,
    /// The drive at this joint (motor and gear inertia, friction), if the spec gives one.
    pub drive: Option<Drive>,
}

/// A joint's drive: a motor behind a gear, and the joint's friction. Every value is an
/// expression over the parameters (so that identification can set it). Units are those of
/// the joint's coordinate: rad and N·m for a revolute joint, m and N for a prismatic one.
///
/// The drive enters the dynamics as Pinocchio's `armature` does: the joint's diagonal entry
/// of M gains the reflected inertia [`Drive::reflected_inertia`] (constant, so C and G are
/// unchanged), and the generalized forces gain the friction τ_f = viscous·q̇ + coulomb·σ(q̇),
/// σ(v) = v / √(v² + v_s²), a smooth sign (|σ| < 1, σ(±v_s) = ±0.71, ±0.995 at 10 v_s).
/// Neglected: the rotor's own motion with the link that carries the motor (the gyroscopic
/// and parent-rotation terms of a rotor model, of relative order 1/G), gear elasticity and
/// backlash, and friction that depends on load.
#[derive(Debug, Clone, PartialEq)]
pub struct Drive {
    /// Motor turns per joint turn (G; default 1).
    pub gear_ratio: Expr,
    /// Rotor (and gear input) inertia on the motor side, kg·m² (default 0).
    pub rotor_inertia: Expr,
    /// Inertia at the joint beside the rotor's (default 0), kg·m² or kg.
    pub armature: Expr,
    /// Viscous friction at the joint (default 0), N·m·s/rad or N·s/m.
    pub viscous: Expr,
    /// Coulomb friction at the joint (default 0), N·m or N.
    pub coulomb: Expr,
    /// v_s of the smooth sign (default 0.01 rad/s or m/s): below it Coulomb friction fades.
    pub coulomb_velocity: Expr,
    /// A series elastic drive's spring stiffness (N·m/rad or N/m): the rotor then sits behind
    /// the spring, its inertia is the drive's own state and is not reflected into M.
    pub stiffness: Option<Expr>,
}

impl Drive {
    /// A drive with only an inertia at the joint (`armature = …`).
    pub fn armature(armature: Expr) -> Self {
        Drive {
            gear_ratio: Expr::Num(1.0),
            rotor_inertia: Expr::Num(0.0),
            armature,
            viscous: Expr::Num(0.0),
            coulomb: Expr::Num(0.0),
            coulomb_velocity: Expr::Num(DEFAULT_COULOMB_VELOCITY),
            stiffness: None,
        }
    }

    /// The inertia the drive adds to its coordinate's diagonal of M: armature + G²·J_rotor
    /// for a rigid drive, the armature alone behind a spring.
    pub fn reflected_inertia(&self) -> Expr {
        if self.stiffness.is_some() {
            return self.armature.clone();
        }
        let g2 = Expr::Pow(Box::new(self.gear_ratio.clone()), 2);
        Expr::Add(
            Box::new(self.armature.clone()),
            Box::new(Expr::Mul(
                Box::new(g2),
                Box::new(self.rotor_inertia.clone()),
            )),
        )
    }
}

/// The default `coulomb_velocity` v_s of a drive's smooth sign (rad/s or m/s).
pub const DEFAULT_COULOMB_VELOCITY: f64 = 0.01;

/// Default assembly mode of a loop: the sign of the determinant of that loop's passive
/// constraint Jacobian (∂Φ/∂q_p for the passive coordinates the loop determines) at the
/// configuration to use. For a 2R dyad the two circle intersections have opposite signs.
/// Also a chain's inverse-kinematics working mode ([`TaskPoint::working_modes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AssemblyMode {
    Positive,
    Negative,
}

impl AssemblyMode {
    /// +1.0 or −1.0.
    pub fn sign(self) -> f64 {
        match self {
            AssemblyMode::Positive => 1.0,
            AssemblyMode::Negative => -1.0,
        }
    }
}

/// A point on a body: the body and the point's position in its frame (resolved from a named
/// point, or given directly).
#[derive(Debug, Clone, PartialEq)]
pub struct BodyPoint {
    pub body: usize,
    /// Name of the point on the body, if it was referred to by name.
    pub point: Option<String>,
    pub position: Vec3,
}

/// A loop closure: a cut joint between point `a` and point `b` (see [`CutJoint`] for what it
/// leaves free and its equations Φ).
#[derive(Debug, Clone, PartialEq)]
pub struct Closure {
    pub name: String,
    pub a: BodyPoint,
    pub b: BodyPoint,
    pub assembly_mode: AssemblyMode,
    /// The cut joint (`joint = …` in the spec; a pin or ball by default).
    pub joint: CutJoint,
}

impl Closure {
    /// How many scalar equations this closure adds to Φ.
    pub fn equations(&self, kind: Kind) -> usize {
        self.joint.equations(kind)
    }
}

/// The joint a closure cuts, and so its equations Φ (rows in this order; world axes; R_a, R_b
/// the bodies' world rotations, p_a, p_b the points' world positions):
///
/// | joint | spec | rows |
/// |---|---|---|
/// | [`CutJoint::Pin`] | `"pin"` (planar), `"ball"` (spatial) | p_a − p_b (x, y; or x, y, z) |
/// | [`CutJoint::Slot`] | `"slot"` (planar) | (R_b n)·(p_a − p_b), n = axis turned +90° |
/// | [`CutJoint::Revolute`] | `"revolute"` (spatial) | p_a − p_b, then (R_a u_a)·(R_b e₁), (R_a u_a)·(R_b e₂) |
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CutJoint {
    /// The two points coincide: a revolute pin in the plane (2 equations), a ball joint in
    /// space (3 equations).
    Pin,
    /// Planar only: point `a` stays on the line of body `b` through point `b` along `axis`
    /// (a unit vector in b's frame, z = 0), turning and sliding freely: 1 equation, the
    /// offset along the line's normal n = (−axis_y, axis_x).
    Slot { axis: [f64; 3] },
    /// Spatial only: the points coincide and a's axis (`axis_a`, unit, in a's frame) stays
    /// parallel to b's (`axis_b`, unit, in b's frame): 5 equations, the last two a's axis
    /// dotted with `normals_b` (e₁, e₂: unit, perpendicular to `axis_b` and to each other, in
    /// b's frame; from [`CutJoint::normals_of`]).
    Revolute {
        axis_a: [f64; 3],
        axis_b: [f64; 3],
        normals_b: [[f64; 3]; 2],
    },
}

impl CutJoint {
    /// Number of scalar equations of this cut joint in a mechanism of `kind`.
    pub fn equations(&self, kind: Kind) -> usize {
        match (self, kind) {
            (CutJoint::Pin, Kind::Planar) => 2,
            (CutJoint::Pin, Kind::Spatial) => 3,
            (CutJoint::Slot { .. }, _) => 1,
            (CutJoint::Revolute { .. }, _) => 5,
        }
    }

    /// The spec's word for this joint in a mechanism of `kind`.
    pub fn word(&self, kind: Kind) -> &'static str {
        match (self, kind) {
            (CutJoint::Pin, Kind::Planar) => "pin",
            (CutJoint::Pin, Kind::Spatial) => "ball",
            (CutJoint::Slot { .. }, _) => "slot",
            (CutJoint::Revolute { .. }, _) => "revolute",
        }
    }

    /// The slot's normal n = (−axis_y, axis_x, 0) in b's frame (`None` for other joints).
    pub fn slot_normal(&self) -> Option<[f64; 3]> {
        match self {
            CutJoint::Slot { axis } => Some([-axis[1], axis[0], 0.0]),
            _ => None,
        }
    }

    /// Two unit vectors perpendicular to the unit vector `u` and to each other, fixed by `u`
    /// alone: e₁ = normalise(u × c) with c the coordinate axis along which u has its smallest
    /// component (the first such of x, y, z), e₂ = u × e₁ (so (e₁, e₂, u) is right-handed).
    pub fn normals_of(u: [f64; 3]) -> [[f64; 3]; 2] {
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let mut k = 0;
        for i in 1..3 {
            if u[i].abs() < u[k].abs() {
                k = i;
            }
        }
        let mut c = [0.0; 3];
        c[k] = 1.0;
        let e1 = cross(u, c);
        let n = (e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]).sqrt();
        let e1 = e1.map(|x| x / n);
        [e1, cross(u, e1)]
    }
}

/// A point whose position, Jacobian and inverse kinematics the model provides (e.g. the foot).
#[derive(Debug, Clone, PartialEq)]
pub struct TaskPoint {
    pub name: String,
    pub at: BodyPoint,
    /// The inverse-kinematics working mode of each chain reaching the point, in chain order
    /// ([`Linkage::pinned_points`] of `at`): the sign of the chain's 2×2 Jacobian determinant
    /// det ∂P/∂(q_proximal, q_distal), which for a 2R chain is the sign of the sine of its
    /// elbow (distal, relative) angle. Empty when the spec gives none; otherwise, by
    /// validation, one per chain, each chain two joints from the ground, in a planar spec.
    pub working_modes: Vec<AssemblyMode>,
}

/// A sensor mount: an IMU (or other angle sensor) riding on a body, measuring that body's angle
/// relative to `relative_to` (the ground if `None`).
#[derive(Debug, Clone, PartialEq)]
pub struct Sensor {
    pub name: String,
    pub kind: String,
    pub body: usize,
    pub relative_to: Option<usize>,
}

/// A generalized coordinate, in model order (actuated first, then passive, each in spec order).
#[derive(Debug, Clone, PartialEq)]
pub struct Coordinate {
    pub name: String,
    /// Index into [`Linkage::joints`].
    pub joint: usize,
    pub actuated: bool,
}

/// What kind of spec item a name belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum NameKind {
    /// The model's `name`.
    Model,
    /// A parameter (the key of its `[parameters.NAME]` table).
    Parameter,
    Body,
    /// A named point of a body, written `body.point` (e.g. `link3.tip`): point names are only
    /// unique per body, and a name cannot hold a `.`.
    Point,
    /// A joint by its name: its `name`, or its coordinate when it gives none (the span is then
    /// the coordinate's).
    Joint,
    Coordinate,
    Closure,
    TaskPoint,
    Sensor,
}

/// Where each name of a linkage is declared in the spec source it was read from: the byte span
/// of the declaring string value or key. Empty for a linkage built by hand.
///
/// Spans say where a linkage was written, not what it is: `==` on `NameSpans` is always true,
/// so that linkages that differ only in formatting (a spec and its [`to_toml`](crate::to_toml)
/// write-back, say) compare equal.
#[derive(Debug, Clone, Default)]
pub struct NameSpans {
    spans: BTreeMap<NameKind, BTreeMap<String, Range<usize>>>,
    /// The files the spans point into (more than one when the spec extends another).
    pub sources: crate::Sources,
}

impl NameSpans {
    /// The span of the declaration of `name` of this kind, if known.
    pub fn get(&self, kind: NameKind, name: &str) -> Option<Range<usize>> {
        self.spans.get(&kind)?.get(name).cloned()
    }

    /// Every known declaration, by kind, then name.
    pub fn iter(&self) -> impl Iterator<Item = (NameKind, &str, Range<usize>)> + '_ {
        self.spans.iter().flat_map(|(kind, names)| {
            names
                .iter()
                .map(|(name, span)| (*kind, name.as_str(), span.clone()))
        })
    }

    pub fn is_empty(&self) -> bool {
        self.spans.is_empty()
    }

    /// Records a declaration; the first one of a name is kept (validation refuses duplicates,
    /// and reports them at the second).
    pub(crate) fn declare(&mut self, kind: NameKind, name: &str, span: Range<usize>) {
        self.spans
            .entry(kind)
            .or_default()
            .entry(name.to_string())
            .or_insert(span);
    }
}

impl PartialEq for NameSpans {
    /// Always true: see [`NameSpans`].
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// A validated linkage.
#[derive(Debug, Clone, PartialEq)]
pub struct Linkage {
    pub name: String,
    pub description: String,
    /// The spec file as given (relative path), for provenance in generated files.
    pub source: String,
    pub kind: Kind,
    /// The generated code's floating-point type.
    pub precision: Precision,
    /// Gravity acceleration vector in the world frame.
    pub gravity: Vec3,
    /// Parameters in dependency order: a derived parameter comes after everything it refers to.
    pub parameters: Vec<Parameter>,
    pub bodies: Vec<Body>,
    /// Joints in tree order: a joint whose parent is a body comes after the joint that moves it.
    pub joints: Vec<Joint>,
    pub closures: Vec<Closure>,
    pub task_points: Vec<TaskPoint>,
    pub sensors: Vec<Sensor>,
    /// Where each name is declared in the spec source, for consumers that report problems
    /// about names they derive (see [`Linkage::name_span`]). Ignored by `==`.
    pub name_spans: NameSpans,
}

impl Linkage {
    /// Byte span of the declaration of `name` of this kind in the spec source, if known: the
    /// source given to [`parse_str`](crate::parse_str) (or read by [`load`](crate::load)), for
    /// [`located_diagnostics`](crate::located_diagnostics). `None` for a name the linkage does
    /// not declare, and for every name of a linkage built by hand. A point is named
    /// `body.point` ([`NameKind::Point`]).
    pub fn name_span(&self, kind: NameKind, name: &str) -> Option<Range<usize>> {
        self.name_spans.get(kind, name)
    }

    /// The files the spec was read from, the main one first (more than one when it extends
    /// another): the span space of [`Linkage::name_span`], for
    /// [`located_in`](crate::located_in). Empty for a linkage built by hand.
    pub fn sources(&self) -> &crate::Sources {
        &self.name_spans.sources
    }

    /// The coordinates in model order: actuated first, then passive.
    pub fn coordinates(&self) -> Vec<Coordinate> {
        let mut out: Vec<Coordinate> = Vec::with_capacity(self.joints.len());
        for actuated in [true, false] {
            for (i, j) in self.joints.iter().enumerate() {
                if j.actuated == actuated {
                    out.push(Coordinate {
                        name: j.coordinate.clone(),
                        joint: i,
                        actuated,
                    });
                }
            }
        }
        out
    }

    /// Number of actuated coordinates (the mobility, by validation).
    pub fn actuated_count(&self) -> usize {
        self.joints.iter().filter(|j| j.actuated).count()
    }

    /// Number of scalar closure equations: per closure, 2 for a planar pin, 3 for a ball, 1
    /// for a slot, 5 for a spatial revolute ([`CutJoint::equations`]).
    pub fn closure_equations(&self) -> usize {
        self.closures.iter().map(|c| c.equations(self.kind)).sum()
    }

    /// The points pinned to `at` through closures, `at` first: for a task point, the chains
    /// reaching it in chain order (see [`pinned_points`]).
    pub fn pinned_points(&self, at: &BodyPoint) -> Vec<BodyPoint> {
        pinned_points(&self.closures, at)
    }

    /// The joint that moves `body` (its parent joint in the tree).
    pub fn parent_joint(&self, body: usize) -> Option<usize> {
        self.joints.iter().position(|j| j.child == body)
    }

    /// Index of the body called `name`.
    pub fn body_index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// The parameter called `name`.
    pub fn parameter(&self, name: &str) -> Option<&Parameter> {
        self.parameters.iter().find(|p| p.name == name)
    }

    /// Names of the runtime parameters, in spec order.
    pub fn runtime_parameters(&self) -> Vec<&Parameter> {
        self.parameters
            .iter()
            .filter(|p| matches!(p.kind, ParamKind::Runtime { .. }))
            .collect()
    }

    /// Every numeric parameter value (fixed, runtime and derived), with runtime parameters at
    /// their defaults unless `overrides` sets them. Fails on an unknown override, a runtime value
    /// outside its range, or a non-finite result.
    pub fn parameter_values(
        &self,
        overrides: &BTreeMap<String, f64>,
    ) -> Result<BTreeMap<String, f64>, ParamError> {
        for name in overrides.keys() {
            match self.parameter(name).map(|p| &p.kind) {
                None => return Err(ParamError::Unknown(name.clone())),
                Some(ParamKind::Derived { .. }) => return Err(ParamError::Derived(name.clone())),
                Some(_) => {}
            }
        }
        let mut values = BTreeMap::new();
        for p in &self.parameters {
            let v = match &p.kind {
                ParamKind::Fixed { value } => overrides.get(&p.name).copied().unwrap_or(*value),
                ParamKind::Runtime { default, min, max } => {
                    let v = overrides.get(&p.name).copied().unwrap_or(*default);
                    if !(v >= *min && v <= *max) {
                        return Err(ParamError::OutOfRange {
                            name: p.name.clone(),
                            value: v,
                            min: *min,
                            max: *max,
                        });
                    }
                    v
                }
                ParamKind::Derived { expr } => expr.eval(&values),
            };
            if !v.is_finite() {
                return Err(ParamError::NonFinite(p.name.clone()));
            }
            if p.positive && v <= 0.0 {
                return Err(ParamError::NotPositive {
                    name: p.name.clone(),
                    value: v,
                });
            }
            values.insert(p.name.clone(), v);
        }
        self.check_bodies(&values)?;
        self.check_drives(&values)?;
        Ok(values)
    }

    /// The rules validation applies to each drive at the defaults, applied to `values`.
    fn check_drives(&self, values: &BTreeMap<String, f64>) -> Result<(), ParamError> {
        for j in &self.joints {
            let Some(d) = &j.drive else { continue };
            let mut items = vec![
                ("gear_ratio", &d.gear_ratio),
                ("rotor_inertia", &d.rotor_inertia),
                ("armature", &d.armature),
                ("viscous", &d.viscous),
                ("coulomb", &d.coulomb),
                ("coulomb_velocity", &d.coulomb_velocity),
            ];
            if let Some(k) = &d.stiffness {
                items.push(("stiffness", k));
            }
            for (key, e) in items {
                let v = e.eval(values);
                let rule = crate::validate::drive_rule(key);
                if !v.is_finite() || !rule.holds(v) {
                    return Err(ParamError::Drive {
                        joint: j.name.clone(),
                        problem: format!("its `{key}` would be {v}, it {}", rule.words()),
                    });
                }
            }
        }
        Ok(())
    }

    /// The rules the spec's validation applies to its bodies at the defaults, applied to
    /// `values`: a mass that is given is positive (a body written without one is massless), a
    /// planar Izz is not negative, a spatial tensor is positive semidefinite and meets the
    /// triangle inequality.
    // `!(x > 0.0)` rather than `x <= 0.0`: a NaN mass or moment is refused too.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    fn check_bodies(&self, values: &BTreeMap<String, f64>) -> Result<(), ParamError> {
        for b in &self.bodies {
            let massless = matches!(b.mass, Expr::Num(m) if m == 0.0);
            let mass = b.mass.eval(values);
            if !massless && !(mass > 0.0) {
                return Err(ParamError::Body {
                    body: b.name.clone(),
                    problem: format!("its mass would be {mass}, it must be > 0"),
                });
            }
            match &b.inertia {
                Inertia::Planar(e) => {
                    let izz = e.eval(values);
                    if !(izz >= 0.0) {
                        return Err(ParamError::Body {
                            body: b.name.clone(),
                            problem: format!("its inertia Izz would be {izz}, it must be >= 0"),
                        });
                    }
                }
                Inertia::Full(es) => {
                    let c: [f64; 6] = std::array::from_fn(|i| es[i].eval(values));
                    let fault = match c.iter().all(|v| v.is_finite()) {
                        false => Some(format!("its inertia would not be finite: {c:?}")),
                        true => check_tensor(c).map(|f| match f {
                            InertiaFault::NotPositiveSemidefinite { principal } => format!(
                                "its inertia would not be positive semidefinite (principal moments {principal:?})"
                            ),
                            InertiaFault::Triangle { principal } => format!(
                                "its inertia would violate the triangle inequality (principal moments {principal:?})"
                            ),
                        }),
                    };
                    if let Some(problem) = fault {
                        return Err(ParamError::Body {
                            body: b.name.clone(),
                            problem,
                        });
                    }
                }
            }
        }
        Ok(())
    }
}

/// The points that coincide with `at` through `closures`, `at` first, then each point a closure
/// pins to one already found, the closures taken in order and the pass repeated until nothing
/// is added (transitively pinned points come after directly pinned ones; slots pin nothing).
/// Points compare by
/// body and position expression. The order is the chain order of [`TaskPoint::working_modes`].
pub fn pinned_points(closures: &[Closure], at: &BodyPoint) -> Vec<BodyPoint> {
    let same = |p: &BodyPoint, q: &BodyPoint| p.body == q.body && p.position == q.position;
    let mut found = vec![at.clone()];
    loop {
        let mut grew = false;
        // A slot's points do not coincide: its point `a` only runs along b's line.
        for c in closures
            .iter()
            .filter(|c| !matches!(c.joint, CutJoint::Slot { .. }))
        {
            for (this, other) in [(&c.a, &c.b), (&c.b, &c.a)] {
                if found.iter().any(|p| same(p, this)) && !found.iter().any(|p| same(p, other)) {
                    found.push(other.clone());
                    grew = true;
                }
            }
        }
        if !grew {
            return found;
        }
    }
}

/// Why a set of parameter values was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter `{0}`")]
    Unknown(String),
    #[error("parameter `{0}` is derived from others and cannot be set")]
    Derived(String),
    #[error("parameter `{name}` = {value} is outside its allowed range [{min}, {max}]")]
    OutOfRange {
        name: String,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("parameter `{0}` evaluates to a non-finite value")]
    NonFinite(String),
    #[error("parameter `{name}` = {value} breaks the spec's rule `positive = true` (must be > 0)")]
    NotPositive { name: String, value: f64 },
    #[error("with these parameter values body `{body}` is not a real body: {problem}")]
    Body { body: String, problem: String },
    #[error(
        "with these parameter values the drive of joint `{joint}` is not a real drive: {problem}"
    )]
    Drive { joint: String, problem: String },
}
