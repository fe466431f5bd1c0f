//! The cross-checks of one generated module against the numeric reference at random consistent
//! states (drawn by `crosscheck::StateSampler` on the default assembly branch): every quantity
//! of the generated API compared with its independent numeric value, the mechanical identities
//! checked on the generated values, and the inverse kinematics round trips. Each figure goes
//! into a [`Table`]; the caller prints and asserts it.

use super::adapter::{Generated, Ik};
use super::{RELATIVE, Table};
use crosscheck::{NumericModel, State, StateSampler, normalised_determinant};
use model_kernel::{Branch, ModelError};
use nalgebra::{DMatrix, DVector};

/// Where a chain reaching the IK task point gets its point's Jacobian in the numeric model.
#[derive(Debug, Clone, Copy)]
#[allow(dead_code)]
pub enum ChainPoint {
    /// The task point itself (the chain carrying it).
    Task,
    /// The point pinned to it by closure `l` (its rows of Φ_q; the sign does not change a
    /// 2×2 determinant).
    Closure(usize),
}

/// A 2R chain to the IK task point: its proximal and distal (relative) coordinates.
#[derive(Debug, Clone, Copy)]
pub struct Chain {
    pub proximal: &'static str,
    pub distal: &'static str,
    pub point: ChainPoint,
}

/// The 2R chains to the IK task point of a spec (chain order = `Linkage::pinned_points`).
pub const KNEE_CHAINS: &[Chain] = &[
    Chain {
        proximal: "Q1",
        distal: "Q3",
        point: ChainPoint::Task,
    },
    Chain {
        proximal: "Q2",
        distal: "Q4",
        point: ChainPoint::Closure(0),
    },
];

/// The 2R chains to the IK task point of a spec (chain order = `Linkage::pinned_points`).
pub const KNEE_LEG_CHAINS: &[Chain] = &[
    KNEE_CHAINS[0],
    KNEE_CHAINS[1],
    Chain {
        proximal: "rho1",
        distal: "rho2",
        point: ChainPoint::Closure(1),
    },
];

/// The 2R chains to the IK task point of a spec (chain order = `Linkage::pinned_points`).
pub const PENDULUM_CHAINS: &[Chain] = &[Chain {
    proximal: "q1",
    distal: "q2",
    point: ChainPoint::Task,
}];

/// Residuals and round trips that must stay at rounding level (m or rad).
pub const ROUNDING: f64 = 1e-12;

/// A random vector of `len` entries uniform in ±scale.
fn random(sampler: &mut StateSampler, len: usize, scale: f64) -> DVector<f64> {
    sampler.vector(len, scale)
}

/// The numeric serial measure (sin of the elbow) of each chain and its working mode:
/// det[∂P/∂θ1, ∂P/∂θ2] = r1 r2 sin(elbow), with r2 = |∂P/∂θ2| and r1 = |∂P/∂θ1 − ∂P/∂θ2|.
pub fn chain_measures(num: &NumericModel, task: usize, chains: &[Chain], q: &[f64]) -> Vec<f64> {
    let jt = num.task_jacobian_full(task, q).unwrap();
    let jc = num.closure_jacobian(q).unwrap();
    let dim = num.dim();
    chains
        .iter()
        .map(|c| {
            let (i, j) = (
                num.coordinate_index(c.proximal).unwrap(),
                num.coordinate_index(c.distal).unwrap(),
            );
            let rows = match c.point {
                ChainPoint::Task => jt.rows(0, 2).into_owned(),
                ChainPoint::Closure(l) => jc.rows(l * dim, 2).into_owned(),
            };
            let (a, b) = (rows.column(i).into_owned(), rows.column(j).into_owned());
            let det = a[0] * b[1] - a[1] * b[0];
            det / ((&a - &b).norm() * b.norm())
        })
        .collect()
}

/// Every combination of `k` modes.
pub fn all_modes(k: usize) -> Vec<Vec<Branch>> {
    (0..1usize << k)
        .map(|bits| {
            (0..k)
                .map(|i| {
                    if bits >> i & 1 == 1 {
                        Branch::Negative
                    } else {
                        Branch::Positive
                    }
                })
                .collect()
        })
        .collect()
}

