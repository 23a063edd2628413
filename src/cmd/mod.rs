//! One function per mode.

pub mod agent;
pub mod clean;
pub mod common;
pub mod mc;
pub mod plot;
pub mod run;
pub mod sim;

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::{Cli, Command};

pub fn dispatch(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Sim(a) => sim::run(&a),
        Command::Run(a) => run::run(&a, true),
        Command::World(a) => run::run(&a, false),
        Command::Agent(a) => agent::run(&a),
        Command::Clean(a) => clean::run(&a),
        Command::Plot(a) => plot::run(&a),
        Command::Mc(a) => mc::run(&a),
        Command::View(a) => {
            let path = crate::view::write_view(&a.dir)?;
            println!("{}", path.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Scenarios => {
            for (name, text) in crate::scenario_source::BUILTIN {
                let s: model::Scenario = toml::from_str(text)?;
                println!("{name:14} {}", s.description);
            }
            Ok(ExitCode::SUCCESS)
        }
        other => Err(crate::errors::bad_input(format!("`{other:?}` is not available in this build yet"))),
    }
}
