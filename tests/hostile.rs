//! Hostile messages: this test process plays agent 5 of a live run and, around each of its
//! correct commands, publishes every kind of bad message on its command service. The world must
//! drop each one, count it by reason, never panic, and produce the same result as `swarm sim`.
//! Messages with a bad header go before the good command; those whose header is right but whose
//! content is bad go after it (the first answer of a tick is the agent's answer: a bad one first
//! would be a drop, and the MRV would hold its last command, as `tests/misbehaving.rs` checks).

use std::time::{Duration, Instant};

use agents::Agent;
use ipc::clock::monotonic_ns;
use ipc::{AgentPorts, Command, Kind, Namespace, RunNames, SpecReader, TransportError};
use model::{InitialConditions, Scenario};
use runtime::spec::{RunSpec, scenario_hash};

use crate::util::{RunGuard, Spawned, assert_same_run, eventually, stderr, summary, swarm_ok, tmp};

/// The bad variants of a correct command, with the reason the world must give.
fn rogues(good: &Command) -> Vec<(Command, &'static str)> {
    let mut out = Vec::new();
    let mut push = |f: &dyn Fn(&mut Command), reason: &'static str| {
        let mut c = *good;
        f(&mut c);
        out.push((c, reason));
    };
    push(&|c| c.header.run_token ^= 0xdead, "wrong_run");
    push(&|c| c.header.protocol += 1, "wrong_protocol");
    push(&|c| c.header.kind = 99, "wrong_kind");
    push(&|c| c.header.sender = 999, "unknown_sender");
    push(&|c| c.header.sender = 4, "wrong_sender");
    push(&|c| c.header.tick += 1, "future_tick");
    push(&|c| c.estimate[0] = f64::NAN, "non_finite");
    push(&|c| c.track_rates[1] = f64::INFINITY, "non_finite");
    push(&|c| c.track_rates[0] = 1e9, "absurd_track_rate");
    push(&|c| c.mode = 77, "bad_mode");
    if good.header.tick > 0 {
        push(&|c| c.header.tick -= 1, "stale_tick");
    }
    out
}

fn join(ns: &Namespace, id: u32) -> Result<(AgentPorts, RunSpec, Scenario), TransportError> {
    let reader = SpecReader::open(ns, &format!("rogue-{id}"), Duration::from_secs(30))?;
    let bytes = reader.read(ns, Duration::from_secs(30))?;
    let spec = RunSpec::decode(&bytes).expect("spec");
    let scenario: Scenario = toml::from_str(&spec.scenario_toml).expect("scenario");
    Ok((AgentPorts::open(ns, reader, id)?, spec, scenario))
}

#[test]
fn the_world_drops_and_counts_every_bad_message_and_the_result_is_unchanged() {
    let d = tmp();
    let g = RunGuard::new();
    let set = ["--set", "duration=40"];
    let mut args = vec![
        "run",
        "fig10",
        "--variant",
        "cooperation",
        "--remote-agents",
        "5..5",
        "--run",
        &g.id,
        "--out",
        "run",
        "-q",
        "--deadline-ms",
        "30000",
    ];
    args.extend(set);
    let world = Spawned::new(d.path(), &args);
    assert!(eventually(30.0, || !g.files().is_empty()), "the world did not start");

    let ns = Namespace::new(RunNames::new(&g.id).expect("id")).expect("namespace");
    let (ports, spec, scenario) = join(&ns, 5).expect("join as agent 5");
    let ic = InitialConditions::generate(&scenario);
    let mut agent = Agent::new(&scenario, 5, &ic.mrvs[5]);

    // A second publisher for a live agent (agent 5: this test holds its ports) is refused by
    // iceoryx2. (Not a spawned agent: whether it has opened its ports yet is a race.)
    let other = SpecReader::open(&ns, "rogue-5b", Duration::from_secs(5)).expect("open");
    let _ = other.read(&ns, Duration::from_secs(5)).expect("spec");
    assert!(matches!(AgentPorts::open(&ns, other, 5), Err(TransportError::AgentTaken { id: 5, .. })));
    // A bare "I was refused" (event id 0) from a node that is no refused agent is not counted.
    let stranger = ns.node("stranger").expect("node");
    AgentPorts::notify_refused(&ns, &stranger);
    drop(stranger);

    // Hellos that must be refused, then the real one.
    let mut hello = Command::default();
    hello.header.run_token = spec.run_token;
    hello.header.protocol = spec.protocol;
    hello.header.sender = 5;
    hello.header.kind = Kind::Hello as u32;
    hello.pid = std::process::id();
    hello.scenario_hash = scenario_hash(&spec.scenario_toml);
    for f in [
        |h: &mut Command| h.header.run_token ^= 1,
        |h: &mut Command| h.scenario_hash ^= 1,
        |h: &mut Command| h.header.protocol += 1,
    ] {
        let mut bad = hello;
        f(&mut bad);
        ports.send(&bad).expect("send");
    }
    ports.send(&hello).expect("hello");

    let mut sent = std::collections::BTreeMap::<&str, u64>::new();
    let started = Instant::now();
    'run: loop {
        let mut out = Vec::new();
        while let Some(msg) = ports
            .receive(|s| {
                if s.header.kind == Kind::Stop as u32 {
                    None
                } else {
                    let mut c = agent.tick(s);
                    c.header.run_token = spec.run_token;
                    c.header.protocol = spec.protocol;
                    c.received_ns = monotonic_ns();
                    Some(c)
                }
            })
            .expect("receive")
        {
            match msg {
                None => break 'run,
                Some(c) => out.push(c),
            }
        }
        for good in out {
            let (after, before): (Vec<_>, Vec<_>) = rogues(&good)
                .into_iter()
                .partition(|(_, r)| ["non_finite", "absurd_track_rate", "bad_mode"].contains(r));
            for (bad, reason) in before {
                ports.send(&bad).expect("rogue");
                *sent.entry(reason).or_default() += 1;
            }
            let mut c = good;
            c.header.sent_ns = monotonic_ns();
            ports.send(&c).expect("command");
            for (bad, reason) in after {
                ports.send(&bad).expect("rogue");
                *sent.entry(reason).or_default() += 1;
            }
        }
        assert!(started.elapsed() < Duration::from_secs(600), "the run never ended");
        let _ = ports.wait(Duration::from_millis(100));
    }
    drop(ports);
    let o = world.wait();
    assert!(o.status.success(), "world: {}", stderr(&o));

    let s = summary(&d.path().join("run"));
    let dropped = &s["processes"]["dropped"];
    for (reason, n) in &sent {
        let got = dropped[*reason].as_u64().unwrap_or(0);
        assert!(got >= *n, "{reason}: sent {n}, world dropped {got} ({dropped})");
    }
    assert!(dropped["wrong_run"].as_u64().unwrap_or(0) > sent["wrong_run"], "the rogue hello was dropped too");
    assert_eq!(s["processes"]["refused_publishers"], 0, "a stranger's refusal event is not a refusal");

    let mut sim = vec!["sim", "fig10", "--variant", "cooperation", "--out", "sim", "-q"];
    sim.extend(set);
    swarm_ok(d.path(), &sim);
    assert_same_run(&d.path().join("run"), &d.path().join("sim"));
    g.assert_clean();
}
