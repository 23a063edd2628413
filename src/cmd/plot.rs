//! `swarm plot RUN_DIR`: redraws every figure of a run folder from its recordings alone.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Result;

use crate::cli::PlotArgs;
use crate::errors::bad_input;
use recording::RecordingReader;

/// Opens a recording to check it and to report a truncation.
fn check(dir: &Path) -> Result<()> {
    let mut r = RecordingReader::open(&dir.join("run.bin"))?;
    let frames = r.read_all(base::signals::abandon_writing)?;
    if frames.is_empty() {
        let len = std::fs::metadata(dir.join("run.bin")).map_or(0, |m| m.len());
        return Err(recording::RecordingError::Empty { path: dir.join("run.bin"), len }.into());
    }
    if r.truncated {
        tracing::warn!(
            "{} is truncated (the run was killed); drawing its {} whole ticks up to t = {} s",
            dir.join("run.bin").display(),
            frames.len(),
            frames.last().map_or(0.0, |f| f.time)
        );
    }
    Ok(())
}

pub fn run(args: &PlotArgs) -> Result<ExitCode> {
    let dir = &args.dir;
    if !dir.is_dir() {
        return Err(bad_input(format!("{}: not a run folder", dir.display())));
    }
    if let Some(name) = &args.value {
        if !dir.join("run.bin").is_file() {
            return Err(bad_input(format!(
                "--value {name}: {} has no run.bin (name a variant's folder)",
                dir.display()
            )));
        }
        check(dir)?;
        println!("{}", outputs::figures::draw_value(dir, name)?.display());
        return Ok(ExitCode::SUCCESS);
    }
    let mut drawn = Vec::new();
    if dir.join("run.bin").is_file() {
        check(dir)?;
        drawn.extend(outputs::figures::draw_run(dir, true)?);
    } else {
        let variants = outputs::variant_dirs(dir);
        if variants.is_empty() {
            return Err(bad_input(format!("{}: no run.bin here or in a sub-folder", dir.display())));
        }
        for (_, v) in &variants {
            check(v)?;
            drawn.extend(outputs::figures::draw_run(v, variants.len() == 1)?);
        }
        if variants.len() > 1 {
            drawn.extend(outputs::figures::draw_comparison(dir, &variants)?);
        }
    }
    for p in &drawn {
        println!("{}", p.display());
    }
    Ok(ExitCode::SUCCESS)
}
