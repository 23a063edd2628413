//! The world process of one run: namespace, services, agents, the tick loop, and a clean end
//! (agents stopped and reaped, every file of the run removed) whatever happens.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use ipc::{Wake, WorldPorts};
use model::{InitialConditions, Scenario};
use outputs::summary::{AgentFacts, AgentProcess, BridgeInfo, Processes, RealtimeInfo, RunSummary};
use outputs::writer::{RunMeta, RunWriter};
use runtime::errors::bad_input;
use runtime::launcher::{AgentCommand, AgentHome, AgentSupervisor, raise_nofile};
use runtime::process_link::{LinkConfig, ProcessLink};
use runtime::profile::Profile;
use runtime::realtime::{RealtimeStats, run_realtime};
use runtime::replay::{ReplayLink, ReplayPlan, ReplayStops};
use runtime::run_namespace::{FilesGuard, claim_namespace};
use runtime::schedule::{Schedule, ScheduleLog};
use runtime::spec::{RunSpec, SPEC_FORMAT, fresh_token, scenario_hash};
use world::faults::PlannedFault;
use world::{FaultPlan, RunEnd, World, run_lockstep};

use crate::replay::Divergence;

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

/// Refuses a `--realtime` speed-up that is not a number > 0 or whose tick period (`dt / S`)
/// would be longer than an hour or shorter than a microsecond for a run of step `dt`.
pub fn check_realtime(flag: &str, speedup: f64, dt: f64) -> Result<()> {
    if !(speedup.is_finite() && speedup > 0.0) {
        return Err(bad_input(format!("{flag}: expected a speed-up > 0")));
    }
    let period = dt / speedup;
    if !(REALTIME_MIN_PERIOD_S..=REALTIME_MAX_PERIOD_S).contains(&period) {
        return Err(bad_input(format!(
            "{flag}: a tick of dt = {dt} s would take {period:.3e} s of wall time; expected a speed-up from {:.3e} (one tick an hour) to {:.3e} (one tick a microsecond)",
            dt / REALTIME_MAX_PERIOD_S,
            dt / REALTIME_MIN_PERIOD_S
        )));
    }
    Ok(())
}

impl WorldOptions {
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
    /// runs; each library is loaded and checked once in a lean agent of its own (the world
    /// never runs a user's library itself), so a wrong file is refused before any agent starts.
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
            let (exe, lead) = self.agent_exe.program().context("finding the agent executable")?;
            let out = std::process::Command::new(&exe)
                .args(&lead)
                .arg("--controller")
                .arg(&c.path)
                .arg("--check")
                .stdin(std::process::Stdio::null())
                .output()
                .with_context(|| format!("--controller {v}: running {} --check", exe.display()))?;
            if !out.status.success() {
                let said = String::from_utf8_lossy(&out.stderr);
                let line = said.lines().last().unwrap_or("").trim();
                let line = line.strip_prefix("mrv-agent: ").or_else(|| line.strip_prefix("Error: ")).unwrap_or(line);
                return Err(bad_input(if line.is_empty() {
                    format!("--controller {v}: the library did not load ({})", out.status)
                } else {
                    line.to_string()
                }));
            }
        }
        Ok(())
    }

    /// `--wake barrier`: only the built-in agents wait on this machine's barrier page.
    fn validate_wake(&self) -> Result<()> {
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
        }
    }
}

/// Runs scenario `s` as a world process and writes its folder: [`Prepared`] (namespace, wake,
/// spec) → [`Started`] (services, agents, bridges) → join → ticks → summary → tear down.
pub fn run_world(
    s: &Scenario,
    variant: Option<&str>,
    origin: &str,
    dir: &Path,
    opts: &WorldOptions,
    plan: &FaultPlan,
    stop: &'static AtomicBool,
) -> Result<RunSummary> {
    let prep = Prepared::new(s, opts)?;
    let mut started = Started::spawn(&prep, s, opts, stop)?;
    let meta = RunMeta {
        scenario: s.name.clone(),
        variant: variant.map(String::from),
        origin: origin.to_string(),
        engine: match (opts.realtime, &opts.replay) {
            (Some(_), _) => "realtime",
            (None, Some(_)) => "replay",
            (None, None) => "lockstep",
        }
        .into(),
    };
    let result = started.run(&prep, s, meta, dir, opts, plan, stop);
    started.tear_down(result.is_err());
    let (summary, profile) = result?;
    if let Some(p) = profile {
        outputs::latency::write(dir, &p, &summary, opts.quiet)?;
    }
    Ok(summary)
}

