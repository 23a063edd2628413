//! Exit codes: 2 for bad input (a scenario, flag, CSV or recording that was refused), 1 for a
//! failure while running, 130 when interrupted.

use model::ScenarioError;
use model::initial::InitialError;
use world::FaultPlanError;

pub use runtime::errors::{BadInput, bad_input};

/// SIGINT or SIGTERM stopped the work at `{0}`; what was whole is written (exit 130).
#[derive(Debug, thiserror::Error)]
#[error("interrupted while {0}")]
pub struct Interrupted(pub String);

impl Interrupted {
    pub fn at(what: impl Into<String>) -> anyhow::Error {
        anyhow::Error::new(Self(what.into()))
    }
}

/// Every exit status `swarm` and `mrv-agent` give, with its meaning: the table of
/// docs/getting-started.md, and
/// the test `every_exit_code_is_documented` holds the code to it.
pub const EXIT_CODES: [(u8, &str); 8] = [
    (0, "done"),
    (1, "a failure while running"),
    (2, "bad input: a scenario, flag, CSV or recording refused, in one line naming it"),
    (3, "--strict and an agent failed (the run folder is whole); for an agent: its world is gone"),
    (4, "a Python kit agent whose step failed on some ticks (each held its last valid reply)"),
    (130, "interrupted (SIGINT / SIGTERM, any mode): what was computed is written, marked incomplete"),
    (127, "mrv-agent exec: the program of an --agent-command could not be started"),
    (143, "an agent ended by SIGTERM"),
];

/// `e` is a stop asked for by SIGINT or SIGTERM (in any of the three types that say so), not a
/// failure.
pub fn is_interrupted(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.is::<Interrupted>()
            || c.downcast_ref::<crate::recording::RecordingError>()
                .is_some_and(|r| matches!(r, crate::recording::RecordingError::Interrupted { .. }))
            || c.downcast_ref::<world::LinkError>().is_some_and(|l| matches!(l, world::LinkError::Interrupted(_)))
    })
}

pub fn exit_code(e: &anyhow::Error) -> u8 {
    if is_interrupted(e) {
        return 130;
    }
    let input = e.chain().any(|c| {
        c.is::<BadInput>()
            || c.is::<ScenarioError>()
            || c.is::<InitialError>()
            || c.is::<FaultPlanError>()
            || c.downcast_ref::<crate::recording::RecordingError>()
                .is_some_and(|r| !matches!(r, crate::recording::RecordingError::Io { .. }))
            || c.downcast_ref::<crate::files::WriteError>().is_some_and(crate::files::WriteError::in_the_way)
    });
    if input { 2 } else { 1 }
}
