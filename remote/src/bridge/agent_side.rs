//! `swarm agents`, the agent side: joins (its build must be the world's), receives the run
//! spec, plays the world for the local agents in a namespace of its own (`<run>-r`: the hosts
//! may share `/dev/shm`, as network namespaces on one machine do), spawns them, relays samples
//! down and sends their commands up, one frame per tick.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use zenoh::Wait;

use ::ipc::{Command, Header, Kind, Order, SensorSample, WORLD_ID, WorldPorts};
use runtime::process_link::Supervisor;
use world::faults::FaultAction;

use super::frame::{FrameHeader, FrameKind, Refusals, decode, encode, items};
use super::spec_mrvs;
use super::zenoh_io::{Publisher, Subscriber, key, publisher, put, session, subscriber};
use base::errors::bad_input;
use runtime::launcher::AgentSupervisor;
use runtime::run_namespace::{FilesGuard, claim_namespace};
use runtime::spec::RunSpec;

/// The agent side sends what it has after this long even if an agent has not answered.
const GATHER: Duration = Duration::from_millis(50);
/// How long to wait for the world side's answer to one Join before asking again.
const JOIN_RETRY: Duration = Duration::from_millis(200);
/// How often the local run spec is offered to local agents that start late.
const OFFER_EVERY: Duration = Duration::from_millis(50);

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

/// The agent side's Zenoh channels to the world side (kept across the runs of one scenario).
struct ZenohChannels {
    z: zenoh::Session,
    join: Publisher,
    up: Publisher,
    spec: Subscriber,
    down: Subscriber,
}

