//! Shared test helpers: a fresh directory per test, the `swarm` binary, scenario loading.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use model::Scenario;
use runner::scenario_source::ScenarioRequest;
use runner::scenario_source::load;

/// The `swarm` executable under test.
pub fn swarm_exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_swarm"))
}

/// A fresh temporary directory, removed on drop.
pub fn tmp() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("mrv-test-").tempdir().expect("temp dir")
}

/// Runs `swarm args…` in `cwd` and returns its output.
pub fn swarm(cwd: &Path, args: &[&str]) -> Output {
    Command::new(swarm_exe()).args(args).current_dir(cwd).output().expect("run swarm")
}

/// Runs `swarm args…` and fails the test with its stderr unless it succeeds.
pub fn swarm_ok(cwd: &Path, args: &[&str]) -> Output {
    let out = swarm(cwd, args);
    assert!(
        out.status.success(),
        "swarm {args:?} failed ({:?}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The stderr of a run as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A built-in scenario (one variant, or the base), with `--set` overrides.
pub fn scenario(name: &str, variant: Option<&str>, set: &[&str]) -> Scenario {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let args = ScenarioRequest::builtin(name, variant, &set);
    let l = load(&args).unwrap_or_else(|e| panic!("{name}: {e:#}"));
    l.runs[0].1.clone()
}

/// Reads `summary.json` of a run folder.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary parses")
}

/// The files of a run folder that must be identical between engines and repetitions.
pub const DETERMINISTIC_FILES: [&str; 6] = ["arrived", "txy", "est_txy", "diff_txy", "xy", "run.bin"];

/// Asserts that two run folders hold the same deterministic bytes (and the same `result`).
pub fn assert_same_run(a: &Path, b: &Path) {
    for f in DETERMINISTIC_FILES {
        let (x, y) = (std::fs::read(a.join(f)), std::fs::read(b.join(f)));
        let (x, y) = (
            x.unwrap_or_else(|e| panic!("{}: {e}", a.join(f).display())),
            y.unwrap_or_else(|e| panic!("{}: {e}", b.join(f).display())),
        );
        if x != y {
            let first = x.iter().zip(&y).position(|(p, q)| p != q).unwrap_or(x.len().min(y.len()));
            panic!(
                "{f} differs between {} and {} (sizes {} / {}, first difference at byte {first})",
                a.display(),
                b.display(),
                x.len(),
                y.len()
            );
        }
    }
    assert_eq!(summary(a)["result"], summary(b)["result"], "summary.json result differs");
}

/// `swarm run SCENARIO… run_flags` (its own run id, lockstep, a 20 s deadline unless the flags
/// give one) and `swarm sim SCENARIO… sim_flags` write the same bytes, and the run leaves
/// nothing behind. Returns the folder (run in `run/`, sim in `sim/`) and the run's summary.
pub fn run_equals_sim(
    scenario: &[&str],
    run_flags: &[&str],
    sim_flags: &[&str],
) -> (tempfile::TempDir, serde_json::Value) {
    let d = tmp();
    let g = RunGuard::new();
    let mut run = vec!["run"];
    run.extend_from_slice(scenario);
    run.extend_from_slice(&["--run", &g.id, "--out", "run", "-q"]);
    if !run_flags.contains(&"--deadline-ms") {
        run.extend_from_slice(&["--deadline-ms", "20000"]);
    }
    run.extend_from_slice(run_flags);
    swarm_ok(d.path(), &run);
    let mut sim = vec!["sim"];
    sim.extend_from_slice(scenario);
    sim.extend_from_slice(&["--out", "sim", "-q"]);
    sim.extend_from_slice(sim_flags);
    swarm_ok(d.path(), &sim);
    assert_same_run(&d.path().join("run"), &d.path().join("sim"));
    g.assert_clean();
    let s = summary(&d.path().join("run"));
    (d, s)
}

/// Kills the world of a running run with SIGKILL and asserts that its `agents` agents all exit
/// within 2 s (the time is printed: 22-61 ms for 40 Rust or Python agents on an idle 2-core
/// machine), Rust agents each saying why on the world's stderr; `swarm clean` then removes what the
/// dead world left, and nothing of the run remains. `files_left`: the run's files must still be
/// there for `swarm clean` (Rust agents leave them; the Python kit's last agent removes them).
pub fn kill_world_and_expect_agents_gone(cwd: &Path, g: &RunGuard, world: Spawned, agents: usize, files_left: bool) {
    let _ = Command::new("kill").args(["-9", &world.pid().to_string()]).status();
    let t = std::time::Instant::now();
    assert!(eventually(10.0, || g.processes().is_empty()), "agents outlived the world: {:?}", g.processes());
    let gone = t.elapsed().as_secs_f64();
    eprintln!("all {agents} agents gone {gone:.3} s after the world's SIGKILL");
    // The aim is 0.5 s (measured: 25-61 ms); the bound is wide for a loaded 2-core machine, and
    // still catches the 2.2 s of the kit that cleaned up before it exited.
    assert!(gone < 2.0, "agents outlived their killed world by {gone:.3} s");
    let err = stderr(&world.wait());
    if files_left {
        // Rust agents write to the world's terminal themselves; a program of `--agent-command`
        // writes through the world (which prefixes its lines), so its last words die with it.
        assert_eq!(err.matches("is gone; exiting").count(), agents, "every agent says why it exits:\n{err}");
        assert!(!g.files().is_empty(), "the dead world could not remove its files");
        let c = swarm_ok(cwd, &["clean", "--run", &g.id]);
        assert!(String::from_utf8_lossy(&c.stdout).contains("removed"));
    } else {
        // A process is gone from /proc's command lines once its memory is released, but its
        // iceoryx2 node stays alive (its lock file held) until its files are closed, a moment
        // later in the kernel's exit: a `swarm clean` in between rightly leaves the run alone
        // ("live (1 nodes)"; 1 of 4 CI runs of the start-up kill). Clean until it removes.
        let mut said = String::new();
        let cleaned = eventually(5.0, || {
            said = String::from_utf8_lossy(&swarm_ok(cwd, &["clean", "--run", &g.id]).stdout).into_owned();
            g.files().is_empty()
        });
        assert!(cleaned, "swarm clean left the dead run's files: {said}");
    }
    g.assert_clean();
}

/// A run id of its own for one test; on drop, every process of the run is killed and every
/// file of its namespace removed, so a failing test leaves nothing behind.
pub struct RunGuard {
    pub id: String,
}

static RUN_COUNTER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

impl RunGuard {
    pub fn new() -> Self {
        let n = RUN_COUNTER.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        Self { id: format!("t{}-{n}", std::process::id()) }
    }

    /// A guard for a given run id (e.g. one that must stay empty).
    pub fn named(id: &str) -> Self {
        Self { id: id.to_string() }
    }

    /// Pids of processes whose command line names this run.
    pub fn processes(&self) -> Vec<u32> {
        let needle = format!("--run\0{}\0", self.id);
        let mut out = Vec::new();
        if let Ok(entries) = std::fs::read_dir("/proc") {
            for e in entries.flatten() {
                let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
                if let Ok(cmd) = std::fs::read(e.path().join("cmdline"))
                    && String::from_utf8_lossy(&cmd).contains(&needle)
                {
                    // A zombie has an empty cmdline, so anything found here is really running.
                    out.push(pid);
                }
            }
        }
        out
    }

    /// The first process of this run whose command line (arguments joined by NUL) contains `part`.
    pub fn process_with(&self, part: &str) -> Option<u32> {
        self.processes().into_iter().find(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| String::from_utf8_lossy(&c).contains(part))
        })
    }

    /// The process of agent `id`: the one named `agent ID` (a fork of its program's fork
    /// server, which has the server's command line: `/proc/PID/comm`), or else the one whose
    /// command line has `--id ID`.
    pub fn agent(&self, id: u32) -> Option<u32> {
        let comm = |pid: &u32| std::fs::read_to_string(format!("/proc/{pid}/comm")).unwrap_or_default();
        let named = format!("agent {id}");
        let all = self.processes();
        if let Some(&pid) = all.iter().find(|pid| comm(pid).trim_end() == named) {
            return Some(pid);
        }
        let part = format!("--id\0{id}\0");
        all.into_iter().find(|pid| {
            !comm(pid).starts_with("agent")
                && std::fs::read(format!("/proc/{pid}/cmdline"))
                    .is_ok_and(|c| String::from_utf8_lossy(&c).contains(&part))
        })
    }

    /// Files of this run in `/dev/shm` (its iceoryx2 root path included).
    pub fn files(&self) -> Vec<PathBuf> {
        let mut out = Vec::new();
        let prefix = format!("mrv_{}_", self.id);
        if let Ok(entries) = std::fs::read_dir("/dev/shm") {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix) {
                    out.push(e.path());
                }
            }
        }
        out
    }

    /// Asserts that no process and no file of the run remains (processes get 3 s to exit).
    pub fn assert_clean(&self) {
        let t = std::time::Instant::now();
        while !self.processes().is_empty() && t.elapsed() < std::time::Duration::from_secs(3) {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        assert!(self.processes().is_empty(), "processes of run {} remain: {:?}", self.id, self.processes());
        assert!(self.files().is_empty(), "files of run {} remain: {:?}", self.id, self.files());
    }
}

