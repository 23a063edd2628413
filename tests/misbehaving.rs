//! An agent that errs (a NaN, an absurd rate, a bad mode, a wrong type, an exception, a slow
//! step, a pause) is seen, named and handled as a robot would be: its MRV holds its last valid
//! command and goes on, the terminal says what happened (MRV, tick, field), summary.json counts
//! it, and `--strict` turns it into exit status 3. The agent is `tests/python/faulty_agent.py`:
//! a newcomer's agent with one mistake.

use std::path::Path;

use crate::python::python;
use crate::util::{RunGuard, eventually, stderr, summary, swarm, tmp};

const FAULTY: &str = "tests/python/faulty_agent.py";

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `swarm run fig10 (cooperation, 3 MRVs, `duration` s)` with MRV 1 run by the faulty agent.
fn run_faulty(py: &Path, fault: &str, flags: &[&str], duration: &str) -> (std::process::Output, tempfile::TempDir) {
    let cmd = format!("1..1={} {} --fault {fault}", py.display(), repo().join(FAULTY).display());
    run_mrv1(tmp(), &cmd, flags, duration)
}

/// The same run in `d` with MRV 1 run by `--agent-command` value `cmd`; the run is cleaned up.
fn run_mrv1(
    d: tempfile::TempDir,
    cmd: &str,
    flags: &[&str],
    duration: &str,
) -> (std::process::Output, tempfile::TempDir) {
    let g = RunGuard::new();
    let duration = format!("duration={duration}");
    let mut args = vec![
        "run",
        "fig10",
        "--variant",
        "cooperation",
        "--set",
        "swarm.count=3",
        "--set",
        &duration,
        "--run",
        &g.id,
        "--out",
        "out",
        "--agent-command",
        cmd,
    ];
    args.extend_from_slice(flags);
    let o = swarm(d.path(), &args);
    g.assert_clean();
    (o, d)
}

fn agent(s: &serde_json::Value, id: usize) -> &serde_json::Value {
    &s["processes"]["agents"][id]
}

#[test]
fn a_nan_answer_is_dropped_held_said_and_counted() {
    let Some(py) = python() else { return };
    let (o, d) = run_faulty(py, "nan@100 --unchecked", &[], "60");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("agent 1: tick 100 (t = 40.0 s): answer dropped as non_finite (track_rates[0] = NaN"),
        "the drop is said with the MRV, the tick and the field:\n{err}"
    );
    assert!(err.contains("agents: 1 answer dropped (non_finite 1)"), "closing line:\n{err}");
    let s = summary(&d.path().join("out"));
    assert_eq!(s["processes"]["dropped"]["non_finite"], 1);
    assert_eq!(s["result"]["faults"]["dropped"], 1);
    assert_eq!(s["result"]["frozen_at_end"].as_array().map(Vec::len), Some(0), "the MRV was not frozen");
    let a = agent(&s, 1);
    assert_eq!(a["dropped"], 1);
    assert_eq!(a["ticks_answered"], 150, "every other tick answered");
    assert_eq!(a["command_age"]["counts"]["1"], 1, "the drop held the tick-99 command for one tick: {a}");
    assert!(a["program"].as_str().unwrap().contains("faulty_agent.py"), "{a}");
    assert!(agent(&s, 0)["program"].as_str().unwrap().contains("agent"), "{}", agent(&s, 0));
    let events = std::fs::read_to_string(d.path().join("out/events.csv")).unwrap();
    assert!(events.contains("100,40.0,1,dropped,non_finite,"), "{events}");
    // The MRV goes on after the drop: it moves between t = 40 and t = 60 s.
    let txy = std::fs::read_to_string(d.path().join("out/txy")).unwrap();
    let at = |t: &str| txy.lines().find(|l| l.starts_with(&format!("{t},1,"))).unwrap().to_string();
    assert_ne!(at("40.4").split(',').nth(2), at("60.0").split(',').nth(2), "MRV 1 moved on");
}

