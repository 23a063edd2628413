//! `swarm`: the command line of mrv-swarm. `main` parses, dispatches one function per mode
//! (`cmd/`) and maps errors to exit codes: 2 for bad input, 1 for failures, 130 if interrupted.

use std::process::ExitCode;

use base::signals;
use clap::Parser;
use mrv_swarm::{cli, cmd, errors};
use runtime::logging;

fn main() -> ExitCode {
    // First, so that a signal at any moment of any mode is seen and answered with 130.
    signals::install();
    logging::init();
    let cli = cli::Cli::parse();
    match cmd::dispatch(cli) {
        // A mode that finished its work before it looked at the flag still reports the signal.
        Ok(code) if signals::stopping() && code == ExitCode::SUCCESS => {
            eprintln!("swarm: interrupted; the work had finished, everything is written");
            errors::Exit::Interrupted.into()
        }
        Ok(code) => code,
        Err(e) => {
            // What a refusal quotes (a flag, a file's text, a program's words) never hands raw
            // escape codes to the terminal.
            let said = format!("{e:#}");
            let lines: Vec<_> = said.lines().map(runtime::launcher::printable).collect();
            eprintln!("swarm: {}", lines.join("\n"));
            errors::exit_code(&e).into()
        }
    }
}
