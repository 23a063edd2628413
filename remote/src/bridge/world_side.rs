//! `swarm bridge`, the world side: opens the remote agents' ports in the world's namespace, so
//! the world sees them as ordinary agents. Every tick it sends the samples the world published
//! for them as one frame down and publishes the commands that come back up as theirs.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use zenoh::Wait;

use ::ipc::{
    AgentPorts, Command, Kind, Namespace, Order, RunNames, SensorSample, SpecReader, TransportError, WORLD_ID,
};

use super::frame::{FrameKind, Refusals, decode, encode, items};
use super::spec_mrvs;
use super::zenoh_io::{Publisher, Subscriber, key, publisher, put, session, subscriber};
use runtime::spec::RunSpec;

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
/// Polling stops (short sleeps instead) after this long without traffic.
const IDLE: Duration = Duration::from_millis(20);

/// World side: the remote agents `ids` of run `run`, reachable on `listen`.
pub fn world_side(run: &str, ids: &[u32], listen: &str, config: Option<&Path>, stop: &AtomicBool) -> Result<()> {
    let t0 = Instant::now();
    let ns = Namespace::new(RunNames::new(run)?)?;
    // A bridge restarted after a crash takes over the ports its predecessor held.
    ns.cleanup_dead_nodes();
    let Some((ports, spec_bytes)) = open_ports(&ns, ids, stop)? else { return Ok(()) };
    let spec = RunSpec::decode(&spec_bytes).map_err(|e| anyhow!("run spec: {e}"))?;
    tracing::debug!("bridge: opened {} agents' ports in {:.3} s", ports.len(), t0.elapsed().as_secs_f64());
    let z = session(listen, true, config)?;
    tracing::debug!("bridge: listening on {listen} after {:.3} s", t0.elapsed().as_secs_f64());
    let mut side = WorldSide::new(&z, run, ids, ports, spec, spec_bytes, t0)?;
    let result = side.serve(stop).and_then(|()| side.say_stops());
    std::thread::sleep(Duration::from_millis(20));
    let _ = z.close().wait();
    result
}

/// Every remote agent's ports, by MRV id, and the run spec's bytes.
type OpenedPorts = (Vec<(u32, AgentPorts)>, Vec<u8>);

/// Opens every remote agent's ports as the agent would, and reads the run spec once; `None`
/// when stopped while waiting for the world.
pub(crate) fn open_ports(ns: &Namespace, ids: &[u32], stop: &AtomicBool) -> Result<Option<OpenedPorts>> {
    let give_up = || stop.load(Ordering::Relaxed);
    let mut ports = Vec::with_capacity(ids.len());
    let mut spec_bytes = Vec::new();
    for &id in ids {
        let reader = match SpecReader::open_unless(ns, &format!("bridge-{id}"), Duration::from_secs(60), &give_up) {
            Err(TransportError::GaveUp { .. }) => return Ok(None),
            r => r?,
        };
        if spec_bytes.is_empty() {
            // One read is enough (each waits for the world's next offer).
            spec_bytes = match reader.read_unless(ns, Duration::from_secs(60), &give_up) {
                Err(TransportError::GaveUp { .. }) => return Ok(None),
                r => r?,
            };
        }
        ports.push((id, AgentPorts::open(ns, reader, id).with_context(|| format!("opening agent {id}'s ports"))?));
    }
    Ok(Some((ports, spec_bytes)))
}

/// The world side of one run: batches down, answers up, resends, heartbeats.
struct WorldSide {
    ports: Vec<(u32, AgentPorts)>,
    /// `slot[id]`: the index of MRV `id` in `ports`, if it is remote.
    slot: Vec<Option<usize>>,
    spec: RunSpec,
    spec_bytes: Vec<u8>,
    down: Publisher,
    spec_pub: Publisher,
    join: Subscriber,
    up: Subscriber,
    refusals: Refusals,
    /// Whom each MRV's answer must wake (the world, or nobody when everyone polls).
    wake_after: Vec<u32>,
    /// The slots served at the last tick: a batch is complete when all of them are in.
    expected: Vec<bool>,
    batch: Vec<SensorSample>,
    in_batch: Vec<bool>,
    newest: Instant,
    /// The last batch (sent again until each of its agents has answered) and who has not.
    last_batch: Vec<SensorSample>,
    resend_at: Option<Instant>,
    unanswered: Vec<bool>,
    last_sent: Instant,
    /// A fresh bridge (first start or after a crash) asks the far side for its latest answers.
    synced: bool,
    last_sync: Option<Instant>,
    /// The Stop samples the world sent, said again until the far side says Bye.
    stops: Vec<SensorSample>,
    started: Instant,
}

