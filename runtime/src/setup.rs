//! Setting the device up for a patient: where to place them (x, the offset of the straight
//! leg's heel; the hip is at x + thigh + shank) so that both routines reach the patient's range
//! of motion targets as far from singularities as possible, and how far each routine could go
//! at that x.
//!
//! Along each routine path (1° steps) every pose is solved by the model's IK in the device's
//! working modes; a pose counts with the device margin min(|sin Q3|, |sin Q4|, parallel measure
//! of the device loop in its assembly mode), or −1 when it is unreachable or outside the joint
//! limits. The leg chain's own measure (sin κ) does not depend on x and is reported separately:
//! the straight-leg raise holds the knee near extension, where it is small by design. The x
//! search walks the spec's range on a 2.5 mm grid and refines around the best point to 0.5 mm,
//! maximising the smaller of the two routines' minimum margins.

use generated::knee_5bar_leg as leg;
use serde::Serialize;
use thiserror::Error;

use crate::model::{LegModel, LegPlacement, ModelError, device_margin};
use crate::patient::LegGeometry;
use crate::reference::heel_motion;
use crate::routine::heel_slide_hip_flexion;
use crate::routine::settings::{HIP_ROM_LIMITS_DEG, KNEE_ROM_LIMITS_DEG};

/// The spec's range of x (`knee_5bar_leg.toml`), m.
pub const X_RANGE_M: (f64, f64) = (0.0, 1.5);
/// The transmission margin the device is designed to keep in both routines.
pub const DESIGN_MARGIN: f64 = 0.3;
const X_STEP_M: f64 = 0.0025;
const X_FINE_STEP_M: f64 = 0.0005;
const PATH_STEP_DEG: f64 = 1.0;
const ROM_STEP_DEG: f64 = 0.5;

/// The range of motion both routines must reach (degrees).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SetupTargets {
    /// Straight-leg raise: hip flexion from 0 to this.
    pub slr_hip_max_deg: f64,
    /// The knee flexion the raise holds.
    pub slr_knee_deg: f64,
    /// Heel slide: knee flexion [min, max].
    pub heel_slide_knee_deg: [f64; 2],
}

impl Default for SetupTargets {
    /// SLR to 60° (knee within 5°), heel slide 20°–120°: the targets the device was sized for.
    fn default() -> Self {
        Self {
            slr_hip_max_deg: 60.0,
            slr_knee_deg: crate::routine::settings::DEFAULT_SLR_KNEE_FLEXION_DEG,
            heel_slide_knee_deg: [
                crate::routine::settings::DEFAULT_HEEL_SLIDE_KNEE_MIN_DEG,
                120.0,
            ],
        }
    }
}

/// How far each routine can go at the chosen x with the design margin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReachableRom {
    /// Largest hip flexion of the straight-leg raise (from 0) keeping [`DESIGN_MARGIN`], °.
    pub slr_hip_max_deg: f64,
    /// Largest knee flexion of the heel slide (from its minimum) keeping it, °.
    pub heel_slide_knee_max_deg: f64,
}

/// The chosen set-up.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Setup {
    pub x_m: f64,
    /// min over both routines of the device margin.
    pub margin: f64,
    pub slr_margin: f64,
    pub heel_slide_margin: f64,
    /// The first and last grid x at which both routines keep [`DESIGN_MARGIN`].
    pub x_window_m: Option<[f64; 2]>,
    pub reachable: ReachableRom,
    /// sin of the smallest knee flexion either routine uses (the leg chain's serial measure).
    pub leg_margin: f64,
    pub targets: SetupTargets,
}

/// Why no set-up was found.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SetupError {
    #[error(
        "no placement x in {lo}–{hi} m reaches both routines (straight-leg raise to {slr}°, \
         heel slide to {knee}°) inside the joint limits: best margin {best:.3}"
    )]
    Unreachable {
        lo: f64,
        hi: f64,
        slr: f64,
        knee: f64,
        best: f64,
    },
    #[error("set-up target {field} = {value}° is outside {lo}°–{hi}°")]
    Target {
        field: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
    },
    #[error("model: {0}")]
    Model(#[from] ModelError),
}

