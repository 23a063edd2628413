//! The world process (`swarm run`, `swarm world`, Monte Carlo's process runs): the same world
//! as the in-process engine over agent processes through `runtime`'s link, lockstep or real
//! time, and a clean end (agents stopped and reaped, every file of the run removed) whatever
//! happens.
//!
//! By phase, one file each: [`options`] (what the world is asked, and every refusal of options
//! that do not go together), [`session`] (start-up: the namespace, the services, the agents; a
//! session may serve run after run), [`run`] (one run: the boundary, the join, the ticks, the
//! agents' end), `herald.rs` (the tick sink that counts and says each agent event), and
//! [`summary`] (the closing line and `summary.json`'s `processes`).

mod herald;
mod options;
mod ros2_control;
mod run;
mod session;
mod summary;

use std::path::Path;
use std::sync::atomic::AtomicBool;

use anyhow::Result;

use model::{InitialConditions, Scenario};
use outputs::summary::RunSummary;
use world::FaultPlan;

pub use herald::Tally;
pub use options::{BridgeSpec, REALTIME_MAX_PERIOD_S, REALTIME_MIN_PERIOD_S, WorldOptions, check_realtime};
pub use runtime::limits::{pss_private_kib, rss_kib};
pub use session::{RunTimes, Session};

/// One run a [`Session`] is asked for: the scenario, its MRVs, where it came from, the folder
/// it writes and its fault plan.
#[derive(Debug, Clone, Copy)]
pub struct RunRequest<'a> {
    pub scenario: &'a Scenario,
    pub ic: &'a InitialConditions,
    /// The scenario's variant, if it has several (the run's sub-folder).
    pub variant: Option<&'a str>,
    /// `summary.json`'s `origin`: the built-in name, the TOML file, `mc`, `bench`.
    pub origin: &'a str,
    pub dir: &'a Path,
    pub plan: &'a FaultPlan,
}

/// Runs request `r` as a world process of its own and writes its folder: a [`Session`] of one
/// run, opened, run and closed.
pub fn run_world(r: &RunRequest<'_>, opts: &WorldOptions, stop: &'static AtomicBool) -> Result<RunSummary> {
    let mut session = Session::open(opts, r, stop)?;
    let result = session.run(r);
    session.close(result.is_err());
    result
}

/// [`run_world`] of scenario `s` without variant or fault plan (a bench's run, from `origin`).
pub fn run_plain(
    s: &Scenario,
    origin: &str,
    dir: &Path,
    opts: &WorldOptions,
    stop: &'static AtomicBool,
) -> Result<RunSummary> {
    let ic = InitialConditions::generate(s);
    let plan = FaultPlan::default();
    run_world(&RunRequest { scenario: s, ic: &ic, variant: None, origin, dir, plan: &plan }, opts, stop)
}
