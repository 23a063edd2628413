//! [`TickBarrier`]: one wake-up for a whole lockstep tick (`--wake barrier`).
//!
//! iceoryx2 0.10's event notifier sends one datagram per listener, so waking N agents costs N
//! `sendto`s in the world and N `recvfrom`s in the agents, and the answers as many again. Here
//! the world publishes every sample (iceoryx2 samples, as with every policy), then bumps one
//! futex word in a page of the run's shared memory and wakes every waiting agent with one
//! `FUTEX_WAKE`; each agent, after publishing its command, counts a shared countdown down, and
//! the one that takes it to zero wakes the world with a second futex word.
//!
//! Both sides first poll their word for a budget (yielding the core between looks, as the
//! `yield` policy polls its subscribers, but one word instead of N services), then sleep on the
//! futex; a wake-up system call is made only for a side that sleeps (`sleepers`, `world_asleep`),
//! so a tick where everyone is still polling costs no system call at all.
//!
//! The agents are woken in groups of consecutive ids ([`GROUP`] or more each), each group on
//! its own futex word, as soon as the group's samples are out: at N = 1,024 the first agents
//! step on the second core while the world still publishes to the rest (the profile in
//! docs/performance.md had that core idle for the world's whole publish). One word for all is
//! what a run of up to [`GROUP`] agents has, as before.
//!
//! The countdown is a wake-up hint, never the truth: the world still collects the commands from
//! their iceoryx2 services and detects a dead or frozen agent at its deadline as before. An
//! agent that answers late (it was stopped, or it answered a blank sample) can at most wake the
//! world early; the world then finds an answer missing and waits again.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use crate::error::TransportError;
use crate::namespace::{Namespace, SHM_DIR};

/// The shared page: six words, each on its own cache line so that the agents' countdown does
/// not bounce the line the world's wake word sits on.
#[repr(C, align(64))]
struct Words {
    /// Bumped once per tick after every sample is out; agents wait on it.
    tick: AtomicU32,
    _pad0: [u8; 60],
    /// Answers still expected this tick.
    pending: AtomicU32,
    _pad1: [u8; 60],
    /// Bumped by the agent whose answer takes `pending` to zero; the world waits on it.
    world: AtomicU32,
    _pad2: [u8; 60],
    /// Agents asleep on `tick` (or about to be): the world wakes them only when not zero.
    sleepers: AtomicU32,
    _pad3: [u8; 60],
    /// 1 while the world sleeps (or is about to) on `world`.
    world_asleep: AtomicU32,
    _pad4: [u8; 60],
    /// How both sides poll before they sleep ([`Poll`] as a word), set by the world.
    poll: AtomicU32,
    _pad5: [u8; 60],
    /// Agents per wake-up group (ids `g * group_size ..`), set by the world.
    group_size: AtomicU32,
    _pad6: [u8; 60],
    groups: [Group; MAX_GROUPS],
}

/// One wake-up group's words, on a cache line of their own.
#[repr(C, align(64))]
struct Group {
    /// Bumped once the group's samples are out; its agents wait on it.
    tick: AtomicU32,
    /// The group's agents asleep on `tick` (or about to be).
    sleepers: AtomicU32,
    /// The group's answers still expected this tick (`u32::MAX`: not counted this tick).
    pending: AtomicU32,
    _pad: [u8; 52],
}

/// What [`TickBarrier::wait_groups`] saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answers {
    /// The countdown of the whole tick reached zero.
    All,
    /// These groups (bit g: group g) have answered, each reported once per tick.
    Groups(u64),
    /// Neither, before the timeout.
    Waiting,
}

/// The fewest agents of a wake-up group: a run of up to this many has one group. Each group
/// costs the world a look at its sleepers and, where one sleeps, a `FUTEX_WAKE`.
pub const GROUP: u32 = 64;

/// The most wake-up groups (a larger run has larger groups).
pub const MAX_GROUPS: usize = 64;

