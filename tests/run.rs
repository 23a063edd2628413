//! `swarm run`, `swarm world` and `swarm agent` with real processes: every test has its own
//! run id (its own iceoryx2 namespace) and checks that nothing of the run remains.

use crate::util::{RunGuard, Spawned, assert_same_run, eventually, stderr, summary, swarm, swarm_ok, tmp};

/// `swarm run` and `swarm sim` of the same scenario and seed write the same bytes.
fn identical(scenario: &str, extra: &[&str], variants: &[&str]) {
    let d = tmp();
    let g = RunGuard::new();
    let mut run = vec!["run", scenario, "--run", &g.id, "--out", "run", "-q"];
    if !extra.contains(&"--deadline-ms") {
        run.extend(["--deadline-ms", "20000"]);
    }
    run.extend_from_slice(extra);
    swarm_ok(d.path(), &run);
    let mut sim = vec!["sim", scenario, "--out", "sim", "-q"];
    // `sim` has no deadline: drop the flag and its value.
    let mut args = extra.iter();
    while let Some(a) = args.next() {
        if *a == "--deadline-ms" {
            args.next();
        } else {
            sim.push(a);
        }
    }
    swarm_ok(d.path(), &sim);
    if variants.is_empty() {
        assert_same_run(&d.path().join("run"), &d.path().join("sim"));
    }
    for v in variants {
        assert_same_run(&d.path().join("run").join(v), &d.path().join("sim").join(v));
    }
    g.assert_clean();
}

#[test]
fn fig10_with_and_without_cooperation_is_byte_identical_to_sim() {
    identical("fig10", &[], &["cooperation", "no_cooperation"]);
}

#[test]
fn fig3_estimator_run_is_byte_identical_to_sim() {
    identical("fig3", &[], &[]);
}

#[test]
fn noisy_partial_measurement_swarm_is_byte_identical_to_sim() {
    identical("swarm_partial", &["--seed", "7"], &[]);
}

/// `swarm sim` of fig10's cooperation run with `keys` set differs from the run without them,
/// and is byte-identical to a lockstep `swarm run` with real processes (latency and failures
/// live in the world and in the drawn plan, so real processes keep them byte for byte).
fn identical_and_changed(keys: &[&str]) -> serde_json::Value {
    let mut extra = vec!["--variant", "cooperation"];
    for k in keys {
        extra.extend(["--set", k]);
    }
    // A SIGSTOPped agent is found silent at the deadline, as its in-process twin is: a shorter
    // one keeps each hang to seconds of waiting.
    let mut run_extra = extra.clone();
    run_extra.extend(["--deadline-ms", "5000"]);
    identical("fig10", &run_extra, &[]);
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--out", "now", "-q"]);
    let mut changed = vec!["sim", "fig10", "--out", "changed", "-q"];
    changed.extend_from_slice(&extra);
    swarm_ok(d.path(), &changed);
    let xy = |f: &str| std::fs::read(d.path().join(f).join("xy")).expect("xy");
    assert_ne!(xy("now"), xy("changed"), "{keys:?} changes the paths");
    let events = std::fs::read_to_string(d.path().join("changed").join("events.csv")).expect("events.csv");
    let mut s = summary(&d.path().join("changed"));
    s["events_csv"] = events.into();
    s
}

/// The command of tick k is executed at tick k + 5.
#[test]
fn a_control_delay_is_byte_identical_to_sim_and_changes_the_run() {
    let s = identical_and_changed(&["control.delay_ticks=5"]);
    assert!(s["result"]["arrived"].as_u64().is_some_and(|a| a > 0), "{s}");
}

/// Observations 3 to 5 ticks old (jitter drawn from the seed), and neighbours lost.
#[test]
fn a_sensing_delay_with_jitter_and_neighbour_loss_are_byte_identical_to_sim() {
    identical_and_changed(&["sensing.delay_ticks=3", "sensing.delay_jitter_ticks=2", "sensing.neighbour_loss=0.2"]);
}

