//! A fork server: the first process of an `--agent-command` program offered to fork the
//! program's agents from itself, so that what the program imports (an interpreter, the kit,
//! iceoryx2's bindings, numpy) is loaded once, not once per agent. The Python kit accepts
//! (`mrv_agent.kit._serve_forks`); any other program ignores the offer and is one agent, as
//! without it, and the world starts the rest one by one.
//!
//! The offer: the program's stdin is one end of a Unix stream socket and `MRV_FORK_SERVER=1`
//! is set. The conversation, one line each way (docs/processes.md, "Fork servers"):
//!
//! - server → world `fork-server PID`: ready, and no agent itself;
//! - world → server `spec LEN` and LEN bytes: the run's JSON spec (`mrv/R/spec.json`), once per
//!   run before its forks, so that no fork waits for it on the spec service;
//! - world → server `fork A B` with one descriptor (`SCM_RIGHTS`): fork the process of MRVs
//!   `A..=B`, its stdout and stderr that descriptor;
//! - server → world `forked A PID` (or `failed A WHY`);
//! - server → world `exited PID HOW` (`exit 0`, `signal 9`) for each forked agent that ends.
//!
//! A forked agent is the server's child, not the world's: the world signals it by the pid the
//! server gave, only after checking that the pid is the server's own child, and learns of its
//! end from the server (or, the server gone, from the process being gone).

use std::io::{ErrorKind, Read};
use std::os::fd::{AsRawFd, BorrowedFd};
use std::os::unix::net::UnixStream;

/// Set for the process offered to be a fork server.
pub const FORK_ENV: &str = "MRV_FORK_SERVER";

/// The longest line the world reads from a server; a longer one is not the protocol.
const MAX_LINE: usize = 512;

/// What a fork server said.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Said {
    /// `fork-server PID`: it took the offer.
    Ready { pid: u32 },
    /// `forked A PID`: the process of the MRVs from `A` is `PID`.
    Forked { first: u32, pid: u32 },
    /// `failed A WHY`: it could not fork them.
    Failed { first: u32, why: String },
    /// `exited PID HOW`: a forked agent ended.
    Exited { pid: u32, how: String },
}

/// One line of a server, or `None` when it is not the protocol (it is then ignored).
pub fn parse_line(line: &str) -> Option<Said> {
    let mut words = line.split_whitespace();
    let verb = words.next()?;
    let number = |w: Option<&str>| w.and_then(|w| w.parse::<u32>().ok());
    let rest = |words: std::str::SplitWhitespace<'_>| words.collect::<Vec<_>>().join(" ");
    match verb {
        "fork-server" => Some(Said::Ready { pid: number(words.next())? }),
        "forked" => Some(Said::Forked { first: number(words.next())?, pid: number(words.next())? }),
        "failed" => Some(Said::Failed { first: number(words.next())?, why: rest(words) }),
        "exited" => {
            let pid = number(words.next())?;
            let how = rest(words);
            (!how.is_empty()).then_some(Said::Exited { pid, how })
        }
        _ => None,
    }
}

/// Where a program's fork server stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offer {
    /// Offered; neither an answer nor a hello yet.
    Open,
    /// A fork server: the agents are forked from it.
    Taken,
    /// The program is an agent like any other (it said hello, or it ended, or spoke nonsense).
    Declined,
}

/// The world's end of one fork server's socket.
pub struct ForkServer {
    sock: UnixStream,
    buf: Vec<u8>,
    pub offer: Offer,
    /// The server's process (the program's first), a child of the world.
    pub pid: u32,
}

impl ForkServer {
    /// The socket of a new offer: the world's end, and the end that becomes the program's
    /// stdin.
    pub fn socket_pair() -> std::io::Result<(UnixStream, UnixStream)> {
        let (world, program) = UnixStream::pair()?;
        world.set_nonblocking(true)?;
        Ok((world, program))
    }

    /// The world's end of the offer made to process `pid`.
    pub fn new(sock: UnixStream, pid: u32) -> Self {
        Self { sock, buf: Vec::new(), offer: Offer::Open, pid }
    }

