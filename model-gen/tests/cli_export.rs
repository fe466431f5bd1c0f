//! `model-gen export --format mjcf`: for every shipped spec a well-formed XML document (checked
//! by a small parser of our own) with one `<body>` per body nested as the joint tree, one
//! `<joint>` per joint with its axis, limits and `ref`, one `<inertial>` per body, one
//! `<connect>` per closure, gravity in `<option>`, radians. The geometry is checked by
//! composing the written `pos`/`quat` down the tree: each connect's anchor on body1 and the
//! closure's point on body2 coincide (MuJoCo takes body2's point from the written
//! configuration), and the joint refs are the assembled coordinates `eval` reports.

// Matrix and vector code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

mod cli_support;

use cli_support::{run, shipped, spec};
use model_spec::{BodyRef, Linkage};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use std::collections::BTreeMap;
use std::path::Path;

/// An XML element.
#[derive(Debug)]
struct Element {
    name: String,
    attrs: BTreeMap<String, String>,
    children: Vec<Element>,
}

impl Element {
    fn attr(&self, key: &str) -> &str {
        self.attrs
            .get(key)
            .unwrap_or_else(|| panic!("<{}> has `{key}`", self.name))
    }
    fn numbers(&self, key: &str) -> Vec<f64> {
        self.attr(key)
            .split_whitespace()
            .map(|x| x.parse().expect("a number"))
            .collect()
    }
    fn child(&self, name: &str) -> Option<&Element> {
        self.children.iter().find(|c| c.name == name)
    }
    fn all<'a>(&'a self, name: &str, out: &mut Vec<&'a Element>) {
        for c in &self.children {
            if c.name == name {
                out.push(c);
            }
            c.all(name, out);
        }
    }
    fn count(&self, name: &str) -> usize {
        let mut v = Vec::new();
        self.all(name, &mut v);
        v.len()
    }
}

fn unescape(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        let end = rest[i..].find(';').expect("entity ends with ;") + i;
        out.push(match &rest[i + 1..end] {
            "amp" => '&',
            "lt" => '<',
            "gt" => '>',
            "quot" => '"',
            "apos" => '\'',
            other => panic!("unknown entity &{other};"),
        });
        rest = &rest[end + 1..];
    }
    out.push_str(rest);
    out
}

/// Parses a document: the declaration, comments, nested elements with double-quoted
/// attributes, whitespace between. Panics on anything not well-formed.
fn parse(doc: &str) -> Element {
    let mut s = doc
        .strip_prefix("<?xml version=\"1.0\" encoding=\"UTF-8\"?>")
        .expect("XML declaration");
    let mut stack: Vec<Element> = vec![Element {
        name: String::new(),
        attrs: BTreeMap::new(),
        children: Vec::new(),
    }];
    loop {
        s = s.trim_start();
        if s.is_empty() {
            break;
        }
        if let Some(rest) = s.strip_prefix("<!--") {
            let end = rest.find("-->").expect("comment closed");
            assert!(!rest[..end].contains("--"), "`--` inside a comment");
            assert!(!rest[..end].ends_with('-'), "comment ends with `-`");
            s = &rest[end + 3..];
        } else if let Some(rest) = s.strip_prefix("</") {
            let end = rest.find('>').expect("end tag closed");
            let name = rest[..end].trim();
            let done = stack.pop().expect("an open element");
            assert_eq!(done.name, name, "end tag matches its start tag");
            stack.last_mut().expect("a parent").children.push(done);
            s = &rest[end + 1..];
        } else if let Some(rest) = s.strip_prefix('<') {
            let end = rest.find('>').expect("tag closed");
            let mut tag = &rest[..end];
            let empty = tag.ends_with('/');
            if empty {
                tag = &tag[..tag.len() - 1];
            }
            let name_end = tag.find(char::is_whitespace).unwrap_or(tag.len());
            let name = &tag[..name_end];
            assert!(
                !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'),
                "element name `{name}`"
            );
            let mut attrs = BTreeMap::new();
            let mut a = tag[name_end..].trim_start();
            while !a.is_empty() {
                let eq = a.find("=\"").expect("attribute is key=\"value\"");
                let key = a[..eq].trim();
                assert!(
                    key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'),
                    "key `{key}`"
                );
                let close = a[eq + 2..].find('"').expect("value closed") + eq + 2;
                let value = &a[eq + 2..close];
                assert!(!value.contains('<'), "`<` in an attribute value");
                assert!(
                    attrs.insert(key.to_string(), unescape(value)).is_none(),
                    "duplicate `{key}`"
                );
                a = a[close + 1..].trim_start();
            }
            let el = Element {
                name: name.to_string(),
                attrs,
                children: Vec::new(),
            };
            if empty {
                stack.last_mut().unwrap().children.push(el);
            } else {
                stack.push(el);
            }
            s = &rest[end + 1..];
        } else {
            panic!("text outside a tag: {:?}", &s[..s.len().min(40)]);
        }
    }
    assert_eq!(stack.len(), 1, "every element closed");
    let mut doc = stack.pop().unwrap();
    assert_eq!(doc.children.len(), 1, "one root element");
    doc.children.pop().unwrap()
}

