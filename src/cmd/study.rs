//! `swarm study`: the report's claims checked over many seeds, written as one page.

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::StudyArgs;
use crate::errors::bad_input;
use mc::study::{StudyOptions, run_study};

pub fn run(a: &StudyArgs) -> Result<ExitCode> {
    if a.runs == 0 || a.jobs == Some(0) {
        return Err(bad_input("--runs and --jobs must be at least 1"));
    }
    let realtime_speeds = if a.realtime_speeds.trim() == "none" {
        Vec::new()
    } else {
        a.realtime_speeds
            .split(',')
            .map(|v| match v.trim().parse::<f64>() {
                Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
                _ => Err(bad_input(format!(
                    "--realtime-speeds {}: `{v}` is not a speed-up; expected numbers > 0, comma-separated, or `none`",
                    a.realtime_speeds
                ))),
            })
            .collect::<Result<Vec<_>>>()?
    };
    if !(a.realtime_budget.is_finite() && a.realtime_budget > 0.0) {
        return Err(bad_input(format!("--realtime-budget {}: expected seconds > 0", a.realtime_budget)));
    }
    let o = StudyOptions {
        runs: a.runs,
        out: a.out.clone(),
        jobs: a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)),
        quiet: a.quiet,
        realtime_speeds,
        realtime_budget_s: a.realtime_budget,
    };
    let path = run_study(&o, base::signals::flag())?;
    println!("{}", path.display());
    Ok(ExitCode::SUCCESS)
}
