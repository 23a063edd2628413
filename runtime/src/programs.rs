//! The programs a world starts for its agents: the lean agent or `swarm agent` ([`AgentExe`]),
//! a user's program (`--agent-command`, [`AgentCommand`]) or a controller library
//! (`--controller`, [`ControllerLib`]), each for the MRVs its `[A..B=]` names.

use std::path::PathBuf;
use std::process::{Command, Stdio};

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

    /// The flag's value again, `[A..B=]CMD`, for a refusal that names it (a control character
    /// in it escaped: a line never hands a program's escape codes to the terminal).
    pub fn text(&self) -> String {
        let cmd = shlex::try_join(self.argv.iter().map(String::as_str)).unwrap_or_else(|_| self.argv.join(" "));
        crate::agent_output::printable(&with_ids(self.ids, &cmd)).into_owned()
    }

    /// Whether the program exists and is executable (a path, or a name found on `PATH`), so a
    /// typo is refused before any run starts.
    pub fn check_program(&self) -> Result<(), String> {
        use std::os::unix::fs::PermissionsExt;
        let program = &self.argv[0];
        let runnable =
            |p: &std::path::Path| p.metadata().is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0);
        let found = if program.contains('/') { runnable(std::path::Path::new(program)) } else { on_path(program) };
        if found {
            Ok(())
        } else {
            Err(format!("`{}`: no such executable program", crate::agent_output::printable(program)))
        }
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
            let expected = format!("{LEAN_AGENT} {}", base::build_info::build_string());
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

/// The MRVs `A..=B` a flag's `A..B=` names (`None`: every MRV).
type IdRange = Option<(u32, u32)>;

/// `[A..B=]REST` → the ids (`None`: every MRV) and REST; the error names the range.
fn split_ids(value: &str) -> Result<(IdRange, &str), String> {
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

    /// The flag's value again, for a refusal that names it (control characters escaped).
    pub fn text(&self) -> String {
        crate::agent_output::printable(&with_ids(self.ids, &self.path.display().to_string())).into_owned()
    }
}
