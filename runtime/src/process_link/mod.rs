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
//! Files: this one (the link, its settings, its parts and what it counts), [`Supervisor`]
//! (`supervisor.rs`, how the world watches and signals processes), `slot.rs` (one agent's
//! presence: join, answer, drop, silence, revival, death, with its unit tests), `answers.rs`
//! (every message an agent sends: hellos, commands, late commands, reports of a remote death),
//! `join.rs` (hellos at the start and after a restart), `ports.rs` (who holds an MRV's ports),
//! `port_watch.rs` (the sweep of the port holders), `clock.rs` (the exchange's clock: tick
//! start, spec offers, stalls), `exchange.rs` (publish, gather, deaths, the deadline, and the
//! [`AgentLink`] the scheduler drives), `collect.rs` (real time's collection on the wall
//! clock). Every field is private to these files: the runner and the replay use methods.

mod answers;
mod clock;
mod collect;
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

/// What the link found outside an exchange's answers and hands over with the next exchange.
#[derive(Debug, Default)]
struct Pending {
    /// Intruders, strangers, failed real-time restarts.
    failures: Vec<Failure>,
    /// Answers dropped for what they said, for [`Failure`]s.
    drops: Vec<(u32, DropReason)>,
    /// Frozen MRVs whose agents answered again.
    revived: Vec<u32>,
}

/// Lists a tick refills, kept so that a tick allocates nothing.
#[derive(Default)]
struct Scratch {
    /// The MRVs whose wake events fired in one wait.
    events: Vec<u32>,
    /// Opens the shared-memory guard refused since the last exchange.
    refusals: Vec<crate::shm_guard::Refusal>,
    /// Processes reaped in one look.
    reaped: Vec<(u32, crate::launcher::End)>,
    /// The commands one drain took from an agent's service (one allocation per run, not per
    /// agent and tick).
    got: Vec<ipc::Command>,
}

/// The agents as processes: the ports and the supervisor it drives, and its parts, each
/// owned here: the presence table (`agents`, `joining`), the exchange's clock and port watch,
/// what it counts, what it hands over, and (when asked) the profile, the schedule log and the
/// replay's blanks.
pub struct ProcessLink<'a> {
    ports: &'a WorldPorts,
    sup: &'a mut dyn Supervisor,
    cfg: LinkConfig,
    stop: &'a AtomicBool,
    /// What the link knows of each agent, by MRV id.
    agents: Vec<Slot>,
    /// Real time: restarted agents that have not said hello yet, with their deadline.
    joining: Vec<(u32, Instant)>,
    counts: LinkCounts,
    pending: Pending,
    scratch: Scratch,
    /// Who holds whose ports: the sweep's next agents and the holders already said.
    watch: port_watch::PortWatch,
    clock: clock::ExchangeClock,
    /// The tick being exchanged (for the lines on stderr).
    tick: u64,
    /// The run's barrier page under [`Wake::Barrier`].
    barrier: Option<&'a TickBarrier>,
    /// This tick's answers are collected group by group (the barrier's, in id order).
    collect_by_group: bool,
    /// The guard of each MRV's shared-memory files, where the world may run one.
    guard: Option<&'a mut crate::shm_guard::ShmGuard>,
    /// `--profile`: the latency of each stage of the exchange.
    profile: Option<Profile>,
    /// Real time: what the clock decided, for `schedule.bin` ([`crate::schedule`]).
    schedule: Option<Box<crate::schedule::ScheduleLog>>,
    /// A replay: the agents that get a blank sample in the next publish (the recording's).
    replay_blanks: Option<Vec<u32>>,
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
            joining: Vec::new(),
            counts: LinkCounts::default(),
            pending: Pending::default(),
            scratch: Scratch {
                events: Vec::with_capacity(n),
                refusals: Vec::new(),
                reaped: Vec::new(),
                got: Vec::new(),
            },
            watch: port_watch::PortWatch::default(),
            clock: clock::ExchangeClock::new(Instant::now()),
            tick: 0,
            barrier: None,
            collect_by_group: false,
            guard: None,
            profile: None,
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

    /// Guards each MRV's shared-memory files with `guard` ([`crate::shm_guard`]): marked anew
    /// after every join, its refusals judged at every exchange.
    pub fn with_guard(mut self, guard: Option<&'a mut crate::shm_guard::ShmGuard>) -> Self {
        self.guard = guard;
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

    /// Real time: the schedule being noted, if `schedule.bin` is written.
    pub(crate) fn schedule_log(&mut self) -> Option<&mut crate::schedule::ScheduleLog> {
        self.schedule.as_deref_mut()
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

    /// The run's MRV count.
    pub fn mrvs(&self) -> u32 {
        self.cfg.mrvs
    }

    /// The run's settings.
    pub fn config(&self) -> &LinkConfig {
        &self.cfg
    }

    /// Whether the run was asked to stop (a signal).
    pub fn stopping(&self) -> bool {
        self.stop.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// From now on an agent is never silent: the world waits for every answer as long as it
    /// takes (a replay resumed under a debugger).
    pub fn wait_without_deadline(&mut self) {
        self.cfg.deadline = Duration::from_secs(24 * 3600);
    }

    /// A replay: agents `ids` get a blank sample in the next publish, as in the recording.
    pub(crate) fn blank_next_publish(&mut self, ids: Vec<u32>) {
        self.replay_blanks = Some(ids);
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
            limits: self.limits_of(id),
        }
    }

    /// What agent `id`'s replies may say: the run's bounds and the modes it declared.
    pub(crate) fn limits_of(&self, id: u32) -> ipc::ReplyLimits {
        let modes =
            self.agents.get(id as usize).and_then(|a| a.telemetry.declared.as_ref()).map_or(0, |d| d.modes.len());
        self.cfg.limits.with_declared_modes(modes)
    }

    /// What each MRV's agent declared at its first hello of the run (`None`: nothing, or a
    /// declaration that was refused), by MRV id.
    pub fn declarations(&self) -> Vec<Option<ipc::Declared>> {
        self.agents.iter().map(|a| a.telemetry.declared.clone()).collect()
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
