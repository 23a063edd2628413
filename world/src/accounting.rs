//! Accounting of a run from the truth: arrivals, collisions and separations.

use std::collections::HashSet;
use std::hash::{BuildHasherDefault, Hasher};

use model::Pose;

/// A multiplicative hash for pair keys: the set is probed for every touching pair on every
/// tick, and SipHash (std's default) or a B-tree cost more than the rest of the contact check.
#[derive(Default, Clone, Copy)]
pub struct PairHasher(u64);

impl Hasher for PairHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0 ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(29);
    }
}

/// A set of pairs `(i, j)`, `i < j`, packed as `i << 32 | j`.
pub type PairSet = HashSet<u64, BuildHasherDefault<PairHasher>>;

/// The pairs of a set in order.
pub fn sorted_pairs(s: &PairSet) -> Vec<(u32, u32)> {
    let mut v: Vec<(u32, u32)> = s.iter().map(|k| ((k >> 32) as u32, *k as u32)).collect();
    v.sort_unstable();
    v
}

/// Pairs that came too close.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Collisions {
    /// Distinct pairs whose centres came closer than `2·r_b` (bodies touched).
    pub contact_pairs: PairSet,
    /// Distinct pairs whose centres came closer than `r_b` (deep overlap; Eq. 44's `r̂ ≤ 0`).
    pub overlap_pairs: PairSet,
    /// Sum over ticks of the pairs in contact.
    pub contact_pair_ticks: u64,
    /// First tick with a contact.
    pub first_contact_tick: Option<u64>,
    /// The contact pairs already touching at tick 0, placed so by the initial conditions (no
    /// controller can prevent them).
    pub start_contact_pairs: PairSet,
}

/// Running totals of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Accounting {
    arrive_radius: f64,
    contact: f64,
    overlap: f64,
    /// Tick at which each MRV first came within the arrival radius.
    pub first_arrival: Vec<Option<u64>>,
    /// MRVs within the arrival radius at the last observed tick.
    pub inside: usize,
    /// MRVs that have been within the arrival radius at some tick.
    pub ever: usize,
    pub collisions: Collisions,
    /// Smallest centre distance seen between two MRVs within sensing range:
    /// `(distance, tick, i, j)`.
    pub min_separation: Option<(f64, u64, u32, u32)>,
    counts: Vec<bool>,
}

impl Accounting {
    /// `counts[i]` says whether MRV `i` is counted for arrivals (parked MRVs are not).
    pub fn new(arrive_radius: f64, body_radius: f64, counts: Vec<bool>) -> Self {
        Self {
            arrive_radius,
            contact: 2.0 * body_radius,
            overlap: body_radius,
            first_arrival: vec![None; counts.len()],
            inside: 0,
            ever: 0,
            collisions: Collisions::default(),
            min_separation: None,
            counts,
        }
    }

    /// Counts who is inside the arrival radius at `tick`.
    pub fn observe_arrivals(&mut self, poses: &[Pose], tick: u64) {
        let r2 = self.arrive_radius * self.arrive_radius;
        let mut inside = 0;
        for (i, p) in poses.iter().enumerate() {
            if !self.counts[i] || p.x * p.x + p.y * p.y >= r2 {
                continue;
            }
            inside += 1;
            if self.first_arrival[i].is_none() {
                self.first_arrival[i] = Some(tick);
                self.ever += 1;
            }
        }
        self.inside = inside;
    }

    /// Centre distance below which two bodies touch (`2·r_b`).
    pub fn contact_distance(&self) -> f64 {
        self.contact
    }

    /// Records one pair at distance `d` (each pair once per tick).
    #[inline]
    pub fn observe_pair(&mut self, i: u32, j: u32, d: f64, tick: u64) {
        self.observe_separation(i, j, d, tick);
        if d < self.contact {
            self.observe_contact(i, j, d, tick);
        }
    }

    /// The pair's distance against the smallest separation so far (the first pair seen at a
    /// distance keeps it).
    #[inline]
    pub fn observe_separation(&mut self, i: u32, j: u32, d: f64, tick: u64) {
        if self.min_separation.is_none_or(|(m, ..)| d < m) {
            self.min_separation = Some((d, tick, i.min(j), i.max(j)));
        }
    }

    /// One pair in contact (`d < 2·r_b`) at `tick`.
    #[inline]
    pub fn observe_contact(&mut self, i: u32, j: u32, d: f64, tick: u64) {
        let pair = (u64::from(i.min(j)) << 32) | u64::from(i.max(j));
        self.collisions.contact_pairs.insert(pair);
        self.collisions.contact_pair_ticks += 1;
        self.collisions.first_contact_tick.get_or_insert(tick);
        if tick == 0 {
            self.collisions.start_contact_pairs.insert(pair);
        }
        if d < self.overlap {
            self.collisions.overlap_pairs.insert(pair);
        }
    }
}
