//! How the world watches agent processes and signals them: the launcher's `AgentSupervisor`
//! in a run.

use std::time::Duration;

use world::faults::FaultAction;
use world::scheduler::LinkError;

/// How the world watches agent processes and applies signals to them.
pub trait Supervisor {
    /// Agents whose process ended since the last call, with how (`exit 0`, `signal 9`).
    fn reap(&mut self, out: &mut Vec<(u32, crate::launcher::End)>);
    /// For agents this world did not start: is the process still alive? `None` if unknown.
    fn probe(&mut self, id: u32) -> Option<bool>;
    /// Applies a planned fault. Kill returns the time until the process was confirmed gone;
    /// Restart starts a fresh process (the link then waits for its hello).
    fn apply(&mut self, id: u32, action: FaultAction) -> Result<Option<Duration>, LinkError>;
    /// Starts fresh processes for the agents `ids`, whose processes are gone (a session's
    /// agents replaced between runs).
    fn spawn_fresh(&mut self, ids: &[u32]) -> Result<(), LinkError> {
        ids.iter().try_for_each(|&id| self.apply(id, FaultAction::Restart).map(|_| ()))
    }
    /// What detected a death: `waitpid` for children, `dead-node` otherwise.
    fn detector(&self) -> world::Detector;
    /// Before a hello of agent `id` is judged: brings what the supervisor knows of its process
    /// up to date (a fork's pid, which its server says just after the fork, may not be read yet).
    fn settle(&mut self, _id: u32) {}
    /// Called once per agent hello with the pid it reported.
    fn hello(&mut self, _id: u32, _pid: u32) {}
    /// Called about every 100 ms, and on every turn of a join: look after helper processes (the
    /// Zenoh bridges, the fork servers).
    fn tend(&mut self) {}
    /// Whether a process it started is about to say something the world must act on at once
    /// (a fork server that has not answered its offer yet): the join then waits in short slices.
    fn expects_word(&self) -> bool {
        false
    }
    /// Whether a duplicate agent that was refused is there to vouch for a refusal event (a
    /// live node named [`ipc::ports::refused_node`]); `true` if it cannot tell.
    fn refusal_is_real(&mut self) -> bool {
        true
    }
    /// The pid of the process that may hold agent `id`'s ports (it and its descendants): the one
    /// the world started for it, or, for an agent started by hand, the one its command
    /// publisher was opened by; `None` while unknown (not started, ended, on another host).
    fn owner_pid(&self, _id: u32) -> Option<u32> {
        None
    }
    /// What may keep agent `id` from joining, said after the join timeout: the program it runs
    /// when that program's own code runs before the hello (a controller's constructor).
    fn join_hint(&self, _id: u32) -> Option<String> {
        None
    }
    /// The agent whose process is `pid`, if any.
    fn agent_with_pid(&self, _pid: u32) -> Option<u32> {
        None
    }
    /// Kills agent `id`'s process, and `pid` (a process of it that opened another MRV's
    /// port); false if the world cannot (it did not start that agent).
    fn kill_intruder(&mut self, _id: u32, _pid: u32) -> bool {
        false
    }
    /// Whether agent `id` runs on another host behind a Zenoh bridge: its faults travel as
    /// [`ipc::Kind::Order`] samples, and its death comes back as [`ipc::Kind::Gone`].
    fn is_remote(&self, _id: u32) -> bool {
        false
    }
}
