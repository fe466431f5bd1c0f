//! `knee-rehab simulate` and the demonstration session: plan the routine for the patient, place
//! them, run the simulated session with a progress bar, write the outputs and say where.

use std::path::{Path, PathBuf};

use clap::Args as ClapArgs;
use indicatif::{ProgressBar, ProgressStyle};

use runtime::capacity::check_capacity;
use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::patient::Patient;
use runtime::report::{SummaryInputs, write_session};
use runtime::routine::TherapySettings;
use runtime::routine::settings::{DEFAULT_HEEL_SLIDE_KNEE_MIN_DEG, DEFAULT_SLR_KNEE_FLEXION_DEG};
use runtime::safety::SafetyLimits;
use runtime::safety::events::EventKind;
use runtime::session::{
    ProgressOnly, SessionRun, SessionSpec, SessionStatus, run_session_with_plant,
};
use runtime::setup::{SetupTargets, place_patient};
use runtime::sim::{FaultKind, ScheduledFault};
use runtime::store::Store;
use runtime::store::recorder::{SessionEnd, SessionRecorder, SessionStart, routine_name};

use super::records::DbArgs;
use super::{CliError, PatientArgs, RoutineArg};

#[derive(Debug, ClapArgs)]
pub struct SimulateArgs {
    /// The routine.
    #[arg(long, value_enum)]
    pub routine: RoutineArg,
    #[command(flatten)]
    pub patient: PatientArgs,
    /// Full-range repetitions.
    #[arg(long, default_value_t = 2)]
    pub reps: u32,
    /// Warm-up cycles (mid-range to full) before the repetitions.
    #[arg(long, default_value_t = 1)]
    pub warm_up: u32,
    /// Peak joint speed, °/min (14–230).
    #[arg(long, default_value_t = 120.0)]
    pub speed: f64,
    /// Leg raise: largest hip flexion, °.
    #[arg(long, default_value_t = 60.0)]
    pub hip_max: f64,
    /// Leg raise: the knee flexion held ("knee extended within 5°"), °.
    #[arg(long, default_value_t = DEFAULT_SLR_KNEE_FLEXION_DEG)]
    pub knee_hold: f64,
    /// Knee flexion: the extension end, °.
    #[arg(long, default_value_t = DEFAULT_HEEL_SLIDE_KNEE_MIN_DEG)]
    pub knee_min: f64,
    /// Knee flexion: the flexion end, °.
    #[arg(long, default_value_t = 120.0)]
    pub knee_max: f64,
    /// Pause at each end, s.
    #[arg(long, default_value_t = 1.0)]
    pub pause: f64,
    /// Reverse-on-load threshold (unexpected heel force), N.
    #[arg(long, default_value_t = 150.0)]
    pub reverse_on_load: f64,
    /// Inject a fault KIND@T (T in s): imu-dropout (IMU of L3 stops, reads time out),
    /// encoder-glitch (Q1's motor encoder 5000 counts off for 3 readings), motor-fault (drive
    /// Q1 to its fault state), can-timeout (the CAN link to both drives goes silent), spasm (an
    /// extensor knee torque of 35 N·m within 0.2 s, 1.5 s long: a protective stop on the
    /// knee's speed; held with the knee flexed ≳ 65°), spasm-mild (25 N·m over 1 s: the routine
    /// only reverses), imu-freeze, imu-failure, imus-failure (both IMUs), deflection-freeze,
    /// encoder-freeze; sensors that lie with live frames: encoder-stuck, deflection-stuck,
    /// imu-stuck, encoder-nan, deflection-nan, imu-nan, imu-inf (on the first device). Repeat
    /// --fault for combined faults (e.g. one during the stop's deceleration).
    #[arg(long = "fault")]
    pub faults: Vec<String>,
    /// Stop the simulation after this many seconds whatever happens.
    #[arg(long)]
    pub max_time: Option<f64>,
    /// Rows of trajectory.csv per second (default 100; at most the control rate, 1000).
    #[arg(long, value_name = "HZ")]
    pub sample_rate: Option<f64>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Simulate the device without its link-side brakes (the motors' brakes alone holding
    /// through the springs, as before issue 12): to see what they are for.
    #[arg(long)]
    pub no_link_brakes: bool,
    /// Run even if the set-up's capacity check finds the device too weak for this patient
    /// (to see what would happen: the session is reported failed if the leg is not held).
    #[arg(long)]
    pub allow_over_capacity: bool,
    /// Record the session in the session store under this patient (added beforehand with
    /// `knee-rehab patients add`; their stored anthropometry is used).
    #[arg(long = "patient", value_name = "ID")]
    pub patient_id: Option<String>,
    #[command(flatten)]
    pub db: DbArgs,
    /// The simulated patient's thigh mass, kg, away from the table's (the controller keeps
    /// the table's model): a patient to identify.
    #[arg(long)]
    pub thigh_mass: Option<f64>,
    /// The simulated patient's shank mass (shank and foot), kg, away from the table's.
    #[arg(long)]
    pub shank_mass: Option<f64>,
    /// The leg model the controller uses (feed-forward, heel-force estimate, capacity check):
    /// an identification's JSON (`knee-rehab identify --json`), whose segment masses, COM
    /// positions and inertias replace the table's; the placement's geometry is kept.
    #[arg(long)]
    pub leg_params: Option<PathBuf>,
    /// Device-only sessions (`--routine device-excitation`): the simulated device's links
    /// heavier or lighter than the spec's, F (every link) or F1,F2,F3,F4 (L1..L4): each
    /// link's mass, first moment and inertia times its factor. The controller keeps the
    /// spec's device (or --device-params).
    #[arg(long, value_name = "F|F1,F2,F3,F4")]
    pub device_mass_scale: Option<String>,
    /// Device-only sessions: the device model the controller uses (feed-forward): an
    /// identification's JSON (`identify --device --json`), its base parameters.
    #[arg(long, value_name = "FILE")]
    pub device_params: Option<PathBuf>,
    /// The simulated springs' stiffness K1,K2, N·m/rad, away from the SEA parameters' (the
    /// controller keeps the nominal ones): springs to identify (`identify --stiffness`).
    #[arg(long, value_name = "K1,K2", value_parser = super::parse_pair, allow_hyphen_values = true)]
    pub spring_stiffness: Option<[f64; 2]>,
}

/// A session to be recorded in the store.
pub(super) struct Recording {
    pub store: Store,
    pub patient_id: String,
    pub faults: Vec<String>,
    pub backend: &'static str,
}

impl SimulateArgs {
    /// The patient (stored under `--patient`, or from the anthropometry options) and, with
    /// `--patient`, the open store to record the session in.
    pub(super) fn patient_and_recording(
        &self,
        backend: &'static str,
    ) -> Result<(Patient, Option<Recording>), CliError> {
        let Some(id) = &self.patient_id else {
            if self.db.db.is_some() {
                return Err(CliError::Usage(
                    "--db names the store to record in: give --patient ID too".into(),
                ));
            }
            return Ok((self.patient.build()?, None));
        };
        if self.patient.given() {
            return Err(CliError::Usage(format!(
                "--patient {id:?} brings the stored anthropometry: drop --height, --mass, \
                 --thigh, --shank and --force-height (or add a new patient)"
            )));
        }
        let mut store = self.db.open_existing()?;
        let (_, patient) = store.build_patient(id)?;
        Ok((
            patient,
            Some(Recording {
                store,
                patient_id: id.clone(),
                faults: self.faults.clone(),
                backend,
            }),
        ))
    }
}

/// The leg model the controller uses: the set-up's (table) leg, or with `--leg-params` its
/// segments' masses, COM positions and inertias from an identification; and what it is, for
/// the session's summary.
pub(super) fn controller_leg(
    table: &generated::knee_5bar_leg::Params,
    file: Option<&Path>,
) -> Result<(generated::knee_5bar_leg::Params, String), CliError> {
    let Some(file) = file else {
        return Ok((*table, "anthropometric table (the set-up's patient)".into()));
    };
    let (id, source) = super::identify::leg_from_file(file)?;
    let leg = generated::knee_5bar_leg::Params {
        thigh_mass: id.thigh_mass,
        shank_mass: id.shank_mass,
        thigh_com: id.thigh_com,
        shank_com: id.shank_com,
        thigh_inertia: id.thigh_inertia,
        shank_inertia: id.shank_inertia,
        ..*table
    };
    leg.check()
        .map_err(|e| CliError::Usage(format!("--leg-params {}: {e}", file.display())))?;
    Ok((leg, source))
}

fn parse_fault(s: &str) -> Result<Vec<ScheduledFault>, CliError> {
    let (kind, at) = s
        .split_once('@')
        .ok_or_else(|| CliError::Usage(format!("--fault {s:?}: expected KIND@SECONDS")))?;
    let at_s: f64 = at
        .parse()
        .ok()
        .filter(|t: &f64| t.is_finite() && *t >= 0.0)
        .ok_or_else(|| CliError::Usage(format!("--fault {s:?}: {at:?} is not a time in s")))?;
    let fault = match kind {
        "imu-dropout" => FaultKind::ImuDropout { imu: 0 },
        "encoder-glitch" => FaultKind::ENCODER_GLITCH,
        "motor-fault" => FaultKind::MotorFault { joint: 0 },
        "can-timeout" => FaultKind::CanTimeout,
        "spasm" => FaultKind::STRONG_SPASM,
        "spasm-mild" => FaultKind::MILD_SPASM,
        "imu-freeze" => FaultKind::ImuFreeze { imu: 0 },
        "imu-failure" => FaultKind::ImuFailure { imu: 0 },
        "deflection-freeze" => FaultKind::DeflectionFreeze { joint: 0 },
        "encoder-freeze" => FaultKind::EncoderFreeze { joint: 0 },
        "encoder-stuck" => FaultKind::EncoderStuck { joint: 0 },
        "deflection-stuck" => FaultKind::DeflectionStuck { joint: 0 },
        "imu-stuck" => FaultKind::ImuStuck { imu: 0 },
        "encoder-nan" => FaultKind::EncoderNonFinite {
            joint: 0,
            value: f64::NAN,
        },
        "deflection-nan" => FaultKind::DeflectionNonFinite {
            joint: 0,
            value: f64::NAN,
        },
        "imu-nan" => FaultKind::ImuNonFinite {
            imu: 0,
            value: f64::NAN,
        },
        "imu-inf" => FaultKind::ImuNonFinite {
            imu: 0,
            value: f64::INFINITY,
        },
        // Both IMUs at once (a shared bus or supply).
        "imus-failure" => {
            return Ok(vec![
                ScheduledFault {
                    at_s,
                    fault: FaultKind::ImuFailure { imu: 0 },
                },
                ScheduledFault {
                    at_s,
                    fault: FaultKind::ImuFailure { imu: 1 },
                },
            ]);
        }
        other => {
            return Err(CliError::Usage(format!(
                "--fault {s:?}: unknown fault {other:?} (imu-dropout, encoder-glitch, \
                 motor-fault, can-timeout, spasm, spasm-mild, imu-freeze, imu-failure, \
                 imus-failure, deflection-freeze, encoder-freeze, encoder-stuck, \
                 deflection-stuck, imu-stuck, encoder-nan, deflection-nan, imu-nan, imu-inf)"
            )));
        }
    };
    Ok(vec![ScheduledFault { at_s, fault }])
}

pub(super) fn settings(a: &SimulateArgs) -> TherapySettings {
    let base = match a.routine {
        RoutineArg::LegRaise => TherapySettings {
            slr_knee_flexion_deg: a.knee_hold,
            ..TherapySettings::straight_leg_raise(a.hip_max)
        },
        // The calibration's range and speed are chosen by `calibrated` once the patient is
        // placed; it starts from the heel slide over the set range.
        RoutineArg::KneeFlexion | RoutineArg::Calibration | RoutineArg::DeviceExcitation => {
            TherapySettings {
                knee_rom_deg: [a.knee_min, a.knee_max],
                ..TherapySettings::heel_slide(a.knee_max)
            }
        }
    };
    if a.routine == RoutineArg::Calibration {
        return base;
    }
    TherapySettings {
        speed_deg_per_min: a.speed,
        warm_up_cycles: a.warm_up,
        repetitions: a.reps,
        pause_at_extension_s: a.pause,
        pause_at_flexion_s: a.pause,
        reverse_on_load_n: a.reverse_on_load,
        ..base
    }
}

/// The set-up targets: this routine's range, the other routine's defaults.
pub(super) fn targets(a: &SimulateArgs) -> SetupTargets {
    let mut t = SetupTargets::default();
    match a.routine {
        RoutineArg::LegRaise => {
            t.slr_hip_max_deg = a.hip_max;
            t.slr_knee_deg = a.knee_hold;
        }
        RoutineArg::KneeFlexion | RoutineArg::Calibration | RoutineArg::DeviceExcitation => {
            t.heel_slide_knee_deg = [a.knee_min, a.knee_max]
        }
    }
    t
}

/// How to run one session.
#[derive(Debug, Clone, Copy, Default)]
struct Options {
    quiet: bool,
    allow_over_capacity: bool,
    no_link_brakes: bool,
    /// trajectory.csv's rows per second (None: the session's default).
    sample_rate_hz: Option<f64>,
    /// The simulated patient's segment masses, when not the table's.
    plant_masses: [Option<f64>; 2],
    /// The simulated springs' stiffness, when not the nominal SEA's.
    plant_springs: Option<[f64; 2]>,
}

/// [`Options`] and the `--leg-params` file.
#[derive(Debug, Clone, Copy, Default)]
struct Models<'a> {
    leg_params: Option<&'a Path>,
}