/// World pose of every body, by composing `pos`/`quat` (w x y z) down the nesting.
fn world_poses(parent: &Element, at: Isometry3<f64>, out: &mut BTreeMap<String, Isometry3<f64>>) {
    for b in parent.children.iter().filter(|c| c.name == "body") {
        let (p, q) = (b.numbers("pos"), b.numbers("quat"));
        let q = Quaternion::new(q[0], q[1], q[2], q[3]);
        assert!((q.norm() - 1.0).abs() < 1e-12, "unit quaternion");
        let local = Isometry3::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::new_unchecked(q),
        );
        let pose = at * local;
        out.insert(b.attr("name").to_string(), pose);
        world_poses(b, pose, out);
    }
}

fn export(spec: &Path, extra: &[&str]) -> Element {
    let mut args = vec!["export".to_string(), spec.to_string_lossy().into_owned()];
    args.extend(["--format".to_string(), "mjcf".to_string()]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let out = run(&args);
    assert!(out.ok(), "{}: {}", spec.display(), out.stderr);
    parse(&out.stdout)
}

fn values(linkage: &Linkage, overrides: &BTreeMap<String, f64>) -> BTreeMap<String, f64> {
    linkage.parameter_values(overrides).unwrap()
}

fn check(path: &Path, extra: &[&str], overrides: &BTreeMap<String, f64>) {
    let linkage = model_spec::load(path).unwrap();
    let name = &linkage.name;
    let doc = export(path, extra);
    assert_eq!(doc.name, "mujoco");
    assert_eq!(doc.attr("model"), name);
    assert_eq!(doc.child("compiler").unwrap().attr("angle"), "radian");
    let gravity = doc.child("option").unwrap().numbers("gravity");
    assert_eq!(gravity.len(), 3);
    let params = values(&linkage, overrides);
    for (k, g) in linkage.gravity.iter().enumerate() {
        assert!(
            (gravity[k] - g.eval(&params)).abs() < 1e-12,
            "{name}: gravity"
        );
    }
    assert_eq!(doc.count("body"), linkage.bodies.len(), "{name}: bodies");
    assert_eq!(doc.count("joint"), linkage.joints.len(), "{name}: joints");
    assert_eq!(
        doc.count("inertial"),
        linkage.bodies.len(),
        "{name}: inertials"
    );
    assert_eq!(
        doc.count("connect"),
        linkage.closures.len(),
        "{name}: connects"
    );
    assert_eq!(
        doc.count("motor"),
        linkage.actuated_count(),
        "{name}: motors"
    );
    // Nesting follows the joint tree; each body holds its parent joint.
    let mut bodies = Vec::new();
    doc.all("body", &mut bodies);
    for b in &bodies {
        let body = linkage.body_index(b.attr("name")).expect("a spec body");
        let j = linkage.parent_joint(body).unwrap();
        let joint = &linkage.joints[j];
        let el = b.child("joint").expect("a joint");
        assert_eq!(el.attr("name"), joint.coordinate);
        let kind = match joint.joint_type {
            model_spec::JointType::Revolute => "hinge",
            model_spec::JointType::Prismatic => "slide",
        };
        assert_eq!(el.attr("type"), kind);
        let axis = el.numbers("axis");
        for k in 0..3 {
            assert!((axis[k] - joint.axis[k]).abs() < 1e-12, "{name}: axis");
        }
        match joint.limits {
            Some((lo, hi)) => assert_eq!(el.numbers("range"), vec![lo, hi]),
            None => assert!(!el.attrs.contains_key("range")),
        }
        let inertial = b.child("inertial").unwrap();
        assert!(inertial.numbers("mass")[0] > 0.0);
        let diag = inertial
            .attrs
            .get("diaginertia")
            .or(inertial.attrs.get("fullinertia"))
            .expect("an inertia");
        let i: Vec<f64> = diag
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        assert!(i[..3].iter().all(|x| *x > 0.0), "{name}: moments positive");
        assert!(
            i[0] + i[1] >= i[2] && i[1] + i[2] >= i[0] && i[0] + i[2] >= i[1],
            "{name}: triangle"
        );
        for child in b.children.iter().filter(|c| c.name == "body") {
            let cb = linkage.body_index(child.attr("name")).unwrap();
            let cj = linkage.parent_joint(cb).unwrap();
            assert_eq!(
                linkage.joints[cj].parent,
                BodyRef::Body(body),
                "{name}: nesting"
            );
        }
    }
    // Joint refs are the assembled configuration eval reports without --q.
    let mut args = vec![
        "eval".to_string(),
        path.to_string_lossy().into_owned(),
        "--json".into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let out = run(&args);
    assert!(out.ok(), "{}", out.stderr);
    let json: serde_json::Value = serde_json::from_str(&out.stdout).unwrap();
    let mut joints = Vec::new();
    doc.all("joint", &mut joints);
    for (c, q) in json["coordinates"]
        .as_array()
        .unwrap()
        .iter()
        .zip(json["q"].as_array().unwrap())
    {
        let el = joints
            .iter()
            .find(|j| j.attr("name") == c.as_str().unwrap())
            .unwrap();
        let r = el.numbers("ref")[0];
        assert!(
            (r - q.as_f64().unwrap()).abs() < 1e-12,
            "{name}: ref of {c}"
        );
    }
    // Each connect holds where the model is written.
    let mut poses = BTreeMap::new();
    world_poses(
        doc.child("worldbody").unwrap(),
        Isometry3::identity(),
        &mut poses,
    );
    let mut connects = Vec::new();
    doc.all("connect", &mut connects);
    for (el, closure) in connects.iter().zip(&linkage.closures) {
        assert_eq!(el.attr("name"), closure.name);
        let b1 = el.attr("body1");
        let b2 = el.attr("body2");
        assert_eq!(b1, linkage.bodies[closure.a.body].name);
        assert_eq!(b2, linkage.bodies[closure.b.body].name);
        let a = el.numbers("anchor");
        let world = |body: &str, p: [f64; 3]| poses[body] * Point3::from(p);
        let pa = world(b1, [a[0], a[1], a[2]]);
        let local_b: Vec<f64> = closure.b.position.iter().map(|e| e.eval(&params)).collect();
        let pb = world(b2, [local_b[0], local_b[1], local_b[2]]);
        for k in 0..3 {
            assert!(
                (pa[k] - pb[k]).abs() < 1e-9,
                "{name}: connect `{}` {pa:?} vs {pb:?}",
                closure.name
            );
        }
    }
}

#[test]
fn every_shipped_spec_exports_well_formed_assembled_mjcf() {
    for path in shipped() {
        check(&path, &[], &BTreeMap::new());
    }
}

#[test]
fn parameter_overrides_reach_the_model() {
    let leg = spec("knee_5bar_leg");
    let overrides = BTreeMap::from([("thigh_length".to_string(), 0.45)]);
    check(&leg, &["--param", "thigh_length=0.45"], &overrides);
    let doc = export(&leg, &["--param", "thigh_length=0.45"]);
    let mut bodies = Vec::new();
    doc.all("body", &mut bodies);
    let shank = bodies.iter().find(|b| b.attr("name") == "shank").unwrap();
    assert_eq!(shank.numbers("pos"), vec![0.45, 0.0, 0.0]);
    let out = run(&["export", &leg.to_string_lossy(), "--param", "nope=1"]);
    assert_eq!(out.code, Some(1));
    assert!(
        out.stderr.contains("unknown parameter `nope`"),
        "{}",
        out.stderr
    );
}

#[test]
fn output_file_is_rewritten_only_when_it_changes() {
    let dir = std::env::temp_dir().join(format!("model-gen-cli-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("four_bar.xml");
    let four_bar = spec("four_bar");
    let args = |f: &Path| {
        vec![
            "export".to_string(),
            four_bar.to_string_lossy().into_owned(),
            "-o".to_string(),
            f.to_string_lossy().into_owned(),
        ]
    };
    let first = run(&args(&file));
    assert!(
        first.ok() && first.stderr.contains("wrote"),
        "{}",
        first.stderr
    );
    let written = std::fs::metadata(&file).unwrap().modified().unwrap();
    let second = run(&args(&file));
    assert!(
        second.ok() && second.stderr.contains("up to date"),
        "{}",
        second.stderr
    );
    assert_eq!(
        std::fs::metadata(&file).unwrap().modified().unwrap(),
        written
    );
    let stdout = run(&["export", &four_bar.to_string_lossy()]);
    assert_eq!(std::fs::read_to_string(&file).unwrap(), stdout.stdout);
    let _ = std::fs::remove_dir_all(&dir);
}