/// The wake-up group size of a run of `agents`.
pub fn group_size(agents: u32) -> u32 {
    GROUP.max(agents.div_ceil(MAX_GROUPS as u32))
}

/// How a side polls its word before it sleeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// `sched_yield` between looks.
    Yield,
    /// Spin between looks (every process of the run has a core of its own).
    Spin,
}

impl Poll {
    /// Spin while every process of the run (`processes`, the world's among them) has a core.
    pub fn for_processes(processes: usize, cores: usize) -> Poll {
        if processes <= cores { Poll::Spin } else { Poll::Yield }
    }
}

/// A yielding look that lost the core this long was preempted (by another program, when the
/// run got nowhere meanwhile: see `poll_until`).
pub const PREEMPTED_AFTER: Duration = Duration::from_micros(500);

/// Two preempted looks this close together mean a program competes for the cores: one alone is
/// as likely the hypervisor or a kernel thread, and would make a run that has the machine to
/// itself sleep for [`PREEMPTED_FOR`].
pub const PREEMPTED_TWICE_WITHIN: Duration = Duration::from_millis(100);

/// After that, this process sleeps at once for this long before it polls again (with 50 ms,
/// N = 10 beside a hog fell to 326 ticks/s against `block`'s 5,082).
pub const PREEMPTED_FOR: Duration = Duration::from_secs(1);

/// What this process saw of its own preemption.
#[derive(Debug, Default)]
struct Preemption {
    /// The last preempted look.
    late: std::cell::Cell<Option<std::time::Instant>>,
    /// Since when this process sleeps without polling.
    sleeping_since: std::cell::Cell<Option<std::time::Instant>>,
}

impl Preemption {
    fn sleeping(&self) -> bool {
        self.sleeping_since.get().is_some_and(|t| t.elapsed() < PREEMPTED_FOR)
    }

    /// A look came back preempted; true when it is the second within [`PREEMPTED_TWICE_WITHIN`].
    fn preempted(&self) -> bool {
        let now = std::time::Instant::now();
        let twice = self.late.get().is_some_and(|t| now.duration_since(t) < PREEMPTED_TWICE_WITHIN);
        self.late.set(Some(now));
        if twice {
            self.sleeping_since.set(Some(now));
        }
        twice
    }
}

/// Polls `ready` for up to `budget`, as `mode` says; true if it became ready. `progress` is the
/// run's state on the page (tick and countdown), which moves whenever one of the run's own
/// processes gets somewhere.
fn poll_until(
    mode: Poll,
    budget: Duration,
    preemption: &Preemption,
    ready: impl Fn() -> bool,
    progress: impl Fn() -> u64,
) -> bool {
    if budget.is_zero() || preemption.sleeping() {
        return ready();
    }
    // One clock read per look (the profile of a lockstep run at N = 40 had 7 % of the agents'
    // time in the three it used to take): the loop's bound and the yield's lateness both
    // measure from it.
    let start = std::time::Instant::now();
    let mut now = start;
    while now.duration_since(start) < budget {
        if ready() {
            return true;
        }
        match mode {
            // A spinner has a core of its own and never bails out: beside a hog at N = 1,
            // spinning on measured better than sleeping.
            Poll::Spin => {
                std::hint::spin_loop();
                now = std::time::Instant::now();
            }
            Poll::Yield => {
                let before = progress();
                std::thread::yield_now();
                let back = std::time::Instant::now();
                // Beside a hog every yield hands it a whole time slice, while a sleeper woken
                // by the futex gets the core back at once. A yield that came back late is the
                // hog's doing only when the run got nowhere meanwhile: with more processes
                // than cores it often comes back late because the run's own processes had the
                // core (sleeping on every late yield made N = 40 three times slower).
                if back.duration_since(now) > PREEMPTED_AFTER && progress() == before && preemption.preempted() {
                    return ready();
                }
                now = back;
            }
        }
    }
    ready()
}

const LEN: usize = std::mem::size_of::<Words>();