/// The simulated patient's leg: `leg` with the segment masses replaced (each inertia scaled
/// with its mass: the same shape, a heavier or lighter segment), checked against the spec.
pub fn plant_leg(
    leg: &generated::knee_5bar_leg::Params,
    masses: [Option<f64>; 2],
) -> Result<generated::knee_5bar_leg::Params, CliError> {
    let mut p = *leg;
    if let Some(m) = masses[0] {
        if !(m.is_finite() && m > 0.0) {
            return Err(CliError::Usage(format!(
                "--thigh-mass {m}: not a mass in kg"
            )));
        }
        p.thigh_inertia *= m / p.thigh_mass;
        p.thigh_mass = m;
    }
    if let Some(m) = masses[1] {
        if !(m.is_finite() && m > 0.0) {
            return Err(CliError::Usage(format!(
                "--shank-mass {m}: not a mass in kg"
            )));
        }
        p.shank_inertia *= m / p.shank_mass;
        p.shank_mass = m;
    }
    p.check()
        .map_err(|e| CliError::Usage(format!("the simulated patient: {e}")))?;
    Ok(p)
}

/// Runs one session and writes it to `out`.
#[allow(clippy::too_many_arguments)]
fn simulate_session(
    patient: &Patient,
    settings: TherapySettings,
    targets: &SetupTargets,
    faults: Vec<ScheduledFault>,
    max_time: Option<f64>,
    out: &Path,
    title: &str,
    options: Options,
    models: Models,
    recording: Option<Recording>,
) -> Result<SessionRun, CliError> {
    let Options {
        quiet,
        allow_over_capacity,
        no_link_brakes,
        sample_rate_hz,
        plant_masses,
        plant_springs,
    } = options;
    settings.validate()?;
    let (setup, table) = place_patient(patient, targets)?;
    // The simulated patient is the table's (or has the masses asked for); the controller
    // computes with the table or the identified leg.
    let plant_params = plant_leg(&table, plant_masses)?;
    let (leg, model_source) = controller_leg(&table, models.leg_params)?;
    // Before any motion: can the device move and hold this leg through this routine?
    let limits = SafetyLimits::for_session(
        &settings,
        SessionSpec::new(settings.clone()).sim.control_period_s,
    );
    let capacity = check_capacity(&leg, patient.body_mass_kg, &settings, &limits)?;
    if let Some(refusal) = capacity.refusal(patient.body_mass_kg) {
        if !allow_over_capacity {
            // Refused before any motion: recorded as a refusal, not as a session.
            if let Some(mut r) = recording {
                let settings_json = serde_json::to_string(&settings)?;
                r.store.record_refusal(
                    &r.patient_id,
                    routine_name(&settings),
                    &settings_json,
                    &refusal,
                )?;
                eprintln!(
                    "the refusal is recorded for patient {:?} in {}",
                    r.patient_id,
                    r.store.location()
                );
            }
            return Err(CliError::Capacity(refusal));
        }
        eprintln!("warning: {refusal} (running anyway: --allow-over-capacity)");
    }
    let model = GeneratedLeg::new(leg)?;
    let plant = GeneratedLeg::new(plant_params)?;
    let device = GeneratedDevice::new();
    let mut spec = SessionSpec::new(settings.clone());
    spec.faults = faults;
    spec.max_duration_s = max_time;
    if let Some(hz) = sample_rate_hz {
        spec.record_period_s = 1.0 / hz;
    }
    if no_link_brakes {
        spec.sim.sensors.link_brake_torque_limit = 0.0;
    }
    spec.plant_spring_stiffness = plant_springs;
    spec.plant_sea()?;
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        let bar = ProgressBar::new(1000);
        if let Ok(style) =
            ProgressStyle::with_template("{msg} [{bar:40}] {percent:>3}% (simulated {prefix})")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(title.to_string());
        bar
    };
    let mut progress = |t: f64, end: f64| {
        if end > 0.0 {
            bar.set_position((1000.0 * (t / end).clamp(0.0, 1.0)) as u64);
            bar.set_prefix(format!("{t:.0}/{end:.0} s"));
        }
    };
    let model_name = "knee_5bar_leg (generated)";
    let (run, recorded) = match recording {
        None => {
            let mut observer = ProgressOnly(&mut progress);
            (
                run_session_with_plant(model, plant, device, &spec, &mut observer),
                None,
            )
        }
        Some(r) => {
            let params = runtime::model::Mechanism::parameters(&model);
            // The store says which leg model the controller computed with, as the summary does.
            let stored_model = format!("{model_name}; leg: {model_source}");
            let start = SessionStart {
                patient_id: &r.patient_id,
                backend: r.backend,
                settings: &settings,
                model: &stored_model,
                params,
                faults: &r.faults,
                out_dir: Some(out),
            };
            let mut recorder = SessionRecorder::start(r.store, &start)?;
            let run = {
                let mut observer = recorder.observer(&mut progress);
                run_session_with_plant(model, plant, device, &spec, &mut observer)
            };
            // The store is told how it ended before anything else can fail.
            let end = match &run {
                Ok(run) => SessionEnd::from_run(run, max_time),
                Err(e) => SessionEnd::not_run(format!("the session could not run: {e}")),
            };
            (run, Some(recorder.finish(end)))
        }
    };
    bar.finish_and_clear();
    let run = run?;
    // A store that failed does not unmake the session: its files are written and reported,
    // then the store's error.
    let recorded = recorded.transpose();
    let inputs = SummaryInputs {
        patient,
        settings: &settings,
        setup: &setup,
        model_name,
        capacity: Some(&capacity),
        simulated_patient: (plant_params != leg).then_some(&plant_params),
        model_source: &model_source,
        device_source: SPEC_DEVICE,
        simulated_device: None,
    };
    let written = write_session(out, &model, &device, &run, &inputs, title)?;
    report(title, out, &setup, &run, &written);
    if let Some((mut store, id)) = recorded? {
        store.record_files(id, &written)?;
        println!("  recorded as session #{id} in {}", store.location());
    }
    if run.outcome.failed() {
        return Err(CliError::SessionFailed(run.outcome.reasons.join("; ")));
    }
    Ok(run)
}

