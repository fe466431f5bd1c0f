//! The linkage turned into numbers: every parameter expression of the spec evaluated once, the
//! joint tree resolved into parent indices and fixed transforms, the coordinate order fixed
//! (actuated first, as `Linkage::coordinates`). Everything downstream reads only this.

use crate::error::Error;
use model_spec::{BodyPoint, BodyRef, Expr, Inertia, JointType, Kind, Linkage, Vec3};
use nalgebra::{Matrix3, Rotation3, Vector3};
use std::collections::BTreeMap;

/// A body's mass properties in its own frame.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyInertia {
    pub name: String,
    pub mass: f64,
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass (planar specs: only `zz` is non-zero).
    pub inertia: Matrix3<f64>,
}

/// A joint with its fixed part evaluated.
#[derive(Debug, Clone, PartialEq)]
pub struct JointFrame {
    /// Parent body, `None` for the ground.
    pub parent: Option<usize>,
    pub child: usize,
    pub origin: Vector3<f64>,
    /// The fixed rotation `Rz(rz) Ry(ry) Rx(rx)`.
    pub rotation: Matrix3<f64>,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    pub prismatic: bool,
    /// Index of the joint's coordinate in model order.
    pub coordinate: usize,
}

/// A point fixed on a body.
#[derive(Debug, Clone, PartialEq)]
pub struct PointOnBody {
    pub body: usize,
    pub position: Vector3<f64>,
}

/// A loop closure: point `a` pinned to point `b`.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosurePoints {
    pub name: String,
    pub a: PointOnBody,
    pub b: PointOnBody,
    /// +1 or −1: the sign of this loop's passive determinant at the default assembly.
    pub assembly_sign: f64,
    /// What the cut joint leaves free, and so its equations.
    pub cut: Cut,
    /// The passive coordinates (model order) this loop determines, if they could be assigned:
    /// those on the loop's tree path not already claimed by an earlier loop.
    pub passive: Vec<usize>,
}

/// A closure's cut joint, as this model writes its equations (its own reading of the spec
/// format's definitions, not model-spec's or model-gen's code).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cut {
    /// The points coincide (planar pin: x, y; spatial ball: x, y, z).
    Pin,
    /// Planar slot: one row, the slot's normal (b's axis turned +90°, in b's frame) dotted
    /// with the gap p_a − p_b in world axes.
    Slot { normal_b: Vector3<f64> },
    /// Spatial revolute: the points coincide (3 rows), then a's axis dotted with b's two
    /// normals e₁, e₂ (2 rows), every vector in its own body's frame.
    Revolute {
        axis_a: Vector3<f64>,
        normals_b: [Vector3<f64>; 2],
    },
}

impl Cut {
    fn of(joint: &model_spec::CutJoint) -> Cut {
        match joint {
            model_spec::CutJoint::Pin => Cut::Pin,
            model_spec::CutJoint::Slot { axis } => Cut::Slot {
                normal_b: Vector3::new(-axis[1], axis[0], 0.0),
            },
            model_spec::CutJoint::Revolute { axis_a, axis_b, .. } => {
                let u = Vector3::from_column_slice(axis_b);
                // The spec's rule: e₁ = u × (the coordinate axis of u's smallest component,
                // the first of x, y, z on a tie), normalised; e₂ = u × e₁.
                let smallest = (0..3).fold(0, |k, i| if u[i].abs() < u[k].abs() { i } else { k });
                let e1 = u.cross(&Vector3::ith(smallest, 1.0)).normalize();
                Cut::Revolute {
                    axis_a: Vector3::from_column_slice(axis_a),
                    normals_b: [e1, u.cross(&e1)],
                }
            }
        }
    }

    /// Rows this cut adds to Φ in a mechanism whose points have `dim` components.
    pub fn equations(&self, dim: usize) -> usize {
        match self {
            Cut::Pin => dim,
            Cut::Slot { .. } => 1,
            Cut::Revolute { .. } => 5,
        }
    }
}

/// A coordinate's drive, evaluated: the inertia it adds at the joint and its friction.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveValues {
    /// G² J_rotor + armature (rigid drive) or the armature alone (behind a series spring).
    pub inertia: f64,
    pub viscous: f64,
    pub coulomb: f64,
    /// v_s of the smooth sign v / √(v² + v_s²).
    pub coulomb_velocity: f64,
}

