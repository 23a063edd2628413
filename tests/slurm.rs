//! Issue 56: docs/monte-carlo.md's Slurm recipe, run as the page gives it, through a real
//! one-node Slurm that this test starts for itself: its own `munged` (socket and key in a
//! temporary folder), `slurmctld` and `slurmd` (their own ports, state and spool folders, a
//! partition of this machine's CPUs, `select/cons_tres`, `proctrack/linuxproc`), all stopped
//! when the test ends, even when it fails. The shards run as an array job, the merge as the job
//! that depends on it, and the merged files must be the unsharded study's, byte for byte.
//! Outside CI a machine without Slurm (or not root, which `slurmd` must be) skips with a message.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::util::{swarm_exe, swarm_ok, tmp};

/// The programs a cluster of one needs.
const PROGRAMS: [&str; 5] = ["munged", "slurmctld", "slurmd", "sbatch", "squeue"];

/// `p` is in a folder of `PATH` (or `/usr/sbin`, where Debian puts the daemons).
fn on_path(p: &str) -> bool {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path).chain([PathBuf::from("/usr/sbin")]).any(|d| d.join(p).is_file())
}

/// A one-node Slurm of this test's own; its daemons are killed on drop.
struct Cluster {
    dir: tempfile::TempDir,
    daemons: Vec<Child>,
}

impl Cluster {
    fn conf(&self) -> PathBuf {
        self.dir.path().join("slurm.conf")
    }

