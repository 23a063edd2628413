//! Agents in Python (`python/mrv_agent`, `examples/python`): the same runs as `swarm sim`,
//! mixed runs, faults, garbage, protocol refusals, real time and `swarm world`.
//!
//! The harness makes its own venv (`target/python-venv-4`: iceoryx2, mcap and the ROS 2
//! checker's packages from PyPI). Under CI a missing Python or package index fails the tests;
//! elsewhere it is a skip with a message.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use crate::util::{
    RunGuard, Spawned, assert_same_run, eventually, kill_world_and_expect_agents_gone, run_equals_sim, stderr, summary,
    swarm, swarm_ok, tmp,
};

/// What the venv holds: the iceoryx2 bindings the kit is tested with, the `mcap` reader of the
/// Foxglove tests, and the ROS 2 tests' independent side (zenoh, rosbags' typestores, the
/// ROS 2 MCAP decoder, XXH3 for rmw_zenoh's GIDs), and pandas for the outputs page's example.
const PY_PACKAGES: [&str; 7] = [
    "iceoryx2==0.10.0",
    "mcap==1.6.0",
    "eclipse-zenoh==1.10.2",
    "rosbags==0.11.9",
    "mcap-ros2-support==0.6.0",
    "xxhash==4.1.0",
    "pandas==3.1.2",
];
/// The venv's folder under `target/`; renamed whenever `PY_PACKAGES` changes.
const VENV: &str = "python-venv-4";

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The venv's interpreter, made once per machine (a venv is built beside and renamed into
/// place, so parallel test processes never see half of one).
pub fn python() -> Option<&'static Path> {
    static PY: OnceLock<Option<PathBuf>> = OnceLock::new();
    PY.get_or_init(|| match make_venv() {
        Ok(p) => {
            compile_kit(&p);
            Some(p)
        }
        Err(why) => {
            assert!(std::env::var("CI").is_err(), "CI needs the Python agent kit's venv: {why}");
            eprintln!("skipped: Python agents need python3 with venv and PyPI ({why})");
            None
        }
    })
    .as_deref()
}

/// What a whole venv imports.
const IMPORTS: &str = "import iceoryx2, mcap, zenoh, rosbags, mcap_ros2, xxhash, pandas";

