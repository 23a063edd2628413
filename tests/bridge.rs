//! Agents on another host through the Zenoh bridge (`--features zenoh`). "Two hosts" are two
//! network namespaces joined by a veth pair that the test creates (addresses only on that pair);
//! without the right to create them (not root), those tests say so and skip, except under `CI`,
//! where they fail.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use bench::hosts::{Child, Hosts, WORLD_IP, world_ip};

use crate::util::{RunGuard, assert_same_run, eventually, stderr, summary, swarm_exe, swarm_ok, tmp};

/// The two hosts, or `None` with a note on stderr where they cannot be made.
fn hosts(test: &str) -> Option<Hosts> {
    agents_hosts(test, 1)
}

/// The world's host and `k` agents hosts, or `None` with a note on stderr where they cannot be
/// made.
fn agents_hosts(test: &str, k: usize) -> Option<Hosts> {
    match Hosts::with_agents_hosts(k) {
        Ok(h) => Some(h),
        Err(e) => {
            // CI runs as root with iproute2 (installed by .ci/run): there a skip would hide a
            // bridge that no longer works.
            assert!(std::env::var("CI").is_err(), "{test}: CI must be able to create network namespaces: {e}");
            eprintln!("{test}: skipped: {e}");
            None
        }
    }
}

fn on(ns: &str, cwd: &Path, args: &[&str]) -> Child {
    Child::spawn(Hosts::command(ns, &swarm_exe(), args, cwd)).expect("spawn")
}

/// `swarm args…` on this host, with `env`.
fn local(cwd: &Path, args: &[&str], env: &[(&str, &str)]) -> Child {
    let mut c = Command::new(swarm_exe());
    c.args(args).current_dir(cwd).envs(env.iter().copied());
    Child::spawn(c).expect("spawn")
}

fn done(c: Child) -> Output {
    c.wait().expect("wait")
}

/// A cooperation run of `duration` s on the loopback interface, agents `ids` behind the bridge:
/// the world, its endpoint and its output folder.
fn loopback_world(dir: &Path, run: &str, ids: &str, duration: &str, extra: &[&str]) -> (Child, String, PathBuf) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let out = dir.join("out");
    let duration = format!("duration={duration}");
    let mut args = vec!["run", "--run", run, "--variant", "cooperation", "--set", &duration];
    args.extend(extra);
    let out_s = out.to_str().expect("utf-8 path");
    args.extend(["--remote-agents", ids, "--listen", &endpoint, "-q", "--out", out_s]);
    (local(dir, &args, &[]), endpoint, out)
}

fn ok(what: &str, o: &Output) {
    assert!(o.status.success(), "{what} failed ({:?}):\n{}", o.status, stderr(o));
}

/// A free TCP port on the loopback interface.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).expect("free port").port()
}

fn events(dir: &Path) -> Vec<(u32, String)> {
    events_by(dir).into_iter().map(|(id, fault, _)| (id, fault)).collect()
}

/// `(agent, fault, detected_by)` of every row of `events.csv`.
fn events_by(dir: &Path) -> Vec<(u32, String, String)> {
    let text = std::fs::read_to_string(dir.join("events.csv")).expect("events.csv");
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[2].parse().expect("agent"), f[3].to_string(), f[4].to_string())
        })
        .collect()
}

#[test]
fn lockstep_through_the_bridge_writes_the_bytes_of_swarm_sim() {
    let Some(hosts) = hosts("lockstep_through_the_bridge_writes_the_bytes_of_swarm_sim") else { return };
    let dir = tmp();
    let g = RunGuard::new();
    let far = RunGuard::named(&format!("{}-r20", g.id));
    let endpoint = format!("tcp/{WORLD_IP}:7447");
    let out = dir.path().join("bridged");
    let world = on(
        &hosts.a,
        dir.path(),
        &[
            "run",
            "--run",
            &g.id,
            "--variant",
            "cooperation",
            "--remote-agents",
            "20..39",
            "--listen",
            &endpoint,
            "--out",
        ]
        .into_iter()
        .chain([out.to_str().unwrap(), "-q"])
        .collect::<Vec<_>>(),
    );
    let agents =
        on(hosts.agents_host(0), dir.path(), &["agents", "--run", &g.id, "--ids", "20..39", "--connect", &endpoint]);
    let (a, w) = (done(agents), done(world));
    ok("swarm agents", &a);
    ok("swarm run --listen", &w);
    assert!(stderr(&a).contains("agents 20..39 here"), "{}", stderr(&a));
    swarm_ok(dir.path(), &["sim", "--variant", "cooperation", "--out", "sim", "-q"]);
    assert_same_run(&dir.path().join("sim"), &out);
    let s = summary(&out);
    let agents = s["processes"]["agents"].as_array().expect("agents");
    assert_eq!(agents.len(), 40);
    for a in agents {
        assert_eq!(a["missed"], 0, "{a}");
    }
    g.assert_clean();
    far.assert_clean();
}

