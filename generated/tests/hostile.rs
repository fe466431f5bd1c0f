//! Hostile input for the generated code: inverse and forward kinematics over dense grids that
//! include unreachable targets, workspace boundaries, singular configurations and non-finite
//! values. Every call either succeeds with finite values that satisfy the model (the foot where it
//! was asked to be, the loops closed) or returns a `ModelError`; never a NaN, never a panic.

use generated::{knee_5bar, knee_5bar_leg};

fn grid(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> + Clone {
    (0..n).map(move |i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
}

const SPECIALS: [f64; 5] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300];

#[test]
fn knee_inverse_kinematics_over_a_dense_grid() {
    use knee_5bar::{Branch, ModelError, Params};
    let p = Params::default();
    let modes = [
        [Branch::Positive, Branch::Positive],
        [Branch::Positive, Branch::Negative],
        [Branch::Negative, Branch::Positive],
        [Branch::Negative, Branch::Negative],
    ];
    let (mut ok, mut unreachable, mut other) = (0usize, 0usize, 0usize);
    let mut worst = 0.0f64;
    // Include the exact base points, where a chain's direction is undefined.
    let xs: Vec<f64> = grid(-2.0, 2.4, 221).chain([0.0, knee_5bar::L5]).collect();
    let ys: Vec<f64> = grid(-2.0, 2.0, 201).chain([0.0]).collect();
    for &x in &xs {
        for &y in &ys {
            for m in &modes {
                match knee_5bar::foot_inverse_kinematics(&p, &[x, y], m) {
                    Ok(q) => {
                        assert!(q.iter().all(|v| v.is_finite()), "NaN from IK at ({x}, {y})");
                        let foot = knee_5bar::foot_position(&p, &q);
                        let e = ((foot[0] - x).powi(2) + (foot[1] - y).powi(2)).sqrt();
                        worst = worst.max(e);
                        let r = knee_5bar::closure_residual(&p, &q);
                        assert!(r.iter().all(|v| v.abs() < 1e-9), "open loop at ({x}, {y})");
                        ok += 1;
                    }
                    Err(ModelError::Unreachable { measure }) => {
                        assert!(measure < 0.0, "unreachable with measure {measure}");
                        unreachable += 1;
                    }
                    Err(_) => other += 1,
                }
            }
        }
    }
    for &s in &SPECIALS {
        for target in [[s, 0.3], [0.3, s], [s, s]] {
            let r = knee_5bar::foot_inverse_kinematics(&p, &target, &modes[0]);
            assert!(r.is_err(), "non-finite target {target:?} accepted: {r:?}");
        }
    }
    println!(
        "knee_5bar IK grid: {ok} solved (worst foot error {worst:.2e} m), {unreachable} unreachable, {other} other errors"
    );
    assert!(ok > 10_000 && unreachable > 10_000);
    assert!(worst < 1e-12, "IK then FK misses the foot by {worst:e} m");
}

#[test]
fn knee_forward_kinematics_over_a_dense_grid() {
    use knee_5bar::Params;
    let p = Params::default();
    let (mut ok, mut err) = (0usize, 0usize);
    let mut worst = 0.0f64;
    let step = std::f64::consts::PI;
    for q1 in grid(-step, step, 181) {
        for q2 in grid(-step, step, 181) {
            match knee_5bar::passive_coordinates(&p, &[q1, q2], &[0.0; 4]) {
                Ok(q) => {
                    assert!(q.iter().all(|v| v.is_finite()));
                    let r = knee_5bar::closure_residual(&p, &q);
                    worst = worst.max(r.iter().fold(0.0f64, |a, v| a.max(v.abs())));
                    // Dynamics at any assembled state: finite or an error, never NaN.
                    if let Ok(tau) = knee_5bar::inverse_dynamics(&p, &q, &[0.3, -0.2], &[1.0, 2.0])
                    {
                        assert!(tau.iter().all(|v| v.is_finite()));
                    }
                    if let Ok(a) = knee_5bar::forward_dynamics(&p, &q, &[0.3, -0.2], &[1.0, 2.0]) {
                        assert!(a.iter().all(|v| v.is_finite()));
                    }
                    ok += 1;
                }
                Err(_) => err += 1,
            }
        }
    }
    // Non-finite inputs are refused; huge finite ones give finite results or an error.
    fn check<const K: usize, E>(s: f64, r: Result<[f64; K], E>) {
        if let Ok(v) = r {
            assert!(s.is_finite() && v.iter().all(|x| x.is_finite()));
        }
    }
    for &s in &SPECIALS {
        check(s, knee_5bar::passive_coordinates(&p, &[s, 0.1], &[0.0; 4]));
        let q = [s, 0.1, 0.2, 0.3];
        check(s, knee_5bar::inverse_dynamics(&p, &q, &[0.0; 2], &[0.0; 2]));
        check(
            s,
            knee_5bar::forward_dynamics(&p, &[0.1, 0.2, 0.3, 0.4], &[0.0; 2], &[s, 0.0]),
        );
        check(
            s,
            knee_5bar::constraint_forces(&p, &[0.1, 0.2, 0.3, 0.4], &[s, 0.0], &[0.0; 2]),
        );
    }
    println!("knee_5bar FK grid: {ok} assembled (worst residual {worst:.2e} m), {err} refused");
    assert!(ok > 1000 && err > 1000);
    assert!(worst < 1e-12);
}

#[test]
fn leg_model_refuses_exact_singularities() {
    use knee_5bar_leg::Params;
    let p = Params::default();
    // The straight knee (rho2 = 0) is the leg loop's serial singularity: the projection must
    // report it as an error or give finite values, never NaN.
    let hip = [p.x + p.thigh_length + p.shank_length, p.hip_y];
    let heel = [hip[0] - (p.thigh_length + p.shank_length), hip[1]];
    let modes = knee_5bar_leg::FOOT_DEFAULT_WORKING_MODES;
    match knee_5bar_leg::foot_inverse_kinematics(&p, &heel, &modes) {
        Ok(q) => {
            assert!(q.iter().all(|v| v.is_finite()));
            match knee_5bar_leg::inverse_dynamics(&p, &q, &[0.1, 0.1], &[0.0, 0.0]) {
                Ok(t) => assert!(t.iter().all(|v| v.is_finite())),
                Err(e) => println!("straight knee: {e:?}"),
            }
        }
        Err(e) => println!("straight knee IK: {e:?}"),
    }
    let (mut ok, mut err) = (0, 0);
    for x in grid(-0.5, 1.5, 161) {
        for y in grid(-1.2, 1.0, 161) {
            match knee_5bar_leg::foot_inverse_kinematics(&p, &[x, y], &modes) {
                Ok(q) => {
                    assert!(q.iter().all(|v| v.is_finite()));
                    let r = knee_5bar_leg::closure_residual(&p, &q);
                    assert!(r.iter().all(|v| v.abs() < 1e-9));
                    ok += 1;
                }
                Err(_) => err += 1,
            }
        }
    }
    println!("knee_5bar_leg IK grid: {ok} solved, {err} refused");
    assert!(ok > 100 && err > 100);
}
