//! SIGINT and SIGTERM in every mode: it stops soon, writes what it has (marked incomplete),
//! leaves no half file and no shared memory, and exits 130. (`sim`, `run` and `mc` have their
//! own tests in `cli.rs`, `run.rs` and `mc.rs`.)

use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use crate::util::{RunGuard, eventually, swarm_exe, swarm_ok, tmp};

/// SIGINT and SIGTERM are caught (bits 2 and 15 of `SigCgt`): a signal now is the mode's to
/// answer, not the default action's.
fn handlers_installed(pid: u32) -> bool {
    let Ok(status) = std::fs::read_to_string(format!("/proc/{pid}/status")) else { return false };
    status
        .lines()
        .find_map(|l| l.strip_prefix("SigCgt:"))
        .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
        .is_some_and(|mask| mask & (1 << 1) != 0 && mask & (1 << 14) != 0)
}

fn spawn(cwd: &Path, args: &[&str]) -> Child {
    Command::new(swarm_exe())
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn swarm")
}

/// Waits for `ready` (and the handlers), sends `sig`, and returns the exit status, the seconds
/// from the signal to the exit, and what the process printed.
fn interrupt(mut child: Child, sig: &str, ready: impl Fn() -> bool) -> (ExitStatus, f64, String, String) {
    let pid = child.id();
    let started = eventually(120.0, || {
        if child.try_wait().ok().flatten().is_some() {
            return true;
        }
        handlers_installed(pid) && ready()
    });
    assert!(started, "never got ready");
    assert!(child.try_wait().ok().flatten().is_none(), "ended before it could be signalled");
    let _ = Command::new("kill").args([sig, &pid.to_string()]).status();
    let t = Instant::now();
    let out = child.wait_with_output().expect("wait");
    let secs = t.elapsed().as_secs_f64();
    let (o, e) = (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned());
    eprintln!("stopped {secs:.3} s after kill {sig}; stderr:\n{e}");
    (out.status, secs, o, e)
}

/// Seconds a mode may take to stop after the signal in a test: the promise is 1 s, the margin
/// is for a loaded 2-core machine (the measured time is printed).
const STOP_WITHIN_S: f64 = 5.0;

/// No file under `dir` (recursively) is a temporary left behind or a 0-byte final file.
fn no_half_files(dir: &Path) {
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            assert!(!name.contains(".partial"), "a temporary file was left: {}", p.display());
            assert!(p.metadata().is_ok_and(|m| m.len() > 0), "a 0-byte file: {}", p.display());
        }
    }
}

/// `swarm world` waiting for its agents, and `swarm agent` waiting for its world: 130 on
/// SIGINT (the agent 143 on SIGTERM, its documented status), nothing left in `/dev/shm`.
#[test]
fn world_and_agent_stop_on_a_signal_while_they_wait() {
    let d = tmp();
    for sig in ["-INT", "-TERM"] {
        let g = RunGuard::new();
        let child =
            spawn(d.path(), &["world", "fig10", "--variant", "cooperation", "--run", &g.id, "--out", "w", "-q"]);
        let spec = format!("/dev/shm/mrv_{}_root", g.id);
        let (status, secs, _, err) = interrupt(child, sig, || Path::new(&spec).exists());
        assert_eq!(status.code(), Some(130), "world, kill {sig}: {err}");
        assert!(secs < STOP_WITHIN_S, "world, kill {sig}: {secs} s");
        assert!(err.contains("interrupted"), "world, kill {sig}: says so: {err}");
        assert!(!d.path().join("w.partial").exists() && !d.path().join("w").exists(), "no empty run folder");
        g.assert_clean();

        let g = RunGuard::new();
        let child = spawn(d.path(), &["agent", "--run", &g.id, "--id", "0", "--join-timeout", "60"]);
        let (status, secs, _, err) = interrupt(child, sig, || !g.files().is_empty());
        let want = if sig == "-INT" { 130 } else { 143 };
        assert_eq!(status.code(), Some(want), "agent, kill {sig}: {err}");
        assert!(secs < STOP_WITHIN_S, "agent, kill {sig}: {secs} s");
        g.assert_clean();
    }
}

/// `swarm study`: the sections that finished are written to `study.md`, marked incomplete.
#[test]
fn study_stops_on_a_signal_and_writes_the_sections_it_has() {
    let d = tmp();
    let child = spawn(d.path(), &["study", "--runs", "40", "--out", "s", "--quiet"]);
    let (status, secs, _, err) = interrupt(child, "-INT", || {
        std::thread::sleep(Duration::from_millis(1500));
        true
    });
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(secs < STOP_WITHIN_S, "{secs} s");
    let md = std::fs::read_to_string(d.path().join("s/study.md")).expect("study.md written");
    assert!(md.starts_with("# Study (incomplete: interrupted)") && md.contains("complete: false"), "{md}");
    no_half_files(&d.path().join("s"));
}

