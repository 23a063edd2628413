//! A study's folder: `runs.csv`, `comparisons.csv` (and its table for a paper),
//! `conditions.csv`, `command_ages.csv`, `conditions.json` and the figures, written by one
//! function for a whole study, a shard and a merge, so that a merge writes the bytes the whole
//! study would; and the table `swarm mc` prints of it.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use serde_json::json;

use crate::report::{
    Comparison, ConditionSummary, compare, comparison_tables, plot_curves, plot_histograms, summarise,
    write_command_ages, write_comparisons, write_conditions, write_runs,
};
use crate::shard::{Shard, StoredCondition, StudyIdentity};
use crate::{Condition, Sample, Sweep};
use outputs::table::Table;
use outputs::write_json;

/// The format of the paired comparisons' table for a paper (`swarm mc --table`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableFormat {
    Markdown,
    Latex,
}

model::names!(TableFormat { Markdown => "markdown", Latex => "latex" });

impl TableFormat {
    /// The file it is written to, beside `comparisons.csv`.
    pub fn file(self) -> &'static str {
        match self {
            TableFormat::Markdown => "comparisons.md",
            TableFormat::Latex => "comparisons.tex",
        }
    }
}

/// What makes two studies (or shards) the same study: `conditions.json`'s identity.
pub fn study_identity(
    loaded: &runner::scenario_source::Loaded,
    engine: &str,
    runs_per_condition: u32,
    sweeps: &[Sweep],
    conds: &[Condition],
) -> Result<StudyIdentity> {
    Ok(StudyIdentity {
        scenario: loaded.base.name.clone(),
        origin: loaded.origin.clone(),
        engine: engine.to_string(),
        runs_per_condition,
        base_seed: loaded.base.seed,
        sweeps: sweeps.iter().map(|s| (s.key.clone(), s.values.clone())).collect(),
        conditions: conds
            .iter()
            .map(|c| {
                Ok(StoredCondition {
                    label: c.label.clone(),
                    keys: c.keys.clone(),
                    scenario_toml: model::scenario::to_toml(&c.scenario)?,
                    agent_commands: c.agent_commands.clone(),
                })
            })
            .collect::<Result<_>>()?,
    })
}

/// How a study (or one shard, or the merge of all) was run: the fields of `conditions.json`
/// that are not results.
pub struct Ran {
    pub complete: bool,
    pub jobs: usize,
    pub wall_s: f64,
    /// `Some` for the folder of one shard.
    pub shard: Option<Shard>,
    /// `--table`: the format of the comparison tables for a paper.
    pub table: TableFormat,
}

/// Writes `runs.csv`, `conditions.csv`, `conditions.json` and the figures of `samples`: the same
/// code for a whole run, a shard and a merge, so a merge writes the bytes the whole run would.
pub fn write_study(
    dir: &Path,
    study: &StudyIdentity,
    conds: &[Condition],
    samples: &[Sample],
    ran: &Ran,
) -> Result<(Vec<ConditionSummary>, Vec<Comparison>)> {
    let sums = summarise(conds, samples);
    let comparisons = compare(conds, samples);
    write_runs(&dir.join("runs.csv"), conds, samples)?;
    write_comparisons(&dir.join("comparisons.csv"), &comparisons)?;
    if !comparisons.is_empty() {
        let latex = ran.table == TableFormat::Latex;
        outputs::files::write_whole(&dir.join(ran.table.file()), comparison_tables(&comparisons, latex).as_bytes())?;
    }
    write_conditions(&dir.join("conditions.csv"), conds, &sums)?;
    write_command_ages(&dir.join("command_ages.csv"), conds, &sums)?;
    let mut doc = json!({
        "format": 1,
        "complete": ran.complete,
        "scenario": study.scenario,
        "origin": study.origin,
        "engine": study.engine,
        "runs_per_condition": study.runs_per_condition,
        "finished_runs": samples.len(),
        "base_seed": study.base_seed,
        "jobs": ran.jobs,
        "wall_s": ran.wall_s,
        "sweeps": study.sweeps.iter().map(|(key, values)| json!({ "key": key, "values": values })).collect::<Vec<_>>(),
        "conditions": sums,
        "comparisons": comparisons,
    });
    if let Some(shard) = ran.shard {
        doc["shard"] = json!({ "index": shard.index, "count": shard.count });
    }
    write_json(&dir.join("conditions.json"), &doc)?;
    if !sums.is_empty() {
        if let Err(e) = plot_curves(&dir.join("arrival_curves.png"), &sums) {
            tracing::warn!("arrival_curves.png not drawn: {e}");
        }
        if let Err(e) = plot_histograms(&dir.join("arrivals_hist.png"), &sums, samples, conds) {
            tracing::warn!("arrivals_hist.png not drawn: {e}");
        }
    }
    Ok((sums, comparisons))
}