/// What the controller's device model is when it is the spec's.
pub(super) const SPEC_DEVICE: &str = "the spec's (knee_5bar)";

pub(super) fn report(
    title: &str,
    out: &Path,
    setup: &runtime::setup::Setup,
    run: &SessionRun,
    written: &[PathBuf],
) {
    let s = &run.stats;
    println!("{title}: outputs in {}", out.display());
    for w in written {
        println!("  {}", w.display());
    }
    println!(
        "  placement x = {:.4} m (design margin {:.3}); simulated {:.1} s in {:.2} s wall",
        setup.x_m, setup.margin, s.simulated_s, s.wall_s
    );
    println!(
        "  hip {:.1}°..{:.1}°, knee {:.1}°..{:.1}°; max tracking error Q1 {:.4}°, Q2 {:.4}°; \
         hip/knee vs routine {:.2}°/{:.2}°",
        s.hip_range_deg[0],
        s.hip_range_deg[1],
        s.knee_range_deg[0],
        s.knee_range_deg[1],
        s.max_tracking_error_rad[0].to_degrees(),
        s.max_tracking_error_rad[1].to_degrees(),
        s.max_patient_error_deg[0],
        s.max_patient_error_deg[1],
    );
    println!(
        "  peak spring torques {:.1} / {:.1} N·m, peak heel force {:.0} N",
        s.peak_link_torque_nm[0], s.peak_link_torque_nm[1], s.peak_heel_force_n
    );
    for e in &run.events {
        println!("  {:9.3} s  {:?}: {}", e.t, e.kind, e.cause);
    }
    let stopped = run
        .events
        .iter()
        .any(|e| e.kind == EventKind::ProtectiveStop);
    match run.outcome.status {
        SessionStatus::Completed => println!("  the session completed"),
        SessionStatus::Interrupted => println!("  the session was cut short by --max-time"),
        SessionStatus::StoppedHeld => {
            let speed = run.outcome.final_speed_rad_s;
            match run.outcome.hold {
                Some(h) => println!(
                    "  the session ended in a protective stop: leg held at rest (hip/knee drift \
                     at most {:.1}°, heel {:.0} mm; at most {speed:.3} rad/s over the last 0.25 s)",
                    h.max_drift_deg, h.heel_moved_mm
                ),
                None => println!("  the session ended in a protective stop ({speed:.3} rad/s)"),
            }
        }
        SessionStatus::Failed => {
            println!(
                "  FAILED{}:",
                if stopped {
                    " after a protective stop"
                } else {
                    ""
                }
            );
            for r in &run.outcome.reasons {
                println!("    {r}");
            }
        }
    }
}

