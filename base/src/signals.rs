//! SIGINT and SIGTERM set one flag that every loop checks; iceoryx2's own handling is off.
//! The handler is installed without `SA_RESTART`, so a blocking wait returns at once.
//! `swarm` installs it first thing in `main`, for every mode.

use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU32, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
static SIGNAL: AtomicI32 = AtomicI32::new(0);
static COUNT: AtomicU32 = AtomicU32::new(0);
static GRACE: AtomicU32 = AtomicU32::new(0);

extern "C" fn on_signal(sig: nix::libc::c_int) {
    SIGNAL.store(sig, Ordering::SeqCst);
    COUNT.fetch_add(1, Ordering::SeqCst);
    STOP.store(true, Ordering::SeqCst);
}

/// Installs the handler (idempotent) and returns the flag. `swarm`'s `main` and the agent
/// process call it; everything else reads [`flag`].
pub fn install() -> &'static AtomicBool {
    use nix::sys::signal::{SaFlags, SigAction, SigHandler, SigSet, Signal, sigaction};
    let action = SigAction::new(SigHandler::Handler(on_signal), SaFlags::empty(), SigSet::empty());
    for sig in [Signal::SIGINT, Signal::SIGTERM] {
        // SAFETY: the handler only stores to atomics, which is async-signal-safe.
        let _ = unsafe { sigaction(sig, &action) };
    }
    &STOP
}

pub fn flag() -> &'static AtomicBool {
    &STOP
}

/// A stop was asked for.
pub fn stopping() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// For modes that compute and then write (`sim`, `run`, `world`, `mc`): the first signal stops
/// the computing, and what was computed is still written whole (figures included); only a
/// second signal abandons the writing. Modes that only write (`plot`, `view`, `export`)
/// abandon it at the first.
pub fn write_after_first_signal() {
    GRACE.store(1, Ordering::SeqCst);
}

/// Writing should stop now: an unfinished file is dropped, never left half-written.
pub fn abandon_writing() -> bool {
    COUNT.load(Ordering::Relaxed) > GRACE.load(Ordering::Relaxed)
}

/// The signal that asked (SIGINT or SIGTERM), if one did.
pub fn received() -> Option<nix::sys::signal::Signal> {
    match SIGNAL.load(Ordering::Relaxed) {
        0 => None,
        n => nix::sys::signal::Signal::try_from(n).ok(),
    }
}
