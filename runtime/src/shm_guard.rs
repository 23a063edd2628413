//! The guard of each MRV's shared-memory files.
//!
//! Every agent runs as the world's user, and iceoryx2's file modes (0600: owner only) keep out
//! only other users, so one agent could map another MRV's data segment or connection by its name
//! and read its samples or rewrite its commands without opening a port ([`ipc::port_files`]).
//! Where the world may use fanotify (`CAP_SYS_ADMIN`: it runs as root) it marks each MRV's files
//! for permission events. Every open of a marked file then waits for this guard's answer, given
//! on a thread of its own: the world and the MRV's own agent process (or a descendant) are
//! allowed, everyone else gets `EPERM` and is named to the link, which kills an agent as an
//! intruder and says a stranger ([`crate::process_link`]). A file opened before it was marked
//! (an agent's own files exist from its start, and are marked once it has joined) is found by
//! [`ShmGuard::holders`], a look at every process's maps and descriptors after each join.
//!
//! Without `CAP_SYS_ADMIN` there is no guard ([`ShmGuard::start`] says why), and the world says
//! once that agents share one user (`summary.json`'s `processes.isolation`).

use std::collections::HashMap;
use std::os::fd::AsFd;
use std::os::unix::fs::MetadataExt;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use ipc::Port;
use ipc::port_files::publisher_of_file;
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::fanotify::{EventFFlags, Fanotify, FanotifyResponse, InitFlags, MarkFlags, MaskFlags, Response};

use crate::ownership;

/// Where iceoryx2 0.10 keeps a run's data segments and connections.
const SHM: &str = "/dev/shm";

/// How often the guard's thread looks at its stop flag while no open waits.
const POLL: Duration = Duration::from_millis(50);

/// A process refused (or found holding) a file of MRV `victim`'s `port`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Refusal {
    pub victim: u32,
    pub port: Port,
    pub pid: u32,
}

/// Why the world runs without a guard.
#[derive(Debug, thiserror::Error)]
pub enum GuardError {
    #[error("fanotify is not available to the world ({0}; it needs CAP_SYS_ADMIN, i.e. a world run as root)")]
    Unavailable(nix::Error),
    #[error("starting the guard's thread: {0}")]
    Thread(std::io::Error),
}

/// One marked file.
#[derive(Debug, Clone, Copy)]
struct Owner {
    victim: u32,
    port: Port,
}

/// What the guard's thread and the world share.
struct Shared {
    fan: Fanotify,
    world_pid: u32,
    /// Per MRV, the pid of its agent's process (0: not known yet, so nobody can be told from it:
    /// an agent started by hand before its hello; every open is allowed).
    owners: Vec<AtomicU32>,
    /// The marked files, by (device, inode): a hard link or `/proc/PID/fd/N` opens the same one.
    files: Mutex<HashMap<(u64, u64), Owner>>,
    refused: Mutex<Vec<Refusal>>,
    any_refused: AtomicBool,
    stop: AtomicBool,
}

impl Shared {
    /// Whether `pid` may open a file of MRV `victim`: the world may, and so may the MRV's agent
    /// process or a descendant. A dead agent's files are anybody's to free (iceoryx2's dead-node
    /// cleanup, which any process of the run may run, and which left half done keeps a restart
    /// out); whoever keeps one open is found once the restart has joined ([`ShmGuard::holders`]).
    fn allows(&self, victim: u32, pid: u32) -> bool {
        if pid == self.world_pid {
            return true;
        }
        match self.owners.get(victim as usize).map(|o| o.load(Ordering::Relaxed)) {
            Some(0) | None => true,
            Some(owner) => ownership::is_gone(owner) || ownership::descends_from(pid, owner),
        }
    }

    /// Answers every open that waits; returns false when the group cannot be read any more.
    fn answer(&self) -> bool {
        let events = match self.fan.read_events() {
            Ok(e) => e,
            Err(nix::Error::EAGAIN | nix::Error::EINTR) => return true,
            Err(e) => {
                tracing::warn!(
                    "the shared-memory guard cannot read its events ({e}); opens of guarded files are allowed from here on"
                );
                return false;
            }
        };
        for ev in events {
            let Some(fd) = ev.fd() else { continue }; // a queue overflow: nothing waits
            if !ev.mask().contains(MaskFlags::FAN_OPEN_PERM) {
                continue;
            }
            let pid = u32::try_from(ev.pid()).unwrap_or(0);
            let owner = nix::sys::stat::fstat(fd).ok().and_then(|st| {
                self.files.lock().unwrap_or_else(PoisonError::into_inner).get(&(st.st_dev, st.st_ino)).copied()
            });
            let allow = owner.is_none_or(|o| self.allows(o.victim, pid));
            // A refusal is noted before the opener learns of it: whatever it does next (its
            // answer of this tick) comes after, so the world names it in this very exchange.
            if let (false, Some(o)) = (allow, owner) {
                self.refused.lock().unwrap_or_else(PoisonError::into_inner).push(Refusal {
                    victim: o.victim,
                    port: o.port,
                    pid,
                });
                self.any_refused.store(true, Ordering::Release);
            }
            let response = if allow { Response::FAN_ALLOW } else { Response::FAN_DENY };
            if let Err(e) = self.fan.write_response(FanotifyResponse::new(fd, response)) {
                tracing::warn!("the shared-memory guard could not answer an open by pid {pid}: {e}");
            }
        }
        true
    }
}