/// What is settled before any agent exists: the MRVs, the run's namespace, the wake-up and
/// the spec every agent reads.
struct Prepared {
    ic: InitialConditions,
    n: usize,
    /// The MRVs that have an agent (not parked).
    agent_ids: Vec<u32>,
    ns: ipc::Namespace,
    _files: FilesGuard,
    wake: Wake,
    barrier: Option<ipc::TickBarrier>,
    spec: RunSpec,
}

impl Prepared {
    fn new(s: &Scenario, opts: &WorldOptions) -> Result<Self> {
        let ic = InitialConditions::generate(s);
        let n = ic.mrvs.len();
        let agent_ids: Vec<u32> = (0..n as u32).filter(|&i| !ic.mrvs[i as usize].parked).collect();
        raise_nofile(runtime::limits::world_fds(n as u64, s.messages_on()));
        let ns = claim_namespace(&opts.run_id)?;
        let files = FilesGuard(ns.clone());
        // Agents behind a bridge run on another host's cores; each bridge takes one here.
        let local = agent_ids.iter().filter(|&&id| !opts.bridged(id)).count() + 1 + opts.bridges.len();
        // `auto` chooses the barrier only where every agent is one the world starts itself with
        // the built-in program (it cannot know what a by-hand agent speaks) and in lockstep.
        let all_builtin = opts.spawn
            && opts.remote.is_empty()
            && opts.bridges.is_empty()
            && opts.agent_commands.is_empty()
            && opts.ros2_control.is_empty();
        let wake = opts.wake.resolve_for(local, ipc::wake::cores(), all_builtin && opts.realtime.is_none());
        opts.validate_wake()?;
        let barrier = match wake.is_barrier() {
            true => {
                let poll = ipc::barrier::Poll::for_processes(local, ipc::wake::cores());
                Some(ipc::TickBarrier::create(&ns, poll).context("creating the run's barrier page")?)
            }
            false => None,
        };
        let toml_text = model::scenario::to_toml(s)?;
        let spec = RunSpec {
            format: SPEC_FORMAT,
            protocol: runtime::build_info::protocol(),
            build: runtime::build_info::build_string(),
            build_id: runtime::build_info::build_id(),
            run_token: fresh_token(),
            world_pid: std::process::id(),
            scenario_hash: scenario_hash(&toml_text),
            scenario_toml: toml_text,
            wake,
            runs_after: opts.runs_after,
        };
        Ok(Self { ic, n, agent_ids, ns, _files: files, wake, barrier, spec })
    }

    /// The link's settings for run `s`.
    fn link_config(&self, s: &Scenario, opts: &WorldOptions) -> LinkConfig {
        LinkConfig {
            run_token: self.spec.run_token,
            protocol: self.spec.protocol,
            scenario_hash: self.spec.scenario_hash,
            mrvs: self.n as u32,
            deadline: opts.deadline,
            wake: self.wake,
            realtime_period: opts.realtime.map(|speedup| Duration::from_secs_f64(s.dt / speedup)),
            limits: ipc::ReplyLimits { max_track_rate: s.max_track_rate(), message_bytes: s.comms.message_bytes },
            join_timeout: opts.join_timeout,
            restart_join_timeout: Duration::from_secs_f64(s.faults.restart_join_s),
            dt: s.dt,
            late_warn_ticks: s.faults.late_warn_ticks,
            announce: opts.announce,
        }
    }
}

/// The run's services and its agents, placed where [`WorldOptions::home`] says.
struct Started {
    ports: Option<WorldPorts>,
    sup: AgentSupervisor,
    control: Option<Ros2Control>,
    started: Instant,
}

