//! URDF import (`model-gen import`): a UR5 written for this test from its published values
//! (Universal_Robots_ROS2_Description 2.4.5: `ur_macro.xacro` with the UR5's
//! `default_kinematics.yaml` and `physical_parameters.yaml`, the upper arm's and forearm's
//! inertias in their pitched inertial frames, the flange and tool0 frames as fixed links)
//! imports, checks, and has the dynamics of the shipped, hand-written `ur5.toml`, by the
//! independent numeric Lagrangian; fixed joints lump by the parallel-axis theorem (against a
//! hand computation); and what a spec cannot say is refused with its line and column.

use crosscheck::{NumericModel, StateSampler};
use model_gen::import::urdf::import;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;

/// The UR5 from its published values (see the header); `tests/anchors/pinocchio_urdf` also
/// compares its import with Pinocchio's `buildModelFromUrdf` of this very file.
const UR5: &str = include_str!("fixtures/ur5.urdf");

fn import_checked(text: &str) -> model_spec::Linkage {
    let l = import(text, "robot.urdf", "robot").unwrap_or_else(|e| panic!("{e}"));
    // What `model-gen import` writes must read back as a valid spec, equal to what it wrote.
    let spec = model_spec::to_toml(&l);
    let mut back =
        model_spec::parse_str(&spec, "robot.toml").unwrap_or_else(|d| panic!("{d}\n{spec}"));
    back.source = l.source.clone();
    assert_eq!(back, l, "{spec}");
    back
}

#[test]
fn an_imported_ur5_has_the_dynamics_of_the_hand_written_one() {
    let imported = import_checked(UR5);
    assert_eq!(imported.joints.len(), 6);
    assert_eq!(imported.bodies.len(), 6, "the fixed links are lumped");
    let coordinates: Vec<&str> = imported
        .joints
        .iter()
        .map(|j| j.coordinate.as_str())
        .collect();
    assert_eq!(
        coordinates,
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint"
        ]
    );
    // tool0 is a task point on the last body, at its origin.
    assert_eq!(imported.task_points.len(), 1);
    assert_eq!(imported.task_points[0].at.point.as_deref(), Some("tool0"));
    let shipped = model_spec::load(&model_spec::shipped_specs_dir().join("ur5.toml")).unwrap();
    let a = NumericModel::new(&imported, &BTreeMap::new()).unwrap();
    let b = NumericModel::new(&shipped, &BTreeMap::new()).unwrap();
    let mut sampler = StateSampler::new(&b, 5).unwrap();
    let mut worst: f64 = 0.0;
    for _ in 0..30 {
        let s = sampler.state().unwrap();
        let qdd = sampler.vector(6, 2.0);
        let (q, qd) = (s.q.as_slice(), s.qd_a.as_slice());
        let ma = a.mass_matrix(q).unwrap();
        let mb = b.mass_matrix(q).unwrap();
        worst = worst.max((&ma - &mb).amax() / mb.amax());
        let ta = a.inverse_dynamics(q, qd, qdd.as_slice()).unwrap();
        let tb = b.inverse_dynamics(q, qd, qdd.as_slice()).unwrap();
        worst = worst.max((&ta - &tb).amax() / tb.amax().max(1.0));
    }
    assert!(worst < 1e-12, "imported vs shipped UR5: {worst:e}");
}

#[test]
fn fixed_joints_lump_by_the_parallel_axis_theorem() {
    // A link `a` about z with a fixed child `b` one metre out, turned by 90° about z:
    // b's centre (0.1, 0, 0) in its frame is (1, 0.1, 0) in a's, its diag(0.02, 0.04, 0.06)
    // becomes diag(0.04, 0.02, 0.06).
    let text = r#"<robot name="lump">
      <link name="world"/>
      <link name="a"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
        <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <link name="b"><inertial><origin xyz="0.1 0 0"/><mass value="2"/>
        <inertia ixx="0.02" iyy="0.04" izz="0.06" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="q" type="continuous"><parent link="world"/><child link="a"/><axis xyz="0 0 1"/></joint>
      <joint name="weld" type="fixed"><parent link="a"/><child link="b"/>
        <origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/></joint>
    </robot>"#;
    let l = import_checked(text);
    assert_eq!(l.bodies.len(), 1);
    let values = l.parameter_values(&BTreeMap::new()).unwrap();
    let v = |e: &model_spec::Expr| e.eval(&values);
    let body = &l.bodies[0];
    assert_eq!(v(&body.mass), 3.0);
    let com: Vec<f64> = body.com.iter().map(v).collect();
    for (x, want) in com.iter().zip([2.5 / 3.0, 0.2 / 3.0, 0.0]) {
        assert!((x - want).abs() < 1e-15, "{com:?}");
    }
    // About the axis through the origin: Izz of each about its own centre plus m r².
    let m = NumericModel::new(&l, &BTreeMap::new()).unwrap();
    let izz = m.mass_matrix(&[0.3]).unwrap()[(0, 0)];
    let want = 0.01 + 1.0 * 0.25 + 0.06 + 2.0 * (1.0 + 0.01);
    assert!((izz - want).abs() < 1e-14, "{izz} vs {want}");
    // `b`'s frame is kept as a point of the body; `b` is the leaf, hence the task point.
    assert!(l.bodies[0].points.contains_key("b"));
    assert_eq!(l.task_points[0].at.point.as_deref(), Some("b"));
    // A continuous joint has no limits.
    assert_eq!(l.joints[0].limits, None);
}

