//! Composition (`extends`): a spec that starts from another inherits its items, overrides
//! parameters key by key, replaces items only when it says so, and every problem is reported in
//! the file where its text is. The shipped leg model extends the device model, so the device's
//! dimensions live in one file.

use model_spec::{Diagnostics, Linkage, MAX_EXTENDS_DEPTH, ParamKind, load, shipped_specs_dir};
use std::path::{Path, PathBuf};

/// A scratch directory of its own per test (tests run in parallel).
fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("model-spec-compose-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn write(dir: &Path, file: &str, text: &str) -> PathBuf {
    let p = dir.join(file);
    std::fs::write(&p, text).unwrap();
    p
}

fn param(l: &Linkage, name: &str) -> f64 {
    match l
        .parameters
        .iter()
        .find(|p| p.name == name)
        .map(|p| &p.kind)
    {
        Some(ParamKind::Fixed { value }) => *value,
        Some(ParamKind::Runtime { default, .. }) => *default,
        other => panic!("parameter {name}: {other:?}"),
    }
}

fn errors(path: &Path) -> Diagnostics {
    match load(path) {
        Ok(_) => panic!("{} was accepted", path.display()),
        Err(e) => e.diagnostics().cloned().unwrap_or_else(|| panic!("{e}")),
    }
}

const BASE: &str = r#"
[model]
name = "pendulum"
kind = "planar"
gravity = [0.0, "-g"]

[parameters.L]
value = 0.5
unit = "m"
positive = true
doc = "Link length"

[parameters.m]
value = 1.0
unit = "kg"
positive = true

[parameters.g]
value = 9.81

[[bodies]]
name = "link"
mass = "m"
com = ["L", 0.0]
inertia = 0.01
points = { tip = ["L", 0.0] }

[[joints]]
coordinate = "q"
type = "revolute"
parent = "ground"
child = "link"
actuated = true

[[task_points]]
name = "tip"
body = "link"
point = "tip"
"#;

#[test]
fn the_leg_model_takes_the_device_dimensions_from_the_device_spec() {
    let dir = scratch("leg");
    let device = std::fs::read_to_string(shipped_specs_dir().join("knee_5bar.toml")).unwrap();
    let leg = std::fs::read_to_string(shipped_specs_dir().join("knee_5bar_leg.toml")).unwrap();
    assert!(leg.contains("extends = \"knee_5bar.toml\""));
    assert!(
        !leg.contains("[parameters.L1]"),
        "L1 is written twice again"
    );
    let edited = device.replacen("value = 0.6119", "value = 0.65", 1);
    assert_ne!(
        edited, device,
        "knee_5bar.toml no longer gives L1 = 0.6119 first"
    );
    write(&dir, "knee_5bar.toml", &edited);
    let leg_path = write(&dir, "knee_5bar_leg.toml", &leg);
    let device = load(&dir.join("knee_5bar.toml")).unwrap();
    let leg = load(&leg_path).unwrap();
    assert_eq!(param(&device, "L1"), 0.65);
    assert_eq!(param(&leg, "L1"), 0.65);
    // The leg model is the device plus the leg: every device body, joint and closure, in order.
    for (d, l) in device.bodies.iter().zip(&leg.bodies) {
        assert_eq!(d, l);
    }
    assert_eq!(leg.bodies.len(), device.bodies.len() + 2);
    assert_eq!(leg.closures[0], device.closures[0]);
    assert_eq!(leg.sensors, device.sensors);
    assert_eq!(leg.name, "knee_5bar_leg");
    // The replaced task point has the leg's three working modes.
    assert_eq!(leg.task_points[0].working_modes.len(), 3);
    assert_eq!(device.task_points[0].working_modes.len(), 2);
    // Both files are the leg model's sources, the leg first.
    let names: Vec<&str> = leg
        .sources()
        .files()
        .iter()
        .map(|f| f.name.as_str())
        .collect();
    assert_eq!(names.len(), 2);
    assert!(names[1].ends_with("knee_5bar.toml"), "{names:?}");
}