pub fn run(a: &SimulateArgs) -> Result<(), CliError> {
    if a.routine == RoutineArg::DeviceExcitation {
        return super::simulate_device::run(a);
    }
    if a.device_mass_scale.is_some() || a.device_params.is_some() {
        return Err(CliError::Usage(
            "--device-mass-scale and --device-params are for sessions without a patient \
             (--routine device-excitation); with a patient the device + leg model uses the \
             spec's device"
                .into(),
        ));
    }
    let (patient, recording) = a.patient_and_recording("simulator")?;
    for w in &patient.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(t) = a.max_time
        && !(t.is_finite() && t > 0.0)
    {
        return Err(CliError::Usage(format!(
            "--max-time {t}: must be a finite number of seconds above 0"
        )));
    }
    if let Some(hz) = a.sample_rate {
        let control_hz = 1.0 / SessionSpec::new(settings(a)).sim.control_period_s;
        if !(hz.is_finite() && hz > 0.0 && hz <= control_hz * (1.0 + 1e-9)) {
            return Err(CliError::Usage(format!(
                "--sample-rate {hz}: must be a finite number of samples per second above 0 and \
                 at most the control rate, {control_hz:.0} Hz (one row per control cycle)"
            )));
        }
    }
    let faults = a
        .faults
        .iter()
        .map(|f| parse_fault(f))
        .collect::<Result<Vec<_>, _>>()?
        .concat();
    let title = match a.routine {
        RoutineArg::LegRaise => "Straight-leg raise",
        RoutineArg::KneeFlexion => "Knee flexion (heel slide)",
        RoutineArg::Calibration => "Calibration (excitation heel slide)",
        RoutineArg::DeviceExcitation => "Device excitation (no patient)",
    };
    let therapy = calibrated(a, &patient, settings(a))?;
    simulate_session(
        &patient,
        therapy,
        &targets(a),
        faults,
        a.max_time,
        &a.out,
        title,
        Options {
            quiet: a.quiet,
            allow_over_capacity: a.allow_over_capacity,
            no_link_brakes: a.no_link_brakes,
            sample_rate_hz: a.sample_rate,
            plant_masses: [a.thigh_mass, a.shank_mass],
            plant_springs: a.spring_stiffness,
        },
        Models {
            leg_params: a.leg_params.as_deref(),
        },
        recording,
    )?;
    Ok(())
}