/// The guard of a run's MRV files: a fanotify group and the thread that answers it.
pub struct ShmGuard {
    shared: Arc<Shared>,
    prefix: String,
    /// Marked files by name, for [`Self::holders`].
    names: HashMap<String, Owner>,
    thread: Option<JoinHandle<()>>,
}

impl ShmGuard {
    /// A guard for the `n` MRVs of the run whose files start with `prefix`
    /// ([`ipc::RunNames::prefix`]); no file is marked yet.
    pub fn start(prefix: &str, n: usize) -> Result<Self, GuardError> {
        let fan = Fanotify::init(
            InitFlags::FAN_CLASS_CONTENT | InitFlags::FAN_CLOEXEC | InitFlags::FAN_NONBLOCK,
            EventFFlags::O_RDONLY | EventFFlags::O_CLOEXEC | EventFFlags::O_LARGEFILE,
        )
        .map_err(GuardError::Unavailable)?;
        let shared = Arc::new(Shared {
            fan,
            world_pid: std::process::id(),
            owners: (0..n).map(|_| AtomicU32::new(0)).collect(),
            files: Mutex::new(HashMap::new()),
            refused: Mutex::new(Vec::new()),
            any_refused: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
        let s = shared.clone();
        let thread = std::thread::Builder::new()
            .name("shm-guard".into())
            .spawn(move || {
                while !s.stop.load(Ordering::Relaxed) {
                    let mut fds = [PollFd::new(s.fan.as_fd(), PollFlags::POLLIN)];
                    match poll(&mut fds, PollTimeout::try_from(POLL).unwrap_or(PollTimeout::MAX)) {
                        Ok(0) | Err(nix::Error::EINTR) => continue,
                        Ok(_) if s.answer() => {}
                        Ok(_) => break,
                        Err(e) => {
                            tracing::warn!("the shared-memory guard cannot wait for its events ({e})");
                            break;
                        }
                    }
                }
            })
            .map_err(GuardError::Thread)?;
        Ok(Self { shared, prefix: prefix.to_string(), names: HashMap::new(), thread: Some(thread) })
    }

    /// MRV `id`'s agent runs in process `pid` (0: not known).
    pub fn set_owner(&self, id: u32, pid: u32) {
        if let Some(o) = self.shared.owners.get(id as usize) {
            o.store(pid, Ordering::Relaxed);
        }
    }

    /// Marks the files of every publisher on the MRVs' services of `ports` not marked yet, each
    /// MRV's agent being the process `owner_of` says (none: not known yet); returns how many.
    pub fn mark_run(
        &mut self,
        ports: &ipc::WorldPorts,
        owner_of: impl Fn(u32) -> Option<u32>,
    ) -> std::io::Result<usize> {
        let mut publishers: HashMap<u128, (u32, Port)> = HashMap::new();
        let mut ids = Vec::new();
        for id in 0..ports.len() as u32 {
            self.set_owner(id, owner_of(id).unwrap_or(0));
            ports.publisher_ids(id, &mut ids);
            publishers.extend(ids.iter().map(|&(p, port)| (p, (id, port))));
        }
        self.mark(&publishers)
    }

    /// Marks every data segment and connection of the run not marked yet whose publisher is in
    /// `publishers` (port id → MRV and port, from [`ipc::WorldPorts::publisher_ids`]); returns
    /// how many it marked.
    pub fn mark(&mut self, publishers: &HashMap<u128, (u32, Port)>) -> std::io::Result<usize> {
        let mut marked = 0;
        let dir = std::fs::File::open(SHM)?;
        for entry in std::fs::read_dir(SHM)? {
            let Ok(entry) = entry else { continue };
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            let Some((publisher, _)) = publisher_of_file(name, &self.prefix) else { continue };
            let Some(&(victim, port)) = publishers.get(&publisher) else { continue };
            if self.names.contains_key(name) {
                continue;
            }
            let path = Path::new(SHM).join(name);
            // Gone since the listing (a port closed): nothing to guard.
            let Ok(meta) = std::fs::metadata(&path) else { continue };
            let owner = Owner { victim, port };
            // Recorded before the mark: an open that waits on the new mark finds its owner.
            self.shared.files.lock().unwrap_or_else(PoisonError::into_inner).insert((meta.dev(), meta.ino()), owner);
            match self.shared.fan.mark(MarkFlags::FAN_MARK_ADD, MaskFlags::FAN_OPEN_PERM, dir.as_fd(), Some(name)) {
                Ok(()) => {
                    self.names.insert(name.to_string(), owner);
                    marked += 1;
                }
                Err(nix::Error::ENOENT) => {}
                Err(e) => return Err(std::io::Error::from(e)),
            }
        }
        Ok(marked)
    }

    /// The opens refused since the last call, in `out`; cheap when there were none.
    pub fn take_refusals(&self, out: &mut Vec<Refusal>) {
        if self.shared.any_refused.swap(false, Ordering::Acquire) {
            out.append(&mut self.shared.refused.lock().unwrap_or_else(PoisonError::into_inner));
        }
    }

    /// Every process but the world that maps or holds open a marked file: what was opened before
    /// its mark. Read from `/proc/PID/maps` and `/proc/PID/fd` of every process on the machine.
    pub fn holders(&self) -> Vec<Refusal> {
        let mut found = Vec::new();
        let Ok(procs) = std::fs::read_dir("/proc") else { return found };
        for p in procs.flatten() {
            let Some(pid) = p.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else { continue };
            if pid == self.shared.world_pid {
                continue;
            }
            let mut seen: Vec<Owner> = Vec::new();
            let mut note = |name: &str| {
                if let Some(&o) = self.names.get(name)
                    && !seen.iter().any(|s| s.victim == o.victim && s.port == o.port)
                {
                    seen.push(o);
                }
            };
            if let Ok(maps) = std::fs::read_to_string(format!("/proc/{pid}/maps")) {
                for line in maps.lines() {
                    if let Some(i) = line.find("/dev/shm/") {
                        let name = line[i + 9..].trim_end_matches(" (deleted)");
                        note(name);
                    }
                }
            }
            if let Ok(fds) = std::fs::read_dir(format!("/proc/{pid}/fd")) {
                for fd in fds.flatten() {
                    if let Ok(target) = std::fs::read_link(fd.path())
                        && let Ok(rest) = target.strip_prefix(SHM)
                        && let Some(name) = rest.to_str()
                    {
                        note(name);
                    }
                }
            }
            for o in seen {
                if !self.shared.allows(o.victim, pid) {
                    found.push(Refusal { victim: o.victim, port: o.port, pid });
                }
            }
        }
        found
    }

    /// How many files are guarded.
    pub fn guarded(&self) -> usize {
        self.names.len()
    }
}

impl Drop for ShmGuard {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        // Closing the group (the last `Arc`) removes every mark and allows what still waits.
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// As root (CI): a file of MRV 1 marked, its owner allowed, another process refused and
    /// named, and the holder of a file opened before its mark found.
    #[test]
    fn an_mrvs_file_is_opened_only_by_its_own_agent() {
        let prefix = format!("mrv_guardtest{}_", std::process::id());
        let mut guard = match ShmGuard::start(&prefix, 2) {
            Ok(g) => g,
            Err(GuardError::Unavailable(e)) => {
                eprintln!("skipped: fanotify is not available here ({e}; the test needs root)");
                return;
            }
            Err(e) => panic!("{e}"),
        };
        let data = Path::new(SHM).join(format!("{prefix}0a1b_4242.data"));
        let other = Path::new(SHM).join(format!("{prefix}0a1b_77_88.connection"));
        std::fs::write(&data, b"samples").unwrap();
        std::fs::write(&other, b"queue").unwrap();
        // Opened before the mark by a process that keeps it open.
        let mut early = std::process::Command::new("sh")
            .args(["-c", &format!("exec 3<{} ; sleep 30", other.display())])
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(200));
        let publishers: HashMap<u128, (u32, Port)> =
            [(4242, (1, Port::Commands)), (77, (0, Port::Sensors))].into_iter().collect();
        assert_eq!(guard.mark(&publishers).unwrap(), 2);
        assert_eq!(guard.mark(&publishers).unwrap(), 0, "marked once");
        let me = std::process::id();
        // MRV 1's agent is a `sleep`: not this test's process.
        let mut agent = std::process::Command::new("sleep").arg("30").spawn().unwrap();
        guard.set_owner(1, agent.id());
        guard.set_owner(0, agent.id());
        // The world (this process) may open it.
        assert!(std::fs::read(&data).is_ok());
        // A process of no agent may not, and is named.
        let o = std::process::Command::new("cat").arg(&data).output().unwrap();
        assert!(!o.status.success(), "cat read a guarded file");
        assert!(String::from_utf8_lossy(&o.stderr).contains("not permitted"), "{}", String::from_utf8_lossy(&o.stderr));
        let mut refused = Vec::new();
        for _ in 0..100 {
            guard.take_refusals(&mut refused);
            if !refused.is_empty() {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(refused.len(), 1, "{refused:?}");
        assert_eq!((refused[0].victim, refused[0].port), (1, Port::Commands));
        assert_ne!(refused[0].pid, me);
        // The early opener holds MRV 0's connection.
        let held = guard.holders();
        assert!(held.contains(&Refusal { victim: 0, port: Port::Sensors, pid: early.id() }), "{held:?}");
        assert!(held.iter().all(|r| r.pid != agent.id()));
        for c in [&mut early, &mut agent] {
            c.kill().unwrap();
            c.wait().unwrap();
        }
        drop(guard);
        std::fs::remove_file(&data).unwrap();
        std::fs::remove_file(&other).unwrap();
    }
}
