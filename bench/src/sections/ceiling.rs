//! `swarm bench --only ceiling`: the agent ceiling of this machine, and a run at it.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};

use super::super::{Bench, Section};
use super::super::{fig10, processes, say};
use ipc::Wake;

/// The agent ceiling of this machine, and a run at it.
pub struct Ceiling;

impl Section for Ceiling {
    fn name(&self) -> &'static str {
        "ceiling"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        ceiling(&mut b.out, b.quick, b.work)
    }
}

/// 7. The agent ceiling: the largest N this machine's limits admit, and a run at it.
fn ceiling(out: &mut String, q: bool, work: &Path) -> Result<()> {
    let limits = runtime::limits::Limits::here();
    let max = limits.max_agents();
    let _ = writeln!(out, "| agent ceiling | N | set by |\n|---|---:|---|");
    let _ = writeln!(out, "| largest N this machine's limits admit | {} | {} |", max.n, max.bound_by);
    if q {
        let _ = writeln!(out, "\n(`--quick` does not run it.)\n");
        return Ok(());
    }
    say(&format!("ceiling: N = {}", max.n));
    let (tps, _, summary) = processes(&fig10(max.n, 5, &[])?, Wake::Auto, None, &work.join("ceiling"))?;
    let p = summary.processes.as_ref().context("processes")?;
    let _ = writeln!(
        out,
        "| largest N that ran here (fig10, 6 ticks) | {} | joined in {:.1} s, {tps:.1} ticks/s |\n",
        p.agents.len(),
        p.startup_s
    );
    Ok(())
}
