//! The lockstep tick scheduler, shared by every driver.
//!
//! Tick `k`: apply the faults planned for `k` → [`World::sense`] → hand the samples of the
//! active MRVs to the [`AgentLink`] and wait until each has answered `k` (or failed) → freeze
//! the MRVs whose agents failed → record → [`World::apply`]. The in-process engine and the world
//! process differ only in their `AgentLink`, which is why their outputs are byte-identical.

use std::time::Duration;

use ipc::{Command, DropReason, Held, Inbox, Mode, SensorSample};

pub use crate::event::{Cause, Event, EventKind};
use crate::faults::{FaultAction, FaultPlan, PlannedFault};
use crate::world::{Status, World};

/// How an agent failed during an exchange.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureKind {
    /// The process is gone (reaped, or its node is dead).
    Died,
    /// No answer within the deadline.
    Silent,
    /// The agent answered, but what it said was dropped on receipt: its MRV holds its last
    /// valid command for this tick and goes on (`faults.max_consecutive_drops` in a row freeze
    /// it for the rest of the run).
    Dropped(DropReason),
    /// Its process opened a port of another MRV (`victim`'s sensors or command publisher): the
    /// world killed it, and its MRV stands frozen for the rest of the run.
    Intruder { victim: u32, port: Port },
    /// A planned restart did not bring the agent back (`spawn`, `exit`, `join_timeout`), found
    /// after [`AgentLink::inject`] returned (a real-time restart joins while the run goes on):
    /// the MRV stays frozen, and the next restart comes while `faults.max_restarts` allows.
    RestartFailed(RestartCause),
    /// A process that is none of the run's agents opened a port of this MRV; the world cannot
    /// stop it (it says so and counts it; the MRV goes on).
    Stranger { port: Port, pid: u32 },
}

/// What found an agent's failure: `events.csv`'s `detected_by` of a death or a silence, and
/// the schedule's record of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Detector {
    /// The world reaped its child (`waitpid`).
    Waitpid,
    /// iceoryx2's dead-node detection found the agent's node gone (an agent started by hand).
    DeadNode,
    /// No answer within the deadline.
    Deadline,
    /// The in-process engine's own check.
    InProcess,
    /// The agent's bridge reported it gone (`Kind::Gone`).
    Bridge,
    /// The owner of a port is not the MRV's agent.
    PortOwner,
    /// The world's check of an answer on receipt (the drop reason says which rule).
    Receipt,
    /// A planned restart's join (its [`RestartCause`] says why it failed).
    Restart,
}

model::names!(Detector {
    Waitpid => "waitpid",
    DeadNode => "dead-node",
    Deadline => "deadline",
    InProcess => "in-process",
    Bridge => "bridge",
    PortOwner => "port-owner",
    Receipt => "receipt",
    Restart => "restart",
});

/// Why a planned restart did not bring its agent back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RestartCause {
    /// The program could not be started.
    Spawn,
    /// It ended before its hello.
    Exit,
    /// No hello within `faults.restart_join_s`.
    JoinTimeout,
}

// Its names in `events.csv` (`restart_failed`'s `detected_by`) and the schedule.
model::names!(RestartCause { Spawn => "spawn", Exit => "exit", JoinTimeout => "join_timeout" });

pub use ipc::Port;

/// An agent that did not answer tick `k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Failure {
    pub id: u32,
    pub kind: FailureKind,
    /// How it was noticed.
    pub detected_by: Detector,
    /// Wall time from the last sign of life (or the planned kill) to the detection.
    pub latency: Duration,
}

