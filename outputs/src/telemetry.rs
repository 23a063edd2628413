//! `swarm export RUN_DIR --telemetry`: the values the agents declared of their own, from the
//! run's `run.bin`, as `telemetry.csv` (columns in docs/outputs.md).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Result;

use base::errors::bad_input;
use recording::RecordingReader;

/// What an export wrote.
pub struct TelemetryExport {
    pub path: PathBuf,
    pub frames: usize,
    pub rows: usize,
    /// The value columns after `tick,time,id`.
    pub columns: Vec<String>,
    pub truncated: bool,
}

/// Writes `dir/telemetry.csv`, wide: `tick,time,id` and one column per declared value name
/// (every MRV's names, each once, in the order first declared), one row per recorded tick and
/// active MRV whose agent declared values. A value the MRV did not give that tick, gave badly,
/// or does not declare is an empty field, which every CSV reader takes as missing (pandas: NaN).
pub fn export_telemetry(dir: &Path) -> Result<TelemetryExport> {
    let path = dir.join("run.bin");
    let mut r = RecordingReader::open(&path)?;
    let columns = r.declarations.columns();
    if columns.is_empty() {
        return Err(bad_input(format!(
            "{}: no agent of this run declared values of its own (docs/your-agent.md, \"Values and modes of your own\"), so there is nothing to export",
            path.display()
        )));
    }
    let at = r.declarations.column_of_each();
    let mut csv = String::from("tick,time,id");
    for c in &columns {
        let _ = write!(csv, ",{}", c.name);
    }
    csv.push('\n');
    let (mut frames, mut rows) = (0, 0);
    let mut line: Vec<Option<f64>> = vec![None; columns.len()];
    while let Some(f) = r.next_frame()? {
        if frames % 64 == 0 && base::signals::abandon_writing() {
            return Err(recording::RecordingError::Interrupted { path }.into());
        }
        frames += 1;
        let Some(t) = &f.telemetry else { continue };
        let time = crate::analysis::time_text(f.time);
        for row in &t.rows {
            line.fill(None);
            for (k, v) in row.values.iter().enumerate() {
                if let Some(&col) = at.get(row.mrv as usize).and_then(|a| a.get(k)) {
                    line[col] = Some(*v).filter(|v| v.is_finite());
                }
            }
            let _ = write!(csv, "{},{time:?},{}", f.tick, row.mrv);
            for v in &line {
                match v {
                    Some(v) => {
                        let _ = write!(csv, ",{v:?}");
                    }
                    None => csv.push(','),
                }
            }
            csv.push('\n');
            rows += 1;
        }
    }
    let out = dir.join("telemetry.csv");
    crate::files::write_whole(&out, csv.as_bytes())?;
    Ok(TelemetryExport {
        path: out,
        frames,
        rows,
        columns: columns.into_iter().map(|c| c.name).collect(),
        truncated: r.truncated,
    })
}
