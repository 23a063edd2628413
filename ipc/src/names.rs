//! Every iceoryx2 service name of a run, built in one place.
//!
//! | service | pattern | publishers / notifiers → subscribers / listeners |
//! |---|---|---|
//! | run spec | `mrv/<run>/spec` | world → every agent (history 1, so late joiners get it) |
//! | run spec (JSON) | `mrv/<run>/spec.json` | world → agents of other languages (history 1) |
//! | sensors | `mrv/<run>/agent/<i>/sensors` | world → agent `i`, once per tick |
//! | agent wake | `mrv/<run>/agent/<i>/wake` (event) | world → agent `i` |
//! | command | `mrv/<run>/agent/<i>/command` | agent `i` (exactly one publisher) → world |
//! | world wake | `mrv/<run>/world/wake` (event, id = MRV id) | every agent → world |

/// Why a run id was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("run id `{0}`: expected 1 to 20 characters of a-z, 0-9 and -")]
pub struct RunIdError(pub String);

/// Node names of agent processes start with this: a world takes a run id whose only live nodes
/// are agents waiting for it (`docs/protocol.md`, "Handshake").
pub const AGENT_NODE_PREFIX: &str = "agent-";

/// The node name of agent `id`'s process.
pub fn agent_node(id: u32) -> String {
    format!("{AGENT_NODE_PREFIX}{id}")
}

/// The names of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunNames {
    run: String,
}

impl RunNames {
    pub fn new(run: &str) -> Result<Self, RunIdError> {
        let ok = !run.is_empty()
            && run.len() <= 20
            && run.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-');
        if ok { Ok(Self { run: run.to_string() }) } else { Err(RunIdError(run.to_string())) }
    }

    pub fn run(&self) -> &str {
        &self.run
    }

    /// File prefix of every shared-memory file of the run (`/dev/shm/<prefix>*`).
    pub fn prefix(&self) -> String {
        format!("mrv_{}_", self.run)
    }

    /// Root path of the run's iceoryx2 files: on tmpfs (iceoryx2 writes and fsyncs a static
    /// config file per service; on a disk-backed `/tmp` that dominated start-up) and under the
    /// run's prefix, so one glob finds everything of the run. Kept short: Unix socket paths are
    /// limited to 108 bytes.
    pub fn root_path(&self) -> String {
        format!("/dev/shm/{}root/", self.prefix())
    }

    pub fn spec(&self) -> String {
        format!("mrv/{}/spec", self.run)
    }

    /// The same spec as JSON, with each MRV's initial state, estimate and `P₀`.
    pub fn spec_json(&self) -> String {
        format!("mrv/{}/spec.json", self.run)
    }

    pub fn sensors(&self, id: u32) -> String {
        format!("mrv/{}/agent/{id}/sensors", self.run)
    }

    /// Agent `id`'s inbox of neighbour messages (only when `comms.message_bytes > 0`).
    pub fn inbox(&self, id: u32) -> String {
        format!("mrv/{}/agent/{id}/inbox", self.run)
    }

    pub fn agent_wake(&self, id: u32) -> String {
        format!("mrv/{}/agent/{id}/wake", self.run)
    }

    pub fn command(&self, id: u32) -> String {
        format!("mrv/{}/agent/{id}/command", self.run)
    }

    pub fn world_wake(&self) -> String {
        format!("mrv/{}/world/wake", self.run)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_checked_and_names_are_namespaced() {
        assert!(RunNames::new("").is_err());
        assert!(RunNames::new("Has/Slash").is_err());
        assert!(RunNames::new("a-very-long-run-id-beyond-20").is_err());
        let n = RunNames::new("t1-abc").expect("valid");
        assert_eq!(n.sensors(3), "mrv/t1-abc/agent/3/sensors");
        assert_eq!(n.prefix(), "mrv_t1-abc_");
        assert!(n.root_path().len() < 40);
    }
}
