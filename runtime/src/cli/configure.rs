//! `knee-rehab configure`: the patient's leg from the anthropometric table (measured lengths
//! overriding), where to place them, and how far each routine reaches there.

use clap::Args as ClapArgs;
use generated::knee_5bar_leg as leg;
use serde_json::{Map, Value, json};

use runtime::model::LegPlacement;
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
    if a.json {
        let value = json!({
            "patient": patient,
            "params": params_json(&leg),
            "setup": setup,
            "hip": leg.hip(),
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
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
    Ok(())
}
