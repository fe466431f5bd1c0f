//! The simulated plant against the model it is built on: its accelerations are the generated
//! forward dynamics under the spring and knee torques; its energy changes exactly by the power
//! the motors put in minus what the motor damping and the knee dissipate; and the same plant on
//! the independent numeric Lagrangian follows the same motion.

use generated::knee_5bar_leg as leg;
use runtime::knee_joint::{KneeJoint, knee_torque_actuated};
use runtime::model::generated::GeneratedLeg;
use runtime::model::numeric::NumericLeg;
use runtime::model::{HIP_Y_M, LegModel, LegPlacement, Mechanism};
use runtime::patient::PatientSpec;
use runtime::reference::heel_motion;
use runtime::sea::SeaParameters;
use runtime::sim::plant::{Plant, PlantState};

fn leg() -> leg::Params {
    let p = PatientSpec::new(1.70, 65.0).build().unwrap();
    leg::Params::for_patient(&p, 0.58, HIP_Y_M)
}

/// A heel-slide pose (knee 60°) and the motor angles that put `preload` on the springs.
fn start<M: LegModel>(model: &M, preload: [f64; 2]) -> (PlantState, [f64; 6]) {
    let p = *model.leg_parameters();
    let geometry = runtime::patient::LegGeometry::new(p.thigh_length, p.shank_length).unwrap();
    let k = 60f64.to_radians();
    let phi = runtime::routine::heel_slide_hip_flexion(&geometry, k);
    let rho = [std::f64::consts::PI - phi, k];
    let heel = heel_motion(
        model.hip(),
        p.thigh_length,
        p.shank_length,
        rho,
        [0.0; 2],
        [0.0; 2],
    )
    .0;
    let q = model
        .foot_inverse_kinematics(&heel, &model.working_modes())
        .unwrap();
    let sea = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    let state = PlantState {
        qa: [q[0], q[1]],
        qd_a: [0.05, -0.08],
        theta: std::array::from_fn(|i| q[i] + preload[i] / sea.stiffness),
        theta_dot: [0.0; 2],
    };
    (state, q)
}

#[test]
fn plant_accelerations_are_the_generated_forward_dynamics() {
    let model = GeneratedLeg::new(leg()).unwrap();
    let sea = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    let knee = KneeJoint::locked(55f64.to_radians());
    let (state, q) = start(&model, [20.0, 50.0]);
    let plant = Plant::new(model, [sea; 2], knee, state, q).unwrap();
    let s = plant.sample().unwrap();
    let qd = model.full_velocity(&s.q, &state.qd_a).unwrap();
    let tau_k = knee.torque(s.q[5], qd[5]);
    let k = knee_torque_actuated(&model, &s.q, tau_k).unwrap();
    let tau = [s.tau_link[0] + k[0], s.tau_link[1] + k[1]];
    let qdd = model.forward_dynamics(&s.q, &state.qd_a, &tau).unwrap();
    assert!((qdd[0] - s.qdd_a[0]).abs() < 1e-12 && (qdd[1] - s.qdd_a[1]).abs() < 1e-12);
    assert!((s.tau_link[0] - 20.0).abs() < 1e-9 && (s.tau_link[1] - 50.0).abs() < 1e-9);
    assert!((s.knee_torque - tau_k).abs() < 1e-12 && tau_k.abs() > 1.0);
    let r = model.closure_residual(&s.q);
    assert!(r.iter().all(|v| v.abs() < 1e-12), "{r:?}");
}

#[test]
fn plant_energy_changes_by_the_power_put_in() {
    // Constant motor torques (not holding the leg: it moves), a held knee with damping; 0.5 s
    // at 2 kHz. E(t) − E(0) = ∫ (Σ (τ_m − D θ̇) θ̇ − C ρ̇2²) dt, integrated by Simpson's rule
    // over the plant's own samples.
    let model = GeneratedLeg::new(leg()).unwrap();
    let sea = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    let knee = KneeJoint::locked(58f64.to_radians());
    let (state, q) = start(&model, [25.0, 60.0]);
    let mut plant = Plant::new(model, [sea; 2], knee, state, q).unwrap();
    plant.set_motor_torque([30.0, 45.0]).unwrap();
    let dt = 5e-4;
    let mut samples = vec![plant.sample().unwrap()];
    for _ in 0..1000 {
        plant.step(dt).unwrap();
        samples.push(plant.sample().unwrap());
    }
    let rate: Vec<f64> = samples.iter().map(|s| s.power_in - s.dissipation).collect();
    let mut work = 0.0;
    for i in (0..rate.len() - 2).step_by(2) {
        work += dt / 3.0 * (rate[i] + 4.0 * rate[i + 1] + rate[i + 2]);
    }
    let change = samples.last().unwrap().energy - samples[0].energy;
    let motion: f64 = samples
        .iter()
        .map(|s| (s.q[0] - samples[0].q[0]).abs())
        .fold(0.0, f64::max);
    println!("ΔE = {change:.9} J, ∫P = {work:.9} J, Q1 moved {motion:.4} rad");
    assert!(motion > 1e-3, "the plant should move");
    assert!(
        change.abs() > 0.1,
        "the test needs energy to flow: {change}"
    );
    assert!(
        (change - work).abs() < 1e-6 * change.abs().max(1.0),
        "{change} vs {work}"
    );
}

#[test]
fn the_plant_on_the_numeric_lagrangian_follows_the_same_motion() {
    let sea = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    let knee = KneeJoint::relaxed();
    let g = GeneratedLeg::new(leg()).unwrap();
    let n = NumericLeg::new(leg()).unwrap();
    let (state, q) = start(&g, [25.0, 55.0]);
    let mut pg = Plant::new(g, [sea; 2], knee, state, q).unwrap();
    let mut pn = Plant::new(n, [sea; 2], knee, state, q).unwrap();
    for p in [&mut pg as &mut dyn Steppable, &mut pn] {
        p.torque([28.0, 52.0]);
    }
    for _ in 0..200 {
        pg.step(5e-4).unwrap();
        pn.step(5e-4).unwrap();
    }
    let (a, b) = (pg.sample().unwrap(), pn.sample().unwrap());
    for i in 0..6 {
        assert!(
            (a.q[i] - b.q[i]).abs() < 1e-9,
            "q{i}: {} vs {}",
            a.q[i],
            b.q[i]
        );
    }
    for i in 0..2 {
        assert!((a.qd[i] - b.qd[i]).abs() < 1e-8, "qd{i}");
        assert!((a.theta[i] - b.theta[i]).abs() < 1e-10, "theta{i}");
    }
    assert!((a.heel_force[0] - b.heel_force[0]).abs() < 1e-5);
    assert!((a.energy - b.energy).abs() < 1e-7);
    assert!((a.q[0] - q[0]).abs() > 1e-4, "it should have moved");
}

/// Sets the motor torque on either plant.
trait Steppable {
    fn torque(&mut self, t: [f64; 2]);
}

impl<M: LegModel> Steppable for Plant<M> {
    fn torque(&mut self, t: [f64; 2]) {
        self.set_motor_torque(t).unwrap();
    }
}
