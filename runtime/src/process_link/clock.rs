//! The exchange's own clock: when the open tick began, when the run spec was last offered to
//! late joiners and the supervisor last tended, and when the last answer came (a stall wakes
//! the agents still waiting).

use std::time::{Duration, Instant};

/// How often the run spec is offered to late joiners during the run.
pub(crate) const OFFER_EVERY: Duration = Duration::from_millis(50);
/// How often the supervisor looks after its helper processes during the run.
pub(crate) const TEND_EVERY: Duration = Duration::from_millis(100);

#[derive(Debug, Clone, Copy)]
pub(crate) struct ExchangeClock {
    /// When the open tick's exchange began.
    pub(crate) tick_started: Instant,
    last_offer: Instant,
    last_tend: Instant,
    last_progress: Instant,
}

/// What is due at the start of a tick's exchange.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Due {
    /// Offer the spec again (late joiners: a restart by hand, a duplicate to be refused).
    pub(crate) offer: bool,
    /// Let the supervisor tend its helpers.
    pub(crate) tend: bool,
}

impl ExchangeClock {
    pub(crate) fn new(now: Instant) -> Self {
        Self { tick_started: now, last_offer: now, last_tend: now, last_progress: now }
    }

    /// A tick's exchange begins at `now`: what is due with it.
    pub(crate) fn begin_tick(&mut self, now: Instant) -> Due {
        self.tick_started = now;
        let offer = self.offer_due(now);
        let tend = now.saturating_duration_since(self.last_tend) > TEND_EVERY;
        if tend {
            self.last_tend = now;
        }
        Due { offer, tend }
    }

    /// Whether the spec is due to be offered at `now` (taken: the next is due `OFFER_EVERY`
    /// later), so that a long wait does not starve late joiners of it.
    pub(crate) fn offer_due(&mut self, now: Instant) -> bool {
        let due = now.saturating_duration_since(self.last_offer) > OFFER_EVERY;
        if due {
            self.last_offer = now;
        }
        due
    }

    /// The tick's samples are out at `now`: a stall counts from here.
    pub(crate) fn samples_out(&mut self, now: Instant) {
        self.last_progress = now;
    }

    /// An answer to the open tick came at `now`.
    pub(crate) fn progress(&mut self, now: Instant) {
        self.last_progress = now;
    }

    /// No answer came for `stall` (a polling agent may have blocked).
    pub(crate) fn stalled(&self, now: Instant, stall: Duration) -> bool {
        now.saturating_duration_since(self.last_progress) >= stall
    }

    /// The waiting agents were woken at `now`: the next stall counts from here.
    pub(crate) fn woke_waiting(&mut self, now: Instant) {
        self.last_progress = now;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spec_and_the_supervisor_come_due_on_their_own_periods() {
        let t0 = Instant::now();
        let mut c = ExchangeClock::new(t0);
        assert_eq!(c.begin_tick(t0 + Duration::from_millis(10)), Due { offer: false, tend: false });
        assert_eq!(c.begin_tick(t0 + Duration::from_millis(60)), Due { offer: true, tend: false });
        assert_eq!(c.begin_tick(t0 + Duration::from_millis(90)), Due { offer: false, tend: false }, "offered at 60");
        assert_eq!(c.begin_tick(t0 + Duration::from_millis(120)), Due { offer: true, tend: true });
        assert!(!c.offer_due(t0 + Duration::from_millis(150)));
        assert!(c.offer_due(t0 + Duration::from_millis(171)));
        assert_eq!(c.tick_started, t0 + Duration::from_millis(120));
    }

    #[test]
    fn a_stall_counts_from_the_last_answer_or_wake_up() {
        let t0 = Instant::now();
        let stall = Duration::from_millis(2);
        let mut c = ExchangeClock::new(t0);
        c.samples_out(t0);
        assert!(!c.stalled(t0 + Duration::from_millis(1), stall));
        assert!(c.stalled(t0 + Duration::from_millis(2), stall));
        c.progress(t0 + Duration::from_millis(3));
        assert!(!c.stalled(t0 + Duration::from_millis(4), stall));
        assert!(c.stalled(t0 + Duration::from_millis(5), stall));
        c.woke_waiting(t0 + Duration::from_millis(10));
        assert!(!c.stalled(t0 + Duration::from_millis(11), stall));
    }
}
