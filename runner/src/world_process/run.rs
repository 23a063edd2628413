//! One run over a [`Session`]: its spec and the boundary (warm agents told Next, the others
//! started afresh), the join, the ticks, the end of the agents and the summary.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use outputs::summary::RunSummary;
use outputs::writer::{RunMeta, RunWriter};
use runtime::process_link::{LinkConfig, ProcessLink};
use runtime::realtime::{Pace, RealtimeStats, run_realtime};
use runtime::replay::ReplayLink;
use runtime::schedule::{Schedule, ScheduleLog};
use world::{RunEnd, World, run_lockstep};

use super::herald::Herald;
use super::ros2_control::Ros2Control;
use super::summary::{LinkEnd, RunEnded, Ticked, summarise};
use super::{RunRequest, Session};
use crate::replay::Replaying;

impl Session {
    /// Runs `r` on this session's agents and writes its folder: the spec and boundary → join
    /// → ticks → the agents' end → summary.
    pub fn run(&mut self, r: &RunRequest<'_>) -> Result<RunSummary> {
        let began = Instant::now();
        let previous_token = match self.runs {
            0 => None,
            _ => Some(self.begin_next(r.scenario)?),
        };
        let control = Ros2Control::start(&self.opts, r.scenario, self.stop)?;
        let cfg = self.link_config(r, previous_token);
        let groups: Vec<std::ops::RangeInclusive<u32>> =
            self.agent_ids.iter().map(|&id| self.sup.group_of(id)).collect();
        let Session { opts, stop, ports, guard, sup, barrier, agent_ids, spec, n, .. } = self;
        let (opts, stop, agent_ids) = (&*opts, *stop, agent_ids.as_slice());
        let ports = ports.as_ref().context("the session's services are gone")?;
        let mut link =
            ProcessLink::new(ports, sup, cfg, stop).with_barrier(barrier.as_ref()).with_guard(guard.as_mut());
        if opts.profile {
            link.record_profile(*n);
        }
        let since = if previous_token.is_some() { began } else { self.opened };
        let warm = std::mem::take(&mut self.warm);
        let fresh = std::mem::take(&mut self.fresh);
        let joined = join(&mut link, agent_ids, opts, since, &warm, &fresh, cfg.restart_join_timeout)?;
        if let Some(speedup) = opts.realtime {
            link.keep_schedule(schedule_log(r, spec, *n, opts, speedup));
        }
        let mut replay = match &opts.replay {
            Some(q) => Some(Replaying::new(q, r.variant, spec.scenario_hash, (*n, r.scenario.ticks()), opts.quiet)?),
            None => None,
        };
        let declared = recording::RunDeclarations { mrvs: link.declarations() };
        let mut writer = RunWriter::create_declared(r.dir, r.scenario, meta(r, opts), declared)?;
        if let Some(d) = replay.as_mut().and_then(|p| p.divergence.take()) {
            writer.observe(Box::new(d));
        }
        opts.foxglove.attach(&mut writer, r.dir, r.scenario, opts.realtime.is_none())?;
        opts.ros2.attach(&mut writer, r.scenario)?;
        let recorded_ends = replay.as_ref().map(|p| p.ended.clone());
        let t_ticks = Instant::now();
        let startup_s = t_ticks.duration_since(began).as_secs_f64();
        let ticked = tick(&mut link, &mut writer, r, opts, cfg, replay)?;
        let ticks_s = t_ticks.elapsed().as_secs_f64();
        let t_end = Instant::now();
        let schedule = link.take_schedule();
        // A warm session keeps the agents that ended the run cleanly for the next; every other
        // agent is told Stop, as at the end of every cold run.
        // The MRVs of one process (`--agents-per-process`) are kept or ended together.
        let clean = |id: u32| link.can_serve_next(id) && !ticked.tally.touched(id);
        let (mut keep, mut ending) = (Vec::new(), Vec::new());
        for (&id, group) in agent_ids.iter().zip(&groups) {
            if opts.warm && group.clone().all(clean) { keep.push(id) } else { ending.push(id) }
        }
        link.stop(&ending);
        control.finish(&opts.ros2);
        let profile = link.take_profile();
        let link_end = LinkEnd::of(&mut link, opts, recorded_ends);
        drop(link);
        let ended: BTreeMap<u32, runtime::launcher::End> =
            self.sup.shutdown_ids(&ending, Duration::from_secs(3)).into_iter().collect();
        let end = RunEnded {
            scenario: r.scenario,
            opts: &self.opts,
            agent_ids: &self.agent_ids,
            wake: self.wake,
            joined,
            ticked: &ticked,
            link: link_end,
            ended,
            isolation: self.isolation,
        };
        let (processes, ends) = summarise(&mut writer, &self.sup, end)?;
        if let Some(log) = schedule {
            let mut schedule = log.finish(Some(ticked.end.last_tick(r.scenario.ticks())));
            schedule.ended = ends;
            let path = r.dir.join(runtime::schedule::FILE_NAME);
            schedule.write(&path).context("writing the run's schedule")?;
        }
        let summary = writer.finish(&ticked.world, ticked.end, Some(processes))?;
        self.times = super::session::RunTimes { startup_s, ticks_s, end_s: t_end.elapsed().as_secs_f64() };
        tracing::debug!(
            "run {} of the session: start-up {startup_s:.3} s, ticks {ticks_s:.3} s, end {:.3} s ({} agents kept, {} ended)",
            self.runs,
            self.times.end_s,
            keep.len(),
            ending.len()
        );
        self.warm = keep;
        self.fresh = ending;
        self.runs += 1;
        if let Some(p) = profile {
            outputs::latency::write(r.dir, &p, &summary, self.opts.quiet)?;
        }
        Ok(summary)
    }

