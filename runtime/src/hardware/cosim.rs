//! Co-simulation of the hardware path: the simulator's [`Plant`] integrated in lock-step with
//! simulated devices that speak the real protocols, so a whole routine runs through the real
//! driver code ([`HardwareBackend`] over CANopen and I²C).
//!
//! On one [`MemoryBus`]: two [`SimEpos4`](crate::drivers::sim::SimEpos4) nodes (1, 2) with the
//! external-plant hook — each SYNC they apply the latest RPDO torque, which the plant then
//! integrates on its motor side for one control period, and the plant reports θ and θ̇ back —
//! and two [`SimSpringEncoder`]s (3, 4) fed θ − q.
//! On one simulated I²C bus: two [`SimBno055`]s fed the absolute orientations of L3 (Q1 + Q3)
//! and L4 (Q2 + Q4) about the plane normal, fusing at 100 Hz of the bus's clock with 0.2° of
//! noise, like the simulator's IMUs.
//!
//! One period: controller cycle (reads the TPDOs of the last SYNC, streams torques) → SYNC →
//! plant stepped with the torques the drives apply → devices updated → bus time advanced.
//! The plant's start (at rest in the routine's first pose, springs preloaded) is the
//! simulator's own ([`Rig`]).
//!
//! The drives' quick stop is modelled by the simulated drive as a strong damper
//! ([`HOLD_DAMPING`], standing in for the EPOS4's quick-stop hold), so "leg held" is measured
//! as the drift of Q1, Q2 after the stop.

#![allow(clippy::needless_range_loop)]

use super::backend::{HardwareBackend, HardwareConfig, HardwareError, QuickStopRecord};
use super::links::share_i2c;
use super::run::{RunError, SessionPlan, plan_session};
use crate::control::{ControllerError, Mode};
use crate::drivers::can::{BusPort, FrameFilter, MemoryBus};
use crate::drivers::canopen::cob::{self, PdoNumber};
use crate::drivers::canopen::emcy::codes;
use crate::drivers::cia402::DriveState;
use crate::drivers::clock::SimClock;
use crate::drivers::imu::Quaternion;
use crate::drivers::sim::{
    ImuFault, MotorModel, NoDelay, SimBno055, SimEpos4, SimEpos4Config, SimEpos4Handle, SimI2cBus,
    SimSpringEncoder, SimSpringEncoderHandle,
};
use crate::model::{DeviceModel, LegModel, ModelError, NA};
use crate::plan::StopRule;
use crate::routine::RoutineError;
use crate::safety::SafetyLimits;
use crate::safety::events::Event;
use crate::session::{Rig, SessionError, SessionSpec};
use crate::sim::plant::{Plant, PlantError};
use embedded_hal_bus::i2c::RcDevice;
use std::time::{Duration, Instant};

/// Output-side damping (N·m·s/rad) of the simulated drives' quick stop and fault reaction:
/// with the EC 90's reflected inertia (5.5 kg·m²) and a 1 ms period it is stable (D·T/B ≈ 0.9)
/// and lets a 30 N·m spring load creep at 6 mrad/s.
pub const HOLD_DAMPING: f64 = 5000.0;
/// Counts per turn of the simulated spring encoders (20 bit, as the simulator's).
pub const SPRING_ENCODER_COUNTS: u32 = 1 << 20;
/// BNO055 addresses on the simulated I²C bus: L3's, L4's.
pub const IMU_I2C_ADDRESSES: [u8; NA] = [0x28, 0x29];

/// The co-simulated hardware backend.
pub type SimHardware = HardwareBackend<BusPort, RcDevice<SimI2cBus>, NoDelay, SimClock>;

/// The simulated devices and their bus.
pub struct CoSimDevices {
    pub bus: MemoryBus,
    pub drives: [SimEpos4Handle; NA],
    pub springs: [SimSpringEncoderHandle; NA],
    pub imus: [SimBno055; NA],
}

