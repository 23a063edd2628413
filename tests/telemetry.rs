//! An agent's own values and modes (issue 55): this test process plays agents 4 to 7 of a live
//! run, each declaring something (or declaring it wrongly) and sending values (some of them
//! bad). What a bad declaration or value costs is the record of those values only: the world
//! says each once, naming the MRV, the channel and what was expected, counts it, and the MRVs
//! move exactly as in `swarm sim`.

use std::time::{Duration, Instant};

use agents::Agent;
use ipc::clock::monotonic_ns;
use ipc::{AgentPorts, Command, Declared, Header, Kind, Namespace, RunNames, SpecReader, header_flags};
use model::{InitialConditions, Scenario};
use runtime::spec::{RunSpec, scenario_hash};

use crate::util::{RunGuard, Spawned, eventually, stderr, summary, swarm_ok, tmp};

/// What each played agent declares and does wrong.
#[derive(Clone, Copy, PartialEq)]
enum Role {
    /// Declares a name the rules refuse.
    BadName,
    /// Declares two values and a mode of its own; sends an infinite value at tick 3, and its
    /// own mode at every tick it heads for the target.
    Infinite,
    /// Declares two values; its command at tick 2 carries five.
    Count,
    /// Its hello sets DECLARES, but no declaration came.
    NoDeclaration,
}

const ROLES: [(u32, Role); 4] = [(4, Role::BadName), (5, Role::Infinite), (6, Role::Count), (7, Role::NoDeclaration)];

fn join(ns: &Namespace, id: u32) -> (AgentPorts, RunSpec, Scenario) {
    let reader = SpecReader::open(ns, &format!("telemetry-{id}"), Duration::from_secs(30)).expect("spec service");
    let bytes = reader.read(ns, Duration::from_secs(30)).expect("spec");
    let spec = RunSpec::decode(&bytes).expect("spec decodes");
    let scenario: Scenario = toml::from_str(&spec.scenario_toml).expect("scenario");
    (AgentPorts::open(ns, reader, id).expect("ports"), spec, scenario)
}

fn declaration(role: Role) -> Declared {
    match role {
        Role::Infinite => Declared::new(&[("range_to_target", "m"), ("gain", "")], &["homing"]).expect("valid"),
        _ => Declared::new(&[("range_to_target", "m"), ("gain", "")], &[]).expect("valid"),
    }
}