/// What `swarm mc` prints at the end: a table of the conditions, the paired comparison of the
/// arrivals, and the line naming the folder.
pub fn study_table(
    (sums, comparisons): &(Vec<ConditionSummary>, Vec<Comparison>),
    runs: usize,
    ran: &Ran,
    dir: &Path,
) -> String {
    let mut out = String::new();
    let timed = sums.iter().any(|s| s.command_age.is_some());
    let mut t = Table::new("condition").rights([
        "runs",
        "arrived (mean, 95 % CI)",
        "median",
        "min..max",
        "contact pairs",
        "agent failures",
    ]);
    if timed {
        t = t.rights(["command age mean / p99 (ticks)", "miss rate"]);
    }
    for s in sums {
        let a = &s.arrived;
        let mut cells = vec![
            s.condition.clone(),
            s.runs.to_string(),
            format!("{:.2} [{:.2}, {:.2}]", a.mean, a.ci95_lo, a.ci95_hi),
            a.median.to_string(),
            format!("{}..{}", a.min, a.max),
            format!("{:.1}", s.contact_pairs.mean),
            match s.failed_seeds.len() {
                0 => "none".to_string(),
                n => model::text::count(n as u64, "run"),
            },
        ];
        match (&s.command_age, timed) {
            (Some(g), _) => {
                cells.extend([format!("{:.2} / {}", g.mean, g.p99), format!("{:.2} %", 100.0 * g.miss_rate)])
            }
            (None, true) => cells.extend(["–".to_string(), "–".to_string()]),
            (None, false) => {}
        }
        t.row(cells);
    }
    let _ = write!(out, "{t}");
    let arrived: Vec<&Comparison> = comparisons.iter().filter(|c| c.metric == "arrived").collect();
    if !arrived.is_empty() {
        let mut t = Table::new("paired on the seeds: b − a").rights([
            "pairs",
            "arrived, mean difference [95 % CI, paired t]",
            "Wilcoxon p",
        ]);
        for c in arrived {
            let ci = match (c.ci95_lo, c.ci95_hi) {
                (Some(lo), Some(hi)) => format!("[{lo:+.2}, {hi:+.2}]"),
                _ => "[–]".into(),
            };
            t.row([
                format!("{}: {} − {}", c.key, c.b_value, c.a_value),
                c.pairs.to_string(),
                format!("{:+.2} {ci}", c.mean_difference),
                c.wilcoxon_p.map_or("–".to_string(), |p| format!("{p:.3}")),
            ]);
        }
        let _ = write!(out, "\n{t}");
        let _ =
            writeln!(out, "every metric of runs.csv, paired the same way: comparisons.csv and {}", ran.table.file());
    }
    let _ = writeln!(
        out,
        "{runs} runs in {:.2} s ({:.2} runs/s); wrote {}{}",
        ran.wall_s,
        runs as f64 / ran.wall_s.max(1e-9),
        dir.display(),
        if ran.complete { "" } else { " (incomplete: interrupted)" }
    );
    out
}
