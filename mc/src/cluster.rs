//! A study on a cluster: the submission folder that `swarm mc --submit slurm|parallel` writes
//! (its record, the shard script, the merge script), and where each shard of it stands
//! (`swarm mc status`, and `swarm mc merge` of a submission folder).
//!
//! Every shard runs the one script `shards.sh`, which takes its index from Slurm's
//! `SLURM_ARRAY_TASK_ID` or from its first argument (GNU parallel), so that a shard re-run by
//! hand, by Slurm or by parallel is the same command.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::shard::{SAMPLES_FILE, ShardFile};
use base::errors::bad_input;

/// The record of a submission, in its folder.
pub const SUBMISSION_FILE: &str = "submission.json";
/// The one script every shard runs.
pub const SHARD_SCRIPT: &str = "shards.sh";
/// The merge job's script (Slurm).
pub const MERGE_SCRIPT: &str = "merge.sh";
/// The script that runs the shards under GNU parallel and then merges.
pub const PARALLEL_SCRIPT: &str = "parallel.sh";
/// `submission.json`'s layout.
pub const SUBMISSION_FORMAT: u32 = 1;

/// Who runs the shards.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scheduler {
    /// A Slurm array job (one task per shard) and a merge job that waits for all of them.
    Slurm,
    /// GNU parallel over this machine's cores or over hosts that share the folder.
    Parallel,
}

// Its names in `--submit` and `submission.json`.
model::names!(Scheduler { Slurm => "slurm", Parallel => "parallel" });

impl Scheduler {
    /// The program a submission to it runs.
    pub fn program(self) -> &'static str {
        match self {
            Self::Slurm => "sbatch",
            Self::Parallel => "parallel",
        }
    }
}

/// Slurm's own flags of a submission.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SlurmFlags {
    pub partition: Option<String>,
    pub time: Option<String>,
    /// Further `sbatch` flags, one each (`--mail-type=END`), written as `#SBATCH` lines.
    pub extra: Vec<String>,
}

/// Everything a submission's scripts, `swarm mc status` and the merge need to know.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Submission {
    pub format: u32,
    pub scheduler: Scheduler,
    /// The study's name (`fig10`), for job names.
    pub scenario: String,
    pub shards: u32,
    /// Each shard's `--jobs` (Slurm: `--cpus-per-task`).
    pub cpus_per_task: u32,
    /// The `swarm` that submitted (an absolute path; every node must have it there).
    pub swarm: PathBuf,
    /// Where the shards run (an absolute path): the folder the study was submitted from, so
    /// that its relative paths (a scenario file, an agent script) mean what they meant there.
    pub workdir: PathBuf,
    /// The study's own flags after `swarm mc` (no `--shard`, `--jobs`, `--out`, `--submit`).
    pub study: Vec<String>,
    /// The merged study's folder (absolute).
    pub out: PathBuf,
    pub slurm: SlurmFlags,
    /// GNU parallel's `-S` hosts (`None`: this machine).
    pub hosts: Option<String>,
    /// Slurm: the array job's id, then the merge job's, once submitted.
    #[serde(default)]
    pub jobs: Vec<String>,
    /// The build that wrote the scripts.
    pub build: String,
}

impl Submission {
    /// The submission folder of a study whose merge goes to `out`: `<out>-shards`, beside it
    /// (not in it: the merge replaces its folder whole).
    pub fn folder_for(out: &Path) -> PathBuf {
        let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
        out.with_file_name(format!("{name}-shards"))
    }

    /// Shard `i`'s folder in the submission folder `dir`.
    pub fn shard_dir(dir: &Path, i: u32) -> PathBuf {
        dir.join(format!("shard-{i}"))
    }

    /// Shard `i`'s log (stdout and stderr of its task).
    pub fn shard_log(dir: &Path, i: u32) -> PathBuf {
        dir.join("logs").join(format!("shard-{i}.out"))
    }

