//! `swarm export RUN_DIR… --mcap | --messages | --telemetry`: a run folder's recording in a format other
//! tools read.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;

use crate::cli::{ExportArgs, ExportProfile};
use crate::errors::bad_input;

/// The run folders under `dir`: itself, or its variant sub-folders.
fn run_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    if !dir.is_dir() {
        return Err(bad_input(format!("{}: not a run folder", dir.display())));
    }
    if dir.join("run.bin").is_file() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let variants: Vec<PathBuf> = outputs::variant_dirs(dir).into_iter().map(|(_, p)| p).collect();
    if variants.is_empty() {
        return Err(bad_input(format!("{}: no run.bin here or in a sub-folder", dir.display())));
    }
    Ok(variants)
}

pub fn run(args: &ExportArgs) -> Result<ExitCode> {
    if !args.mcap && !args.messages && !args.telemetry {
        return Err(bad_input("swarm export: say what to write (--mcap, --messages, --telemetry)"));
    }
    // Every folder is checked before the first file is written.
    let dirs: Vec<PathBuf> = args.dirs.iter().map(|d| run_dirs(d)).collect::<Result<Vec<_>>>()?.concat();
    if args.messages {
        export_messages(&dirs, args.quiet)?;
    }
    if args.telemetry {
        export_telemetry(&dirs, args.quiet)?;
    }
    if !args.mcap {
        return Ok(ExitCode::SUCCESS);
    }
    export_all(&dirs, args.profile, args.quiet)
}

/// Writes each folder's `messages.csv`.
fn export_messages(dirs: &[PathBuf], quiet: bool) -> Result<()> {
    for d in dirs {
        let e = outputs::messages::export_messages(d)?;
        if e.truncated {
            tracing::warn!(
                "{} is truncated (the run was killed); exported the messages of its {} whole frames",
                d.join("run.bin").display(),
                e.frames
            );
        }
        if !quiet {
            println!("{} ({} rows)", e.path.display(), e.rows);
        }
    }
    Ok(())
}

/// Writes each folder's `telemetry.csv`.
fn export_telemetry(dirs: &[PathBuf], quiet: bool) -> Result<()> {
    for d in dirs {
        let e = outputs::telemetry::export_telemetry(d)?;
        if e.truncated {
            tracing::warn!(
                "{} is truncated (the run was killed); exported the values of its {} whole frames",
                d.join("run.bin").display(),
                e.frames
            );
        }
        if !quiet {
            println!("{} ({} rows; values {})", e.path.display(), e.rows, e.columns.join(", "));
        }
    }
    Ok(())
}

/// Writes each folder's file of `profile`: its path on stdout, a warning for a cut recording.
#[cfg(feature = "mcap")]
fn export_all(dirs: &[PathBuf], profile: ExportProfile, quiet: bool) -> Result<ExitCode> {
    for d in dirs {
        let (path, frames, truncated) = match profile {
            ExportProfile::Foxglove => {
                let e = live::foxglove::export::export_mcap(d)?;
                (e.path, e.frames, e.truncated)
            }
            ExportProfile::Ros2 => {
                let e = live::ros2::export::export_ros2_mcap(d)?;
                (e.path, e.frames, e.truncated)
            }
        };
        if truncated {
            tracing::warn!(
                "{} is truncated (the run was killed); exported its {frames} whole frames",
                d.join("run.bin").display()
            );
        }
        if !quiet {
            println!("{}", path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(not(feature = "mcap"))]
fn export_all(_: &[PathBuf], _: ExportProfile, _: bool) -> Result<ExitCode> {
    Err(bad_input(
        "--mcap: this swarm was built without the `mcap` feature (it is in the default build); rebuild with `cargo build --release`",
    ))
}
