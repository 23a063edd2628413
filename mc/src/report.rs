//! Monte Carlo outputs: `runs.csv`, `conditions.csv`, `conditions.json`, `arrivals_hist.png`,
//! `arrival_curves.png`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde::Serialize;

use super::{Condition, ProcessTiming, Sample};
use crate::stats::{mean_sd_ci, median};
use outputs::figures::charts::{Band, ChartResult, Histogram, arrival_curves, histograms};
use outputs::summary::RunResult;

/// Per-run numbers derived from a [`RunResult`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunRow {
    pub arrived: f64,
    pub ever: f64,
    pub agents: f64,
    pub first_mean: Option<f64>,
    pub first_median: Option<f64>,
    pub first_max: Option<f64>,
    /// The time (s) by which 50 % and 80 % of the run's final arrivals had arrived
    /// ([`arrival_time_quantile`]); `None` when none arrived.
    pub arrival_t50: Option<f64>,
    pub arrival_t80: Option<f64>,
    pub contact_pairs: f64,
    /// Contact pairs that were not already touching at t = 0.
    pub new_contact_pairs: f64,
    pub overlap_pairs: f64,
    pub min_separation: Option<f64>,
    pub rms_position: f64,
    pub rms_theta: f64,
    pub rms_range: f64,
    pub mean_nees: Option<f64>,
}

/// The time (s) by which a fraction `q` of a run's final arrivals had arrived: of the `A` MRVs
/// within the arrival radius at the end, the `⌈q·A⌉`-th earliest first time within it; `None`
/// when none arrived. Unlike the first MRV's arrival (which is an MRV that starts inside the
/// radius in most runs), it says how fast the swarm gathers.
pub fn arrival_time_quantile(r: &RunResult, q: f64) -> Option<f64> {
    let mut t: Vec<f64> =
        r.arrived_ids.iter().filter_map(|&id| r.first_arrival_time.get(id as usize).copied().flatten()).collect();
    if t.is_empty() {
        return None;
    }
    t.sort_by(f64::total_cmp);
    let k = ((q * t.len() as f64).ceil() as usize).clamp(1, t.len());
    Some(t[k - 1])
}

impl RunRow {
    pub fn from_result(r: &RunResult) -> Self {
        let firsts: Vec<f64> = r.first_arrival_time.iter().flatten().copied().collect();
        let w = &r.estimation.windows;
        let n: f64 = w.iter().map(|w| w.samples as f64).sum();
        let rms = |f: &dyn Fn(&outputs::analysis::estimation::WindowRms) -> f64| -> f64 {
            if n > 0.0 { (w.iter().map(|w| f(w) * w.samples as f64).sum::<f64>() / n).sqrt() } else { 0.0 }
        };
        Self {
            arrived: r.arrived as f64,
            ever: r.ever_arrived as f64,
            agents: r.agents as f64,
            first_mean: (!firsts.is_empty()).then(|| firsts.iter().sum::<f64>() / firsts.len() as f64),
            first_median: (!firsts.is_empty()).then(|| median(&firsts)),
            first_max: firsts.iter().copied().reduce(f64::max),
            arrival_t50: arrival_time_quantile(r, 0.5),
            arrival_t80: arrival_time_quantile(r, 0.8),
            contact_pairs: r.collisions.contact_pairs as f64,
            new_contact_pairs: (r.collisions.contact_pairs - r.collisions.start_contact_pairs) as f64,
            overlap_pairs: r.collisions.overlap_pairs as f64,
            min_separation: r.min_separation.as_ref().map(|m| m.distance),
            rms_position: rms(&|w| w.x * w.x + w.y * w.y),
            rms_theta: rms(&|w| w.theta * w.theta),
            rms_range: rms(&|w| w.range * w.range),
            mean_nees: r.estimation.mean_nees,
        }
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:?}")).unwrap_or_default()
}

/// Statistics of one quantity over a condition's runs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Stat {
    pub mean: f64,
    pub sd: f64,
    pub ci95_lo: f64,
    pub ci95_hi: f64,
    pub min: f64,
    pub median: f64,
    pub max: f64,
}

pub fn stat(xs: &[f64]) -> Stat {
    let (mean, sd, half) = mean_sd_ci(xs);
    let min = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Stat { mean, sd, ci95_lo: mean - half, ci95_hi: mean + half, min, median: median(xs), max }
}