fn make_venv() -> Result<PathBuf, String> {
    let target = repo().join("target");
    let venv = target.join(VENV);
    let py = venv.join("bin/python");
    let works = |py: &Path| Command::new(py).args(["-c", IMPORTS]).output().is_ok_and(|o| o.status.success());
    if works(&py) {
        return Ok(py);
    }
    let fresh = target.join(format!("python-venv-new-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&fresh);
    let run = |c: &mut Command, what: &str| -> Result<(), String> {
        let o = c.output().map_err(|e| format!("{what}: {e}"))?;
        if o.status.success() { Ok(()) } else { Err(format!("{what}: {}", String::from_utf8_lossy(&o.stderr).trim())) }
    };
    run(Command::new("python3").args(["-m", "venv"]).arg(&fresh), "python3 -m venv")?;
    run(
        Command::new(fresh.join("bin/python"))
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
            .args(PY_PACKAGES),
        &format!("pip install {}", PY_PACKAGES.join(" ")),
    )?;
    if std::fs::rename(&fresh, &venv).is_err() {
        // Another test process got there first.
        let _ = std::fs::remove_dir_all(&fresh);
    }
    if works(&py) { Ok(py) } else { Err(format!("{} cannot `{IMPORTS}`", py.display())) }
}

/// Compiles the kit to bytecode once, as `pip install ./python` would: where
/// `PYTHONDONTWRITEBYTECODE` is set, every agent of every test would compile it again. Best
/// effort: without the bytecode the agents only start slower.
fn compile_kit(py: &Path) {
    let _ = Command::new(py).args(["-m", "compileall", "-q"]).arg(repo().join("python/mrv_agent")).output();
}

/// `--agent-command` value running `script` (repo-relative) for `ids` (`None`: every MRV).
fn agent_command(py: &Path, ids: Option<&str>, script: &str, extra: &str) -> String {
    let cmd = format!("{} {} {extra} --run {{run}} --id {{id}}", py.display(), repo().join(script).display());
    match ids {
        Some(r) => format!("{r}={cmd}"),
        None => cmd,
    }
}

const REPORT: &str = "examples/python/report_agent.py";
const HOSTILE: &str = "tests/python/hostile_agent.py";
const FIG10: [&str; 3] = ["fig10", "--variant", "cooperation"];

/// fig10 (cooperation): `swarm run run_flags` writes the same bytes as `swarm sim sim_flags`.
fn python_run_equals_sim(run_flags: &[&str], sim_flags: &[&str]) -> serde_json::Value {
    run_equals_sim(&FIG10, run_flags, sim_flags).1
}

#[test]
fn the_kit_has_the_rust_layout() {
    let Some(py) = python() else { return };
    let o = Command::new(py)
        .args(["-c", "import json, mrv_agent.protocol as p; print(json.dumps(p.layout()))"])
        .env("PYTHONPATH", repo().join("python"))
        .output()
        .expect("python");
    assert!(o.status.success(), "{}", stderr(&o));
    let kit: serde_json::Value = serde_json::from_slice(&o.stdout).expect("layout json");
    let (fields, sizes) = crate::protocol::layout();
    for (_, rust, size) in &sizes {
        assert_eq!(kit[rust]["size"].as_u64(), Some(*size as u64), "python/mrv_agent/protocol.py: size of {rust}");
    }
    for (_, rust, field, off) in &fields {
        assert_eq!(
            kit[rust]["fields"][field].as_u64(),
            Some(*off as u64),
            "python/mrv_agent/protocol.py: {rust}.{field} is not at offset {off}"
        );
    }
    for (_, rust, _) in &sizes {
        let n = kit[rust]["fields"].as_object().map_or(0, |m| m.len());
        assert_eq!(n, fields.iter().filter(|f| f.1 == *rust).count(), "python/mrv_agent/protocol.py: fields of {rust}");
    }
}

/// fig10, seed 1, lockstep, every MRV the Python report agent: the same bytes as `swarm sim`
/// (`txy` included, so the t = 20 s states agree exactly, not only to 1e-9).
#[test]
fn forty_python_agents_run_fig10_as_sim_does() {
    let Some(py) = python() else { return };
    let s = python_run_equals_sim(&["--agent-command", &agent_command(py, None, REPORT, "")], &[]);
    let agents = s["processes"]["agents"].as_array().expect("agents");
    assert_eq!(agents.len(), 40);
    assert!(
        agents.iter().all(|a| a["ticks_answered"].as_u64() == Some(626)),
        "every agent answered every tick (0..=625)"
    );
    assert!(s["processes"]["dropped"].as_object().is_none_or(|m| m.is_empty()), "{}", s["processes"]["dropped"]);
}

#[test]
fn rust_and_python_agents_mix_in_one_run() {
    let Some(py) = python() else { return };
    python_run_equals_sim(&["--agent-command", &agent_command(py, Some("20..39"), REPORT, "")], &[]);
}

/// Killing a Python agent is what freezing its MRV is in process, byte for byte; so are a
/// restart with the freeze's restart, and a SIGSTOP / SIGCONT (`--freeze`) past the deadline.
#[test]
fn killing_a_python_agent_equals_freeze_mrv() {
    let Some(py) = python() else { return };
    let cmd = agent_command(py, Some("20..39"), REPORT, "");
    python_run_equals_sim(&["--agent-command", &cmd, "--kill", "25@60"], &["--freeze-mrv", "25@60"]);
    let s = python_run_equals_sim(
        &["--agent-command", &cmd, "--kill", "30@20", "--restart-after", "15"],
        &["--freeze-mrv", "30@20", "--restart-after", "15"],
    );
    let a30 = &s["processes"]["agents"][30];
    assert_eq!(a30["restarts"], 1, "{a30}");
    let s = python_run_equals_sim(
        &["--agent-command", &cmd, "--freeze", "27@20..40", "--deadline-ms", "1500"],
        &["--freeze-mrv", "27@20..40"],
    );
    let a27 = &s["processes"]["agents"][27];
    assert!(a27["late"].as_u64().is_some_and(|l| l >= 1), "the answer to tick 50 came late: {a27}");
    assert_eq!(a27["ended"], "exit 0", "{a27}");
}

/// A Python agent that sends, every tick, a command for the wrong tick, one with NaN, one of
/// another run and one of another protocol version before its answer: all dropped and counted,
/// result unchanged.
#[test]
fn garbage_from_a_python_agent_is_dropped_and_counted() {
    let Some(py) = python() else { return };
    let s = python_run_equals_sim(&["--agent-command", &agent_command(py, Some("7"), HOSTILE, "garbage")], &[]);
    let dropped = &s["processes"]["dropped"];
    let answered = s["processes"]["agents"][7]["ticks_answered"].as_u64().expect("answered");
    assert_eq!(answered, 626);
    for reason in ["future_tick", "wrong_run", "wrong_protocol"] {
        assert_eq!(dropped[reason].as_u64(), Some(answered), "{reason}: {dropped}");
    }
    // From tick 1 on: a NaN answer to the tick before (named for its NaN, not its age) and a
    // valid answer to the tick before (late).
    assert_eq!(dropped["non_finite"].as_u64(), Some(answered - 1), "{dropped}");
    assert_eq!(dropped["stale_tick"].as_u64(), Some(answered - 1), "{dropped}");
    assert_eq!(s["processes"]["agents"][7]["late"].as_u64(), Some(answered - 1));
}

/// Issue 52: a flood of wake events (400 a tick, spread over every MRV's event id, as an event
/// names no sender) changes no byte of the run and is counted (`extra_wakes`); iceoryx2 folds
/// the pending events of one id into one, so it costs the world a wake-up per id per wait.
#[test]
fn a_flood_of_wake_events_changes_nothing_and_is_counted() {
    let Some(py) = python() else { return };
    let flood = agent_command(py, Some("5"), HOSTILE, "wake-flood-all 400");
    let s = python_run_equals_sim(&["--agent-command", &flood], &[]);
    let extra: u64 = s["processes"]["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .map(|a| a["extra_wakes"].as_u64().expect("extra_wakes"))
        .sum();
    assert!(extra > 0, "the flood was counted: {}", s["processes"]["agents"]);
    assert_eq!(s["result"]["faults"]["dropped"], 0, "nobody is blamed for events that name no sender");
}

/// The world owns what neighbours hear: agents that ignore `control.cooperation` and never lie
/// give the bytes of `swarm sim` without cooperation and with byzantine MRVs, and the liars
/// are named.
#[test]
fn what_neighbours_hear_is_the_worlds_for_any_program() {
    let Some(py) = python() else { return };
    let cmd = agent_command(py, None, HOSTILE, "honest-liar");
    let no_coop = ["fig10", "--variant", "no_cooperation"];
    run_equals_sim(&no_coop, &["--agent-command", &cmd], &[]);
    let liars = ["--set", "faults.byzantine_count=3"];
    let (d, s) = run_equals_sim(&FIG10, &["--agent-command", &cmd, liars[0], liars[1]], &liars);
    let ids = s["result"]["faults"]["byzantine_ids"].as_array().expect("byzantine_ids").clone();
    assert_eq!(ids.len(), 3, "{ids:?}");
    let events = std::fs::read_to_string(d.path().join("run/events.csv")).expect("events.csv");
    for id in &ids {
        assert!(events.contains(&format!("0,0.0,{id},byzantine,always_on,,\n")), "{events}");
    }
    assert!(s["processes"]["agents"].as_array().expect("agents").iter().all(|a| a["ticks_answered"] == 626));
}

/// Another protocol version is refused on both sides, with one line naming both versions.
#[test]
fn another_protocol_version_is_refused_on_both_sides() {
    let Some(py) = python() else { return };
    let d = tmp();
    // The agent reads the spec and refuses.
    let g = RunGuard::new();
    let (ours, other) = (ipc::PROTOCOL_VERSION, ipc::PROTOCOL_VERSION + 1);
    let cmd = agent_command(py, Some("3"), HOSTILE, &format!("speak-protocol {other}"));
    let o = swarm(d.path(), &["run", "fig10", "--run", &g.id, "--out", "a", "-q", "--agent-command", &cmd]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("agent 3: the world of run")
            && e.contains(&format!("speaks protocol {ours}, this agent speaks protocol {other}")),
        "{e}"
    );
    assert!(e.contains("agent 3 ended (exit 2) before it joined"), "{e}");
    g.assert_clean();
    // The agent says hello as the other protocol anyway: the world refuses it.
    let g = RunGuard::new();
    let cmd = agent_command(py, Some("3"), HOSTILE, &format!("hello-protocol {other}"));
    let o = swarm(
        d.path(),
        &["run", "fig10", "--run", &g.id, "--out", "b", "--agent-command", &cmd, "--join-timeout", "4"],
    );
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains("refused agent 3 (pid")
            && e.contains(&format!("it speaks protocol {other}, this world speaks protocol {ours}")),
        "{e}"
    );
    assert!(e.contains(&format!("did not join within 4 s (refused: agent 3: it speaks protocol {other}")), "{e}");
    assert_eq!(e.matches("refused agent 3").count(), 1, "one line per refusal: {e}");
    g.assert_clean();
}

/// Contact-aware repulsion is ported (the same bytes as `swarm sim`); the safety filter is not,
/// and the Python report agent refuses a run that asks for it, naming the key.
#[test]
fn python_agents_port_contact_repulsion_and_refuse_the_safety_filter() {
    let Some(py) = python() else { return };
    let cmd = agent_command(py, Some("20..39"), REPORT, "");
    let contact = ["--set", "control.repulsion_model=contact", "--set", "duration=100"];
    let mut run = vec!["--agent-command", cmd.as_str()];
    run.extend(contact);
    python_run_equals_sim(&run, &contact);
    let d = tmp();
    let g = RunGuard::new();
    let o = swarm(
        d.path(),
        &[
            "run",
            "fig10",
            "--set",
            "control.safety=barrier",
            "--run",
            &g.id,
            "--out",
            "b",
            "-q",
            "--agent-command",
            &cmd,
        ],
    );
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("control.safety is `barrier`") && e.contains("agents/src/safety.rs"), "{e}");
    g.assert_clean();
}

/// Real time with Python agents, profiled: every tick answered at 10×, `latency.json` written.
#[test]
fn python_agents_run_in_real_time_with_a_profile() {
    let Some(py) = python() else { return };
    let d = tmp();
    let g = RunGuard::new();
    let cmd = agent_command(py, None, REPORT, "");
    let args = [
        "run",
        "fig10",
        "--variant",
        "cooperation",
        "--run",
        &g.id,
        "--out",
        "rt",
        "-q",
        "--set",
        "duration=20",
        "--realtime",
        "10",
        "--profile",
        "--agent-command",
        &cmd,
    ];
    swarm_ok(d.path(), &args);
    let s = summary(&d.path().join("rt"));
    assert_eq!(s["processes"]["mode"], "realtime");
    let answered: u64 = s["processes"]["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .map(|a| a["ticks_answered"].as_u64().unwrap_or(0))
        .sum();
    // 50 ticks × 40 agents; a loaded machine may miss a few in real time.
    assert!(answered >= 40 * 45, "answered {answered} of {}", 40 * 50);
    assert!(d.path().join("rt/latency.json").exists());
    g.assert_clean();
}

/// `swarm world` and Python agents started by hand, some before the world: the same bytes as
/// `swarm sim`; a SIGTERM ends a waiting agent cleanly.
#[test]
fn swarm_world_takes_python_agents_started_by_hand() {
    let Some(py) = python() else { return };
    let d = tmp();
    let g = RunGuard::new();
    let agent = |id: u32| {
        let mut c = Command::new(py);
        c.arg(repo().join(REPORT)).args(["--run", &g.id, "--id", &id.to_string()]);
        c.stdout(std::process::Stdio::null()).stderr(std::process::Stdio::piped());
        c.spawn().expect("python agent")
    };
    // Agents 0..4 wait for a world that is not there yet.
    let mut early: Vec<_> = (0..5).map(agent).collect();
    assert!(eventually(20.0, || g.files().len() > 1), "the early agents made their nodes");
    let world =
        Spawned::new(d.path(), &["world", "fig10", "--variant", "cooperation", "--run", &g.id, "--out", "run", "-q"]);
    let mut late: Vec<_> = (5..40).map(agent).collect();
    let o = world.wait();
    if !o.status.success() {
        let agents: Vec<String> = early
            .into_iter()
            .chain(late)
            .enumerate()
            .map(|(i, c)| format!("agent {i}: {}", stderr(&c.wait_with_output().expect("agent"))))
            .collect();
        panic!("world: {}\n{}", stderr(&o), agents.join("\n"));
    }
    for c in early.iter_mut().chain(late.iter_mut()) {
        let st = c.wait().expect("agent");
        assert!(st.success(), "agent exit {st:?}");
    }
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--out", "sim", "-q"]);
    assert_same_run(&d.path().join("run"), &d.path().join("sim"));
    g.assert_clean();

    // A waiting agent ends on SIGTERM (143) or Ctrl-C (130), and leaves no file behind.
    for (sig, status) in [("-TERM", 143), ("-INT", 130)] {
        let g = RunGuard::new();
        let mut c = Command::new(py);
        c.arg(repo().join(REPORT)).args(["--run", &g.id, "--id", "0"]).stderr(std::process::Stdio::piped());
        let child = c.spawn().expect("python agent");
        assert!(eventually(20.0, || !g.files().is_empty()), "the agent made its node");
        let _ = Command::new("kill").args([sig, &child.id().to_string()]).status();
        let o = child.wait_with_output().expect("wait");
        assert_eq!(o.status.code(), Some(status), "kill {sig}: {}", stderr(&o));
        assert!(stderr(&o).contains("terminated by signal"), "{}", stderr(&o));
        g.assert_clean();
    }
}

/// The README's example agent and the search example run side by side (a short fig10: every
/// agent answers every tick).
#[test]
fn the_readme_and_search_agents_run() {
    let Some(py) = python() else { return };
    let d = tmp();
    let g = RunGuard::new();
    let minimal = agent_command(py, Some("0..19"), "examples/python/minimal_agent.py", "");
    let search = agent_command(py, Some("20..39"), "examples/python/search_agent.py", "");
    let args = [
        "run",
        "fig10",
        "--variant",
        "no_cooperation",
        "--run",
        &g.id,
        "--out",
        "m",
        "-q",
        "--set",
        "duration=8",
        "--agent-command",
        &minimal,
        "--agent-command",
        &search,
    ];
    swarm_ok(d.path(), &args);
    let s = summary(&d.path().join("m"));
    let agents = s["processes"]["agents"].as_array().expect("agents");
    assert!(agents.iter().all(|a| a["ticks_answered"].as_u64() == Some(21)), "{}", s["processes"]);
    g.assert_clean();
}

/// When the world is SIGKILLed, every Python agent exits and nothing of the run is left: mid-run
/// (`PR_SET_PDEATHSIG`, or the kit's liveness check), and while they are still starting (in
/// their imports, before the kit's own watch: each was started through `mrv-agent exec`, which
/// asked the kernel for SIGTERM at the world's death before Python began).
#[test]
fn python_agents_exit_when_their_world_is_killed() {
    let Some(py) = python() else { return };
    // Killed mid-run and while the agents still start (nodes half made, services half open).
    for mid_run in [true, false] {
        let d = tmp();
        let g = RunGuard::new();
        let cmd = agent_command(py, None, REPORT, "");
        let world = Spawned::new(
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
                "--agent-command",
                &cmd,
            ],
        );
        let txy = d.path().join("o.partial").join("txy");
        // The world, the kit's fork server and its 40 agents.
        let ready = || g.processes().len() == 42 && (!mid_run || std::fs::metadata(&txy).is_ok_and(|m| m.len() > 0));
        assert!(eventually(60.0, ready), "the run did not start");
        // The last Python agent out finds no live node and removes the run's files itself.
        kill_world_and_expect_agents_gone(d.path(), &g, world, 40, false);
    }
}

/// The code blocks of `docs/agents.md` run: the smallest agent drives MRVs 0 and 1 of a short
/// fig10 run, and the block on `check_reply` passes its own assertions.
#[test]
fn docs_agents_code_blocks_run() {
    let Some(py) = python() else { return };
    let doc = std::fs::read_to_string(repo().join("docs/agents.md")).expect("docs/agents.md");
    let blocks: Vec<&str> = doc.split("```python\n").skip(1).map(|b| b.split("```").next().unwrap_or("")).collect();
    assert_eq!(blocks.len(), 2, "docs/agents.md: the smallest agent and the check_reply block");
    let d = tmp();
    let agent = d.path().join("my_agent.py");
    std::fs::write(&agent, blocks[0]).unwrap();
    let check = d.path().join("check.py");
    std::fs::write(&check, blocks[1]).unwrap();
    let o = Command::new(py).arg(&check).env("PYTHONPATH", repo().join("python")).output().expect("python");
    assert!(o.status.success(), "docs/agents.md check_reply block: {}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("MRV 3, tick 12: reply.track_rates[0] = nan: non_finite"));
    let g = RunGuard::new();
    let cmd = format!("0..1=env PYTHONPATH={} {} {}", repo().join("python").display(), py.display(), agent.display());
    let args = [
        "run",
        "fig10",
        "--variant",
        "cooperation",
        "--set",
        "duration=20",
        "--run",
        &g.id,
        "--out",
        "o",
        "-q",
        "--strict",
        "--agent-command",
        &cmd,
    ];
    let o = crate::util::swarm(d.path(), &args);
    assert!(o.status.success(), "docs/agents.md smallest agent: {}", stderr(&o));
    let s = summary(&d.path().join("o"));
    assert_eq!(s["processes"]["agents"][0]["ticks_answered"], 51);
    g.assert_clean();
}

/// The pandas block of `docs/outputs.md` reads a fresh `swarm sim fig10` and `swarm mc fig10`
/// from the folders it names.
#[test]
fn docs_outputs_pandas_example_runs() {
    let Some(py) = python() else { return };
    let doc = std::fs::read_to_string(repo().join("docs/outputs.md")).expect("docs/outputs.md");
    let block = doc.split("```python\n").nth(1).and_then(|b| b.split("```").next()).expect("a python block");
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--set", "duration=20", "-q"]);
    swarm_ok(d.path(), &["mc", "fig10", "--runs", "3", "--set", "duration=20", "-q"]);
    swarm_ok(d.path(), &["sim", "relay", "--set", "duration=20", "-q"]);
    swarm_ok(d.path(), &["export", "out/relay-1/relay", "--messages"]);
    let g = RunGuard::new();
    let own = agent_command(py, None, "examples/python/relay_telemetry_agent.py", "");
    let own_run = ["run", "relay", "--variant", "relay", "--set", "duration=20", "--run", &g.id, "--out", "own", "-q"];
    swarm_ok(d.path(), &[&own_run[..], &["--agent-command", &own]].concat());
    swarm_ok(d.path(), &["export", "own", "--telemetry", "-q"]);
    g.assert_clean();
    std::fs::write(d.path().join("read.py"), block).unwrap();
    let o = Command::new(py).arg("read.py").current_dir(d.path()).output().expect("python");
    assert!(o.status.success(), "docs/outputs.md pandas block: {}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("count    3.0"), "{}", String::from_utf8_lossy(&o.stdout));
}

/// A world that runs the barrier is refused by a Python agent by name (the kit cannot count down
/// on the page), and the world says who did not join.
#[test]
fn a_python_agent_refuses_a_barrier_world_by_name() {
    let Some(py) = python() else { return };
    let d = tmp();
    let g = RunGuard::new();
    let world = Spawned::new(
        d.path(),
        &[
            "world",
            "fig8",
            "--variant",
            "repulsion",
            "--wake",
            "barrier",
            "--run",
            &g.id,
            "--out",
            "w",
            "-q",
            "--join-timeout",
            "5",
        ],
    );
    let o = Command::new(py)
        .arg(repo().join(REPORT))
        .args(["--run", &g.id, "--id", "0"])
        .stderr(std::process::Stdio::piped())
        .output()
        .expect("python agent");
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("the world runs `--wake barrier:20000`, which only the built-in agents speak"),
        "{}",
        stderr(&o)
    );
    let w = world.wait();
    assert!(!w.status.success());
    assert!(stderr(&w).contains("did not join within 5 s"), "{}", stderr(&w));
    g.assert_clean();
}

/// An agent reaches nothing outside its own MRV: one that reads another MRV's sensors, or takes
/// a dead agent's command publisher and says hello as it, is killed and its MRV frozen
/// (`intruder`, said on stderr, in events.csv and summary.json, failing `--strict`), the dead
/// agent's restart joins, and a hello's claimed pid is not what the world records.
#[test]
fn an_agent_that_reaches_outside_its_mrv_is_killed_frozen_and_said() {
    let Some(py) = python() else { return };
    let d = tmp();
    let check = |out: &str, flags: &[&str], victim_port: &str| -> (String, serde_json::Value, String) {
        let g = RunGuard::new();
        let mut args = vec!["run", "fig10", "--variant", "cooperation", "--run", &g.id, "--out", out, "--strict"];
        args.extend_from_slice(flags);
        let o = swarm(d.path(), &args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(3), "--strict fails on an intruder: {e}");
        g.assert_clean();
        let s = summary(&d.path().join(out));
        let events = std::fs::read_to_string(d.path().join(out).join("events.csv")).expect("events.csv");
        // Where the world guards the MRVs' files (issue 52) the hijacker is refused the dead
        // agent's files before it can take its publisher.
        let guarded = summary(&d.path().join(out))["processes"]["isolation"] == "guarded";
        assert!(
            e.contains("agent 5 (pid ")
                && (e.contains(&format!("opened agent 6's {victim_port}"))
                    || guarded
                        && e.contains("file in shared memory (by its name, without a port; refused by the guard)"))
                && e.contains("killed; its MRV stands frozen for the rest of the run (intruder)"),
            "{e}"
        );
        assert_eq!(s["result"]["faults"]["intruder"], 1, "{}", s["result"]["faults"]);
        assert_eq!(s["processes"]["agents"][5]["ended"], "signal 9 (intruder)");
        (events, s, e)
    };
    // Spying: a second subscriber on agent 6's sensors.
    let spy = agent_command(py, Some("5"), HOSTILE, "spy 6");
    let (events, s, _) = check("spy", &["--agent-command", &spy], "sensors");
    assert!(events.lines().any(|l| l.contains(",5,intruder,sensors:6,")), "{events}");
    assert_eq!(s["processes"]["agents"][6]["ticks_answered"], 626, "the victim goes on");
    // The same for the neighbours' messages: a second subscriber on agent 6's inbox.
    let spy = agent_command(py, Some("5"), HOSTILE, "spy-inbox 6");
    let (events, _, _) = check("spy-inbox", &["--agent-command", &spy, "--set", "comms.message_bytes=1"], "inbox");
    assert!(events.lines().any(|l| l.contains(",5,intruder,inbox:6,")), "{events}");
    // Hijack at a restart: agent 6 is killed, agent 5 takes its publisher and says hello as 6.
    let hijack = agent_command(py, Some("5"), HOSTILE, "hijack 6");
    let (events, s, e) =
        check("hijack", &["--agent-command", &hijack, "--kill", "6@40", "--restart-after", "5"], "command publisher");
    assert!(events.lines().any(|l| l.contains(",5,intruder,") && l.contains(":6,")), "{events}");
    assert!(events.lines().any(|l| l.contains(",6,restart,plan,")), "{events}");
    assert!(!events.contains("restart_failed"), "the restart joins: {events}\n{e}");
    assert_eq!(s["processes"]["agents"][6]["restarts"], 1);
    // A claimed pid is a claim: the world records the pid that opened the command publisher.
    let g = RunGuard::new();
    let liar = agent_command(py, Some("3"), HOSTILE, "claim-pid 1");
    let o = swarm(
        d.path(),
        &[
            "run",
            "fig10",
            "--variant",
            "cooperation",
            "--run",
            &g.id,
            "--out",
            "pid",
            "--agent-command",
            &liar,
            "--set",
            "duration=20",
        ],
    );
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    g.assert_clean();
    let s = summary(&d.path().join("pid"));
    let pid = s["processes"]["agents"][3]["pid"].as_u64().expect("pid");
    assert_ne!(pid, 1, "{}", s["processes"]["agents"][3]);
    assert!(
        e.contains(&format!("agent 3: its hello claims pid 1, its command publisher was opened by pid {pid}")),
        "{e}"
    );
}

/// Issue 52: an agent that maps another MRV's shared-memory file by its name, without a port,
/// to rewrite its commands (`forge`) or read its samples (`peek`). Where the world guards the
/// files (a world run as root, as in CI), the open is refused, the agent killed and its MRV
/// frozen at the tick of the open (`intruder`, `--strict` 3), and the run is byte-identical to
/// one in which that agent is killed by plan at that tick: the forger changed nothing. Without
/// a guard the world says so at the start (and the forger succeeds: docs/faults.md).
#[test]
fn an_agent_that_maps_another_mrvs_file_is_refused_and_changes_nothing() {
    let Some(py) = python() else { return };
    let d = tmp();
    let run = |out: &str, flags: &[&str]| -> (std::process::Output, String) {
        let g = RunGuard::new();
        let mut args = vec!["run", "fig10", "--variant", "cooperation", "--run", &g.id, "--out", out];
        args.extend_from_slice(flags);
        let o = swarm(d.path(), &args);
        g.assert_clean();
        let e = stderr(&o);
        (o, e)
    };
    let forge = agent_command(py, Some("5"), HOSTILE, "forge 6");
    let (o, e) = run("forge", &["--strict", "--agent-command", &forge]);
    let s = summary(&d.path().join("forge"));
    if s["processes"]["isolation"] != "guarded" {
        assert_eq!(s["processes"]["isolation"], "shared_user");
        assert!(e.contains("agents share one user: an agent can map another's shared memory"), "{e}");
        eprintln!("skipped: the world cannot guard the agents' files here (it needs root): {e}");
        return;
    }
    assert_eq!(o.status.code(), Some(3), "--strict fails on the forger: {e}");
    assert!(
        e.contains("agent 5: opening agent 6's /dev/shm/") && e.contains("refused (Operation not permitted)"),
        "{e}"
    );
    assert!(!e.contains("forged") && !e.contains("mapped agent 6's"), "the forger got in: {e}");
    assert!(
        e.contains(
            "opened agent 6's command file in shared memory (by its name, without a port; refused by the guard)"
        ) && e.contains("killed; its MRV stands frozen for the rest of the run (intruder)"),
        "{e}"
    );
    assert!(!e.contains("agents share one user"), "{e}");
    assert_eq!(s["result"]["faults"]["intruder"], 1, "{}", s["result"]["faults"]);
    assert_eq!(s["processes"]["agents"][5]["ended"], "signal 9 (intruder)");
    let events = std::fs::read_to_string(d.path().join("forge/events.csv")).expect("events.csv");
    let row = events.lines().find(|l| l.contains(",5,intruder,commands:6,")).unwrap_or_else(|| panic!("{events}"));
    let time: f64 = row.split(',').nth(1).and_then(|t| t.parse().ok()).expect("the intruder's time");
    // The same run with the honest report agent as agent 5, killed by plan at that tick.
    let honest = agent_command(py, Some("5"), REPORT, "");
    let kill = format!("5@{time}");
    let (o, e) = run("killed", &["--agent-command", &honest, "--kill", &kill]);
    assert!(o.status.success(), "{e}");
    for f in ["txy", "est_txy", "arrived"] {
        let (a, b) = (d.path().join("forge").join(f), d.path().join("killed").join(f));
        assert!(std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(), "{f} differs from the planned kill's");
    }
    // Reading agent 6's samples by mapping the world's data segment for it: refused alike.
    let peek = agent_command(py, Some("5"), HOSTILE, "peek 6");
    let (o, e) = run("peek", &["--strict", "--agent-command", &peek]);
    assert_eq!(o.status.code(), Some(3), "{e}");
    assert!(
        e.contains("opened agent 6's sensors file in shared memory") && !e.contains("read agent 6's samples"),
        "{e}"
    );
    let events = std::fs::read_to_string(d.path().join("peek/events.csv")).expect("events.csv");
    assert!(events.lines().any(|l| l.contains(",5,intruder,sensors:6,")), "{events}");
}

/// A process that is no agent of the run and reads an MRV's sensors cannot be stopped by the
/// world, but it is said, in events.csv (`stranger`) and in summary.json.
#[test]
fn a_stranger_on_an_mrvs_port_is_said_and_counted() {
    let Some(py) = python() else { return };
    let d = tmp();
    let g = RunGuard::new();
    let run = g.id.clone();
    let stranger = Command::new(py)
        .arg(repo().join(HOSTILE))
        .args(["stranger", "6", "--run", &run])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("stranger");
    // Real time, so that the run lasts while the stranger attaches (8 s of wall time).
    let o = swarm(
        d.path(),
        &[
            "run",
            "fig10",
            "--variant",
            "cooperation",
            "--run",
            &run,
            "--out",
            "s",
            "--realtime",
            "5",
            "--set",
            "duration=40",
        ],
    );
    let e = stderr(&o);
    let st = stranger.wait_with_output().expect("stranger ends");
    assert!(o.status.success(), "{e}");
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    assert!(
        e.contains("agent 6: tick ")
            && e.contains("no agent of this run, holds its sensors")
            && e.contains("(stranger"),
        "{e}"
    );
    let events = std::fs::read_to_string(d.path().join("s/events.csv")).expect("events.csv");
    assert!(events.lines().any(|l| l.contains(",6,stranger,sensors:pid ")), "{events}");
    assert_eq!(summary(&d.path().join("s"))["result"]["faults"]["stranger"], 1);
    g.assert_clean();
}

/// The Python report agent runs relay too: hop counts read from `s.messages_by_neighbour()`,
/// sent as `Reply(message=…)`, the bytes of the Rust agent in process.
#[test]
fn the_python_report_agent_relays_as_the_rust_agent_does() {
    let Some(py) = python() else { return };
    let relay = ["relay", "--variant", "relay"];
    let (_, s) = run_equals_sim(&relay, &["--agent-command", &agent_command(py, None, REPORT, "")], &[]);
    assert!(s["result"]["messages"]["sent"].as_u64().unwrap_or(0) > 10_000, "{}", s["result"]["messages"]);
}

/// examples/python/consensus_agent.py: the MRVs that hear each other agree on their mean
/// distance to the target. Read back from `messages.csv`: each group's mean is kept (to 1e-9)
/// and its spread falls below a tenth of the start's within 60 s.
#[test]
fn the_consensus_example_agrees_on_the_mean_over_messages() {
    let Some(py) = python() else { return };
    let d = tmp();
    let g = RunGuard::new();
    let cmd = agent_command(py, None, "examples/python/consensus_agent.py", "");
    let args = ["run", "fig10", "--variant", "cooperation", "--set", "comms.message_bytes=12", "--set", "duration=60"];
    swarm_ok(d.path(), &[&args[..], &["--run", &g.id, "--out", "c", "-q", "--agent-command", &cmd]].concat());
    g.assert_clean();
    swarm_ok(d.path(), &["export", "c", "--messages", "-q"]);
    let csv = std::fs::read_to_string(d.path().join("c/messages.csv")).expect("messages.csv");
    let value = |payload: &str| {
        let hex = payload.strip_prefix("0x").expect("a payload is 0x…");
        let b: Vec<u8> = (0..8).map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).expect("hex")).collect();
        f64::from_le_bytes(b.try_into().expect("8 bytes"))
    };
    let (mut first, mut last) = (std::collections::BTreeMap::new(), std::collections::BTreeMap::new());
    let mut heard: std::collections::BTreeMap<u32, Vec<u32>> = Default::default();
    let end = 150;
    for l in csv.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let (tick, from): (u64, u32) = (f[0].parse().expect("tick"), f[3].parse().expect("from"));
        match (f[2], tick) {
            ("sent", 0) => drop(first.insert(from, value(f[7]))),
            ("sent", t) if t == end => drop(last.insert(from, value(f[7]))),
            ("delivered", t) if t == end => heard.entry(f[4].parse().expect("to")).or_default().push(from),
            _ => {}
        }
    }
    assert_eq!(first.len(), 40);
    // The largest group of MRVs that hear each other (the graph is fixed: nobody moves).
    let mut group = vec![0u32];
    let mut i = 0;
    while i < group.len() {
        for &j in heard.get(&group[i]).map(Vec::as_slice).unwrap_or(&[]) {
            if !group.contains(&j) {
                group.push(j);
            }
        }
        i += 1;
    }
    assert!(group.len() > 20, "{} MRVs in MRV 0's group", group.len());
    let mean = |m: &std::collections::BTreeMap<u32, f64>| group.iter().map(|i| m[i]).sum::<f64>() / group.len() as f64;
    let spread = |m: &std::collections::BTreeMap<u32, f64>| {
        let v: Vec<f64> = group.iter().map(|i| m[i]).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!((mean(&first) - mean(&last)).abs() < 1e-9 * mean(&first), "{} → {}", mean(&first), mean(&last));
    assert!(spread(&last) < 0.1 * spread(&first), "spread {} → {}", spread(&first), spread(&last));
}

