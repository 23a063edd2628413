//! Two "hosts" on one machine: network namespaces `a` (the world's, 10.213.0.1) and `b` (the
//! agents', 10.213.0.2) joined by a veth pair, with addresses only on that pair. Used by the
//! bridge's tests and by `swarm bench`; needs root (`ip netns add`).

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

static PAIR: AtomicU32 = AtomicU32::new(0);

/// The world's address on the pair.
pub const WORLD_IP: &str = "10.213.0.1";

/// Two namespaces and the pair between them; deleted on drop.
pub struct Hosts {
    pub a: String,
    pub b: String,
    veth_b: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    match Command::new("ip").args(args).stdout(Stdio::null()).output() {
        Ok(o) if o.status.success() => Ok(()),
        Ok(o) => Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&o.stderr).trim())),
        Err(e) => Err(format!("ip: {e}")),
    }
}

impl Hosts {
    /// Creates the pair, or says why it cannot be created here (not root, no `ip`, no
    /// namespaces in this container).
    pub fn new() -> Result<Self, String> {
        use std::os::unix::fs::MetadataExt;
        if std::fs::metadata("/proc/self").map(|m| m.uid()).unwrap_or(1) != 0 {
            return Err("creating network namespaces needs root".into());
        }
        let n = PAIR.fetch_add(1, Ordering::SeqCst);
        // Interface names have at most 15 bytes.
        let tag = format!("{}{n}", std::process::id() % 1_000_000);
        let h = Self { a: format!("mrv{tag}a"), b: format!("mrv{tag}b"), veth_b: format!("mv{tag}b") };
        let veth_a = format!("mv{tag}a");
        ip(&["netns", "add", &h.a])?;
        ip(&["netns", "add", &h.b])?;
        ip(&["link", "add", &veth_a, "netns", &h.a, "type", "veth", "peer", "name", &h.veth_b, "netns", &h.b])?;
        for (ns, dev, addr) in [(&h.a, &veth_a, "10.213.0.1/24"), (&h.b, &h.veth_b, "10.213.0.2/24")] {
            ip(&["-n", ns, "addr", "add", addr, "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(h)
    }

    /// Cuts (`false`) or restores the agents' host's end of the link.
    pub fn link(&self, up: bool) -> Result<(), String> {
        ip(&["-n", &self.b, "link", "set", &self.veth_b, if up { "up" } else { "down" }])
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
        // Deleting a namespace deletes its end of the pair, and with it the other end.
        let _ = ip(&["netns", "del", &self.a]);
        let _ = ip(&["netns", "del", &self.b]);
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