#[test]
fn a_bad_declaration_or_value_is_said_once_and_costs_only_the_record_of_values() {
    let d = tmp();
    let g = RunGuard::new();
    let set = ["--set", "duration=20"];
    let mut args =
        vec!["run", "fig10", "--variant", "cooperation", "--remote-agents", "4..7", "--run", &g.id, "--out", "run"];
    args.extend(["--deadline-ms", "30000"]);
    args.extend(set);
    let world = Spawned::new(d.path(), &args);
    assert!(eventually(30.0, || !g.files().is_empty()), "the world did not start");
    let ns = Namespace::new(RunNames::new(&g.id).expect("id")).expect("namespace");

    let mut played = Vec::new();
    for (id, role) in ROLES {
        let (ports, spec, scenario) = join(&ns, id);
        let ic = InitialConditions::generate(&scenario);
        let agent = Agent::new(&scenario, id, &ic.mrvs[id as usize]);
        let header = Header {
            run_token: spec.run_token,
            protocol: spec.protocol,
            sender: id,
            kind: Kind::Hello as u32,
            ..Header::default()
        };
        let mut wire = declaration(role).to_wire(header);
        if role == Role::BadName {
            wire.values[0].name[0] = b'R';
        }
        if role != Role::NoDeclaration {
            ports.send_then_wake(&wire.as_command(), ipc::NO_WAKE).expect("declaration");
        }
        let mut hello = Command { header, pid: std::process::id(), ..Command::default() };
        hello.header.flags = header_flags::DECLARES;
        hello.scenario_hash = scenario_hash(&spec.scenario_toml);
        ports.send(&hello).expect("hello");
        played.push((role, ports, spec, agent, false));
    }

    let started = Instant::now();
    while played.iter().any(|p| !p.4) {
        for (role, ports, spec, agent, done) in played.iter_mut() {
            let mut out = Vec::new();
            while let Some(msg) = ports
                .receive(|s| {
                    if s.header.kind == Kind::Stop as u32 {
                        None
                    } else {
                        let mut c = agent.tick(s);
                        c.header.run_token = spec.run_token;
                        c.header.protocol = spec.protocol;
                        Some(c)
                    }
                })
                .expect("receive")
            {
                match msg {
                    None => *done = true,
                    Some(c) => out.push(c),
                }
            }
            for mut c in out {
                let tick = c.header.tick;
                c.clear_values(2);
                c.set_value(0, c.estimate[0].hypot(c.estimate[1]));
                if tick % 2 == 0 {
                    c.set_value(1, tick as f64);
                }
                match *role {
                    Role::Infinite if tick == 3 => c.set_value(1, f64::INFINITY),
                    Role::Count if tick == 2 => c.n_values = 5,
                    _ => {}
                }
                if *role == Role::Infinite && c.mode == ipc::Mode::SeesTarget as u8 {
                    c.mode = ipc::FIRST_DECLARED_MODE;
                }
                c.header.sent_ns = monotonic_ns();
                ports.send(&c).expect("command");
            }
        }
        assert!(started.elapsed() < Duration::from_secs(600), "the run never ended");
        std::thread::sleep(Duration::from_millis(1));
    }
    drop(played);
    let o = world.wait();
    let err = stderr(&o);
    assert!(o.status.success(), "world: {err}");

    // Each problem in one line, once, naming the MRV, the channel and what was expected.
    let lines = |needle: &str| err.lines().filter(|l| l.contains(needle)).count();
    for (needle, what) in [
        (
            "agent 4: its declaration is refused: values[0].name \"Range_to_target\": expected 1 to 24 bytes of a-z, 0-9 and _, starting with a letter; its values are not recorded, its MRV runs on",
            "the refused name",
        ),
        ("agent 5: tick 3 (t = 1.2 s): values[1] (gain) = inf: expected a finite number or NaN", "the infinite value"),
        ("agent 6: tick 2 (t = 0.8 s): n_values = 5, but it declared 2 values; recorded as missing", "the count"),
        ("agent 7: its hello sets DECLARES, but no declaration came before it", "the missing declaration"),
    ] {
        assert_eq!(lines(needle), 1, "{what}: one line `{needle}`:\n{err}");
    }
    // The later commands of agent 4 and 7 carry values they could not declare: said once each.
    assert_eq!(lines("agent 4: tick 0"), 1, "{err}");
    assert!(lines("but it declared no values") == 2, "{err}");

    let s = summary(&d.path().join("run"));
    let agents = s["processes"]["agents"].as_array().expect("agents");
    let bad = |id: u64| agents.iter().find(|a| a["id"] == id).map(|a| a["bad_values"].as_u64().unwrap_or(0));
    assert_eq!(bad(5), Some(1));
    assert_eq!(bad(6), Some(1));
    assert_eq!(bad(0), Some(0), "a built-in agent has no bad values (the key is absent at 0)");
    assert!(bad(4).unwrap() > 40, "every command of agent 4 carries undeclared values");
    assert_eq!(s["processes"]["dropped"].as_object().map_or(0, |m| m.values().filter_map(|v| v.as_u64()).sum()), 0);
    let decl = &s["telemetry"]["declarations"];
    assert_eq!(decl.as_array().map(Vec::len), Some(2), "{decl}");
    assert_eq!(decl[0]["mrvs"], serde_json::json!([5]));
    assert_eq!(decl[0]["modes"], serde_json::json!([{"name": "homing", "value": 8}]));
    assert_eq!(decl[1]["mrvs"], serde_json::json!([6]));
    assert_eq!(decl[1]["values"][0], serde_json::json!({"name": "range_to_target", "unit": "m"}));

    // The MRVs moved as in-process: values and an agent's own mode change no path.
    let mut sim = vec!["sim", "fig10", "--variant", "cooperation", "--out", "sim", "-q"];
    sim.extend(set);
    swarm_ok(d.path(), &sim);
    for f in ["txy", "est_txy", "arrived"] {
        let (a, b) = (std::fs::read(d.path().join("run").join(f)), std::fs::read(d.path().join("sim").join(f)));
        assert!(a.expect(f) == b.expect(f), "{f} differs from swarm sim's");
    }

    // telemetry.csv: a row per tick and declaring MRV, missing values empty.
    let o = swarm_ok(d.path(), &["export", "run", "--telemetry"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("values range_to_target, gain"), "{o:?}");
    let csv = std::fs::read_to_string(d.path().join("run/telemetry.csv")).expect("telemetry.csv");
    let mut rows = csv.lines();
    assert_eq!(rows.next(), Some("tick,time,id,range_to_target,gain"));
    let rows: Vec<Vec<&str>> = rows.map(|l| l.split(',').collect()).collect();
    let ticks = s["result"]["last_tick"].as_u64().expect("last tick") + 1;
    assert_eq!(rows.len() as u64, 2 * ticks, "MRVs 5 and 6 each tick");
    let at = |tick: &str, id: &str| rows.iter().find(|r| r[0] == tick && r[2] == id).expect("row").clone();
    assert_eq!(at("3", "5")[4], "", "the infinite value is missing");
    assert!(!at("3", "5")[3].is_empty());
    assert_eq!(at("2", "6")[3..], ["", ""], "a wrong count makes the tick's values missing");
    assert_eq!(at("4", "6")[4], "4.0");
    assert_eq!(at("5", "6")[4], "", "NaN is none this tick");
    // An MRV whose declaration was refused has no column to fill: it has no rows.
    assert!(rows.iter().all(|r| r[2] == "5" || r[2] == "6"));
    g.assert_clean();

    // A run without declarations has nothing to export, and says so.
    let o = crate::util::swarm(d.path(), &["export", "sim", "--telemetry"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no agent of this run declared values of its own"), "{}", stderr(&o));
}
