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
    /// The first node of a run in a process takes the run's lock (see [`Namespace::hold`]).
    pub fn node(&self, name: &str) -> Result<Node<ipc::Service>, TransportError> {
        self.hold()?;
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

    /// Removes every file of this run. Call only when no process of the run is alive. This
    /// process's hold on the run's lock ends with it (the lock file is one of the files).
    pub fn remove_files(&self) -> usize {
        let n = remove_all(&self.files());
        let world = self.world_key();
        held().retain(|(run, _)| run != self.names.run() && *run != world);
        n
    }

    /// Removes every file of this run but its lock, which the caller holds exclusively (a
    /// `swarm clean`; removing the lock file under it would let a run start on a fresh file
    /// while the clean still removes). Returns how many.
    pub fn remove_files_but_lock(&self) -> usize {
        remove_all(&self.files_but_lock())
    }

    /// Files of this run other than its lock.
    pub fn files_but_lock(&self) -> Vec<PathBuf> {
        let lock = self.lock_path();
        self.files().into_iter().filter(|f| *f != lock).collect()
    }

    /// Files of this run other than its two locks: what a dead run left, as its new world sees
    /// it (the world lock it holds is not a leftover).
    pub fn leftovers(&self) -> Vec<PathBuf> {
        let locks = [self.lock_path(), self.world_lock_path()];
        self.files().into_iter().filter(|f| !locks.contains(f)).collect()
    }

    /// Removes what [`Namespace::leftovers`] lists; returns how many.
    pub fn remove_leftovers(&self) -> usize {
        remove_all(&self.leftovers())
    }

    /// `/dev/shm/<prefix>lock`: the run's lock.
    pub fn lock_path(&self) -> PathBuf {
        Path::new(SHM_DIR).join(format!("{}lock", self.names.prefix()))
    }

    /// The key of the world lock among the locks this process holds.
    fn world_key(&self) -> String {
        format!("{}#world", self.names.run())
    }

    /// `/dev/shm/<prefix>world_lock`: held exclusively by the run's one world.
    pub fn world_lock_path(&self) -> PathBuf {
        Path::new(SHM_DIR).join(format!("{}world_lock", self.names.prefix()))
    }

    /// Takes the run's world lock exclusively for the rest of this process, after
    /// [`Namespace::hold`]; `false` if another process holds it (a world of this id is live or
    /// starting). Only the holder may clear or create the run's files: two worlds started at
    /// once both see a run without live nodes, and the later one would remove the files the
    /// earlier one is creating (or, refused later, remove them on its way out).
    pub fn claim_world(&self) -> Result<bool, TransportError> {
        self.hold()?;
        let key = self.world_key();
        let mut held = held();
        if held.iter().any(|(run, _)| *run == key) {
            return Ok(true);
        }
        let taken = self.lock(&self.world_lock_path(), try_exclusive_lock)?;
        Ok(taken.map(|file| held.push((key, file))).is_some())
    }

    /// Holds the run's lock shared for the rest of this process (once per run; the kernel lets
    /// go when the process ends, however it ends). Every process of a run holds it from before
    /// it creates the run's first file, so `swarm clean`, which removes files only while it
    /// holds the lock exclusively, can never take a file of a run that is starting or live
    /// (the window between a run's first file and its first live node).
    pub fn hold(&self) -> Result<(), TransportError> {
        let mut held = held();
        if held.iter().any(|(run, _)| run == self.names.run()) {
            return Ok(());
        }
        let file =
            self.lock(&self.lock_path(), |f| f.lock_shared().map(|()| true))?.expect("a blocking lock is always taken");
        held.push((self.names.run().to_string(), file));
        Ok(())
    }

    /// The run's lock, exclusively, if no process holds it; `None` if one does (the run is live
    /// or starting). Dropping it removes the lock file.
    pub fn try_exclusive(&self) -> Result<Option<ExclusiveLock>, TransportError> {
        let path = self.lock_path();
        Ok(self.lock(&path, try_exclusive_lock)?.map(|file| ExclusiveLock { file, path }))
    }

    /// Opens (or creates) the lock file and takes it with `take`; retries when the file it
    /// locked was removed or replaced meanwhile (a `swarm clean` or a run's end removed it),
    /// since a lock on a removed file guards nothing.
    fn lock(
        &self,
        path: &Path,
        take: impl Fn(&std::fs::File) -> std::io::Result<bool>,
    ) -> Result<Option<std::fs::File>, TransportError> {
        use std::os::unix::fs::MetadataExt;
        let fail = |e: std::io::Error| TransportError::Lock { path: path.to_path_buf(), cause: e.to_string() };
        loop {
            let file = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(path).map_err(fail)?;
            if !take(&file).map_err(fail)? {
                return Ok(None);
            }
            let mine = file.metadata().map_err(fail)?.ino();
            if std::fs::metadata(path).is_ok_and(|m| m.ino() == mine) {
                return Ok(Some(file));
            }
        }
    }
}

