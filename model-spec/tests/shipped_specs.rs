//! The shipped specs: each loads, validates, round-trips through `to_toml`, and has the
//! coordinates, counts and values the mechanism calls for.

use model_spec::{
    AssemblyMode, BodyRef, Expr, Inertia, JointType, Kind, Linkage, ParamKind, load, parse_str,
    shipped_specs, shipped_specs_dir, to_toml,
};
use std::collections::BTreeMap;

fn spec(name: &str) -> Linkage {
    let path = shipped_specs_dir().join(format!("{name}.toml"));
    match load(&path) {
        Ok(l) => l,
        Err(e) => panic!("{}", e.render()),
    }
}

fn coordinates(l: &Linkage) -> Vec<String> {
    l.coordinates().into_iter().map(|c| c.name).collect()
}

#[test]
fn the_shipped_set_is_the_expected_one() {
    let names: Vec<String> = shipped_specs()
        .iter()
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "double_pendulum",
            "four_bar",
            "knee_5bar",
            "knee_5bar_leg",
            "serial_chain_7",
            "slider_crank",
            "spatial_arm",
            "ur5"
        ]
    );
}

#[test]
fn every_shipped_spec_loads_and_round_trips() {
    for path in shipped_specs() {
        let linkage = load(&path).unwrap_or_else(|e| panic!("{}", e.render()));
        assert_eq!(linkage.source, path.to_string_lossy());
        let written = to_toml(&linkage);
        let file = path.to_string_lossy();
        let again = parse_str(&written, &file)
            .unwrap_or_else(|d| panic!("written-back spec of {file} invalid:\n{d}\n{written}"));
        assert_eq!(again, linkage, "{file} does not round-trip:\n{written}");
        // Writing is deterministic and a fixed point.
        assert_eq!(to_toml(&again), written);
        // Invariants the Linkage documents.
        assert_eq!(
            linkage.joints.len() - linkage.closure_equations(),
            linkage.actuated_count(),
            "{file}: mobility"
        );
        for (i, j) in linkage.joints.iter().enumerate() {
            if let BodyRef::Body(p) = j.parent {
                let pj = linkage.parent_joint(p).unwrap();
                assert!(pj < i, "{file}: joint {} before its parent's joint", j.name);
            }
            let n = j.axis.iter().map(|a| a * a).sum::<f64>().sqrt();
            assert!(
                (n - 1.0).abs() < 1e-12,
                "{file}: axis of {} not unit",
                j.name
            );
        }
        let mut seen = Vec::new();
        for p in &linkage.parameters {
            if let ParamKind::Derived { expr } = &p.kind {
                for r in expr.references() {
                    assert!(seen.contains(&r), "{file}: {} before {r}", p.name);
                }
            }
            seen.push(p.name.clone());
        }
        let values = linkage
            .parameter_values(&BTreeMap::new())
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        for b in &linkage.bodies {
            assert!(b.mass.eval(&values) > 0.0, "{file}: mass of {}", b.name);
        }
    }
}

