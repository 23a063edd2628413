//! Agent processes: spawned by the world as its children (`swarm run`), or started elsewhere
//! (`swarm world`, `--remote-agents`) and only watched.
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

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

use crate::process_link::Supervisor;
use ipc::Namespace;
use world::LinkError;
use world::faults::FaultAction;

/// Set for every spawned agent: the pid of the world that started it, so the agent dies with
/// it (`swarm agent` sets `PR_SET_PDEATHSIG` and checks its parent).
pub const PARENT_ENV: &str = "MRV_WORLD_PID";

/// Set for a program of `--agent-command`: the run id and the MRV id it runs.
pub const RUN_ENV: &str = "MRV_RUN";
pub const ID_ENV: &str = "MRV_ID";

/// `--agent-command [A..B=]CMD`: the program that runs MRVs `A..=B` (every MRV without a range).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AgentCommand {
    pub ids: Option<(u32, u32)>,
    /// CMD split like a shell (quotes, escapes), `{run}` and `{id}` still in place.
    pub argv: Vec<String>,
}

impl AgentCommand {
    /// Parses the flag's value; the error names what was expected.
    pub fn parse(value: &str) -> Result<Self, String> {
        let (ids, cmd) = split_ids(value)?;
        let mut argv =
            shlex::split(cmd).ok_or_else(|| format!("`{cmd}`: unbalanced quotes or a trailing backslash"))?;
        if argv.is_empty() {
            return Err("no program given (expected [A..B=]CMD, e.g. 20..39='python3 agent.py')".into());
        }
        // `mrv-agent --controller LIB` names the lean agent: the one of this build, beside
        // `swarm`, when none is on PATH (a checkout's target/release is seldom on it).
        if argv[0] == LEAN_AGENT
            && !on_path(LEAN_AGENT)
            && let Ok(me) = std::env::current_exe()
            && me.with_file_name(LEAN_AGENT).is_file()
        {
            argv[0] = me.with_file_name(LEAN_AGENT).display().to_string();
        }
        Ok(Self { ids, argv })
    }

    /// The flag's value again, `[A..B=]CMD`, for a refusal that names it.
    pub fn text(&self) -> String {
        let cmd = shlex::try_join(self.argv.iter().map(String::as_str)).unwrap_or_else(|_| self.argv.join(" "));
        with_ids(self.ids, &cmd)
    }

    /// Whether the program exists and is executable (a path, or a name found on `PATH`), so a
    /// typo is refused before any run starts.
    pub fn check_program(&self) -> Result<(), String> {
        use std::os::unix::fs::PermissionsExt;
        let program = &self.argv[0];
        let runnable =
            |p: &std::path::Path| p.metadata().is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0);
        let found = if program.contains('/') { runnable(std::path::Path::new(program)) } else { on_path(program) };
        if found { Ok(()) } else { Err(format!("`{program}`: no such executable program")) }
    }

    pub fn covers(&self, id: u32) -> bool {
        ids_cover(self.ids, id)
    }

    /// The command line for MRV `id` of run `run`.
    pub fn argv_for(&self, run: &str, id: u32) -> Vec<String> {
        self.argv.iter().map(|a| a.replace("{run}", run).replace("{id}", &id.to_string())).collect()
    }
}

/// Environment variable that chooses the executable of spawned agents: `lean` (the default)
/// or `swarm` (see [`AgentExe`]).
pub const AGENT_EXE_ENV: &str = "MRV_AGENT_EXE";

/// The lean agent executable's file name.
pub const LEAN_AGENT: &str = "mrv-agent";

/// Which executable a world spawns for its agents.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentExe {
    /// `mrv-agent` beside `swarm` when it is of this very build, else `swarm agent`.
    Lean,
    /// `swarm agent`.
    Swarm,
}

impl AgentExe {
    /// `$MRV_AGENT_EXE` (`swarm` or `lean`), [`AgentExe::Lean`] when unset or anything else.
    pub fn from_env() -> Self {
        if std::env::var(AGENT_EXE_ENV).is_ok_and(|v| v == "swarm") { Self::Swarm } else { Self::Lean }
    }

