//! Foxglove (`--features foxglove`): `run.mcap` read by independent readers (the `mcap` crate
//! here, the Python `mcap` package in the venv), the live WebSocket stream read by a plain
//! WebSocket client, a port in use, and a watcher that leaves mid-run changing nothing.

use std::collections::{BTreeMap, HashMap};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use foxglove::Decode;
use foxglove::messages::SceneUpdate;

use crate::util::{RunGuard, assert_same_run, stderr, swarm, swarm_exe, swarm_ok, tmp, txy};

/// Every message of an MCAP file: topic → (log time, payload), in file order.
fn read_mcap(path: &Path) -> BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut topics: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let m = m.expect("a whole message");
        topics.entry(m.channel.topic.clone()).or_default().push((m.log_time, m.data.into_owned()));
    }
    topics
}

/// A number field of a flat JSON object, read with Rust's correctly rounded parser.
fn field(json: &[u8], name: &str) -> f64 {
    let text = std::str::from_utf8(json).expect("utf-8");
    let key = format!("\"{name}\":");
    let at = text.find(&key).unwrap_or_else(|| panic!("no {name} in {text}")) + key.len();
    let end = text[at..].find([',', '}']).expect("end of the value") + at;
    text[at..end].parse().unwrap_or_else(|e| panic!("{name} = {}: {e}", &text[at..end]))
}

fn frames(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("arrived")).expect("arrived").lines().count() - 1
}

/// The checks every `run.mcap` of a fig10 cooperation run must pass.
fn check_fig10_mcap(dir: &Path, faults: usize) -> BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let topics = read_mcap(&dir.join("run.mcap"));
    let n = 40;
    let k = frames(dir);
    let mut want: Vec<String> = (0..n).map(|i| format!("/mrv/{i}")).collect();
    want.extend(["/scene", "/run"].map(String::from));
    for t in &want {
        assert_eq!(topics.get(t).map_or(0, Vec::len), k, "{t}: one message per recorded frame");
    }
    assert_eq!(topics.get("/log").map_or(0, Vec::len), faults, "/log: one line per fault");
    let total: usize = (0..n).map(|i| topics[&format!("/mrv/{i}")].len()).sum();
    assert_eq!(total, k * n, "frames × MRVs state messages");

    // Poses are txy's, to the bit.
    let truth = txy(dir);
    let mut checked = 0;
    for i in 0..n {
        for (_, m) in &topics[&format!("/mrv/{i}")] {
            let t = field(m, "t");
            let want = truth.get(&(t.to_bits(), i)).unwrap_or_else(|| panic!("txy has no row t={t} id={i}"));
            assert_eq!([field(m, "x"), field(m, "y"), field(m, "theta")], *want, "MRV {i} at t={t}");
            checked += 1;
        }
    }
    assert_eq!(checked, truth.len(), "every txy row has its message");

    // The scene: the target, every MRV and the beacon links, at the frame's simulated time.
    let (t0, scene) = &topics["/scene"][0];
    assert_eq!(*t0, 0);
    let scene = SceneUpdate::decode(&scene[..]).expect("a foxglove.SceneUpdate");
    assert_eq!(scene.entities.len(), n + 2);
    assert!(scene.entities.iter().any(|e| e.id == "target" && e.lines.len() == 2), "sensing and arrival circles");
    assert!(scene.entities.iter().filter(|e| e.id.starts_with("mrv/")).all(|e| e.cubes.len() == 2), "body and ghost");
    // The run's counts end where `arrived` ends.
    let arrived = std::fs::read_to_string(dir.join("arrived")).expect("arrived");
    let last: Vec<f64> = arrived.lines().last().expect("row").split(',').map(|x| x.parse().expect("n")).collect();
    let (_, run) = topics["/run"].last().expect("a /run message");
    assert_eq!(field(run, "arrived"), last[1], "/run arrived = arrived's last row");
    topics
}

