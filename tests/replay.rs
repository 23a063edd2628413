//! `swarm replay`: real-time runs under a CPU hog, with a planned stop (late answers) and an
//! unplanned `kill -9`, replayed in lockstep byte for byte, for the built-in agent and the
//! Python report agent; a what-if with other programs; `--until` with every agent alive; a
//! non-deterministic agent named at its first differing tick.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use crate::python::python;
use crate::util::{RunGuard, Spawned, eventually, stderr, summary, swarm, swarm_exe, tmp};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `--agent-command` value: `py script extra…` (repo-relative script) for MRVs `ids`.
fn kit_agent(py: &Path, ids: &str, script: &str, extra: &str) -> String {
    format!("{ids}={} {} {extra} --run {{run}} --id {{id}}", py.display(), repo().join(script).display())
}

/// Busy threads for as long as it lives: the machine the real-time run meets is a loaded one.
struct CpuHog(Arc<AtomicBool>, Vec<std::thread::JoinHandle<()>>);

impl CpuHog {
    fn new(threads: usize) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let handles = (0..threads)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                    }
                })
            })
            .collect();
        Self(stop, handles)
    }
}

impl Drop for CpuHog {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
        for h in self.1.drain(..) {
            let _ = h.join();
        }
    }
}

/// `swarm run fig10 --variant cooperation --realtime S extra…` under a CPU hog, with agent
/// `kill` (if any) SIGKILLed from outside about `kill_after` into its run; the folder.
fn real_time_run(dir: &Path, speedup: &str, extra: &[&str], kill: Option<(u32, Duration)>) -> PathBuf {
    let guard = RunGuard::new();
    let out = dir.join("rt");
    let out_s = out.display().to_string();
    let mut args = vec!["run", "fig10", "--variant", "cooperation", "--realtime", speedup, "--run", &guard.id];
    args.extend(["--set", "output.figures=[]", "--out", &out_s, "-q"]);
    args.extend(extra);
    // One busy thread: late answers come from the planned stops; the hog adds the machine's
    // own, without starving the tests that run beside this one.
    let hog = CpuHog::new(1);
    let mut world = Spawned::new(dir, &args);
    if let Some((id, after)) = kill {
        let found = eventually(120.0, || guard.agent(id).is_some() || world.exited());
        assert!(found, "agent {id} never started");
        // Joined and ticking by then (the join takes a fraction of a second).
        std::thread::sleep(after);
        let pid = guard.agent(id).expect("the agent to kill");
        let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
    }
    let o = world.wait();
    drop(hog);
    assert!(o.status.success(), "the real-time run failed ({}):\n{}", o.status, stderr(&o));
    guard.assert_clean();
    assert!(out.join("schedule.bin").is_file(), "a real-time run writes schedule.bin");
    out
}

/// `swarm replay rec --out dir/name extra…` in its own namespace; its output and folder.
fn replay(dir: &Path, rec: &Path, name: &str, extra: &[&str]) -> (Output, PathBuf) {
    let guard = RunGuard::new();
    let out = dir.join(name);
    let (rec_s, out_s) = (rec.display().to_string(), out.display().to_string());
    let mut args = vec!["replay", &rec_s, "--out", &out_s, "--run", &guard.id];
    args.extend(extra);
    let o = swarm(dir, &args);
    guard.assert_clean();
    (o, out)
}

/// The files a replay reproduces, and `summary.json`'s result, equal in both folders.
fn assert_replayed(rec: &Path, rep: &Path) {
    for f in ["txy", "est_txy", "arrived", "events.csv"] {
        let (a, b) = (std::fs::read(rec.join(f)).unwrap(), std::fs::read(rep.join(f)).unwrap());
        assert!(a == b, "{f} differs between the real-time run and its replay");
    }
    assert_eq!(summary(rec)["result"], summary(rep)["result"], "summary.json's result differs");
}

/// Late commands the real-time run applied (every agent's `late`).
fn late_applied(rec: &Path) -> u64 {
    let s = summary(rec);
    s["processes"]["agents"].as_array().unwrap().iter().map(|a| a["late"].as_u64().unwrap_or(0)).sum()
}

fn events(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("events.csv")).unwrap()
}