    /// What the server said since the last call (nothing blocks). A server that closed its
    /// socket, or that sends a line longer than the protocol's, is declined.
    pub fn poll(&mut self, out: &mut Vec<Said>) {
        let mut chunk = [0u8; 1024];
        loop {
            match self.sock.read(&mut chunk) {
                Ok(0) => {
                    self.close();
                    break;
                }
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => {
                    self.close();
                    break;
                }
            }
        }
        while let Some(at) = self.buf.iter().position(|&b| b == b'\n') {
            let line: Vec<u8> = self.buf.drain(..=at).collect();
            if let Some(said) = std::str::from_utf8(&line).ok().and_then(parse_line) {
                if let Said::Ready { .. } = said
                    && self.offer == Offer::Open
                {
                    self.offer = Offer::Taken;
                }
                out.push(said);
            }
        }
        if self.buf.len() > MAX_LINE {
            tracing::warn!(
                "fork server (pid {}): a line of more than {MAX_LINE} bytes is not the protocol; its agents are started one by one",
                self.pid
            );
            self.buf.clear();
            self.close();
        }
    }

    /// Asks for the process of MRVs `first..=last`, with `output` as its stdout and stderr.
    pub fn fork(&mut self, first: u32, last: u32, output: BorrowedFd<'_>) -> std::io::Result<()> {
        use nix::sys::socket::{ControlMessage, MsgFlags, sendmsg};
        let line = format!("fork {first} {last}\n");
        let fds = [output.as_raw_fd()];
        let cmsg = [ControlMessage::ScmRights(&fds)];
        let iov = [std::io::IoSlice::new(line.as_bytes())];
        let sent = sendmsg::<()>(self.sock.as_raw_fd(), &iov, &cmsg, MsgFlags::MSG_NOSIGNAL, None)
            .map_err(std::io::Error::from)?;
        if sent != line.len() {
            return Err(std::io::Error::other(format!("fork request cut short ({sent} of {} bytes)", line.len())));
        }
        Ok(())
    }

    /// Hands the server the run's JSON spec, which its forks take as theirs. The write blocks
    /// (a server reads as it goes) for at most 2 s: a server that does not read is given up.
    pub fn send_spec(&mut self, spec_json: &[u8]) -> std::io::Result<()> {
        use std::io::Write;
        self.sock.set_nonblocking(false)?;
        self.sock.set_write_timeout(Some(std::time::Duration::from_secs(2)))?;
        let sent = (&self.sock)
            .write_all(format!("spec {}\n", spec_json.len()).as_bytes())
            .and_then(|()| (&self.sock).write_all(spec_json));
        self.sock.set_nonblocking(true)?;
        sent
    }

    /// The world is done with the server: its socket closes, and it ends.
    pub fn close(&mut self) {
        if self.offer == Offer::Open {
            self.offer = Offer::Declined;
        }
        let _ = self.sock.shutdown(std::net::Shutdown::Both);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_servers_lines_are_read_and_nonsense_is_not() {
        assert_eq!(parse_line("fork-server 42\n"), Some(Said::Ready { pid: 42 }));
        assert_eq!(parse_line("forked 3 977"), Some(Said::Forked { first: 3, pid: 977 }));
        assert_eq!(parse_line("failed 3 out of memory"), Some(Said::Failed { first: 3, why: "out of memory".into() }));
        assert_eq!(parse_line("exited 977 signal 9"), Some(Said::Exited { pid: 977, how: "signal 9".into() }));
        for bad in ["", "fork-server", "forked x 1", "exited 9", "hello 1 2", "forked 1 -2", "fork-server 99999999999"]
        {
            assert_eq!(parse_line(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn a_server_is_ready_once_it_says_so_and_declined_when_it_hangs_up() {
        let (world, mut program) = ForkServer::socket_pair().expect("pair");
        let mut s = ForkServer::new(world, 1);
        let mut said = Vec::new();
        s.poll(&mut said);
        assert!(said.is_empty() && s.offer == Offer::Open);
        use std::io::Write;
        program.write_all(b"fork-ser").unwrap();
        s.poll(&mut said);
        assert!(said.is_empty(), "half a line is not read");
        program.write_all(b"ver 7\nexited 8 exit 0\n").unwrap();
        s.poll(&mut said);
        assert_eq!(said, vec![Said::Ready { pid: 7 }, Said::Exited { pid: 8, how: "exit 0".into() }]);
        assert_eq!(s.offer, Offer::Taken);
        let (w2, mut p2) = ForkServer::socket_pair().expect("pair");
        let mut t = ForkServer::new(w2, 2);
        p2.write_all(&[b'x'; 2 * MAX_LINE]).unwrap();
        t.poll(&mut said);
        assert_eq!(t.offer, Offer::Declined, "a line past the bound declines the offer");
        drop(program);
        s.poll(&mut said);
        assert_eq!(s.offer, Offer::Taken, "a server that took the offer stays one when it hangs up");
    }
}