/// Crashes are real SIGKILLs and hangs real SIGSTOP / SIGCONT, drawn from the seed.
#[test]
fn drawn_crashes_and_hangs_are_byte_identical_to_sim() {
    let s = identical_and_changed(&[
        "faults.crash_fraction=0.1",
        "faults.hang_fraction=0.05",
        "faults.hang_seconds=[5.0, 20.0]",
    ]);
    let events = s["events_csv"].as_str().expect("events");
    let planned = |f: &str| events.lines().filter(|l| l.contains(&format!(",{f},plan"))).count();
    assert_eq!((planned("kill"), planned("stop")), (4, 2), "{events}");
    assert!(planned("continue") >= 1, "{events}");
}

/// Byzantine beacons are played by the agents themselves, in-process and as processes.
#[test]
fn byzantine_beacons_are_byte_identical_to_sim() {
    identical_and_changed(&["faults.byzantine_count=3"]);
    identical_and_changed(&["faults.byzantine_count=3", "faults.byzantine_lie=\"blind_on\""]);
}

#[test]
fn process_figures_are_in_the_summary() {
    let d = tmp();
    let g = RunGuard::new();
    swarm_ok(d.path(), &["run", "fig10", "--variant", "cooperation", "--run", &g.id, "--out", "o", "-q"]);
    let s = summary(&d.path().join("o"));
    let p = &s["processes"];
    assert_eq!(p["mode"], "lockstep");
    assert_eq!(p["run_id"], g.id.as_str());
    let agents = p["agents"].as_array().expect("agents");
    assert_eq!(agents.len(), 40);
    for a in agents {
        assert_eq!(a["ticks_answered"], 626, "{a}");
        assert!(a["pid"].as_u64().is_some_and(|p| p > 1));
        assert_eq!(a["ended"], "exit 0");
    }
    assert_eq!(p["agent_executable"], "mrv-agent", "the world spawns the lean executable");
    g.assert_clean();
}

/// `swarm run` in `cwd` with one extra environment variable.
fn run_with_env(
    exe: &std::path::Path,
    cwd: &std::path::Path,
    env: (&str, &str),
    args: &[&str],
) -> std::process::Output {
    let o = std::process::Command::new(exe).args(args).env(env.0, env.1).current_dir(cwd).output().expect("swarm");
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    o
}

#[test]
fn lean_and_whole_agent_executables_write_the_same_bytes() {
    let d = tmp();
    let exe = crate::util::swarm_exe();
    let scen = ["run", "fig10", "--variant", "cooperation", "--set", "duration=30", "-q", "--deadline-ms", "20000"];
    let mut outs = Vec::new();
    for (which, expected) in [("lean", "mrv-agent"), ("swarm", "swarm agent")] {
        let g = RunGuard::new();
        let mut a = scen.to_vec();
        a.extend(["--run", &g.id, "--out", which]);
        run_with_env(&exe, d.path(), ("MRV_AGENT_EXE", which), &a);
        assert_eq!(summary(&d.path().join(which))["processes"]["agent_executable"], expected);
        g.assert_clean();
        outs.push(d.path().join(which));
    }
    assert_same_run(&outs[0], &outs[1]);
}

