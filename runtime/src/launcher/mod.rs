//! Agent processes: spawned by the world as its children (`swarm run`), forked by a program's
//! fork server ([`fork_server`]), or started elsewhere (`swarm world`, `--remote-agents`) and
//! only watched.
//!
//! Children are the lean `mrv-agent --run R --id I` beside this executable (or `swarm agent`,
//! see [`AgentExe`]), in their own process group (a Ctrl-C in the terminal reaches only
//! the world, which stops them in order).
//! Every child gets `PR_SET_PDEATHSIG` (SIGTERM) before its program's first instruction, so it
//! gets SIGTERM the moment the world dies, even while it is still starting: our agents ask for
//! it first thing, and a user's program is started as `mrv-agent exec -- PROG …`, which asks
//! and then becomes the program. Nothing runs between fork and exec, so std uses
//! `posix_spawn`: forking a world that maps thousands of shared-memory segments took ~50 ms per
//! agent (measured at N = 600), and a Monte Carlo study's world grows with every run.
//!
//! One process may host several MRVs (`--agents-per-process K`): a group of consecutive MRVs
//! of the same program, started, ended and reaped together.
//!
//! Files: this one (the supervisor and what it is asked), `spawn.rs` (how a process is
//! started: a child of the world, or a fork of a server), `watch.rs` (reaping, signals, the
//! end, and the [`Supervisor`] the link drives), `bridge.rs`, `check.rs` (a `--controller` library checked, bounded), [`fork_server`].

mod bridge;
mod check;
mod end;
pub mod fork_server;
mod spawn;
mod watch;

use std::path::PathBuf;
use std::process::{Child, ExitStatus};

use ipc::Namespace;

pub use crate::agent_output::{Label, MAX_LINE, printable};
pub use crate::programs::{AGENT_EXE_ENV, AgentCommand, AgentExe, ControllerLib, LEAN_AGENT};
use bridge::Bridge;
pub use check::check_controller;
pub use end::{End, How};
use fork_server::ForkServer;

/// Set for every spawned agent: the pid of the world that started it, so the agent dies with
/// it (`swarm agent` sets `PR_SET_PDEATHSIG` and checks its parent).
pub const PARENT_ENV: &str = "MRV_WORLD_PID";

/// Set for a program of `--agent-command`: the run id and the MRV id it runs.
pub const RUN_ENV: &str = "MRV_RUN";
pub const ID_ENV: &str = "MRV_ID";
/// Set for a program that hosts several MRVs (`--agents-per-process`): `A..B`, beside
/// `MRV_ID` = A.
pub const IDS_ENV: &str = "MRV_IDS";

/// How one agent process is known to the world.
enum Proc {
    /// Not started yet.
    Unstarted,
    /// Waits for the answer of its program's fork server (by the program's index) to the offer.
    Waiting(usize),
    /// A child of this world.
    Child(Child),
    /// Asked of the fork server of program `server`; its pid not said yet.
    Forking(usize),
    /// Forked by the fork server of program `server`: that server's child `pid`.
    Forked { server: usize, pid: u32 },
    /// Started elsewhere; its pid is learnt from its hello.
    External(Option<u32>),
    /// On another host behind a bridge: no pid to probe or signal (the deadline detects it).
    Remote,
    /// Gone.
    Ended,
}

/// One agent process: the MRVs `first..=last` it hosts (one, or a group under
/// `--agents-per-process`), and how the world knows it.
struct Process {
    first: u32,
    last: u32,
    state: Proc,
}

impl Process {
    fn ids(&self) -> std::ops::RangeInclusive<u32> {
        self.first..=self.last
    }

    /// `agent 3`, or `agents 0..19` for a group.
    fn who(&self) -> String {
        if self.first == self.last {
            format!("agent {}", self.first)
        } else {
            format!("agents {}..{}", self.first, self.last)
        }
    }
}

/// A program's fork server: the offer, and once it took it, its process.
struct Server {
    conn: ForkServer,
    /// The process the offer was made to (its first MRV's), while the offer is open.
    candidate: usize,
    /// The server's process, once it took the offer (it is no agent then).
    child: Option<Child>,
    /// The version of the run's spec the server was last handed ([`AgentSupervisor::set_spec`]).
    spec_sent: u64,
}

