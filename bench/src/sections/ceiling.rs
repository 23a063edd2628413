//! `swarm bench --only ceiling`: the agent ceiling of this machine, and a run at it.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use outputs::table::Table;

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
    let mut t = Table::new("agent ceiling").right("N").left("set by");
    t.row(["largest N this machine's limits admit".to_string(), max.n.to_string(), max.bound_by.to_string()]);
    if q {
        let _ = writeln!(out, "{t}\n(`--quick` does not run it.)\n");
        return Ok(());
    }
    say(&format!("ceiling: N = {}", max.n));
    let (tps, _, summary) = processes(&fig10(max.n, 5, &[])?, Wake::Auto, None, &work.join("ceiling"))?;
    let p = summary.processes.as_ref().context("processes")?;
    t.row([
        "largest N that ran here (fig10, 6 ticks)".to_string(),
        p.agents.len().to_string(),
        format!("joined in {:.1} s, {tps:.1} ticks/s", p.startup_s),
    ]);
    let _ = writeln!(out, "{t}");
    Ok(())
}