/// `swarm bench`: the rows that finished are printed and written, marked incomplete, whether
/// the signal comes in the engine's rows or among lockstep's runs and bare fan-outs (where a
/// section went on to its next run, whose agents then sat out the 2 s grace: 3-9 s to stop).
#[test]
fn bench_stops_on_a_signal_and_keeps_the_rows_it_has() {
    let cases: [(&[&str], &str, u64); 3] = [
        (&["--only", "engine,lockstep"], "-TERM", 1500),
        (&["--quick", "--only", "lockstep"], "-INT", 1200),
        (&["--quick", "--only", "lockstep"], "-INT", 2500),
    ];
    for (flags, sig, after_ms) in cases {
        let d = tmp();
        let args: Vec<&str> =
            ["bench"].into_iter().chain(flags.iter().copied()).chain(["--markdown", "b.md"]).collect();
        let child = spawn(d.path(), &args);
        let (status, secs, out, err) = interrupt(child, sig, || {
            std::thread::sleep(Duration::from_millis(after_ms));
            true
        });
        assert_eq!(status.code(), Some(130), "{args:?} {sig} after {after_ms} ms: {err}");
        assert!(secs < STOP_WITHIN_S, "{args:?} {sig} after {after_ms} ms: {secs} s");
        assert!(out.contains("**Incomplete**"), "{out}");
        let md = std::fs::read_to_string(d.path().join("b.md")).expect("b.md written");
        assert!(md.contains("**Incomplete**"), "{md}");
        no_half_files(d.path());
    }
}

/// `swarm plot`, `view` and `export` on a large recording: 130, and no figure, page or MCAP
/// file half written (each is whole under its name or absent).
#[test]
fn plot_view_and_export_stop_on_a_signal_and_leave_no_half_file() {
    let d = tmp();
    swarm_ok(
        d.path(),
        &["sim", "fig10", "--variant", "cooperation", "--set", "swarm.count=200", "--set", "duration=1500"]
            .into_iter()
            .chain(["--set", "output.figures=[]", "--set", "output.tracks=false", "--out", "big", "-q"])
            .collect::<Vec<_>>(),
    );
    let run = d.path().join("big");
    let mut modes = vec![vec!["plot", "big"], vec!["view", "big"]];
    if cfg!(feature = "foxglove") {
        modes.push(vec!["export", "big", "--mcap"]);
    }
    for args in modes {
        for f in ["fig10.png", "fig11.png", "view.html", "run.mcap"] {
            let _ = std::fs::remove_file(run.join(f));
        }
        let child = spawn(d.path(), &args);
        let (status, secs, _, err) = interrupt(child, "-INT", || true);
        assert_eq!(status.code(), Some(130), "swarm {args:?}: {err}");
        assert!(secs < STOP_WITHIN_S, "swarm {args:?}: {secs} s");
        assert_eq!(err.lines().filter(|l| l.starts_with("swarm:")).count(), 1, "swarm {args:?}: one line: {err}");
        // Stopped mid-way by the mode itself, not finished and then reported by `main`.
        assert!(!err.contains("the work had finished"), "swarm {args:?} did not stop: {err}");
        let written: Vec<&str> =
            ["fig10.png", "fig11.png", "view.html", "run.mcap"].into_iter().filter(|f| run.join(f).exists()).collect();
        assert!(written.is_empty(), "swarm {args:?} finished its files though signalled at its start: {written:?}");
        no_half_files(&run);
    }
}

/// `swarm clean` over many dead runs: 130, and it says how far it got.
#[test]
fn clean_stops_on_a_signal() {
    let d = tmp();
    let guards: Vec<RunGuard> = (0..3000).map(|_| RunGuard::new()).collect();
    for g in &guards {
        std::fs::write(format!("/dev/shm/mrv_{}_left", g.id), b"x").expect("a dead run's file");
    }
    let mut args = vec!["clean".to_string()];
    for g in &guards {
        args.extend(["--run".to_string(), g.id.clone()]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let child = spawn(d.path(), &args);
    let (status, secs, out, err) = interrupt(child, "-TERM", || true);
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(secs < STOP_WITHIN_S, "{secs} s");
    assert!(out.contains("dead runs cleaned") || err.contains("interrupted"), "{out}{err}");
    // It stopped between runs: the line says so, and dead runs are left for the next clean.
    assert!(out.contains("(interrupted)"), "clean did not stop between runs: {out}");
    assert!(guards.iter().any(|g| !g.files().is_empty()), "clean went through every run though signalled at its start");
}