/// Which program runs an MRV: what groups of `--agents-per-process` share.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Program {
    Builtin,
    /// The `--agent-command` of this index.
    Command(usize),
    /// The `--controller` of this index.
    Controller(usize),
}

/// Where an MRV's agent runs: the one answer the world, its supervisor and its summary read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentHome {
    /// A child of this world (`mrv-agent`, `swarm agent` or an `--agent-command`).
    Spawned,
    /// Started by hand on this host (`swarm world`, `--remote-agents` without `--listen`);
    /// its pid is learnt from its hello.
    External,
    /// On another host behind a Zenoh bridge (`--remote-agents … --listen`).
    Remote,
    /// Steered by a ROS 2 node (`--ros2-control`), served from the world process.
    Ros2,
}

impl AgentHome {
    /// The name `summary.json` gives it (`processes.agents[].program` and `ended`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Spawned => "spawned",
            Self::External => "external",
            Self::Remote => "remote",
            Self::Ros2 => "ros2",
        }
    }

    /// Its process is not on this host (no pid to probe or signal; the deadline detects it).
    pub fn is_elsewhere(self) -> bool {
        matches!(self, Self::Remote | Self::Ros2)
    }
}

/// Spawns and watches the agents of one run (or of a session of runs).
pub struct AgentSupervisor {
    /// The agent program and its leading arguments ([`AgentExe::program`]).
    exe: (PathBuf, Vec<&'static str>),
    run: String,
    wake: ipc::Wake,
    ns: Namespace,
    /// Per MRV: its process (an index into `processes`), once placed.
    of: Vec<Option<usize>>,
    processes: Vec<Process>,
    /// Where each MRV's agent runs, once [`Self::place`]d (parked MRVs have none).
    homes: Vec<Option<AgentHome>>,
    /// One world-side bridge per `--remote-agents` range with a `--listen` endpoint.
    bridges: Vec<Bridge>,
    /// `--agent-command`s, in the order given (the last that covers an id wins).
    commands: Vec<AgentCommand>,
    /// `--controller`s (the last that covers an id wins).
    controllers: Vec<ControllerLib>,
    /// Every descriptor the world holds is close-on-exec (see [`close_on_exec_all`]).
    fds_sealed: bool,
    /// Monte Carlo: every agent's output goes through the prefixer under this label.
    label: Option<Label>,
    /// `--agents-per-process`: MRVs of one program per process (1: a process each).
    per_process: u32,
    /// Offer each `--agent-command` program to be its agents' fork server.
    fork_servers: bool,
    /// Per `--agent-command` (by index): its fork server, once offered.
    servers: Vec<Option<Server>>,
    /// Ends of forked processes a server reported and nobody was told yet: `(process, how)`.
    unreported: Vec<(usize, End)>,
    /// The run's JSON spec for the fork servers, and its version (each run's is a new one).
    spec_json: (std::sync::Arc<[u8]>, u64),
}

/// Marks every open descriptor above stderr close-on-exec. iceoryx2 0.10 opens its port-tag
/// files without `O_CLOEXEC`, so every agent inherited the world's (3 per agent of the run:
/// at N = 256 each agent held 775 descriptors it never used, and spawning copied them all).
pub fn close_on_exec_all() {
    use nix::fcntl::{FcntlArg, FdFlag, fcntl};
    let Ok(dir) = std::fs::read_dir("/proc/self/fd") else { return };
    let fds: Vec<i32> = dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok()).filter(|&fd| fd > 2).collect();
    for fd in fds {
        // SAFETY: `fd` was listed as open by the kernel a moment ago; a descriptor that closed in
        // between makes fcntl fail with EBADF, which is ignored.
        let fd = unsafe { std::os::fd::BorrowedFd::borrow_raw(fd) };
        if let Ok(flags) = fcntl(fd, FcntlArg::F_GETFD) {
            let flags = FdFlag::from_bits_truncate(flags);
            if !flags.contains(FdFlag::FD_CLOEXEC) {
                let _ = fcntl(fd, FcntlArg::F_SETFD(flags | FdFlag::FD_CLOEXEC));
            }
        }
    }
}

/// `exit 0`, `signal 9`, …
pub fn describe(status: ExitStatus) -> String {
    How::of(status).to_string()
}

