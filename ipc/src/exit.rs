//! The exit statuses of `swarm`, `mrv-agent` and the agent kits: one list, read by the command
//! line, the agent loops, the generated C header and Python layout (the kit's `EXIT_*` are
//! `layout.Exit`'s) and the exit status table of docs/getting-started.md (a test compares it).

use crate::layout::wire_enum;

wire_enum! {
    doc = "An exit status of `swarm`, `mrv-agent` or an agent kit.";
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum Exit: u8, from_u8 {
        /// Done; for an agent: its run ended (the world's stop).
        Done = 0,
        /// A failure while running; for a kit agent with `on_error="raise"`: its step failed.
        Failure = 1,
        /// Bad input: a scenario, flag, CSV or recording refused, in one line naming it; for an agent: its world refused it.
        BadInput = 2,
        /// `--strict` and an agent failed (the run folder is whole); `swarm replay`: the replay differs from the recorded run; for an agent: its world is gone.
        AgentFailed = 3,
        /// A Python kit agent whose step failed on some ticks (each held its last valid reply).
        StepErrors = 4,
        /// `mrv-agent exec`: the program of an `--agent-command` could not be started.
        NotStarted = 127,
        /// Interrupted (SIGINT / SIGTERM, any mode): what was computed is written, marked incomplete; an agent gives it on SIGINT.
        Interrupted = 130,
        /// An agent ended by SIGTERM (not its world's death).
        Terminated = 143,
    }
}

impl Exit {
    /// For an agent, [`Exit::AgentFailed`]'s status: the world it served is gone.
    pub const WORLD_GONE: Exit = Exit::AgentFailed;

    /// The status, for `std::process::ExitCode::from`.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// Every status with its meaning (the doc of its variant), in order.
    pub fn all() -> impl Iterator<Item = (u8, String)> {
        Self::VARIANTS.iter().map(|v| (v.value as u8, v.doc.join(" ").trim().to_string()))
    }
}

impl From<Exit> for std::process::ExitCode {
    fn from(e: Exit) -> Self {
        std::process::ExitCode::from(e.code())
    }
}
