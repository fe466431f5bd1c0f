//! Routines: heel-slide geometry by the leg's forward kinematics, trajectory continuity, speed
//! and acceleration limits, exact end points, warm-up growth, pauses, and reverse-on-load.

use runtime::patient::{LegGeometry, PatientSpec};
use runtime::routine::{
    Exercise, JointMotion, Motion, Phase, RoutineError, TherapySettings, Trajectory,
    heel_slide_hip_flexion,
};

const HIP: [f64; 2] = [0.85, -0.45];

fn reference_leg() -> LegGeometry {
    PatientSpec::new(1.75, 75.0).build().unwrap().leg_geometry()
}

/// The paper's case: thigh longer than the shank (the other sign of S² − T²).
fn paper_leg() -> LegGeometry {
    PatientSpec::new(1.70, 65.0)
        .measured_thigh(0.42)
        .measured_leg(0.32)
        .build()
        .unwrap()
        .leg_geometry()
}

fn quick(exercise: Exercise) -> TherapySettings {
    let base = match exercise {
        Exercise::StraightLegRaise => TherapySettings::straight_leg_raise(60.0),
        Exercise::HeelSlide => TherapySettings::heel_slide(120.0),
    };
    TherapySettings {
        speed_deg_per_min: 230.0,
        max_acceleration_deg_per_s2: 5.0,
        pause_at_extension_s: 1.5,
        pause_at_flexion_s: 2.5,
        warm_up_cycles: 3,
        repetitions: 2,
        ..base
    }
}

fn times(traj: &Trajectory, dt: f64) -> impl Iterator<Item = f64> + '_ {
    let n = (traj.duration() / dt).ceil() as usize;
    (0..=n).map(move |i| (traj.start_time() + i as f64 * dt).min(traj.end_time()))
}

fn max_abs(m: &[f64; 2]) -> f64 {
    m[0].abs().max(m[1].abs())
}

#[test]
fn heel_slide_keeps_the_heel_on_the_table() {
    for leg in [reference_leg(), paper_leg()] {
        let traj = Trajectory::plan(&quick(Exercise::HeelSlide), &leg).unwrap();
        let mut furthest_flexion: f64 = 0.0;
        for t in times(&traj, 0.05) {
            let s = traj.sample(t).unwrap();
            let [rho1, rho2] = s.leg.position;
            let [w1, w2] = s.leg.velocity;
            let [a1, a2] = s.leg.acceleration;
            let (_, heel) = leg.knee_and_heel(HIP, rho1, rho2);
            assert!(
                (heel[1] - HIP[1]).abs() < 1e-12,
                "t {t}: heel y {}",
                heel[1]
            );
            assert!(heel[0] < HIP[0], "the heel stays on the device's side");
            // Hip–heel distance from the triangle: d² = T² + S² + 2TS cos κ.
            let d2 =
                leg.thigh.powi(2) + leg.shank.powi(2) + 2.0 * leg.thigh * leg.shank * rho2.cos();
            assert!(((HIP[0] - heel[0]).powi(2) - d2).abs() < 1e-12);
            // Vertical heel velocity and acceleration vanish too (checks the chain rule).
            let (t_, s_) = (leg.thigh, leg.shank);
            let c1 = rho1.cos();
            let c12 = (rho1 + rho2).cos();
            let s1 = rho1.sin();
            let s12 = (rho1 + rho2).sin();
            let heel_vy = t_ * c1 * w1 + s_ * c12 * (w1 + w2);
            let heel_ay =
                t_ * (c1 * a1 - s1 * w1 * w1) + s_ * (c12 * (a1 + a2) - s12 * (w1 + w2).powi(2));
            assert!(heel_vy.abs() < 1e-12, "t {t}: {heel_vy}");
            assert!(heel_ay.abs() < 1e-12, "t {t}: {heel_ay}");
            furthest_flexion = furthest_flexion.max(s.patient.position[1]);
        }
        assert!((furthest_flexion - 120f64.to_radians()).abs() < 1e-3);
    }
}

