//! Anthropometry: table figures, measured overrides, height limits and BMI warnings.

use runtime::patient::{
    AnthropometricTable, LegGeometry, PatientError, PatientSpec, PatientWarning, SegmentName, Sex,
};

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn reference_adult_matches_the_winter_table() {
    // Domain notes: H 1.75 m, M 75 kg → thigh 0.429 m, 7.50 kg, I_cm 0.144 kg m²;
    // leg + foot 4.58 kg, COM 0.261 m from the knee.
    let p = PatientSpec::new(1.75, 75.0).build().unwrap();
    assert!(close(p.thigh.length, 0.429, 5e-4), "{}", p.thigh.length);
    assert!(close(p.thigh.mass, 7.50, 1e-12));
    assert!(close(p.thigh.com, 0.433 * 0.245 * 1.75, 1e-12));
    assert!(close(p.thigh.inertia, 0.144, 5e-4), "{}", p.thigh.inertia);
    assert!(close(p.shank.mass, 4.58, 5e-3), "{}", p.shank.mass);
    assert!(close(p.shank.com, 0.261, 5e-4), "{}", p.shank.com);
    // The model's shank runs knee → heel: leg + ankle height = 0.285 H.
    assert!(close(p.shank.length, 0.285 * 1.75, 1e-12));
    assert!(close(
        p.leg_length_m + p.ankle_height_m,
        p.shank.length,
        1e-15
    ));
    // r_g = 0.416 of the knee–ankle length.
    assert!(close(
        p.shank.inertia,
        4.575 * (0.416 * 0.246 * 1.75_f64).powi(2),
        1e-12
    ));
    assert!(close(p.bmi, 75.0 / 1.75 / 1.75, 1e-12));
    assert!(p.warnings.is_empty());
}

#[test]
fn spec_parameters_name_the_leg_spec_runtime_parameters() {
    let p = PatientSpec::new(1.68, 62.0).build().unwrap();
    let params = p.spec_parameters();
    let names: Vec<&str> = params.iter().map(|(n, _)| *n).collect();
    assert_eq!(
        names,
        [
            "thigh_length",
            "shank_length",
            "thigh_mass",
            "shank_mass",
            "thigh_com",
            "shank_com",
            "thigh_inertia",
            "shank_inertia"
        ]
    );
    let values: Vec<f64> = params.iter().map(|(_, v)| *v).collect();
    assert_eq!(
        values,
        [
            p.thigh.length,
            p.shank.length,
            p.thigh.mass,
            p.shank.mass,
            p.thigh.com,
            p.shank.com,
            p.thigh.inertia,
            p.shank.inertia
        ]
    );
    assert!(values.iter().all(|v| v.is_finite() && *v > 0.0));
}

#[test]
fn de_leva_is_sex_specific() {
    let male = PatientSpec::new(1.75, 75.0)
        .table(AnthropometricTable::DeLeva1996)
        .sex(Sex::Male)
        .build()
        .unwrap();
    assert!(close(male.thigh.length, 0.2425 * 1.75, 1e-4));
    assert!(close(male.leg_length_m, 0.2493 * 1.75, 1e-4));
    assert!(close(male.thigh.mass, 0.1416 * 75.0, 1e-12));
    assert!(close(male.thigh.com, 0.4095 * male.thigh.length, 1e-12));
    // Shank + foot: 4.33 % + 1.37 %.
    assert!(close(male.shank.mass, (0.0433 + 0.0137) * 75.0, 1e-12));

    let female = PatientSpec::new(1.75, 65.0)
        .table(AnthropometricTable::DeLeva1996)
        .sex(Sex::Female)
        .build()
        .unwrap();
    assert!(close(female.thigh.length, 368.5 / 1735.0 * 1.75, 1e-12));
    assert!(close(female.thigh.mass, 0.1478 * 65.0, 1e-12));
    assert!(close(female.shank.mass, (0.0481 + 0.0129) * 65.0, 1e-12));
    assert!(female.thigh.length < male.thigh.length);

    // The lumped inertia exceeds the shank's own and the parallel-axis terms are positive.
    let own = 0.0433 * 75.0 * (0.249 * male.leg_length_m).powi(2);
    assert!(male.shank.inertia > own);
    // Against Winter/Dempster: the lumped COM agrees closely (0.261 m), the inertia is about
    // 30 % lower because de Leva's radii of gyration are smaller than Dempster's (the leg alone:
    // 0.249 vs 0.302 of its length), not because of the lumping.
    let winter = PatientSpec::new(1.75, 75.0).build().unwrap();
    assert!(close(
        male.shank.com,
        winter.shank.com,
        0.01 * winter.shank.com
    ));
    let ratio = male.shank.inertia / winter.shank.inertia;
    assert!((0.6..0.8).contains(&ratio), "{ratio}");

    assert_eq!(
        PatientSpec::new(1.75, 75.0)
            .table(AnthropometricTable::DeLeva1996)
            .build()
            .unwrap_err(),
        PatientError::SexRequired
    );
}

