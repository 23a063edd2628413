//! Latency stamps: `CLOCK_MONOTONIC` in nanoseconds, comparable between processes of one machine.

/// Now, in ns of `CLOCK_MONOTONIC`.
#[inline]
pub fn monotonic_ns() -> u64 {
    match nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC) {
        Ok(ts) => ts.tv_sec() as u64 * 1_000_000_000 + ts.tv_nsec() as u64,
        Err(_) => 0,
    }
}