    /// Starts munged, slurmctld and slurmd, and waits until the node takes jobs.
    fn start() -> Result<Self, String> {
        let dir = tempfile::Builder::new().prefix("mrv-slurm-").tempdir().map_err(|e| e.to_string())?;
        let d = dir.path();
        for sub in ["state", "spool", "munge"] {
            std::fs::create_dir(d.join(sub)).map_err(|e| e.to_string())?;
        }
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(d.join("munge"), std::fs::Permissions::from_mode(0o700)).map_err(|e| e.to_string())?;
        let key: Vec<u8> = (0..1024u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
        std::fs::write(d.join("munge/munge.key"), key).map_err(|e| e.to_string())?;
        std::fs::set_permissions(d.join("munge/munge.key"), std::fs::Permissions::from_mode(0o400))
            .map_err(|e| e.to_string())?;
        let host =
            String::from_utf8_lossy(&Command::new("hostname").arg("-s").output().map_err(|e| e.to_string())?.stdout)
                .trim()
                .to_string();
        // Ports of this cluster's own, so that another test's cluster or a second checkout's
        // tests do not meet it.
        static NEXT: std::sync::atomic::AtomicU16 = std::sync::atomic::AtomicU16::new(0);
        let nth = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed) % 4;
        let port = 20_000 + (std::process::id() % 5_000) as u16 * 8 + nth * 2;
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let p = |s: &str| d.join(s).display().to_string();
        let conf = format!(
            "ClusterName=mrvtest\nSlurmctldHost={host}\nSlurmctldPort={port}\nSlurmdPort={}\nSlurmUser=root\nSlurmdUser=root\n\
             AuthType=auth/munge\nAuthInfo=socket={}\nStateSaveLocation={}\nSlurmdSpoolDir={}\n\
             SlurmctldPidFile={}\nSlurmdPidFile={}\nSlurmctldLogFile={}\nSlurmdLogFile={}\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nSelectType=select/cons_tres\n\
             SelectTypeParameters=CR_Core\nReturnToService=2\nMpiDefault=none\nJobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\nNodeName={host} CPUs={cpus} State=UNKNOWN\n\
             PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
            port + 1,
            p("munge/munge.sock"),
            p("state"),
            p("spool"),
            p("slurmctld.pid"),
            p("slurmd.pid"),
            p("slurmctld.log"),
            p("slurmd.log"),
        );
        std::fs::write(d.join("slurm.conf"), conf).map_err(|e| e.to_string())?;
        let mut cluster = Self { dir, daemons: Vec::new() };
        let d = cluster.dir.path().to_path_buf();
        let spawn = |c: &mut Command| c.stdout(Stdio::null()).stderr(Stdio::null()).spawn().map_err(|e| e.to_string());
        cluster.daemons.push(spawn(
            Command::new("munged")
                .args(["--foreground", "--force"])
                .arg(format!("--socket={}", d.join("munge/munge.sock").display()))
                .arg(format!("--key-file={}", d.join("munge/munge.key").display()))
                .arg(format!("--pid-file={}", d.join("munge/munged.pid").display()))
                .arg(format!("--log-file={}", d.join("munge/munged.log").display()))
                .arg(format!("--seed-file={}", d.join("munge/munged.seed").display())),
        )?);
        let started = Instant::now();
        while !d.join("munge/munge.sock").exists() {
            if started.elapsed() > Duration::from_secs(20) {
                return Err("munged did not open its socket within 20 s".into());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let conf = cluster.conf();
        cluster.daemons.push(spawn(Command::new("slurmctld").arg("-D").arg("-f").arg(&conf))?);
        cluster.daemons.push(spawn(Command::new("slurmd").arg("-D").arg("-f").arg(&conf))?);
        let started = Instant::now();
        loop {
            let o = Command::new("sinfo").args(["-h", "-o", "%t"]).env("SLURM_CONF", &conf).output();
            if o.as_ref().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "idle") {
                return Ok(cluster);
            }
            if started.elapsed() > Duration::from_secs(60) {
                let log = std::fs::read_to_string(d.join("slurmctld.log")).unwrap_or_default();
                return Err(format!("the node was not idle within 60 s; slurmctld.log ends:\n{}", tail(&log)));
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Waits until the cluster has no job left (up to `limit`).
    fn wait_idle(&self, limit: Duration) -> Result<(), String> {
        let started = Instant::now();
        loop {
            let o = Command::new("squeue").args(["-h", "-o", "%i %T"]).env("SLURM_CONF", self.conf()).output();
            if let Ok(o) = &o
                && o.status.success()
                && o.stdout.is_empty()
            {
                return Ok(());
            }
            if started.elapsed() > limit {
                let q = o.map(|o| String::from_utf8_lossy(&o.stdout).into_owned()).unwrap_or_default();
                return Err(format!("jobs still queued after {} s: {q}", limit.as_secs()));
            }
            std::thread::sleep(Duration::from_millis(250));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // slurmd first (it ends the jobs' steps), then the controller (and its slurmscriptd),
        // then munge: each asked with SIGTERM, killed if it has not gone within 10 s.
        for c in self.daemons.iter_mut().rev() {
            let _ =
                nix::sys::signal::kill(nix::unistd::Pid::from_raw(c.id() as i32), nix::sys::signal::Signal::SIGTERM);
            let t = Instant::now();
            while c.try_wait().ok().flatten().is_none() && t.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
        // A job step's daemon outlives slurmd by a moment: it is waited for (bounded), so that
        // the test leaves no process behind.
        let steps = || {
            std::fs::read_dir("/proc")
                .into_iter()
                .flatten()
                .flatten()
                .any(|e| std::fs::read_to_string(e.path().join("comm")).is_ok_and(|c| c.trim() == "slurmstepd"))
        };
        let t = Instant::now();
        while steps() && t.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Cluster {
    /// `command` in `cwd` on this cluster (its `SLURM_CONF`, the test's `swarm` on `PATH`).
    fn command(&self, program: impl AsRef<std::ffi::OsStr>, cwd: &Path) -> Command {
        let bin = swarm_exe().parent().expect("the binaries' folder").to_path_buf();
        let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
        let mut c = Command::new(program);
        c.current_dir(cwd).env("SLURM_CONF", self.conf()).env("PATH", path);
        c
    }

    /// Runs `bash -euc script` on this cluster; its stdout, or the test fails with its stderr.
    fn bash(&self, cwd: &Path, script: &str) -> String {
        let o = self.command("bash", cwd).arg("-euc").arg(script).output().expect("bash");
        assert!(o.status.success(), "{script}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    }

    /// Waits for every job to end; the test fails with the controller's log if one does not.
    fn drain(&self, limit: Duration) {
        if let Err(e) = self.wait_idle(limit) {
            let log = std::fs::read_to_string(self.dir.path().join("slurmctld.log")).unwrap_or_default();
            panic!("{e}\nslurmctld.log:\n{}", tail(&log));
        }
    }
}

/// A cluster of the test's own, or `None` (a skip, said) where Slurm or root is missing
/// outside CI.
fn cluster_or_skip() -> Option<Cluster> {
    let root = nix::unistd::Uid::effective().is_root();
    let missing: Vec<&str> = PROGRAMS.into_iter().filter(|p| !on_path(p)).collect();
    if !missing.is_empty() || !root {
        assert!(std::env::var("CI").is_err(), "CI must have Slurm and munge ({missing:?} missing) and be root");
        eprintln!(
            "skipped: the Slurm test needs {PROGRAMS:?} (Debian: slurm-wlm, munge) and root; missing {missing:?}"
        );
        return None;
    }
    match Cluster::start() {
        Ok(c) => Some(c),
        Err(e) => panic!("starting a one-node Slurm: {e}"),
    }
}

fn tail(s: &str) -> String {
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(15)..].join("\n")
}

/// The `sh` blocks of docs/monte-carlo.md's Slurm recipe: the array script and the submission.
fn recipe() -> (String, String) {
    let page =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/monte-carlo.md")).expect("page");
    let from = page.find("As a Slurm array").expect("the Slurm recipe");
    let blocks: Vec<&str> =
        page[from..].split("```sh\n").skip(1).take(2).map(|b| b.split("```").next().unwrap_or("")).collect();
    (blocks[0].to_string(), blocks[1].to_string())
}

/// The page's study, made small: 4 shards of 8 runs over two target ranges.
fn small(text: &str) -> String {
    text.replace("--array=1-8", "--array=1-4")
        .replace("/8\"", "/4\"")
        .replace("--runs 1000", "--runs 8")
        .replace("sensing.target_range=100,150,200", "sensing.target_range=100,150")
}

#[test]
fn the_documented_slurm_recipe_runs_on_a_real_slurm_and_merges_to_the_unsharded_bytes() {
    let (script, submit) = recipe();
    assert!(script.starts_with("#!/bin/bash\n"), "the page's script must start with its #! line:\n{script}");
    let Some(cluster) = cluster_or_skip() else { return };
    let d = tmp();
    std::fs::write(d.path().join("shards.sh"), small(&script)).expect("shards.sh");
    let bin = swarm_exe().parent().expect("the binaries' folder").to_path_buf();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    let o = Command::new("bash")
        .arg("-euc")
        .arg(small(&submit))
        .current_dir(d.path())
        .env("SLURM_CONF", cluster.conf())
        .env("PATH", &path)
        .output()
        .expect("bash");
    assert!(o.status.success(), "submitting: {}", String::from_utf8_lossy(&o.stderr));
    if let Err(e) = cluster.wait_idle(Duration::from_secs(600)) {
        let log = std::fs::read_to_string(cluster.dir.path().join("slurmctld.log")).unwrap_or_default();
        panic!("{e}\nslurmctld.log:\n{}", tail(&log));
    }
    let outs: Vec<String> = std::fs::read_dir(d.path())
        .expect("folder")
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("slurm-"))
        .map(|e| {
            format!("{}:\n{}", e.file_name().to_string_lossy(), std::fs::read_to_string(e.path()).unwrap_or_default())
        })
        .collect();
    let merged = d.path().join("out/mc-fig10-1000");
    assert!(merged.join("runs.csv").is_file(), "the merge job wrote nothing; the jobs said:\n{}", outs.join("\n"));
    // The same study, unsharded, on this machine.
    swarm_ok(
        d.path(),
        &["mc", "fig10", "--runs", "8", "--sweep", "sensing.target_range=100,150", "--out", "unsharded", "-q"],
    );
    for f in ["runs.csv", "conditions.csv", "arrival_curves.png", "arrivals_hist.png"] {
        let a = std::fs::read(merged.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        let b = std::fs::read(d.path().join("unsharded").join(f)).expect("unsharded");
        assert!(a == b, "{f}: the merge of the Slurm shards differs from the unsharded study");
    }
    for i in 1..=4 {
        assert!(d.path().join(format!("shards/{i}/samples.bin")).is_file(), "shard {i}");
    }
    drop(cluster);
}

/// The study of the `--submit` tests: 4 shards of 8 runs over two target ranges.
const STUDY: [&str; 6] = ["mc", "fig10", "--runs", "8", "--sweep", "sensing.target_range=100,150"];

/// The unsharded study's files equal the merged ones, byte for byte.
fn assert_merged_equals_unsharded(merged: &Path, unsharded: &Path) {
    for f in ["runs.csv", "conditions.csv", "comparisons.csv", "arrival_curves.png", "arrivals_hist.png"] {
        let a = std::fs::read(merged.join(f)).unwrap_or_else(|e| panic!("{}: {e}", merged.join(f).display()));
        let b = std::fs::read(unsharded.join(f)).unwrap_or_else(|e| panic!("{}: {e}", unsharded.join(f).display()));
        assert!(a == b, "{f}: the merge of the shards differs from the unsharded study");
    }
}

/// `swarm mc status DIR`'s stdout.
fn status(cluster: &Cluster, cwd: &Path, dir: &str) -> String {
    let o = cluster.command(swarm_exe(), cwd).args(["mc", "status", dir]).output().expect("status");
    assert!(o.status.success(), "swarm mc status: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn submit_slurm_runs_the_shards_as_an_array_and_a_cancelled_task_is_found_and_recovered_byte_for_byte() {
    let Some(cluster) = cluster_or_skip() else { return };
    let d = tmp();
    // The partition is down while the study is submitted, so that shard 3 is cancelled before
    // any task can start (scancel of a pending task: no folder, no log) whatever the machine's load.
    let down = "scontrol update PartitionName=test State=DOWN";
    cluster.bash(d.path(), down);
    let mut args = STUDY.to_vec();
    args.extend(["--submit", "slurm", "--shards", "4", "--cpus-per-task", "2", "--time", "0:10:00"]);
    let o = cluster.command(swarm_exe(), d.path()).args(&args).output().expect("submit");
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "--submit slurm: {}", String::from_utf8_lossy(&o.stderr));
    assert!(said.contains("submitted 4 shards of fig10 as array job"), "{said}");
    let dir = d.path().join("out/mc-fig10-1-shards");
    let sub: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("submission.json")).expect("submission.json"))
            .expect("json");
    let array = sub["jobs"][0].as_str().expect("the array job's id").to_string();
    let pending = status(&cluster, d.path(), "out/mc-fig10-1-shards");
    assert!(pending.contains("  pending  ") && pending.contains("merge: pending"), "{pending}");
    cluster.bash(d.path(), &format!("scancel {array}_3 && scontrol update PartitionName=test State=UP"));
    cluster.drain(Duration::from_secs(600));
    // The merge job ran after every task had ended, and named the shard instead of merging.
    let merge_log = std::fs::read_to_string(dir.join("logs/merge.out")).unwrap_or_default();
    assert!(merge_log.contains("3 of 4 shards are done; not merging"), "logs/merge.out:\n{merge_log}");
    assert!(merge_log.contains("shard 3/4: missing"), "logs/merge.out:\n{merge_log}");
    assert!(!d.path().join("out/mc-fig10-1").exists(), "a merge of 3 shards was written");
    let st = status(&cluster, d.path(), "out/mc-fig10-1");
    for want in [
        "shard   1/4  done",
        "shard   2/4  done",
        "shard   3/4  missing",
        "shard   4/4  done",
        "run shard 3 again with:",
    ] {
        assert!(st.contains(want), "{want:?} not in:\n{st}");
    }
    let again = st.lines().last().expect("the command").trim().to_string();
    assert!(again.contains("--array=3 "), "{again}");
    cluster.bash(d.path(), &again);
    cluster.drain(Duration::from_secs(600));
    let st = status(&cluster, d.path(), "out/mc-fig10-1-shards");
    assert!(st.contains("shard   3/4  done") && st.contains("merge: done"), "{st}");
    let mut whole = STUDY.to_vec();
    whole.extend(["--out", "unsharded", "-q"]);
    swarm_ok(d.path(), &whole);
    assert_merged_equals_unsharded(&d.path().join("out/mc-fig10-1"), &d.path().join("unsharded"));
    drop(cluster);
}

#[test]
fn submit_slurm_runs_a_sharded_study_of_the_python_report_agent_to_the_unsharded_bytes() {
    let Some(py) = crate::python::python() else { return };
    let Some(cluster) = cluster_or_skip() else { return };
    let d = tmp();
    let agent = format!(
        "{} {} --run {{run}} --id {{id}}",
        py.display(),
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/python/report_agent.py").display()
    );
    let study =
        ["mc", "fig10", "--variant", "cooperation", "--runs", "4", "--set", "duration=20", "--agent-command", &agent];
    let mut args = study.to_vec();
    args.extend(["--submit", "slurm", "--shards", "2", "--out", "python study"]);
    let o = cluster.command(swarm_exe(), d.path()).args(&args).output().expect("submit");
    assert!(o.status.success(), "--submit slurm: {}", String::from_utf8_lossy(&o.stderr));
    cluster.drain(Duration::from_secs(600));
    let st = status(&cluster, d.path(), "python study");
    assert!(st.contains("shard   1/2  done") && st.contains("shard   2/2  done") && st.contains("merge: done"), "{st}");
    let mut whole = study.to_vec();
    whole.extend(["--out", "unsharded", "-q"]);
    swarm_ok(d.path(), &whole);
    let merged = d.path().join("python study");
    for f in ["runs.csv", "conditions.csv", "arrival_curves.png", "arrivals_hist.png"] {
        let a = std::fs::read(merged.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        let b = std::fs::read(d.path().join("unsharded").join(f)).expect("unsharded");
        assert!(a == b, "{f}: the merge of the Python agent's shards differs from the unsharded study");
    }
    let runs = std::fs::read_to_string(merged.join("runs.csv")).expect("runs.csv");
    assert!(runs.contains("report_agent.py"), "the study ran the Python agent:\n{runs}");
    drop(cluster);
}