/// A message longer than `comms.message_bytes`: the kit holds the reply and says so; a raw one
/// that skips the kit's check is dropped by the world in one line naming the MRV, the tick, the
/// length and the limit.
#[test]
fn a_message_longer_than_the_limit_is_held_by_the_kit_and_dropped_by_the_world() {
    let Some(py) = python() else { return };
    let d = tmp();
    let g = RunGuard::new();
    let (held, raw) = (
        agent_command(py, Some("3"), HOSTILE, "long-message 5"),
        agent_command(py, Some("6"), HOSTILE, "long-message-raw 7"),
    );
    let args = ["run", "relay", "--variant", "relay", "--set", "comms.message_bytes=8", "--set", "duration=10"];
    let flags = ["--run", &g.id, "--out", "m", "--agent-command", &held, "--agent-command", &raw];
    let o = swarm(d.path(), &[&args[..], &flags].concat());
    g.assert_clean();
    let err = stderr(&o);
    assert!(err.contains("MRV 3, tick 5") && err.contains("at most comms.message_bytes = 8 bytes"), "{err}");
    assert!(
        err.contains("agent 6: tick 7 (t = 2.8 s): answer dropped as message_too_long (message_len = 20 (comms.message_bytes = 8)"),
        "{err}"
    );
    let s = summary(&d.path().join("m"));
    assert_eq!(s["processes"]["dropped"]["message_too_long"].as_u64(), Some(1), "{}", s["processes"]["dropped"]);
    let events = std::fs::read_to_string(d.path().join("m/events.csv")).expect("events");
    assert!(events.contains("5,2.0,3,held,message_too_long"), "{events}");
}

