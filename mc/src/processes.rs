//! One Monte Carlo sample as a real multi-process run: the world and one process per agent,
//! in lockstep or in real time, with the failures the scenario draws.

use anyhow::Result;

use ipc::Wake;
use model::Scenario;
use runtime::launcher::AgentCommand;
use runtime::signals;

use super::{Outcome, ProcessTiming};
use outputs::summary::RunSummary;
use runner::replay::ReplayRequest;
use runner::world_run::{WorldOptions, run_world};

/// One sample as a real multi-process run (its folder is temporary): lockstep, or real time at
/// `realtime` × the simulated clock; the agents are the built-in ones, or the programs of
/// `agent_commands` (`--agent-command` values, checked by the caller) for the ids they name.
pub fn run_processes(
    s: &Scenario,
    realtime: Option<f64>,
    agent_commands: &[AgentCommand],
    work: &std::path::Path,
    c: usize,
    r: u32,
) -> Result<Outcome> {
    let s = sample_scenario(s);
    let dir = work.join(format!("sample-{c}-{r}"));
    let mut opts = WorldOptions::spawned(realtime, Wake::Auto, false);
    opts.agent_commands = agent_commands.to_vec();
    let (summary, arrived) = run_in(&s, &opts, &dir)?;
    let _ = std::fs::remove_dir_all(&dir);
    let curve = curve_of(&arrived);
    // Lockstep samples stay the in-process ones byte for byte: the ages are real time's measure.
    let timing = summary.processes.as_ref().filter(|_| realtime.is_some()).map(timing_of);
    Ok(Outcome { result: summary.result, curve, timing })
}

/// One run of `s` into `dir` under `opts`: its summary and its `arrived` file.
fn run_in(s: &Scenario, opts: &WorldOptions, dir: &std::path::Path) -> Result<(RunSummary, String)> {
    std::fs::create_dir_all(dir)?;
    let plan = world::scenario_plan(s, &model::InitialConditions::generate(s));
    let summary = run_world(s, None, "mc", dir, opts, &plan, signals::flag())?;
    Ok((summary, std::fs::read_to_string(dir.join("arrived"))?))
}

/// The arrivals at every tick, from an `arrived` file.
fn curve_of(arrived: &str) -> Vec<u32> {
    arrived.lines().skip(1).filter_map(|l| l.split(',').nth(1)?.parse().ok()).collect()
}

/// A sample's scenario: every tick counted, no files but `arrived` and the summary.
fn sample_scenario(s: &Scenario) -> Scenario {
    let mut s = s.clone();
    s.output.every = 1;
    s.output.tracks = false;
    s.output.recording = false;
    s.output.figures.clear();
    s
}

/// The command ages and missed ticks of a real-time sample.
fn timing_of(p: &outputs::summary::Processes) -> ProcessTiming {
    ProcessTiming { command_ages: p.command_age.histogram.clone(), missed: p.agents.iter().map(|a| a.missed).sum() }
}

/// One real-time sample (as [`run_processes`] at `speed`) and its exact replay in lockstep
/// under the schedule it recorded (`swarm replay`'s path); the real run's outcome, and
/// whether the replay's arrivals (each tick's `arrived` row) and result equal the real run's.
pub fn run_realtime_and_replay(
    s: &Scenario,
    speed: f64,
    work: &std::path::Path,
    c: usize,
    r: u32,
) -> Result<(Outcome, bool)> {
    let s = sample_scenario(s);
    let dir = work.join(format!("replayed-{c}-{r}"));
    let opts = WorldOptions::spawned(Some(speed), Wake::Auto, false);
    let real = dir.join("realtime");
    let (summary, arrived) = run_in(&s, &opts, &real)?;
    let mut again = WorldOptions::spawned(None, Wake::Auto, false);
    again.replay =
        Some(ReplayRequest { source: real, until: None, stop_on_divergence: false, diverged: Default::default() });
    let (replayed, arrived_again) = run_in(&s, &again, &dir.join("replay"))?;
    let equal =
        arrived == arrived_again && serde_json::to_value(&summary.result)? == serde_json::to_value(&replayed.result)?;
    let curve = curve_of(&arrived);
    let _ = std::fs::remove_dir_all(&dir);
    let timing = summary.processes.as_ref().map(timing_of);
    Ok((Outcome { result: summary.result, curve, timing }, equal))
}
