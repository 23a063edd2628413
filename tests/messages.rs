//! Messages between neighbours (`comms`) and the relay cooperation that uses them: the same
//! bytes in and out of process under every delivery rule, what the outputs say of them, and the
//! refusals.

use crate::util::{RunGuard, run_equals_sim, stderr, summary, swarm, swarm_ok, tmp};

const RELAY: [&str; 3] = ["relay", "--variant", "relay"];

fn messages(s: &serde_json::Value) -> &serde_json::Value {
    &s["result"]["messages"]
}

/// Relay reaches the MRVs that the report's one-hop beacon leaves standing (target sensed from
/// 80 m: 35 of 40 arrive against 19 with seed 1), as 40 agent processes byte for byte as in
/// process, `run.bin`'s messages included.
#[test]
fn relay_runs_as_processes_byte_for_byte_and_reaches_further_than_the_beacon() {
    let (d, s) = run_equals_sim(&RELAY, &[], &[]);
    let m = messages(&s);
    let (sent, delivered) = (m["sent"].as_u64().expect("sent"), m["delivered"].as_u64().expect("delivered"));
    assert!(sent > 10_000 && delivered > sent, "{m}");
    assert_eq!(m["lost"].as_u64(), Some(0));
    assert_eq!(m["sent_by"].as_array().map(Vec::len), Some(40));
    let by: u64 = m["delivered_from"].as_array().expect("per MRV").iter().filter_map(|v| v.as_u64()).sum();
    let got: u64 = m["received_by"].as_array().expect("per MRV").iter().filter_map(|v| v.as_u64()).sum();
    assert_eq!((by, got), (delivered, delivered), "each delivery is counted once at each end");
    swarm_ok(d.path(), &["sim", "relay", "--variant", "beacon", "--out", "beacon", "-q"]);
    let beacon = summary(&d.path().join("beacon"));
    let (r, b) =
        (s["result"]["arrived"].as_u64().expect("arrived"), beacon["result"]["arrived"].as_u64().expect("arrived"));
    assert!(r > b, "relay {r} arrived, the beacon {b}");
    assert_eq!(messages(&beacon)["sent"].as_u64(), Some(0), "the beacon sends no message");
    // Every message is in run.bin: `swarm export --messages` finds what the summary counted.
    let o = swarm_ok(d.path(), &["export", "run", "--messages"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("messages.csv"));
    let csv = std::fs::read_to_string(d.path().join("run/messages.csv")).expect("messages.csv");
    assert_eq!(csv.lines().next(), Some("tick,time,kind,from,to,sent_tick,len,bytes"));
    assert_eq!(csv.lines().filter(|l| l.contains(",delivered,")).count() as u64, delivered);
    // Hop counts are one byte, hop 0 from the MRVs that see the target; the first tick has
    // nothing heard (a message arrives with the next sample).
    let sent: Vec<&str> = csv.lines().filter(|l| l.contains(",sent,")).collect();
    assert!(sent.iter().all(|l| l.split(',').nth(6) == Some("1")), "{:?}", &sent[..3.min(sent.len())]);
    assert!(sent.iter().any(|l| l.ends_with(",0x00")) && sent.iter().any(|l| !l.ends_with(",0x00")));
    assert!(
        csv.lines().skip(1).all(|l| l.rsplit(',').next().is_some_and(|b| b.starts_with("0x"))),
        "every payload is 0x…"
    );
    assert!(csv.lines().filter(|l| l.starts_with("0,")).all(|l| !l.contains(",delivered,")));
}

/// Loss, a message delay, a sensing delay with jitter and liars of both message lies: the
/// world decides each of them, so processes give the bytes of `swarm sim`.
#[test]
fn every_delivery_rule_and_lie_is_the_same_out_of_process() {
    for lie in ["garbage", "replay"] {
        let lie_flag = format!("faults.byzantine_lie={lie}");
        let sets = [
            "--set",
            "duration=60",
            "--set",
            "comms.loss=0.2",
            "--set",
            "comms.delay_ticks=2",
            "--set",
            "comms.range=60",
            "--set",
            "sensing.delay_ticks=1",
            "--set",
            "sensing.delay_jitter_ticks=1",
            "--set",
            "faults.byzantine_count=4",
            "--set",
            &lie_flag,
        ];
        let (d, s) = run_equals_sim(&RELAY, &sets, &sets);
        let m = messages(&s);
        assert!(m["lost"].as_u64().unwrap_or(0) > 0, "{lie}: {m}");
        let liars = s["result"]["faults"]["byzantine_ids"].as_array().expect("liars").clone();
        assert_eq!(liars.len(), 4, "{lie}");
        let events = std::fs::read_to_string(d.path().join("run/events.csv")).expect("events");
        assert!(events.contains(&format!(",byzantine,{lie},")), "{events}");
    }
}

/// Without messages nothing changes: no inbox service, `run.bin` of format 2 with no message
/// record, `messages` null in `summary.json`.
#[test]
fn messages_off_leave_the_run_as_it_was() {
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--set", "duration=10", "--out", "off", "-q"]);
    assert!(summary(&d.path().join("off"))["result"]["messages"].is_null());
    let r = recording::RecordingReader::open(&d.path().join("off/run.bin")).expect("run.bin");
    assert_eq!(r.header.format_version, 2);
    let o = swarm(d.path(), &["export", "off", "--messages"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("the run had no messages (comms.message_bytes = 0)"), "{}", stderr(&o));
}

/// Keys out of range are refused naming the key and its bounds, before anything runs.
#[test]
fn comms_keys_out_of_range_are_refused_by_name() {
    let d = tmp();
    for (flag, says) in [
        ("comms.message_bytes=65", "comms.message_bytes"),
        ("comms.loss=2", "a probability in [0, 1]"),
        ("comms.range=100", "(0, sensing.mrv_range = 75]"),
    ] {
        let o = swarm(d.path(), &["sim", "relay", "--set", flag]);
        assert_eq!(o.status.code(), Some(2), "{flag}");
        assert!(stderr(&o).contains(says), "{flag}: {}", stderr(&o));
    }
    let relay = ["--set", "control.cooperation=relay", "--set", "comms.message_bytes=1", "--set", "duration=1"];
    let o = swarm(d.path(), &[&["sim", "fig10", "--variant", "cooperation", "-q"][..], &relay].concat());
    assert!(stderr(&o).contains("variant `cooperation` sets control.cooperation too"), "{}", stderr(&o));
}

/// A Twist carries no message and the Zenoh bridge no inbox: both are refused in one line.
#[cfg(feature = "ros2")]
#[test]
fn ros2_control_and_bridges_refuse_messages_in_one_line() {
    let d = tmp();
    let g = RunGuard::new();
    let o =
        swarm(d.path(), &["run", "relay", "--variant", "relay", "--run", &g.id, "--ros2", "--ros2-control", "3..3"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("--ros2-control: MRV 3 would be steered by a ROS 2 Twist, which carries no message"), "{err}");
    let o =
        swarm(d.path(), &["run", "relay", "--run", &g.id, "--remote-agents", "0..1", "--listen", "tcp/127.0.0.1:0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--listen: agent 0 would run behind the Zenoh bridge"), "{}", stderr(&o));
    g.assert_clean();
}

/// Issue 52: the line that names a liar says its lie (a message lie is no beacon relayed).
#[test]
fn the_line_of_a_liar_names_its_lie() {
    for (lie, said) in [
        (
            "replay",
            "byzantine (`replay`): the world replaces each message it sends with the first message in its inbox (its beacon is honest)",
        ),
        (
            "blind_on",
            "byzantine (`blind_on`): the world relays its beacon as on exactly while it does not sense the target",
        ),
    ] {
        let d = tmp();
        let g = RunGuard::new();
        let lie_flag = format!("faults.byzantine_lie={lie}");
        let mut args: Vec<&str> = RELAY.to_vec();
        args.splice(0..0, ["run"]);
        args.extend_from_slice(&["--set", "duration=4", "--set", "faults.byzantine_count=1", "--set", &lie_flag]);
        args.extend_from_slice(&["--run", &g.id, "--out", "out"]);
        let o = crate::util::swarm(d.path(), &args);
        let err = stderr(&o);
        assert!(o.status.success(), "{err}");
        assert!(err.contains(said), "{lie}: {err}");
        assert!(!err.contains("relays its beacon as `"), "{err}");
        g.assert_clean();
    }
}