/// Why a co-simulation could not run.
#[derive(Debug, thiserror::Error)]
pub enum CoSimError {
    #[error("session: {0}")]
    Session(#[from] SessionError),
    #[error("simulated device: {0}")]
    Device(String),
    #[error("hardware start-up: {0}")]
    Hardware(#[from] HardwareError),
    #[error("controller: {0}")]
    Controller(#[from] ControllerError),
    #[error("routine: {0}")]
    Routine(#[from] RoutineError),
    #[error("model: {0}")]
    Model(#[from] ModelError),
}

impl CoSimDevices {
    /// Drives, encoders and IMUs for `plant`, on a fresh bus and clock.
    pub fn new<M: LegModel>(
        plant: &Plant<M>,
        imu_noise_rad: f64,
        seed: u64,
    ) -> Result<Self, CoSimError> {
        let clock = SimClock::new();
        let bus = MemoryBus::with_clock(clock.clone());
        let x = plant.state();
        let mut drives = Vec::new();
        let mut springs = Vec::new();
        for joint in 0..NA {
            let sea = plant.sea()[joint];
            let drive_node = node(super::backend::DRIVE_NODES[joint])?;
            let mut c = SimEpos4Config::new(drive_node, sea.gear_ratio);
            c.increments_per_motor_turn = super::backend::MOTOR_INCREMENTS_PER_TURN;
            c.rated_torque_mnm = (sea.rated_motor_torque * 1000.0).round() as u32;
            c.motor = MotorModel::External;
            c.initial_position = x.theta[joint];
            c.brake_damping = HOLD_DAMPING;
            c.name = format!("EPOS4 Q{} (co-simulated)", joint + 1);
            let sim = SimEpos4::new(c).map_err(|e| CoSimError::Device(e.to_string()))?;
            drives.push(sim.attach(&bus));
            let spring = node(super::backend::SPRING_NODES[joint])?;
            springs.push(SimSpringEncoder::new(spring, SPRING_ENCODER_COUNTS).attach(&bus));
        }
        let imus: [SimBno055; NA] = std::array::from_fn(|i| {
            SimBno055::new(IMU_I2C_ADDRESSES[i])
                .with_clock(clock.clone())
                .with_noise(imu_noise_rad, seed.wrapping_add(i as u64))
        });
        let (Ok(drives), Ok(springs)) = (drives.try_into(), springs.try_into()) else {
            return Err(CoSimError::Device("device count".into()));
        };
        let devices = CoSimDevices {
            bus,
            drives,
            springs,
            imus,
        };
        devices.publish(plant);
        // The nodes power up (boot-up messages) before the host opens its ports.
        devices.bus.advance(Duration::from_millis(1));
        Ok(devices)
    }

    /// The simulated I²C bus carrying both IMUs.
    pub fn i2c(&self) -> SimI2cBus {
        SimI2cBus::new()
            .with(IMU_I2C_ADDRESSES[0], self.imus[0].clone())
            .with(IMU_I2C_ADDRESSES[1], self.imus[1].clone())
    }

    /// Gives every device the plant's present state.
    pub fn publish<M: LegModel>(&self, plant: &Plant<M>) {
        let x = plant.state();
        let q = plant.coordinates();
        for joint in 0..NA {
            self.drives[joint].set_output_state(x.theta[joint], x.theta_dot[joint]);
            self.springs[joint].set_deflection(x.theta[joint] - x.qa[joint]);
            let absolute = q[joint] + q[joint + 2];
            if let Some(o) = Quaternion::from_axis_angle([0.0, 0.0, 1.0], absolute) {
                self.imus[joint].set_orientation(o);
            }
        }
    }

    /// The torques the drives apply now (gearbox output), N·m.
    pub fn applied_torques(&self) -> [f64; NA] {
        std::array::from_fn(|i| self.drives[i].applied_torque())
    }

    /// Applies one fault now.
    pub fn inject(&self, fault: CoSimFault) {
        match fault {
            CoSimFault::DriveEmergency { joint } => {
                // DC link overvoltage, as a drive reports a failing supply.
                self.drives[joint % NA].inject_fault(codes::OVERVOLTAGE, 0x04, [0; 5]);
            }
            CoSimFault::DriveSilent { joint } => self.drives[joint % NA].set_silent(true),
            CoSimFault::DropDrivePdos { joint, count } => {
                if let Ok(n) = node(super::backend::DRIVE_NODES[joint % NA]) {
                    let filter = FrameFilter::id(cob::tpdo(n, PdoNumber::FIRST));
                    self.bus.drop_next(filter, count);
                }
            }
            CoSimFault::ImuNack { imu } => {
                self.imus[imu % NA].set_fault(Some(ImuFault::NoAcknowledge))
            }
            CoSimFault::ImuFreeze { imu } => self.imus[imu % NA].set_fault(Some(ImuFault::Frozen)),
            CoSimFault::SpringSilent { joint } => self.springs[joint % NA].set_silent(true),
        }
    }
}

fn node(id: u8) -> Result<crate::drivers::canopen::NodeId, CoSimError> {
    crate::drivers::canopen::NodeId::new(id).map_err(|e| CoSimError::Device(e.to_string()))
}

/// A fault on the bus or a device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoSimFault {
    /// The drive raises a fault with an EMCY (and goes through fault reaction to fault).
    DriveEmergency { joint: usize },
    /// The drive falls silent (no frame in or out).
    DriveSilent { joint: usize },
    /// The next `count` TPDO1 frames of the drive are lost on the bus.
    DropDrivePdos { joint: usize, count: u64 },
    /// The IMU stops acknowledging its address.
    ImuNack { imu: usize },
    /// The IMU's fusion output freezes.
    ImuFreeze { imu: usize },
    /// The spring encoder falls silent.
    SpringSilent { joint: usize },
}

/// A fault at a given time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledCoSimFault {
    pub at_s: f64,
    pub fault: CoSimFault,
}

/// What a co-simulated run did.
#[derive(Debug, Clone)]
pub struct CoSimRun {
    pub events: Vec<Event>,
    pub final_mode: Mode,
    /// max |q_ref − q| of Q1, Q2 while running, rad.
    pub max_tracking_error_rad: [f64; NA],
    pub rms_tracking_error_rad: [f64; NA],
    pub control_cycles: usize,
    pub simulated_s: f64,
    pub wall_s: f64,
    pub limits: SafetyLimits,
    /// The backend's quick stop of both drives, if it issued one.
    pub quick_stop: Option<QuickStopRecord>,
    /// When the first fault was injected, s.
    pub fault_at: Option<f64>,
    /// The first event after the fault (the controller noticing it), s.
    pub first_event_after_fault: Option<Event>,
    /// When both simulated drives had left operation enabled (quick stop active, fault), s.
    pub drives_stopped_at: Option<f64>,
    pub drive_states: [DriveState; NA],
    /// max |Q − Q at the quick stop + 0.2 s| of Q1, Q2 from then to the end, rad.
    pub drift_after_stop_rad: [f64; NA],
    /// Frames the bus dropped.
    pub dropped_frames: u64,
    /// Set when the plant itself could not be advanced.
    pub plant_failure: Option<String>,
}

/// Runs the session `spec` on the co-simulated hardware, with `faults` on the schedule.
pub fn run_cosim<M, D>(
    model: M,
    device: D,
    spec: &SessionSpec,
    faults: &[ScheduledCoSimFault],
) -> Result<CoSimRun, CoSimError>
where
    M: LegModel + Clone,
    D: DeviceModel + Clone,
{
    let wall = Instant::now();
    // The simulator's own start: the plant at rest in the routine's first pose.
    let rig = Rig::new(model.clone(), device.clone(), spec)?;
    let mut plant = rig.world.plant().clone();
    let end_planned = rig.end_planned;
    drop(rig);

    let period = spec.sim.control_period_s;
    let period_d = Duration::from_secs_f64(period);
    let sea = [spec.sea; NA];
    let SessionPlan {
        mut controller,
        limits,
        ..
    } = plan_session(model.clone(), device, spec).map_err(|e| match e {
        RunError::Routine(e) => CoSimError::Routine(e),
        RunError::Model(e) => CoSimError::Model(e),
        RunError::Controller(e) => CoSimError::Controller(e),
        other => CoSimError::Device(other.to_string()),
    })?;
    let devices = CoSimDevices::new(
        &plant,
        spec.sim.sensors.imu_noise_rad,
        spec.sim.sensors.seed,
    )?;
    let config = HardwareConfig::for_session(&limits, &sea, period_d)?;
    let bus = devices.bus.clone();
    let mut backend: SimHardware = HardwareBackend::connect(
        config,
        || Ok(bus.port()),
        share_i2c(devices.i2c()),
        [NoDelay; NA],
        devices.bus.clock(),
    )?;
    let guess = *plant.coordinates();
    backend.calibrate_imus(|qa| {
        model
            .passive_coordinates(&qa, &guess)
            .map(|q| [q[2], q[3]])
            .map_err(|e| e.to_string())
    })?;

    let _ = controller.start(&mut backend.io, plant.time());

    let mut faults: Vec<ScheduledCoSimFault> = faults.to_vec();
    faults.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    let mut fault_at = None;
    let mut events_before_fault = 0;
    let mut drives_stopped_at = None;
    let mut max_err = [0.0f64; NA];
    let mut sq = [0.0; NA];
    let mut running = 0usize;
    let mut cycles = 0usize;
    let mut stop_rule = StopRule::new(spec, end_planned);
    let mut hold_ref: Option<[f64; NA]> = None;
    let mut drift = [0.0f64; NA];
    let mut plant_failure = None;
    let substeps = spec.sim.substeps.max(1);
    loop {
        let t = plant.time();
        while let Some(f) = faults.first().copied() {
            if f.at_s > t + 1e-12 {
                break;
            }
            faults.remove(0);
            devices.inject(f.fault);
            if fault_at.is_none() {
                fault_at = Some(t);
                events_before_fault = controller.events().events().len();
            }
        }
        let report = backend.cycle(&mut controller, t);
        cycles += 1;
        if let Err(e) = plant.set_motor_torque(devices.applied_torques()) {
            plant_failure = Some(e.to_string());
            break;
        }
        // The link-side brakes, power-off like the motors': engaged while a drive is out of
        // operation enabled (quick stop active, fault) once the session has started.
        for (i, d) in devices.drives.iter().enumerate() {
            let engaged = controller.mode() != Mode::Idle
                && spec.sim.sensors.link_brake_torque_limit > 0.0
                && d.drive_state() != DriveState::OperationEnabled;
            plant.set_link_brake(i, engaged);
        }
        let dt = period / substeps as f64;
        let stepped: Result<(), PlantError> = (0..substeps).try_for_each(|_| plant.step(dt));
        if let Err(e) = stepped {
            plant_failure = Some(e.to_string());
            break;
        }
        devices.publish(&plant);
        devices.bus.advance(period_d);
        let t = plant.time();
        let q = plant.coordinates();
        if report.mode == Mode::Running {
            running += 1;
            for i in 0..NA {
                let e = report.reference.q[i] - q[i];
                max_err[i] = max_err[i].max(e.abs());
                sq[i] += e * e;
            }
        }
        if drives_stopped_at.is_none()
            && devices
                .drives
                .iter()
                .all(|d| d.drive_state() != DriveState::OperationEnabled)
            && controller.mode() != Mode::Idle
        {
            drives_stopped_at = Some(t);
        }
        if let Some(qs) = backend.quick_stop()
            && t >= qs.t + 0.2
        {
            let r = *hold_ref.get_or_insert([q[0], q[1]]);
            for i in 0..NA {
                drift[i] = drift[i].max((q[i] - r[i]).abs());
            }
        }
        // The co-simulation knows the plant's truth.
        // (q̇ = S q̇_a: the actuated joints at rest are the whole device at rest.)
        let at_rest = crate::plan::at_rest(&plant.state().qd_a);
        if stop_rule.over(t, controller.mode(), at_rest).is_some() {
            break;
        }
    }
    let events = controller.events().events().to_vec();
    let first_event_after_fault = fault_at.and_then(|_| events.get(events_before_fault).cloned());
    let rms = std::array::from_fn(|i| {
        if running > 0 {
            (sq[i] / running as f64).sqrt()
        } else {
            0.0
        }
    });
    Ok(CoSimRun {
        events,
        final_mode: controller.mode(),
        max_tracking_error_rad: max_err,
        rms_tracking_error_rad: rms,
        control_cycles: cycles,
        simulated_s: plant.time(),
        wall_s: wall.elapsed().as_secs_f64(),
        limits,
        quick_stop: backend.quick_stop().cloned(),
        fault_at,
        first_event_after_fault,
        drives_stopped_at,
        drive_states: std::array::from_fn(|i| devices.drives[i].drive_state()),
        drift_after_stop_rad: drift,
        dropped_frames: devices.bus.dropped_count(),
        plant_failure,
    })
}
