//! Hand-built linkages for the tests that must not depend on the spec parser: a planar double
//! pendulum (with a closed-form textbook model), a planar crank–rocker four-bar (one loop), and
//! a spatial arm and spatial RSSR-like loop with full inertia tensors.

use model_spec::{
    AssemblyMode, Body, BodyPoint, BodyRef, Closure, CutJoint, Expr, Inertia, Joint, JointType,
    Kind, Linkage, ParamKind, Parameter, TaskPoint,
};
use std::collections::BTreeMap;

fn num(v: f64) -> Expr {
    Expr::Num(v)
}

fn param(name: &str) -> Expr {
    Expr::Param(name.to_string())
}

fn v3(x: f64, y: f64, z: f64) -> [Expr; 3] {
    [num(x), num(y), num(z)]
}

fn fixed(name: &str, value: f64) -> Parameter {
    Parameter {
        name: name.into(),
        kind: ParamKind::Fixed { value },
        unit: String::new(),
        doc: String::new(),
        positive: true,
    }
}

fn runtime(name: &str, default: f64, min: f64, max: f64) -> Parameter {
    Parameter {
        name: name.into(),
        kind: ParamKind::Runtime { default, min, max },
        unit: String::new(),
        doc: String::new(),
        positive: true,
    }
}

fn planar_body(name: &str, mass: Expr, com_x: Expr, izz: Expr, tip: Expr) -> Body {
    Body {
        name: name.into(),
        mass,
        com: [com_x, num(0.0), num(0.0)],
        inertia: Inertia::Planar(izz),
        points: BTreeMap::from([("tip".to_string(), [tip, num(0.0), num(0.0)])]),
    }
}

#[allow(clippy::too_many_arguments)]
fn joint(
    coordinate: &str,
    joint_type: JointType,
    parent: BodyRef,
    child: usize,
    origin: [Expr; 3],
    rotation: [Expr; 3],
    axis: [f64; 3],
    actuated: bool,
) -> Joint {
    Joint {
        name: coordinate.into(),
        coordinate: coordinate.into(),
        joint_type,
        parent,
        child,
        origin,
        rotation,
        axis,
        actuated,
        limits: None,
        drive: None,
    }
}

fn revolute_z(
    coordinate: &str,
    parent: BodyRef,
    child: usize,
    origin: [Expr; 3],
    actuated: bool,
) -> Joint {
    joint(
        coordinate,
        JointType::Revolute,
        parent,
        child,
        origin,
        v3(0.0, 0.0, 0.0),
        [0.0, 0.0, 1.0],
        actuated,
    )
}

fn point(body: usize, name: Option<&str>, position: [Expr; 3]) -> BodyPoint {
    BodyPoint {
        body,
        point: name.map(str::to_string),
        position,
    }
}

fn linkage(name: &str, kind: Kind, gravity: [Expr; 3], parameters: Vec<Parameter>) -> Linkage {
    Linkage {
        name: name.into(),
        description: format!("hand-built {name} for the numeric reference tests"),
        source: String::new(),
        kind,
        precision: Default::default(),
        gravity,
        parameters,
        bodies: Vec::new(),
        joints: Vec::new(),
        closures: Vec::new(),
        task_points: Vec::new(),
        sensors: Vec::new(),
        name_spans: Default::default(),
    }
}

/// Values of the double pendulum used by the closed-form model.
#[derive(Debug, Clone, Copy)]
pub struct PendulumValues {
    pub l1: f64,
    pub lc1: f64,
    pub lc2: f64,
    pub m1: f64,
    pub m2: f64,
    pub i1: f64,
    pub i2: f64,
    pub g: f64,
}

/// Default values; `m2` is a runtime parameter (range [0.5, 3]), `g` a fixed one.
pub const PENDULUM: PendulumValues = PendulumValues {
    l1: 0.7,
    lc1: 0.3,
    lc2: 0.25,
    m1: 1.9,
    m2: 1.3,
    i1: 0.08,
    i2: 0.05,
    g: 9.81,
};

