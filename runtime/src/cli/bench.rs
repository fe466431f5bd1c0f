//! `knee-rehab bench`: ns per call of the generated functions and of the numeric-Lagrangian
//! baseline (the `baseline` feature, off in the production binary), measured in the same run, and
//! `controller/step`: one whole control cycle of the session `simulate` runs by default.

use std::time::Duration;

use clap::Args as ClapArgs;
use serde_json::{Map, Value, json};

use runtime::bench::StepSession;

use super::CliError;
use super::simulate::{SimulateArgs, settings, targets};

#[derive(Debug, ClapArgs)]
pub struct BenchArgs {
    /// Print JSON: an object from function name to ns per call (`baseline/<name>` for the
    /// numeric Lagrangian; `controller/step`: median ns of one control cycle of the default
    /// heel slide).
    #[arg(long)]
    pub json: bool,
    /// Measuring time per function and implementation, ms.
    #[arg(long, default_value_t = 200)]
    pub budget_ms: u64,
}

/// What `knee-rehab simulate --routine knee-flexion` runs with every other option at its default.
fn simulate_defaults() -> Result<StepSession, CliError> {
    #[derive(clap::Parser)]
    struct Simulate {
        #[command(flatten)]
        args: SimulateArgs,
    }
    let s = <Simulate as clap::Parser>::try_parse_from([
        "simulate",
        "--routine",
        "knee-flexion",
        "--out",
        ".",
    ])
    .map_err(|e| CliError::Usage(e.to_string()))?;
    Ok(StepSession {
        patient: s.args.patient.build()?,
        settings: settings(&s.args),
        targets: targets(&s.args),
    })
}

pub fn run(a: &BenchArgs) -> Result<(), CliError> {
    let budget = Duration::from_millis(a.budget_ms.max(1));
    let results = runtime::bench::run_with(budget, &simulate_defaults()?)?;
    if a.json {
        let mut out = Map::new();
        for r in &results {
            out.insert(r.name.clone(), json!(r.generated_ns));
        }
        for r in &results {
            if let Some(b) = r.baseline_ns {
                out.insert(format!("baseline/{}", r.name), json!(b));
            }
        }
        println!("{}", serde_json::to_string_pretty(&Value::Object(out))?);
        return Ok(());
    }
    println!(
        "{:<40} {:>14} {:>16} {:>10}",
        "function", "generated (ns)", "numeric (ns)", "speed-up"
    );
    for r in &results {
        let (b, s) = match (r.baseline_ns, r.speedup()) {
            (Some(b), Some(s)) => (format!("{b:.0}"), format!("{s:.0}×")),
            _ => ("—".to_string(), "—".to_string()),
        };
        println!(
            "{:<40} {:>14.1} {:>16} {:>10}",
            r.name, r.generated_ns, b, s
        );
    }
    if results.iter().all(|r| r.baseline_ns.is_none()) {
        println!(
            "(built without the `baseline` feature: no numeric-Lagrangian figures; \
             `cargo run --release --features baseline -- bench` adds them)"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The library's description of the default heel slide (what `runtime::bench::run` times)
    /// is what `simulate` runs by default.
    #[test]
    fn step_session_is_simulates_default() {
        assert_eq!(
            simulate_defaults().unwrap(),
            StepSession::default_heel_slide().unwrap()
        );
    }
}