    /// The link's settings for run `r`.
    fn link_config(&self, r: &RunRequest<'_>, previous_token: Option<u64>) -> LinkConfig {
        let (s, opts) = (r.scenario, &self.opts);
        LinkConfig {
            run_token: self.spec.run_token,
            protocol: self.spec.protocol,
            scenario_hash: self.spec.scenario_hash,
            mrvs: self.n as u32,
            deadline: opts.deadline,
            wake: self.wake,
            realtime_period: opts.realtime.map(|speedup| model::text::duration_s(s.dt / speedup)),
            limits: ipc::ReplyLimits::of(s),
            join_timeout: opts.join_timeout,
            restart_join_timeout: model::text::duration_s(s.faults.restart_join_s),
            dt: s.dt,
            late_warn_ticks: s.faults.late_warn_ticks,
            announce: opts.announce,
            quiet: opts.quiet,
            previous_token,
        }
    }
}

/// What `run.bin` and `summary.json` say the run was.
fn meta(r: &RunRequest<'_>, opts: &super::WorldOptions) -> RunMeta {
    RunMeta {
        scenario: r.scenario.name.clone(),
        variant: r.variant.map(String::from),
        origin: r.origin.to_string(),
        engine: opts.engine().name().into(),
    }
}

/// What the join found: how long the start-up took and what each local agent holds.
pub(super) struct Joined {
    pub(super) startup_s: f64,
    pub(super) rss: BTreeMap<u32, u64>,
    pub(super) pss: BTreeMap<u32, (u64, u64)>,
}

impl Joined {
    /// The memory of the agents `ids` that run on this host, after `startup_s` of start-up.
    pub(super) fn measure(link: &ProcessLink<'_>, ids: &[u32], opts: &super::WorldOptions, startup_s: f64) -> Self {
        let local: Vec<(u32, u32)> = ids
            .iter()
            .filter(|&&id| !opts.bridged(id))
            .filter_map(|&id| link.stats(id).pid.map(|pid| (id, pid)))
            .collect();
        let rss = local.iter().filter_map(|&(id, pid)| runtime::limits::rss_kib(pid).map(|r| (id, r))).collect();
        let pss =
            local.iter().filter_map(|&(id, pid)| runtime::limits::pss_private_kib(pid).map(|r| (id, r))).collect();
        Self { startup_s, rss, pss }
    }
}