#[test]
fn a_cut_link_makes_the_remote_agents_silent_and_they_rejoin_when_it_returns() {
    let Some(hosts) = hosts("a_cut_link_makes_the_remote_agents_silent_and_they_rejoin_when_it_returns") else {
        return;
    };
    let dir = tmp();
    let g = RunGuard::new();
    let far = RunGuard::named(&format!("{}-r20", g.id));
    let endpoint = format!("tcp/{WORLD_IP}:7447");
    let out = dir.path().join("cut");
    // Real time at 10×: 250 ticks in 10 s, long enough to cut the link for 3 s and see it return.
    let args = [
        "run",
        "--run",
        &g.id,
        "--variant",
        "cooperation",
        "--set",
        "duration=100",
        "--realtime",
        "10",
        "--remote-agents",
        "20..39",
        "--listen",
        &endpoint,
        "-q",
        "--out",
        out.to_str().unwrap(),
    ];
    let world = on(&hosts.a, dir.path(), &args);
    let agents =
        on(hosts.agents_host(0), dir.path(), &["agents", "--run", &g.id, "--ids", "20..39", "--connect", &endpoint]);
    let partial = dir.path().join("cut.partial");
    assert!(eventually(60.0, || partial.join("events.csv").exists()), "the run did not start");
    std::thread::sleep(Duration::from_millis(1500));
    hosts.link(false).expect("cut the link");
    std::thread::sleep(Duration::from_secs(3));
    hosts.link(true).expect("restore the link");
    let (a, w) = (done(agents), done(world));
    ok("swarm agents", &a);
    ok("swarm run --listen", &w);
    let ev = events(&out);
    // How long the rejoin took, for the log of a run on a loaded machine: (agent, silent at
    // tick, revived at tick), 250 ticks in all, the link cut about ticks 37-112.
    let text = std::fs::read_to_string(out.join("events.csv")).expect("events.csv");
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let ticks_of =
        |fault: &str| -> Vec<u64> { rows.iter().filter(|r| r[3] == fault).filter_map(|r| r[0].parse().ok()).collect() };
    let (silent, revived) = (ticks_of("silent"), ticks_of("revived"));
    eprintln!(
        "silent at ticks {:?}..{:?}, revived at ticks {:?}..{:?} of 250",
        silent.iter().min(),
        silent.iter().max(),
        revived.iter().min(),
        revived.iter().max()
    );
    for id in 20..40 {
        let mine: Vec<&str> = ev.iter().filter(|(i, _)| *i == id).map(|(_, f)| f.as_str()).collect();
        assert!(mine.first() == Some(&"silent"), "agent {id}: {mine:?} (events {ev:?})");
        assert!(mine.contains(&"revived"), "agent {id} did not rejoin: {mine:?}");
    }
    assert!(ev.iter().all(|(i, _)| *i >= 20), "a local agent was affected: {ev:?}");
    assert_eq!(summary(&out)["complete"], true);
    g.assert_clean();
    far.assert_clean();
}