#[test]
fn knee_5bar_matches_the_paper() {
    let l = spec("knee_5bar");
    assert_eq!(l.name, "knee_5bar");
    assert_eq!(l.kind, Kind::Planar);
    assert_eq!(coordinates(&l), ["Q1", "Q2", "Q3", "Q4"]);
    assert_eq!(l.actuated_count(), 2);
    assert_eq!(l.closures.len(), 1);
    assert_eq!(l.bodies.len(), 4);
    assert_eq!(l.gravity[1], Expr::Neg(Box::new(Expr::Param("g".into()))));
    let v = l.parameter_values(&BTreeMap::new()).unwrap();
    let table3 = [
        ("m1", 0.06877),
        ("m2", 0.05575),
        ("m3", 0.06877),
        ("m4", 0.04765),
        ("L1", 0.6119),
        ("L2", 0.4679),
        ("L3", 0.6119),
        ("L4", 0.3419),
        ("lc1", 0.306),
        ("lc2", 0.2339),
        ("lc3", 0.306),
        ("lc4", 0.1709),
        ("J1", 0.30522e-2),
        ("J2", 0.15516e-2),
        ("J3", 0.30522e-2),
        ("J4", 0.074428e-2),
        ("g", 9.81),
    ];
    for (name, want) in table3 {
        assert!(
            (v[name] - want).abs() < 1e-12,
            "knee_5bar.toml's `{name}` is {} but the paper's Table 3 says {want}: this test pins the shipped spec to the paper; if the device really has another value, change it in this table too (the generated code, reports and snapshots then follow with `cargo run -p model-gen --release -- refresh`)",
            v[name]
        );
        assert!(l.parameter(name).unwrap().positive, "{name} positive");
    }
    // Q3 rides on link1's tip, Q4 on link2's tip; Q2 sits at (L5, 0).
    let q2 = &l.joints[1];
    assert_eq!(q2.origin[0], Expr::Param("L5".into()));
    let q3 = &l.joints[2];
    assert_eq!(q3.parent, BodyRef::Body(l.body_index("link1").unwrap()));
    assert_eq!(q3.origin[0], Expr::Param("L1".into()));
    assert!(!q3.actuated);
    let foot = &l.closures[0];
    assert_eq!(l.bodies[foot.a.body].name, "link3");
    assert_eq!(l.bodies[foot.b.body].name, "link4");
    assert_eq!(l.task_points[0].name, "foot");
    // The geometry analysis (tests/tests/device_geometry.rs): L5, the assembly mode
    // det dPhi/d(Q3, Q4) < 0 and the recommended joint limits (degrees).
    assert_eq!(
        v["L5"], 0.40,
        "knee_5bar.toml's L5 is the geometry analysis's choice (const L5 in tests/tests/device_geometry.rs): change \
         both together, then refresh with `cargo run -p model-gen --release -- refresh`"
    );
    assert_eq!(foot.assembly_mode, AssemblyMode::Negative);
    let limits_deg: Vec<(f64, f64)> = l
        .joints
        .iter()
        .map(|j| {
            let (lo, hi) = j.limits.unwrap();
            (lo.to_degrees(), hi.to_degrees())
        })
        .collect();
    let want = [
        (-15.0, 75.0),
        (-125.0, 35.0),
        (-135.0, -30.0),
        (10.0, 165.0),
    ];
    for (got, want) in limits_deg.iter().zip(want) {
        assert!(
            (got.0 - want.0).abs() < 1e-9 && (got.1 - want.1).abs() < 1e-9,
            "knee_5bar.toml's joint limits {got:?} deg vs {want:?} deg, the recommended limits \
             of the geometry analysis (Q1_LIMITS.. in tests/tests/device_geometry.rs): change both together, then \
             refresh with `cargo run -p model-gen --release -- refresh`"
        );
    }
    let sensors: Vec<(&str, &str, Option<&str>)> = l
        .sensors
        .iter()
        .map(|s| {
            (
                s.name.as_str(),
                l.bodies[s.body].name.as_str(),
                s.relative_to.map(|r| l.bodies[r].name.as_str()),
            )
        })
        .collect();
    assert_eq!(
        sensors,
        [
            ("imu_L3", "link3", Some("link1")),
            ("imu_L4", "link4", Some("link2"))
        ]
    );
    for b in &l.bodies {
        assert!(matches!(b.inertia, Inertia::Planar(_)));
        assert_eq!(b.points.len(), 1);
    }
}