impl WorldSide {
    fn new(
        z: &zenoh::Session,
        run: &str,
        ids: &[u32],
        ports: Vec<(u32, AgentPorts)>,
        spec: RunSpec,
        spec_bytes: Vec<u8>,
        started: Instant,
    ) -> Result<Self> {
        let n = spec_mrvs(&spec)?;
        let remote = ports.len();
        let slot = (0..n as u32).map(|id| ports.iter().position(|(i, _)| *i == id)).collect();
        Ok(Self {
            ports,
            slot,
            spec,
            spec_bytes,
            down: publisher(z, key(run, ids, "down"))?,
            spec_pub: publisher(z, key(run, ids, "spec"))?,
            join: subscriber(z, key(run, ids, "join"))?,
            up: subscriber(z, key(run, ids, "up"))?,
            refusals: Refusals::default(),
            wake_after: vec![WORLD_ID; n],
            expected: vec![true; remote],
            batch: Vec::new(),
            in_batch: vec![false; remote],
            newest: Instant::now(),
            last_batch: Vec::new(),
            resend_at: None,
            unanswered: vec![false; remote],
            last_sent: Instant::now(),
            synced: false,
            last_sync: None,
            stops: Vec::new(),
            started,
        })
    }

    /// Sends a frame down; returns when (for the heartbeat and the resend timer).
    fn send(&self, kind: FrameKind, tick: u64, samples: &[SensorSample]) -> Result<Instant> {
        put(&self.down, encode(kind, self.spec.run_token, self.spec.build_id, tick, samples))?;
        Ok(Instant::now())
    }

    /// Relays until the world stops this process.
    fn serve(&mut self, stop: &AtomicBool) -> Result<()> {
        let mut idle = Instant::now();
        loop {
            let stopping = stop.load(Ordering::Relaxed);
            self.answer_joins()?;
            let mut busy = self.relay_down(stopping)?;
            if stopping {
                return Ok(());
            }
            busy |= self.relay_up()?;
            self.keep_alive()?;
            if busy {
                idle = Instant::now();
            }
            // Poll while ticks flow; sleep a little when idle.
            if idle.elapsed() > IDLE {
                std::thread::sleep(Duration::from_micros(500));
            } else {
                std::thread::yield_now();
            }
        }
    }

    /// Answers every Join with the run spec; the peer checks the build itself and says why it
    /// refuses.
    fn answer_joins(&mut self) -> Result<()> {
        while let Ok(Some(j)) = self.join.try_recv() {
            if let Some((h, _)) = decode(&j.payload().to_bytes())
                && h.is(FrameKind::Join)
            {
                if h.build_id != self.spec.build_id {
                    tracing::warn!(
                        "swarm bridge: a peer of build {:016x} asked to join (this run is build {}); it will refuse",
                        h.build_id,
                        self.spec.build
                    );
                }
                put(
                    &self.spec_pub,
                    encode(FrameKind::Spec, self.spec.run_token, self.spec.build_id, 0, &self.spec_bytes),
                )?;
            }
        }
        Ok(())
    }

    /// Down: the samples the world published for the remote agents, one batch per tick.
    /// Returns whether a batch went out.
    fn relay_down(&mut self, stopping: bool) -> Result<bool> {
        for k in 0..self.ports.len() {
            while let Some(s) = self.ports[k].1.receive(|s| *s)? {
                if s.header.kind == Kind::Stop as u32 {
                    self.last_sent = self.send(FrameKind::Down, s.header.tick, &[s])?;
                    self.stops.push(s);
                    continue;
                }
                if s.header.kind == Kind::Order as u32 {
                    // A fault for the far host: it rides with the next batch (and its resends,
                    // so a link that drops it repairs it); the far side carries it out once.
                    self.batch.push(s);
                    self.newest = Instant::now();
                    continue;
                }
                self.in_batch[k] = true;
                self.batch.push(s);
                self.newest = Instant::now();
            }
        }
        let complete = (0..self.ports.len()).all(|k| self.in_batch[k] || !self.expected[k]);
        if self.batch.is_empty() || !(complete || self.newest.elapsed() > BATCH_QUIET || stopping) {
            return Ok(false);
        }
        for s in self.batch.iter().filter(|s| s.header.kind == Kind::Sensors as u32) {
            if let Some(w) = self.wake_after.get_mut(s.recipient as usize) {
                *w = s.wake_after;
            }
        }
        self.last_sent = self.send(FrameKind::Down, newest_tick(&self.batch), &self.batch)?;
        self.resend_at = Some(self.last_sent + RESEND);
        self.expected.copy_from_slice(&self.in_batch);
        self.unanswered.copy_from_slice(&self.in_batch);
        for s in self.batch.iter().filter(|s| s.header.kind == Kind::Order as u32) {
            // A restarted agent answers with its hello; until then the batch is said again.
            if s.flags == Order::Restart as u32
                && let Some(k) = self.slot.get(s.recipient as usize).copied().flatten()
            {
                self.unanswered[k] = true;
            }
        }
        if !self.unanswered.contains(&true) {
            self.resend_at = None;
        }
        self.in_batch.fill(false);
        std::mem::swap(&mut self.batch, &mut self.last_batch);
        self.batch.clear();
        Ok(true)
    }

