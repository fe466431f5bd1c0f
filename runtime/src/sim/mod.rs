//! The simulator, the default backend: the plant ([`plant`]) stepped at the plant rate, the
//! simulated drives and sensors ([`devices`]) updated after every control period, and fault
//! injection on a schedule. A quick-stopped or faulted drive's motor is held by its holding
//! brake, modelled here on the true motor state as a stiff, critically damped lock at the
//! angle where it engaged, slipping beyond the brake's torque ([`BRAKE_STIFFNESS`]); the joint
//! output is held at the same time by a link-side brake beside the spring
//! ([`plant::LINK_BRAKE_STIFFNESS`]). Why both: near extension the leg's negative gravity
//! stiffness along its axis (the arch thrust grows as the knee straightens) exceeds the springs'
//! 800 N·m/rad against locked motors below a knee of ≈ 26°, so motor brakes alone let the leg
//! fall straight; locking both device joints on the output fixes the heel, and with the hip
//! fixed the leg is then rigid wherever it is. [`World::io`] hands the control loop its devices through the
//! driver traits, exactly as the hardware backends would.

/// The simulated devices behind the driver traits, in the drivers crate with the others.
pub use crate::drivers::sim::plant_devices as devices;
pub mod plant;

use serde::Serialize;

use crate::control::io::DeviceIo;
use crate::model::{LegModel, NA};
use devices::{Lie, SensorConfig, SimActuator, SimBus, SimDeflectionSensor, SimImu};
use plant::{Plant, PlantError, PlantSample};

/// A fault injected at a given time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "fault")]
pub enum FaultKind {
    /// IMU 0 (L3) or 1 (L4) keeps its last sample.
    ImuFreeze { imu: usize },
    /// IMU 0 or 1 fails every read.
    ImuFailure { imu: usize },
    /// The deflection encoder of joint 0 or 1 keeps its last reading.
    DeflectionFreeze { joint: usize },
    /// The motor encoder of joint 0 or 1 stops.
    EncoderFreeze { joint: usize },
    /// IMU 0 or 1 drops out: no new samples, every read times out.
    ImuDropout { imu: usize },
    /// The motor encoder of joint 0 or 1 reads `counts` counts off for `readings` readings.
    EncoderGlitch {
        joint: usize,
        counts: f64,
        readings: u32,
    },
    /// Drive 0 or 1 goes to its fault state: no torque, reads and commands report the fault.
    MotorFault { joint: usize },
    /// The CAN link to both drives goes silent: reads, commands and quick stops time out.
    CanTimeout,
    /// The motor encoder of joint 0 or 1 sticks at its value; its frames keep coming (the
    /// drive's velocity, a difference of its counts, reads 0).
    EncoderStuck { joint: usize },
    /// The spring deflection encoder of joint 0 or 1 sticks at its value, frames live.
    DeflectionStuck { joint: usize },
    /// IMU 0 or 1 repeats its last angle with fresh samples.
    ImuStuck { imu: usize },
    /// The motor encoder of joint 0 or 1 reads `value` (NaN or ±inf), frames live.
    EncoderNonFinite { joint: usize, value: f64 },
    /// The deflection encoder of joint 0 or 1 reads `value`.
    DeflectionNonFinite { joint: usize, value: f64 },
    /// IMU 0 or 1 reads `value`.
    ImuNonFinite { imu: usize, value: f64 },
    /// The patient's knee pushes with an extra torque for a while (a spasm): it rises smoothly
    /// to `knee_torque` over `rise_s`, holds, and falls as smoothly by `duration_s`.
    Spasm {
        knee_torque: f64,
        rise_s: f64,
        duration_s: f64,
    },
}