#[test]
fn knee_5bar_leg_adds_the_leg_loop() {
    let l = spec("knee_5bar_leg");
    assert_eq!(coordinates(&l), ["Q1", "Q2", "Q3", "Q4", "rho1", "rho2"]);
    assert_eq!(l.closures.len(), 2);
    assert_eq!(l.closure_equations(), 4);
    let runtime: Vec<&str> = l
        .runtime_parameters()
        .iter()
        .map(|p| p.name.as_str())
        .collect();
    assert_eq!(
        runtime,
        [
            "x",
            "hip_y",
            "thigh_length",
            "shank_length",
            "thigh_mass",
            "shank_mass",
            "thigh_com",
            "shank_com",
            "thigh_inertia",
            "shank_inertia"
        ]
    );
    let names: Vec<&str> = l.parameters.iter().map(|p| p.name.as_str()).collect();
    let l6 = names.iter().position(|n| *n == "L6").unwrap();
    let hip_x = names.iter().position(|n| *n == "hip_x").unwrap();
    assert!(l6 < hip_x);
    let v = l.parameter_values(&BTreeMap::new()).unwrap();
    // The default patient at their best set-up offset, the table 0.45 m below the actuators
    // (tests/tests/device_geometry.rs).
    assert!(
        (v["hip_x"] - (0.5825 + 0.4165 + 0.4845)).abs() < 1e-12,
        "knee_5bar_leg.toml's hip_x = {} is not x + thigh + shank of the default patient \
         (0.5825 + 0.4165 + 0.4845: its best x in tests/tests/device_geometry.rs, Drillis & Contini at 1.70 m)",
        v["hip_x"]
    );
    assert_eq!(
        v["hip_y"], -0.45,
        "knee_5bar_leg.toml's hip_y is the geometry analysis's table height (const HIP_Y in \
         tests/tests/device_geometry.rs): change both together, then refresh with `cargo run -p model-gen --release -- refresh`"
    );
    // Every runtime range covers 1.40–1.90 m patients (Drillis & Contini: thigh 0.245 H,
    // shank to the heel 0.285 H).
    for (name, lo, hi) in [
        ("thigh_length", 0.245 * 1.40, 0.245 * 1.90),
        ("shank_length", 0.285 * 1.40, 0.285 * 1.90),
    ] {
        let ParamKind::Runtime { min, max, .. } = l.parameter(name).unwrap().kind else {
            panic!("{name} not runtime");
        };
        assert!(min <= lo && hi <= max, "{name} range [{min}, {max}]");
    }
    // de Leva 1996's shortest thigh in the design range (female, 1.40 m): 0.2974 m.
    let ParamKind::Runtime { min, .. } = l.parameter("thigh_length").unwrap().kind else {
        panic!("thigh_length not runtime");
    };
    assert!(min <= 368.5 / 1735.0 * 1.40, "thigh_length min {min}");
    let rho1 = l.joints.iter().find(|j| j.coordinate == "rho1").unwrap();
    assert_eq!(rho1.parent, BodyRef::Ground);
    // Hip flexion from about -15 deg to 125 deg (rho1 = pi - flexion), knee flexion from about
    // -11 deg to 143 deg.
    assert_eq!(rho1.limits, Some((1.0, 3.4)));
    let rho2 = l.joints.iter().find(|j| j.coordinate == "rho2").unwrap();
    assert_eq!(rho2.limits, Some((-0.2, 2.5)));
    assert_eq!(rho1.origin[0], Expr::Param("hip_x".into()));
    assert_eq!(rho1.origin[1], Expr::Param("hip_y".into()));
    let heel = l.closures.iter().find(|c| c.name == "heel").unwrap();
    assert_eq!(l.bodies[heel.a.body].name, "shank");
    assert_eq!(heel.a.point.as_deref(), Some("heel"));
    assert_eq!(l.bodies[heel.b.body].name, "link3");
    // Knee flexed: det dPhi_leg/d(rho1, rho2) = T S sin(rho2) > 0.
    assert_eq!(heel.assembly_mode, AssemblyMode::Positive);
    let tps: Vec<&str> = l.task_points.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(tps, ["foot", "knee"]);
    // The device part is the same as knee_5bar.
    let device = spec("knee_5bar");
    assert_eq!(&l.bodies[..4], &device.bodies[..]);
    assert_eq!(&l.joints[..4], &device.joints[..]);
}

