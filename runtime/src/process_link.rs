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

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ipc::clock::monotonic_ns;
use ipc::ports::{EVENT_REFUSED, mrv_of};
use ipc::{
    Command, CommandExpectation, DropReason, Kind, SensorSample, TickBarrier, Wake, WorldPorts, drop_detail,
    validate_command, validate_hello,
};

use crate::ownership;
use crate::profile::Profile;
use world::faults::FaultAction;
use world::scheduler::{AgentLink, Failure, FailureKind, LinkError, Port};

/// How the world watches agent processes and applies signals to them.
pub trait Supervisor {
    /// Agents whose process ended since the last call, with how (`exit 0`, `signal 9`).
    fn reap(&mut self, out: &mut Vec<(u32, String)>);
    /// For agents this world did not start: is the process still alive? `None` if unknown.
    fn probe(&mut self, id: u32) -> Option<bool>;
    /// Applies a planned fault. Kill returns the time until the process was confirmed gone;
    /// Restart starts a fresh process (the link then waits for its hello).
    fn apply(&mut self, id: u32, action: FaultAction) -> Result<Option<Duration>, LinkError>;
    /// What detected a death: `waitpid` for children, `dead-node` otherwise.
    fn detector(&self) -> &'static str;
    /// Called once per agent hello with the pid it reported.
    fn hello(&mut self, _id: u32, _pid: u32) {}
    /// Called about every 100 ms: look after helper processes (the Zenoh bridges).
    fn tend(&mut self) {}
    /// Whether a duplicate agent that was refused is there to vouch for a refusal event (a
    /// live node named [`ipc::ports::refused_node`]); `true` if it cannot tell.
    fn refusal_is_real(&mut self) -> bool {
        true
    }
    /// The pid of the process that may hold agent `id`'s ports (it and its descendants): the one
    /// the world started for it, or, for an agent started by hand, the one its command
    /// publisher was opened by; `None` while unknown (not started, ended, on another host).
    fn owner_pid(&self, _id: u32) -> Option<u32> {
        None
    }
    /// The agent whose process is `pid`, if any.
    fn agent_with_pid(&self, _pid: u32) -> Option<u32> {
        None
    }
    /// Kills agent `id`'s process, and `pid` (a process of it that opened another MRV's
    /// port); false if the world cannot (it did not start that agent).
    fn kill_intruder(&mut self, _id: u32, _pid: u32) -> bool {
        false
    }
    /// Whether agent `id` runs on another host behind a Zenoh bridge: its faults travel as
    /// [`ipc::Kind::Order`] samples, and its death comes back as [`ipc::Kind::Gone`].
    fn is_remote(&self, _id: u32) -> bool {
        false
    }
}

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
    /// Commands with a larger track rate are dropped as absurd (rad/s).
    pub max_track_rate: f64,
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
}

/// Per-agent process figures.
#[derive(Debug, Clone, Default)]
pub struct AgentStats {
    pub pid: Option<u32>,
    pub answered: u64,
    pub late: u64,
    pub missed: u64,
    pub restarts: u32,
    pub ended: Option<String>,
    /// Answers dropped on receipt (the MRV held its last valid command).
    pub dropped: u64,
    last_seen: Option<Instant>,
}

/// Where an agent stands in the exchange.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) enum Turn {
    /// Nothing owed: it answered, or it got no sample (not joined, frozen by the plan, retired).
    #[default]
    Idle,
    /// It has this tick's sample and has not answered yet.
    Waiting,
    /// It missed a deadline and its MRV stands frozen; it gets blank samples, and its next
    /// valid answer revives it.
    Silent,
}

/// What the link knows of one agent.
#[derive(Debug, Clone, Default)]
pub(crate) struct Slot {
    pub(crate) turn: Turn,
    /// It said a valid hello since it was (re)started.
    pub(crate) joined: bool,
    /// Its process is gone (reaped, found dead, killed by the plan, or reported by its bridge).
    pub(crate) dead: bool,
    /// A death its bridge reported ([`Kind::Gone`]) that no failure has been raised for yet.
    pub(crate) gone: bool,
    /// SIGSTOPped by the fault plan: no samples until its planned continue (so that it works
    /// through exactly the backlog its in-process twin does).
    pub(crate) planned_stop: bool,
    /// Why its last hello was refused (protocol or scenario), for the join error.
    pub(crate) refusal: Option<String>,
    /// Drop reasons already said on stderr (a bit per [`DropReason`]).
    pub(crate) said: u32,
    /// Real time: a valid command (this tick's or a late one) arrived in this window.
    pub(crate) arrived: bool,
    /// Real time: its first late command was said on stderr.
    pub(crate) late_said: bool,
    /// Its process opened another MRV's port and was killed: never asked again.
    pub(crate) intruder: bool,
    pub(crate) stats: AgentStats,
}

impl Slot {
    pub(crate) fn waiting(&self) -> bool {
        self.turn == Turn::Waiting
    }

    pub(crate) fn silent(&self) -> bool {
        self.turn == Turn::Silent
    }

    /// Back from silence (or never silent): nothing owed.
    pub(crate) fn end_silence(&mut self) {
        if self.turn == Turn::Silent {
            self.turn = Turn::Idle;
        }
    }
}

