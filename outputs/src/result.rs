//! [`ResultBuilder`]: accumulates a run's deterministic [`RunResult`] tick by tick. The run
//! writer and the Monte Carlo sink both use it, so a sample's statistics are the same numbers as
//! its `summary.json`, whichever engine ran it.

use model::Scenario;
use model::scenario::Measurement;
use world::{Event, Status, TickView, World};

use super::summary::{FaultCounts, RunResult};
use crate::analysis::estimation::EstimationStats;

pub struct ResultBuilder {
    dt: f64,
    /// In `truth` mode the estimate is the truth: no errors to accumulate.
    estimating: bool,
    arrive_radius: f64,
    stats: EstimationStats,
    faults: FaultCounts,
    last_tick: Option<u64>,
}

impl ResultBuilder {
    pub fn new(s: &Scenario) -> Self {
        Self {
            dt: s.dt,
            estimating: s.measurement != Measurement::Truth,
            arrive_radius: s.arrival.radius,
            stats: EstimationStats::new(s.duration, s.measurement != Measurement::Truth),
            faults: FaultCounts::default(),
            last_tick: None,
        }
    }

    pub fn record(&mut self, v: &TickView<'_>) {
        self.last_tick = Some(v.tick);
        if !self.estimating {
            return;
        }
        for (i, c) in v.commands.iter().enumerate() {
            if v.world.status()[i] == Status::Active {
                let p = v.world.poses()[i];
                // A Gaussian sum is judged on its whole mixture; its errors are those of the
                // hypothesis it steers on.
                let (me, mp) =
                    if c.n_hypotheses > 0 { (&c.mixture, &c.mixture_covariance) } else { (&c.estimate, &c.covariance) };
                self.stats.add(v.time, &[p.x, p.y, p.z], &c.estimate, (me, mp), c.nis, c.update_dim);
            }
        }
    }

    pub fn event(&mut self, e: &Event) {
        self.faults.count(e);
    }

    pub fn last_tick(&self) -> u64 {
        self.last_tick.unwrap_or(0)
    }

    /// The result from the accumulated ticks and the final world.
    pub fn finish(&self, world: &World) -> RunResult {
        let r2 = self.arrive_radius * self.arrive_radius;
        let arrived_ids: Vec<u32> = world
            .poses()
            .iter()
            .enumerate()
            .filter(|(i, p)| world.status()[*i] != Status::Parked && p.x * p.x + p.y * p.y < r2)
            .map(|(i, _)| i as u32)
            .collect();
        let agents = world.status().iter().filter(|s| **s != Status::Parked).count();
        let frozen_at_end: Vec<u32> =
            (0..world.len()).filter(|&i| world.status()[i] == Status::Frozen).map(|i| i as u32).collect();
        let ending = super::summary::RunEnding {
            arrived_ids,
            last_tick: self.last_tick(),
            dt: self.dt,
            agents,
            estimation: self.stats.summary(),
            faults: self.faults.clone(),
            frozen_at_end,
        };
        let mut result = RunResult::new(world.accounting(), ending);
        result.messages = super::summary::MessageSummary::of(world.message_counts());
        result
    }
}