#[test]
fn the_papers_measured_case_overrides_the_table_and_is_flagged() {
    // Sec. 6.1: h = 1.70 m, thigh 0.42 m, leg 0.32 m (errata 8: the leg is implausibly short).
    let p = PatientSpec::new(1.70, 65.0)
        .measured_thigh(0.42)
        .measured_leg(0.32)
        .build()
        .unwrap();
    assert_eq!(p.thigh.length, 0.42);
    assert_eq!(p.leg_length_m, 0.32);
    assert!(close(p.shank.length, 0.32 + 0.039 * 1.70, 1e-12));
    assert!(close(p.shank.com, 0.606 * 0.32, 1e-12));
    assert!(close(
        p.thigh.inertia,
        p.thigh.mass * (0.323 * 0.42_f64).powi(2),
        1e-12
    ));
    // Only the leg deviates by more than 15 % (0.32 vs 0.418 m); the thigh (0.42 vs 0.4165) is fine.
    let deviations: Vec<_> = p
        .warnings
        .iter()
        .filter_map(|w| match w {
            PatientWarning::MeasuredLengthDeviates {
                segment,
                measured_m,
                table_m,
            } => Some((*segment, *measured_m, *table_m)),
            _ => None,
        })
        .collect();
    assert_eq!(deviations.len(), 1, "{:?}", p.warnings);
    assert_eq!(deviations[0].0, SegmentName::Leg);
    assert!(close(deviations[0].2, 0.246 * 1.70, 1e-12));
    let text = p.warnings[0].to_string();
    assert!(text.contains("leg") && text.contains("-23 %"), "{text}");
}

#[test]
fn measured_lengths_must_be_physical() {
    for bad in [0.0, -0.1, f64::NAN, 0.9] {
        let err = PatientSpec::new(1.75, 75.0)
            .measured_thigh(bad)
            .build()
            .unwrap_err();
        assert!(
            matches!(
                err,
                PatientError::MeasuredLengthInvalid {
                    segment: SegmentName::Thigh,
                    ..
                }
            ),
            "{bad}: {err:?}"
        );
    }
}

#[test]
fn heights_outside_the_design_range_need_forcing() {
    for h in [1.40, 1.90] {
        assert!(PatientSpec::new(h, 22.0 * h * h).build().is_ok(), "{h}");
    }
    for h in [1.39, 1.91] {
        let err = PatientSpec::new(h, 22.0 * h * h).build().unwrap_err();
        assert_eq!(err, PatientError::HeightOutsideDesignRange { height_m: h });
        assert!(err.to_string().contains("force"));
        let forced = PatientSpec::new(h, 22.0 * h * h)
            .force_height()
            .build()
            .unwrap();
        assert_eq!(
            forced.warnings,
            vec![PatientWarning::HeightForced { height_m: h }]
        );
    }
    // Even forced, a height no adult has is refused, and non-numbers are named.
    assert!(matches!(
        PatientSpec::new(0.3, 20.0).force_height().build(),
        Err(PatientError::HeightImplausible { .. })
    ));
    assert!(matches!(
        PatientSpec::new(f64::NAN, 70.0).build(),
        Err(PatientError::NonFinite {
            field: "height",
            ..
        })
    ));
    assert!(matches!(
        PatientSpec::new(1.75, 5.0).build(),
        Err(PatientError::BodyMassImplausible { .. })
    ));
}

#[test]
fn bmi_outside_normal_is_a_warning_not_an_error() {
    let bmi_of = |m: f64| m / (1.75 * 1.75);
    for (mass, warned) in [(60.0, true), (62.0, false), (75.0, false), (77.0, true)] {
        let p = PatientSpec::new(1.75, mass).build().unwrap();
        let has = p
            .warnings
            .iter()
            .any(|w| matches!(w, PatientWarning::BmiOutsideNormal { .. }));
        assert_eq!(has, warned, "mass {mass} kg, BMI {:.2}", bmi_of(mass));
        if warned {
            assert!(p.warnings[0].to_string().contains("BMI"));
        }
    }
}

#[test]
fn leg_forward_kinematics_follows_the_papers_convention() {
    let leg = LegGeometry::new(0.43, 0.50).unwrap();
    let hip = [0.9, -0.45];
    // Straight leg toward the device (−x): ρ1 = π, ρ2 = 0.
    let (knee, heel) = leg.knee_and_heel(hip, std::f64::consts::PI, 0.0);
    assert!(close(knee[0], 0.9 - 0.43, 1e-15) && close(knee[1], -0.45, 1e-15));
    assert!(close(heel[0], 0.9 - 0.93, 1e-15) && close(heel[1], -0.45, 1e-15));
    // Hip flexion lifts the knee (ρ1 < π); knee flexion turns the shank back down.
    let (knee, heel) = leg.knee_and_heel(hip, std::f64::consts::PI - 0.5, 0.8);
    assert!(knee[1] > hip[1]);
    assert!(heel[1] < knee[1]);
    assert!(LegGeometry::new(0.4, 0.0).is_err());
    assert!(LegGeometry::new(f64::INFINITY, 0.4).is_err());
}

#[test]
fn every_design_patient_fits_the_leg_spec_ranges() {
    let spec = model_spec::load(&model_spec::shipped_specs_dir().join("knee_5bar_leg.toml"))
        .unwrap_or_else(|e| panic!("{}", e.render()));
    let range_of = |name: &str| {
        let p = spec
            .parameters
            .iter()
            .find(|p| p.name == name)
            .unwrap_or_else(|| panic!("the leg spec has no parameter {name}"));
        match p.kind {
            model_spec::ParamKind::Runtime { min, max, .. } => (min, max),
            ref other => panic!("{name} is not a runtime parameter: {other:?}"),
        }
    };
    for i in 0..=10 {
        let h = 1.40 + 0.05 * f64::from(i);
        for bmi in [20.0, 22.5, 25.0] {
            let p = PatientSpec::new(h, bmi * h * h).build().unwrap();
            for (name, value) in p.spec_parameters() {
                let (min, max) = range_of(name);
                assert!(
                    (min..=max).contains(&value),
                    "H {h:.2} m, BMI {bmi}: {name} = {value} outside [{min}, {max}]"
                );
            }
        }
    }
}
