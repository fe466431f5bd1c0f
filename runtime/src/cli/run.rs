//! `knee-rehab run`: the session `simulate` would run, on the hardware. The patient is placed
//! and the routine planned exactly as for the simulator; the hardware backend always performs
//! the dry run first (bus, drives, spring encoders, IMUs) and refuses to start away from the
//! routine's first pose. A hardware session writes its events to `OUT/events.json` and, with
//! `--patient`, is recorded in the session store as it happens (its events and heartbeat; the
//! hardware has no plant truth to sample, so no ROM figures).

use clap::Args as ClapArgs;

use runtime::hardware::run::{RunArgs as HardwareArgs, RunOutcome, run_observed};
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::safety::events::EventKind;
use runtime::session::ProgressOnly;
use runtime::session::SessionSpec;
use runtime::setup::place_patient;
use runtime::store::recorder::{SessionEnd, SessionRecorder, SessionStart, StoredStatus};

use super::CliError;
use super::simulate::{SimulateArgs, settings, targets};

#[derive(Debug, ClapArgs)]
pub struct RunArgs {
    /// SocketCAN interface of the drives and spring encoders, e.g. `can0`.
    #[arg(long, value_name = "IFACE")]
    pub can: String,
    /// Linux I²C device of the IMUs, e.g. `/dev/i2c-1`.
    #[arg(long, value_name = "I2C_DEV")]
    pub imu: String,
    /// Check the bus and the devices, then exit.
    #[arg(long)]
    pub dry_run: bool,
    #[command(flatten)]
    pub session: SimulateArgs,
}

pub fn run(a: &RunArgs) -> Result<(), CliError> {
    let s = &a.session;
    if !s.faults.is_empty() {
        return Err(CliError::Usage(
            "--fault injects faults into the simulator; it has no meaning on hardware".into(),
        ));
    }
    if s.thigh_mass.is_some() || s.shank_mass.is_some() {
        return Err(CliError::Usage(
            "--thigh-mass and --shank-mass set the simulated patient; on hardware the patient is real (use --leg-params for an identified model)".into(),
        ));
    }
    if s.spring_stiffness.is_some() || s.device_mass_scale.is_some() {
        return Err(CliError::Usage(
            "--spring-stiffness and --device-mass-scale set the simulated device; on hardware \
             the device is real"
                .into(),
        ));
    }
    if s.routine == super::RoutineArg::DeviceExcitation || s.device_params.is_some() {
        // The hardware backend runs the device + leg controller only (for now).
        return Err(CliError::Usage(
            "--routine device-excitation and --device-params run in the simulator only: the \
             hardware backend does not run a session without a patient yet"
                .into(),
        ));
    }
    let (patient, recording) = s.patient_and_recording("hardware")?;
    for w in &patient.warnings {
        eprintln!("warning: {w}");
    }
    let therapy = super::simulate::calibrated(s, &patient, settings(s))?;
    therapy.validate()?;
    let (setup, table) = place_patient(&patient, &targets(s))?;
    let (leg, model_source) = super::simulate::controller_leg(&table, s.leg_params.as_deref())?;
    println!("leg model: {model_source}");
    println!(
        "placement x = {:.4} m (design margin {:.3})",
        setup.x_m, setup.margin
    );
    let model = GeneratedLeg::new(leg)?;
    let spec = SessionSpec::new(therapy);
    let args = HardwareArgs {
        can: a.can.clone(),
        imu: a.imu.clone(),
        dry_run: a.dry_run,
    };
    // A session is recorded only when one can start: not for the dry run, nor on a build
    // without the hardware backend (which refuses at once).
    let recording = recording.filter(|_| !a.dry_run && cfg!(feature = "linux-can"));
    let outcome = match recording {
        None => run_observed(
            &args,
            model,
            GeneratedDevice::new(),
            &spec,
            &mut ProgressOnly(&mut |_, _| {}),
        ),
        Some(r) => {
            let faults: Vec<String> = Vec::new();
            let start = SessionStart {
                patient_id: &r.patient_id,
                backend: r.backend,
                settings: &spec.settings,
                model: "knee_5bar_leg (generated)",
                params: runtime::model::Mechanism::parameters(&model),
                faults: &faults,
                out_dir: Some(&s.out),
            };
            let mut recorder = SessionRecorder::start(r.store, &start)?;
            let outcome = {
                let mut quiet = |_: f64, _: f64| {};
                let mut observer = recorder.observer(&mut quiet);
                run_observed(&args, model, GeneratedDevice::new(), &spec, &mut observer)
            };
            let end = match &outcome {
                Ok(RunOutcome::Session(run)) => {
                    let stop = run
                        .events
                        .iter()
                        .find(|e| e.kind == EventKind::ProtectiveStop)
                        .map(|e| e.cause.clone());
                    SessionEnd {
                        status: if run.final_mode.latched() {
                            StoredStatus::Stopped
                        } else {
                            StoredStatus::Completed
                        },
                        cause: if run.final_mode.latched() {
                            Some(stop.unwrap_or_else(|| "protective stop".into()))
                        } else {
                            None
                        },
                        events: Some(run.events.clone()),
                        stats: None,
                        outcome: None,
                    }
                }
                Ok(RunOutcome::DryRun(_)) => SessionEnd::not_run("only the dry run was made"),
                Err(e) => SessionEnd::not_run(format!("the session could not run: {e}")),
            };
            let (_, id) = recorder.finish(end)?;
            println!("recorded as session #{id}");
            outcome
        }
    };
    match outcome? {
        RunOutcome::DryRun(report) => println!("{report}"),
        RunOutcome::Session(r) => {
            for e in &r.events {
                println!("{:9.3} s  {:?}: {}", e.t, e.kind, e.cause);
            }
            println!(
                "{} control cycles in {:.1} s ({} late, longest gap {:.1} ms)",
                r.control_cycles,
                r.duration_s,
                r.late_cycles,
                1e3 * r.longest_cycle_gap_s
            );
            std::fs::create_dir_all(&s.out)
                .and_then(|()| {
                    let json = serde_json::json!({
                        "events": r.events,
                        "control_cycles": r.control_cycles,
                        "late_cycles": r.late_cycles,
                        "duration_s": r.duration_s,
                        "leg_model": model_source,
                    });
                    std::fs::write(s.out.join("events.json"), json.to_string())
                })
                .map_err(|e| CliError::Usage(format!("cannot write {}: {e}", s.out.display())))?;
            println!("events written to {}", s.out.join("events.json").display());
            if r.final_mode.latched() {
                return Err(CliError::Usage(
                    "the session ended in a protective stop (see the events above)".into(),
                ));
            }
        }
    }
    Ok(())
}