/// `swarm export --mcap` of a sim, and `output.mcap = true` in a lockstep `swarm run` (real
/// processes): both files pass the independent reader's checks and hold the same messages.
#[test]
fn run_mcap_holds_every_topic_and_the_poses_of_txy() {
    let d = tmp();
    let g = RunGuard::new();
    let base = ["fig10", "--variant", "cooperation", "--freeze-mrv", "7@100", "--set", "output.mcap=true", "-q"];
    swarm_ok(d.path(), &[&["sim"][..], &base, &["--out", "sim"]].concat());
    let run_flags = ["run", "fig10", "--variant", "cooperation", "--kill", "7@100", "--set", "output.mcap=true"];
    swarm_ok(d.path(), &[&run_flags[..], &["--run", &g.id, "--out", "run", "-q"]].concat());
    assert_same_run(&d.path().join("run"), &d.path().join("sim"));
    let live = check_fig10_mcap(&d.path().join("run"), 1);

    // Export the sim's recording into another folder's copy and compare message by message.
    let exported = d.path().join("exported");
    std::fs::create_dir_all(&exported).expect("mkdir");
    for f in ["run.bin", "txy", "arrived"] {
        std::fs::copy(d.path().join("sim").join(f), exported.join(f)).expect("copy");
    }
    let o = swarm_ok(d.path(), &["export", exported.to_str().expect("utf-8"), "--mcap"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("run.mcap"), "prints the file");
    let exp = check_fig10_mcap(&exported, 1);
    assert_eq!(live.keys().collect::<Vec<_>>(), exp.keys().collect::<Vec<_>>());
    for (topic, msgs) in &live {
        assert!(msgs == &exp[topic], "{topic}: the run's run.mcap and the export differ");
    }
    let log = String::from_utf8_lossy(&live["/log"][0].1).into_owned();
    assert!(log.contains("agent 7"), "the fault is in /log: {log}");
    g.assert_clean();
}

/// The Python `mcap` package reads `run.mcap`: every topic, the counts, the poses of `txy`;
/// and the README's reading example runs.
#[test]
fn the_python_mcap_package_reads_run_mcap() {
    let Some(py) = crate::python::python() else { return };
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--out", "r", "-q"]);
    swarm_ok(d.path(), &["export", "r", "--mcap", "-q"]);
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let o =
        Command::new(py).arg(repo.join("tests/python/check_mcap.py")).arg(d.path().join("r")).output().expect("python");
    assert!(o.status.success(), "check_mcap.py: {}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("its JSON");
    let k = frames(&d.path().join("r")) as u64;
    for t in ["/scene", "/run", "/mrv/0", "/mrv/39"] {
        assert_eq!(v["counts"][t].as_u64(), Some(k), "{t} in {v}");
    }
    assert_eq!(v["schemas"]["/scene"], "foxglove.SceneUpdate");
    assert_eq!(v["schemas"]["/mrv/0"], "mrv.State");
    assert_eq!(v["poses_checked"].as_u64(), Some(k * 40), "{v}");
    assert_eq!(v["pose_mismatches"].as_u64(), Some(0), "{v}");

    let o = Command::new(py).arg(repo.join("examples/python/read_mcap.py")).arg(d.path().join("r/run.mcap")).output();
    let o = o.expect("python");
    assert!(o.status.success(), "read_mcap.py: {}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    let last = text.lines().last().unwrap_or_default();
    let arrived = std::fs::read_to_string(d.path().join("r/arrived")).expect("arrived");
    let want = arrived.lines().last().expect("row").split(',').nth(1).expect("arrived").to_string();
    assert!(last.ends_with(&format!("arrived {want}")), "read_mcap.py's last line {last:?}, arrived {want}");
}

/// The layout in docs/ only names topics and fields that a `run.mcap` has.
#[test]
fn the_foxglove_layout_names_only_topics_and_fields_that_exist() {
    let d = tmp();
    let args = ["sim", "fig10", "--variant", "cooperation", "--set", "duration=10", "--freeze-mrv", "3@5"];
    swarm_ok(d.path(), &[&args[..], &["--out", "r", "-q"]].concat());
    swarm_ok(d.path(), &["export", "r", "--mcap", "-q"]);
    let topics = read_mcap(&d.path().join("r/run.mcap"));
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(repo.join("docs/foxglove-layout.json")).expect("layout"))
            .expect("the layout is JSON");
    let mut paths = Vec::new();
    fn walk(v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::String(s) if s.starts_with('/') => out.push(s.clone()),
            serde_json::Value::Array(a) => a.iter().for_each(|x| walk(x, out)),
            serde_json::Value::Object(o) => {
                for (k, x) in o {
                    if k.starts_with('/') {
                        out.push(k.clone());
                    }
                    walk(x, out);
                }
            }
            _ => {}
        }
    }
    walk(&layout["configById"], &mut paths);
    assert!(paths.len() >= 4, "the layout plots something: {paths:?}");
    for p in &paths {
        let (topic, rest) = p.split_once('.').unwrap_or((p, ""));
        let msgs = topics.get(topic).unwrap_or_else(|| panic!("layout path {p}: no topic {topic}"));
        if !rest.is_empty() && topic != "/scene" {
            let json: serde_json::Value = serde_json::from_slice(&msgs[0].1).expect("JSON");
            assert!(json.get(rest).is_some(), "layout path {p}: {topic} has no field {rest}");
        }
    }
}

/// Reads `swarm`'s stderr until it says where the Foxglove server listens.
fn server_address(child: &mut std::process::Child) -> (String, std::thread::JoinHandle<String>) {
    let err = child.stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel();
    let rest = std::thread::spawn(move || {
        let mut all = String::new();
        let mut tx = Some(tx);
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            if let Some(at) = line.find("ws://")
                && let Some(tx) = tx.take()
            {
                let addr = line[at + 5..].split_whitespace().next().unwrap_or_default().to_string();
                let _ = tx.send(addr);
            }
            all.push_str(&line);
            all.push('\n');
        }
        all
    });
    let addr = rx.recv_timeout(Duration::from_secs(60)).expect("the server's address on stderr");
    (addr, rest)
}

