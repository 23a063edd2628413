//! The agent ceiling: what a run of N agent processes needs from this machine, checked before
//! anything starts, so that a run too large for it is refused with the limit that binds and how
//! to raise it (exit 2) instead of failing half-way through creating services.
//!
//! Per-agent costs, measured on this project's machine (iceoryx2 0.10, fig10 lockstep, the
//! world's `/proc/PID/{fd,maps,smaps_rollup}` at N = 256 and 512):
//! - descriptors in the world: 16.0 per agent (4,116 at 256, 8,212 at 512) — without raising
//!   `RLIMIT_NOFILE` past its hard limit of 20,000 a run of 5,000 failed at agent 1,998;
//! - memory maps in the world: 10.0 per agent (2,602 and 5,162), against `vm.max_map_count`;
//! - processes: one per agent, against `kernel.pid_max` and `RLIMIT_NPROC`;
//! - memory: about 0.55 MiB in the world and 2 MiB (PSS) in each agent; shared memory
//!   64 KiB per agent in `/dev/shm`;
//! - with messages (`comms`), each agent's inbox service: 5 more descriptors and 3 more maps
//!   (measured with iceoryx2 0.10 at N = 256 and 512: 14.0 → 19.0 descriptors and 9.0 → 12.0
//!   maps per agent; 3,610 / 7,194 descriptors without, 4,890 / 9,754 with).
//!
//! And what an agent process holds once it runs ([`rss_kib`], [`pss_private_kib`]: the join's
//! memory figures in `summary.json`).

use base::errors::bad_input;

/// Descriptors the world holds per agent, and beyond the agents.
pub const WORLD_FDS_PER_AGENT: u64 = 16;
pub const WORLD_FDS_BASE: u64 = 256;
/// What an agent's inbox service (`comms.message_bytes > 0`) adds in the world.
pub const WORLD_FDS_PER_INBOX: u64 = 5;
pub const WORLD_MAPS_PER_INBOX: u64 = 3;

/// Descriptors the world holds per agent, with its inbox service when `messages`.
fn fds_per_agent(messages: bool) -> u64 {
    WORLD_FDS_PER_AGENT + if messages { WORLD_FDS_PER_INBOX } else { 0 }
}

/// Memory maps the world holds per agent, with its inbox service when `messages`.
fn maps_per_agent(messages: bool) -> u64 {
    WORLD_MAPS_PER_AGENT + if messages { WORLD_MAPS_PER_INBOX } else { 0 }
}

/// Descriptors a world of `n` agents needs (with or without inboxes).
pub fn world_fds(n: u64, messages: bool) -> u64 {
    WORLD_FDS_BASE + fds_per_agent(messages) * n
}

/// Memory maps the world holds per agent, and beyond the agents.
pub const WORLD_MAPS_PER_AGENT: u64 = 10;
pub const WORLD_MAPS_BASE: u64 = 1024;
/// Memory per agent (world share + agent PSS + shared memory), KiB.
pub const MEMORY_KIB_PER_AGENT: u64 = 3 * 1024;

/// The machine's limits that bound N.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// `RLIMIT_NOFILE` the world can reach: the hard limit, or `fs.nr_open` where the process
    /// may raise the hard limit (root).
    pub nofile: u64,
    pub nofile_raisable: bool,
    /// `vm.max_map_count`.
    pub max_map_count: u64,
    /// Process ids free: `kernel.pid_max` less the processes running.
    pub pids_free: u64,
    /// `RLIMIT_NPROC` (processes of this user); `u64::MAX` when unlimited.
    pub nproc: u64,
    /// `MemAvailable` (KiB).
    pub mem_available_kib: u64,
}

/// Memory of one MRV in the in-process engine (world state, samples, agent, writer), KiB: the
/// slope of peak RSS between N = 10,000 (66,960 KiB) and 40,000 (238,844 KiB), 5.7, rounded up.
pub const SIM_KIB_PER_MRV: u64 = 6;

/// Refuses an in-process run of `n` MRVs that this machine's available memory cannot hold
/// (with the estimate and the limit), before anything is written.
pub fn check_sim_memory(n: usize) -> Result<(), anyhow::Error> {
    let Some(avail) = mem_available_kib() else { return Ok(()) };
    let need = n as u64 * SIM_KIB_PER_MRV;
    if need > avail {
        return Err(bad_input(format!(
            "swarm.count: {n} MRVs need about {} MiB in one process ({SIM_KIB_PER_MRV} KiB each), and this machine has {} MiB available; at most {} MRVs fit",
            need / 1024,
            avail / 1024,
            avail / SIM_KIB_PER_MRV
        )));
    }
    Ok(())
}

