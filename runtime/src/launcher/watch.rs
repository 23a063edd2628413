//! Watching agent processes: their ends (a child reaped, or a fork server's report), signals
//! to the processes this world started, the end of a run or a session, and the
//! [`Supervisor`] the link drives.

use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill, killpg};
use nix::unistd::Pid;

use super::fork_server::{Offer, Said};
use super::{AgentSupervisor, End, How, Proc, describe};
use crate::ownership;
use crate::process_link::Supervisor;
use world::LinkError;
use world::faults::FaultAction;

impl AgentSupervisor {
    /// Reads what every fork server said: a server that took the offer is asked for the
    /// processes that wait for it; forked pids are taken (only a server's own children);
    /// reported ends are kept for [`Supervisor::reap`]. A server that declined, or whose
    /// process ended, is given up: its waiting processes start as children of the world.
    fn tend_servers(&mut self) {
        for ci in 0..self.servers.len() {
            let Some(server) = self.servers[ci].as_mut() else { continue };
            let was_open = server.conn.offer == Offer::Open;
            let mut said = Vec::new();
            server.conn.poll(&mut said);
            for s in said {
                self.take_said(ci, s);
            }
            let Some(server) = self.servers[ci].as_mut() else { continue };
            let server_ended = server.child.as_mut().and_then(|c| c.try_wait().ok().flatten());
            if let Some(st) = server_ended {
                self.server_ended(ci, describe(st));
            } else if was_open && server.conn.offer == Offer::Declined {
                self.declined(ci);
            }
        }
    }

    fn take_said(&mut self, ci: usize, said: Said) {
        match said {
            Said::Ready { .. } => {
                let Some(server) = self.servers[ci].as_mut() else { return };
                // The candidate is the server, and no agent: its process is taken from its
                // MRVs, which are forked like every other.
                let k = server.candidate;
                if let Proc::Child(c) = std::mem::replace(&mut self.processes[k].state, Proc::Unstarted) {
                    server.child = Some(c);
                }
                let waiting: Vec<usize> = (0..self.processes.len())
                    .filter(|&j| j == k || matches!(self.processes[j].state, Proc::Waiting(w) if w == ci))
                    .collect();
                for j in waiting {
                    if let Err(e) = self.ask_fork(j, ci) {
                        self.unreported.push((j, End::said(format!("not started ({e})"))));
                        self.processes[j].state = Proc::Ended;
                    }
                }
            }
            Said::Forked { first, pid } => {
                let Some(k) = self.forking(ci, first) else { return };
                let server_pid = self.servers[ci].as_ref().and_then(|s| s.child.as_ref()).map(|c| c.id());
                if server_pid.is_some() && ownership::parent_of(pid) == server_pid {
                    self.processes[k].state = Proc::Forked { server: ci, pid };
                } else {
                    tracing::warn!(
                        "{}: the fork server of `{}` says pid {pid}, which is not its child; not an agent of this world",
                        self.processes[k].who(),
                        self.commands[ci].text()
                    );
                    self.processes[k].state = Proc::Ended;
                    self.unreported
                        .push((k, End::said(format!("not forked (the server named pid {pid}, not its child)"))));
                }
            }
            Said::Failed { first, why } => {
                if let Some(k) = self.forking(ci, first) {
                    self.processes[k].state = Proc::Ended;
                    self.unreported.push((k, End::said(format!("not forked ({why})"))));
                }
            }
            Said::Exited { pid, how } => {
                let found = self
                    .processes
                    .iter()
                    .position(|p| matches!(p.state, Proc::Forked { server, pid: q } if server == ci && q == pid));
                if let Some(k) = found {
                    self.processes[k].state = Proc::Ended;
                    // A fork leads a group of its own (the kit's `setpgid`), as a child does.
                    let end = End { how: How::reported(&how), left_behind: sweep_group(pid) };
                    self.unreported.push((k, end));
                }
            }
        }
    }

    /// The process of program `ci` asked for from MRV `first`, if it is being forked.
    fn forking(&self, ci: usize, first: u32) -> Option<usize> {
        let k = self.process_of(first)?;
        matches!(self.processes[k].state, Proc::Forking(c) if c == ci).then_some(k)
    }

    /// The program did not take the offer: its candidate is an agent like any other, and the
    /// processes that waited start as children of the world.
    fn declined(&mut self, ci: usize) {
        let waiting: Vec<usize> = (0..self.processes.len())
            .filter(|&j| matches!(self.processes[j].state, Proc::Waiting(w) if w == ci))
            .collect();
        for j in waiting {
            self.processes[j].state = Proc::Unstarted;
            if let Err(e) = self.spawn_process(j) {
                self.unreported.push((j, End::said(format!("not started ({e})"))));
                self.processes[j].state = Proc::Ended;
            }
        }
    }

