//! The claims of the paper comparison (section 15 of the knee reports) that are numbers, checked
//! against the generated code: the configuration where L3 and L4 are collinear lies inside the
//! joint limits, and both assembly modes occur within them (so the limits do not keep the
//! device away from the transition; the runtime's margins the report quotes are the runtime's);
//! and the consistent half-angle form of the distal angles, tan(Q3/2) = ∓α/β, gives the
//! generated inverse kinematics while the paper's printed −2 tan⁻¹(α√β/β) does not.

use generated::knee_5bar as knee;
use knee::Branch;
use model_gen::report::{DESIGN_MARGIN, MIN_DEVICE_MARGIN, TRANSITION_EXAMPLE_DEG, wrap_angle};
use nalgebra::{Matrix3, Vector3};

fn inside_limits(q: &[f64; 4]) -> bool {
    q.iter()
        .zip(knee::JOINT_LIMITS)
        .all(|(v, (lo, hi))| lo <= *v && *v <= hi)
}

/// Closure residual and parallel measure, the three equations of the transition for given Q1.
fn transition(q1: f64, x: [f64; 3]) -> [f64; 3] {
    let p = knee::Params::default();
    let q = [q1, x[0], x[1], x[2]];
    let r = knee::closure_residual(&p, &q);
    [r[0], r[1], knee::parallel_measures(&p, &q)[0]]
}

#[test]
fn the_transition_lies_inside_the_joint_limits() {
    let deg = TRANSITION_EXAMPLE_DEG;
    let q1 = deg[0].to_radians();
    let mut x = [deg[1], deg[2], deg[3]].map(f64::to_radians);
    // Newton on (Q2, Q3, Q4) with Q1 fixed, central differences for the Jacobian.
    for _ in 0..20 {
        let f = transition(q1, x);
        let mut jac = [[0.0; 3]; 3];
        for k in 0..3 {
            let h = 1e-7;
            let (mut xp, mut xm) = (x, x);
            xp[k] += h;
            xm[k] -= h;
            let (fp, fm) = (transition(q1, xp), transition(q1, xm));
            for r in 0..3 {
                jac[r][k] = (fp[r] - fm[r]) / (2.0 * h);
            }
        }
        let dx = Matrix3::from_fn(|r, c| jac[r][c])
            .lu()
            .solve(&Vector3::from(f))
            .expect("the transition's Jacobian is regular near the transition");
        for k in 0..3 {
            x[k] -= dx[k];
        }
    }
    let f = transition(q1, x);
    assert!(f.iter().all(|v| v.abs() < 1e-13), "converged: {f:?}");
    let q = [q1, x[0], x[1], x[2]];
    assert!(inside_limits(&q), "{q:?} inside {:?}", knee::JOINT_LIMITS);
    for (printed, exact) in deg.iter().zip(q) {
        assert!(
            (printed - exact.to_degrees()).abs() < 0.005 + 1e-9,
            "the report's {printed} deg is {} deg rounded",
            exact.to_degrees()
        );
    }
    // At the printed (rounded) configuration the loop nearly closes and the measure is ~0.
    let rounded = deg.map(f64::to_radians);
    let m = knee::parallel_measures(&knee::Params::default(), &rounded)[0];
    assert!(m.abs() < 1e-12, "parallel measure at the printed Q: {m}");
}

#[test]
fn both_assembly_modes_occur_within_the_joint_limits() {
    let p = knee::Params::default();
    let (l1, l2) = (knee::JOINT_LIMITS[0], knee::JOINT_LIMITS[1]);
    let mut signs = [false; 2];
    for i in 0..=40 {
        for j in 0..=40 {
            let qa = [
                l1.0 + (l1.1 - l1.0) * i as f64 / 40.0,
                l2.0 + (l2.1 - l2.0) * j as f64 / 40.0,
            ];
            for mode in [Branch::Positive, Branch::Negative] {
                let Ok(q) = knee::passive_coordinates_in(&p, &qa, &[0.0; 4], &[mode]) else {
                    continue;
                };
                if inside_limits(&q) {
                    let m = knee::parallel_measures(&p, &q)[0];
                    signs[usize::from(m > 0.0)] = true;
                }
            }
        }
    }
    assert_eq!(
        signs,
        [true, true],
        "[negative, positive] found inside the limits"
    );
}

