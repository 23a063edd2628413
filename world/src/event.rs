//! What happened to an agent during a run: one [`Event`] per row of `events.csv`, its kind an
//! [`EventKind`] (named by [`EventKind::name`] only where a file is written or read).

use std::time::Duration;

use crate::faults::FaultAction;

/// What an [`Event`] says happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum EventKind {
    /// A fault of the plan was carried out (`kill`, `stop`, `continue`, `restart`).
    Planned(FaultAction),
    /// One of the scenario's byzantine MRVs (`faults.byzantine_count`), said at tick 0.
    Byzantine,
    /// The agent's process is gone.
    Died,
    /// No answer within the deadline: the MRV stands frozen until the agent answers again.
    Silent,
    /// A silent agent answered again: its MRV moves on.
    Revived,
    /// An answer dropped for what it said: the MRV held its last valid command.
    Dropped,
    /// A run of ticks on which the agent sent its last valid reply again (its step failed).
    Held,
    /// Too many dropped or held answers in a row: the MRV is frozen for the rest of the run.
    Faulty,
    /// A planned restart did not bring the agent back.
    RestartFailed,
    /// The agent's process opened another MRV's port, and was killed.
    Intruder,
    /// A process that is no agent of the run holds one of this MRV's ports.
    Stranger,
    /// The agent's process ended its run with another status than 0.
    Ended,
}

impl EventKind {
    /// Every kind, in the order the closing line and the tallies list them.
    pub const ALL: [EventKind; 15] = [
        EventKind::Planned(FaultAction::Kill),
        EventKind::Planned(FaultAction::Stop),
        EventKind::Planned(FaultAction::Continue),
        EventKind::Planned(FaultAction::Restart),
        EventKind::Byzantine,
        EventKind::Died,
        EventKind::Silent,
        EventKind::Revived,
        EventKind::Dropped,
        EventKind::Held,
        EventKind::Faulty,
        EventKind::RestartFailed,
        EventKind::Intruder,
        EventKind::Stranger,
        EventKind::Ended,
    ];

    /// Its name in `events.csv`, `run.bin`, `schedule.bin` and Foxglove's log.
    pub fn name(self) -> &'static str {
        match self {
            EventKind::Planned(a) => a.name(),
            EventKind::Byzantine => "byzantine",
            EventKind::Died => "died",
            EventKind::Silent => "silent",
            EventKind::Revived => "revived",
            EventKind::Dropped => "dropped",
            EventKind::Held => "held",
            EventKind::Faulty => "faulty",
            EventKind::RestartFailed => "restart_failed",
            EventKind::Intruder => "intruder",
            EventKind::Stranger => "stranger",
            EventKind::Ended => "ended",
        }
    }

    /// The kind named `name` (a recorded row read back).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// An unplanned failure of the agent (what `--strict` fails a run for): every kind but the
    /// plan's faults, the scenario's liars and a revival.
    pub fn is_agent_failure(self) -> bool {
        !matches!(self, EventKind::Planned(_) | EventKind::Byzantine | EventKind::Revived)
    }
}

impl std::fmt::Display for EventKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One entry of `events.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub tick: u64,
    pub time: f64,
    pub agent: u32,
    pub kind: EventKind,
    /// `plan`, `waitpid`, `dead-node`, `deadline`, `message`, `in-process`, `bridge`; for
    /// `dropped` the drop reason (`non_finite`, …); for `held` the agent's reason
    /// ([`ipc::Held::name`]); for `faulty`, `validation`; for `byzantine` the lie (`always_on`, …);
    /// for `ended` (a process that ended its run with another status than 0) the status.
    pub detected_by: std::borrow::Cow<'static, str>,
    pub latency: Option<Duration>,
    /// A `held` episode's last held tick (`tick` is its first).
    pub until: Option<u64>,
}

impl Event {
    pub fn at(tick: u64, time: f64, agent: u32, kind: EventKind, detected_by: &'static str) -> Self {
        Self { tick, time, agent, kind, detected_by: detected_by.into(), latency: None, until: None }
    }

    /// The ticks a `held` row covers (1 for every other kind).
    pub fn ticks(&self) -> u64 {
        self.until.map_or(1, |u| u + 1 - self.tick)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_is_found_by_its_name_once() {
        let mut names: Vec<&str> = EventKind::ALL.iter().map(|k| k.name()).collect();
        for k in EventKind::ALL {
            assert_eq!(EventKind::from_name(k.name()), Some(k));
        }
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), EventKind::ALL.len(), "names are distinct");
        assert_eq!(EventKind::from_name("nosuch"), None);
        assert!(EventKind::Died.is_agent_failure() && EventKind::Ended.is_agent_failure());
        assert!(!EventKind::Planned(FaultAction::Kill).is_agent_failure() && !EventKind::Revived.is_agent_failure());
    }
}
