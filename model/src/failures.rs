//! Failures drawn from the seed: which agents crash, hang or lie, and when
//! (`faults.crash_fraction`, `hang_fraction`, `hang_seconds`, `byzantine_count`).
//!
//! A pure function of the scenario, so the world (crashes and hangs become planned faults) and
//! every agent (each learns from its start whether it lies) draw the same failures in `swarm sim`
//! and in `swarm run`. Each kind draws from its own stream, so sweeping one fraction does not
//! move the victims of another; nothing is drawn when a key is 0.

use crate::rng::{SimRng, Stream, stream_rng, uniform};
use crate::scenario::Scenario;

/// One crash: the agent is killed at `at` (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crash {
    pub id: u32,
    pub at: f64,
}

/// One hang: the agent is frozen from `from` (s) until `to` (s), or to the end of the run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hang {
    pub id: u32,
    pub from: f64,
    pub to: Option<f64>,
}

/// The failures of one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Failures {
    pub crashes: Vec<Crash>,
    pub hangs: Vec<Hang>,
    /// Ids of the byzantine agents, ascending.
    pub liars: Vec<u32>,
}

/// `k` distinct ids of `pool`, in the order drawn (a partial Fisher–Yates shuffle).
pub fn choose(pool: &mut [u32], k: usize, rng: &mut SimRng) -> Vec<u32> {
    let k = k.min(pool.len());
    for j in 0..k {
        let len = pool.len();
        let r = (j + (uniform(rng) * (len - j) as f64) as usize).min(len - 1);
        pool.swap(j, r);
    }
    pool[..k].to_vec()
}

/// The whole number of agents nearest to `fraction` of `n`.
fn count(fraction: f64, n: usize) -> usize {
    ((fraction * n as f64).round() as usize).min(n)
}

impl Failures {
    /// Draws the failures of `s` among `agents` (the ids of the MRVs that run an agent).
    pub fn draw(s: &Scenario, agents: &[u32]) -> Self {
        let f = &s.faults;
        let mut out = Self::default();
        let n = agents.len();
        if f.crash_fraction > 0.0 {
            let mut rng = stream_rng(s.seed, Stream::Failures(0));
            let ids = choose(&mut agents.to_vec(), count(f.crash_fraction, n), &mut rng);
            out.crashes = ids.into_iter().map(|id| Crash { id, at: uniform(&mut rng) * s.duration }).collect();
        }
        if f.hang_fraction > 0.0 {
            let mut rng = stream_rng(s.seed, Stream::Failures(1));
            let mut pool: Vec<u32> = agents.to_vec();
            let ids = choose(&mut pool, n, &mut rng);
            let [shortest, longest] = f.hang_seconds;
            out.hangs = ids
                .into_iter()
                .filter(|id| !out.crashes.iter().any(|c| c.id == *id))
                .take(count(f.hang_fraction, n))
                .map(|id| {
                    let from = uniform(&mut rng) * s.duration;
                    let to = from + shortest + uniform(&mut rng) * (longest - shortest);
                    Hang { id, from, to: (to < s.duration).then_some(to) }
                })
                .collect();
        }
        if f.byzantine_count > 0 {
            let mut rng = stream_rng(s.seed, Stream::Failures(2));
            out.liars = choose(&mut agents.to_vec(), f.byzantine_count as usize, &mut rng);
            out.liars.sort_unstable();
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(crash: f64, hang: f64, liars: u32) -> Scenario {
        let mut s = Scenario::default();
        s.faults.crash_fraction = crash;
        s.faults.hang_fraction = hang;
        s.faults.byzantine_count = liars;
        s
    }

    #[test]
    fn counts_round_victims_are_distinct_and_crashes_never_hang() {
        let agents: Vec<u32> = (0..40).collect();
        let f = Failures::draw(&scenario(0.25, 0.3, 5), &agents);
        assert_eq!((f.crashes.len(), f.hangs.len(), f.liars.len()), (10, 12, 5));
        let mut ids: Vec<u32> = f.crashes.iter().map(|c| c.id).chain(f.hangs.iter().map(|h| h.id)).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), 22, "a hung agent is never also crashed");
        let s = scenario(0.0, 0.0, 0);
        assert!(f.crashes.iter().all(|c| (0.0..s.duration).contains(&c.at)));
        for h in &f.hangs {
            assert!((0.0..s.duration).contains(&h.from), "{h:?}");
            match h.to {
                Some(to) => assert!((10.0 - 1e-9..=60.0 + 1e-9).contains(&(to - h.from)) && to < s.duration, "{h:?}"),
                None => assert!(h.from + 10.0 > s.duration - 60.0, "{h:?}: only a hang near the end lasts to it"),
            }
        }
    }

    #[test]
    fn each_kind_keeps_its_victims_when_another_is_swept() {
        let agents: Vec<u32> = (0..40).collect();
        let a = Failures::draw(&scenario(0.0, 0.0, 4), &agents);
        let b = Failures::draw(&scenario(0.5, 0.0, 4), &agents);
        assert_eq!(a.liars, b.liars);
        assert_eq!(Failures::draw(&scenario(0.0, 0.0, 0), &agents), Failures::default());
        let mut other_seed = scenario(0.0, 0.0, 4);
        other_seed.seed += 1;
        assert_ne!(Failures::draw(&other_seed, &agents).liars, a.liars);
    }
}