#[test]
fn the_bridge_refuses_another_build_and_another_scenario_and_serves_the_right_peer() {
    // On the loopback interface: no namespaces needed.
    let dir = tmp();
    let g = RunGuard::new();
    let far = RunGuard::named(&format!("{}-r30", g.id));
    let (world, endpoint, out) = loopback_world(dir.path(), &g.id, "30..39", "20", &[]);
    let join = ["agents", "--run", &g.id, "--ids", "30..39", "--connect", &endpoint, "--join-timeout", "30"];
    let other_build = done(local(dir.path(), &join, &[("MRV_BUILD_ID_OVERRIDE", "0123456789abcdef")]));
    assert_eq!(other_build.status.code(), Some(2), "{}", stderr(&other_build));
    assert!(stderr(&other_build).contains("refusing to join"), "{}", stderr(&other_build));
    let args: Vec<&str> = join.iter().copied().chain(["--expect-scenario", "00000000000000ff"]).collect();
    let other_scenario = done(local(dir.path(), &args, &[]));
    assert_eq!(other_scenario.status.code(), Some(2), "{}", stderr(&other_scenario));
    assert!(stderr(&other_scenario).contains("--expect-scenario"), "{}", stderr(&other_scenario));
    let right = done(local(dir.path(), &join, &[]));
    ok("swarm agents", &right);
    ok("swarm run --listen", &done(world));
    assert_eq!(summary(&out)["complete"], true);
    g.assert_clean();
    far.assert_clean();
}

#[test]
fn bad_bridge_flags_name_the_flag() {
    let dir = tmp();
    let cases: [(&[&str], &str); 4] = [
        (&["agents", "--run", "x", "--ids", "0..3", "--connect", "nonsense"], "--connect nonsense"),
        (&["agents", "--run", "x", "--ids", "0..3", "--connect", "udp/1.2.3.4:5"], "protocol `udp`"),
        (&["run", "--listen", "tcp/127.0.0.1:7447"], "--listen: only with --remote-agents"),
        (&["run", "--remote-agents", "20..39", "--listen", "tcp/nowhere"], "--listen tcp/nowhere"),
    ];
    for (args, want) in cases {
        let o = Command::new(swarm_exe()).args(args).current_dir(dir.path()).output().expect("run");
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
    }
}

/// The world-side bridge process of run `g`.
fn bridge_pid(g: &RunGuard) -> u32 {
    g.process_with(&format!("{}\0bridge\0", swarm_exe().display())).expect("the bridge process")
}

fn signal(sig: &str, pid: u32) {
    assert!(Command::new("kill").args([sig, &pid.to_string()]).status().expect("kill").success());
}

/// Every remote agent found silent was revived, and no local agent was touched.
fn silent_ones_came_back(out: &Path, remote: std::ops::Range<u32>) {
    let ev = events(out);
    for id in remote.clone() {
        let silent = ev.iter().filter(|(i, f)| *i == id && f == "silent").count();
        let revived = ev.iter().filter(|(i, f)| *i == id && f == "revived").count();
        assert_eq!(silent, revived, "agent {id}: {ev:?}");
    }
    assert!(ev.iter().all(|(i, _)| remote.contains(i)), "a local agent was affected: {ev:?}");
}

#[test]
fn a_killed_bridge_is_restarted_and_the_remote_agents_carry_on() {
    // On the loopback interface: no namespaces needed.
    let dir = tmp();
    let g = RunGuard::new();
    let far = RunGuard::named(&format!("{}-r30", g.id));
    let (world, endpoint, out) = loopback_world(dir.path(), &g.id, "30..39", "60", &["--realtime", "10"]);
    let agents = local(dir.path(), &["agents", "--run", &g.id, "--ids", "30..39", "--connect", &endpoint], &[]);
    let partial = dir.path().join("out.partial");
    assert!(eventually(60.0, || partial.join("events.csv").exists()), "the run did not start");
    std::thread::sleep(Duration::from_millis(1000));
    signal("-9", bridge_pid(&g));
    let (a, w) = (done(agents), done(world));
    ok("swarm agents", &a);
    ok("swarm run --listen", &w);
    assert!(stderr(&w).contains("the Zenoh bridge of agents 30..39 ended (signal 9); restarting it"), "{}", stderr(&w));
    let s = summary(&out);
    assert_eq!(s["complete"], true);
    assert_eq!(s["processes"]["bridge"]["restarts"], 1, "{}", s["processes"]);
    // Silent only if the restart took longer than the deadline; then each one came back.
    silent_ones_came_back(&out, 30..40);
    g.assert_clean();
    far.assert_clean();
}