impl FaultKind {
    /// Q1's motor encoder 5000 counts off (≈ 1.1° at the gearbox output, twice the plausible
    /// step of one cycle) for 3 readings, then true again.
    pub const ENCODER_GLITCH: FaultKind = FaultKind::EncoderGlitch {
        joint: 0,
        counts: 5000.0,
        readings: 3,
    };
    /// An extensor spasm strong and fast enough that the knee is pushed towards extension
    /// faster than the patient speed limit allows before the reverse on load could act: a
    /// protective stop, then the leg held against the rest of the spasm. 35 N·m within 0.2 s,
    /// 1.5 s long; held from a knee of ≈ 65° on (default patient; at ≈ 55° the drives'
    /// 120 N·m no longer suffice against it through the leg's arch and the knee is forced
    /// towards extension despite the stop).
    pub const STRONG_SPASM: FaultKind = FaultKind::Spasm {
        knee_torque: -35.0,
        rise_s: 0.2,
        duration_s: 1.5,
    };
    /// A mild extensor spasm the reverse on load relieves (no stop).
    pub const MILD_SPASM: FaultKind = FaultKind::Spasm {
        knee_torque: -25.0,
        rise_s: 1.0,
        duration_s: 3.0,
    };
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScheduledFault {
    pub at_s: f64,
    pub fault: FaultKind,
}

/// The holding brake's lock stiffness at the gearbox output, N·m/rad (25× the spring's).
pub const BRAKE_STIFFNESS: f64 = 2.0e4;
/// The brake lock's damping, N·m·s/rad (about critical with the 5.5 kg·m² reflected rotor).
pub const BRAKE_DAMPING: f64 = 660.0;

/// Rates of the simulation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SimConfig {
    /// Plant integration steps per control period (2 at 1 kHz control: a 2 kHz plant).
    pub substeps: usize,
    pub control_period_s: f64,
    pub sensors: SensorConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            substeps: 2,
            control_period_s: 0.001,
            sensors: SensorConfig::default(),
        }
    }
}

/// The plant, its devices and the fault schedule.
pub struct World<M: LegModel> {
    plant: Plant<M>,
    bus: SimBus,
    config: SimConfig,
    faults: Vec<ScheduledFault>,
    /// (start, rise, duration, peak torque) of the spasm under way.
    spasm: Option<(f64, f64, f64, f64)>,
    /// The motor angle each engaged brake holds, rad.
    brake_lock: [Option<f64>; NA],
}

impl<M: LegModel> World<M> {
    pub fn new(mut plant: Plant<M>, config: SimConfig, mut faults: Vec<ScheduledFault>) -> Self {
        faults.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        plant.set_link_brake_slip(config.sensors.link_brake_torque_limit);
        let bus = SimBus::new(config.sensors);
        let world = Self {
            plant,
            bus,
            config,
            faults,
            spasm: None,
            brake_lock: [None; NA],
        };
        world.publish();
        world
    }

    fn publish(&self) {
        let x = self.plant.state();
        let q = self.plant.coordinates();
        self.bus.update(
            self.plant.time(),
            x.theta,
            std::array::from_fn(|i| x.theta[i] - x.qa[i]),
            [q[2], q[3]],
        );
    }

    /// The devices for the control loop.
    pub fn io(&self) -> DeviceIo<SimActuator, SimDeflectionSensor, SimImu> {
        DeviceIo {
            actuators: [self.bus.actuator(0), self.bus.actuator(1)],
            deflection: [self.bus.deflection_sensor(0), self.bus.deflection_sensor(1)],
            imus: [self.bus.imu(0), self.bus.imu(1)],
        }
    }

    pub fn bus(&self) -> &SimBus {
        &self.bus
    }

    pub fn plant(&self) -> &Plant<M> {
        &self.plant
    }

    pub fn time(&self) -> f64 {
        self.plant.time()
    }

