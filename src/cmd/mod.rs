//! The modes of `swarm`, one file each; `dispatch` only routes. Each mode turns its flags into
//! the library's own options and calls it.

pub mod agent;
pub mod bench;
pub mod bridge;
pub mod clean;
pub mod common;
pub mod export;
pub mod mc;
pub mod plot;
pub mod protocol;
pub mod replay;
pub mod run;
pub mod scenarios;
pub mod sim;
pub mod study;
pub mod submit;
pub mod view;

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::{Cli, Command};

pub fn dispatch(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Sim(a) => sim::run(&a),
        Command::Run(a) => run::run(&a, true),
        Command::World(a) => run::run(&a, false),
        Command::Replay(a) => replay::run(&a),
        Command::Agent(a) => agent::run(&a),
        Command::Clean(a) => clean::run(&a),
        Command::Export(a) => export::run(&a),
        Command::Plot(a) => plot::run(&a),
        Command::Mc(a) => mc::run(&a),
        Command::Bench(a) => bench::run(&a),
        Command::BenchPeer(a) => bench::peer(&a),
        Command::Bridge(a) => bridge::world_side(&a),
        Command::Agents(a) => bridge::agent_side(&a),
        Command::Study(a) => study::run(&a),
        Command::View(a) => view::run(&a),
        Command::Scenarios => scenarios::run(),
        Command::Protocol(a) => protocol::run(&a),
    }
}