    /// The merge's log.
    pub fn merge_log(dir: &Path) -> PathBuf {
        dir.join("logs").join("merge.out")
    }

    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        outputs::files::write_whole(&dir.join(SUBMISSION_FILE), text.as_bytes()).map_err(anyhow::Error::from)
    }

    /// Reads `dir/submission.json`.
    pub fn read(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join(SUBMISSION_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            bad_input(format!(
                "{}: cannot read ({e}); expected the folder that `swarm mc --submit` wrote (<out>-shards)",
                path.display()
            ))
        })?;
        let sub: Self = serde_json::from_str(&text)
            .map_err(|e| bad_input(format!("{}: not a submission record: {e}", path.display())))?;
        if sub.format != SUBMISSION_FORMAT {
            return Err(bad_input(format!(
                "{}: submission format {}, this build reads format {SUBMISSION_FORMAT}",
                path.display(),
                sub.format
            )));
        }
        if sub.shards == 0 {
            return Err(bad_input(format!("{}: `shards` is 0; expected at least 1", path.display())));
        }
        Ok(sub)
    }

    /// `shards.sh`: one shard of the study, its index from `SLURM_ARRAY_TASK_ID` or `$1`.
    pub fn shard_script(&self, dir: &Path) -> String {
        let mut s = String::from("#!/bin/bash\n");
        s += &format!(
            "# Written by `swarm mc --submit {}` ({}): shard I of {} of the study, I from Slurm's\n\
             # SLURM_ARRAY_TASK_ID or from the first argument (`bash shards.sh 3`).\n",
            self.scheduler.name(),
            self.build,
            self.shards
        );
        if self.scheduler == Scheduler::Slurm {
            s += &self.sbatch_lines(
                &format!("mrv-{}", self.scenario),
                &format!("--array=1-{}", self.shards),
                &sbatch_flag("--output", &dir.join("logs").join("shard-%a.out").display().to_string()),
                self.cpus_per_task,
            );
        }
        s += "set -eu\n";
        s += &format!("i=\"${{SLURM_ARRAY_TASK_ID:-${{1:?give the shard index (1..{})}}}}\"\n", self.shards);
        s += &format!(
            "case \"$i\" in ''|*[!0-9]*) echo \"shards.sh: shard $i: expected 1..{n}\" >&2; exit 2;; esac\n\
             if [ \"$i\" -lt 1 ] || [ \"$i\" -gt {n} ]; then echo \"shards.sh: shard $i: expected 1..{n}\" >&2; exit 2; fi\n",
            n = self.shards
        );
        s += &format!("cd {}\n", sh_quote(&self.workdir.display().to_string()));
        if self.scheduler == Scheduler::Parallel {
            // Slurm writes the task's output to --output; under parallel the script does.
            s += &format!("mkdir -p {}\n", sh_quote(&dir.join("logs").display().to_string()));
            s += &format!("exec >{}/shard-\"$i\".out 2>&1\n", sh_quote(&dir.join("logs").display().to_string()));
        }
        s += &format!("exec {} mc", sh_quote(&self.swarm.display().to_string()));
        for a in &self.study {
            s += " ";
            s += &sh_quote(a);
        }
        s += &format!(
            " --shard \"$i/{}\" --jobs \"${{SLURM_CPUS_PER_TASK:-{}}}\" --out {}/shard-\"$i\"\n",
            self.shards,
            self.cpus_per_task,
            sh_quote(&dir.display().to_string())
        );
        s
    }

    /// `merge.sh`: the Slurm job that merges every shard once all have ended.
    pub fn merge_script(&self, dir: &Path) -> String {
        let mut s = String::from("#!/bin/bash\n");
        s += &format!(
            "# Written by `swarm mc --submit slurm` ({}): merges the {} shards once every task has\n\
             # ended (submitted with --dependency=afterany: a failed shard is named, not waited for).\n",
            self.build, self.shards
        );
        s += &self.sbatch_lines(
            &format!("mrv-{}-merge", self.scenario),
            "",
            &sbatch_flag("--output", &Self::merge_log(dir).display().to_string()),
            1,
        );
        s += &self.merge_command(dir);
        s
    }

    /// `parallel.sh`: the shards given as arguments (default every one) under GNU parallel,
    /// then the merge.
    pub fn parallel_script(&self, dir: &Path, local_slots: u32) -> String {
        let mut s = String::from("#!/bin/bash\n");
        s += &format!(
            "# Written by `swarm mc --submit parallel` ({}): runs the shards given as arguments\n\
             # (default all {}) with GNU parallel, then merges. Logs: logs/shard-I.out, logs/parallel.log.\n",
            self.build, self.shards
        );
        s += "set -u\n";
        s += &format!("if [ $# -gt 0 ]; then shards=(\"$@\"); else shards=($(seq 1 {})); fi\n", self.shards);
        s += &format!("mkdir -p {}\n", sh_quote(&dir.join("logs").display().to_string()));
        let hosts = match &self.hosts {
            // Each host runs as many shards at once as its cores allow (`-j` per host).
            Some(h) => format!(" -S {} -j {local_slots}", sh_quote(h)),
            None => format!(" -j {local_slots}"),
        };
        s += &format!(
            "parallel --will-cite{hosts} --joblog {} -q bash {} {{}} ::: \"${{shards[@]}}\"\n",
            sh_quote(&dir.join("logs").join("parallel.log").display().to_string()),
            sh_quote(&dir.join(SHARD_SCRIPT).display().to_string())
        );
        s += &self.merge_command(dir);
        s
    }

    fn merge_command(&self, dir: &Path) -> String {
        format!(
            "exec {} mc merge {} --out {}\n",
            sh_quote(&self.swarm.display().to_string()),
            sh_quote(&dir.display().to_string()),
            sh_quote(&self.out.display().to_string())
        )
    }

    fn sbatch_lines(&self, name: &str, array: &str, output: &str, cpus: u32) -> String {
        let mut lines = vec![format!("--job-name={name}")];
        if !array.is_empty() {
            lines.push(array.to_string());
        }
        lines.push(format!("--cpus-per-task={cpus}"));
        lines.push(sbatch_flag("--chdir", &self.workdir.display().to_string()));
        lines.push(output.to_string());
        if let Some(p) = &self.slurm.partition {
            lines.push(format!("--partition={p}"));
        }
        if let Some(t) = &self.slurm.time {
            lines.push(format!("--time={t}"));
        }
        lines.extend(self.slurm.extra.iter().cloned());
        lines.into_iter().map(|l| format!("#SBATCH {l}\n")).collect()
    }

    /// The command that runs `shards` (every shard: `None`) and then the merge: what
    /// `--dry-run` says to submit, and what `swarm mc status` says to run again.
    pub fn run_command(&self, dir: &Path, shards: Option<&[u32]>) -> String {
        let script = |name: &str| sh_quote(&dir.join(name).display().to_string());
        match self.scheduler {
            Scheduler::Slurm => format!(
                "jid=$(sbatch --parsable{} {}) && sbatch --dependency=afterany:\"${{jid%%;*}}\" {}",
                shards.map_or(String::new(), |s| format!(" --array={}", array_ranges(s))),
                script(SHARD_SCRIPT),
                script(MERGE_SCRIPT)
            ),
            Scheduler::Parallel => {
                let list: Vec<String> = shards.unwrap_or_default().iter().map(u32::to_string).collect();
                format!("bash {}{}", script(PARALLEL_SCRIPT), list.iter().map(|s| format!(" {s}")).collect::<String>())
            }
        }
    }
}