impl AgentSupervisor {
    pub fn new(ns: &Namespace, n: usize, wake: ipc::Wake, exe: AgentExe) -> std::io::Result<Self> {
        Ok(Self {
            exe: exe.program()?,
            run: ns.names().run().to_string(),
            wake,
            ns: ns.clone(),
            of: vec![None; n],
            processes: Vec::new(),
            homes: vec![None; n],
            bridges: Vec::new(),
            commands: Vec::new(),
            controllers: Vec::new(),
            fds_sealed: false,
            label: None,
            per_process: 1,
            fork_servers: true,
            servers: Vec::new(),
            unreported: Vec::new(),
            spec_json: (std::sync::Arc::from(&[][..]), 0),
        })
    }

    /// The JSON spec of the run under way: a fork server is handed it before its next fork, so
    /// that the forks need not wait for it on the spec service.
    pub fn set_spec(&mut self, spec_json: &[u8]) {
        self.spec_json = (std::sync::Arc::from(spec_json), self.spec_json.1 + 1);
    }

    /// Prefixes every agent's output with `label` (the run's condition and seed), our own
    /// agents' too, which otherwise write straight to the world's stderr.
    pub fn set_label(&mut self, label: Label) {
        self.label = Some(label);
    }

    /// Hosts up to `k` consecutive MRVs of one program in each process (set before placing).
    pub fn set_agents_per_process(&mut self, k: u32) {
        self.per_process = k.max(1);
    }

    /// Whether `--agent-command` programs are offered to be fork servers (on by default).
    pub fn set_fork_servers(&mut self, on: bool) {
        self.fork_servers = on;
    }

    /// Starts the world side of a Zenoh bridge for the remote agents `ids`, listening on
    /// `endpoint`; it is restarted if it ends before the run does. One per agents host.
    pub fn start_bridge(
        &mut self,
        ids: &[u32],
        endpoint: &str,
        config: Option<&std::path::Path>,
    ) -> std::io::Result<()> {
        let (a, b) = (ids.iter().min().copied().unwrap_or(0), ids.iter().max().copied().unwrap_or(0));
        let range = format!("{a}..{b}");
        let mut args: Vec<String> =
            ["bridge", "--run", &self.run, "--ids", &range, "--listen", endpoint].map(String::from).into();
        if let Some(c) = config {
            args.push("--zenoh-config".into());
            args.push(std::path::absolute(c)?.display().to_string());
        }
        let child = Bridge::spawn(&args)?;
        self.bridges.push(Bridge {
            ids: range,
            args,
            child: Some(child),
            started: std::time::Instant::now(),
            restarts: 0,
        });
        Ok(())
    }

    /// How often each bridge was restarted, in the order they were started.
    pub fn bridge_restarts(&self) -> Vec<u32> {
        self.bridges.iter().map(|b| b.restarts).collect()
    }

    /// Stops the bridges (after the agents have been told to stop).
    pub fn stop_bridge(&mut self) {
        for b in &mut self.bridges {
            b.stop();
        }
    }

    /// Puts MRV `id`'s agent where `home` says: a spawned one joins the process of the MRV
    /// before it when they share a program and that process has room (`--agents-per-process`);
    /// [`Self::start`] starts them.
    pub fn place(&mut self, id: u32, home: AgentHome) {
        self.homes[id as usize] = Some(home);
        let state = match home {
            AgentHome::Spawned => Proc::Unstarted,
            AgentHome::External => Proc::External(None),
            AgentHome::Remote | AgentHome::Ros2 => Proc::Remote,
        };
        if home == AgentHome::Spawned
            && let Some(k) = id.checked_sub(1).and_then(|prev| self.of[prev as usize])
            && self.homes[self.processes[k].first as usize] == Some(AgentHome::Spawned)
            && self.processes[k].last + 1 == id
            && self.processes[k].last + 1 - self.processes[k].first < self.per_process
            && self.program(self.processes[k].first) == self.program(id)
        {
            self.processes[k].last = id;
            self.of[id as usize] = Some(k);
            return;
        }
        self.processes.push(Process { first: id, last: id, state });
        self.of[id as usize] = Some(self.processes.len() - 1);
    }

