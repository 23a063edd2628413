//! Every message an agent sends the world, while a tick is open or while it joins.

use std::time::{Duration, Instant};

use ipc::clock::monotonic_ns;
use ipc::ports::{EVENT_REFUSED, mrv_of};
use ipc::{Command, Declaration, Declared, DropReason, Kind, drop_detail, validate_command, validate_hello};
use world::scheduler::{Failure, FailureKind, LinkError, Port};

use super::ProcessLink;
use super::slot::{LateFate, Notice, Taken};
use crate::ownership;

/// Wake events for one MRV in one tick past which the world names it (once a run): an agent
/// signals once an answer, and a hello and an answer may share a tick.
pub const WAKE_FLOOD: u32 = 16;

/// A declaration in a few words: `hops, target_x [m]; modes follows_relay`.
fn describe(d: &Declared) -> String {
    let values: Vec<String> = d
        .values
        .iter()
        .map(|c| if c.unit.is_empty() { c.name.clone() } else { format!("{} [{}]", c.name, c.unit) })
        .collect();
    let mut s = if values.is_empty() { "no values".to_string() } else { values.join(", ") };
    if !d.modes.is_empty() {
        s = format!("{s}; modes {}", d.modes.join(", "));
    }
    s
}

/// Whether a hello says its agent serves run after run.
fn h_serves_runs(c: &Command) -> bool {
    c.header.flags & ipc::header_flags::SERVES_RUNS != 0
}

