//! `knee-rehab patients add|list|show` and `knee-rehab history`: the session store from the
//! command line. Every command takes `--db` (a file, or `postgres://…` with the `postgres`
//! feature; default `$XDG_DATA_HOME/knee-rehab/sessions.db`, else
//! `~/.local/share/knee-rehab/sessions.db`).

use std::path::PathBuf;

use clap::{Args as ClapArgs, Subcommand};
use serde_json::json;

use runtime::store::{Store, StoreLocation, html};

use super::{CliError, PatientArgs};

/// Where the store is, as every store command takes it.
#[derive(Debug, Clone, ClapArgs)]
pub struct DbArgs {
    /// The session store: a file path or postgres://user@host/db [default:
    /// $XDG_DATA_HOME/knee-rehab/sessions.db, else ~/.local/share/knee-rehab/sessions.db].
    #[arg(long, value_name = "PATH|URL")]
    pub db: Option<String>,
}

impl DbArgs {
    pub fn location(&self) -> Result<StoreLocation, CliError> {
        Ok(StoreLocation::from_option(self.db.as_deref())?)
    }

    /// Opens the store, creating it if needed.
    pub fn open(&self) -> Result<Store, CliError> {
        Ok(Store::open(&self.location()?)?)
    }

    /// Opens a store that exists (to read it).
    pub fn open_existing(&self) -> Result<Store, CliError> {
        Ok(Store::open_existing(&self.location()?)?)
    }
}

#[derive(Debug, ClapArgs)]
pub struct PatientsArgs {
    #[command(subcommand)]
    pub command: PatientsCommand,
}

#[derive(Debug, Subcommand)]
pub enum PatientsCommand {
    /// Add a patient by a pseudonymous identifier (no names needed) with their anthropometry.
    Add {
        /// The patient's identifier (1–64 characters).
        id: String,
        #[command(flatten)]
        patient: PatientArgs,
        #[command(flatten)]
        db: DbArgs,
    },
    /// List the patients.
    List {
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        db: DbArgs,
    },
    /// Show one patient: anthropometry, the leg estimated from it, sessions and refusals.
    Show {
        id: String,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        db: DbArgs,
    },
}

#[derive(Debug, ClapArgs)]
pub struct HistoryArgs {
    /// The patient's identifier.
    #[arg(long)]
    pub patient: String,
    /// Print the history as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write a self-contained progress page (inline SVG, no network) here.
    #[arg(long, value_name = "OUT.html")]
    pub html: Option<PathBuf>,
    #[command(flatten)]
    pub db: DbArgs,
}

pub fn patients(a: &PatientsArgs) -> Result<(), CliError> {
    match &a.command {
        PatientsCommand::Add { id, patient, db } => {
            if patient.height.is_none() || patient.mass.is_none() {
                return Err(CliError::Usage(
                    "patients add: give the patient's --height (m) and --mass (kg)".into(),
                ));
            }
            let mut store = db.open()?;
            let record = store.add_patient(id, &patient.spec())?;
            let built = record.spec().build()?;
            for w in &built.warnings {
                eprintln!("warning: {w}");
            }
            println!(
                "added patient {:?} to {}: {:.2} m, {:.1} kg (thigh {:.3} m, shank {:.3} m)",
                record.id,
                store.location(),
                record.height_m,
                record.body_mass_kg,
                built.thigh.length,
                built.shank.length
            );
        }
        PatientsCommand::List { json, db } => {
            let mut store = db.open_existing()?;
            let patients = store.patients()?;
            let mut rows = Vec::new();
            for p in &patients {
                let (sessions, refusals) = store.counts(&p.id)?;
                rows.push((p, sessions, refusals));
            }
            if *json {
                let list: Vec<_> = rows
                    .iter()
                    .map(|(p, s, r)| json!({"patient": p, "sessions": s, "refusals": r}))
                    .collect();
                println!(
                    "{}",
                    serde_json::to_string_pretty(&json!({"patients": list}))?
                );
            } else if rows.is_empty() {
                println!("no patients in {}", store.location());
            } else {
                println!(
                    "{:<24} {:>8} {:>8} {:>9} {:>9}",
                    "patient", "height", "mass", "sessions", "refusals"
                );
                for (p, s, r) in rows {
                    println!(
                        "{:<24} {:>6.2} m {:>5.1} kg {s:>9} {r:>9}",
                        format!("{:?}", p.id),
                        p.height_m,
                        p.body_mass_kg
                    );
                }
            }
        }
        PatientsCommand::Show { id, json, db } => {
            let mut store = db.open_existing()?;
            let (record, patient) = store.build_patient(id)?;
            let (sessions, refusals) = store.counts(id)?;
            if *json {
                let out = json!({
                    "patient": record,
                    "leg": patient,
                    "sessions": sessions,
                    "refusals": refusals,
                });
                println!("{}", serde_json::to_string_pretty(&out)?);
            } else {
                println!("patient {:?} (added {})", record.id, record.created);
                println!(
                    "  {:.2} m, {:.1} kg, BMI {:.1}; thigh {:.3} m{}, shank {:.3} m{}",
                    record.height_m,
                    record.body_mass_kg,
                    patient.bmi,
                    patient.thigh.length,
                    if record.measured_thigh_m.is_some() {
                        " (measured)"
                    } else {
                        ""
                    },
                    patient.shank.length,
                    if record.measured_leg_m.is_some() {
                        " (leg measured)"
                    } else {
                        ""
                    },
                );
                println!("  {sessions} sessions, {refusals} refused set-ups");
            }
        }
    }
    Ok(())
}

pub fn history(a: &HistoryArgs) -> Result<(), CliError> {
    let mut store = a.db.open_existing()?;
    let history = store.history(&a.patient)?;
    if let Some(path) = &a.html {
        let samples = match history.sessions.last() {
            Some(s) => store.samples(s.id)?,
            None => Vec::new(),
        };
        std::fs::write(path, html::progress_page(&history, &samples)).map_err(|source| {
            CliError::Write {
                path: path.clone(),
                source,
            }
        })?;
        if !a.json {
            println!("progress page written to {}", path.display());
        }
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&history)?);
        return Ok(());
    }
    if a.html.is_some() {
        return Ok(());
    }
    println!(
        "patient {:?}: {} sessions",
        history.patient,
        history.sessions.len()
    );
    let range = |r: [Option<f64>; 2]| match r {
        [Some(lo), Some(hi)] => format!("{lo:.1}–{hi:.1}°"),
        _ => "–".into(),
    };
    for s in &history.sessions {
        println!(
            "  #{} {} {} {} at {:.0}°/min, {}+{} reps: hip {} knee {}, peak heel force {}",
            s.id,
            s.started,
            s.routine,
            s.status,
            s.speed_deg_per_min.unwrap_or(f64::NAN),
            s.warm_up_cycles.unwrap_or(0),
            s.repetitions.unwrap_or(0),
            range(s.rom_reached.hip_deg),
            range(s.rom_reached.knee_deg),
            s.peak_foot_force_n
                .map_or_else(|| "–".into(), |f| format!("{f:.0} N")),
        );
        if let Some(c) = &s.cause {
            println!("      cause: {c}");
        }
        for e in s.protective_stops() {
            println!("      stop at {:.3} s: {}", e.t, e.cause);
        }
    }
    for r in &history.refusals {
        println!("  refused {} {}: {}", r.at, r.routine, r.reason);
    }
    Ok(())
}
