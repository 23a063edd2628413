//! ROS 2 over rmw_zenoh (`--ros2`, `--ros2-control`, `swarm export --mcap --profile ros2`),
//! checked without ROS by an independent side in the Python venv: `tests/python/ros2_checker.py`
//! (eclipse-zenoh as the subscriber and controller, rosbags' typestores for the CDR and the
//! RIHS01 hashes, xxhash for rmw_zenoh's GIDs) and the `mcap` / `mcap-ros2-support` readers.
//! The checker listens on a loopback port and the swarm connects to it as to a router.

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use crate::python::python;
use crate::util::{RunGuard, run_equals_sim, stderr, summary, swarm, swarm_ok, tmp, txy};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

/// The checker process: it listens on `endpoint` until dropped.
struct Checker {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    endpoint: String,
}

impl Checker {
    /// Starts the checker on a free loopback port; again on another when a connection of some
    /// other test took the port in between (ports are drawn from the ephemeral range).
    fn start(py: &Path, extra: &[&str]) -> Self {
        for _ in 0..5 {
            if let Some(c) = Self::try_start(py, extra) {
                return c;
            }
        }
        panic!("the ROS 2 checker could not listen on any of 5 loopback ports");
    }

    fn try_start(py: &Path, extra: &[&str]) -> Option<Self> {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let mut child = Command::new(py)
            .arg(repo().join("tests/python/ros2_checker.py"))
            .args(["--listen", &endpoint])
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start the ROS 2 checker");
        let stdin = child.stdin.take().expect("stdin");
        let mut stdout = BufReader::new(child.stdout.take().expect("stdout"));
        let mut line = String::new();
        stdout.read_line(&mut line).expect("checker ready");
        if line.trim() != "ready" {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        Some(Self { child, stdin, stdout, endpoint })
    }

    fn flag(&self) -> String {
        format!("--ros2={}", self.endpoint)
    }

    /// What the checker saw, checked against the run folder `dir`.
    fn check(&mut self, dir: &Path) -> serde_json::Value {
        writeln!(self.stdin, "check {}", dir.display()).expect("ask the checker");
        let mut line = String::new();
        self.stdout.read_line(&mut line).expect("checker report");
        serde_json::from_str(&line).unwrap_or_else(|e| panic!("checker report {line:?}: {e}"))
    }
}

impl Drop for Checker {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "quit");
        for _ in 0..100 {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn no_problems(r: &serde_json::Value) {
    assert_eq!(r["bad_tokens"], serde_json::json!([]), "tokens rmw_zenoh would refuse: {r}");
    assert_eq!(r["problems"], serde_json::json!([]), "the checker found problems: {r}");
}

#[test]
fn a_run_is_seen_as_rmw_zenoh_sees_it() {
    let Some(py) = python() else { return };
    let mut c = Checker::start(py, &[]);
    let d = tmp();
    let flag = c.flag();
    swarm_ok(
        d.path(),
        &["sim", "fig10", "--variant", "cooperation", "--set", "duration=20", "--out", "r", "-q", &flag],
    );
    let r = c.check(&d.path().join("r"));
    no_problems(&r);
    let s = summary(&d.path().join("r"));
    let n = 40;
    assert_eq!(r["nodes"], serde_json::json!(["/mrv_swarm"]));
    // The graph's size: the node, the swarm's 3 topics and 3 per MRV.
    assert_eq!(r["tokens"], 1 + 3 + 3 * n, "{r}");
    assert_eq!(s["ros2"]["tokens"], 1 + 3 + 3 * n);
    let pubs = r["publishers"].as_array().unwrap();
    assert_eq!(pubs.len(), 3 + 3 * n);
    for t in ["/clock", "/tf", "/swarm/markers", "/mrv_0/pose", "/mrv_39/estimate", "/mrv_17/mode"] {
        assert!(pubs.iter().any(|p| p == t), "{t} not in {pubs:?}");
    }
    assert_eq!(r["types"]["/mrv_0/estimate"], "geometry_msgs/msg/PoseWithCovarianceStamped");
    assert_eq!(r["types"]["/tf"], "tf2_msgs/msg/TFMessage");
    let frames = s["ros2"]["frames"].as_u64().unwrap();
    assert!(frames > 40, "{s}");
    // Every frame reached the subscriber (publishers block rather than drop), every pose equals
    // its row of `txy`.
    assert_eq!(r["messages"]["/clock"], frames, "{r}");
    assert_eq!(r["poses_checked"], frames * n as u64, "{r}");
    assert_eq!(r["clock_last_ns"], 20_000_000_000u64);
    assert_eq!(r["tf_frames"], n);
    assert_eq!(r["markers"], n);
    assert!(r["modes"].as_array().unwrap().iter().any(|m| m == "follows_beacon"), "{r}");
    assert_eq!(r["estimates_psd"], true);
}

#[test]
fn a_ros2_node_steers_an_mrv_like_its_in_process_twin() {
    let Some(py) = python() else { return };
    // A Twist of 0.5 m/s and 0.25 rad/s is ω = (1.5, 0.5) rad/s on fig2's tracks (radii 0.5 m,
    // base 2 m), exactly: the twin prescribes those rates.
    let mut c = Checker::start(py, &["--control", "0..0", "--twist", "0.5,0.25"]);
    let set = [
        "--set",
        "duration=5",
        "--set",
        "control.prescribed_rates=[1.5,0.5]",
        "--set",
        "control.prescribed_slope=[0,0]",
    ];
    let flag = c.flag();
    let mut run_flags = vec![flag.as_str(), "--ros2-control", "0..0"];
    run_flags.extend_from_slice(&set);
    let mut scenario = vec!["fig2"];
    scenario.extend_from_slice(&set);
    let (d, s) = run_equals_sim(&scenario, &run_flags, &[]);
    let r = c.check(&d.path().join("run"));
    no_problems(&r);
    assert_eq!(r["subscriptions"], serde_json::json!(["/mrv_0/cmd_vel"]));
    assert_eq!(r["sensors"]["/mrv_0/sensors"], 501, "{r}");
    let ctl = &s["ros2"]["control"];
    assert_eq!(ctl["answered"], 501, "{s}");
    assert_eq!(ctl["unanswered"], 0);
    assert_eq!(ctl["unattached"], 0);
    // The node, 3 swarm topics, 3 for the MRV, its sensors and its cmd_vel.
    assert_eq!(s["ros2"]["tokens"], 1 + 3 + 3 + 2);
    assert_eq!(s["processes"]["agents"][0]["program"], "ros2");
}

#[test]
fn in_real_time_the_newest_twist_is_applied() {
    let Some(py) = python() else { return };
    let c = Checker::start(py, &["--control", "0..0", "--twist", "0.5,0.25"]);
    let d = tmp();
    let g = RunGuard::new();
    let flag = c.flag();
    let o = swarm(
        d.path(),
        &[
            "run",
            "fig2",
            "--set",
            "duration=2",
            "--realtime",
            "2",
            "--run",
            &g.id,
            "--out",
            "r",
            "-q",
            &flag,
            "--ros2-control",
            "0..0",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&d.path().join("r"));
    let ticks = 201;
    let answered = s["ros2"]["control"]["answered"].as_u64().unwrap();
    // Each tick is answered at once, with a Twist from the node once one came: all but the
    // first few (the loaded machine's first round trips) carry the node's rates.
    assert!(answered >= ticks / 2, "{s}");
    let rows = txy(&d.path().join("r"));
    let (_, last) = rows.iter().max_by(|a, b| f64::from_bits(a.0.0).total_cmp(&f64::from_bits(b.0.0))).unwrap();
    // 0.25 rad/s for up to 2 s from θ = 0.3: the heading grew, as the Twist says.
    assert!(last[2] > 0.3 + 0.25 * 2.0 * 0.4 && last[2] <= 0.3 + 0.25 * 2.0 + 1e-9, "{last:?}");
    g.assert_clean();
}

#[test]
fn a_silent_ros2_controller_is_a_silent_agent() {
    let Some(py) = python() else { return };
    // The checker listens but never answers MRV 1: the world's deadline finds it silent and
    // freezes it, and says so (the other 39 are built-in agents).
    let c = Checker::start(py, &[]);
    let d = tmp();
    let g = RunGuard::new();
    let flag = c.flag();
    let o = swarm(
        d.path(),
        &[
            "run",
            "fig10",
            "--variant",
            "cooperation",
            "--set",
            "duration=2",
            "--run",
            &g.id,
            "--out",
            "r",
            "--deadline-ms",
            "200",
            &flag,
            "--ros2-control",
            "1..1",
        ],
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("agent 1"), "the silent ROS 2 MRV is not named: {err}");
    let s = summary(&d.path().join("r"));
    assert!(s["processes"]["unplanned_failures"].as_u64().unwrap() > 0, "{s}");
    assert_eq!(s["ros2"]["control"]["answered"], 0);
    g.assert_clean();
}

#[test]
fn a_ros2_controller_late_once_is_held_and_its_next_twist_answers_the_next_tick() {
    let Some(py) = python() else { return };
    // The checker answers MRV 1's first sensors 1.2 s late (deadline 1 s): the serving
    // thread holds tick 0 at 0.8 s, and the late Twist answers tick 1 in time (0.6 s before
    // its deadline, a margin a loaded machine keeps). Left to the world, the MRV stood frozen
    // while the world ran its ticks without waiting.
    let c = Checker::start(py, &["--control", "1..1", "--twist", "0.5,0.25", "--delay-first", "1.2"]);
    let d = tmp();
    let g = RunGuard::new();
    let flag = c.flag();
    let o = swarm(
        d.path(),
        &[
            "run",
            "fig10",
            "--variant",
            "cooperation",
            "--set",
            "duration=20",
            "--run",
            &g.id,
            "--out",
            "r",
            "--deadline-ms",
            "1000",
            &flag,
            "--ros2-control",
            "1..1",
        ],
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("/mrv_1/cmd_vel: no Twist 800 ms after tick 0"), "the hold is not said: {err}");
    let events = std::fs::read_to_string(d.path().join("r/events.csv")).expect("events.csv");
    let rows: Vec<Vec<&str>> = events.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let of_1: Vec<&Vec<&str>> = rows.iter().filter(|r| r[2] == "1").collect();
    assert_eq!(of_1.len(), 1, "one held row and nothing else for MRV 1: {events}");
    assert_eq!((of_1[0][0], of_1[0][3], of_1[0][4], of_1[0][6]), ("0", "held", "late", "0"), "{events}");
    let s = summary(&d.path().join("r"));
    let ctl = &s["ros2"]["control"];
    assert_eq!(ctl["held"], 1, "{s}");
    // Ticks 1..=50 are answered, each by the first Twist after its sensors (tick 1's is the
    // late answer to tick 0, and the answer to tick 1 then finds no tick waiting).
    assert_eq!(ctl["answered"], 50, "{s}");
    assert_eq!(ctl["unanswered"], 0, "{s}");
    assert_eq!(s["result"]["faults"]["held_ticks"], 1, "{s}");
    g.assert_clean();
}

#[test]
fn the_type_hashes_are_rosbags_for_jazzy_and_kilted() {
    let Some(py) = python() else { return };
    let names: Vec<&str> = ros2::types::ALL.iter().map(|t| t.name).collect();
    let script = format!(
        "import json\nfrom rosbags.typesys import Stores, get_typestore\nout = {{}}\nfor st in ['ROS2_JAZZY', 'ROS2_KILTED']:\n    ts = get_typestore(getattr(Stores, st))\n    out[st] = {{t: [ts.hash_rihs01(t), ts.generate_msgdef(t, ros_version=2)[0]] for t in {names:?}}}\nprint(json.dumps(out))"
    );
    let o = Command::new(py).args(["-c", &script]).output().expect("python");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    for store in ["ROS2_JAZZY", "ROS2_KILTED"] {
        for t in ros2::types::ALL {
            assert_eq!(v[store][t.name][0], t.hash, "{store} {}", t.name);
            assert_eq!(v[store][t.name][1], t.definition, "{store} {}", t.name);
        }
    }
}

#[test]
fn the_ros2_mcap_reads_back_with_the_ros2_decoder() {
    let Some(py) = python() else { return };
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--set", "duration=5", "--out", "r", "-q"]);
    let o = swarm_ok(d.path(), &["export", "r", "--mcap", "--profile", "ros2"]);
    let path = d.path().join("r/run.ros2.mcap");
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "r/run.ros2.mcap");
    let script = r#"
import json, sys
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
with open(sys.argv[1], "rb") as f:
    r = make_reader(f, decoder_factories=[DecoderFactory()])
    h = r.get_header()
    s = r.get_summary()
    chans = s.channels.values()
    out = {
        "profile": h.profile,
        "schema_encodings": sorted({x.encoding for x in s.schemas.values()}),
        "message_encodings": sorted({c.message_encoding for c in chans}),
        "metadata_keys": sorted({k for c in chans for k in c.metadata}),
        "qos_has_reliability": all("reliability: reliable" in c.metadata["offered_qos_profiles"] for c in chans),
        "hashes": {c.topic: c.metadata["topic_type_hash"] for c in chans if c.topic in ("/clock", "/mrv_0/pose")},
        "channels": len(s.channels),
        "stats_count": s.statistics.message_count,
        "stats_channels": len(s.statistics.channel_message_counts),
    }
    n = 0
    poses = []
    for schema, channel, message, decoded in r.iter_decoded_messages():
        n += 1
        if channel.topic == "/mrv_3/pose":
            poses.append([message.log_time, decoded.header.stamp.sec, decoded.header.stamp.nanosec, decoded.pose.position.x, decoded.pose.position.y])
    out["decoded"] = n
    out["poses"] = poses
print(json.dumps(out))
"#;
    let o = Command::new(py).args(["-c", script]).arg(&path).output().expect("python");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    assert_eq!(v["profile"], "ros2");
    assert_eq!(v["schema_encodings"], serde_json::json!(["ros2msg"]));
    assert_eq!(v["message_encodings"], serde_json::json!(["cdr"]));
    assert_eq!(v["metadata_keys"], serde_json::json!(["offered_qos_profiles", "topic_type_hash"]));
    assert_eq!(v["qos_has_reliability"], true);
    assert_eq!(v["hashes"]["/clock"], ros2::types::CLOCK.hash);
    assert_eq!(v["channels"], 3 + 3 * 40);
    assert_eq!(v["stats_channels"], 3 + 3 * 40);
    assert_eq!(v["decoded"], v["stats_count"]);
    // Every pose of MRV 3 is its row of `txy`, and its log time is its stamp.
    let rows: std::collections::HashMap<u64, (f64, f64)> = txy(&d.path().join("r"))
        .into_iter()
        .filter(|((_, id), _)| *id == 3)
        .map(|((t, _), p)| ((f64::from_bits(t) * 1e9).round() as u64, (p[0], p[1])))
        .collect();
    let poses = v["poses"].as_array().unwrap();
    assert_eq!(poses.len(), rows.len());
    for p in poses {
        let t = p[1].as_u64().unwrap() * 1_000_000_000 + p[2].as_u64().unwrap();
        assert_eq!(p[0].as_u64().unwrap(), t);
        let (x, y) = rows[&t];
        // serde_json reads a float to within an ulp of Python's repr (no `float_roundtrip`).
        let (px, py) = (p[3].as_f64().unwrap(), p[4].as_f64().unwrap());
        assert!((px - x).abs() <= 1e-9 && (py - y).abs() <= 1e-9, "at {t} ns: ({px}, {py}) against ({x}, {y})");
    }
}

#[test]
fn bad_ros2_flags_say_what_is_wrong() {
    let d = tmp();
    let cases: [(&[&str], &str); 6] = [
        (&["run", "fig2", "--ros2-control", "0..0"], "--ros2-control: needs --ros2"),
        (&["sim", "fig2", "--ros2=udp/127.0.0.1:7447"], "protocol `udp` is not built in"),
        (&["sim", "fig2", "--ros2=nonsense"], "--ros2=nonsense: expected a Zenoh endpoint"),
        (&["sim", "fig2", "--ros2", "--ros2-domain", "300"], "--ros2-domain 300: expected a ROS domain id 0..=232"),
        (&["run", "fig2", "--ros2", "--ros2-control", "0..0", "--kill", "0@1"], "MRV 0 is steered by a ROS 2 node"),
        (&["run", "fig2", "--ros2", "--ros2-control", "3..4"], "--ros2-control: MRV 3 does not exist"),
    ];
    for (args, want) in cases {
        let o = swarm(d.path(), args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{args:?}: expected `{want}` in {}", stderr(&o));
    }
}

/// The local addresses (hex, as `/proc/net/tcp` writes them) on which process `pid` listens.
fn listening(pid: u32) -> Vec<String> {
    let inodes: std::collections::HashSet<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|d| {
            d.filter_map(|e| std::fs::read_link(e.ok()?.path()).ok())
                .filter_map(|l| l.to_str()?.strip_prefix("socket:[")?.strip_suffix(']').map(String::from))
                .collect()
        })
        .unwrap_or_default();
    let mut out = Vec::new();
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        for line in std::fs::read_to_string(table).unwrap_or_default().lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            // local_address rem_address st … inode (field 9); 0A is LISTEN.
            if f.len() > 9 && f[3] == "0A" && inodes.contains(f[9]) {
                out.push(f[1].to_string());
            }
        }
    }
    out
}

