//! One Monte Carlo sample as a real multi-process run: the world and one process per agent,
//! in lockstep or in real time, with the failures the scenario draws.
//!
//! A worker's [`ProcessRunner`] keeps its agent processes warm: one [`Session`] per condition
//! serves run after run, each agent building itself anew from every run's spec (`Kind::Next`),
//! so a study costs what its ticks cost. An agent that failed in a run is ended with it and
//! replaced by a fresh process for the next. `--cold` starts every run with fresh processes.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Result;

use base::signals;
use ipc::Wake;
use model::{InitialConditions, Scenario};
use runtime::launcher::{AgentCommand, Label};

use super::{Condition, Outcome, ProcessTiming, RunSample};
use outputs::summary::RunSummary;
use runner::replay::ReplayRequest;
use runner::world_process::{RunRequest, Session, WorldOptions, run_world};

/// Where a study's wall time went, summed over its runs and workers: starting agents (opening
/// sessions, and each run's boundary and join), the tick loops, and ending them (each run's
/// end and the sessions' close).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StudyTimes {
    pub startup_s: f64,
    pub ticks_s: f64,
    pub teardown_s: f64,
    pub runs: u32,
}

impl StudyTimes {
    fn add(&mut self, other: &StudyTimes) {
        self.startup_s += other.startup_s;
        self.ticks_s += other.ticks_s;
        self.teardown_s += other.teardown_s;
        self.runs += other.runs;
    }
}

/// How a study's process runs are run, whatever their condition.
#[derive(Debug, Clone)]
pub struct ProcessSettings {
    /// `--realtime`: every condition's speed-up (else each condition's own, or lockstep).
    pub realtime: Option<f64>,
    /// `--cold`: fresh agent processes for every run (no session outlives its run).
    pub cold: bool,
    /// `--deadline-ms`: how long the world waits for an answer before the agent is silent.
    pub deadline: Duration,
    /// Where the samples' temporary folders go.
    pub work: PathBuf,
    /// `--agents-per-process`: MRVs hosted by one agent process.
    pub agents_per_process: u32,
    /// `--no-fork-server`: false.
    pub fork_servers: bool,
    /// Where the workers add their [`StudyTimes`] when they are done (`swarm bench`).
    pub times: Option<std::sync::Arc<std::sync::Mutex<StudyTimes>>>,
}

impl ProcessSettings {
    pub fn new(work: PathBuf) -> Self {
        Self {
            realtime: None,
            cold: false,
            deadline: Duration::from_secs(30),
            work,
            agents_per_process: 1,
            fork_servers: true,
            times: None,
        }
    }
}

/// The runs of one worker thread: each condition's agents in a session of their own, which
/// lives while the worker runs that condition's samples.
pub struct ProcessRunner<'a> {
    conds: &'a [Condition],
    /// Each condition's `--agent-command`s, parsed.
    programs: &'a [Vec<AgentCommand>],
    settings: &'a ProcessSettings,
    session: Option<(usize, Session)>,
    /// What the agents' lines on stderr are prefixed with: the run's condition and seed.
    label: Label,
    /// This worker's share of the study's time.
    times: StudyTimes,
}

impl<'a> ProcessRunner<'a> {
    pub fn new(conds: &'a [Condition], programs: &'a [Vec<AgentCommand>], settings: &'a ProcessSettings) -> Self {
        Self { conds, programs, settings, session: None, label: Label::default(), times: StudyTimes::default() }
    }

    /// The world's options for condition `c`'s runs.
    fn options(&self, c: usize) -> WorldOptions {
        let realtime = self.settings.realtime.or(self.conds[c].realtime);
        let mut opts = WorldOptions::spawned(realtime, Wake::Auto, false);
        opts.agent_commands = self.programs[c].clone();
        opts.deadline = self.settings.deadline;
        opts.warm = !self.settings.cold;
        opts.label = Some(self.label.clone());
        opts.agents_per_process = self.settings.agents_per_process;
        opts.fork_servers = self.settings.fork_servers;
        opts
    }

