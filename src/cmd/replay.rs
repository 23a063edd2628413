//! `swarm replay RUN`: the recorded real-time run again, in lockstep, under its schedule; then
//! the replay's files compared with the run's.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};
use clap::Parser;

use crate::cli::{Cli, Command, OnDivergence, ReplayArgs, RunArgs};
use crate::errors::{Exit, bad_input};
use runner::replay::{REPRODUCED, ReplayRequest, differences};
use runtime::schedule::{FILE_NAME, Schedule};

pub fn run(args: &ReplayArgs) -> Result<ExitCode> {
    let source = std::path::absolute(&args.folder).with_context(|| format!("{}", args.folder.display()))?;
    if !source.is_dir() {
        return Err(bad_input(format!("{}: not a run folder", args.folder.display())));
    }
    let (first, variants) = schedules(&source)?;
    let schedule = Schedule::read(&first).map_err(|e| bad_input(e.to_string()))?;
    // Every variant's schedule read, bounded and of this folder's run before anything starts.
    let probe =
        ReplayRequest { source: source.clone(), until: None, stop_on_divergence: false, diverged: Default::default() };
    for v in &variants {
        let s = probe.schedule(v.as_deref())?;
        probe.check_belongs(v.as_deref(), &s)?;
    }
    let mut run = recorded_run(&first, &schedule)?;
    let out = match &args.out {
        Some(o) => std::path::absolute(o).with_context(|| format!("--out {}", o.display()))?,
        None => {
            let name = source.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
            source.with_file_name(format!("{name}-replay"))
        }
    };
    refuse_out_in_recording(&out, &source)?;
    consent(args, &run, &first)?;
    run.realtime = None;
    // The replay's exit status says whether it reproduced the run, not the run's own failures.
    run.strict = false;
    run.run = args.run.clone();
    if let Some(ms) = args.deadline_ms {
        run.deadline_ms = ms;
    }
    run.output.out = Some(out);
    run.output.quiet = args.quiet;
    run.output.foxglove = None;
    run.output.ros2 = None;
    // What-if: a program given here that the recording did not have (one given again is consent).
    let what_if = args.agent_command.iter().any(|v| !run.agent_command.contains(v))
        || args.controller.iter().any(|v| !run.controller.contains(v));
    run.agent_command.extend(args.agent_command.iter().cloned());
    run.controller.extend(args.controller.iter().cloned());
    if schedule.cwd.is_dir() && std::env::current_dir().ok().as_deref() != Some(schedule.cwd.as_path()) {
        std::env::set_current_dir(&schedule.cwd)
            .with_context(|| format!("changing to the recorded run's directory {}", schedule.cwd.display()))?;
        if !args.quiet {
            tracing::info!(
                "replay: in {}, where the run was started (its relative paths are read from there)",
                schedule.cwd.display()
            );
        }
    }
    let request = ReplayRequest {
        source: source.clone(),
        until: args.until,
        stop_on_divergence: args.on_divergence == OnDivergence::Stop,
        diverged: Arc::new(AtomicBool::new(false)),
    };
    let diverged = request.diverged.clone();
    let (code, out_dir) =
        super::run::run_with(&run, true, (schedule.argv.clone(), schedule.cwd.clone()), Some(request))?;
    if diverged.load(Ordering::Relaxed) && args.on_divergence == OnDivergence::Stop {
        tracing::error!(
            "replay: stopped at the first tick whose answer differs (--on-divergence stop); the folder {} ends there; exit status {}",
            out_dir.display(),
            Exit::AgentFailed.code()
        );
        return Ok(Exit::AgentFailed.into());
    }
    // Interrupted (Ctrl-C, or Ctrl-C at `--until`): the folder ends early, nothing to compare.
    if code != ExitCode::SUCCESS && code != ExitCode::from(Exit::AgentFailed.code()) {
        return Ok(code);
    }
    let mut differ = false;
    for v in &variants {
        let (rec, rep) = match v {
            Some(v) => (source.join(v), out_dir.join(v)),
            None => (source.clone(), out_dir.clone()),
        };
        let d = differences(&rec, &rep)?;
        let name = v.as_deref().map(|v| format!(" ({v})")).unwrap_or_default();
        if d.is_empty() {
            if !args.quiet {
                println!(
                    "replay{name}: {} and summary.json's result equal the recorded run's, byte for byte",
                    REPRODUCED.join(", ")
                );
            }
        } else {
            differ = true;
            let why = if what_if {
                "the changed agents' doing"
            } else {
                "see the lines above for the first agent whose answer differs"
            };
            println!("replay{name}: differs from the recorded run in {} ({why})", d.join(", "));
        }
    }
    if (differ || diverged.load(Ordering::Relaxed)) && !what_if {
        tracing::error!(
            "replay: not the recorded run; exit status {} (docs/replay.md: what a replay cannot reproduce)",
            Exit::AgentFailed.code()
        );
        return Ok(Exit::AgentFailed.into());
    }
    // `faults.strict` in the scenario: the recorded run's failures, replayed, are not the replay's.
    if code == ExitCode::from(Exit::AgentFailed.code()) { Ok(ExitCode::SUCCESS) } else { Ok(code) }
}

