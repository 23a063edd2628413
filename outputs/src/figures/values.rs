//! `value_<name>.png` (`swarm plot RUN --value NAME`): one value an agent declared of its own,
//! every MRV that declares it over time, one line each (a gap where it gave none).

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

use super::{DrawResult, Loaded, boxed};

pub fn value(run: &Loaded, name: &str, path: &Path) -> Result<()> {
    draw(run, name, path).map_err(boxed)
}

/// One MRV's `(t, value)` runs between missing values.
type Runs = Vec<Vec<(f64, f64)>>;

/// Per MRV that declares `name`, its runs.
fn series(run: &Loaded, name: &str) -> Vec<(u32, Runs)> {
    let index: Vec<Option<usize>> =
        run.declarations.mrvs.iter().map(|d| d.as_ref().and_then(|d| d.value_index(name))).collect();
    let mut out: Vec<(u32, Runs)> =
        index.iter().enumerate().filter(|(_, k)| k.is_some()).map(|(i, _)| (i as u32, vec![Vec::new()])).collect();
    for f in &run.frames {
        let Some(t) = &f.telemetry else { continue };
        for row in &t.rows {
            let Some(k) = index.get(row.mrv as usize).copied().flatten() else { continue };
            let Some((_, runs)) = out.iter_mut().find(|(i, _)| *i == row.mrv) else { continue };
            match row.values.get(k).copied().filter(|v| v.is_finite()) {
                Some(v) => runs.last_mut().expect("one run at least").push((f.time, v)),
                None if runs.last().is_some_and(|r| !r.is_empty()) => runs.push(Vec::new()),
                None => {}
            }
        }
    }
    out
}

fn draw(run: &Loaded, name: &str, path: &Path) -> DrawResult {
    let lines = series(run, name);
    let points = || lines.iter().flat_map(|(_, r)| r.iter().flatten());
    let t_end = run.frames.last().map_or(1.0, |f| f.time).max(1e-9);
    let (lo, hi) = points().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let pad = ((hi - lo) * 0.05).max(1e-9);
    let unit = run.declarations.columns().into_iter().find(|c| c.name == name).map(|c| c.unit).unwrap_or_default();
    let label = if unit.is_empty() { name.to_string() } else { format!("{name} ({unit})") };
    super::draw_png(path, (900, 500), |root| {
        let mut c = ChartBuilder::on(&root)
            .caption(format!("{name}, every MRV that declares it ({} MRVs)", lines.len()), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))?;
        c.configure_mesh().x_desc("t (s)").y_desc(label.as_str()).light_line_style(WHITE).draw()?;
        for (i, runs) in &lines {
            let colour = Palette99::pick(*i as usize).stroke_width(1);
            for r in runs.iter().filter(|r| !r.is_empty()) {
                c.draw_series(LineSeries::new(r.iter().copied(), colour))?;
            }
        }
        root.present()?;
        Ok(())
    })
}
