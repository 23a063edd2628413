//! `swarm mc`: Monte Carlo over seeds and sweeps.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Instant;

use anyhow::{Context, Result};
use serde_json::json;

use model::Scenario;
use world::FaultPlan;

use crate::cli::McArgs;
use crate::errors::bad_input;
use crate::mc::report::{plot_curves, plot_histograms, summarise, write_conditions, write_runs};
use crate::mc::{conditions, parse_sweep, run_all, run_in_process};
use crate::output::summary::RunResult;
use crate::output::{OutputDir, write_json};
use crate::runtime::signals;
use crate::runtime::world_run::{WorldOptions, run_world};
use ipc::Wake;

/// One sample as a real multi-process run (its folder is temporary).
fn run_processes(
    s: &Scenario,
    realtime: Option<f64>,
    work: &std::path::Path,
    c: usize,
    r: u32,
) -> Result<(RunResult, Vec<u32>)> {
    let mut s = s.clone();
    s.output.every = 1;
    s.output.tracks = false;
    s.output.recording = false;
    s.output.figures.clear();
    let dir = work.join(format!("sample-{c}-{r}"));
    std::fs::create_dir_all(&dir)?;
    let opts = WorldOptions::spawned(realtime, Wake::Auto, false);
    let summary = run_world(&s, None, "mc", &dir, &opts, &FaultPlan::default(), signals::flag())?;
    let arrived = std::fs::read_to_string(dir.join("arrived"))?;
    let curve = arrived.lines().skip(1).filter_map(|l| l.split(',').nth(1)?.parse().ok()).collect();
    let _ = std::fs::remove_dir_all(&dir);
    Ok((summary.result, curve))
}

pub fn run(args: &McArgs) -> Result<ExitCode> {
    let stop = signals::install();
    if args.runs == 0 {
        return Err(bad_input("--runs 0: expected at least one run per condition"));
    }
    if args.jobs == Some(0) {
        return Err(bad_input("--jobs 0: expected at least one job"));
    }
    if args.realtime.is_some() && !args.processes {
        return Err(bad_input("--realtime: only with --processes (the in-process engine is lockstep)"));
    }
    let loaded = crate::scenario_source::load(&args.scenario.request())?;
    if let Some(r) = args.realtime {
        for (_, s) in &loaded.runs {
            super::common::check_realtime(r, s.dt)?;
        }
    }
    let sweeps = args.sweep.iter().map(|s| parse_sweep(s)).collect::<Result<Vec<_>>>()?;
    let conds = conditions(&loaded.runs, &sweeps)?;
    let base_seed = loaded.base.seed;
    let jobs = if args.processes {
        1
    } else {
        args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1))
    };
    let out =
        args.out.clone().unwrap_or_else(|| PathBuf::from("out").join(format!("mc-{}-{}", loaded.base.name, base_seed)));
    let dir = OutputDir::prepare(&out)?;
    let total = conds.len() as u64 * u64::from(args.runs);
    let progress = if args.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(total) };
    progress.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs  {elapsed_precise} elapsed, ETA {eta_precise}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let engine = match (args.processes, args.realtime) {
        (false, _) => "in-process",
        (true, None) => "lockstep",
        (true, Some(_)) => "realtime",
    };
    if !args.quiet {
        tracing::info!("{} conditions × {} runs ({engine}, {jobs} jobs) from seed {base_seed}", conds.len(), args.runs);
    }
    let started = Instant::now();
    let work = dir.path().join("samples");
    let samples = run_all(&conds, args.runs, base_seed, jobs, stop, &progress, &|s, c, r| {
        if args.processes { run_processes(s, args.realtime, &work, c, r) } else { run_in_process(s) }
    })?;
    let _ = std::fs::remove_dir_all(&work);
    progress.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let complete = !stop.load(Ordering::Relaxed) && samples.len() as u64 == total;
    let sums = summarise(&conds, &samples);
    write_runs(&dir.path().join("runs.csv"), &conds, &samples)?;
    write_conditions(&dir.path().join("conditions.csv"), &conds, &sums)?;
    let doc = json!({
        "format": 1,
        "complete": complete,
        "scenario": loaded.base.name,
        "origin": loaded.origin,
        "engine": engine,
        "runs_per_condition": args.runs,
        "finished_runs": samples.len(),
        "base_seed": base_seed,
        "jobs": jobs,
        "wall_s": wall,
        "sweeps": sweeps.iter().map(|s| json!({ "key": s.key, "values": s.values })).collect::<Vec<_>>(),
        "conditions": sums,
    });
    write_json(&dir.path().join("conditions.json"), &doc)?;
    if !sums.is_empty() {
        if let Err(e) = plot_curves(&dir.path().join("arrival_curves.png"), &sums) {
            tracing::warn!("arrival_curves.png not drawn: {e}");
        }
        if let Err(e) = plot_histograms(&dir.path().join("arrivals_hist.png"), &sums, &samples, &conds) {
            tracing::warn!("arrivals_hist.png not drawn: {e}");
        }
    }
    let final_dir = dir.commit().context("committing the Monte Carlo folder")?;
    if !args.quiet {
        println!("| condition | runs | arrived (mean, 95 % CI) | median | min..max | contact pairs |");
        println!("|---|---:|---:|---:|---:|---:|");
        for s in &sums {
            let a = &s.arrived;
            println!(
                "| {} | {} | {:.2} [{:.2}, {:.2}] | {} | {}..{} | {:.1} |",
                s.condition, s.runs, a.mean, a.ci95_lo, a.ci95_hi, a.median, a.min, a.max, s.contact_pairs.mean
            );
        }
        println!(
            "{} runs in {wall:.2} s ({:.0} runs/s); wrote {}{}",
            samples.len(),
            samples.len() as f64 / wall.max(1e-9),
            final_dir.display(),
            if complete { "" } else { " (incomplete: interrupted)" }
        );
    }
    Ok(if complete { ExitCode::SUCCESS } else { ExitCode::from(130) })
}
