//! How the world runs: [`WorldOptions`], and every refusal of options that do not go together.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;

use base::errors::bad_input;
use ipc::Wake;
use model::{InitialConditions, Scenario};
use runtime::launcher::{AgentCommand, AgentHome};
use world::FaultPlan;
use world::faults::PlannedFault;

/// How the world runs.
#[derive(Debug, Clone)]
pub struct WorldOptions {
    pub run_id: String,
    pub deadline: Duration,
    pub realtime: Option<f64>,
    pub wake: Wake,
    pub profile: bool,
    pub join_timeout: Duration,
    /// Spawn the agents (`swarm run`) or wait for agents started elsewhere (`swarm world`).
    pub spawn: bool,
    /// Ids that are started elsewhere even when spawning.
    pub remote: Vec<u32>,
    /// Remote ids on other hosts: one Zenoh bridge per host, each listening on its endpoint.
    pub bridges: Vec<BridgeSpec>,
    /// The bridges' Zenoh configuration file.
    pub zenoh_config: Option<std::path::PathBuf>,
    /// How many runs follow this one under the same run id (see [`RunSpec::runs_after`]).
    pub runs_after: u32,
    /// `--agent-command`: programs that replace `swarm agent` for some or all ids.
    pub agent_commands: Vec<AgentCommand>,
    /// `--controller`: controller libraries the lean agent runs for some or all ids.
    pub controllers: Vec<runtime::launcher::ControllerLib>,
    /// `--foxglove` and `output.mcap`.
    pub foxglove: live::FoxgloveRequest,
    /// `--ros2`: the node the run is published on.
    pub ros2: live::Ros2Request,
    /// `--ros2-control`: MRVs served from this process for a ROS 2 controller.
    pub ros2_control: Vec<u32>,
    /// The executable of spawned agents (`$MRV_AGENT_EXE` unless set).
    pub agent_exe: runtime::launcher::AgentExe,
    pub quiet: bool,
    /// Say each agent event on stderr as it happens (warnings: shown under `-q` too).
    pub announce: bool,
    /// The `swarm run` arguments and working directory, written into a real-time run's
    /// `schedule.bin` for `swarm replay` (empty when the run was not started from the CLI).
    pub invocation: (Vec<String>, PathBuf),
    /// `swarm replay`: run lockstep under the recorded schedule of this run.
    pub replay: Option<crate::replay::ReplayRequest>,
    /// A [`super::Session`] of several runs keeps the agents that ended a run cleanly for the
    /// next (Monte Carlo's warm agents); false: every run ends its agents (`swarm run`, `--cold`).
    pub warm: bool,
    /// Monte Carlo: every agent's lines on stderr are prefixed with this (the run's condition
    /// and seed), our own agents' too.
    pub label: Option<runtime::launcher::Label>,
    /// `--agents-per-process K`: one process hosts up to K consecutive MRVs of one program,
    /// each with its own ports, state and step (1: a process each).
    pub agents_per_process: u32,
    /// Offer each `--agent-command` program to be its agents' fork server (`--no-fork-server`:
    /// false).
    pub fork_servers: bool,
}

/// One agents host: the remote agents behind one bridge, and the endpoint it listens on.
#[derive(Debug, Clone, PartialEq)]
pub struct BridgeSpec {
    pub ids: Vec<u32>,
    pub listen: String,
}

/// The longest and shortest wall-clock tick `--realtime` accepts: a period beyond an hour is a
/// typo (`1e-9` for `1e9`), and below a microsecond no process could answer.
pub const REALTIME_MAX_PERIOD_S: f64 = 3600.0;
pub const REALTIME_MIN_PERIOD_S: f64 = 1e-6;

/// `--realtime 1e308` as a line says it: the flag's number short.
fn flag_text(flag: &str) -> String {
    match flag.rsplit_once(' ') {
        Some((name, v)) => format!("{name} {}", model::text::shorten(v)),
        None => flag.to_string(),
    }
}