/// One condition's summary.
#[derive(Debug, Clone, Serialize)]
pub struct ConditionSummary {
    pub condition: String,
    pub keys: Vec<(String, String)>,
    pub runs: usize,
    pub agents: f64,
    pub arrived: Stat,
    pub ever_arrived: Stat,
    pub contact_pairs: Stat,
    /// Contact pairs formed during the run (not touching at t = 0).
    pub new_contact_pairs: Stat,
    pub overlap_pairs: Stat,
    pub min_separation: Option<Stat>,
    pub rms_position: Stat,
    pub mean_nees: Option<Stat>,
    /// Time (s) at which the first MRV arrived, over the runs where one did. Deprecated: in most
    /// runs an MRV starts inside the radius; kept for `conditions.csv`'s `first_arrival_mean_s`.
    pub first_arrival: Option<Stat>,
    /// The time (s) by which 50 % of a run's final arrivals had arrived, over the runs with one.
    pub arrival_t50: Option<Stat>,
    /// The same for 80 %.
    pub arrival_t80: Option<Stat>,
    /// `[t, mean, ci95_lo, ci95_hi]` of the arrival count, at most 400 points.
    pub arrival_curve: Vec<[f64; 4]>,
    /// Real processes: the applied-command ages and misses of all its runs together (`None`
    /// in-process).
    pub command_age: Option<AgeSummary>,
    /// The seeds of the runs in which an agent failed (died, fell silent, was frozen as faulty,
    /// held or dropped answers, ended with another status than 0), ascending.
    pub failed_seeds: Vec<u64>,
}

/// The distribution of applied-command ages (ticks) over a condition's agent-ticks.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct AgeSummary {
    pub mean: f64,
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub max: u64,
    /// Share of agent-ticks on a command older than 0.
    pub stale_share: f64,
    /// Share of agent-ticks without that tick's answer.
    pub miss_rate: f64,
    /// Agent-ticks by age (index = age in ticks; the last entry counts 255 and older).
    pub counts: Vec<u64>,
}

impl AgeSummary {
    /// Of the runs' timings together; `None` when there is none.
    pub fn of<'a>(timings: impl Iterator<Item = &'a ProcessTiming>) -> Option<Self> {
        let (mut counts, mut missed, mut any) = (Vec::<u64>::new(), 0u64, false);
        for t in timings {
            any = true;
            if counts.len() < t.command_ages.len() {
                counts.resize(t.command_ages.len(), 0);
            }
            for (c, n) in counts.iter_mut().zip(&t.command_ages) {
                *c += n;
            }
            missed += t.missed;
        }
        let total: u64 = counts.iter().sum();
        if !any || total == 0 {
            return None;
        }
        let quantile = |q: f64| -> u64 {
            let want = (q * total as f64).ceil().max(1.0) as u64;
            let mut seen = 0;
            for (age, n) in counts.iter().enumerate() {
                seen += n;
                if seen >= want {
                    return age as u64;
                }
            }
            counts.len() as u64 - 1
        };
        let weighted: u64 = counts.iter().enumerate().map(|(a, n)| a as u64 * n).sum();
        Some(Self {
            mean: weighted as f64 / total as f64,
            p50: quantile(0.5),
            p90: quantile(0.9),
            p99: quantile(0.99),
            max: counts.iter().rposition(|n| *n > 0).unwrap_or(0) as u64,
            stale_share: (total - counts[0]) as f64 / total as f64,
            miss_rate: missed as f64 / total as f64,
            counts,
        })
    }
}

