//! The refusal of bad input (a flag, an environment variable, a spec), which `swarm` turns into
//! exit status 2.

/// Bad input that is not one of the libraries' typed errors.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// Shorthand for refusing input.
pub fn bad_input(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(BadInput(msg.into()))
}
