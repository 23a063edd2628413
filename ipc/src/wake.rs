//! [`Wake`]: how a process of a run waits for its next message. One type for the command line
//! (`--wake`), the world, the agents, the run spec and the bench; resolved once by the world
//! ([`Wake::resolve`]) and carried typed to every agent.

use std::time::Duration;

use serde::{Deserialize, Serialize};

/// A wake-up policy. `Auto` is what a user asks for; every process runs a resolved policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Wake {
    /// Let the world choose from the number of processes, the cores and the timing.
    #[default]
    Auto,
    /// Block on the iceoryx2 event at once (best when processes far outnumber cores).
    Block,
    /// Poll without ever blocking (burns a core per process; best when each has one).
    Spin,
    /// Poll the subscriber for this long, then block.
    Hybrid(Duration),
    /// Poll and `sched_yield` for this long after the last message, then block. Nobody is
    /// woken while everyone polls, and a core whose processes all yield never halts (on a VM
    /// waking a halted vCPU is a hypervisor round trip).
    Yield(Duration),
    /// One wake-up per tick: the world wakes every agent with one futex wake on the run's
    /// barrier page, and the last answer wakes the world ([`crate::TickBarrier`]); each side
    /// polls its word (yielding) for this long before it sleeps. `barrier` without a budget
    /// ([`BARRIER_AUTO`]) lets the world choose it as `auto` chooses between yield and block.
    /// Only agents that speak it may join (the built-in ones do).
    Barrier(Duration),
}

/// `barrier` as written without a budget: resolved by the world ([`Wake::resolve`]).
pub const BARRIER_AUTO: Duration = Duration::MAX;

/// How long a polling process yields after its last message before it blocks.
pub const YIELD_BUDGET: Duration = Duration::from_millis(20);

/// `auto` polls (yields) only up to this many processes: past it, every yield hands the core
/// to one of hundreds of other pollers and the world starves. Measured in lockstep on the
/// project's 2-vCPU VM (`swarm bench`, docs/performance.md): `yield` against `block` made 16
/// against 33 ticks/s at N = 512 and 7 against 15 at N = 1,024.
pub const YIELD_MAX_PROCESSES: usize = 300;

/// The barrier polls its word before it sleeps up to this many processes. Polling one word is
/// cheaper than polling a subscriber, so it pays further than `yield` does: in lockstep on the
/// project's 2-vCPU VM, N = 512 ran 96 and 100 ticks/s polling against 68 and 97 sleeping at
/// once, N = 1,024 25 and 25 against 32 and 32.
pub const BARRIER_POLL_MAX_PROCESSES: usize = 600;

/// This machine's cores (1 where it cannot be told).
pub fn cores() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

impl Wake {
    /// Resolves `Auto` (measured on the project's 2-vCPU VM, see docs/processes.md, "Wake-ups"):
    /// - every process can have a core: everyone spins (round trip 3.7 µs);
    /// - more processes than cores, up to [`YIELD_MAX_PROCESSES`]: everyone polls and yields,
    ///   in lockstep and in real time alike (real time at 100× with blocking agents missed
    ///   18-21 answers in two of three runs; polling missed none in three);
    /// - more: everyone blocks.
    ///
    /// Any other policy is returned as it is.
    /// `processes` counts the run's processes on this machine (agents, the world, a bridge).
    pub fn resolve(self, processes: usize, cores: usize) -> Wake {
        match self {
            Wake::Auto if processes <= cores => Wake::Spin,
            Wake::Auto if processes <= YIELD_MAX_PROCESSES => Wake::Yield(YIELD_BUDGET),
            Wake::Auto => Wake::Block,
            Wake::Barrier(BARRIER_AUTO) if processes <= BARRIER_POLL_MAX_PROCESSES => Wake::Barrier(YIELD_BUDGET),
            Wake::Barrier(BARRIER_AUTO) => Wake::Barrier(Duration::ZERO),
            w => w,
        }
    }

    /// [`Wake::resolve`], where `barrier_ok` says that every agent of the run waits on the
    /// barrier page (the world starts them all with the built-in program) and the run is in
    /// lockstep: then `auto` takes the barrier (measured on the project's 2-vCPU VM,
    /// docs/performance.md: from N = 10 to 1,024 it led or tied `block` and `yield` within the
    /// spread; at N = 1 `spin` led, 142,625 against 93,454 ticks/s, but the barrier gives the core
    /// back after 20 ms without a tick).
    pub fn resolve_for(self, processes: usize, cores: usize, barrier_ok: bool) -> Wake {
        match self {
            Wake::Auto if barrier_ok => Wake::Barrier(BARRIER_AUTO).resolve(processes, cores),
            w => w.resolve(processes, cores),
        }
    }

    /// True for the barrier, whatever its budget.
    pub fn is_barrier(self) -> bool {
        matches!(self, Wake::Barrier(_))
    }

    /// True when the world does not wake agents after publishing: they poll for their sample.
    pub fn polls(self) -> bool {
        matches!(self, Wake::Yield(_) | Wake::Spin)
    }

