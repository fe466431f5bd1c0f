//! The model adapters: the generated modules agree with the independent numeric Lagrangian
//! behind the same trait (every call the controller, simulator and set-up use, and the modes
//! each reads from the spec), the joint limits the runtime enforces are the spec's, the knee
//! load share does what it says, and the set-up finds the placement the geometry analysis found.

use generated::{knee_5bar as dev, knee_5bar_leg as leg};
use runtime::knee_joint::{heel_force, knee_torque_actuated, locked_knee_share};
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::model::numeric::{NumericDevice, NumericLeg};
use runtime::model::{Branch, HIP_Y_M, LegPlacement, Mechanism};
use runtime::patient::PatientSpec;
use runtime::reference::heel_motion;
use runtime::routine::TherapySettings;
use runtime::safety::SafetyLimits;
use runtime::setup::{SetupTargets, choose_placement, device_within_limits};

fn leg(height: f64, mass: f64, x: f64) -> leg::Params {
    let p = PatientSpec::new(height, mass).build().unwrap();
    leg::Params::for_patient(&p, x, HIP_Y_M)
}

/// Heel targets along both routines of the default patient (SLR hip 0–60° with the knee at 5°,
/// heel slide 20–120°).
fn heel_targets(p: &leg::Params) -> Vec<[f64; 2]> {
    let geometry = runtime::patient::LegGeometry::new(p.thigh_length, p.shank_length).unwrap();
    let mut out = Vec::new();
    for deg in (0..=60).step_by(15) {
        let rho = [
            std::f64::consts::PI - f64::from(deg).to_radians(),
            5f64.to_radians(),
        ];
        out.push(
            heel_motion(
                p.hip(),
                p.thigh_length,
                p.shank_length,
                rho,
                [0.0; 2],
                [0.0; 2],
            )
            .0,
        );
    }
    for deg in (20..=120).step_by(25) {
        let k = f64::from(deg).to_radians();
        let phi = runtime::routine::heel_slide_hip_flexion(&geometry, k);
        let rho = [std::f64::consts::PI - phi, k];
        out.push(
            heel_motion(
                p.hip(),
                p.thigh_length,
                p.shank_length,
                rho,
                [0.0; 2],
                [0.0; 2],
            )
            .0,
        );
    }
    out
}

fn close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        let scale = 1.0 + x.abs().max(y.abs());
        assert!((x - y).abs() <= tol * scale, "{what}[{i}]: {x} vs {y}");
    }
}

