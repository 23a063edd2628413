//! One lockstep tick: publish every sample, gather the answers until the deadline, note
//! deaths; and the [`AgentLink`] the scheduler drives.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use ipc::barrier::Answers;
use ipc::clock::monotonic_ns;
use ipc::{Command, Inbox, SensorSample, Wake};
use world::faults::FaultAction;
use world::scheduler::{AgentLink, Asked, Detector, Failure, FailureKind, LinkError, RestartCause};

use super::port_watch::PortWatch;
use super::{ProcessLink, SLICE, STALL, Turn};

impl ProcessLink<'_> {
    /// Publishes tick `tick`'s samples to `to` (stamped with run token, protocol and send time),
    /// each after its inbox when messages are on (`inboxes` is empty when they are off).
    pub fn publish(
        &mut self,
        tick: u64,
        to: &[u32],
        samples: &[SensorSample],
        inboxes: &[Inbox],
    ) -> Result<(), LinkError> {
        self.tick = tick;
        let due = self.clock.begin_tick(Instant::now());
        if due.offer {
            self.ports.offer_spec();
        }
        if due.tend {
            self.sup.tend();
        }
        self.tend_joining(tick)?;
        // Every agent's ports are looked at once per SWEEP_TICKS ticks, a window of them per tick.
        let n = self.cfg.mrvs;
        for _ in 0..PortWatch::window(n) {
            let id = self.watch.next(n);
            self.check_ports(id);
        }
        if let Some(p) = self.profile.as_mut() {
            p.tick_start(monotonic_ns());
        }
        // Under the barrier each group of agents is woken as soon as its samples are out, so
        // that they step while the world publishes to the rest, and collected as soon as it
        // has answered; a tick that sends blank samples after the others (a silent agent, a
        // replay) wakes everyone at its end and collects them all at once.
        let pipelined = self
            .barrier
            .filter(|_| self.replay_blanks.is_none() && to.is_sorted() && !self.agents.iter().any(|a| a.owes_blank()));
        self.collect_by_group = pipelined.is_some();
        if let Some(b) = self.barrier {
            let blanks = self.replay_blanks.as_ref().map_or(0, Vec::len);
            let agents = &self.agents;
            b.expect_groups(pipelined.map(|_| {
                to.iter().copied().filter(|&id| agents[id as usize].standing != super::slot::Standing::Intruder)
            }));
            b.expect(u32::try_from(to.len() + blanks).unwrap_or(u32::MAX));
        }
        let wake_after = if !self.cfg.wake.polls() && self.cfg.realtime_period.is_none() && self.barrier.is_none() {
            ipc::WORLD_ID
        } else {
            ipc::NO_WAKE
        };
        for &id in to {
            if let Some(b) = pipelined {
                b.published_below(id);
            }
            if self.agents[id as usize].standing == super::slot::Standing::Intruder {
                // Killed this tick: the world freezes its MRV once it hears of it.
                continue;
            }
            let sample = &samples[id as usize];
            // As `stamped` makes it, but in the loaned chunk.
            let header = ipc::Header {
                run_token: self.cfg.run_token,
                protocol: self.cfg.protocol,
                tick,
                sent_ns: monotonic_ns(),
                ..sample.header
            };
            if let Some(inbox) = inboxes.get(id as usize) {
                // Before the sample: an agent that has the sample has its inbox.
                self.ports.publish_inbox(id, inbox, ipc::Header { kind: ipc::Kind::Sensors as u32, ..header })?;
            }
            if let Some(p) = self.profile.as_mut() {
                p.sent(id, header.sent_ns);
            }
            self.ports.publish_sensors_stamped(id, sample, |s| {
                s.header = header;
                s.wake_after = wake_after;
                s.recipient = id;
            })?;
            self.agents[id as usize].sample_sent();
            if let Some(log) = self.schedule.as_mut() {
                log.sent(id, tick, false);
            }
        }
        // An agent whose MRV stands frozen because it fell silent still gets a sample each tick
        // (nothing sensed: the MRV does not move), so that one that skipped a tick can answer
        // and come back; one stopped by the plan or dead gets none.
        let wake_blank = self.agents_may_block();
        if let Some(ids) = self.replay_blanks.take() {
            // A replay sends the blank samples the recording says were answered, and waits
            // for their answers as for any other.
            for &id in &ids {
                self.send_blank(id, tick, wake_after, wake_blank)?;
                self.agents[id as usize].sample_sent();
            }
        }
        for id in 0..self.cfg.mrvs {
            let i = id as usize;
            if self.agents[i].owes_blank() {
                self.send_blank(id, tick, wake_after, wake_blank)?;
                if let Some(log) = self.schedule.as_mut() {
                    log.sent(id, tick, true);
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
        self.clock.samples_out(Instant::now());
        Ok(())
    }

    /// A blank sample of tick `tick` (nothing sensed) to agent `id`, woken if `wake`.
    fn send_blank(&mut self, id: u32, tick: u64, wake_after: u32, wake: bool) -> Result<(), LinkError> {
        let s = self.stamped(SensorSample::blank(tick as f64 * self.cfg.dt), id, tick, wake_after);
        self.ports.publish_sensors(id, &s)?;
        if wake {
            self.ports.wake(id)?;
        }
        Ok(())
    }

    /// Sample `s` of tick `tick` addressed to agent `id`, stamped with the run's token, protocol
    /// and the send time.
    pub(super) fn stamped(&self, mut s: SensorSample, id: u32, tick: u64, wake_after: u32) -> SensorSample {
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
    pub(super) fn agents_may_block(&self) -> bool {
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
        let all: Vec<u32> = (0..self.cfg.mrvs).collect();
        self.stop(&all);
    }

    /// Tells the live agents among `ids` that the run is over.
    pub fn stop(&mut self, ids: &[u32]) {
        for &id in ids {
            if self.agents[id as usize].is_in() {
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
        if !self.clock.stalled(Instant::now(), STALL) {
            return Ok(());
        }
        // Under the barrier nobody can sleep through a tick (the futex wait compares the tick
        // word), and a wake-up here would rouse every agent that already answered: at N = 1,024
        // with 60 ms ticks that was a dozen needless wake-ups of a thousand processes per tick.
        if self.barrier.is_none() {
            for id in 0..self.cfg.mrvs {
                if self.agents[id as usize].waiting() && !self.agents[id as usize].is_dead() {
                    self.ports.wake(id)?;
                }
            }
        }
        self.clock.woke_waiting(Instant::now());
        Ok(())
    }

    /// Notes deaths (`reap` reports each once) and fails every waiting agent that is dead.
    pub(crate) fn check_deaths(&mut self, failures: &mut Vec<Failure>) {
        self.scratch.reaped.clear();
        self.sup.reap(&mut self.scratch.reaped);
        let reaped = std::mem::take(&mut self.scratch.reaped);
        for (id, how) in &reaped {
            let i = *id as usize;
            if i < self.agents.len() {
                self.agents[i].mark_dead();
                self.agents[i].stats.ended = Some(how.to_string());
            }
        }
        self.scratch.reaped = reaped;
        for i in 0..self.agents.len() {
            if self.agents[i].waiting() && self.agents[i].is_dead() {
                self.agents[i].turn = Turn::Idle;
                let by = if self.agents[i].take_bridge_report() { Detector::Bridge } else { self.sup.detector() };
                self.say_died(i as u32, by);
                failures.push(self.failure(i as u32, FailureKind::Died, by));
            }
        }
    }

    /// An unplanned death, on stderr, with how the process ended.
    pub(super) fn say_died(&self, id: u32, by: Detector) {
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

    pub(super) fn failure(&self, id: u32, kind: FailureKind, by: Detector) -> Failure {
        let since = self.agents[id as usize].stats.last_seen.unwrap_or(self.clock.tick_started);
        Failure { id, kind, detected_by: by, latency: since.elapsed() }
    }

    /// The next wait's length under an event policy: a slice once the poll budget is spent;
    /// before, zero, after a look at every waiting agent when nobody notifies.
    pub(super) fn polling_budget(
        &mut self,
        deadline: Instant,
        to: &[u32],
        tick: u64,
        commands: &mut [Command],
    ) -> Result<Duration, LinkError> {
        let polling_phase = self.cfg.wake.poll_budget().is_none_or(|b| self.clock.tick_started.elapsed() < b);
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
    pub(crate) fn gather(
        &mut self,
        tick: u64,
        to: &[u32],
        commands: &mut [Command],
        failures: &mut Vec<Failure>,
    ) -> Result<(), LinkError> {
        let deadline = self.clock.tick_started + self.cfg.deadline;
        let mut remaining = to.iter().filter(|&&id| self.agents[id as usize].waiting()).count();
        let mut last_probe = Instant::now();
        // The countdown reached zero with an answer still missing (a late answer of an earlier
        // tick counted down): from then on this tick waits in short sleeps, not on the page.
        let mut hinted = false;
        while remaining > 0 {
            let budget = if let Some(b) = self.barrier {
                let left = deadline.saturating_duration_since(Instant::now()).max(Duration::from_micros(100));
                let answers = if hinted {
                    std::thread::sleep(Duration::from_millis(1).min(left));
                    Answers::Waiting
                } else {
                    let poll = self
                        .cfg
                        .wake
                        .poll_budget()
                        .unwrap_or_default()
                        .saturating_sub(self.clock.tick_started.elapsed());
                    if self.collect_by_group {
                        b.wait_groups(SLICE.min(left), poll)
                    } else if b.wait_answers(SLICE.min(left), poll) {
                        Answers::All
                    } else {
                        Answers::Waiting
                    }
                };
                let all = answers == Answers::All;
                hinted |= all;
                if let Answers::Groups(mask) = answers {
                    // Some groups answered, the others still step: collect these and wait
                    // again (the count of who is left waits for the whole tick's end).
                    for g in (0..ipc::barrier::MAX_GROUPS).filter(|g| mask & (1 << g) != 0) {
                        let ids = b.group_ids(g, self.cfg.mrvs);
                        let (from, until) =
                            (to.partition_point(|&id| id < ids.start), to.partition_point(|&id| id < ids.end));
                        for &id in &to[from..until] {
                            if self.agents[id as usize].waiting() {
                                self.drain(id, tick, commands)?;
                            }
                        }
                    }
                    if Instant::now() < deadline && !self.stop.load(Ordering::Relaxed) {
                        continue;
                    }
                }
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
                if self.clock.offer_due(Instant::now()) {
                    self.ports.offer_spec();
                }
                if last_probe.elapsed() > Duration::from_millis(20) {
                    last_probe = Instant::now();
                    for &id in to {
                        if self.agents[id as usize].waiting() && self.sup.probe(id) == Some(false) {
                            self.agents[id as usize].died(None);
                            self.say_died(id, Detector::DeadNode);
                            failures.push(self.failure(id, FailureKind::Died, Detector::DeadNode));
                        }
                    }
                }
            }
            remaining = to.iter().filter(|&&id| self.agents[id as usize].waiting()).count();
            if remaining > 0 && Instant::now() >= deadline {
                for &id in to {
                    if self.agents[id as usize].waiting() {
                        self.agents[id as usize].missed();
                        failures.push(self.failure(id, FailureKind::Silent, Detector::Deadline));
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
        asked: Asked<'_>,
        commands: &mut [Command],
        failures: &mut Vec<Failure>,
    ) -> Result<(), LinkError> {
        let Asked { tick, to, samples, inboxes } = asked;
        self.drain_silent(tick, commands)?;
        self.publish(tick, to, samples, inboxes)?;
        self.gather(tick, to, commands, failures)?;
        self.take_drops(failures);
        if let Some(p) = self.profile.as_mut() {
            p.gathered(monotonic_ns());
        }
        Ok(())
    }

    fn inject(&mut self, action: FaultAction, id: u32, tick: u64) -> Result<Option<Duration>, LinkError> {
        let result = self.carry_out(action, id, tick);
        let joins_later = self.joins_later(id);
        if let Some(log) = self.schedule.as_mut() {
            let outcome = match &result {
                Ok(l) => Ok(l.map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))),
                Err(LinkError::RestartFailed { cause, .. }) => Err(cause.to_string()),
                Err(_) => return result,
            };
            let action = action.name().to_string();
            log.schedule.injections.push(crate::schedule::Injection { tick, mrv: id, action, outcome, joins_later });
        }
        result
    }

    fn retire(&mut self, id: u32, in_row: u32, tick: u64) {
        self.agents[id as usize].retire();
        if self.cfg.announce {
            tracing::warn!(
                "agent {id}: tick {tick} (t = {:.1} s): frozen for the rest of the run: {in_row} dropped or held answers in a row (faults.max_consecutive_drops)",
                tick as f64 * self.cfg.dt
            );
        }
    }

    fn revived(&mut self, out: &mut Vec<u32>) {
        if let Some(log) = self.schedule.as_mut() {
            log.schedule.revivals.extend(self.pending.revived.iter().map(|&id| (self.tick, id)));
        }
        out.append(&mut self.pending.revived);
    }

    fn joins_later(&self, id: u32) -> bool {
        self.joining.iter().any(|&(j, _)| j == id)
    }

    fn interrupted(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

impl ProcessLink<'_> {
    /// [`AgentLink::inject`] without the schedule's note of it.
    fn carry_out(&mut self, action: FaultAction, id: u32, tick: u64) -> Result<Option<Duration>, LinkError> {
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
            self.forget_owners(&[id]);
        }
        let latency = match (action, self.sup.apply(id, action)) {
            (_, Ok(l)) => l,
            (FaultAction::Restart, Err(e)) => {
                // One agent that cannot come back must not end everybody's run: its MRV stays
                // frozen, and the failure is reported with its cause.
                tracing::warn!("agent {id}: tick {tick}: the planned restart failed ({e}); its MRV stays frozen");
                self.agents[i].stats.ended = Some(format!("restart failed: {e}"));
                return Err(LinkError::RestartFailed { cause: world::RestartCause::Spawn, detail: e.to_string() });
            }
            (_, Err(e)) => return Err(e),
        };
        self.agents[i].set_planned_stop(action == FaultAction::Stop);
        match action {
            FaultAction::Kill => self.agents[i].died(Some("signal 9 (planned)".into())),
            FaultAction::Stop => {}
            FaultAction::Continue => self.agents[i].end_silence(),
            FaultAction::Restart => {
                self.agents[i].restarted();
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
                    self.agents[i].mark_dead();
                    // The process may still be starting: it is not to join later unasked.
                    let _ = self.sup.apply(id, FaultAction::Kill);
                    // `join` returns as soon as it reaps the agent; otherwise its deadline ended it.
                    let ended = self.scratch.reaped.iter().any(|(r, _)| *r == id);
                    let cause = if ended { RestartCause::Exit } else { RestartCause::JoinTimeout };
                    return Err(LinkError::RestartFailed { cause, detail: e.to_string() });
                }
            }
        }
        Ok(latency)
    }
}
