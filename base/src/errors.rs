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

/// SIGINT or SIGTERM stopped the work at `{0}`; what was whole is written (exit 130).
#[derive(Debug, thiserror::Error)]
#[error("interrupted while {0}")]
pub struct Interrupted(pub String);

impl Interrupted {
    pub fn at(what: impl Into<String>) -> anyhow::Error {
        anyhow::Error::new(Self(what.into()))
    }
}
