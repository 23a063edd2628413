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
        // Ports of this test process's own, so that a second checkout's tests do not meet it.
        let port = 20_000 + (std::process::id() % 20_000) as u16 * 2;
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
    let root = nix::unistd::Uid::effective().is_root();
    let missing: Vec<&str> = PROGRAMS.into_iter().filter(|p| !on_path(p)).collect();
    if !missing.is_empty() || !root {
        assert!(std::env::var("CI").is_err(), "CI must have Slurm and munge ({missing:?} missing) and be root");
        eprintln!(
            "skipped: the Slurm test needs {PROGRAMS:?} (Debian: slurm-wlm, munge) and root; missing {missing:?}"
        );
        return;
    }
    let (script, submit) = recipe();
    assert!(script.starts_with("#!/bin/bash\n"), "the page's script must start with its #! line:\n{script}");
    let cluster = match Cluster::start() {
        Ok(c) => c,
        Err(e) => panic!("starting a one-node Slurm: {e}"),
    };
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
