//! `swarm bench --only python`: agents in Python against the Rust agent.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use outputs::table::Table;

use super::super::{Bench, Section};
use super::super::{fig2, mark, median_spread, processes_configured, round_trip_against, say};
use ipc::Wake;
use runner::scenario_source::builtin;
use runtime::launcher::AgentCommand;

/// Agents in Python against the Rust agent.
pub struct Python;

impl Section for Python {
    fn name(&self) -> &'static str {
        "python"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        python_agents(&mut b.out, b.quick, b.work, b.python)
    }
}

/// An interpreter that can run the kit, the report agent and the minimal agent, or why not.
/// The kit is compiled to bytecode first, as `pip install ./python` does: on a machine with
/// `PYTHONDONTWRITEBYTECODE` set every agent would compile it again (12 ms each, measured).
pub(super) fn python_agent(python: Option<&Path>) -> Result<(String, String, String), String> {
    // This crate sits one below the checkout's root.
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap_or(Path::new("."));
    let (script, minimal) =
        (repo.join("examples/python/report_agent.py"), repo.join("examples/python/minimal_agent.py"));
    if let Some(missing) = [&script, &minimal].into_iter().find(|p| !p.exists()) {
        return Err(format!("{} is not there (run from a checkout)", missing.display()));
    }
    // The test harness's venv (tests/python.rs, `VENV`), if the tests have made it.
    let venv = repo.join("target/python-venv-4/bin/python");
    let py = match python {
        Some(p) => p.to_path_buf(),
        None if venv.exists() => venv,
        None => "python3".into(),
    };
    let ok = std::process::Command::new(&py).args(["-c", "import iceoryx2"]).output();
    match ok {
        Ok(o) if o.status.success() => {}
        Ok(_) => {
            return Err(format!("{} cannot import iceoryx2 (pip install iceoryx2==0.10.0, or --python)", py.display()));
        }
        Err(e) => return Err(format!("{}: {e}", py.display())),
    }
    let compiled = std::process::Command::new(&py)
        .args(["-m", "compileall", "-q"])
        .arg(repo.join("python/mrv_agent"))
        .output()
        .map_err(|e| format!("{} -m compileall: {e}", py.display()))?;
    if !compiled.status.success() {
        return Err(format!(
            "{} -m compileall python/mrv_agent: {}",
            py.display(),
            String::from_utf8_lossy(&compiled.stderr).trim()
        ));
    }
    let path = |p: &Path| p.display().to_string();
    Ok((path(&py), path(&script), path(&minimal)))
}

/// 4b. Agents in Python: the N = 1 round trip against the Rust agent's, and fig10 with 40
/// Python agents; three runs each (one with `--quick`), median and spread.
fn python_agents(out: &mut String, q: bool, work: &Path, python: Option<&Path>) -> Result<()> {
    say("Python agents");
    let (py, script, minimal) = match python_agent(python) {
        Ok(v) => v,
        Err(why) => {
            let _ = writeln!(out, "Python agent rows skipped: {why}.\n");
            return Ok(());
        }
    };
    let commands = vec![AgentCommand { ids: None, argv: vec![py.clone(), script] }];
    let runs = if q { 1 } else { 3 };
    let ticks = if q { 500 } else { 3000 };
    let s1 = fig2(ticks, &["measurement=truth"])?;
    let mut t = Table::new(format!("round trip, N = 1, {runs} runs of {ticks} ticks")).rights([
        "Rust agent p50 / p99 µs",
        "Python agent p50 / p99 µs",
        "Python adds (p50, median)",
    ]);
    let dir = work.join("py-round-trip");
    let added_block = round_trip_against(&mut t, &s1, runs, &dir, |o| o.agent_commands = commands.clone())?[0];
    out.push_str(&t.render());
    let _ = writeln!(
        out,
        "\nTarget: a Python agent adds ≤ 30 µs p50 (`block`: {added_block:.1} µs, {})\n",
        mark(added_block <= 30.0)
    );

    let s40 = {
        let mut s =
            builtin("fig10", Some("cooperation"), &["output.recording=false".into(), "output.figures=[]".into()])?
                .remove(0)
                .1;
        s.output.tracks = false;
        s
    };
    let mut t40 = Table::new(format!("fig10, N = 40, lockstep, {} ticks, {runs} runs", s40.ticks() + 1)).rights([
        "wall s (start + join + ticks), median (spread)",
        "all joined s",
        "of which ticks s",
        "ticks/s",
    ]);
    let minimal = vec![AgentCommand { ids: None, argv: vec![py.clone(), minimal] }];
    let mut walls = Vec::new();
    let rows = [
        ("40 Rust agents", Vec::new(), true),
        ("40 `minimal_agent.py`", minimal, true),
        ("40 `report_agent.py`", commands.clone(), true),
        ("40 `report_agent.py`, each its own program (--no-fork-server)", commands, false),
    ];
    for (label, cmds, fork) in rows {
        let (mut wall, mut joined, mut loop_s, mut tps) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for r in 0..runs {
            let dir = work.join(format!("py40-{}-{r}", walls.len()));
            let t = Instant::now();
            let (t_s, _, summary) = processes_configured(&s40, Wake::Auto, None, &dir, |o| {
                o.agent_commands = cmds.clone();
                o.fork_servers = fork;
            })?;
            wall.push(t.elapsed().as_secs_f64());
            joined.push(summary.processes.as_ref().map_or(f64::NAN, |p| p.startup_s));
            loop_s.push(summary.timing.wall_s);
            tps.push(t_s);
        }
        let (w, wlo, whi) = median_spread(&mut wall);
        let (j, jlo, jhi) = median_spread(&mut joined);
        let (l, _, _) = median_spread(&mut loop_s);
        let (t, _, _) = median_spread(&mut tps);
        walls.push((w, j));
        t40.row([
            label.to_string(),
            format!("{w:.2} ({wlo:.2}…{whi:.2})"),
            format!("{j:.2} ({jlo:.2}…{jhi:.2})"),
            format!("{l:.2}"),
            format!("{t:.0}"),
        ]);
    }
    out.push_str(&t40.render());
    let ((rust_wall, rust_join), (min_wall, min_join), (rep_wall, rep_join)) = (walls[0], walls[1], walls[2]);
    let _ = rust_wall;
    let numpy = std::process::Command::new(&py).args(["-c", "import numpy"]).output().is_ok_and(|o| o.status.success());
    let _ = writeln!(
        out,
        "\nTargets: 40 `minimal_agent.py` joined in ≤ 1.5 s ({min_join:.2} s, {}) and fig10 in ≤ 3 s wall ({min_wall:.2} s, {}); 40 `report_agent.py` in ≤ 5 s wall ({rep_wall:.2} s, {}), and joined within 2× of 40 Rust agents ({rep_join:.2} s against {rust_join:.2} s, {}; the interpreter {} numpy). The kit's modules are compiled to bytecode first (`python -m compileall`, what `pip install ./python` does), as a machine with `PYTHONDONTWRITEBYTECODE` set would otherwise compile them in every agent; every agent of a program is forked from its first process, the fork server, unless `--no-fork-server`.\n",
        mark(min_join <= 1.5),
        mark(min_wall <= 3.0),
        mark(rep_wall <= 5.0),
        mark(rep_join <= 2.0 * rust_join),
        if numpy { "has" } else { "has no" }
    );
    Ok(())
}