pub fn summarise(conds: &[Condition], samples: &[Sample]) -> Vec<ConditionSummary> {
    conds
        .iter()
        .enumerate()
        .filter_map(|(c, cond)| {
            let mine: Vec<&Sample> = samples.iter().filter(|s| s.condition == c).collect();
            if mine.is_empty() {
                return None;
            }
            let rows: Vec<RunRow> = mine.iter().map(|s| RunRow::from_result(&s.result)).collect();
            let col = |f: &dyn Fn(&RunRow) -> f64| -> Vec<f64> { rows.iter().map(f).collect() };
            let opt_col = |f: &dyn Fn(&RunRow) -> Option<f64>| -> Option<Stat> {
                let v: Vec<f64> = rows.iter().filter_map(f).collect();
                (!v.is_empty()).then(|| stat(&v))
            };
            let ticks = mine.iter().map(|s| s.curve.len()).min().unwrap_or(0);
            let step = ticks.div_ceil(400).max(1);
            let dt = cond.scenario.dt;
            let arrival_curve = (0..ticks)
                .step_by(step)
                .chain(std::iter::once(ticks.saturating_sub(1)))
                .filter(|&k| k < ticks)
                .map(|k| {
                    let v: Vec<f64> = mine.iter().map(|s| f64::from(s.curve[k])).collect();
                    let (m, _, h) = mean_sd_ci(&v);
                    let h = if h.is_finite() { h } else { 0.0 };
                    [outputs::analysis::time_text(k as f64 * dt), m, m - h, m + h]
                })
                .collect::<Vec<_>>();
            let firsts: Vec<f64> =
                mine.iter().filter_map(|s| s.curve.iter().position(|&n| n > 0)).map(|k| k as f64 * dt).collect();
            let first_arrival = (!firsts.is_empty()).then(|| stat(&firsts));
            let mut arrival_curve = arrival_curve;
            arrival_curve.dedup_by(|a, b| a[0] == b[0]);
            Some(ConditionSummary {
                condition: cond.label.clone(),
                keys: cond.keys.clone(),
                runs: rows.len(),
                agents: rows[0].agents,
                arrived: stat(&col(&|r| r.arrived)),
                ever_arrived: stat(&col(&|r| r.ever)),
                contact_pairs: stat(&col(&|r| r.contact_pairs)),
                new_contact_pairs: stat(&col(&|r| r.new_contact_pairs)),
                overlap_pairs: stat(&col(&|r| r.overlap_pairs)),
                min_separation: opt_col(&|r| r.min_separation),
                rms_position: stat(&col(&|r| r.rms_position)),
                mean_nees: opt_col(&|r| r.mean_nees),
                first_arrival,
                arrival_t50: opt_col(&|r| r.arrival_t50),
                arrival_t80: opt_col(&|r| r.arrival_t80),
                arrival_curve,
                command_age: AgeSummary::of(mine.iter().filter_map(|s| s.timing.as_ref())),
                failed_seeds: mine.iter().filter(|s| s.had_agent_failure()).map(|s| s.seed).collect(),
            })
        })
        .collect()
}

/// The sweep keys in column order.
fn key_names(conds: &[Condition]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for c in conds {
        for (k, _) in &c.keys {
            if !names.contains(k) {
                names.push(k.clone());
            }
        }
    }
    names
}

fn key_cells(cond: &Condition, names: &[String]) -> String {
    names
        .iter()
        .map(|n| cond.keys.iter().find(|(k, _)| k == n).map(|(_, v)| csv_cell(v)).unwrap_or_default())
        .collect::<Vec<_>>()
        .join(",")
}

fn csv_cell(v: &str) -> String {
    if v.contains(',') || v.contains('"') { format!("\"{}\"", v.replace('"', "\"\"")) } else { v.to_string() }
}

/// The names of the values the samples' agents declared, each once, in the order first met.
pub fn value_names(samples: &[Sample]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for v in samples.iter().flat_map(|s| &s.values) {
        if !out.contains(&v.name) {
            out.push(v.name.clone());
        }
    }
    out
}

/// The figures of one declared value a run summarises it by (`runs.csv`'s `value_<name>_<figure>`).
pub const VALUE_FIGURES: [&str; 3] = ["last", "mean", "max"];

/// Figure `k` of [`VALUE_FIGURES`] of value `name` in sample `s` (`None`: not declared, or
/// never given).
fn value_figure(s: &Sample, name: &str, k: usize) -> Option<f64> {
    let v = s.values.iter().find(|v| v.name == name)?;
    [v.last, v.mean, v.max][k]
}

