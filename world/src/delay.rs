//! Latency as a property of the world: commands that take effect late (`control.delay_ticks`)
//! and observations that arrive old (`sensing.delay_ticks`, `delay_jitter_ticks`).
//!
//! Both live in the world, not in a link, so `swarm sim` and a lockstep `swarm run` see the same
//! delays tick for tick, and neither exists (no ring, no draw) when its keys are 0.

use std::collections::VecDeque;

use ipc::{Inbox, Message, NeighbourObs, SensorSample, sensor_flags as sf};
use model::TrackRates;
use model::rng::{SimRng, Stream, stream_rng, uniform};

/// Each MRV's commands in flight, oldest first, under a control delay of `c` ticks.
#[derive(Debug, Clone)]
pub struct CommandsInFlight {
    c: usize,
    rings: Vec<VecDeque<(TrackRates, bool)>>,
}

impl CommandsInFlight {
    /// `None` for no delay, so a default run does no more work.
    pub fn new(delay_ticks: u32, n: usize) -> Option<Self> {
        (delay_ticks > 0).then(|| {
            let c = delay_ticks as usize;
            Self { c, rings: vec![VecDeque::with_capacity(c + 1); n] }
        })
    }

    /// The command MRV `i` executes this tick, given the one it just answered: the one answered
    /// `c` ticks ago (at rest, beacon off, before there is one).
    pub fn take_effect(&mut self, i: usize, w: TrackRates, beacon: bool) -> (TrackRates, bool) {
        let ring = &mut self.rings[i];
        ring.push_back((w, beacon));
        if ring.len() > self.c { ring.pop_front().expect("not empty") } else { (TrackRates::zeros(), false) }
    }

    /// A frozen MRV's commands die with it; back, it waits for new ones.
    pub fn forget(&mut self, i: usize) {
        self.rings[i].clear();
    }

    /// Commands of MRV `i` now in flight.
    pub fn pending(&self, i: usize) -> usize {
        self.rings[i].len()
    }
}

/// The exteroceptive part of a sample: what a sensing delay makes old.
#[derive(Debug, Clone, Default)]
struct Observation {
    /// The tick it was sensed at.
    tick: u64,
    flags: u32,
    truth: [f64; 3],
    fix_heading: f64,
    fix_position: [f64; 2],
    fix_range: f64,
    neighbours: Vec<NeighbourObs>,
    /// The neighbours' messages (`comms`), entry for entry; empty without messages.
    messages: Vec<Message>,
    delivered: u32,
}

/// Flags of the delayed observations; odometry (the MRV's own tracks) stays current.
const DELAYED_FLAGS: u32 = sf::TARGET_IN_RANGE | sf::TRUTH | sf::FIX | sf::FIX_POSITION | sf::FIX_RANGE;

impl Observation {
    fn take(&mut self, s: &SensorSample, inbox: Option<&Inbox>) {
        if let Some(inbox) = inbox {
            self.messages.clear();
            self.messages.extend_from_slice(inbox.messages());
            self.delivered = inbox.delivered;
        }
        self.tick = s.header.tick;
        self.flags = s.flags & DELAYED_FLAGS;
        self.truth = s.truth;
        self.fix_heading = s.fix_heading;
        self.fix_position = s.fix_position;
        self.fix_range = s.fix_range;
        self.neighbours.clear();
        self.neighbours.extend_from_slice(&s.neighbours[..s.n_neighbours as usize]);
    }

    fn give(&self, s: &mut SensorSample, inbox: Option<&mut Inbox>) {
        if let Some(inbox) = inbox {
            inbox.messages[..self.messages.len()].copy_from_slice(&self.messages);
            inbox.n_messages = self.messages.len() as u32;
            inbox.delivered = self.delivered;
        }
        (s.fix_tick, s.neighbours_tick, s.target_tick) = (self.tick, self.tick, self.tick);
        s.flags = (s.flags & !DELAYED_FLAGS) | self.flags;
        s.truth = self.truth;
        s.fix_heading = self.fix_heading;
        s.fix_position = self.fix_position;
        s.fix_range = self.fix_range;
        s.neighbours[..self.neighbours.len()].copy_from_slice(&self.neighbours);
        s.n_neighbours = self.neighbours.len() as u32;
    }
}

/// Each MRV's past observations under a sensing delay, newest last.
#[derive(Debug, Clone)]
pub struct StaleObservations {
    delay: usize,
    jitter: u32,
    rings: Vec<VecDeque<Observation>>,
    /// Drawn from only when `jitter` > 0.
    jitter_rngs: Vec<SimRng>,
}

