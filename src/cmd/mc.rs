//! `swarm mc`: Monte Carlo over seeds and sweeps.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Instant;

use anyhow::{Context, Result};
use serde_json::json;

use crate::cli::{McAction, McArgs, McMergeArgs, TableFormat};
use crate::errors::bad_input;
use mc::processes::{ProcessRunner, ProcessSettings};
use mc::report::{
    Comparison, ConditionSummary, compare, comparison_tables, plot_curves, plot_histograms, summarise,
    write_command_ages, write_comparisons, write_conditions, write_runs,
};
use mc::shard::{SHARD_FORMAT, Shard, ShardFile, StoredCondition, StudyIdentity};
use mc::{AGENT_KEY, AgentPrograms, Condition, Sample, conditions, parse_sweep, run_all, run_all_with, run_in_process};
use outputs::table::Table;
use outputs::{OutputDir, write_json};
use runtime::launcher::AgentCommand;
use runtime::signals;

pub fn run(args: &McArgs) -> Result<ExitCode> {
    match &args.action {
        Some(McAction::Merge(m)) => return merge(m),
        Some(McAction::Status(s)) => return super::submit::status(s),
        None => {}
    }
    super::submit::check_flags(args)?;
    let stop = signals::flag();
    signals::write_after_first_signal();
    if args.runs == 0 {
        return Err(bad_input("--runs 0: expected at least one run per condition"));
    }
    if args.jobs == Some(0) {
        return Err(bad_input("--jobs 0: expected at least one job"));
    }
    let agents = AgentPrograms::parse(&args.agent_command, &args.agent)?;
    let sweeps = args.sweep.iter().map(|s| parse_sweep(s)).collect::<Result<Vec<_>>>()?;
    let processes = check_agents(args, &agents, &sweeps)?;
    if args.realtime.is_some() && !processes {
        return Err(bad_input("--realtime: only with --processes (the in-process engine is lockstep)"));
    }
    let process_flags = [
        ("--cold", args.cold),
        ("--agents-per-process", args.agents_per_process > 1),
        ("--no-fork-server", args.no_fork_server),
    ];
    if let Some((flag, _)) = process_flags.iter().find(|(_, given)| *given && !processes) {
        return Err(bad_input(format!(
            "{flag}: only with --processes (or an --agent-command): the in-process engine starts no agent process"
        )));
    }
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?.unwrap_or(Shard::WHOLE);
    let run_ids = shard.runs(args.runs);
    if run_ids.is_empty() {
        return Err(bad_input(format!(
            "--shard {shard} with --runs {}: this shard has no run; expected at most {} shards",
            args.runs, args.runs
        )));
    }
    let loaded = runner::scenario_source::load(&args.scenario.request())?;
    check_realtime_flags(args, &loaded, &sweeps, processes)?;
    let conds = conditions(&loaded.runs, &sweeps, &agents)?;
    let programs = agent_programs(&conds, args.agents_per_process)?;
    let base_seed = loaded.base.seed;
    if let Some(to) = args.submit {
        return super::submit::submit(args, to, &loaded.base.name, base_seed);
    }
    // Real processes run one study at a time by default: each run already uses every core.
    let jobs = if processes {
        args.jobs.unwrap_or(1)
    } else {
        args.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1))
    };
    let default_name = if shard.is_whole() {
        format!("mc-{}-{}", loaded.base.name, base_seed)
    } else {
        format!("mc-{}-{}-shard-{}-of-{}", loaded.base.name, base_seed, shard.index, shard.count)
    };
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("out").join(default_name));
    let dir = OutputDir::prepare(&out)?;
    let total = conds.len() as u64 * run_ids.len() as u64;
    let progress = progress_bar(total, args.quiet);
    let engine = match (processes, args.realtime) {
        (false, _) => "in-process",
        (true, None) if conds.iter().any(|c| c.realtime.is_some()) => "realtime sweep",
        (true, None) => "lockstep",
        (true, Some(_)) => "realtime",
    };
    if !args.quiet {
        let slice =
            if shard.is_whole() { String::new() } else { format!(", shard {shard}: {} of them", run_ids.len()) };
        tracing::info!(
            "{} × {}{slice} ({engine}, {}) from seed {base_seed}",
            model::text::count(conds.len() as u64, "condition"),
            model::text::count(args.runs, "run"),
            model::text::count(jobs as u64, "job")
        );
    }
    let started = Instant::now();
    let settings = ProcessSettings {
        realtime: args.realtime,
        cold: args.cold,
        deadline: std::time::Duration::from_millis(args.deadline_ms),
        work: dir.path().join("samples"),
        agents_per_process: args.agents_per_process,
        fork_servers: !args.no_fork_server,
        times: None,
    };
    let samples = if processes {
        run_all_with(&conds, &run_ids, base_seed, jobs, stop, &progress, &|| {
            Box::new(ProcessRunner::new(&conds, &programs, &settings))
        })?
    } else {
        run_all(&conds, &run_ids, base_seed, jobs, stop, &progress, &|s, _, _| run_in_process(s))?
    };
    let _ = std::fs::remove_dir_all(&settings.work);
    progress.finish_and_clear();
    let study = study_identity(args, &loaded, engine, &sweeps, &conds)?;
    let ran = Ran {
        complete: !stop.load(Ordering::Relaxed) && samples.len() as u64 == total,
        jobs,
        wall_s: started.elapsed().as_secs_f64(),
        shard: (!shard.is_whole()).then_some(shard),
        table: args.table,
    };
    let sums = write_study(dir.path(), &study, &conds, &samples, &ran)?;
    let finished = samples.len();
    if !shard.is_whole() {
        let file = ShardFile {
            format: SHARD_FORMAT,
            build: runtime::build_info::build_string(),
            identity: study,
            shard,
            complete: ran.complete,
            jobs,
            wall_s: ran.wall_s,
            samples,
        };
        file.write(dir.path())?;
    }
    let final_dir = dir.commit().context("committing the Monte Carlo folder")?;
    if !args.quiet {
        print_table(&sums, finished, &ran, &final_dir);
    }
    let failed = say_failures(&conds, &sums.0);
    if !ran.complete {
        return Ok(crate::errors::Exit::Interrupted.into());
    }
    let strict = args.strict || conds.iter().any(|c| c.scenario.faults.strict);
    if strict && failed > 0 {
        tracing::error!(
            "--strict: {failed} run{} had agent failures (runs.csv's failed_mrvs column says which MRVs); exit status {}",
            if failed == 1 { "" } else { "s" },
            super::run::STRICT_EXIT.code()
        );
        return Ok(super::run::STRICT_EXIT.into());
    }
    Ok(ExitCode::SUCCESS)
}