    /// A fork server ended (`how`): its agents end with it (each asked for SIGTERM at its
    /// death), and the next start of its program makes a new offer.
    fn server_ended(&mut self, ci: usize, how: String) {
        for k in 0..self.processes.len() {
            match self.processes[k].state {
                Proc::Forked { server, pid } if server == ci => {
                    let _ = kill(Pid::from_raw(pid as i32), Signal::SIGKILL);
                }
                Proc::Forking(c) | Proc::Waiting(c) if c == ci => {}
                _ => continue,
            }
            self.processes[k].state = Proc::Ended;
            self.unreported.push((k, End::said(format!("its fork server ended ({how})"))));
        }
        self.servers[ci] = None;
    }

    /// Whether process `k` still runs (or is about to: asked of a server, waiting for one).
    fn running(&mut self, k: usize) -> bool {
        match &mut self.processes[k].state {
            Proc::Child(c) => match c.try_wait() {
                Ok(Some(st)) => {
                    let end = End { how: How::of(st), left_behind: sweep_group(c.id()) };
                    self.processes[k].state = Proc::Ended;
                    self.unreported.push((k, end));
                    false
                }
                Ok(None) => true,
                Err(_) => {
                    self.processes[k].state = Proc::Ended;
                    false
                }
            },
            Proc::Forked { .. } | Proc::Forking(_) | Proc::Waiting(_) => true,
            _ => false,
        }
    }