/// Planar double pendulum, both joints actuated, Q2 relative to link 1, angles from +x,
/// gravity (0, −g).
pub fn double_pendulum() -> Linkage {
    let p = PENDULUM;
    let mut l = linkage(
        "double_pendulum",
        Kind::Planar,
        [num(0.0), Expr::Neg(Box::new(param("g"))), num(0.0)],
        vec![
            fixed("g", p.g),
            runtime("m2", p.m2, 0.5, 3.0),
            fixed("L1", p.l1),
        ],
    );
    l.bodies = vec![
        planar_body("link1", num(p.m1), num(p.lc1), num(p.i1), param("L1")),
        planar_body("link2", param("m2"), num(p.lc2), num(p.i2), num(0.6)),
    ];
    l.joints = vec![
        revolute_z("Q1", BodyRef::Ground, 0, v3(0.0, 0.0, 0.0), true),
        revolute_z(
            "Q2",
            BodyRef::Body(0),
            1,
            [param("L1"), num(0.0), num(0.0)],
            true,
        ),
    ];
    l.task_points = vec![TaskPoint {
        name: "tip".into(),
        at: point(1, Some("tip"), v3(0.6, 0.0, 0.0)),
        working_modes: Vec::new(),
    }];
    l
}

/// Planar crank–rocker four-bar (Grashof: crank 0.2, coupler 0.7, rocker 0.5, ground 0.6):
/// crank Q1 actuated at the origin, coupler Q2 relative to the crank, rocker Q3 at (0.6, 0);
/// the coupler tip is pinned to the rocker tip.
pub fn four_bar() -> Linkage {
    let mut l = linkage(
        "four_bar",
        Kind::Planar,
        v3(0.0, -9.81, 0.0),
        vec![
            fixed("a", 0.2),
            fixed("b", 0.7),
            fixed("c", 0.5),
            fixed("d", 0.6),
        ],
    );
    l.bodies = vec![
        planar_body("crank", num(0.8), num(0.1), num(0.004), param("a")),
        planar_body("coupler", num(1.1), num(0.35), num(0.045), param("b")),
        planar_body("rocker", num(0.9), num(0.22), num(0.02), param("c")),
    ];
    l.joints = vec![
        revolute_z("Q1", BodyRef::Ground, 0, v3(0.0, 0.0, 0.0), true),
        revolute_z(
            "Q2",
            BodyRef::Body(0),
            1,
            [param("a"), num(0.0), num(0.0)],
            false,
        ),
        revolute_z(
            "Q3",
            BodyRef::Ground,
            2,
            [param("d"), num(0.0), num(0.0)],
            false,
        ),
    ];
    l.closures = vec![Closure {
        name: "pin".into(),
        a: point(1, Some("tip"), [param("b"), num(0.0), num(0.0)]),
        b: point(2, Some("tip"), [param("c"), num(0.0), num(0.0)]),
        assembly_mode: AssemblyMode::Negative,
        joint: CutJoint::Pin,
    }];
    l.task_points = vec![TaskPoint {
        name: "coupler_mid".into(),
        at: point(1, None, v3(0.35, 0.05, 0.0)),
        working_modes: Vec::new(),
    }];
    l
}

fn spatial_body(name: &str, mass: f64, com: [f64; 3], inertia: [f64; 6], tip: [f64; 3]) -> Body {
    Body {
        name: name.into(),
        mass: num(mass),
        com: v3(com[0], com[1], com[2]),
        inertia: Inertia::Full(inertia.map(num)),
        points: BTreeMap::from([("tip".to_string(), v3(tip[0], tip[1], tip[2]))]),
    }
}

/// Spatial serial arm: yaw about z, a pitch joint whose frame is rolled and pitched by a fixed
/// rpy, and a prismatic joint along a skew axis; full inertia tensors with products of
/// inertia; gravity (0, 0, −9.81).
pub fn spatial_arm() -> Linkage {
    let mut l = linkage(
        "spatial_arm",
        Kind::Spatial,
        v3(0.0, 0.0, -9.81),
        Vec::new(),
    );
    l.bodies = vec![
        spatial_body(
            "base",
            2.0,
            [0.02, 0.01, 0.1],
            [0.03, 0.035, 0.02, 0.002, -0.001, 0.003],
            [0.0, 0.0, 0.2],
        ),
        spatial_body(
            "upper",
            1.5,
            [0.2, 0.01, -0.02],
            [0.004, 0.03, 0.031, 0.001, 0.0005, -0.0008],
            [0.4, 0.0, 0.0],
        ),
        spatial_body(
            "slide",
            0.7,
            [0.1, 0.0, 0.01],
            [0.001, 0.006, 0.0062, 0.0002, 0.0, 0.0001],
            [0.2, 0.02, 0.0],
        ),
    ];
    l.joints = vec![
        joint(
            "Q1",
            JointType::Revolute,
            BodyRef::Ground,
            0,
            v3(0.0, 0.0, 0.1),
            v3(0.0, 0.0, 0.0),
            [0.0, 0.0, 1.0],
            true,
        ),
        joint(
            "Q2",
            JointType::Revolute,
            BodyRef::Body(0),
            1,
            v3(0.0, 0.0, 0.2),
            v3(0.3, -0.2, 0.1),
            [0.0, 1.0, 0.0],
            true,
        ),
        joint(
            "Q3",
            JointType::Prismatic,
            BodyRef::Body(1),
            2,
            v3(0.4, 0.0, 0.0),
            v3(0.0, 0.1, 0.0),
            [1.0, 0.2, 0.1],
            true,
        ),
    ];
    l.joints[2].limits = Some((-0.15, 0.15));
    l.task_points = vec![TaskPoint {
        name: "tool".into(),
        at: point(2, Some("tip"), v3(0.2, 0.02, 0.0)),
        working_modes: Vec::new(),
    }];
    l
}

