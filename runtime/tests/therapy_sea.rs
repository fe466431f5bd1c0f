//! The SEA torque loop in closed loop with the simulated actuator: step responses against the
//! designed second order, disturbance rejection, link-motion feedforward, saturation without
//! wind-up, and rejection of non-finite input.

use runtime::sea::{
    LinkMotion, SeaError, SeaParameters, SeaPlant, SeaSensors, SeaState, TorqueController,
    TorqueDemand, TorqueLoopDesign,
};

const CONTROL_DT: f64 = 1e-3;
const PLANT_SUBSTEPS: usize = 10;

struct Trace {
    t: Vec<f64>,
    spring_torque: Vec<f64>,
    /// The controller's output (before the drive's own clamp).
    motor_torque: Vec<f64>,
    saturated: Vec<bool>,
}

/// Runs controller (1 kHz, zero-order hold) and plant (10 RK4 sub-steps per control step).
fn simulate(
    params: SeaParameters,
    design: TorqueLoopDesign,
    duration: f64,
    demand: impl Fn(f64) -> TorqueDemand,
    link: impl Fn(f64) -> LinkMotion,
    disturbance: f64,
) -> Trace {
    simulate_with_controller_limit(
        params,
        params.max_torque,
        design,
        duration,
        demand,
        link,
        disturbance,
    )
}

/// As [`simulate`], but the controller believes the drive limit is `controller_limit` while the
/// drive clamps at the real one: with a huge belief, the controller's anti-windup never acts.
fn simulate_with_controller_limit(
    params: SeaParameters,
    controller_limit: f64,
    design: TorqueLoopDesign,
    duration: f64,
    demand: impl Fn(f64) -> TorqueDemand,
    link: impl Fn(f64) -> LinkMotion,
    disturbance: f64,
) -> Trace {
    let mut plant = SeaPlant::new(params, SeaState::default()).unwrap();
    let believed = SeaParameters {
        max_torque: controller_limit,
        ..params
    };
    let mut ctrl = TorqueController::new(&believed, design).unwrap();
    let steps = (duration / CONTROL_DT).round() as usize;
    let mut trace = Trace {
        t: Vec::with_capacity(steps),
        spring_torque: Vec::with_capacity(steps),
        motor_torque: Vec::with_capacity(steps),
        saturated: Vec::with_capacity(steps),
    };
    for i in 0..steps {
        let t = i as f64 * CONTROL_DT;
        let q = link(t);
        let state = plant.state();
        let sensors = SeaSensors {
            motor_angle: state.motor_angle,
            motor_velocity: state.motor_velocity,
            link_angle: q.angle,
            link_velocity: q.velocity,
        };
        let cmd = ctrl.step(demand(t), &sensors, CONTROL_DT).unwrap();
        trace.t.push(t);
        trace.spring_torque.push(plant.spring_torque(q.angle));
        let applied = cmd
            .motor_torque
            .clamp(-params.max_torque, params.max_torque);
        trace.motor_torque.push(applied);
        trace.saturated.push(cmd.saturated);
        let h = CONTROL_DT / PLANT_SUBSTEPS as f64;
        for k in 0..PLANT_SUBSTEPS {
            let tk = t + k as f64 * h;
            plant.step(applied + disturbance, link(tk), h).unwrap();
        }
    }
    trace
}

fn locked(_: f64) -> LinkMotion {
    LinkMotion::default()
}

fn constant(torque: f64) -> impl Fn(f64) -> TorqueDemand {
    move |_| TorqueDemand {
        link_torque: torque,
        link_acceleration: 0.0,
    }
}

/// First time after which the torque stays within `band` of `target`.
fn settling_time(trace: &Trace, from: f64, target: f64, band: f64) -> f64 {
    let mut settled_at = f64::NAN;
    for (t, tau) in trace.t.iter().zip(&trace.spring_torque) {
        if *t < from {
            continue;
        }
        if (tau - target).abs() > band {
            settled_at = f64::NAN;
        } else if settled_at.is_nan() {
            settled_at = *t;
        }
    }
    settled_at - from
}