    /// Runs `r` in this worker's session of condition `c`, opening one (and closing the last)
    /// when there is none for it or `r` does not fit it. A session whose run failed is closed:
    /// the next run starts with fresh agents. `--cold`: every run its own session.
    fn run_in_session(&mut self, c: usize, r: &RunRequest<'_>) -> Result<RunSummary> {
        if self.session.as_ref().is_some_and(|(sc, s)| *sc != c || !s.fits(r)) {
            self.close(false);
        }
        if self.session.is_none() {
            let t = Instant::now();
            let opened = Session::open(&self.options(c), r, signals::flag());
            self.times.startup_s += t.elapsed().as_secs_f64();
            self.session = Some((c, opened?));
        }
        let Some((_, session)) = self.session.as_mut() else { unreachable!("opened above") };
        let result = session.run(r);
        let t = session.last_run_times();
        self.times.add(&StudyTimes { startup_s: t.startup_s, ticks_s: t.ticks_s, teardown_s: t.end_s, runs: 1 });
        if result.is_err() || self.settings.cold {
            self.close(result.is_err());
        }
        result
    }

    /// Closes this worker's session, if it has one.
    fn close(&mut self, failed: bool) {
        if let Some((_, s)) = self.session.take() {
            let t = Instant::now();
            s.close(failed);
            self.times.teardown_s += t.elapsed().as_secs_f64();
        }
    }
}

impl RunSample for ProcessRunner<'_> {
    fn run(&mut self, s: &Scenario, c: usize, r: u32) -> Result<Outcome> {
        let s = sample_scenario(s);
        let ic = InitialConditions::generate(&s);
        let plan = world::scenario_plan(&s, &ic);
        let dir = self.settings.work.join(format!("sample-{c}-{r}"));
        std::fs::create_dir_all(&dir)?;
        if let Ok(mut l) = self.label.write() {
            *l = format!("{} seed {}", self.conds[c].label, s.seed);
        }
        let req = RunRequest { scenario: &s, ic: &ic, variant: None, origin: "mc", dir: &dir, plan: &plan };
        let summary = self.run_in_session(c, &req)?;
        let arrived = std::fs::read_to_string(dir.join("arrived"))?;
        let _ = std::fs::remove_dir_all(&dir);
        let realtime = self.settings.realtime.or(self.conds[c].realtime);
        // Lockstep samples stay the in-process ones byte for byte: the ages are real time's measure.
        let timing = summary.processes.as_ref().filter(|_| realtime.is_some()).map(timing_of);
        let values = summary.telemetry.map(|t| t.values).unwrap_or_default();
        Ok(Outcome { result: summary.result, curve: curve_of(&arrived), timing, values })
    }
}

impl Drop for ProcessRunner<'_> {
    fn drop(&mut self) {
        self.close(false);
        if let Some(total) = &self.settings.times {
            total.lock().unwrap_or_else(|e| e.into_inner()).add(&self.times);
        }
    }
}

/// One run of `s` into `dir` under `opts`: its summary and its `arrived` file.
fn run_in(s: &Scenario, opts: &WorldOptions, dir: &Path) -> Result<(RunSummary, String)> {
    std::fs::create_dir_all(dir)?;
    let ic = InitialConditions::generate(s);
    let plan = world::scenario_plan(s, &ic);
    let request = RunRequest { scenario: s, ic: &ic, variant: None, origin: "mc", dir, plan: &plan };
    let summary = run_world(&request, opts, signals::flag())?;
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

/// One real-time sample at `speed` and its exact replay in lockstep under the schedule it
/// recorded (`swarm replay`'s path), each with fresh agents; the real run's outcome, and
/// whether the replay's arrivals (each tick's `arrived` row) and result equal the real run's.
pub fn run_realtime_and_replay(s: &Scenario, speed: f64, work: &Path, c: usize, r: u32) -> Result<(Outcome, bool)> {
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
    let values = summary.telemetry.map(|t| t.values).unwrap_or_default();
    Ok((Outcome { result: summary.result, curve, timing, values }, equal))
}
