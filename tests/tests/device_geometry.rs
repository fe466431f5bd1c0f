//! Device geometry: why the five-bar's ground link is L5 = 0.40 m and the table sits 0.45 m below
//! the actuator axes (hip_y = −0.45 m), checked against every patient the device is meant for.
//!
//! Table 3 of the paper gives L1–L4 but not L5 (errata 6), and nothing says where the patient
//! lies in the device frame. This test owns that choice. It has its own five-bar inverse
//! kinematics (two 2R dyads, plain f64, independent of the generator) and walks both therapy
//! routines in patient joint space for heights 1.40–1.90 m (Drillis & Contini: thigh 0.245 H,
//! shank to the heel 0.285 H) and for the paper's own case (thigh 0.42 m, shank 0.32 m):
//!
//! * straight-leg raise: knee locked, hip flexion φ = 0 → [`SLR_TARGET_DEG`];
//! * heel slide: heel on the table, knee flexion κ = 0 → [`KNEE_TARGET_DEG`].
//!
//! For each patient it searches the set-up offset x (heel at (x, hip_y) with the leg straight)
//! and requires, at one x, for every pose of both routines: both chains reach the heel, in the
//! fixed working modes (sin Q3 < 0, sin Q4 > 0) and the fixed assembly mode
//! (sin(θ4 − θ3) > 0, i.e. det ∂Φ/∂(Q3, Q4) < 0), with the serial indices |sin Q3|, |sin Q4|
//! and the parallel index sin(θ4 − θ3) all ≥ [`MARGIN_MIN`], and Q1..Q4 inside the
//! recommended joint limits. The device stands beyond the foot: the heel is at least
//! [`FOOT_CLEARANCE`] beyond the second actuator (x ≥ L5 + clearance), so the patient's leg
//! never passes under the actuators.
//!
//! Run `cargo test -p crosscheck --test device_geometry -- --nocapture` for the tables.

use nalgebra::Matrix2;
use std::f64::consts::PI;

/// Table 3: link lengths (m). L1, L2 are the actuated links at Q1 = (0, 0) and Q2 = (L5, 0);
/// L3 hangs from L1's tip, L4 from L2's tip; the foot P joins L3 and L4.
const L1: f64 = 0.6119;
const L2: f64 = 0.4679;
const L3: f64 = 0.6119;
const L4: f64 = 0.3419;

/// The chosen ground link (m): the maximum of the worst-patient margin over L5 (see
/// `neighbouring_ground_links_are_worse`).
const L5: f64 = 0.40;
/// The chosen table height in the device frame (m): the heel's y when it lies on the table.
const HIP_Y: f64 = -0.45;

/// Range-of-motion targets every patient must reach (degrees).
const SLR_TARGET_DEG: f64 = 60.0;
const KNEE_TARGET_DEG: f64 = 120.0;
/// Transmission margin every pose of both routines must keep (|sin| of the three indices).
const MARGIN_MIN: f64 = 0.30;
/// Heel at least this far beyond the second actuator axis (m), so the device sits past the foot.
const FOOT_CLEARANCE: f64 = 0.05;

/// Recommended joint limits (degrees): the range the routines use for all patients at their
/// best x, plus about 10°. The relative limits exclude 0 and ±180°, so a mechanical stop also
/// keeps each chain in its working mode.
const Q1_LIMITS: (f64, f64) = (-15.0, 75.0);
const Q2_LIMITS: (f64, f64) = (-125.0, 35.0);
const Q3_LIMITS: (f64, f64) = (-135.0, -30.0);
const Q4_LIMITS: (f64, f64) = (10.0, 165.0);

/// Step along each routine (degrees) and of the x search (m).
const ROUTINE_STEP_DEG: f64 = 1.0;
const X_STEP: f64 = 0.0025;
const X_MAX: f64 = 1.4;

/// One patient: thigh (hip–knee) and shank (knee–heel) lengths in metres.
#[derive(Clone, Copy, Debug)]
struct Patient {
    label: &'static str,
    height: f64,
    thigh: f64,
    shank: f64,
}

