//! [`ProcessLink`]: the [`AgentLink`] of agent processes over zero-copy iceoryx2.
//!
//! Lockstep exchange of tick `k`: publish every active agent's sample, then wake them all
//! (blocking policies) or nobody (polling policies, [`Wake::polls`]: agents and world poll, no
//! event syscalls); then collect the answers: the agents whose wake events fired, and every
//! waiting agent after a quiet slice or, when polling, on every pass. An agent that blocked
//! while everyone else polls is woken after [`STALL`] without progress. An agent that is
//! reaped, found dead, or silent past the deadline is reported as a [`Failure`]. Every message
//! is validated before it is trusted. Real time collects in `realtime.rs`
//! ([`ProcessLink::collect_until`]).

//!
//! Files: this one (the link, its settings and what it counts), [`Supervisor`] (`supervisor.rs`,
//! how the world watches and signals processes), `slot.rs` (one agent's presence: join,
//! answer, drop, silence, revival, death, with its unit tests), `answers.rs` (every message an
//! agent sends: hellos, commands, late commands, reports of a remote death), `join.rs` (hellos
//! at the start and after a restart), `ports.rs` (who holds an MRV's ports), `exchange.rs`
//! (publish, gather, deaths, the deadline, and the [`AgentLink`] the scheduler drives).

mod answers;
mod clock;
mod exchange;
mod join;
mod port_watch;
mod ports;
mod slot;
mod supervisor;

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use ipc::{CommandExpectation, DropReason, TickBarrier, Wake, WorldPorts};
use world::scheduler::Failure;

use base::profile::Profile;
pub use slot::AgentStats;
pub(crate) use slot::{Slot, Turn};
pub use supervisor::Supervisor;

/// Constant settings of the link.
#[derive(Debug, Clone, Copy)]
pub struct LinkConfig {
    pub run_token: u64,
    /// The run's [`ipc::PROTOCOL_VERSION`].
    pub protocol: u32,
    pub scenario_hash: u64,
    pub mrvs: u32,
    /// Lockstep: an agent that has not answered after this long is silent.
    pub deadline: Duration,
    /// The resolved wake-up policy of the run (the agents got the same in the spec).
    pub wake: Wake,
    /// Real time: the wall-clock tick. Agents then answer without waking the world, which
    /// looks at the answers on its own clock (see [`ProcessLink::collect_until`]).
    pub realtime_period: Option<Duration>,
    /// Commands with a larger track rate (rad/s) or a longer message are dropped.
    pub limits: ipc::ReplyLimits,
    /// How long to wait for hellos (start and restarts).
    pub join_timeout: Duration,
    /// How long a restarted agent has to say hello (`faults.restart_join_s`).
    pub restart_join_timeout: Duration,
    /// The tick (s), for the time of the samples sent to silent agents.
    pub dt: f64,
    /// `faults.late_warn_ticks`: real time says so once per agent when a command this old is
    /// applied.
    pub late_warn_ticks: u32,
    /// Say each agent event on stderr as it happens (off for benches and Monte Carlo).
    pub announce: bool,
    /// `-q`: of those, only failures (not real time's late answers, which are its routine).
    pub quiet: bool,
    /// The token of the run before this one on the same ports (a session of runs): its late
    /// messages are dropped unseen.
    pub previous_token: Option<u64>,
}

/// What the link counts over a run besides each agent's figures.
#[derive(Debug, Clone, Default)]
pub struct LinkCounts {
    /// Answers dropped, by the rule they broke.
    pub dropped: BTreeMap<DropReason, u64>,
    /// Agents refused as duplicates (they said so on the world's wake event).
    pub refused: u64,
    /// Refusal events (id 0) that no refused agent sent: a stranger's notify, said once and
    /// counted here.
    pub stray_refusals: u64,
}

/// Slice of a blocking wait, so that reaping and probing happen regularly.
const SLICE: Duration = Duration::from_millis(5);
pub use port_watch::SWEEP_TICKS;
/// Polling runs: waiting agents are woken after this long without an answer (one may have
/// blocked).
pub const STALL: Duration = Duration::from_millis(2);

