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
#[derive(Debug, Clone, PartialEq)]
pub struct AgentOptions {
    /// Run id of the world to join.
    pub run: String,
    /// MRV id of this agent.
    pub id: u32,
    /// How to wait for the next sample (`auto`: the world's choice).
    pub wake: Wake,
    /// Seconds to wait for the world's spec.
    pub join_timeout: f64,
    /// `--controller LIB.so`: a controller library's C ABI instead of the built-in agent.
    pub controller: Option<std::path::PathBuf>,
}

/// The agent's flags, as `mrv-agent --help` and `swarm agent --help` print them under their
/// usage lines.
pub const AGENT_FLAGS: &str = "  --run RUN           run id of the world to join (required; else $MRV_RUN)
  --id ID             MRV id of this agent (required; else $MRV_ID)
  --wake POLICY       how the agent waits for its next sample: auto (the world's choice for
                      the run), block, spin, hybrid:US, yield:US; a world's barrier is always
                      followed [default: auto]
  --join-timeout S    give up if the world has not published its scenario after S seconds
                      [default: 30]
  --controller LIB    run the controller of the shared library LIB (its C ABI:
                      ipc/include/mrv_controller.h) instead of the built-in agent
  --check             with --controller: load LIB, check its ABI and exit (0: it loads)";

/// What the agent's command line asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum AgentFlags {
    Run(AgentOptions),
    /// `--controller LIB --check`: load the library, check it, exit.
    Check(std::path::PathBuf),
    Version,
    Help,
}

/// The one parser of the agent's flags (`mrv-agent` and `swarm agent`); the error names the
/// flag and what was expected.
pub fn parse_flags(mut args: impl Iterator<Item = String>) -> Result<AgentFlags, String> {
    let (mut run, mut id) = (None, None);
    let mut opts = AgentOptions { run: String::new(), id: 0, wake: Wake::Auto, join_timeout: 30.0, controller: None };
    let mut check = false;
    while let Some(flag) = args.next() {
        let (name, inline) = match flag.split_once('=') {
            Some((n, v)) if n.starts_with("--") => (n.to_string(), Some(v.to_string())),
            _ => (flag.clone(), None),
        };
        let usage = "run with --help for the flags";
        let mut value =
            || inline.clone().or_else(|| args.next()).ok_or_else(|| format!("{name}: expected a value ({usage})"));
        match name.as_str() {
            "--run" => run = Some(value()?),
            "--id" => {
                let v = value()?;
                id = Some(v.parse::<u32>().map_err(|_| format!("--id {v}: expected an MRV id (an integer ≥ 0)"))?);
            }
            "--wake" => {
                let v = value()?;
                opts.wake = v.parse().map_err(|e| format!("--wake {v}: {e}"))?;
            }
            "--join-timeout" => {
                let v = value()?;
                opts.join_timeout = v
                    .parse::<f64>()
                    .ok()
                    .filter(|s| s.is_finite() && *s >= 0.0)
                    .ok_or_else(|| format!("--join-timeout {v}: expected seconds ≥ 0"))?;
            }
            "--controller" => {
                let v = value()?;
                if v.is_empty() {
                    return Err("--controller: expected the path of a controller library (LIB.so)".into());
                }
                opts.controller = Some(v.into());
            }
            "--check" => check = true,
            "--version" | "-V" => return Ok(AgentFlags::Version),
            "--help" | "-h" => return Ok(AgentFlags::Help),
            other => return Err(format!("unexpected argument `{other}` ({usage})")),
        }
    }
    if check {
        return opts.controller.map(AgentFlags::Check).ok_or_else(|| "--check: only with --controller LIB".to_string());
    }
    // A program of `--agent-command` (`mrv-agent --controller LIB`) is told its run and id
    // by the environment.
    let env = |name: &str| std::env::var(name).ok().filter(|v| !v.is_empty());
    let run = run.or_else(|| env(crate::launcher::RUN_ENV));
    let id = match id {
        Some(id) => Some(id),
        None => env(crate::launcher::ID_ENV)
            .map(|v| v.parse::<u32>().map_err(|_| format!("MRV_ID={v}: expected an MRV id (an integer ≥ 0)")))
            .transpose()?,
    };
    opts.run = run.ok_or_else(|| "--run: required (the run id of the world to join; or MRV_RUN)".to_string())?;
    opts.id = id.ok_or_else(|| "--id: required (this agent's MRV id; or MRV_ID)".to_string())?;
    Ok(AgentFlags::Run(opts))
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
    // A library that cannot run is refused before the agent joins: its error names the file.
    let library = match &args.controller {
        Some(path) => Some(std::sync::Arc::new(native::Library::load(path).map_err(|e| bad_input(e.to_string()))?)),
        None => None,
    };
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
    let (spec, scenario, start, mrv_count) = read_spec(args, &bytes)?;
    let mut ports = match AgentPorts::open(&ns, reader, id) {
        Ok(p) => p,
        Err(e @ TransportError::AgentTaken { .. }) => {
            if let Ok(node) = ns.node(&ipc::ports::refused_node(id)) {
                AgentPorts::notify_refused(&ns, &node);
            }
            return Err(bad_input(e.to_string()));
        }
        Err(e) => return Err(e.into()),
    };
    if scenario.messages_on() {
        ports.open_inbox(&ns)?;
    }
    let wake = wake_of(args, spec.wake)?;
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
    let (exit, held) = match library {
        None => {
            let mut agent = Agent::new(&scenario, id, &start);
            (run_loop(&ports, &mut agent, &cfg, barrier.as_ref(), stop)?.0, None)
        }
        Some(lib) => {
            let json = serde_json::to_value(&scenario).map_err(|e| anyhow::anyhow!("the scenario as JSON: {e}"))?;
            let input = native::SpecInput::of_mrv(&args.run, &scenario, &json, id, &start, mrv_count);
            let mut agent = native::NativeAgent::new(lib, &input).map_err(|e| bad_input(e.to_string()))?;
            let exit = run_loop(&ports, &mut agent, &cfg, barrier.as_ref(), stop)?.0;
            (exit, agent.summary())
        }
    };
    match (exit, held) {
        // As the Python kit: a run whose steps failed on some ticks ends with 4.
        (Exit::Stopped, Some(line)) => {
            eprintln!("mrv-agent: {line} (exit {})", ipc::Exit::StepErrors as u8);
            Ok(ipc::Exit::StepErrors.into())
        }
        (Exit::Stopped, None) => Ok(ExitCode::SUCCESS),
        (Exit::WorldGone, _) => {
            tracing::info!("agent {id}: the world of run `{}` (pid {}) is gone; exiting", args.run, spec.world_pid);
            Ok(ipc::Exit::WORLD_GONE.into())
        }
        (Exit::Signalled, _) => Ok(signalled(id)),
    }
}

