//! `swarm bench --only startup`: start-up and memory of the lean and the full agent executable.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use outputs::table::Table;

use super::super::{Bench, Section};
use super::super::{fig10, mark, median_spread, say};
use base::signals;
use ipc::Wake;
use runner::world_process::{WorldOptions, run_plain};

/// Start-up and memory of the lean and the full agent executable.
pub struct Startup;

impl Section for Startup {
    fn name(&self) -> &'static str {
        "startup"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        startup(&mut b.out, b.quick, b.work)
    }
}

/// Section 6, start-up and memory, for the lean `mrv-agent` and for `swarm agent`: three runs
/// of each (one with `--quick`), interleaved so that both meet the same machine; median and
/// spread.
fn startup(out: &mut String, q: bool, work: &Path) -> Result<()> {
    use runtime::launcher::AgentExe;
    let mut t = Table::numbered("start-up, N agent processes").left("agent executable").rights([
        "all joined (s), median (min–max)",
        "RSS per agent, mean / max (MiB)",
        "PSS / private per agent, mean (MiB)",
    ]);
    let startups: &[usize] = if q { &[40] } else { &[256, 1024] };
    let runs = if q { 1 } else { 3 };
    let mut lean_seen = false;
    for &n in startups {
        // Per executable: start-up times, and the memory figures of every run's agents.
        let mut joined: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        let mut memory: [Vec<outputs::summary::AgentProcess>; 2] = [Vec::new(), Vec::new()];
        let mut names = [String::new(), String::new()];
        for r in 0..runs {
            for (k, exe) in [AgentExe::Lean, AgentExe::Swarm].into_iter().enumerate() {
                say(&format!("start-up N = {n}, {exe:?}, run {}", r + 1));
                let dir = work.join(format!("s{n}-{exe:?}-{r}"));
                std::fs::create_dir_all(&dir)?;
                let mut opts = WorldOptions::spawned(None, Wake::Auto, true);
                opts.agent_exe = exe;
                let summary = run_plain(&fig10(n, 10, &[])?, "bench", &dir, &opts, signals::flag())?;
                let p = summary.processes.context("processes")?;
                lean_seen |= p.agent_executable == runtime::launcher::LEAN_AGENT;
                joined[k].push(p.startup_s);
                memory[k].extend(p.agents);
                names[k] = p.agent_executable;
            }
        }
        for k in 0..2 {
            let (med, lo, hi) = median_spread(&mut joined[k]);
            let rss: Vec<f64> = memory[k].iter().filter_map(|a| a.rss_kib).map(|k| k as f64 / 1024.0).collect();
            let mean = rss.iter().sum::<f64>() / rss.len().max(1) as f64;
            let max = rss.iter().copied().fold(0.0, f64::max);
            let avg = |f: &dyn Fn(&outputs::summary::AgentProcess) -> Option<u64>| {
                let v: Vec<f64> = memory[k].iter().filter_map(f).map(|k| k as f64 / 1024.0).collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            };
            let (pss, private) = (avg(&|a| a.pss_kib), avg(&|a| a.private_kib));
            // The targets are the lean executable's: ≤ 3 s for 1,024 agents, ≤ 4 MiB each.
            let (t_start, t_rss) = if n == 1024 && k == 0 {
                (format!(" (≤ 3 s: {})", mark(med <= 3.0)), format!(" (≤ 4 MiB: {})", mark(max <= 4.0)))
            } else {
                (String::new(), String::new())
            };
            t.row([
                n.to_string(),
                names[k].clone(),
                format!("{med:.2} ({lo:.2}–{hi:.2}){t_start}"),
                format!("{mean:.1} / {max:.1}{t_rss}"),
                format!("{pss:.1} / {private:.1}"),
            ]);
        }
    }
    out.push_str(&t.render());
    if !lean_seen {
        let _ = writeln!(out, "\n(No `mrv-agent` of this build beside `swarm`: every row ran `swarm agent`.)");
    }
    let _ = writeln!(
        out,
        "\n`all joined` is the same figure a plain `swarm run` prints and writes to `summary.json` (`processes.startup_s`): from the first spawn to the last hello, the per-agent services included. The `mrv-agent` rows are what `swarm run` spawns; the `swarm agent` rows the whole executable, for comparison.\n"
    );
    Ok(())
}
