//! `swarm bench --only loaded`: every wake-up policy at N = 1, 10 and 40 with a CPU hog beside
//! the run (one busy process per core), against the same runs on the machine as it is.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use outputs::table::Table;

use super::super::baseline::spawn_hogs;
use super::super::{Bench, Section};
use super::super::{fig10, mark, median_spread, processes, say};
use ipc::Wake;

/// Every wake-up policy with and without a CPU hog.
pub struct Loaded;

impl Section for Loaded {
    fn name(&self) -> &'static str {
        "loaded"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        loaded(&mut b.out, b.quick, b.work)
    }
}

/// The fixed policies measured beside `auto`.
fn policies() -> [Wake; 4] {
    [Wake::Block, Wake::Yield(ipc::wake::YIELD_BUDGET), Wake::Spin, Wake::Barrier(ipc::wake::BARRIER_AUTO)]
}

/// Ticks/s of `auto` and each of [`policies`] at N = `n`, the median of `reps` interleaved runs.
fn rates(n: usize, ticks: u64, reps: usize, hog: bool, work: &Path) -> Result<(String, Vec<f64>)> {
    let s = fig10(n, ticks, &[])?;
    // Spin only where every process has a core (beyond, N spinning processes on 2 cores leave
    // the world one time slice in N: 39 ticks/s at N = 10); a skipped cell is NaN.
    let all: Vec<Wake> = std::iter::once(Wake::Auto).chain(policies()).collect();
    let mut runs = vec![Vec::new(); all.len()];
    let mut resolved = String::new();
    for rep in 0..reps {
        say(&format!("N = {n}{}, run {} of {reps}", if hog { " beside a CPU hog" } else { "" }, rep + 1));
        // The hog starts before the run and ends with it, so it competes for the whole run.
        for (k, &wake) in all.iter().enumerate() {
            if wake == Wake::Spin && n + 1 > ipc::wake::cores() {
                runs[k].push(f64::NAN);
                continue;
            }
            let _hogs = if hog { Some(spawn_hogs(ipc::wake::cores())?) } else { None };
            let dir = work.join(format!("h{n}-{hog}-{wake}-{rep}").replace(':', "_"));
            let (tps, _, summary) = processes(&s, wake, None, &dir)?;
            if wake == Wake::Auto {
                resolved = summary.processes.as_ref().map(|p| p.wake.clone()).unwrap_or_default();
            }
            runs[k].push(tps);
        }
    }
    Ok((resolved, runs.iter_mut().map(|v| median_spread(v).0).collect()))
}

fn loaded(out: &mut String, q: bool, work: &Path) -> Result<()> {
    let sizes: &[usize] = if q { &[1, 10] } else { &[1, 10, 40] };
    let reps = if q { 1 } else { 3 };
    // Long enough that a hog's time slices average out: 5,000 ticks at N = 1 (a tenth of a
    // second) gave the same policy 0.4-2.6x its own rate in the next column.
    let ticks = |n: usize| match (q, n) {
        (true, _) => 300,
        (false, 1) => 30_000,
        (false, n) if n <= 10 => 5000,
        _ => 2000,
    };
    let mut t = Table::numbered(format!("lockstep ticks/s, N agent processes, median of {reps}"))
        .left("machine")
        .left("`auto` is")
        .rights(["`auto`", "`block`", "`yield:20000`", "`spin`", "`barrier`", "`auto` / best fixed"]);
    let mut worst = f64::INFINITY;
    let mut worst_at = String::new();
    for &n in sizes {
        for hog in [false, true] {
            let (resolved, r) = rates(n, ticks(n), reps, hog, work)?;
            let best = r[1..].iter().copied().filter(|v| v.is_finite()).fold(0.0, f64::max);
            let ratio = r[0] / best;
            if ratio < worst {
                worst = ratio;
                worst_at = format!("N = {n}{}", if hog { " with the hog" } else { "" });
            }
            t.row([
                n.to_string(),
                if hog { format!("{} busy processes beside", ipc::wake::cores()) } else { "as it is".to_string() },
                format!("`{resolved}`"),
                format!("{:.0}", r[0]),
                format!("{:.0}", r[1]),
                format!("{:.0}", r[2]),
                if r[3].is_finite() { format!("{:.0}", r[3]) } else { "–".to_string() },
                format!("{:.0}", r[4]),
                format!("{ratio:.2}"),
            ]);
        }
    }
    out.push_str(&t.render());
    let _ = writeln!(
        out,
        "\nGoal: `auto` within 1.5× of the best fixed policy everywhere (worst {:.2} of the best, at {worst_at}: {})\n",
        worst,
        mark(worst >= 1.0 / 1.5)
    );
    Ok(())
}
