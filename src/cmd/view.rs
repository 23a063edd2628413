//! `swarm view RUN_DIR`: writes the run's self-contained `view.html` and prints its path.

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::ViewArgs;

pub fn run(a: &ViewArgs) -> Result<ExitCode> {
    let path = outputs::view::write_view(&a.dir)?;
    println!("{}", path.display());
    Ok(ExitCode::SUCCESS)
}
