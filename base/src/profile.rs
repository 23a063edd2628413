//! Latency profiling of a multi-process run from the monotonic stamps every message carries.
//!
//! Stages, per agent and overall:
//! - `deliver`: world publishes a sample → the agent takes it;
//! - `compute`: the agent takes the sample → it publishes its command (`Agent::tick`);
//! - `reply`: the agent publishes → the world takes the command;
//! - `round_trip`: world publishes → world takes the command;
//! - `world_step`: the world's own work between two exchanges (sense, record, apply);
//! - `tick`: one whole lockstep tick.

use hdrhistogram::Histogram;

use ipc::Command;

/// Stage names in output order.
pub const STAGES: [&str; 6] = ["deliver", "compute", "reply", "round_trip", "world_step", "tick"];

fn histogram() -> Histogram<u64> {
    // 1 ns .. 100 s at 3 significant digits.
    Histogram::new_with_bounds(1, 100_000_000_000, 3)
        .unwrap_or_else(|_| Histogram::new(3).unwrap_or_else(|_| unreachable!()))
}

/// Quantiles of one stage (ns), as `latency.json` holds them.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quantiles {
    pub count: u64,
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
    pub mean: f64,
}

fn quantiles(h: &Histogram<u64>) -> Quantiles {
    Quantiles {
        count: h.len(),
        p50: h.value_at_quantile(0.5),
        p90: h.value_at_quantile(0.9),
        p99: h.value_at_quantile(0.99),
        p999: h.value_at_quantile(0.999),
        max: h.max(),
        mean: h.mean(),
    }
}

/// The histograms of a run.
pub struct Profile {
    overall: Vec<Histogram<u64>>,
    per_agent: Vec<[Histogram<u64>; 3]>,
    sent_ns: Vec<u64>,
    last_publish_ns: Option<u64>,
    last_gathered_ns: Option<u64>,
}

impl Profile {
    pub fn new(n: usize) -> Self {
        Self {
            overall: STAGES.iter().map(|_| histogram()).collect(),
            per_agent: (0..n).map(|_| [histogram(), histogram(), histogram()]).collect(),
            sent_ns: vec![0; n],
            last_publish_ns: None,
            last_gathered_ns: None,
        }
    }

    /// The world starts publishing a tick at `now`.
    pub fn tick_start(&mut self, now: u64) {
        if let Some(prev) = self.last_publish_ns {
            let _ = self.overall[5].record(now.saturating_sub(prev).max(1));
        }
        if let Some(g) = self.last_gathered_ns {
            let _ = self.overall[4].record(now.saturating_sub(g).max(1));
        }
        self.last_publish_ns = Some(now);
    }

    /// Sample of agent `id` published at `sent`.
    pub fn sent(&mut self, id: u32, sent: u64) {
        self.sent_ns[id as usize] = sent;
    }

    /// Every answer of the tick is in at `now`.
    pub fn gathered(&mut self, now: u64) {
        self.last_gathered_ns = Some(now);
    }

    /// A valid command from agent `id`, taken at `now`.
    pub fn command(&mut self, id: u32, c: &Command, now: u64) {
        let i = id as usize;
        let sent = self.sent_ns[i];
        let stages = [
            c.received_ns.saturating_sub(sent),
            c.header.sent_ns.saturating_sub(c.received_ns),
            now.saturating_sub(c.header.sent_ns),
            now.saturating_sub(sent),
        ];
        if sent == 0 || c.received_ns == 0 {
            return;
        }
        for (k, v) in stages.iter().enumerate() {
            let _ = self.overall[k].record((*v).max(1));
            if k < 3 {
                let _ = self.per_agent[i][k].record((*v).max(1));
            }
        }
    }

    /// Overall quantiles by stage.
    pub fn overall(&self) -> Vec<(&'static str, Quantiles)> {
        STAGES.iter().zip(&self.overall).map(|(n, h)| (*n, quantiles(h))).collect()
    }

    /// Per-agent quantiles of `deliver`, `compute`, `reply`.
    pub fn per_agent(&self) -> Vec<[Quantiles; 3]> {
        self.per_agent.iter().map(|hs| [quantiles(&hs[0]), quantiles(&hs[1]), quantiles(&hs[2])]).collect()
    }

    /// CDF points `(latency ns, fraction)` of a stage, for plotting.
    pub fn cdf(&self, stage: usize) -> Vec<(u64, f64)> {
        let h = &self.overall[stage];
        let total = h.len().max(1) as f64;
        let mut acc = 0u64;
        h.iter_recorded()
            .map(|v| {
                acc += v.count_at_value();
                (v.value_iterated_to(), acc as f64 / total)
            })
            .collect()
    }
}