#[test]
fn an_override_keeps_the_inherited_keys_and_rules() {
    let dir = scratch("override");
    write(&dir, "base.toml", BASE);
    let child = write(
        &dir,
        "long.toml",
        "extends = \"base.toml\"\n\n[model]\nname = \"long\"\n\n[parameters.L]\nvalue = 0.8\n",
    );
    let l = load(&child).unwrap();
    assert_eq!(l.name, "long");
    let p = l.parameters.iter().find(|p| p.name == "L").unwrap();
    assert_eq!(p.kind, ParamKind::Fixed { value: 0.8 });
    assert_eq!(p.unit, "m");
    assert_eq!(p.doc, "Link length");
    // The inherited `positive` holds the override to its rule, reported in the extending file.
    let bad = write(
        &dir,
        "bad.toml",
        "extends = \"base.toml\"\n\n[parameters.L]\nvalue = -0.8\n",
    );
    let d = errors(&bad);
    assert_eq!(d.len(), 1, "{d}");
    assert!(d.items[0].file.ends_with("bad.toml"), "{d}");
    assert_eq!(d.items[0].line, 4, "{d}");
    assert!(d.items[0].message.contains("positive"), "{d}");
    // A parameter given only in the extending spec is added.
    let more = write(
        &dir,
        "more.toml",
        "extends = \"base.toml\"\n\n[parameters.k]\nvalue = 2.0\nkind = \"runtime\"\nrange = [0.0, 5.0]\n",
    );
    assert_eq!(param(&load(&more).unwrap(), "k"), 2.0);
}

#[test]
fn problems_are_reported_in_the_file_where_they_are() {
    let dir = scratch("located");
    write(
        &dir,
        "base.toml",
        &BASE.replace("mass = \"m\"", "mass = \"m * nope\""),
    );
    let child = write(&dir, "child.toml", "extends = \"base.toml\"\n");
    let d = errors(&child);
    assert_eq!(d.len(), 1, "{d}");
    let item = &d.items[0];
    assert!(item.file.ends_with("base.toml"), "{d}");
    let line = BASE.lines().position(|l| l.starts_with("mass =")).unwrap() + 1;
    assert_eq!(item.line, line, "{d}");
    let rendered = d.render();
    assert!(rendered.contains("base.toml"), "{rendered}");
    assert!(rendered.contains("m * nope"), "{rendered}");
}

#[test]
fn a_reused_name_needs_replaces_and_replaces_needs_a_name() {
    let dir = scratch("replaces");
    write(&dir, "base.toml", BASE);
    let dup = write(
        &dir,
        "dup.toml",
        "extends = \"base.toml\"\n\n[[task_points]]\nname = \"tip\"\nbody = \"link\"\nposition = [0.1, 0.0]\n",
    );
    let d = errors(&dup);
    assert_eq!(d.len(), 1, "{d}");
    let item = &d.items[0];
    assert!(item.file.ends_with("dup.toml"), "{d}");
    assert!(item.message.contains("already defined"), "{d}");
    assert!(
        item.notes.iter().any(|n| n.contains("replaces = true")),
        "{d}"
    );
    assert!(item.related[0].file.ends_with("base.toml"), "{d}");
    // Both files appear in the rendering, each with its own line.
    let rendered = d.render();
    assert!(rendered.contains("dup.toml:4"), "{rendered}");
    assert!(rendered.contains("base.toml:"), "{rendered}");

    let replaced = write(
        &dir,
        "replaced.toml",
        "extends = \"base.toml\"\n\n[[task_points]]\nname = \"tip\"\nreplaces = true\nbody = \"link\"\nposition = [0.1, 0.0]\n",
    );
    let l = load(&replaced).unwrap();
    assert_eq!(l.task_points.len(), 1);
    assert!(l.task_points[0].at.point.is_none());

    let nothing = write(
        &dir,
        "nothing.toml",
        "extends = \"base.toml\"\n\n[[task_points]]\nname = \"elbow\"\nreplaces = true\nbody = \"link\"\nposition = [0.1, 0.0]\n",
    );
    let d = errors(&nothing);
    assert!(d.items[0].message.contains("replaces nothing"), "{d}");

    let stray = write(
        &dir,
        "stray.toml",
        &BASE.replace("name = \"tip\"\n", "name = \"tip\"\nreplaces = true\n"),
    );
    let d = errors(&stray);
    assert!(d.items[0].message.contains("extends no other"), "{d}");
}

