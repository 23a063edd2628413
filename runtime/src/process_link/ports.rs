//! Who holds an MRV's ports: its own process, another agent (an intruder, killed) or a stranger.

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
                self.judge(id, port, pid);
            }
        }
        self.watch.pids = pids;
    }

    /// Process `pid` holds `port` of agent `victim`: fine if it is `victim`'s own.
    pub(super) fn judge(&mut self, victim: u32, port: Port, pid: u32) {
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
        let what = match port {
            Port::Sensors => "sensors",
            Port::Commands => "command publisher",
            Port::Inbox => "inbox",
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
        self.found.push(kind);
    }
}
