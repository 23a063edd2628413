//! `swarm scenarios`: the built-in scenarios and what each is.

use std::process::ExitCode;

use anyhow::{Context, Result};

use runner::scenario_source::BUILTIN;

pub fn run() -> Result<ExitCode> {
    for (name, text) in BUILTIN {
        let s = model::scenario::from_toml(text).with_context(|| format!("built-in scenario {name}"))?;
        println!("{name:14} {}", s.description);
    }
    Ok(ExitCode::SUCCESS)
}