    /// Advances one control period: the drives' torques held, the plant stepped, faults due
    /// applied, the sensors updated.
    pub fn advance(&mut self) -> Result<(), PlantError> {
        let commanded: [f64; NA] = self.bus.applied_torques();
        let dt = self.config.control_period_s / self.config.substeps.max(1) as f64;
        for _ in 0..self.config.substeps.max(1) {
            let torque = self.motor_torque(commanded);
            self.plant.set_motor_torque(torque)?;
            // The link-side brakes are power-off brakes like the motors': engaged whenever the
            // drive is quick-stopped or faulted.
            let fitted = self.config.sensors.link_brake_torque_limit > 0.0;
            for i in 0..NA {
                let braking = fitted && self.bus.braking(i);
                self.plant.set_link_brake(i, braking);
            }
            if let Some((start, rise, duration, peak)) = self.spasm {
                let t = self.plant.time() - start;
                let rise = rise.clamp(1e-3, 0.5 * duration);
                let shape = |u: f64| 0.5 - 0.5 * (std::f64::consts::PI * u.clamp(0.0, 1.0)).cos();
                let level = if t < rise {
                    shape(t / rise)
                } else if t > duration - rise {
                    shape((duration - t) / rise)
                } else {
                    1.0
                };
                self.plant.set_knee_disturbance(peak * level);
                if t >= duration {
                    self.plant.set_knee_disturbance(0.0);
                    self.spasm = None;
                }
            }
            self.plant.step(dt)?;
        }
        let t = self.plant.time();
        while let Some(f) = self.faults.first().copied() {
            if f.at_s > t + 1e-12 {
                break;
            }
            self.faults.remove(0);
            match f.fault {
                FaultKind::ImuFreeze { imu } => self.bus.freeze_imu(imu),
                FaultKind::ImuFailure { imu } => self.bus.fail_imu(imu),
                FaultKind::DeflectionFreeze { joint } => self.bus.freeze_deflection(joint),
                FaultKind::EncoderFreeze { joint } => self.bus.freeze_encoder(joint),
                FaultKind::ImuDropout { imu } => self.bus.drop_imu(imu),
                FaultKind::EncoderGlitch {
                    joint,
                    counts,
                    readings,
                } => {
                    if counts.is_finite() {
                        self.bus.glitch_encoder(joint, counts, readings);
                    }
                }
                FaultKind::MotorFault { joint } => self.bus.fault_drive(joint),
                FaultKind::CanTimeout => self.bus.silence_link(),
                FaultKind::EncoderStuck { joint } => self.bus.lie_encoder(joint, Lie::Stuck),
                FaultKind::DeflectionStuck { joint } => self.bus.lie_deflection(joint, Lie::Stuck),
                FaultKind::ImuStuck { imu } => self.bus.lie_imu(imu, Lie::Stuck),
                FaultKind::EncoderNonFinite { joint, value } => {
                    self.bus.lie_encoder(joint, Lie::NonFinite(value))
                }
                FaultKind::DeflectionNonFinite { joint, value } => {
                    self.bus.lie_deflection(joint, Lie::NonFinite(value))
                }
                FaultKind::ImuNonFinite { imu, value } => {
                    self.bus.lie_imu(imu, Lie::NonFinite(value))
                }
                FaultKind::Spasm {
                    knee_torque,
                    rise_s,
                    duration_s,
                } => {
                    if [knee_torque, rise_s, duration_s]
                        .iter()
                        .all(|v| v.is_finite())
                        && duration_s > 0.0
                    {
                        self.spasm = Some((t, rise_s, duration_s, knee_torque));
                    }
                }
            }
        }
        self.publish();
        Ok(())
    }

    /// The motor torques for the next plant step: the drives' where they act, the brakes'
    /// where they are engaged (locking the motor where it was when the brake engaged).
    fn motor_torque(&mut self, commanded: [f64; NA]) -> [f64; NA] {
        let x = *self.plant.state();
        let limit = self.bus.brake_torque_limit();
        std::array::from_fn(|i| {
            if !self.bus.braking(i) {
                self.brake_lock[i] = None;
                return commanded[i];
            }
            let lock = *self.brake_lock[i].get_or_insert(x.theta[i]);
            let torque = -BRAKE_STIFFNESS * (x.theta[i] - lock) - BRAKE_DAMPING * x.theta_dot[i];
            if torque.is_finite() {
                torque.clamp(-limit, limit)
            } else {
                0.0
            }
        })
    }

    pub fn sample(&self) -> Result<PlantSample, PlantError> {
        self.plant.sample()
    }
}
