//! One MRV's process: join the world of a run, open its ports, run [`agents::process::run`]
//! until Stop. Shared by `swarm agent` and the lean `mrv-agent` executable (the one a world
//! spawns), which differ only in how they parse their flags and log.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;

use crate::agent_loop::{Exit, LoopConfig, run as run_loop};
use agents::Agent;
use ipc::{AgentPorts, Namespace, RunNames, SpecReader, TransportError, Wake};
use model::{InitialConditions, Scenario};

use crate::errors::bad_input;
use crate::launcher::PARENT_ENV;
use crate::signals;
use crate::spec::{RunSpec, scenario_hash};

/// What an agent process is told: the flags of `swarm agent` and `mrv-agent`.
#[derive(Debug, Clone)]
pub struct AgentOptions {
    /// Run id of the world to join.
    pub run: String,
    /// MRV id of this agent.
    pub id: u32,
    /// How to wait for the next sample (`auto`: the world's choice).
    pub wake: Wake,
    /// Seconds to wait for the world's spec.
    pub join_timeout: f64,
}

/// A spawned agent dies with its world: `PR_SET_PDEATHSIG` is set here rather than between
/// fork and exec, so that the launcher can use `posix_spawn` (a fork of a world that maps
/// thousands of shared-memory segments costs tens of milliseconds per agent); a program of the
/// user's gets it from `mrv-agent exec` (`src/bin/mrv-agent.rs`).
fn die_with_parent() -> Result<()> {
    let Some(parent) = std::env::var(PARENT_ENV).ok().and_then(|v| v.parse::<i32>().ok()) else { return Ok(()) };
    let _ = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM);
    if nix::unistd::getppid().as_raw() != parent {
        // The world died before the line above could take effect.
        return Err(anyhow::anyhow!("the world (pid {parent}) that started this agent is gone"));
    }
    Ok(())
}

/// Ctrl-C (SIGINT) is 130, as in every mode; SIGTERM, how a world or a supervisor ends its
/// agents, keeps the agent's documented 143.
fn signalled(id: u32) -> ExitCode {
    let sig = signals::received();
    tracing::info!("agent {id}: terminated by {}", sig.map_or("a signal", |s| s.as_str()));
    if sig == Some(nix::sys::signal::Signal::SIGINT) { ipc::Exit::Interrupted } else { ipc::Exit::Terminated }.into()
}

pub fn run(args: &AgentOptions) -> Result<ExitCode> {
    let stop = signals::install();
    die_with_parent()?;
    let names = RunNames::new(&args.run).map_err(|e| bad_input(format!("--run: {e}")))?;
    let ns = Namespace::new(names)?;
    let id = args.id;
    let timeout = Duration::from_secs_f64(args.join_timeout.max(0.0));
    // A world killed while it was still starting must not leave its agents waiting out the
    // join timeout: SIGTERM (from PR_SET_PDEATHSIG) or a changed parent ends the wait.
    let parent = std::env::var(PARENT_ENV).ok().and_then(|v| v.parse::<i32>().ok());
    let orphaned = || parent.is_some_and(|p| nix::unistd::getppid().as_raw() != p);
    let give_up = || stop.load(std::sync::atomic::Ordering::Relaxed) || orphaned();
    let joined = SpecReader::open_unless(&ns, &ipc::agent_node(id), timeout, &give_up)
        .and_then(|r| r.read_unless(&ns, timeout, &give_up).map(|b| (r, b)));
    let (reader, bytes) = match joined {
        Ok(v) => v,
        Err(e) => {
            // Looking for a world created a node (and its files) in this namespace: if nobody
            // else is there, leave nothing behind.
            if ns.node_counts().0 == 0 {
                ns.remove_files();
            }
            if matches!(e, TransportError::GaveUp { .. }) {
                if orphaned() {
                    tracing::info!("agent {id}: the world of run `{}` is gone; exiting", args.run);
                    return Ok(ipc::Exit::WORLD_GONE.into());
                }
                return Ok(signalled(id));
            }
            return Err(bad_input(format!("agent {id}: {e}")));
        }
    };
    let mine = crate::build_info::protocol();
    let spec = RunSpec::decode(&bytes).map_err(|e| {
        bad_input(format!(
            "agent {id}: cannot read the spec of run `{}` ({e}): the world speaks another protocol (this agent speaks protocol {})",
            args.run,
            mine
        ))
    })?;
    if spec.protocol != mine {
        return Err(bad_input(format!(
            "agent {id}: the world of run `{}` speaks protocol {}, this agent speaks protocol {mine}; refusing to join",
            args.run, spec.protocol
        )));
    }
    let scenario: Scenario = spec.scenario().map_err(|e| bad_input(format!("agent {id}: {e}")))?;
    let ic = InitialConditions::generate(&scenario);
    let Some(start) = ic.mrvs.get(id as usize) else {
        return Err(bad_input(format!("--id {id}: run `{}` has MRVs 0..{}", args.run, ic.mrvs.len() - 1)));
    };
    if start.parked {
        return Err(bad_input(format!("--id {id}: MRV {id} of run `{}` is parked and runs no agent", args.run)));
    }
    let ports = match AgentPorts::open(&ns, reader, id) {
        Ok(p) => p,
        Err(e @ TransportError::AgentTaken { .. }) => {
            if let Ok(node) = ns.node(&ipc::ports::refused_node(id)) {
                AgentPorts::notify_refused(&ns, &node);
            }
            return Err(bad_input(e.to_string()));
        }
        Err(e) => return Err(e.into()),
    };
    let mut agent = Agent::new(&scenario, id, start);
    // `--wake auto` (the default) follows the policy the world resolved for the whole run; the
    // barrier is the world's to choose (it wakes nobody else), so it overrides the agent's own.
    let wake = match (args.wake, spec.wake) {
        (_, Wake::Barrier(_)) | (Wake::Auto, _) => spec.wake,
        (Wake::Barrier(_), w) => {
            return Err(bad_input(format!(
                "--wake barrier: the world of run `{}` runs `{w}`; only the world chooses the barrier (swarm world --wake barrier)",
                args.run
            )));
        }
        (own, _) => own,
    };
    if args.wake != Wake::Auto && args.wake != wake {
        tracing::warn!(
            "agent {id}: --wake {}: the world of run `{}` runs `barrier`; following it",
            args.wake,
            args.run
        );
    }
    let barrier = match wake {
        Wake::Barrier(_) => Some(ipc::TickBarrier::open(&ns)?),
        _ => None,
    };
    let cfg = LoopConfig {
        run_token: spec.run_token,
        protocol: spec.protocol,
        scenario_hash: scenario_hash(&spec.scenario_toml),
        world_pid: spec.world_pid,
        world_is_parent: std::env::var(PARENT_ENV).ok().and_then(|v| v.parse::<u32>().ok()) == Some(spec.world_pid),
        wake,
        liveness_every: Duration::from_millis(100),
    };
    let (exit, _stats) = run_loop(&ports, &mut agent, &cfg, barrier.as_ref(), stop)?;
    match exit {
        Exit::Stopped => Ok(ExitCode::SUCCESS),
        Exit::WorldGone => {
            tracing::info!("agent {id}: the world of run `{}` (pid {}) is gone; exiting", args.run, spec.world_pid);
            Ok(ipc::Exit::WORLD_GONE.into())
        }
        Exit::Signalled => Ok(signalled(id)),
    }
}
