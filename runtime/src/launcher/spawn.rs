//! How an agent process starts: a child of the world (the lean agent, `swarm agent`, or a
//! user's program through `mrv-agent exec`), or a fork of its program's fork server.

use std::os::fd::AsFd;
use std::os::unix::net::UnixStream;
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};

use super::fork_server::{FORK_ENV, ForkServer, Offer};
use super::{AgentSupervisor, ID_ENV, IDS_ENV, PARENT_ENV, Proc, Program, RUN_ENV, Server, close_on_exec_all};
use crate::agent_output::prefix_lines;

impl AgentSupervisor {
    /// Starts MRV `id`'s process anew (its whole group under `--agents-per-process`): the
    /// first start, or a restart.
    pub fn spawn(&mut self, id: u32) -> std::io::Result<()> {
        match self.process_of(id) {
            Some(k) => self.spawn_process(k),
            None => Err(std::io::Error::other(format!("agent {id} was never placed"))),
        }
    }

    /// Starts process `k`: a user's program is forked from its fork server once the server
    /// took the offer, waits while the offer is open, and is offered it when there is no
    /// server yet; every other program is a child of the world.
    pub(super) fn spawn_process(&mut self, k: usize) -> std::io::Result<()> {
        if !self.fds_sealed {
            close_on_exec_all();
            self.fds_sealed = true;
        }
        let first = self.processes[k].first;
        let Program::Command(ci) = self.program(first) else {
            let child = self.spawn_child(k, None)?;
            self.processes[k].state = Proc::Child(child);
            return Ok(());
        };
        let offer = match &self.servers[ci] {
            Some(s) if s.conn.offer == Offer::Taken && s.child.is_some() => return self.ask_fork(k, ci),
            Some(s) if s.conn.offer == Offer::Open => {
                self.processes[k].state = Proc::Waiting(ci);
                return Ok(());
            }
            Some(_) => None,
            None if self.fork_servers => Some(ForkServer::socket_pair()?),
            None => None,
        };
        let (world_end, program_end) = match offer {
            Some((w, p)) => (Some(w), Some(p)),
            None => (None, None),
        };
        let child = self.spawn_child(k, program_end)?;
        if let Some(sock) = world_end {
            self.servers[ci] =
                Some(Server { conn: ForkServer::new(sock, child.id()), candidate: k, child: None, spec_sent: 0 });
        }
        self.processes[k].state = Proc::Child(child);
        Ok(())
    }

    /// Asks the fork server of program `ci` for process `k`, its output through a pipe of its
    /// own; a server that cannot be asked is given up, and `k` starts as a child.
    pub(super) fn ask_fork(&mut self, k: usize, ci: usize) -> std::io::Result<()> {
        let (first, last) = (self.processes[k].first, self.processes[k].last);
        let (reader, writer) = std::io::pipe()?;
        let (spec, version) = (self.spec_json.0.clone(), self.spec_json.1);
        let asked = match self.servers[ci].as_mut() {
            Some(s) => {
                let handed = if s.spec_sent != version && !spec.is_empty() {
                    s.spec_sent = version;
                    s.conn.send_spec(&spec)
                } else {
                    Ok(())
                };
                handed.and_then(|()| s.conn.fork(first, last, writer.as_fd()))
            }
            None => Err(std::io::Error::other("no fork server")),
        };
        drop(writer);
        match asked {
            Ok(()) => {
                prefix_lines(self.processes[k].who(), reader, self.label.clone());
                self.processes[k].state = Proc::Forking(ci);
                Ok(())
            }
            Err(e) => {
                tracing::warn!(
                    "{}: the fork server of `{}` cannot be asked ({e}); starting its agents one by one",
                    self.processes[k].who(),
                    self.commands[ci].text()
                );
                self.drop_server(ci);
                let child = self.spawn_child(k, None)?;
                self.processes[k].state = Proc::Child(child);
                Ok(())
            }
        }
    }

    /// The fork server of program `ci` is done with: its socket closed, its process ended.
    pub(super) fn drop_server(&mut self, ci: usize) {
        if let Some(mut s) = self.servers[ci].take() {
            s.conn.close();
            if let Some(mut c) = s.child.take() {
                let _ = c.kill();
                let _ = c.wait();
                // Its forks and what they forked are in its group.
                super::watch::sweep_group(c.id());
            }
        }
    }

