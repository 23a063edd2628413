//! The world process's tick sink: every event recorded by the run's writer, counted, and said
//! on stderr as it happens.

use std::collections::BTreeMap;

use outputs::summary::FaultCounts;
use outputs::writer::RunWriter;

/// The tick sink of a world process: the run's writer, and each agent event said on stderr as
/// it happens (deaths and drops are said by the link, which knows how and why).
pub(super) struct Herald<'w> {
    writer: &'w mut RunWriter,
    tally: Tally,
    dt: f64,
    announce: bool,
}

/// What happened to the agents, for the closing line and `--strict`: the counts of
/// `summary.json`'s `result.faults` (one counter, [`FaultCounts::count`]) and what only the
/// world process needs per MRV.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    counts: FaultCounts,
    /// Silences of agents SIGSTOPped by the plan: planned, so no failure.
    planned_silences: u64,
    /// Per MRV: `(runs, ticks)` of held replies.
    held_by: Vec<(u64, u64)>,
    /// Agents SIGSTOPped by the plan: their silence is planned.
    stopped: Vec<bool>,
    /// Per MRV: anything happened to its agent this run (every event but the scenario's lie).
    touched: Vec<bool>,
}

impl Tally {
    /// Unplanned deaths, silences, faulty agents, dropped answers and runs of held replies.
    pub fn unplanned(&self) -> u64 {
        let c = &self.counts;
        c.died + self.unplanned_silences() + c.faulty + c.dropped + c.held + c.restart_failed + c.intruder + c.stranger
    }

    fn unplanned_silences(&self) -> u64 {
        self.counts.silent - self.planned_silences
    }

    /// The tally of a run of `n` MRVs.
    pub(super) fn new(n: usize) -> Self {
        Self { stopped: vec![false; n], held_by: vec![(0, 0); n], touched: vec![false; n], ..Self::default() }
    }

    /// Counts event `e`; true when it is the silence of an agent the plan stopped (planned).
    pub(super) fn note(&mut self, e: &world::Event) -> bool {
        use world::EventKind as K;
        let i = e.agent as usize;
        self.counts.count(e);
        if !matches!(e.kind, K::Byzantine(_)) {
            self.touched[i] = true;
        }
        match e.kind {
            K::Silent if self.stopped[i] => {
                self.planned_silences += 1;
                return true;
            }
            K::Held => {
                self.held_by[i].0 += 1;
                self.held_by[i].1 += e.ticks();
            }
            K::Planned(action) => self.stopped[i] = action == world::FaultAction::Stop,
            _ => {}
        }
        false
    }

    /// Whether anything happened to MRV `id`'s agent this run.
    pub fn touched(&self, id: u32) -> bool {
        self.touched[id as usize]
    }

    /// Per MRV: `(runs, ticks)` of held replies.
    pub(super) fn held_by(&self, id: u32) -> (u64, u64) {
        self.held_by[id as usize]
    }

    pub(super) fn closing_line(&self, dropped: &BTreeMap<ipc::DropReason, u64>, late: u64, bad_ends: usize) -> String {
        let mut parts = Vec::new();
        let mut say = |n: u64, what: &str| {
            if n > 0 {
                parts.push(format!("{n} {what}"));
            }
        };
        let c = &self.counts;
        let planned = c.kill + c.stop + c.cont + c.restart;
        say(c.died, "died");
        say(self.unplanned_silences(), "fell silent");
        say(c.revived, "revived");
        say(c.restart_failed, if c.restart_failed == 1 { "restart failed" } else { "restarts failed" });
        say(c.intruder, if c.intruder == 1 { "intruder killed" } else { "intruders killed" });
        say(c.stranger, if c.stranger == 1 { "port held by a stranger" } else { "ports held by strangers" });
        say(c.faulty, "frozen as faulty");
        say(planned, if planned == 1 { "planned fault" } else { "planned faults" });
        say(late, if late == 1 { "late command applied" } else { "late commands applied" });
        let (own, other): (Vec<String>, Vec<String>) = {
            let (own, other): (Vec<_>, Vec<_>) =
                dropped.iter().filter(|(_, c)| **c > 0).partition(|(r, _)| r.is_payload());
            let words = |v: Vec<(&ipc::DropReason, &u64)>| v.iter().map(|(r, c)| format!("{} {c}", r.name())).collect();
            (words(own), words(other))
        };
        if c.dropped > 0 {
            let s = if c.dropped == 1 { "" } else { "s" };
            parts.push(format!("{} answer{s} dropped ({})", c.dropped, own.join(", ")));
        }
        if c.held > 0 {
            parts.push(format!(
                "{} of held replies ({}: the agent's step failed or its controller was late)",
                model::text::count(c.held, "run"),
                model::text::count(c.held_ticks, "tick")
            ));
        }
        if bad_ends > 0 {
            let s = if bad_ends == 1 { "" } else { "s" };
            parts.push(format!("{bad_ends} agent{s} ended with a status other than 0"));
        }
        if !other.is_empty() {
            parts.push(format!("messages dropped unread ({})", other.join(", ")));
        }
        if parts.is_empty() {
            "agents: every agent answered every tick".into()
        } else {
            format!("agents: {} (events.csv, summary.json)", parts.join(", "))
        }
    }
}