impl Started {
    fn spawn(prep: &Prepared, s: &Scenario, opts: &WorldOptions, stop: &'static AtomicBool) -> Result<Self> {
        let (spec_bytes, spec_json) = (prep.spec.encode()?, prep.spec.to_json()?);
        let spec_ports = WorldPorts::begin(&prep.ns, prep.n, &spec_bytes, &spec_json).map_err(|e| match e {
            // Two worlds started at the same moment: the later one finds out here.
            ipc::TransportError::RunTaken { .. } => bad_input(format!(
                "--run {}: a run with this id is live ({e}); choose another id or stop it",
                opts.run_id
            )),
            e => anyhow::Error::new(e).context("creating the run's spec services"),
        })?;
        // The agents are spawned while the world holds only its spec services: each spawn copies
        // the world's descriptor table and each agent's exec closes it again, and with every
        // service created that is 13 descriptors per agent (1,024 spawns took 2.8-3.3 s of the
        // start-up). They wait for the spec, sent when the rest of the services exist; a world
        // that fails from here on kills them (the supervisor's drop) and removes their files.
        let mut sup = AgentSupervisor::new(&prep.ns, prep.n, Wake::Auto, opts.agent_exe)
            .context("locating the swarm executable")?;
        sup.set_commands(opts.agent_commands.clone());
        sup.set_controllers(opts.controllers.clone());
        let started = Instant::now();
        for &id in &prep.agent_ids {
            sup.place(id, opts.home(id)).with_context(|| format!("spawning agent {id}"))?;
        }
        tracing::debug!("spawned {} agents in {:.3} s", prep.agent_ids.len(), started.elapsed().as_secs_f64());
        let t_services = Instant::now();
        let ports = spec_ports.with_inboxes(s.messages_on()).finish().context("creating the run's services")?;
        tracing::debug!("created the other {} services in {:.3} s", 1 + 3 * prep.n, t_services.elapsed().as_secs_f64());
        for b in &opts.bridges {
            sup.start_bridge(&b.ids, &b.listen, opts.zenoh_config.as_deref()).context("spawning a Zenoh bridge")?;
        }
        let control = Ros2Control::start(opts, s, stop)?;
        if !opts.quiet {
            say_who_to_start(prep, opts, &sup);
        }
        Ok(Self { ports: Some(ports), sup, control: Some(control), started })
    }

    /// Join → ticks → summary, over the link to the started agents.
    #[allow(clippy::too_many_arguments)]
    fn run(
        &mut self,
        prep: &Prepared,
        s: &Scenario,
        meta: RunMeta,
        dir: &Path,
        opts: &WorldOptions,
        plan: &FaultPlan,
        stop: &'static AtomicBool,
    ) -> Result<(RunSummary, Option<Profile>)> {
        let cfg = prep.link_config(s, opts);
        let ports = self.ports.as_ref().expect("the run's services");
        let mut link = ProcessLink::new(ports, &mut self.sup, cfg, stop).with_barrier(prep.barrier.as_ref());
        if opts.profile {
            link.profile = Some(Profile::new(prep.n));
        }
        let variant = meta.variant.clone();
        let variant = variant.as_deref();
        let joined = join(&mut link, prep, opts, self.started)?;
        if let Some(speedup) = opts.realtime {
            link.schedule = Some(schedule_log(prep, s, opts, variant, speedup));
        }
        let mut replay = opts.replay.as_ref().map(|r| Replaying::new(r, variant, prep, opts.quiet)).transpose()?;
        let mut writer = RunWriter::create(dir, s, meta)?;
        if let Some(d) = replay.as_mut().and_then(|r| r.divergence.take()) {
            writer.observe(Box::new(d));
        }
        opts.foxglove.attach(&mut writer, dir, s, opts.realtime.is_none())?;
        opts.ros2.attach(&mut writer, s)?;
        let recorded_ends = replay.as_ref().map(|r| r.ended.clone());
        let ticked = tick(&mut link, &mut writer, s, &prep.ic, opts, plan, cfg, stop, replay)?;
        let schedule = link.schedule.take();
        link.stop_all();
        if let Some(control) = self.control.take() {
            control.finish(&opts.ros2);
        }
        let profile = link.profile.take();
        let link_end = LinkEnd { recorded_ends, ..LinkEnd::of(&mut link, opts) };
        drop(link);
        let (processes, ends) = summarise(&mut writer, &mut self.sup, prep, s, opts, joined, &ticked, link_end)?;
        if let Some(log) = schedule {
            let mut schedule = log.finish(Some(ticked.end.last_tick(s.ticks())));
            schedule.ended = ends;
            let path = dir.join(runtime::schedule::FILE_NAME);
            schedule.write(&path).context("writing the run's schedule")?;
        }
        let summary = writer.finish(&ticked.world, ticked.end, Some(processes))?;
        Ok((summary, profile))
    }

    /// Whatever happened: stop and reap every child before the files go. After a clean end
    /// every child is reaped already; after an error or a stop during the join the agents that
    /// were never told to stop are told now.
    fn tear_down(&mut self, failed: bool) {
        if failed {
            self.sup.terminate_all();
        }
        self.sup.shutdown(Duration::from_secs(2));
        self.sup.stop_bridge();
        self.ports.take();
        self.control.take();
    }
}