/// A failure that ends the run, with its cause.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The iceoryx2 plumbing refused (publish, receive, notify, wait).
    #[error(transparent)]
    Transport(#[from] ipc::TransportError),
    /// Agents could not join, or a planned fault could not be applied to one; says which.
    #[error("{0}")]
    Agents(String),
    /// An agent refused the run for its input before it joined (it ended with exit 2, the
    /// agents' bad-input status: a controller's `mrv_controller_new` said no, a flag it cannot
    /// take): the run's input was bad, not the run.
    #[error("{0}")]
    Refused(String),
    /// The run was interrupted (Ctrl-C, SIGTERM) while waiting on the agents.
    #[error("interrupted while {0}")]
    Interrupted(&'static str),
    /// A [`TickSink`] could not write its output; the message names the file and the cause.
    #[error("{0}")]
    Output(Box<dyn std::error::Error + Send + Sync>),
    /// A planned restart did not bring the agent back: `cause` is `spawn` (the program could
    /// not be started), `exit` (it ended before its hello) or `join_timeout`; its MRV stays
    /// frozen and the run goes on (returned by [`AgentLink::inject`] only for a restart).
    #[error("the restart failed ({cause}): {detail}")]
    RestartFailed { cause: RestartCause, detail: String },
}

/// What one tick's exchange hands the agents: the tick, the agents asked, and every MRV's sample
/// and (with `comms`; empty without) inbox, by id.
#[derive(Debug, Clone, Copy)]
pub struct Asked<'a> {
    pub tick: u64,
    pub to: &'a [u32],
    pub samples: &'a [SensorSample],
    pub inboxes: &'a [Inbox],
}

/// The world's side of the agents: in-process calls, or processes over iceoryx2.
pub trait AgentLink {
    /// Hands the tick's samples (and inboxes) to the agents `asked.to` and fills `commands[id]`
    /// with each answer. Agents that died or stayed silent past the deadline go into `failures`
    /// instead.
    fn exchange(
        &mut self,
        asked: Asked<'_>,
        commands: &mut [Command],
        failures: &mut Vec<Failure>,
    ) -> Result<(), LinkError>;

    /// Applies a planned fault to agent `id` at a tick boundary; returns how long the transport
    /// took to confirm it (e.g. SIGKILL until the process was reaped), if it measures that.
    fn inject(&mut self, action: FaultAction, id: u32, tick: u64) -> Result<Option<Duration>, LinkError>;

    /// Frozen agents that answered again on their own since the last call (unplanned recovery).
    fn revived(&mut self, _out: &mut Vec<u32>) {}

    /// True when the run should stop early (Ctrl-C, SIGTERM).
    fn interrupted(&self) -> bool {
        false
    }

    /// Agent `id` sent `in_row` (`faults.max_consecutive_drops`) unusable or held answers in a
    /// row, the last at `tick`: its MRV is frozen for the rest of the run, and the link stops
    /// asking it.
    fn retire(&mut self, _id: u32, _in_row: u32, _tick: u64) {}

    /// Agent `id` was restarted and will join later (real time: the run does not wait for it);
    /// its MRV stays frozen until the link reports it [`Self::revived`] or the restart failed.
    fn joins_later(&self, _id: u32) -> bool {
        false
    }
}

/// One MRV's open run of held replies.
#[derive(Debug, Clone, Copy)]
struct HoldEpisode {
    start: u64,
    start_time: f64,
    last: u64,
    reason: Held,
}

/// What a sink sees of one tick.
pub struct TickView<'a> {
    pub tick: u64,
    pub time: f64,
    pub world: &'a World,
    /// Index = MRV id; frozen and parked MRVs carry their last estimate with zero rates.
    pub commands: &'a [Command],
    /// This tick's sensor samples; only entries of active MRVs are this tick's.
    pub samples: &'a [SensorSample],
}

