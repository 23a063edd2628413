//! Exit codes: 2 for bad input (a scenario, flag, CSV or recording that was refused), 1 for a
//! failure while running, 130 when interrupted.

use model::ScenarioError;
use model::initial::InitialError;
use world::FaultPlanError;

/// Bad input that is not one of the libraries' typed errors.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// Shorthand for refusing input.
pub fn bad_input(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(BadInput(msg.into()))
}

pub fn exit_code(e: &anyhow::Error) -> u8 {
    let input = e.chain().any(|c| {
        c.is::<BadInput>()
            || c.is::<ScenarioError>()
            || c.is::<InitialError>()
            || c.is::<FaultPlanError>()
            || c.is::<crate::recording::RecordingError>()
    });
    if input { 2 } else { 1 }
}