#[test]
fn strict_turns_a_drop_into_exit_status_3_with_the_folder_written() {
    let Some(py) = python() else { return };
    let (o, d) = run_faulty(py, "rate@100 --unchecked", &["--strict"], "60");
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("answer dropped as absurd_track_rate (track_rates[0] = 10000"), "{err}");
    assert!(err.contains("--strict: unplanned agent failures or dropped answers: 1"), "{err}");
    let s = summary(&d.path().join("out"));
    assert_eq!(s["complete"], true);
    assert_eq!(s["processes"]["unplanned_failures"], 1);
}

#[test]
fn a_bad_mode_is_dropped_by_name() {
    let Some(py) = python() else { return };
    let (o, d) = run_faulty(py, "mode@100 --unchecked", &[], "60");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("answer dropped as bad_mode (mode = 9"), "{err}");
    assert_eq!(summary(&d.path().join("out"))["processes"]["dropped"]["bad_mode"], 1);
}

/// The kit checks every reply: a NaN, a string for a number, a bad mode and an exception are
/// each named (field, value, MRV, tick), the last valid reply is held, and the agent ends with
/// status 4, which `--strict` counts.
#[test]
fn the_kit_names_a_bad_reply_or_an_exception_and_holds() {
    let Some(py) = python() else { return };
    for (fault, line) in [
        ("nan@100", "[agent 1] agent 1: MRV 1, tick 100: reply.track_rates[0] = nan: non_finite"),
        ("type@100", "[agent 1] agent 1: MRV 1, tick 100: reply.track_rates = 'fast': wrong_type"),
        ("mode@100", "[agent 1] agent 1: MRV 1, tick 100: reply.mode = 9: bad_mode"),
        ("raise@100", "[agent 1] agent 1: MRV 1, tick 100: step raised RuntimeError: a bug in my controller"),
    ] {
        let (o, d) = run_faulty(py, fault, &["--strict"], "60");
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(3), "{fault}: {err}");
        assert!(err.contains(line), "{fault}: expected `{line}` in:\n{err}");
        assert!(err.contains("[agent 1] agent 1: 1 tick held the last valid reply after an error (exit 4)"), "{err}");
        let s = summary(&d.path().join("out"));
        assert_eq!(agent(&s, 1)["ended"], "exit 4", "{fault}");
        assert_eq!(agent(&s, 1)["ticks_answered"], 151, "{fault}: the held reply answered tick 100");
        assert_eq!(agent(&s, 1)["held_ticks"], 1, "{fault}");
        assert_eq!(s["result"]["faults"]["held"], 1, "{fault}");
        // The run of held replies and the exit status 4.
        assert_eq!(s["processes"]["unplanned_failures"], 2, "{fault}");
        let why = match fault {
            "nan@100" => "non_finite",
            "type@100" => "wrong_type",
            "mode@100" => "bad_mode",
            _ => "step_error",
        };
        let events = std::fs::read_to_string(d.path().join("out/events.csv")).unwrap();
        assert!(events.contains(&format!("100,40.0,1,held,{why},,100\n")), "{fault}: {events}");
        assert!(events.contains(",1,ended,exit 4,,\n"), "{fault}: {events}");
        assert!(!err.contains("every agent answered every tick"), "{fault}: {err}");
        assert_eq!(s["result"]["frozen_at_end"].as_array().map(Vec::len), Some(0), "{fault}");
    }
}

