//! `swarm study`: the report's claims checked over many seeds, written as one page.

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::StudyArgs;
use crate::errors::bad_input;
use crate::mc::study::{StudyOptions, run_study};

pub fn run(a: &StudyArgs) -> Result<ExitCode> {
    if a.runs == 0 || a.jobs == Some(0) {
        return Err(bad_input("--runs and --jobs must be at least 1"));
    }
    let o = StudyOptions {
        runs: a.runs,
        out: a.out.clone(),
        jobs: a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)),
        quiet: a.quiet,
    };
    let path = run_study(&o, runtime::signals::flag())?;
    println!("{}", path.display());
    Ok(ExitCode::SUCCESS)
}
