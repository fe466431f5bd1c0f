//! `knee-rehab bench`: ns per call of the generated functions and of the numeric-Lagrangian
//! baseline (the `baseline` feature, on by default), measured in the same run.

use std::time::Duration;

use clap::Args as ClapArgs;
use serde_json::{Map, Value, json};

use super::CliError;

#[derive(Debug, ClapArgs)]
pub struct BenchArgs {
    /// Print JSON: an object from function name to ns per call (`baseline/<name>` for the
    /// numeric Lagrangian).
    #[arg(long)]
    pub json: bool,
    /// Measuring time per function and implementation, ms.
    #[arg(long, default_value_t = 200)]
    pub budget_ms: u64,
}

pub fn run(a: &BenchArgs) -> Result<(), CliError> {
    let results = runtime::bench::run(Duration::from_millis(a.budget_ms.max(1)))?;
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
        println!("(built without the `baseline` feature: no numeric-Lagrangian figures)");
    }
    Ok(())
}
