//! The one place where a process blocks on an iceoryx2 event listener.
//!
//! iceoryx2 0.10 waits on an event with `SO_RCVTIMEO` + `recvfrom` and builds the `timeval`
//! with `Duration::subsec_micros()`, so every timeout below 1 µs becomes `{0, 0}`, and Linux
//! reads a zero `SO_RCVTIMEO` as *no timeout at all*: the wait returns only when an event
//! comes. A real-time world that asked for 300 ns near a tick boundary, after every agent had
//! answered, slept for good. Every timed wait of this project goes through [`wait_on`], which
//! never hands iceoryx2 a timeout below [`MIN_EVENT_TIMEOUT`].
//!
//! The kernel also rounds the timeout up to whole scheduler ticks (`CONFIG_HZ`: 4 ms at 250 Hz),
//! so a 1 µs wait may last up to one tick; [`EVENT_RESOLUTION`] is the bound callers plan with.

use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::*;

/// The shortest timeout handed to iceoryx2: anything shorter (but not zero) is rounded up to
/// it, because iceoryx2 would truncate it to zero, which the kernel reads as "forever".
pub const MIN_EVENT_TIMEOUT: Duration = Duration::from_micros(1);

/// How late a blocking event wait may return: `SO_RCVTIMEO` counts whole scheduler ticks
/// (4 ms at `CONFIG_HZ = 250`, the kernels measured here; 10 ms at 100 Hz, 1 ms at 1,000 Hz).
/// Real time blocks only while a tick boundary is further away than this.
pub const EVENT_RESOLUTION: Duration = Duration::from_millis(10);

/// What a requested timeout becomes: a poll (zero) or a blocking wait that the OS honours.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventTimeout {
    /// Look, do not block.
    Poll,
    /// Block at most this long (whole microseconds, at least [`MIN_EVENT_TIMEOUT`]).
    Block(Duration),
}

/// Rounds `timeout` up to whole microseconds so that iceoryx2's truncation to a `timeval`
/// never turns it into zero ("wait forever"); zero stays a poll.
pub fn event_timeout(timeout: Duration) -> EventTimeout {
    if timeout.is_zero() {
        return EventTimeout::Poll;
    }
    let micros = timeout.as_nanos().div_ceil(1_000);
    // Saturate absurd timeouts instead of overflowing (u64 µs is 584,000 years).
    let micros = u64::try_from(micros).unwrap_or(u64::MAX);
    EventTimeout::Block(Duration::from_micros(micros).max(MIN_EVENT_TIMEOUT))
}

/// Waits on `listener` for at most `timeout` (zero polls), calling `on_event` for every event
/// that arrived. Returns how long the OS was asked to block (zero for a poll). A signal that
/// interrupts the wait is not an error: the caller checks its own stop flag.
pub fn wait_on<S: Service>(
    listener: &Listener<S>,
    timeout: Duration,
    on_event: impl FnMut(EventActivation),
) -> Result<Duration, ListenerWaitError> {
    let (r, asked) = match event_timeout(timeout) {
        EventTimeout::Poll => (listener.try_wait(on_event), Duration::ZERO),
        EventTimeout::Block(t) => (listener.timed_wait(on_event, t), t),
    };
    match r {
        Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(asked),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sub_microsecond_timeouts_are_rounded_up_never_to_zero() {
        assert_eq!(event_timeout(Duration::ZERO), EventTimeout::Poll);
        for ns in [1, 300, 500, 999, 1_000] {
            assert_eq!(
                event_timeout(Duration::from_nanos(ns)),
                EventTimeout::Block(Duration::from_micros(1)),
                "{ns} ns"
            );
        }
        assert_eq!(event_timeout(Duration::from_nanos(1_001)), EventTimeout::Block(Duration::from_micros(2)));
        assert_eq!(event_timeout(Duration::from_millis(5)), EventTimeout::Block(Duration::from_millis(5)));
        // A timeout of whole seconds plus a sub-microsecond rest keeps a non-zero microsecond part.
        assert_eq!(
            event_timeout(Duration::new(2, 1)),
            EventTimeout::Block(Duration::from_secs(2) + Duration::from_micros(1))
        );
        assert_eq!(event_timeout(Duration::MAX), EventTimeout::Block(Duration::from_micros(u64::MAX)));
    }
}
