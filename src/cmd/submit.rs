//! `swarm mc … --submit slurm|parallel` and `swarm mc status`: a study cut into shards for a
//! scheduler, and where its shards stand. The scripts and the states are `mc::cluster`'s; this
//! file asks `sbatch`, `squeue` and `parallel`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use anyhow::{Context, Result};

use crate::cli::{McArgs, McStatusArgs, ScenarioArgs};
use crate::errors::bad_input;
use mc::cluster::{
    MERGE_SCRIPT, PARALLEL_SCRIPT, Queued, SHARD_SCRIPT, SUBMISSION_FORMAT, Scheduler, SlurmFlags, Submission,
};
use mc::folder::TableFormat;

/// Refuses the submission flags without `--submit`, and those of the other scheduler.
pub fn check_flags(args: &McArgs) -> Result<()> {
    let slurm_only = [
        ("--partition", args.partition.is_some()),
        ("--time", args.time.is_some()),
        ("--sbatch-arg", !args.sbatch_arg.is_empty()),
    ];
    let submit_only = [
        ("--shards", args.shards.is_some()),
        ("--cpus-per-task", args.cpus_per_task.is_some()),
        ("--hosts", args.hosts.is_some()),
        ("--dry-run", args.dry_run),
    ];
    let Some(to) = args.submit else {
        if let Some((flag, _)) = slurm_only.iter().chain(&submit_only).find(|(_, given)| *given) {
            return Err(bad_input(format!("{flag}: only with --submit slurm|parallel")));
        }
        return Ok(());
    };
    if args.shard.is_some() {
        return Err(bad_input(
            "--shard with --submit: the submission gives every task its own shard; drop --shard and say --shards N",
        ));
    }
    if args.shards.is_none() {
        return Err(bad_input(format!(
            "--submit {}: expected --shards N (how many shards the study is cut into)",
            to.name()
        )));
    }
    match to {
        Scheduler::Slurm if args.hosts.is_some() => {
            return Err(bad_input("--hosts: only with --submit parallel (Slurm picks the nodes)"));
        }
        Scheduler::Parallel => {
            if let Some((flag, _)) = slurm_only.iter().find(|(_, given)| *given) {
                return Err(bad_input(format!("{flag}: only with --submit slurm")));
            }
        }
        Scheduler::Slurm => {}
    }
    let words = [("--partition", args.partition.as_deref()), ("--time", args.time.as_deref())];
    for (flag, v) in words {
        if let Some(v) = v
            && (v.is_empty() || v.chars().any(|c| c.is_whitespace() || c.is_control()))
        {
            return Err(bad_input(format!("{flag} {v:?}: expected one word without spaces")));
        }
    }
    for v in &args.sbatch_arg {
        if !v.starts_with('-') || v.chars().any(|c| c.is_whitespace() || c.is_control()) {
            return Err(bad_input(format!(
                "--sbatch-arg {v:?}: expected one sbatch flag without spaces, such as --sbatch-arg=--mail-type=END"
            )));
        }
    }
    Ok(())
}

