//! Agents on other hosts: a thin bridge between a host's iceoryx2 run namespace and Zenoh.
//!
//! - **World side** (`swarm bridge`, spawned by `swarm run --remote-agents A..B --listen EP`):
//!   opens the remote agents' ports in the world's namespace, so the world sees them as ordinary
//!   agents; every tick it sends the samples the world published for them as one Zenoh sample
//!   (`mrv/<run>/down`) and publishes the commands that come back (`mrv/<run>/up`) as theirs.
//! - **Agent side** (`swarm agents --run R --ids A..B --connect EP`): joins (its build must be the
//!   world's), receives the run spec, plays the world for the local agents in a namespace of its
//!   own (`<run>-r`: the hosts may share `/dev/shm`, as network namespaces on one machine do),
//!   spawns them, relays samples down and sends their commands up, one Zenoh sample per tick.
//!
//! Every frame carries the run token and the build; a frame of another run or build is dropped.
//! Delivery is reliable with blocking congestion control. A link that drops frames is repaired by
//! resending the last batch until it is answered; the agent side forwards each tick once. While a
//! link is down the world sees the remote agents silent (deadline) and freezes them; their
//! answers to the resent batch revive them when it returns. The service list is fixed by the
//! scenario (no discovery).

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use bytemuck::{Pod, Zeroable};
use zenoh::Wait;

use ::ipc::{AgentPorts, Command, Kind, Namespace, RunNames, SensorSample, SpecReader, WORLD_ID, WorldPorts};

use crate::errors::bad_input;
use crate::runtime::spec::RunSpec;

const MAGIC: u32 = 0x4d52_5642; // "MRVB"

/// What a frame holds.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKind {
    /// Agent side → world side: "I am here" (build in the header).
    Join = 1,
    /// World side → agent side: the run spec bytes.
    Spec = 2,
    /// World side → agent side: one tick's sensor samples of the remote agents.
    Down = 3,
    /// Agent side → world side: their commands and hellos.
    Up = 4,
    /// World side → agent side: a fresh bridge asks for the latest answers again.
    Sync = 5,
    /// World side → agent side: alive, nothing to say.
    Beat = 6,
    /// Agent side → world side: every agent here has its Stop.
    Bye = 7,
}

/// Header of every frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub struct FrameHeader {
    pub magic: u32,
    pub kind: u32,
    pub run_token: u64,
    pub build_id: u64,
    pub tick: u64,
    pub count: u32,
    pub _pad: u32,
}

fn encode<T: Pod>(kind: FrameKind, run_token: u64, build_id: u64, tick: u64, items: &[T]) -> Vec<u8> {
    let h =
        FrameHeader { magic: MAGIC, kind: kind as u32, run_token, build_id, tick, count: items.len() as u32, _pad: 0 };
    let mut out = Vec::with_capacity(std::mem::size_of::<FrameHeader>() + std::mem::size_of_val(items));
    out.extend_from_slice(bytemuck::bytes_of(&h));
    out.extend_from_slice(bytemuck::cast_slice(items));
    out
}

/// Splits a frame into its header and payload; `None` for a foreign frame.
pub fn decode(bytes: &[u8]) -> Option<(FrameHeader, &[u8])> {
    let n = std::mem::size_of::<FrameHeader>();
    if bytes.len() < n {
        return None;
    }
    let h: FrameHeader = bytemuck::pod_read_unaligned(&bytes[..n]);
    (h.magic == MAGIC).then_some((h, &bytes[n..]))
}

/// The items of a payload of `T`s (copied: the payload is not aligned).
pub fn items<T: Pod>(payload: &[u8], count: u32) -> Option<Vec<T>> {
    let size = std::mem::size_of::<T>();
    if payload.len() != size * count as usize {
        return None;
    }
    Some(payload.chunks_exact(size).map(bytemuck::pod_read_unaligned).collect())
}