/// The static part: names, sizes, joint limits, parameter values and default modes agree with
/// the spec.
pub fn check_structure(generated: &dyn Generated, num: &NumericModel, table: &mut Table) {
    let name = generated.name();
    assert_eq!(name, num.name, "module name");
    assert_eq!(generated.n(), num.n(), "{name}: N");
    assert_eq!(generated.na(), num.na(), "{name}: NA");
    assert_eq!(generated.nc(), num.nc(), "{name}: NC");
    let coordinates: Vec<String> = generated
        .coordinates()
        .iter()
        .map(|s| s.to_string())
        .collect();
    assert_eq!(coordinates, num.coordinates, "{name}: coordinate order");
    let limits = generated.joint_limits();
    assert_eq!(
        limits.len(),
        num.limits.len(),
        "{name}: JOINT_LIMITS length"
    );
    let (mut values, mut reference) = (Vec::new(), Vec::new());
    for (k, (&(lo, hi), spec)) in limits.iter().zip(&num.limits).enumerate() {
        match *spec {
            Some((min, max)) => {
                values.extend([lo, hi]);
                reference.extend([min, max]);
            }
            None => assert!(
                lo == f64::NEG_INFINITY && hi == f64::INFINITY,
                "{name}: {} has no spec limits, JOINT_LIMITS says ({lo}, {hi})",
                num.coordinates[k]
            ),
        }
    }
    if !values.is_empty() {
        table.compare("joint limits", &values, &reference, 1e-300);
    }
    let mut values = Vec::new();
    let mut reference = Vec::new();
    for (p, v) in generated.parameters() {
        let r = *num
            .parameters
            .get(p)
            .unwrap_or_else(|| panic!("{name}: generated parameter {p} unknown to the spec"));
        values.push(v);
        reference.push(r);
    }
    assert_eq!(
        values.len(),
        num.parameters.len(),
        "{name}: parameter count"
    );
    table.compare("parameter values", &values, &reference, 1e-300);
    assert_eq!(generated.check_params(), Ok(()), "{name}: Params::check");
    let tasks: Vec<String> = generated
        .task_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    let reference: Vec<String> = num.tasks.iter().map(|t| t.0.clone()).collect();
    assert_eq!(tasks, reference, "{name}: task points");
    if generated.nl() == num.closures.len() {
        let modes: Vec<f64> = generated
            .default_assembly()
            .iter()
            .map(|m| m.sign())
            .collect();
        let signs: Vec<f64> = num.closures.iter().map(|c| c.assembly_sign).collect();
        assert_eq!(
            modes, signs,
            "{name}: DEFAULT_ASSEMBLY vs the spec's assembly modes"
        );
    }
    if let Some(ik) = generated.ik() {
        let spec = super::linkage(name);
        let point = &spec.task_points[ik.task];
        assert_eq!(ik.default_modes.len(), ik.chains, "{name}: IK chains");
        if !point.working_modes.is_empty() {
            let modes: Vec<f64> = ik.default_modes.iter().map(|m| m.sign()).collect();
            let signs: Vec<f64> = point.working_modes.iter().map(|m| m.sign()).collect();
            assert_eq!(
                modes, signs,
                "{name}: {} DEFAULT_WORKING_MODES vs the spec's working modes",
                point.name
            );
        }
    }
}

/// Per-loop normalised determinants of the numeric passive blocks (the generated
/// `parallel_measures`), when each loop's passive coordinates are known.
fn numeric_parallel_measures(num: &NumericModel, q: &[f64]) -> Option<Vec<f64>> {
    let dim = num.dim();
    if num.closures.iter().any(|c| c.passive.len() != dim) {
        return None;
    }
    let j = num.closure_jacobian(q).unwrap();
    Some(
        num.closures
            .iter()
            .enumerate()
            .map(|(l, c)| {
                normalised_determinant(&DMatrix::from_fn(dim, dim, |r, k| {
                    j[(l * dim + r, c.passive[k])]
                }))
            })
            .collect(),
    )
}

fn min_eigen_ratio(m: &DMatrix<f64>) -> f64 {
    let e = m.clone().symmetric_eigen().eigenvalues;
    e.min() / e.max()
}

/// The relative defect of the skew symmetry of Ṁ − 2C.
fn skew_defect(mdot: &DMatrix<f64>, c: &DMatrix<f64>) -> f64 {
    let skew = mdot - c * 2.0;
    (&skew + skew.transpose()).amax() / mdot.amax().max(c.amax()).max(1e-300)
}