/// A step that fails from tick 100 on: the kit holds and says so in its reply, and the world
/// counts the run of held ticks, freezes the MRV after `faults.max_consecutive_drops` of them,
/// and says all of it on the terminal, in events.csv and in summary.json.
#[test]
fn a_step_that_keeps_failing_is_in_the_results() {
    let Some(py) = python() else { return };
    let (o, d) = run_faulty(py, "raise-from@100", &[], "60");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("agent 1: tick 100 (t = 40.0 s): held its last valid reply through tick 124 (25 ticks): its step failed (step_error)"),
        "{err}"
    );
    assert!(err.contains("1 run of held replies (25 ticks"), "closing line:\n{err}");
    assert!(err.contains("1 agent ended with a status other than 0"), "closing line:\n{err}");
    assert!(!err.contains("every agent answered every tick"), "{err}");
    let s = summary(&d.path().join("out"));
    assert_eq!(s["result"]["faults"]["held"], 1);
    assert_eq!(s["result"]["faults"]["held_ticks"], 25);
    assert_eq!(s["result"]["faults"]["faulty"], 1, "25 held ticks in a row freeze it");
    assert_eq!(s["result"]["frozen_at_end"], serde_json::json!([1]));
    assert_eq!(agent(&s, 1)["held_runs"], 1);
    assert_eq!(agent(&s, 1)["held_ticks"], 25);
    let events = std::fs::read_to_string(d.path().join("out/events.csv")).unwrap();
    assert!(events.contains("100,40.0,1,held,step_error,,124\n"), "{events}");
    assert!(events.contains("124,49.6,1,faulty,validation,,\n"), "{events}");
    assert!(events.contains("150,60.0,1,ended,exit 4,,\n"), "{events}");

    // Without the freeze the MRV holds to the end, and --strict fails the run.
    let (o, d) = run_faulty(py, "raise-from@100", &["--set", "faults.max_consecutive_drops=0", "--strict"], "60");
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    let s = summary(&d.path().join("out"));
    assert_eq!(s["result"]["faults"]["held_ticks"], 51, "ticks 100..=150");
    assert_eq!(s["result"]["faults"]["faulty"], 0);
    let events = std::fs::read_to_string(d.path().join("out/events.csv")).unwrap();
    assert!(events.contains("100,40.0,1,held,step_error,,150\n"), "{events}");
}

#[test]
fn on_error_raise_ends_the_agent_and_the_world_says_how() {
    let Some(py) = python() else { return };
    let (o, d) = run_faulty(py, "raise@100 --on-error raise", &[], "60");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("on_error='raise'; exiting"), "{err}");
    assert!(err.contains("agent 1: tick 10") && err.contains("died: exit 1 (detected by waitpid)"), "{err}");
    let s = summary(&d.path().join("out"));
    assert_eq!(s["result"]["faults"]["died"], 1);
    assert_eq!(s["result"]["frozen_at_end"], serde_json::json!([1]));
}

#[test]
fn repeated_drops_freeze_the_mrv_as_faulty() {
    let Some(py) = python() else { return };
    let (o, d) = run_faulty(py, "nan-from@50 --unchecked", &["--set", "faults.max_consecutive_drops=5"], "60");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(
            "agent 1: tick 54 (t = 21.6 s): frozen for the rest of the run: 5 dropped or held answers in a row"
        ),
        "{err}"
    );
    let s = summary(&d.path().join("out"));
    assert_eq!(s["result"]["faults"]["faulty"], 1);
    assert_eq!(s["result"]["faults"]["dropped"], 5);
    assert_eq!(s["result"]["frozen_at_end"], serde_json::json!([1]));
    let events = std::fs::read_to_string(d.path().join("out/events.csv")).unwrap();
    assert!(events.contains("54,21.6,1,faulty,validation,"), "{events}");
}

/// 50 ms a step at 40 ms ticks: every answer is late, and the world applies the newest one
/// (it used to drop them all and replay tick 0's command).
#[test]
fn a_slow_agent_in_real_time_moves_on_its_newest_commands() {
    let Some(py) = python() else { return };
    let (o, d) = run_faulty(py, "slow:50@0", &["--realtime", "10"], "30");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("agent 1: tick") && err.contains("late: its newest command answers tick"), "{err}");
    let s = summary(&d.path().join("out"));
    let a = agent(&s, 1);
    assert!(a["late"].as_u64().unwrap() > 10, "{a}");
    assert!(a["command_age"]["max"].as_u64().unwrap() >= 1, "{a}");
    assert!(a["command_age"]["stale_share"].as_f64().unwrap() > 0.5, "{a}");
    // Its heading settles on the bearing to the target, as the law steers it; the tick-0
    // command alone would have turned it on the spot.
    let txy = std::fs::read_to_string(d.path().join("out/txy")).unwrap();
    let last: Vec<f64> = txy
        .lines()
        .rfind(|l| l.split(',').nth(1) == Some("1"))
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let (x, y, th) = (last[2], last[3], last[4]);
    let bearing = (-y).atan2(-x);
    let off = (th - bearing + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    assert!(off.abs() < 0.3, "MRV 1 heads for the target: θ {th}, bearing {bearing}");
}