/// Checks a Zenoh endpoint flag (`tcp/ADDR:PORT`, `tls/HOST:PORT`); with `bind`, that this
/// host can listen there (before the world waits for agents that could never reach it).
pub fn check_endpoint(flag: &str, endpoint: &str, bind: bool) -> Result<()> {
    use std::net::ToSocketAddrs;
    let expected = || {
        bad_input(format!("{flag} {endpoint}: expected a Zenoh endpoint such as tcp/10.0.0.1:7447 or tls/host:7447"))
    };
    let e: zenoh::config::EndPoint = endpoint.parse().map_err(|_| expected())?;
    let proto = e.protocol();
    if !matches!(proto.as_str(), "tcp" | "tls") {
        return Err(bad_input(format!(
            "{flag} {endpoint}: protocol `{}` is not built in (tcp or tls)",
            proto.as_str()
        )));
    }
    let addr = e.address();
    let addrs: Vec<std::net::SocketAddr> = addr
        .as_str()
        .to_socket_addrs()
        .map_err(|err| bad_input(format!("{flag} {endpoint}: `{}` is not HOST:PORT ({err})", addr.as_str())))?
        .collect();
    if bind {
        let first = addrs.first().ok_or_else(expected)?;
        std::net::TcpListener::bind(first)
            .map_err(|err| bad_input(format!("{flag} {endpoint}: cannot listen on {first} here ({err})")))?;
    }
    Ok(())
}

/// A peer session on `endpoint`, on top of the user's configuration file if any.
fn session(endpoint: &str, listen: bool, config: Option<&Path>) -> Result<zenoh::Session> {
    let mut c = match config {
        Some(path) => {
            zenoh::Config::from_file(path).map_err(|e| bad_input(format!("--zenoh-config {}: {e}", path.display())))?
        }
        None => zenoh::Config::default(),
    };
    let set =
        |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).map_err(|e| anyhow!("zenoh config {k}: {e}"));
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    let key = if listen { "listen/endpoints" } else { "connect/endpoints" };
    set(&mut c, key, &format!("[\"{endpoint}\"]"))?;
    if !listen {
        // Reconnect within a fraction of a second when the far side returns (a restarted bridge);
        // the agents may start before the world (--join-timeout says how long to wait).
        set(&mut c, "connect/retry", "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}")?;
        set(&mut c, "connect/exit_on_failure", "false")?;
    }
    zenoh::open(c).wait().map_err(|e| anyhow!("zenoh session on {endpoint}: {e}"))
}

fn publisher(s: &zenoh::Session, key: String) -> Result<zenoh::pubsub::Publisher<'static>> {
    s.declare_publisher(key.clone())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow!("zenoh publisher {key}: {e}"))
}

type Sub = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

fn subscriber(s: &zenoh::Session, key: String) -> Result<Sub> {
    s.declare_subscriber(key.clone()).wait().map_err(|e| anyhow!("zenoh subscriber {key}: {e}"))
}

fn put(p: &zenoh::pubsub::Publisher<'_>, bytes: Vec<u8>) -> Result<()> {
    p.put(bytes).wait().map_err(|e| anyhow!("zenoh put: {e}"))
}

fn key(run: &str, what: &str) -> String {
    format!("mrv/{run}/{what}")
}

/// A batch not answered within this is sent again (the link may have dropped it).
const RESEND: Duration = Duration::from_millis(250);
/// The world side says it is alive this often when no batch goes down.
const BEAT: Duration = Duration::from_millis(500);
/// A tick's batch is complete when every agent expected has its sample, or after this long
/// without a new one (an agent parked or was frozen, so the world no longer serves it).
const BATCH_QUIET: Duration = Duration::from_micros(300);
/// How long a stopping world side keeps sending the Stop samples until the far side says Bye
/// (below the 2 s the launcher gives the bridge to exit).
const BYE_WAIT: Duration = Duration::from_millis(1500);
/// The agent side sends what it has after this long even if an agent has not answered.
const GATHER: Duration = Duration::from_millis(50);

/// Frames refused from foreign peers, reported once per kind of mismatch.
#[derive(Default)]
struct Refusals {
    build: bool,
    token: bool,
}