/// Writes `runs.csv`.
pub fn write_runs(path: &Path, conds: &[Condition], samples: &[Sample]) -> Result<()> {
    let names = key_names(conds);
    let values = value_names(samples);
    let mut out = String::new();
    let keys = if names.is_empty() { String::new() } else { format!("{},", names.join(",")) };
    let value_columns: String =
        values.iter().flat_map(|n| VALUE_FIGURES.iter().map(move |f| format!(",value_{n}_{f}"))).collect();
    let _ = writeln!(
        out,
        "condition,{keys}run,seed,agents,arrived,ever_arrived,first_arrival_mean,first_arrival_median,first_arrival_max,contact_pairs,overlap_pairs,min_separation,rms_position,rms_theta,rms_range,mean_nees,new_contact_pairs,arrival_t50,arrival_t80,command_age_mean,miss_rate,program,dropped,held_ticks,faulty,died,silent,restarted,failed_mrvs{value_columns}"
    );
    for s in samples {
        let c = &conds[s.condition];
        let r = RunRow::from_result(&s.result);
        let kc = if names.is_empty() { String::new() } else { format!("{},", key_cells(c, &names)) };
        let age = AgeSummary::of(s.timing.iter());
        let m = &s.result.faults.mrvs;
        let _ = write!(
            out,
            "{},{kc}{},{},{},{},{},{},{},{},{},{},{},{:?},{:?},{:?},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.condition,
            s.run,
            s.seed,
            r.agents,
            r.arrived,
            r.ever,
            opt(r.first_mean),
            opt(r.first_median),
            opt(r.first_max),
            r.contact_pairs,
            r.overlap_pairs,
            opt(r.min_separation),
            r.rms_position,
            r.rms_theta,
            r.rms_range,
            opt(r.mean_nees),
            r.new_contact_pairs,
            opt(r.arrival_t50),
            opt(r.arrival_t80),
            age.as_ref().map(|a| format!("{:.4}", a.mean)).unwrap_or_default(),
            age.as_ref().map(|a| format!("{:.6}", a.miss_rate)).unwrap_or_default(),
            csv_cell(&c.program()),
            s.result.faults.dropped,
            s.result.faults.held_ticks,
            m.faulty.len(),
            m.died.len(),
            m.silent.len(),
            m.restarted.len(),
            m.failed.len(),
        );
        for n in &values {
            for k in 0..VALUE_FIGURES.len() {
                let _ = write!(out, ",{}", opt(value_figure(s, n, k)));
            }
        }
        out.push('\n');
    }
    Ok(outputs::files::write_whole(path, out.as_bytes())?)
}

/// `mean,ci95_lo,ci95_hi` of a statistic, or three empty cells.
fn interval_cells(s: Option<&Stat>) -> String {
    s.map(|m| format!("{:.4},{:.4},{:.4}", m.mean, m.ci95_lo, m.ci95_hi)).unwrap_or_else(|| ",,".into())
}

/// Writes `conditions.csv`.
pub fn write_conditions(path: &Path, conds: &[Condition], sums: &[ConditionSummary]) -> Result<()> {
    let names = key_names(conds);
    let keys = if names.is_empty() { String::new() } else { format!("{},", names.join(",")) };
    let mut out = format!(
        "condition,{keys}runs,agents,arrived_mean,arrived_sd,arrived_ci95_lo,arrived_ci95_hi,arrived_min,arrived_median,arrived_max,ever_arrived_mean,contact_pairs_mean,overlap_pairs_mean,min_separation_mean,rms_position_mean,mean_nees_mean,first_arrival_mean_s,new_contact_pairs_mean,arrival_t50_mean_s,arrival_t50_ci95_lo,arrival_t50_ci95_hi,arrival_t80_mean_s,arrival_t80_ci95_lo,arrival_t80_ci95_hi,command_age_mean,command_age_p50,command_age_p90,command_age_p99,command_age_max,stale_share,miss_rate,runs_with_agent_failures\n"
    );
    for s in sums {
        let c = conds.iter().find(|c| c.label == s.condition).expect("condition of a summary");
        let idx = conds.iter().position(|x| x.label == s.condition).unwrap_or(0);
        let kc = if names.is_empty() { String::new() } else { format!("{},", key_cells(c, &names)) };
        let a = &s.arrived;
        let _ = writeln!(
            out,
            "{idx},{kc}{},{},{:.4},{:.4},{:.4},{:.4},{},{},{},{:.4},{:.4},{:.4},{},{:.6},{},{},{:.4},{},{},{},{}",
            s.runs,
            s.agents,
            a.mean,
            a.sd,
            a.ci95_lo,
            a.ci95_hi,
            a.min,
            a.median,
            a.max,
            s.ever_arrived.mean,
            s.contact_pairs.mean,
            s.overlap_pairs.mean,
            s.min_separation.as_ref().map(|m| format!("{:.4}", m.mean)).unwrap_or_default(),
            s.rms_position.mean,
            s.mean_nees.as_ref().map(|m| format!("{:.4}", m.mean)).unwrap_or_default(),
            s.first_arrival.as_ref().map(|m| format!("{:.4}", m.mean)).unwrap_or_default(),
            s.new_contact_pairs.mean,
            interval_cells(s.arrival_t50.as_ref()),
            interval_cells(s.arrival_t80.as_ref()),
            s.command_age
                .as_ref()
                .map(|a| format!(
                    "{:.4},{},{},{},{},{:.6},{:.6}",
                    a.mean, a.p50, a.p90, a.p99, a.max, a.stale_share, a.miss_rate
                ))
                .unwrap_or_else(|| ",,,,,,".into()),
            s.failed_seeds.len(),
        );
    }
    Ok(outputs::files::write_whole(path, out.as_bytes())?)
}