/// Issue 55: the relay agent with its own values and mode (`examples/python/relay_telemetry_agent.py`):
/// the MRVs move as `swarm sim`'s, the values reach `telemetry.csv` and `summary.json`, its own
/// mode reaches `run.bin` exactly where it follows a relayed hop count, and the kit refuses a
/// bad declaration where it is made, naming the entry.
#[test]
fn an_agents_own_values_and_mode_reach_the_results() {
    let Some(py) = python() else { return };
    let d = tmp();
    let g = RunGuard::new();
    let own = agent_command(py, None, "examples/python/relay_telemetry_agent.py", "");
    let set = ["--set", "duration=100"];
    let run = ["run", "relay", "--variant", "relay", "--run", &g.id, "--out", "own", "-q", "--agent-command", &own];
    swarm_ok(d.path(), &[&run[..], &set].concat());
    g.assert_clean();
    swarm_ok(d.path(), &[&["sim", "relay", "--variant", "relay", "--out", "sim", "-q"][..], &set].concat());
    for f in ["txy", "est_txy", "arrived"] {
        let (a, b) = (std::fs::read(d.path().join("own").join(f)), std::fs::read(d.path().join("sim").join(f)));
        assert!(a.expect(f) == b.expect(f), "{f} differs from swarm sim's");
    }
    let s = summary(&d.path().join("own"));
    let decl = &s["telemetry"]["declarations"];
    assert_eq!(decl.as_array().map(Vec::len), Some(1), "{decl}");
    assert_eq!(decl[0]["mrvs"].as_array().map(Vec::len), Some(40));
    let names: Vec<&str> = decl[0]["values"].as_array().unwrap().iter().map(|v| v["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["hops", "following", "nearest"]);
    assert_eq!(decl[0]["values"][2]["unit"], "m");
    assert_eq!(decl[0]["modes"], serde_json::json!([{"name": "follows_relay", "value": 8}]));
    assert!(s["processes"]["dropped"].as_object().is_none_or(|m| m.is_empty()), "{}", s["processes"]["dropped"]);

    swarm_ok(d.path(), &["export", "own", "--telemetry", "-q"]);
    let csv = std::fs::read_to_string(d.path().join("own/telemetry.csv")).expect("telemetry.csv");
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("tick,time,id,hops,following,nearest"));
    // (tick, id) → hops, from the CSV.
    let mut hops = std::collections::HashMap::new();
    for l in lines {
        let c: Vec<&str> = l.split(',').collect();
        hops.insert((c[0].parse::<u64>().unwrap(), c[2].parse::<u32>().unwrap()), c[3].parse::<f64>().ok());
    }
    let ticks = s["result"]["last_tick"].as_u64().unwrap() + 1;
    assert_eq!(hops.len() as u64, 40 * ticks, "a row per tick and MRV");
    assert!(hops.values().any(|h| h.is_some_and(|h| h >= 2.0)), "some MRVs heard the target over two hops");
    assert!(hops.values().any(Option::is_none), "a blind MRV that heard nothing sends no hop count");

    // Its own mode is in run.bin where, and only where, it follows a relayed hop count.
    let mut r = recording::RecordingReader::open(&d.path().join("own/run.bin")).expect("run.bin");
    assert_eq!(r.header.format_version, 4);
    assert_eq!(r.declarations.mode_name(3, 8), "follows_relay");
    let mut own_mode = 0;
    while let Some(f) = r.next_frame().expect("frame") {
        let t = f.telemetry.as_ref().expect("every frame has values");
        assert_eq!(t.rows.len(), 40);
        for (i, m) in f.mrvs.iter().enumerate() {
            let h = hops[&(f.tick, i as u32)];
            if m.mode == 8 {
                own_mode += 1;
                assert!(h.is_some_and(|h| h > 1.0), "tick {}: MRV {i} follows a relay at hops {h:?}", f.tick);
            } else if m.mode == ipc::Mode::FollowsBeacon as u8 {
                assert_eq!(h, Some(1.0), "tick {}: MRV {i} follows a beacon it hears", f.tick);
            }
        }
    }
    assert!(own_mode > 0, "no MRV ever followed a relayed hop count");

    // Foxglove: each MRV's values on its own topic (`/mrv/i`, `values.hops`), its own mode by name.
    swarm_ok(d.path(), &["export", "own", "--mcap", "-q"]);
    let read = r#"
import json, sys
from mcap.reader import make_reader
own = values = 0
for _, channel, m in make_reader(open(sys.argv[1], "rb")).iter_messages():
    if not channel.topic.startswith("/mrv/"):
        continue
    d = json.loads(m.data)
    values += set(d.get("values", {})) == {"hops", "following", "nearest"}
    own += d["mode"] == 8 and d["mode_name"] == "follows_relay" and d["values"]["hops"] >= 2
print(values, own)
"#;
    let o = Command::new(py).args(["-c", read]).arg(d.path().join("own/run.mcap")).output().expect("python");
    assert!(o.status.success(), "{}", stderr(&o));
    let counts: Vec<u64> = String::from_utf8_lossy(&o.stdout).split_whitespace().map(|w| w.parse().unwrap()).collect();
    assert_eq!(counts[0], 40 * ticks, "every MRV's values at every frame: {counts:?}");
    assert_eq!(counts[1], own_mode, "the mode's name wherever run.bin has it: {counts:?}");
    // ROS 2: each MRV's values on `/mrv_i/values` (a Float64MultiArray whose dimension names them)
    // and its own mode by name on `/mrv_i/mode`, read back with the ROS 2 decoder.
    if cfg!(feature = "ros2") {
        swarm_ok(d.path(), &["export", "own", "--mcap", "--profile", "ros2", "-q"]);
        let read = r#"
import sys
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
labels, sizes, relayed = set(), set(), 0
r = make_reader(open(sys.argv[1], "rb"), decoder_factories=[DecoderFactory()])
for _, channel, _, m in r.iter_decoded_messages(topics=["/mrv_3/values", "/mrv_3/mode"]):
    if channel.topic.endswith("/values"):
        labels.add(m.layout.dim[0].label); sizes.add(len(m.data))
    else:
        relayed += m.data == "follows_relay"
print(sorted(labels), sorted(sizes), relayed)
"#;
        let o = Command::new(py).args(["-c", read]).arg(d.path().join("own/run.ros2.mcap")).output().expect("python");
        assert!(o.status.success(), "{}", stderr(&o));
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(out.starts_with("['hops,following,nearest'] [3] "), "{out}");
        let relayed: u64 = out.split_whitespace().last().unwrap().parse().unwrap();
        let mrv3 = {
            let mut r = recording::RecordingReader::open(&d.path().join("own/run.bin")).expect("run.bin");
            let mut k = 0;
            while let Some(f) = r.next_frame().expect("frame") {
                k += u64::from(f.mrvs[3].mode == 8);
            }
            k
        };
        assert_eq!(relayed, mrv3, "MRV 3's mode topic names its own mode wherever run.bin has it");
    }
    // `swarm plot --value` draws one value for every MRV; an undeclared name is refused, naming the declared.
    let o = swarm_ok(d.path(), &["plot", "own", "--value", "hops"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("value_hops.png"), "{o:?}");
    let png = std::fs::read(d.path().join("own/value_hops.png")).expect("value_hops.png");
    assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000, "a drawn figure ({} bytes)", png.len());
    let o = crate::util::swarm(d.path(), &["plot", "own", "--value", "hopz"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o)
            .contains("--value hopz: no agent of own declared a value `hopz` (declared: hops, following, nearest)"),
        "{}",
        stderr(&o)
    );
    // The viewer names the mode and gives it a colour of its own.
    swarm_ok(d.path(), &["view", "own"]);
    let html = std::fs::read_to_string(d.path().join("own/view.html")).expect("view.html");
    assert!(html.contains(r#""searching","follows_relay","mode 9""#), "the viewer's legend names the mode");
    assert!(html.contains(r##""#c41c7d","#0072b2""##), "and draws it in the first declared mode's colour");

    // The kit checks a declaration where it is made, and says a bad value once.
    let probe = r#"
import math, mrv_agent as m
try:
    m.Declaration(["hops", "Hops"])
except m.DeclarationError as e:
    print(e)
d = m.Declaration([("hops", ""), ("x", "m")], modes=["follows_relay"])
said = set()
v, line = d.values_of({"hopz": 1, "x": 2.5}, said)
print(line); print(v)
print(d.values_of({"hopz": 1}, said)[1])
print(d.values_of({"x": math.inf}, said)[1])
print(m.check_reply(m.Reply(mode="follows_relay"), declaration=d))
try:
    m.check_reply(m.Reply(mode="follows_me"), declaration=d)
except m.ReplyError as e:
    print(e)
"#;
    let o = Command::new(py).args(["-c", probe]).env("PYTHONPATH", repo().join("python")).output().expect("python");
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    let want = [
        "values[1].name 'Hops': expected 1 to 24 bytes of a-z, 0-9 and _, starting with a letter",
        "reply.telemetry['hopz']: not a declared value (declared: hops, x)",
        "[nan, 2.5]",
        "None",
        "reply.telemetry['x'] = inf: expected a finite number or NaN",
        "8",
        "reply.mode = 'follows_me': bad_mode (a mode name must be one the agent declared (declared: follows_relay))",
    ];
    assert_eq!(out.lines().collect::<Vec<_>>(), want, "{out}");
}

/// Issue 55: a study of the relay agent with its own values: `runs.csv` has each value's last,
/// mean and largest per run, and `comparisons.csv` compares them paired like every other metric.
#[test]
fn a_study_summarises_and_compares_an_agents_own_values() {
    let Some(py) = python() else { return };
    let d = tmp();
    let own = agent_command(py, None, "examples/python/relay_telemetry_agent.py", "");
    let args = ["mc", "relay", "--variant", "relay", "--runs", "2", "--set", "duration=20", "-q", "--out", "study"];
    swarm_ok(d.path(), &[&args[..], &["--agent-command", &own, "--sweep", "comms.loss=0,0.5"]].concat());
    let runs = std::fs::read_to_string(d.path().join("study/runs.csv")).expect("runs.csv");
    let header: Vec<&str> = runs.lines().next().unwrap().split(',').collect();
    let at = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
    let (last, mean, max) = (at("value_hops_last"), at("value_hops_mean"), at("value_nearest_max"));
    assert_eq!(header.len(), at("failed_mrvs") + 1 + 9, "three values, three figures each, at the end");
    let rows: Vec<Vec<&str>> = runs.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 4);
    for r in &rows {
        let num = |k: usize| r[k].parse::<f64>().unwrap_or_else(|_| panic!("{} is no number in {r:?}", header[k]));
        assert!(num(last) >= 0.0 && num(mean) >= 0.0 && num(max) > 0.0, "{r:?}");
    }
    let comparisons = std::fs::read_to_string(d.path().join("study/comparisons.csv")).expect("comparisons.csv");
    for metric in ["value_hops_last", "value_hops_mean", "value_nearest_max"] {
        assert!(comparisons.lines().any(|l| l.contains(&format!(",{metric},"))), "{metric}:\n{comparisons}");
    }
}