#[test]
fn both_sides_of_the_bridge_keep_running_through_sigstop_and_sigcont() {
    let dir = tmp();
    let g = RunGuard::new();
    let far = RunGuard::named(&format!("{}-r30", g.id));
    let (world, endpoint, out) = loopback_world(dir.path(), &g.id, "30..39", "100", &["--realtime", "10"]);
    let agents = local(dir.path(), &["agents", "--run", &g.id, "--ids", "30..39", "--connect", &endpoint], &[]);
    let partial = dir.path().join("out.partial");
    assert!(eventually(60.0, || partial.join("events.csv").exists()), "the run did not start");
    std::thread::sleep(Duration::from_millis(1000));
    let bridge = bridge_pid(&g);
    for pid in [bridge, agents.pid()] {
        signal("-STOP", pid);
        std::thread::sleep(Duration::from_millis(1500));
        signal("-CONT", pid);
        std::thread::sleep(Duration::from_millis(1000));
    }
    let (a, w) = (done(agents), done(world));
    ok("swarm agents", &a);
    ok("swarm run --listen", &w);
    let s = summary(&out);
    assert_eq!(s["complete"], true);
    assert_eq!(s["processes"]["bridge"]["restarts"], 0, "{}", s["processes"]);
    silent_ones_came_back(&out, 30..40);
    g.assert_clean();
    far.assert_clean();
}

/// `swarm run` in namespace `a` with agents 10..19 behind one bridge (host b) and 20..39 behind
/// another (host c), 0..9 local; `extra` flags added. Returns the world and both agents sides.
fn three_hosts(hosts: &Hosts, dir: &Path, run: &str, out: &Path, extra: &[&str]) -> (Child, Child, Child) {
    let (eb, ec) = (format!("tcp/{}:7447", world_ip(0)), format!("tcp/{}:7447", world_ip(1)));
    let mut args = vec!["run", "--run", run, "--variant", "cooperation"];
    args.extend(extra);
    args.extend(["--remote-agents", "10..19", "--listen", &eb, "--remote-agents", "20..39", "--listen", &ec]);
    args.extend(["-q", "--out", out.to_str().expect("utf-8 path")]);
    let world = on(&hosts.a, dir, &args);
    let b = on(hosts.agents_host(0), dir, &["agents", "--run", run, "--ids", "10..19", "--connect", &eb]);
    let c = on(hosts.agents_host(1), dir, &["agents", "--run", run, "--ids", "20..39", "--connect", &ec]);
    (world, b, c)
}

#[test]
fn three_hosts_in_lockstep_with_remote_kills_and_restarts_write_the_bytes_of_swarm_sim() {
    let test = "three_hosts_in_lockstep_with_remote_kills_and_restarts_write_the_bytes_of_swarm_sim";
    let Some(hosts) = agents_hosts(test, 2) else { return };
    let dir = tmp();
    let g = RunGuard::new();
    let (far_b, far_c) = (RunGuard::named(&format!("{}-r10", g.id)), RunGuard::named(&format!("{}-r20", g.id)));
    let faults = [
        "--set",
        "duration=100",
        "--kill",
        "15@20",
        "--kill",
        "25@30",
        "--freeze",
        "31@10..14",
        "--restart-after",
        "8",
    ];
    let out = dir.path().join("three");
    let (world, b, c) = three_hosts(&hosts, dir.path(), &g.id, &out, &faults);
    let (c, b, w) = (done(c), done(b), done(world));
    ok("swarm agents (host c)", &c);
    ok("swarm agents (host b)", &b);
    ok("swarm run --listen ×2", &w);
    let mut sim = vec!["sim", "--variant", "cooperation", "--out", "sim", "-q", "--set", "duration=100"];
    // The in-process twins of the planned faults.
    sim.extend(["--freeze-mrv", "15@20", "--freeze-mrv", "25@30", "--freeze-mrv", "31@10..14", "--restart-after", "8"]);
    swarm_ok(dir.path(), &sim);
    assert_same_run(&dir.path().join("sim"), &out);
    let s = summary(&out);
    let bridges = s["processes"]["bridges"].as_array().expect("processes.bridges");
    assert_eq!(bridges.len(), 2, "{}", s["processes"]);
    assert_eq!(bridges[1]["agents"].as_array().map(Vec::len), Some(20));
    for a in s["processes"]["agents"].as_array().expect("agents") {
        let restarts = if [15, 25].contains(&a["id"].as_u64().unwrap()) { 1 } else { 0 };
        assert_eq!(a["restarts"], restarts, "{a}");
    }
    let ev = events(&out);
    for (id, what) in [(15, "kill"), (15, "restart"), (25, "kill"), (25, "restart"), (31, "stop"), (31, "continue")] {
        assert!(ev.iter().any(|(i, f)| *i == id && f == what), "no {what} of agent {id}: {ev:?}");
    }
    g.assert_clean();
    far_b.assert_clean();
    far_c.assert_clean();
}

