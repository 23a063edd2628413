//! Faults with real processes: planned kills, freezes and restarts (byte-identical to their
//! in-process twins), kills and stops from outside, the world's death, and hostile messages.

use std::time::Duration;

use crate::util::{
    RunGuard, Spawned, assert_same_run, eventually, kill_world_and_expect_agents_gone, run_equals_sim, stderr, summary,
    swarm, swarm_ok, tmp,
};

fn events(dir: &std::path::Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(dir.join("events.csv")).expect("events.csv");
    text.lines().skip(1).map(|l| l.split(',').map(String::from).collect()).collect()
}

const FIG10: [&str; 3] = ["fig10", "--variant", "cooperation"];

#[test]
fn ten_of_forty_killed_at_one_time_equal_their_in_process_freeze() {
    let (d, s) = run_equals_sim(&FIG10, &["--kill", "random:10@50"], &["--freeze-mrv", "random:10@50"]);
    let frozen = s["result"]["frozen_at_end"].as_array().expect("frozen").len();
    assert_eq!(frozen, 10);
    assert_eq!(s["result"]["faults"]["kill"], 10);
    let ev = events(&d.path().join("run"));
    let kills: Vec<&Vec<String>> = ev.iter().filter(|e| e[3] == "kill").collect();
    assert_eq!(kills.len(), 10);
    for k in kills {
        assert_eq!(k[0], "125", "applied at the first tick at or after 50 s");
        assert_eq!(k[4], "plan");
        assert!(k[5].parse::<f64>().is_ok_and(|ms| ms >= 0.0), "kill latency measured: {k:?}");
    }
    let agents = s["processes"]["agents"].as_array().expect("agents");
    assert_eq!(agents.iter().filter(|a| a["ended"].as_str().is_some_and(|e| e.contains("signal 9"))).count(), 10);
}

#[test]
fn ten_of_forty_killed_at_different_times_equal_their_in_process_freeze() {
    let mut run = Vec::new();
    let mut sim = Vec::new();
    let specs: Vec<String> = (0..10).map(|i| format!("{}@{}", i * 4 + 1, 10 + i * 20)).collect();
    for sp in &specs {
        run.extend(["--kill", sp.as_str()]);
        sim.extend(["--freeze-mrv", sp.as_str()]);
    }
    let (_, s) = run_equals_sim(&FIG10, &run, &sim);
    assert_eq!(s["result"]["frozen_at_end"].as_array().map(Vec::len), Some(10));
}

#[test]
fn killed_agents_restart_with_a_fresh_filter_like_in_process() {
    let kills = ["--kill", "5@20", "--kill", "12@30", "--restart-after", "15"];
    let freezes = ["--freeze-mrv", "5@20", "--freeze-mrv", "12@30", "--restart-after", "15"];
    let (d, s) = run_equals_sim(&["swarm_partial"], &kills, &freezes);
    assert_eq!(s["result"]["faults"]["kill"], 2);
    assert_eq!(s["result"]["faults"]["restart"], 2);
    assert_eq!(s["result"]["frozen_at_end"].as_array().map(Vec::len), Some(0));
    let agents = s["processes"]["agents"].as_array().expect("agents");
    assert_eq!(agents[5]["restarts"], 1);
    assert_eq!(agents[5]["ended"], "exit 0");
    let ev = events(&d.path().join("run"));
    assert!(ev.iter().any(|e| e[2] == "5" && e[3] == "restart" && e[0] == "88"), "{ev:?}");
}