/// The session's settings: `settings` as they are, or for `--routine calibration` the heel
/// slide the calibration chooses for this patient (placed as the session will be, with the
/// leg model the controller will use), printed with its condition number.
pub(super) fn calibrated(
    a: &SimulateArgs,
    patient: &Patient,
    settings: TherapySettings,
) -> Result<TherapySettings, CliError> {
    if a.routine != RoutineArg::Calibration {
        return Ok(settings);
    }
    let (_, table) = place_patient(patient, &targets(a))?;
    let (leg, _) = controller_leg(&table, a.leg_params.as_deref())?;
    let model = GeneratedLeg::new(leg)?;
    let c = runtime::identify::calibration::calibration(&model, settings.knee_rom_deg, a.speed)
        .map_err(|e| CliError::Usage(format!("calibration: {e}")))?;
    println!(
        "calibration: knee {:.0}°–{:.0}° at {:.0}°/min ({:.1} s), condition number {:.2} (best of {} candidates; worst {:.2})",
        c.chosen.knee_deg[0],
        c.chosen.knee_deg[1],
        c.chosen.speed_deg_per_min,
        c.chosen.duration_s,
        c.chosen.condition_number,
        c.candidates.len(),
        c.candidates
            .iter()
            .map(|k| k.condition_number)
            .fold(0.0, f64::max)
    );
    Ok(TherapySettings {
        reverse_on_load_n: settings.reverse_on_load_n,
        ..c.settings
    })
}

