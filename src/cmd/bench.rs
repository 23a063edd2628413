//! `swarm bench` (the performance table) and the hidden `swarm bench-peer` (one peer of its
//! transport baselines).

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::{BenchArgs, BenchPeerArgs};
use crate::errors::bad_input;
use bench::BenchOptions;

pub fn run(a: &BenchArgs) -> Result<ExitCode> {
    if a.out.is_some() {
        tracing::warn!("--out is deprecated: it is now called --markdown (same meaning)");
    }
    let o = BenchOptions {
        quick: a.quick,
        markdown: a.markdown.clone().or_else(|| a.out.clone()),
        only: a.only.iter().flat_map(|s| s.split(',')).map(|s| s.trim().to_string()).collect(),
        python: a.python.clone(),
    };
    print!("{}", bench::run(&o)?);
    Ok(ExitCode::SUCCESS)
}

pub fn peer(a: &BenchPeerArgs) -> Result<ExitCode> {
    let _ = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM);
    match a.transport.as_str() {
        "iox" => bench::baseline::iox_peer(&a.run, a.id as usize, a.wait)?,
        "uds" => bench::baseline::uds_peer(&a.socket, a.id)?,
        "futex" => bench::baseline::futex_peer(&a.run)?,
        "hog" => bench::baseline::hog(),
        other => return Err(bad_input(format!("--transport {other}: expected iox, uds, futex or hog"))),
    }
    Ok(ExitCode::SUCCESS)
}