/// The lines that tell the user which agents to start by hand, and where.
fn say_who_to_start(prep: &Prepared, opts: &WorldOptions, sup: &AgentSupervisor) {
    for b in &opts.bridges {
        let (a, z) = (b.ids.iter().min().unwrap_or(&0), b.ids.iter().max().unwrap_or(&0));
        tracing::info!(
            "world of run `{}` (scenario {:016x}) waiting for agents {a}..{z} on another host: there, run `swarm agents --run {} --ids {a}..{z} --connect {}`",
            opts.run_id,
            prep.spec.scenario_hash,
            opts.run_id,
            b.listen
        );
    }
    let by_hand: Vec<u32> =
        prep.agent_ids.iter().copied().filter(|&id| sup.home(id) == Some(AgentHome::External)).collect();
    if !by_hand.is_empty() {
        tracing::info!(
            "world of run `{}` waiting for {} agents: start each with `swarm agent --run {} --id I` (I in {:?})",
            opts.run_id,
            by_hand.len(),
            opts.run_id,
            compact_ids(&by_hand)
        );
    }
}

/// What the join found: how long the start-up took and what each local agent holds.
struct Joined {
    startup_s: f64,
    rss: BTreeMap<u32, u64>,
    pss: BTreeMap<u32, (u64, u64)>,
}

/// Waits for every agent's hello, then reads the local agents' memory.
fn join(link: &mut ProcessLink<'_>, prep: &Prepared, opts: &WorldOptions, started: Instant) -> Result<Joined> {
    link.join(&prep.agent_ids)?;
    let startup_s = started.elapsed().as_secs_f64();
    let local: Vec<(u32, u32)> = prep
        .agent_ids
        .iter()
        .filter(|&&id| !opts.bridged(id))
        .filter_map(|&id| link.stats(id).pid.map(|pid| (id, pid)))
        .collect();
    let rss = local.iter().filter_map(|&(id, pid)| rss_kib(pid).map(|r| (id, r))).collect();
    let pss = local.iter().filter_map(|&(id, pid)| pss_private_kib(pid).map(|r| (id, r))).collect();
    if !opts.quiet {
        tracing::info!("{} agents joined run `{}` in {:.3} s", prep.agent_ids.len(), opts.run_id, startup_s);
    }
    Ok(Joined { startup_s, rss, pss })
}

/// What the tick loop leaves: the world, how the run ended, the agents' tally and real time's
/// figures.
struct Ticked {
    world: World,
    end: RunEnd,
    tally: Tally,
    rt: RealtimeStats,
}

/// The run's ticks, lockstep or real time, each recorded by the writer.
#[allow(clippy::too_many_arguments)]
fn tick(
    link: &mut ProcessLink<'_>,
    writer: &mut RunWriter,
    s: &Scenario,
    ic: &InitialConditions,
    opts: &WorldOptions,
    plan: &FaultPlan,
    cfg: LinkConfig,
    stop: &'static AtomicBool,
    replay: Option<Replaying>,
) -> Result<Ticked> {
    let mut world = World::new(s, ic);
    let mut rt = RealtimeStats::default();
    let mut herald = Herald::new(writer, ic.mrvs.len(), s.dt, opts.announce);
    let end = match (opts.realtime, replay) {
        (None, Some(r)) => {
            let mut replaying = ReplayLink::new(link, r.plan, r.stops);
            run_lockstep(&mut world, s.ticks(), &mut replaying, plan, &mut herald)
        }
        (None, None) => run_lockstep(&mut world, s.ticks(), link, plan, &mut herald),
        (Some(_), _) => {
            let period = cfg.realtime_period.unwrap_or_default();
            run_realtime(&mut world, s.ticks(), link, plan, &mut herald, period, opts.deadline, &mut rt)
        }
    };
    let tally = herald.into_tally();
    let end = match end {
        Ok(e) => e,
        Err(e) if stop.load(std::sync::atomic::Ordering::Relaxed) => {
            tracing::warn!("stopped during a tick: {e}");
            RunEnd::Interrupted { last_tick: world.tick().saturating_sub(1) }
        }
        Err(e) => return Err(e.into()),
    };
    Ok(Ticked { world, end, tally, rt })
}

/// What a real-time run's link writes down for `swarm replay`.
fn schedule_log(
    prep: &Prepared,
    s: &Scenario,
    opts: &WorldOptions,
    variant: Option<&str>,
    speedup: f64,
) -> Box<ScheduleLog> {
    Box::new(ScheduleLog::new(Schedule {
        format: runtime::schedule::FORMAT_VERSION,
        build: runtime::build_info::build_string(),
        scenario_hash: prep.spec.scenario_hash,
        variant: variant.map(String::from),
        mrvs: prep.n as u32,
        period_ns: (s.dt / speedup * 1e9) as u64,
        argv: opts.invocation.0.clone(),
        cwd: opts.invocation.1.clone(),
        ..Schedule::default()
    }))
}

/// A replay's schedule, indexed, where it stops, and the check of its frames.
struct Replaying {
    plan: ReplayPlan,
    stops: ReplayStops,
    ended: Vec<(u32, String)>,
    divergence: Option<Divergence>,
}

