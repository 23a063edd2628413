//! What outlives one run of the world process: the run's namespace, its services, its agents
//! and bridges. A [`Session`] runs one run (`swarm run`) or, with [`WorldOptions::warm`], run
//! after run on the same agents (Monte Carlo): each run gets a spec of its own (a new run
//! token, its scenario and seed), published on the same spec service, and the agents that
//! ended the last run cleanly are told [`ipc::Kind::Next`] and build anew; the others are ended
//! and started afresh.

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use base::errors::bad_input;
use ipc::{Namespace, TickBarrier, Wake, WorldPorts};
use model::Scenario;
use outputs::summary::Isolation;
use runtime::launcher::{AgentHome, AgentSupervisor, raise_nofile};
use runtime::run_namespace::{FilesGuard, claim_namespace};
use runtime::shm_guard::ShmGuard;
use runtime::spec::{RunSpec, SPEC_FORMAT, fresh_token, scenario_hash};

use super::{RunRequest, WorldOptions};

/// Where one run's wall time went: from its request to its first tick (the boundary and the
/// join; the first run's agents were spawned by [`Session::open`] before it), its tick loop,
/// and from its last tick to its folder written (the agents stopped or kept, the summary, the
/// files).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunTimes {
    pub startup_s: f64,
    pub ticks_s: f64,
    pub end_s: f64,
}

/// A world process's namespace, services and agents, for one run or a session of runs.
pub struct Session {
    pub(super) opts: WorldOptions,
    pub(super) stop: &'static AtomicBool,
    pub(super) n: usize,
    /// The MRVs that have an agent (not parked).
    pub(super) agent_ids: Vec<u32>,
    messages: bool,
    pub(super) wake: Wake,
    pub(super) barrier: Option<TickBarrier>,
    pub(super) ports: Option<WorldPorts>,
    /// The guard of each MRV's shared-memory files (none where the world may not use fanotify).
    pub(super) guard: Option<ShmGuard>,
    /// What keeps one agent out of another MRV's shared memory (decided with the guard).
    pub(super) isolation: Isolation,
    pub(super) sup: AgentSupervisor,
    /// When the first agent was spawned (the first run's start-up counts from here).
    pub(super) opened: Instant,
    /// The spec of the run under way, or of the last one.
    pub(super) spec: RunSpec,
    /// Runs done.
    pub(super) runs: u32,
    /// After a run of a warm session: the agents that serve the next run (told Next at its
    /// start), and those whose processes were ended (started afresh then).
    pub(super) warm: Vec<u32>,
    pub(super) fresh: Vec<u32>,
    /// Where the last run's wall time went.
    pub(super) times: RunTimes,
    ns: Namespace,
    closed: bool,
    _files: FilesGuard,
}