/// One line per condition whose runs had agent failures, naming their seeds (a warning: shown
/// under `-q` too); how many runs had one.
fn say_failures(conds: &[Condition], sums: &[ConditionSummary]) -> usize {
    let mut failed = 0;
    for s in sums {
        if s.failed_seeds.is_empty() {
            continue;
        }
        failed += s.failed_seeds.len();
        let program = conds.iter().find(|c| c.label == s.condition).map(|c| c.program()).unwrap_or_default();
        let seeds: Vec<String> = s.failed_seeds.iter().take(20).map(u64::to_string).collect();
        let more =
            if s.failed_seeds.len() > 20 { format!(" and {} more", s.failed_seeds.len() - 20) } else { String::new() };
        tracing::warn!(
            "{} of {} runs of `{}` ({program}) had agent failures: seed{} {}{more}; see runs.csv",
            s.failed_seeds.len(),
            s.runs,
            s.condition,
            if s.failed_seeds.len() == 1 { "" } else { "s" },
            seeds.join(", ")
        );
    }
    failed
}

/// Every `--agent-command` and `--agent` names a program here, and every named agent is
/// swept; whether the study runs real processes (your own agent is a process: the in-process
/// engine runs only the built-in one).
fn check_agents(args: &McArgs, agents: &AgentPrograms, sweeps: &[mc::Sweep]) -> Result<bool> {
    let agent_sweep = sweeps.iter().find(|s| s.key == AGENT_KEY);
    if let Some(name) = agents.named.keys().find(|n| !agent_sweep.is_some_and(|s| s.values.contains(n))) {
        return Err(bad_input(format!(
            "--agent {name}=…: defined but not in --sweep agent=…; add --sweep agent=builtin,{name} to compare it with the built-in agent, or give it as --agent-command"
        )));
    }
    let processes = args.processes || !agents.every.is_empty() || agent_sweep.is_some();
    for (flag, v) in args
        .agent_command
        .iter()
        .map(|v| ("--agent-command", v.as_str()))
        .chain(agents.named.values().map(|v| ("--agent", v.as_str())))
    {
        let c = AgentCommand::parse(v).map_err(|e| bad_input(format!("{flag} {v}: {e}")))?;
        c.check_program().map_err(|e| {
            let shard = if args.shard.is_some() {
                " on this machine (with --shard, every machine that runs a shard needs the program at the same path)"
            } else {
                ""
            };
            bad_input(format!("{flag} {v}: {e}{shard}"))
        })?;
    }
    Ok(processes)
}