/// Agent side: joins run `run` through `connect`, runs agents `ids` here, for every run the
/// world announces under that id (a scenario's variants run one after the other).
pub fn agent_side(o: &AgentSide<'_>, stop: &AtomicBool) -> Result<()> {
    let z = session(o.connect, false, o.zenoh_config)?;
    let link = ZenohChannels {
        join: publisher(&z, key(o.run, o.ids, "join"))?,
        up: publisher(&z, key(o.run, o.ids, "up"))?,
        spec: subscriber(&z, key(o.run, o.ids, "spec"))?,
        down: subscriber(&z, key(o.run, o.ids, "down"))?,
        z,
    };
    let mut served: Vec<u64> = Vec::new();
    let result = (|| -> Result<()> {
        loop {
            let Some(spec) = join_run(o, &link, &served, stop)? else { return Ok(()) };
            let runs_after = spec.runs_after;
            served.push(spec.run_token);
            LocalRun::start(o, &link, spec, &served)?.serve(stop)?;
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
fn join_run(o: &AgentSide<'_>, link: &ZenohChannels, served: &[u64], stop: &AtomicBool) -> Result<Option<RunSpec>> {
    let (run, connect) = (o.run, o.connect);
    let mine = base::build_info::build_id();
    let started = Instant::now();
    let spec_bytes = loop {
        put(&link.join, encode::<u8>(FrameKind::Join, 0, mine, 0, &[]))?;
        let deadline = Instant::now() + JOIN_RETRY;
        let mut got = None;
        while got.is_none() && Instant::now() < deadline {
            let Ok(Some(s)) = link.spec.recv_timeout(deadline.saturating_duration_since(Instant::now())) else { break };
            let bytes = s.payload().to_bytes().into_owned();
            let Some((h, payload)) = decode(&bytes) else { continue };
            if !h.is(FrameKind::Spec) || served.contains(&h.run_token) {
                continue; // an answer of a run already served, still in flight
            }
            if h.build_id != mine {
                return Err(bad_input(format!(
                    "run `{run}` through {connect} is build {:016x}, this host runs build {}; refusing to join (install the world's build here)",
                    h.build_id,
                    base::build_info::build_string()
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
                let (a, b) = (o.ids.iter().min().unwrap_or(&0), o.ids.iter().max().unwrap_or(&0));
                format!(
                    "no world of run `{run}` answered for agents {a}..{b} (its --remote-agents must name this range exactly)"
                )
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

/// One run played for the local agents: their namespace, their processes, and the relay state.
struct LocalRun<'a> {
    o: &'a AgentSide<'a>,
    link: &'a ZenohChannels,
    served: &'a [u64],
    token: u64,
    build: u64,
    protocol: u32,
    ports: WorldPorts,
    sup: AgentSupervisor,
    /// Removes the local namespace's files when the run is over (dropped after `ports`).
    _files: FilesGuard,
    /// `mine[id]`: MRV `id` runs here.
    mine: Vec<bool>,
    refusals: Refusals,
    /// The last tick forwarded to each agent (a resent batch repeats ticks already forwarded).
    last_tick: Vec<Option<u64>>,
    /// Agents that have a forwarded sample but no answer yet.
    pending: Vec<bool>,
    forwarded_at: Instant,
    /// What the local agents said since the last frame up.
    out: Vec<Command>,
    /// Each agent's latest command: said again, as one frame, when the world side missed it.
    latest: Vec<Option<Command>>,
    reaped: Vec<(u32, runtime::launcher::End)>,
    last_offer: Instant,
    last_heard: Instant,
    /// `stopped[k]`: agent `ids[k]` has been sent its Stop.
    stopped: Vec<bool>,
    /// The world's orders carried out, `(id, tick, order)`: a resent batch repeats them.
    orders_done: std::collections::HashSet<(u32, u64, u32)>,
}

impl<'a> LocalRun<'a> {
    /// Claims the local namespace, creates the world's services in it and spawns the agents.
    fn start(o: &'a AgentSide<'a>, link: &'a ZenohChannels, mut spec: RunSpec, served: &'a [u64]) -> Result<Self> {
        let (run, ids, connect) = (o.run, o.ids, o.connect);
        let n = spec_mrvs(&spec)?;
        if let Some(bad) = ids.iter().find(|&&i| i as usize >= n) {
            return Err(bad_input(format!("--ids: agent {bad} does not exist in run `{run}` (MRVs 0..{})", n - 1)));
        }
        // The local agents live and die with this process; they block on events (this side
        // wakes them).
        spec.world_pid = std::process::id();
        spec.wake = ipc::Wake::Block;
        let ns = claim_namespace(o.local_run)?;
        let files = FilesGuard(ns.clone());
        let ports =
            WorldPorts::create(&ns, n, &spec.encode()?, &spec.to_json()?).context("creating the local services")?;
        let mut sup = AgentSupervisor::new(&ns, n, ipc::Wake::Block, runtime::launcher::AgentExe::from_env())?;
        for &id in ids {
            sup.place(id, runtime::launcher::AgentHome::Spawned);
        }
        if let Err(e) = sup.start().context("spawning the local agents") {
            sup.shutdown(Duration::from_secs(2));
            return Err(e);
        }
        tracing::info!(
            "swarm agents: joined run `{run}` (token {:016x}, scenario {:016x}) through {connect}: agents {}..{} here, namespace `{}`",
            spec.run_token,
            spec.scenario_hash,
            ids.iter().min().unwrap_or(&0),
            ids.iter().max().unwrap_or(&0),
            o.local_run
        );
        Ok(Self {
            o,
            link,
            served,
            token: spec.run_token,
            build: spec.build_id,
            protocol: spec.protocol,
            ports,
            sup,
            _files: files,
            mine: (0..n as u32).map(|i| ids.contains(&i)).collect(),
            refusals: Refusals::default(),
            last_tick: vec![None; n],
            pending: vec![false; n],
            forwarded_at: Instant::now(),
            out: Vec::new(),
            latest: vec![None; n],
            reaped: Vec::new(),
            last_offer: Instant::now(),
            last_heard: Instant::now(),
            stopped: vec![false; ids.len()],
            orders_done: Default::default(),
        })
    }

    /// Relays until every local agent has ended, then stops what is left.
    fn serve(mut self, stop: &AtomicBool) -> Result<()> {
        let result = self.relay(stop);
        self.sup.shutdown(Duration::from_secs(2));
        result
    }

    fn relay(&mut self, stop: &AtomicBool) -> Result<()> {
        let (run, connect) = (self.o.run, self.o.connect);
        while !stop.load(Ordering::Relaxed) {
            if self.last_offer.elapsed() > OFFER_EVERY {
                self.ports.offer_spec();
                self.last_offer = Instant::now();
            }
            self.relay_down()?;
            self.relay_up()?;
            if self.reap_ended() {
                return Ok(()); // every agent has ended (the world sent Stop)
            }
            if self.last_heard.elapsed() > self.o.link_timeout {
                bail!(
                    "nothing from the world of run `{run}` through {connect} for {:.0} s (--link-timeout); stopping the agents",
                    self.o.link_timeout.as_secs_f64()
                );
            }
        }
        Ok(())
    }

    fn send_up(&self, kind: FrameKind, tick: u64, cmds: &[Command]) -> Result<()> {
        put(&self.link.up, encode(kind, self.token, self.build, tick, cmds))
    }

    /// Says again each agent's latest command (the world side missed them).
    fn say_again(&self) -> Result<()> {
        let cmds: Vec<Command> = self.latest.iter().flatten().copied().collect();
        if cmds.is_empty() {
            return Ok(());
        }
        self.send_up(FrameKind::Up, cmds.iter().map(|c| c.header.tick).max().unwrap_or(0), &cmds)
    }

    /// Down: forwards each tick's samples once to the local agents.
    fn relay_down(&mut self) -> Result<()> {
        let waiting = self.pending.contains(&true);
        let mut frame = if waiting {
            self.link.down.try_recv().ok().flatten()
        } else {
            self.link.down.recv_timeout(Duration::from_millis(5)).ok().flatten()
        };
        while let Some(f) = frame.take() {
            let bytes = f.payload().to_bytes();
            frame = self.link.down.try_recv().ok().flatten();
            let Some((h, payload)) = decode(&bytes) else { continue };
            if !self.is_for_this_run(&h)? {
                continue;
            }
            self.last_heard = Instant::now();
            if h.is(FrameKind::Sync) {
                // A fresh world-side bridge: say again what we said last.
                self.say_again()?;
            } else if h.is(FrameKind::Down) {
                let Some(samples) = items::<SensorSample>(payload, h.count) else {
                    tracing::warn!(
                        "swarm agents: dropped a malformed frame of {} bytes from the world's side",
                        bytes.len()
                    );
                    continue;
                };
                self.forward(samples)?;
            }
        }
        Ok(())
    }

    /// Whether a frame from the world side belongs to this run; an error when the run was
    /// restarted under the agents' feet.
    fn is_for_this_run(&mut self, h: &FrameHeader) -> Result<bool> {
        if self.served.contains(&h.run_token) && h.run_token != self.token {
            return Ok(false); // the last frames of a run served before
        }
        if h.run_token != self.token && h.build_id == self.build {
            if self.stopped.iter().all(|&s| s) {
                return Ok(false); // the next run's bridge is up before our agents have exited
            }
            bail!(
                "run `{}` was restarted (new token {:016x}): these agents belonged to the old run",
                self.o.run,
                h.run_token
            );
        }
        Ok(self.refusals.check("agents", h, self.token, self.build))
    }

    /// Hands one batch to the local agents; a batch that repeats a forwarded tick means the
    /// world side missed the answer, which is said again.
    fn forward(&mut self, samples: Vec<SensorSample>) -> Result<()> {
        let ids = self.o.ids;
        let mut repeated = false;
        for mut s in samples {
            let id = s.recipient;
            if !self.mine.get(id as usize).copied().unwrap_or(false) {
                continue;
            }
            if s.header.kind == Kind::Order as u32 {
                self.carry_out(id, s.header.tick, s.flags);
                continue;
            }
            let stop_msg = s.header.kind == Kind::Stop as u32;
            if stop_msg && let Some(k) = ids.iter().position(|&i| i == id) {
                self.stopped[k] = true;
            }
            if !stop_msg && self.last_tick[id as usize].is_some_and(|t| s.header.tick <= t) {
                repeated = true;
                continue;
            }
            if !stop_msg {
                self.last_tick[id as usize] = Some(s.header.tick);
                self.pending[id as usize] = self.sup.pid(id).is_some();
                self.forwarded_at = Instant::now();
            }
            s.wake_after = WORLD_ID;
            self.ports.send_sensors(id, &s)?;
        }
        if repeated {
            self.say_again()?;
        }
        let ended = |k: usize, id: u32| self.stopped[k] || self.sup.pid(id).is_none();
        if self.stopped.contains(&true) && ids.iter().enumerate().all(|(k, &id)| ended(k, id)) {
            self.send_up(FrameKind::Bye, 0, &[])?;
        }
        Ok(())
    }

    /// Carries out one of the world's planned faults on local agent `id` (once, however often
    /// the batch that carries it is resent).
    fn carry_out(&mut self, id: u32, tick: u64, order: u32) {
        if !self.orders_done.insert((id, tick, order)) {
            return;
        }
        let action = match Order::from_u32(order) {
            Some(o) => FaultAction::from_order(o),
            None => {
                tracing::warn!("swarm agents: ignored an order {order} for agent {id} (not a fault this build knows)");
                return;
            }
        };
        if matches!(action, FaultAction::Kill | FaultAction::Restart) {
            self.pending[id as usize] = false;
            // What this agent said last belongs to the process that is gone.
            self.latest[id as usize] = None;
        }
        match Supervisor::apply(&mut self.sup, id, action) {
            Ok(_) => tracing::debug!("agents: {} agent {id} at tick {tick} (the world's plan)", action.name()),
            Err(e) => tracing::warn!("swarm agents: agent {id}: {} at tick {tick}: {e}", action.name()),
        }
    }

    /// Up: everything the local agents said about this tick, as one batch.
    fn relay_up(&mut self) -> Result<()> {
        let wait = if self.pending.contains(&true) { Duration::from_millis(1) } else { Duration::ZERO };
        let _ = self.ports.wait(wait, |_| {});
        for &id in self.o.ids {
            let (last_tick, pending, latest, out) =
                (&self.last_tick, &mut self.pending, &mut self.latest, &mut self.out);
            self.ports.receive_commands(id, |c| {
                if c.header.kind == Kind::Command as u32 {
                    if last_tick[id as usize] == Some(c.header.tick) {
                        pending[id as usize] = false;
                    }
                    latest[id as usize] = Some(*c);
                }
                out.push(*c)
            })?;
        }
        if !self.out.is_empty() && (!self.pending.contains(&true) || self.forwarded_at.elapsed() > GATHER) {
            let tick = self.out.iter().map(|c| c.header.tick).max().unwrap_or(0);
            self.send_up(FrameKind::Up, tick, &self.out)?;
            self.out.clear();
        }
        Ok(())
    }

    /// Notes the agents that ended, and tells the world of those that ended unasked (so that
    /// its `--restart-after` can start them again here); true when every agent has ended and
    /// the world has said the run is over for each.
    fn reap_ended(&mut self) -> bool {
        self.reaped.clear();
        self.sup.reap(&mut self.reaped);
        for (id, how) in &self.reaped {
            let k = self.o.ids.iter().position(|i| i == id);
            self.pending[*id as usize] = false;
            if !how.is_clean() {
                tracing::warn!("swarm agents: agent {id} ended ({how})");
            }
            if k.is_some_and(|k| !self.stopped[k]) {
                let gone = Command {
                    header: Header {
                        run_token: self.token,
                        protocol: self.protocol,
                        tick: self.last_tick[*id as usize].unwrap_or(0),
                        sender: *id,
                        kind: Kind::Gone as u32,
                        ..Header::default()
                    },
                    pid: 0,
                    ..Command::default()
                };
                self.latest[*id as usize] = Some(gone);
                self.out.push(gone);
            }
        }
        self.o.ids.iter().enumerate().all(|(k, &id)| self.sup.pid(id).is_none() && self.stopped[k])
    }
}
