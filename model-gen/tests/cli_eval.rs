//! `model-gen eval`: on every shipped spec at the joint-limit midpoints (or, where the loops
//! cannot close there, the reference state it falls back to without `--q`), JSON with exactly
//! the documented keys, a symmetric positive definite M, τ = M q̈ + h, closed loops, velocities
//! that match finite differences of the position solve, and a power balance (q̇ᵀ(h − G) = dT/dt
//! along a constant-velocity path) that checks h independently. The double pendulum against
//! its textbook closed form. Negative values in both option forms; every refusal with a clear
//! one-line cause.

// Matrix and vector code reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

mod cli_support;

use cli_support::{run, shipped, spec};
use serde_json::Value;
use std::path::{Path, PathBuf};

const KEYS: [&str; 21] = [
    "C_qd_tree",
    "G",
    "G_tree",
    "M",
    "M_tree",
    "base_parameters",
    "closure_residual",
    "coordinates",
    "friction",
    "friction_tree",
    "h",
    "lambda",
    "notes",
    "params",
    "q",
    "qd",
    "qdd",
    "qdd_tree",
    "regressor",
    "tasks",
    "tau",
];

fn list(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
    parts.join(",")
}

#[derive(Debug)]
struct State {
    json: Value,
}

impl State {
    fn vec(&self, key: &str) -> Vec<f64> {
        self.json[key]
            .as_array()
            .unwrap_or_else(|| panic!("`{key}` is an array"))
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    }
    fn matrix(&self, key: &str) -> Vec<Vec<f64>> {
        self.json[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|row| {
                row.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect()
            })
            .collect()
    }
}

/// `eval --json` at (qa, qda[, qdda]) with `extra` arguments; None when it exits non-zero.
fn eval(
    spec: &Path,
    qa: Option<&[f64]>,
    qda: &[f64],
    qdda: Option<&[f64]>,
    extra: &[&str],
) -> Result<State, String> {
    let mut args: Vec<String> = vec![
        "eval".into(),
        spec.to_string_lossy().into_owned(),
        "--json".into(),
    ];
    if let Some(qa) = qa {
        args.push(format!("--q={}", list(qa)));
    }
    args.push(format!("--qd={}", list(qda)));
    if let Some(a) = qdda {
        args.push(format!("--qdd={}", list(a)));
    }
    args.extend(extra.iter().map(|s| s.to_string()));
    let out = run(&args);
    if !out.ok() {
        assert_eq!(out.code, Some(1), "{}", out.stderr);
        assert!(out.stdout.is_empty());
        return Err(out.stderr);
    }
    let json: Value = serde_json::from_str(&out.stdout).expect("eval --json prints JSON");
    Ok(State { json })
}

fn midpoints(linkage: &model_spec::Linkage) -> Vec<f64> {
    linkage
        .coordinates()
        .iter()
        .filter(|c| c.actuated)
        .map(|c| {
            linkage.joints[c.joint]
                .limits
                .map_or(0.0, |(lo, hi)| 0.5 * (lo + hi))
        })
        .collect()
}

