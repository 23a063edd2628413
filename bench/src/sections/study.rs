//! `swarm bench --only study`: what a Monte Carlo study of agent processes costs, split into
//! start-up, ticks and teardown, with fresh processes for every run (`--cold`, how studies
//! ran before warm agents) and with warm agents; the built-in agent and the Python report agent
//! (one process per MRV, and 20 MRVs per process), one job and two.

use std::fmt::Write as _;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::Result;
use outputs::table::Table;

use super::super::{Bench, Section};
use super::super::{go_on, mark, median_spread, say};
use mc::processes::{ProcessRunner, ProcessSettings, StudyTimes};
use runner::scenario_source::builtin;
use runtime::launcher::AgentCommand;

/// A study's cost: cold and warm agents.
pub struct Study;

impl Section for Study {
    fn name(&self) -> &'static str {
        "study"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        section(&mut b.out, b.quick, b.work, b.python)
    }
}

/// One kind of agent the section runs.
struct Agents {
    label: String,
    commands: Vec<AgentCommand>,
    per_process: u32,
}

/// What one study measured: its wall time and where the workers' time went.
struct Measured {
    wall_s: f64,
    times: StudyTimes,
}

/// `runs` runs of fig10 (cooperation) with `agents`, on `jobs` workers, cold or warm.
fn one_study(agents: &Agents, runs: u32, jobs: usize, cold: bool, work: &std::path::Path) -> Result<Measured> {
    go_on()?;
    let base = builtin("fig10", Some("cooperation"), &[])?;
    let conds = mc::conditions(&base, &[], &Default::default())?;
    let programs = vec![agents.commands.clone()];
    let total = Arc::new(Mutex::new(StudyTimes::default()));
    // Before warm agents a study started every run's agents afresh, each its own program.
    let settings = ProcessSettings {
        cold,
        fork_servers: !cold,
        agents_per_process: agents.per_process,
        times: Some(total.clone()),
        ..ProcessSettings::new(work.join("samples"))
    };
    let indices: Vec<u32> = (0..runs).collect();
    let t = Instant::now();
    let samples = mc::run_all_with(
        &conds,
        &indices,
        conds[0].scenario.seed,
        jobs,
        base::signals::flag(),
        &indicatif::ProgressBar::hidden(),
        &|| Box::new(ProcessRunner::new(&conds, &programs, &settings)),
    )?;
    let wall_s = t.elapsed().as_secs_f64();
    anyhow::ensure!(samples.len() == runs as usize, "study: {} of {runs} runs", samples.len());
    let times = *total.lock().unwrap_or_else(|e| e.into_inner());
    Ok(Measured { wall_s, times })
}