#[test]
fn a_cut_link_on_one_of_three_hosts_leaves_the_others_running_and_a_dead_remote_agent_is_restarted() {
    let test = "a_cut_link_on_one_of_three_hosts_leaves_the_others_running_and_a_dead_remote_agent_is_restarted";
    let Some(hosts) = agents_hosts(test, 2) else { return };
    let dir = tmp();
    let g = RunGuard::new();
    let (far_b, far_c) = (RunGuard::named(&format!("{}-r10", g.id)), RunGuard::named(&format!("{}-r20", g.id)));
    let out = dir.path().join("cut");
    // Real time at 10×: 250 ticks in 10 s.
    let extra = ["--set", "duration=100", "--realtime", "10", "--restart-after", "4"];
    let (world, b, c) = three_hosts(&hosts, dir.path(), &g.id, &out, &extra);
    let partial = dir.path().join("cut.partial");
    assert!(eventually(60.0, || partial.join("events.csv").exists()), "the run did not start");
    std::thread::sleep(Duration::from_millis(1500));
    // Agent 25 dies on host c, unasked: its host tells the world, which has it started again.
    let agent_25 = far_c.process_with("--id\x0025\x00").expect("agent 25's process");
    signal("-9", agent_25);
    hosts.link_of(0, false).expect("cut host b's link");
    std::thread::sleep(Duration::from_secs(3));
    hosts.link_of(0, true).expect("restore host b's link");
    let (c, b, w) = (done(c), done(b), done(world));
    ok("swarm agents (host c)", &c);
    ok("swarm agents (host b)", &b);
    ok("swarm run --listen ×2", &w);
    let ev = events_by(&out);
    for id in 10..20 {
        let mine: Vec<&str> = ev.iter().filter(|(i, ..)| *i == id).map(|(_, f, _)| f.as_str()).collect();
        assert!(mine.first() == Some(&"silent"), "agent {id}: {mine:?} (events {ev:?})");
        assert!(mine.contains(&"revived"), "agent {id} did not rejoin: {mine:?}");
    }
    let of_25: Vec<(&str, &str)> =
        ev.iter().filter(|(i, ..)| *i == 25).map(|(_, f, by)| (f.as_str(), by.as_str())).collect();
    // Real time does not wait for a restart: MRV 25 moves again at its hello (`revived`).
    assert_eq!(of_25, [("died", "bridge"), ("restart", "plan"), ("revived", "message")], "events {ev:?}");
    let others: Vec<&(u32, String, String)> = ev.iter().filter(|(i, ..)| !(10..20).contains(i) && *i != 25).collect();
    assert!(others.is_empty(), "the cut on host b touched other hosts' agents: {others:?}");
    let s = summary(&out);
    assert_eq!(s["complete"], true);
    let a25 = &s["processes"]["agents"].as_array().expect("agents")[25];
    assert_eq!(a25["restarts"], 1, "{a25}");
    assert!(a25["ticks_answered"].as_u64().unwrap() > 150, "agent 25 did not carry on after its restart: {a25}");
    g.assert_clean();
    far_b.assert_clean();
    far_c.assert_clean();
}

#[test]
fn bad_remote_agents_flags_name_the_flag() {
    let dir = tmp();
    let cases: [(&[&str], &str); 3] = [
        (
            &["run", "--remote-agents", "10..19", "--remote-agents", "20..29", "--listen", "tcp/127.0.0.1:7447"],
            "--listen: 1 endpoints for 2 --remote-agents ranges",
        ),
        (
            &["run", "--remote-agents", "10..19", "--remote-agents", "15..29"],
            "--remote-agents 15..29: overlaps --remote-agents 10..19",
        ),
        (
            &[
                "run",
                "--remote-agents",
                "10..19",
                "--listen",
                "tcp/127.0.0.1:7447",
                "--remote-agents",
                "20..29",
                "--listen",
                "tcp/127.0.0.1:7447",
            ],
            "each agents host needs its own endpoint",
        ),
    ];
    for (args, want) in cases {
        let o = Command::new(swarm_exe()).args(args).current_dir(dir.path()).output().expect("run");
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{args:?}: {}", stderr(&o));
    }
}
