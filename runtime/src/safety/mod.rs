//! The safety supervisor: the checks run every control cycle on the estimated state, and what
//! they lead to.
//!
//! Checks ([`Supervisor::check`]): device joint limits (the spec's), the patient's range of
//! motion (the session's ROM widened by a tolerance), the singularity margins (device chains
//! and loop; the leg chain near extension), link torque demanded and spring torque measured,
//! device and patient joint speeds, the heel force (the `heel` closure's constraint force,
//! estimated from the measured spring torques through the device model), and the plausibility
//! of the IMU angles against the kinematics (the foot closure's residual with the measured Q1..Q4).
//! Sensor and loop-deadline watchdogs ([`Watchdog`]) catch stale or missing data. Transient
//! quantities (torque, force, residual) must persist for a few cycles; geometric limits trip at
//! once.
//!
//! Any violation latches a protective stop: the controller decelerates the reference to rest
//! along [`stop::StopProfile`] and holds the leg there with gravity compensation and position
//! feedback (never zero torque, never an abrupt release). There is no automatic restart: only a
//! new session, started by the operator, moves the device again. Every violation and state
//! change is recorded as an [`events::Event`].

// Joint-indexed arrays are walked in parallel (both actuators, or x and y): an index reads
// more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod cross_check;
pub mod events;
pub mod hold;
pub mod stop;

use generated::knee_5bar_leg as leg;
use serde::Serialize;

use crate::routine::TherapySettings;
use events::EventKind;

/// The limits of one session.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SafetyLimits {
    /// Device joint limits Q1..Q4 [lo, hi], rad (the spec's).
    pub joint_limits: [(f64, f64); 4],
    /// Hip flexion [min, max] the patient may reach, rad.
    pub hip_rom: [f64; 2],
    /// Knee flexion [min, max], rad.
    pub knee_rom: [f64; 2],
    /// Smallest device margin min(|sin Q3|, |sin Q4|, parallel) allowed.
    pub min_device_margin: f64,
    /// Smallest |sin κ| of the leg chain allowed (the knee near extension).
    pub min_leg_margin: f64,
    /// Largest link torque the controller may demand, N·m.
    pub max_link_torque: f64,
    /// Largest spring torque measured, N·m.
    pub max_spring_torque: f64,
    /// Largest device joint speed |Q̇1|, |Q̇2|, rad/s.
    pub max_joint_speed: f64,
    /// Largest patient joint speed |φ̇_h|, |κ̇| (filtered), rad/s.
    pub max_patient_speed: f64,
    /// Largest heel force, N.
    pub max_heel_force: f64,
    /// Largest foot-closure residual with the IMU angles (filtered), m.
    pub max_imu_residual: f64,
    /// Cycles a transient violation must last.
    pub persistence_cycles: u32,
    /// Longest time without a new IMU sample, s.
    pub imu_timeout_s: f64,
    /// Longest time without a new encoder sample, s.
    pub encoder_timeout_s: f64,
    /// Largest plausible motor encoder change in one control cycle, rad.
    pub max_encoder_step_rad: f64,
    /// Longest gap between control cycles, s.
    pub deadline_s: f64,
    /// Deceleration of the protective stop, rad/s².
    pub stop_deceleration: f64,
    /// Whether a patient is strapped in. Without one (a device-only session) the checks about
    /// the patient ([`PATIENT_CHECKS`]) do not apply: they are not run, and the session's
    /// summary lists them as not applicable rather than passed.
    pub patient_attached: bool,
}

/// The checks that are about the patient, by the names a summary gives them.
pub const PATIENT_CHECKS: [&str; 4] = [
    "hip and knee range of motion",
    "leg singularity margin (knee near extension)",
    "hip and knee speed",
    "heel force",
];

/// Widening of the session's ROM before a limit trips, rad (tracking and estimation errors).
pub const ROM_TOLERANCE_DEG: f64 = 3.0;