/// Receives the run as it happens: the writers of the output folder.
pub trait TickSink {
    fn record(&mut self, view: &TickView<'_>) -> Result<(), LinkError>;
    fn event(&mut self, event: &Event) -> Result<(), LinkError>;
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    Completed,
    /// Stopped early; the last recorded tick.
    Interrupted {
        last_tick: u64,
    },
}

impl RunEnd {
    /// The last recorded tick of a run of `ticks` ticks.
    pub fn last_tick(self, ticks: u64) -> u64 {
        match self {
            RunEnd::Completed => ticks,
            RunEnd::Interrupted { last_tick } => last_tick,
        }
    }
}

/// How a run's ticks were driven: what `summary.json`'s `engine` and `run.bin` name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    /// Every agent in the world's process (`swarm sim`, Monte Carlo's default).
    InProcess,
    /// Agent processes, each tick waiting for every answer (`swarm run`).
    Lockstep,
    /// Agent processes on the wall clock (`swarm run --realtime`).
    Realtime,
    /// A real-time run again in lockstep under its recorded schedule (`swarm replay`).
    Replay,
}

impl Engine {
    /// How its agent processes are driven (`summary.json`'s `processes.mode`): a replay's
    /// processes in lockstep, every other engine as itself.
    pub fn of_processes(self) -> Self {
        match self {
            Engine::Replay => Engine::Lockstep,
            other => other,
        }
    }
}

model::names!(Engine { InProcess => "in-process", Lockstep => "lockstep", Realtime => "realtime", Replay => "replay" });

/// Runs ticks `0..=ticks` in lockstep.
pub fn run_lockstep(
    world: &mut World,
    ticks: u64,
    link: &mut dyn AgentLink,
    plan: &FaultPlan,
    sink: &mut dyn TickSink,
) -> Result<RunEnd, LinkError> {
    run_ticks(world, ticks, link, plan, sink, &mut |link, asked, commands, failures| {
        link.exchange(asked, commands, failures)
    })
}

/// The exchange step of one tick: hand `samples` to the agents `to`, fill `commands`.
pub type Exchange<'e, L> =
    dyn FnMut(&mut L, Asked<'_>, &mut [Command], &mut Vec<Failure>) -> Result<(), LinkError> + 'e;

/// The tick loop shared by lockstep and real time; only the exchange step differs. Commands
/// not refreshed by the exchange keep their previous value (real time's zero-order hold).
pub fn run_ticks<L: AgentLink + ?Sized>(
    world: &mut World,
    ticks: u64,
    link: &mut L,
    plan: &FaultPlan,
    sink: &mut dyn TickSink,
    exchange: &mut Exchange<'_, L>,
) -> Result<RunEnd, LinkError> {
    let mut t = Ticks::new(world, plan);
    let liars: Vec<(u32, model::scenario::BeaconLie)> = world.liars().collect();
    for (id, lie) in liars {
        sink.event(&Event::at(0, 0.0, id, EventKind::Byzantine(lie), Cause::Lie(lie)))?;
    }
    for k in 0..=ticks {
        if link.interrupted() {
            close_holds(&mut t.holds, sink)?;
            return Ok(RunEnd::Interrupted { last_tick: k.saturating_sub(1) });
        }
        let time = world.time();
        t.apply_plan(&mut Now { k, time, world: &mut *world, link: &mut *link, sink: &mut *sink })?;
        world.sense(&mut t.samples);
        world.active_ids(&mut t.to);
        t.failures.clear();
        let asked = Asked { tick: k, to: &t.to, samples: &t.samples, inboxes: world.inboxes() };
        exchange(link, asked, &mut t.commands, &mut t.failures)?;
        let mut now = Now { k, time, world: &mut *world, link: &mut *link, sink: &mut *sink };
        t.take_failures(&mut now)?;
        t.take_holds(&mut now)?;
        t.settle(&mut now)?;
        sink.record(&TickView { tick: k, time, world, commands: &t.commands, samples: &t.samples })?;
        if k < ticks {
            world.apply(&t.commands);
        }
        t.revive(&mut Now { k, time, world: &mut *world, link: &mut *link, sink: &mut *sink })?;
    }
    close_holds(&mut t.holds, sink)?;
    Ok(RunEnd::Completed)
}

/// The tick being run and what its steps act on: the world, the agents and the outputs.
struct Now<'n, L: ?Sized> {
    k: u64,
    /// Simulated time at the tick's start (s).
    time: f64,
    world: &'n mut World,
    link: &'n mut L,
    sink: &'n mut dyn TickSink,
}

