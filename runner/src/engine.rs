//! The in-process engine: every agent is an [`Agent`] in this process, driven by the same
//! lockstep scheduler as the agent processes.

use std::time::Duration;

use agents::Agent;
use ipc::{Command, Inbox, ReplyLimits, SensorSample};
use model::{InitialConditions, Scenario};
use world::faults::FaultAction;
use world::scheduler::FailureKind;
use world::{AgentLink, Asked, Failure, LinkError};

/// Agents as plain values. A stopped agent keeps the samples it was sent and works through
/// them when it continues, exactly as a SIGSTOPped process works through its subscriber buffer.
pub struct InProcessLink<'a> {
    scenario: &'a Scenario,
    ic: &'a InitialConditions,
    agents: Vec<Option<Agent>>,
    stopped: Vec<bool>,
    backlog: Vec<Vec<(SensorSample, Option<Box<Inbox>>)>>,
    /// Per-tick scratch of the parallel step, kept to spare two allocations a tick: which MRVs
    /// are asked this tick, and what went wrong for each.
    wanted: Vec<bool>,
    outcome: Vec<Option<FailureKind>>,
    /// The scenario's bounds on a command ([`Scenario::max_track_rate`], `comms.message_bytes`).
    limits: ReplyLimits,
    /// Set by SIGINT or SIGTERM ([`simulate_until`]): the run stops at the next tick.
    stop: Option<&'static std::sync::atomic::AtomicBool>,
}

impl<'a> InProcessLink<'a> {
    pub fn new(scenario: &'a Scenario, ic: &'a InitialConditions) -> Self {
        let agents =
            ic.mrvs.iter().enumerate().map(|(i, m)| (!m.parked).then(|| Agent::new(scenario, i as u32, m))).collect();
        let n = ic.mrvs.len();
        Self {
            scenario,
            ic,
            agents,
            stopped: vec![false; n],
            backlog: vec![Vec::new(); n],
            wanted: vec![false; n],
            outcome: vec![None; n],
            limits: ReplyLimits::of(scenario),
            stop: None,
        }
    }

    /// Updates refused by the filters (S not positive definite), summed over agents.
    pub fn rejected_updates(&self) -> u64 {
        self.agents.iter().flatten().map(Agent::rejected_updates).sum()
    }
}

/// From this many agents in a tick on, they are stepped on rayon's threads: below it the
/// hand-off costs more than the ~1 µs agent ticks it spreads. 256 also puts the 256-process
/// test (`tests/run.rs`), which compares with `swarm sim`, on the parallel path.
pub const PARALLEL_MIN_AGENTS: usize = 256;

/// One agent's part of a tick: works through a backlog left while it was stopped, then answers
/// `sample` (with its inbox, when messages are on); what went wrong instead, if anything.
fn step_agent(
    agent: &mut Option<Agent>,
    stopped: bool,
    backlog: &mut Vec<(SensorSample, Option<Box<Inbox>>)>,
    (sample, inbox): (&SensorSample, Option<&Inbox>),
    command: &mut Command,
    limits: &ReplyLimits,
) -> Option<FailureKind> {
    let Some(agent) = agent.as_mut() else { return Some(FailureKind::Died) };
    if stopped {
        backlog.push((*sample, inbox.map(|i| Box::new(*i))));
        return Some(FailureKind::Silent);
    }
    for (old, old_inbox) in backlog.drain(..) {
        agent.tick_with(&old, old_inbox.as_deref());
    }
    *command = agent.tick_with(sample, inbox);
    // The world's check on receipt, so that a drop and its hold are the same as with processes.
    ipc::validate_payload(command, limits).err().map(FailureKind::Dropped)
}

fn failure(id: u32, kind: FailureKind) -> Failure {
    let detected_by = match kind {
        FailureKind::Dropped(_) => world::Detector::Receipt,
        _ => world::Detector::InProcess,
    };
    Failure { id, kind, detected_by, latency: Duration::ZERO }
}

