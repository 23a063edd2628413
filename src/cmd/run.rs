//! `swarm run` (world + launcher) and `swarm world` (world only, agents by hand).

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Result;

use model::InitialConditions;
use world::faults::{FaultSpec, parse_freeze, parse_kill, resolve};

use super::common::run_all;
use crate::cli::RunArgs;
use crate::errors::bad_input;
use base::signals;
use live::FoxgloveRequest;
use runner::world_process::{BridgeSpec, WorldOptions, run_world};
use runtime::launcher::AgentCommand;

/// The exit status of a run that `--strict` (or `faults.strict`) failed: its folder is whole.
pub const STRICT_EXIT: crate::errors::Exit = crate::errors::Exit::AgentFailed;

/// Parses `A..B` (inclusive) into ids.
pub fn id_range(flag: &str, s: &str) -> Result<Vec<u32>> {
    let (a, b) = s.split_once("..").ok_or_else(|| bad_input(format!("{flag} {s}: expected A..B")))?;
    let (a, b): (u32, u32) = (
        a.trim().parse().map_err(|_| bad_input(format!("{flag} {s}: `{a}` is not an id")))?,
        b.trim().trim_start_matches('=').parse().map_err(|_| bad_input(format!("{flag} {s}: `{b}` is not an id")))?,
    );
    if b < a {
        return Err(bad_input(format!("{flag} {s}: the range is empty")));
    }
    Ok((a..=b).collect())
}

/// One `--remote-agents` range and the `--listen` endpoint paired with it, if any.
struct RemoteSet {
    ids: Vec<u32>,
    listen: Option<String>,
}

/// Pairs the `--remote-agents` ranges with the `--listen` endpoints, in the order given: none
/// (every range started by hand here) or one each (one bridge per agents host).
fn remote_sets(args: &RunArgs) -> Result<Vec<RemoteSet>> {
    let (ranges, listens) = (&args.remote_agents, &args.listen);
    if !listens.is_empty() && ranges.is_empty() {
        return Err(bad_input("--listen: only with --remote-agents A..B (the agents the bridge carries)"));
    }
    if !listens.is_empty() && listens.len() != ranges.len() {
        return Err(bad_input(format!(
            "--listen: {} endpoints for {} --remote-agents ranges; give one --listen per range (the k-th serves the k-th), or none",
            listens.len(),
            ranges.len()
        )));
    }
    let mut sets: Vec<RemoteSet> = Vec::new();
    for (k, r) in ranges.iter().enumerate() {
        let ids = id_range("--remote-agents", r)?;
        if let Some(other) = sets.iter().position(|s| s.ids.iter().any(|id| ids.contains(id))) {
            return Err(bad_input(format!(
                "--remote-agents {r}: overlaps --remote-agents {} (each agent is on one host)",
                ranges[other]
            )));
        }
        if let Some(l) = listens.get(k)
            && let Some(j) = listens[..k].iter().position(|o| o == l)
        {
            return Err(bad_input(format!(
                "--listen {l}: given for --remote-agents {} and {r}; each agents host needs its own endpoint",
                ranges[j]
            )));
        }
        sets.push(RemoteSet { ids, listen: listens.get(k).cloned() });
    }
    Ok(sets)
}

/// The `--ros2-control` ids: each range once, none in `--remote-agents`, and `--ros2` given.
fn ros2_control_ids(args: &RunArgs, remote: &[u32]) -> Result<Vec<u32>> {
    let mut ids: Vec<u32> = Vec::new();
    for r in &args.ros2_control {
        let these = id_range("--ros2-control", r)?;
        if let Some(id) = these.iter().find(|id| ids.contains(id)) {
            return Err(bad_input(format!("--ros2-control {r}: MRV {id} is named twice")));
        }
        if let Some(id) = these.iter().find(|id| remote.contains(id)) {
            return Err(bad_input(format!(
                "--ros2-control {r}: MRV {id} is in --remote-agents too (each MRV has one controller)"
            )));
        }
        ids.extend(these);
    }
    if !ids.is_empty() && args.output.ros2.is_none() {
        return Err(bad_input("--ros2-control: needs --ros2[=ENDPOINT] (the ROS 2 link its controller talks through)"));
    }
    Ok(ids)
}