/// What the tick loop carries from one tick to the next.
struct Ticks<'p> {
    plan: &'p FaultPlan,
    samples: Vec<SensorSample>,
    commands: Vec<Command>,
    /// Per MRV: the newest valid command the world has (what a drop or a hold applies again).
    last: Vec<Command>,
    /// The plan's faults, and the restarts scheduled after failures as they arise.
    pending: Vec<PlannedFault>,
    next: usize,
    to: Vec<u32>,
    failures: Vec<Failure>,
    revived: Vec<u32>,
    max_drops: u32,
    /// Per MRV: dropped answers in a row, and the tick of the last one (a drop that does not
    /// follow one at the tick before starts a new row: no per-tick reset pass).
    drops_in_row: Vec<(u32, u64)>,
    /// Per MRV: the open run of held replies, and the header tick of the newest answer counted
    /// (real time applies an older answer again when no newer one came: it is not held anew).
    holds: Vec<Option<HoldEpisode>>,
    counted: Vec<Option<u64>>,
    /// Per MRV: restarts planned so far (`faults.max_restarts` bounds them).
    restarts: Vec<u32>,
    /// Per MRV: its agent was stopped by the plan and not continued yet. Real time finds a
    /// stopped agent silent only after the deadline, so its continue may come while its MRV
    /// still moves: the continue applies all the same (else the agent stayed stopped for good).
    stopped: Vec<bool>,
    max_restarts: u32,
}

impl<'p> Ticks<'p> {
    fn new(world: &World, plan: &'p FaultPlan) -> Self {
        let n = world.len();
        Self {
            plan,
            samples: vec![SensorSample::default(); n],
            commands: vec![Command::default(); n],
            last: (0..n as u32).map(|i| initial_command(world, i)).collect(),
            pending: plan.faults.clone(),
            next: 0,
            to: Vec::with_capacity(n),
            failures: Vec::new(),
            revived: Vec::new(),
            max_drops: world.max_consecutive_drops(),
            drops_in_row: vec![(0u32, u64::MAX); n],
            holds: vec![None; n],
            counted: vec![None; n],
            restarts: vec![0u32; n],
            stopped: vec![false; n],
            max_restarts: world.max_restarts(),
        }
    }

    /// Plans MRV `id`'s restart after its failure at tick `k`, while restarts are left.
    fn plan_restart(&mut self, id: u32, k: u64) {
        if let Some(r) = self.plan.restart_after_ticks
            && self.restarts[id as usize] < self.max_restarts
        {
            self.restarts[id as usize] += 1;
            self.pending.push(PlannedFault { tick: k + r, id, action: FaultAction::Restart });
        }
    }

    /// One more answer of MRV `i` in a row that is dropped or held; the length of the row.
    fn one_more_in_row(&mut self, i: usize, k: u64) -> u32 {
        let (row, at) = &mut self.drops_in_row[i];
        *row = if k > 0 && *at == k - 1 { *row + 1 } else { 1 };
        *at = k;
        *row
    }