impl Drop for RunGuard {
    fn drop(&mut self) {
        for pid in self.processes() {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        }
        for f in self.files() {
            let _ = if f.is_dir() { std::fs::remove_dir_all(&f) } else { std::fs::remove_file(&f) };
        }
    }
}

/// A `swarm` child that is killed (and reaped) when dropped.
pub struct Spawned(Option<std::process::Child>);

impl Spawned {
    pub fn new(cwd: &Path, args: &[&str]) -> Self {
        Self::with_env(cwd, args, &[])
    }

    pub fn with_env(cwd: &Path, args: &[&str], env: &[(&str, &str)]) -> Self {
        let mut c = Command::new(swarm_exe());
        c.args(args).current_dir(cwd).stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped());
        for (k, v) in env {
            c.env(k, v);
        }
        Self(Some(c.spawn().expect("spawn swarm")))
    }

    /// Waits for the process and returns its output.
    pub fn wait(mut self) -> Output {
        self.0.take().expect("child").wait_with_output().expect("wait")
    }

    /// Whether the process has ended (it is reaped here if so; `wait` still returns its output).
    pub fn exited(&mut self) -> bool {
        self.0.as_mut().is_some_and(|c| c.try_wait().ok().flatten().is_some())
    }

    pub fn pid(&self) -> u32 {
        self.0.as_ref().map_or(0, |c| c.id())
    }

    /// The exit status if the process has ended (its output stays readable through `wait`).
    pub fn try_wait(&mut self) -> Option<std::process::ExitStatus> {
        self.0.as_mut().and_then(|c| c.try_wait().ok().flatten())
    }
}

impl Drop for Spawned {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Waits until `f` holds, up to `secs`.
pub fn eventually(secs: f64, mut f: impl FnMut() -> bool) -> bool {
    let t = std::time::Instant::now();
    while t.elapsed().as_secs_f64() < secs {
        if f() {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    f()
}

/// `txy` as (t text, id) → (x, y, θ).
pub fn txy(dir: &Path) -> std::collections::HashMap<(u64, usize), [f64; 3]> {
    let text = std::fs::read_to_string(dir.join("txy")).expect("txy");
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let t: f64 = v[0].parse().expect("t");
            ((t.to_bits(), v[1].parse().expect("id")), [v[2], v[3], v[4]].map(|x| x.parse().expect("pose")))
        })
        .collect()
}
