//! `controller/step` alone, for comparing two builds run one after the other (the rest of
//! `knee-rehab bench` takes minutes and shares nothing with it): the rounds of
//! [`runtime::bench::controller_step_rounds`] over the default heel slide for about the given
//! number of seconds (default 5), printed as `median <ns> ns  min <ns>  rounds <n>`.
//!
//! `cargo run --release -p runtime --example controller_step -- 2`

use std::time::Duration;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seconds: u64 = match std::env::args().nth(1) {
        Some(a) => a.parse()?,
        None => 5,
    };
    let session = runtime::bench::StepSession::default_heel_slide()?;
    let rounds = runtime::bench::controller_step_rounds(Duration::from_secs(seconds), &session)?;
    println!(
        "median {:.1} ns  min {:.1}  rounds {}",
        rounds[rounds.len() / 2],
        rounds[0],
        rounds.len()
    );
    Ok(())
}