/// Refuses a `--realtime` speed-up that is not a number > 0 or whose tick period (`dt / S`)
/// would be longer than an hour or shorter than a microsecond for a run of step `dt`.
pub fn check_realtime(flag: &str, speedup: f64, dt: f64) -> Result<()> {
    if !(speedup.is_finite() && speedup > 0.0) {
        return Err(bad_input(format!("{}: expected a speed-up > 0", flag_text(flag))));
    }
    let period = dt / speedup;
    if !(REALTIME_MIN_PERIOD_S..=REALTIME_MAX_PERIOD_S).contains(&period) {
        return Err(bad_input(format!(
            "{}: a tick of dt = {} s would take {period:.3e} s of wall time; expected a speed-up from {:.3e} (one tick an hour) to {:.3e} (one tick a microsecond)",
            flag_text(flag),
            model::text::number(dt),
            dt / REALTIME_MAX_PERIOD_S,
            dt / REALTIME_MIN_PERIOD_S
        )));
    }
    Ok(())
}

impl WorldOptions {
    /// How the ticks of a run under these options are driven: real time, a replay (lockstep
    /// under a recorded schedule), or lockstep. Decided here alone.
    pub fn engine(&self) -> world::Engine {
        match (self.realtime.is_some(), self.replay.is_some()) {
            (true, _) => world::Engine::Realtime,
            (false, true) => world::Engine::Replay,
            (false, false) => world::Engine::Lockstep,
        }
    }

    /// Where MRV `id`'s agent runs under these options.
    pub fn home(&self, id: u32) -> AgentHome {
        if self.ros2_control.contains(&id) {
            AgentHome::Ros2
        } else if self.bridges.iter().any(|b| b.ids.contains(&id)) {
            AgentHome::Remote
        } else if !self.spawn || self.remote.contains(&id) {
            AgentHome::External
        } else {
            AgentHome::Spawned
        }
    }

    /// Whether agent `id` is not a process of this host: on another host behind one of the
    /// bridges, or steered by a ROS 2 node (`--ros2-control`).
    pub fn bridged(&self, id: u32) -> bool {
        self.home(id).is_elsewhere()
    }

    /// Every refusal of options that do not go together, for run `s` (its MRVs `ic`, its
    /// fault `plan`): what each flag alone accepts is the command line's to check.
    /// `flag_of` names where a planned fault came from, for the refusal that names it.
    pub fn validate(
        &self,
        s: &Scenario,
        ic: &InitialConditions,
        plan: &FaultPlan,
        flag_of: impl Fn(&PlannedFault) -> String,
    ) -> Result<()> {
        if let Some(r) = self.realtime {
            check_realtime(&format!("--realtime {r}"), r, s.dt)?;
        }
        self.validate_ids(ic)?;
        self.validate_faults(plan, flag_of)?;
        self.validate_agent_commands(ic)?;
        self.validate_controllers(ic)?;
        self.validate_wake()?;
        self.validate_messages(s)?;
        if self.zenoh_config.is_some() && self.bridges.is_empty() {
            return Err(bad_input("--zenoh-config: only with --listen (it configures the bridge)"));
        }
        if !self.bridges.is_empty() && !cfg!(feature = "zenoh") {
            return Err(bad_input(
                "--listen: this swarm was built without the `zenoh` feature (cargo build --release --features zenoh)",
            ));
        }
        Ok(())
    }