/// A step that once takes longer than the deadline: the MRV is frozen as silent, the agent
/// keeps getting samples, answers, and its MRV moves on.
#[test]
fn a_paused_agent_is_frozen_then_revived() {
    let Some(py) = python() else { return };
    // A pause past the deadline, and a deadline a loaded machine does not stall a Python step
    // past on its own (at 200 ms, a parallel test suite once made a second silence).
    let (o, d) = run_faulty(py, "pause:900@50", &["--deadline-ms", "600"], "12000");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("agent 1: tick 50 (t = 20.0 s): silent"), "{err}");
    assert!(err.contains("revived: it answers again"), "{err}");
    let s = summary(&d.path().join("out"));
    assert_eq!(s["result"]["faults"]["silent"], 1);
    assert_eq!(s["result"]["faults"]["revived"], 1);
    assert_eq!(s["result"]["frozen_at_end"].as_array().map(Vec::len), Some(0));
}

/// A planned fault goes only to a process the world spawned: an agent started by hand (whose
/// hello could claim any pid) is refused as a target before the run starts.
#[test]
fn planned_faults_never_target_an_agent_started_by_hand() {
    let d = tmp();
    let g = RunGuard::new();
    for args in [
        vec!["world", "fig8", "--variant", "repulsion", "--run", &g.id, "--kill", "0@5"],
        vec!["run", "fig10", "--run", &g.id, "--remote-agents", "3..5", "--freeze", "4@5..9"],
    ] {
        let o = swarm(d.path(), &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("the world signals only the processes it spawned"), "{args:?}: {err}");
    }
    assert!(eventually(3.0, || g.processes().is_empty()));
    g.assert_clean();
}

/// A planned restart whose agent cannot come back (here: its program exits 7 at once the second
/// time) is that MRV's death, said on stderr, and the run goes on to its end.
#[test]
fn a_failed_restart_is_a_death_and_the_run_goes_on() {
    let Some(py) = python() else { return };
    let d = tmp();
    let flag = d.path().join("started-once");
    let script = format!(
        "if [ -e {flag} ]; then echo 'cannot start again' >&2; exit 7; fi; touch {flag}; exec {py} {agent} --fault nan@100000",
        flag = flag.display(),
        py = py.display(),
        agent = repo().join(FAULTY).display()
    );
    let cmd = format!("1..1=sh -c {}", shlex::try_quote(&script).unwrap());
    // Without a fork server a restart runs the program again (a fork server's fork would not).
    let (o, d) = run_mrv1(d, &cmd, &["--kill", "1@10", "--restart-after", "4", "--no-fork-server"], "40");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("[agent 1] cannot start again"), "{err}");
    assert!(err.contains("agent 1: tick 35: the restarted agent did not join"), "{err}");
    let s = summary(&d.path().join("out"));
    assert_eq!(s["complete"], true);
    assert_eq!(s["result"]["frozen_at_end"], serde_json::json!([1]));
    assert!(s["processes"]["agents"][1]["ended"].as_str().unwrap().starts_with("restart failed"), "{s}");
    // Bounded (`faults.max_restarts`, 3), each failure with its cause, and no death after the
    // kill: the MRV never came back.
    let events = std::fs::read_to_string(d.path().join("out/events.csv")).unwrap();
    let failed: Vec<&str> = events.lines().filter(|l| l.contains(",restart_failed,")).collect();
    assert_eq!(
        failed,
        ["35,14.0,1,restart_failed,exit,,", "45,18.0,1,restart_failed,exit,,", "55,22.0,1,restart_failed,exit,,"],
        "{events}"
    );
    assert!(!events.contains(",died,"), "{events}");
}