#[test]
fn sigstop_freeze_is_found_silent_at_the_deadline_and_resynchronises_on_sigcont() {
    let d = tmp();
    let g = RunGuard::new();
    swarm_ok(
        d.path(),
        &[
            "run",
            "fig10",
            "--variant",
            "cooperation",
            "--freeze",
            "7@20..40",
            "--run",
            &g.id,
            "--out",
            "run",
            "-q",
            "--deadline-ms",
            "1500",
        ],
    );
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--freeze-mrv", "7@20..40", "--out", "sim", "-q"]);
    assert_same_run(&d.path().join("run"), &d.path().join("sim"));
    let ev = events(&d.path().join("run"));
    let kinds: Vec<(&str, &str, &str)> =
        ev.iter().filter(|e| e[2] == "7").map(|e| (e[0].as_str(), e[3].as_str(), e[4].as_str())).collect();
    assert_eq!(kinds, vec![("50", "stop", "plan"), ("50", "silent", "deadline"), ("100", "continue", "plan")]);
    let s = summary(&d.path().join("run"));
    let a7 = &s["processes"]["agents"][7];
    assert!(a7["late"].as_u64().is_some_and(|l| l >= 1), "the answer to tick 50 came late: {a7}");
    assert_eq!(a7["ended"], "exit 0");
    g.assert_clean();
}

fn agent_pid(g: &RunGuard, id: u32) -> Option<u32> {
    g.agent(id)
}

#[test]
fn an_agent_killed_from_outside_is_reaped_frozen_and_logged() {
    let d = tmp();
    let g = RunGuard::new();
    // Real time at 10x: 150 ticks of 40 ms, long enough to kill an agent by hand.
    let run = Spawned::new(
        d.path(),
        &[
            "run",
            "fig10",
            "--variant",
            "cooperation",
            "--set",
            "duration=60",
            "--realtime",
            "10",
            "--run",
            &g.id,
            "--out",
            "o",
            "-q",
        ],
    );
    assert!(eventually(30.0, || agent_pid(&g, 3).is_some()), "agent 3 did not start");
    std::thread::sleep(Duration::from_millis(800));
    let pid = agent_pid(&g, 3).expect("agent 3");
    let _ = std::process::Command::new("kill").args(["-9", &pid.to_string()]).status();
    let out = run.wait();
    assert!(out.status.success(), "{}", stderr(&out));
    let s = summary(&d.path().join("o"));
    assert_eq!(s["result"]["faults"]["died"], 1);
    assert_eq!(s["result"]["frozen_at_end"], serde_json::json!([3]));
    assert!(s["processes"]["agents"][3]["ended"].as_str().is_some_and(|e| e.contains("signal 9")));
    let ev = events(&d.path().join("o"));
    let died: Vec<&Vec<String>> = ev.iter().filter(|e| e[3] == "died").collect();
    assert_eq!(died.len(), 1, "{ev:?}");
    assert_eq!(died[0][2], "3");
    assert_eq!(died[0][4], "waitpid");
    g.assert_clean();
}

#[test]
fn an_agent_stopped_from_outside_is_silent_then_revived() {
    let d = tmp();
    let g = RunGuard::new();
    let run = Spawned::new(
        d.path(),
        &[
            "run",
            "fig10",
            "--variant",
            "cooperation",
            "--set",
            "duration=100000",
            "--run",
            &g.id,
            "--out",
            "o",
            "-q",
            "--deadline-ms",
            "300",
        ],
    );
    assert!(eventually(30.0, || agent_pid(&g, 9).is_some()), "agent 9 did not start");
    std::thread::sleep(Duration::from_millis(500));
    let pid = agent_pid(&g, 9).expect("agent 9").to_string();
    let _ = std::process::Command::new("kill").args(["-STOP", &pid]).status();
    std::thread::sleep(Duration::from_millis(1500));
    let _ = std::process::Command::new("kill").args(["-CONT", &pid]).status();
    std::thread::sleep(Duration::from_millis(1500));
    let _ = std::process::Command::new("kill").args(["-TERM", &run.pid().to_string()]).status();
    let out = run.wait();
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    let ev = events(&d.path().join("o"));
    let nine: Vec<&str> = ev.iter().filter(|e| e[2] == "9").map(|e| e[3].as_str()).collect();
    assert!(nine.len() >= 2 && nine[..2] == ["silent", "revived"], "{ev:?}");
    let s = summary(&d.path().join("o"));
    // On a loaded machine another agent may also miss the 300 ms deadline once; agent 9 must.
    assert!(s["result"]["faults"]["silent"].as_u64().is_some_and(|n| n >= 1));
    assert!(s["result"]["faults"]["revived"].as_u64().is_some_and(|n| n >= 1));
    assert!(!s["result"]["frozen_at_end"].as_array().expect("frozen").contains(&serde_json::json!(9)));
    g.assert_clean();
}