fn cholesky_ok(m: &[Vec<f64>]) -> bool {
    let n = m.len();
    nalgebra::DMatrix::from_fn(n, n, |r, c| m[r][c])
        .cholesky()
        .is_some()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// The state every spec is evaluated at: the actuated midpoints, or the reference state when
/// the loops cannot close there (that refusal is checked too).
fn state_of(path: &Path, linkage: &model_spec::Linkage) -> Vec<f64> {
    let mid = midpoints(linkage);
    let na = mid.len();
    match eval(path, Some(&mid), &vec![0.0; na], None, &[]) {
        Ok(s) => s.vec("q")[..na].to_vec(),
        Err(stderr) => {
            assert!(stderr.contains("cannot be assembled at"), "{stderr}");
            assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
            let s = eval(path, None, &vec![0.0; na], None, &[]).expect("a reference state exists");
            s.vec("q")[..na].to_vec()
        }
    }
}

#[test]
fn every_shipped_spec_evaluates_with_all_keys() {
    for path in shipped() {
        let linkage = model_spec::load(&path).unwrap();
        let name = &linkage.name;
        let qa = state_of(&path, &linkage);
        let na = qa.len();
        let qda: Vec<f64> = (0..na).map(|i| 0.4 - 0.3 * i as f64).collect();
        let qdda: Vec<f64> = (0..na).map(|i| -1.0 + 0.7 * i as f64).collect();
        let s = eval(&path, Some(&qa), &qda, Some(&qdda), &[]).unwrap();
        let mut keys: Vec<&str> = s
            .json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        keys.sort();
        assert_eq!(keys, KEYS, "{name}");
        // The base regressor times the base values is the inverse dynamics.
        let tau: Vec<f64> = s.json["tau"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let values: Vec<f64> = s.json["base_parameters"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| {
                assert!(b["name"].is_string(), "{name}: a base parameter's name");
                b["value"].as_f64().unwrap()
            })
            .collect();
        let rows = s.json["regressor"].as_array().unwrap();
        assert_eq!(rows.len(), na, "{name}: regressor rows");
        for (i, row) in rows.iter().enumerate() {
            let row = row.as_array().unwrap();
            assert_eq!(row.len(), values.len(), "{name}: regressor columns");
            let t: f64 = row
                .iter()
                .zip(&values)
                .map(|(y, v)| y.as_f64().unwrap() * v)
                .sum();
            assert!(
                (t - tau[i]).abs() <= 1e-9 * tau[i].abs().max(1.0),
                "{name}: regressor · base values {t} against tau {}",
                tau[i]
            );
        }
        // Coordinates: actuated first, as the spec orders them.
        let coords: Vec<String> = s.json["coordinates"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_str().unwrap().to_string())
            .collect();
        let want: Vec<String> = linkage
            .coordinates()
            .iter()
            .map(|c| c.name.clone())
            .collect();
        assert_eq!(coords, want, "{name}");
        let (q, qd) = (s.vec("q"), s.vec("qd"));
        assert_eq!(q.len(), want.len());
        assert_eq!(
            &q[..na],
            &qa[..],
            "{name}: q starts with the values asked for"
        );
        assert_eq!(&qd[..na], &qda[..], "{name}");
        // Every parameter by name (fixed, runtime, derived).
        let params = s.json["params"].as_object().unwrap();
        for p in &linkage.parameters {
            assert!(
                params[&p.name].as_f64().unwrap().is_finite(),
                "{name}: {}",
                p.name
            );
        }
        assert_eq!(params.len(), linkage.parameters.len());
        let m = s.matrix("M");
        assert_eq!(m.len(), na);
        for i in 0..na {
            assert_eq!(m[i].len(), na);
            for j in 0..na {
                assert!(close(m[i][j], m[j][i], 1e-12), "{name}: M not symmetric");
            }
        }
        assert!(cholesky_ok(&m), "{name}: M not positive definite: {m:?}");
        let (h, tau) = (s.vec("h"), s.vec("tau"));
        assert_eq!(s.vec("G").len(), na);
        for i in 0..na {
            let mq: f64 = (0..na).map(|j| m[i][j] * qdda[j]).sum();
            assert!(close(tau[i], mq + h[i], 1e-12), "{name}: tau = M qdd + h");
        }
        let residual = s.vec("closure_residual");
        assert_eq!(residual.len(), linkage.closure_equations());
        assert!(
            residual.iter().all(|r| r.abs() < 1e-9),
            "{name}: {residual:?}"
        );
        // Without velocity, h is gravity alone.
        let rest = eval(&path, Some(&qa), &vec![0.0; na], None, &[]).unwrap();
        assert!(
            rest.json.get("tau").is_none(),
            "{name}: no tau without --qdd"
        );
        for (a, b) in rest.vec("h").iter().zip(rest.vec("G")) {
            assert!(close(*a, b, 1e-12), "{name}: h = G at rest");
        }
    }
}

#[test]
fn velocities_and_power_balance_match_finite_differences() {
    for path in shipped() {
        let linkage = model_spec::load(&path).unwrap();
        let name = &linkage.name;
        let qa = state_of(&path, &linkage);
        let na = qa.len();
        let qda: Vec<f64> = (0..na).map(|i| 0.5 - 0.35 * i as f64).collect();
        let eps = 1e-5;
        let shifted = |s: f64| {
            let q: Vec<f64> = qa.iter().zip(&qda).map(|(q, v)| q + s * v).collect();
            eval(&path, Some(&q), &qda, None, &[]).unwrap()
        };
        let (mid, plus, minus) = (shifted(0.0), shifted(eps), shifted(-eps));
        // q̇ = dq/dt along q_a(t) = q_a + t q̇_a, from the position solve alone.
        let (qp, qm, qd) = (plus.vec("q"), minus.vec("q"), mid.vec("qd"));
        for k in 0..qd.len() {
            let fd = (qp[k] - qm[k]) / (2.0 * eps);
            assert!(
                close(fd, qd[k], 1e-6),
                "{name}: q̇[{k}] = {} but dq/dt = {fd}",
                qd[k]
            );
        }
        // With q̈_a = 0 the actuators supply h: q̇ᵀ(h − G) = dT/dt, T = ½ q̇ᵀ M(q) q̇.
        let energy = |s: &State| {
            let m = s.matrix("M");
            0.5 * (0..na)
                .map(|i| (0..na).map(|j| qda[i] * m[i][j] * qda[j]).sum::<f64>())
                .sum::<f64>()
        };
        let dt = (energy(&plus) - energy(&minus)) / (2.0 * eps);
        let (h, g) = (mid.vec("h"), mid.vec("G"));
        let power: f64 = (0..na).map(|i| qda[i] * (h[i] - g[i])).sum();
        let scale = energy(&mid).max(1e-6);
        assert!(
            (power - dt).abs() < 1e-6 * scale,
            "{name}: q̇ᵀ(h − G) = {power}, dT/dt = {dt}"
        );
    }
}

#[test]
fn double_pendulum_matches_the_textbook() {
    // Uniform bars, q1 from +x, q2 relative, gravity −y: with lc = L/2, I = m L²/12,
    // M11 = I1 + I2 + m1 lc1² + m2 (L1² + lc2² + 2 L1 lc2 c2), M12 = I2 + m2 (lc2² + L1 lc2 c2),
    // M22 = I2 + m2 lc2²; h1 = −m2 L1 lc2 s2 (2 q̇1 q̇2 + q̇2²) + G1, h2 = m2 L1 lc2 s2 q̇1² + G2;
    // G1 = (m1 lc1 + m2 L1) g cos q1 + m2 lc2 g cos(q1 + q2), G2 = m2 lc2 g cos(q1 + q2).
    let path = spec("double_pendulum");
    for (m2, extra) in [(0.8, vec![]), (1.6, vec!["--param", "m2=1.6"])] {
        let (l1, l2, m1, g) = (0.5, 0.4, 1.2, 9.81);
        let (lc1, lc2) = (l1 / 2.0, l2 / 2.0);
        let (i1, i2) = (m1 * l1 * l1 / 12.0, m2 * l2 * l2 / 12.0);
        for (q1, q2, d1, d2) in [
            (0.0, 0.0, 0.0, 0.0),
            (0.3, -0.7, 1.1, -0.4),
            (-1.9, 2.4, -0.6, 2.0),
            (2.8, 0.1, 0.0, 3.0),
        ] {
            let s = eval(&path, Some(&[q1, q2]), &[d1, d2], None, &extra).unwrap();
            let (c2, s2) = (f64::cos(q2), f64::sin(q2));
            let m = [
                [
                    i1 + i2 + m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2),
                    i2 + m2 * (lc2 * lc2 + l1 * lc2 * c2),
                ],
                [i2 + m2 * (lc2 * lc2 + l1 * lc2 * c2), i2 + m2 * lc2 * lc2],
            ];
            let g1 = (m1 * lc1 + m2 * l1) * g * q1.cos() + m2 * lc2 * g * (q1 + q2).cos();
            let g2 = m2 * lc2 * g * (q1 + q2).cos();
            let h = [
                -m2 * l1 * lc2 * s2 * (2.0 * d1 * d2 + d2 * d2) + g1,
                m2 * l1 * lc2 * s2 * d1 * d1 + g2,
            ];
            let got = s.matrix("M");
            for i in 0..2 {
                for j in 0..2 {
                    assert!(
                        close(got[i][j], m[i][j], 1e-12),
                        "M{i}{j}: {} vs {}",
                        got[i][j],
                        m[i][j]
                    );
                }
            }
            for (got, want) in s.vec("h").iter().zip(h) {
                assert!(close(*got, want, 1e-12), "h: {got} vs {want}");
            }
            for (got, want) in s.vec("G").iter().zip([g1, g2]) {
                assert!(close(*got, want, 1e-12), "G: {got} vs {want}");
            }
            assert_eq!(s.json["params"]["m2"].as_f64(), Some(m2));
        }
    }
}

#[test]
fn negative_values_work_in_both_option_forms() {
    let path = spec("double_pendulum").to_string_lossy().into_owned();
    let spaced = run(&[
        "eval", &path, "--json", "--q", "-0.2,0.1", "--qd", "-0.3,0.5", "--qdd", "-1,-2",
    ]);
    let joined = run(&[
        "eval",
        &path,
        "--json",
        "--q=-0.2,0.1",
        "--qd=-0.3,0.5",
        "--qdd=-1,-2",
    ]);
    assert!(spaced.ok(), "{}", spaced.stderr);
    assert!(joined.ok(), "{}", joined.stderr);
    assert_eq!(spaced.stdout, joined.stdout);
    let v: Value = serde_json::from_str(&spaced.stdout).unwrap();
    assert_eq!(v["q"], serde_json::json!([-0.2, 0.1]));
    assert_eq!(v["qd"], serde_json::json!([-0.3, 0.5]));
    // A single negative number too, and the table form.
    let table = run(&["eval", &path, "--q", "-0.2,-0.1", "--qd", "-0.3,-0.5"]);
    assert!(table.ok(), "{}", table.stderr);
    assert!(table.stdout.contains("-0.300000"), "{}", table.stdout);
    assert!(table.stdout.contains("M ="), "{}", table.stdout);
}

#[test]
fn knee_unreachable_state_is_refused_clearly() {
    // Q1 = π, Q2 = 0: the elbows are 1.48 m apart, the distal links reach 0.95 m together.
    let path = spec("knee_5bar");
    let err = eval(
        &path,
        Some(&[std::f64::consts::PI, 0.0]),
        &[0.0, 0.0],
        None,
        &[],
    )
    .unwrap_err();
    let line = err.trim();
    assert_eq!(line.lines().count(), 1, "{err}");
    assert!(line.starts_with("error: "), "{err}");
    assert!(
        line.contains("closure `foot` cannot be assembled at Q1=3.1416, Q2=0.0000"),
        "{err}"
    );
    // At Q1 = π, Q2 = 0 the elbows lie on the x axis, L1 + L5 + L2 apart, and the distal links
    // reach L3 + L4: the shortfall the message states follows from knee_5bar.toml's lengths.
    let v = model_spec::load(&path)
        .unwrap()
        .parameter_values(&Default::default())
        .unwrap();
    let short = v["L1"] + v["L5"] + v["L2"] - (v["L3"] + v["L4"]);
    assert!(
        line.contains(&format!("the chains are {short:.4} m too short")),
        "{err}\n(expected {short:.4} m = L1 + L5 + L2 − L3 − L4 of knee_5bar.toml)"
    );
    // One chain folded inside the other.
    let err = eval(&path, Some(&[0.0, 0.0]), &[0.0, 0.0], None, &[]).unwrap_err();
    assert!(err.contains("cannot fold that close"), "{err}");
    // The leg loop: the hip far out of the heel's reach.
    let leg = spec("knee_5bar_leg");
    let qa = state_of(&leg, &model_spec::load(&leg).unwrap());
    // The patient placed 1.5 m out: the hip is 2.4 m from the device, beyond any foot position.
    let err = eval(&leg, Some(&qa), &[0.0, 0.0], None, &["--param", "x=1.5"]).unwrap_err();
    assert!(err.contains("closure `heel` cannot be assembled"), "{err}");
    assert!(err.contains("too short to reach"), "{err}");
    // Without --q the fallback search finds nothing either, and says why at the midpoints.
    let err = eval(&leg, None, &[0.0, 0.0], None, &["--param", "x=1.5"]).unwrap_err();
    assert!(err.contains("closure `heel` cannot be assembled"), "{err}");
}

#[test]
fn newton_loops_solve_and_refuse_clearly() {
    // The slider-crank's loop (a prismatic unknown) is solved by Newton: check it against the
    // closed form s = r cos θ + √(l² − r² sin² θ), φ = atan2(−r sin θ, s − r cos θ) − θ.
    let path = spec("slider_crank");
    // The crank and the rod as slider_crank.toml sets them.
    let v = model_spec::load(&path)
        .unwrap()
        .parameter_values(&Default::default())
        .unwrap();
    let (r, l) = (v["r"], v["l"]);
    for theta in [0.0f64, 0.7, 2.0, -2.6] {
        let s = eval(&path, Some(&[theta]), &[0.0], None, &[]).unwrap();
        let q = s.vec("q");
        let slide = r * theta.cos() + (l * l - (r * theta.sin()).powi(2)).sqrt();
        let phi = (-r * theta.sin()).atan2(slide - r * theta.cos()) - theta;
        let wrapped = phi - std::f64::consts::TAU * (phi / std::f64::consts::TAU).round();
        assert!(
            close(q[2], slide, 1e-10),
            "s at θ = {theta}: {} vs {slide}",
            q[2]
        );
        assert!(
            close(q[1], wrapped, 1e-10),
            "φ at θ = {theta}: {} vs {wrapped}",
            q[1]
        );
    }
    // A rod shorter than the crank cannot reach the guide at θ = π/2.
    let rod = format!("l={}", r / 5.0);
    let err = eval(
        &path,
        Some(&[std::f64::consts::FRAC_PI_2]),
        &[0.0],
        None,
        &["--param", &rod],
    )
    .unwrap_err();
    assert!(
        err.contains("closure `wrist_pin` cannot be assembled at theta=1.5708"),
        "{err}"
    );
    assert!(err.contains("Newton's method did not converge"), "{err}");
}

#[test]
fn bad_arguments_are_refused_with_the_cause() {
    let knee = spec("knee_5bar").to_string_lossy().into_owned();
    let leg = spec("knee_5bar_leg").to_string_lossy().into_owned();
    let cases: Vec<(Vec<&str>, i32, &str)> = vec![
        (
            vec!["eval", &knee, "--q", "0.1", "--qd", "0,0"],
            1,
            "the actuated position needs 2 values (Q1, Q2), got 1",
        ),
        (
            vec!["eval", &knee, "--q", "0.5,-0.7", "--qd", "0,0,0"],
            1,
            "the actuated velocity needs 2 values (Q1, Q2), got 3",
        ),
        (
            vec!["eval", &knee, "--q", "0.5,-0.7", "--qdd", "1"],
            1,
            "the actuated acceleration needs 2 values",
        ),
        (
            vec!["eval", &knee, "--param", "nope=1"],
            1,
            "unknown parameter `nope`",
        ),
        (
            vec!["eval", &leg, "--param", "thigh_length=5"],
            1,
            "parameter `thigh_length` = 5 is outside its allowed range [",
        ),
        (
            vec!["eval", &leg, "--param", "L6=1"],
            1,
            "parameter `L6` is derived",
        ),
        (
            vec!["eval", &knee, "--param", "L1=1", "--param", "L1=2"],
            1,
            "--param `L1` is given more than once",
        ),
        (vec!["eval", &knee, "--q", "a,b"], 2, "`a` is not a number"),
        (
            vec!["eval", &knee, "--q", "nan,0"],
            2,
            "`nan` is not a finite number",
        ),
        (
            vec!["eval", &knee, "--param", "L1"],
            2,
            "`L1` is not NAME=VALUE",
        ),
        (
            vec!["eval", "/nonexistent.toml"],
            1,
            "cannot read `/nonexistent.toml`",
        ),
    ];
    for (args, code, message) in cases {
        let out = run(&args);
        assert_eq!(out.code, Some(code), "{args:?}: {}", out.stderr);
        assert!(out.stderr.contains(message), "{args:?}: {}", out.stderr);
        assert!(out.stdout.is_empty(), "{args:?}");
    }
    // A malformed spec: its located diagnostics.
    let bad = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../model-spec/tests/malformed/19_mass_not_positive.toml");
    let out = run(&[PathBuf::from("eval"), bad.clone()]);
    assert_eq!(out.code, Some(1));
    assert!(
        out.stderr.contains(&format!("{}:", bad.display())),
        "{}",
        out.stderr
    );
}

/// `eval --json` reports the whole state (issue 13 item 9): `--qdd` gives τ, the tree's q̈ and
/// λ; `--tau` gives q̈_a back (forward dynamics); the tree's M, C q̇, G; each task point's
/// position and reduced Jacobian; and the notes. Checked against the generated module of the
/// same spec (`constraint_forces`, `foot_position`, `foot_jacobian`, `mass_matrix`).
#[test]
fn json_reports_accelerations_closure_forces_tasks_and_the_tree() {
    use generated::knee_5bar as k;
    let spec = spec("knee_5bar");
    let spec = spec.to_str().expect("UTF-8 path");
    let json = |extra: &[&str]| -> Value {
        let mut args = vec!["eval", spec, "--q", "1.0,0.2", "--qd", "0.5,-0.3", "--json"];
        args.extend_from_slice(extra);
        let out = run(&args);
        assert!(out.ok(), "{args:?}: {}", out.stderr);
        serde_json::from_str(&out.stdout).expect("JSON")
    };
    let nums = |v: &Value| -> Vec<f64> {
        v.as_array()
            .expect("array")
            .iter()
            .map(|x| x.as_f64().expect("number"))
            .collect()
    };
    let close = |a: &[f64], b: &[f64], what: &str| {
        assert_eq!(a.len(), b.len(), "{what}");
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-9 * (1.0 + y.abs()),
                "{what}: {a:?} vs {b:?}"
            );
        }
    };
    let inverse = json(&["--qdd", "1.5,-2.0"]);
    let q: [f64; 4] = nums(&inverse["q"]).try_into().expect("4 coordinates");
    let p = k::Params::default();
    let lambda = k::constraint_forces(&p, &q, &[0.5, -0.3], &[1.5, -2.0]).expect("solves");
    close(&nums(&inverse["lambda"]), &lambda, "lambda");
    let qdd_tree = nums(&inverse["qdd_tree"]);
    close(&qdd_tree[..2], &[1.5, -2.0], "qdd_tree, actuated rows");
    let tau = nums(&inverse["tau"]);
    let arg = format!("{},{}", tau[0], tau[1]);
    let forward = json(&["--tau", &arg]);
    close(&nums(&forward["qdd"]), &[1.5, -2.0], "qdd from --tau");
    close(&nums(&forward["lambda"]), &lambda, "lambda from --tau");
    let foot = &inverse["tasks"]["foot"];
    close(
        &nums(&foot["position"]),
        &k::foot_position(&p, &q),
        "foot position",
    );
    let jac = k::foot_jacobian(&p, &q).expect("jacobian");
    for (row, want) in foot["jacobian"].as_array().expect("rows").iter().zip(jac) {
        close(&nums(row), &want, "foot jacobian");
    }
    let m = k::mass_matrix(&p, &q);
    for (row, want) in inverse["M_tree"].as_array().expect("rows").iter().zip(m) {
        close(&nums(row), &want, "M_tree");
    }
    assert_eq!(nums(&inverse["G_tree"]).len(), 4);
    assert_eq!(nums(&inverse["C_qd_tree"]).len(), 4);
    assert!(inverse["notes"].is_array());
    // Without an acceleration there is nothing to report for q̈ and λ.
    let plain = json(&[]);
    assert!(plain.get("qdd").is_none() && plain.get("lambda").is_none());
    // --qdd and --tau together are a usage error.
    let out = run(&["eval", spec, "--qdd", "1,2", "--tau", "1,2"]);
    assert_eq!(out.code, Some(2), "{}", out.stderr);
}