/// Slice of a blocking wait, so that reaping and probing happen regularly.
const SLICE: Duration = Duration::from_millis(5);
/// Ticks over which every agent's ports are looked at once ([`ProcessLink::check_ports`]).
pub const SWEEP_TICKS: u32 = 16;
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
    pub dropped: BTreeMap<DropReason, u64>,
    /// Agents refused as duplicates (they said so on the world's wake event).
    pub refused: u64,
    /// Refusal events (id 0) that no refused agent sent: a stranger's notify, said once and
    /// counted here.
    pub stray_refusals: u64,
    pub profile: Option<Profile>,
    revived: Vec<u32>,
    /// Failures found outside an exchange's wait (intruders, strangers, failed real-time
    /// restarts), handed over with the next exchange's.
    found: Vec<Failure>,
    /// `(victim, pid, port)` already said, so that each holder is said once.
    said_ports: std::collections::BTreeSet<(u32, u32, u8)>,
    /// The next agent whose ports [`Self::check_ports`] looks at.
    sweep_next: u32,
    pid_scratch: Vec<u32>,
    /// Real time: restarted agents that have not said hello yet, with their deadline.
    joining: Vec<(u32, Instant)>,
    /// Answers dropped for what they said during this exchange, for [`Failure`]s.
    drops: Vec<(u32, DropReason)>,
    events: Vec<u32>,
    reaped: Vec<(u32, String)>,
    tick_started: Instant,
    /// The tick being exchanged (for the lines on stderr).
    tick: u64,
    last_offer: Instant,
    last_tend: Instant,
    answered_now: usize,
    last_progress: Instant,
    /// The run's barrier page under [`Wake::Barrier`].
    barrier: Option<&'a TickBarrier>,
}

/// How often the run spec is offered to late joiners during the run.
const OFFER_EVERY: Duration = Duration::from_millis(50);

impl<'a> ProcessLink<'a> {
    pub fn new(ports: &'a WorldPorts, sup: &'a mut dyn Supervisor, cfg: LinkConfig, stop: &'a AtomicBool) -> Self {
        let n = cfg.mrvs as usize;
        Self {
            ports,
            sup,
            cfg,
            stop,
            agents: vec![Slot::default(); n],
            dropped: BTreeMap::new(),
            refused: 0,
            stray_refusals: 0,
            profile: None,
            revived: Vec::new(),
            found: Vec::new(),
            said_ports: std::collections::BTreeSet::new(),
            sweep_next: 0,
            pid_scratch: Vec::new(),
            joining: Vec::new(),
            drops: Vec::new(),
            events: Vec::with_capacity(n),
            reaped: Vec::new(),
            tick_started: Instant::now(),
            tick: 0,
            last_offer: Instant::now(),
            last_tend: Instant::now(),
            answered_now: 0,
            last_progress: Instant::now(),
            barrier: None,
        }
    }

    /// Wakes the agents through `barrier` (the run's page, created before the spec went out);
    /// the policy must be [`Wake::Barrier`].
    pub fn with_barrier(mut self, barrier: Option<&'a TickBarrier>) -> Self {
        self.barrier = barrier;
        self
    }