#[test]
fn when_the_world_is_killed_every_agent_exits_and_clean_removes_the_rest() {
    let d = tmp();
    let g = RunGuard::new();
    let world = Spawned::new(
        d.path(),
        &["run", "fig10", "--variant", "cooperation", "--set", "duration=100000", "--run", &g.id, "--out", "o", "-q"],
    );
    // Kill the world only once its agents have joined and ticks flow (the output files fill):
    // an agent whose world dies before it joined removes the namespace itself (one CI run on a
    // loaded machine killed it 300 ms after the 41 processes appeared, still in the join), and
    // then there would be nothing left for `swarm clean`.
    let txy = d.path().join("o.partial").join("txy");
    assert!(
        eventually(30.0, || g.processes().len() == 41 && std::fs::metadata(&txy).is_ok_and(|m| m.len() > 0)),
        "the run did not start"
    );
    kill_world_and_expect_agents_gone(d.path(), &g, world, 40, true);
    // What the dead world could not remove, `swarm clean` did; the folder stays `.partial`.
    assert!(d.path().join("o.partial").exists() && !d.path().join("o").exists());
}

#[test]
fn a_new_run_in_a_dead_runs_namespace_clears_it_first() {
    let d = tmp();
    let g = RunGuard::new();
    let world = Spawned::new(
        d.path(),
        &["run", "fig8", "--variant", "repulsion", "--set", "duration=100000", "--run", &g.id, "--out", "o", "-q"],
    );
    // Kill the world only once its agent has joined and ticks flow (the output files exist): an
    // agent whose world dies before it joined removes the namespace itself, and then there would
    // be nothing left for the new run to clear.
    let txy = d.path().join("o.partial").join("txy");
    assert!(
        eventually(30.0, || g.processes().len() == 2 && std::fs::metadata(&txy).is_ok_and(|m| m.len() > 0)),
        "the run did not start"
    );
    let _ = std::process::Command::new("kill").args(["-9", &world.pid().to_string()]).status();
    assert!(eventually(10.0, || g.processes().is_empty()));
    drop(world);
    assert!(!g.files().is_empty());
    swarm_ok(d.path(), &["run", "fig8", "--variant", "repulsion", "--run", &g.id, "--out", "o2", "-q"]);
    g.assert_clean();
}

#[test]
fn fault_flags_are_checked_before_anything_starts() {
    let d = tmp();
    for (flags, needle) in [
        (vec!["--kill", "99@10"], "agent 99 does not exist"),
        (vec!["--kill", "3@-1"], "time `-1`"),
        (vec!["--freeze", "2@50..40"], "must end after it starts"),
        (vec!["--freeze", "2@50"], "expected I@T1..T2"),
        (vec!["--kill", "random:41@3"], "cannot choose 41"),
        (vec!["--restart-after", "-2", "--kill", "1@3"], "expected seconds > 0"),
        (vec!["--realtime", "0"], "--realtime"),
        (vec!["--remote-agents", "38..45"], "agent 40 does not exist"),
        (vec!["--run", "Bad/Id"], "run id `Bad/Id`"),
    ] {
        let g = RunGuard::new();
        let mut args = vec!["run", "fig10", "--variant", "cooperation", "--run", &g.id];
        if flags[0] == "--run" {
            args.truncate(4);
        }
        args.extend(flags.iter().copied());
        let o = swarm(d.path(), &args);
        assert_eq!(o.status.code(), Some(2), "{flags:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{flags:?}: {}", stderr(&o));
        assert!(g.processes().is_empty());
        g.assert_clean();
    }
    assert!(!d.path().join("out").exists());
}