#[test]
fn the_quoted_runtime_margins_are_the_runtimes() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../runtime/src");
    let safety = std::fs::read_to_string(format!("{root}/safety/mod.rs")).unwrap();
    assert!(
        safety.contains(&format!("min_device_margin: {MIN_DEVICE_MARGIN},")),
        "runtime/src/safety/mod.rs no longer defaults min_device_margin to {MIN_DEVICE_MARGIN}: update the report's quote"
    );
    let setup = std::fs::read_to_string(format!("{root}/setup.rs")).unwrap();
    assert!(
        setup.contains(&format!("pub const DESIGN_MARGIN: f64 = {DESIGN_MARGIN};")),
        "runtime/src/setup.rs no longer has DESIGN_MARGIN = {DESIGN_MARGIN}: update the report's quote"
    );
}

#[test]
fn the_consistent_distal_form_gives_the_inverse_kinematics() {
    let p = knee::Params::default();
    let (l1, l2) = (knee::JOINT_LIMITS[0], knee::JOINT_LIMITS[1]);
    let (a1, a3, a2, a4, a5) = (knee::L1, knee::L3, knee::L2, knee::L4, knee::L5);
    let mut printed_error: (f64, f64) = (f64::INFINITY, 0.0);
    let mut checked = 0;
    for i in 0..=20 {
        for j in 0..=20 {
            let qa = [
                l1.0 + (l1.1 - l1.0) * i as f64 / 20.0,
                l2.0 + (l2.1 - l2.0) * j as f64 / 20.0,
            ];
            let Ok(q) = knee::passive_coordinates(&p, &qa, &[0.0; 4]) else {
                continue;
            };
            if !inside_limits(&q) {
                continue;
            }
            let [xe, ye] = knee::foot_position(&p, &q);
            // Chain 1, the paper's branch (sin Q3 < 0, the spec's too): tan(Q3/2) = −α/β.
            let r2 = xe * xe + ye * ye;
            let beta = r2 - (a1 - a3).powi(2);
            let alpha = (beta * ((a1 + a3).powi(2) - r2)).sqrt();
            let q3 = 2.0 * (-alpha / beta).atan();
            assert!(
                wrap_angle(q3 - q[2], 0.0).abs() < 1e-9,
                "Q3 {q3} vs {}",
                q[2]
            );
            // Chain 2, the spec's branch sin Q4 > 0 (the opposite of the paper's): +γ/δ.
            let pa = xe - a5;
            let r2 = pa * pa + ye * ye;
            let delta = r2 - (a2 - a4).powi(2);
            let gamma = (delta * ((a2 + a4).powi(2) - r2)).sqrt();
            let q4 = 2.0 * (gamma / delta).atan();
            assert!(
                wrap_angle(q4 - q[3], 0.0).abs() < 1e-9,
                "Q4 {q4} vs {}",
                q[3]
            );
            // The printed form, with α corrected, is off everywhere.
            let printed = -2.0 * (alpha * beta.sqrt() / beta).atan();
            let e = wrap_angle(printed - q[2], 0.0).abs();
            printed_error = (printed_error.0.min(e), printed_error.1.max(e));
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked} poses");
    eprintln!("the printed distal form is off by {printed_error:?} rad");
    // The report quotes these: more than 2.7e-3 rad everywhere, 0.64 rad at worst.
    assert!(
        printed_error.0 > 2.7e-3 && printed_error.1 > 0.64,
        "{printed_error:?}"
    );
}
