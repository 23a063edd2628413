//! The agent process loop: wait for a sensor sample, call the agent's step on it in place (the
//! sample is read straight from shared memory), publish the command, repeat. No math here.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ipc::clock::monotonic_ns;
use ipc::{AgentPorts, Command, Header, Kind, TickBarrier, TransportError, Wake};

use ipc::{Inbox, SensorSample};

/// What the loop calls once per tick: the built-in agent ([`agents::Agent`]) or a controller
/// library's ([`native::NativeAgent`]).
pub trait AgentStep {
    fn id(&self) -> u32;
    /// The tick's command for this sample and, when messages are on and arrived, this inbox.
    fn step(&mut self, s: &SensorSample, inbox: Option<&Inbox>) -> Command;
    /// Values and modes of the agent's own, declared before its hello (none for the report's).
    fn declared(&self) -> Option<&ipc::Declared> {
        None
    }
}

impl AgentStep for agents::Agent {
    fn id(&self) -> u32 {
        agents::Agent::id(self)
    }
    #[inline]
    fn step(&mut self, s: &SensorSample, inbox: Option<&Inbox>) -> Command {
        self.tick_with(s, inbox)
    }
}

impl AgentStep for native::NativeAgent {
    fn id(&self) -> u32 {
        native::NativeAgent::id(self)
    }
    #[inline]
    fn step(&mut self, s: &SensorSample, inbox: Option<&Inbox>) -> Command {
        self.tick_with(s, inbox)
    }
    fn declared(&self) -> Option<&ipc::Declared> {
        native::NativeAgent::declared(self)
    }
}

/// Constant settings of the loop.
#[derive(Debug, Clone, Copy)]
pub struct LoopConfig {
    pub run_token: u64,
    pub protocol: u32,
    pub scenario_hash: u64,
    pub world_pid: u32,
    /// The world spawned this agent: when it dies the kernel re-parents the agent (before it
    /// sends `PR_SET_PDEATHSIG`), which is the surest sign.
    pub world_is_parent: bool,
    /// The resolved policy (never [`Wake::Auto`], which is read as `Block`).
    pub wake: Wake,
    /// How often a blocked agent checks that the world is alive.
    pub liveness_every: Duration,
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// The world sent Stop: the run is over.
    Stopped,
    /// The world sent Next: this run is over and another follows on the same ports.
    Next,
    /// The world process is gone.
    WorldGone,
    /// SIGINT or SIGTERM.
    Signalled,
}

/// Counters of one agent process.
#[derive(Debug, Clone, Copy, Default)]
pub struct LoopStats {
    pub ticks: u64,
    /// Samples of another run or protocol, or repeated ticks: ignored.
    pub ignored: u64,
}

/// Whether the world process still runs. A SIGKILLed world stays a zombie until its parent
/// reaps it and `kill(pid, 0)` still succeeds on a zombie, so the process state is read too; an
/// agent spawned by the world also sees it gone when it has been re-parented.
/// After a SIGTERM: is the world still alive, i.e. was the signal somebody's, not the kernel's
/// for the world's death? `PR_SET_PDEATHSIG` fires when the world's *thread* that spawned this
/// agent exits, and a killed world's other threads may outlive it by a moment, this agent
/// re-parented to one of them: so the world is given up to 100 ms to be gone before the signal
/// is taken as a plain SIGTERM (143 instead of 3, which a loaded machine showed in 3 of 10
/// kills).
fn world_outlives_signal(cfg: &LoopConfig) -> bool {
    let t = Instant::now();
    while world_alive(cfg.world_pid, cfg.world_is_parent) {
        if t.elapsed() > Duration::from_millis(100) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    false
}

fn world_alive(pid: u32, is_parent: bool) -> bool {
    use nix::sys::signal::kill;
    use nix::unistd::Pid;
    if is_parent {
        // The kernel re-parents the children of a process as it exits, before it is a zombie:
        // the parent is the whole answer (and costs no /proc read, which a thousand agents
        // made ten thousand times a second).
        return nix::unistd::getppid().as_raw() as u32 == pid;
    }
    if matches!(kill(Pid::from_raw(pid as i32), None), Err(nix::errno::Errno::ESRCH)) {
        return false;
    }
    if let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        && let Some(state) = stat.rsplit(')').next().and_then(|rest| rest.split_whitespace().next())
        && (state == "Z" || state == "X")
    {
        return false;
    }
    true
}

/// One MRV this process answers for: its ports and its agent (a process hosts one, or several
/// with `--agents-per-process`).
pub struct Seat<'p, A> {
    pub ports: &'p AgentPorts,
    pub agent: A,
}