/// The study's own flags, for each shard to run it again: everything but where it runs
/// (`--shard`, `--jobs`, `--out`, `--quiet`) and the submission's flags. Every field is named,
/// so that a new flag of `swarm mc` cannot be left out of the shards without a compile error.
pub fn study_flags(args: &McArgs) -> Vec<String> {
    let McArgs {
        action: _,
        scenario,
        runs,
        sweep,
        jobs: _,
        out: _,
        shard: _,
        processes,
        agent_command,
        agent,
        realtime,
        cold,
        deadline_ms,
        agents_per_process,
        no_fork_server,
        strict,
        table,
        submit: _,
        shards: _,
        cpus_per_task: _,
        partition: _,
        time: _,
        sbatch_arg: _,
        hosts: _,
        dry_run: _,
        quiet: _,
    } = args;
    let ScenarioArgs { scenario, seed, set, noise, initial, variant } = scenario;
    let mut f = Vec::new();
    // The scenario first: after `--` every later word (the shard's own flags) would be one too.
    // A file whose name a flag or a subcommand could take is named by its path.
    if let Some(s) = scenario {
        let ambiguous = s.starts_with('-') || ["merge", "status", "help"].contains(&s.as_str());
        f.push(if ambiguous && Path::new(s).is_relative() { format!("./{s}") } else { s.clone() });
    }
    let mut flag = |name: &str, value: String| f.push(format!("--{name}={value}"));
    if let Some(s) = seed {
        flag("seed", s.to_string());
    }
    for s in set {
        flag("set", s.clone());
    }
    if let Some(n) = noise {
        flag("noise", if *n == crate::cli::OnOff::On { "on" } else { "off" }.into());
    }
    if let Some(p) = initial {
        flag("initial", p.display().to_string());
    }
    if let Some(v) = variant {
        flag("variant", v.clone());
    }
    flag("runs", runs.to_string());
    for s in sweep {
        flag("sweep", s.clone());
    }
    for a in agent_command {
        flag("agent-command", a.clone());
    }
    for a in agent {
        flag("agent", a.clone());
    }
    if let Some(r) = realtime {
        flag("realtime", r.to_string());
    }
    if *deadline_ms != 30_000 {
        flag("deadline-ms", deadline_ms.to_string());
    }
    if *agents_per_process != 1 {
        flag("agents-per-process", agents_per_process.to_string());
    }
    if *table == TableFormat::Latex {
        flag("table", "latex".into());
    }
    let switches =
        [("--processes", *processes), ("--cold", *cold), ("--no-fork-server", *no_fork_server), ("--strict", *strict)];
    f.extend(switches.iter().filter(|(_, on)| *on).map(|(s, _)| s.to_string()));
    f
}

/// Writes the submission folder of a checked study and hands it to its scheduler `to`.
pub fn submit(args: &McArgs, to: Scheduler, study_name: &str, base_seed: u64) -> Result<ExitCode> {
    let shards = args.shards.unwrap_or(1);
    if shards > args.runs {
        return Err(bad_input(format!(
            "--shards {shards} with --runs {runs}: expected at most {runs} shards (every shard needs a run)",
            runs = args.runs
        )));
    }
    let cwd = std::env::current_dir().context("the current folder")?;
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("out").join(format!("mc-{study_name}-{base_seed}")));
    let out = if out.is_absolute() { out } else { cwd.join(out) };
    let dir = Submission::folder_for(&out);
    if dir.exists() {
        let what = if dir.join(mc::cluster::SUBMISSION_FILE).is_file() {
            format!(
                "holds a submission already; `swarm mc status {}` says where it stands, remove the folder to submit anew",
                dir.display()
            )
        } else {
            "exists and is not a submission folder".to_string()
        };
        return Err(bad_input(format!("--out {}: its shards' folder {} {what}", out.display(), dir.display())));
    }
    if to == Scheduler::Slurm {
        for (what, p) in [("the current folder", &cwd), ("--out", &out)] {
            if !mc::cluster::sbatch_safe(&p.display().to_string()) {
                return Err(bad_input(format!(
                    "--submit slurm: {what} {:?} has a double quote or a control character, which an #SBATCH line cannot carry; expected a plainer path",
                    p.display().to_string()
                )));
            }
        }
    }
    let program = to.program();
    if !args.dry_run && find_on_path(program).is_none() {
        return Err(bad_input(format!(
            "--submit {}: `{program}` is not on PATH{}; --dry-run writes the scripts without submitting them",
            to.name(),
            if to == Scheduler::Slurm {
                " (run it on a Slurm login node)"
            } else {
                " (Debian: apt-get install parallel)"
            }
        )));
    }
    let swarm = std::env::current_exe().context("finding this swarm executable")?;
    let cpus = args.cpus_per_task.or(args.jobs.map(|j| j as u32)).unwrap_or(1);
    let sub = Submission {
        format: SUBMISSION_FORMAT,
        scheduler: to,
        scenario: study_name.to_string(),
        shards,
        cpus_per_task: cpus,
        swarm,
        workdir: cwd.clone(),
        study: study_flags(args),
        out: out.clone(),
        slurm: SlurmFlags {
            partition: args.partition.clone(),
            time: args.time.clone(),
            extra: args.sbatch_arg.clone(),
        },
        hosts: args.hosts.clone(),
        jobs: Vec::new(),
        build: base::build_info::build_string(),
    };
    std::fs::create_dir_all(dir.join("logs")).with_context(|| format!("creating {}", dir.display()))?;
    write_script(&dir.join(SHARD_SCRIPT), &sub.shard_script(&dir))?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as u32;
    match to {
        Scheduler::Slurm => write_script(&dir.join(MERGE_SCRIPT), &sub.merge_script(&dir))?,
        Scheduler::Parallel => {
            write_script(&dir.join(PARALLEL_SCRIPT), &sub.parallel_script(&dir, (cores / cpus).max(1)))?
        }
    }
    sub.write(&dir)?;
    let quiet = args.quiet;
    let say = |s: String| {
        if !quiet {
            println!("{s}");
        }
    };
    if args.dry_run {
        say(format!("wrote the scripts of {shards} shards to {} (--dry-run: nothing submitted)", dir.display()));
        say(format!("submit them with:\n  {}", sub.run_command(&dir, None)));
        return Ok(ExitCode::SUCCESS);
    }
    match to {
        Scheduler::Slurm => submit_slurm(sub, &dir, &cwd, &say),
        Scheduler::Parallel => run_parallel(&dir, &cwd, quiet, &say),
    }
}