/// Waits for every agent's hello, then reads the local agents' memory. After a run of the
/// same session, the `warm` agents (told Next) have `faults.restart_join_s` to say hello again;
/// those that do not, and the `fresh` ones whose processes ended with the last run, get new
/// processes, which join like the first run's.
fn join(
    link: &mut ProcessLink<'_>,
    ids: &[u32],
    opts: &super::WorldOptions,
    since: Instant,
    warm: &[u32],
    fresh: &[u32],
    restart_join: Duration,
) -> Result<Joined> {
    if !fresh.is_empty() {
        link.replace(fresh)?;
    }
    if !warm.is_empty() {
        let failed = link.join_warm(warm, restart_join)?;
        if !failed.is_empty() {
            tracing::warn!(
                "agents {}: did not say hello for the next run within faults.restart_join_s (or ended); started afresh",
                super::session::compact_ids(&failed)
            );
            link.replace(&failed)?;
        }
    }
    link.join(ids)?;
    let startup_s = since.elapsed().as_secs_f64();
    if !opts.quiet {
        tracing::info!("{} agents joined run `{}` in {:.3} s", ids.len(), opts.run_id, startup_s);
    }
    Ok(Joined::measure(link, ids, opts, startup_s))
}

/// The run's ticks, lockstep or real time, each recorded by the writer.
fn tick(
    link: &mut ProcessLink<'_>,
    writer: &mut RunWriter,
    r: &RunRequest<'_>,
    opts: &super::WorldOptions,
    cfg: LinkConfig,
    replay: Option<Replaying>,
) -> Result<Ticked> {
    let (s, ic) = (r.scenario, r.ic);
    let mut world = World::new(s, ic);
    let mut rt = RealtimeStats::default();
    let mut herald = Herald::new(writer, ic.mrvs.len(), s.dt, opts.announce);
    let end = match (opts.realtime, replay) {
        (None, Some(p)) => {
            let mut replaying = ReplayLink::new(link, p.plan, p.stops);
            run_lockstep(&mut world, s.ticks(), &mut replaying, r.plan, &mut herald)
        }
        (None, None) => run_lockstep(&mut world, s.ticks(), link, r.plan, &mut herald),
        (Some(_), _) => {
            let period = cfg.realtime_period.unwrap_or_default();
            let pace = Pace { period, silent_after: opts.deadline };
            run_realtime(&mut world, s.ticks(), link, r.plan, &mut herald, pace, &mut rt)
        }
    };
    let tally = herald.into_tally();
    let end = match end {
        Ok(e) => e,
        Err(e) if world::AgentLink::interrupted(link) => {
            tracing::warn!("stopped during a tick: {e}");
            RunEnd::Interrupted { last_tick: world.tick().saturating_sub(1) }
        }
        Err(e) => return Err(e.into()),
    };
    Ok(Ticked { world, end, tally, rt })
}

/// What a real-time run's link writes down for `swarm replay`.
fn schedule_log(
    r: &RunRequest<'_>,
    spec: &runtime::spec::RunSpec,
    n: usize,
    opts: &super::WorldOptions,
    speedup: f64,
) -> Box<ScheduleLog> {
    Box::new(ScheduleLog::new(Schedule {
        format: runtime::schedule::FORMAT_VERSION,
        build: base::build_info::build_string(),
        run_id: opts.run_id.clone(),
        scenario_hash: spec.scenario_hash,
        variant: r.variant.map(String::from),
        mrvs: n as u32,
        period_ns: (r.scenario.dt / speedup * 1e9) as u64,
        argv: opts.invocation.0.clone(),
        cwd: opts.invocation.1.clone(),
        ..Schedule::default()
    }))
}