impl Refusals {
    fn check(&mut self, side: &str, h: &FrameHeader, token: u64, build: u64) -> bool {
        if h.build_id != build {
            if !std::mem::replace(&mut self.build, true) {
                eprintln!(
                    "swarm {side}: refusing frames of build {:016x} (this run is build {build:016x})",
                    h.build_id
                );
            }
            return false;
        }
        if h.run_token != token {
            if !std::mem::replace(&mut self.token, true) {
                eprintln!(
                    "swarm {side}: refusing frames of run token {:016x} (this run's token is {token:016x})",
                    h.run_token
                );
            }
            return false;
        }
        true
    }
}

/// World side: the remote agents `ids` of run `run`, reachable on `listen`.
pub fn world_side(run: &str, ids: &[u32], listen: &str, config: Option<&Path>, stop: &AtomicBool) -> Result<()> {
    let t0 = Instant::now();
    let ns = Namespace::new(RunNames::new(run)?)?;
    // A bridge restarted after a crash takes over the ports its predecessor held.
    ns.cleanup_dead_nodes();
    let mut ports: Vec<(u32, AgentPorts)> = Vec::new();
    let mut spec_bytes = Vec::new();
    for &id in ids {
        let give_up = || stop.load(Ordering::Relaxed);
        let reader = match SpecReader::open_unless(&ns, &format!("bridge-{id}"), Duration::from_secs(60), &give_up) {
            Err(::ipc::TransportError::GaveUp { .. }) => return Ok(()),
            r => r?,
        };
        if spec_bytes.is_empty() {
            // One read is enough (each waits for the world's next offer).
            spec_bytes = match reader.read_unless(&ns, Duration::from_secs(60), &give_up) {
                Err(::ipc::TransportError::GaveUp { .. }) => return Ok(()),
                r => r?,
            };
        }
        ports.push((id, AgentPorts::open(&ns, reader, id).with_context(|| format!("opening agent {id}'s ports"))?));
    }
    let spec = RunSpec::decode(&spec_bytes).map_err(|e| anyhow!("run spec: {e}"))?;
    let n = spec_mrvs(&spec)?;
    tracing::info!("bridge: opened {} agents' ports in {:.3} s", ports.len(), t0.elapsed().as_secs_f64());
    let z = session(listen, true, config)?;
    tracing::info!("bridge: listening on {listen} after {:.3} s", t0.elapsed().as_secs_f64());
    let down = publisher(&z, key(run, "down"))?;
    let spec_pub = publisher(&z, key(run, "spec"))?;
    let join = subscriber(&z, key(run, "join"))?;
    let up = subscriber(&z, key(run, "up"))?;
    let slot: Vec<Option<usize>> = (0..n as u32).map(|id| ports.iter().position(|(i, _)| *i == id)).collect();
    let (token, build) = (spec.run_token, spec.build_id);
    let mut refusals = Refusals::default();
    let mut next = vec![WORLD_ID; n];
    // The ids served at the last tick: a batch is complete when all of them are in.
    let mut expected: Vec<bool> = vec![true; ports.len()];
    let mut batch: Vec<SensorSample> = Vec::new();
    let mut in_batch: Vec<bool> = vec![false; ports.len()];
    let mut newest = Instant::now();
    // The last batch (sent again until each of its agents has answered) and who has not.
    let mut last_batch: Vec<SensorSample> = Vec::new();
    let mut resend_at: Option<Instant> = None;
    let mut unanswered: Vec<bool> = vec![false; ports.len()];
    let mut last_sent = Instant::now();
    // A fresh bridge (first start or after a crash) asks the far side for its latest answers.
    let mut synced = false;
    let mut last_sync: Option<Instant> = None;
    let mut idle = Instant::now();
    let mut stops: Vec<SensorSample> = Vec::new();
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        let mut busy = false;
        while let Ok(Some(j)) = join.try_recv() {
            if let Some((h, _)) = decode(&j.payload().to_bytes())
                && h.kind == FrameKind::Join as u32
            {
                if h.build_id != build {
                    eprintln!(
                        "swarm bridge: a peer of build {:016x} asked to join (this run is build {}); it will refuse",
                        h.build_id, spec.build
                    );
                }
                // The peer checks the build itself and says why it refuses.
                put(&spec_pub, encode(FrameKind::Spec, token, build, 0, &spec_bytes))?;
            }
        }
        // Down: the samples the world published for the remote agents, one batch per tick.
        for (k, (_, p)) in ports.iter().enumerate() {
            while let Some(s) = p.receive(|s| *s)? {
                if s.header.kind == Kind::Stop as u32 {
                    put(&down, encode(FrameKind::Down, token, build, s.header.tick, &[s]))?;
                    stops.push(s);
                    continue;
                }
                in_batch[k] = true;
                batch.push(s);
                newest = Instant::now();
            }
        }
        let complete = (0..ports.len()).all(|k| in_batch[k] || !expected[k]);
        if !batch.is_empty() && (complete || newest.elapsed() > BATCH_QUIET || stopping) {
            busy = true;
            for s in &batch {
                // Whom the answer must wake (the world, or nobody when everyone polls).
                if let Some(w) = next.get_mut(s.recipient as usize) {
                    *w = s.wake_after;
                }
            }
            put(&down, encode(FrameKind::Down, token, build, newest_tick(&batch), &batch))?;
            last_sent = Instant::now();
            resend_at = Some(last_sent + RESEND);
            expected.copy_from_slice(&in_batch);
            unanswered.copy_from_slice(&in_batch);
            in_batch.fill(false);
            std::mem::swap(&mut batch, &mut last_batch);
            batch.clear();
        }
        if stopping {
            break;
        }
        // Up: commands and hellos of the remote agents, published as theirs.
        while let Ok(Some(f)) = up.try_recv() {
            let bytes = f.payload().to_bytes();
            let Some((h, payload)) = decode(&bytes) else { continue };
            if h.kind != FrameKind::Up as u32 || !refusals.check("bridge", &h, token, build) {
                continue;
            }
            let Some(cmds) = items::<Command>(payload, h.count) else {
                eprintln!("swarm bridge: dropped a malformed frame of {} bytes from the agents' side", bytes.len());
                continue;
            };
            busy = true;
            if !synced {
                tracing::info!("bridge: the agents' side answered after {:.3} s", t0.elapsed().as_secs_f64());
            }
            synced = true;
            for c in cmds {
                let Some(k) = slot.get(c.header.sender as usize).copied().flatten() else { continue };
                let wake = if c.header.kind == Kind::Hello as u32 { WORLD_ID } else { next[c.header.sender as usize] };
                unanswered[k] = false;
                ports[k].1.send_then_wake(&c, wake)?;
            }
            if !unanswered.contains(&true) {
                resend_at = None;
            }
        }
        if resend_at.is_some_and(|t| Instant::now() > t) {
            put(&down, encode(FrameKind::Down, token, build, newest_tick(&last_batch), &last_batch))?;
            last_sent = Instant::now();
            resend_at = Some(last_sent + RESEND);
        }
        if !synced && last_sync.is_none_or(|t| t.elapsed() > RESEND) {
            put(&down, encode::<u8>(FrameKind::Sync, token, build, 0, &[]))?;
            last_sync = Some(Instant::now());
            last_sent = Instant::now();
        }
        if last_sent.elapsed() > BEAT {
            put(&down, encode::<u8>(FrameKind::Beat, token, build, 0, &[]))?;
            last_sent = Instant::now();
        }
        if busy {
            idle = Instant::now();
        }
        // Poll while ticks flow; sleep a little when idle.
        if idle.elapsed() > Duration::from_millis(20) {
            std::thread::sleep(Duration::from_micros(500));
        } else {
            std::thread::yield_now();
        }
    }
    // The Stop samples must reach the far side even if it is slow right now (stopped, busy):
    // say them again until it answers Bye.
    let t = Instant::now();
    let mut sent = Instant::now();
    'bye: while !stops.is_empty() && t.elapsed() < BYE_WAIT {
        while let Ok(Some(f)) = up.try_recv() {
            if let Some((h, _)) = decode(&f.payload().to_bytes())
                && h.kind == FrameKind::Bye as u32
                && h.run_token == token
                && h.build_id == build
            {
                break 'bye;
            }
        }
        if sent.elapsed() > RESEND {
            put(&down, encode(FrameKind::Down, token, build, 0, &stops))?;
            sent = Instant::now();
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(20));
    let _ = z.close().wait();
    Ok(())
}