fn submit_slurm(mut sub: Submission, dir: &Path, cwd: &Path, say: &dyn Fn(String)) -> Result<ExitCode> {
    let array = match sbatch(cwd, &[], &dir.join(SHARD_SCRIPT)) {
        Ok(id) => id,
        Err(e) => {
            // Nothing was submitted: the folder goes, so the same command can be given again.
            let _ = std::fs::remove_dir_all(dir);
            return Err(e.context("submitting the shards' array job"));
        }
    };
    sub.jobs.push(array.clone());
    sub.write(dir)?;
    let merge = sbatch(cwd, &[format!("--dependency=afterany:{array}")], &dir.join(MERGE_SCRIPT)).with_context(|| {
        format!(
            "the array job {array} is submitted, its merge job is not; submit it with: sbatch --dependency=afterany:{array} {}",
            dir.join(MERGE_SCRIPT).display()
        )
    })?;
    sub.jobs.push(merge.clone());
    sub.write(dir)?;
    say(format!(
        "submitted {} shards of {} as array job {array} and its merge as job {merge} (after every task has ended)",
        sub.shards, sub.scenario
    ));
    say(format!("  scripts, shards and logs: {}", dir.display()));
    say(format!("  the merged study:         {}", sub.out.display()));
    say(format!("  where it stands:          swarm mc status {}", dir.display()));
    Ok(ExitCode::SUCCESS)
}

/// `sbatch --parsable FLAGS SCRIPT` from `cwd`: the job id.
fn sbatch(cwd: &Path, flags: &[String], script: &Path) -> Result<String> {
    let o = Command::new("sbatch")
        .arg("--parsable")
        .args(flags)
        .arg(script)
        .current_dir(cwd)
        .output()
        .context("starting sbatch")?;
    let said = String::from_utf8_lossy(&o.stderr).trim().to_string();
    if !o.status.success() {
        anyhow::bail!("sbatch {} refused ({}): {said}", script.display(), o.status);
    }
    let out = String::from_utf8_lossy(&o.stdout);
    // `--parsable` prints `id` or `id;cluster`.
    let id = out.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        anyhow::bail!("sbatch {}: expected a job id on its output, it printed {:?}", script.display(), out.trim());
    }
    Ok(id)
}

