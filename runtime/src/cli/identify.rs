//! `knee-rehab identify --from DIR [--json]`: the patient's leg identified from a recorded
//! session (see `runtime::identify`), as a table or as JSON (whose `params` object
//! `--leg-params` reads back).

use std::path::PathBuf;

use clap::Args as ClapArgs;

use runtime::identify::{Estimate, identify_session};

use super::CliError;

#[derive(Debug, ClapArgs)]
pub struct IdentifyArgs {
    /// A session's output directory (trajectory.csv and summary.json).
    #[arg(long)]
    pub from: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: &IdentifyArgs) -> Result<(), CliError> {
    let id = identify_session(&a.from).map_err(|e| CliError::Usage(format!("identify: {e}")))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&id)?);
        return Ok(());
    }
    let line = |what: &str, e: &Estimate, unit: &str| {
        println!("  {what:<28} {:>10.4} ± {:.4} {unit}", e.value, e.std_error);
    };
    println!(
        "{}: {} samples, condition number {:.1}, residual RMS {:.3} / {:.3} N·m",
        a.from.display(),
        id.samples,
        id.condition_number,
        id.residual_rms_nm[0],
        id.residual_rms_nm[1]
    );
    line("thigh mass", &id.thigh_mass_kg, "kg");
    line("shank mass", &id.shank_mass_kg, "kg");
    line("thigh first moment", &id.thigh_first_moment_kgm, "kg·m");
    line("shank first moment", &id.shank_first_moment_kgm, "kg·m");
    line(
        "thigh inertia about hip",
        &id.thigh_inertia_about_hip_kgm2,
        "kg·m²",
    );
    line(
        "shank inertia about knee",
        &id.shank_inertia_about_knee_kgm2,
        "kg·m²",
    );
    println!(
        "  (COM positions assumed from the set-up: thigh {:.4} m, shank {:.4} m)",
        id.assumed_thigh_com_m, id.assumed_shank_com_m
    );
    println!("  base parameters the leg moves:");
    for b in &id.base_parameters {
        println!("    {:<70} {:>10.5} ± {:.5}", b.name, b.value, b.std_error);
    }
    Ok(())
}