fn patients() -> Vec<Patient> {
    let mut out: Vec<Patient> = (0..=10)
        .map(|i| {
            let h = 1.40 + 0.05 * f64::from(i);
            Patient {
                label: "table",
                height: h,
                thigh: 0.245 * h,
                shank: (0.246 + 0.039) * h,
            }
        })
        .collect();
    out.push(Patient {
        label: "paper",
        height: 1.70,
        thigh: 0.42,
        shank: 0.32,
    });
    out
}

/// The default patient (1.70 m, 65 kg) of the spec.
fn default_patient() -> Patient {
    Patient {
        label: "default",
        height: 1.70,
        thigh: 0.4165,
        shank: 0.4845,
    }
}

/// The device and its placement: the free design parameters.
#[derive(Clone, Copy, Debug)]
struct Design {
    l5: f64,
    hip_y: f64,
    /// Whether poses must stay inside the recommended joint limits. The limits were read off
    /// the chosen design, so sweeps over other designs leave them out (a fair comparison).
    joint_limits: bool,
}

const CHOSEN: Design = Design {
    l5: L5,
    hip_y: HIP_Y,
    joint_limits: true,
};

/// The chosen design without joint limits: the reference point of the sweeps.
const CHOSEN_UNLIMITED: Design = Design {
    joint_limits: false,
    ..CHOSEN
};

/// Joint angles of the five-bar at one foot position (radians; Q3, Q4 relative to L1, L2).
#[derive(Clone, Copy, Debug)]
struct Joints {
    q1: f64,
    q2: f64,
    q3: f64,
    q4: f64,
}

impl Joints {
    /// Absolute angles of L3 and L4.
    fn theta3(&self) -> f64 {
        self.q1 + self.q3
    }
    fn theta4(&self) -> f64 {
        self.q2 + self.q4
    }
    /// The transmission margin of this pose: the smallest of the serial indices |sin Q3|,
    /// |sin Q4| and the signed parallel index sin(θ4 − θ3) (negative in the other assembly
    /// mode, so a wrong assembly never passes).
    fn margin(&self) -> f64 {
        let serial = self.q3.sin().abs().min(self.q4.sin().abs());
        serial.min((self.theta4() - self.theta3()).sin())
    }
    fn within_limits(&self) -> bool {
        let inside = |q: f64, (lo, hi): (f64, f64)| {
            let d = q.to_degrees();
            lo <= d && d <= hi
        };
        inside(self.q1, Q1_LIMITS)
            && inside(self.q2, Q2_LIMITS)
            && inside(self.q3, Q3_LIMITS)
            && inside(self.q4, Q4_LIMITS)
    }
}

fn wrap(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI { w + 2.0 * PI } else { w }
}

/// 2R dyad from `base` with links `la`, `lb` reaching `p`, in the working mode whose relative
/// elbow angle has the sign `elbow` (±1). Returns (absolute angle of the first link, relative
/// angle of the second), or None when p is outside the annulus |la − lb| ≤ d ≤ la + lb.
fn dyad_ik(base: (f64, f64), la: f64, lb: f64, p: (f64, f64), elbow: f64) -> Option<(f64, f64)> {
    let (dx, dy) = (p.0 - base.0, p.1 - base.1);
    let d2 = dx * dx + dy * dy;
    let d = d2.sqrt();
    if d > la + lb || d < (la - lb).abs() {
        return None;
    }
    let c = ((d2 - la * la - lb * lb) / (2.0 * la * lb)).clamp(-1.0, 1.0);
    let rel = elbow * c.acos();
    let first = dy.atan2(dx) - (lb * rel.sin()).atan2(la + lb * rel.cos());
    Some((wrap(first), rel))
}

/// Chain 1's working mode: elbow with sin Q3 < 0. Chain 2's: sin Q4 > 0.
const ELBOW_1: f64 = -1.0;
const ELBOW_2: f64 = 1.0;

fn five_bar_ik(l5: f64, p: (f64, f64)) -> Option<Joints> {
    let (q1, q3) = dyad_ik((0.0, 0.0), L1, L3, p, ELBOW_1)?;
    let (q2, q4) = dyad_ik((l5, 0.0), L2, L4, p, ELBOW_2)?;
    Some(Joints { q1, q2, q3, q4 })
}