/// One run's barrier page, mapped shared. The world creates it, the agents open it.
pub struct TickBarrier {
    words: std::ptr::NonNull<Words>,
    path: PathBuf,
    /// What this process saw of its own preemption.
    preemption: Preemption,
    /// An agent's: the wake-up group it waits with (that of its highest MRV).
    group: usize,
    /// The world's: the run's wake-up groups.
    groups: usize,
    /// The world's: groups released this tick (none between ticks).
    released: std::cell::Cell<usize>,
    /// The world's: groups whose answers it was told of this tick (bit g: group g).
    collected: std::cell::Cell<u64>,
}

// SAFETY: the mapping is only ever accessed through atomics, from whichever thread owns this
// (not Sync: the preemption note is this process's own, in a Cell).
unsafe impl Send for TickBarrier {}

impl std::fmt::Debug for TickBarrier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TickBarrier").field("path", &self.path).finish()
    }
}

/// `/dev/shm/<prefix>barrier`: the run's barrier page (one of the run's files, so `swarm clean`
/// and the world's end remove it with the rest).
pub fn barrier_path(ns: &Namespace) -> PathBuf {
    Path::new(SHM_DIR).join(format!("{}barrier", ns.names().prefix()))
}

impl TickBarrier {
    /// The world's: creates (or resets) the run's barrier page.
    pub fn create(ns: &Namespace, poll: Poll, agents: u32) -> Result<Self, TransportError> {
        let path = barrier_path(ns);
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&path)
            .map_err(|e| barrier_error(&path, "creating", &e))?;
        file.set_len(LEN as u64).map_err(|e| barrier_error(&path, "sizing", &e))?;
        let mut page = Self::map(file, path)?;
        page.words().poll.store(u32::from(poll == Poll::Spin), Ordering::SeqCst);
        let size = group_size(agents);
        page.words().group_size.store(size, Ordering::SeqCst);
        page.groups = MAX_GROUPS.min(agents.div_ceil(size).max(1) as usize);
        Ok(page)
    }

    /// How this run's processes poll (the world's choice, read from the page).
    pub fn poll_mode(&self) -> Poll {
        if self.words().poll.load(Ordering::Relaxed) == 1 { Poll::Spin } else { Poll::Yield }
    }

    /// An agent's: opens the page its world created (before the spec went out).
    pub fn open(ns: &Namespace) -> Result<Self, TransportError> {
        let path = barrier_path(ns);
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|e| barrier_error(&path, "opening", &e))?;
        let len = file.metadata().map_err(|e| barrier_error(&path, "reading", &e))?.len();
        if len < LEN as u64 {
            return Err(TransportError::Barrier {
                path,
                cause: format!("{len} bytes, expected {LEN} (not a barrier page of this build)"),
            });
        }
        Self::map(file, path)
    }

    fn map(file: std::fs::File, path: PathBuf) -> Result<Self, TransportError> {
        use std::os::fd::AsRawFd;
        // SAFETY: a fresh shared mapping of a file at least LEN bytes long; the pointer is
        // checked, page-aligned (so aligned for Words) and unmapped only in Drop. The file may
        // be closed once mapped.
        let p = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                LEN,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        if p == libc::MAP_FAILED {
            return Err(barrier_error(&path, "mapping", &std::io::Error::last_os_error()));
        }
        let words = std::ptr::NonNull::new(p.cast::<Words>()).expect("mmap never returns null on success");
        Ok(Self {
            words,
            path,
            preemption: Preemption::default(),
            group: 0,
            groups: 1,
            released: std::cell::Cell::new(0),
            collected: std::cell::Cell::new(0),
        })
    }

    /// An agent's page for the MRVs `ids` (one process may host several): it waits with the
    /// group of the highest, whose samples go out last.
    pub fn for_ids(mut self, ids: &[u32]) -> Self {
        let size = self.words().group_size.load(Ordering::SeqCst).max(1);
        let top = ids.iter().copied().max().unwrap_or(0);
        self.group = ((top / size) as usize).min(MAX_GROUPS - 1);
        self
    }

    fn my_group(&self) -> &Group {
        &self.words().groups[self.group]
    }

    #[inline]
    fn words(&self) -> &Words {
        // SAFETY: mapped for the life of self; every field is an atomic (or padding).
        unsafe { self.words.as_ref() }
    }

    /// The tick word now: an agent reads it *before* it looks for a sample, and waits only while
    /// it is unchanged, so a sample published in between is never slept through.
    #[inline]
    pub fn tick_word(&self) -> u32 {
        self.my_group().tick.load(Ordering::Acquire)
    }

    /// World, before the tick's first sample goes out: `expected` answers are awaited. Set
    /// before, not after, the samples: an agent still awake from the last tick may see its
    /// sample at once and answer before the world has woken anyone.
    #[inline]
    pub fn expect(&self, expected: u32) {
        self.words().pending.store(expected, Ordering::SeqCst);
    }

    /// World, before the tick's first sample goes out (with [`Self::expect`]): the ids whose
    /// answers each group awaits, in any order; `None` when the world will not collect by
    /// group this tick.
    pub fn expect_groups(&self, ids: Option<impl Iterator<Item = u32>>) {
        let w = self.words();
        let size = w.group_size.load(Ordering::Relaxed).max(1);
        let mut counts = [0u32; MAX_GROUPS];
        let counted = ids.map(|ids| ids.for_each(|id| counts[((id / size) as usize).min(MAX_GROUPS - 1)] += 1));
        for (g, n) in w.groups.iter().zip(counts).take(self.groups) {
            g.pending.store(if counted.is_some() { n } else { u32::MAX }, Ordering::SeqCst);
        }
        // A group that expects nobody is not news.
        let empty = (0..self.groups).filter(|&g| counts[g] == 0).fold(0u64, |m, g| m | 1 << g);
        self.collected.set(if counted.is_some() { empty } else { 0 });
    }

    /// World: waits until the whole tick's countdown or a group's reaches zero, or `timeout`
    /// passes, polling for `poll` first. A group is reported once per tick, so that the world
    /// collects each group as soon as it has answered while the rest still step.
    pub fn wait_groups(&self, timeout: Duration, poll: Duration) -> Answers {
        let w = self.words();
        let start = std::time::Instant::now();
        let look = || {
            if w.pending.load(Ordering::SeqCst) == 0 {
                return Answers::All;
            }
            let mut fresh = 0u64;
            for (g, group) in w.groups.iter().enumerate().take(self.groups) {
                if self.collected.get() & (1 << g) == 0 && group.pending.load(Ordering::SeqCst) == 0 {
                    fresh |= 1 << g;
                }
            }
            self.collected.set(self.collected.get() | fresh);
            if fresh == 0 { Answers::Waiting } else { Answers::Groups(fresh) }
        };
        let seen = std::cell::Cell::new(Answers::Waiting);
        let ready = || {
            seen.set(look());
            seen.get() != Answers::Waiting
        };
        if poll_until(self.poll_mode(), poll.min(timeout), &self.preemption, ready, || self.progress()) {
            return seen.get();
        }
        loop {
            let word = w.world.load(Ordering::SeqCst);
            w.world_asleep.store(1, Ordering::SeqCst);
            let now = look();
            if now != Answers::Waiting {
                w.world_asleep.store(0, Ordering::SeqCst);
                return now;
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                w.world_asleep.store(0, Ordering::SeqCst);
                return Answers::Waiting;
            }
            futex_wait(&w.world, word, left);
            w.world_asleep.store(0, Ordering::SeqCst);
        }
    }

    /// The ids of group `g` (of a run of `agents`).
    pub fn group_ids(&self, g: usize, agents: u32) -> std::ops::Range<u32> {
        let size = self.words().group_size.load(Ordering::Relaxed).max(1);
        let start = (g as u32).saturating_mul(size);
        let end = if g + 1 >= MAX_GROUPS { agents } else { start.saturating_add(size).min(agents) };
        start.min(agents)..end
    }

    /// World, after the tick's last sample: wakes every agent waiting on the tick word with one
    /// system call (also after Stop went out, and for a stalled tick).
    #[inline]
    pub fn wake_all(&self) {
        let w = self.words();
        for g in self.released.get()..self.groups {
            release(&w.groups[g]);
        }
        self.released.set(0);
        w.tick.fetch_add(1, Ordering::SeqCst);
        // An agent of an older layout waits on the page's first word.
        if w.sleepers.load(Ordering::SeqCst) > 0 {
            futex_wake(&w.tick, i32::MAX);
        }
    }

    /// World, while it publishes a tick's samples in id order: every sample to an id below
    /// `below` is out, so the groups that end there are woken now ([`Self::wake_all`] wakes the
    /// rest at the tick's end). A world that sends some samples out of order (blank ones after
    /// the others) does not call it, and wakes everyone at the end.
    #[inline]
    pub fn published_below(&self, below: u32) {
        let size = self.words().group_size.load(Ordering::Relaxed).max(1);
        let done = ((below / size) as usize).min(self.groups);
        for g in self.released.get()..done {
            release(&self.words().groups[g]);
        }
        self.released.set(self.released.get().max(done));
    }

    /// World: waits until the countdown reaches zero or `timeout` passes, polling for `poll`
    /// first; true if it reached zero.
    pub fn wait_answers(&self, timeout: Duration, poll: Duration) -> bool {
        let w = self.words();
        let start = std::time::Instant::now();
        let ready = || w.pending.load(Ordering::SeqCst) == 0;
        if poll_until(self.poll_mode(), poll.min(timeout), &self.preemption, ready, || self.progress()) {
            return true;
        }
        loop {
            let seen = w.world.load(Ordering::SeqCst);
            w.world_asleep.store(1, Ordering::SeqCst);
            if w.pending.load(Ordering::SeqCst) == 0 {
                w.world_asleep.store(0, Ordering::SeqCst);
                return true;
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                w.world_asleep.store(0, Ordering::SeqCst);
                return false;
            }
            futex_wait(&w.world, seen, left);
            w.world_asleep.store(0, Ordering::SeqCst);
        }
    }

    /// Agent: waits while the tick word is still `seen`, polling for `poll` first, then asleep
    /// at most `timeout` (spurious returns are fine: the caller looks for its sample and waits
    /// again).
    pub fn wait_tick(&self, seen: u32, timeout: Duration, poll: Duration) {
        let g = self.my_group();
        let ready = || g.tick.load(Ordering::Acquire) != seen;
        if poll_until(self.poll_mode(), poll, &self.preemption, ready, || self.progress()) {
            return;
        }
        g.sleepers.fetch_add(1, Ordering::SeqCst);
        futex_wait(&g.tick, seen, timeout);
        g.sleepers.fetch_sub(1, Ordering::SeqCst);
    }

    /// Agent: its answer is published. The answer that takes the countdown to zero wakes the
    /// world (if it sleeps); a late one finding it at zero leaves it there (no wrap-around).
    #[inline]
    pub fn answered(&self) {
        let w = self.words();
        let before = w.pending.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |p| p.checked_sub(1));
        if before == Ok(1) {
            w.world.fetch_add(1, Ordering::SeqCst);
            if w.world_asleep.load(Ordering::SeqCst) == 1 {
                futex_wake(&w.world, 1);
            }
        }
    }

    /// Agent: the answer of MRV `id` is published; as [`Self::answered`], and its group's
    /// countdown too: the answer that takes it to zero wakes the world (if it sleeps), which
    /// collects that group while the others still step.
    #[inline]
    pub fn answered_as(&self, id: u32) {
        let w = self.words();
        let size = w.group_size.load(Ordering::Relaxed).max(1);
        let g = &w.groups[((id / size) as usize).min(MAX_GROUPS - 1)];
        if g.pending.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |p| p.checked_sub(1)) == Ok(1) {
            w.world.fetch_add(1, Ordering::SeqCst);
            if w.world_asleep.load(Ordering::SeqCst) == 1 {
                futex_wake(&w.world, 1);
            }
        }
        self.answered();
    }

    /// The tick word and the countdown as one number: it changes whenever the world starts a
    /// tick or an agent answers.
    fn progress(&self) -> u64 {
        let w = self.words();
        (u64::from(w.tick.load(Ordering::Relaxed)) << 32) | u64::from(w.pending.load(Ordering::Relaxed))
    }

    /// Answers still expected this tick.
    pub fn pending(&self) -> u32 {
        self.words().pending.load(Ordering::SeqCst)
    }
}