impl AgentLink for InProcessLink<'_> {
    /// Agents are independent within a tick (each has its own filter, controller and sample),
    /// so stepping them on several threads gives the same commands, bit for bit, whatever the
    /// number of threads; failures are reported in the order of `to` either way.
    fn exchange(
        &mut self,
        asked: Asked<'_>,
        commands: &mut [Command],
        failures: &mut Vec<Failure>,
    ) -> Result<(), LinkError> {
        let Asked { to, samples, inboxes, .. } = asked;
        if to.len() < PARALLEL_MIN_AGENTS || rayon::current_num_threads() < 2 {
            for &id in to {
                let i = id as usize;
                if let Some(kind) = step_agent(
                    &mut self.agents[i],
                    self.stopped[i],
                    &mut self.backlog[i],
                    (&samples[i], inboxes.get(i)),
                    &mut commands[i],
                    &self.limits,
                ) {
                    failures.push(failure(id, kind));
                }
            }
            return Ok(());
        }
        use rayon::prelude::*;
        self.wanted.fill(false);
        for &id in to {
            self.wanted[id as usize] = true;
        }
        let (agents, backlog, stopped, wanted) = (&mut self.agents, &mut self.backlog, &self.stopped, &self.wanted);
        let limits = self.limits;
        agents
            .par_iter_mut()
            .zip(backlog.par_iter_mut())
            .zip(commands.par_iter_mut())
            .zip(self.outcome.par_iter_mut())
            .enumerate()
            .for_each(|(i, (((agent, backlog), command), outcome))| {
                *outcome = if wanted[i] {
                    step_agent(agent, stopped[i], backlog, (&samples[i], inboxes.get(i)), command, &limits)
                } else {
                    None
                };
            });
        let outcome = &self.outcome;
        failures.extend(to.iter().filter_map(|&id| outcome[id as usize].map(|kind| failure(id, kind))));
        Ok(())
    }

    fn inject(&mut self, action: FaultAction, id: u32, _tick: u64) -> Result<Option<Duration>, LinkError> {
        let i = id as usize;
        match action {
            FaultAction::Kill => {
                self.agents[i] = None;
                self.backlog[i].clear();
                self.stopped[i] = false;
            }
            FaultAction::Stop => self.stopped[i] = true,
            FaultAction::Continue => self.stopped[i] = false,
            FaultAction::Restart => {
                self.agents[i] = Some(Agent::new(self.scenario, id, &self.ic.mrvs[i]));
                self.backlog[i].clear();
                self.stopped[i] = false;
            }
        }
        Ok(None)
    }

    fn interrupted(&self) -> bool {
        self.stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed))
    }
}

/// A sink that hands every tick to a closure (tests, Monte Carlo, benches).
pub struct FnSink<F: FnMut(&world::TickView<'_>)>(pub F);

impl<F: FnMut(&world::TickView<'_>)> world::TickSink for FnSink<F> {
    fn record(&mut self, view: &world::TickView<'_>) -> Result<(), LinkError> {
        (self.0)(view);
        Ok(())
    }

    fn event(&mut self, _event: &world::Event) -> Result<(), LinkError> {
        Ok(())
    }
}

/// Runs `s` in-process from `ic` under `plan`, handing every tick to `sink`; returns the final
/// world.
pub fn simulate(
    s: &Scenario,
    ic: &InitialConditions,
    plan: &world::FaultPlan,
    sink: &mut dyn world::TickSink,
) -> Result<(world::World, world::RunEnd), LinkError> {
    simulate_until(s, ic, plan, sink, None)
}

/// [`simulate`], ending at the next tick once `stop` is set (the signal flag):
/// [`world::RunEnd::Interrupted`].
pub fn simulate_until(
    s: &Scenario,
    ic: &InitialConditions,
    plan: &world::FaultPlan,
    sink: &mut dyn world::TickSink,
    stop: Option<&'static std::sync::atomic::AtomicBool>,
) -> Result<(world::World, world::RunEnd), LinkError> {
    let mut w = world::World::new(s, ic);
    w.set_parallel_sensing(ic.mrvs.len() >= PARALLEL_MIN_AGENTS);
    let mut link = InProcessLink::new(s, ic);
    link.stop = stop;
    let end = world::run_lockstep(&mut w, s.ticks(), &mut link, plan, sink)?;
    Ok((w, end))
}

/// Runs `s` in-process from the initial conditions its seed generates, with the failures its
/// `faults` keys draw (no fault flags), handing
/// every tick to `on_tick`; returns the final world. What studies, Monte Carlo and benches run:
/// SIGINT / SIGTERM ends it at the next tick with [`LinkError::Interrupted`] (a part of a run
/// is no sample).
pub fn simulate_ticks(s: &Scenario, on_tick: impl FnMut(&world::TickView<'_>)) -> Result<world::World, LinkError> {
    let ic = InitialConditions::generate(s);
    let plan = world::scenario_plan(s, &ic);
    match simulate_until(s, &ic, &plan, &mut FnSink(on_tick), Some(base::signals::flag()))? {
        (w, world::RunEnd::Completed) => Ok(w),
        (_, world::RunEnd::Interrupted { .. }) => Err(LinkError::Interrupted("running in-process")),
    }
}
