//! Run isolation: every run gets its own iceoryx2 prefix and root path, so parallel runs (and
//! parallel tests) never meet; and everything a run leaves behind can be found and removed.

use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

use crate::error::{TransportError, iox};
use crate::names::RunNames;

/// Directory of shared-memory files.
pub const SHM_DIR: &str = "/dev/shm";

/// The iceoryx2 configuration of one run.
#[derive(Debug, Clone)]
pub struct Namespace {
    names: RunNames,
    config: Config,
}

impl Namespace {
    /// The namespace of `names`. Dead-node scans on every node creation and service open are
    /// switched off: they cost O(N) each, O(N²) for a run, and the world scans once at start.
    pub fn new(names: RunNames) -> Result<Self, TransportError> {
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(names.prefix().as_bytes()).map_err(|e| iox("prefix", &names.prefix(), e))?;
        let root = names.root_path();
        config
            .global
            .set_root_path(&iceoryx2::prelude::Path::new(root.as_bytes()).map_err(|e| iox("root path", &root, e))?);
        config.global.node.cleanup_dead_nodes_on_creation = false;
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        config.global.service.cleanup_dead_nodes_on_open = false;
        Ok(Self { names, config })
    }

    pub fn names(&self) -> &RunNames {
        &self.names
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// A node in this namespace, with iceoryx2's own signal handling off (the processes handle
    /// SIGINT and SIGTERM themselves).
    pub fn node(&self, name: &str) -> Result<Node<ipc::Service>, TransportError> {
        let node_name = NodeName::new(name).map_err(|e| iox("node name", name, e))?;
        NodeBuilder::new()
            .config(&self.config)
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| iox("creating node", name, e))
    }

    /// Removes the resources of dead nodes of this run (once, at world start). Returns how
    /// many dead nodes were found.
    pub fn cleanup_dead_nodes(&self) -> usize {
        let mut dead = 0;
        let _ = Node::<ipc::Service>::list(&self.config, |state| {
            if let NodeState::Dead(view) = state {
                dead += 1;
                let _ = view.try_remove_stale_resources();
            }
            CallbackProgression::Continue
        });
        dead
    }

    /// Live and dead nodes of this run.
    pub fn node_counts(&self) -> (usize, usize) {
        let (mut alive, mut dead) = (0, 0);
        let _ = Node::<ipc::Service>::list(&self.config, |state| {
            match state {
                NodeState::Alive(_) => alive += 1,
                NodeState::Dead(_) => dead += 1,
                _ => {}
            }
            CallbackProgression::Continue
        });
        (alive, dead)
    }

    /// Names of this run's live nodes (`world`, `agent-3`, …); `?` where the details cannot be
    /// read.
    pub fn live_node_names(&self) -> Vec<String> {
        use iceoryx2::node::NodeView;
        let mut names = Vec::new();
        let _ = Node::<ipc::Service>::list(&self.config, |state| {
            if let NodeState::Alive(view) = state {
                names.push(view.details().as_ref().map_or_else(|| "?".to_string(), |d| d.name().to_string()));
            }
            CallbackProgression::Continue
        });
        names
    }

    /// Every file of this run: `/dev/shm/<prefix>*` (the root path is one of them).
    pub fn files(&self) -> Vec<PathBuf> {
        run_files(&self.names.prefix(), Path::new(&self.names.root_path()))
    }

    /// Removes every file of this run. Call only when no process of the run is alive.
    pub fn remove_files(&self) -> usize {
        let files = self.files();
        let n = files.len();
        for f in files {
            let _ = if f.is_dir() { std::fs::remove_dir_all(&f) } else { std::fs::remove_file(&f) };
        }
        n
    }
}

fn run_files(prefix: &str, root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(SHM_DIR) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(e.path());
            }
        }
    }
    if root.exists() && !out.iter().any(|p| p == root || root.starts_with(p)) {
        out.push(root.to_path_buf());
    }
    out
}

/// Run ids that have files on this machine (live or dead runs).
pub fn runs_on_disk() -> Vec<String> {
    let mut runs = std::collections::BTreeSet::new();
    if let Ok(entries) = std::fs::read_dir(SHM_DIR) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(rest) = name.strip_prefix("mrv_")
                && let Some((run, _)) = rest.split_once('_')
            {
                runs.insert(run.to_string());
            }
        }
    }
    runs.into_iter().filter(|r| RunNames::new(r).is_ok()).collect()
}

/// A fresh run id: 8 hex digits from the clock and the process id.
pub fn fresh_run_id() -> String {
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in t.to_le_bytes().iter().chain(std::process::id().to_le_bytes().iter()) {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    format!("{:08x}", h as u32)
}