fn fault_specs(args: &RunArgs) -> Result<Vec<(String, FaultSpec)>> {
    let mut specs = Vec::new();
    for k in &args.kill {
        specs.push(("--kill".to_string(), parse_kill("--kill", k)?));
    }
    for f in &args.freeze {
        let spec = parse_freeze("--freeze", f)?;
        if !matches!(spec, FaultSpec::Freeze { .. }) {
            return Err(bad_input(format!("--freeze {f}: expected I@T1..T2 (use --kill I@T to end an agent)")));
        }
        specs.push(("--freeze".to_string(), spec));
    }
    for f in &args.freeze_mrv {
        specs.push(("--freeze-mrv".to_string(), parse_freeze("--freeze-mrv", f)?));
    }
    Ok(specs)
}

/// Where planned fault `f` came from (a flag, or the scenario's drawn failures), for a refusal
/// that names it.
fn fault_flag(args: &RunArgs, drawn: &world::FaultPlan, f: &world::PlannedFault) -> String {
    let flag = if drawn.faults.iter().any(|d| d.id == f.id && d.tick == f.tick) {
        "faults.crash_fraction / faults.hang_fraction (drawn from the seed)"
    } else if !args.kill.is_empty() {
        "--kill"
    } else {
        "--freeze"
    };
    flag.to_string()
}

/// The world's options from the flags, each flag checked alone (what goes with what is
/// [`WorldOptions::validate`]'s); the live sinks are started later, once nothing is refused.
fn world_options(args: &RunArgs, spawn: bool) -> Result<WorldOptions> {
    if args.deadline_ms == 0 {
        return Err(bad_input("--deadline-ms 0: expected milliseconds > 0"));
    }
    if !(args.join_timeout.is_finite() && args.join_timeout > 0.0) {
        return Err(bad_input(format!(
            "--join-timeout {}: expected seconds > 0",
            model::text::number(args.join_timeout)
        )));
    }
    let bridges = remote_sets(args)?;
    let remote: Vec<u32> = bridges.iter().flat_map(|b| b.ids.iter().copied()).collect();
    let ros2_control = ros2_control_ids(args, &remote)?;
    let bridges: Vec<BridgeSpec> =
        bridges.into_iter().filter_map(|b| b.listen.map(|listen| BridgeSpec { ids: b.ids, listen })).collect();
    #[cfg(feature = "zenoh")]
    for b in &bridges {
        remote::bridge::check_endpoint("--listen", &b.listen, true)?;
    }
    if let Some(path) = &args.zenoh_config {
        std::fs::metadata(path).map_err(|e| bad_input(format!("--zenoh-config {}: {e}", path.display())))?;
    }
    let agent_commands = args
        .agent_command
        .iter()
        .map(|v| {
            let c = AgentCommand::parse(v).and_then(|c| c.check_program().map(|()| c));
            c.map_err(|e| bad_input(format!("--agent-command {v}: {e}")))
        })
        .collect::<Result<Vec<_>>>()?;
    let controllers = args
        .controller
        .iter()
        .map(|v| runtime::launcher::ControllerLib::parse(v).map_err(|e| bad_input(format!("--controller {v}: {e}"))))
        .collect::<Result<Vec<_>>>()?;
    let base_id = match &args.run {
        Some(id) => id.clone(),
        None => ipc::namespace::fresh_run_id(),
    };
    Ok(WorldOptions {
        run_id: base_id,
        deadline: Duration::from_millis(args.deadline_ms),
        realtime: args.realtime,
        wake: args.wake,
        profile: args.profile,
        join_timeout: model::text::duration_s(args.join_timeout),
        spawn,
        remote: remote.clone(),
        bridges,
        zenoh_config: args.zenoh_config.clone(),
        runs_after: 0,
        agent_commands,
        controllers,
        foxglove: Default::default(),
        ros2: Default::default(),
        ros2_control,
        agent_exe: runtime::launcher::AgentExe::from_env(),
        quiet: args.output.quiet,
        announce: true,
        invocation: Default::default(),
        replay: None,
        warm: false,
        label: None,
        agents_per_process: args.agents_per_process,
        fork_servers: !args.no_fork_server,
    })
}