/// The largest N and the limit that sets it.
#[derive(Debug, Clone, PartialEq)]
pub struct Ceiling {
    pub n: usize,
    pub bound_by: String,
}

fn read_u64(path: &str) -> Option<u64> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

fn mem_available_kib() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    info.lines().find(|l| l.starts_with("MemAvailable:"))?.split_whitespace().nth(1)?.parse().ok()
}

fn processes_running() -> u64 {
    std::fs::read_dir("/proc")
        .map(|d| d.filter_map(|e| e.ok()).filter(|e| e.file_name().to_string_lossy().parse::<u32>().is_ok()).count())
        .unwrap_or(0) as u64
}

impl Limits {
    /// Reads this machine's limits (unknown ones count as unlimited).
    pub fn here() -> Self {
        use nix::sys::resource::{RLIM_INFINITY, Resource, getrlimit};
        let (soft, hard) = getrlimit(Resource::RLIMIT_NOFILE).unwrap_or((RLIM_INFINITY, RLIM_INFINITY));
        let nr_open = read_u64("/proc/sys/fs/nr_open").unwrap_or(hard);
        // Raising the hard limit needs CAP_SYS_RESOURCE, and sandboxes refuse it even to root:
        // try one more and put it back to find out.
        let raisable = hard != RLIM_INFINITY
            && nix::sys::resource::setrlimit(Resource::RLIMIT_NOFILE, soft, hard + 1).is_ok()
            && nix::sys::resource::setrlimit(Resource::RLIMIT_NOFILE, soft, hard).is_ok();
        let nofile = if raisable { nr_open.max(hard) } else { hard.max(soft) };
        let nproc = getrlimit(Resource::RLIMIT_NPROC).map(|(s, _)| s).unwrap_or(RLIM_INFINITY);
        let pid_max = read_u64("/proc/sys/kernel/pid_max").unwrap_or(u64::MAX);
        Self {
            nofile,
            nofile_raisable: raisable,
            max_map_count: read_u64("/proc/sys/vm/max_map_count").unwrap_or(u64::MAX),
            pids_free: pid_max.saturating_sub(processes_running()),
            nproc: if nproc == RLIM_INFINITY { u64::MAX } else { nproc },
            mem_available_kib: mem_available_kib().unwrap_or(u64::MAX),
        }
    }

    /// The largest number of agent processes these limits admit, and which limit binds.
    pub fn max_agents(&self) -> Ceiling {
        self.max_agents_with(false)
    }

    /// [`Self::max_agents`] of a run with messages (`comms`: an inbox service per agent) or without.
    pub fn max_agents_with(&self, messages: bool) -> Ceiling {
        let (fds_per, maps_per) = (fds_per_agent(messages), maps_per_agent(messages));
        let by_fds = self.nofile.saturating_sub(WORLD_FDS_BASE) / fds_per;
        let by_maps = self.max_map_count.saturating_sub(WORLD_MAPS_BASE) / maps_per;
        let by_pids = self.pids_free.saturating_sub(64);
        let by_nproc = if self.nproc == u64::MAX {
            u64::MAX
        } else {
            self.nproc.saturating_sub(processes_running().min(self.nproc)).saturating_sub(16)
        };
        let by_mem = self.mem_available_kib / MEMORY_KIB_PER_AGENT;
        let candidates = [
            (by_fds, format!("RLIMIT_NOFILE = {} in the world ({fds_per} descriptors per agent)", self.nofile)),
            (by_maps, format!("vm.max_map_count = {} in the world ({maps_per} maps per agent)", self.max_map_count)),
            (by_pids, format!("kernel.pid_max ({} process ids free)", self.pids_free)),
            (by_nproc, format!("RLIMIT_NPROC = {}", self.nproc)),
            (by_mem, format!("MemAvailable = {} MiB (about 3 MiB per agent)", self.mem_available_kib / 1024)),
        ];
        let (n, bound_by) = candidates.into_iter().min_by_key(|(n, _)| *n).unwrap_or((u64::MAX, String::new()));
        Ceiling { n: usize::try_from(n).unwrap_or(usize::MAX), bound_by }
    }