impl Drop for TickBarrier {
    fn drop(&mut self) {
        // SAFETY: the mapping made in `map`, unmapped once.
        unsafe {
            libc::munmap(self.words.as_ptr().cast(), LEN);
        }
    }
}

/// Wakes one group: an agent counts itself a sleeper before its futex wait reads the group's
/// word, so either it sees the new word and does not sleep, or this load sees it and wakes it.
#[inline]
fn release(g: &Group) {
    g.tick.fetch_add(1, Ordering::SeqCst);
    if g.sleepers.load(Ordering::SeqCst) > 0 {
        futex_wake(&g.tick, i32::MAX);
    }
}

fn barrier_error(path: &Path, what: &str, e: &std::io::Error) -> TransportError {
    TransportError::Barrier { path: path.to_path_buf(), cause: format!("{what}: {e}") }
}

/// `FUTEX_WAIT` on a shared word (not `_PRIVATE`: the waiters are other processes), returning
/// on a wake, a signal, a changed word or the timeout alike.
fn futex_wait(word: &AtomicU32, seen: u32, timeout: Duration) {
    let ts = libc::timespec {
        tv_sec: libc::time_t::try_from(timeout.as_secs()).unwrap_or(libc::time_t::MAX),
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: the word lives in a mapping valid for the call; FUTEX_WAIT only reads it.
    unsafe {
        libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAIT, seen, &raw const ts);
    }
}