#[test]
fn generated_leg_model_agrees_with_the_numeric_lagrangian() {
    for (h, m) in [(1.40, 43.0), (1.70, 65.0), (1.90, 80.0)] {
        let p = leg(h, m, 0.58);
        let g = GeneratedLeg::new(p).unwrap();
        let n = NumericLeg::new(p).unwrap();
        // The modes: the generated module's constants, the spec's as the numeric model read it.
        let modes = g.working_modes();
        assert_eq!(modes, n.working_modes());
        assert_eq!(
            modes,
            [Branch::Negative, Branch::Positive, Branch::Positive]
        );
        assert_eq!(leg::DEFAULT_ASSEMBLY, [Branch::Negative, Branch::Positive]);
        let mut names_g: Vec<_> = g.parameters();
        let mut names_n: Vec<_> = n.parameters();
        names_g.sort_by(|a, b| a.0.cmp(&b.0));
        names_n.sort_by(|a, b| a.0.cmp(&b.0));
        assert_eq!(names_g.len(), names_n.len());
        for (a, b) in names_g.iter().zip(&names_n) {
            assert_eq!(a.0, b.0);
            assert!((a.1 - b.1).abs() < 1e-12, "{} {} {}", a.0, a.1, b.1);
        }
        for target in heel_targets(&p) {
            let Ok(q) = g.foot_inverse_kinematics(&target, &modes) else {
                continue;
            };
            let qn = n.foot_inverse_kinematics(&target, &modes).unwrap();
            close(&q, &qn, 1e-10, "ik");
            close(&g.closure_residual(&q), &[0.0; 4], 1e-12, "residual");
            let qa = [q[0], q[1]];
            let guess = [
                q[0],
                q[1],
                q[2] + 0.05,
                q[3] - 0.05,
                q[4] + 0.05,
                q[5] + 0.02,
            ];
            close(
                &g.passive_coordinates(&qa, &guess).unwrap(),
                &q,
                1e-10,
                "passive",
            );
            close(
                &n.passive_coordinates(&qa, &guess).unwrap(),
                &q,
                1e-9,
                "passive numeric",
            );
            let qd = [0.2, -0.35];
            let qdd = [0.5, 0.25];
            let rg = g.reduced_dynamics(&q, &qd).unwrap();
            let rn = n.reduced_dynamics(&q, &qd).unwrap();
            close(rg.mass.as_flattened(), rn.mass.as_flattened(), 1e-8, "M_r");
            close(&rg.bias, &rn.bias, 1e-8, "h_r");
            close(&rg.gravity, &rn.gravity, 1e-8, "G_r");
            let tg = g.inverse_dynamics(&q, &qd, &qdd).unwrap();
            close(
                &tg,
                &n.inverse_dynamics(&q, &qd, &qdd).unwrap(),
                1e-8,
                "tau",
            );
            close(&g.forward_dynamics(&q, &qd, &tg).unwrap(), &qdd, 1e-8, "fd");
            close(
                &g.constraint_forces(&q, &qd, &qdd).unwrap(),
                &n.constraint_forces(&q, &qd, &qdd).unwrap(),
                1e-7,
                "lambda",
            );
            close(
                g.foot_jacobian(&q).unwrap().as_flattened(),
                n.foot_jacobian(&q).unwrap().as_flattened(),
                1e-9,
                "J",
            );
            close(
                &g.foot_jdot_qd(&q, &qd).unwrap(),
                &n.foot_jdot_qd(&q, &qd).unwrap(),
                1e-8,
                "Jdot qd",
            );
            close(
                &g.serial_measures(&q),
                &n.serial_measures(&q),
                1e-12,
                "serial",
            );
            close(
                &g.parallel_measures(&q),
                &n.parallel_measures(&q),
                1e-10,
                "parallel",
            );
            let full = g.full_velocity(&q, &qd).unwrap();
            close(
                &[g.kinetic_energy(&q, &full), g.potential_energy(&q)],
                &[n.kinetic_energy(&q, &full), n.potential_energy(&q)],
                1e-9,
                "energy",
            );
            close(&g.foot_position(&q), &target, 1e-12, "foot");
        }
    }
}

#[test]
fn generated_device_model_agrees_with_the_numeric_lagrangian() {
    let g = GeneratedDevice::new();
    let n = NumericDevice::new().unwrap();
    let modes = g.working_modes();
    assert_eq!(modes, n.working_modes());
    assert_eq!(modes, [Branch::Negative, Branch::Positive]);
    assert_eq!(dev::DEFAULT_ASSEMBLY, [Branch::Negative]);
    let p = leg(1.70, 65.0, 0.58);
    for target in heel_targets(&p) {
        let q = g.foot_inverse_kinematics(&target, &modes).unwrap();
        close(
            &q,
            &n.foot_inverse_kinematics(&target, &modes).unwrap(),
            1e-10,
            "ik",
        );
        let qd = [-0.3, 0.5];
        let qdd = [1.0, -2.0];
        close(
            &g.inverse_dynamics(&q, &qd, &qdd).unwrap(),
            &n.inverse_dynamics(&q, &qd, &qdd).unwrap(),
            1e-9,
            "tau",
        );
        close(
            &g.parallel_measures(&q),
            &n.parallel_measures(&q),
            1e-10,
            "parallel",
        );
    }
}

#[test]
fn the_heel_force_follows_from_the_device_alone() {
    // λ_heel = J⁻ᵀ (τ_a − ID_device): what the controller's force estimate relies on.
    let p = leg(1.70, 65.0, 0.58);
    let g = GeneratedLeg::new(p).unwrap();
    let d = GeneratedDevice::new();
    for target in heel_targets(&p) {
        let q = g
            .foot_inverse_kinematics(&target, &g.working_modes())
            .unwrap();
        let (qd, qdd) = ([0.1, -0.2], [0.3, 0.4]);
        let tau = g.inverse_dynamics(&q, &qd, &qdd).unwrap();
        let qdev = [q[0], q[1], q[2], q[3]];
        let tau_dev = d.inverse_dynamics(&qdev, &qd, &qdd).unwrap();
        let j = d.foot_jacobian(&qdev).unwrap();
        let diff = [tau[0] - tau_dev[0], tau[1] - tau_dev[1]];
        let f = runtime::model::linalg::solve2_transposed(&j, &diff).unwrap();
        let lambda = g.constraint_forces(&q, &qd, &qdd).unwrap();
        // Nothing here is pinned: both sides come from the specs at build time. They agree
        // only while knee_5bar_leg.toml adds the leg to knee_5bar.toml's device without
        // changing it (no mass or length of L1–L4 overridden) and `heel` pins L3's tip.
        close(
            &f,
            &[lambda[2], lambda[3]],
            1e-8,
            &format!(
                "heel force at {target:?} from the device alone (knee_5bar.toml) vs the leg \
                 model's λ_heel (knee_5bar_leg.toml, patient 1.70 m, 65 kg): does the leg spec \
                 change a device value?"
            ),
        );
    }
}