#[test]
fn cycles_missing_files_long_chains_and_a_new_kind_are_refused() {
    let dir = scratch("refused");
    write(&dir, "a.toml", "extends = \"b.toml\"\n");
    let b = write(&dir, "b.toml", "extends = \"a.toml\"\n");
    let d = errors(&b);
    assert!(d.items[0].message.contains("extends itself"), "{d}");
    let own = write(&dir, "own.toml", "extends = \"own.toml\"\n");
    assert!(errors(&own).items[0].message.contains("extends itself"));

    let missing = write(&dir, "missing.toml", "extends = \"nowhere.toml\"\n");
    let d = errors(&missing);
    assert!(d.items[0].message.contains("cannot read"), "{d}");
    assert!(d.items[0].file.ends_with("missing.toml"), "{d}");

    // Not a regular file: refused before reading.
    let device = write(&dir, "device.toml", "extends = \"/dev/zero\"\n");
    assert!(
        errors(&device).items[0]
            .message
            .contains("not a regular file")
    );

    write(&dir, "s0.toml", BASE);
    for i in 1..=MAX_EXTENDS_DEPTH {
        write(
            &dir,
            &format!("s{i}.toml"),
            &format!("extends = \"s{}.toml\"\n", i - 1),
        );
    }
    // A chain of MAX_EXTENDS_DEPTH files reads; one more is refused.
    assert!(load(&dir.join(format!("s{}.toml", MAX_EXTENDS_DEPTH - 1))).is_ok());
    let d = errors(&dir.join(format!("s{MAX_EXTENDS_DEPTH}.toml")));
    assert!(d.items[0].message.contains("at most"), "{d}");

    write(&dir, "base.toml", BASE);
    let spatial = write(
        &dir,
        "spatial.toml",
        "extends = \"base.toml\"\n\n[model]\nkind = \"spatial\"\n",
    );
    let d = errors(&spatial);
    assert!(
        d.iter().any(|x| x.message.contains("cannot change `kind`")),
        "{d}"
    );
}

/// A binary that embeds its specs composes them in memory: the same linkage as from disk,
/// nothing read from disk, and a base it was not given is refused at the `extends` line.
#[test]
fn embedded_specs_compose_without_the_disk() {
    let dir = shipped_specs_dir();
    let leg = std::fs::read_to_string(dir.join("knee_5bar_leg.toml")).unwrap();
    let device = std::fs::read_to_string(dir.join("knee_5bar.toml")).unwrap();
    let from_disk = load(&dir.join("knee_5bar_leg.toml")).unwrap();
    let embedded = model_spec::parse_embedded(
        &leg,
        "knee_5bar_leg.toml",
        &[("knee_5bar.toml", device.as_str())],
    )
    .unwrap_or_else(|d| panic!("{d}"));
    assert_eq!(embedded.bodies, from_disk.bodies);
    assert_eq!(embedded.joints, from_disk.joints);
    assert_eq!(embedded.closures, from_disk.closures);
    assert_eq!(embedded.parameters, from_disk.parameters);
    let d = model_spec::parse_embedded(&leg, "knee_5bar_leg.toml", &[]).unwrap_err();
    let text = d.to_string();
    assert!(
        text.contains("knee_5bar_leg.toml:") && text.contains("not among the embedded specs"),
        "{text}"
    );
    // A chain that comes back to the main file is a cycle, in memory too.
    let a = "extends = \"b.toml\"\n";
    let b = "extends = \"a.toml\"\n";
    let d = model_spec::parse_embedded(a, "a.toml", &[("b.toml", b), ("a.toml", a)]).unwrap_err();
    assert!(d.to_string().contains("extends itself"), "{d}");
}