impl SafetyLimits {
    /// The limits for a session with `settings`, run at `period_s`.
    pub fn for_session(settings: &TherapySettings, period_s: f64) -> Self {
        let tol = ROM_TOLERANCE_DEG;
        let hip = settings.hip_rom_deg;
        let knee = settings.knee_rom_deg;
        let speed = settings.speed_rad_per_s();
        Self {
            joint_limits: std::array::from_fn(|i| leg::JOINT_LIMITS[i]),
            hip_rom: [(hip[0] - tol).to_radians(), (hip[1] + tol).to_radians()],
            knee_rom: [
                (knee[0] - tol).max(0.0).to_radians(),
                (knee[1] + tol).to_radians(),
            ],
            min_device_margin: 0.15,
            min_leg_margin: 1.0f64.to_radians().sin(),
            max_link_torque: 110.0,
            max_spring_torque: 115.0,
            max_joint_speed: 1.0,
            max_patient_speed: (3.0 * speed).max(20f64.to_radians()),
            max_heel_force: 300.0,
            max_imu_residual: 0.015,
            persistence_cycles: 20,
            imu_timeout_s: 0.05,
            encoder_timeout_s: 0.005,
            // 10× the largest joint speed allowed: well beyond what the drive can turn.
            max_encoder_step_rad: 10.0 * 1.0 * period_s,
            deadline_s: 3.0 * period_s,
            stop_deceleration: 0.5,
            patient_attached: true,
        }
    }

    /// These limits for the device alone: the patient's checks off (see
    /// [`Self::patient_attached`]).
    pub fn without_patient(self) -> Self {
        Self {
            patient_attached: false,
            ..self
        }
    }

    /// The checks that do not apply to this session.
    pub fn not_applicable(&self) -> &'static [&'static str] {
        if self.patient_attached {
            &[]
        } else {
            &PATIENT_CHECKS
        }
    }
}

/// The supervisor's view of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorInputs {
    /// Estimated Q1 Q2 Q3 Q4 ρ1 ρ2.
    pub q: [f64; 6],
    pub qd_a: [f64; 2],
    /// Filtered φ̇_h, κ̇.
    pub patient_rate: [f64; 2],
    /// Serial measures (chain L1–L3, L2–L4, leg) and parallel measures (foot, heel loop).
    pub serial: [f64; 3],
    pub parallel: [f64; 2],
    pub tau_demand: [f64; 2],
    pub spring_torque: [f64; 2],
    /// Filtered heel force estimate, N.
    pub heel_force: [f64; 2],
    /// Filtered foot-closure residual with the IMU angles, m (None without IMU data).
    pub imu_residual: Option<f64>,
}

/// A violated limit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Violation {
    pub kind: EventKind,
    pub cause: String,
    /// Which check or device raised it (e.g. "Q1 speed", "IMU L3"): a violation that goes on
    /// cycle after cycle is one event, recorded once, while a different check of the same
    /// kind is another.
    #[serde(skip)]
    pub source: &'static str,
}

impl Violation {
    pub fn new(kind: EventKind, source: &'static str, cause: impl Into<String>) -> Self {
        Self {
            kind,
            cause: cause.into(),
            source,
        }
    }
}

/// `value` within `limit`; NaN is not (a comparison `value > limit` would let it through).
pub fn within(value: f64, limit: f64) -> bool {
    value <= limit
}

/// `value` at least `min`; NaN is not.
pub fn at_least(value: f64, min: f64) -> bool {
    value >= min
}

/// The per-cycle checks with their persistence counters.
#[derive(Debug, Clone)]
pub struct Supervisor {
    limits: SafetyLimits,
    torque_count: u32,
    force_count: u32,
    residual_count: u32,
}

const JOINT_NAMES: [&str; 4] = ["Q1", "Q2", "Q3", "Q4"];

impl Supervisor {
    pub fn new(limits: SafetyLimits) -> Self {
        Self {
            limits,
            torque_count: 0,
            force_count: 0,
            residual_count: 0,
        }
    }

    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    fn persists(count: &mut u32, violated: bool, cycles: u32) -> bool {
        if violated {
            *count += 1;
        } else {
            *count = 0;
        }
        *count >= cycles
    }