#[test]
fn a_free_knee_near_extension_needs_a_huge_heel_thrust_and_the_locked_share_removes_it() {
    // The finding behind knee_joint: the straight-leg raise's start pose (hip 0°, knee 5°).
    let p = leg(1.70, 65.0, 0.58);
    let g = GeneratedLeg::new(p).unwrap();
    let rho = [std::f64::consts::PI, 5f64.to_radians()];
    let heel = heel_motion(
        p.hip(),
        p.thigh_length,
        p.shank_length,
        rho,
        [0.0; 2],
        [0.0; 2],
    )
    .0;
    let q = g
        .foot_inverse_kinematics(&heel, &g.working_modes())
        .unwrap();
    let zero = [0.0; 2];
    let free = heel_force(&g, &q, &zero, &zero, 0.0).unwrap();
    let tau_free = g.inverse_dynamics(&q, &zero, &zero).unwrap();
    assert!(free[0].hypot(free[1]) > 450.0, "{free:?}");
    assert!(
        tau_free[0].abs().max(tau_free[1].abs()) > 200.0,
        "{tau_free:?}"
    );
    let share = locked_knee_share(&g, &q, &zero, &zero).unwrap();
    let locked = heel_force(&g, &q, &zero, &zero, share).unwrap();
    let axis = [heel[0] - p.hip()[0], heel[1] - p.hip()[1]];
    let along = (locked[0] * axis[0] + locked[1] * axis[1]) / axis[0].hypot(axis[1]);
    assert!(along.abs() < 1e-6, "{along}");
    // Left: the leg's weight share at the heel (≈ 42 N for this patient), nearly vertical.
    assert!(
        (30.0..60.0).contains(&locked[1]) && locked[0].abs() < 10.0,
        "{locked:?}"
    );
    assert!((5.0..20.0).contains(&share.abs()), "{share}");
    // With the knee carrying `share`, the actuators need far less.
    let k = knee_torque_actuated(&g, &q, share).unwrap();
    let tau = [tau_free[0] - k[0], tau_free[1] - k[1]];
    assert!(tau[0].abs().max(tau[1].abs()) < 60.0, "{tau:?}");
}

#[test]
fn the_joint_limits_the_runtime_enforces_are_the_specs() {
    let linkage =
        model_spec::load(&model_spec::shipped_specs_dir().join("knee_5bar_leg.toml")).unwrap();
    let spec: Vec<(f64, f64)> = linkage
        .coordinates()
        .iter()
        .map(|c| linkage.joints[c.joint].limits.unwrap())
        .collect();
    // The supervisor's device limits; the device model (the workspace outline) has the same.
    let limits = SafetyLimits::for_session(&TherapySettings::heel_slide(120.0), 1e-3);
    assert_eq!(limits.joint_limits.as_slice(), &spec[..4]);
    assert_eq!(dev::JOINT_LIMITS.as_slice(), &spec[..4]);
    // The set-up's (and the session's limit crossings'): each edge in, just past it out.
    let inside: Vec<f64> = spec.iter().map(|(lo, hi)| 0.5 * (lo + hi)).collect();
    for (i, (lo, hi)) in spec.iter().enumerate().take(4) {
        for (edge, past) in [(*lo, lo - 1e-9), (*hi, hi + 1e-9)] {
            let mut q = inside.clone();
            q[i] = edge;
            assert!(
                device_within_limits(&q),
                "{}: {edge}",
                linkage.coordinates()[i].name
            );
            q[i] = past;
            assert!(
                !device_within_limits(&q),
                "{}: {past}",
                linkage.coordinates()[i].name
            );
        }
    }
    // ρ1 and ρ2 are the patient's: the session's range of motion limits them, not these.
    let mut q = inside;
    q[4] = spec[4].1 + 1.0;
    assert!(device_within_limits(&q));
}