impl<'w> Herald<'w> {
    pub(super) fn new(writer: &'w mut RunWriter, n: usize, dt: f64, announce: bool) -> Self {
        Self { writer, tally: Tally::new(n), dt, announce }
    }

    pub(super) fn into_tally(self) -> Tally {
        self.tally
    }
}

impl Herald<'_> {
    /// A run of held replies, said with its cause (`ipc::Held::cause`).
    fn say_held(&self, e: &world::Event, at: &str) {
        let until = e.until.unwrap_or(e.tick);
        let why = match e.detected_by {
            world::Cause::Held(h) => h.cause(),
            _ => ipc::Held::StepError.cause(),
        };
        tracing::warn!(
            "agent {}: {at}: held its last valid reply through tick {until} ({} tick{}): {why} ({})",
            e.agent,
            until + 1 - e.tick,
            if until == e.tick { "" } else { "s" },
            e.detected_by
        );
    }
}

impl world::TickSink for Herald<'_> {
    fn record(&mut self, view: &world::TickView<'_>) -> Result<(), world::LinkError> {
        self.writer.record(view)
    }

    fn event(&mut self, e: &world::Event) -> Result<(), world::LinkError> {
        use world::EventKind as K;
        let planned_silence = self.tally.note(e);
        self.writer.event(e)?;
        if !self.announce {
            return Ok(());
        }
        let at = format!("tick {} (t = {:.1} s)", e.tick, e.tick as f64 * self.dt);
        match e.kind {
            K::Silent if planned_silence => {}
            K::Silent => {
                tracing::warn!(
                    "agent {}: {at}: silent: no answer within the deadline; its MRV stands frozen until it answers again",
                    e.agent
                );
            }
            K::Revived => {
                tracing::warn!("agent {}: {at}: revived: it answers again and its MRV moves on", e.agent);
            }
            K::Held => self.say_held(e, &at),
            K::Died | K::Faulty | K::Dropped | K::RestartFailed | K::Intruder | K::Stranger | K::Ended => {}
            K::Byzantine(lie) => {
                tracing::info!("agent {}: byzantine (`{lie}`): {} for the whole run", e.agent, lie.said());
            }
            K::Planned(action) => tracing::info!("agent {}: {at}: {} (planned)", e.agent, action.name()),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::{Event, EventKind as K, FaultAction};

    fn at(tick: u64, agent: u32, kind: K) -> Event {
        Event::at(tick, tick as f64 * 0.4, agent, kind, world::Cause::Found(world::Detector::Waitpid))
    }

    #[test]
    fn a_silence_while_the_plan_holds_the_agent_is_planned_and_counted_in_the_summary_alone() {
        let mut t = Tally::new(3);
        assert!(!t.note(&at(1, 0, K::Planned(FaultAction::Stop))));
        assert!(t.note(&at(2, 0, K::Silent)), "stopped by the plan: its silence is planned");
        assert!(!t.note(&at(3, 0, K::Planned(FaultAction::Continue))));
        assert!(!t.note(&at(4, 0, K::Silent)), "continued: a silence is a failure again");
        assert!(!t.note(&at(4, 1, K::Died)));
        assert_eq!(t.counts.silent, 2, "summary.json counts every silence");
        assert_eq!(t.unplanned(), 2, "one unplanned silence and one death");
        assert!(t.touched(0) && t.touched(1) && !t.touched(2));
        let line = t.closing_line(&BTreeMap::new(), 0, 0);
        assert_eq!(line, "agents: 1 died, 1 fell silent, 2 planned faults (events.csv, summary.json)");
    }

    #[test]
    fn held_replies_are_counted_per_mrv_and_the_lie_touches_nobody() {
        let mut t = Tally::new(2);
        t.note(&Event { until: Some(12), ..at(10, 1, K::Held) });
        t.note(&at(20, 1, K::Held));
        t.note(&at(0, 0, K::Byzantine(model::scenario::BeaconLie::Garbage)));
        assert_eq!(t.held_by(1), (2, 4));
        assert_eq!((t.counts.held, t.counts.held_ticks), (2, 4));
        assert!(!t.touched(0), "the scenario's lie is no agent failure");
        assert_eq!(t.unplanned(), 2);
        assert_eq!(
            t.closing_line(&BTreeMap::new(), 1, 1),
            "agents: 1 late command applied, 2 runs of held replies (4 ticks: the agent's step failed or its controller was late), 1 agent ended with a status other than 0 (events.csv, summary.json)"
        );
        assert_eq!(Tally::new(1).closing_line(&BTreeMap::new(), 0, 0), "agents: every agent answered every tick");
    }
}