/// `--flag=value` for an `#SBATCH` line: a value with a space in double quotes (sbatch splits
/// its directives at white space, and reads `"…"` as one word; a path with a `"` or a line
/// break is refused before a script is written: [`sbatch_safe`]).
pub fn sbatch_flag(flag: &str, value: &str) -> String {
    if value.chars().any(char::is_whitespace) { format!("{flag}=\"{value}\"") } else { format!("{flag}={value}") }
}

/// Whether `value` can stand in an `#SBATCH` line (quoted where it has spaces).
pub fn sbatch_safe(value: &str) -> bool {
    !value.chars().any(|c| c == '"' || c.is_control())
}

/// `1,2,3,5` as Slurm's `--array` says it: `1-3,5`.
pub fn array_ranges(shards: &[u32]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut k = 0;
    while k < shards.len() {
        let start = shards[k];
        while k + 1 < shards.len() && shards[k + 1] == shards[k] + 1 {
            k += 1;
        }
        parts.push(if shards[k] == start { start.to_string() } else { format!("{start}-{}", shards[k]) });
        k += 1;
    }
    parts.join(",")
}

/// `s` as one word of a POSIX shell: bare when it is only safe characters, else in single
/// quotes (a `'` inside as `'\''`).
pub fn sh_quote(s: &str) -> String {
    let safe = !s.is_empty()
        && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c))
        && !s.starts_with('=');
    if safe { s.to_string() } else { format!("'{}'", s.replace('\'', "'\\''")) }
}