    /// The process figures of agent `id`.
    pub fn stats(&self, id: u32) -> &AgentStats {
        &self.agents[id as usize].stats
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
            max_track_rate: self.cfg.max_track_rate,
        }
    }

    fn drop_reason(&mut self, r: DropReason) {
        *self.dropped.entry(r).or_default() += 1;
    }

    /// Refuses agent `id`'s hello with one line in the log (once per reason). The agent gets
    /// no Stop: a well-behaved agent has refused the run itself on reading the spec, and a
    /// Stop would also end an agent whose next hello is right.
    fn refuse(&mut self, id: u32, pid: u32, why: String) {
        let i = id as usize;
        if self.agents[i].refusal.as_deref() != Some(why.as_str()) {
            tracing::warn!("refused agent {id} (pid {pid}): {why}");
            self.agents[i].refusal = Some(why);
        }
    }

    /// Handles one message from agent `id`'s command service while tick `tick` is open.
    fn handle(&mut self, id: u32, c: &Command, tick: u64, commands: &mut [Command]) {
        let i = id as usize;
        let h = &c.header;
        if h.kind == Kind::Hello as u32 {
            match validate_hello(c, &self.expectation(id, tick), self.cfg.scenario_hash) {
                Ok(()) => {
                    // The hello is its agent's only if its command publisher is: a pid in a
                    // hello is a claim, the publisher's node names the process that opened it.
                    let mut pids = std::mem::take(&mut self.pid_scratch);
                    self.ports.command_writers(id, &mut pids);
                    let writer = pids.first().copied().filter(|&p| p != 0);
                    for &pid in &pids {
                        self.judge(id, Port::Commands, pid);
                    }
                    self.pid_scratch = pids;
                    if let (Some(owner), false) = (self.sup.owner_pid(id), self.sup.is_remote(id))
                        && !writer.is_some_and(|w| ownership::descends_from(w, owner))
                    {
                        let who = writer.map_or("gone".to_string(), |w| format!("pid {w}'s"));
                        self.refuse(
                            id,
                            c.pid,
                            format!(
                                "its command publisher is {who}, not the process the world started for agent {id} (pid {owner})"
                            ),
                        );
                        return;
                    }
                    let pid = match writer {
                        Some(w) if !self.sup.is_remote(id) => {
                            if w != c.pid && self.cfg.announce {
                                tracing::warn!(
                                    "agent {id}: its hello claims pid {}, its command publisher was opened by pid {w}: recorded {w}",
                                    c.pid
                                );
                            }
                            w
                        }
                        // Behind a bridge the publisher is the bridge's; the pid is on its host.
                        _ => c.pid,
                    };
                    self.agents[i].joined = true;
                    self.agents[i].refusal = None;
                    self.agents[i].stats.pid = Some(pid);
                    self.sup.hello(id, pid);
                }
                Err(r) => {
                    self.drop_reason(r);
                    let why = match r {
                        DropReason::WrongProtocol => Some(format!(
                            "it speaks protocol {}, this world speaks protocol {}",
                            h.protocol, self.cfg.protocol
                        )),
                        DropReason::WrongScenario => Some(format!(
                            "its scenario hash is {:016x}, the run's is {:016x}",
                            c.scenario_hash, self.cfg.scenario_hash
                        )),
                        _ => None,
                    };
                    if let Some(why) = why {
                        self.refuse(id, c.pid, why);
                    }
                }
            }
            return;
        }
        if h.kind == Kind::Gone as u32
            && h.run_token == self.cfg.run_token
            && h.sender == id
            && h.protocol == self.cfg.protocol
            && self.sup.is_remote(id)
        {
            if !self.agents[i].dead {
                self.agents[i].dead = true;
                self.agents[i].gone = true;
                self.agents[i].stats.ended = Some("ended on its host (reported by its bridge)".into());
            }
            return;
        }
        match validate_command(c, &self.expectation(id, tick)) {
            Ok(()) if self.agents[i].waiting() => {
                commands[i] = *c;
                self.answered(i);
                self.agents[i].stats.answered += 1;
                if let Some(p) = self.profile.as_mut() {
                    p.command(id, c, monotonic_ns());
                }
            }
            Ok(()) if self.agents[i].silent() => {
                // The answer to a sample sent while its MRV stood frozen: it is back.
                self.agents[i].stats.answered += 1;
                self.agents[i].stats.last_seen = Some(Instant::now());
                self.agents[i].end_silence();
                self.revived.push(id);
            }
            Ok(()) => self.drop_reason(DropReason::StaleTick),
            Err(DropReason::StaleTick) if h.run_token == self.cfg.run_token && h.sender == id => {
                // Late, but is it a command of this agent at all? Only a valid one counts.
                match validate_command(c, &self.expectation(id, h.tick)) {
                    Err(r) => {
                        self.drop_reason(r);
                        if r.is_payload() {
                            self.say_drop(id, tick, c);
                        }
                    }
                    Ok(()) => {
                        self.agents[i].stats.late += 1;
                        self.agents[i].stats.last_seen = Some(Instant::now());
                        if self.cfg.realtime_period.is_some() && !self.agents[i].silent() {
                            // Real time: a robot executes the newest command it has.
                            if h.tick >= commands[i].header.tick {
                                commands[i] = *c;
                                self.agents[i].arrived = true;
                                self.say_late(id, tick, h.tick);
                            }
                        } else {
                            self.drop_reason(DropReason::StaleTick);
                        }
                        if self.agents[i].silent() {
                            self.agents[i].end_silence();
                            self.revived.push(id);
                        }
                    }
                }
            }
            Err(r) if r.is_payload() && self.agents[i].waiting() => {
                // It answered, and what it said is unusable: its MRV holds its last valid command.
                self.answered(i);
                self.agents[i].stats.dropped += 1;
                self.drop_reason(r);
                self.drops.push((id, r));
                self.say_drop(id, tick, c);
            }
            Err(r) => {
                self.drop_reason(r);
                if r.is_payload() && h.sender == id {
                    self.say_drop(id, tick, c);
                }
            }
        }
    }

    /// Agent `i` answered the tick the world waits for (with a valid or a dropped command).
    fn answered(&mut self, i: usize) {
        self.agents[i].turn = Turn::Idle;
        self.answered_now += 1;
        self.last_progress = Instant::now();
        self.agents[i].stats.last_seen = Some(self.last_progress);
        self.agents[i].arrived = true;
    }

    /// The first drop of each reason of agent `id`, on stderr: the field, its value, the tick.
    fn say_drop(&mut self, id: u32, tick: u64, c: &Command) {
        let Some((reason, field)) = drop_detail(c, self.cfg.max_track_rate) else { return };
        let bit = 1u32 << (reason as u32);
        let i = id as usize;
        if !self.cfg.announce || self.agents[i].said & bit != 0 {
            return;
        }
        self.agents[i].said |= bit;
        tracing::warn!(
            "agent {id}: tick {tick} (t = {:.1} s): answer dropped as {} ({field}: {}); its MRV holds its last valid command (first {} drop of this agent; all are counted in summary.json)",
            tick as f64 * self.cfg.dt,
            reason.name(),
            reason.rule(),
            reason.name()
        );
    }

    /// The first late command applied in real time, on stderr.
    fn say_late(&mut self, id: u32, tick: u64, answered: u64) {
        let age = tick.saturating_sub(answered);
        let i = id as usize;
        if !self.cfg.announce || self.agents[i].late_said || age < u64::from(self.cfg.late_warn_ticks) {
            return;
        }
        self.agents[i].late_said = true;
        tracing::warn!(
            "agent {id}: tick {tick} (t = {:.1} s): late: its newest command answers tick {answered} ({age} tick{} old); the world applies the newest command it has (ages are in summary.json)",
            tick as f64 * self.cfg.dt,
            if age == 1 { "" } else { "s" }
        );
    }

    /// Real time: takes the hellos of restarted agents; one that joined is back (its MRV moves
    /// again, `revived`), one that ended or missed its deadline is a failed restart.
    fn tend_joining(&mut self, tick: u64) -> Result<(), LinkError> {
        if self.joining.is_empty() {
            return Ok(());
        }
        let mut scratch = vec![Command::default(); self.cfg.mrvs as usize];
        let now = Instant::now();
        let mut k = 0;
        while k < self.joining.len() {
            let (id, deadline) = self.joining[k];
            let i = id as usize;
            self.drain(id, tick, &mut scratch)?;
            let failed = if self.agents[i].joined {
                self.revived.push(id);
                None
            } else if self.agents[i].dead {
                Some(("exit", "it ended before it joined"))
            } else if now > deadline {
                let _ = self.sup.apply(id, FaultAction::Kill);
                self.agents[i].dead = true;
                Some(("join_timeout", "no hello within faults.restart_join_s"))
            } else {
                k += 1;
                continue;
            };
            self.joining.swap_remove(k);
            if let Some((cause, why)) = failed {
                tracing::warn!(
                    "agent {id}: tick {tick}: the restarted agent did not join ({why}); its MRV stays frozen"
                );
                self.agents[i].stats.ended = Some(format!("restart failed: {why}"));
                self.found.push(Failure {
                    id,
                    kind: FailureKind::RestartFailed(cause),
                    detected_by: cause,
                    latency: Duration::ZERO,
                });
            }
        }
        Ok(())
    }

    /// Looks at who holds agent `id`'s ports: its sensors' subscribers and its command
    /// publisher must be its own process (or a descendant). Another agent's process is killed
    /// and its MRV frozen (`intruder`); a process of no agent is said and counted (`stranger`).
    fn check_ports(&mut self, id: u32) {
        let mut pids = std::mem::take(&mut self.pid_scratch);
        for port in [Port::Sensors, Port::Commands] {
            match port {
                Port::Sensors => self.ports.sensor_readers(id, &mut pids),
                Port::Commands => self.ports.command_writers(id, &mut pids),
            }
            for &pid in &pids {
                self.judge(id, port, pid);
            }
        }
        self.pid_scratch = pids;
    }

    /// Process `pid` holds `port` of agent `victim`: fine if it is `victim`'s own.
    fn judge(&mut self, victim: u32, port: Port, pid: u32) {
        if pid == 0 || pid == std::process::id() {
            return;
        }
        let owner = self.sup.owner_pid(victim);
        if owner.is_some_and(|o| ownership::descends_from(pid, o)) {
            return;
        }
        let intruder = ownership::lineage(pid).find_map(|p| self.sup.agent_with_pid(p)).filter(|&j| j != victim);
        if intruder.is_none() && owner.is_none() {
            // Nobody to compare with: an agent started by hand before its hello, or behind a bridge.
            return;
        }
        if !self.said_ports.insert((victim, pid, port as u8)) {
            return;
        }
        let what = match port {
            Port::Sensors => "sensors",
            Port::Commands => "command publisher",
        };
        let (tick, t) = (self.tick, self.tick as f64 * self.cfg.dt);
        let kind = match intruder {
            Some(j) => {
                let killed = self.sup.kill_intruder(j, pid);
                let slot = &mut self.agents[j as usize];
                slot.intruder = true;
                slot.turn = Turn::Idle;
                if killed {
                    slot.dead = true;
                    slot.stats.ended = Some("signal 9 (intruder)".into());
                }
                tracing::warn!(
                    "agent {j} (pid {pid}): tick {tick} (t = {t:.1} s): opened agent {victim}'s {what}, and an agent may open only its own MRV's ports: {}its MRV stands frozen for the rest of the run (intruder)",
                    if killed { "killed; " } else { "" }
                );
                Failure {
                    id: j,
                    kind: FailureKind::Intruder { victim, port },
                    detected_by: "port-owner",
                    latency: Duration::ZERO,
                }
            }
            None => {
                tracing::warn!(
                    "agent {victim}: tick {tick} (t = {t:.1} s): pid {pid}, no agent of this run, holds its {what}; the world cannot stop a process it did not start (stranger, docs/faults.md)"
                );
                Failure {
                    id: victim,
                    kind: FailureKind::Stranger { port, pid },
                    detected_by: "port-owner",
                    latency: Duration::ZERO,
                }
            }
        };
        self.found.push(kind);
    }

    /// Moves the drops of this exchange into `failures`.
    pub(crate) fn take_drops(&mut self, failures: &mut Vec<Failure>) {
        failures.append(&mut self.found);
        for (id, r) in self.drops.drain(..) {
            failures.push(Failure {
                id,
                kind: FailureKind::Dropped(r),
                detected_by: r.name(),
                latency: Duration::ZERO,
            });
        }
    }

    pub(crate) fn drain(&mut self, id: u32, tick: u64, commands: &mut [Command]) -> Result<(), LinkError> {
        let mut got: Vec<Command> = Vec::new();
        self.ports.receive_commands(id, |c| got.push(*c))?;
        for c in &got {
            self.handle(id, c, tick, commands);
        }
        Ok(())
    }

    /// Waits for one slice; collects from the agents that signalled. Only those are drained:
    /// draining every waiting agent on any wake-up made a lockstep tick O(N²) (N = 1,024: about
    /// a million empty receives per tick). A quiet slice is followed by a full sweep in
    /// [`Self::gather`], so a lost or coalesced wake-up costs one slice, never an answer.
    pub(crate) fn wait_once(
        &mut self,
        timeout: Duration,
        tick: u64,
        commands: &mut [Command],
    ) -> Result<bool, LinkError> {
        self.events.clear();
        let mut refusals = 0u64;
        let events = &mut self.events;
        self.ports.wait(timeout, |e| {
            if e.as_value() == EVENT_REFUSED {
                refusals += 1;
            } else if let Some(id) = mrv_of(e) {
                events.push(id);
            }
        })?;
        if refusals > 0 {
            if self.sup.refusal_is_real() {
                self.refused += refusals;
            } else {
                if self.stray_refusals == 0 && self.cfg.announce {
                    tracing::warn!(
                        "a refusal event (id 0) came from a process that is no refused agent; not counted as a refusal (the closing line counts any more)"
                    );
                }
                self.stray_refusals += refusals;
            }
        }
        let woke = !self.events.is_empty();
        let mut ids = std::mem::take(&mut self.events);
        ids.sort_unstable();
        ids.dedup();
        for &id in &ids {
            if id < self.cfg.mrvs {
                self.drain(id, tick, commands)?;
            }
        }
        self.events = ids;
        Ok(woke)
    }

    /// Waits until every agent in `ids` has said hello. Hellos are taken from the agents whose
    /// wake events fire; a full sweep (and the check for agents that died early) runs every
    /// 50 ms, so joining stays O(N) for a thousand agents.
    pub fn join(&mut self, ids: &[u32]) -> Result<(), LinkError> {
        self.join_within(ids, self.cfg.join_timeout)
    }

    /// [`Self::join`] with a deadline of its own (a restart's, `faults.restart_join_s`).
    fn join_within(&mut self, ids: &[u32], timeout: Duration) -> Result<(), LinkError> {
        let started = Instant::now();
        let mut scratch = vec![Command::default(); self.cfg.mrvs as usize];
        let mut last_sweep = Instant::now();
        loop {
            self.ports.offer_spec();
            self.wait_once(SLICE, 0, &mut scratch)?;
            if last_sweep.elapsed() < Duration::from_millis(50) {
                continue;
            }
            last_sweep = Instant::now();
            for &id in ids {
                if !self.agents[id as usize].joined {
                    self.drain(id, 0, &mut scratch)?;
                }
            }
            if ids.iter().all(|&id| self.agents[id as usize].joined) {
                return Ok(());
            }
            self.reaped.clear();
            self.sup.reap(&mut self.reaped);
            if let Some((id, how)) =
                self.reaped.iter().find(|(id, _)| ids.contains(id) && !self.agents[*id as usize].joined)
            {
                return Err(LinkError::Agents(match &self.agents[*id as usize].refusal {
                    Some(why) => format!("agent {id} was refused ({why}) and ended ({how})"),
                    None => format!("agent {id} ended ({how}) before it joined the run; its message is above"),
                }));
            }
            if self.stop.load(Ordering::Relaxed) {
                return Err(LinkError::Interrupted("agents were joining"));
            }
            if started.elapsed() > timeout {
                let missing: Vec<u32> = ids.iter().copied().filter(|&id| !self.agents[id as usize].joined).collect();
                let refused: Vec<String> = missing
                    .iter()
                    .filter_map(|&id| self.agents[id as usize].refusal.as_ref().map(|why| format!("agent {id}: {why}")))
                    .collect();
                let why =
                    if refused.is_empty() { String::new() } else { format!(" (refused: {})", refused.join("; ")) };
                return Err(LinkError::Agents(format!(
                    "agents {missing:?} did not join within {} s{why}",
                    timeout.as_secs_f64()
                )));
            }
        }
    }

    /// Publishes tick `tick`'s samples to `to` (stamped with run token, protocol and send time).
    pub fn publish(&mut self, tick: u64, to: &[u32], samples: &[SensorSample]) -> Result<(), LinkError> {
        self.tick_started = Instant::now();
        self.tick = tick;
        if self.last_offer.elapsed() > OFFER_EVERY {
            // Agents that come late (a restart by hand, a duplicate to be refused) need the spec.
            self.last_offer = self.tick_started;
            self.ports.offer_spec();
        }
        if self.last_tend.elapsed() > Duration::from_millis(100) {
            self.last_tend = self.tick_started;
            self.sup.tend();
        }
        self.tend_joining(tick)?;
        // Every agent's ports are looked at once per SWEEP_TICKS ticks, a window of them per tick.
        let n = self.cfg.mrvs;
        for _ in 0..n.div_ceil(SWEEP_TICKS) {
            let id = self.sweep_next;
            self.sweep_next = (id + 1) % n;
            self.check_ports(id);
        }
        if let Some(p) = self.profile.as_mut() {
            p.tick_start(monotonic_ns());
        }
        if let Some(b) = self.barrier {
            b.expect(u32::try_from(to.len()).unwrap_or(u32::MAX));
        }
        let wake_after = if !self.cfg.wake.polls() && self.cfg.realtime_period.is_none() && self.barrier.is_none() {
            ipc::WORLD_ID
        } else {
            ipc::NO_WAKE
        };
        for &id in to {
            if self.agents[id as usize].intruder {
                // Killed this tick: the world freezes its MRV once it hears of it.
                continue;
            }
            let s = self.stamped(samples[id as usize], id, tick, wake_after);
            if let Some(p) = self.profile.as_mut() {
                p.sent(id, s.header.sent_ns);
            }
            self.ports.publish_sensors(id, &s)?;
            self.agents[id as usize].turn = Turn::Waiting;
        }
        // An agent whose MRV stands frozen because it fell silent still gets a sample each tick
        // (nothing sensed: the MRV does not move), so that one that skipped a tick can answer
        // and come back; one stopped by the plan or dead gets none.
        let wake_blank = self.agents_may_block();
        for id in 0..self.cfg.mrvs {
            let i = id as usize;
            if self.agents[i].silent() && self.agents[i].joined && !self.agents[i].planned_stop && !self.agents[i].dead
            {
                let blank = SensorSample::blank(tick as f64 * self.cfg.dt);
                let s = self.stamped(blank, id, tick, wake_after);
                self.ports.publish_sensors(id, &s)?;
                if wake_blank {
                    self.ports.wake(id)?;
                }
            }
        }
        // Only now, with every sample in place, wake them (measured faster than waking each as
        // its sample goes out).
        if let Some(b) = self.barrier {
            b.wake_all();
        } else if self.agents_may_block() {
            for &id in to {
                self.ports.wake(id)?;
            }
        }
        self.answered_now = 0;
        self.last_progress = Instant::now();
        Ok(())
    }

    /// Sample `s` of tick `tick` addressed to agent `id`, stamped with the run's token, protocol
    /// and the send time.
    fn stamped(&self, mut s: SensorSample, id: u32, tick: u64, wake_after: u32) -> SensorSample {
        s.header.run_token = self.cfg.run_token;
        s.header.protocol = self.cfg.protocol;
        s.header.tick = tick;
        s.header.sent_ns = monotonic_ns();
        s.wake_after = wake_after;
        s.recipient = id;
        s
    }

    /// Whether agents may be blocked when a tick's samples go out, so must be woken. Polling
    /// agents are not (the stall timer wakes one that blocked), except in real time with ticks
    /// longer than their poll budget: then they have all blocked by the next tick.
    fn agents_may_block(&self) -> bool {
        if self.barrier.is_some() {
            // The release wakes them all.
            return false;
        }
        if !self.cfg.wake.polls() {
            return true;
        }
        match (self.cfg.realtime_period, self.cfg.wake.poll_budget()) {
            (Some(period), Some(budget)) => period >= budget,
            _ => false,
        }
    }

    /// Tells every live agent that the run is over.
    pub fn stop_all(&mut self) {
        for id in 0..self.cfg.mrvs {
            if self.agents[id as usize].joined && !self.agents[id as usize].dead {
                let s = SensorSample::stop(id, self.cfg.run_token, self.cfg.protocol);
                let _ = self.ports.send_sensors(id, &s);
            }
        }
        if let Some(b) = self.barrier {
            b.wake_all();
        }
    }

    /// No answer for [`STALL`]: wake every agent still waiting (it may have blocked).
    pub(crate) fn unstall(&mut self) -> Result<(), LinkError> {
        if self.last_progress.elapsed() < STALL {
            return Ok(());
        }
        // Under the barrier nobody can sleep through a tick (the futex wait compares the tick
        // word), and a wake-up here would rouse every agent that already answered: at N = 1,024
        // with 60 ms ticks that was a dozen needless wake-ups of a thousand processes per tick.
        if self.barrier.is_none() {
            for id in 0..self.cfg.mrvs {
                if self.agents[id as usize].waiting() && !self.agents[id as usize].dead {
                    self.ports.wake(id)?;
                }
            }
        }
        self.last_progress = Instant::now();
        Ok(())
    }

    /// Notes deaths (`reap` reports each once) and fails every waiting agent that is dead.
    pub(crate) fn check_deaths(&mut self, failures: &mut Vec<Failure>) {
        self.reaped.clear();
        self.sup.reap(&mut self.reaped);
        let reaped = std::mem::take(&mut self.reaped);
        for (id, how) in &reaped {
            let i = *id as usize;
            if i < self.agents.len() {
                self.agents[i].dead = true;
                self.agents[i].stats.ended = Some(how.clone());
            }
        }
        self.reaped = reaped;
        for i in 0..self.agents.len() {
            if self.agents[i].waiting() && self.agents[i].dead {
                self.agents[i].turn = Turn::Idle;
                let by = if std::mem::take(&mut self.agents[i].gone) { "bridge" } else { self.sup.detector() };
                self.say_died(i as u32, by);
                failures.push(self.failure(i as u32, FailureKind::Died, by));
            }
        }
    }

    /// An unplanned death, on stderr, with how the process ended.
    fn say_died(&self, id: u32, by: &str) {
        if !self.cfg.announce {
            return;
        }
        let how = self.agents[id as usize].stats.ended.as_deref().unwrap_or("its process is gone");
        tracing::warn!(
            "agent {id}: tick {} (t = {:.1} s): died: {how} (detected by {by}); its MRV stands frozen where it is",
            self.tick,
            self.tick as f64 * self.cfg.dt
        );
    }

    fn failure(&self, id: u32, kind: FailureKind, by: &'static str) -> Failure {
        let since = self.agents[id as usize].stats.last_seen.unwrap_or(self.tick_started);
        Failure { id, kind, detected_by: by, latency: since.elapsed() }
    }

    /// The next wait's length under an event policy: a slice once the poll budget is spent;
    /// before, zero, after a look at every waiting agent when nobody notifies.
    fn polling_budget(
        &mut self,
        deadline: Instant,
        to: &[u32],
        tick: u64,
        commands: &mut [Command],
    ) -> Result<Duration, LinkError> {
        let polling_phase = self.cfg.wake.poll_budget().is_none_or(|b| self.tick_started.elapsed() < b);
        if !polling_phase {
            return Ok(SLICE.min(deadline.saturating_duration_since(Instant::now()).max(Duration::from_micros(100))));
        }
        if self.cfg.wake.polls() {
            // Nobody notifies: look at every waiting agent, then let them have the core.
            for &id in to {
                if self.agents[id as usize].waiting() {
                    self.drain(id, tick, commands)?;
                }
            }
            if matches!(self.cfg.wake, Wake::Yield(_)) {
                std::thread::yield_now();
            }
        }
        // Hybrid's spin phase and the polling policies: look at the events without blocking.
        Ok(Duration::ZERO)
    }

    /// Waits for the answers of tick `tick` (lockstep).
    fn gather(
        &mut self,
        tick: u64,
        to: &[u32],
        commands: &mut [Command],
        failures: &mut Vec<Failure>,
    ) -> Result<(), LinkError> {
        let deadline = self.tick_started + self.cfg.deadline;
        let mut remaining = to.iter().filter(|&&id| self.agents[id as usize].waiting()).count();
        let mut last_probe = Instant::now();
        // The countdown reached zero with an answer still missing (a late answer of an earlier
        // tick counted down): from then on this tick waits in short sleeps, not on the page.
        let mut hinted = false;
        while remaining > 0 {
            let budget = if let Some(b) = self.barrier {
                let left = deadline.saturating_duration_since(Instant::now()).max(Duration::from_micros(100));
                let all = if hinted {
                    std::thread::sleep(Duration::from_millis(1).min(left));
                    false
                } else {
                    let poll =
                        self.cfg.wake.poll_budget().unwrap_or_default().saturating_sub(self.tick_started.elapsed());
                    b.wait_answers(SLICE.min(left), poll)
                };
                hinted |= all;
                // The countdown is only a hint: collect from every agent still waiting, and
                // treat a slice that ended without it as a quiet one (deaths, probes, deadline).
                for &id in to {
                    if self.agents[id as usize].waiting() {
                        self.drain(id, tick, commands)?;
                    }
                }
                // Refusals still come on the world's event (a duplicate agent says so there).
                self.wait_once(Duration::ZERO, tick, commands)?;
                if all { Duration::ZERO } else { SLICE }
            } else {
                self.polling_budget(deadline, to, tick, commands)?
            };
            let woke = if self.barrier.is_some() { budget.is_zero() } else { self.wait_once(budget, tick, commands)? };
            if !woke {
                self.unstall()?;
            }
            if !woke && !budget.is_zero() {
                // A slice without wake-ups: look at every waiting agent once (robust to a
                // coalesced or lost wake-up), then check for deaths.
                for &id in to {
                    if self.agents[id as usize].waiting() {
                        self.drain(id, tick, commands)?;
                    }
                }
                self.check_deaths(failures);
                if self.last_offer.elapsed() > OFFER_EVERY {
                    // A long wait must not starve late joiners of the spec.
                    self.last_offer = Instant::now();
                    self.ports.offer_spec();
                }
                if last_probe.elapsed() > Duration::from_millis(20) {
                    last_probe = Instant::now();
                    for &id in to {
                        if self.agents[id as usize].waiting() && self.sup.probe(id) == Some(false) {
                            self.agents[id as usize].turn = Turn::Idle;
                            self.agents[id as usize].dead = true;
                            self.say_died(id, "dead-node");
                            failures.push(self.failure(id, FailureKind::Died, "dead-node"));
                        }
                    }
                }
            }
            remaining = to.iter().filter(|&&id| self.agents[id as usize].waiting()).count();
            if remaining > 0 && Instant::now() >= deadline {
                for &id in to {
                    if self.agents[id as usize].waiting() {
                        self.agents[id as usize].turn = Turn::Silent;
                        failures.push(self.failure(id, FailureKind::Silent, "deadline"));
                    }
                }
                remaining = 0;
            }
            if self.stop.load(Ordering::Relaxed) {
                break;
            }
        }
        Ok(())
    }

    /// Drains the agents marked silent (lockstep deadline or real-time silence): one that
    /// answers again, even with a stale tick, is revived. Run before every tick's publish,
    /// because nobody wakes the world for them when the agents poll or in real time.
    pub fn drain_silent(&mut self, tick: u64, commands: &mut [Command]) -> Result<(), LinkError> {
        for id in 0..self.cfg.mrvs {
            if self.agents[id as usize].silent() {
                self.drain(id, tick, commands)?;
            }
        }
        Ok(())
    }
}