/// `a` with each revolute coordinate shifted by whole turns to the nearest of `b`'s (for
/// states whose passive angles lie outside the limits, which the sampler leaves on whatever
/// turn Newton reached, while the generated code wraps them around the limits' centre).
pub fn nearest_turn(num: &NumericModel, a: &DVector<f64>, b: &DVector<f64>) -> DVector<f64> {
    let turn = 2.0 * std::f64::consts::PI;
    DVector::from_fn(a.len(), |k, _| {
        if num.prismatic[k] {
            a[k]
        } else {
            a[k] - turn * ((a[k] - b[k]) / turn).round()
        }
    })
}

/// What [`crosscheck`] samples and how it compares coordinates.
#[derive(Debug, Clone, Copy)]
pub struct Options<'a> {
    /// Random consistent states.
    pub states: usize,
    /// The 2R chains to the IK task point (empty without IK).
    pub chains: &'a [Chain],
    /// Compare generated coordinates with the sampler's modulo whole turns (see
    /// [`nearest_turn`]); otherwise exactly, which also checks that the generated angles come
    /// out in the limits' window.
    pub any_turn: bool,
}

/// Compares the generated module with the numeric reference at `options.states` random
/// consistent states.
pub fn crosscheck(
    generated: &dyn Generated,
    num: &NumericModel,
    sampler: &mut StateSampler,
    options: &Options,
    table: &mut Table,
) {
    let Options {
        states, any_turn, ..
    } = *options;
    let turned = |a: DVector<f64>, b: &DVector<f64>| {
        if any_turn {
            nearest_turn(num, &a, b)
        } else {
            a
        }
    };
    let (n, na, nc) = (num.n(), num.na(), num.nc());
    let length = num.length_scale;
    // An IK task point the adapter table leaves out would skip the IK checks silently.
    assert_eq!(
        generated.ik().map_or(0, |ik| ik.chains),
        options.chains.len(),
        "{}: IK chains of the module vs the chain table",
        num.name
    );
    for _ in 0..states {
        let State { q, qd_a, qd } = sampler.state().unwrap();
        let (qs, qds, qas) = (q.as_slice(), qd.as_slice(), qd_a.as_slice());

        // Forward kinematics of the loops, from the sampler's configuration as the guess, and
        // from a perturbed guess (which only Newton solves read).
        let qg = turned(generated.passive_coordinates(&qs[..na], qs).unwrap(), &q);
        table.compare_v("passive coordinates (guess = sampler q)", &qg, &q, 1e-300);
        let mut off = q.clone();
        for k in na..n {
            off[k] += sampler.vector(1, 0.02)[0];
        }
        let qo = turned(
            generated
                .passive_coordinates(&qs[..na], off.as_slice())
                .unwrap(),
            &q,
        );
        table.compare_v("passive coordinates (guess off by 0.02)", &qo, &q, 1e-300);
        if nc > 0 {
            let r = generated.closure_residual(qg.as_slice()).amax();
            table.figure("closure residual at generated q (m)", r, ROUNDING * length);
            let r = generated.closure_residual(qs).amax();
            table.figure("closure residual at sampler q (m)", r, ROUNDING * length);
            // The residual function itself, away from the manifold.
            let mut away = q.clone();
            away += random(sampler, n, 0.3);
            table.compare_v(
                "closure residual off the manifold",
                &generated.closure_residual(away.as_slice()),
                &num.closure_residual(away.as_slice()).unwrap(),
                1e-300,
            );
        }

        // Tree dynamics.
        let m = generated.mass_matrix(qs);
        let m_ref = num.mass_matrix(qs).unwrap();
        table.compare_m("M (tree)", &m, &m_ref, 1e-300);
        let c = generated.coriolis_matrix(qs, qds);
        table.compare_m(
            "C (tree, Christoffel)",
            &c,
            &num.coriolis_matrix(qs, qds).unwrap(),
            1e-300,
        );
        table.compare_v(
            "C qd (tree, vs Lagrange)",
            &(&c * &qd),
            &num.coriolis_vector(qs, qds).unwrap(),
            1e-300,
        );
        let g = generated.gravity_vector(qs);
        table.compare_v("G (tree)", &g, &num.gravity_vector(qs).unwrap(), 1e-300);
        table.compare_s(
            "kinetic energy",
            generated.kinetic_energy(qs, qds),
            num.kinetic_energy(qs, qds).unwrap(),
            1e-300,
        );
        table.compare_s(
            "potential energy",
            generated.potential_energy(qs),
            num.potential_energy(qs).unwrap(),
            1e-300,
        );

        // Closures and the projection.
        if nc > 0 {
            table.compare_m(
                "Phi_q (closure Jacobian)",
                &generated.closure_jacobian(qs),
                &num.closure_jacobian(qs).unwrap(),
                1e-300,
            );
            table.compare_v(
                "Phi_q-dot qd (closure bias)",
                &generated.closure_bias(qs, qds),
                &num.closure_bias(qs, qds).unwrap(),
                1e-300,
            );
        }
        let measures = generated.parallel_measures(qs);
        if let Some(reference) = numeric_parallel_measures(num, qs)
            && measures.len() == reference.len()
        {
            table.compare("parallel measures", measures.as_slice(), &reference, 1e-300);
        }
        let wrong_mode = measures
            .iter()
            .zip(generated.default_assembly())
            .filter(|(v, m)| !m.holds(**v))
            .count();
        table.figure(
            "parallel measure sign != default assembly",
            wrong_mode as f64,
            0.0,
        );
        let s = generated.velocity_map(qs).unwrap();
        table.compare_m("S (velocity map)", &s, &num.projection(qs).unwrap(), 1e-300);
        table.compare_v(
            "qd = S qd_a",
            &generated.full_velocity(qs, qas).unwrap(),
            &qd,
            1e-300,
        );
        let sdot = generated.acceleration_bias(qs, qas).unwrap();
        table.compare_v(
            "Sdot qd_a (acceleration bias)",
            &sdot,
            &num.projection_bias(qs, qas).unwrap(),
            1e-300,
        );

        // Reduced dynamics, inverse and forward dynamics, multipliers.
        let reduced = generated.reduced_dynamics(qs, qas).unwrap();
        let reduced_ref = num.reduced_dynamics(qs, qas).unwrap();
        table.compare_m("M_r", &reduced.mass, &reduced_ref.mass, 1e-300);
        table.compare_v("h_r", &reduced.bias, &reduced_ref.bias, 1e-300);
        table.compare_v("G_r", &reduced.gravity, &reduced_ref.gravity, 1e-300);
        let qdd_a = random(sampler, na, 10.0);
        let tau = generated
            .inverse_dynamics(qs, qas, qdd_a.as_slice())
            .unwrap();
        let tau_ref = num.inverse_dynamics(qs, qas, qdd_a.as_slice()).unwrap();
        table.compare_v("tau (inverse dynamics)", &tau, &tau_ref, 1e-300);
        let tau_scale = reduced_ref
            .gravity
            .amax()
            .max(10.0 * reduced_ref.mass.amax());
        let tau_random = random(sampler, na, tau_scale);
        let qdd_fwd = generated
            .forward_dynamics(qs, qas, tau_random.as_slice())
            .unwrap();
        table.compare_v(
            "qdd_a (forward dynamics)",
            &qdd_fwd,
            &num.forward_dynamics(qs, qas, tau_random.as_slice())
                .unwrap(),
            1e-300,
        );
        if nc > 0 {
            let lambda = generated
                .constraint_forces(qs, qas, qdd_a.as_slice())
                .unwrap();
            let kkt = num.constraint_forces(qs, qas, tau_ref.as_slice()).unwrap();
            table.compare_v("lambda (constraint forces)", &lambda, &kkt.lambda, 1e-300);
        }

        // Task points.
        for (k, t) in generated.task_names().iter().enumerate() {
            let label = |what: &str| format!("{t} {what}");
            table.compare_v(
                &label("position"),
                &generated.task_position(k, qs),
                &num.task_position(k, qs).unwrap(),
                1e-300,
            );
            let j_tree = num.task_jacobian_full(k, qs).unwrap();
            table.compare_m(
                &label("Jacobian (tree)"),
                &generated.task_jacobian_tree(k, qs),
                &j_tree,
                1e-300,
            );
            table.compare_m(
                &label("Jacobian J (actuated)"),
                &generated.task_jacobian(k, qs).unwrap(),
                &num.task_jacobian(k, qs).unwrap(),
                1e-300,
            );
            let jdot = num.task_jdot_qd(k, qs, qas).unwrap();
            table.compare_v(
                &label("Jdot qd_a"),
                &generated.task_jdot_qd(k, qs, qas).unwrap(),
                &jdot,
                1e-300,
            );
            // The tree part Σ ∂²x/∂q∂q q̇q̇ = J̇q̇_a − J_tree Ṡq̇_a.
            let curvature = &jdot - &j_tree * num.projection_bias(qs, qas).unwrap();
            table.compare_v(
                &label("Jdot qd (tree)"),
                &generated.task_bias_tree(k, qs, qds),
                &curvature,
                1e-300,
            );
        }

        // Identities on the generated values.
        table.figure(
            "M symmetry defect",
            (&m - m.transpose()).amax() / m.amax(),
            1e-15,
        );
        assert!(
            m.clone().cholesky().is_some(),
            "{}: M not positive definite at q = {q}",
            num.name
        );
        table.figure_min("M min/max eigenvalue", min_eigen_ratio(&m), 1e-12);
        assert!(
            reduced.mass.clone().cholesky().is_some(),
            "{}: M_r not positive definite at q = {q}",
            num.name
        );
        table.figure_min(
            "M_r min/max eigenvalue",
            min_eigen_ratio(&reduced.mass),
            1e-12,
        );
        let mdot = num.mass_matrix_rate(qs, qds).unwrap();
        table.figure("Mdot - 2C skew defect", skew_defect(&mdot, &c), 1e-12);

        // Power balance at this instant: dE/dt (dual numbers, along the generated q̈) and the
        // generated terms alone, q̇ᵀ(M q̈ + C q̇ + G), against τᵀq̇_a.
        let qdd = &s * &qdd_fwd + &sdot;
        let power = tau_random.dot(&qd_a);
        // The size of the terms before they cancel.
        let (mq, cq) = (&m * &qdd, &c * &qd);
        let scale = ((0..n)
            .map(|i| qd[i].abs() * (mq[i].abs() + cq[i].abs() + g[i].abs()))
            .sum::<f64>()
            + (0..na)
                .map(|k| (tau_random[k] * qd_a[k]).abs())
                .sum::<f64>())
        .max(1e-300);
        let rate = num.energy_rate(qs, qds, qdd.as_slice()).unwrap();
        table.figure(
            "power: dE/dt - tau.qd_a (dE/dt by duals)",
            (rate - power).abs() / scale,
            RELATIVE,
        );
        let generated_rate = qd.dot(&(&m * &qdd + &c * &qd + &g));
        table.figure(
            "power: qd.(M qdd + C qd + G) - tau.qd_a",
            (generated_rate - power).abs() / scale,
            RELATIVE,
        );

        if let Some(ik) = generated.ik() {
            inverse_kinematics(generated, num, &ik, options, sampler, &q, table);
        }
    }
}