    /// The planned faults of tick `k` that still apply, injected and recorded.
    fn apply_plan<L: AgentLink + ?Sized>(&mut self, now: &mut Now<'_, L>) -> Result<(), LinkError> {
        let Now { k, time, world, link, sink } = now;
        let (k, time) = (*k, *time);
        self.pending[self.next..].sort();
        while self.next < self.pending.len() && self.pending[self.next].tick <= k {
            let f = self.pending[self.next];
            self.next += 1;
            let i = f.id as usize;
            let applies = match f.action {
                FaultAction::Kill | FaultAction::Stop => world.status()[i] == Status::Active,
                FaultAction::Continue => world.status()[i] == Status::Frozen || self.stopped[i],
                FaultAction::Restart => world.status()[i] == Status::Frozen,
            };
            if !applies {
                continue;
            }
            let latency = match link.inject(f.action, f.id, k) {
                Err(LinkError::RestartFailed { cause, .. }) => {
                    // The MRV stays frozen; the next restart, if any is left, comes as planned.
                    sink.event(&Event::at(k, time, f.id, EventKind::RestartFailed, Cause::Restart(cause)))?;
                    self.plan_restart(f.id, k);
                    continue;
                }
                other => other?,
            };
            self.stopped[i] = f.action == FaultAction::Stop;
            match f.action {
                FaultAction::Kill => {
                    world.freeze(i);
                    self.plan_restart(f.id, k);
                }
                FaultAction::Stop => {} // found silent at the deadline, like a stop from outside
                FaultAction::Restart if link.joins_later(f.id) => {}
                FaultAction::Continue | FaultAction::Restart => world.resume(i),
            }
            sink.event(&Event { latency, ..Event::at(k, time, f.id, EventKind::Planned(f.action), Cause::Plan) })?;
        }
        Ok(())
    }

    /// What the exchange of tick `k` found: drops (the MRV holds its last valid command),
    /// intruders, strangers, failed restarts, deaths and silences.
    fn take_failures<L: AgentLink + ?Sized>(&mut self, now: &mut Now<'_, L>) -> Result<(), LinkError> {
        let Now { k, time, world, link, sink } = now;
        let (k, time) = (*k, *time);
        let failures = std::mem::take(&mut self.failures);
        for f in &failures {
            let i = f.id as usize;
            match f.kind {
                FailureKind::Dropped(reason) => {
                    // A robot executes the newest valid command it has: the last one, whose own
                    // tick stays in its header (so its age shows).
                    self.commands[i] = self.last[i];
                    let row = self.one_more_in_row(i, k);
                    sink.event(&Event::at(k, time, f.id, EventKind::Dropped, Cause::Drop(reason)))?;
                    if self.max_drops > 0 && row >= self.max_drops {
                        world.freeze(i);
                        link.retire(f.id, row, k);
                        sink.event(&Event::at(k, time, f.id, EventKind::Faulty, Cause::Validation))?;
                    }
                }
                FailureKind::Intruder { victim, port } => {
                    world.freeze(i);
                    sink.event(&Event::at(k, time, f.id, EventKind::Intruder, Cause::Opened { port, victim }))?;
                }
                FailureKind::RestartFailed(cause) => {
                    sink.event(&Event::at(k, time, f.id, EventKind::RestartFailed, Cause::Restart(cause)))?;
                    self.plan_restart(f.id, k);
                }
                FailureKind::Stranger { port, pid } => {
                    sink.event(&Event::at(k, time, f.id, EventKind::Stranger, Cause::HeldBy { port, pid }))?;
                }
                _ => {
                    world.freeze(i);
                    let fault = if f.kind == FailureKind::Died { EventKind::Died } else { EventKind::Silent };
                    sink.event(&Event {
                        latency: Some(f.latency),
                        ..Event::at(k, time, f.id, fault, Cause::Found(f.detected_by))
                    })?;
                    if f.kind == FailureKind::Died {
                        self.plan_restart(f.id, k);
                    }
                }
            }
        }
        self.failures = failures;
        Ok(())
    }