/// Loop closure Φ = L1 e(Q1) + L3 e(Q1+Q3) − (L5, 0) − L2 e(Q2) − L4 e(Q2+Q4).
fn closure(l5: f64, j: &Joints) -> (f64, f64) {
    (
        L1 * j.q1.cos() + L3 * j.theta3().cos() - l5 - L2 * j.q2.cos() - L4 * j.theta4().cos(),
        L1 * j.q1.sin() + L3 * j.theta3().sin() - L2 * j.q2.sin() - L4 * j.theta4().sin(),
    )
}

/// The two routines, as heel offsets from the hip.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Routine {
    StraightLegRaise,
    HeelSlide,
}

impl Routine {
    /// Heel − hip at routine angle `deg` (hip flexion for the raise, knee flexion for the slide).
    fn heel_offset(self, patient: &Patient, deg: f64) -> (f64, f64) {
        let a = deg.to_radians();
        let (t, s) = (patient.thigh, patient.shank);
        match self {
            Routine::StraightLegRaise => (-(t + s) * a.cos(), (t + s) * a.sin()),
            Routine::HeelSlide => (-(t * t + s * s + 2.0 * t * s * a.cos()).sqrt(), 0.0),
        }
    }
}

/// Hip position for set-up offset x: the straight leg lies toward the device, heel at (x, hip_y).
fn hip(design: &Design, patient: &Patient, x: f64) -> (f64, f64) {
    (x + patient.thigh + patient.shank, design.hip_y)
}

/// The device pose at one routine angle, if reachable.
fn pose(design: &Design, patient: &Patient, x: f64, routine: Routine, deg: f64) -> Option<Joints> {
    let h = hip(design, patient, x);
    let o = routine.heel_offset(patient, deg);
    five_bar_ik(design.l5, (h.0 + o.0, h.1 + o.1))
}

/// Margin of a pose, −1 when unreachable or outside the joint limits (a hard failure).
fn pose_margin(design: &Design, patient: &Patient, x: f64, routine: Routine, deg: f64) -> f64 {
    match pose(design, patient, x, routine, deg) {
        Some(j) if !design.joint_limits || j.within_limits() => j.margin(),
        _ => -1.0,
    }
}

fn routine_angles(target_deg: f64) -> impl Iterator<Item = f64> {
    let n = (target_deg / ROUTINE_STEP_DEG).round() as usize;
    (0..=n).map(|i| i as f64 * ROUTINE_STEP_DEG)
}

/// Minimum margin along a routine up to `target_deg`; stops early once below `floor` (the
/// caller only needs to know it lost).
fn routine_margin(
    design: &Design,
    patient: &Patient,
    x: f64,
    routine: Routine,
    target_deg: f64,
    floor: f64,
) -> f64 {
    let mut worst = f64::INFINITY;
    for deg in routine_angles(target_deg) {
        worst = worst.min(pose_margin(design, patient, x, routine, deg));
        if worst < floor {
            break;
        }
    }
    worst
}

/// The largest routine angle (whole degrees, ≤ 180) up to which every pose keeps `threshold`.
fn max_rom(design: &Design, patient: &Patient, x: f64, routine: Routine, threshold: f64) -> f64 {
    let mut reached = -1.0;
    for deg in routine_angles(180.0) {
        if pose_margin(design, patient, x, routine, deg) < threshold {
            break;
        }
        reached = deg;
    }
    reached
}

/// The best set-up of one patient: the x maximising the smaller routine margin.
#[derive(Clone, Copy, Debug)]
struct Setup {
    x: f64,
    margin: f64,
}

fn best_setup(design: &Design, patient: &Patient, slr_deg: f64, knee_deg: f64) -> Setup {
    let x_min = design.l5 + FOOT_CLEARANCE;
    let n = ((X_MAX - x_min) / X_STEP).floor() as usize;
    let mut best = Setup {
        x: x_min,
        margin: -1.0,
    };
    for i in 0..=n {
        let x = x_min + i as f64 * X_STEP;
        let slr = routine_margin(
            design,
            patient,
            x,
            Routine::StraightLegRaise,
            slr_deg,
            best.margin,
        );
        if slr <= best.margin {
            continue;
        }
        let knee = routine_margin(
            design,
            patient,
            x,
            Routine::HeelSlide,
            knee_deg,
            best.margin,
        );
        let m = slr.min(knee);
        if m > best.margin {
            best = Setup { x, margin: m };
        }
    }
    best
}