#[test]
fn step_response_follows_the_designed_critically_damped_loop() {
    let params = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    let design = TorqueLoopDesign::critically_damped_at_natural_frequency(&params);
    let w = design.natural_frequency;
    let step = 30.0;
    let trace = simulate(params, design, 2.0, constant(step), locked, 0.0);
    let mut worst: f64 = 0.0;
    for (t, tau) in trace.t.iter().zip(&trace.spring_torque) {
        let ideal = step * (1.0 - (-w * t).exp() * (1.0 + w * t));
        worst = worst.max((tau - ideal).abs());
    }
    assert!(
        worst < 0.01 * step,
        "largest deviation from the design {worst} N·m"
    );
    let peak = trace.spring_torque.iter().copied().fold(f64::MIN, f64::max);
    assert!(
        peak < step * 1.01,
        "overshoot {:.2} %",
        100.0 * (peak / step - 1.0)
    );
    let ts = settling_time(&trace, 0.0, step, 0.02 * step);
    // The 2 % settling time of ω²/(s + ω)² is 5.83/ω.
    assert!(
        (ts - 5.83 / w).abs() < 0.05,
        "settled in {ts} s, designed {} s",
        5.83 / w
    );
    let last = *trace.spring_torque.last().unwrap();
    assert!((last - step).abs() < 1e-4 * step, "{last}");
    assert!(trace.saturated.iter().all(|s| !s));
}