/// What the scheduler says of a shard's task (Slurm's `squeue`), when it still knows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Queued {
    Pending(String),
    Running,
}

/// Where one shard stands.
#[derive(Debug, Clone, PartialEq)]
pub enum ShardState {
    /// Its folder is complete.
    Done { runs: usize, wall_s: f64, build: String },
    /// Queued, not started (the scheduler's reason).
    Pending(String),
    /// Running: the scheduler says so, or its folder is still being written (`shard-I.partial`).
    Running,
    /// Its folder was written by a shard stopped part-way (a signal: `scancel`, a node's end).
    Interrupted { runs: usize },
    /// It ran and left no folder: the last line of its log says why.
    Failed { said: String },
    /// Nothing of it anywhere: never ran (or cancelled before it started).
    Missing,
    /// A folder that is not a readable shard of this study.
    Unreadable(String),
}

impl ShardState {
    pub fn is_done(&self) -> bool {
        matches!(self, Self::Done { .. })
    }

    /// Still to come without anyone's help.
    pub fn is_under_way(&self) -> bool {
        matches!(self, Self::Pending(_) | Self::Running)
    }

    /// A word for the table.
    pub fn word(&self) -> &'static str {
        match self {
            Self::Done { .. } => "done",
            Self::Pending(_) => "pending",
            Self::Running => "running",
            Self::Interrupted { .. } => "interrupted",
            Self::Failed { .. } => "failed",
            Self::Missing => "missing",
            Self::Unreadable(_) => "unreadable",
        }
    }

    /// What else there is to say.
    pub fn detail(&self) -> String {
        match self {
            Self::Done { runs, wall_s, build } => format!("{runs} runs in {wall_s:.1} s ({build})"),
            Self::Pending(why) if why.is_empty() => "queued".into(),
            Self::Pending(why) => format!("queued ({why})"),
            Self::Running => "its folder is being written".into(),
            Self::Interrupted { runs } => format!("stopped after {runs} runs; its folder is incomplete"),
            Self::Failed { said } => said.clone(),
            Self::Missing => "no folder and no log: never ran, or cancelled before it started".into(),
            Self::Unreadable(e) => e.clone(),
        }
    }
}

/// Every shard's state, from the submission folder and what the scheduler still queues.
pub fn shard_states(dir: &Path, sub: &Submission, queued: &BTreeMap<u32, Queued>) -> Vec<(u32, ShardState)> {
    (1..=sub.shards).map(|i| (i, shard_state(dir, sub, i, queued.get(&i)))).collect()
}