fn newest_tick(samples: &[SensorSample]) -> u64 {
    samples.iter().map(|s| s.header.tick).max().unwrap_or(0)
}

fn spec_mrvs(spec: &RunSpec) -> Result<usize> {
    let s: model::Scenario = toml::from_str(&spec.scenario_toml).map_err(|e| anyhow!("run spec scenario: {e}"))?;
    Ok(s.mrv_count())
}

/// How the agent side is set up.
pub struct AgentSide<'a> {
    pub run: &'a str,
    pub ids: &'a [u32],
    pub connect: &'a str,
    pub local_run: &'a str,
    pub join_timeout: Duration,
    /// Give up when nothing arrives from the world side for this long.
    pub link_timeout: Duration,
    /// Refuse a world whose scenario hash differs.
    pub expect_scenario: Option<u64>,
    pub zenoh_config: Option<&'a Path>,
}

/// The agent side's Zenoh endpoints (kept across the runs of one scenario).
struct AgentLink {
    z: zenoh::Session,
    join: zenoh::pubsub::Publisher<'static>,
    up: zenoh::pubsub::Publisher<'static>,
    spec: Sub,
    down: Sub,
}

/// Agent side: joins run `run` through `connect`, runs agents `ids` here, for every run the
/// world announces under that id (a scenario's variants run one after the other).
pub fn agent_side(o: &AgentSide<'_>, stop: &AtomicBool) -> Result<()> {
    let z = session(o.connect, false, o.zenoh_config)?;
    let link = AgentLink {
        join: publisher(&z, key(o.run, "join"))?,
        up: publisher(&z, key(o.run, "up"))?,
        spec: subscriber(&z, key(o.run, "spec"))?,
        down: subscriber(&z, key(o.run, "down"))?,
        z,
    };
    let mut served: Vec<u64> = Vec::new();
    let result = (|| -> Result<()> {
        loop {
            let Some(spec) = join_run(o, &link, &served, stop)? else { return Ok(()) };
            let runs_after = spec.runs_after;
            served.push(spec.run_token);
            serve_run(o, &link, spec, &served, stop)?;
            if runs_after == 0 || stop.load(Ordering::Relaxed) {
                // Let the Bye leave before the session closes.
                std::thread::sleep(Duration::from_millis(20));
                return Ok(());
            }
        }
    })();
    let _ = link.z.close().wait();
    result
}