    /// How long a process polls after its last message before it blocks (`None`: never
    /// blocks; zero: blocks at once).
    pub fn poll_budget(self) -> Option<Duration> {
        match self {
            Wake::Spin => None,
            Wake::Hybrid(b) | Wake::Yield(b) => Some(b),
            Wake::Block | Wake::Auto => Some(Duration::ZERO),
            Wake::Barrier(b) => Some(if b == BARRIER_AUTO { YIELD_BUDGET } else { b }),
        }
    }
}

/// A `--wake` value that is not one of the policies.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}`: expected auto, block, spin, barrier, barrier:MICROSECONDS, hybrid:MICROSECONDS or yield:MICROSECONDS")]
pub struct WakeParseError(pub String);

impl std::str::FromStr for Wake {
    type Err = WakeParseError;
    fn from_str(s: &str) -> Result<Self, WakeParseError> {
        let micros = |v: &str| v.parse::<u64>().map(Duration::from_micros).map_err(|_| WakeParseError(s.into()));
        match s {
            "auto" => Ok(Wake::Auto),
            "block" => Ok(Wake::Block),
            "spin" => Ok(Wake::Spin),
            "barrier" => Ok(Wake::Barrier(BARRIER_AUTO)),
            _ => match (s.strip_prefix("hybrid:"), s.strip_prefix("yield:"), s.strip_prefix("barrier:")) {
                (Some(us), _, _) => micros(us).map(Wake::Hybrid),
                (_, Some(us), _) => micros(us).map(Wake::Yield),
                (_, _, Some(us)) => micros(us).map(Wake::Barrier),
                _ => Err(WakeParseError(s.into())),
            },
        }
    }
}

impl std::fmt::Display for Wake {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Wake::Auto => write!(f, "auto"),
            Wake::Block => write!(f, "block"),
            Wake::Spin => write!(f, "spin"),
            Wake::Barrier(BARRIER_AUTO) => write!(f, "barrier"),
            Wake::Barrier(b) => write!(f, "barrier:{}", b.as_micros()),
            Wake::Hybrid(b) => write!(f, "hybrid:{}", b.as_micros()),
            Wake::Yield(b) => write!(f, "yield:{}", b.as_micros()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_policy_round_trips_through_its_text() {
        for w in [
            Wake::Auto,
            Wake::Block,
            Wake::Spin,
            Wake::Barrier(BARRIER_AUTO),
            Wake::Barrier(Duration::from_micros(500)),
            Wake::Hybrid(Duration::from_micros(50)),
            Wake::Yield(Duration::from_millis(20)),
        ] {
            assert_eq!(w.to_string().parse::<Wake>(), Ok(w));
        }
        for bad in ["", "hybrid", "yield:", "yield:-1", "hybrid:1.5", "fast"] {
            assert_eq!(bad.parse::<Wake>(), Err(WakeParseError(bad.into())), "{bad}");
        }
    }

    #[test]
    fn auto_resolves_by_processes_and_cores() {
        assert_eq!(Wake::Auto.resolve(2, 2), Wake::Spin);
        assert_eq!(Wake::Auto.resolve(41, 2), Wake::Yield(YIELD_BUDGET));
        assert_eq!(Wake::Auto.resolve(YIELD_MAX_PROCESSES + 1, 2), Wake::Block);
        assert_eq!(Wake::Block.resolve(2, 2), Wake::Block);
        assert_eq!(Wake::Auto.resolve(41, 2).resolve(2, 2), Wake::Yield(YIELD_BUDGET));
        assert_eq!(Wake::Barrier(BARRIER_AUTO).resolve(41, 2), Wake::Barrier(YIELD_BUDGET));
        assert_eq!(Wake::Barrier(BARRIER_AUTO).resolve(BARRIER_POLL_MAX_PROCESSES, 2), Wake::Barrier(YIELD_BUDGET));
        assert_eq!(
            Wake::Barrier(BARRIER_AUTO).resolve(BARRIER_POLL_MAX_PROCESSES + 1, 2),
            Wake::Barrier(Duration::ZERO)
        );
        assert_eq!(Wake::Barrier(Duration::from_micros(7)).resolve(2_000, 2), Wake::Barrier(Duration::from_micros(7)));
        assert_eq!(Wake::Auto.resolve_for(41, 2, true), Wake::Barrier(YIELD_BUDGET));
        assert_eq!(Wake::Auto.resolve_for(1_025, 2, true), Wake::Barrier(Duration::ZERO));
        assert_eq!(Wake::Auto.resolve_for(2, 2, true), Wake::Barrier(YIELD_BUDGET));
        assert_eq!(Wake::Auto.resolve_for(2, 2, false), Wake::Spin);
        assert_eq!(Wake::Auto.resolve_for(41, 2, false), Wake::Yield(YIELD_BUDGET));
        assert_eq!(Wake::Block.resolve_for(41, 2, true), Wake::Block);
    }
}