#[test]
fn generality_specs_have_the_expected_structure() {
    let dp = spec("double_pendulum");
    assert_eq!(coordinates(&dp), ["q1", "q2"]);
    assert_eq!((dp.actuated_count(), dp.closures.len()), (2, 0));

    let fb = spec("four_bar");
    assert_eq!(coordinates(&fb), ["theta", "phi", "psi"]);
    assert_eq!((fb.actuated_count(), fb.closures.len()), (1, 1));
    let v = fb.parameter_values(&BTreeMap::new()).unwrap();
    let mut lens = [v["a"], v["b"], v["c"], v["d"]];
    lens.sort_by(f64::total_cmp);
    assert!(lens[0] + lens[3] <= lens[1] + lens[2], "Grashof");
    assert_eq!(lens[0], v["a"], "the crank is the shortest link");

    let sc = spec("slider_crank");
    assert_eq!(coordinates(&sc), ["theta", "phi", "s"]);
    let s = sc.joints.iter().find(|j| j.coordinate == "s").unwrap();
    assert_eq!(s.joint_type, JointType::Prismatic);
    assert_eq!(s.axis, [1.0, 0.0, 0.0]);
    assert_eq!(s.parent, BodyRef::Ground);

    let chain = spec("serial_chain_7");
    assert_eq!(
        coordinates(&chain),
        ["q1", "q2", "q3", "q4", "q5", "q6", "q7"]
    );
    assert_eq!(chain.actuated_count(), 7);
    let v = chain.parameter_values(&BTreeMap::new()).unwrap();
    let lengths: Vec<f64> = (1..=7).map(|i| v[&format!("L{i}")]).collect();
    assert!(
        lengths.windows(2).all(|w| w[0] != w[1]),
        "different lengths"
    );

    let arm = spec("spatial_arm");
    assert_eq!(arm.kind, Kind::Spatial);
    assert_eq!(coordinates(&arm), ["q1", "q2", "q3"]);
    let axes: Vec<[f64; 3]> = arm.joints.iter().map(|j| j.axis).collect();
    assert_eq!(axes[2], [1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0]);
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    for (i, j) in [(0, 2), (1, 2)] {
        let d = dot(axes[i], axes[j]).abs();
        assert!(
            d > 1e-3 && d < 1.0 - 1e-3,
            "axes {i}, {j}: neither parallel nor orthogonal"
        );
    }
    for b in &arm.bodies {
        let Inertia::Full(c) = &b.inertia else {
            panic!("planar inertia in a spatial spec")
        };
        assert!(
            c[3..].iter().any(|e| !e.is_zero()),
            "{}: products of inertia",
            b.name
        );
    }
    for l in [&dp, &fb, &sc, &chain, &arm] {
        assert!(
            l.task_points.iter().any(|t| t.name == "tip"),
            "{}: task point `tip`",
            l.name
        );
    }
}