    /// Messages (`comms`) reach agents on this machine only: a ROS 2 Twist has no payload, and
    /// the Zenoh bridge carries samples and commands, not inboxes.
    fn validate_messages(&self, s: &Scenario) -> Result<()> {
        if !s.messages_on() {
            return Ok(());
        }
        let m = s.comms.message_bytes;
        if let Some(id) = self.ros2_control.first() {
            return Err(bad_input(format!(
                "--ros2-control: MRV {id} would be steered by a ROS 2 Twist, which carries no message, and comms.message_bytes = {m}: run messages with agents of this machine (set comms.message_bytes = 0 to use --ros2-control)"
            )));
        }
        if let Some(id) = self.bridges.iter().flat_map(|b| &b.ids).next() {
            return Err(bad_input(format!(
                "--listen: agent {id} would run behind the Zenoh bridge, which does not carry messages, and comms.message_bytes = {m}: run messages with agents of this machine (or set comms.message_bytes = 0)"
            )));
        }
        Ok(())
    }

    /// `--ros2-control` and `--remote-agents` name MRVs of the run that have an agent.
    fn validate_ids(&self, ic: &InitialConditions) -> Result<()> {
        let n = ic.mrvs.len();
        if let Some(&bad) = self.ros2_control.iter().find(|&&id| id as usize >= n) {
            return Err(bad_input(format!("--ros2-control: MRV {bad} does not exist (MRVs 0..{})", n - 1)));
        }
        if let Some(&bad) = self.ros2_control.iter().find(|&&id| ic.mrvs[id as usize].parked) {
            return Err(bad_input(format!("--ros2-control: MRV {bad} is parked (it has no agent to steer)")));
        }
        let remote = self.remote.iter().chain(self.bridges.iter().flat_map(|b| &b.ids));
        if let Some(bad) = remote.into_iter().find(|&&id| id as usize >= n) {
            return Err(bad_input(format!("--remote-agents: agent {bad} does not exist (MRVs 0..{})", n - 1)));
        }
        Ok(())
    }

    /// The world signals only the processes it spawned (or reaches through a bridge).
    fn validate_faults(&self, plan: &FaultPlan, flag_of: impl Fn(&PlannedFault) -> String) -> Result<()> {
        if let Some(f) = plan.faults.iter().find(|f| self.home(f.id) == AgentHome::External) {
            return Err(bad_input(format!(
                "{}: agent {} is started by hand ({}), and the world signals only the processes it spawned; fault it where it runs (kill -STOP / -KILL)",
                flag_of(f),
                f.id,
                if self.spawn { "--remote-agents without --listen" } else { "swarm world" }
            )));
        }
        if let Some(f) = plan.faults.iter().find(|f| self.home(f.id) == AgentHome::Ros2) {
            return Err(bad_input(format!(
                "--kill/--freeze: MRV {} is steered by a ROS 2 node (--ros2-control), not by a process the world spawned; fault the ROS 2 node instead (stop or kill it: the world's deadline sees it silent)",
                f.id
            )));
        }
        if !self.spawn && plan.restart_after_ticks.is_some() {
            return Err(bad_input("--restart-after: `swarm world` does not start agents; restart them by hand"));
        }
        if self.agents_per_process > 1
            && let Some(f) = plan.faults.first()
        {
            return Err(bad_input(format!(
                "{}: --agents-per-process {} hosts several MRVs in one process, and a kill, freeze or crash of agent {} would take all of them; plan faults of single agents with one process per MRV (--agents-per-process 1)",
                flag_of(f),
                self.agents_per_process,
                f.id
            )));
        }
        Ok(())
    }

