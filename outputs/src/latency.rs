//! `latency.json`, `latency.png` and the table printed after `swarm run --profile`.

use std::path::Path;

use anyhow::{Context, Result};
use serde_json::{Value, json};

use base::profile::{Profile, Quantiles, STAGES};

use super::summary::RunSummary;

fn q(v: &Quantiles) -> Value {
    serde_json::to_value(v).unwrap_or(Value::Null)
}

/// What a reader of `latency.json` gets back: the overall quantiles of each stage
/// (`deliver`, `compute`, `reply`, `round_trip`, `world_step`, `tick`).
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
pub struct LatencyFile {
    pub unit: String,
    pub agents: u64,
    pub overall: std::collections::BTreeMap<String, Quantiles>,
}

impl LatencyFile {
    /// Reads `path`; an unreadable or foreign file is refused naming it.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let file: Self = serde_json::from_str(&text).map_err(|e| {
            base::errors::bad_input(format!("{}: not a latency.json of this swarm ({e})", path.display()))
        })?;
        if file.unit != "ns" {
            return Err(base::errors::bad_input(format!("{}: unit `{}`, expected `ns`", path.display(), file.unit)));
        }
        Ok(file)
    }

    /// Quantile `q` (`p50`, `p90`, `p99`, `p999`, `max`) of `stage` in µs; NaN when absent.
    pub fn us(&self, stage: &str, q: &str) -> f64 {
        let Some(v) = self.overall.get(stage) else { return f64::NAN };
        let ns = match q {
            "p50" => v.p50,
            "p90" => v.p90,
            "p99" => v.p99,
            "p999" => v.p999,
            "max" => v.max,
            _ => return f64::NAN,
        };
        ns as f64 / 1e3
    }
}

pub fn write(dir: &Path, p: &Profile, summary: &RunSummary, quiet: bool) -> Result<()> {
    let overall: serde_json::Map<String, Value> = p.overall().iter().map(|(n, v)| (n.to_string(), q(v))).collect();
    let per_agent: Vec<Value> = p
        .per_agent()
        .iter()
        .enumerate()
        .filter(|(_, s)| s[0].count > 0)
        .map(|(id, s)| {
            let age = summary
                .processes
                .as_ref()
                .and_then(|p| p.agents.iter().find(|a| a.id as usize == id))
                .map(|a| serde_json::to_value(&a.command_age).unwrap_or(Value::Null));
            json!({ "id": id, "deliver": q(&s[0]), "compute": q(&s[1]), "reply": q(&s[2]), "command_age_ticks": age })
        })
        .collect();
    let doc = json!({
        "unit": "ns",
        "stages": {
            "deliver": "world publishes a sample -> the agent takes it",
            "compute": "the agent takes the sample -> it publishes its command",
            "reply": "the agent publishes -> the world takes the command",
            "round_trip": "world publishes -> world takes the command",
            "world_step": "the world's work between two exchanges (sense, record, apply)",
            "tick": "one whole tick"
        },
        "run": summary.processes.as_ref().map(|p| p.run_id.clone()),
        "mode": summary.engine,
        "wake": summary.processes.as_ref().map(|p| p.wake.clone()),
        "agents": summary.result.agents,
        "overall": overall,
        "command_age_ticks": summary.processes.as_ref().map(|p| serde_json::to_value(&p.command_age).unwrap_or(Value::Null)),
        "per_agent": per_agent,
    });
    super::write_json(&dir.join("latency.json"), &doc)?;
    if let Err(e) = cdf_plot(&dir.join("latency.png"), p) {
        tracing::warn!("latency.png not drawn: {e}");
    }
    if !quiet {
        println!("{}", table(p));
    }
    Ok(())
}

/// A markdown table of the overall quantiles (µs).
pub fn table(p: &Profile) -> String {
    let mut t = crate::table::Table::new("stage").rights(["count", "p50 µs", "p90 µs", "p99 µs", "p99.9 µs", "max µs"]);
    for (name, v) in p.overall() {
        let us = |x: u64| format!("{:.1}", x as f64 / 1e3);
        t.row([name.to_string(), v.count.to_string(), us(v.p50), us(v.p90), us(v.p99), us(v.p999), us(v.max)]);
    }
    t.render()
}

fn cdf_plot(path: &Path, p: &Profile) -> crate::figures::charts::ChartResult {
    let stages: Vec<(&str, Vec<(f64, f64)>)> = STAGES
        .iter()
        .enumerate()
        .map(|(k, name)| (*name, p.cdf(k).iter().map(|(v, f)| (*v as f64 / 1e3, *f)).collect()))
        .collect();
    crate::figures::charts::latency_cdf(path, &stages)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_latency_file_reads_back_typed_and_a_foreign_one_is_refused_naming_it() {
        let d = tempfile::tempdir().expect("tmp");
        let path = d.path().join("latency.json");
        let stage =
            json!({ "count": 3, "p50": 1500, "p90": 2000, "p99": 3000, "p999": 3000, "max": 4000, "mean": 1750.0 });
        let doc = json!({ "unit": "ns", "agents": 2, "overall": { "tick": stage }, "per_agent": [] });
        std::fs::write(&path, serde_json::to_vec(&doc).expect("json")).expect("write");
        let f = LatencyFile::read(&path).expect("read");
        assert_eq!(f.us("tick", "p50"), 1.5);
        assert!(f.us("reply", "p50").is_nan());
        std::fs::write(&path, b"{\"unit\": \"ns\"}").expect("write");
        let e = format!("{:#}", LatencyFile::read(&path).expect_err("foreign"));
        assert!(e.contains("latency.json: not a latency.json"), "{e}");
    }
}