/// Writes `command_ages.csv` (`condition,age_ticks,agent_ticks`: every condition's whole
/// applied-command age distribution) when any condition ran real processes; returns whether.
pub fn write_command_ages(path: &Path, conds: &[Condition], sums: &[ConditionSummary]) -> Result<bool> {
    if sums.iter().all(|s| s.command_age.is_none()) {
        return Ok(false);
    }
    let mut out = String::from("condition,age_ticks,agent_ticks\n");
    for s in sums {
        let idx = conds.iter().position(|x| x.label == s.condition).unwrap_or(0);
        for (age, n) in s.command_age.iter().flat_map(|a| a.counts.iter().enumerate()) {
            if *n > 0 {
                let _ = writeln!(out, "{idx},{age},{n}");
            }
        }
    }
    outputs::files::write_whole(path, out.as_bytes())?;
    Ok(true)
}

/// `arrival_curves.png`: mean arrival count over time with its 95 % band, one colour per
/// condition.
pub fn plot_curves(path: &Path, sums: &[ConditionSummary]) -> ChartResult {
    let bands: Vec<Band<'_>> = sums
        .iter()
        .map(|s| Band {
            label: format!(
                "{} ({:.1} ± {:.1})",
                s.condition,
                s.arrived.mean,
                (s.arrived.ci95_hi - s.arrived.mean).abs()
            ),
            points: &s.arrival_curve,
        })
        .collect();
    let agents = sums.iter().map(|s| s.agents).fold(1.0, f64::max);
    arrival_curves(path, &bands, agents)
}

/// `arrivals_hist.png`: histogram of the final arrival count, one panel per condition.
pub fn plot_histograms(path: &Path, sums: &[ConditionSummary], samples: &[Sample], conds: &[Condition]) -> ChartResult {
    let panels: Vec<Histogram> = sums
        .iter()
        .map(|s| {
            let c_idx = conds.iter().position(|c| c.label == s.condition).unwrap_or(0);
            let n_max = s.agents as u32;
            let mut counts = vec![0u32; n_max as usize + 1];
            for x in samples.iter().filter(|x| x.condition == c_idx) {
                counts[(x.result.arrived as u32).min(n_max) as usize] += 1;
            }
            Histogram { title: s.condition.clone(), counts }
        })
        .collect();
    histograms(path, &panels, "MRVs arrived")
}

/// Every per-run quantity of `runs.csv` that is a number, by its column name, in the order
/// the comparisons list them: what two conditions are compared on.
pub const METRICS: [&str; 24] = [
    "arrived",
    "ever_arrived",
    "arrival_t50",
    "arrival_t80",
    "first_arrival_mean",
    "first_arrival_median",
    "first_arrival_max",
    "contact_pairs",
    "new_contact_pairs",
    "overlap_pairs",
    "min_separation",
    "rms_position",
    "rms_theta",
    "rms_range",
    "mean_nees",
    "command_age_mean",
    "miss_rate",
    "dropped",
    "held_ticks",
    "faulty",
    "died",
    "silent",
    "restarted",
    "failed_mrvs",
];