#[test]
fn a_missing_or_stale_lean_agent_falls_back_to_swarm_agent() {
    let d = tmp();
    let bin = d.path().join("bin");
    std::fs::create_dir_all(&bin).expect("bin");
    // A copy of `swarm` alone: its current_exe() is this folder, with no mrv-agent beside it.
    let exe = bin.join("swarm");
    std::fs::copy(crate::util::swarm_exe(), &exe).expect("copy swarm");
    let scen = ["run", "fig10", "--variant", "cooperation", "--set", "duration=5", "--set", "swarm.count=3"];
    let run = |out: &str| {
        let g = RunGuard::new();
        let mut a = scen.to_vec();
        a.extend(["--run", &g.id, "--out", out]);
        let o = run_with_env(&exe, d.path(), ("MRV_AGENT_EXE", "lean"), &a);
        assert_eq!(summary(&d.path().join(out))["processes"]["agent_executable"], "swarm agent");
        g.assert_clean();
        stderr(&o)
    };
    let e = run("missing");
    assert!(e.contains("agents run as `swarm agent`: no mrv-agent beside"), "{e}");
    // One of another build (an older `cargo build` left it): not taken.
    let lean = bin.join("mrv-agent");
    std::fs::write(&lean, "#!/bin/sh\necho 'mrv-agent 0.1.0+0000000000000bad'\n").expect("script");
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::set_permissions(&lean, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    let e = run("stale");
    assert!(e.contains("is of another build (mrv-agent 0.1.0+0000000000000bad"), "{e}");
}

#[test]
fn two_runs_at_the_same_time_both_finish_correctly() {
    let d = tmp();
    let (g1, g2) = (RunGuard::new(), RunGuard::new());
    let a = Spawned::new(
        d.path(),
        &[
            "run",
            "fig10",
            "--variant",
            "cooperation",
            "--seed",
            "3",
            "--run",
            &g1.id,
            "--out",
            "a",
            "-q",
            "--deadline-ms",
            "20000",
        ],
    );
    let b = Spawned::new(
        d.path(),
        &[
            "run",
            "fig10",
            "--variant",
            "no_cooperation",
            "--seed",
            "4",
            "--run",
            &g2.id,
            "--out",
            "b",
            "-q",
            "--deadline-ms",
            "20000",
        ],
    );
    let (oa, ob) = (a.wait(), b.wait());
    assert!(oa.status.success(), "{}", stderr(&oa));
    assert!(ob.status.success(), "{}", stderr(&ob));
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--seed", "3", "--out", "sa", "-q"]);
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "no_cooperation", "--seed", "4", "--out", "sb", "-q"]);
    assert_same_run(&d.path().join("a"), &d.path().join("sa"));
    assert_same_run(&d.path().join("b"), &d.path().join("sb"));
    g1.assert_clean();
    g2.assert_clean();
}

#[test]
fn two_hundred_fifty_six_agent_processes_run_to_completion() {
    let d = tmp();
    let g = RunGuard::new();
    let args = [
        "--variant",
        "cooperation",
        "--set",
        "swarm.count=256",
        "--set",
        "duration=20",
        "--set",
        "swarm.position_sigma=250",
    ];
    let mut run =
        vec!["run", "fig10", "--run", &g.id, "--out", "run", "--deadline-ms", "30000", "--join-timeout", "120"];
    run.extend_from_slice(&args);
    let out = swarm_ok(d.path(), &run);
    let s = summary(&d.path().join("run"));
    assert_eq!(s["processes"]["agents"].as_array().map(Vec::len), Some(256));
    eprintln!("256 agents: {}", stderr(&out).lines().find(|l| l.contains("joined")).unwrap_or(""));
    let mut sim = vec!["sim", "fig10", "--out", "sim", "-q"];
    sim.extend_from_slice(&args);
    swarm_ok(d.path(), &sim);
    assert_same_run(&d.path().join("run"), &d.path().join("sim"));
    g.assert_clean();
}

#[test]
fn sigterm_stops_the_run_writes_what_was_computed_and_leaves_nothing() {
    let d = tmp();
    let g = RunGuard::new();
    let run = Spawned::new(
        d.path(),
        &["run", "fig10", "--variant", "cooperation", "--set", "duration=100000", "--run", &g.id, "--out", "o"],
    );
    // Wait until the run is ticking (its agents exist), then ask it to stop.
    assert!(eventually(30.0, || g.processes().len() >= 41), "the run did not start");
    std::thread::sleep(std::time::Duration::from_millis(500));
    let _ = std::process::Command::new("kill").args(["-TERM", &run.pid().to_string()]).status();
    let out = run.wait();
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    let s = summary(&d.path().join("o"));
    assert_eq!(s["complete"], false);
    assert!(s["result"]["last_tick"].as_u64().is_some_and(|t| t > 0));
    let txy = std::fs::read_to_string(d.path().join("o").join("txy")).expect("txy");
    assert!(txy.lines().count() > 40);
    g.assert_clean();
}