fn run_parallel(dir: &Path, cwd: &Path, quiet: bool, say: &dyn Fn(String)) -> Result<ExitCode> {
    say(format!("running the shards with GNU parallel; scripts, shards and logs: {}", dir.display()));
    let mut bash = Command::new("bash");
    bash.arg(dir.join(PARALLEL_SCRIPT)).current_dir(cwd);
    if quiet {
        // The shards write their logs; what is left on stdout is the merge's table.
        bash.stdout(std::process::Stdio::null());
    }
    let status = bash.status().context("starting bash for parallel.sh")?;
    Ok(ExitCode::from(status.code().map_or(1, |c| c.clamp(0, 255) as u8)))
}

fn write_script(path: &Path, text: &str) -> Result<()> {
    outputs::files::write_whole(path, text.as_bytes())?;
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755))
        .with_context(|| format!("making {} executable", path.display()))
}

fn find_on_path(program: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join(program)).find(|p| p.is_file())
}

/// The submission folder a `swarm mc status`/`merge` argument names: itself, or the
/// `<out>-shards` of a study's `--out`.
pub fn submission_folder(dir: &Path) -> Option<PathBuf> {
    if dir.join(mc::cluster::SUBMISSION_FILE).is_file() {
        return Some(dir.to_path_buf());
    }
    let beside = Submission::folder_for(dir);
    beside.join(mc::cluster::SUBMISSION_FILE).is_file().then_some(beside)
}

/// `swarm mc status DIR`.
pub fn status(args: &McStatusArgs) -> Result<ExitCode> {
    let Some(dir) = submission_folder(&args.dir) else {
        return Err(bad_input(format!(
            "{}: no {} here or in {}; expected the folder that `swarm mc --submit` wrote",
            args.dir.display(),
            mc::cluster::SUBMISSION_FILE,
            Submission::folder_for(&args.dir).display()
        )));
    };
    let dir = dir.canonicalize().unwrap_or(dir);
    let sub = Submission::read(&dir)?;
    let (tasks, merge_job) = queue(&dir, &sub);
    let states = mc::cluster::shard_states(&dir, &sub, &tasks);
    let jobs = match sub.jobs.as_slice() {
        [a, m, ..] => format!(", array job {a}, merge job {m}"),
        [a] => format!(", array job {a}"),
        [] => String::new(),
    };
    println!(
        "{}: {} shards of {} ({}{jobs}; {})",
        dir.display(),
        sub.shards,
        sub.scenario,
        sub.scheduler.name(),
        sub.build
    );
    for (i, s) in &states {
        println!("  shard {i:>3}/{}  {:<11}  {}", sub.shards, s.word(), s.detail());
    }
    let done = states.iter().filter(|(_, s)| s.is_done()).count();
    let merged = sub.out.join("runs.csv").is_file() && sub.out.join("conditions.json").is_file();
    let merge_log = Submission::merge_log(&dir);
    let merge = match &merge_job {
        Some(Queued::Pending(why)) => format!("pending ({why})"),
        Some(Queued::Running) => "running".into(),
        None if merged && done == states.len() => format!("done: {}", sub.out.display()),
        None => match std::fs::read_to_string(&merge_log) {
            Ok(t) => {
                format!("ended without merging: {}: {}", merge_log.display(), mc::cluster::last_line(&t).unwrap_or(""))
            }
            Err(_) => "not run".into(),
        },
    };
    println!("merge: {merge}");
    if done == states.len() {
        if !merged && merge_job.is_none() {
            println!(
                "every shard is done; merge them with:\n  swarm mc merge {} --out {}",
                dir.display(),
                sub.out.display()
            );
        }
    } else {
        let next = mc::cluster::rerun_advice(&dir, &sub, &states).unwrap_or_else(|| "the others are under way".into());
        println!("{done} of {} shards done; {next}", sub.shards);
    }
    Ok(ExitCode::SUCCESS)
}