impl StaleObservations {
    /// `None` without a delay, so a default run keeps no ring.
    pub fn new(delay_ticks: u32, jitter_ticks: u32, n: usize, seed: u64) -> Option<Self> {
        (delay_ticks > 0 || jitter_ticks > 0).then(|| {
            let keep = (delay_ticks + jitter_ticks) as usize + 1;
            Self {
                delay: delay_ticks as usize,
                jitter: jitter_ticks,
                rings: (0..n).map(|_| VecDeque::with_capacity(keep)).collect(),
                jitter_rngs: if jitter_ticks > 0 {
                    (0..n as u32).map(|i| stream_rng(seed, Stream::SensingJitter(i))).collect()
                } else {
                    Vec::new()
                },
            }
        })
    }

    /// Files the observations just sensed into `s` (and the messages in `inbox`) for MRV `i` and
    /// puts in their place the ones of `age` ticks ago (the oldest kept, before there are that
    /// many); returns the age given.
    pub fn age(&mut self, i: usize, s: &mut SensorSample, mut inbox: Option<&mut Inbox>) -> usize {
        let keep = self.delay + self.jitter as usize + 1;
        let ring = &mut self.rings[i];
        let mut slot = if ring.len() == keep { ring.pop_front().expect("full") } else { Observation::default() };
        slot.take(s, inbox.as_deref());
        ring.push_back(slot);
        let mut age = self.delay;
        if self.jitter > 0 {
            age += (uniform(&mut self.jitter_rngs[i]) * f64::from(self.jitter + 1)) as usize;
        }
        let age = age.min(ring.len() - 1);
        ring[ring.len() - 1 - age].give(s, inbox.take());
        age
    }

    /// A frozen MRV senses nothing; back, it starts a fresh history.
    pub fn forget(&mut self, i: usize) {
        self.rings[i].clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(k: u64, n: u32) -> SensorSample {
        let mut s = SensorSample::default();
        s.header.tick = k;
        s.fix_heading = k as f64;
        s.odometry = [k as f64; 2];
        s.flags = sf::FIX | sf::ODOMETRY | if k.is_multiple_of(2) { sf::TARGET_IN_RANGE } else { 0 };
        s.n_neighbours = n;
        for j in 0..n as usize {
            s.neighbours[j] = NeighbourObs::at(k as f64, 0.0, j as u32, false);
        }
        s
    }

    #[test]
    fn observations_arrive_delay_ticks_late_and_odometry_stays_current() {
        let mut st = StaleObservations::new(3, 0, 1, 7).expect("a delay");
        for k in 0..10u64 {
            let mut s = sample(k, (k % 4) as u32);
            let age = st.age(0, &mut s, None);
            let from = k.saturating_sub(3);
            assert_eq!(age as u64, k - from);
            assert_eq!(s.fix_heading, from as f64, "tick {k}");
            assert_eq!(s.n_neighbours as u64, from % 4);
            assert!(s.neighbours[..s.n_neighbours as usize].iter().all(|o| o.range == from as f64));
            assert_eq!(s.flags & sf::TARGET_IN_RANGE != 0, from % 2 == 0);
            assert_eq!(s.odometry, [k as f64; 2], "odometry is not delayed");
            assert_eq!((s.fix_tick, s.neighbours_tick, s.target_tick), (from, from, from), "tick {k}: the ages said");
            assert!(s.flags & sf::ODOMETRY != 0);
        }
        st.forget(0);
        let mut s = sample(20, 1);
        assert_eq!(st.age(0, &mut s, None), 0, "after a freeze the history starts again");
    }

    #[test]
    fn jitter_spreads_the_age_over_its_range_from_the_seed() {
        let ages = |seed| {
            let mut st = StaleObservations::new(2, 3, 1, seed).expect("a delay");
            (0..400u64).map(|k| st.age(0, &mut sample(k, 0), None)).collect::<Vec<_>>()
        };
        let a = ages(1);
        assert_eq!(a, ages(1));
        let mut st = StaleObservations::new(2, 3, 1, 9).expect("a delay");
        for k in 0..50u64 {
            let mut s = sample(k, 0);
            let age = st.age(0, &mut s, None) as u64;
            assert_eq!(s.fix_tick, k - age, "tick {k}: a jittered sample says its own age");
            assert_eq!(s.fix_heading, s.fix_tick as f64);
        }
        assert_ne!(a, ages(2));
        for want in 2..=5 {
            assert!(a[10..].contains(&want), "age {want} never drawn");
        }
        assert!(a[10..].iter().all(|&x| (2..=5).contains(&x)));
    }

    #[test]
    fn no_delay_keeps_no_ring() {
        assert!(StaleObservations::new(0, 0, 10, 1).is_none());
        assert!(CommandsInFlight::new(0, 10).is_none());
    }
}