#[test]
fn underdamped_design_overshoots_as_designed() {
    let params = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    let zeta: f64 = 0.5;
    let design = TorqueLoopDesign {
        natural_frequency: 0.6 * params.natural_frequency(),
        damping_ratio: zeta,
    };
    let step = 20.0;
    let trace = simulate(params, design, 3.0, constant(step), locked, 0.0);
    let peak = trace.spring_torque.iter().copied().fold(f64::MIN, f64::max);
    let overshoot = peak / step - 1.0;
    let designed = (-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp();
    assert!(
        (overshoot - designed).abs() < 0.01,
        "overshoot {overshoot:.4}, designed {designed:.4}"
    );
    assert!((trace.spring_torque.last().unwrap() - step).abs() < 1e-3 * step);
}

#[test]
fn the_integrator_removes_a_constant_disturbance() {
    let params = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    for fraction in [1.0, 0.3] {
        // At 0.3 ω_n the proportional gain is negative; the loop must still converge.
        let design = TorqueLoopDesign {
            natural_frequency: fraction * params.natural_frequency(),
            damping_ratio: 1.0,
        };
        let trace = simulate(params, design, 8.0, constant(25.0), locked, -8.0);
        let last = *trace.spring_torque.last().unwrap();
        assert!((last - 25.0).abs() < 1e-3, "ω fraction {fraction}: {last}");
    }
}

#[test]
fn link_motion_feedforward_keeps_the_torque_while_the_link_moves() {
    let params = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    let design = TorqueLoopDesign::critically_damped_at_natural_frequency(&params);
    // A therapy-like motion of the link: ±0.6 rad at 0.4 rad/s.
    let (amp, w) = (0.6, 0.4);
    let link = move |t: f64| LinkMotion {
        angle: amp * (w * t).sin(),
        velocity: amp * w * (w * t).cos(),
        acceleration: -amp * w * w * (w * t).sin(),
    };
    let with_ff = move |t: f64| TorqueDemand {
        link_torque: 20.0,
        link_acceleration: link(t).acceleration,
    };
    let trace = simulate(params, design, 20.0, with_ff, link, 0.0);
    let worst_ff = trace
        .t
        .iter()
        .zip(&trace.spring_torque)
        .filter(|(t, _)| **t > 2.0)
        .map(|(_, tau)| (tau - 20.0).abs())
        .fold(0.0, f64::max);
    let trace = simulate(params, design, 20.0, constant(20.0), link, 0.0);
    let worst_plain = trace
        .t
        .iter()
        .zip(&trace.spring_torque)
        .filter(|(t, _)| **t > 2.0)
        .map(|(_, tau)| (tau - 20.0).abs())
        .fold(0.0, f64::max);
    assert!(
        worst_ff < 1e-3,
        "with the acceleration feedforward: {worst_ff} N·m"
    );
    assert!(worst_plain > 2.0 * worst_ff, "{worst_plain} vs {worst_ff}");
}

#[test]
fn saturation_holds_and_does_not_wind_up() {
    let params = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    let design = TorqueLoopDesign::critically_damped_at_natural_frequency(&params);
    let drop_at = 1.5;
    let demand = move |t: f64| TorqueDemand {
        link_torque: if t < drop_at { 400.0 } else { 30.0 },
        link_acceleration: 0.0,
    };
    let trace = simulate(params, design, 4.0, demand, locked, 0.0);
    assert!(
        trace
            .motor_torque
            .iter()
            .all(|m| m.abs() <= params.max_torque)
    );
    let saturated_time = trace.saturated.iter().filter(|s| **s).count() as f64 * CONTROL_DT;
    assert!(saturated_time > 1.0, "{saturated_time} s saturated");
    assert!(
        trace
            .t
            .iter()
            .zip(&trace.motor_torque)
            .any(|(t, m)| *t < drop_at && *m == params.max_torque)
    );
    // Recovery after the drop: compared with the same loop without anti-windup (it believes the
    // drive has no limit, so its integrator charges up during the 1.5 s it cannot deliver).
    let recovery = settling_time(&trace, drop_at, 30.0, 0.6);
    let wound_up = simulate_with_controller_limit(params, 1e9, design, 8.0, demand, locked, 0.0);
    let recovery_without = settling_time(&wound_up, drop_at, 30.0, 0.6);
    assert!(recovery < 1.2, "recovered in {recovery} s");
    assert!(
        recovery_without > 3.0 * recovery,
        "without anti-windup {recovery_without} s, with {recovery} s"
    );
}

#[test]
fn non_finite_input_is_an_error_and_leaves_the_state_alone() {
    let params = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    let design = TorqueLoopDesign::critically_damped_at_natural_frequency(&params);
    let mut ctrl = TorqueController::new(&params, design).unwrap();
    let sensors = SeaSensors {
        motor_angle: 0.01,
        motor_velocity: 0.1,
        link_angle: 0.0,
        link_velocity: 0.05,
    };
    let demand = TorqueDemand {
        link_torque: 15.0,
        link_acceleration: 0.2,
    };
    for _ in 0..10 {
        ctrl.step(demand, &sensors, CONTROL_DT).unwrap();
    }
    let reference = ctrl;
    let bad_demands = [
        TorqueDemand {
            link_torque: f64::NAN,
            ..demand
        },
        TorqueDemand {
            link_acceleration: f64::INFINITY,
            ..demand
        },
    ];
    for d in bad_demands {
        assert!(matches!(
            ctrl.step(d, &sensors, CONTROL_DT),
            Err(SeaError::NonFinite { .. })
        ));
    }
    let bad_sensors = [
        SeaSensors {
            motor_angle: f64::NAN,
            ..sensors
        },
        SeaSensors {
            motor_velocity: f64::NEG_INFINITY,
            ..sensors
        },
        SeaSensors {
            link_angle: f64::NAN,
            ..sensors
        },
        SeaSensors {
            link_velocity: f64::INFINITY,
            ..sensors
        },
        // Finite, but k (θ − q) overflows: still an error, never a NaN command.
        SeaSensors {
            motor_angle: 1e307,
            link_angle: -1e307,
            ..sensors
        },
    ];
    for s in bad_sensors {
        let err = ctrl.step(demand, &s, CONTROL_DT).unwrap_err();
        assert!(matches!(err, SeaError::NonFinite { .. }), "{err}");
    }
    for dt in [0.0, -1e-3, f64::NAN, 1.0] {
        assert!(matches!(
            ctrl.step(demand, &sensors, dt),
            Err(SeaError::InvalidTimeStep { .. })
        ));
    }
    assert_eq!(ctrl, reference, "a refused step must not change the state");
    let mut untouched = reference;
    assert_eq!(
        ctrl.step(demand, &sensors, CONTROL_DT).unwrap(),
        untouched.step(demand, &sensors, CONTROL_DT).unwrap()
    );
}

#[test]
fn design_limits_are_enforced() {
    let params = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    for (w, zeta) in [
        (0.0, 1.0),
        (-1.0, 1.0),
        (f64::NAN, 1.0),
        (2.0 * params.natural_frequency(), 1.0),
    ] {
        let design = TorqueLoopDesign {
            natural_frequency: w,
            damping_ratio: zeta,
        };
        assert!(matches!(
            TorqueController::new(&params, design),
            Err(SeaError::BandwidthOutOfRange { .. })
        ));
    }
    for zeta in [0.0, 2.5, f64::INFINITY] {
        let design = TorqueLoopDesign {
            natural_frequency: params.natural_frequency(),
            damping_ratio: zeta,
        };
        assert!(matches!(
            TorqueController::new(&params, design),
            Err(SeaError::DampingRatioOutOfRange { .. })
        ));
    }
    let broken = SeaParameters {
        gear_ratio: 0.0,
        ..params
    };
    assert!(matches!(
        TorqueController::new(
            &broken,
            TorqueLoopDesign::critically_damped_at_natural_frequency(&params)
        ),
        Err(SeaError::InvalidParameter {
            name: "gear_ratio",
            ..
        })
    ));
}

#[test]
fn sensing_and_drive_units() {
    let p = SeaParameters::maxon_ec90_flat_with_100_to_1_gear();
    // τ̂ = k (θ_m / N − q).
    let theta = p.link_side_motor_angle(2.5);
    assert!((p.spring_torque(theta, 0.02) - 800.0 * (0.025 - 0.02)).abs() < 1e-12);
    // τ_m = N k_t i round trip, and the per-mille target torque of the rated motor torque.
    assert!((p.torque_for_current(p.current_for_torque(42.0)) - 42.0).abs() < 1e-12);
    assert_eq!(p.torque_per_mille(-48.2).unwrap(), -500);
}
