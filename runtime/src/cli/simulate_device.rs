//! `knee-rehab simulate --routine device-excitation`: the device alone, no patient strapped in
//! (`runtime::model::no_patient`): the foot along the heel slide's path of the set-up's leg,
//! which only charts it; the plant the five-bar with its SEAs (links scaled by
//! `--device-mass-scale`, springs by `--spring-stiffness`), the controller's feed-forward the
//! device model (the spec's, or `--device-params`); the patient's safety checks do not apply
//! and the summary lists them.

use std::path::Path;

use runtime::identify::device::device_params_from_json;
use runtime::identify::excitation::device_excitation;
use runtime::model::device_params::DeviceParameters;
use runtime::model::generated::GeneratedDevice;
use runtime::model::no_patient::NoPatient;
use runtime::report::{SummaryInputs, write_session};
use runtime::safety::SafetyLimits;
use runtime::session::{ProgressOnly, SessionSpec, run_session_with_plant};
use runtime::setup::place_patient;
use runtime::sim::SimConfig;

use super::CliError;
use super::simulate::{SPEC_DEVICE, SimulateArgs, report, settings, targets};

/// `F` or `F1,F2,F3,F4`.
fn link_scales(s: &str) -> Result<[f64; 4], CliError> {
    let bad = |why: String| CliError::Usage(format!("--device-mass-scale {s:?}: {why}"));
    let values: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .map_err(|_| bad(format!("{p:?} is not a number")))
        })
        .collect::<Result<_, _>>()?;
    let scales = match values.as_slice() {
        [f] => [*f; 4],
        [a, b, c, d] => [*a, *b, *c, *d],
        _ => return Err(bad("expected one factor or four (L1,L2,L3,L4)".into())),
    };
    DeviceParameters::scaled_links(scales).map_err(|e| bad(e.to_string()))?;
    Ok(scales)
}

/// The controller's device: the spec's, or an identification's.
fn controller_device(file: Option<&Path>) -> Result<(DeviceParameters, String), CliError> {
    let Some(file) = file else {
        return Ok((DeviceParameters::spec(), SPEC_DEVICE.into()));
    };
    let place = file.display().to_string();
    let json = runtime::identify::read_json(file)
        .map_err(|e| CliError::Usage(format!("--device-params: {e}")))?;
    let d = device_params_from_json(&json, &place)
        .map_err(|e| CliError::Usage(format!("--device-params: {e}")))?;
    Ok((d, format!("identified ({place})")))
}

pub fn run(a: &SimulateArgs) -> Result<(), CliError> {
    if a.patient_id.is_some() || a.db.db.is_some() {
        return Err(CliError::Usage(
            "--routine device-excitation runs without a patient: it is not recorded in the \
             session store (drop --patient and --db)"
                .into(),
        ));
    }
    if a.thigh_mass.is_some() || a.shank_mass.is_some() || a.leg_params.is_some() {
        return Err(CliError::Usage(
            "--routine device-excitation has no patient: --thigh-mass, --shank-mass and \
             --leg-params do not apply"
                .into(),
        ));
    }
    if !a.faults.is_empty() {
        return Err(CliError::Usage(
            "--fault is not available in sessions without a patient".into(),
        ));
    }
    // The set-up's patient only charts the foot's path (hip position, segment lengths).
    let patient = a.patient.build()?;
    let title = "Device excitation (no patient)";
    let therapy = settings(a);
    therapy.validate()?;
    let (setup, chart) = place_patient(&patient, &targets(a))?;
    let plant_device = match &a.device_mass_scale {
        Some(s) => DeviceParameters::scaled_links(link_scales(s)?)?,
        None => DeviceParameters::spec(),
    };
    let (device, device_source) = controller_device(a.device_params.as_deref())?;
    println!("device model: {device_source}");
    let model = NoPatient::new(device, chart)?;
    let plant = NoPatient::new(plant_device, chart)?;
    let limits = SafetyLimits::for_session(&therapy, SimConfig::default().control_period_s);
    let excitation = device_excitation(&model, therapy.knee_rom_deg, limits.max_joint_speed)
        .map_err(|e| CliError::Usage(format!("device excitation: {e}")))?;
    let c = excitation.chosen;
    println!(
        "excitation: knee {:.0}°–{:.0}°, path {} rad/s, {} rad/s², {} strokes, {:.1} s, peak Q          speed {:.2} rad/s, condition number {:.1} (best of {} candidates)",
        c.knee_deg[0],
        c.knee_deg[1],
        c.path_speed_rad_s,
        c.path_acceleration_rad_s2,
        excitation.settings.repetitions,
        c.duration_s,
        c.peak_joint_speed_rad_s,
        c.condition_number,
        excitation.candidates.len()
    );
    let therapy = excitation.settings.clone();
    let mut spec = SessionSpec::new(therapy.clone());
    spec.patient_attached = false;
    spec.unloaded_path_limits = Some(excitation.path_limits);
    spec.max_duration_s = a.max_time;
    if let Some(hz) = a.sample_rate {
        let control_hz = 1.0 / spec.sim.control_period_s;
        if !(hz.is_finite() && hz > 0.0 && hz <= control_hz * (1.0 + 1e-9)) {
            return Err(CliError::Usage(format!(
                "--sample-rate {hz}: must be above 0 and at most the control rate, {control_hz:.0} Hz"
            )));
        }
        spec.record_period_s = 1.0 / hz;
    }
    if a.no_link_brakes {
        spec.sim.sensors.link_brake_torque_limit = 0.0;
    }
    spec.plant_spring_stiffness = a.spring_stiffness;
    spec.plant_sea()?;
    let mut quiet = |_: f64, _: f64| {};
    let run = run_session_with_plant(
        model,
        plant,
        GeneratedDevice::new(),
        &spec,
        &mut ProgressOnly(&mut quiet),
    )?;
    let inputs = SummaryInputs {
        patient: &patient,
        settings: &therapy,
        setup: &setup,
        model_name: "knee_5bar (generated; no patient: the leg angles chart the foot)",
        capacity: None,
        simulated_patient: None,
        model_source: "none: no patient attached (the set-up's leg charts the foot's path)",
        device_source: &device_source,
        simulated_device: (plant_device != device).then_some(&plant_device),
    };
    let written = write_session(
        &a.out,
        &model,
        &GeneratedDevice::new(),
        &run,
        &inputs,
        title,
    )?;
    report(title, &a.out, &setup, &run, &written);
    println!(
        "  no patient: safety checks not applicable: {}",
        run.limits.not_applicable().join(", ")
    );
    if run.outcome.failed() {
        return Err(CliError::SessionFailed(run.outcome.reasons.join("; ")));
    }
    Ok(())
}