    /// The replies of tick `k` an agent held (its step failed, it sent its last valid reply
    /// again): the MRV holds the newest valid command, and each run of them is one `held` row.
    fn take_holds<L: AgentLink + ?Sized>(&mut self, now: &mut Now<'_, L>) -> Result<(), LinkError> {
        let Now { k, time, world, link, sink } = now;
        let (k, time) = (*k, *time);
        for j in 0..self.to.len() {
            let id = self.to[j];
            let i = id as usize;
            if world.status()[i] != Status::Active {
                continue;
            }
            let c = &self.commands[i];
            if self.counted[i].is_some_and(|t| c.header.tick <= t) {
                continue;
            }
            self.counted[i] = Some(c.header.tick);
            let reason = Held::from_u8(c.held).unwrap_or(Held::StepError);
            if reason == Held::No {
                if let Some(e) = self.holds[i].take() {
                    sink.event(&e.event(id))?;
                }
                continue;
            }
            self.commands[i] = self.last[i];
            match &mut self.holds[i] {
                Some(e) if e.reason == reason => e.last = k,
                open => {
                    if let Some(e) = open.take() {
                        sink.event(&e.event(id))?;
                    }
                    *open = Some(HoldEpisode { start: k, start_time: time, last: k, reason });
                }
            }
            let row = self.one_more_in_row(i, k);
            if self.max_drops > 0 && row >= self.max_drops {
                world.freeze(i);
                link.retire(id, row, k);
                if let Some(e) = self.holds[i].take() {
                    sink.event(&e.event(id))?;
                }
                sink.event(&Event::at(k, time, id, EventKind::Faulty, Cause::Validation))?;
            }
        }
        Ok(())
    }

    /// Every MRV's command of tick `k` as recorded and applied: an active one's as relayed
    /// (with its beacon), a frozen or parked one's its last, standing still.
    fn settle<L: AgentLink + ?Sized>(&mut self, now: &mut Now<'_, L>) -> Result<(), LinkError> {
        let Now { k, world, sink, .. } = now;
        let k = *k;
        for i in 0..self.commands.len() {
            if world.status()[i] != Status::Active
                && let Some(e) = self.holds[i].take()
            {
                sink.event(&e.event(i as u32))?;
            }
            match world.status()[i] {
                Status::Active => {
                    world.relay(i, &mut self.commands[i]);
                    self.last[i] = self.commands[i];
                }
                Status::Parked | Status::Frozen => {
                    let mut c = self.last[i];
                    c.header.tick = k;
                    c.track_rates = [0.0; 2];
                    c.beacon = 0;
                    c.message_len = 0;
                    c.nis = 0.0;
                    c.update_dim = 0;
                    c.mode = if world.status()[i] == Status::Parked { Mode::Parked } else { Mode::Frozen } as u8;
                    self.commands[i] = c;
                    self.last[i] = c;
                }
            }
        }
        Ok(())
    }

    /// Frozen MRVs whose agents answered again move from tick `k + 1` on.
    fn revive<L: AgentLink + ?Sized>(&mut self, now: &mut Now<'_, L>) -> Result<(), LinkError> {
        let Now { k, world, link, sink, .. } = now;
        let k = *k;
        self.revived.clear();
        link.revived(&mut self.revived);
        for &i in &self.revived {
            if world.status()[i as usize] == Status::Frozen {
                world.resume(i as usize);
                sink.event(&Event::at(k + 1, world.time(), i, EventKind::Revived, Cause::Message))?;
            }
        }
        Ok(())
    }
}

impl HoldEpisode {
    /// Its `events.csv` row: `held` from its first to its last held tick.
    fn event(&self, agent: u32) -> Event {
        Event {
            until: Some(self.last),
            ..Event::at(self.start, self.start_time, agent, EventKind::Held, Cause::Held(self.reason))
        }
    }
}

/// The run ends: every open run of held replies is said.
fn close_holds(holds: &mut [Option<HoldEpisode>], sink: &mut dyn TickSink) -> Result<(), LinkError> {
    for (i, h) in holds.iter_mut().enumerate() {
        if let Some(e) = h.take() {
            sink.event(&e.event(i as u32))?;
        }
    }
    Ok(())
}

/// A parked or never-heard MRV's record before its first command: the truth as estimate.
fn initial_command(world: &World, i: u32) -> Command {
    let mut c = Command::halt(i, 0);
    let p = world.poses()[i as usize];
    c.estimate = [p.x, p.y, p.z];
    c
}