/// `--realtime` and `--sweep realtime=…` ask for processes, exclude each other, and give each
/// run a tick it can keep.
fn check_realtime_flags(
    args: &McArgs,
    loaded: &runner::scenario_source::Loaded,
    sweeps: &[mc::Sweep],
    processes: bool,
) -> Result<()> {
    if let Some(r) = args.realtime {
        for (_, s) in &loaded.runs {
            super::common::check_realtime(&format!("--realtime {r}"), r, s.dt)?;
        }
    }
    if let Some(sw) = sweeps.iter().find(|s| s.key == mc::REALTIME_KEY) {
        let flag = format!("--sweep realtime={}", sw.values.join(","));
        if !processes {
            return Err(bad_input(format!("{flag}: only with --processes (the in-process engine is lockstep)")));
        }
        if args.realtime.is_some() {
            return Err(bad_input(format!(
                "{flag}: --realtime sets one speed-up for every condition; use one of the two"
            )));
        }
    }
    Ok(())
}

/// Each condition's `--agent-command`s, checked against its MRVs, and its real-time tick;
/// `--agents-per-process` above 1 refuses a condition that draws crashes or hangs (a fault of
/// one agent would take all of its process's MRVs).
fn agent_programs(conds: &[Condition], per_process: u32) -> Result<Vec<Vec<AgentCommand>>> {
    let mut programs: Vec<Vec<AgentCommand>> = Vec::with_capacity(conds.len());
    for c in conds {
        let f = &c.scenario.faults;
        if per_process > 1 && (f.crash_fraction > 0.0 || f.hang_fraction > 0.0) {
            let key = if f.crash_fraction > 0.0 { "faults.crash_fraction" } else { "faults.hang_fraction" };
            return Err(bad_input(format!(
                "--agents-per-process {per_process}: condition `{}` draws crashes or hangs of single agents ({key} > 0), which would take all the MRVs of a process; use one process per MRV",
                c.label
            )));
        }
        if let Some(r) = c.realtime {
            let text = c.keys.iter().find(|(k, _)| k == mc::REALTIME_KEY).map_or(String::new(), |(_, v)| v.clone());
            super::common::check_realtime(&format!("--sweep realtime={text}"), r, c.scenario.dt)?;
        }
        let n = model::InitialConditions::generate(&c.scenario).mrvs.len() as u32;
        let mut these = Vec::new();
        for v in &c.agent_commands {
            let cmd = AgentCommand::parse(v).map_err(|e| bad_input(format!("--agent-command {v}: {e}")))?;
            if let Some((_, b)) = cmd.ids
                && b >= n
            {
                return Err(bad_input(format!(
                    "--agent-command {v}: agent {b} does not exist in condition `{}` (MRVs 0..{})",
                    c.label,
                    n.saturating_sub(1)
                )));
            }
            these.push(cmd);
        }
        programs.push(these);
    }
    Ok(programs)
}

/// The runs' progress on stderr (hidden under `--quiet`).
fn progress_bar(total: u64, quiet: bool) -> indicatif::ProgressBar {
    let progress = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(total) };
    progress.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs  {elapsed_precise} elapsed, ETA {eta_precise}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    progress
}

