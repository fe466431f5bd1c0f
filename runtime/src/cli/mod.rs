//! The command line: argument definitions (clap) and dispatch. Each command lives in its own
//! module; they share the patient options and the error type.

mod bench;
mod configure;
mod identify;
mod model;
mod records;
mod run;
mod simulate;
mod simulate_device;

use std::path::PathBuf;

use clap::{Args as ClapArgs, Parser, Subcommand, ValueEnum};
use thiserror::Error;

use runtime::patient::{Patient, PatientSpec};

/// Simulate and inspect the five-bar knee rehabilitation device.
#[derive(Debug, Parser)]
#[command(name = "knee-rehab", version, about)]
pub struct Args {
    #[command(subcommand)]
    pub command: Option<Command>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a therapy session; write trajectory.csv, summary.json and SVG figures.
    Simulate(simulate::SimulateArgs),
    /// Evaluate the generated model at one state (reduced dynamics, foot, forces, margins).
    Model(model::ModelArgs),
    /// Set a patient up: leg segments, placement x, reachable range of motion.
    Configure(configure::ConfigureArgs),
    /// ns per call of the generated functions and of the numeric-Lagrangian baseline.
    Bench(bench::BenchArgs),
    /// Run the same session as `simulate` on the hardware (EPOS4 drives over SocketCAN, BNO055
    /// IMUs over Linux I²C; needs the `linux-can` feature), or only check it with --dry-run.
    Run(run::RunArgs),
    /// The patients of the session store: add one, list them, show one.
    Patients(records::PatientsArgs),
    /// A patient's sessions from the store, in start order (--json, --html OUT.html).
    History(records::HistoryArgs),
    /// Identify the patient's leg (masses, first moments, inertias, with standard errors) from
    /// a session's trajectory.csv and summary.json.
    Identify(identify::IdentifyArgs),
    /// The demonstration session (also what runs without a command).
    Demo {
        /// Where to write the outputs.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
}

/// The patient, as `configure`, `model` and `simulate` take it.
#[derive(Debug, Clone, ClapArgs)]
pub struct PatientArgs {
    /// Body height, m (1.40–1.90) [default: 1.70].
    #[arg(long)]
    pub height: Option<f64>,
    /// Body mass, kg [default: 65].
    #[arg(long)]
    pub mass: Option<f64>,
    /// Measured thigh length (hip to knee), m; replaces the table's estimate.
    #[arg(long)]
    pub thigh: Option<f64>,
    /// Measured shank length (knee to ankle, as the paper measures the leg), m; the model's
    /// shank adds the ankle height to reach the heel.
    #[arg(long)]
    pub shank: Option<f64>,
    /// Accept a height outside 1.40–1.90 m.
    #[arg(long)]
    pub force_height: bool,
}

/// The default patient's height and mass.
pub const DEFAULT_HEIGHT_M: f64 = 1.70;
pub const DEFAULT_MASS_KG: f64 = 65.0;

impl PatientArgs {
    /// Whether any anthropometry was given (a stored patient brings their own).
    pub fn given(&self) -> bool {
        self.height.is_some()
            || self.mass.is_some()
            || self.thigh.is_some()
            || self.shank.is_some()
            || self.force_height
    }

    pub fn spec(&self) -> PatientSpec {
        let mut spec = PatientSpec::new(
            self.height.unwrap_or(DEFAULT_HEIGHT_M),
            self.mass.unwrap_or(DEFAULT_MASS_KG),
        );
        if let Some(t) = self.thigh {
            spec = spec.measured_thigh(t);
        }
        if let Some(s) = self.shank {
            spec = spec.measured_leg(s);
        }
        if self.force_height {
            spec = spec.force_height();
        }
        spec
    }

    pub fn build(&self) -> Result<Patient, CliError> {
        Ok(self.spec().build()?)
    }
}

/// The two routines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RoutineArg {
    /// Straight-leg raise: hip flexion with the knee held extended.
    LegRaise,
    /// Knee flexion–extension as a heel slide: hip and knee flex together, heel on the table.
    KneeFlexion,
    /// A short heel slide chosen to excite the leg's parameters (smallest condition number of
    /// the identification regressor), for `identify`.
    Calibration,
    /// The device alone, no patient strapped in: the foot along the heel slide's path of the
    /// set-up's leg (which only charts it), for `identify --device` and `--stiffness`.
    DeviceExcitation,
}

/// Why a command failed.
#[derive(Debug, Error)]
pub enum CliError {
    #[error("patient: {0}")]
    Patient(#[from] runtime::patient::PatientError),
    #[error("routine: {0}")]
    Routine(#[from] runtime::routine::RoutineError),
    #[error("set-up: {0}")]
    Setup(#[from] runtime::setup::SetupError),
    #[error("model: {0}")]
    Model(#[from] runtime::model::ModelError),
    #[error("session: {0}")]
    Session(#[from] runtime::session::SessionError),
    #[error("output: {0}")]
    Report(#[from] runtime::report::ReportError),
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    #[error("{0}")]
    Usage(String),
    #[error("hardware: {0}")]
    Hardware(#[from] runtime::hardware::run::RunError),
    /// The session ran (its outputs are written) but failed: the leg was not held, the record
    /// does not end at rest, or the simulation failed.
    #[error("the session failed: {0}")]
    SessionFailed(String),
    #[error("capacity: {0}")]
    Capacity(String),
    #[error("capacity check: {0}")]
    CapacityCheck(#[from] runtime::capacity::CapacityError),
    #[error("{0}")]
    Store(#[from] runtime::store::StoreError),
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl CliError {
    /// The exit status: 3 for a session that ran and failed, 1 for anything that stopped the
    /// command before or while running it (2 is clap's, for a malformed command line).
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::SessionFailed(_) => 3,
            _ => 1,
        }
    }
}

/// A pair "a,b" of numbers (negative values allowed: `--qd -0.3,0.5` or `--qd=-0.3,0.5`).
pub fn parse_pair(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 2 {
        return Err(format!(
            "expected two numbers separated by a comma, got {s:?}"
        ));
    }
    let mut out = [0.0; 2];
    for (o, p) in out.iter_mut().zip(&parts) {
        let v: f64 = p
            .parse()
            .map_err(|_| format!("{p:?} in {s:?} is not a number"))?;
        if !v.is_finite() {
            return Err(format!("{p:?} in {s:?} is not finite"));
        }
        *o = v;
    }
    Ok(out)
}

pub fn run(args: Args) -> Result<(), CliError> {
    match args.command {
        Some(Command::Simulate(a)) => simulate::run(&a),
        Some(Command::Model(a)) => model::run(&a),
        Some(Command::Configure(a)) => configure::run(&a),
        Some(Command::Bench(a)) => bench::run(&a),
        Some(Command::Run(a)) => run::run(&a),
        Some(Command::Patients(a)) => records::patients(&a),
        Some(Command::History(a)) => records::history(&a),
        Some(Command::Identify(a)) => identify::run(&a),
        Some(Command::Demo { out }) => simulate::demo(&out),
        None => simulate::demo(&PathBuf::from("out")),
    }
}