/// Announces the agents and runs until Stop (or Next), the world's death or a signal.
/// `barrier` is the run's barrier page when the policy is [`Wake::Barrier`] (then the agents
/// wait on it, never on their wake events, and count their answers down on it). Several seats
/// wake together: one wait for all of them, then every sample that came is answered.
pub fn run<A: AgentStep>(
    seats: &mut [Seat<'_, A>],
    cfg: &LoopConfig,
    barrier: Option<&TickBarrier>,
    stop: &AtomicBool,
) -> Result<(Exit, LoopStats), TransportError> {
    for seat in seats.iter() {
        send_hello(seat.ports, seat.agent.id(), seat.agent.declared(), cfg)?;
    }
    let mut at: Vec<Progress> = seats
        .iter()
        .map(|seat| Progress {
            stats: LoopStats::default(),
            last_tick: None,
            last_answer: Instant::now(),
            inbox: seat.ports.has_inbox().then(|| Box::new(ipc::Inbox::default())),
        })
        .collect();
    let mut ended: Vec<Option<Exit>> = vec![None; seats.len()];
    let ports: Vec<&AgentPorts> = seats.iter().map(|s| s.ports).collect();
    let total = |at: &[Progress]| {
        at.iter().fold(LoopStats::default(), |a, p| LoopStats {
            ticks: a.ticks + p.stats.ticks,
            ignored: a.ignored + p.stats.ignored,
        })
    };
    let mut last_check = Instant::now();
    loop {
        // Read before looking for a sample: a wake-up in between moves it, so the wait below
        // returns at once instead of sleeping through the tick.
        let tick_word = barrier.map(TickBarrier::tick_word);
        for ((seat, at), end) in seats.iter_mut().zip(at.iter_mut()).zip(ended.iter_mut()) {
            if end.is_none() {
                *end = answer_backlog(seat.ports, &mut seat.agent, cfg, barrier, at)?;
            }
        }
        if ended.iter().all(Option::is_some) {
            // The world ends every seat of a process alike; were it not so, Stop wins.
            let e =
                if ended.contains(&Some(Exit::Stopped)) { Exit::Stopped } else { ended[0].unwrap_or(Exit::Stopped) };
            return Ok((e, total(&at)));
        }
        if stop.load(Ordering::Relaxed) {
            let e = if world_outlives_signal(cfg) { Exit::Signalled } else { Exit::WorldGone };
            return Ok((e, total(&at)));
        }
        if last_check.elapsed() >= cfg.liveness_every {
            last_check = Instant::now();
            if !world_alive(cfg.world_pid, cfg.world_is_parent) {
                return Ok((Exit::WorldGone, total(&at)));
            }
        }
        wait_for_sample(&ports, cfg, barrier, tick_word, &at, stop)?;
    }
}

/// Where the loop stands between two waits.
struct Progress {
    stats: LoopStats,
    /// The newest tick answered (older samples are ignored).
    last_tick: Option<u64>,
    last_answer: Instant,
    /// The inbox read beside each sample (`comms`), when the agent has one.
    inbox: Option<Box<ipc::Inbox>>,
}

/// The agent's hello: its pid and the scenario it read, stamped with the run's token; an agent
/// that declares values or modes of its own sends its declaration just before it.
fn send_hello(
    ports: &AgentPorts,
    id: u32,
    declared: Option<&ipc::Declared>,
    cfg: &LoopConfig,
) -> Result<(), TransportError> {
    let mut flags = ipc::header_flags::SERVES_RUNS;
    if let Some(d) = declared {
        let header = Header { run_token: cfg.run_token, protocol: cfg.protocol, sender: id, ..Header::default() };
        // Unannounced: the hello's wake-up reads both.
        ports.send_then_wake(&d.to_wire(header).as_command(), ipc::NO_WAKE)?;
        flags |= ipc::header_flags::DECLARES;
    }
    let hello = Command {
        header: Header {
            run_token: cfg.run_token,
            protocol: cfg.protocol,
            flags,
            tick: 0,
            sender: id,
            kind: Kind::Hello as u32,
            sent_ns: monotonic_ns(),
        },
        pid: std::process::id(),
        scenario_hash: cfg.scenario_hash,
        ..Command::default()
    };
    ports.send(&hello)
}

/// Answers every waiting sample in order (a stopped agent has a backlog); `Some` once the
/// world said Stop or Next.
fn answer_backlog<A: AgentStep>(
    ports: &AgentPorts,
    agent: &mut A,
    cfg: &LoopConfig,
    barrier: Option<&TickBarrier>,
    at: &mut Progress,
) -> Result<Option<Exit>, TransportError> {
    let last_tick = &mut at.last_tick;
    let inbox = &mut at.inbox;
    while let Some(outcome) = ports.receive(|s| {
        let received_ns = monotonic_ns();
        let h = &s.header;
        if h.run_token != cfg.run_token || h.protocol != cfg.protocol {
            return Err(());
        }
        if h.kind == Kind::Stop as u32 {
            return Ok(Err(Exit::Stopped));
        }
        if h.kind == Kind::Next as u32 {
            return Ok(Err(Exit::Next));
        }
        if h.kind != Kind::Sensors as u32 || last_tick.is_some_and(|t| h.tick <= t) {
            return Err(());
        }
        let mut cmd = match inbox.as_deref_mut() {
            // A receive error on the inbox is a missing inbox: the agent hears no messages this
            // tick, as when a backlog overwrote it.
            Some(buf) => {
                let got = ports.inbox_for(h.tick, buf).unwrap_or(false);
                agent.step(s, got.then_some(&*buf))
            }
            None => agent.step(s, None),
        };
        cmd.header.run_token = cfg.run_token;
        cmd.header.protocol = cfg.protocol;
        cmd.received_ns = received_ns;
        Ok(Ok((cmd, s.wake_after)))
    })? {
        match outcome {
            Ok(Ok((mut cmd, next))) => {
                *last_tick = Some(cmd.header.tick);
                cmd.header.sent_ns = monotonic_ns();
                ports.send_then_wake(&cmd, next)?;
                if let Some(b) = barrier {
                    b.answered_as(ports.id);
                    at.last_answer = Instant::now();
                }
                at.stats.ticks += 1;
            }
            Ok(Err(end)) => return Ok(Some(end)),
            Err(()) => at.stats.ignored += 1,
        }
    }
    Ok(None)
}

/// Waits for the next sample as the wake-up policy says. The wake-ups of the samples just
/// handled are drained, then the agent looks again before blocking: a sample that arrived in
/// between is seen here, so no tick is missed. Until the first sample every agent blocks: a
/// thousand agents polling while the world still spawns the rest starved it (measured: 1,024
/// agents joined in 5.2 s instead of 2.7 s).
fn wait_for_sample(
    ports: &[&AgentPorts],
    cfg: &LoopConfig,
    barrier: Option<&TickBarrier>,
    tick_word: Option<u32>,
    at: &[Progress],
    stop: &AtomicBool,
) -> Result<(), TransportError> {
    let has_sample = || ports.iter().any(|p| p.has_sample());
    let started = at.iter().any(|a| a.last_tick.is_some());
    if let (Some(b), Some(seen)) = (barrier, tick_word) {
        if !has_sample() {
            // Poll the page only once the run ticks, and for the budget since the last
            // answer (an agent whose world is slow sleeps, it does not poll every wait).
            let last_answer = at.iter().map(|a| a.last_answer).max().unwrap_or_else(Instant::now);
            let poll = match started {
                true => cfg.wake.poll_budget().unwrap_or_default().saturating_sub(last_answer.elapsed()),
                false => Duration::ZERO,
            };
            b.wait_tick(seen, cfg.liveness_every, poll);
        }
        return Ok(());
    }
    let drain = || ports.iter().for_each(|p| p.drain_wakeups());
    let block = |timeout: Duration| match ports {
        [one] => one.wait(timeout),
        many => ipc::ports::wait_any(many, timeout),
    };
    let wake = if started { cfg.wake } else { Wake::Block };
    match wake {
        Wake::Spin => std::hint::spin_loop(),
        // Without its page an agent cannot wait on it; it blocks on its wake event, which
        // a barrier world never sends, so it would only see each tick at its liveness
        // check (the caller refuses that case before it gets here).
        Wake::Barrier(_) => block(cfg.liveness_every)?,
        Wake::Block | Wake::Auto => {
            drain();
            if !has_sample() {
                block(cfg.liveness_every)?;
            }
        }
        Wake::Hybrid(budget) => {
            let t = Instant::now();
            while !has_sample() && t.elapsed() < budget {
                std::hint::spin_loop();
            }
            drain();
            if !has_sample() {
                block(cfg.liveness_every)?;
            }
        }
        Wake::Yield(budget) => {
            let t = Instant::now();
            while !has_sample() && t.elapsed() < budget && !stop.load(Ordering::Relaxed) {
                std::thread::yield_now();
            }
            // Wake-ups matter only when the budget ran out (the world is slow or paused).
            if !has_sample() {
                drain();
                if !has_sample() {
                    block(cfg.liveness_every)?;
                }
            }
        }
    }
    Ok(())
}