/// Asks for the run spec until a world of a run not yet `served` answers; `None` when stopped.
fn join_run(o: &AgentSide<'_>, link: &AgentLink, served: &[u64], stop: &AtomicBool) -> Result<Option<RunSpec>> {
    let (run, connect) = (o.run, o.connect);
    let mine = crate::build_info::build_id();
    let started = Instant::now();
    let spec_bytes = loop {
        put(&link.join, encode::<u8>(FrameKind::Join, 0, mine, 0, &[]))?;
        let deadline = Instant::now() + Duration::from_millis(200);
        let mut got = None;
        while got.is_none() && Instant::now() < deadline {
            let Ok(Some(s)) = link.spec.recv_timeout(deadline.saturating_duration_since(Instant::now())) else { break };
            let bytes = s.payload().to_bytes().into_owned();
            let Some((h, payload)) = decode(&bytes) else { continue };
            if h.kind != FrameKind::Spec as u32 || served.contains(&h.run_token) {
                continue; // an answer of a run already served, still in flight
            }
            if h.build_id != mine {
                return Err(bad_input(format!(
                    "run `{run}` through {connect} is build {:016x}, this host runs build {}; refusing to join (install the world's build here)",
                    h.build_id,
                    crate::build_info::build_string()
                )));
            }
            got = Some(payload.to_vec());
        }
        if let Some(b) = got {
            break b;
        }
        if stop.load(Ordering::Relaxed) {
            return Ok(None);
        }
        if started.elapsed() > o.join_timeout {
            let what = if served.is_empty() {
                format!("no world of run `{run}` answered")
            } else {
                format!("run `{run}` announced another run after the {} served here, but none began", served.len())
            };
            return Err(bad_input(format!(
                "--connect {connect}: {what} within {:.0} s (--join-timeout)",
                o.join_timeout.as_secs_f64()
            )));
        }
    };
    let spec = RunSpec::decode(&spec_bytes).map_err(|e| bad_input(format!("run spec from {connect}: {e}")))?;
    if let Some(want) = o.expect_scenario
        && served.is_empty()
        && want != spec.scenario_hash
    {
        return Err(bad_input(format!(
            "--expect-scenario {want:016x}: run `{run}` runs scenario {:016x}; refusing to join",
            spec.scenario_hash
        )));
    }
    Ok(Some(spec))
}