/// What makes two studies (or shards) the same study: `conditions.json`'s identity.
fn study_identity(
    args: &McArgs,
    loaded: &runner::scenario_source::Loaded,
    engine: &str,
    sweeps: &[mc::Sweep],
    conds: &[Condition],
) -> Result<StudyIdentity> {
    Ok(StudyIdentity {
        scenario: loaded.base.name.clone(),
        origin: loaded.origin.clone(),
        engine: engine.to_string(),
        runs_per_condition: args.runs,
        base_seed: loaded.base.seed,
        sweeps: sweeps.iter().map(|s| (s.key.clone(), s.values.clone())).collect(),
        conditions: conds
            .iter()
            .map(|c| {
                Ok(StoredCondition {
                    label: c.label.clone(),
                    keys: c.keys.clone(),
                    scenario_toml: model::scenario::to_toml(&c.scenario)?,
                    agent_commands: c.agent_commands.clone(),
                })
            })
            .collect::<Result<_>>()?,
    })
}

/// How a study (or one shard, or the merge of all) was run: the fields of `conditions.json`
/// that are not results.
struct Ran {
    complete: bool,
    jobs: usize,
    wall_s: f64,
    /// `Some` for the folder of one shard.
    shard: Option<Shard>,
    /// `--table`: the format of the comparison tables for a paper.
    table: TableFormat,
}

/// Writes `runs.csv`, `conditions.csv`, `conditions.json` and the figures of `samples`: the same
/// code for a whole run, a shard and a merge, so a merge writes the bytes the whole run would.
fn write_study(
    dir: &std::path::Path,
    study: &StudyIdentity,
    conds: &[Condition],
    samples: &[Sample],
    ran: &Ran,
) -> Result<(Vec<ConditionSummary>, Vec<Comparison>)> {
    let sums = summarise(conds, samples);
    let comparisons = compare(conds, samples);
    write_runs(&dir.join("runs.csv"), conds, samples)?;
    write_comparisons(&dir.join("comparisons.csv"), &comparisons)?;
    if !comparisons.is_empty() {
        let (file, latex) = match ran.table {
            TableFormat::Markdown => ("comparisons.md", false),
            TableFormat::Latex => ("comparisons.tex", true),
        };
        outputs::files::write_whole(&dir.join(file), comparison_tables(&comparisons, latex).as_bytes())?;
    }
    write_conditions(&dir.join("conditions.csv"), conds, &sums)?;
    write_command_ages(&dir.join("command_ages.csv"), conds, &sums)?;
    let mut doc = json!({
        "format": 1,
        "complete": ran.complete,
        "scenario": study.scenario,
        "origin": study.origin,
        "engine": study.engine,
        "runs_per_condition": study.runs_per_condition,
        "finished_runs": samples.len(),
        "base_seed": study.base_seed,
        "jobs": ran.jobs,
        "wall_s": ran.wall_s,
        "sweeps": study.sweeps.iter().map(|(key, values)| json!({ "key": key, "values": values })).collect::<Vec<_>>(),
        "conditions": sums,
        "comparisons": comparisons,
    });
    if let Some(shard) = ran.shard {
        doc["shard"] = json!({ "index": shard.index, "count": shard.count });
    }
    write_json(&dir.join("conditions.json"), &doc)?;
    if !sums.is_empty() {
        if let Err(e) = plot_curves(&dir.join("arrival_curves.png"), &sums) {
            tracing::warn!("arrival_curves.png not drawn: {e}");
        }
        if let Err(e) = plot_histograms(&dir.join("arrivals_hist.png"), &sums, samples, conds) {
            tracing::warn!("arrivals_hist.png not drawn: {e}");
        }
    }
    Ok((sums, comparisons))
}

