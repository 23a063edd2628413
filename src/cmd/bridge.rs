//! `swarm bridge` (the world side of a Zenoh bridge, started by `swarm run --listen`) and
//! `swarm agents` (agents of a remote world run here). Both need the `zenoh` feature.

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::{AgentsArgs, BridgeArgs};
use crate::errors::bad_input;

#[cfg(not(feature = "zenoh"))]
fn not_built(mode: &str) -> anyhow::Error {
    bad_input(format!("swarm {mode}: built without the `zenoh` feature (cargo build --release --features zenoh)"))
}

#[cfg(not(feature = "zenoh"))]
pub fn world_side(_: &BridgeArgs) -> Result<ExitCode> {
    Err(not_built("bridge"))
}

#[cfg(not(feature = "zenoh"))]
pub fn agent_side(_: &AgentsArgs) -> Result<ExitCode> {
    Err(not_built("agents"))
}

#[cfg(feature = "zenoh")]
pub fn world_side(a: &BridgeArgs) -> Result<ExitCode> {
    // The bridge lives and dies with the world that started it.
    let _ = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM);
    let ids = super::run::id_range("--ids", &a.ids)?;
    remote::bridge::check_endpoint("--listen", &a.listen, false)?;
    remote::bridge::world_side(&a.run, &ids, &a.listen, a.zenoh_config.as_deref(), base::signals::flag())?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(feature = "zenoh")]
pub fn agent_side(a: &AgentsArgs) -> Result<ExitCode> {
    ipc::RunNames::new(&a.run).map_err(|e| bad_input(format!("--run: {e}")))?;
    let ids = super::run::id_range("--ids", &a.ids)?;
    remote::bridge::check_endpoint("--connect", &a.connect, false)?;
    // Agents hosts may share /dev/shm (network namespaces on one machine): one namespace each.
    let local = a.local_run.clone().unwrap_or_else(|| format!("{}-r{}", a.run, ids[0]));
    ipc::RunNames::new(&local).map_err(|e| bad_input(format!("--local-run: {e}")))?;
    let secs = |flag: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(model::text::duration_s(v))
        } else {
            Err(bad_input(format!("{flag} {v}: expected seconds > 0")))
        }
    };
    let expect_scenario = match &a.expect_scenario {
        Some(h) => Some(u64::from_str_radix(h.trim_start_matches("0x"), 16).map_err(|_| {
            bad_input(format!("--expect-scenario {h}: expected the 16-digit hex hash the world prints"))
        })?),
        None => None,
    };
    let side = remote::bridge::AgentSide {
        run: &a.run,
        ids: &ids,
        connect: &a.connect,
        local_run: &local,
        join_timeout: secs("--join-timeout", a.join_timeout)?,
        link_timeout: secs("--link-timeout", a.link_timeout)?,
        expect_scenario,
        zenoh_config: a.zenoh_config.as_deref(),
    };
    remote::bridge::agent_side(&side, base::signals::flag())?;
    Ok(ExitCode::SUCCESS)
}