    /// Refuses a run of `n` agent processes (with inboxes: `messages`) these limits cannot
    /// carry, naming the limit and how to raise it.
    pub fn check(&self, n: usize, messages: bool) -> anyhow::Result<()> {
        let n64 = n as u64;
        let need_fds = world_fds(n64, messages);
        let need_maps = WORLD_MAPS_BASE + maps_per_agent(messages) * n64;
        let max = self.max_agents_with(messages).n;
        let with = if messages { " with messages" } else { "" };
        let at_most = format!("this machine runs at most {max} agent processes{with}");
        if need_fds > self.nofile {
            let how = if self.nofile_raisable {
                format!("raise fs.nr_open (`sysctl -w fs.nr_open={}`)", need_fds.next_power_of_two())
            } else {
                format!(
                    "raise the hard limit (`ulimit -Hn {need_fds}` as root, or `nofile` in /etc/security/limits.conf)"
                )
            };
            return Err(bad_input(format!(
                "{n} agent processes need about {need_fds} file descriptors in the world, RLIMIT_NOFILE allows {}: {how}; {at_most}",
                self.nofile
            )));
        }
        if need_maps > self.max_map_count {
            return Err(bad_input(format!(
                "{n} agent processes need about {need_maps} memory maps in the world, vm.max_map_count is {}: raise it (`sysctl -w vm.max_map_count={}` as root); {at_most}",
                self.max_map_count,
                need_maps.next_power_of_two()
            )));
        }
        if n64 + 64 > self.pids_free {
            return Err(bad_input(format!(
                "{n} agent processes need {n} process ids, {} are free under kernel.pid_max: raise it (`sysctl -w kernel.pid_max=4194304` as root); {at_most}",
                self.pids_free
            )));
        }
        if self.nproc != u64::MAX && n64 + processes_running() > self.nproc {
            return Err(bad_input(format!(
                "{n} agent processes exceed RLIMIT_NPROC = {} (processes of this user): raise it (`ulimit -u`); {at_most}",
                self.nproc
            )));
        }
        let need_kib = MEMORY_KIB_PER_AGENT * n64;
        if need_kib > self.mem_available_kib {
            return Err(bad_input(format!(
                "{n} agent processes need about {} MiB of memory, {} MiB are available; {at_most}",
                need_kib / 1024,
                self.mem_available_kib / 1024
            )));
        }
        Ok(())
    }
}

/// `VmRSS` of a process (KiB).
pub fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// `(Pss, Private_Dirty + Private_Clean)` of a process (KiB): what it costs beyond the pages it
/// shares (the executable's text, libc) with every other agent.
pub fn pss_private_kib(pid: u32) -> Option<(u64, u64)> {
    let rollup = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    let field = |name: &str| -> Option<u64> {
        rollup.lines().find(|l| l.starts_with(name))?.split_whitespace().nth(1)?.parse().ok()
    };
    Some((field("Pss:")?, field("Private_Dirty:")? + field("Private_Clean:")?))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roomy() -> Limits {
        Limits {
            nofile: 1 << 20,
            nofile_raisable: false,
            max_map_count: 1 << 20,
            pids_free: 1 << 20,
            nproc: u64::MAX,
            mem_available_kib: 1 << 40,
        }
    }

    #[test]
    fn the_binding_limit_is_named_and_checked() {
        let l = Limits { nofile: 20_000, ..roomy() };
        let c = l.max_agents();
        assert_eq!(c.n, (20_000 - 256) / 16);
        assert!(c.bound_by.contains("RLIMIT_NOFILE"), "{}", c.bound_by);
        assert!(l.check(c.n, false).is_ok());
        // An inbox per agent (messages) takes 5 more descriptors each: that N no longer fits.
        assert!(l.check(c.n, true).is_err());
        assert!(l.check((20_000 - 256) / 21, true).is_ok());
        let e = l.check(5000, false).expect_err("5,000 agents need more descriptors").to_string();
        assert!(e.contains("RLIMIT_NOFILE allows 20000") && e.contains("ulimit -Hn"), "{e}");

        let l = Limits { max_map_count: 65_530, ..roomy() };
        assert_eq!(l.max_agents().n, (65_530 - 1024) / 10);
        let e = l.check(7000, false).expect_err("maps").to_string();
        assert!(e.contains("vm.max_map_count is 65530") && e.contains("sysctl -w vm.max_map_count"), "{e}");

        let l = Limits { pids_free: 1000, ..roomy() };
        assert!(l.check(2000, false).expect_err("pids").to_string().contains("kernel.pid_max"));
        let l = Limits { mem_available_kib: 3 * 1024 * 100, ..roomy() };
        assert_eq!(l.max_agents().n, 100);
        assert!(l.check(200, false).expect_err("memory").to_string().contains("MiB of memory"));
    }
}