#[test]
fn setup_places_the_default_patient_where_the_geometry_analysis_did() {
    let p = leg(1.70, 65.0, 0.0);
    let s = choose_placement(&p, &SetupTargets::default(), GeneratedLeg::new).unwrap();
    println!("{s:#?}");
    // knee_5bar_leg.toml's default x is the geometry analysis's placement of this patient.
    let spec = model_spec::load(&model_spec::shipped_specs_dir().join("knee_5bar_leg.toml"))
        .unwrap()
        .parameter_values(&Default::default())
        .unwrap();
    assert!(
        (s.x_m - spec["x"]).abs() < 0.03,
        "placement x = {} m, knee_5bar_leg.toml's default x = {} m (tests/tests/device_geometry.rs \
         chose it): a change of knee_5bar.toml's L1–L5 or joint limits moves both",
        s.x_m,
        spec["x"]
    );
    assert!(s.margin >= 0.3);
    assert!(s.reachable.slr_hip_max_deg >= 60.0);
    assert!(s.reachable.heel_slide_knee_max_deg >= 120.0);
    // The numeric model agrees on the placement.
    let n = choose_placement(&p, &SetupTargets::default(), NumericLeg::new).unwrap();
    assert!((n.x_m - s.x_m).abs() < 1e-9 && (n.margin - s.margin).abs() < 1e-9);
    for h in [1.40, 1.90] {
        let p = leg(h, 22.0 * h * h, 0.0);
        let s = choose_placement(&p, &SetupTargets::default(), GeneratedLeg::new).unwrap();
        println!("{h}: {s:?}");
        assert!(s.margin >= 0.3, "{h}: {}", s.margin);
    }
}

/// The `*_at` calls read one configuration's state and give exactly the calls at q (generated:
/// the fused `<name>_at` functions; numeric: the defaults), and a device state made from the leg
/// model's sines and cosines is the device model's own.
#[test]
fn calls_at_a_configurations_state_are_the_calls_at_q() {
    let p = leg(1.70, 65.0, 0.5815);
    let g = GeneratedLeg::new(p).unwrap();
    let d = GeneratedDevice::new();
    let n = NumericLeg::new(p).unwrap();
    let (qd, qdd) = ([0.1, -0.2], [0.3, 0.4]);
    for heel in heel_targets(&p) {
        let q = g
            .foot_inverse_kinematics(&heel, &g.working_modes())
            .unwrap();
        let kin = g.kinematics(&q).unwrap();
        assert_eq!(g.velocity_map_at(&kin), g.velocity_map(&q));
        assert_eq!(g.full_velocity_at(&kin, &qd), g.full_velocity(&q, &qd));
        assert_eq!(
            g.reduced_dynamics_at(&kin, &qd),
            g.reduced_dynamics(&q, &qd)
        );
        assert_eq!(
            g.inverse_dynamics_at(&kin, &qd, &qdd),
            g.inverse_dynamics(&q, &qd, &qdd)
        );
        assert_eq!(
            g.forward_dynamics_at(&kin, &qd, &qdd),
            g.forward_dynamics(&q, &qd, &qdd)
        );
        assert_eq!(
            g.constraint_forces_at(&kin, &qd, &qdd),
            g.constraint_forces(&q, &qd, &qdd)
        );
        assert_eq!(g.foot_jacobian_at(&kin), g.foot_jacobian(&q));
        assert_eq!(g.foot_jdot_qd_at(&kin, &qd), g.foot_jdot_qd(&q, &qd));
        assert_eq!(g.serial_measures_at(&kin), g.serial_measures(&q));
        assert_eq!(g.parallel_measures_at(&kin), g.parallel_measures(&q));

        let q4 = [q[0], q[1], q[2], q[3]];
        let (sin, cos) = runtime::model::Configuration::sin_cos(&kin).unwrap();
        let first = |v: &[f64; 6]| [v[0], v[1], v[2], v[3]];
        let from_leg = d.kinematics_from(&q4, &first(sin), &first(cos)).unwrap();
        assert_eq!(from_leg, d.kinematics(&q4).unwrap());
        assert_eq!(
            d.inverse_dynamics_at(&from_leg, &qd, &qdd),
            d.inverse_dynamics(&q4, &qd, &qdd)
        );
        assert_eq!(d.foot_jacobian_at(&from_leg), d.foot_jacobian(&q4));

        let nk = n.kinematics(&q).unwrap();
        assert_eq!(
            n.inverse_dynamics_at(&nk, &qd, &qdd),
            n.inverse_dynamics(&q, &qd, &qdd)
        );
        assert_eq!(n.foot_jacobian_at(&nk), n.foot_jacobian(&q));
    }
    let bad = [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(g.kinematics(&bad).is_err() && n.kinematics(&bad).is_err());
}
