//! Whether the device can move and hold this patient's leg, decided at set-up before any
//! motion: the link torque each actuated joint needs to hold the leg statically anywhere on the
//! routine's path (gravity, with the knee behaviour the controller assumes) and to move it
//! through the routine at its speed (the inverse dynamics along one full-range cycle of the
//! planned trajectory), against the torque the actuators can give with headroom for feedback.
//!
//! The link torque the loop may demand is the supervisor's limit (110 N·m: a demand above it
//! for 20 ms latches a protective stop), below the spring's (115 N·m) and the drive's (120 N·m).
//! [`FEEDBACK_HEADROOM`] of it is kept for the position feedback and the spring-mode damping on
//! top of the feedforward. A patient who needs more at some angle is refused, with the joint,
//! the angle and the torque; the range of the path where the hold fits is offered instead.
//!
//! The accepted body mass follows from the same sweep: segment masses and inertias scale with
//! body mass (anthropometric fractions; the centres of mass do not move), and the equations of
//! motion are linear in the inertial parameters, so each needed torque is a + b·M exactly (a:
//! the device's own links, b: the leg). Two sweeps give a and b at every sample, and the masses
//! for which every |a + b·M| fits are the accepted range.

use serde::Serialize;

use crate::control::feedforward::feedforward;
use crate::knee_joint::KneeBehaviour;
use crate::model::generated::GeneratedLeg;
use crate::model::{LegModel, ModelError, NA};
use crate::patient::{LegGeometry, PLAUSIBLE_BODY_MASS_RANGE_KG};
use crate::reference::{device_reference, heel_motion};
use crate::routine::{RoutineError, TherapySettings, Trajectory};
use crate::safety::SafetyLimits;
use crate::session::patient_knee;
use generated::knee_5bar_leg as leg;

/// The share of the link-torque limit kept for feedback above the feedforward.
pub const FEEDBACK_HEADROOM: f64 = 0.10;
/// Step of the static-hold sweep along the path, °.
pub const HOLD_STEP_DEG: f64 = 1.0;
/// Sampling period of the motion sweep, s.
const MOTION_STEP_S: f64 = 0.01;

/// Which need.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NeedKind {
    /// Holding the leg at rest.
    Hold,
    /// Moving it through the routine.
    Motion,
}

/// The largest torque one joint needs, and where.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TorqueNeed {
    /// 0: Q1, 1: Q2.
    pub joint: usize,
    pub kind: NeedKind,
    /// |τ|, N·m.
    pub torque_nm: f64,
    /// The driven joint ("knee" for the heel slide, "hip" for the raise) and its flexion
    /// there, °.
    pub driven_joint: &'static str,
    pub at_deg: f64,
}

impl std::fmt::Display for TorqueNeed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Q{} needs {:.1} N·m to {} at {} {:.0}°",
            self.joint + 1,
            self.torque_nm,
            match self.kind {
                NeedKind::Hold => "hold the leg",
                NeedKind::Motion => "move the leg",
            },
            self.driven_joint,
            self.at_deg
        )
    }
}

/// The verdict of the capacity check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Capacity {
    /// The link torque the feedforward may use, N·m.
    pub usable_nm: f64,
    /// The driven joint ("knee" or "hip") and the path's range, °.
    pub driven_joint: &'static str,
    pub rom_deg: [f64; 2],
    /// The largest static-hold and motion needs of each joint.
    pub hold: [TorqueNeed; NA],
    pub motion: [TorqueNeed; NA],
    /// Whether every need fits.
    pub ok: bool,
    /// The largest contiguous part of the path (°) where the hold fits, when not all of it does.
    pub servable_rom_deg: Option<[f64; 2]>,
    /// Body masses (kg) this height and routine can be served for, hold and motion, within the
    /// plausible range; None when none fits.
    pub body_mass_range_kg: Option<[f64; 2]>,
}

impl Capacity {
    /// The need that exceeds the capacity most, if any (a hold before a motion: a leg that
    /// cannot be held cannot be stopped safely either).
    pub fn limiting(&self) -> Option<TorqueNeed> {
        let over = |needs: &[TorqueNeed; NA]| {
            needs
                .iter()
                .filter(|n| !crate::safety::within(n.torque_nm, self.usable_nm))
                .copied()
                .max_by(|a, b| a.torque_nm.total_cmp(&b.torque_nm))
        };
        over(&self.hold).or_else(|| over(&self.motion))
    }

