//! `swarm export RUN_DIR --mcap`: `run.bin` → `run.mcap`, through the same conversion as the
//! live stream.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result};

use super::FoxgloveOut;
use crate::recording::RecordingReader;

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
    let path = dir.join("run.mcap");
    let work = dir.join(".run.mcap.partial");
    // Left by an export that was killed.
    let _ = std::fs::remove_file(&work);
    let mut out = FoxgloveOut::new(&r.header, Some(&work), None, false)?;
    let mut frames = 0;
    let result = (|| {
        while let Some(f) = r.next_frame()? {
            out.frame(&f)?;
            frames += 1;
        }
        out.finish()
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&work);
        return Err(e);
    }
    std::fs::rename(&work, &path).with_context(|| format!("moving {} to {}", work.display(), path.display()))?;
    Ok(Exported { path, frames, truncated: r.truncated })
}
