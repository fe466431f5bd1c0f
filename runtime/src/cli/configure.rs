//! `knee-rehab configure`: the patient's leg from the anthropometric table (measured lengths
//! overriding), where to place them, and how far each routine reaches there.

use clap::Args as ClapArgs;
use generated::knee_5bar_leg as leg;
use serde_json::{Map, Value, json};

use runtime::capacity::check_capacity;
use runtime::model::LegPlacement;
use runtime::routine::TherapySettings;
use runtime::safety::SafetyLimits;
use runtime::setup::{DESIGN_MARGIN, SetupTargets, place_patient};

use super::{CliError, PatientArgs};

#[derive(Debug, ClapArgs)]
pub struct ConfigureArgs {
    #[command(flatten)]
    pub patient: PatientArgs,
    /// Straight-leg raise target, hip flexion °.
    #[arg(long, default_value_t = 60.0)]
    pub hip_max: f64,
    /// Heel slide target, knee flexion °.
    #[arg(long, default_value_t = 120.0)]
    pub knee_max: f64,
    /// Peak joint speed the routines will run at, °/min (the capacity check's motion).
    #[arg(long, default_value_t = 120.0)]
    pub speed: f64,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// The leg's runtime parameters as a JSON object, spec names as keys.
fn params_json(leg: &leg::Params) -> Value {
    Value::Object(
        leg.named()
            .into_iter()
            .map(|(name, value)| (name.to_string(), json!(value)))
            .collect::<Map<String, Value>>(),
    )
}

pub fn run(a: &ConfigureArgs) -> Result<(), CliError> {
    let patient = a.patient.build()?;
    let targets = SetupTargets {
        slr_hip_max_deg: a.hip_max,
        heel_slide_knee_deg: [SetupTargets::default().heel_slide_knee_deg[0], a.knee_max],
        ..SetupTargets::default()
    };
    let (setup, leg) = place_patient(&patient, &targets)?;
    // Capacity for both routines at their set-up ranges and the given speed.
    let routines = [
        (
            "straight_leg_raise",
            TherapySettings {
                speed_deg_per_min: a.speed,
                ..TherapySettings::straight_leg_raise(a.hip_max)
            },
        ),
        (
            "heel_slide",
            TherapySettings {
                speed_deg_per_min: a.speed,
                knee_rom_deg: targets.heel_slide_knee_deg,
                ..TherapySettings::heel_slide(a.knee_max)
            },
        ),
    ];
    let mut capacity = Vec::new();
    for (name, settings) in &routines {
        settings.validate()?;
        let limits = SafetyLimits::for_session(settings, 0.001);
        capacity.push((
            *name,
            check_capacity(&leg, patient.body_mass_kg, settings, &limits)?,
        ));
    }
    let refusals: Vec<String> = capacity
        .iter()
        .filter_map(|(name, c)| {
            c.refusal(patient.body_mass_kg)
                .map(|r| format!("{name}: {r}"))
        })
        .collect();
    if a.json {
        let value = json!({
            "patient": patient,
            "params": params_json(&leg),
            "setup": setup,
            "hip": leg.hip(),
            "capacity": capacity.iter().map(|(n, c)| (n.to_string(), json!(c))).collect::<Map<String, Value>>(),
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
        if !refusals.is_empty() {
            return Err(CliError::Capacity(refusals.join("; ")));
        }
        return Ok(());
    }
    println!(
        "patient: {:.2} m, {:.1} kg (BMI {:.1}), table {:?}",
        patient.height_m, patient.body_mass_kg, patient.bmi, patient.table
    );
    for w in &patient.warnings {
        println!("  warning: {w}");
    }
    for (name, s) in [("thigh", patient.thigh), ("shank", patient.shank)] {
        println!(
            "  {name}: length {:.4} m, mass {:.3} kg, COM {:.4} m, inertia {:.4} kg·m²",
            s.length, s.mass, s.com, s.inertia
        );
    }
    println!(
        "placement: x = {:.4} m (hip at ({:.4}, {:.2}) m), smallest device margin {:.3} \
         (raise {:.3}, slide {:.3})",
        setup.x_m,
        leg.hip()[0],
        leg.hip()[1],
        setup.margin,
        setup.slr_margin,
        setup.heel_slide_margin
    );
    match setup.x_window_m {
        Some([lo, hi]) => println!(
            "  x with margin ≥ {DESIGN_MARGIN}: {lo:.4}–{hi:.4} m ({:.1} cm wide)",
            (hi - lo) * 100.0
        ),
        None => println!("  no x keeps margin ≥ {DESIGN_MARGIN} for both routines"),
    }
    println!(
        "reachable with margin ≥ {DESIGN_MARGIN}: straight-leg raise to hip {:.1}° (knee held at \
         {:.0}°), heel slide from knee {:.0}° to {:.1}°",
        setup.reachable.slr_hip_max_deg,
        targets.slr_knee_deg,
        targets.heel_slide_knee_deg[0],
        setup.reachable.heel_slide_knee_max_deg
    );
    println!(
        "  the leg loop's own measure (sin of the smallest knee flexion used) is {:.3}: the \
         knee is never driven straight",
        setup.leg_margin
    );
    for (name, c) in &capacity {
        let worst = |needs: &[runtime::capacity::TorqueNeed; 2]| {
            needs
                .iter()
                .max_by(|x, y| x.torque_nm.total_cmp(&y.torque_nm))
                .copied()
        };
        println!(
            "capacity, {name} ({} {:.0}–{:.0}°, {:.0}°/min): {:.0} N·m available; {}; {}; body \
             mass served at this height {}",
            c.driven_joint,
            c.rom_deg[0],
            c.rom_deg[1],
            a.speed,
            c.usable_nm,
            worst(&c.hold).map_or_else(String::new, |n| n.to_string()),
            worst(&c.motion).map_or_else(String::new, |n| n.to_string()),
            match c.body_mass_range_kg {
                Some([lo, hi]) => format!("{lo:.1}–{hi:.1} kg"),
                None => "none".into(),
            }
        );
    }
    if !refusals.is_empty() {
        return Err(CliError::Capacity(refusals.join("; ")));
    }
    Ok(())
}