/// Plays the world for the local agents of one run until they have all ended.
fn serve_run(o: &AgentSide<'_>, link: &AgentLink, mut spec: RunSpec, served: &[u64], stop: &AtomicBool) -> Result<()> {
    let (run, ids, connect) = (o.run, o.ids, o.connect);
    let n = spec_mrvs(&spec)?;
    if let Some(bad) = ids.iter().find(|&&i| i as usize >= n) {
        return Err(bad_input(format!("--ids: agent {bad} does not exist in run `{run}` (MRVs 0..{})", n - 1)));
    }
    let (token, build) = (spec.run_token, spec.build_id);
    // The local agents live and die with this process; they block on events (this side wakes them).
    spec.world_pid = std::process::id();
    spec.wake = ipc::Wake::Block;
    let ns = crate::runtime::world_run::claim_namespace(o.local_run)?;
    let files = crate::runtime::world_run::FilesGuard(ns.clone());
    let ports = WorldPorts::create(&ns, n, &spec.encode()).context("creating the local services")?;
    let mut sup = crate::runtime::launcher::AgentSupervisor::new(&ns, n, ipc::Wake::Block)?;
    for &id in ids {
        sup.spawn(id).with_context(|| format!("spawning agent {id}"))?;
    }
    eprintln!(
        "swarm agents: joined run `{run}` (token {token:016x}, scenario {:016x}) through {connect}: agents {}..{} here, namespace `{}`",
        spec.scenario_hash,
        ids.iter().min().unwrap_or(&0),
        ids.iter().max().unwrap_or(&0),
        o.local_run
    );
    let mine_set: Vec<bool> = (0..n as u32).map(|i| ids.contains(&i)).collect();
    let mut refusals = Refusals::default();
    let mut last_tick: Vec<Option<u64>> = vec![None; n];
    let mut pending: Vec<bool> = vec![false; n];
    let mut forwarded_at = Instant::now();
    let mut out: Vec<Command> = Vec::new();
    // Each agent's latest command: said again, as one frame, when the world side missed it.
    let mut latest: Vec<Option<Command>> = vec![None; n];
    let again = |latest: &[Option<Command>]| -> Result<()> {
        let cmds: Vec<Command> = latest.iter().flatten().copied().collect();
        if cmds.is_empty() {
            return Ok(());
        }
        let tick = cmds.iter().map(|c| c.header.tick).max().unwrap_or(0);
        put(&link.up, encode(FrameKind::Up, token, build, tick, &cmds))
    };
    let mut reaped = Vec::new();
    let mut last_offer = Instant::now();
    let mut last_heard = Instant::now();
    let mut stopped = vec![false; ids.len()];
    let result = (|| -> Result<()> {
        while !stop.load(Ordering::Relaxed) {
            if last_offer.elapsed() > Duration::from_millis(50) {
                ports.offer_spec();
                last_offer = Instant::now();
            }
            let waiting = pending.contains(&true);
            // Down: forward each tick once (a resent batch repeats ticks already forwarded).
            let first = if waiting {
                link.down.try_recv().ok().flatten()
            } else {
                link.down.recv_timeout(Duration::from_millis(5)).ok().flatten()
            };
            let mut frame = first;
            while let Some(f) = frame.take() {
                let bytes = f.payload().to_bytes();
                frame = link.down.try_recv().ok().flatten();
                let Some((h, payload)) = decode(&bytes) else { continue };
                if served.contains(&h.run_token) && h.run_token != token {
                    continue; // the last frames of a run served before
                }
                if h.run_token != token && h.build_id == build {
                    if stopped.iter().all(|&s| s) {
                        continue; // the next run's bridge is up before our agents have exited
                    }
                    bail!(
                        "run `{run}` was restarted (new token {:016x}): these agents belonged to the old run",
                        h.run_token
                    );
                }
                if !refusals.check("agents", &h, token, build) {
                    continue;
                }
                last_heard = Instant::now();
                match h.kind {
                    k if k == FrameKind::Sync as u32 => {
                        // A fresh world-side bridge: say again what we said last.
                        again(&latest)?;
                    }
                    k if k == FrameKind::Down as u32 => {
                        let Some(samples) = items::<SensorSample>(payload, h.count) else {
                            eprintln!(
                                "swarm agents: dropped a malformed frame of {} bytes from the world's side",
                                bytes.len()
                            );
                            continue;
                        };
                        let mut repeated = false;
                        for mut s in samples {
                            let id = s.recipient;
                            if !mine_set.get(id as usize).copied().unwrap_or(false) {
                                continue;
                            }
                            let stop_msg = s.header.kind == Kind::Stop as u32;
                            if stop_msg && let Some(k) = ids.iter().position(|&i| i == id) {
                                stopped[k] = true;
                            }
                            if !stop_msg && last_tick[id as usize].is_some_and(|t| s.header.tick <= t) {
                                repeated = true;
                                continue;
                            }
                            if !stop_msg {
                                last_tick[id as usize] = Some(s.header.tick);
                                pending[id as usize] = sup.pid(id).is_some();
                                forwarded_at = Instant::now();
                            }
                            s.wake_after = WORLD_ID;
                            ports.send_sensors(id, &s)?;
                        }
                        // The world side did not get our answer: send it again.
                        if repeated {
                            again(&latest)?;
                        }
                        let ended = |k: usize, id: u32| stopped[k] || sup.pid(id).is_none();
                        if stopped.contains(&true) && ids.iter().enumerate().all(|(k, &id)| ended(k, id)) {
                            put(&link.up, encode::<u8>(FrameKind::Bye, token, build, 0, &[]))?;
                        }
                    }
                    _ => {}
                }
            }
            // Up: everything the local agents said about this tick, as one batch.
            if pending.contains(&true) {
                let _ = ports.wait(Duration::from_millis(1), |_| {});
            } else {
                let _ = ports.wait(Duration::ZERO, |_| {});
            }
            for &id in ids {
                ports.receive_commands(id, |c| {
                    if c.header.kind == Kind::Command as u32 {
                        if last_tick[id as usize] == Some(c.header.tick) {
                            pending[id as usize] = false;
                        }
                        latest[id as usize] = Some(*c);
                    }
                    out.push(*c)
                })?;
            }
            if !out.is_empty() && (!pending.contains(&true) || forwarded_at.elapsed() > GATHER) {
                let tick = out.iter().map(|c| c.header.tick).max().unwrap_or(0);
                put(&link.up, encode(FrameKind::Up, token, build, tick, &out))?;
                out.clear();
            }
            reaped.clear();
            use world::process_link::Supervisor;
            sup.reap(&mut reaped);
            for (id, how) in &reaped {
                pending[*id as usize] = false;
                if !how.starts_with("exit 0") {
                    eprintln!("swarm agents: agent {id} ended ({how})");
                }
            }
            if ids.iter().all(|&id| sup.pid(id).is_none()) {
                return Ok(()); // every agent has ended (the world sent Stop)
            }
            if last_heard.elapsed() > o.link_timeout {
                bail!(
                    "nothing from the world of run `{run}` through {connect} for {:.0} s (--link-timeout); stopping the agents",
                    o.link_timeout.as_secs_f64()
                );
            }
        }
        Ok(())
    })();
    sup.shutdown(Duration::from_secs(2));
    drop(ports);
    drop(files);
    result
}