fn shard_state(dir: &Path, sub: &Submission, i: u32, queued: Option<&Queued>) -> ShardState {
    match queued {
        Some(Queued::Pending(why)) => return ShardState::Pending(why.clone()),
        Some(Queued::Running) => return ShardState::Running,
        None => {}
    }
    let folder = Submission::shard_dir(dir, i);
    let partial = folder.with_file_name(format!("shard-{i}.partial"));
    if folder.join(SAMPLES_FILE).is_file() {
        return match ShardFile::read(&folder) {
            Ok(f) if f.shard.index != i || f.shard.count != sub.shards => {
                ShardState::Unreadable(format!("{} holds shard {}, not {i}/{}", folder.display(), f.shard, sub.shards))
            }
            Ok(f) if f.complete => ShardState::Done { runs: f.samples.len(), wall_s: f.wall_s, build: f.build },
            Ok(f) => ShardState::Interrupted { runs: f.samples.len() },
            Err(e) => ShardState::Unreadable(format!("{e:#}")),
        };
    }
    if partial.is_dir() && sub.scheduler == Scheduler::Parallel {
        return ShardState::Running;
    }
    let log = Submission::shard_log(dir, i);
    if let Ok(text) = std::fs::read_to_string(&log) {
        let said = last_line(&text).unwrap_or("its log is empty");
        let stale = if partial.is_dir() { format!(" (and left shard-{i}.partial)") } else { String::new() };
        return ShardState::Failed { said: format!("left no folder{stale}; {} ends: {said}", log.display()) };
    }
    if folder.exists() {
        return ShardState::Unreadable(format!("{}: has no {SAMPLES_FILE}", folder.display()));
    }
    ShardState::Missing
}

/// The line of a log that says why it ended: its last error line (`swarm: …`, `error: …`,
/// Slurm's `slurmstepd: error: … CANCELLED …`), else its last line that says something.
pub fn last_line(text: &str) -> Option<&str> {
    let said = || text.lines().rev().map(str::trim).filter(|l| !l.is_empty());
    said()
        .find(|l| {
            l.starts_with("swarm:") || l.starts_with("error:") || l.contains(" error: ") || l.contains("CANCELLED")
        })
        .or_else(|| said().next())
}

/// What Slurm's job `state` (with its `reason`) says of a job still in the queue; `None` for a
/// job that has ended.
pub fn queued_state(state: &str, reason: &str) -> Option<Queued> {
    match state {
        "PENDING" | "CONFIGURING" | "REQUEUED" | "REQUEUE_HOLD" | "SUSPENDED" => {
            Some(Queued::Pending(if reason == "None" { String::new() } else { reason.to_string() }))
        }
        "RUNNING" | "COMPLETING" | "STAGE_OUT" | "RESIZING" | "SIGNALING" => Some(Queued::Running),
        _ => None,
    }
}

/// The shards (by index) of `squeue -h -r -o "%K %T %r"` lines: an index, a range (`2-4`) or a
/// list (`[2,4-5%1]`), a state and a reason.
pub fn parse_queue(text: &str) -> BTreeMap<u32, Queued> {
    let mut found = BTreeMap::new();
    for line in text.lines() {
        let mut words = line.split_whitespace();
        let (Some(index), Some(state)) = (words.next(), words.next()) else { continue };
        let reason = words.collect::<Vec<_>>().join(" ");
        let Some(queued) = queued_state(state, &reason) else { continue };
        let index = index.trim_start_matches('[').trim_end_matches(']');
        let index = index.split('%').next().unwrap_or("");
        for part in index.split(',') {
            let (a, b) = part.split_once('-').unwrap_or((part, part));
            if let (Ok(a), Ok(b)) = (a.parse::<u32>(), b.parse::<u32>()) {
                for i in a..=b.min(a.saturating_add(100_000)) {
                    found.insert(i, queued.clone());
                }
            }
        }
    }
    found
}

/// The shards that need running again: neither done nor under way.
pub fn to_rerun(states: &[(u32, ShardState)]) -> Vec<u32> {
    states.iter().filter(|(_, s)| !s.is_done() && !s.is_under_way()).map(|(i, _)| *i).collect()
}