/// A replay never writes into the recording it replays: `--out` may be neither the recorded
/// folder nor inside it (a replay there would overwrite the run and then compare it with
/// itself), nor hold it.
fn refuse_out_in_recording(out: &Path, source: &Path) -> Result<()> {
    let real = |p: &Path| -> PathBuf {
        // The nearest existing ancestor resolved (symbolic links too), the rest as given.
        let mut head = p.to_path_buf();
        let mut tail = Vec::new();
        while !head.exists() {
            match (head.file_name().map(|n| n.to_os_string()), head.parent()) {
                (Some(name), Some(parent)) => {
                    tail.push(name);
                    head = parent.to_path_buf();
                }
                _ => break,
            }
        }
        let mut full = head.canonicalize().unwrap_or(head);
        full.extend(tail.iter().rev());
        full
    };
    let (out, source) = (real(out), real(source));
    if out.starts_with(&source) || source.starts_with(&out) {
        return Err(bad_input(format!(
            "--out {}: is the recorded run {} or in it (or holds it); a replay writes a folder of its own, never into the recording",
            out.display(),
            source.display()
        )));
    }
    Ok(())
}

/// The programs a recording would start run only with consent: each `--agent-command` and
/// `--controller` of the recorded command line must be given again on this one (the same
/// value, or a flag of these covering every MRV it covers: a what-if), or
/// `--trust-recorded-programs` given. A recording is a stranger's input: replaying a run
/// someone sent must not start their programs unasked.
fn consent(args: &ReplayArgs, run: &RunArgs, path: &Path) -> Result<()> {
    if args.trust_recorded_programs {
        return Ok(());
    }
    let ids_of = |v: &str| runtime::launcher::AgentCommand::parse(v).ok().map(|c| c.ids);
    let given: Vec<Option<(u32, u32)>> =
        args.agent_command.iter().chain(&args.controller).filter_map(|v| ids_of(v)).collect();
    let covered = |ids: Option<(u32, u32)>| {
        given.iter().any(|g| match (g, ids) {
            (None, _) => true,
            (Some((a, b)), Some((c, d))) => *a <= c && d <= *b,
            (Some(_), None) => false,
        })
    };
    let mut unasked = Vec::new();
    for (flag, recorded, again) in [
        ("--agent-command", &run.agent_command, &args.agent_command),
        ("--controller", &run.controller, &args.controller),
    ] {
        for v in recorded.iter().filter(|v| !again.contains(v)) {
            if !ids_of(v).is_some_and(covered) {
                unasked.push(format!("{flag} {}", printable_arg(v)));
            }
        }
    }
    if unasked.is_empty() {
        return Ok(());
    }
    Err(bad_input(format!(
        "{}: the recorded run started these programs, which a replay would start again: {}; give each again on this command line to run it, replace it (--agent-command, --controller), or pass --trust-recorded-programs",
        path.display(),
        unasked.join(", ")
    )))
}

/// A recorded value as a line may quote it: shell-quoted, its control characters escaped.
fn printable_arg(v: &str) -> String {
    let quoted = shlex::try_quote(v).map(|q| q.into_owned()).unwrap_or_else(|_| v.to_string());
    runtime::launcher::printable(&quoted).into_owned()
}

/// The first schedule of the run folder and the variants that have one (`None`: the folder is
/// one run itself).
fn schedules(source: &Path) -> Result<(PathBuf, Vec<Option<String>>)> {
    let own = source.join(FILE_NAME);
    if own.is_file() {
        return Ok((own, vec![None]));
    }
    let mut found: Vec<(String, PathBuf)> = std::fs::read_dir(source)
        .with_context(|| format!("reading {}", source.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.join(FILE_NAME).is_file())
        .map(|p| (p.file_name().unwrap_or_default().to_string_lossy().into_owned(), p.join(FILE_NAME)))
        .collect();
    found.sort();
    match found.first() {
        Some((_, p)) => Ok((p.clone(), found.iter().map(|(v, _)| Some(v.clone())).collect())),
        None => Err(bad_input(format!(
            "{}: no {FILE_NAME} in it or its variant folders; only a real-time run records its schedule (`swarm run --realtime S`); a lockstep run is reproduced by running it again",
            source.display()
        ))),
    }
}

/// The recorded `swarm run` command line, parsed again; a run this build cannot replay is
/// refused naming why.
fn recorded_run(path: &Path, s: &Schedule) -> Result<RunArgs> {
    let argv = std::iter::once("swarm".to_string()).chain(s.argv.iter().cloned());
    let cli = Cli::try_parse_from(argv).map_err(|e| {
        bad_input(format!(
            "{}: its recorded command line `swarm {}` does not parse with this build: {}",
            path.display(),
            s.argv.join(" "),
            e.to_string().lines().next().unwrap_or_default()
        ))
    })?;
    let Command::Run(run) = cli.command else {
        return Err(bad_input(format!(
            "{}: recorded by `swarm {}`; only `swarm run` runs are replayed (a world with agents started by hand cannot be started again)",
            path.display(),
            s.argv.first().map(String::as_str).unwrap_or_default()
        )));
    };
    if !run.remote_agents.is_empty() || !run.ros2_control.is_empty() {
        return Err(bad_input(format!(
            "{}: the run had agents the world did not start (--remote-agents, --ros2-control); a replay starts every agent itself, and what a bridge host did is not recorded",
            path.display()
        )));
    }
    Ok(run)
}