impl AgentLink for ProcessLink<'_> {
    fn exchange(
        &mut self,
        tick: u64,
        to: &[u32],
        samples: &[SensorSample],
        commands: &mut [Command],
        failures: &mut Vec<Failure>,
    ) -> Result<(), LinkError> {
        self.drain_silent(tick, commands)?;
        self.publish(tick, to, samples)?;
        self.gather(tick, to, commands, failures)?;
        self.take_drops(failures);
        if let Some(p) = self.profile.as_mut() {
            p.gathered(monotonic_ns());
        }
        Ok(())
    }

    fn inject(&mut self, action: FaultAction, id: u32, tick: u64) -> Result<Option<Duration>, LinkError> {
        let i = id as usize;
        if self.sup.is_remote(id) {
            // The bridge carries the order to the agent's host, which carries it out.
            let order = action.order().sample(id, tick, self.cfg.run_token, self.cfg.protocol);
            self.ports.send_sensors(id, &order)?;
        }
        if action == FaultAction::Restart {
            // Whoever took the dead agent's ports meanwhile is found (and, if it is an agent,
            // killed) before the new process needs them.
            self.check_ports(id);
        }
        let latency = match (action, self.sup.apply(id, action)) {
            (_, Ok(l)) => l,
            (FaultAction::Restart, Err(e)) => {
                // One agent that cannot come back must not end everybody's run: its MRV stays
                // frozen, and the failure is reported with its cause.
                tracing::warn!("agent {id}: tick {tick}: the planned restart failed ({e}); its MRV stays frozen");
                self.agents[i].stats.ended = Some(format!("restart failed: {e}"));
                return Err(LinkError::RestartFailed { cause: "spawn", detail: e.to_string() });
            }
            (_, Err(e)) => return Err(e),
        };
        self.agents[i].planned_stop = action == FaultAction::Stop;
        match action {
            FaultAction::Kill => {
                self.agents[i].dead = true;
                self.agents[i].stats.ended = Some("signal 9 (planned)".into());
            }
            FaultAction::Stop => {}
            FaultAction::Continue => self.agents[i].end_silence(),
            FaultAction::Restart => {
                self.agents[i].dead = false;
                self.agents[i].gone = false;
                self.agents[i].joined = false;
                self.agents[i].end_silence();
                self.agents[i].stats.restarts += 1;
                self.agents[i].stats.ended = None;
                self.agents[i].stats.last_seen = None;
                if self.cfg.realtime_period.is_some() {
                    // Real time does not wait: the MRV stays frozen until the hello (see
                    // `tend_joining`), and every other MRV's ticks go on meanwhile.
                    self.joining.push((id, Instant::now() + self.cfg.restart_join_timeout));
                    return Ok(latency);
                }
                if let Err(e) = self.join_within(&[id], self.cfg.restart_join_timeout) {
                    if matches!(e, LinkError::Interrupted(_)) {
                        return Err(e);
                    }
                    tracing::warn!(
                        "agent {id}: tick {tick}: the restarted agent did not join ({e}); its MRV stays frozen"
                    );
                    self.agents[i].stats.ended = Some(format!("restart failed: {e}"));
                    self.agents[i].dead = true;
                    // The process may still be starting: it is not to join later unasked.
                    let _ = self.sup.apply(id, FaultAction::Kill);
                    // `join` returns as soon as it reaps the agent; otherwise its deadline ended it.
                    let ended = self.reaped.iter().any(|(r, _)| *r == id);
                    let cause = if ended { "exit" } else { "join_timeout" };
                    return Err(LinkError::RestartFailed { cause, detail: e.to_string() });
                }
            }
        }
        Ok(latency)
    }

    fn retire(&mut self, id: u32, in_row: u32, tick: u64) {
        // Not silent: it gets no samples and is never revived.
        self.agents[id as usize].turn = Turn::Idle;
        if self.cfg.announce {
            tracing::warn!(
                "agent {id}: tick {tick} (t = {:.1} s): frozen for the rest of the run: {in_row} dropped or held answers in a row (faults.max_consecutive_drops)",
                tick as f64 * self.cfg.dt
            );
        }
    }

    fn revived(&mut self, out: &mut Vec<u32>) {
        out.append(&mut self.revived);
    }

    fn joins_later(&self, id: u32) -> bool {
        self.joining.iter().any(|&(j, _)| j == id)
    }

    fn interrupted(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}