#[test]
fn ur5_has_the_published_parameters() {
    // Universal_Robots_ROS2_Description 2.4.5, config/ur5/: default_kinematics.yaml (UR's DH
    // table), physical_parameters.yaml, joint_limits.yaml (see the spec's header).
    let l = spec("ur5");
    assert_eq!(l.kind, Kind::Spatial);
    assert_eq!(coordinates(&l), ["q1", "q2", "q3", "q4", "q5", "q6"]);
    assert_eq!((l.actuated_count(), l.closures.len()), (6, 0));
    let v = l.parameter_values(&BTreeMap::new()).unwrap();
    for (name, want) in [
        ("d1", 0.089159),
        ("a2", -0.425),
        ("a3", -0.39225),
        ("d4", 0.10915),
        ("d5", 0.09465),
        ("d6", 0.0823),
        ("g", 9.81),
    ] {
        assert_eq!(v[name], want, "{name}");
    }
    assert_eq!(l.gravity[2], Expr::Neg(Box::new(Expr::Param("g".into()))));
    let joints: Vec<&str> = l.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(
        joints,
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint"
        ]
    );
    // A serial chain, every joint about its child frame's z, each body's parent the previous.
    for (i, j) in l.joints.iter().enumerate() {
        assert_eq!(j.joint_type, JointType::Revolute);
        assert_eq!(j.axis, [0.0, 0.0, 1.0], "{}", j.name);
        assert_eq!(j.child, i);
        let parent = if i == 0 {
            BodyRef::Ground
        } else {
            BodyRef::Body(i - 1)
        };
        assert_eq!(j.parent, parent, "{}", j.name);
        // The manufacturer's range: ±360° on every joint (UR5 User Manual).
        let (lo, hi) = j.limits.unwrap();
        let deg = (lo.to_degrees(), hi.to_degrees());
        assert!((deg.0 + 360.0).abs() < 1e-9 && (deg.1 - 360.0).abs() < 1e-9);
        assert!(j.actuated);
    }
    // Joint origins in the parent link frame, as ur_macro.xacro builds them from the DH table.
    let origin = |i: usize| -> Vec<f64> { l.joints[i].origin.iter().map(|e| e.eval(&v)).collect() };
    assert_eq!(origin(0), [0.0, 0.0, v["d1"]]);
    assert_eq!(origin(1), [0.0, 0.0, 0.0]);
    assert_eq!(origin(2), [v["a2"], 0.0, 0.0]);
    assert_eq!(origin(3), [v["a3"], 0.0, v["d4"]]);
    assert_eq!(origin(4), [0.0, -v["d5"], 0.0]);
    assert_eq!(origin(5), [0.0, v["d6"], 0.0]);
    let masses: Vec<f64> = l.bodies.iter().map(|b| b.mass.eval(&v)).collect();
    assert_eq!(masses, [3.7, 8.393, 2.33, 1.219, 1.219, 0.1879]);
    let coms: Vec<Vec<f64>> = l
        .bodies
        .iter()
        .map(|b| b.com.iter().map(|e| e.eval(&v)).collect())
        .collect();
    assert_eq!(
        coms,
        [
            vec![0.0, -0.00193, -0.02561],
            vec![-0.2125, 0.0, 0.11336],
            vec![-0.24225, 0.0, 0.0265],
            vec![0.0, -0.01634, -0.0018],
            vec![0.0, 0.01634, -0.0018],
            vec![0.0, 0.0, -0.001159],
        ]
    );
    // Cylinder inertias (no products), the upper arm and forearm long along x.
    for b in &l.bodies {
        let Inertia::Full(c) = &b.inertia else {
            panic!("planar inertia in a spatial spec")
        };
        let c: Vec<f64> = c.iter().map(|e| e.eval(&v)).collect();
        assert!(c[3..].iter().all(|e| *e == 0.0), "{}: products", b.name);
        if b.name == "upper_arm_link" || b.name == "forearm_link" {
            assert!(c[0] < c[1] && c[1] == c[2], "{}: {c:?}", b.name);
        } else {
            assert!(c[0] == c[1], "{}: {c:?}", b.name);
        }
    }
    let tool0 = &l.task_points[0];
    assert_eq!(l.task_points.len(), 1);
    assert_eq!(tool0.name, "tool0");
    assert_eq!(l.bodies[tool0.at.body].name, "wrist_3_link");
    assert!(tool0.at.position.iter().all(|e| e.eval(&v) == 0.0));
    assert!(tool0.working_modes.is_empty());
}