impl Session {
    /// The namespace, the wake-up, the services with the first run's spec, and every agent
    /// placed where [`WorldOptions::home`] says.
    pub fn open(opts: &WorldOptions, first: &RunRequest<'_>, stop: &'static AtomicBool) -> Result<Self> {
        let (s, ic) = (first.scenario, first.ic);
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
                Some(TickBarrier::create(&ns, poll, n as u32).context("creating the run's barrier page")?)
            }
            false => None,
        };
        let spec = spec_of(s, opts, wake)?;
        check_controllers(opts)?;
        let (spec_bytes, spec_json) = (spec.encode()?, spec.to_json()?);
        let spec_ports = WorldPorts::begin(&ns, n, &spec_bytes, &spec_json).map_err(|e| match e {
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
        let mut sup =
            AgentSupervisor::new(&ns, n, Wake::Auto, opts.agent_exe).context("locating the swarm executable")?;
        sup.set_commands(opts.agent_commands.clone());
        sup.set_controllers(opts.controllers.clone());
        if let Some(label) = &opts.label {
            sup.set_label(label.clone());
        }
        sup.set_spec(&spec_json);
        sup.set_agents_per_process(opts.agents_per_process);
        sup.set_fork_servers(opts.fork_servers);
        let opened = Instant::now();
        for &id in &agent_ids {
            sup.place(id, opts.home(id));
        }
        sup.start()?;
        tracing::debug!("spawned {} agents in {:.3} s", agent_ids.len(), opened.elapsed().as_secs_f64());
        let t_services = Instant::now();
        let mut guard = start_guard(&ns, n, &agent_ids);
        let ports = spec_ports
            .with_inboxes(s.messages_on())
            .finish_then(&mut |ports| {
                // Before the spec goes out: no agent has opened a file of the world's yet.
                if let Some(g) = guard.as_mut()
                    && let Err(e) = g.mark_run(ports, |id| runtime::process_link::Supervisor::owner_pid(&sup, id))
                {
                    tracing::warn!("the shared-memory guard could not mark the world's files: {e}");
                }
            })
            .context("creating the run's services")?;
        tracing::debug!("created the other {} services in {:.3} s", 1 + 3 * n, t_services.elapsed().as_secs_f64());
        for b in &opts.bridges {
            sup.start_bridge(&b.ids, &b.listen, opts.zenoh_config.as_deref()).context("spawning a Zenoh bridge")?;
        }
        let session = Self {
            opts: opts.clone(),
            stop,
            n,
            agent_ids,
            messages: s.messages_on(),
            wake,
            barrier,
            ports: Some(ports),
            isolation: if guard.is_some() { Isolation::Guarded } else { Isolation::SharedUser },
            guard,
            sup,
            opened,
            spec,
            runs: 0,
            warm: Vec::new(),
            fresh: Vec::new(),
            times: RunTimes::default(),
            ns,
            closed: false,
            _files: files,
        };
        if !opts.quiet {
            session.say_who_to_start();
        }
        Ok(session)
    }

    /// Where the last run's wall time went (a study's split of start-up, ticks and the end).
    pub fn last_run_times(&self) -> RunTimes {
        self.times
    }

    /// Whether run `r` can follow on this session's services and agents: the same MRVs with
    /// agents, and messages on or off alike.
    pub fn fits(&self, r: &RunRequest<'_>) -> bool {
        r.ic.mrvs.len() == self.n
            && (0..self.n).filter(|&i| !r.ic.mrvs[i].parked).map(|i| i as u32).eq(self.agent_ids.iter().copied())
            && r.scenario.messages_on() == self.messages
    }

    /// The spec of run `s` that follows the last one: a new token, published where the agents
    /// read it, and Next to the agents that serve it. Returns the last run's token.
    pub(super) fn begin_next(&mut self, s: &Scenario) -> Result<u64> {
        let previous = self.spec.run_token;
        self.spec = spec_of(s, &self.opts, self.wake)?;
        let ports = self.ports.as_ref().context("the session's services are gone")?;
        let json = self.spec.to_json()?;
        ports.publish_spec(&self.spec.encode()?, &json, self.ns.names())?;
        self.sup.set_spec(&json);
        for &id in &self.warm {
            let next = ipc::SensorSample::next_run(id, previous, self.spec.protocol);
            ports.send_sensors(id, &next)?;
        }
        if let Some(b) = &self.barrier {
            b.wake_all();
        }
        Ok(previous)
    }

    /// Ends the session: every agent stopped and reaped (the warm ones told Stop), the bridges
    /// stopped, the services closed and the run's files removed. `failed`: a run ended in an
    /// error, and the agents that never joined are told to stop too.
    pub fn close(mut self, failed: bool) {
        self.tear_down(failed);
    }

    fn tear_down(&mut self, failed: bool) {
        if self.closed {
            return;
        }
        self.closed = true;
        if let Some(ports) = &self.ports {
            for &id in &self.warm {
                let _ = ports.send_sensors(id, &ipc::SensorSample::stop(id, self.spec.run_token, self.spec.protocol));
            }
            if let Some(b) = &self.barrier {
                b.wake_all();
            }
        }
        if failed {
            self.sup.terminate_all();
        }
        self.sup.shutdown(Duration::from_secs(2));
        self.sup.stop_bridge();
        self.guard.take();
        self.ports.take();
    }

    /// The lines that tell the user which agents to start by hand, and where.
    fn say_who_to_start(&self) {
        let opts = &self.opts;
        if self.agent_ids.iter().any(|&id| self.sup.home(id) == Some(AgentHome::Spawned))
            && let Some(notice) = self.isolation.notice()
        {
            tracing::info!("{notice}");
        }
        for b in &opts.bridges {
            let (a, z) = (b.ids.iter().min().unwrap_or(&0), b.ids.iter().max().unwrap_or(&0));
            tracing::info!(
                "world of run `{}` (scenario {:016x}) waiting for agents {a}..{z} on another host: there, run `swarm agents --run {} --ids {a}..{z} --connect {}`",
                opts.run_id,
                self.spec.scenario_hash,
                opts.run_id,
                b.listen
            );
        }
        let by_hand: Vec<u32> =
            self.agent_ids.iter().copied().filter(|&id| self.sup.home(id) == Some(AgentHome::External)).collect();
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
}

impl Drop for Session {
    fn drop(&mut self) {
        self.tear_down(true);
    }
}

/// The spec of one run of `s`: a fresh token, the scenario as every agent reads it.
fn spec_of(s: &Scenario, opts: &WorldOptions, wake: Wake) -> Result<RunSpec> {
    let toml_text = model::scenario::to_toml(s)?;
    Ok(RunSpec {
        format: SPEC_FORMAT,
        protocol: base::build_info::protocol(),
        build: base::build_info::build_string(),
        build_id: base::build_info::build_id(),
        run_token: fresh_token(),
        world_pid: std::process::id(),
        scenario_hash: scenario_hash(&toml_text),
        scenario_toml: toml_text,
        wake,
        runs_after: opts.runs_after,
    })
}

/// Each `--controller` library loaded and checked once in a lean agent of its own (the world
/// never runs a user's library itself), so a wrong file is refused before any agent starts;
/// the check is bounded as any stranger's program ([`runtime::launcher::check_controller`]).
fn check_controllers(opts: &WorldOptions) -> Result<()> {
    if opts.controllers.is_empty() {
        return Ok(());
    }
    let (exe, lead) = opts.agent_exe.program().context("finding the agent executable")?;
    for c in &opts.controllers {
        runtime::launcher::check_controller(&exe, &lead, &c.path, &c.text(), opts.join_timeout)?;
    }
    Ok(())
}

/// The guard of the MRVs' shared-memory files, where the world may run one, there are agents,
/// and `MRV_SHM_GUARD` is not `off` ([`runtime::shm_guard`]); why not is said at debug level
/// (the start's notice says the rest).
fn start_guard(ns: &Namespace, n: usize, agent_ids: &[u32]) -> Option<ShmGuard> {
    if agent_ids.is_empty() {
        return None;
    }
    if std::env::var_os("MRV_SHM_GUARD").is_some_and(|v| v == "off") {
        tracing::debug!("no shared-memory guard: MRV_SHM_GUARD=off");
        return None;
    }
    match ShmGuard::start(&ns.names().prefix(), n) {
        Ok(g) => Some(g),
        Err(e) => {
            tracing::debug!("no shared-memory guard: {e}");
            None
        }
    }
}

/// `[0..=9, 12]` style summary of ids.
pub(super) fn compact_ids(ids: &[u32]) -> String {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_said_as_ranges() {
        assert_eq!(compact_ids(&[0, 1, 2, 3, 9, 11, 12]), "0..=3, 9, 11..=12");
        assert_eq!(compact_ids(&[]), "");
        assert_eq!(compact_ids(&[4]), "4");
    }
}
