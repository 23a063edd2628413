//! `mrv-agent --controller LIB --check`, run by the world before any agent starts, as a
//! stranger's program is run: in a process group of its own that dies with the world
//! (`PR_SET_PDEATHSIG`), bounded in time (the join timeout: a library whose load never returns
//! is killed at it), in what it may print (its stderr read in full but only its last
//! [`KEPT_OUTPUT`] bytes kept, its stdout not read at all), and stopped within a few
//! milliseconds of SIGINT or SIGTERM. Whatever it forked dies with it: the whole group is
//! killed when the check ends, so a child it left behind cannot hold the world's start.

use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use nix::sys::signal::{Signal, killpg};
use nix::unistd::Pid;

use crate::launcher::describe;
use base::errors::{Interrupted, bad_input};

/// How much of the check's stderr is kept (its last bytes: the refusal is its last line).
pub const KEPT_OUTPUT: usize = 64 * 1024;

/// The tail of a stream: its last [`KEPT_OUTPUT`] bytes, and how many came before them.
#[derive(Debug, Default)]
struct Tail {
    kept: Vec<u8>,
    dropped: u64,
}

impl Tail {
    fn push(&mut self, bytes: &[u8]) {
        self.kept.extend_from_slice(bytes);
        if self.kept.len() > 2 * KEPT_OUTPUT {
            let cut = self.kept.len() - KEPT_OUTPUT;
            self.dropped += cut as u64;
            self.kept.drain(..cut);
        }
    }

    fn last_line(&self) -> String {
        let text = String::from_utf8_lossy(&self.kept);
        let line = text.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim();
        crate::agent_output::printable(line).into_owned()
    }
}

/// Runs `exe lead… --controller LIB --check` and returns once it said the library loads (or
/// with the one line that says why not). `text` is the flag as the user gave it; `deadline`
/// the run's join timeout, named in the refusal.
pub fn check_controller(exe: &Path, lead: &[&str], lib: &Path, text: &str, deadline: Duration) -> Result<()> {
    let mut cmd = Command::new(exe);
    cmd.args(lead)
        .arg("--controller")
        .arg(lib)
        .arg("--check")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .process_group(0);
    // SAFETY: between fork and exec the child runs only prctl(2), which allocates nothing.
    unsafe {
        cmd.pre_exec(|| nix::sys::prctl::set_pdeathsig(Signal::SIGKILL).map_err(std::io::Error::from));
    }
    let mut child = cmd.spawn().with_context(|| format!("--controller {text}: running {} --check", exe.display()))?;
    let group = Pid::from_raw(child.id() as i32);
    let (tx, rx) = mpsc::channel();
    if let Some(mut err) = child.stderr.take() {
        std::thread::spawn(move || {
            let mut tail = Tail::default();
            let mut buf = [0u8; 8192];
            while let Ok(n) = err.read(&mut buf) {
                if n == 0 {
                    break;
                }
                tail.push(&buf[..n]);
            }
            let _ = tx.send(tail);
        });
    }
    let started = Instant::now();
    let ended = loop {
        if let Some(st) = child.try_wait().context("waiting for the controller check")? {
            break Ok(st);
        }
        if base::signals::stopping() {
            break Err(Interrupted::at(format!("checking --controller {text}")));
        }
        if started.elapsed() > deadline {
            break Err(bad_input(format!(
                "--controller {text}: loading the library did not return within {} s (--join-timeout; a constructor that never returns?): killed",
                model::text::number(deadline.as_secs_f64())
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    // What the check forked goes with it (and with them, the last open ends of its pipe).
    let _ = killpg(group, Signal::SIGKILL);
    if ended.is_err() {
        let _ = child.wait();
    }
    let status = ended?;
    // A grandchild that left the group could hold the pipe open: its words are not waited for.
    let tail = rx.recv_timeout(Duration::from_millis(500)).unwrap_or_default();
    if status.success() {
        return Ok(());
    }
    let line = tail.last_line();
    let line = line.strip_prefix("mrv-agent: ").or_else(|| line.strip_prefix("Error: ")).unwrap_or(&line);
    Err(bad_input(if line.is_empty() {
        format!("--controller {text}: the library did not load ({})", describe(status))
    } else {
        line.to_string()
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_of_output_keeps_only_its_tail() {
        let mut t = Tail::default();
        for _ in 0..1000 {
            t.push(&[b'x'; 1000]);
        }
        t.push(b"\nthe last line\n");
        assert!(t.kept.len() <= 2 * KEPT_OUTPUT);
        assert_eq!(t.dropped + t.kept.len() as u64, 1_000_000 + 15);
        assert_eq!(t.last_line(), "the last line");
        let mut e = Tail::default();
        e.push(b"bad \x1b[2J terminal\n");
        assert!(!e.last_line().contains('\x1b'), "{}", e.last_line());
    }
}