#[test]
fn world_and_agents_by_hand_and_every_wrong_agent_is_refused() {
    let d = tmp();
    let p = d.path();
    let g = RunGuard::new();
    let world = Spawned::new(
        p,
        &["world", "fig8", "--variant", "repulsion", "--run", &g.id, "--out", "w", "--join-timeout", "60"],
    );
    assert!(eventually(20.0, || !g.files().is_empty()), "the world did not start");

    // A second world with the same run id.
    let o = swarm(p, &["world", "fig8", "--variant", "repulsion", "--run", &g.id, "--out", "w2", "-q"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is live"), "{}", stderr(&o));
    // An agent of another run; it leaves nothing in the namespace it looked in.
    let other = RunGuard::named(&format!("{}x", g.id));
    let o = swarm(p, &["agent", "--run", &other.id, "--id", "0", "--join-timeout", "0.3"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no world is running"), "{}", stderr(&o));
    other.assert_clean();
    // An id out of range, and the parked MRV.
    let o = swarm(p, &["agent", "--run", &g.id, "--id", "7"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--id 7"), "{}", stderr(&o));
    let o = swarm(p, &["agent", "--run", &g.id, "--id", "1"]);
    assert!(stderr(&o).contains("parked"), "{}", stderr(&o));
    // Another protocol version (another build of the same version is welcome).
    let (ours, other) = (ipc::PROTOCOL_VERSION, ipc::PROTOCOL_VERSION + 1);
    let o = crate::util::Spawned::with_env(
        p,
        &["agent", "--run", &g.id, "--id", "0"],
        &[("MRV_PROTOCOL_OVERRIDE", other.to_string().as_str())],
    )
    .wait();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&format!("speaks protocol {ours}, this agent speaks protocol {other}; refusing to join")),
        "{}",
        stderr(&o)
    );

    // The right agent joins and the run completes.
    let agent = Spawned::new(p, &["agent", "--run", &g.id, "--id", "0"]);
    let out = world.wait();
    assert!(out.status.success(), "world: {}", stderr(&out));
    let a = agent.wait();
    assert!(a.status.success(), "agent: {}", stderr(&a));

    // The refusals did not disturb the run.
    swarm_ok(p, &["sim", "fig8", "--variant", "repulsion", "--out", "s", "-q"]);
    assert_same_run(&p.join("w"), &p.join("s"));
    g.assert_clean();
}

/// `auto` takes the barrier when the world starts every agent itself, never with agents by hand;
/// the barrier with agents it cannot reach is refused, and an agent cannot ask for it alone.
#[test]
fn the_barrier_is_chosen_only_for_built_in_agents_and_refused_where_it_cannot_work() {
    let d = tmp();
    let p = d.path();
    let g = RunGuard::new();
    let four = ["fig10", "--variant", "cooperation", "--set", "swarm.count=4", "--set", "duration=2"];
    let mut run = vec!["run"];
    run.extend_from_slice(&four);
    run.extend_from_slice(&["--run", &g.id, "--out", "a", "-q"]);
    swarm_ok(p, &run);
    assert_eq!(summary(&p.join("a"))["processes"]["wake"], "barrier:20000");
    let o = swarm(p, &["run", "fig8", "--wake", "barrier", "--agent-command", "cat", "--out", "b", "-q"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--wake barrier: agents started by --agent-command"), "{}", stderr(&o));
    assert!(!p.join("b").exists());
    // A world that blocks; an agent asking for the barrier is refused, naming the flag.
    let world = Spawned::new(
        p,
        &["world", "fig8", "--variant", "repulsion", "--wake", "block", "--run", &g.id, "--out", "w", "-q"],
    );
    assert!(eventually(20.0, || !g.files().is_empty()), "the world did not start");
    let o = swarm(p, &["agent", "--run", &g.id, "--id", "0", "--wake", "barrier"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--wake barrier: the world of run"), "{}", stderr(&o));
    let agent = Spawned::new(p, &["agent", "--run", &g.id, "--id", "0"]);
    assert!(world.wait().status.success());
    assert!(agent.wait().status.success());
    assert_eq!(summary(&p.join("w"))["processes"]["wake"], "block");
    g.assert_clean();
}

/// Two worlds of one run id started at the same instant: one is refused and removes nothing
/// (it never owned the run), the other runs to completion with the agent that joins it.
#[test]
fn two_worlds_started_at_once_one_is_refused_and_the_other_completes() {
    let d = tmp();
    let p = d.path();
    for round in 0..3 {
        let g = RunGuard::new();
        let world = |out: &str| {
            Spawned::new(
                p,
                &[
                    "world",
                    "fig8",
                    "--variant",
                    "repulsion",
                    "--run",
                    &g.id,
                    "--out",
                    out,
                    "--join-timeout",
                    "60",
                    "-q",
                ],
            )
        };
        let (mut a, mut b) = (world(&format!("a{round}")), world(&format!("b{round}")));
        // The refused one ends at once; the other waits for its agent.
        let (mut a_done, mut b_done) = (false, false);
        assert!(
            eventually(30.0, || {
                a_done |= a.exited();
                b_done |= b.exited();
                a_done || b_done
            }),
            "neither world was refused"
        );
        assert!(!(a_done && b_done), "both worlds ended: {} / {}", stderr(&a.wait()), stderr(&b.wait()));
        let (loser, winner) = if a_done { (a, b) } else { (b, a) };
        let o = loser.wait();
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("is live"), "{}", stderr(&o));
        let agent = Spawned::new(p, &["agent", "--run", &g.id, "--id", "0"]);
        let out = winner.wait();
        assert!(out.status.success(), "round {round}, world: {}", stderr(&out));
        assert!(agent.wait().status.success());
        g.assert_clean();
    }
}

#[test]
fn a_second_agent_with_the_same_id_is_refused_and_counted() {
    let d = tmp();
    let p = d.path();
    let g = RunGuard::new();
    // Real time at 10x: 300 ticks of 10 ms, so the run is still going when the duplicate comes.
    let world = Spawned::new(
        p,
        &[
            "world",
            "fig8",
            "--variant",
            "repulsion",
            "--set",
            "duration=30",
            "--realtime",
            "10",
            "--run",
            &g.id,
            "--out",
            "w",
            "-q",
        ],
    );
    assert!(eventually(20.0, || !g.files().is_empty()), "the world did not start");
    let agent = Spawned::new(p, &["agent", "--run", &g.id, "--id", "0"]);
    assert!(eventually(10.0, || g.processes().len() >= 2), "agent did not start");
    std::thread::sleep(std::time::Duration::from_millis(500));
    let dup = swarm(p, &["agent", "--run", &g.id, "--id", "0"]);
    assert_eq!(dup.status.code(), Some(2), "{}", stderr(&dup));
    assert!(stderr(&dup).contains("already running"), "{}", stderr(&dup));
    let out = world.wait();
    assert!(out.status.success(), "world: {}", stderr(&out));
    assert!(agent.wait().status.success());
    let s = summary(&p.join("w"));
    assert_eq!(s["processes"]["refused_publishers"], 1, "{}", s["processes"]);
    assert_eq!(s["engine"], "realtime");
    g.assert_clean();
}

/// Progress goes through `tracing`: shown as plain lines by default, gone under `RUST_LOG=warn`,
/// and iceoryx2's own log (routed into the same filter) says nothing at the default level.
#[test]
fn progress_lines_follow_rust_log() {
    let d = tmp();
    let run = |log: Option<&str>, out: &str| {
        let g = RunGuard::new();
        let mut c = std::process::Command::new(crate::util::swarm_exe());
        c.args(["run", "fig10", "--variant", "cooperation", "--set", "duration=2", "--set", "swarm.count=4"])
            .args(["--run", &g.id, "--out", out])
            .current_dir(d.path());
        match log {
            Some(l) => c.env("RUST_LOG", l),
            None => c.env_remove("RUST_LOG"),
        };
        let o = c.output().expect("swarm run");
        assert!(o.status.success(), "{}", stderr(&o));
        g.assert_clean();
        stderr(&o)
    };
    let default = run(None, "a");
    assert!(default.lines().any(|l| l.starts_with("4 agents joined run")), "{default}");
    // Issue 52: the isolation the agents have is recorded, and said once when the world cannot
    // guard their files (a world run as root guards them).
    let notice = "agents share one user: an agent can map another's shared memory; see docs/faults.md";
    let isolation = summary(&d.path().join("a"))["processes"]["isolation"].clone();
    let root = std::fs::read_to_string("/proc/self/status")
        .is_ok_and(|s| s.lines().any(|l| l.starts_with("Uid:") && l.split_whitespace().nth(2) == Some("0")));
    assert_eq!(isolation, if root { "guarded" } else { "shared_user" }, "{default}");
    assert_eq!(default.matches(notice).count(), usize::from(!root), "{default}");
    if root {
        // MRV_SHM_GUARD=off: no guard, and the world says so.
        let g = RunGuard::new();
        let o = std::process::Command::new(crate::util::swarm_exe())
            .args(["run", "fig10", "--variant", "cooperation", "--set", "duration=2", "--set", "swarm.count=4"])
            .args(["--run", &g.id, "--out", "off"])
            .env("MRV_SHM_GUARD", "off")
            .env_remove("RUST_LOG")
            .current_dir(d.path())
            .output()
            .expect("swarm run");
        assert!(o.status.success(), "{}", stderr(&o));
        g.assert_clean();
        assert_eq!(stderr(&o).matches(notice).count(), 1, "{}", stderr(&o));
        assert_eq!(summary(&d.path().join("off"))["processes"]["isolation"], "shared_user");
    }
    assert!(!default.contains("INFO") && !default.contains("iceoryx2"), "{default}");
    let quiet = run(Some("warn"), "b");
    assert!(!quiet.contains("joined"), "{quiet}");
    let debug = run(Some("debug"), "c");
    assert!(debug.lines().any(|l| l.starts_with("debug runner::world_process::session: spawned 4 agents")), "{debug}");
}

/// `swarm clean` in a loop while runs start and finish: it never takes a file of a live or
/// starting run (every process of a run holds the run's lock from before its first file), so
/// every run finishes whole; a run's leftovers are cleaned once it is gone.
#[test]
fn clean_in_a_loop_never_touches_a_starting_or_live_run() {
    let d = tmp();
    let guards: Vec<RunGuard> = (0..6).map(|_| RunGuard::new()).collect();
    let ids: Vec<String> = guards.iter().map(|g| g.id.clone()).collect();
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let cleaner = {
        let (ids, done, cwd) = (ids.clone(), done.clone(), d.path().to_path_buf());
        std::thread::spawn(move || {
            let mut args = vec!["clean".to_string()];
            for id in &ids {
                args.extend(["--run".to_string(), id.clone()]);
            }
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let (mut passes, mut removed) = (0, Vec::new());
            while !done.load(std::sync::atomic::Ordering::SeqCst) {
                let out = swarm_ok(&cwd, &args);
                passes += 1;
                let text = String::from_utf8_lossy(&out.stdout).into_owned();
                removed.extend(text.lines().filter(|l| l.contains("removed")).map(str::to_string));
            }
            (passes, removed)
        })
    };
    for (i, g) in guards.iter().enumerate() {
        let out = format!("o{i}");
        swarm_ok(
            d.path(),
            &["run", "fig10", "--variant", "cooperation", "--set", "swarm.count=3", "--set", "duration=4"]
                .into_iter()
                .chain(["--run", &g.id, "--out", &out, "-q", "--deadline-ms", "20000"])
                .collect::<Vec<_>>(),
        );
        assert_eq!(summary(&d.path().join(&out))["complete"], true, "run {i}");
    }
    done.store(true, std::sync::atomic::Ordering::SeqCst);
    let (passes, removed) = cleaner.join().expect("cleaner");
    eprintln!("{passes} clean passes over {} runs", guards.len());
    assert!(passes >= guards.len(), "clean ran {passes} times: too few to meet the runs");
    assert!(removed.is_empty(), "clean removed files of a run that was live or starting: {removed:?}");
    for g in &guards {
        g.assert_clean();
    }
}