impl Replaying {
    /// The schedule of `variant`, checked against this run's scenario, and the recorded frames
    /// to check the replay's against (none when the run kept no `run.bin`).
    fn new(r: &crate::replay::ReplayRequest, variant: Option<&str>, prep: &Prepared, quiet: bool) -> Result<Self> {
        let schedule = r.schedule(variant)?;
        let path = r.variant_dir(variant).join(runtime::schedule::FILE_NAME);
        if schedule.scenario_hash != prep.spec.scenario_hash {
            return Err(bad_input(format!(
                "{}: recorded for scenario hash {:016x}, this replay's scenario hashes to {:016x} (the scenario file, a --set or the build's defaults changed since the run)",
                path.display(),
                schedule.scenario_hash,
                prep.spec.scenario_hash
            )));
        }
        if schedule.mrvs != prep.n as u32 {
            return Err(bad_input(format!(
                "{}: {} MRVs recorded, the scenario has {}",
                path.display(),
                schedule.mrvs,
                prep.n
            )));
        }
        let plan = ReplayPlan::new(&schedule).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
        let stops = ReplayStops { until: r.until, halt: Default::default() };
        let dir = r.variant_dir(variant);
        let divergence = Divergence::open(&dir, r.stop_on_divergence, stops.halt.clone(), r.diverged.clone())?;
        if divergence.is_none() && !quiet {
            tracing::info!(
                "replay: the run kept no run.bin, so frames are not checked as they come; the files are compared at the end"
            );
        }
        Ok(Self { plan, stops, ended: schedule.ended, divergence })
    }
}

/// What the link counted, taken before it goes.
struct LinkEnd {
    dropped: BTreeMap<ipc::DropReason, u64>,
    refused: u64,
    stray_refusals: u64,
    stats: Vec<runtime::process_link::AgentStats>,
    late_applied: u64,
    /// A replay: the agents that ended the recorded run with another status than 0.
    recorded_ends: Option<Vec<(u32, String)>>,
}

impl LinkEnd {
    fn of(link: &mut ProcessLink<'_>, opts: &WorldOptions) -> Self {
        let stats = link.all_stats();
        let late_applied = if opts.realtime.is_some() { stats.iter().map(|st| st.late).sum() } else { 0 };
        Self {
            dropped: std::mem::take(&mut link.dropped),
            refused: link.refused,
            stray_refusals: link.stray_refusals,
            stats,
            late_applied,
            recorded_ends: None,
        }
    }
}

/// The agents' ends (an `ended` row for each that failed at the stop), the closing line, and
/// `summary.json`'s `processes`.
#[allow(clippy::too_many_arguments)]
fn summarise(
    writer: &mut RunWriter,
    sup: &mut AgentSupervisor,
    prep: &Prepared,
    s: &Scenario,
    opts: &WorldOptions,
    joined: Joined,
    ticked: &Ticked,
    link: LinkEnd,
) -> Result<(Processes, Vec<(u32, String)>)> {
    let ended: BTreeMap<u32, String> = sup.shutdown(Duration::from_secs(3)).into_iter().collect();
    // An agent that ends its run with another status than 0 (the Python kit's 4: some ticks
    // held after an error) or had to be killed at the end failed too.
    let bad_ends: Vec<(u32, String)> = match &link.recorded_ends {
        // A replay's agents end as the recorded run's did (one stopped by hand at the end was
        // killed there; its replayed twin was never stopped).
        Some(recorded) => recorded.clone(),
        None => ended
            .iter()
            .filter(|(id, how)| link.stats[**id as usize].ended.is_none() && how.as_str() != "exit 0")
            .map(|(id, how)| (*id, how.clone()))
            .collect(),
    };
    let last_tick = ticked.end.last_tick(s.ticks());
    for (id, how) in &bad_ends {
        if opts.announce {
            tracing::warn!("agent {id}: ended with {how} after the run's stop (its own lines above say why)");
        }
        let e = world::Event {
            detected_by: how.to_string().into(),
            ..world::Event::at(last_tick, last_tick as f64 * s.dt, *id, "ended", "")
        };
        world::TickSink::event(writer, &e)?;
    }
    if opts.announce && !opts.quiet {
        tracing::info!("{}", ticked.tally.closing_line(&link.dropped, link.late_applied, bad_ends.len()));
        if link.stray_refusals > 0 {
            let n = link.stray_refusals;
            tracing::info!("{n} refusal events came from processes that are no refused agent (not counted)");
        }
    }
    let facts = ProcessFacts {
        engine: if opts.realtime.is_some() { "realtime" } else { "lockstep" },
        run_id: &opts.run_id,
        wake: prep.wake,
        startup_s: joined.startup_s,
        unplanned_failures: ticked.tally.unplanned() + bad_ends.len() as u64,
    };
    let agents = agent_rows(writer, sup, prep, &joined, &ticked.tally, &link, &ended);
    Ok((processes(writer, sup, prep, opts, facts, agents, &ticked.rt, &link), bad_ends))
}

