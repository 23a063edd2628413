//! `swarm agent --run R --id I`: one MRV's process (the same as the lean `mrv-agent` a world
//! spawns; see [`runtime::agent_process`]).

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::AgentArgs;
use runtime::agent_process::{AgentOptions, run as run_agent};

pub fn run(args: &AgentArgs) -> Result<ExitCode> {
    run_agent(&AgentOptions { run: args.run.clone(), id: args.id, wake: args.wake, join_timeout: args.join_timeout })
}
