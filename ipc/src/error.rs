//! Transport errors: what failed, on which service, and iceoryx2's reason.

/// A failure of the iceoryx2 plumbing.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TransportError {
    /// Another world already owns this run's services.
    #[error("run `{run}` is already live (another world owns {service})")]
    RunTaken { run: String, service: String },
    /// No world has published this run's spec (yet).
    #[error("no world is running with run id `{run}` (no {service} after {waited_ms} ms)")]
    NoWorld { run: String, service: String, waited_ms: u64 },
    /// The run's lock file (`/dev/shm/mrv_<run>_lock`) could not be opened or locked.
    #[error("{}: cannot take the run's lock: {cause}", path.display())]
    Lock { path: std::path::PathBuf, cause: String },
    /// The run's barrier page (`/dev/shm/mrv_<run>_barrier`, `--wake barrier`) could not be used.
    #[error("{}: the run's barrier page: {cause}", path.display())]
    Barrier { path: std::path::PathBuf, cause: String },
    /// The caller stopped waiting for the world (a signal, its parent gone).
    #[error("stopped waiting for the world of run `{run}`")]
    GaveUp { run: String },
    /// Another process already publishes for this agent.
    #[error("agent {id} of run `{run}` is already running (its command service has its one publisher)")]
    AgentTaken { run: String, id: u32 },
    /// A later run's spec is larger than the spec service was made for (a session of runs
    /// must start afresh).
    #[error("the spec of the next run ({bytes} bytes) does not fit its service ({capacity} bytes)")]
    SpecTooLarge { bytes: usize, capacity: usize },
    /// Anything else iceoryx2 refused.
    #[error("{what} {service}: {reason}")]
    Iceoryx { what: &'static str, service: String, reason: String },
}

pub(crate) fn iox(what: &'static str, service: &str, reason: impl std::fmt::Debug) -> TransportError {
    TransportError::Iceoryx { what, service: service.to_string(), reason: format!("{reason:?}") }
}