/// `--controller LIB --check`: loads the library and checks its ABI (nothing of it runs but
/// its initialisers); the line says what was found.
pub fn check_controller(path: &std::path::Path) -> Result<String> {
    let lib = native::Library::load(path).map_err(|e| bad_input(e.to_string()))?;
    Ok(format!(
        "{}: a controller library (ABI {}, protocol {})",
        lib.path().display(),
        ipc::controller::CONTROLLER_ABI_VERSION,
        ipc::PROTOCOL_VERSION
    ))
}

/// The run's spec from its bytes, refused with the reason when this agent cannot join it:
/// another protocol, an id the run does not have, a parked MRV.
fn read_spec(args: &AgentOptions, bytes: &[u8]) -> Result<(RunSpec, Scenario, model::initial::MrvStart, u32)> {
    let id = args.id;
    let mine = crate::build_info::protocol();
    let spec = RunSpec::decode(bytes).map_err(|e| {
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
    let Some(start) = ic.mrvs.get(id as usize).cloned() else {
        return Err(bad_input(format!("--id {id}: run `{}` has MRVs 0..{}", args.run, ic.mrvs.len() - 1)));
    };
    if start.parked {
        return Err(bad_input(format!("--id {id}: MRV {id} of run `{}` is parked and runs no agent", args.run)));
    }
    Ok((spec, scenario, start, ic.mrvs.len() as u32))
}

/// The wake-up policy this agent follows: `--wake auto` (the default) follows the world's for
/// the run; the barrier is the world's to choose (it wakes nobody else), so it overrides the
/// agent's own.
fn wake_of(args: &AgentOptions, world: Wake) -> Result<Wake> {
    let id = args.id;
    let wake = match (args.wake, world) {
        (_, Wake::Barrier(_)) | (Wake::Auto, _) => world,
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
    Ok(wake)
}

#[cfg(test)]
mod flag_tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<AgentFlags, String> {
        parse_flags(args.iter().map(|a| a.to_string()))
    }

    #[test]
    fn flags_parse_in_both_spellings_and_name_what_is_wrong() {
        let want = AgentOptions { run: "r".into(), id: 3, wake: Wake::Block, join_timeout: 2.5, controller: None };
        assert_eq!(
            parse(&["--run", "r", "--id", "3", "--wake", "block", "--join-timeout", "2.5"]),
            Ok(AgentFlags::Run(want.clone()))
        );
        assert_eq!(parse(&["--run=r", "--id=3", "--wake=block", "--join-timeout=2.5"]), Ok(AgentFlags::Run(want)));
        assert_eq!(parse(&["--help"]), Ok(AgentFlags::Help));
        assert_eq!(parse(&["--controller", "lib.so", "--check"]), Ok(AgentFlags::Check("lib.so".into())));
        let with = parse(&["--run=r", "--id=3", "--controller=lib.so"]);
        assert!(
            matches!(with, Ok(AgentFlags::Run(o)) if o.controller.as_deref() == Some(std::path::Path::new("lib.so")))
        );
        assert_eq!(parse(&["-V"]), Ok(AgentFlags::Version));
        for (args, needle) in [
            (&[][..], "--run: required"),
            (&["--run", "x"][..], "--id: required"),
            (&["--run", "x", "--id", "-1"][..], "--id -1: expected an MRV id"),
            (&["--run", "x", "--id", "1", "--join-timeout", "inf"][..], "--join-timeout inf: expected seconds"),
            (&["--run"][..], "--run: expected a value"),
            (&["--run", "x", "--id", "1", "--x"][..], "unexpected argument `--x`"),
            (&["--run", "x", "--id", "1", "--controller", ""][..], "--controller: expected the path"),
            (&["--check"][..], "--check: only with --controller LIB"),
        ] {
            let e = parse(args).expect_err(needle);
            assert!(e.contains(needle), "{args:?}: {e}");
        }
    }
}