    /// SIGKILLs process `k` and waits (up to 2 s for a forked one, whose end its server
    /// reports) until it is gone; its end is not reported as a death. Returns how long that took.
    fn kill_process(&mut self, k: usize) -> Duration {
        let t = Instant::now();
        match &mut self.processes[k].state {
            Proc::Child(c) => {
                let _ = c.kill();
                let _ = c.wait();
                sweep_group(c.id());
            }
            Proc::Forked { pid, .. } => {
                let pid = *pid;
                let _ = kill(Pid::from_raw(pid as i32), Signal::SIGKILL);
                while t.elapsed() < Duration::from_secs(2) && matches!(self.processes[k].state, Proc::Forked { .. }) {
                    self.tend_servers();
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
            _ => {}
        }
        self.processes[k].state = Proc::Ended;
        self.unreported.retain(|(j, _)| *j != k);
        t.elapsed()
    }

    /// SIGTERMs every process still running: after a failed or interrupted start nobody told
    /// the agents that have not joined to stop, and they would sit out the whole grace of
    /// [`Self::shutdown`] (2 s of `swarm bench`'s stop on Ctrl-C).
    pub fn terminate_all(&mut self) {
        for k in 0..self.processes.len() {
            if let Some(pid) = self.process_pid(k)
                && self.running(k)
            {
                let _ = kill(Pid::from_raw(pid as i32), Signal::SIGTERM);
            }
        }
    }

    /// The pid of process `k`, when this world started it (a child, or a server's fork).
    fn process_pid(&self, k: usize) -> Option<u32> {
        match &self.processes[k].state {
            Proc::Child(c) => Some(c.id()),
            Proc::Forked { pid, .. } => Some(*pid),
            _ => None,
        }
    }

    /// Waits up to `grace` for every process to exit, then SIGKILLs and reaps the rest, and
    /// ends the fork servers. Returns how each agent ended.
    pub fn shutdown(&mut self, grace: Duration) -> Vec<(u32, End)> {
        let all: Vec<u32> = (0..self.of.len() as u32).collect();
        let out = self.shutdown_ids(&all, grace);
        for ci in 0..self.servers.len() {
            self.drop_server(ci);
        }
        out
    }

    /// [`Self::shutdown`] of the processes of the agents `ids` only (those told Stop at the end
    /// of a run of a session; the others serve the next run), the servers kept.
    pub fn shutdown_ids(&mut self, ids: &[u32], grace: Duration) -> Vec<(u32, End)> {
        let mut ks: Vec<usize> = ids.iter().filter_map(|&id| self.process_of(id)).collect();
        ks.sort_unstable();
        ks.dedup();
        let started = Instant::now();
        let mut out = Vec::new();
        loop {
            self.tend_servers();
            let running = ks.iter().filter(|&&k| self.running(k)).count();
            self.take_unreported(&ks, &mut out);
            if running == 0 {
                break;
            }
            if started.elapsed() > grace {
                for &k in &ks {
                    if self.running(k) {
                        let ids = self.processes[k].ids();
                        self.kill_process(k);
                        out.extend(ids.map(|id| (id, End::said("signal 9 (killed at shutdown)"))));
                    }
                }
                self.take_unreported(&ks, &mut out);
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        out.sort_by_key(|(id, _)| *id);
        out
    }

    /// Moves the reported ends of the processes `ks` into `out`, one row per MRV.
    fn take_unreported(&mut self, ks: &[usize], out: &mut Vec<(u32, End)>) {
        let mut i = 0;
        while i < self.unreported.len() {
            if ks.contains(&self.unreported[i].0) {
                let (k, how) = self.unreported.swap_remove(i);
                out.extend(self.processes[k].ids().map(|id| (id, how.clone())));
            } else {
                i += 1;
            }
        }
    }

    /// Signals agent `id`'s process, only if this world started it: the pid an agent reports in
    /// its hello is a claim, and a claim is never the target of a signal (a hostile hello could
    /// name the world, another process, or -1). A forked agent's pid is its server's word,
    /// taken only after it was found to be the server's child.
    fn signal(&self, id: u32, sig: Signal) -> Result<(), LinkError> {
        let Some(k) = self.process_of(id) else {
            return Err(LinkError::Agents(format!("agent {id} has no process of this world")));
        };
        match &self.processes[k].state {
            Proc::Child(_) | Proc::Forked { .. } => {
                let pid = self.process_pid(k).unwrap_or(0);
                kill(Pid::from_raw(pid as i32), sig)
                    .map_err(|e| LinkError::Agents(format!("{sig} to agent {id} (pid {pid}): {e}")))
            }
            Proc::Remote => {
                Err(LinkError::Agents(format!("agent {id} is on another host: its faults are planned there")))
            }
            Proc::External(_) => Err(LinkError::Agents(format!(
                "agent {id} was started elsewhere: the world signals only the processes it spawned"
            ))),
            _ => Err(LinkError::Agents(format!("agent {id} has no process of this world"))),
        }
    }
}

impl Supervisor for AgentSupervisor {
    fn tend(&mut self) {
        for b in &mut self.bridges {
            b.tend();
        }
        self.tend_servers();
    }

    fn join_hint(&self, id: u32) -> Option<String> {
        match self.program(id) {
            super::Program::Controller(i) => Some(format!(
                "agent {id} runs --controller {}: its load or mrv_controller_new did not return",
                self.controllers[i].text()
            )),
            _ => None,
        }
    }

    fn settle(&mut self, id: u32) {
        let Some(k) = self.process_of(id) else { return };
        // The fork said hello, so its server has forked it and is about to say its pid.
        let t = Instant::now();
        while matches!(self.processes[k].state, Proc::Forking(_)) && t.elapsed() < Duration::from_secs(1) {
            self.tend_servers();
            if matches!(self.processes[k].state, Proc::Forking(_)) {
                std::thread::sleep(Duration::from_micros(200));
            }
        }
    }

    fn expects_word(&self) -> bool {
        self.servers.iter().flatten().any(|s| s.conn.offer == Offer::Open)
    }

    fn is_remote(&self, id: u32) -> bool {
        self.process_of(id).is_some_and(|k| matches!(self.processes[k].state, Proc::Remote))
    }

    fn refusal_is_real(&mut self) -> bool {
        self.ns.live_node_names().iter().any(|n| n.starts_with("refused-"))
    }

    fn reap(&mut self, out: &mut Vec<(u32, End)>) {
        self.tend_servers();
        for k in 0..self.processes.len() {
            let candidate_of = self
                .servers
                .iter()
                .position(|s| s.as_ref().is_some_and(|s| s.candidate == k && s.conn.offer == Offer::Open));
            if !self.running(k)
                && let Some(ci) = candidate_of
                && let Some(s) = self.servers[ci].as_mut()
            {
                // The offer's process ended before it answered: no server.
                s.conn.close();
                self.declined(ci);
            }
        }
        for (k, how) in std::mem::take(&mut self.unreported) {
            out.extend(self.processes[k].ids().map(|id| (id, how.clone())));
        }
    }

    fn probe(&mut self, id: u32) -> Option<bool> {
        let k = self.process_of(id)?;
        match &self.processes[k].state {
            Proc::External(Some(pid)) => {
                let gone = matches!(kill(Pid::from_raw(*pid as i32), None), Err(nix::errno::Errno::ESRCH));
                if gone {
                    // iceoryx2's dead-node detection frees what the dead agent held (its one
                    // command publisher), so that it can join again.
                    self.ns.cleanup_dead_nodes();
                    self.processes[k].state = Proc::Ended;
                }
                Some(!gone)
            }
            _ => None,
        }
    }

    fn apply(&mut self, id: u32, action: FaultAction) -> Result<Option<Duration>, LinkError> {
        let Some(k) = self.process_of(id) else {
            return Err(LinkError::Agents(format!("agent {id} has no process of this world")));
        };
        if matches!(self.processes[k].state, Proc::Remote) {
            // The link sent the order down the agent's own channel; its host carries it out.
            return Ok(None);
        }
        match action {
            FaultAction::Kill => {
                self.signal(id, Signal::SIGKILL)?;
                Ok(Some(self.kill_process(k)))
            }
            FaultAction::Stop => self.signal(id, Signal::SIGSTOP).map(|_| None),
            FaultAction::Continue => self.signal(id, Signal::SIGCONT).map(|_| None),
            FaultAction::Restart => {
                if matches!(self.processes[k].state, Proc::External(_)) {
                    return Err(LinkError::Agents(format!("agent {id} was started elsewhere: restart it there")));
                }
                self.ns.cleanup_dead_nodes();
                // Descriptors opened since the first spawn (connections of joined agents).
                self.fds_sealed = false;
                self.spawn(id).map_err(|e| LinkError::Agents(format!("respawning agent {id}: {e}")))?;
                Ok(None)
            }
        }
    }

    fn spawn_fresh(&mut self, ids: &[u32]) -> Result<(), LinkError> {
        // One look for dead nodes for them all (it reads every node of the run).
        self.ns.cleanup_dead_nodes();
        self.fds_sealed = false;
        let mut ks: Vec<usize> = ids.iter().filter_map(|&id| self.process_of(id)).collect();
        ks.dedup();
        for k in ks {
            if !self.running(k) {
                self.spawn_process(k)
                    .map_err(|e| LinkError::Agents(format!("spawning {}: {e}", self.processes[k].who())))?;
            }
        }
        Ok(())
    }

    fn detector(&self) -> world::Detector {
        world::Detector::Waitpid
    }

    fn hello(&mut self, id: u32, pid: u32) {
        let Some(k) = self.process_of(id) else { return };
        if let Proc::External(p) = &mut self.processes[k].state {
            *p = Some(pid);
        }
        // The program an offer was made to said hello as its agent: it is no fork server.
        if let Some(ci) = self.servers.iter().position(|s| {
            s.as_ref().is_some_and(|s| s.candidate == k && s.conn.offer == Offer::Open && s.conn.pid == pid)
        }) && let Some(s) = self.servers[ci].as_mut()
        {
            s.conn.close();
            self.declined(ci);
        }
    }

    fn owner_pid(&self, id: u32) -> Option<u32> {
        self.pid(id)
    }

    fn agent_with_pid(&self, pid: u32) -> Option<u32> {
        (0..self.processes.len()).find(|&k| self.process_pid(k) == Some(pid)).map(|k| self.processes[k].first)
    }

    fn kill_intruder(&mut self, id: u32, pid: u32) -> bool {
        let Some(k) = self.process_of(id) else { return false };
        let Some(own) = self.process_pid(k) else { return false };
        // The process that opened the port may be a child of the agent's own.
        if pid != own {
            let _ = kill(Pid::from_raw(pid as i32), Signal::SIGKILL);
        }
        self.kill_process(k);
        true
    }
}

impl Drop for AgentSupervisor {
    fn drop(&mut self) {
        // Never leave a child behind, whatever path led here.
        for b in &mut self.bridges {
            if let Some(c) = &mut b.child {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        for p in &mut self.processes {
            match &mut p.state {
                Proc::Child(c) => {
                    let _ = c.kill();
                    let _ = c.wait();
                }
                Proc::Forked { pid, .. } => {
                    let _ = kill(Pid::from_raw(*pid as i32), Signal::SIGKILL);
                }
                _ => {}
            }
        }
        for ci in 0..self.servers.len() {
            self.drop_server(ci);
        }
    }
}

/// Kills what is left of the process group that the world's child `leader` led (every child
/// of the world starts a group of its own, and what it forks stays in it unless it leaves):
/// `Some(what)` when a process was left behind, said as a line says it ("1 process",
/// "3 processes"). A group outlives its leader's pid, which the kernel does not reuse while
/// the group has a member, so the group named is the child's.
pub(super) fn sweep_group(leader: u32) -> Option<String> {
    let group = Pid::from_raw(leader as i32);
    killpg(group, None).ok()?;
    let members = group_members(leader);
    let _ = killpg(group, Signal::SIGKILL);
    Some(match members {
        1 => "1 process".into(),
        n if n > 1 => format!("{n} processes"),
        _ => "processes".into(),
    })
}

/// How many processes are in group `group` (read from `/proc`; 0 where it cannot be read).
fn group_members(group: u32) -> usize {
    let Ok(dir) = std::fs::read_dir("/proc") else { return 0 };
    dir.flatten()
        .filter(|e| e.file_name().to_str().is_some_and(|n| n.bytes().all(|b| b.is_ascii_digit())))
        .filter_map(|e| std::fs::read_to_string(e.path().join("stat")).ok())
        .filter(|stat| {
            // `pid (comm) state ppid pgrp …`: comm may hold spaces and parentheses.
            stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().nth(2)?.parse::<u32>().ok())
                == Some(group)
        })
        .count()
}