/// The value of every [`METRICS`] column of sample `s` (`None`: no value in that run, as an
/// empty cell of `runs.csv`).
pub fn metric_values(s: &Sample) -> [Option<f64>; METRICS.len()] {
    let r = RunRow::from_result(&s.result);
    let age = AgeSummary::of(s.timing.iter());
    let f = &s.result.faults;
    let count = |v: &Vec<u32>| Some(v.len() as f64);
    [
        Some(r.arrived),
        Some(r.ever),
        r.arrival_t50,
        r.arrival_t80,
        r.first_mean,
        r.first_median,
        r.first_max,
        Some(r.contact_pairs),
        Some(r.new_contact_pairs),
        Some(r.overlap_pairs),
        r.min_separation,
        Some(r.rms_position),
        Some(r.rms_theta),
        Some(r.rms_range),
        r.mean_nees,
        age.as_ref().map(|a| a.mean),
        age.as_ref().map(|a| a.miss_rate),
        Some(f.dropped as f64),
        Some(f.held_ticks as f64),
        count(&f.mrvs.faulty),
        count(&f.mrvs.died),
        count(&f.mrvs.silent),
        count(&f.mrvs.restarted),
        count(&f.mrvs.failed),
    ]
}

/// Two conditions that differ in one key, compared on one metric on the seeds both ran (and
/// on which both have a value): the paired difference `b − a`, seed by seed.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Comparison {
    pub a: String,
    pub b: String,
    /// The key in which they differ, and its value in each.
    pub key: String,
    pub a_value: String,
    pub b_value: String,
    /// The [`METRICS`] column compared.
    pub metric: String,
    /// Seeds both ran with a value.
    pub pairs: usize,
    /// The means of `a` and `b` over those seeds.
    pub a_mean: f64,
    pub b_mean: f64,
    /// Mean of `metric(b) − metric(a)` over those seeds, its sample standard deviation and the
    /// 95 % interval of the mean: Student's t on the paired differences (`mean ± t₀.₉₇₅,ₙ₋₁ ·
    /// sd/√n`), the seed being the pairing. `null` bounds with fewer than two pairs.
    pub mean_difference: f64,
    pub sd: f64,
    pub ci95_lo: Option<f64>,
    pub ci95_hi: Option<f64>,
    /// The Wilcoxon signed-rank test of the same differences (two-sided; counts are not
    /// normal, [`crate::stats::wilcoxon_signed_rank`]): its p-value, `null` when every
    /// difference is zero, and the number of non-zero differences it ranks.
    pub wilcoxon_p: Option<f64>,
    pub nonzero: usize,
}

/// Every pair of conditions that differ in exactly one key, in condition order, each on every
/// metric of [`METRICS`] (`arrived` first) and then every declared value's figures
/// (`value_<name>_last`, …) that both have on some seed.
pub fn compare(conds: &[Condition], samples: &[Sample]) -> Vec<Comparison> {
    let mut out = Vec::new();
    let values = value_names(samples);
    let mut metrics: Vec<String> = METRICS.iter().map(|m| m.to_string()).collect();
    metrics.extend(values.iter().flat_map(|n| VALUE_FIGURES.iter().map(move |f| format!("value_{n}_{f}"))));
    let of = |s: &Sample| -> Vec<Option<f64>> {
        let mut v = metric_values(s).to_vec();
        v.extend(values.iter().flat_map(|n| (0..VALUE_FIGURES.len()).map(move |k| value_figure(s, n, k))));
        v
    };
    let by_seed = |c: usize| -> std::collections::BTreeMap<u64, Vec<Option<f64>>> {
        samples.iter().filter(|s| s.condition == c).map(|s| (s.seed, of(s))).collect()
    };
    for (i, a) in conds.iter().enumerate() {
        for (j, b) in conds.iter().enumerate().skip(i + 1) {
            if a.keys.len() != b.keys.len() {
                continue;
            }
            let differ: Vec<usize> = (0..a.keys.len()).filter(|&k| a.keys[k] != b.keys[k]).collect();
            if differ.len() != 1 || a.keys[differ[0]].0 != b.keys[differ[0]].0 {
                continue;
            }
            let (sa, sb) = (by_seed(i), by_seed(j));
            let k = differ[0];
            for (m, metric) in metrics.iter().enumerate() {
                let paired: Vec<(f64, f64)> =
                    sa.iter().filter_map(|(seed, x)| Some((x[m]?, sb.get(seed)?[m]?))).collect();
                if paired.is_empty() {
                    continue;
                }
                let diffs: Vec<f64> = paired.iter().map(|(x, y)| y - x).collect();
                let (mean, sd, h) = mean_sd_ci(&diffs);
                let n = paired.len() as f64;
                let w = crate::stats::wilcoxon_signed_rank(&diffs);
                out.push(Comparison {
                    a: a.label.clone(),
                    b: b.label.clone(),
                    key: a.keys[k].0.clone(),
                    a_value: a.keys[k].1.clone(),
                    b_value: b.keys[k].1.clone(),
                    metric: metric.to_string(),
                    pairs: paired.len(),
                    a_mean: paired.iter().map(|p| p.0).sum::<f64>() / n,
                    b_mean: paired.iter().map(|p| p.1).sum::<f64>() / n,
                    mean_difference: mean,
                    sd,
                    ci95_lo: h.is_finite().then_some(mean - h),
                    ci95_hi: h.is_finite().then_some(mean + h),
                    wilcoxon_p: w.map(|w| w.p),
                    nonzero: w.map_or(0, |w| w.n_nonzero),
                });
            }
        }
    }
    out
}