/// The agents as processes.
pub struct ProcessLink<'a> {
    pub(crate) ports: &'a WorldPorts,
    sup: &'a mut dyn Supervisor,
    pub(crate) cfg: LinkConfig,
    pub(crate) stop: &'a AtomicBool,
    /// What the link knows of each agent, by MRV id.
    pub(crate) agents: Vec<Slot>,
    counts: LinkCounts,
    /// `--profile`: the latency of each stage of the exchange.
    profile: Option<Profile>,
    revived: Vec<u32>,
    /// Failures found outside an exchange's wait (intruders, strangers, failed real-time
    /// restarts), handed over with the next exchange's.
    found: Vec<Failure>,
    /// Who holds whose ports: the sweep's next agents and the holders already said.
    watch: port_watch::PortWatch,
    /// Real time: restarted agents that have not said hello yet, with their deadline.
    joining: Vec<(u32, Instant)>,
    /// Answers dropped for what they said during this exchange, for [`Failure`]s.
    drops: Vec<(u32, DropReason)>,
    events: Vec<u32>,
    reaped: Vec<(u32, crate::launcher::End)>,
    clock: clock::ExchangeClock,
    /// The tick being exchanged (for the lines on stderr).
    tick: u64,
    /// The run's barrier page under [`Wake::Barrier`].
    barrier: Option<&'a TickBarrier>,
    /// Real time: what the clock decided, for `schedule.bin` ([`crate::schedule`]).
    pub(crate) schedule: Option<Box<crate::schedule::ScheduleLog>>,
    /// A replay: the agents that get a blank sample in the next publish (the recording's).
    pub(crate) replay_blanks: Option<Vec<u32>>,
}

impl<'a> ProcessLink<'a> {
    pub fn new(ports: &'a WorldPorts, sup: &'a mut dyn Supervisor, cfg: LinkConfig, stop: &'a AtomicBool) -> Self {
        let n = cfg.mrvs as usize;
        Self {
            ports,
            sup,
            cfg,
            stop,
            agents: vec![Slot::default(); n],
            counts: LinkCounts::default(),
            profile: None,
            revived: Vec::new(),
            found: Vec::new(),
            watch: port_watch::PortWatch::default(),
            joining: Vec::new(),
            drops: Vec::new(),
            events: Vec::with_capacity(n),
            reaped: Vec::new(),
            clock: clock::ExchangeClock::new(Instant::now()),
            tick: 0,
            barrier: None,
            schedule: None,
            replay_blanks: None,
        }
    }

    /// Wakes the agents through `barrier` (the run's page, created before the spec went out);
    /// the policy must be [`Wake::Barrier`].
    pub fn with_barrier(mut self, barrier: Option<&'a TickBarrier>) -> Self {
        self.barrier = barrier;
        self
    }

    /// Records the latency of every stage of the exchange of `n` agents (`--profile`).
    pub fn record_profile(&mut self, n: usize) {
        self.profile = Some(Profile::new(n));
    }

    /// The latency recorded so far (`--profile`), taken.
    pub fn take_profile(&mut self) -> Option<Profile> {
        self.profile.take()
    }

    /// Real time: notes what the clock decides in `log`, for `schedule.bin`.
    pub fn keep_schedule(&mut self, log: Box<crate::schedule::ScheduleLog>) {
        self.schedule = Some(log);
    }

    /// The schedule noted so far, taken.
    pub fn take_schedule(&mut self) -> Option<Box<crate::schedule::ScheduleLog>> {
        self.schedule.take()
    }

    /// What the link counted over the run besides each agent's figures.
    pub fn counts(&self) -> &LinkCounts {
        &self.counts
    }

    /// [`Self::counts`], taken at the run's end.
    pub fn take_counts(&mut self) -> LinkCounts {
        std::mem::take(&mut self.counts)
    }

    /// The process figures of agent `id`.
    pub fn stats(&self, id: u32) -> &AgentStats {
        &self.agents[id as usize].stats
    }

    /// Whether agent `id` ended this run able to serve the next on the same ports (see
    /// [`Slot::can_serve_next`]); a restart still joining cannot.
    pub fn can_serve_next(&self, id: u32) -> bool {
        self.agents[id as usize].can_serve_next() && !self.joining.iter().any(|&(j, _)| j == id)
    }

    /// How many of agent `id`'s commands the world has applied so far this run.
    pub fn applied_count(&self, id: u32) -> u64 {
        self.agents[id as usize].applied
    }

    /// The process figures of every agent, by MRV id.
    pub fn all_stats(&self) -> Vec<AgentStats> {
        self.agents.iter().map(|a| a.stats.clone()).collect()
    }

    pub(crate) fn expectation(&self, id: u32, tick: u64) -> CommandExpectation {
        CommandExpectation {
            run_token: self.cfg.run_token,
            protocol: self.cfg.protocol,
            tick,
            sender: id,
            mrv_count: self.cfg.mrvs,
            limits: self.cfg.limits,
        }
    }

    pub(super) fn drop_reason(&mut self, r: DropReason) {
        *self.counts.dropped.entry(r).or_default() += 1;
    }

    /// Refuses agent `id`'s hello with one line in the log (once per reason). The agent gets
    /// no Stop: a well-behaved agent has refused the run itself on reading the spec, and a
    /// Stop would also end an agent whose next hello is right.
    pub(super) fn refuse(&mut self, id: u32, pid: u32, why: String) {
        let i = id as usize;
        if self.agents[i].refusal.as_deref() != Some(why.as_str()) {
            tracing::warn!("refused agent {id} (pid {pid}): {why}");
            self.agents[i].refusal = Some(why);
        }
    }
}