#[test]
fn a_loaded_real_time_run_with_a_kill_replays_byte_for_byte() {
    let dir = tmp();
    // A planned stop of agent 7 (its backlog is answered late after the continue), a CPU hog,
    // a kill -9 of agent 5 about 1.5 s into a 2.5 s run, and a restart 20 s later.
    let rec = real_time_run(
        dir.path(),
        "100",
        &["--freeze", "7@60..64", "--restart-after", "20"],
        Some((5, Duration::from_millis(1500))),
    );
    let ev = events(&rec);
    assert!(ev.lines().any(|l| l.contains(",5,died,waitpid,")), "agent 5's unplanned death is in events.csv:\n{ev}");
    assert!(ev.contains(",7,continue,plan,"), "agent 7 was continued:\n{ev}");
    assert!(late_applied(&rec) > 0, "the run applied late answers");
    let (o, rep) = replay(dir.path(), &rec, "replay", &[]);
    assert!(o.status.success(), "the replay failed ({}):\n{}", o.status, stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("equal the recorded run's, byte for byte"));
    assert_replayed(&rec, &rep);
    assert_eq!(summary(&rep)["engine"], "replay");
}

#[test]
fn the_python_report_agent_replays_byte_for_byte_and_a_what_if_swaps_programs() {
    let Some(py) = python() else { return };
    let dir = tmp();
    let report = kit_agent(py, "0..7", "examples/python/report_agent.py", "");
    // Agent 3's planned stop forces late answers of a Python agent; agent 2 is killed.
    let rec = real_time_run(
        dir.path(),
        "50",
        &["--agent-command", &report, "--freeze", "3@40..44"],
        Some((2, Duration::from_millis(3000))),
    );
    let ev = events(&rec);
    assert!(ev.lines().any(|l| l.contains(",2,died,waitpid,")), "agent 2's unplanned death:\n{ev}");
    let ages = &summary(&rec)["processes"]["agents"][3];
    assert!(ages["late"].as_u64().unwrap_or(0) > 0, "agent 3 (Python) answered late: {ages}");
    // The recorded program runs again because it is given again (a recording's programs are
    // started only with consent).
    let (o, rep) = replay(dir.path(), &rec, "replay", &["--agent-command", &report]);
    assert!(o.status.success(), "the replay failed ({}):\n{}", o.status, stderr(&o));
    assert_replayed(&rec, &rep);
    // Interrupted mid-run, a replay says it was, and blames no agent for the tick it cut short.
    let guard = RunGuard::new();
    let cut = dir.path().join("cut");
    let (rec_s, cut_s) = (rec.display().to_string(), cut.display().to_string());
    let child = Command::new(swarm_exe())
        .args(["replay", &rec_s, "--out", &cut_s, "--run", &guard.id, "--agent-command", &report])
        .current_dir(dir.path())
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let ticking = || std::fs::metadata(dir.path().join("cut.partial").join("txy")).is_ok_and(|m| m.len() > 20_000);
    assert!(eventually(60.0, ticking), "the replay never ticked");
    let _ = Command::new("kill").args(["-INT", &child.id().to_string()]).status();
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(!stderr(&o).contains("differs"), "an interrupted replay blames nobody:\n{}", stderr(&o));
    guard.assert_clean();
    // What-if: the same schedule with the built-in agent in place of the Python one gives the
    // same bytes (the two compute the same), and with another program for MRV 4 it does not.
    let builtin = "0..7=mrv-agent --run {run} --id {id}";
    let (o, same) = replay(dir.path(), &rec, "builtin", &["--agent-command", builtin]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_replayed(&rec, &same);
    let faulty = kit_agent(py, "4", "tests/python/faulty_agent.py", "--fault nan@30");
    // MRV 4 alone replaced: the recorded program still runs the others, which needs consent.
    let (o, other) = replay(dir.path(), &rec, "faulty", &["--agent-command", &faulty, "--trust-recorded-programs"]);
    assert!(o.status.success(), "a what-if replay that differs still ends well:\n{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("differs from the recorded run") && out.contains("changed agents"), "{out}");
    assert_ne!(std::fs::read(rec.join("txy")).unwrap(), std::fs::read(other.join("txy")).unwrap());
}

#[test]
fn a_non_deterministic_agent_is_named_at_its_first_differing_tick() {
    let Some(py) = python() else { return };
    let dir = tmp();
    let clock = kit_agent(py, "3", "tests/python/faulty_agent.py", "--fault clock@20");
    let rec = real_time_run(dir.path(), "100", &["--agent-command", &clock, "--set", "duration=40"], None);
    let (o, _) = replay(dir.path(), &rec, "replay", &["--agent-command", &clock]);
    assert_eq!(o.status.code(), Some(3), "a replay that differs exits 3:\n{}", stderr(&o));
    let err = stderr(&o);
    let line = err.lines().find(|l| l.contains("the answer of agent 3 differs")).unwrap_or_else(|| panic!("{err}"));
    let tick: u64 = line.split("tick ").nth(1).and_then(|r| r.split(' ').next()).unwrap().parse().unwrap();
    assert!((20..30).contains(&tick), "named at tick {tick}: {line}");
    assert!(err.contains("goes on with the new answers"), "{err}");
    let (o, stopped) = replay(dir.path(), &rec, "stopped", &["--on-divergence", "stop", "--trust-recorded-programs"]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let s = summary(&stopped);
    assert_eq!(s["complete"], false);
    assert_eq!(s["result"]["last_tick"], tick, "the replay stopped at the tick it named");
}

#[test]
fn until_pauses_the_replay_with_every_agent_alive() {
    let dir = tmp();
    let rec = real_time_run(dir.path(), "250", &["--set", "duration=80", "--kill", "6@10"], None);
    let log = dir.path().join("replay.log");
    // `swarm replay rec --until 50 --out dir/name`, its stderr in `log`.
    let until_50 = |guard: &RunGuard, name: &str, stdin: Stdio| {
        Command::new(swarm_exe())
            .args(["replay", &rec.display().to_string(), "--until", "50", "--run", &guard.id])
            .args(["--out", &dir.path().join(name).display().to_string()])
            .current_dir(dir.path())
            .stdin(stdin)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap()
    };
    let guard = RunGuard::new();
    let out = dir.path().join("paused");
    // A stdin that stays open and says nothing: the pause holds (a closed one would go on).
    let mut child = until_50(&guard, "paused", Stdio::piped());
    let _open_stdin = child.stdin.take();
    let paused = || std::fs::read_to_string(&log).unwrap_or_default();
    assert!(eventually(120.0, || paused().contains("agent:pid ")), "never paused:\n{}", paused());
    let text = paused();
    assert!(text.contains("replay paused after tick 50") && text.contains("gdb -p"), "{text}");
    let pids: Vec<(u32, u32)> = text
        .lines()
        .find_map(|l| l.strip_prefix("agent:pid "))
        .unwrap()
        .split(' ')
        .map(|p| {
            let (id, pid) = p.split_once(':').unwrap();
            (id.parse().unwrap(), pid.parse().unwrap())
        })
        .collect();
    // 39 agents: the one killed at tick 25 is not listed.
    assert_eq!(pids.len(), 39, "{text}");
    assert!(!pids.iter().any(|&(id, _)| id == 6), "{text}");
    std::thread::sleep(Duration::from_millis(300));
    for &(id, pid) in &pids {
        assert!(guard.processes().contains(&pid), "agent {id} (pid {pid}) is alive while paused");
    }
    let _ = Command::new("kill").args(["-INT", &child.id().to_string()]).status();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "Ctrl-C ends the paused replay:\n{}", paused());
    let s = summary(&out);
    assert_eq!((s["complete"].as_bool(), s["result"]["last_tick"].as_u64()), (Some(false), Some(50)));
    guard.assert_clean();
    // Enter goes on: the replay ends as a whole one, equal to the run.
    let guard = RunGuard::new();
    let out = dir.path().join("resumed");
    let mut child = until_50(&guard, "resumed", Stdio::piped());
    assert!(eventually(120.0, || paused().contains("agent:pid ")), "never paused:\n{}", paused());
    use std::io::Write as _;
    child.stdin.take().unwrap().write_all(b"\n").unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", paused());
    assert!(paused().contains("replay goes on from tick 51"), "{}", paused());
    assert!(String::from_utf8_lossy(&o.stdout).contains("byte for byte"));
    assert_replayed(&rec, &out);
    guard.assert_clean();
}

#[test]
fn a_python_agent_steps_under_pdb_in_a_replay() {
    let Some(py) = python() else { return };
    let dir = tmp();
    let report = kit_agent(py, "0..3", "examples/python/report_agent.py", "");
    let rec = real_time_run(dir.path(), "100", &["--agent-command", &report, "--set", "duration=40"], None);
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let guard = RunGuard::new();
    let out = dir.path().join("debugged");
    let pdb = format!("2@30:{port}");
    let (rec_s, out_s) = (rec.display().to_string(), out.display().to_string());
    let replay = Spawned::with_env(
        dir.path(),
        &["replay", &rec_s, "--out", &out_s, "--run", &guard.id, "--deadline-ms", "600000", "--agent-command", &report],
        &[("MRV_PDB", &pdb)],
    );
    let mut conn = None;
    assert!(
        eventually(120.0, || {
            conn = std::net::TcpStream::connect(("127.0.0.1", port)).ok();
            conn.is_some()
        }),
        "agent 2's pdb never listened"
    );
    let mut conn = conn.unwrap();
    // A session that never ends fails the test instead of hanging it.
    conn.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    use std::io::{Read as _, Write as _};
    conn.write_all(b"p s.header.tick\nc\n").unwrap();
    let mut session = Vec::new();
    let read = conn.read_to_end(&mut session);
    let session = String::from_utf8_lossy(&session).into_owned();
    assert!(read.is_ok(), "the pdb session did not end after `c` ({read:?}):\n{session}");
    assert!(session.contains("(Pdb)") && session.lines().any(|l| l.trim().ends_with("30")), "{session}");
    let o = replay.wait();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("pdb waits on 127.0.0.1"), "{}", stderr(&o));
    assert_replayed(&rec, &out);
    guard.assert_clean();
}

#[test]
fn a_replay_of_what_has_no_schedule_is_refused_naming_the_file() {
    let dir = tmp();
    let out = dir.path().join("lockstep");
    let o = swarm(
        dir.path(),
        &["sim", "fig10", "--variant", "cooperation", "--set", "duration=4", "--out", &out.display().to_string(), "-q"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = swarm(dir.path(), &["replay", &out.display().to_string()]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("schedule.bin") && err.contains("--realtime"), "{err}");
    std::fs::write(out.join("schedule.bin"), b"MRVSCHD\x01\x05").unwrap();
    let o = swarm(dir.path(), &["replay", &out.display().to_string()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("schedule.bin: corrupt schedule"), "{}", stderr(&o));
}

#[test]
fn the_study_replays_every_real_run_exactly() {
    let dir = tmp();
    let out = dir.path().join("study");
    let hog = CpuHog::new(1);
    let o = swarm(
        dir.path(),
        &[
            "study",
            "--runs",
            "2",
            "--realtime-speeds",
            "500",
            "--realtime-budget",
            "2",
            "--out",
            &out.display().to_string(),
            "-q",
        ],
    );
    drop(hog);
    assert!(o.status.success(), "{}", stderr(&o));
    let page = std::fs::read_to_string(out.join("study.md")).unwrap();
    let row = page.lines().find(|l| l.starts_with("| 500× |")).unwrap_or_else(|| panic!("no 500× row:\n{page}"));
    assert!(row.ends_with("| 2 / 2 |"), "every real run replayed exactly: {row}");
    assert!(page.contains("the exact replay reproduced the arrivals"), "{page}");
}

/// A recording is input from a stranger: `--out` into it is refused and leaves it whole; the
/// programs its command line names run only when given again (an edited argv cannot start a
/// program); another run's schedule is refused as such; damaged schedules exit 2 in one line,
/// none hangs; `--until` with a closed stdin goes on.
#[test]
fn a_recording_is_input_from_a_stranger() {
    let dir = tmp();
    let rec = real_time_run(dir.path(), "250", &["--set", "duration=30", "--kill", "6@10"], None);
    let rec_s = rec.display().to_string();
    let before = std::fs::read(rec.join("schedule.bin")).unwrap();
    for out in [rec.clone(), rec.join("inside")] {
        let o = swarm(dir.path(), &["replay", &rec_s, "--out", &out.display().to_string()]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("never into the recording"), "{}", stderr(&o));
    }
    assert_eq!(std::fs::read(rec.join("schedule.bin")).unwrap(), before, "the recording is whole");
    assert!(!rec.join("inside").exists());
    // An edited command line: a program the run never had.
    let pwned = dir.path().join("PWNED");
    let mut s = runtime::schedule::Schedule::read(&rec.join("schedule.bin")).unwrap();
    s.argv.extend(["--agent-command".into(), format!("0..0=/bin/sh -c 'touch {}'", pwned.display())]);
    let edited = dir.path().join("edited");
    std::fs::create_dir_all(&edited).unwrap();
    for f in ["summary.json", "run.bin", "txy", "arrived", "events.csv", "est_txy"] {
        std::fs::copy(rec.join(f), edited.join(f)).unwrap();
    }
    s.write(&edited.join("schedule.bin")).unwrap();
    let o = swarm(dir.path(), &["replay", &edited.display().to_string(), "--out", "edited-replay"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--trust-recorded-programs") && stderr(&o).contains("touch"), "{}", stderr(&o));
    assert!(!pwned.exists() && !dir.path().join("edited-replay").exists(), "nothing ran, nothing was written");
    // Another run's schedule, beside this run's files.
    std::fs::create_dir_all(dir.path().join("b")).unwrap();
    let other = real_time_run(&dir.path().join("b"), "250", &["--set", "duration=30"], None);
    std::fs::copy(rec.join("schedule.bin"), other.join("schedule.bin")).unwrap();
    let o = swarm(dir.path(), &["replay", &other.display().to_string(), "--out", "other-replay"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("another run's schedule"), "{}", stderr(&o));
    // Damaged schedules through the command: each a refusal in one line, none a hang.
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = |n: usize| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state % n as u64) as usize
    };
    let damaged = dir.path().join("damaged");
    std::fs::create_dir_all(&damaged).unwrap();
    for f in ["summary.json", "run.bin"] {
        std::fs::copy(rec.join(f), damaged.join(f)).unwrap();
    }
    for round in 0..24 {
        let mut b = before.clone();
        match round % 3 {
            0 => b.truncate(8 + next(b.len() - 8)),
            1 => {
                for _ in 0..3 {
                    let i = 8 + next(b.len() - 8);
                    b[i] = next(256) as u8;
                }
            }
            _ => {
                let i = 8 + next(b.len() - 8);
                b.splice(i..i, [0xfd, 0, 0, 0, 0, 0, 0, 0, 0x40]);
            }
        }
        std::fs::write(damaged.join("schedule.bin"), &b).unwrap();
        let mut child = Command::new(swarm_exe())
            .args(["replay", &damaged.display().to_string(), "--out", "damaged-replay", "-q"])
            .current_dir(dir.path())
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let done = eventually(60.0, || child.try_wait().ok().flatten().is_some());
        if !done {
            let _ = child.kill();
        }
        let o = child.wait_with_output().unwrap();
        assert!(done, "round {round}: a damaged schedule hung the replay");
        let err = stderr(&o);
        // A flip may leave a sound schedule (a replay that then differs, 3) or one this run
        // does not fit (2); never a panic (101) or an abort.
        assert!(matches!(o.status.code(), Some(2) | Some(3) | Some(0)), "round {round}: {:?}: {err}", o.status);
        assert!(!err.contains("panicked") && !err.contains("memory allocation"), "round {round}: {err}");
        if o.status.code() == Some(2) {
            assert_eq!(err.trim().lines().count(), 1, "round {round}: one line: {err}");
        }
        let _ = std::fs::remove_dir_all(dir.path().join("damaged-replay"));
    }
    // `--until` with no terminal on stdin pauses, then goes on, and ends as a whole replay.
    let guard = RunGuard::new();
    let o = swarm(dir.path(), &["replay", &rec_s, "--until", "20", "--out", "until", "--run", &guard.id]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("stdin is closed") && stderr(&o).contains("replay goes on from tick 21"),
        "{}",
        stderr(&o)
    );
    assert_replayed(&rec, &dir.path().join("until"));
}

/// An agent that leaves every header's send time 0, as the protocol page allows, replays
/// exactly: the world tells a held command from a new answer by its own count of what it
/// applied, not by the agent's clock.
#[test]
fn an_agent_without_a_clock_replays_exactly() {
    let Some(py) = python() else { return };
    let dir = tmp();
    let zero = kit_agent(py, "0..39", "tests/python/faulty_agent.py", "--fault zero-clock@0");
    let rec = real_time_run(dir.path(), "100", &["--agent-command", &zero, "--set", "duration=30"], None);
    let (o, rep) = replay(dir.path(), &rec, "replay", &["--agent-command", &zero]);
    assert!(o.status.success(), "the replay of a clockless agent failed ({}):\n{}", o.status, stderr(&o));
    assert_replayed(&rec, &rep);
}