/// Writes `comparisons.csv`: one row per [`Comparison`] (pair and metric). The first ten
/// columns are those of the `arrived`-only file of earlier builds; `metric` and the rest follow.
pub fn write_comparisons(path: &Path, comparisons: &[Comparison]) -> Result<()> {
    let mut out = String::from(
        "a,b,key,a_value,b_value,pairs,mean_difference,sd,ci95_lo,ci95_hi,metric,a_mean,b_mean,wilcoxon_p,nonzero\n",
    );
    for c in comparisons {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            csv_cell(&c.a),
            csv_cell(&c.b),
            csv_cell(&c.key),
            csv_cell(&c.a_value),
            csv_cell(&c.b_value),
            c.pairs,
            c.mean_difference,
            c.sd,
            opt(c.ci95_lo),
            opt(c.ci95_hi),
            c.metric,
            c.a_mean,
            c.b_mean,
            opt(c.wilcoxon_p),
            c.nonzero,
        );
    }
    Ok(outputs::files::write_whole(path, out.as_bytes())?)
}

/// The comparisons as tables for a paper, one per pair of conditions: each metric's means,
/// the paired difference with its 95 % interval, and the Wilcoxon p-value; markdown or LaTeX.
/// A metric that is zero in every run of both conditions is left out (comparisons.csv has it).
pub fn comparison_tables(comparisons: &[Comparison], latex: bool) -> String {
    let mut out = String::new();
    let mut i = 0;
    while i < comparisons.len() {
        let c = &comparisons[i];
        let same = |d: &Comparison| d.a == c.a && d.b == c.b;
        let title = format!("{}: {} − {} (b − a, paired on {} seeds)", c.key, c.b_value, c.a_value, c.pairs);
        let mut t = outputs::table::Table::new("metric").rights([
            format!("a: {}", c.a_value),
            format!("b: {}", c.b_value),
            "b − a [95 % CI]".to_string(),
            "Wilcoxon p".to_string(),
            "pairs".to_string(),
        ]);
        while i < comparisons.len() && same(&comparisons[i]) {
            let d = &comparisons[i];
            i += 1;
            if d.a_mean == 0.0 && d.b_mean == 0.0 && d.sd == 0.0 {
                // Zero in every run of both (no failures, truth mode's estimation errors).
                continue;
            }
            let ci = match (d.ci95_lo, d.ci95_hi) {
                (Some(lo), Some(hi)) => format!("{} [{}, {}]", signed(d.mean_difference), signed(lo), signed(hi)),
                _ => format!("{} [–]", signed(d.mean_difference)),
            };
            let p = d.wilcoxon_p.map_or("–".to_string(), p_text);
            t.row([d.metric.clone(), short(d.a_mean), short(d.b_mean), ci, p, d.pairs.to_string()]);
        }
        if latex {
            let _ = writeln!(out, "% {title}\n{}", t.render_latex());
        } else {
            let _ = writeln!(out, "### {title}\n\n{t}");
        }
    }
    out
}

/// A number in four significant figures (what a paper's table shows).
fn short(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let digits = (3 - x.abs().log10().floor() as i32).clamp(0, 6) as usize;
    format!("{x:.digits$}")
}

fn signed(x: f64) -> String {
    let s = short(x);
    if x > 0.0 { format!("+{s}") } else { s }
}

/// A p-value as a paper prints it: three decimals, `< 0.001` below.
fn p_text(p: f64) -> String {
    if p < 0.001 { "< 0.001".into() } else { format!("{p:.3}") }
}