#[test]
fn heel_slide_hip_angle_closed_form() {
    let leg = LegGeometry::new(0.40, 0.40).unwrap();
    // Isosceles triangle: the hip angle is half the knee flexion.
    for k in 0..=14 {
        let kappa = f64::from(k) * 10f64.to_radians();
        assert!((heel_slide_hip_flexion(&leg, kappa) - kappa / 2.0).abs() < 1e-14);
    }
    let leg = reference_leg();
    assert_eq!(heel_slide_hip_flexion(&leg, 0.0), 0.0);
    // Reference adult at 140° knee flexion: about 82° of hip flexion, within the hip range.
    let phi = heel_slide_hip_flexion(&leg, 140f64.to_radians()).to_degrees();
    assert!((81.0..83.0).contains(&phi), "{phi}");
}

#[test]
fn segments_join_with_continuous_position_velocity_and_acceleration() {
    for exercise in [Exercise::StraightLegRaise, Exercise::HeelSlide] {
        let traj = Trajectory::plan(&quick(exercise), &reference_leg()).unwrap();
        let eps = 1e-6;
        for span in traj.phases() {
            for t in [span.start_s, span.end_s] {
                let before = traj.sample(t - eps).unwrap().patient;
                let at = traj.sample(t).unwrap().patient;
                let after = traj.sample(t + eps).unwrap().patient;
                for j in 0..2 {
                    for m in [before, after] {
                        assert!(
                            (m.position[j] - at.position[j]).abs() < 1e-8,
                            "{exercise:?} t {t}"
                        );
                        assert!(
                            (m.velocity[j] - at.velocity[j]).abs() < 1e-7,
                            "{exercise:?} t {t}"
                        );
                        assert!(
                            (m.acceleration[j] - at.acceleration[j]).abs() < 1e-5,
                            "{exercise:?} t {t}: {} vs {}",
                            m.acceleration[j],
                            at.acceleration[j]
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn velocity_and_acceleration_are_the_derivatives_of_position() {
    let traj = Trajectory::plan(&quick(Exercise::HeelSlide), &reference_leg()).unwrap();
    let h = 1e-4;
    for t in times(&traj, 0.73) {
        let m = traj.sample(t).unwrap().leg;
        let (p_minus, p_plus) = (
            traj.sample(t - h).unwrap().leg,
            traj.sample(t + h).unwrap().leg,
        );
        for j in 0..2 {
            let v = (p_plus.position[j] - p_minus.position[j]) / (2.0 * h);
            let a = (p_plus.velocity[j] - p_minus.velocity[j]) / (2.0 * h);
            assert!((v - m.velocity[j]).abs() < 1e-8, "t {t} joint {j}");
            assert!((a - m.acceleration[j]).abs() < 1e-6, "t {t} joint {j}");
        }
    }
}

#[test]
fn peak_speed_equals_the_setting_and_acceleration_respects_the_limit() {
    for exercise in [Exercise::StraightLegRaise, Exercise::HeelSlide] {
        let settings = quick(exercise);
        let traj = Trajectory::plan(&settings, &reference_leg()).unwrap();
        let v_max = settings.speed_deg_per_min.to_radians() / 60.0;
        let a_max = settings.max_acceleration_deg_per_s2.to_radians();
        let (mut v_peak, mut a_peak) = (0.0_f64, 0.0_f64);
        for t in times(&traj, 0.01) {
            let m = traj.sample(t).unwrap().patient;
            v_peak = v_peak.max(max_abs(&m.velocity));
            a_peak = a_peak.max(max_abs(&m.acceleration));
        }
        assert!(
            v_peak <= v_max * (1.0 + 1e-9),
            "{exercise:?}: {v_peak} > {v_max}"
        );
        assert!(
            v_peak >= v_max * (1.0 - 1e-5),
            "{exercise:?}: {v_peak} < {v_max}"
        );
        assert!(
            a_peak <= a_max * (1.0 + 1e-9),
            "{exercise:?}: {a_peak} > {a_max}"
        );
    }
}

#[test]
fn short_fast_moves_are_stretched_to_the_acceleration_limit() {
    let settings = TherapySettings {
        hip_rom_deg: [0.0, 5.0],
        speed_deg_per_min: 230.0,
        max_acceleration_deg_per_s2: 0.5,
        warm_up_cycles: 0,
        repetitions: 1,
        ..TherapySettings::straight_leg_raise(5.0)
    };
    let traj = Trajectory::plan(&settings, &reference_leg()).unwrap();
    let (v_max, a_max) = traj.limits();
    let (mut v_peak, mut a_peak) = (0.0_f64, 0.0_f64);
    for t in times(&traj, 0.002) {
        let m = traj.sample(t).unwrap().patient;
        v_peak = v_peak.max(max_abs(&m.velocity));
        a_peak = a_peak.max(max_abs(&m.acceleration));
    }
    assert!(
        v_peak < 0.9 * v_max,
        "speed no longer binds: {v_peak} vs {v_max}"
    );
    assert!(
        a_peak <= a_max * (1.0 + 1e-9) && a_peak >= a_max * (1.0 - 1e-5),
        "{a_peak} {a_max}"
    );
}

#[test]
fn range_ends_are_reached_exactly_and_never_passed() {
    for exercise in [Exercise::StraightLegRaise, Exercise::HeelSlide] {
        let settings = TherapySettings {
            hip_rom_deg: [3.0, 100.0],
            knee_rom_deg: [7.0, 110.0],
            slr_knee_flexion_deg: 7.0,
            ..quick(exercise)
        };
        let traj = Trajectory::plan(&settings, &reference_leg()).unwrap();
        let driven = traj.path().driven_joint();
        let rom = if driven == 0 {
            settings.hip_rom_deg
        } else {
            settings.knee_rom_deg
        };
        let [lo, hi] = rom.map(f64::to_radians);
        assert_eq!(traj.path_range(), [lo, hi]);
        assert_eq!(traj.start_pose().position[driven], lo);
        assert_eq!(traj.start_pose().velocity, [0.0, 0.0]);
        for span in traj.phases() {
            let end = traj.sample(span.end_s).unwrap().patient.position[driven];
            if let Phase::Repetition {
                motion: Motion::Flexing,
                ..
            } = span.phase
            {
                assert_eq!(end, hi, "{exercise:?}");
            }
            if let Phase::Repetition {
                motion: Motion::Extending,
                ..
            }
            | Phase::WarmUp {
                motion: Motion::Extending,
                ..
            } = span.phase
            {
                assert_eq!(end, lo, "{exercise:?}");
            }
        }
        for t in times(&traj, 0.02) {
            let p = traj.sample(t).unwrap().patient.position;
            assert!(
                p[driven] >= lo && p[driven] <= hi,
                "{exercise:?} t {t}: {}",
                p[driven]
            );
        }
        let last = traj.sample(traj.end_time() + 10.0).unwrap();
        assert_eq!(last.phase, Phase::Finished);
        assert_eq!(last.patient.position[driven], lo);
    }
}

#[test]
fn straight_leg_raise_holds_the_knee_and_maps_to_leg_angles() {
    let settings = TherapySettings {
        knee_rom_deg: [4.0, 90.0],
        slr_knee_flexion_deg: 4.0,
        ..quick(Exercise::StraightLegRaise)
    };
    let traj = Trajectory::plan(&settings, &reference_leg()).unwrap();
    for t in times(&traj, 0.1) {
        let s = traj.sample(t).unwrap();
        assert_eq!(s.patient.position[1], 4f64.to_radians());
        assert_eq!(s.patient.velocity[1], 0.0);
        assert_eq!(
            s.leg.position[0],
            std::f64::consts::PI - s.patient.position[0]
        );
        assert_eq!(s.leg.velocity[0], -s.patient.velocity[0]);
        assert_eq!(s.leg.acceleration[0], -s.patient.acceleration[0]);
        assert_eq!(s.leg.position[1], s.patient.position[1]);
    }
}

#[test]
fn warm_up_grows_from_mid_range_to_full() {
    let settings = TherapySettings {
        warm_up_cycles: 5,
        ..quick(Exercise::HeelSlide)
    };
    let traj = Trajectory::plan(&settings, &reference_leg()).unwrap();
    let [lo, hi] = traj.path_range();
    let mut reached = Vec::new();
    for span in traj.phases() {
        if let Phase::WarmUp {
            motion: Motion::Flexing,
            cycle,
        }
        | Phase::Repetition {
            motion: Motion::Flexing,
            repetition: cycle,
        } = span.phase
        {
            let far = traj.sample(span.end_s).unwrap().patient.position[1];
            reached.push((matches!(span.phase, Phase::WarmUp { .. }), cycle, far));
        }
    }
    let warm: Vec<f64> = reached.iter().filter(|r| r.0).map(|r| r.2).collect();
    assert_eq!(warm.len(), 5);
    assert!(
        (warm[0] - 0.5 * (lo + hi)).abs() < 1e-12,
        "first warm-up cycle to mid-range"
    );
    assert!(warm.windows(2).all(|w| w[1] > w[0]), "{warm:?}");
    assert!(*warm.last().unwrap() < hi);
    let reps: Vec<f64> = reached.iter().filter(|r| !r.0).map(|r| r.2).collect();
    assert_eq!(reps, vec![hi, hi]);
    let cycles: Vec<u32> = reached.iter().map(|r| r.1).collect();
    assert_eq!(cycles, vec![1, 2, 3, 4, 5, 1, 2]);
}

#[test]
fn pauses_hold_still_for_their_set_time() {
    let settings = quick(Exercise::StraightLegRaise);
    let traj = Trajectory::plan(&settings, &reference_leg()).unwrap();
    let (mut at_flexion, mut at_extension) = (0, 0);
    for span in traj.phases() {
        let motion = match span.phase {
            Phase::WarmUp { motion, .. } | Phase::Repetition { motion, .. } => motion,
            _ => unreachable!("a session has no reversal phases"),
        };
        let expected = match motion {
            Motion::PauseAtFlexion => settings.pause_at_flexion_s,
            Motion::PauseAtExtension => settings.pause_at_extension_s,
            _ => continue,
        };
        if motion == Motion::PauseAtFlexion {
            at_flexion += 1;
        } else {
            at_extension += 1;
        }
        assert!((span.end_s - span.start_s - expected).abs() < 1e-9);
        let first = traj.sample(span.start_s).unwrap().patient.position;
        for i in 0..=20 {
            let t = span.start_s + (span.end_s - span.start_s) * f64::from(i) / 20.0;
            let m: JointMotion = traj.sample(t).unwrap().patient;
            assert_eq!(m.position, first);
            assert_eq!(m.velocity, [0.0, 0.0]);
            assert_eq!(m.acceleration, [0.0, 0.0]);
        }
    }
    // 5 cycles: a pause at every flexion end, none after the last return.
    assert_eq!((at_flexion, at_extension), (5, 4));
    let sum: f64 = traj.phases().iter().map(|s| s.end_s - s.start_s).sum();
    assert!((sum - traj.duration()).abs() < 1e-9);
}

#[test]
fn reverse_on_load_leaves_smoothly_and_returns_within_the_limits() {
    for exercise in [Exercise::StraightLegRaise, Exercise::HeelSlide] {
        let settings = quick(exercise);
        let traj = Trajectory::plan(&settings, &reference_leg()).unwrap();
        assert_eq!(
            traj.reverse_on_load_threshold_n(),
            settings.reverse_on_load_n
        );
        let (v_max, a_max) = traj.limits();
        let driven = traj.path().driven_joint();
        let [lo, hi] = traj.path_range();
        let mut braked = 0;
        let n = 150;
        for i in 0..=n {
            let t_r = traj.duration() * f64::from(i) / f64::from(n) * 1.02 - 0.5;
            let old = traj.sample(t_r).unwrap();
            let rev = traj.reverse_on_load(t_r).unwrap();
            let t0 = rev.start_time();
            let new = rev.sample(t0).unwrap();
            let was = traj.sample(t0).unwrap();
            assert_eq!(
                new.patient, was.patient,
                "{exercise:?} t {t_r}: state jumps"
            );
            if t_r >= 0.0 {
                assert_eq!(old.patient, new.patient);
            }
            if rev.phases().iter().any(|s| {
                s.phase
                    == (Phase::Reversal {
                        motion: Motion::Braking,
                    })
            }) {
                braked += 1;
            }
            // Dense check of the reversal: limits, range, continuity, end at rest at home.
            let mut previous: Option<JointMotion> = None;
            let dt = 0.005;
            for t in times(&rev, dt) {
                let m = rev.sample(t).unwrap().patient;
                assert!(
                    max_abs(&m.velocity) <= v_max * (1.0 + 1e-9),
                    "{exercise:?} t_r {t_r} t {t}"
                );
                assert!(
                    max_abs(&m.acceleration) <= a_max * (1.0 + 1e-9),
                    "{exercise:?} t_r {t_r} t {t}"
                );
                assert!(m.position[driven] >= lo - 1e-12 && m.position[driven] <= hi + 1e-12);
                if let Some(p) = previous {
                    for j in 0..2 {
                        // |Δv| ≤ a_max Δt and |Δp| ≤ v_max Δt: no jumps anywhere.
                        assert!((m.velocity[j] - p.velocity[j]).abs() <= a_max * dt * 1.0001);
                        assert!((m.position[j] - p.position[j]).abs() <= v_max * dt * 1.0001);
                    }
                }
                previous = Some(m);
            }
            let end = rev.sample(rev.end_time()).unwrap();
            assert_eq!(end.phase, Phase::Finished);
            assert_eq!(end.patient.position[driven], lo);
            assert_eq!(end.patient.velocity, [0.0, 0.0]);
            // Reversing a reversal is also smooth.
            let mid = 0.5 * (rev.start_time() + rev.end_time());
            let again = rev.reverse_on_load(mid).unwrap();
            assert_eq!(
                again.sample(mid).unwrap().patient,
                rev.sample(mid).unwrap().patient
            );
        }
        assert!(braked > 20, "{exercise:?}: braking used {braked} times");
    }
}

#[test]
fn a_reversal_while_flexing_turns_back_before_the_planned_end() {
    let settings = quick(Exercise::HeelSlide);
    let traj = Trajectory::plan(&settings, &reference_leg()).unwrap();
    let flexing = traj
        .phases()
        .into_iter()
        .find(|s| {
            s.phase
                == Phase::Repetition {
                    repetition: 1,
                    motion: Motion::Flexing,
                }
        })
        .unwrap();
    let t_r = 0.5 * (flexing.start_s + flexing.end_s);
    let rev = traj.reverse_on_load(t_r).unwrap();
    let phases = rev.phases();
    assert_eq!(
        phases[0].phase,
        Phase::Reversal {
            motion: Motion::Braking
        }
    );
    assert_eq!(
        phases[1].phase,
        Phase::Reversal {
            motion: Motion::Extending
        }
    );
    let turn = rev.sample(phases[0].end_s).unwrap().patient.position[1];
    let here = traj.sample(t_r).unwrap().patient.position[1];
    assert!(
        turn > here && turn < traj.path_range()[1],
        "{here} → {turn}"
    );
    // The whole return is faster than finishing the cycle the normal way.
    let normal_return = traj
        .phases()
        .into_iter()
        .find(|s| {
            s.phase
                == Phase::Repetition {
                    repetition: 1,
                    motion: Motion::Extending,
                }
        })
        .unwrap();
    assert!(rev.end_time() < normal_return.end_s);
}

#[test]
fn reversal_in_a_pause_or_at_home() {
    let settings = quick(Exercise::StraightLegRaise);
    let traj = Trajectory::plan(&settings, &reference_leg()).unwrap();
    let pause = traj
        .phases()
        .into_iter()
        .find(|s| {
            matches!(
                s.phase,
                Phase::WarmUp {
                    motion: Motion::PauseAtFlexion,
                    ..
                }
            )
        })
        .unwrap();
    let rev = traj.reverse_on_load(pause.start_s + 0.1).unwrap();
    assert_eq!(rev.phases().len(), 1);
    assert_eq!(
        rev.phases()[0].phase,
        Phase::Reversal {
            motion: Motion::Extending
        }
    );
    // At home (before the start, or after the end): nothing to do.
    for t in [-1.0, traj.end_time() + 1.0] {
        let rev = traj.reverse_on_load(t).unwrap();
        assert!(rev.phases().is_empty());
        assert_eq!(rev.duration(), 0.0);
    }
}

#[test]
fn invalid_requests_are_errors() {
    let leg = reference_leg();
    let traj = Trajectory::plan(&quick(Exercise::HeelSlide), &leg).unwrap();
    assert!(matches!(
        traj.sample(f64::NAN),
        Err(RoutineError::NonFinite { field: "time", .. })
    ));
    assert!(traj.reverse_on_load(f64::INFINITY).is_err());
    // A heel slide to 140° needs about 82° of hip flexion.
    let narrow_hip = TherapySettings {
        hip_rom_deg: [0.0, 60.0],
        knee_rom_deg: [5.0, 140.0],
        ..quick(Exercise::HeelSlide)
    };
    let err = Trajectory::plan(&narrow_hip, &leg).unwrap_err();
    assert!(
        matches!(err, RoutineError::HeelSlideOutsideHipRom { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("hip"));
    let bad_leg = LegGeometry {
        thigh: 0.4,
        shank: f64::NAN,
    };
    assert!(matches!(
        Trajectory::plan(&quick(Exercise::HeelSlide), &bad_leg),
        Err(RoutineError::InvalidLeg { .. })
    ));
    let too_fast = TherapySettings {
        speed_deg_per_min: 231.0,
        ..quick(Exercise::HeelSlide)
    };
    assert!(matches!(
        Trajectory::plan(&too_fast, &leg),
        Err(RoutineError::SettingOutOfRange { field: "speed", .. })
    ));
}

#[test]
fn heel_slide_hip_check_finds_an_interior_maximum() {
    // Thigh much longer than the shank: φ_h peaks inside the knee range, at κ* = acos(−S/T)
    // (126.9°, φ_h 36.87°), above its value at the 140° end (35.5°).
    let leg = LegGeometry::new(0.5, 0.3).unwrap();
    let peak = heel_slide_hip_flexion(&leg, (-0.6f64).acos()).to_degrees();
    let end = heel_slide_hip_flexion(&leg, 140f64.to_radians()).to_degrees();
    assert!(
        (peak - 36.8699).abs() < 1e-3 && end < peak - 1.0,
        "{peak} {end}"
    );
    let settings = |hip_max: f64| TherapySettings {
        hip_rom_deg: [0.0, hip_max],
        knee_rom_deg: [5.0, 140.0],
        ..quick(Exercise::HeelSlide)
    };
    assert!(matches!(
        Trajectory::plan(&settings(36.5), &leg),
        Err(RoutineError::HeelSlideOutsideHipRom { .. })
    ));
    let traj = Trajectory::plan(&settings(37.0), &leg).unwrap();
    let highest = times(&traj, 0.05)
        .map(|t| traj.sample(t).unwrap().patient.position[0])
        .fold(0.0, f64::max)
        .to_degrees();
    assert!(
        (highest - peak).abs() < 1e-3 && highest <= 37.0,
        "{highest}"
    );
}