impl DriveValues {
    /// τ_f at the joint velocity `v`.
    pub fn friction(&self, v: f64) -> f64 {
        let smooth_sign = if self.coulomb == 0.0 {
            0.0
        } else {
            v / v.hypot(self.coulomb_velocity)
        };
        self.viscous * v + self.coulomb * smooth_sign
    }
}

/// The numeric model of a linkage.
#[derive(Debug, Clone)]
pub struct NumericModel {
    pub name: String,
    pub kind: Kind,
    /// Coordinate names in model order.
    pub coordinates: Vec<String>,
    pub actuated: usize,
    /// Joints in tree order (parent before child).
    pub joints: Vec<JointFrame>,
    pub bodies: Vec<BodyInertia>,
    pub closures: Vec<ClosurePoints>,
    /// Task points by name, in spec order.
    pub tasks: Vec<(String, PointOnBody)>,
    pub gravity: Vector3<f64>,
    /// Every parameter value used.
    pub parameters: BTreeMap<String, f64>,
    /// Per coordinate (model order): the spec limits, if any.
    pub limits: Vec<Option<(f64, f64)>>,
    /// Per coordinate (model order): whether it is a prismatic coordinate.
    pub prismatic: Vec<bool>,
    /// Per coordinate (model order): its drive (zero without one).
    pub drives: Vec<DriveValues>,
    /// A characteristic length of the mechanism (largest distance in the spec), for ranges
    /// of prismatic coordinates and for scaling tolerances.
    pub length_scale: f64,
}

/// Evaluates an expression and refuses a non-finite result, naming the place.
fn eval(
    expr: &Expr,
    values: &BTreeMap<String, f64>,
    what: impl Fn() -> String,
) -> Result<f64, Error> {
    let v = expr.eval(values);
    if v.is_finite() {
        Ok(v)
    } else {
        Err(Error::NonFinite { what: what() })
    }
}

fn eval3(v: &Vec3, values: &BTreeMap<String, f64>, what: &str) -> Result<Vector3<f64>, Error> {
    let mut out = Vector3::zeros();
    for (i, e) in v.iter().enumerate() {
        out[i] = eval(e, values, || format!("{what}[{i}]"))?;
    }
    Ok(out)
}

