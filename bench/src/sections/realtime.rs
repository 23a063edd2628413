//! `swarm bench --only realtime`: real time at N = 40: missed answers per speed-up.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use outputs::table::Table;

use super::super::{Bench, Section};
use super::super::{fig10, mark, processes, say};
use ipc::Wake;

/// Real time at N = 40: missed answers per speed-up.
pub struct Realtime;

impl Section for Realtime {
    fn name(&self) -> &'static str {
        "realtime"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        realtime(&mut b.out, b.quick, b.work)
    }
}

/// The CPU time the hypervisor took from this VM (the `steal` column of `/proc/stat`, s).
fn steal_s() -> f64 {
    std::fs::read_to_string("/proc/stat")
        .ok()
        .and_then(|s| s.lines().next()?.split_whitespace().nth(8)?.parse::<f64>().ok())
        .map(|jiffies| jiffies / 100.0)
        .unwrap_or(f64::NAN)
}

/// 5. Real time at N = 40: missed answers per speed-up, three runs each.
fn realtime(out: &mut String, q: bool, work: &Path) -> Result<()> {
    say("real time");
    let speeds: &[f64] = &[10.0, 25.0, 50.0, 100.0, 250.0, 500.0];
    let runs = if q { 1 } else { 3 };
    let mut t = Table::numbered("real time, N = 40, speed-up")
        .rights(["tick (ms)", "ticks per run"])
        .left("missed answers, each run")
        .rights(["miss rate", "late"])
        .left("world overruns (max slip ms)")
        .right("hypervisor steal");
    // The largest speed-up up to which every run of every speed-up missed nothing.
    let (mut clean_to, mut dirty) = (None, false);
    for &speed in speeds {
        let period = 0.4 / speed;
        // About 4 s of wall time per run (1 s with --quick), at least 100 ticks.
        let ticks = ((if q { 1.0 } else { 4.0 }) / period).clamp(100.0, 2000.0) as u64;
        let (mut missed, mut late, mut overruns, mut max_slip) = (Vec::new(), 0u64, 0u64, 0.0f64);
        let (steal0, t0) = (steal_s(), Instant::now());
        for r in 0..runs {
            let (_, _, summary) =
                processes(&fig10(40, ticks, &[])?, Wake::Auto, Some(speed), &work.join(format!("rt{speed}-{r}")))?;
            let p = summary.processes.as_ref().context("processes")?;
            missed.push(p.agents.iter().map(|a| a.missed).sum::<u64>());
            late += p.agents.iter().map(|a| a.late).sum::<u64>();
            if let Some(rt) = &p.realtime {
                overruns += rt.overruns;
                max_slip = max_slip.max(rt.max_slip_ms);
            }
        }
        let steal = (steal_s() - steal0) / (t0.elapsed().as_secs_f64() * ipc::wake::cores() as f64);
        let total: u64 = missed.iter().sum();
        let rate = total as f64 / (runs as f64 * (ticks + 1) as f64 * 40.0);
        let each: Vec<String> = missed.iter().map(u64::to_string).collect();
        t.row([
            format!("{speed:.0}×"),
            format!("{:.1}", period * 1e3),
            (ticks + 1).to_string(),
            each.join(" / "),
            format!("{:.4} %", rate * 100.0),
            late.to_string(),
            format!("{overruns} ({max_slip:.1})"),
            format!("{:.1} %", steal * 100.0),
        ]);
        if total > 0 {
            dirty = true;
        } else if !dirty {
            clean_to = Some(speed);
        }
    }
    out.push_str(&t.render());
    let clean_100 = clean_to.is_some_and(|c| c >= 100.0);
    let _ = writeln!(
        out,
        "\nMissed answers are agents that had not answered a tick when it ended; an overrun is a tick the world itself started more than half a period late (its schedule then shifts). Largest speed-up with zero missed in every run: {} (target: 0 missed up to 100× in every run: {})\n",
        clean_to.map(|b| format!("{b:.0}×")).unwrap_or_else(|| "none".into()),
        mark(clean_100)
    );
    Ok(())
}