    /// Up: commands and hellos of the remote agents, published as theirs. Returns whether any
    /// came.
    fn relay_up(&mut self) -> Result<bool> {
        let (token, build) = (self.spec.run_token, self.spec.build_id);
        let mut busy = false;
        while let Ok(Some(f)) = self.up.try_recv() {
            let bytes = f.payload().to_bytes();
            let Some((h, payload)) = decode(&bytes) else { continue };
            if !h.is(FrameKind::Up) || !self.refusals.check("bridge", &h, token, build) {
                continue;
            }
            let Some(cmds) = items::<Command>(payload, h.count) else {
                tracing::warn!(
                    "swarm bridge: dropped a malformed frame of {} bytes from the agents' side",
                    bytes.len()
                );
                continue;
            };
            busy = true;
            if !self.synced {
                tracing::debug!(
                    "bridge: the agents' side answered after {:.3} s",
                    self.started.elapsed().as_secs_f64()
                );
            }
            self.synced = true;
            for c in cmds {
                let Some(k) = self.slot.get(c.header.sender as usize).copied().flatten() else { continue };
                let wake = if c.header.kind == Kind::Hello as u32 || c.header.kind == Kind::Gone as u32 {
                    WORLD_ID
                } else {
                    self.wake_after[c.header.sender as usize]
                };
                self.unanswered[k] = false;
                self.ports[k].1.send_then_wake(&c, wake)?;
            }
            if !self.unanswered.contains(&true) {
                self.resend_at = None;
            }
        }
        Ok(busy)
    }

    /// Resends an unanswered batch, asks a far side not yet heard from to sync, and beats.
    fn keep_alive(&mut self) -> Result<()> {
        if self.resend_at.is_some_and(|t| Instant::now() > t) {
            self.last_sent = self.send(FrameKind::Down, newest_tick(&self.last_batch), &self.last_batch)?;
            self.resend_at = Some(self.last_sent + RESEND);
        }
        if !self.synced && self.last_sync.is_none_or(|t| t.elapsed() > RESEND) {
            self.last_sent = self.send(FrameKind::Sync, 0, &[])?;
            self.last_sync = Some(self.last_sent);
        }
        if self.last_sent.elapsed() > BEAT {
            self.last_sent = self.send(FrameKind::Beat, 0, &[])?;
        }
        Ok(())
    }

    /// The Stop samples must reach the far side even if it is slow right now (stopped, busy):
    /// say them again until it answers Bye.
    fn say_stops(&mut self) -> Result<()> {
        let (token, build) = (self.spec.run_token, self.spec.build_id);
        // The world stops only live agents; the far side must hear that the run is over for the
        // dead ones too (they may have been waiting for a restart).
        let told: Vec<u32> = self.stops.iter().map(|s| s.recipient).collect();
        let rest: Vec<SensorSample> = self
            .ports
            .iter()
            .filter(|(id, _)| !told.contains(id))
            .map(|(id, _)| SensorSample::stop(*id, token, self.spec.protocol))
            .collect();
        if !rest.is_empty() {
            self.send(FrameKind::Down, 0, &rest)?;
            self.stops.extend(rest);
        }
        let t = Instant::now();
        let mut sent = Instant::now();
        'bye: while !self.stops.is_empty() && t.elapsed() < BYE_WAIT {
            while let Ok(Some(f)) = self.up.try_recv() {
                if let Some((h, _)) = decode(&f.payload().to_bytes())
                    && h.is(FrameKind::Bye)
                    && h.run_token == token
                    && h.build_id == build
                {
                    break 'bye;
                }
            }
            if sent.elapsed() > RESEND {
                sent = self.send(FrameKind::Down, 0, &self.stops)?;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }
}

fn newest_tick(samples: &[SensorSample]) -> u64 {
    samples.iter().map(|s| s.header.tick).max().unwrap_or(0)
}