fn print_table(
    (sums, comparisons): &(Vec<ConditionSummary>, Vec<Comparison>),
    runs: usize,
    ran: &Ran,
    dir: &std::path::Path,
) {
    let timed = sums.iter().any(|s| s.command_age.is_some());
    let mut t = Table::new("condition").rights([
        "runs",
        "arrived (mean, 95 % CI)",
        "median",
        "min..max",
        "contact pairs",
        "agent failures",
    ]);
    if timed {
        t = t.rights(["command age mean / p99 (ticks)", "miss rate"]);
    }
    for s in sums {
        let a = &s.arrived;
        let mut cells = vec![
            s.condition.clone(),
            s.runs.to_string(),
            format!("{:.2} [{:.2}, {:.2}]", a.mean, a.ci95_lo, a.ci95_hi),
            a.median.to_string(),
            format!("{}..{}", a.min, a.max),
            format!("{:.1}", s.contact_pairs.mean),
            match s.failed_seeds.len() {
                0 => "none".to_string(),
                n => model::text::count(n as u64, "run"),
            },
        ];
        match (&s.command_age, timed) {
            (Some(g), _) => {
                cells.extend([format!("{:.2} / {}", g.mean, g.p99), format!("{:.2} %", 100.0 * g.miss_rate)])
            }
            (None, true) => cells.extend(["–".to_string(), "–".to_string()]),
            (None, false) => {}
        }
        t.row(cells);
    }
    print!("{t}");
    let arrived: Vec<&Comparison> = comparisons.iter().filter(|c| c.metric == "arrived").collect();
    if !arrived.is_empty() {
        let mut t = Table::new("paired on the seeds: b − a").rights([
            "pairs",
            "arrived, mean difference [95 % CI, paired t]",
            "Wilcoxon p",
        ]);
        for c in arrived {
            let ci = match (c.ci95_lo, c.ci95_hi) {
                (Some(lo), Some(hi)) => format!("[{lo:+.2}, {hi:+.2}]"),
                _ => "[–]".into(),
            };
            t.row([
                format!("{}: {} − {}", c.key, c.b_value, c.a_value),
                c.pairs.to_string(),
                format!("{:+.2} {ci}", c.mean_difference),
                c.wilcoxon_p.map_or("–".to_string(), |p| format!("{p:.3}")),
            ]);
        }
        print!("\n{t}");
        let file = if ran.table == TableFormat::Latex { "comparisons.tex" } else { "comparisons.md" };
        println!("every metric of runs.csv, paired the same way: comparisons.csv and {file}");
    }
    println!(
        "{runs} runs in {:.2} s ({:.2} runs/s); wrote {}{}",
        ran.wall_s,
        runs as f64 / ran.wall_s.max(1e-9),
        dir.display(),
        if ran.complete { "" } else { " (incomplete: interrupted)" }
    );
}

/// `swarm mc merge DIR…`: every shard of one study into the folder of the unsharded run.
fn merge(args: &McMergeArgs) -> Result<ExitCode> {
    // A submission's folder stands for every shard of it, and for its `--out`.
    let mut dirs = Vec::new();
    let mut submitted_out = None;
    for d in &args.dirs {
        match super::submit::submission_folder(d).filter(|s| same_path(s, d)) {
            Some(sub) => {
                let sub = sub.canonicalize().unwrap_or(sub);
                dirs.extend(mc::cluster::finished_shards(&sub)?);
                submitted_out.get_or_insert(mc::cluster::Submission::read(&sub)?.out);
            }
            None => dirs.push(d.clone()),
        }
    }
    let merged = mc::shard::merge(&dirs)?;
    if merged.builds.len() > 1 {
        tracing::warn!(
            "the shards were run by {} builds ({}); their results are merged as they are",
            merged.builds.len(),
            merged.builds.join(", ")
        );
    }
    let id = &merged.identity;
    let out = args
        .out
        .clone()
        .or(submitted_out)
        .unwrap_or_else(|| PathBuf::from("out").join(format!("mc-{}-{}", id.scenario, id.base_seed)));
    if dirs.iter().chain(&args.dirs).any(|d| same_path(d, &out)) {
        return Err(bad_input(format!(
            "--out {}: is one of the shard folders; expected another folder",
            out.display()
        )));
    }
    let dir = OutputDir::prepare(&out)?;
    let ran = Ran { complete: true, jobs: merged.jobs, wall_s: merged.wall_s, shard: None, table: args.table };
    let sums = write_study(dir.path(), id, &merged.conditions, &merged.samples, &ran)?;
    let final_dir = dir.commit().context("committing the merged Monte Carlo folder")?;
    if !args.quiet {
        print_table(&sums, merged.samples.len(), &ran, &final_dir);
        println!("merged {} shards", merged.shard_count);
    }
    Ok(ExitCode::SUCCESS)
}

fn same_path(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}