    /// An `--agent-command` covers only MRVs the world spawns.
    fn validate_agent_commands(&self, ic: &InitialConditions) -> Result<()> {
        if !self.spawn && !self.agent_commands.is_empty() {
            return Err(bad_input("--agent-command: `swarm world` does not start agents; use `swarm run`"));
        }
        let n = ic.mrvs.len() as u32;
        for c in &self.agent_commands {
            let Some((_, b)) = c.ids else { continue };
            let v = c.text();
            if b >= n {
                return Err(bad_input(format!("--agent-command {v}: agent {b} does not exist (MRVs 0..{})", n - 1)));
            }
            let elsewhere = (0..n).filter(|&id| c.covers(id)).find(|&id| self.home(id) != AgentHome::Spawned);
            match elsewhere.map(|id| (id, self.home(id))) {
                Some((id, AgentHome::Ros2)) => {
                    return Err(bad_input(format!(
                        "--agent-command {v}: MRV {id} is in --ros2-control (a ROS 2 node steers it), so the world cannot spawn an agent for it"
                    )));
                }
                Some((id, _)) if self.spawn => {
                    return Err(bad_input(format!(
                        "--agent-command {v}: agent {id} is in --remote-agents (started elsewhere), so the world cannot spawn it"
                    )));
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// A `--controller` covers only MRVs the world spawns, and no MRV an `--agent-command`
    /// runs (each library is loaded and checked at start-up, [`super::session`]).
    fn validate_controllers(&self, ic: &InitialConditions) -> Result<()> {
        let Some(first) = self.controllers.first() else { return Ok(()) };
        if !self.spawn {
            return Err(bad_input(format!(
                "--controller {}: `swarm world` does not start agents; use `swarm run`, or start `mrv-agent --controller LIB` by hand",
                first.text()
            )));
        }
        let n = ic.mrvs.len() as u32;
        for c in &self.controllers {
            let v = c.text();
            if let Some((_, b)) = c.ids
                && b >= n
            {
                return Err(bad_input(format!("--controller {v}: agent {b} does not exist (MRVs 0..{})", n - 1)));
            }
            let covered = |id: u32| c.covers(id);
            if let Some(id) = (0..n).filter(|&id| covered(id)).find(|&id| self.home(id) != AgentHome::Spawned) {
                return Err(bad_input(format!(
                    "--controller {v}: MRV {id} is started elsewhere (--remote-agents or --ros2-control), so the world cannot spawn its agent"
                )));
            }
            if let Some(cmd) = self.agent_commands.iter().find(|a| (0..n).any(|id| covered(id) && a.covers(id))) {
                return Err(bad_input(format!(
                    "--controller {v} and --agent-command {}: both name some of the same MRVs; give each MRV one",
                    cmd.text()
                )));
            }
        }
        Ok(())
    }

    /// `--wake barrier`: only the built-in agents wait on this machine's barrier page.
    pub(super) fn validate_wake(&self) -> Result<()> {
        if !self.wake.is_barrier() {
            return Ok(());
        }
        if !self.bridges.is_empty() {
            return Err(bad_input(
                "--wake barrier: agents behind a Zenoh bridge cannot wait on this machine's barrier page; use block, yield or spin",
            ));
        }
        if !self.ros2_control.is_empty() {
            return Err(bad_input(
                "--wake barrier: MRVs under --ros2-control are answered by a ROS 2 node, which cannot wait on the barrier page; use block, yield or spin",
            ));
        }
        if !self.agent_commands.is_empty() {
            return Err(bad_input(
                "--wake barrier: agents started by --agent-command do not speak the barrier (only swarm agent / mrv-agent do); use block, yield or spin",
            ));
        }
        Ok(())
    }

    /// A run of its own (fresh run id) with every agent spawned here and nothing printed: how
    /// `swarm bench` and `swarm mc --processes` run their samples.
    pub fn spawned(realtime: Option<f64>, wake: Wake, profile: bool) -> Self {
        Self {
            run_id: ipc::namespace::fresh_run_id(),
            deadline: Duration::from_secs(30),
            realtime,
            wake,
            profile,
            join_timeout: Duration::from_secs(120),
            spawn: true,
            remote: Vec::new(),
            bridges: Vec::new(),
            zenoh_config: None,
            runs_after: 0,
            agent_commands: Vec::new(),
            controllers: Vec::new(),
            agent_exe: runtime::launcher::AgentExe::from_env(),
            foxglove: Default::default(),
            ros2: Default::default(),
            ros2_control: Vec::new(),
            quiet: true,
            announce: false,
            invocation: Default::default(),
            replay: None,
            warm: false,
            label: None,
            agents_per_process: 1,
            fork_servers: true,
        }
    }
}