    /// Every violated limit of this cycle, appended to `out` (a NaN or infinite input violates
    /// every check it enters: no comparison lets it through).
    pub fn check(&mut self, x: &SupervisorInputs, out: &mut Vec<Violation>) {
        let l = &self.limits;
        let deg = f64::to_degrees;
        const LIMIT_SOURCES: [&str; 4] = ["Q1 limit", "Q2 limit", "Q3 limit", "Q4 limit"];
        for (i, (lo, hi)) in l.joint_limits.iter().enumerate() {
            let q = x.q[i];
            if !(*lo..=*hi).contains(&q) {
                out.push(Violation::new(
                    EventKind::JointLimit,
                    LIMIT_SOURCES[i],
                    format!(
                        "{} = {:.2}° outside {:.1}°..{:.1}°",
                        JOINT_NAMES[i],
                        deg(q),
                        deg(*lo),
                        deg(*hi)
                    ),
                ));
            }
        }
        let hip = std::f64::consts::PI - x.q[4];
        let knee = x.q[5];
        // Without a patient the leg angles only chart the foot's path: nothing to limit.
        let rom: &[(&str, f64, [f64; 2])] = if l.patient_attached {
            &[("hip", hip, l.hip_rom), ("knee", knee, l.knee_rom)]
        } else {
            &[]
        };
        for &(name, value, [lo, hi]) in rom {
            if !(lo..=hi).contains(&value) {
                out.push(Violation::new(
                    EventKind::RomLimit,
                    if name == "hip" { "hip ROM" } else { "knee ROM" },
                    format!(
                        "{name} flexion {:.2}° outside the patient's {:.1}°..{:.1}°",
                        deg(value),
                        deg(lo),
                        deg(hi)
                    ),
                ));
            }
        }
        let device = x.serial[0].abs().min(x.serial[1].abs()).min(-x.parallel[0]);
        if !at_least(device, l.min_device_margin) {
            out.push(Violation::new(
                EventKind::Singularity,
                "device margin",
                format!(
                    "device margin {device:.3} below {:.2} (|sin Q3| {:.3}, |sin Q4| {:.3}, \
                     parallel {:.3})",
                    l.min_device_margin,
                    x.serial[0].abs(),
                    x.serial[1].abs(),
                    -x.parallel[0]
                ),
            ));
        }
        if l.patient_attached && !at_least(x.serial[2], l.min_leg_margin) {
            out.push(Violation::new(
                EventKind::Singularity,
                "leg margin",
                format!(
                    "knee within {:.2}° of extension (leg loop singular at 0)",
                    deg(x.serial[2].clamp(-1.0, 1.0).asin())
                ),
            ));
        }
        const SPEED_SOURCES: [&str; 2] = ["Q1 speed", "Q2 speed"];
        for i in 0..2 {
            if !within(x.qd_a[i].abs(), l.max_joint_speed) {
                out.push(Violation::new(
                    EventKind::SpeedLimit,
                    SPEED_SOURCES[i],
                    format!(
                        "{} speed {:.3} rad/s above {:.2} rad/s",
                        JOINT_NAMES[i],
                        x.qd_a[i].abs(),
                        l.max_joint_speed
                    ),
                ));
            }
        }
        for (name, source, rate) in [
            ("hip", "hip speed", x.patient_rate[0]),
            ("knee", "knee speed", x.patient_rate[1]),
        ] {
            if l.patient_attached && !within(rate.abs(), l.max_patient_speed) {
                out.push(Violation::new(
                    EventKind::SpeedLimit,
                    source,
                    format!(
                        "{name} speed {:.1}°/s above {:.1}°/s",
                        deg(rate.abs()),
                        deg(l.max_patient_speed)
                    ),
                ));
            }
        }
        let measured = x.spring_torque[0].abs().max(x.spring_torque[1].abs());
        // `max` drops a NaN operand: test both.
        if !(within(x.spring_torque[0].abs(), l.max_spring_torque)
            && within(x.spring_torque[1].abs(), l.max_spring_torque))
        {
            out.push(Violation::new(
                EventKind::TorqueLimit,
                "spring torque",
                format!(
                    "spring torque {measured:.1} N·m above {:.0} N·m",
                    l.max_spring_torque
                ),
            ));
        }
        let demand = x.tau_demand[0].abs().max(x.tau_demand[1].abs());
        let demand_finite = x.tau_demand.iter().all(|t| t.is_finite());
        let over = !(demand_finite && within(demand, l.max_link_torque));
        // A non-finite demand is no transient: it trips at once.
        if Self::persists(&mut self.torque_count, over, l.persistence_cycles) || !demand_finite {
            out.push(Violation::new(
                EventKind::TorqueLimit,
                "link torque demand",
                format!(
                    "link torque demand {:.1} / {:.1} N·m above {:.0} N·m",
                    x.tau_demand[0], x.tau_demand[1], l.max_link_torque
                ),
            ));
        }
        let force = || x.heel_force[0].hypot(x.heel_force[1]);
        // |F|² well below the limit² needs no hypot (the same answer: a 2 % margin on the
        // square is far beyond its rounding).
        let [fx, fy] = x.heel_force;
        let limit = l.max_heel_force;
        let finite = fx.is_finite() && fy.is_finite();
        let clearly_below = limit > 0.0 && fx * fx + fy * fy < 0.98 * limit * limit;
        let over = l.patient_attached && !clearly_below && !within(force(), limit);
        if l.patient_attached
            && (Self::persists(&mut self.force_count, over, l.persistence_cycles) || !finite)
        {
            let force = force();
            out.push(Violation::new(
                EventKind::FootForceLimit,
                "heel force",
                format!("heel force {force:.0} N above {:.0} N", l.max_heel_force),
            ));
        }
        if let Some(r) = x.imu_residual {
            let over = !within(r, l.max_imu_residual);
            if Self::persists(&mut self.residual_count, over, l.persistence_cycles)
                || !r.is_finite()
            {
                out.push(Violation::new(
                    EventKind::Plausibility,
                    "IMU residual",
                    format!(
                        "IMU angles disagree with the encoders: foot closure residual {:.1} mm \
                         above {:.0} mm",
                        r * 1e3,
                        l.max_imu_residual * 1e3
                    ),
                ));
            }
        }
    }
}