/// `--ros2` listens on loopback only (rmw_zenoh's session default), not on every interface.
#[test]
fn the_ros2_node_listens_on_loopback_only() {
    let Some(py) = python() else { return };
    let c = Checker::start(py, &[]);
    let d = tmp();
    let flag = c.flag();
    let g = RunGuard::new();
    let mut run = Command::new(crate::util::swarm_exe())
        .current_dir(d.path())
        .args([
            "run",
            "fig10",
            "--variant",
            "cooperation",
            "--set",
            "duration=40",
            "--realtime",
            "20",
            "--out",
            "r",
            "-q",
        ])
        .args(["--run", &g.id])
        .arg(&flag)
        .spawn()
        .expect("swarm run");
    let mut seen = Vec::new();
    while run.try_wait().expect("wait").is_none() {
        seen.extend(listening(run.id()));
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    assert!(!seen.is_empty(), "the node listens somewhere (as rmw_zenoh's does)");
    // 127.0.0.1 is 0100007F; ::1 is 00000000000000000000000001000000 (both in host order).
    let loopback = |a: &str| a.starts_with("0100007F:") || a.starts_with("00000000000000000000000001000000:");
    assert!(seen.iter().all(|a| loopback(a)), "listening beyond loopback: {seen:?}");
    g.assert_clean();
}