impl ProcessLink<'_> {
    /// Handles one message from agent `id`'s command service while tick `tick` is open.
    pub(super) fn handle(&mut self, id: u32, c: &Command, tick: u64, commands: &mut [Command]) {
        let h = &c.header;
        if self.cfg.previous_token.is_some_and(|t| t == h.run_token) {
            // The run before this one on the same ports (a late answer of a warm agent): not
            // this run's to count.
            return;
        }
        if h.kind == Kind::Hello as u32 {
            self.handle_hello(id, c, tick);
        } else if h.kind == Kind::Declare as u32 {
            self.handle_declare(id, c);
        } else if h.kind == Kind::Gone as u32
            && h.run_token == self.cfg.run_token
            && h.sender == id
            && h.protocol == self.cfg.protocol
            && self.sup.is_remote(id)
        {
            self.agents[id as usize].gone_on_its_host();
        } else {
            self.handle_command(id, c, tick, commands);
        }
    }

    /// A hello: accepted if it is valid and comes from the agent's own process, else refused
    /// with a reason (once per reason).
    fn handle_hello(&mut self, id: u32, c: &Command, tick: u64) {
        let h = &c.header;
        match validate_hello(c, &self.expectation(id, tick), self.cfg.scenario_hash) {
            Ok(()) => self.accept_hello(id, c),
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
    }

    /// A valid hello joins the run only if its command publisher is the agent's: a pid in a
    /// hello is a claim, the publisher's node names the process that opened it.
    fn accept_hello(&mut self, id: u32, c: &Command) {
        self.sup.settle(id);
        let mut pids = std::mem::take(&mut self.watch.pids);
        self.ports.command_writers(id, &mut pids);
        let writer = pids.first().copied().filter(|&p| p != 0);
        for &pid in &pids {
            self.judge(id, Port::Commands, pid, super::ports::Access::Port);
        }
        self.watch.pids = pids;
        if let (Some(owner), false) = (self.sup.owner_pid(id), self.sup.is_remote(id))
            && !writer.is_some_and(|w| ownership::descends_from(w, owner))
        {
            let who = writer.map_or("gone".to_string(), |w| format!("pid {w}'s"));
            let why = format!(
                "its command publisher is {who}, not the process the world started for agent {id} (pid {owner})"
            );
            self.refuse(id, c.pid, why);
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
        self.agents[id as usize].joined_as(pid, h_serves_runs(c));
        self.take_declaration(id, c);
        self.sup.hello(id, pid);
    }

    /// A declaration of the agent's own values and modes, kept for the hello that follows it.
    /// One of another run or sender, or of another protocol, is dropped like such a command.
    fn handle_declare(&mut self, id: u32, c: &Command) {
        let h = &c.header;
        let r = if h.run_token != self.cfg.run_token {
            Some(DropReason::WrongRun)
        } else if h.sender != id {
            Some(DropReason::WrongSender)
        } else if h.protocol != self.cfg.protocol {
            Some(DropReason::WrongProtocol)
        } else {
            None
        };
        match r {
            Some(r) => self.drop_reason(r),
            None => self.agents[id as usize].telemetry.pending = Some(Declared::from_wire(&Declaration::of_command(c))),
        }
    }

    /// The hello `c` of agent `id` was accepted: its declaration (if it sets
    /// [`ipc::header_flags::DECLARES`]) becomes the MRV's for the run; a restarted agent's must
    /// be the first one's. Whatever is wrong is said once and costs only the record of values.
    fn take_declaration(&mut self, id: u32, c: &Command) {
        let declares = c.header.flags & ipc::header_flags::DECLARES != 0;
        let t = &mut self.agents[id as usize].telemetry;
        let pending = t.pending.take();
        let (now, problem) = match (declares, pending) {
            (false, None) => (None, None),
            (false, Some(_)) => {
                (None, Some("a declaration came, but its hello does not set DECLARES (flag 2): ignored".to_string()))
            }
            (true, None) => (None, Some("its hello sets DECLARES, but no declaration came before it".to_string())),
            (true, Some(Err(e))) => (None, Some(format!("its declaration is refused: {e}"))),
            (true, Some(Ok(d))) => (Some(d).filter(|d| !d.is_empty()), None),
        };
        let problem = if !t.fixed {
            t.fixed = true;
            t.declared = now;
            problem.map(|p| format!("{p}; its values are not recorded, its MRV runs on"))
        } else if t.declared != now && !t.values_off {
            t.values_off = true;
            let said = |d: &Option<Declared>| d.as_ref().map_or("nothing".to_string(), describe);
            Some(format!(
                "its restarted agent declares {}, its first declared {}: its values are recorded as missing from now on",
                said(&now),
                said(&t.declared)
            ))
        } else {
            problem
        };
        if let Some(p) = problem
            && self.cfg.announce
            && self.agents[id as usize].said.first(super::slot::Notice::Declaration)
        {
            tracing::warn!("agent {id}: {p}");
        }
    }

    /// Makes the values of agent `id`'s applied command `c` what the record keeps (the declared
    /// count, each finite or NaN); the first defect of the agent is said, all are counted.
    fn check_values(&mut self, id: u32, tick: u64, c: &mut Command) {
        let slot = &mut self.agents[id as usize];
        let t = &slot.telemetry;
        if t.values_off {
            c.clear_values(t.declared.as_ref().map_or(0, |d| d.values.len()));
            return;
        }
        let Some(defect) = ipc::sanitise_values(t.declared.as_ref(), c) else { return };
        slot.stats.bad_values += 1;
        if self.cfg.announce && slot.said.first(super::slot::Notice::Values) {
            tracing::warn!(
                "agent {id}: tick {tick} (t = {:.1} s): {}; recorded as missing, its command applied (first bad value of this agent; all are counted in summary.json's processes.agents[{id}].bad_values)",
                tick as f64 * self.cfg.dt,
                defect.said(slot.telemetry.declared.as_ref()),
            );
        }
    }

    /// A command: applied, a revival, late, or dropped for what it says.
    fn handle_command(&mut self, id: u32, c: &Command, tick: u64, commands: &mut [Command]) {
        let i = id as usize;
        let h = &c.header;
        match validate_command(c, &self.expectation(id, tick)) {
            Ok(()) => match self.agents[i].take_current(Instant::now()) {
                Taken::Applied => {
                    commands[i] = *c;
                    self.check_values(id, tick, &mut commands[i]);
                    self.agents[i].applied += 1;
                    self.progress();
                    if let Some(p) = self.profile.as_mut() {
                        p.command(id, c, monotonic_ns());
                    }
                }
                Taken::Revived => self.pending.revived.push(id),
                Taken::Stale => self.drop_reason(DropReason::StaleTick),
            },
            // Late, but is it a command of this agent at all? Only a valid one counts.
            Err(DropReason::StaleTick) if h.run_token == self.cfg.run_token && h.sender == id => {
                self.handle_late(id, c, tick, commands);
            }
            Err(r) if r.is_payload() && self.agents[i].waiting() => {
                // It answered, and what it said is unusable: its MRV holds its last valid command.
                self.agents[i].take_unusable(Instant::now());
                self.progress();
                self.drop_reason(r);
                self.pending.drops.push((id, r));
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

    /// A command of this agent for an earlier tick.
    fn handle_late(&mut self, id: u32, c: &Command, tick: u64, commands: &mut [Command]) {
        let i = id as usize;
        let answers = c.header.tick;
        if let Err(r) = validate_command(c, &self.expectation(id, answers)) {
            self.drop_reason(r);
            if r.is_payload() {
                self.say_drop(id, tick, c);
            }
            return;
        }
        let realtime = self.cfg.realtime_period.is_some();
        let late = self.agents[i].take_late(Instant::now(), realtime, answers >= commands[i].header.tick);
        match late.fate {
            LateFate::Applied => {
                commands[i] = *c;
                self.check_values(id, answers, &mut commands[i]);
                self.agents[i].applied += 1;
                self.say_late(id, tick, answers);
            }
            LateFate::Older => {}
            LateFate::Stale => self.drop_reason(DropReason::StaleTick),
        }
        if late.revived {
            self.pending.revived.push(id);
        }
    }

    /// The tick the world waits for got one more answer.
    fn progress(&mut self) {
        self.clock.progress(Instant::now());
    }

    /// The first drop of each reason of agent `id`, on stderr: the field, its value, the tick.
    pub(super) fn say_drop(&mut self, id: u32, tick: u64, c: &Command) {
        let Some((reason, field)) = drop_detail(c, &self.limits_of(id)) else { return };
        if !self.cfg.announce || !self.agents[id as usize].said.first(Notice::Drop(reason)) {
            return;
        }
        tracing::warn!(
            "agent {id}: tick {tick} (t = {:.1} s): answer dropped as {} ({field}: {}); its MRV holds its last valid command (first {} drop of this agent; all are counted in summary.json)",
            tick as f64 * self.cfg.dt,
            reason.name(),
            reason.rule(),
            reason.name()
        );
    }

    /// The first late command applied in real time, on stderr.
    pub(super) fn say_late(&mut self, id: u32, tick: u64, answered: u64) {
        let age = tick.saturating_sub(answered);
        let i = id as usize;
        if !self.cfg.announce
            || self.cfg.quiet
            || age < u64::from(self.cfg.late_warn_ticks)
            || !self.agents[i].said.first(Notice::Late)
        {
            return;
        }
        tracing::warn!(
            "agent {id}: tick {tick} (t = {:.1} s): late: its newest command answers tick {answered} ({age} tick{} old); the world applies the newest command it has (ages are in summary.json)",
            tick as f64 * self.cfg.dt,
            if age == 1 { "" } else { "s" }
        );
    }

    /// Moves the drops of this exchange into `failures`.
    pub(crate) fn take_drops(&mut self, failures: &mut Vec<Failure>) {
        self.take_guard_refusals();
        failures.append(&mut self.pending.failures);
        for (id, r) in self.pending.drops.drain(..) {
            failures.push(Failure {
                id,
                kind: FailureKind::Dropped(r),
                detected_by: world::Detector::Receipt,
                latency: Duration::ZERO,
            });
        }
    }

    pub(crate) fn drain(&mut self, id: u32, tick: u64, commands: &mut [Command]) -> Result<(), LinkError> {
        let mut got = std::mem::take(&mut self.scratch.got);
        got.clear();
        let received = self.ports.receive_commands(id, |c| got.push(*c));
        if let Err(e) = received {
            self.scratch.got = got;
            return Err(e.into());
        }
        for c in &got {
            let h = &c.header;
            if h.kind == Kind::Command as u32
                && h.run_token == self.cfg.run_token
                && h.sender == id
                && let Some(log) = self.schedule.as_mut()
            {
                log.answered(id, h.tick);
            }
            self.handle(id, c, tick, commands);
        }
        self.scratch.got = got;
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
        self.scratch.events.clear();
        let mut refusals = 0u64;
        let events = &mut self.scratch.events;
        self.ports.wait(timeout, |e| {
            if e.as_value() == EVENT_REFUSED {
                refusals += 1;
            } else if let Some(id) = mrv_of(e) {
                events.push(id);
            }
        })?;
        if refusals > 0 {
            if self.sup.refusal_is_real() {
                self.counts.refused += refusals;
            } else {
                if self.counts.stray_refusals == 0 && self.cfg.announce {
                    tracing::warn!(
                        "a refusal event (id 0) came from a process that is no refused agent; not counted as a refusal (the closing line counts any more)"
                    );
                }
                self.counts.stray_refusals += refusals;
            }
        }
        let woke = !self.scratch.events.is_empty();
        let mut ids = std::mem::take(&mut self.scratch.events);
        for &id in &ids {
            if id < self.cfg.mrvs {
                self.count_wake(id, tick);
            }
        }
        ids.sort_unstable();
        ids.dedup();
        for &id in &ids {
            // A second wake-up in a tick is read only while the MRV still owes its answer: a
            // flood of events for an MRV that answered costs the world a wake-up, not a drain
            // (a hello or a restart's answer is the first event of its tick, and a quiet slice
            // sweeps everything anyway).
            if id < self.cfg.mrvs {
                let a = &self.agents[id as usize];
                if a.wakes <= 1 || a.waiting() {
                    self.drain(id, tick, commands)?;
                }
            }
        }
        self.scratch.events = ids;
        Ok(woke)
    }

    /// One wake event for MRV `id` in tick `tick`: those beyond the first of a tick are counted
    /// (`extra_wakes`), and past [`WAKE_FLOOD`] in one tick the MRV is named once.
    fn count_wake(&mut self, id: u32, tick: u64) {
        let a = &mut self.agents[id as usize];
        if a.wake_tick != tick {
            a.wake_tick = tick;
            a.wakes = 0;
        }
        a.wakes = a.wakes.saturating_add(1);
        if a.wakes > 1 {
            a.stats.extra_wakes += 1;
        }
        if a.wakes > WAKE_FLOOD && a.said.first(Notice::Flood) && self.cfg.announce {
            tracing::warn!(
                "agent {id}: tick {tick}: its wake event was signalled more than {WAKE_FLOOD} times in one tick; counted (processes.agents[{id}].extra_wakes), and read only while it owes an answer (an event names no sender: its agent or another process)"
            );
        }
    }
}