/// `FUTEX_WAKE` of up to `n` waiters on a shared word.
fn futex_wake(word: &AtomicU32, n: i32) {
    // SAFETY: as above; FUTEX_WAKE does not touch the word.
    unsafe {
        libc::syscall(libc::SYS_futex, word.as_ptr(), libc::FUTEX_WAKE, n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::names::RunNames;

    fn ns() -> Namespace {
        Namespace::new(RunNames::new(&format!("b{}", crate::namespace::fresh_run_id())).expect("id")).expect("ns")
    }

    #[test]
    fn two_preempted_looks_close_together_put_a_process_to_sleep_and_one_does_not() {
        let p = Preemption::default();
        assert!(!p.preempted(), "one preempted look is no evidence");
        assert!(!p.sleeping());
        assert!(p.preempted(), "the second within the window is");
        assert!(p.sleeping());
        let q = Preemption::default();
        assert!(!q.preempted());
        std::thread::sleep(PREEMPTED_TWICE_WITHIN + Duration::from_millis(20));
        assert!(!q.preempted(), "two preempted looks far apart are not");
        assert!(!q.sleeping());
        // A sleeping process does not poll: it looks once and goes to the futex.
        let polled = std::cell::Cell::new(0);
        let ready = || {
            polled.set(polled.get() + 1);
            false
        };
        assert!(!poll_until(Poll::Yield, Duration::from_millis(50), &p, ready, || 0));
        assert_eq!(polled.get(), 1);
    }

    #[test]
    fn a_yield_that_comes_back_late_while_the_run_moves_on_is_not_preemption() {
        // Every look comes back late (reading the page takes 1 ms here, as if the core had
        // gone elsewhere meanwhile); `moving` says whether the page changed across the look.
        let look = |moving: bool| {
            let p = Preemption::default();
            let step = std::cell::Cell::new(0u64);
            let progress = || {
                std::thread::sleep(Duration::from_millis(1));
                if moving {
                    step.set(step.get() + 1);
                }
                step.get()
            };
            let started = std::time::Instant::now();
            assert!(!poll_until(Poll::Yield, Duration::from_millis(30), &p, || false, progress));
            (started.elapsed(), p.sleeping())
        };
        let (took, sleeping) = look(true);
        assert!(
            took >= Duration::from_millis(30) && !sleeping,
            "the run's own processes had the core: polled {took:?}"
        );
        let (took, sleeping) = look(false);
        assert!(sleeping && took < Duration::from_millis(30), "another program had the core: polled {took:?}");
        // A spinner never bails out (it has a core of its own; beside a hog, spinning on beat
        // sleeping at N = 1).
        let p = Preemption::default();
        let slow = || {
            std::thread::sleep(Duration::from_millis(1));
            0
        };
        assert!(!poll_until(Poll::Spin, Duration::from_millis(10), &p, || false, slow));
        assert!(!p.sleeping());
    }

    #[test]
    fn the_page_is_laid_out_as_the_protocol_page_says() {
        use std::mem::offset_of;
        let words = [
            offset_of!(Words, tick),
            offset_of!(Words, pending),
            offset_of!(Words, world),
            offset_of!(Words, sleepers),
            offset_of!(Words, world_asleep),
            offset_of!(Words, poll),
            offset_of!(Words, group_size),
            offset_of!(Words, groups),
        ];
        assert_eq!(words, [0, 64, 128, 192, 256, 320, 384, 448]);
        assert_eq!([offset_of!(Group, tick), offset_of!(Group, sleepers), offset_of!(Group, pending)], [0, 4, 8]);
        assert_eq!((std::mem::size_of::<Group>(), LEN), (64, 4544));
    }

    #[test]
    fn groups_are_woken_as_their_samples_go_out_and_collected_as_they_answer() {
        let ns = ns();
        // 200 agents: groups of 64 (ids 0-63, 64-127, 128-191, 192-199).
        let world = TickBarrier::create(&ns, Poll::Yield, 200).expect("create");
        assert_eq!(world.groups, 4);
        assert_eq!(world.group_ids(3, 200), 192..200);
        let first = TickBarrier::open(&ns).expect("open").for_ids(&[5]);
        // A process hosting MRVs 60-70 waits with the group of 70.
        let straddling = TickBarrier::open(&ns).expect("open").for_ids(&[60, 70]);
        let last = TickBarrier::open(&ns).expect("open").for_ids(&[199]);
        let seen = [first.tick_word(), straddling.tick_word(), last.tick_word()];
        world.expect_groups(Some([5u32, 70, 199].into_iter()));
        world.expect(3);
        // Samples below 64 are out: only the first group moves.
        world.published_below(64);
        assert_ne!(first.tick_word(), seen[0]);
        assert_eq!((straddling.tick_word(), last.tick_word()), (seen[1], seen[2]));
        // Nobody answered yet; groups 2 (nobody expected) is no news.
        assert_eq!(world.wait_groups(Duration::from_millis(1), Duration::ZERO), Answers::Waiting);
        first.answered_as(5);
        assert_eq!(world.wait_groups(Duration::from_secs(5), Duration::ZERO), Answers::Groups(0b1));
        // Reported once.
        assert_eq!(world.wait_groups(Duration::from_millis(1), Duration::ZERO), Answers::Waiting);
        world.wake_all();
        assert_ne!(straddling.tick_word(), seen[1]);
        assert_ne!(last.tick_word(), seen[2]);
        let t = std::time::Instant::now();
        std::thread::scope(|s| {
            s.spawn(move || {
                std::thread::sleep(Duration::from_millis(5));
                straddling.answered_as(70);
            });
            // Without the group's wake the wait would end only at its 30-s timeout.
            assert_eq!(world.wait_groups(Duration::from_secs(30), Duration::ZERO), Answers::Groups(0b10));
        });
        assert!(t.elapsed() < Duration::from_secs(10), "woken after {:?}", t.elapsed());
        last.answered_as(199);
        assert_eq!(world.wait_groups(Duration::from_secs(5), Duration::ZERO), Answers::All);
        // A tick the world does not collect by group: no group ever reports, the whole does.
        world.expect_groups(None::<std::iter::Empty<u32>>);
        world.expect(1);
        first.answered_as(5);
        assert_eq!(world.wait_groups(Duration::from_secs(5), Duration::ZERO), Answers::All);
        ns.remove_files();
    }

    #[test]
    fn the_last_answer_wakes_the_world_and_late_answers_do_not_wrap() {
        let ns = ns();
        let world = TickBarrier::create(&ns, Poll::Yield, 4).expect("create");
        let agents: Vec<TickBarrier> = (0..4).map(|_| TickBarrier::open(&ns).expect("open")).collect();
        let seen = agents[0].tick_word();
        world.expect(4);
        world.wake_all();
        assert_ne!(agents[0].tick_word(), seen, "the wake bumps the tick word");
        // A wait on a word already moved returns at once.
        let t = std::time::Instant::now();
        agents[1].wait_tick(seen, Duration::from_secs(5), Duration::ZERO);
        assert!(t.elapsed() < Duration::from_secs(4));
        assert!(!world.wait_answers(Duration::from_millis(1), Duration::ZERO), "nobody answered yet");
        let answering = std::thread::spawn(move || {
            for a in &agents {
                std::thread::sleep(Duration::from_millis(5));
                a.answered();
            }
            agents
        });
        let t = std::time::Instant::now();
        assert!(world.wait_answers(Duration::from_secs(30), Duration::ZERO), "the fourth answer wakes the world");
        // Without the wake the wait would end only at its 30-s timeout.
        assert!(t.elapsed() < Duration::from_secs(10), "woken after {:?}", t.elapsed());
        let agents = answering.join().expect("agents");
        assert_eq!(world.pending(), 0);
        agents[0].answered();
        assert_eq!(world.pending(), 0, "a late answer leaves the countdown at zero");
        ns.remove_files();
    }

    #[test]
    fn an_agent_waiting_for_its_tick_is_woken() {
        let ns = ns();
        let world = TickBarrier::create(&ns, Poll::Yield, 4).expect("create");
        let agent = TickBarrier::open(&ns).expect("open");
        let seen = agent.tick_word();
        let waiter = std::thread::spawn(move || {
            let t = std::time::Instant::now();
            agent.wait_tick(seen, Duration::from_secs(30), Duration::ZERO);
            // Without the wake the wait would end only at its 30-s timeout.
            agent.tick_word() != seen && t.elapsed() < Duration::from_secs(10)
        });
        std::thread::sleep(Duration::from_millis(20));
        world.expect(1);
        world.wake_all();
        assert!(waiter.join().expect("waiter"), "the wake reached the waiting agent");
        ns.remove_files();
    }

    #[test]
    fn a_wait_without_a_wake_sleeps_its_timeout() {
        let ns = ns();
        let world = TickBarrier::create(&ns, Poll::Yield, 4).expect("create");
        let t = std::time::Instant::now();
        world.wait_tick(world.tick_word(), Duration::from_millis(200), Duration::ZERO);
        assert!(t.elapsed() >= Duration::from_millis(150), "returned after {:?}", t.elapsed());
        world.expect(1);
        let t = std::time::Instant::now();
        assert!(!world.wait_answers(Duration::from_millis(200), Duration::ZERO));
        assert!(t.elapsed() >= Duration::from_millis(150), "returned after {:?}", t.elapsed());
        ns.remove_files();
    }

    #[test]
    fn a_page_of_another_size_is_refused_with_its_path() {
        let ns = ns();
        std::fs::write(barrier_path(&ns), b"short").expect("write");
        let e = TickBarrier::open(&ns).expect_err("refused").to_string();
        assert!(e.contains("barrier") && e.contains(&format!("expected {LEN}")), "{e}");
        ns.remove_files();
    }
}
