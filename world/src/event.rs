//! What happened to an agent during a run: one [`Event`] per row of `events.csv`, its kind an
//! [`EventKind`] (named by [`EventKind::name`] only where a file is written or read).

use std::time::Duration;

use model::scenario::BeaconLie;

use crate::faults::FaultAction;
use crate::scheduler::{Detector, Port, RestartCause};

/// What an [`Event`] says happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum EventKind {
    /// A fault of the plan was carried out (`kill`, `stop`, `continue`, `restart`).
    Planned(FaultAction),
    /// One of the scenario's byzantine MRVs (`faults.byzantine_count`) and its lie, said at tick 0.
    Byzantine(BeaconLie),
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
    /// Every kind but the liars' (one per lie, all named `byzantine`), in the order the
    /// tallies list them.
    pub const ALL_BUT_LIES: [EventKind; 14] = [
        EventKind::Planned(FaultAction::Kill),
        EventKind::Planned(FaultAction::Stop),
        EventKind::Planned(FaultAction::Continue),
        EventKind::Planned(FaultAction::Restart),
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
            EventKind::Byzantine(_) => "byzantine",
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

    /// An unplanned failure of the agent (what `--strict` fails a run for): every kind but the
    /// plan's faults, the scenario's liars and a revival.
    pub fn is_agent_failure(self) -> bool {
        !matches!(self, EventKind::Planned(_) | EventKind::Byzantine(_) | EventKind::Revived)
    }
}

/// What an [`Event`] names as its finder or its cause: `events.csv`'s `detected_by`, written by
/// [`Cause`]'s `Display` and nowhere read back.
#[derive(Debug, Clone, PartialEq)]
pub enum Cause {
    /// A fault of the plan (`plan`).
    Plan,
    /// What found a death or a silence (`waitpid`, `dead-node`, `deadline`, `bridge`, …).
    Found(Detector),
    /// Frozen as faulty by the world's checks of its answers (`validation`).
    Validation,
    /// A silent agent answered again (`message`).
    Message,
    /// A byzantine MRV's lie (`always_on`, …).
    Lie(BeaconLie),
    /// The rule a dropped answer broke (`non_finite`, …).
    Drop(ipc::DropReason),
    /// Why a planned restart failed (`spawn`, `exit`, `join_timeout`).
    Restart(RestartCause),
    /// Why the agent held its last valid reply ([`ipc::Held::name`]).
    Held(ipc::Held),
    /// An intruder opened MRV `victim`'s `port` (`commands:6`).
    Opened { port: Port, victim: u32 },
    /// A process that is no agent holds the MRV's `port` (`sensors:pid 4711`).
    HeldBy { port: Port, pid: u32 },
    /// How the agent's process ended its run (`exit 4`, `signal 9 (killed at shutdown)`), as its
    /// supervisor says it.
    Ended(String),
}

impl std::fmt::Display for Cause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Cause::Plan => f.write_str("plan"),
            Cause::Found(d) => f.write_str(d.name()),
            Cause::Validation => f.write_str("validation"),
            Cause::Message => f.write_str("message"),
            Cause::Lie(l) => f.write_str(l.name()),
            Cause::Drop(r) => f.write_str(r.name()),
            Cause::Restart(c) => f.write_str(c.name()),
            Cause::Held(h) => f.write_str(h.name()),
            Cause::Opened { port, victim } => write!(f, "{}:{victim}", port.name()),
            Cause::HeldBy { port, pid } => write!(f, "{}:pid {pid}", port.name()),
            Cause::Ended(how) => f.write_str(how),
        }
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
    /// What found it or caused it: `events.csv`'s `detected_by`.
    pub detected_by: Cause,
    pub latency: Option<Duration>,
    /// A `held` episode's last held tick (`tick` is its first).
    pub until: Option<u64>,
}

impl Event {
    pub fn at(tick: u64, time: f64, agent: u32, kind: EventKind, detected_by: Cause) -> Self {
        Self { tick, time, agent, kind, detected_by, latency: None, until: None }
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
    fn every_kind_has_a_name_of_its_own_and_every_lie_is_byzantine() {
        let mut names: Vec<&str> = EventKind::ALL_BUT_LIES.iter().map(|k| k.name()).collect();
        names.push("byzantine");
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), EventKind::ALL_BUT_LIES.len() + 1, "names are distinct");
        for lie in BeaconLie::ALL {
            assert_eq!(EventKind::Byzantine(lie).name(), "byzantine");
            assert!(!EventKind::Byzantine(lie).is_agent_failure());
        }
        assert!(EventKind::Died.is_agent_failure() && EventKind::Ended.is_agent_failure());
        assert!(!EventKind::Planned(FaultAction::Kill).is_agent_failure() && !EventKind::Revived.is_agent_failure());
    }
}
