//! Hosts on one machine: network namespace `a` (the world's) and K agents' namespaces, each
//! joined to `a` by a veth pair of its own with addresses only on that pair (agents host j:
//! `10.213.j.2`, the world's end `10.213.j.1`). Used by the bridge's tests and by `swarm
//! bench`; needs root (`ip netns add`).

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

static PAIR: AtomicU32 = AtomicU32::new(0);

/// The world's address on the pair of the first agents host.
pub const WORLD_IP: &str = "10.213.0.1";

/// The world's address on the pair of agents host `j`.
pub fn world_ip(j: usize) -> String {
    format!("10.213.{j}.1")
}

/// One agents host: its namespace and its end of the pair.
struct AgentsHost {
    ns: String,
    veth: String,
}

/// The world's namespace, the agents' namespaces and the pairs between them; deleted on drop.
pub struct Hosts {
    pub a: String,
    agents: Vec<AgentsHost>,
}

fn ip(args: &[&str]) -> Result<(), String> {
    match Command::new("ip").args(args).stdout(Stdio::null()).output() {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim())),
        Err(e) => Err(format!("ip: {e}")),
    }
}

impl Hosts {
    /// The world's host and one agents host, or why they cannot be created here (not root, no
    /// `ip`, no namespaces in this container).
    pub fn new() -> Result<Self, String> {
        Self::with_agents_hosts(1)
    }

    /// The world's host and `k` agents hosts (at most 200).
    pub fn with_agents_hosts(k: usize) -> Result<Self, String> {
        use std::os::unix::fs::MetadataExt;
        if std::fs::metadata("/proc/self").map(|m| m.uid()).unwrap_or(1) != 0 {
            return Err("creating network namespaces needs root".into());
        }
        assert!((1..=200).contains(&k), "1 to 200 agents hosts");
        let n = PAIR.fetch_add(1, Ordering::SeqCst);
        // Interface names have at most 15 bytes.
        let tag = format!("{}{n}", std::process::id() % 100_000);
        let agents: Vec<AgentsHost> = (0..k)
            .map(|j| {
                // b, c, … z, then numbers.
                let suffix = if j < 25 { char::from(b'b' + j as u8).to_string() } else { j.to_string() };
                AgentsHost { ns: format!("mrv{tag}{suffix}"), veth: format!("mv{tag}{suffix}") }
            })
            .collect();
        let h = Self { a: format!("mrv{tag}a"), agents };
        // From here on, a failure deletes what was made (Drop).
        ip(&["netns", "add", &h.a])?;
        ip(&["-n", &h.a, "link", "set", "lo", "up"])?;
        for (j, host) in h.agents.iter().enumerate() {
            let world_end = format!("mw{tag}{j}");
            ip(&["netns", "add", &host.ns])?;
            ip(&[
                "link", "add", &world_end, "netns", &h.a, "type", "veth", "peer", "name", &host.veth, "netns", &host.ns,
            ])?;
            let (wa, ha) = (format!("10.213.{j}.1/24"), format!("10.213.{j}.2/24"));
            for (ns, dev, addr) in [(&h.a, &world_end, &wa), (&host.ns, &host.veth, &ha)] {
                ip(&["-n", ns, "addr", "add", addr, "dev", dev])?;
                ip(&["-n", ns, "link", "set", dev, "up"])?;
            }
            ip(&["-n", &host.ns, "link", "set", "lo", "up"])?;
        }
        Ok(h)
    }

    /// The namespace of agents host `j` (0: the one of a two-host setup).
    pub fn agents_host(&self, j: usize) -> &str {
        &self.agents[j].ns
    }

    /// Cuts (`false`) or restores the first agents host's end of its link.
    pub fn link(&self, up: bool) -> Result<(), String> {
        self.link_of(0, up)
    }

    /// Cuts (`false`) or restores agents host `j`'s end of its link.
    pub fn link_of(&self, j: usize, up: bool) -> Result<(), String> {
        let h = &self.agents[j];
        ip(&["-n", &h.ns, "link", "set", &h.veth, if up { "up" } else { "down" }])
    }

    /// `exe args…` inside namespace `ns`.
    pub fn command(ns: &str, exe: &Path, args: &[&str], cwd: &Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", ns]).arg(exe).args(args).current_dir(cwd);
        c
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        // Deleting a namespace deletes its ends of the pairs, and with them the other ends.
        let _ = ip(&["netns", "del", &self.a]);
        for h in &self.agents {
            let _ = ip(&["netns", "del", &h.ns]);
        }
    }
}

/// A child process killed (and reaped) when dropped, so a failed measurement leaves nothing.
pub struct Child(Option<std::process::Child>);

impl Child {
    pub fn spawn(mut c: Command) -> std::io::Result<Self> {
        c.stdout(Stdio::piped()).stderr(Stdio::piped());
        Ok(Self(Some(c.spawn()?)))
    }

    pub fn pid(&self) -> u32 {
        self.0.as_ref().map_or(0, |c| c.id())
    }

    pub fn wait(mut self) -> std::io::Result<std::process::Output> {
        self.0.take().expect("waited once").wait_with_output()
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
