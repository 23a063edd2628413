//! The namespace of a run: claimed before anything is opened in it (a live run is refused, a
//! dead one's files cleared), and its files removed when the run ends.

use anyhow::Result;

use ipc::{Namespace, RunNames};

use base::errors::bad_input;

/// Removes every file of the run when dropped (after the ports and agents are gone).
pub struct FilesGuard(pub Namespace);

impl Drop for FilesGuard {
    fn drop(&mut self) {
        self.0.remove_files();
    }
}

/// Prepares the namespace of `run_id`: refuses a live run, clears what a dead one left. Agents
/// already waiting for this run (started by hand before their world) are live nodes too, but
/// not a run: they are left alone, and only dead nodes are cleaned.
pub fn claim_namespace(run_id: &str) -> Result<Namespace> {
    let names = RunNames::new(run_id).map_err(|e| bad_input(format!("--run: {e}")))?;
    let ns = Namespace::new(names)?;
    // The lock first: a `swarm clean` of this id finishes before we look, and none starts
    // until this process ends.
    ns.hold()?;
    if !ns.claim_world()? {
        return Err(bad_input(format!(
            "--run {run_id}: a run with this id is live (another world holds {}); choose another id or stop it",
            ns.world_lock_path().display()
        )));
    }
    if !ns.leftovers().is_empty() {
        let alive = ns.live_node_names();
        if alive.is_empty() {
            let n = ns.remove_leftovers();
            tracing::info!("removed {n} files left by a dead run `{run_id}`");
        } else if alive.iter().all(|name| name.starts_with(ipc::AGENT_NODE_PREFIX)) {
            let dead = ns.cleanup_dead_nodes();
            tracing::info!("{} agents already wait for run `{run_id}` ({dead} dead nodes cleaned)", alive.len());
        } else {
            return Err(bad_input(format!(
                "--run {run_id}: a run with this id is live ({} live iceoryx2 nodes); choose another id or stop it",
                alive.len()
            )));
        }
    }
    Ok(ns)
}