/// A restarted agent that never says hello does not stop the others: in real time the run goes
/// on while it joins, its own deadline (`faults.restart_join_s`) ends each attempt, and the
/// attempts are bounded; in lockstep each attempt waits that deadline, not `--join-timeout`.
#[test]
fn a_restart_that_never_joins_is_bounded_and_stops_nobody() {
    let Some(py) = python() else { return };
    for realtime in [true, false] {
        let d = tmp();
        let flag = d.path().join("started-once");
        // The second start hangs without a hello (a program stuck in its imports).
        let script = format!(
            "if [ -e {flag} ]; then exec sleep 600; fi; touch {flag}; exec {py} {agent} --fault nan@100000",
            flag = flag.display(),
            py = py.display(),
            agent = repo().join(FAULTY).display()
        );
        let cmd = format!("1..1=sh -c {}", shlex::try_quote(&script).unwrap());
        let mut flags =
            vec!["--kill", "1@4", "--restart-after", "2", "--set", "faults.restart_join_s=1", "--no-fork-server"];
        if realtime {
            flags.extend_from_slice(&["--realtime", "2"]);
        }
        let (o, d) = run_mrv1(d, &cmd, &flags, "20");
        let err = stderr(&o);
        assert!(o.status.success(), "{err}");
        let events = std::fs::read_to_string(d.path().join("out/events.csv")).unwrap();
        let failed = events.lines().filter(|l| l.contains(",1,restart_failed,join_timeout,")).count();
        assert_eq!(failed, 3, "faults.max_restarts attempts, each ended by its deadline: {events}\n{err}");
        assert!(!events.contains(",silent,") && !events.contains(",died,"), "nobody else is hurt: {events}\n{err}");
        let s = summary(&d.path().join("out"));
        // Every other agent answered every tick: in real time some answers may come after their
        // tick on a loaded machine (counted `late`, applied), but none is missing.
        let answered: Vec<u64> = [0, 2]
            .iter()
            .map(|&i| {
                let a = &s["processes"]["agents"][i];
                a["ticks_answered"].as_u64().unwrap() + if realtime { a["late"].as_u64().unwrap() } else { 0 }
            })
            .collect();
        assert!(answered.iter().all(|&a| a == 51), "{answered:?}: every other agent answered every tick");
        assert_eq!(s["result"]["faults"]["restart_failed"], 3);
    }
}

/// A program that exists but cannot run the agent (a typo in its script's path): its own words
/// reach the terminal prefixed with its MRV, the world names the MRV and the exit, and the
/// refused run leaves no folder behind.
#[test]
fn a_typo_in_the_agent_script_is_said_and_leaves_no_folder() {
    let d = tmp();
    let g = RunGuard::new();
    let o = swarm(
        d.path(),
        &["run", "fig10", "--run", &g.id, "--out", "o", "--agent-command", "3..3=python3 ./no_such_agent.py"],
    );
    let err = stderr(&o);
    // Python ends with 2 for a script it cannot open: the agents' bad-input status, so the run's
    // input was bad (exit 2), as for a controller's refusal.
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("[agent 3] ") && err.contains("no_such_agent.py"), "{err}");
    assert!(err.contains("agent 3 ended (exit 2) before it joined the run"), "{err}");
    assert!(!d.path().join("o.partial").exists() && !d.path().join("o").exists(), "a refused run left a folder");
    g.assert_clean();
}

/// Issue 52: an agent program that prints 4 MiB without a newline before it becomes the agent
/// is cut at 64 kB, said so, and the run goes on (the world keeps a line, never the whole
/// output: its memory stays flat, 14 MB measured).
#[test]
fn an_unterminated_flood_of_output_is_cut_and_said() {
    let d = tmp();
    let g = RunGuard::new();
    let lean = env!("CARGO_BIN_EXE_mrv-agent");
    let cmd =
        format!("0..0=sh -c 'head -c 4194304 /dev/zero | tr \"\\\\0\" x >&2; exec {lean} --run {{run}} --id {{id}}'");
    let o = swarm(
        d.path(),
        &["run", "fig10", "--variant", "cooperation", "--set", "swarm.count=3", "--set", "duration=10", "-q"]
            .into_iter()
            .chain(["--run", &g.id, "--out", "out", "--agent-command", &cmd])
            .collect::<Vec<_>>(),
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{:?}: {}", o.status, &err[err.len().saturating_sub(400)..]);
    assert!(err.contains("(4128768 more bytes of this line cut)"), "{}", &err[err.len().saturating_sub(400)..]);
    assert!(err.len() < 70_000, "{} bytes of stderr", err.len());
    g.assert_clean();
}
