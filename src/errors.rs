//! Exit codes: 2 for bad input (a scenario, flag, CSV or recording that was refused), 1 for a
//! failure while running, 130 when interrupted.

use model::ScenarioError;
use model::initial::InitialError;
use world::FaultPlanError;

pub use base::errors::{BadInput, Interrupted, bad_input};

pub use ipc::Exit;

/// Every exit status `swarm`, `mrv-agent` and the kits give, with its meaning ([`Exit`]'s
/// variants and docs): the table of docs/getting-started.md, and the test
/// `every_exit_code_is_documented` holds the code and the page to it.
pub fn exit_codes() -> Vec<(u8, String)> {
    Exit::all().collect()
}

/// `e` is a stop asked for by SIGINT or SIGTERM (in any of the three types that say so), not a
/// failure.
pub fn is_interrupted(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.is::<Interrupted>()
            || c.downcast_ref::<recording::RecordingError>()
                .is_some_and(|r| matches!(r, recording::RecordingError::Interrupted { .. }))
            || c.downcast_ref::<world::LinkError>().is_some_and(|l| matches!(l, world::LinkError::Interrupted(_)))
    })
}

pub fn exit_code(e: &anyhow::Error) -> Exit {
    if is_interrupted(e) {
        return Exit::Interrupted;
    }
    let input = e.chain().any(|c| {
        c.is::<BadInput>()
            || c.is::<ScenarioError>()
            || c.is::<InitialError>()
            || c.is::<FaultPlanError>()
            || c.downcast_ref::<recording::RecordingError>()
                .is_some_and(|r| !matches!(r, recording::RecordingError::Io { .. }))
            || c.downcast_ref::<outputs::files::WriteError>().is_some_and(outputs::files::WriteError::in_the_way)
            || c.downcast_ref::<world::LinkError>().is_some_and(|l| matches!(l, world::LinkError::Refused(_)))
    });
    if input { Exit::BadInput } else { Exit::Failure }
}