    /// Spawns process `k` as a child of the world: `mrv-agent --run R --id I` (`--ids A..B`
    /// for a group; or `swarm agent …`, see [`super::AgentExe`]), or the `--agent-command` of
    /// its MRVs. `offer`: the program's end of a fork server's socket, as its stdin.
    fn spawn_child(&mut self, k: usize, offer: Option<UnixStream>) -> std::io::Result<Child> {
        let (first, last) = (self.processes[k].first, self.processes[k].last);
        let program = self.program(first);
        let users = match program {
            Program::Command(i) => Some(self.commands[i].argv_for(&self.run, first)),
            _ => None,
        };
        // What a user's program prints reaches the world's stderr line by line, each line
        // prefixed with `[agent I]`, so that forty agents' messages can be told apart. Our own
        // agents name themselves in every line, and write straight to the world's stderr, so
        // that their last words are seen even when the world was killed (under Monte Carlo's
        // label they go through the prefixer too).
        let mut pipe = None;
        let mut cmd = match &users {
            Some(argv) => {
                let (reader, writer) = std::io::pipe()?;
                let mut cmd = if self.exe.1.is_empty() {
                    // Through the lean agent's `exec`, which asks for SIGTERM at the world's
                    // death and becomes the program (see `src/bin/mrv-agent.rs`).
                    let mut c = Command::new(&self.exe.0);
                    c.args(["exec", "--"]).args(argv);
                    c
                } else {
                    let mut c = Command::new(&argv[0]);
                    c.args(&argv[1..]);
                    // No lean agent: the request is made between fork and exec (a fork costs
                    // more than a `posix_spawn` in a world that has mapped a lot).
                    // SAFETY: between fork and exec the child runs only prctl(2), a plain
                    // system call that allocates nothing and takes no lock.
                    unsafe {
                        c.pre_exec(|| {
                            nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM)
                                .map_err(std::io::Error::from)
                        });
                    }
                    c
                };
                cmd.env(RUN_ENV, &self.run)
                    .env(ID_ENV, first.to_string())
                    .stdout(Stdio::from(writer.try_clone()?))
                    .stderr(Stdio::from(writer));
                if last > first {
                    cmd.env(IDS_ENV, format!("{first}..{last}"));
                }
                pipe = Some(reader);
                cmd
            }
            None => {
                let mut cmd = Command::new(&self.exe.0);
                cmd.args(&self.exe.1).args(["--run", &self.run]);
                if last > first {
                    cmd.args(["--ids", &format!("{first}..{last}")]);
                } else {
                    cmd.args(["--id", &first.to_string()]);
                }
                cmd.args(["--wake", &self.wake.to_string()]).stdout(Stdio::null()).stderr(Stdio::inherit());
                if let Program::Controller(i) = program {
                    cmd.arg("--controller").arg(&self.controllers[i].path);
                    // A controller's printf is its author's debugging: it goes where the
                    // agent's own lines go, the world's stderr.
                    cmd.stdout(Stdio::from(std::io::stderr().as_fd().try_clone_to_owned()?));
                }
                if self.label.is_some() {
                    let (reader, writer) = std::io::pipe()?;
                    if matches!(program, Program::Controller(_)) {
                        cmd.stdout(Stdio::from(writer.try_clone()?));
                    }
                    cmd.stderr(Stdio::from(writer));
                    pipe = Some(reader);
                }
                cmd
            }
        };
        // Every program the world starts ends with it, from its first instruction on (a Python
        // agent's own prctl comes only after its imports): the kernel sends SIGTERM when the
        // thread that spawned it (the run's thread, which lives as long as the run) dies. Our
        // agents ask for it first thing; a user's program is started through `mrv-agent exec`.
        cmd.env(PARENT_ENV, std::process::id().to_string()).process_group(0);
        match offer {
            Some(sock) => {
                cmd.env(FORK_ENV, "1").stdin(Stdio::from(std::os::fd::OwnedFd::from(sock)));
            }
            None => {
                cmd.stdin(Stdio::null());
            }
        }
        let child = cmd.spawn().map_err(|e| match &users {
            Some(argv) => std::io::Error::new(e.kind(), format!("--agent-command `{}`: {e}", argv.join(" "))),
            None => e,
        })?;
        // The command (and with it this process's write ends) goes here: the reader sees the
        // end of the file when the agent ends.
        drop(cmd);
        if let Some(reader) = pipe {
            prefix_lines(self.processes[k].who(), reader, self.label.clone());
        }
        Ok(child)
    }
}