/// IK at the state's task point: the matching working modes reproduce the state; every other
/// mode combination closes every chain on the target; FK of each returns the target.
fn inverse_kinematics(
    generated: &dyn Generated,
    num: &NumericModel,
    ik: &Ik,
    options: &Options,
    sampler: &mut StateSampler,
    q: &DVector<f64>,
    table: &mut Table,
) {
    let Options {
        chains, any_turn, ..
    } = *options;
    let qs = q.as_slice();
    assert_eq!(chains.len(), ik.chains, "{}: chain table", num.name);
    let target = generated.task_position(ik.task, qs);
    let reference = chain_measures(num, ik.task, chains, qs);
    let serial = generated.serial_measures(qs);
    table.compare("serial measures", serial.as_slice(), &reference, 1e-300);
    let matching: Vec<Branch> = reference
        .iter()
        .map(|v| {
            Branch::of(*v)
                .unwrap_or_else(|| panic!("{}: numeric serial measure {v} at q = {q}", num.name))
        })
        .collect();
    let mismatched = serial
        .iter()
        .zip(&matching)
        .filter(|(v, m)| !m.holds(**v))
        .count();
    table.figure("serial measure sign != numeric", mismatched as f64, 0.0);

    let q_ik = generated
        .inverse_kinematics(target.as_slice(), &matching)
        .unwrap_or_else(|e| panic!("{}: IK at {target} in {matching:?}: {e:?}", num.name));
    let q_ik = if any_turn {
        nearest_turn(num, &q_ik, q)
    } else {
        q_ik
    };
    table.compare_v("IK coordinates (matching modes)", &q_ik, q, 1e-300);
    for modes in all_modes(ik.chains) {
        let q_m = generated
            .inverse_kinematics(target.as_slice(), &modes)
            .unwrap_or_else(|e| panic!("{}: IK at {target} in {modes:?}: {e:?}", num.name));
        let fk = generated.task_position(ik.task, q_m.as_slice());
        table.figure(
            "IK then FK: |foot - target| (m)",
            (&fk - &target).amax(),
            ROUNDING,
        );
        if num.nc() > 0 {
            table.figure(
                "IK: closure residual (m)",
                generated.closure_residual(q_m.as_slice()).amax(),
                ROUNDING,
            );
        }
        let wrong = generated
            .serial_measures(q_m.as_slice())
            .iter()
            .zip(&modes)
            .filter(|(v, m)| !m.holds(**v))
            .count();
        table.figure("IK: serial measure sign != requested", wrong as f64, 0.0);
    }

    // A random target: either reached (FK returns it) or refused as unreachable.
    let reach = 2.0 * num.length_scale;
    let random_target = sampler.vector(2, reach);
    let modes = &ik.default_modes;
    match generated.inverse_kinematics(random_target.as_slice(), modes) {
        Ok(q_r) => {
            assert!(q_r.iter().all(|v| v.is_finite()));
            let fk = generated.task_position(ik.task, q_r.as_slice());
            table.figure(
                "IK then FK: |foot - target| (m)",
                (&fk - &random_target).amax(),
                ROUNDING,
            );
            if num.nc() > 0 {
                table.figure(
                    "IK: closure residual (m)",
                    generated.closure_residual(q_r.as_slice()).amax(),
                    ROUNDING,
                );
            }
        }
        Err(ModelError::Unreachable { measure }) => {
            assert!(measure < 0.0, "{}: unreachable measure {measure}", num.name)
        }
        Err(e) => panic!("{}: IK at random target {random_target}: {e:?}", num.name),
    }
}