#[test]
fn four_bar_assembly_mode_fits_the_rocker_limits() {
    // Every closed configuration with the rocker inside its limits has the spec's sign of
    // det dPhi/d(phi, psi) = -b c sin(psi - (theta + phi)), Phi = p(coupler end) - p(rocker tip).
    let l = spec("four_bar");
    let v = l.parameter_values(&BTreeMap::new()).unwrap();
    let (a, b, c, d) = (v["a"], v["b"], v["c"], v["d"]);
    let psi_joint = l.joints.iter().find(|j| j.coordinate == "psi").unwrap();
    let (lo, hi) = psi_joint.limits.unwrap();
    let sign = l.closures[0].assembly_mode.sign();
    let mut inside = 0;
    for i in 0..720 {
        let theta = std::f64::consts::TAU * f64::from(i) / 720.0;
        // The coupler end: a circle of radius b about the crank tip meets one of radius c
        // about D = (d, 0).
        let crank_tip = (a * theta.cos(), a * theta.sin());
        let (dx, dy) = (d - crank_tip.0, -crank_tip.1);
        let r = dx.hypot(dy);
        let along = (b * b - c * c + r * r) / (2.0 * r);
        let across = (b * b - along * along).sqrt();
        assert!(across.is_finite(), "Grashof crank: closes at every angle");
        for side in [1.0, -1.0] {
            let p = (
                crank_tip.0 + (along * dx - side * across * dy) / r,
                crank_tip.1 + (along * dy + side * across * dx) / r,
            );
            let coupler = (p.1 - crank_tip.1).atan2(p.0 - crank_tip.0);
            let psi = p.1.atan2(p.0 - d);
            if (lo..=hi).contains(&psi) {
                inside += 1;
                let det = -b * c * (psi - coupler).sin();
                assert!(det * sign > 0.0, "theta = {theta}: det {det}");
            }
        }
    }
    // One of the two branches at every crank angle.
    assert_eq!(inside, 720);
}

#[test]
fn knee_task_points_give_the_working_mode_of_each_chain() {
    use AssemblyMode::{Negative, Positive};
    // Chain order: the task point's own body, then the bodies pinned to it through closures.
    let chains = |l: &Linkage, task: usize| -> Vec<String> {
        l.pinned_points(&l.task_points[task].at)
            .iter()
            .map(|p| l.bodies[p.body].name.clone())
            .collect()
    };
    let device = spec("knee_5bar");
    assert_eq!(chains(&device, 0), ["link3", "link4"]);
    // sin Q3 < 0, sin Q4 > 0 (tests/tests/device_geometry.rs).
    assert_eq!(device.task_points[0].working_modes, [Negative, Positive]);

    let leg = spec("knee_5bar_leg");
    assert_eq!(chains(&leg, 0), ["link3", "link4", "shank"]);
    // ... and sin rho2 > 0: the knee flexed.
    assert_eq!(
        leg.task_points[0].working_modes,
        [Negative, Positive, Positive]
    );
    // The knee hangs from the hip by one joint: no working mode.
    assert_eq!(leg.task_points[1].name, "knee");
    assert_eq!(chains(&leg, 1), ["thigh"]);
    assert!(leg.task_points[1].working_modes.is_empty());

    // No limits, no preferred elbow.
    let dp = spec("double_pendulum");
    assert!(dp.task_points[0].working_modes.is_empty());
}

#[test]
fn working_modes_are_optional_and_round_trip() {
    let base = std::fs::read_to_string(shipped_specs_dir().join("knee_5bar.toml")).unwrap();
    let without = base.replace("working_modes = [\"negative\", \"positive\"]\n", "");
    assert_ne!(without, base);
    let l = parse_str(&without, "knee_5bar.toml").unwrap();
    assert!(l.task_points[0].working_modes.is_empty());
    assert!(!to_toml(&l).contains("working_modes"));
    // Written back in the order given.
    let swapped = base.replace(
        "working_modes = [\"negative\", \"positive\"]",
        "working_modes = [\"positive\", \"negative\"]",
    );
    let l = parse_str(&swapped, "knee_5bar.toml").unwrap();
    let written = to_toml(&l);
    assert!(written.contains("working_modes = [\"positive\", \"negative\"]\n"));
    assert_eq!(
        parse_str(&written, "again").unwrap().task_points,
        l.task_points
    );
}
