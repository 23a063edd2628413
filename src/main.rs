//! `swarm`: the command line of mrv-swarm. `main` parses, dispatches one function per mode
//! (`cmd/`) and maps errors to exit codes: 2 for bad input, 1 for failures, 130 if interrupted.

use std::process::ExitCode;

use clap::Parser;
use mrv_swarm::{cli, cmd, errors, logging};

fn main() -> ExitCode {
    logging::init();
    let cli = cli::Cli::parse();
    match cmd::dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("swarm: {e:#}");
            ExitCode::from(errors::exit_code(&e))
        }
    }
}