/// The run-wide figures of `processes` that are not the agents'.
struct ProcessFacts<'a> {
    engine: &'static str,
    run_id: &'a str,
    wake: Wake,
    startup_s: f64,
    unplanned_failures: u64,
}

/// One `processes.agents` row per agent.
fn agent_rows(
    writer: &RunWriter,
    sup: &AgentSupervisor,
    prep: &Prepared,
    joined: &Joined,
    tally: &Tally,
    link: &LinkEnd,
    ended: &BTreeMap<u32, String>,
) -> Vec<AgentProcess> {
    let ages = writer.command_ages();
    prep.agent_ids
        .iter()
        .map(|&id| {
            let st = &link.stats[id as usize];
            let home = sup.home(id).unwrap_or(AgentHome::Spawned);
            // An agent the world spawned and did not see end is still running.
            let unseen = if home == AgentHome::Spawned { "running" } else { home.name() };
            let facts = AgentFacts {
                program: sup.program_of(id),
                held: tally.held_by[id as usize],
                ages: &ages[id as usize],
                rss_kib: joined.rss.get(&id).copied(),
                pss_private_kib: joined.pss.get(&id).copied(),
                ended: ended.get(&id).cloned(),
                unseen,
            };
            AgentProcess::of(id, st, facts)
        })
        .collect()
}

/// `summary.json`'s `processes`.
#[allow(clippy::too_many_arguments)]
fn processes(
    writer: &RunWriter,
    sup: &AgentSupervisor,
    prep: &Prepared,
    opts: &WorldOptions,
    facts: ProcessFacts<'_>,
    agents: Vec<AgentProcess>,
    rt: &RealtimeStats,
    link: &LinkEnd,
) -> Processes {
    let bridges: Vec<BridgeInfo> = opts
        .bridges
        .iter()
        .zip(sup.bridge_restarts())
        .map(|(b, restarts)| BridgeInfo { listen: b.listen.clone(), agents: b.ids.clone(), restarts })
        .collect();
    let all_commands = !prep.agent_ids.is_empty()
        && prep.agent_ids.iter().all(|&id| sup.home(id) == Some(AgentHome::Spawned) && sup.commands_cover(id));
    Processes {
        mode: facts.engine.into(),
        run_id: facts.run_id.to_string(),
        wake: facts.wake.to_string(),
        agent_executable: if all_commands { "--agent-command".into() } else { sup.agent_executable() },
        command_age: Processes::command_age_of(writer.command_ages()),
        unplanned_failures: facts.unplanned_failures,
        startup_s: facts.startup_s,
        agents,
        dropped: Processes::dropped_by_name(&link.dropped),
        refused_publishers: link.refused,
        realtime: opts.realtime.map(|speedup| RealtimeInfo {
            speedup,
            period_ms: rt.period.as_secs_f64() * 1e3,
            overruns: rt.overruns,
            slip_ms: rt.slip.as_secs_f64() * 1e3,
            max_slip_ms: rt.max_slip.as_secs_f64() * 1e3,
        }),
        bridge: bridges.first().cloned(),
        bridges,
    }
}

/// `--ros2-control`: the thread that serves the ROS 2 controlled MRVs as agents of the run.
struct Ros2Control {
    #[cfg(feature = "ros2")]
    thread: Option<std::thread::JoinHandle<Result<remote::ros2::ControlReport>>>,
    #[cfg(feature = "ros2")]
    done: std::sync::Arc<AtomicBool>,
}

impl Ros2Control {
    fn start(opts: &WorldOptions, s: &Scenario, stop: &'static AtomicBool) -> Result<Self> {
        #[cfg(feature = "ros2")]
        {
            let done = std::sync::Arc::new(AtomicBool::new(false));
            let (Some(node), false) = (opts.ros2.node().cloned(), opts.ros2_control.is_empty()) else {
                return Ok(Self { thread: None, done });
            };
            let answering = match opts.realtime {
                Some(_) => remote::ros2::Answering::Realtime,
                None => remote::ros2::Answering::Lockstep { deadline: opts.deadline },
            };
            let (run, ids, scenario) = (opts.run_id.clone(), opts.ros2_control.clone(), s.clone());
            let flag = done.clone();
            let thread = std::thread::Builder::new()
                .name("ros2-control".into())
                .spawn(move || remote::ros2::serve_control(&node, &run, &ids, &scenario, answering, stop, &flag))
                .context("starting the --ros2-control thread")?;
            Ok(Self { thread: Some(thread), done })
        }
        #[cfg(not(feature = "ros2"))]
        {
            let _ = (opts, s, stop);
            Ok(Self {})
        }
    }