/// One routine's path as patient joints (φ_h, κ) in radians at a path angle (degrees).
#[derive(Debug, Clone, Copy)]
enum PathKind {
    Raise { knee: f64 },
    Slide,
}

fn pose_at(kind: PathKind, leg: &LegGeometry, deg: f64) -> [f64; 2] {
    let a = deg.to_radians();
    match kind {
        PathKind::Raise { knee } => [a, knee],
        PathKind::Slide => [heel_slide_hip_flexion(leg, a), a],
    }
}

/// Whether the device coordinates Q1..Q4 of `q` lie within the spec's joint limits
/// (`knee_5bar_leg::JOINT_LIMITS`).
pub fn device_within_limits(q: &[f64]) -> bool {
    q.iter()
        .take(4)
        .zip(leg::JOINT_LIMITS)
        .all(|(v, (lo, hi))| (lo..=hi).contains(v))
}

/// The device margin of one patient pose, −1 when unreachable or outside the joint limits.
fn pose_margin<M: LegModel>(model: &M, leg: &LegGeometry, patient: [f64; 2]) -> f64 {
    let rho = [std::f64::consts::PI - patient[0], patient[1]];
    let (heel, _, _) = heel_motion(model.hip(), leg.thigh, leg.shank, rho, [0.0; 2], [0.0; 2]);
    match model.foot_inverse_kinematics(&heel, &model.working_modes()) {
        Ok(q) if device_within_limits(&q) => {
            device_margin(&model.serial_measures(&q), model.parallel_measures(&q)[0])
        }
        _ => -1.0,
    }
}

fn path_angles(from: f64, to: f64, step: f64) -> impl Iterator<Item = f64> {
    let n = ((to - from) / step).ceil().max(0.0) as usize;
    (0..=n).map(move |i| (from + i as f64 * step).min(to))
}

/// Minimum margin along a path, stopping early once below `floor`.
fn path_margin<M: LegModel>(
    model: &M,
    leg: &LegGeometry,
    kind: PathKind,
    from: f64,
    to: f64,
    floor: f64,
) -> f64 {
    let mut worst = f64::INFINITY;
    for deg in path_angles(from, to, PATH_STEP_DEG) {
        worst = worst.min(pose_margin(model, leg, pose_at(kind, leg, deg)));
        if worst < floor {
            break;
        }
    }
    worst
}

/// The largest path angle from `from` up to `limit` reached while every pose keeps `threshold`.
fn reach<M: LegModel>(
    model: &M,
    leg: &LegGeometry,
    kind: PathKind,
    from: f64,
    limit: f64,
    threshold: f64,
) -> f64 {
    let mut reached = f64::NAN;
    for deg in path_angles(from, limit, ROM_STEP_DEG) {
        if pose_margin(model, leg, pose_at(kind, leg, deg)) < threshold {
            break;
        }
        reached = deg;
    }
    reached
}

fn check_target(field: &'static str, value: f64, (lo, hi): (f64, f64)) -> Result<(), SetupError> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(SetupError::Target {
            field,
            value,
            lo,
            hi,
        })
    }
}