/// A run's lock held exclusively (by `swarm clean`); removes the lock file when dropped.
#[derive(Debug)]
pub struct ExclusiveLock {
    file: std::fs::File,
    path: PathBuf,
}

impl ExclusiveLock {
    /// Removes every file of `ns` but the lock itself (which goes when the lock is dropped, so
    /// no process can lock a fresh file meanwhile); returns how many.
    pub fn remove_run_files(&self, ns: &Namespace) -> usize {
        ns.remove_files_but_lock()
    }
}

impl Drop for ExclusiveLock {
    fn drop(&mut self) {
        // Removed while held, so a process waiting on this file sees it gone and locks anew.
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

/// `flock(LOCK_EX | LOCK_NB)`: false if another open file description holds the file.
fn try_exclusive_lock(f: &std::fs::File) -> std::io::Result<bool> {
    match f.try_lock() {
        Ok(()) => Ok(true),
        Err(std::fs::TryLockError::WouldBlock) => Ok(false),
        Err(std::fs::TryLockError::Error(e)) => Err(e),
    }
}

/// Removes files and folders (best effort); returns how many there were.
fn remove_all(files: &[PathBuf]) -> usize {
    for f in files {
        let _ = if f.is_dir() { std::fs::remove_dir_all(f) } else { std::fs::remove_file(f) };
    }
    files.len()
}

/// The runs whose lock this process holds shared.
fn held() -> std::sync::MutexGuard<'static, Vec<(String, std::fs::File)>> {
    static HELD: std::sync::Mutex<Vec<(String, std::fs::File)>> = std::sync::Mutex::new(Vec::new());
    HELD.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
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
    // Runs started at the same instant by one process (`swarm mc --processes --jobs 2`) differ
    // by their count.
    static COUNT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in t.to_le_bytes().iter().chain(std::process::id().to_le_bytes().iter()).chain(n.to_le_bytes().iter()) {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    format!("{:08x}", h as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_world_holds_a_run_and_its_locks_are_not_leftovers() {
        let run = format!("u{}", fresh_run_id());
        let ns = Namespace::new(RunNames::new(&run).expect("id")).expect("namespace");
        assert!(ns.claim_world().expect("claim"), "the first claim is ours");
        assert!(ns.claim_world().expect("claim"), "a second claim in the same process keeps it");
        // Another open file description (as another world would have) cannot take it.
        let other = std::fs::File::open(ns.world_lock_path()).expect("world lock file");
        assert!(matches!(other.try_lock(), Err(std::fs::TryLockError::WouldBlock)));
        assert!(ns.files().contains(&ns.lock_path()) && ns.files().contains(&ns.world_lock_path()));
        assert!(ns.leftovers().is_empty(), "{:?}", ns.leftovers());
        let stray = Path::new(SHM_DIR).join(format!("{}stray", ns.names().prefix()));
        std::fs::write(&stray, b"x").expect("stray file");
        assert_eq!(ns.leftovers(), vec![stray]);
        assert_eq!(ns.files_but_lock().len(), 2, "a clean removes the world lock too");
        ns.remove_files();
        assert!(ns.files().is_empty());
        drop(other);
    }
}