    /// After the world told every agent to stop: waits for the thread and puts its account
    /// into the run's `summary.json`.
    fn finish(self, ros2: &live::Ros2Request) {
        #[cfg(feature = "ros2")]
        {
            let mut this = self;
            if let Some(t) = this.thread.take() {
                let deadline = Instant::now() + Duration::from_secs(2);
                while !t.is_finished() && Instant::now() < deadline {
                    std::thread::sleep(Duration::from_millis(5));
                }
                this.done.store(true, std::sync::atomic::Ordering::Relaxed);
                match t.join() {
                    Ok(Ok(report)) => ros2.set_control(serde_json::to_value(report).unwrap_or_default()),
                    Ok(Err(e)) => tracing::error!("--ros2-control: {e:#}"),
                    Err(_) => tracing::error!("--ros2-control: its thread panicked"),
                }
            }
        }
        #[cfg(not(feature = "ros2"))]
        let _ = (self, ros2);
    }
}

impl Drop for Ros2Control {
    fn drop(&mut self) {
        #[cfg(feature = "ros2")]
        {
            self.done.store(true, std::sync::atomic::Ordering::Relaxed);
            if let Some(t) = self.thread.take() {
                let _ = t.join();
            }
        }
    }
}

/// The tick sink of a world process: the run's writer, and each agent event said on stderr as
/// it happens (deaths and drops are said by the link, which knows how and why).
struct Herald<'w> {
    writer: &'w mut RunWriter,
    tally: Tally,
    dt: f64,
    announce: bool,
}

/// What happened to the agents, for the closing line and `--strict`.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    died: u64,
    silent: u64,
    revived: u64,
    faulty: u64,
    dropped: u64,
    /// Runs of held replies (the agent's step failed), and their ticks.
    held: u64,
    held_ticks: u64,
    /// Per MRV: `(runs, ticks)` of held replies.
    held_by: Vec<(u64, u64)>,
    /// Planned restarts that did not bring the agent back.
    restart_failed: u64,
    /// Agents killed for opening another MRV's port, and ports held by strangers.
    intruder: u64,
    stranger: u64,
    planned: u64,
    /// Agents SIGSTOPped by the plan: their silence is planned.
    stopped: Vec<bool>,
}

impl Tally {
    /// Unplanned deaths, silences, faulty agents, dropped answers and runs of held replies.
    pub fn unplanned(&self) -> u64 {
        self.died
            + self.silent
            + self.faulty
            + self.dropped
            + self.held
            + self.restart_failed
            + self.intruder
            + self.stranger
    }

    fn closing_line(&self, dropped: &BTreeMap<ipc::DropReason, u64>, late: u64, bad_ends: usize) -> String {
        let mut parts = Vec::new();
        let mut say = |n: u64, what: &str| {
            if n > 0 {
                parts.push(format!("{n} {what}"));
            }
        };
        say(self.died, "died");
        say(self.silent, "fell silent");
        say(self.revived, "revived");
        say(self.restart_failed, if self.restart_failed == 1 { "restart failed" } else { "restarts failed" });
        say(self.intruder, if self.intruder == 1 { "intruder killed" } else { "intruders killed" });
        say(self.stranger, if self.stranger == 1 { "port held by a stranger" } else { "ports held by strangers" });
        say(self.faulty, "frozen as faulty");
        say(self.planned, if self.planned == 1 { "planned fault" } else { "planned faults" });
        say(late, if late == 1 { "late command applied" } else { "late commands applied" });
        let (own, other): (Vec<String>, Vec<String>) = {
            let (own, other): (Vec<_>, Vec<_>) =
                dropped.iter().filter(|(_, c)| **c > 0).partition(|(r, _)| r.is_payload());
            let words = |v: Vec<(&ipc::DropReason, &u64)>| v.iter().map(|(r, c)| format!("{} {c}", r.name())).collect();
            (words(own), words(other))
        };
        if self.dropped > 0 {
            let s = if self.dropped == 1 { "" } else { "s" };
            parts.push(format!("{} answer{s} dropped ({})", self.dropped, own.join(", ")));
        }
        if self.held > 0 {
            let s = if self.held == 1 { "" } else { "s" };
            parts.push(format!(
                "{} run{s} of held replies ({} ticks: the agent's step failed or its controller was late)",
                self.held, self.held_ticks
            ));
        }
        if bad_ends > 0 {
            let s = if bad_ends == 1 { "" } else { "s" };
            parts.push(format!("{bad_ends} agent{s} ended with a status other than 0"));
        }
        if !other.is_empty() {
            parts.push(format!("messages dropped unread ({})", other.join(", ")));
        }
        if parts.is_empty() {
            "agents: every agent answered every tick".into()
        } else {
            format!("agents: {} (events.csv, summary.json)", parts.join(", "))
        }
    }
}