/// A WebSocket client connects, gets the advertised channels, subscribes and receives their
/// messages and the server's time, then drops mid-run: the run's files are the same bytes as
/// an unwatched `swarm sim`.
#[test]
fn a_websocket_client_receives_the_stream_and_leaving_mid_run_changes_nothing() {
    use tungstenite::Message;
    use tungstenite::client::IntoClientRequest;

    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--out", "plain", "-q"]);
    let mut child = Command::new(swarm_exe())
        .current_dir(d.path())
        .args(["sim", "fig10", "--variant", "cooperation", "--out", "watched"])
        .args(["--foxglove=127.0.0.1:0", "--pace", "50", "--foxglove-wait", "60"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("swarm");
    let (addr, rest) = server_address(&mut child);
    let mut req = format!("ws://{addr}").into_client_request().expect("request");
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().expect("header"));
    let (mut ws, _) = tungstenite::connect(req).expect("connect to the Foxglove server");

    let mut channels: HashMap<String, u64> = HashMap::new();
    let mut schemas: HashMap<String, String> = HashMap::new();
    let wanted = ["/scene", "/run", "/mrv/0", "/mrv/39", "/log"];
    let started = Instant::now();
    while wanted.iter().any(|t| !channels.contains_key(*t)) {
        assert!(started.elapsed() < Duration::from_secs(30), "advertised only {channels:?}");
        if let Message::Text(t) = ws.read().expect("read") {
            let v: serde_json::Value = serde_json::from_str(&t).expect("JSON");
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().expect("channels") {
                    let topic = c["topic"].as_str().expect("topic").to_string();
                    channels.insert(topic.clone(), c["id"].as_u64().expect("id"));
                    schemas.insert(topic, c["schemaName"].as_str().unwrap_or_default().to_string());
                }
            }
        }
    }
    assert_eq!(schemas["/scene"], "foxglove.SceneUpdate");
    assert_eq!(schemas["/log"], "foxglove.Log");
    assert_eq!(schemas["/run"], "mrv.Run");
    let subs: Vec<serde_json::Value> =
        wanted.iter().enumerate().map(|(k, t)| serde_json::json!({"id": k, "channelId": channels[*t]})).collect();
    let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string();
    ws.send(Message::Text(msg.into())).expect("subscribe");

    let mut got: HashMap<u32, usize> = HashMap::new();
    let mut times = 0;
    let started = Instant::now();
    while got.get(&1).copied().unwrap_or(0) < 20 || got.len() < 4 || times == 0 {
        assert!(started.elapsed() < Duration::from_secs(60), "received {got:?}, {times} times");
        if let Message::Binary(b) = ws.read().expect("read") {
            match b[0] {
                1 => {
                    let sub = u32::from_le_bytes(b[1..5].try_into().expect("id"));
                    let payload = &b[13..];
                    if sub == 0 {
                        let scene = SceneUpdate::decode(payload).expect("scene");
                        assert_eq!(scene.entities.len(), 42);
                    } else if sub == 1 {
                        field(payload, "arrived");
                    }
                    *got.entry(sub).or_default() += 1;
                }
                2 => times += 1,
                _ => {}
            }
        }
    }
    // Leave mid-run without a goodbye.
    drop(ws);
    let status = child.wait().expect("wait");
    let err = rest.join().expect("stderr");
    assert!(status.success(), "{err}");
    assert_same_run(&d.path().join("watched"), &d.path().join("plain"));
}

/// A port in use: exit 2 and one line that names the flag.
#[test]
fn a_foxglove_port_in_use_is_exit_2_with_one_line() {
    let d = tmp();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = taken.local_addr().expect("addr").port();
    let flag = format!("--foxglove=127.0.0.1:{port}");
    let o = swarm(d.path(), &["sim", "fig10", &flag, "--out", "r", "-q"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(err.contains(&format!("--foxglove 127.0.0.1:{port}")) && err.contains("cannot listen"), "{err}");
    assert!(!d.path().join("r").exists() && !d.path().join("r.partial").exists(), "nothing written");
    for (args, what) in [
        (vec!["sim", "fig10", "--foxglove=nonsense"], "--foxglove nonsense"),
        (vec!["sim", "fig10", "--pace", "5"], "--pace"),
        (vec!["sim", "fig10", "--foxglove=127.0.0.1:0", "--pace", "-1"], "--pace -1"),
        (vec!["export", "r"], "--mcap"),
        (vec!["export", "nowhere", "--mcap"], "nowhere"),
    ] {
        let o = swarm(d.path(), &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(what), "{args:?}: {}", stderr(&o));
    }
}