/// The demonstration: both routines for the default patient (1.70 m, 65 kg), one warm-up cycle
/// and one repetition each at 180°/min, written to `out/leg-raise` and `out/knee-flexion`.
pub fn demo(out: &Path) -> Result<(), CliError> {
    let patient = runtime::patient::PatientSpec::new(1.70, 65.0).build()?;
    println!(
        "knee-rehab demonstration: default patient 1.70 m, 65 kg (thigh {:.3} m, shank {:.3} m)",
        patient.thigh.length, patient.shank.length
    );
    let quick = |s: TherapySettings| TherapySettings {
        speed_deg_per_min: 180.0,
        warm_up_cycles: 1,
        repetitions: 1,
        pause_at_extension_s: 1.0,
        pause_at_flexion_s: 1.0,
        ..s
    };
    let targets = SetupTargets::default();
    for (name, title, settings) in [
        (
            "leg-raise",
            "Straight-leg raise",
            quick(TherapySettings::straight_leg_raise(60.0)),
        ),
        (
            "knee-flexion",
            "Knee flexion (heel slide)",
            quick(TherapySettings::heel_slide(120.0)),
        ),
    ] {
        simulate_session(
            &patient,
            settings,
            &targets,
            Vec::new(),
            None,
            &out.join(name),
            title,
            Options::default(),
            Models::default(),
            None,
        )?;
    }
    println!(
        "done: open {}/leg-raise/*.svg and {}/knee-flexion/*.svg, or read summary.json there",
        out.display(),
        out.display()
    );
    Ok(())
}