impl<'w> Herald<'w> {
    fn new(writer: &'w mut RunWriter, n: usize, dt: f64, announce: bool) -> Self {
        Self {
            writer,
            tally: Tally { stopped: vec![false; n], held_by: vec![(0, 0); n], ..Tally::default() },
            dt,
            announce,
        }
    }

    fn into_tally(self) -> Tally {
        self.tally
    }
}

impl Herald<'_> {
    /// A run of held replies: counted, and said with its cause (`ipc::Held::cause`).
    fn held(&mut self, e: &world::Event, at: &str) {
        let t = &mut self.tally;
        let i = e.agent as usize;
        let until = e.until.unwrap_or(e.tick);
        t.held += 1;
        t.held_ticks += until + 1 - e.tick;
        t.held_by[i].0 += 1;
        t.held_by[i].1 += until + 1 - e.tick;
        if self.announce {
            let why = ipc::Held::from_name(&e.detected_by).unwrap_or(ipc::Held::StepError).cause();
            tracing::warn!(
                "agent {}: {at}: held its last valid reply through tick {until} ({} tick{}): {why} ({})",
                e.agent,
                until + 1 - e.tick,
                if until == e.tick { "" } else { "s" },
                e.detected_by
            );
        }
    }
}

impl world::TickSink for Herald<'_> {
    fn record(&mut self, view: &world::TickView<'_>) -> Result<(), world::LinkError> {
        self.writer.record(view)
    }

    fn event(&mut self, e: &world::Event) -> Result<(), world::LinkError> {
        let t = &mut self.tally;
        let i = e.agent as usize;
        let at = format!("tick {} (t = {:.1} s)", e.tick, e.tick as f64 * self.dt);
        match e.fault {
            "died" => t.died += 1,
            "silent" if t.stopped[i] => {}
            "silent" => {
                t.silent += 1;
                if self.announce {
                    tracing::warn!(
                        "agent {}: {at}: silent: no answer within the deadline; its MRV stands frozen until it answers again",
                        e.agent
                    );
                }
            }
            "revived" => {
                t.revived += 1;
                if self.announce {
                    tracing::warn!("agent {}: {at}: revived: it answers again and its MRV moves on", e.agent);
                }
            }
            "faulty" => t.faulty += 1,
            "dropped" => t.dropped += 1,
            "held" => self.held(e, &at),
            "restart_failed" => t.restart_failed += 1,
            "intruder" => t.intruder += 1,
            "stranger" => t.stranger += 1,
            "byzantine" => {
                if self.announce {
                    tracing::info!(
                        "agent {}: byzantine: the world relays its beacon as `{}` for the whole run",
                        e.agent,
                        e.detected_by
                    );
                }
            }
            planned => {
                t.planned += 1;
                t.stopped[i] = planned == "stop";
                if self.announce {
                    tracing::info!("agent {}: {at}: {planned} (planned)", e.agent);
                }
            }
        }
        self.writer.event(e)
    }
}

/// `VmRSS` of a process (KiB).
pub fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()
}

/// `(Pss, Private_Dirty + Private_Clean)` of a process (KiB): what it costs beyond the pages it
/// shares (the executable's text, libc) with every other agent.
pub fn pss_private_kib(pid: u32) -> Option<(u64, u64)> {
    let rollup = std::fs::read_to_string(format!("/proc/{pid}/smaps_rollup")).ok()?;
    let field = |name: &str| -> Option<u64> {
        rollup.lines().find(|l| l.starts_with(name))?.split_whitespace().nth(1)?.parse().ok()
    };
    Some((field("Pss:")?, field("Private_Dirty:")? + field("Private_Clean:")?))
}

/// `[0..=9, 12]` style summary of ids.
fn compact_ids(ids: &[u32]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < ids.len() {
        let mut j = i;
        while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
            j += 1;
        }
        parts.push(if j > i { format!("{}..={}", ids[i], ids[j]) } else { ids[i].to_string() });
        i = j + 1;
    }
    parts.join(", ")
}