    /// Starts every placed process that is not started yet.
    pub fn start(&mut self) -> std::io::Result<()> {
        for k in 0..self.processes.len() {
            if matches!(self.processes[k].state, Proc::Unstarted) {
                self.spawn_process(k)
                    .map_err(|e| std::io::Error::new(e.kind(), format!("spawning {}: {e}", self.processes[k].who())))?;
            }
        }
        Ok(())
    }

    /// Where MRV `id`'s agent runs (`None`: parked, or not placed yet).
    pub fn home(&self, id: u32) -> Option<AgentHome> {
        self.homes[id as usize]
    }

    /// The MRVs that share MRV `id`'s process (`id` alone but under `--agents-per-process`).
    pub fn group_of(&self, id: u32) -> std::ops::RangeInclusive<u32> {
        self.process_of(id).map_or(id..=id, |k| self.processes[k].ids())
    }

    fn process_of(&self, id: u32) -> Option<usize> {
        self.of.get(id as usize).copied().flatten()
    }

    /// Sets the `--agent-command`s that replace `swarm agent` for the ids they cover.
    pub fn set_commands(&mut self, commands: Vec<AgentCommand>) {
        self.servers = (0..commands.len()).map(|_| None).collect();
        self.commands = commands;
    }

    /// Sets the `--controller` libraries of the ids they cover.
    pub fn set_controllers(&mut self, controllers: Vec<ControllerLib>) {
        self.controllers = controllers;
    }

    /// The program of MRV `id`: an `--agent-command` wins (a `--controller` for the same MRV is
    /// refused before the run), then a `--controller`, else the built-in agent.
    fn program(&self, id: u32) -> Program {
        if let Some(i) = self.commands.iter().rposition(|c| c.covers(id)) {
            Program::Command(i)
        } else if let Some(i) = self.controllers.iter().rposition(|c| c.covers(id)) {
            Program::Controller(i)
        } else {
            Program::Builtin
        }
    }

    /// Whether an `--agent-command` runs MRV `id`.
    pub fn commands_cover(&self, id: u32) -> bool {
        matches!(self.program(id), Program::Command(_))
    }

    /// `mrv-agent` or `swarm agent`: what this supervisor spawns for agents without an
    /// `--agent-command`.
    pub fn agent_executable(&self) -> String {
        if self.exe.1.is_empty() { LEAN_AGENT.to_string() } else { "swarm agent".to_string() }
    }

    /// What runs agent `id`: the `--agent-command` text, `mrv-agent`, `swarm agent`, or the
    /// [`AgentHome`] of one this world did not spawn (`external`, `remote`, `ros2`).
    pub fn program_of(&self, id: u32) -> String {
        match self.home(id) {
            Some(home) if home != AgentHome::Spawned => home.name().into(),
            _ => match self.program(id) {
                Program::Command(i) => {
                    let c = &self.commands[i];
                    shlex::try_join(c.argv.iter().map(String::as_str)).unwrap_or_else(|_| c.argv.join(" "))
                }
                Program::Controller(i) => {
                    format!("{} --controller {}", self.agent_executable(), self.controllers[i].path.display())
                }
                Program::Builtin => self.agent_executable(),
            },
        }
    }

    /// Pid of agent `id`'s process, if known.
    pub fn pid(&self, id: u32) -> Option<u32> {
        match &self.processes[self.process_of(id)?].state {
            Proc::Child(c) => Some(c.id()),
            Proc::Forked { pid, .. } => Some(*pid),
            Proc::External(p) => *p,
            _ => None,
        }
    }
}

/// Raises the soft limit of open files to what `need` requires (the world holds about nine
/// descriptors per agent), up to the hard limit.
pub fn raise_nofile(need: u64) -> u64 {
    use nix::sys::resource::{Resource, getrlimit, setrlimit};
    match getrlimit(Resource::RLIMIT_NOFILE) {
        Ok((soft, hard)) if soft < need => {
            // Root may raise the hard limit too (up to fs.nr_open); others stop at it.
            if need > hard && setrlimit(Resource::RLIMIT_NOFILE, need, need).is_ok() {
                return need;
            }
            let want = need.min(hard);
            let _ = setrlimit(Resource::RLIMIT_NOFILE, want, hard);
            want
        }
        Ok((soft, _)) => soft,
        Err(_) => 0,
    }
}
