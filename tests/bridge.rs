//! Agents on another host through the Zenoh bridge (`--features zenoh`). "Two hosts" are two
//! network namespaces joined by a veth pair that the test creates (addresses only on that pair);
//! without the right to create them (not root), those tests say so and skip.

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use crate::util::{RunGuard, assert_same_run, eventually, stderr, summary, swarm_exe, swarm_ok, tmp};

static PAIR: AtomicU32 = AtomicU32::new(0);

/// Two network namespaces `a` (the world's host, 10.213.0.1) and `b` (the agents' host,
/// 10.213.0.2) joined by a veth pair; deleted (with the pair) on drop.
struct Hosts {
    a: String,
    b: String,
    veth_b: String,
}

const WORLD_IP: &str = "10.213.0.1";

fn ip(args: &[&str]) -> Result<(), String> {
    match Command::new("ip").args(args).stdout(Stdio::null()).output() {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim())),
        Err(e) => Err(format!("ip: {e}")),
    }
}

impl Hosts {
    /// `None` (and a note on stderr) where namespaces cannot be made here.
    fn new(test: &str) -> Option<Self> {
        use std::os::unix::fs::MetadataExt;
        if std::fs::metadata("/proc/self").map(|m| m.uid()).unwrap_or(1) != 0 {
            eprintln!("{test}: skipped: creating network namespaces needs root");
            return None;
        }
        let n = PAIR.fetch_add(1, Ordering::SeqCst);
        let tag = format!("{}{n}", std::process::id() % 1_000_000);
        let h = Self { a: format!("mrv{tag}a"), b: format!("mrv{tag}b"), veth_b: format!("mv{tag}b") };
        let veth_a = format!("mv{tag}a");
        let setup = || -> Result<(), String> {
            ip(&["netns", "add", &h.a])?;
            ip(&["netns", "add", &h.b])?;
            ip(&["link", "add", &veth_a, "netns", &h.a, "type", "veth", "peer", "name", &h.veth_b, "netns", &h.b])?;
            for (ns, dev, addr) in [(&h.a, &veth_a, "10.213.0.1/24"), (&h.b, &h.veth_b, "10.213.0.2/24")] {
                ip(&["-n", ns, "addr", "add", addr, "dev", dev])?;
                ip(&["-n", ns, "link", "set", dev, "up"])?;
                ip(&["-n", ns, "link", "set", "lo", "up"])?;
            }
            Ok(())
        };
        match setup() {
            Ok(()) => Some(h),
            Err(e) => {
                eprintln!("{test}: skipped: cannot create network namespaces here ({e})");
                None
            }
        }
    }

    /// Cuts (or restores) the agents' host's end of the link.
    fn link(&self, up: bool) {
        ip(&["-n", &self.b, "link", "set", &self.veth_b, if up { "up" } else { "down" }]).expect("link set");
    }

    /// `swarm args…` on host `ns`.
    fn swarm(&self, ns: &str, cwd: &Path, args: &[&str], env: &[(&str, &str)]) -> Child {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).arg(swarm_exe()).args(args).current_dir(cwd);
        Child::spawn(c, env)
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // Deleting a namespace deletes its end of the pair, and with it the other end.
        let _ = ip(&["netns", "del", &self.a]);
        let _ = ip(&["netns", "del", &self.b]);
    }
}

/// A child process killed (and reaped) when dropped.
struct Child(Option<std::process::Child>);

impl Child {
    fn spawn(mut c: Command, env: &[(&str, &str)]) -> Self {
        c.stdout(Stdio::piped()).stderr(Stdio::piped());
        for (k, v) in env {
            c.env(k, v);
        }
        Self(Some(c.spawn().expect("spawn")))
    }

    fn local(cwd: &Path, args: &[&str], env: &[(&str, &str)]) -> Self {
        let mut c = Command::new(swarm_exe());
        c.args(args).current_dir(cwd);
        Self::spawn(c, env)
    }

    fn wait(mut self) -> Output {
        self.0.take().expect("child").wait_with_output().expect("wait")
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn ok(what: &str, o: &Output) {
    assert!(o.status.success(), "{what} failed ({:?}):\n{}", o.status, stderr(o));
}

/// A free TCP port on the loopback interface.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).expect("free port").port()
}

fn events(dir: &Path) -> Vec<(u32, String)> {
    let text = std::fs::read_to_string(dir.join("events.csv")).expect("events.csv");
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[2].parse().expect("agent"), f[3].to_string())
        })
        .collect()
}

#[test]
fn lockstep_through_the_bridge_writes_the_bytes_of_swarm_sim() {
    let Some(hosts) = Hosts::new("lockstep_through_the_bridge_writes_the_bytes_of_swarm_sim") else { return };
    let dir = tmp();
    let g = RunGuard::new();
    let far = RunGuard::named(&format!("{}-r", g.id));
    let endpoint = format!("tcp/{WORLD_IP}:7447");
    let out = dir.path().join("bridged");
    let world = hosts.swarm(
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
        &[],
    );
    let agents =
        hosts.swarm(&hosts.b, dir.path(), &["agents", "--run", &g.id, "--ids", "20..39", "--connect", &endpoint], &[]);
    let (a, w) = (agents.wait(), world.wait());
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
    let Some(hosts) = Hosts::new("a_cut_link_makes_the_remote_agents_silent_and_they_rejoin_when_it_returns") else {
        return;
    };
    let dir = tmp();
    let g = RunGuard::new();
    let far = RunGuard::named(&format!("{}-r", g.id));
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
    let world = hosts.swarm(&hosts.a, dir.path(), &args, &[]);
    let agents =
        hosts.swarm(&hosts.b, dir.path(), &["agents", "--run", &g.id, "--ids", "20..39", "--connect", &endpoint], &[]);
    let partial = dir.path().join("cut.partial");
    assert!(eventually(60.0, || partial.join("events.csv").exists()), "the run did not start");
    std::thread::sleep(Duration::from_millis(1500));
    hosts.link(false);
    std::thread::sleep(Duration::from_secs(3));
    hosts.link(true);
    let (a, w) = (agents.wait(), world.wait());
    ok("swarm agents", &a);
    ok("swarm run --listen", &w);
    let ev = events(&out);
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
    let far = RunGuard::named(&format!("{}-r", g.id));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let out = dir.path().join("out");
    let world = Child::local(
        dir.path(),
        &["run", "--run", &g.id, "--variant", "cooperation", "--set", "duration=20", "--remote-agents", "30..39"]
            .into_iter()
            .chain(["--listen", &endpoint, "-q", "--out", out.to_str().unwrap()])
            .collect::<Vec<_>>(),
        &[],
    );
    let join = ["agents", "--run", &g.id, "--ids", "30..39", "--connect", &endpoint, "--join-timeout", "30"];
    let other_build = Child::local(dir.path(), &join, &[("MRV_BUILD_ID_OVERRIDE", "0123456789abcdef")]).wait();
    assert_eq!(other_build.status.code(), Some(2), "{}", stderr(&other_build));
    assert!(stderr(&other_build).contains("refusing to join"), "{}", stderr(&other_build));
    let args: Vec<&str> = join.iter().copied().chain(["--expect-scenario", "00000000000000ff"]).collect();
    let other_scenario = Child::local(dir.path(), &args, &[]).wait();
    assert_eq!(other_scenario.status.code(), Some(2), "{}", stderr(&other_scenario));
    assert!(stderr(&other_scenario).contains("--expect-scenario"), "{}", stderr(&other_scenario));
    let right = Child::local(dir.path(), &join, &[]).wait();
    ok("swarm agents", &right);
    ok("swarm run --listen", &world.wait());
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