#[test]
fn hostile_names_become_distinct_identifiers() {
    let text = r#"<robot name="x&#x202E;y">
      <link name="world"/>
      <link name="g"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <link name="1 link; }"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <joint name="ground" type="revolute"><parent link="world"/><child link="g"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1"/></joint>
      <joint name="1 link; }" type="prismatic"><parent link="g"/><child link="1 link; }"/><axis xyz="1 0 0"/></joint>
    </robot>"#;
    let l = import_checked(text);
    let names: Vec<&str> = l
        .bodies
        .iter()
        .map(|b| b.name.as_str())
        .chain(l.joints.iter().map(|j| j.coordinate.as_str()))
        .collect();
    assert_eq!(names, ["g_2", "_1_link___", "ground_2", "_1_link____2"]);
    assert!(!l.description.contains('\u{202E}'));
}

#[test]
fn what_a_spec_cannot_say_is_refused_where_it_is_written() {
    let cases: [(&str, &str, usize); 8] = [
        ("<robot><link name=\"a\"/>", "not well-formed", 1),
        ("<model/>", "root element is <robot>", 1),
        (
            "<robot>\n<link name=\"w\"/><link name=\"a\"/>\n<joint name=\"j\" type=\"floating\"><parent link=\"w\"/><child link=\"a\"/></joint></robot>",
            "type `floating`",
            3,
        ),
        (
            "<robot>\n<link name=\"w\"/><link name=\"a\"/><link name=\"b\"/>\n<joint name=\"j\" type=\"revolute\"><parent link=\"w\"/><child link=\"a\"/></joint>\n<joint name=\"k\" type=\"revolute\"><parent link=\"w\"/><child link=\"b\"/>\n<mimic joint=\"j\"/></joint></robot>",
            "mimics",
            5,
        ),
        (
            "<robot>\n<link name=\"w\"/>\n<joint name=\"j\" type=\"revolute\"><parent link=\"w\"/><child link=\"nowhere\"/></joint></robot>",
            "does not define",
            3,
        ),
        (
            "<robot>\n<link name=\"w\"/><link name=\"v\"/><link name=\"a\"/>\n<joint name=\"j\" type=\"revolute\"><parent link=\"w\"/><child link=\"a\"/></joint>\n<joint name=\"k\" type=\"revolute\"><parent link=\"v\"/><child link=\"a\"/></joint></robot>",
            "child of two joints",
            4,
        ),
        (
            "<robot>\n<link name=\"w\"/>\n<link name=\"v\"/></robot>",
            "one root link",
            3,
        ),
        (
            "<robot>\n<link name=\"w\"/><link name=\"a\"/>\n<joint name=\"j\" type=\"revolute\"><parent link=\"w\"/><child link=\"a\"/>\n<origin xyz=\"0 nan 0\"/></joint></robot>",
            "finite number",
            4,
        ),
    ];
    for (text, message, line) in cases {
        let e = import(text, "bad.urdf", "bad").expect_err(message);
        assert!(e.message.contains(message), "{e}");
        assert_eq!(e.line, line, "{e}");
        assert!(
            e.to_string().starts_with(&format!("bad.urdf:{line}:")),
            "{e}"
        );
    }
}

#[test]
fn the_cli_imports_checks_and_refuses_without_writing() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("import-cli");
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = dir.join("ur5.urdf");
    std::fs::write(&urdf, UR5).unwrap();
    let out = dir.join("ur5_imported.toml");
    let _ = std::fs::remove_file(&out);
    let bin = env!("CARGO_BIN_EXE_model-gen");
    let run = Command::new(bin)
        .arg("import")
        .arg(&urdf)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let check = Command::new(bin).arg("check").arg(&out).output().unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let spec = std::fs::read_to_string(&out).unwrap();
    assert!(spec.contains("name = \"ur5_imported\""), "{spec}");

    // A link whose inertia no body can have: the spec's rules refuse it, nothing is written.
    let bad = dir.join("bad.urdf");
    std::fs::write(&bad, UR5.replace("izz=\"0.0151074\"", "izz=\"0.5\"")).unwrap();
    let bad_out = dir.join("bad.toml");
    let _ = std::fs::remove_file(&bad_out);
    let run = Command::new(bin)
        .arg("import")
        .arg(&bad)
        .arg("-o")
        .arg(&bad_out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("triangle inequality"), "{stderr}");
    assert!(stderr.contains("nothing was written"), "{stderr}");
    assert!(!bad_out.exists());
}