/// `spawn = true`: `swarm run`; false: `swarm world`.
pub fn run(args: &RunArgs, spawn: bool) -> Result<ExitCode> {
    // What a real-time run's schedule.bin keeps for `swarm replay`.
    let invocation = (std::env::args().skip(1).collect(), std::env::current_dir().unwrap_or_default());
    run_with(args, spawn, invocation, None).map(|(code, _)| code)
}

/// [`run`], or a replay of a recorded run (`replay`); the exit status and the folder written.
pub fn run_with(
    args: &RunArgs,
    spawn: bool,
    invocation: (Vec<String>, std::path::PathBuf),
    replay: Option<runner::replay::ReplayRequest>,
) -> Result<(ExitCode, std::path::PathBuf)> {
    let stop = signals::flag();
    signals::write_after_first_signal();
    if let Some(id) = &args.run {
        ipc::RunNames::new(id).map_err(|e| bad_input(format!("--run: {e}")))?;
    }
    let loaded = runner::scenario_source::load(&args.scenario.request())?;
    let specs = fault_specs(args)?;
    let mut options = world_options(args, spawn)?;
    options.invocation = invocation;
    options.replay = replay;
    let limits = runtime::limits::Limits::here();
    for (_, s) in &loaded.runs {
        let ic = InitialConditions::generate(s);
        limits.check(ic.mrvs.iter().filter(|m| !m.parked).count(), s.messages_on())?;
        let plan = resolve(&specs, args.restart_after, s, &ic)?;
        let drawn = resolve(&[], None, s, &ic)?;
        options.validate(s, &ic, &plan, |f| fault_flag(args, &drawn, f))?;
    }
    // Started once every refusal is behind: `--foxglove` listens from here on.
    let runs: Vec<&model::Scenario> = loaded.runs.iter().map(|(_, s)| s).collect();
    options.foxglove = FoxgloveRequest::start(&args.output.live(), &runs)?;
    options.ros2 = live::Ros2Request::start(&args.output.live())?;
    let ros2 = options.ros2.clone();
    let origin = loaded.origin.clone();
    let engine = options.engine().name();
    let mut runs_left = loaded.runs.len() as u32;
    let mut strict_failures: Vec<String> = Vec::new();
    let (out_dir, complete) = run_all(&loaded, &args.output, engine, |s, variant, dir| {
        runs_left = runs_left.saturating_sub(1);
        let ic = InitialConditions::generate(s);
        let plan = resolve(&specs, args.restart_after, s, &ic)?;
        let opts = WorldOptions { runs_after: runs_left, ..options.clone() };
        let request =
            runner::world_process::RunRequest { scenario: s, ic: &ic, variant, origin: &origin, dir, plan: &plan };
        let summary = run_world(&request, &opts, stop)?;
        let failed = summary.processes.as_ref().map_or(0, |p| p.unplanned_failures);
        if (args.strict || s.faults.strict) && failed > 0 {
            strict_failures.push(match variant {
                Some(v) => format!("{failed} in variant {v}"),
                None => failed.to_string(),
            });
        }
        Ok(summary)
    })?;
    ros2.close();
    if !complete {
        return Ok((crate::errors::Exit::Interrupted.into(), out_dir));
    }
    if !strict_failures.is_empty() {
        tracing::error!(
            "--strict: unplanned agent failures or dropped answers: {} (events.csv and summary.json in {} say which); exit status {}",
            strict_failures.join(", "),
            out_dir.display(),
            STRICT_EXIT.code()
        );
        return Ok((STRICT_EXIT.into(), out_dir));
    }
    Ok((ExitCode::SUCCESS, out_dir))
}