/// Spatial loop: an actuated crank about z at the origin (radius 0.2); a passive yaw–pitch–
/// pitch chain (a 3R arm, upper 0.35, fore 0.4) with its shoulder at (0.4, 0, 0.25); the arm's
/// tip is held to the crank tip by a ball joint (3 equations, mobility 1). The two elbow
/// branches are the two assembly modes.
pub fn spatial_loop() -> Linkage {
    let mut l = linkage(
        "spatial_loop",
        Kind::Spatial,
        v3(0.0, 0.0, -9.81),
        Vec::new(),
    );
    l.bodies = vec![
        spatial_body(
            "crank",
            0.5,
            [0.1, 0.0, 0.0],
            [0.0002, 0.002, 0.0021, 0.0, 0.0, 0.0],
            [0.2, 0.0, 0.0],
        ),
        spatial_body(
            "turret",
            0.6,
            [0.0, 0.01, 0.05],
            [0.0005, 0.0005, 0.0001, 0.0, 0.0, 0.00002],
            [0.0, 0.0, 0.0],
        ),
        spatial_body(
            "upper",
            0.8,
            [0.17, 0.0, 0.01],
            [0.0004, 0.008, 0.008, 0.0001, 0.0002, 0.0],
            [0.35, 0.0, 0.0],
        ),
        spatial_body(
            "fore",
            0.7,
            [0.2, -0.01, 0.0],
            // ixx 0.0003 broke the triangle inequality (principal moments 0.00030, 0.00888,
            // 0.00932): a body no material makes, refused once overrides were checked.
            [0.0006, 0.009, 0.0092, 0.0, 0.0001, 0.0002],
            [0.4, 0.0, 0.0],
        ),
    ];
    l.joints = vec![
        joint(
            "Q1",
            JointType::Revolute,
            BodyRef::Ground,
            0,
            v3(0.0, 0.0, 0.0),
            v3(0.0, 0.0, 0.0),
            [0.0, 0.0, 1.0],
            true,
        ),
        joint(
            "P1",
            JointType::Revolute,
            BodyRef::Ground,
            1,
            v3(0.4, 0.0, 0.25),
            v3(0.0, 0.0, 0.0),
            [0.0, 0.0, 1.0],
            false,
        ),
        joint(
            "P2",
            JointType::Revolute,
            BodyRef::Body(1),
            2,
            v3(0.0, 0.0, 0.0),
            v3(0.0, 0.0, 0.0),
            [0.0, 1.0, 0.0],
            false,
        ),
        joint(
            "P3",
            JointType::Revolute,
            BodyRef::Body(2),
            3,
            v3(0.35, 0.0, 0.0),
            v3(0.0, 0.0, 0.0),
            [0.0, 1.0, 0.0],
            false,
        ),
    ];
    l.closures = vec![Closure {
        name: "ball".into(),
        a: point(3, Some("tip"), v3(0.4, 0.0, 0.0)),
        b: point(0, Some("tip"), v3(0.2, 0.0, 0.0)),
        assembly_mode: AssemblyMode::Positive,
        joint: CutJoint::Pin,
    }];
    l.task_points = vec![TaskPoint {
        name: "elbow".into(),
        at: point(2, None, v3(0.35, 0.0, 0.0)),
        working_modes: Vec::new(),
    }];
    l
}