fn section(out: &mut String, q: bool, work: &std::path::Path, python: Option<&std::path::Path>) -> Result<()> {
    say("a study's cost: cold and warm agents");
    let (runs, repeats) = if q { (4, 1) } else { (100, 3) };
    let mut kinds = vec![(Agents { label: "40 `mrv-agent`".into(), commands: Vec::new(), per_process: 1 }, runs)];
    let numpy = match super::python::python_agent(python) {
        Ok((py, script, _)) => {
            let has_numpy =
                std::process::Command::new(&py).args(["-c", "import numpy"]).output().is_ok_and(|o| o.status.success());
            let cmd = vec![AgentCommand { ids: None, argv: vec![py, script] }];
            kinds.push((Agents { label: "40 `report_agent.py`".into(), commands: cmd.clone(), per_process: 1 }, runs));
            kinds.push((
                Agents { label: "40 `report_agent.py`, 20 per process".into(), commands: cmd, per_process: 20 },
                runs,
            ));
            Some(has_numpy)
        }
        Err(why) => {
            let _ = writeln!(out, "Python rows of the study's cost skipped: {why}.\n");
            None
        }
    };
    let _ = writeln!(out, "A study of fig10 (cooperation), {runs} runs; {repeats} studies per row, median (spread):\n");
    let mut t = Table::new("agents").rights([
        "jobs",
        "wall s",
        "start-up s",
        "ticks s",
        "teardown s",
        "start-up + teardown",
        "floor s",
    ]);
    // (label, jobs) → warm wall, for the targets.
    let mut shares = Vec::new();
    let mut walls = Vec::new();
    // (label, jobs, wall of the study before warm agents, scaled to the row's runs).
    let mut befores: Vec<(String, usize, f64)> = Vec::new();
    for (agents, runs) in &kinds {
        for jobs in [1usize, 2] {
            for cold in [true, false] {
                // A cold study of Python agents is its start-ups: ten runs say its cost per run.
                let runs = if cold && !agents.commands.is_empty() { (*runs).min(10) } else { *runs };
                let mut wall = Vec::new();
                let mut all = Vec::new();
                for r in 0..repeats {
                    let dir = work.join(format!("study-{}-{jobs}-{cold}-{r}", walls.len()));
                    let m = one_study(agents, runs, jobs, cold, &dir)?;
                    wall.push(m.wall_s);
                    all.push(m.times);
                }
                let (w, lo, hi) = median_spread(&mut wall);
                let median_of = |f: fn(&StudyTimes) -> f64| {
                    let mut v: Vec<f64> = all.iter().map(f).collect();
                    median_spread(&mut v).0
                };
                let (st, ti, te) = (median_of(|t| t.startup_s), median_of(|t| t.ticks_s), median_of(|t| t.teardown_s));
                let share = (st + te) / (st + ti + te).max(1e-9);
                let mode = if cold { "before: fresh processes per run, no fork server" } else { "warm" };
                let rows = if runs == kinds[0].1 { String::new() } else { format!(", {runs} runs") };
                t.row([
                    format!("{}, {mode}{rows}", agents.label),
                    jobs.to_string(),
                    format!("{w:.2} ({lo:.2}…{hi:.2})"),
                    format!("{st:.2}"),
                    format!("{ti:.2}"),
                    format!("{te:.2}"),
                    format!("{:.1} %", 100.0 * share),
                    format!("{:.2}", ti / jobs as f64),
                ]);
                if cold {
                    befores.push((agents.label.clone(), jobs, w * kinds[0].1 as f64 / runs as f64));
                } else {
                    shares.push((agents.label.clone(), jobs, share));
                    walls.push((agents.label.clone(), jobs, w));
                }
            }
        }
    }
    out.push_str(&t.render());
    let _ = writeln!(
        out,
        "\nStart-up is the sessions' opening (spawns) and every run's boundary and join, teardown every run's end (agents stopped or kept, the summary) and the sessions' close, summed over the workers; the floor is the runs' tick loops over the jobs. A row before warm agents of Python runs 10 runs (a study of fresh processes is its start-ups; the target scales it to the study's runs). {}",
        match numpy {
            Some(true) => "The Python interpreter has numpy (iceoryx2's bindings import it).",
            Some(false) => "The Python interpreter has no numpy.",
            None => "",
        }
    );
    let before = |label: &str, jobs: usize| befores.iter().find(|(l, j, _)| l == label && *j == jobs).map(|b| b.2);
    let mut targets = Vec::new();
    for (label, jobs, share) in &shares {
        if !label.contains("per process") {
            targets.push(format!(
                "{label}, {jobs} job{}: start-up + teardown ≤ 20 % ({:.1} %, {})",
                if *jobs == 1 { "" } else { "s" },
                100.0 * share,
                mark(*share <= 0.2)
            ));
        }
    }
    for jobs in [1usize, 2] {
        let find = |l: &str| walls.iter().find(|(x, j, _)| x == l && *j == jobs).map(|w| w.2);
        if let (Some(old), Some(many)) =
            (before("40 `report_agent.py`", jobs), find("40 `report_agent.py`, 20 per process"))
        {
            targets.push(format!(
                "20 Python agents per process, {jobs} job{}: at most a third of the study before ({many:.2} s of {old:.2} s, {})",
                if jobs == 1 { "" } else { "s" },
                mark(many <= old / 3.0)
            ));
        }
    }
    if !targets.is_empty() {
        let _ = writeln!(out, "\nTargets: {}.\n", targets.join("; "));
    }
    Ok(())
}