#[test]
fn an_agent_whose_world_dies_before_it_joined_exits_instead_of_waiting() {
    let d = tmp();
    let g = RunGuard::new();
    // Its "world" is a shell that never creates the run and exits after half a second; the
    // agent would wait its 600 s join timeout for the spec if only the timeout ended the wait.
    let err = d.path().join("agent.err");
    let script = format!(
        "MRV_WORLD_PID=$$ '{}' agent --run {} --id 0 --join-timeout 600 2>'{}' & sleep 0.5",
        crate::util::swarm_exe().display(),
        g.id,
        err.display()
    );
    let sh = std::process::Command::new("sh").arg("-c").arg(&script).status().expect("sh");
    assert!(sh.success());
    assert!(eventually(20.0, || g.processes().is_empty()), "the agent outlived its world: {:?}", g.processes());
    let said = std::fs::read_to_string(&err).expect("agent stderr");
    assert!(said.contains("is gone; exiting"), "{said}");
    g.assert_clean();
}

/// The barrier without polling (every wait a futex sleep): planned kills, restarts and a SIGSTOP
/// freeze are found as with every other policy, and the run writes the bytes of its in-process
/// twin.
#[test]
fn under_the_barrier_kills_restarts_and_a_stop_equal_their_in_process_twins() {
    let kills = ["--kill", "5@20", "--kill", "12@30", "--restart-after", "15", "--wake", "barrier:0"];
    let freezes = ["--freeze-mrv", "5@20", "--freeze-mrv", "12@30", "--restart-after", "15"];
    let (_, s) = run_equals_sim(&["swarm_partial"], &kills, &freezes);
    assert_eq!(s["processes"]["wake"], "barrier:0");
    assert_eq!(s["result"]["faults"]["restart"], 2);
    let (d, s) = run_equals_sim(
        &FIG10,
        &["--freeze", "7@20..40", "--deadline-ms", "1500", "--wake", "barrier:0"],
        &["--freeze-mrv", "7@20..40"],
    );
    assert_eq!(s["processes"]["wake"], "barrier:0");
    let ev = events(&d.path().join("run"));
    assert!(ev.iter().any(|e| e[2] == "7" && e[3] == "silent" && e[4] == "deadline"), "{ev:?}");
}

/// More agents than one wake-up group (130: groups of 64, 64 and 2): each group is woken as
/// soon as its samples are out and collected as soon as it has answered, and the run writes
/// the bytes of `swarm sim`; a kill and restart in the second group and a SIGSTOP in the last
/// (whose blank samples make those ticks wake and collect everyone at once) equal their
/// in-process twins.
#[test]
fn barrier_groups_of_a_larger_run_equal_their_in_process_twins() {
    let sc = ["fig10", "--variant", "cooperation", "--set", "swarm.count=130", "--set", "duration=30"];
    let (_, s) = run_equals_sim(&sc, &["--wake", "barrier"], &[]);
    assert_eq!(s["processes"]["wake"], "barrier:20000", "130 agents poll the page before they sleep");
    let (d, s) = run_equals_sim(
        &sc,
        &[
            "--wake",
            "barrier:0",
            "--kill",
            "70@8",
            "--restart-after",
            "4",
            "--freeze",
            "129@10..14",
            "--deadline-ms",
            "1500",
        ],
        &["--freeze-mrv", "70@8", "--restart-after", "4", "--freeze-mrv", "129@10..14"],
    );
    assert_eq!(s["result"]["faults"]["restart"], 1, "{}", s["result"]["faults"]);
    let ev = events(&d.path().join("run"));
    assert!(ev.iter().any(|e| e[2] == "129" && e[3] == "silent" && e[4] == "deadline"), "{ev:?}");
}
