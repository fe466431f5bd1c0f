//! `knee-rehab identify --from DIR [--json]`: the patient's leg identified from a recorded
//! session (see `runtime::identify`), as a table or as JSON (whose `params` object
//! `--leg-params` reads back); `--stiffness`: the SEA springs' stiffness instead
//! (`runtime::identify::stiffness`).

use std::path::PathBuf;

use clap::Args as ClapArgs;

use runtime::identify::stiffness::StiffnessIdentification;
use runtime::identify::{Estimate, identify_session, identify_stiffness_session};

use super::CliError;

#[derive(Debug, ClapArgs)]
pub struct IdentifyArgs {
    /// A session's output directory (trajectory.csv and summary.json).
    #[arg(long)]
    pub from: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Identify the two springs' stiffness (from the spring encoders' readings and the link
    /// torques the model predicts at the recorded motion) instead of the leg.
    #[arg(long)]
    pub stiffness: bool,
    /// With --stiffness on a session with a patient: the leg model predicting the link
    /// torques, an identification's JSON (`identify --json`); default: the session's set-up leg.
    #[arg(long, requires = "stiffness")]
    pub leg_params: Option<PathBuf>,
    /// Identify the device's own base parameters (`knee_5bar`'s) from a session without a
    /// patient (`simulate --routine device-excitation`) instead of the leg.
    #[arg(long, conflicts_with = "stiffness")]
    pub device: bool,
    /// With --stiffness on a session without a patient: the device model predicting the link
    /// torques, an identification's JSON (`identify --device --json`); default: the spec's.
    #[arg(long, requires = "stiffness")]
    pub device_params: Option<PathBuf>,
}

pub fn run(a: &IdentifyArgs) -> Result<(), CliError> {
    if a.stiffness {
        return stiffness(a);
    }
    if a.device {
        return device(a);
    }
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

/// The leg of `--leg-params` (an identification's JSON), with what it is; errors name the
/// file, and the line and column where its JSON is malformed.
pub(super) fn leg_from_file(
    file: &std::path::Path,
) -> Result<(generated::knee_5bar_leg::Params, String), CliError> {
    let place = file.display().to_string();
    let json = runtime::identify::read_json(file)
        .map_err(|e| CliError::Usage(format!("--leg-params: {e}")))?;
    let p = runtime::identify::params_from_json(&json, "params", &place)
        .map_err(|e| CliError::Usage(format!("--leg-params: {e}")))?;
    Ok((p, format!("identified ({place})")))
}

fn device(a: &IdentifyArgs) -> Result<(), CliError> {
    let id = runtime::identify::identify_device_session(&a.from)
        .map_err(|e| CliError::Usage(format!("identify --device: {e}")))?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&id)?);
        return Ok(());
    }
    println!(
        "{}: {} samples, condition number {:.1}, residual RMS {:.4} / {:.4} N·m; {} of {} base \
         parameters consistent within the session (consistency is not accuracy: the standard \
         errors leave out the noise of the differentiated q̈; see runtime/README.md)",
        a.from.display(),
        id.samples,
        id.condition_number,
        id.residual_rms_nm[0],
        id.residual_rms_nm[1],
        id.consistent,
        id.base_parameters.len()
    );
    for b in &id.base_parameters {
        println!(
            "  {:<68} {:>11.6} ± {:.6} (spec {:.6}){}",
            b.name,
            b.value,
            b.std_error,
            b.spec,
            if b.consistent { "" } else { "  inconsistent" }
        );
    }
    Ok(())
}

fn stiffness(a: &IdentifyArgs) -> Result<(), CliError> {
    let leg = a.leg_params.as_deref().map(leg_from_file).transpose()?;
    let device = match a.device_params.as_deref() {
        Some(file) => {
            let place = file.display().to_string();
            let json = runtime::identify::read_json(file)
                .map_err(|e| CliError::Usage(format!("--device-params: {e}")))?;
            let d = runtime::identify::device::device_params_from_json(&json, &place)
                .map_err(|e| CliError::Usage(format!("--device-params: {e}")))?;
            Some((d, format!("identified ({place})")))
        }
        None => None,
    };
    let id = identify_stiffness_session(&a.from, leg, device)
        .map_err(|e| CliError::Usage(format!("identify --stiffness: {e}")))?;
    print_stiffness(a, &id)
}

fn print_stiffness(a: &IdentifyArgs, id: &StiffnessIdentification) -> Result<(), CliError> {
    if a.json {
        println!("{}", serde_json::to_string_pretty(id)?);
        return Ok(());
    }
    println!(
        "{}: springs from {} samples, link torques from {}",
        a.from.display(),
        id.samples,
        id.torque_model
    );
    for s in &id.springs {
        println!(
            "  spring {}: k = {:.2} ± {:.2} N·m/rad (nominal {:.1}, {:+.2} %), residual RMS {:.4} N·m, \
             deflection {:.2e}..{:.2e} rad",
            s.joint,
            s.stiffness_nm_per_rad.value,
            s.stiffness_nm_per_rad.std_error,
            s.nominal_nm_per_rad,
            100.0 * s.relative_to_nominal,
            s.residual_rms_nm,
            s.deflection_range_rad[0],
            s.deflection_range_rad[1]
        );
    }
    Ok(())
}