/// Watches that a sample counter keeps moving.
#[derive(Debug, Clone)]
pub struct Watchdog {
    name: &'static str,
    timeout_s: f64,
    last_counter: Option<u64>,
    last_change_s: f64,
}

impl Watchdog {
    pub fn new(name: &'static str, timeout_s: f64, now: f64) -> Self {
        Self {
            name,
            timeout_s,
            last_counter: None,
            last_change_s: now,
        }
    }

    /// Starts watching afresh at `now` (the session start).
    pub fn reset(&mut self, now: f64) {
        self.last_counter = None;
        self.last_change_s = now;
    }

    /// Notes a sample's counter at `now`; a violation once it has not changed for the timeout.
    pub fn observe(&mut self, counter: u64, now: f64) -> Option<Violation> {
        if self.last_counter != Some(counter) {
            self.last_counter = Some(counter);
            self.last_change_s = now;
            return None;
        }
        self.stale(now)
    }

    /// A violation if nothing new arrived within the timeout (also when reads fail).
    pub fn stale(&self, now: f64) -> Option<Violation> {
        let age = now - self.last_change_s;
        if age > self.timeout_s {
            Some(Violation::new(
                EventKind::SensorTimeout,
                self.name,
                format!(
                    "{}: no new sample for {:.0} ms (limit {:.0} ms)",
                    self.name,
                    age * 1e3,
                    self.timeout_s * 1e3
                ),
            ))
        } else {
            None
        }
    }
}