/// One line per shard that is not done, and the command that runs the missing ones again.
pub fn describe_unfinished(dir: &Path, sub: &Submission, states: &[(u32, ShardState)]) -> String {
    let mut s = String::new();
    for (i, st) in states.iter().filter(|(_, s)| !s.is_done()) {
        s += &format!("\n  shard {i}/{}: {}: {}", sub.shards, st.word(), st.detail());
    }
    if let Some(again) = rerun_advice(dir, sub, states) {
        s += &format!("\n{again}");
    }
    s
}

/// `run shards 2, 4 again with:` and the command, when a shard is neither done nor under way.
pub fn rerun_advice(dir: &Path, sub: &Submission, states: &[(u32, ShardState)]) -> Option<String> {
    let again = to_rerun(states);
    if again.is_empty() {
        return None;
    }
    let names: Vec<String> = again.iter().map(u32::to_string).collect();
    Some(format!(
        "run shard{} {} again with:\n  {}",
        if again.len() == 1 { "" } else { "s" },
        names.join(", "),
        sub.run_command(dir, Some(&again))
    ))
}

/// The shard folders of a submission folder `dir`, every one done; else an error naming each
/// shard that is not, and the command that runs those again.
pub fn finished_shards(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let sub = Submission::read(dir)?;
    let states = shard_states(dir, &sub, &BTreeMap::new());
    let done = states.iter().filter(|(_, s)| s.is_done()).count();
    if done < states.len() {
        return Err(bad_input(format!(
            "{}: {done} of {} shards are done; not merging{}",
            dir.display(),
            sub.shards,
            describe_unfinished(dir, &sub, &states)
        )));
    }
    Ok((1..=sub.shards).map(|i| Submission::shard_dir(dir, i)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sub(scheduler: Scheduler) -> Submission {
        Submission {
            format: SUBMISSION_FORMAT,
            scheduler,
            scenario: "fig10".into(),
            shards: 4,
            cpus_per_task: 2,
            swarm: "/opt/mrv/swarm".into(),
            workdir: "/home/me/study one".into(),
            study: vec!["fig10".into(), "--runs".into(), "8".into(), "--agent-command=python3 a.py --id {id}".into()],
            out: "/home/me/study one/out/mc-fig10-1".into(),
            slurm: SlurmFlags { partition: Some("short".into()), time: Some("0:10:00".into()), extra: vec![] },
            hosts: None,
            jobs: vec![],
            build: "0.1.0+abc".into(),
        }
    }

    #[test]
    fn words_are_quoted_for_the_shell_only_when_they_must_be() {
        assert_eq!(sh_quote("fig10"), "fig10");
        assert_eq!(sh_quote("--set=a.b=1"), "--set=a.b=1");
        assert_eq!(sh_quote("a b"), "'a b'");
        assert_eq!(sh_quote("it's"), "'it'\\''s'");
        assert_eq!(sh_quote("{id}"), "'{id}'");
        assert_eq!(sh_quote(""), "''");
        assert_eq!(sh_quote("$HOME"), "'$HOME'");
    }

    #[test]
    fn the_array_script_starts_with_its_interpreter_and_names_every_flag() {
        let dir = Path::new("/home/me/study one/out/mc-fig10-1-shards");
        let s = sub(Scheduler::Slurm).shard_script(dir);
        assert!(s.starts_with("#!/bin/bash\n"), "{s}");
        for want in [
            "#SBATCH --array=1-4\n",
            "#SBATCH --cpus-per-task=2\n",
            "#SBATCH --partition=short\n",
            "#SBATCH --time=0:10:00\n",
            "#SBATCH --output=\"/home/me/study one/out/mc-fig10-1-shards/logs/shard-%a.out\"\n",
            "#SBATCH --chdir=\"/home/me/study one\"\n",
            "cd '/home/me/study one'\n",
            "'--agent-command=python3 a.py --id {id}'",
            "--shard \"$i/4\" --jobs \"${SLURM_CPUS_PER_TASK:-2}\"",
        ] {
            assert!(s.contains(want), "{want:?} not in\n{s}");
        }
        // Every #SBATCH line comes before the first command (sbatch stops reading them there).
        let first_command = s.lines().position(|l| !l.starts_with('#')).unwrap_or(0);
        assert!(s.lines().skip(first_command).all(|l| !l.starts_with("#SBATCH")), "{s}");
    }

    #[test]
    fn a_rerun_names_only_the_shards_that_need_it() {
        let dir = Path::new("/s");
        let states = vec![
            (1, ShardState::Done { runs: 2, wall_s: 1.0, build: "b".into() }),
            (2, ShardState::Missing),
            (3, ShardState::Running),
            (4, ShardState::Failed { said: "boom".into() }),
        ];
        assert_eq!(to_rerun(&states), vec![2, 4]);
        assert_eq!(array_ranges(&[1, 2, 3, 5, 7, 8]), "1-3,5,7-8");
        let slurm = sub(Scheduler::Slurm).run_command(dir, Some(&[2, 4]));
        assert_eq!(
            slurm,
            "jid=$(sbatch --parsable --array=2,4 /s/shards.sh) && sbatch --dependency=afterany:\"${jid%%;*}\" /s/merge.sh"
        );
        assert_eq!(sub(Scheduler::Parallel).run_command(dir, Some(&[2, 4])), "bash /s/parallel.sh 2 4");
        assert_eq!(sub(Scheduler::Parallel).run_command(dir, None), "bash /s/parallel.sh");
        assert!(sub(Scheduler::Slurm).run_command(dir, None).starts_with("jid=$(sbatch --parsable /s/shards.sh)"));
        assert_eq!(Scheduler::from_name("parallel"), Some(Scheduler::Parallel));
        let text = describe_unfinished(dir, &sub(Scheduler::Slurm), &states);
        assert!(text.contains("shard 2/4: missing") && text.contains("shard 4/4: failed: boom"), "{text}");
        assert!(!text.contains("shard 1/4"), "{text}");
    }

    #[test]
    fn squeue_lines_of_single_tasks_ranges_and_lists_are_read() {
        let q = parse_queue("1 RUNNING None\n[2-3%1] PENDING JobArrayTaskLimit\n5 PENDING Dependency\n6 COMPLETED x\n");
        assert_eq!(q.get(&1), Some(&Queued::Running));
        assert_eq!(q.get(&2), Some(&Queued::Pending("JobArrayTaskLimit".into())));
        assert_eq!(q.get(&3), Some(&Queued::Pending("JobArrayTaskLimit".into())));
        assert_eq!(q.get(&4), None);
        assert_eq!(q.get(&5), Some(&Queued::Pending("Dependency".into())));
        assert_eq!(q.get(&6), None);
        assert!(parse_queue("garbage\n\nN/A PENDING x\n").is_empty());
    }

    #[test]
    fn a_record_round_trips_and_a_bad_one_is_named() {
        let d = std::env::temp_dir().join(format!("mrv-submission-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let s = sub(Scheduler::Parallel);
        s.write(&d).unwrap();
        assert_eq!(Submission::read(&d).unwrap(), s);
        std::fs::write(d.join(SUBMISSION_FILE), "{\"format\": 1}").unwrap();
        let e = format!("{:#}", Submission::read(&d).unwrap_err());
        assert!(e.contains("submission.json: not a submission record"), "{e}");
        let states = shard_states(&d, &s, &BTreeMap::new());
        assert!(states.iter().all(|(_, s)| *s == ShardState::Missing), "{states:?}");
        std::fs::create_dir_all(d.join("logs")).unwrap();
        std::fs::write(Submission::shard_log(&d, 3), "starting\nswarm: --agent-command x: not found\n\n").unwrap();
        let states = shard_states(&d, &s, &BTreeMap::new());
        assert!(
            matches!(&states[2].1, ShardState::Failed { said } if said.ends_with("shard-3.out ends: swarm: --agent-command x: not found")),
            "{states:?}"
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}
