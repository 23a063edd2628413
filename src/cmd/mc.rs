//! `swarm mc`: Monte Carlo over seeds and sweeps.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::Instant;

use anyhow::{Context, Result};

use crate::cli::{McAction, McArgs, McMergeArgs};
use crate::errors::bad_input;
use base::signals;
use mc::folder::{Ran, study_identity, study_table, write_study};
use mc::processes::{ProcessRunner, ProcessSettings};
use mc::report::ConditionSummary;
use mc::shard::{SHARD_FORMAT, Shard, ShardFile};
use mc::{AGENT_KEY, AgentPrograms, Condition, conditions, parse_sweep, run_all, run_all_with, run_in_process};
use outputs::OutputDir;
use runtime::launcher::AgentCommand;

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
    let engine = mc::study_engine(processes, args.realtime, &conds);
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
    let study = study_identity(&loaded, &engine, args.runs, &sweeps, &conds)?;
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
            build: base::build_info::build_string(),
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
        print!("{}", study_table(&sums, finished, &ran, &final_dir));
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
        print!("{}", study_table(&sums, merged.samples.len(), &ran, &final_dir));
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
