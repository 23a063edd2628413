//! The world side of one Zenoh bridge (`--remote-agents … --listen`): a child of the world,
//! restarted when it ends unasked.

use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

use super::{PARENT_ENV, close_on_exec_all, describe};

/// The world side of one Zenoh bridge: a child restarted when it ends unasked.
pub(super) struct Bridge {
    /// The remote agents it carries, `A..B`, as its log lines name them.
    pub(super) ids: String,
    pub(super) args: Vec<String>,
    pub(super) child: Option<Child>,
    pub(super) started: Instant,
    pub(super) restarts: u32,
}

impl Bridge {
    pub(super) fn spawn(args: &[String]) -> std::io::Result<Child> {
        close_on_exec_all();
        Command::new(std::env::current_exe()?)
            .args(args)
            .env(PARENT_ENV, std::process::id().to_string())
            .process_group(0)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
    }

    /// Restarts the bridge if it ended (at most once a second: a bridge that cannot start must
    /// not be respawned in a tight loop).
    pub(super) fn tend(&mut self) {
        if let Some(c) = &mut self.child
            && let Ok(Some(st)) = c.try_wait()
        {
            tracing::warn!(
                "swarm run: the Zenoh bridge of agents {} ended ({}); restarting it",
                self.ids,
                describe(st)
            );
            self.child = None;
        }
        if self.child.is_none() && self.started.elapsed() > Duration::from_secs(1) {
            self.started = Instant::now();
            self.restarts += 1;
            match Self::spawn(&self.args) {
                Ok(c) => self.child = Some(c),
                Err(e) => tracing::error!("swarm run: restarting the Zenoh bridge of agents {}: {e:#}", self.ids),
            }
        }
    }

    pub(super) fn stop(&mut self) {
        if let Some(c) = &mut self.child {
            let _ = kill(Pid::from_raw(c.id() as i32), Signal::SIGTERM);
            let t = Instant::now();
            while t.elapsed() < Duration::from_secs(2) {
                if let Ok(Some(_)) = c.try_wait() {
                    self.child = None;
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            let _ = c.kill();
            let _ = c.wait();
            self.child = None;
        }
    }
}
