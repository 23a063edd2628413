//! `latency.json`, `latency.png` and the table printed after `swarm run --profile`.

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;
use serde_json::{Value, json};

use world::profile::{Profile, Quantiles, STAGES};

use super::summary::RunSummary;

fn q(v: &Quantiles) -> Value {
    json!({ "count": v.count, "p50": v.p50, "p90": v.p90, "p99": v.p99, "p999": v.p999, "max": v.max, "mean": v.mean })
}

pub fn write(dir: &Path, p: &Profile, summary: &RunSummary, quiet: bool) -> Result<()> {
    let overall: serde_json::Map<String, Value> = p.overall().iter().map(|(n, v)| (n.to_string(), q(v))).collect();
    let per_agent: Vec<Value> = p
        .per_agent()
        .iter()
        .enumerate()
        .filter(|(_, s)| s[0].count > 0)
        .map(|(id, s)| json!({ "id": id, "deliver": q(&s[0]), "compute": q(&s[1]), "reply": q(&s[2]) }))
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
        "per_agent": per_agent,
    });
    super::write_json(&dir.join("latency.json"), &doc)?;
    if let Err(e) = cdf_plot(&dir.join("latency.png"), p) {
        eprintln!("swarm: latency.png not drawn: {e}");
    }
    if !quiet {
        println!("{}", table(p));
    }
    Ok(())
}

/// A markdown table of the overall quantiles (µs).
pub fn table(p: &Profile) -> String {
    let mut s = String::from(
        "| stage | count | p50 µs | p90 µs | p99 µs | p99.9 µs | max µs |\n|---|---:|---:|---:|---:|---:|---:|\n",
    );
    for (name, v) in p.overall() {
        let us = |x: u64| x as f64 / 1e3;
        s += &format!(
            "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |\n",
            v.count,
            us(v.p50),
            us(v.p90),
            us(v.p99),
            us(v.p999),
            us(v.max)
        );
    }
    s
}

fn cdf_plot(path: &Path, p: &Profile) -> Result<(), Box<dyn std::error::Error>> {
    crate::figures::ensure_font_public();
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut max = 10.0f64;
    for k in 0..STAGES.len() {
        if let Some((v, _)) = p.cdf(k).last() {
            max = max.max(*v as f64 / 1e3);
        }
    }
    let mut c = ChartBuilder::on(&root)
        .caption("Latency CDF per stage", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((0.1f64..max * 1.2).log_scale(), 0.0f64..1.0)?;
    c.configure_mesh().x_desc("latency (µs, log scale)").y_desc("fraction ≤ x").draw()?;
    let colors = [BLUE, RED, GREEN, BLACK, MAGENTA, CYAN];
    for (k, name) in STAGES.iter().enumerate() {
        let pts: Vec<(f64, f64)> = p.cdf(k).iter().map(|(v, f)| ((*v as f64 / 1e3).max(0.1), *f)).collect();
        if pts.is_empty() {
            continue;
        }
        let color = colors[k % colors.len()];
        c.draw_series(LineSeries::new(pts, color.stroke_width(2)))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    c.configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerRight)
        .draw()?;
    root.present()?;
    Ok(())
}
