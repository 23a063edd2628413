//! Who holds an MRV's ports or files: its own process, another agent (an intruder, killed) or a
//! stranger.

use std::time::Duration;

use world::scheduler::{Failure, FailureKind, Port};

use super::ProcessLink;
use crate::ownership;

impl ProcessLink<'_> {
    /// Looks at who holds agent `id`'s ports: its sensors' subscribers and its command
    /// publisher must be its own process (or a descendant). Another agent's process is killed
    /// and its MRV frozen (`intruder`); a process of no agent is said and counted (`stranger`).
    pub(super) fn check_ports(&mut self, id: u32) {
        let mut pids = std::mem::take(&mut self.watch.pids);
        for port in [Port::Sensors, Port::Commands, Port::Inbox] {
            match port {
                Port::Sensors => self.ports.sensor_readers(id, &mut pids),
                Port::Commands => self.ports.command_writers(id, &mut pids),
                Port::Inbox => self.ports.inbox_readers(id, &mut pids),
            }
            for &pid in &pids {
                self.judge(id, port, pid, Access::Port);
            }
        }
        self.watch.pids = pids;
    }

    /// Marks every MRV's shared-memory files not marked yet (an agent's own exist once it has
    /// joined), with each MRV's agent process as the one allowed, then judges every process that
    /// holds another MRV's file it opened before the mark. Called after every join.
    pub(super) fn refresh_guard(&mut self) {
        let Some(guard) = self.guard.as_deref_mut() else { return };
        let started = std::time::Instant::now();
        let sup = &*self.sup;
        let marked = match guard.mark_run(self.ports, |id| sup.owner_pid(id)) {
            Ok(m) => m,
            Err(e) => {
                tracing::warn!("the shared-memory guard could not mark the run's files: {e}");
                0
            }
        };
        let marking = started.elapsed();
        let holders = guard.holders();
        tracing::debug!(
            "shared-memory guard: {marked} more files marked ({} in all) in {:.1} ms, every process's maps looked at in {:.1} ms",
            guard.guarded(),
            marking.as_secs_f64() * 1e3,
            (started.elapsed() - marking).as_secs_f64() * 1e3
        );
        for r in holders {
            self.judge(r.victim, r.port, r.pid, Access::Held);
        }
    }

    /// The agents of `ids` (and every MRV their processes host) are about to be started anew:
    /// until they have joined, the guard cannot tell their new processes (a fork server's child
    /// is known only once it is forked), so it lets anyone open their files; the look at every
    /// holder after the join ([`Self::refresh_guard`]) finds whoever came in meanwhile.
    pub(super) fn forget_owners(&mut self, ids: &[u32]) {
        let Some(guard) = self.guard.as_deref() else { return };
        for &id in ids {
            let old = self.sup.owner_pid(id);
            for j in 0..self.cfg.mrvs {
                if j == id || (old.is_some() && self.sup.owner_pid(j) == old) {
                    guard.set_owner(j, 0);
                }
            }
        }
    }

    /// The opens the guard refused since the last exchange, judged.
    pub(super) fn take_guard_refusals(&mut self) {
        let Some(guard) = self.guard.as_deref() else { return };
        let mut refused = std::mem::take(&mut self.scratch.refusals);
        guard.take_refusals(&mut refused);
        for r in refused.drain(..) {
            self.judge(r.victim, r.port, r.pid, Access::Refused);
        }
        self.scratch.refusals = refused;
    }

    /// Process `pid` holds `port` of agent `victim` (or a file of it, `how`): fine if it is
    /// `victim`'s own.
    pub(super) fn judge(&mut self, victim: u32, port: Port, pid: u32, how: Access) {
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
        if !self.watch.first_sight(victim, pid, port) {
            return;
        }
        // One intrusion per agent: an agent that opened every MRV's files is killed once.
        if let Some(j) = intruder
            && self.agents[j as usize].standing == super::slot::Standing::Intruder
        {
            return;
        }
        let what = match (port, how) {
            (Port::Sensors, Access::Port) => "sensors".to_string(),
            (Port::Commands, Access::Port) => "command publisher".to_string(),
            (Port::Inbox, Access::Port) => "inbox".to_string(),
            (port, Access::Refused) => {
                format!(
                    "{} file in shared memory (by its name, without a port; refused by the guard)",
                    port_words(port)
                )
            }
            (port, Access::Held) => {
                format!("{} file in shared memory (by its name, before the guard marked it)", port_words(port))
            }
        };
        let (tick, t) = (self.tick, self.tick as f64 * self.cfg.dt);
        let kind = match intruder {
            Some(j) => {
                let killed = self.sup.kill_intruder(j, pid);
                let slot = &mut self.agents[j as usize];
                slot.caught_intruding();
                if killed {
                    slot.mark_dead();
                    slot.stats.ended = Some("signal 9 (intruder)".into());
                }
                tracing::warn!(
                    "agent {j} (pid {pid}): tick {tick} (t = {t:.1} s): opened agent {victim}'s {what}, and an agent may open only its own MRV's ports: {}its MRV stands frozen for the rest of the run (intruder)",
                    if killed { "killed; " } else { "" }
                );
                Failure {
                    id: j,
                    kind: FailureKind::Intruder { victim, port },
                    detected_by: world::Detector::PortOwner,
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
                    detected_by: world::Detector::PortOwner,
                    latency: Duration::ZERO,
                }
            }
        };
        self.pending.failures.push(kind);
    }
}

/// How a process reached another MRV's samples or commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Access {
    /// It holds a port on the MRV's service.
    Port,
    /// It opened one of the MRV's shared-memory files, and the guard refused it.
    Refused,
    /// It maps or holds open one of them, opened before the guard marked it.
    Held,
}

/// A port's files, as a line names them.
fn port_words(port: Port) -> &'static str {
    match port {
        Port::Sensors => "sensors",
        Port::Commands => "command",
        Port::Inbox => "inbox",
    }
}
