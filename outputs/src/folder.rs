//! The output folder of a run and its writers.
//!
//! A run writes into `<dir>.partial/` and renames it to `<dir>/` when it ends, so a folder
//! without the suffix is always a finished (or deliberately interrupted and marked) result.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use base::errors::bad_input;

/// An output folder being written.
#[derive(Debug)]
pub struct OutputDir {
    final_path: PathBuf,
    work: PathBuf,
}

/// Files that mark a folder as an mrv-swarm output folder (safe to replace).
const MARKERS: [&str; 3] = ["summary.json", "run.bin", "runs.csv"];

impl OutputDir {
    /// Prepares `path`: refuses a folder that exists and is not an earlier output, creates
    /// `<path>.partial/` and checks that it is writable.
    pub fn prepare(path: &Path) -> Result<Self> {
        if path.exists() {
            if !path.is_dir() {
                return Err(bad_input(format!("--out {}: exists and is not a folder", path.display())));
            }
            let is_output = MARKERS.iter().any(|m| path.join(m).exists())
                || std::fs::read_dir(path).map(|mut d| d.next().is_none()).unwrap_or(false);
            if !is_output {
                return Err(bad_input(format!(
                    "--out {}: the folder exists and is not an mrv-swarm output folder; refusing to replace it",
                    path.display()
                )));
            }
        }
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        let work = path.with_file_name(format!("{name}.partial"));
        if work.exists() {
            std::fs::remove_dir_all(&work).with_context(|| format!("removing stale {}", work.display()))?;
        }
        std::fs::create_dir_all(&work)
            .map_err(|e| bad_input(format!("--out {}: cannot create: {e}", work.display())))?;
        let probe = work.join(".probe");
        std::fs::write(&probe, b"").map_err(|e| bad_input(format!("--out {}: not writable: {e}", work.display())))?;
        let _ = std::fs::remove_file(probe);
        Ok(Self { final_path: path.to_path_buf(), work })
    }

    /// Where files go while the run is going.
    pub fn path(&self) -> &Path {
        &self.work
    }

    /// The folder's name once committed.
    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// A run refused before it wrote anything leaves nothing behind: removes `<path>.partial/`
    /// when no file in it (variant sub-folders included) holds a byte.
    pub fn discard_if_empty(&self) {
        fn empty(d: &Path) -> bool {
            std::fs::read_dir(d).into_iter().flatten().flatten().all(|e| {
                let p = e.path();
                if p.is_dir() { empty(&p) } else { p.metadata().is_ok_and(|m| m.len() == 0) }
            })
        }
        if empty(&self.work) {
            let _ = std::fs::remove_dir_all(&self.work);
        }
    }

    /// Moves the finished folder into place (replacing an earlier output).
    pub fn commit(self) -> Result<PathBuf> {
        if self.final_path.exists() {
            std::fs::remove_dir_all(&self.final_path)
                .with_context(|| format!("replacing earlier output {}", self.final_path.display()))?;
        }
        std::fs::rename(&self.work, &self.final_path)
            .with_context(|| format!("moving {} to {}", self.work.display(), self.final_path.display()))?;
        Ok(self.final_path)
    }
}

/// Writes pretty JSON.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).context("encoding JSON")?;
    Ok(crate::files::write_whole(path, (text + "\n").as_bytes())?)
}

/// The variant folders of a scenario folder, in the order `summary.json` compares them.
pub fn variant_dirs(dir: &Path) -> Vec<(String, PathBuf)> {
    let mut found: Vec<(String, PathBuf)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.path().join("run.bin").is_file())
        .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
        .collect();
    found.sort();
    let order: Option<(String, String)> = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| {
            Some((v["difference"]["with"].as_str()?.to_string(), v["difference"]["without"].as_str()?.to_string()))
        });
    if let Some((with, without)) = order {
        found.sort_by_key(|(n, _)| {
            if *n == with {
                0
            } else if *n == without {
                1
            } else {
                2
            }
        });
    }
    found
}