    /// One sentence for a refusal.
    pub fn refusal(&self, body_mass_kg: f64) -> Option<String> {
        let need = self.limiting()?;
        let mut s = format!(
            "the device cannot serve this patient: {need}, above the {:.0} N·m available \
             ({:.0} % of the {:.0} N·m link-torque limit kept for feedback)",
            self.usable_nm,
            FEEDBACK_HEADROOM * 100.0,
            self.usable_nm / (1.0 - FEEDBACK_HEADROOM)
        );
        match self.servable_rom_deg {
            Some([lo, hi]) => s.push_str(&format!(
                "; the hold fits for {} {lo:.0}–{hi:.0}° (set the range to that)",
                self.driven_joint
            )),
            None => s.push_str("; no part of the range can be held"),
        }
        match self.body_mass_range_kg {
            Some([lo, hi]) => s.push_str(&format!(
                "; at this height the routine serves {lo:.1}–{hi:.1} kg ({body_mass_kg:.1} kg \
                 given)"
            )),
            None => s.push_str("; at this height no body mass can be served"),
        }
        Some(s)
    }
}

/// Why the check could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CapacityError {
    #[error("routine: {0}")]
    Routine(#[from] RoutineError),
    #[error("model: {0}")]
    Model(#[from] ModelError),
}

/// The per-sample needed torques of one sweep: (joint torques, path angle °, kind).
type Needs = Vec<([f64; NA], f64, NeedKind)>;

fn needs<M: LegModel>(
    model: &M,
    knee: KneeBehaviour,
    settings: &TherapySettings,
    geometry: &LegGeometry,
) -> Result<Needs, CapacityError> {
    let mut out = Vec::new();
    // One full-range cycle at the session's speed and acceleration: the peaks of the whole
    // session (the warm-up cycles are shorter, the repetitions the same).
    let cycle = TherapySettings {
        warm_up_cycles: 0,
        repetitions: 1,
        pause_at_extension_s: 0.1,
        pause_at_flexion_s: 0.1,
        ..settings.clone()
    };
    let trajectory = Trajectory::plan(&cycle, geometry)?;
    let driven = trajectory.path().driven_joint();
    let [lo, hi] = trajectory.path_range();
    let p = model.leg_parameters();
    let zero = [0.0; NA];
    let steps = ((hi - lo).to_degrees() / HOLD_STEP_DEG).ceil().max(1.0) as usize;
    for k in 0..=steps {
        let s = (lo + (hi - lo) * k as f64 / steps as f64).min(hi);
        let joints = trajectory.path().at(s).joints;
        let rho = [std::f64::consts::PI - joints[0], joints[1]];
        let (heel, _, _) = heel_motion(
            model.hip(),
            p.thigh_length,
            p.shank_length,
            rho,
            [0.0; 2],
            [0.0; 2],
        );
        let q = model.foot_inverse_kinematics(&heel, &model.working_modes())?;
        let f = feedforward(model, knee, &q, &zero, &zero)?;
        out.push((f.tau, s.to_degrees(), NeedKind::Hold));
    }
    let mut t = trajectory.start_time();
    while t <= trajectory.end_time() {
        let sample = trajectory.sample(t)?;
        let r = device_reference(model, &sample)?;
        let f = feedforward(model, knee, &r.q, &r.qd_a, &r.qdd_a)?;
        let angle = sample.patient.position[driven].to_degrees();
        out.push((f.tau, angle, NeedKind::Motion));
        t += MOTION_STEP_S;
    }
    Ok(out)
}

fn peak(needs: &Needs, joint: usize, kind: NeedKind, driven_joint: &'static str) -> TorqueNeed {
    let mut best = TorqueNeed {
        joint,
        kind,
        driven_joint,
        torque_nm: 0.0,
        at_deg: f64::NAN,
    };
    for (tau, at, k) in needs {
        // NaN wins: a torque that cannot be computed is not known to fit.
        if *k == kind && !crate::safety::within(tau[joint].abs(), best.torque_nm) {
            best.torque_nm = tau[joint].abs();
            best.at_deg = *at;
        }
    }
    best
}

/// The leg parameters for another body mass: segment masses and inertias scale with it.
pub fn with_body_mass(params: &leg::Params, from_kg: f64, to_kg: f64) -> leg::Params {
    let k = to_kg / from_kg;
    leg::Params {
        thigh_mass: params.thigh_mass * k,
        shank_mass: params.shank_mass * k,
        thigh_inertia: params.thigh_inertia * k,
        shank_inertia: params.shank_inertia * k,
        ..*params
    }
}

/// The capacity check for the patient placed in `params` (body mass `body_mass_kg`) and the
/// session `settings`, with the limits the session will run with.
pub fn check_capacity(
    params: &leg::Params,
    body_mass_kg: f64,
    settings: &TherapySettings,
    limits: &SafetyLimits,
) -> Result<Capacity, CapacityError> {
    let usable = limits
        .max_link_torque
        .min(limits.max_spring_torque)
        .min(crate::sim::devices::SensorConfig::default().drive_torque_limit)
        * (1.0 - FEEDBACK_HEADROOM);
    let knee = patient_knee(settings).behaviour;
    let geometry = LegGeometry::new(params.thigh_length, params.shank_length)
        .map_err(|e| ModelError::Backend(e.to_string()))?;
    let model = GeneratedLeg::new(*params)?;
    let here = needs(&model, knee, settings, &geometry)?;
    let driven_joint = match settings.exercise {
        crate::routine::Exercise::HeelSlide => "knee",
        crate::routine::Exercise::StraightLegRaise => "hip",
    };
    let hold = std::array::from_fn(|j| peak(&here, j, NeedKind::Hold, driven_joint));
    let motion = std::array::from_fn(|j| peak(&here, j, NeedKind::Motion, driven_joint));
    let fits = |tau: &[f64; NA]| tau.iter().all(|t| t.abs() <= usable);
    let ok = here.iter().all(|(tau, _, _)| fits(tau));

    // The largest run of hold samples that fit (the path is swept from its extension end).
    let mut servable = None;
    if !ok {
        let mut best: Option<(f64, f64)> = None;
        let mut run: Option<(f64, f64)> = None;
        for (tau, at, kind) in &here {
            if *kind != NeedKind::Hold {
                continue;
            }
            if fits(tau) {
                run = Some(run.map_or((*at, *at), |(a, _)| (a, *at)));
                if let Some((a, b)) = run
                    && best.is_none_or(|(c, d)| b - a > d - c)
                {
                    best = Some((a, b));
                }
            } else {
                run = None;
            }
        }
        servable = best.map(|(a, b)| [a, b]);
    }

    // Linear in body mass: a second sweep at twice the mass gives each sample's slope.
    let other = 2.0 * body_mass_kg;
    let model2 = GeneratedLeg::new(with_body_mass(params, body_mass_kg, other))?;
    let there = needs(&model2, knee, settings, &geometry)?;
    let (mut lo, mut hi) = PLAUSIBLE_BODY_MASS_RANGE_KG;
    for ((a_tau, _, _), (b_tau, _, _)) in here.iter().zip(&there) {
        for j in 0..NA {
            // τ(M) = a + b M through (M₀, τ₀) and (2M₀, τ₁).
            let b = (b_tau[j] - a_tau[j]) / body_mass_kg;
            let a = a_tau[j] - b * body_mass_kg;
            // |a + b M| ≤ u  ⇔  (−u − a)/b ≤ M ≤ (u − a)/b (b > 0; reversed for b < 0).
            if b.abs() < 1e-12 {
                if a.abs() > usable {
                    hi = f64::NEG_INFINITY;
                }
                continue;
            }
            let (m1, m2) = ((-usable - a) / b, (usable - a) / b);
            lo = lo.max(m1.min(m2));
            hi = hi.min(m1.max(m2));
        }
    }
    let rom_deg = match here.iter().find(|x| x.2 == NeedKind::Hold) {
        Some(first) => [
            first.1,
            here.iter()
                .rfind(|x| x.2 == NeedKind::Hold)
                .map_or(first.1, |x| x.1),
        ],
        None => [f64::NAN; 2],
    };
    Ok(Capacity {
        usable_nm: usable,
        driven_joint,
        rom_deg,
        hold,
        motion,
        ok,
        servable_rom_deg: servable,
        body_mass_range_kg: (lo <= hi).then_some([lo, hi]),
    })
}
