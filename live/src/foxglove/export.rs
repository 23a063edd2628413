//! `swarm export RUN_DIR --mcap`: `run.bin` → `run.mcap`, through the same conversion as the
//! live stream.

use std::path::{Path, PathBuf};

use anyhow::Result;

use super::FoxgloveOut;
use base::errors::Interrupted;
use base::signals;
use outputs::files::Staged;
use recording::RecordingReader;

/// What an export wrote.
#[derive(Debug)]
pub struct Exported {
    pub path: PathBuf,
    pub frames: u64,
    /// The recording was cut short (a killed run): the file holds its whole frames.
    pub truncated: bool,
}

/// Writes `dir/run.mcap` from `dir/run.bin` (to a temporary name first, so a failed export
/// never leaves a half file under the final name).
pub fn export_mcap(dir: &Path) -> Result<Exported> {
    let bin = dir.join("run.bin");
    let mut r = RecordingReader::open(&bin)?;
    // A scenario that does not parse is the recording's defect: one line, as `plot` and `view` say it.
    let scenario = recording::recorded_scenario(&bin, &r.header)?;
    let staged = Staged::new(&dir.join("run.mcap"))?;
    let mut out = FoxgloveOut::new(&r.header, &r.declarations, &scenario, Some(staged.tmp()), None, false)?;
    let mut frames = 0;
    while let Some(f) = r.next_frame()? {
        if signals::abandon_writing() {
            return Err(Interrupted::at(format!("exporting {} (not written)", staged.path().display())));
        }
        out.frame(&f)?;
        frames += 1;
    }
    out.finish()?;
    let path = staged.commit()?;
    Ok(Exported { path, frames, truncated: r.truncated })
}
