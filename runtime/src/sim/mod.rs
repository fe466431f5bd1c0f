//! The simulator, the default backend: the plant ([`plant`]) stepped at the plant rate, the
//! simulated drives and sensors ([`devices`]) updated after every control period, and fault
//! injection on a schedule. [`World::io`] hands the control loop its devices through the
//! driver traits, exactly as the hardware backends would.

pub mod devices;
pub mod noise;
pub mod plant;

use serde::Serialize;

use crate::control::io::DeviceIo;
use crate::model::{LegModel, NA};
use devices::{SensorConfig, SimActuator, SimBus, SimDeflectionSensor, SimImu};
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
    /// The patient's knee pushes with an extra torque for a while (a spasm): it rises smoothly
    /// to `knee_torque` over `rise_s`, holds, and falls as smoothly by `duration_s`.
    Spasm {
        knee_torque: f64,
        rise_s: f64,
        duration_s: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScheduledFault {
    pub at_s: f64,
    pub fault: FaultKind,
}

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
}

impl<M: LegModel> World<M> {
    pub fn new(plant: Plant<M>, config: SimConfig, mut faults: Vec<ScheduledFault>) -> Self {
        faults.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        let bus = SimBus::new(config.sensors);
        let world = Self {
            plant,
            bus,
            config,
            faults,
            spasm: None,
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
        let torque: [f64; NA] = self.bus.applied_torques();
        self.plant.set_motor_torque(torque)?;
        let dt = self.config.control_period_s / self.config.substeps.max(1) as f64;
        for _ in 0..self.config.substeps.max(1) {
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

    pub fn sample(&self) -> Result<PlantSample, PlantError> {
        self.plant.sample()
    }
}