impl NumericModel {
    /// Evaluates the linkage at the parameter defaults, with `overrides` applied (see
    /// `Linkage::parameter_values`), and checks the tree structure it relies on.
    pub fn new(
        linkage: &Linkage,
        overrides: &BTreeMap<String, f64>,
    ) -> Result<NumericModel, Error> {
        let values = linkage.parameter_values(overrides)?;
        let coords = linkage.coordinates();
        let mut coordinate_of_joint = vec![usize::MAX; linkage.joints.len()];
        for (k, c) in coords.iter().enumerate() {
            if c.joint >= linkage.joints.len() {
                return Err(Error::Structure(format!(
                    "coordinate `{}` has no joint",
                    c.name
                )));
            }
            coordinate_of_joint[c.joint] = k;
        }
        if let Some(j) = coordinate_of_joint.iter().position(|&k| k == usize::MAX) {
            return Err(Error::Structure(format!(
                "joint `{}` has no coordinate",
                linkage.joints[j].name
            )));
        }

        let mut bodies = Vec::with_capacity(linkage.bodies.len());
        for b in &linkage.bodies {
            let mass = eval(&b.mass, &values, || format!("mass of body `{}`", b.name))?;
            let com = eval3(&b.com, &values, &format!("com of body `{}`", b.name))?;
            let what = |c: &str| format!("inertia {c} of body `{}`", b.name);
            let inertia = match &b.inertia {
                Inertia::Planar(izz) => {
                    let izz = eval(izz, &values, || what("izz"))?;
                    Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, izz)
                }
                Inertia::Full([ixx, iyy, izz, ixy, ixz, iyz]) => {
                    let ixx = eval(ixx, &values, || what("ixx"))?;
                    let iyy = eval(iyy, &values, || what("iyy"))?;
                    let izz = eval(izz, &values, || what("izz"))?;
                    let ixy = eval(ixy, &values, || what("ixy"))?;
                    let ixz = eval(ixz, &values, || what("ixz"))?;
                    let iyz = eval(iyz, &values, || what("iyz"))?;
                    Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz)
                }
            };
            bodies.push(BodyInertia {
                name: b.name.clone(),
                mass,
                com,
                inertia,
            });
        }

        // Tree order: every body moved by exactly one joint, the parent placed before.
        let mut placed = vec![false; bodies.len()];
        let mut joints = Vec::with_capacity(linkage.joints.len());
        for (ji, j) in linkage.joints.iter().enumerate() {
            let parent = match j.parent {
                BodyRef::Ground => None,
                BodyRef::Body(p) => {
                    if p >= bodies.len() || !placed[p] {
                        return Err(Error::Structure(format!(
                            "joint `{}`: parent body {p} is not placed before it",
                            j.name
                        )));
                    }
                    Some(p)
                }
            };
            if j.child >= bodies.len() || placed[j.child] {
                return Err(Error::Structure(format!(
                    "joint `{}`: child body {} is missing or already moved by another joint",
                    j.name, j.child
                )));
            }
            placed[j.child] = true;
            let origin = eval3(&j.origin, &values, &format!("origin of joint `{}`", j.name))?;
            let rpy = eval3(
                &j.rotation,
                &values,
                &format!("rotation of joint `{}`", j.name),
            )?;
            let rotation = *Rotation3::from_axis_angle(&Vector3::z_axis(), rpy[2]).matrix()
                * *Rotation3::from_axis_angle(&Vector3::y_axis(), rpy[1]).matrix()
                * *Rotation3::from_axis_angle(&Vector3::x_axis(), rpy[0]).matrix();
            let axis = Vector3::from(j.axis);
            let norm = axis.norm();
            if !(norm.is_finite() && norm > 0.0) {
                return Err(Error::Structure(format!(
                    "joint `{}` has a zero axis",
                    j.name
                )));
            }
            joints.push(JointFrame {
                parent,
                child: j.child,
                origin,
                rotation,
                axis: axis / norm,
                prismatic: j.joint_type == JointType::Prismatic,
                coordinate: coordinate_of_joint[ji],
            });
        }
        if let Some(b) = placed.iter().position(|p| !p) {
            return Err(Error::Structure(format!(
                "body `{}` is moved by no joint",
                bodies[b].name
            )));
        }

        let point = |p: &BodyPoint, what: &str| -> Result<PointOnBody, Error> {
            if p.body >= bodies.len() {
                return Err(Error::Structure(format!("{what}: no body {}", p.body)));
            }
            Ok(PointOnBody {
                body: p.body,
                position: eval3(&p.position, &values, what)?,
            })
        };
        let mut closures = Vec::with_capacity(linkage.closures.len());
        for c in &linkage.closures {
            closures.push(ClosurePoints {
                name: c.name.clone(),
                a: point(&c.a, &format!("closure `{}` point a", c.name))?,
                b: point(&c.b, &format!("closure `{}` point b", c.name))?,
                assembly_sign: c.assembly_mode.sign(),
                cut: Cut::of(&c.joint),
                passive: Vec::new(),
            });
        }
        let mut tasks = Vec::with_capacity(linkage.task_points.len());
        for t in &linkage.task_points {
            tasks.push((
                t.name.clone(),
                point(&t.at, &format!("task point `{}`", t.name))?,
            ));
        }
        let gravity = eval3(&linkage.gravity, &values, "gravity")?;

        let n = coords.len();
        let mut limits = vec![None; n];
        let mut prismatic = vec![false; n];
        for j in &joints {
            prismatic[j.coordinate] = j.prismatic;
        }
        let mut drives = vec![DriveValues::default(); n];
        for (k, c) in coords.iter().enumerate() {
            let j = &linkage.joints[c.joint];
            limits[k] = j.limits;
            if let Some(d) = &j.drive {
                let what = |key: &str| format!("`{key}` of the drive of joint `{}`", j.name);
                let gear = eval(&d.gear_ratio, &values, || what("gear_ratio"))?;
                let rotor = eval(&d.rotor_inertia, &values, || what("rotor_inertia"))?;
                let armature = eval(&d.armature, &values, || what("armature"))?;
                // Behind a series spring the rotor is the drive's own state, not the link's.
                let reflected = if d.stiffness.is_some() {
                    0.0
                } else {
                    gear * gear * rotor
                };
                drives[k] = DriveValues {
                    inertia: armature + reflected,
                    viscous: eval(&d.viscous, &values, || what("viscous"))?,
                    coulomb: eval(&d.coulomb, &values, || what("coulomb"))?,
                    coulomb_velocity: eval(&d.coulomb_velocity, &values, || {
                        what("coulomb_velocity")
                    })?,
                };
            }
        }

        let mut length_scale: f64 = 0.0;
        for j in &joints {
            length_scale = length_scale.max(j.origin.norm());
        }
        for b in &bodies {
            length_scale = length_scale.max(b.com.norm());
        }
        for p in closures
            .iter()
            .flat_map(|c| [&c.a, &c.b])
            .chain(tasks.iter().map(|t| &t.1))
        {
            length_scale = length_scale.max(p.position.norm());
        }
        if length_scale == 0.0 {
            length_scale = 1.0;
        }

        let mut model = NumericModel {
            name: linkage.name.clone(),
            kind: linkage.kind,
            coordinates: coords.iter().map(|c| c.name.clone()).collect(),
            actuated: linkage.actuated_count(),
            joints,
            bodies,
            closures,
            tasks,
            gravity,
            parameters: values,
            limits,
            prismatic,
            drives,
            length_scale,
        };
        // More closure rows than passive coordinates is a redundant mechanism (a Bennett
        // linkage): every solve below is then a least-squares one over all the rows.
        if model.n() > model.actuated + model.nc() || model.n() < model.actuated {
            return Err(Error::Structure(format!(
                "{} coordinates, {} closure equations and {} actuated coordinates do not balance",
                model.n(),
                model.nc(),
                model.actuated
            )));
        }
        model.assign_loop_coordinates();
        Ok(model)
    }

    /// Number of coordinates.
    pub fn n(&self) -> usize {
        self.coordinates.len()
    }

    /// Number of actuated coordinates.
    pub fn na(&self) -> usize {
        self.actuated
    }

    /// Number of passive coordinates (the closure equations' rank in a valid mechanism).
    pub fn np(&self) -> usize {
        self.n() - self.actuated
    }

    /// Whether the closures write more equations than there are passive coordinates: their
    /// rows are then dependent (the mechanism moves by its geometry), and the passive solves
    /// are least-squares ones (exact, the rows being consistent), λ the minimum-norm one.
    pub fn redundant(&self) -> bool {
        self.nc() > self.np()
    }

    /// Number of closure equations.
    pub fn nc(&self) -> usize {
        let dim = self.dim();
        self.closures.iter().map(|c| c.cut.equations(dim)).sum()
    }

    /// Components of a point kept by closures and task points: 2 (x, y) in the plane, 3 in space.
    pub fn dim(&self) -> usize {
        match self.kind {
            Kind::Planar => 2,
            Kind::Spatial => 3,
        }
    }

    /// Index of a coordinate by name.
    pub fn coordinate_index(&self, name: &str) -> Option<usize> {
        self.coordinates.iter().position(|c| c == name)
    }

    /// Index of a task point by name.
    pub fn task_index(&self, name: &str) -> Result<usize, Error> {
        self.tasks
            .iter()
            .position(|(n, _)| n == name)
            .ok_or_else(|| Error::UnknownTask(name.to_string()))
    }

    /// The coordinates (model order) of the joints between `body` and the ground.
    fn path_to_ground(&self, body: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let mut current = Some(body);
        while let Some(b) = current {
            match self.joints.iter().find(|j| j.child == b) {
                Some(j) => {
                    out.push(j.coordinate);
                    current = j.parent;
                }
                None => break,
            }
        }
        out
    }

    /// Assigns each loop the passive coordinates it determines: the passive coordinates on
    /// the tree path between its two points, minus those claimed by earlier loops, in the
    /// spec's order for assembly modes (along the path from the ground to point `a`, proximal
    /// first, then to point `b`; docs/spec-format.md), which does not depend on the order in
    /// which the joints are listed. Left empty for every loop when the count does not match the
    /// loop's equations (then only the whole passive determinant is meaningful).
    fn assign_loop_coordinates(&mut self) {
        let dim = self.dim();
        let mut claimed = vec![false; self.n()];
        let mut assigned = Vec::with_capacity(self.closures.len());
        for c in &self.closures {
            // Proximal first (path_to_ground lists from the body down).
            let mut pa = self.path_to_ground(c.a.body);
            let mut pb = self.path_to_ground(c.b.body);
            pa.reverse();
            pb.reverse();
            let mine: Vec<usize> = pa
                .iter()
                .filter(|k| !pb.contains(k))
                .chain(pb.iter().filter(|k| !pa.contains(k)))
                .copied()
                .filter(|&k| k >= self.actuated && !claimed[k])
                .collect();
            if mine.len() != c.cut.equations(dim) {
                return;
            }
            for &k in &mine {
                claimed[k] = true;
            }
            assigned.push(mine);
        }
        for (c, mine) in self.closures.iter_mut().zip(assigned) {
            c.passive = mine;
        }
    }
}