/// Chooses x for the leg `leg` (its x is ignored) and reports the reachable range of motion.
/// `make` builds the model for a placement (the generated model in the runtime, the numeric
/// one in tests).
pub fn choose_placement<M: LegModel>(
    leg: &leg::Params,
    targets: &SetupTargets,
    make: impl Fn(leg::Params) -> Result<M, ModelError>,
) -> Result<Setup, SetupError> {
    check_target("slr hip max", targets.slr_hip_max_deg, HIP_ROM_LIMITS_DEG)?;
    check_target("slr knee", targets.slr_knee_deg, KNEE_ROM_LIMITS_DEG)?;
    check_target(
        "heel slide knee min",
        targets.heel_slide_knee_deg[0],
        KNEE_ROM_LIMITS_DEG,
    )?;
    check_target(
        "heel slide knee max",
        targets.heel_slide_knee_deg[1],
        KNEE_ROM_LIMITS_DEG,
    )?;
    let geometry = LegGeometry::new(leg.thigh_length, leg.shank_length)
        .map_err(|e| ModelError::Backend(e.to_string()))?;
    let raise = PathKind::Raise {
        knee: targets.slr_knee_deg.to_radians(),
    };
    let [knee_min, knee_max] = targets.heel_slide_knee_deg;
    let evaluate = |x: f64, floor: f64| -> Result<(f64, f64), SetupError> {
        let model = make(leg.at_x(x))?;
        let slr = path_margin(
            &model,
            &geometry,
            raise,
            0.0,
            targets.slr_hip_max_deg,
            floor,
        );
        if slr <= floor {
            return Ok((slr, f64::NEG_INFINITY));
        }
        let slide = path_margin(
            &model,
            &geometry,
            PathKind::Slide,
            knee_min,
            knee_max,
            floor,
        );
        Ok((slr, slide))
    };

    let grid = |lo: f64, hi: f64, step: f64| {
        let n = ((hi - lo) / step).round() as usize;
        (0..=n).map(move |i| (lo + i as f64 * step).min(hi))
    };
    let mut best: (f64, f64) = (f64::NAN, -2.0);
    let mut window: Option<[f64; 2]> = None;
    for x in grid(X_RANGE_M.0, X_RANGE_M.1, X_STEP_M) {
        // Floor: only better points and the window's edges matter.
        let floor = best.1.min(DESIGN_MARGIN);
        let (slr, slide) = evaluate(x, floor)?;
        let m = slr.min(slide);
        if m >= DESIGN_MARGIN {
            window = Some(match window {
                None => [x, x],
                Some([lo, _]) => [lo, x],
            });
        }
        if m > best.1 {
            best = (x, m);
        }
    }
    if best.1.is_nan() || best.1 <= 0.0 {
        return Err(SetupError::Unreachable {
            lo: X_RANGE_M.0,
            hi: X_RANGE_M.1,
            slr: targets.slr_hip_max_deg,
            knee: knee_max,
            best: best.1,
        });
    }
    let (lo, hi) = (
        (best.0 - X_STEP_M).max(X_RANGE_M.0),
        (best.0 + X_STEP_M).min(X_RANGE_M.1),
    );
    for x in grid(lo, hi, X_FINE_STEP_M) {
        let (slr, slide) = evaluate(x, best.1)?;
        if slr.min(slide) > best.1 {
            best = (x, slr.min(slide));
        }
    }
    let x = best.0;
    let model = make(leg.at_x(x))?;
    let slr_margin = path_margin(&model, &geometry, raise, 0.0, targets.slr_hip_max_deg, -2.0);
    let heel_slide_margin =
        path_margin(&model, &geometry, PathKind::Slide, knee_min, knee_max, -2.0);
    let reachable = ReachableRom {
        slr_hip_max_deg: reach(
            &model,
            &geometry,
            raise,
            0.0,
            HIP_ROM_LIMITS_DEG.1,
            DESIGN_MARGIN,
        ),
        heel_slide_knee_max_deg: reach(
            &model,
            &geometry,
            PathKind::Slide,
            knee_min,
            KNEE_ROM_LIMITS_DEG.1,
            DESIGN_MARGIN,
        ),
    };
    Ok(Setup {
        x_m: x,
        margin: slr_margin.min(heel_slide_margin),
        slr_margin,
        heel_slide_margin,
        x_window_m: window,
        reachable,
        leg_margin: targets.slr_knee_deg.min(knee_min).to_radians().sin(),
        targets: *targets,
    })
}

/// The patient placed for `targets` on the generated model: the set-up and the leg model's
/// runtime parameters at the chosen x (the table at [`crate::model::HIP_Y_M`]).
pub fn place_patient(
    patient: &crate::patient::Patient,
    targets: &SetupTargets,
) -> Result<(Setup, leg::Params), SetupError> {
    let leg = leg::Params::for_patient(patient, X_RANGE_M.0, crate::model::HIP_Y_M);
    let setup = choose_placement(&leg, targets, crate::model::generated::GeneratedLeg::new)?;
    let placed = leg.at_x(setup.x_m);
    Ok((setup, placed))
}