    /// The program and leading arguments of a spawned agent. The lean one is checked once per
    /// process with `mrv-agent --version`: a stale one left by an older build could run other
    /// code, so only one of this build is taken.
    pub fn program(self) -> std::io::Result<(PathBuf, Vec<&'static str>)> {
        static LEAN: std::sync::OnceLock<Option<PathBuf>> = std::sync::OnceLock::new();
        let me = std::env::current_exe()?;
        if self == Self::Swarm {
            return Ok((me, vec!["agent"]));
        }
        let lean = LEAN.get_or_init(|| {
            let path = me.with_file_name(LEAN_AGENT);
            let version = Command::new(&path).arg("--version").stdin(Stdio::null()).stderr(Stdio::null()).output();
            let expected = format!("{LEAN_AGENT} {}", crate::build_info::build_string());
            match version {
                Ok(o) if o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == expected => Some(path),
                Ok(o) => {
                    tracing::info!(
                        "agents run as `swarm agent`: {} is of another build ({}; `cargo build --release` rebuilds it)",
                        path.display(),
                        String::from_utf8_lossy(&o.stdout).trim()
                    );
                    None
                }
                Err(_) => {
                    tracing::info!(
                        "agents run as `swarm agent`: no {LEAN_AGENT} beside {} (`cargo build --release` builds it)",
                        me.display()
                    );
                    None
                }
            }
        });
        Ok(match lean {
            Some(p) => (p.clone(), Vec::new()),
            None => (me, vec!["agent"]),
        })
    }
}

/// How one agent's process is known to the world.
enum Proc {
    /// Not started (parked MRV, or not yet spawned).
    None,
    /// A child of this world.
    Child(Child),
    /// Started elsewhere; its pid is learnt from its hello.
    External(Option<u32>),
    /// On another host behind a bridge: no pid to probe or signal (the deadline detects it).
    Remote,
    /// Gone.
    Ended,
}

/// `[A..B=]REST` → the ids (`None`: every MRV) and REST; the error names the range.
fn split_ids(value: &str) -> Result<(Option<(u32, u32)>, &str), String> {
    match value.split_once('=') {
        Some((range, rest)) if !range.is_empty() && range.chars().all(|c| c.is_ascii_digit() || c == '.') => {
            let parse = |v: &str| v.parse::<u32>().map_err(|_| format!("`{range}`: expected A..B or an id"));
            let ids = match range.split_once("..") {
                Some((a, b)) => (parse(a)?, parse(b)?),
                None => (parse(range)?, parse(range)?),
            };
            if ids.1 < ids.0 {
                return Err(format!("`{range}`: the range is empty"));
            }
            Ok((Some(ids), rest))
        }
        _ => Ok((None, value)),
    }
}

/// Whether `ids` (`None`: every MRV) covers MRV `id`.
fn ids_cover(ids: Option<(u32, u32)>, id: u32) -> bool {
    ids.is_none_or(|(a, b)| (a..=b).contains(&id))
}

/// `[A..B=]REST` again, as [`split_ids`] read it.
fn with_ids(ids: Option<(u32, u32)>, rest: &str) -> String {
    match ids {
        Some((a, b)) if a == b => format!("{a}={rest}"),
        Some((a, b)) => format!("{a}..{b}={rest}"),
        None => rest.to_string(),
    }
}

/// Whether `program` is an executable file in a directory of `PATH`.
fn on_path(program: &str) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::env::var_os("PATH").is_some_and(|path| {
        std::env::split_paths(&path)
            .any(|d| d.join(program).metadata().is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0))
    })
}

/// `swarm run --controller [A..B=]LIB.so`: MRVs `A..=B` (every MRV without a range) run the
/// lean agent with the controller library LIB (`mrv-agent --controller LIB`), which speaks the
/// world's wake-up policy, the barrier included.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ControllerLib {
    pub ids: Option<(u32, u32)>,
    /// Absolute, so that the agents find it whatever their working directory.
    pub path: PathBuf,
}

impl ControllerLib {
    /// Parses the flag's value; the file must exist (its ABI is checked by
    /// [`crate::agent_process::check_controller`]).
    pub fn parse(value: &str) -> Result<Self, String> {
        let (ids, lib) = split_ids(value)?;
        if lib.is_empty() {
            return Err("no library given (expected [A..B=]LIB.so, e.g. 0..19=./libmine.so)".into());
        }
        let path = std::fs::canonicalize(lib).map_err(|e| e.to_string())?;
        Ok(Self { ids, path })
    }

    pub fn covers(&self, id: u32) -> bool {
        ids_cover(self.ids, id)
    }