/// What Slurm still queues of this submission: its shards' tasks (of the first array job or of
/// a re-run of `shards.sh`) and its merge job. Empty where there is no `squeue` or no answer.
fn queue(dir: &Path, sub: &Submission) -> (BTreeMap<u32, Queued>, Option<Queued>) {
    if sub.scheduler != Scheduler::Slurm || find_on_path("squeue").is_none() {
        return (BTreeMap::new(), None);
    }
    let Ok(o) = Command::new("squeue").args(["-h", "-r", "--me", "-o", "%o|%K|%T|%r"]).output() else {
        return (BTreeMap::new(), None);
    };
    if !o.status.success() {
        tracing::warn!(
            "squeue failed ({}): {}; the states below are the folder's alone",
            o.status,
            mc::cluster::last_line(&String::from_utf8_lossy(&o.stderr)).unwrap_or("")
        );
        return (BTreeMap::new(), None);
    }
    let text = String::from_utf8_lossy(&o.stdout);
    let script = dir.join(SHARD_SCRIPT).display().to_string();
    let merge_script = dir.join(MERGE_SCRIPT).display().to_string();
    let mut tasks = String::new();
    let mut merge = None;
    for line in text.lines() {
        let parts: Vec<&str> = line.splitn(4, '|').collect();
        let [command, index, state, reason] = parts[..] else { continue };
        if command == script {
            tasks += &format!("{index} {state} {reason}\n");
        } else if command == merge_script {
            merge = mc::cluster::queued_state(state, reason);
        }
    }
    (mc::cluster::parse_queue(&tasks), merge)
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;
    use crate::cli::{Cli, Command as Mode};

    fn mc(args: &[&str]) -> McArgs {
        let mut argv = vec!["swarm", "mc"];
        argv.extend(args);
        match Cli::try_parse_from(argv).expect("parses").command {
            Mode::Mc(m) => m,
            other => panic!("{other:?}"),
        }
    }

    /// What a shard runs is the study it was cut from: every study flag comes back, none of
    /// where or how it runs.
    #[test]
    fn a_shard_runs_the_study_it_was_cut_from() {
        let given = mc(&[
            "merge-me.toml",
            "--seed=7",
            "--set",
            "dt=0.1",
            "--set=control.k1=4",
            "--noise",
            "off",
            "--initial",
            "start.csv",
            "--variant",
            "cooperation",
            "--runs",
            "12",
            "--sweep",
            "agent=builtin,mine",
            "--agent-command",
            "0..3=python3 a.py --id {id}",
            "--agent",
            "mine=python3 'my agent.py'",
            "--realtime",
            "2.5",
            "--cold",
            "--deadline-ms",
            "900",
            "--agents-per-process",
            "4",
            "--no-fork-server",
            "--strict",
            "--table",
            "latex",
            "--jobs",
            "3",
            "--out",
            "o",
            "--submit",
            "slurm",
            "--shards",
            "4",
            "--cpus-per-task",
            "2",
            "--partition",
            "p",
            "--time",
            "1:00",
            "--sbatch-arg=--mail-type=END",
            "--dry-run",
            "-q",
        ]);
        let flags = study_flags(&given);
        let again = mc(&flags.iter().map(String::as_str).collect::<Vec<_>>());
        let strip = |m: &McArgs| McArgs {
            jobs: None,
            out: None,
            submit: None,
            shards: None,
            cpus_per_task: None,
            partition: None,
            time: None,
            sbatch_arg: vec![],
            hosts: None,
            dry_run: false,
            quiet: false,
            ..m.clone()
        };
        assert_eq!(format!("{:?}", strip(&given)), format!("{:?}", strip(&again)), "{flags:?}");
        assert_eq!(again.jobs, None);
        assert!(!flags.iter().any(|f| f.contains("submit") || f.contains("shards")), "{flags:?}");
        // A scenario that a subcommand or a flag could take is named by its path.
        assert_eq!(study_flags(&mc(&["./merge"]))[0], "./merge");
        assert_eq!(study_flags(&mc(&["--", "-odd.toml"]))[0], "./-odd.toml");
        let again = mc(&study_flags(&mc(&["--", "merge"])).iter().map(String::as_str).collect::<Vec<_>>());
        assert!(again.action.is_none() && again.scenario.scenario.as_deref() == Some("./merge"));
    }
}
