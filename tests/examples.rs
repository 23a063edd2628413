//! The programs in `examples/` run and do what their doc says: a scenario from code, reading a
//! recording that `swarm sim` wrote, and a hand-written agent loop that a real world accepts
//! and that moves its MRV exactly as `swarm agent` would.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use crate::util::{RunGuard, Spawned, assert_same_run, eventually, stderr, summary, swarm_exe, swarm_ok, tmp};

/// `target/<profile>/examples/<name>`: `cargo test` builds the examples beside `swarm`.
fn example(name: &str) -> PathBuf {
    let exe = swarm_exe().parent().expect("target dir").join("examples").join(name);
    assert!(
        exe.is_file(),
        "{}: not built (`cargo test` builds the examples; `--test tests` alone does not)",
        exe.display()
    );
    exe
}

fn run_example(cwd: &Path, name: &str, args: &[&str]) -> Output {
    let o = Command::new(example(name)).args(args).current_dir(cwd).output().expect("run example");
    assert!(o.status.success(), "{name} {args:?}: {}\n{}", o.status, stderr(&o));
    o
}

#[test]
fn scenario_from_code_runs_and_reports_arrivals() {
    let d = tmp();
    let o = run_example(d.path(), "scenario_from_code", &[]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("t =   0.0 s") && out.contains("of 16 MRVs"), "{out}");
    assert!(out.lines().last().is_some_and(|l| l.starts_with("arrived ") && l.contains(" of 16 ")), "{out}");
}

#[test]
fn read_recording_reads_what_swarm_sim_wrote() {
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--set", "duration=20", "--out", "o", "-q"]);
    let o = run_example(d.path(), "read_recording", &["o/run.bin"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("scenario fig10") && out.contains("40 MRVs"), "{out}");
    assert_eq!(out.lines().filter(|l| l.starts_with("MRV ")).count(), 40, "{out}");
    let bad = Command::new(example("read_recording")).current_dir(d.path()).output().expect("run");
    assert!(!bad.status.success() && stderr(&bad).contains("usage: read_recording"), "{}", stderr(&bad));
}

#[test]
fn a_bare_agent_loop_joins_a_world_and_answers_like_swarm_agent() {
    bare_agent_equals_sim(&["fig10", "--variant", "cooperation", "--set", "duration=20", "-q"]);
}

/// With messages: the example reads its inbox beside each sample and relays hop counts.
#[test]
fn a_bare_agent_loop_relays_messages_like_swarm_agent() {
    bare_agent_equals_sim(&["relay", "--variant", "relay", "--set", "duration=40", "-q"]);
}

fn bare_agent_equals_sim(flags: &[&str]) {
    let d = tmp();
    let g = RunGuard::new();
    swarm_ok(d.path(), &[&["sim"][..], flags, &["--out", "sim"]].concat());
    let world = Spawned::new(
        d.path(),
        &[&["run"][..], flags, &["--run", &g.id, "--remote-agents", "5..5", "--out", "run"]].concat(),
    );
    // As a user would: start the agent once the world is up (it refuses a run id that already
    // has live nodes, and an agent waiting for its world has one).
    assert!(eventually(60.0, || !g.files().is_empty()), "the world of run {} never created its services", g.id);
    let agent = Command::new(example("bare_agent"))
        .args([g.id.as_str(), "5"])
        .current_dir(d.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn bare_agent");
    let a = agent.wait_with_output().expect("bare_agent");
    let w = world.wait();
    assert!(w.status.success(), "world: {}", stderr(&w));
    assert!(a.status.success(), "bare_agent: {}", stderr(&a));
    assert!(String::from_utf8_lossy(&a.stdout).contains("the world said Stop"));
    let p = &summary(&d.path().join("run"))["processes"]["agents"];
    let agents = p.as_array().expect("agents");
    let five = agents.iter().find(|x| x["id"] == 5).expect("agent 5");
    let zero = agents.iter().find(|x| x["id"] == 0).expect("agent 0");
    assert_eq!(five["ticks_answered"], zero["ticks_answered"], "{five} vs {zero}");
    assert_eq!(five["ended"], "external", "{five}");
    // The hand-written loop is the same agent: the run is the in-process run, byte for byte.
    assert_same_run(&d.path().join("sim"), &d.path().join("run"));
    g.assert_clean();
}
