//! One MRV's process: join the world of a run, open its ports, run [`agents::process::run`]
//! until Stop. Shared by `swarm agent` and the lean `mrv-agent` executable (the one a world
//! spawns), which differ only in how they parse their flags and log.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;

use crate::agent_loop::{Exit, LoopConfig, Seat, run as run_loop};
use agents::Agent;
use ipc::{AgentPorts, Namespace, RunNames, SpecReader, TransportError, Wake};
use model::{InitialConditions, Scenario};

use crate::launcher::PARENT_ENV;
use crate::spec::{RunSpec, scenario_hash};
use base::errors::bad_input;
use base::signals;

/// What an agent process is told: the flags of `swarm agent` and `mrv-agent`.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentOptions {
    /// Run id of the world to join.
    pub run: String,
    /// MRV ids this process answers for: one (`--id`), or a range (`--ids A..B`,
    /// `--agents-per-process`), each with its own ports, state and step.
    pub ids: Vec<u32>,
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
  --ids A..B          the MRVs A to B, each with its own ports, state and step, in this one
                      process (what --agents-per-process starts; else $MRV_IDS)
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
    let (mut run, mut id, mut ids) = (None, None, None);
    let mut opts =
        AgentOptions { run: String::new(), ids: Vec::new(), wake: Wake::Auto, join_timeout: 30.0, controller: None };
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
            "--ids" => {
                let v = value()?;
                ids = Some(parse_ids(&v).map_err(|e| format!("--ids {v}: {e}"))?);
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
    opts.run = run.ok_or_else(|| "--run: required (the run id of the world to join; or MRV_RUN)".to_string())?;
    if id.is_some() && ids.is_some() {
        return Err("--id and --ids: give one of them".into());
    }
    let ids = match (id, ids) {
        (Some(id), _) => vec![id],
        (None, Some(ids)) => ids,
        (None, None) => match (env(crate::launcher::IDS_ENV), env(crate::launcher::ID_ENV)) {
            (Some(v), _) => parse_ids(&v).map_err(|e| format!("MRV_IDS={v}: {e}"))?,
            (None, Some(v)) => {
                vec![v.parse::<u32>().map_err(|_| format!("MRV_ID={v}: expected an MRV id (an integer ≥ 0)"))?]
            }
            (None, None) => return Err("--id: required (this agent's MRV id; or MRV_ID)".to_string()),
        },
    };
    opts.ids = ids;
    Ok(AgentFlags::Run(opts))
}