/// Every assembly mode combination from a sampled state: a closed configuration whose
/// parallel measures have the requested signs, or a clear error. Returns how many solutions
/// came out in a mode other than the one requested (recorded as a figure unless
/// `known_to_ignore_modes`, a reported generator bug, so the caller can check it both ways).
pub fn assembly_modes(
    generated: &dyn Generated,
    num: &NumericModel,
    sampler: &mut StateSampler,
    states: usize,
    known_to_ignore_modes: bool,
    table: &mut Table,
) -> usize {
    let na = generated.na();
    let length = num.length_scale;
    let mut wrong_modes = 0;
    for _ in 0..states {
        let q = sampler.configuration().unwrap();
        let qs = q.as_slice();
        for modes in all_modes(generated.nl()) {
            match generated.passive_coordinates_in(&qs[..na], qs, &modes) {
                Ok(qm) => {
                    table.figure(
                        "other modes: closure residual (m)",
                        generated.closure_residual(qm.as_slice()).amax(),
                        ROUNDING * length,
                    );
                    let wrong = generated
                        .parallel_measures(qm.as_slice())
                        .iter()
                        .zip(&modes)
                        .filter(|(v, m)| !m.holds(**v))
                        .count();
                    wrong_modes += wrong;
                    if !known_to_ignore_modes {
                        table.figure("other modes: parallel sign != requested", wrong as f64, 0.0);
                    }
                }
                Err(ModelError::Unreachable { measure }) => assert!(measure < 0.0),
                Err(ModelError::Singular { .. }) | Err(ModelError::NotConverged { .. }) => {}
                // Newton from the sampler's configuration stays in its branch: asking for the
                // other one is refused rather than answered with the wrong branch.
                Err(ModelError::WrongAssembly { .. }) => {}
                Err(e) => panic!("{}: modes {modes:?}: {e:?}", generated.name()),
            }
        }
    }
    wrong_modes
}
