//! `swarm agent --run R --id I`: one MRV's process (the same as the lean `mrv-agent` a world
//! spawns; see [`runtime::agent_process`]).

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::AgentArgs;
use crate::errors::bad_input;
use runtime::agent_process::{AGENT_FLAGS, AgentFlags, parse_flags, run as run_agent};

pub fn run(args: &AgentArgs) -> Result<ExitCode> {
    match parse_flags(args.flags.iter().cloned()).map_err(bad_input)? {
        AgentFlags::Run(opts) => run_agent(&opts),
        AgentFlags::Check(lib) => {
            println!("{}", runtime::agent_process::check_controller(&lib)?);
            Ok(ExitCode::SUCCESS)
        }
        AgentFlags::Help => {
            println!(
                "usage: swarm agent --run RUN --id ID [--wake POLICY] [--join-timeout S] [--controller LIB]\n       swarm agent --controller LIB --check\n\n{AGENT_FLAGS}"
            );
            Ok(ExitCode::SUCCESS)
        }
        AgentFlags::Version => {
            println!("swarm {}", base::build_info::build_string());
            Ok(ExitCode::SUCCESS)
        }
    }
}