/// `A..B` (or one id) as the ids `A..=B`.
fn parse_ids(v: &str) -> Result<Vec<u32>, String> {
    let id = |x: &str| x.trim().parse::<u32>().map_err(|_| "expected A..B or an MRV id (integers ≥ 0)".to_string());
    let (a, b) = match v.split_once("..") {
        Some((a, b)) => (id(a)?, id(b)?),
        None => (id(v)?, id(v)?),
    };
    if b < a {
        return Err("the range is empty".into());
    }
    Ok((a..=b).collect())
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
fn signalled(who: &str) -> ExitCode {
    let sig = signals::received();
    tracing::info!("{who}: terminated by {}", sig.map_or("a signal", |s| s.as_str()));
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
    let who = who(&args.ids);
    let timeout = model::text::duration_s(args.join_timeout);
    // A world killed while it was still starting must not leave its agents waiting out the
    // join timeout: SIGTERM (from PR_SET_PDEATHSIG) or a changed parent ends the wait.
    let parent = std::env::var(PARENT_ENV).ok().and_then(|v| v.parse::<i32>().ok());
    let orphaned = || parent.is_some_and(|p| nix::unistd::getppid().as_raw() != p);
    let give_up = || stop.load(std::sync::atomic::Ordering::Relaxed) || orphaned();
    let mut joined = Vec::with_capacity(args.ids.len());
    for &id in &args.ids {
        let r = SpecReader::open_unless(&ns, &ipc::agent_node(id), timeout, &give_up)
            .and_then(|r| r.read_unless(&ns, timeout, &give_up).map(|b| (r, b)));
        match r {
            Ok(v) => joined.push(v),
            Err(e) => {
                // Looking for a world created a node (and its files) in this namespace: if nobody
                // else is there, leave nothing behind.
                drop(joined);
                if ns.node_counts().0 == 0 {
                    ns.remove_files();
                }
                if matches!(e, TransportError::GaveUp { .. }) {
                    if orphaned() {
                        tracing::info!("{who}: the world of run `{}` is gone; exiting", args.run);
                        return Ok(ipc::Exit::WORLD_GONE.into());
                    }
                    return Ok(signalled(&who));
                }
                return Err(bad_input(format!("{who}: {e}")));
            }
        }
    }
    let mut run = read_spec(args, &joined[0].1)?;
    let mut ports = Vec::with_capacity(args.ids.len());
    for (&id, (reader, _)) in args.ids.iter().zip(joined) {
        let mut p = match AgentPorts::open(&ns, reader, id) {
            Ok(p) => p,
            Err(e @ TransportError::AgentTaken { .. }) => {
                if let Ok(node) = ns.node(&ipc::ports::refused_node(id)) {
                    AgentPorts::notify_refused(&ns, &node);
                }
                return Err(bad_input(e.to_string()));
            }
            Err(e) => return Err(e.into()),
        };
        if run.scenario.messages_on() {
            p.open_inbox(&ns)?;
        }
        ports.push(p);
    }
    let wake = wake_of(args, run.spec.wake)?;
    let barrier = match wake {
        Wake::Barrier(_) => Some(ipc::TickBarrier::open(&ns)?.for_ids(&args.ids)),
        _ => None,
    };
    let world_is_parent = parent.is_some_and(|p| p as u32 == run.spec.world_pid);
    loop {
        let cfg = LoopConfig {
            run_token: run.spec.run_token,
            protocol: run.spec.protocol,
            scenario_hash: scenario_hash(&run.spec.scenario_toml),
            world_pid: run.spec.world_pid,
            world_is_parent,
            wake,
            liveness_every: Duration::from_millis(100),
        };
        let (exit, held) = match &library {
            None => {
                let mut seats: Vec<Seat<'_, Agent>> = ports
                    .iter()
                    .zip(&run.starts)
                    .map(|(p, start)| Seat { ports: p, agent: Agent::new(&run.scenario, p.id, start) })
                    .collect();
                (run_loop(&mut seats, &cfg, barrier.as_ref(), stop)?.0, None)
            }
            Some(lib) => {
                let json =
                    serde_json::to_value(&run.scenario).map_err(|e| anyhow::anyhow!("the scenario as JSON: {e}"))?;
                let mut seats = Vec::with_capacity(ports.len());
                for (p, start) in ports.iter().zip(&run.starts) {
                    let input = native::SpecInput::of_mrv(&args.run, &run.scenario, &json, p.id, start, run.mrvs);
                    let agent = native::NativeAgent::new(lib.clone(), &input).map_err(|e| bad_input(e.to_string()))?;
                    seats.push(Seat { ports: p, agent });
                }
                let exit = run_loop(&mut seats, &cfg, barrier.as_ref(), stop)?.0;
                let held: Vec<String> = seats.iter().filter_map(|s| s.agent.summary()).collect();
                (exit, (!held.is_empty()).then(|| held.join("; ")))
            }
        };
        match (exit, held) {
            // The world is done with this run and another follows: build anew for it.
            (Exit::Next, _) => match next_run(args, &ports, &run, timeout, &give_up)? {
                Some(next) => run = next,
                None if orphaned() => return Ok(ipc::Exit::WORLD_GONE.into()),
                None => return Ok(signalled(&who)),
            },
            // As the Python kit: a run whose steps failed on some ticks ends with 4.
            (Exit::Stopped, Some(line)) => {
                eprintln!("mrv-agent: {line} (exit {})", ipc::Exit::StepErrors as u8);
                return Ok(ipc::Exit::StepErrors.into());
            }
            (Exit::Stopped, None) => return Ok(ExitCode::SUCCESS),
            (Exit::WorldGone, _) => {
                tracing::info!("{who}: the world of run `{}` (pid {}) is gone; exiting", args.run, run.spec.world_pid);
                return Ok(ipc::Exit::WORLD_GONE.into());
            }
            (Exit::Signalled, _) => return Ok(signalled(&who)),
        }
    }
}

/// `agent 3`, or `agents 0..19` for a process that hosts several.
fn who(ids: &[u32]) -> String {
    match ids {
        [one] => format!("agent {one}"),
        [first, .., last] => format!("agents {first}..{last}"),
        [] => "agent".into(),
    }
}

/// After [`Kind::Next`](ipc::Kind::Next): the next run's spec, read from the spec service
/// this process joined with (the world publishes it before it sends Next), checked as the first
/// was. `None` when the wait was given up (a signal, the world gone).
fn next_run(
    args: &AgentOptions,
    ports: &[AgentPorts],
    now: &Joined,
    timeout: Duration,
    give_up: &dyn Fn() -> bool,
) -> Result<Option<Joined>> {
    let started = std::time::Instant::now();
    let mut pause = Duration::from_millis(1);
    loop {
        let mut newest = None;
        for p in ports {
            if let Some(b) = p.next_spec()? {
                newest = Some(b);
            }
        }
        if let Some(bytes) = newest {
            let next = read_spec(args, &bytes)?;
            if next.spec.run_token != now.spec.run_token {
                return Ok(Some(next));
            }
        }
        if give_up() {
            return Ok(None);
        }
        if started.elapsed() > timeout {
            return Err(bad_input(format!(
                "{}: the world of run `{}` said a next run follows but published no new spec within {:.0} s",
                who(&args.ids),
                args.run,
                timeout.as_secs_f64()
            )));
        }
        std::thread::sleep(pause);
        pause = (pause * 2).min(Duration::from_millis(20));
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

/// One run as this process reads it: the spec, its scenario, and the start of each MRV it
/// answers for.
struct Joined {
    spec: RunSpec,
    scenario: Scenario,
    starts: Vec<model::initial::MrvStart>,
    mrvs: u32,
}

/// The run's spec from its bytes, refused with the reason when this agent cannot join it:
/// another protocol, an id the run does not have, a parked MRV.
fn read_spec(args: &AgentOptions, bytes: &[u8]) -> Result<Joined> {
    let who = who(&args.ids);
    let mine = base::build_info::protocol();
    let spec = RunSpec::decode(bytes).map_err(|e| {
        bad_input(format!(
            "{who}: cannot read the spec of run `{}` ({e}): the world speaks another protocol (this agent speaks protocol {})",
            args.run,
            mine
        ))
    })?;
    if spec.protocol != mine {
        return Err(bad_input(format!(
            "{who}: the world of run `{}` speaks protocol {}, this agent speaks protocol {mine}; refusing to join",
            args.run, spec.protocol
        )));
    }
    let scenario: Scenario = spec.scenario().map_err(|e| bad_input(format!("{who}: {e}")))?;
    let ic = InitialConditions::generate(&scenario);
    let mut starts = Vec::with_capacity(args.ids.len());
    for &id in &args.ids {
        let Some(start) = ic.mrvs.get(id as usize).cloned() else {
            return Err(bad_input(format!("--id {id}: run `{}` has MRVs 0..{}", args.run, ic.mrvs.len() - 1)));
        };
        if start.parked {
            return Err(bad_input(format!("--id {id}: MRV {id} of run `{}` is parked and runs no agent", args.run)));
        }
        starts.push(start);
    }
    Ok(Joined { spec, scenario, starts, mrvs: ic.mrvs.len() as u32 })
}

/// The wake-up policy this agent follows: `--wake auto` (the default) follows the world's for
/// the run; the barrier is the world's to choose (it wakes nobody else), so it overrides the
/// agent's own.
fn wake_of(args: &AgentOptions, world: Wake) -> Result<Wake> {
    let id = who(&args.ids);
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
        tracing::warn!("{id}: --wake {}: the world of run `{}` runs `barrier`; following it", args.wake, args.run);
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
        let want =
            AgentOptions { run: "r".into(), ids: vec![3], wake: Wake::Block, join_timeout: 2.5, controller: None };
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