/// The worst patient's best-set-up margin: the figure of merit of a design.
fn worst_patient_margin(design: &Design, slr_deg: f64, knee_deg: f64) -> f64 {
    patients()
        .iter()
        .map(|p| best_setup(design, p, slr_deg, knee_deg).margin)
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn dyad_ik_reaches_the_foot_in_the_chosen_modes() {
    // Round trip through the closure on a grid of the therapy region: both chains end at P,
    // in the requested elbow signs, and the two branches of a dyad are distinct.
    let mut checked = 0;
    for i in 0..=20 {
        for k in 0..=20 {
            let p = (0.3 + 0.05 * f64::from(i), -0.5 + 0.05 * f64::from(k));
            let Some(j) = five_bar_ik(L5, p) else {
                continue;
            };
            let tip1 = (
                L1 * j.q1.cos() + L3 * j.theta3().cos(),
                L1 * j.q1.sin() + L3 * j.theta3().sin(),
            );
            assert!(
                (tip1.0 - p.0).hypot(tip1.1 - p.1) < 1e-12,
                "chain 1 misses {p:?}"
            );
            let r = closure(L5, &j);
            assert!(r.0.hypot(r.1) < 1e-12, "closure residual {r:?} at {p:?}");
            assert!(
                j.q3.sin() <= 0.0 && j.q4.sin() >= 0.0,
                "wrong working mode at {p:?}"
            );
            checked += 1;
        }
    }
    assert!(checked > 100, "only {checked} grid points reachable");
    let a = dyad_ik((0.0, 0.0), L1, L3, (0.8, 0.1), 1.0).unwrap();
    let b = dyad_ik((0.0, 0.0), L1, L3, (0.8, 0.1), -1.0).unwrap();
    assert!((a.0 - b.0).abs() > 0.1 && (a.1 + b.1).abs() < 1e-12);
    assert!(dyad_ik((0.0, 0.0), L1, L3, (1.3, 0.0), 1.0).is_none());
    assert!(dyad_ik((L5, 0.0), L2, L4, (L5 + 0.1, 0.0), 1.0).is_none());
}

#[test]
fn every_patient_has_a_setup_with_margin() {
    let design = CHOSEN;
    println!(
        "L5 = {L5} m, hip_y = {HIP_Y} m; targets: straight-leg raise {SLR_TARGET_DEG}°, \
         heel slide {KNEE_TARGET_DEG}°; margin ≥ {MARGIN_MIN}"
    );
    println!(
        "{:>8} {:>6} {:>6} {:>6} {:>7} {:>15} {:>8} {:>8} {:>8} {:>8}",
        "patient",
        "H",
        "thigh",
        "shank",
        "best x",
        "x with margin",
        "m_raise",
        "m_slide",
        "max φ°",
        "max κ°"
    );
    // Range of Q1..Q4 (degrees) used by all patients at their best x.
    let mut ranges = [(f64::INFINITY, f64::NEG_INFINITY); 4];
    let mut all = patients();
    all.push(default_patient());
    for p in &all {
        let setup = best_setup(&design, p, SLR_TARGET_DEG, KNEE_TARGET_DEG);
        let m_raise = routine_margin(
            &design,
            p,
            setup.x,
            Routine::StraightLegRaise,
            SLR_TARGET_DEG,
            -2.0,
        );
        let m_slide = routine_margin(
            &design,
            p,
            setup.x,
            Routine::HeelSlide,
            KNEE_TARGET_DEG,
            -2.0,
        );
        let rom_raise = max_rom(&design, p, setup.x, Routine::StraightLegRaise, MARGIN_MIN);
        let rom_slide = max_rom(&design, p, setup.x, Routine::HeelSlide, MARGIN_MIN);
        let (lo, hi) = margin_window(&design, p);
        println!(
            "{:>8} {:>6.2} {:>6.3} {:>6.3} {:>7.4} {:>7.4}..{:<6.4} {:>8.3} {:>8.3} {:>8.0} {:>8.0}",
            p.label,
            p.height,
            p.thigh,
            p.shank,
            setup.x,
            lo,
            hi,
            m_raise,
            m_slide,
            rom_raise,
            rom_slide
        );
        assert!(
            setup.margin >= MARGIN_MIN,
            "{} {:.2} m: best margin {:.3} < {MARGIN_MIN}",
            p.label,
            p.height,
            setup.margin
        );
        assert!(rom_raise >= SLR_TARGET_DEG && rom_slide >= KNEE_TARGET_DEG);
        // The poses really close the loop, with one assembly mode: det ∂Φ/∂(Q3, Q4) < 0.
        for routine in [Routine::StraightLegRaise, Routine::HeelSlide] {
            let target = match routine {
                Routine::StraightLegRaise => SLR_TARGET_DEG,
                Routine::HeelSlide => KNEE_TARGET_DEG,
            };
            for deg in routine_angles(target) {
                let j = pose(&design, p, setup.x, routine, deg).unwrap();
                for (r, q) in ranges.iter_mut().zip([j.q1, j.q2, j.q3, j.q4]) {
                    *r = (r.0.min(q.to_degrees()), r.1.max(q.to_degrees()));
                }
                let r = closure(L5, &j);
                assert!(r.0.hypot(r.1) < 1e-12);
                assert!(passive_determinant(L5, &j) < 0.0, "assembly mode flips");
            }
        }
    }
    for (name, (lo, hi)) in ["Q1", "Q2", "Q3", "Q4"].iter().zip(ranges) {
        println!("{name} used: {lo:7.1}° .. {hi:7.1}°");
    }
}

/// The x interval (first and last grid x) over which both routines keep [`MARGIN_MIN`].
fn margin_window(design: &Design, patient: &Patient) -> (f64, f64) {
    let x_min = design.l5 + FOOT_CLEARANCE;
    let n = ((X_MAX - x_min) / X_STEP).floor() as usize;
    let good: Vec<f64> = (0..=n)
        .map(|i| x_min + i as f64 * X_STEP)
        .filter(|&x| {
            [
                (Routine::StraightLegRaise, SLR_TARGET_DEG),
                (Routine::HeelSlide, KNEE_TARGET_DEG),
            ]
            .iter()
            .all(|&(r, t)| routine_margin(design, patient, x, r, t, MARGIN_MIN) >= MARGIN_MIN)
        })
        .collect();
    (
        good.first().copied().unwrap_or(f64::NAN),
        good.last().copied().unwrap_or(f64::NAN),
    )
}

/// det ∂Φ/∂(Q3, Q4) by central differences (= −L3 L4 sin(θ4 − θ3)).
fn passive_determinant(l5: f64, j: &Joints) -> f64 {
    let h = 1e-6;
    let d = |dq3: f64, dq4: f64| {
        let plus = closure(
            l5,
            &Joints {
                q3: j.q3 + dq3,
                q4: j.q4 + dq4,
                ..*j
            },
        );
        let minus = closure(
            l5,
            &Joints {
                q3: j.q3 - dq3,
                q4: j.q4 - dq4,
                ..*j
            },
        );
        (
            (plus.0 - minus.0) / (2.0 * h),
            (plus.1 - minus.1) / (2.0 * h),
        )
    };
    let c3 = d(h, 0.0);
    let c4 = d(0.0, h);
    let det = Matrix2::new(c3.0, c4.0, c3.1, c4.1).determinant();
    let analytic = -L3 * L4 * (j.theta4() - j.theta3()).sin();
    assert!((det - analytic).abs() < 1e-6, "{det} vs {analytic}");
    det
}

#[test]
fn leg_loop_is_in_the_positive_knee_branch_during_the_heel_slide() {
    // Φ_leg = hip + T e(ρ1) + S e(ρ1 + ρ2) − P; in the heel slide ρ2 = κ > 0 (flexion is
    // counter-clockwise), the knee rises above the table and det ∂Φ_leg/∂(ρ1, ρ2) = T S sin ρ2 > 0.
    // At κ = 0 (and throughout the straight-leg raise) the leg dyad is stretched: det = 0.
    let p = default_patient();
    let (t, s) = (p.thigh, p.shank);
    let setup = best_setup(&CHOSEN, &p, SLR_TARGET_DEG, KNEE_TARGET_DEG);
    let h = hip(&CHOSEN, &p, setup.x);
    for deg in routine_angles(KNEE_TARGET_DEG).skip(1) {
        let o = Routine::HeelSlide.heel_offset(&p, deg);
        let heel = (h.0 + o.0, h.1 + o.1);
        // Knee above the table: the leg dyad from the hip with the knee on the upper side.
        let (rho1, rho2) = dyad_ik(h, t, s, heel, 1.0).unwrap();
        assert!(
            (rho2.to_degrees() - deg).abs() < 1e-6,
            "ρ2 = {rho2} at κ = {deg}"
        );
        assert!(rho1.sin() > 0.0, "knee below the table at κ = {deg}");
        let phi = |r1: f64, r2: f64| {
            (
                h.0 + t * r1.cos() + s * (r1 + r2).cos() - heel.0,
                h.1 + t * r1.sin() + s * (r1 + r2).sin() - heel.1,
            )
        };
        let e = 1e-6;
        let d1 = phi(rho1 + e, rho2);
        let d1m = phi(rho1 - e, rho2);
        let d2 = phi(rho1, rho2 + e);
        let d2m = phi(rho1, rho2 - e);
        let c1 = ((d1.0 - d1m.0) / (2.0 * e), (d1.1 - d1m.1) / (2.0 * e));
        let c2 = ((d2.0 - d2m.0) / (2.0 * e), (d2.1 - d2m.1) / (2.0 * e));
        let det = Matrix2::new(c1.0, c2.0, c1.1, c2.1).determinant();
        assert!(det > 0.0 && (det - t * s * rho2.sin()).abs() < 1e-6);
    }
}

#[test]
fn neighbouring_ground_links_are_worse() {
    // The worst-patient margin (each patient at their best x) as a function of L5 with the
    // table at the chosen height, and as a function of the table height with the chosen L5:
    // the chosen point is the maximum of both sweeps (grid 0.05 m in L5, 0.02 m in hip_y).
    // (An exploration over L5 0.05–1.2 m, hip_y −1…1 m, x and all four working modes and both
    // assembly modes found the same optimum; these sweeps keep its neighbourhood checked.)
    let (slr, knee) = (SLR_TARGET_DEG, KNEE_TARGET_DEG);
    let chosen = worst_patient_margin(&CHOSEN_UNLIMITED, slr, knee);
    // The joint limits cost the chosen design nothing.
    let limited = worst_patient_margin(&CHOSEN, slr, knee);
    assert!(
        (limited - chosen).abs() < 1e-12,
        "limits bind: {limited} vs {chosen}"
    );
    println!("worst-patient margin vs L5 (hip_y = {HIP_Y}):");
    let mut l5_sweep = Vec::new();
    for i in 0..=8 {
        let l5 = 0.20 + 0.05 * f64::from(i);
        let m = worst_patient_margin(
            &Design {
                l5,
                ..CHOSEN_UNLIMITED
            },
            slr,
            knee,
        );
        println!("  L5 = {l5:.2}: {m:.3}");
        l5_sweep.push((l5, m));
    }
    println!("worst-patient margin vs hip_y (L5 = {L5}):");
    let mut hip_sweep = Vec::new();
    for i in 0..=8 {
        let hip_y = HIP_Y + 0.02 * (f64::from(i) - 4.0);
        let m = worst_patient_margin(
            &Design {
                hip_y,
                ..CHOSEN_UNLIMITED
            },
            slr,
            knee,
        );
        println!("  hip_y = {hip_y:.2}: {m:.3}");
        hip_sweep.push((hip_y, m));
    }
    for (l5, m) in &l5_sweep {
        assert!(*m <= chosen + 1e-12, "L5 = {l5:.2} beats the chosen one");
    }
    for (hip_y, m) in &hip_sweep {
        assert!(
            *m <= chosen + 1e-12,
            "hip_y = {hip_y:.2} beats the chosen one"
        );
    }
    // The optimum is a real peak, not a plateau: 0.1 m either side loses margin.
    let at = |l5: f64| {
        l5_sweep
            .iter()
            .find(|(v, _)| (v - l5).abs() < 1e-9)
            .map(|(_, m)| *m)
            .unwrap()
    };
    assert!(at(0.30) < chosen - 0.02 && at(0.50) < chosen - 0.02);
    // Far from the choice the targets are not reachable with margin at all.
    assert!(at(0.20) < MARGIN_MIN && at(0.60) < MARGIN_MIN);
}
