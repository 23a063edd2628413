//! `swarm`: the command line of mrv-swarm. `main` parses, dispatches one function per mode
//! (`cmd/`) and maps errors to exit codes: 2 for bad input, 1 for failures, 130 if interrupted.

use std::process::ExitCode;

use clap::Parser;
use mrv_swarm::{cli, cmd, errors};

fn main() -> ExitCode {
    // iceoryx2 logs to the console on its own; keep it to errors unless IOX2_LOG_LEVEL says more.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
            "warn,zenoh=error,zenoh_transport=error,zenoh_link_tcp=error,zenoh_link_tls=error".into()
        }))
        .with_writer(std::io::stderr)
        .without_time()
        .init();
    let cli = cli::Cli::parse();
    match cmd::dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("swarm: {e:#}");
            ExitCode::from(errors::exit_code(&e))
        }
    }
}