    /// The flag's value again, for a refusal that names it.
    pub fn text(&self) -> String {
        with_ids(self.ids, &self.path.display().to_string())
    }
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

/// Spawns and watches the agents of one run.
pub struct AgentSupervisor {
    /// The agent program and its leading arguments ([`AgentExe::program`]).
    exe: (PathBuf, Vec<&'static str>),
    run: String,
    wake: ipc::Wake,
    ns: Namespace,
    procs: Vec<Proc>,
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

/// The world side of one Zenoh bridge: a child restarted when it ends unasked.
struct Bridge {
    /// The remote agents it carries, `A..B`, as its log lines name them.
    ids: String,
    args: Vec<String>,
    child: Option<Child>,
    started: Instant,
    restarts: u32,
}

impl Bridge {
    fn spawn(args: &[String]) -> std::io::Result<Child> {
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
    fn tend(&mut self) {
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

    fn stop(&mut self) {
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

/// Copies what agent `id` prints to this process's stderr, a line at a time, as `[agent I] …`
/// (on a small thread of its own, which ends with the agent's output).
fn prefix_lines(id: u32, reader: std::io::PipeReader) {
    use std::io::{BufRead, Write};
    let copy = move || {
        let mut r = std::io::BufReader::new(reader);
        let mut line = Vec::with_capacity(256);
        loop {
            line.clear();
            match r.read_until(b'\n', &mut line) {
                Ok(0) | Err(_) => return,
                Ok(_) => {
                    let text = String::from_utf8_lossy(&line);
                    let mut err = std::io::stderr().lock();
                    let _ = writeln!(err, "[agent {id}] {}", text.trim_end_matches(['\n', '\r']));
                }
            }
        }
    };
    if std::thread::Builder::new().name(format!("agent-{id}-stderr")).stack_size(64 * 1024).spawn(copy).is_err() {
        tracing::warn!("agent {id}: cannot start the thread that prefixes its output; it is lost");
    }
}

/// `exit 0`, `signal 9`, …
pub fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "ended".into(),
    }
}

impl AgentSupervisor {
    pub fn new(ns: &Namespace, n: usize, wake: ipc::Wake, exe: AgentExe) -> std::io::Result<Self> {
        Ok(Self {
            exe: exe.program()?,
            run: ns.names().run().to_string(),
            wake,
            ns: ns.clone(),
            procs: (0..n).map(|_| Proc::None).collect(),
            homes: vec![None; n],
            bridges: Vec::new(),
            commands: Vec::new(),
            controllers: Vec::new(),
            fds_sealed: false,
        })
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
        self.bridges.push(Bridge { ids: range, args, child: Some(child), started: Instant::now(), restarts: 0 });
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

    /// Puts MRV `id`'s agent where `home` says: spawns it, or waits for its hello.
    pub fn place(&mut self, id: u32, home: AgentHome) -> std::io::Result<()> {
        match home {
            AgentHome::Spawned => self.spawn(id)?,
            AgentHome::External => self.procs[id as usize] = Proc::External(None),
            AgentHome::Remote | AgentHome::Ros2 => self.procs[id as usize] = Proc::Remote,
        }
        self.homes[id as usize] = Some(home);
        Ok(())
    }

    /// Where MRV `id`'s agent runs (`None`: parked, or not placed yet).
    pub fn home(&self, id: u32) -> Option<AgentHome> {
        self.homes[id as usize]
    }

    /// Sets the `--agent-command`s that replace `swarm agent` for the ids they cover.
    pub fn set_commands(&mut self, commands: Vec<AgentCommand>) {
        self.commands = commands;
    }

    /// Sets the `--controller` libraries of the ids they cover.
    pub fn set_controllers(&mut self, controllers: Vec<ControllerLib>) {
        self.controllers = controllers;
    }

    /// The controller library of MRV `id`, if `--controller` names one (an `--agent-command`
    /// for the same MRV is refused before the run; `spawn` would take the command).
    fn controller_of(&self, id: u32) -> Option<&ControllerLib> {
        self.controllers.iter().rev().find(|c| c.covers(id))
    }

    /// Whether an `--agent-command` runs MRV `id`.
    pub fn commands_cover(&self, id: u32) -> bool {
        self.command_of(id).is_some()
    }

    /// The program of MRV `id`, if `--agent-command` names one.
    fn command_of(&self, id: u32) -> Option<&AgentCommand> {
        self.commands.iter().rev().find(|c| c.covers(id))
    }

    /// Spawns `mrv-agent --run R --id I` (or `swarm agent …`, see [`AgentExe`]; or the
    /// `--agent-command` for `id`) as a child.
    pub fn spawn(&mut self, id: u32) -> std::io::Result<()> {
        if !self.fds_sealed {
            close_on_exec_all();
            self.fds_sealed = true;
        }
        let users = self.command_of(id).map(|c| c.argv_for(&self.run, id));
        // What a user's program prints reaches the world's stderr line by line, each line
        // prefixed with `[agent I]`, so that forty agents' messages can be told apart. Our own
        // agents name themselves in every line, and write straight to the world's stderr, so
        // that their last words are seen even when the world was killed.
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
                    .env(ID_ENV, id.to_string())
                    .stdout(Stdio::from(writer.try_clone()?))
                    .stderr(Stdio::from(writer));
                pipe = Some(reader);
                cmd
            }
            None => {
                let mut cmd = Command::new(&self.exe.0);
                cmd.args(&self.exe.1)
                    .args(["--run", &self.run, "--id", &id.to_string(), "--wake", &self.wake.to_string()])
                    .stdout(Stdio::null())
                    .stderr(Stdio::inherit());
                if let Some(lib) = self.controller_of(id) {
                    cmd.arg("--controller").arg(&lib.path);
                    // A controller's printf is its author's debugging: it goes where the
                    // agent's own lines go, the world's stderr.
                    use std::os::fd::AsFd;
                    cmd.stdout(Stdio::from(std::io::stderr().as_fd().try_clone_to_owned()?));
                }
                cmd
            }
        };
        // Every program the world starts ends with it, from its first instruction on (a Python
        // agent's own prctl comes only after its imports): the kernel sends SIGTERM when the
        // thread that spawned it (the run's thread, which lives as long as the run) dies. Our
        // agents ask for it first thing; a user's program is started through `mrv-agent exec`.
        cmd.env(PARENT_ENV, std::process::id().to_string()).process_group(0).stdin(Stdio::null());
        let child = cmd.spawn().map_err(|e| match &users {
            Some(argv) => std::io::Error::new(e.kind(), format!("--agent-command `{}`: {e}", argv.join(" "))),
            None => e,
        })?;
        // The command (and with it this process's write ends) goes here: the reader sees the
        // end of the file when the agent ends.
        drop(cmd);
        if let Some(reader) = pipe {
            prefix_lines(id, reader);
        }
        self.procs[id as usize] = Proc::Child(child);
        Ok(())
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
            _ => match (self.command_of(id), self.controller_of(id)) {
                (Some(c), _) => shlex::try_join(c.argv.iter().map(String::as_str)).unwrap_or_else(|_| c.argv.join(" ")),
                (None, Some(lib)) => format!("{} --controller {}", self.agent_executable(), lib.path.display()),
                (None, None) => self.agent_executable(),
            },
        }
    }

    /// Pid of agent `id`, if known.
    pub fn pid(&self, id: u32) -> Option<u32> {
        match &self.procs[id as usize] {
            Proc::Child(c) => Some(c.id()),
            Proc::External(p) => *p,
            _ => None,
        }
    }

    /// SIGTERMs every child still running: after a failed or interrupted start nobody told the
    /// agents that have not joined to stop, and they would sit out the whole grace of
    /// [`Self::shutdown`] (2 s of `swarm bench`'s stop on Ctrl-C).
    pub fn terminate_all(&mut self) {
        for p in &mut self.procs {
            if let Proc::Child(c) = p
                && let Ok(None) = c.try_wait()
            {
                let _ = kill(Pid::from_raw(c.id() as i32), Signal::SIGTERM);
            }
        }
    }

    /// Waits up to `grace` for every child to exit, then SIGKILLs and reaps the rest. Returns
    /// how each ended.
    pub fn shutdown(&mut self, grace: Duration) -> Vec<(u32, String)> {
        let started = Instant::now();
        let mut out = Vec::new();
        loop {
            let mut running = 0;
            for (id, p) in self.procs.iter_mut().enumerate() {
                if let Proc::Child(c) = p {
                    match c.try_wait() {
                        Ok(Some(st)) => {
                            out.push((id as u32, describe(st)));
                            *p = Proc::Ended;
                        }
                        Ok(None) => running += 1,
                        Err(_) => *p = Proc::Ended,
                    }
                }
            }
            if running == 0 {
                break;
            }
            if started.elapsed() > grace {
                for (id, p) in self.procs.iter_mut().enumerate() {
                    if let Proc::Child(c) = p {
                        let _ = c.kill();
                        let how = c.wait().map(describe).unwrap_or_else(|_| "lost".into());
                        out.push((id as u32, format!("{how} (killed at shutdown)")));
                        *p = Proc::Ended;
                    }
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        out
    }

    /// Signals agent `id`'s process, only if this world spawned it: the pid an agent reports in
    /// its hello is a claim, and a claim is never the target of a signal (a hostile hello could
    /// name the world, another process, or -1).
    fn signal(&self, id: u32, sig: Signal) -> Result<(), LinkError> {
        match &self.procs[id as usize] {
            Proc::Child(c) => {
                let pid = c.id();
                kill(Pid::from_raw(pid as i32), sig)
                    .map_err(|e| LinkError::Agents(format!("{sig} to agent {id} (pid {pid}): {e}")))
            }
            Proc::Remote => {
                Err(LinkError::Agents(format!("agent {id} is on another host: its faults are planned there")))
            }
            Proc::External(_) => Err(LinkError::Agents(format!(
                "agent {id} was started elsewhere: the world signals only the processes it spawned"
            ))),
            Proc::None | Proc::Ended => Err(LinkError::Agents(format!("agent {id} has no process of this world"))),
        }
    }
}

impl Supervisor for AgentSupervisor {
    fn tend(&mut self) {
        for b in &mut self.bridges {
            b.tend();
        }
    }

    fn is_remote(&self, id: u32) -> bool {
        matches!(self.procs[id as usize], Proc::Remote)
    }

    fn refusal_is_real(&mut self) -> bool {
        self.ns.live_node_names().iter().any(|n| n.starts_with("refused-"))
    }

    fn reap(&mut self, out: &mut Vec<(u32, String)>) {
        for (id, p) in self.procs.iter_mut().enumerate() {
            if let Proc::Child(c) = p
                && let Ok(Some(st)) = c.try_wait()
            {
                out.push((id as u32, describe(st)));
                *p = Proc::Ended;
            }
        }
    }

    fn probe(&mut self, id: u32) -> Option<bool> {
        match &self.procs[id as usize] {
            Proc::External(Some(pid)) => {
                let gone = matches!(kill(Pid::from_raw(*pid as i32), None), Err(nix::errno::Errno::ESRCH));
                if gone {
                    // iceoryx2's dead-node detection frees what the dead agent held (its one
                    // command publisher), so that it can join again.
                    self.ns.cleanup_dead_nodes();
                    self.procs[id as usize] = Proc::Ended;
                }
                Some(!gone)
            }
            _ => None,
        }
    }

    fn apply(&mut self, id: u32, action: FaultAction) -> Result<Option<Duration>, LinkError> {
        if matches!(self.procs[id as usize], Proc::Remote) {
            // The link sent the order down the agent's own channel; its host carries it out.
            return Ok(None);
        }
        match action {
            FaultAction::Kill => {
                let t = Instant::now();
                self.signal(id, Signal::SIGKILL)?;
                if let Proc::Child(c) = &mut self.procs[id as usize] {
                    let _ = c.wait();
                }
                self.procs[id as usize] = Proc::Ended;
                Ok(Some(t.elapsed()))
            }
            FaultAction::Stop => self.signal(id, Signal::SIGSTOP).map(|_| None),
            FaultAction::Continue => self.signal(id, Signal::SIGCONT).map(|_| None),
            FaultAction::Restart => {
                if matches!(self.procs[id as usize], Proc::External(_)) {
                    return Err(LinkError::Agents(format!("agent {id} was started elsewhere: restart it there")));
                }
                self.ns.cleanup_dead_nodes();
                // Descriptors opened since the first spawn (connections of joined agents).
                self.fds_sealed = false;
                self.spawn(id).map_err(|e| LinkError::Agents(format!("respawning agent {id}: {e}")))?;
                Ok(None)
            }
        }
    }

    fn detector(&self) -> &'static str {
        "waitpid"
    }

    fn hello(&mut self, id: u32, pid: u32) {
        if let Proc::External(p) = &mut self.procs[id as usize] {
            *p = Some(pid);
        }
    }

    fn owner_pid(&self, id: u32) -> Option<u32> {
        self.pid(id)
    }

    fn agent_with_pid(&self, pid: u32) -> Option<u32> {
        (0..self.procs.len() as u32).find(|&id| self.pid(id) == Some(pid))
    }

    fn kill_intruder(&mut self, id: u32, pid: u32) -> bool {
        let Proc::Child(c) = &mut self.procs[id as usize] else { return false };
        // The process that opened the port may be a child of the agent's own.
        if pid != c.id() {
            let _ = kill(Pid::from_raw(pid as i32), Signal::SIGKILL);
        }
        let _ = c.kill();
        let _ = c.wait();
        self.procs[id as usize] = Proc::Ended;
        true
    }
}

impl Drop for AgentSupervisor {
    fn drop(&mut self) {
        // Never leave a child behind, whatever path led here.
        for b in &mut self.bridges {
            if let Some(c) = &mut b.child {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        for p in &mut self.procs {
            if let Proc::Child(c) = p {
                let _ = c.kill();
                let _ = c.wait();
            }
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
