//! `knee-rehab`: simulate therapy sessions on the five-bar knee device, evaluate the generated
//! model at a state, set a patient up, and benchmark the generated code. Without a command it
//! runs a demonstration session for the default patient and writes it to `./out`.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Args::parse();
    match cli::run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("knee-rehab: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
