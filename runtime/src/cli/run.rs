//! `knee-rehab run`: the session `simulate` would run, on the hardware. The patient is placed
//! and the routine planned exactly as for the simulator; the hardware backend always performs
//! the dry run first (bus, drives, spring encoders, IMUs) and refuses to start away from the
//! routine's first pose. A hardware session writes its events to `OUT/events.json`.

use clap::Args as ClapArgs;

use runtime::hardware::run::{RunArgs as HardwareArgs, RunOutcome, run as run_hardware};
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::session::SessionSpec;
use runtime::setup::place_patient;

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
    let patient = s.patient.build()?;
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
    match run_hardware(&args, model, GeneratedDevice::new(), &spec)? {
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
