//! The end of one run: the agents' ends (an `ended` row for each that failed at the stop), the
//! closing line, and `summary.json`'s `processes`.

use std::collections::BTreeMap;

use anyhow::Result;

use ipc::Wake;
use model::Scenario;
use outputs::summary::{AgentProcess, BridgeInfo, CommandAge, Processes, RealtimeInfo};
use outputs::writer::RunWriter;
use runtime::launcher::{AgentHome, AgentSupervisor};
use runtime::process_link::ProcessLink;
use runtime::realtime::RealtimeStats;
use world::{Event, EventKind, RunEnd};

use super::WorldOptions;
use super::herald::Tally;

/// What the tick loop leaves: the world, how the run ended, the agents' tally and real time's
/// figures.
pub(super) struct Ticked {
    pub(super) world: world::World,
    pub(super) end: RunEnd,
    pub(super) tally: Tally,
    pub(super) rt: RealtimeStats,
}

/// What the link counted, taken before it goes.
pub(super) struct LinkEnd {
    pub(super) dropped: BTreeMap<ipc::DropReason, u64>,
    pub(super) refused: u64,
    pub(super) stray_refusals: u64,
    pub(super) stats: Vec<runtime::process_link::AgentStats>,
    pub(super) late_applied: u64,
    /// A replay: the agents that ended the recorded run with another status than 0.
    pub(super) recorded_ends: Option<Vec<(u32, String)>>,
}

impl LinkEnd {
    pub(super) fn of(
        link: &mut ProcessLink<'_>,
        opts: &WorldOptions,
        recorded_ends: Option<Vec<(u32, String)>>,
    ) -> Self {
        let stats = link.all_stats();
        let late_applied = if opts.realtime.is_some() { stats.iter().map(|st| st.late).sum() } else { 0 };
        let counts = link.take_counts();
        Self {
            dropped: counts.dropped,
            refused: counts.refused,
            stray_refusals: counts.stray_refusals,
            stats,
            late_applied,
            recorded_ends,
        }
    }
}

/// One run's end as [`summarise`] reads it.
pub(super) struct RunEnded<'a> {
    pub(super) scenario: &'a Scenario,
    pub(super) opts: &'a WorldOptions,
    pub(super) agent_ids: &'a [u32],
    pub(super) wake: Wake,
    pub(super) joined: super::run::Joined,
    pub(super) ticked: &'a Ticked,
    pub(super) link: LinkEnd,
    /// How the agents told Stop ended (`exit 0`, `signal 9`); the agents that serve the next
    /// run of a session are not among them.
    pub(super) ended: BTreeMap<u32, runtime::launcher::End>,
    /// What kept the agents out of each other's shared memory.
    pub(super) isolation: outputs::summary::Isolation,
}

/// The agents' ends (an `ended` row for each that failed at the stop), the closing line, and
/// `summary.json`'s `processes`; the bad ends, for `schedule.bin`.
pub(super) fn summarise(
    writer: &mut RunWriter,
    sup: &AgentSupervisor,
    r: RunEnded<'_>,
) -> Result<(Processes, Vec<(u32, String)>)> {
    let (s, opts, ticked, link) = (r.scenario, r.opts, r.ticked, &r.link);
    // An agent that ends its run with another status than 0 (the Python kit's 4: some ticks
    // held after an error) or had to be killed at the end failed too.
    let bad_ends: Vec<(u32, String)> = match &link.recorded_ends {
        // A replay's agents end as the recorded run's did (one stopped by hand at the end was
        // killed there; its replayed twin was never stopped).
        Some(recorded) => recorded.clone(),
        None => r
            .ended
            .iter()
            .filter(|(id, end)| link.stats[**id as usize].ended.is_none() && !end.is_clean())
            .map(|(id, end)| (*id, end.to_string()))
            .collect(),
    };
    let last_tick = ticked.end.last_tick(s.ticks());
    for (id, how) in &bad_ends {
        if opts.announce {
            tracing::warn!("agent {id}: ended with {how} after the run's stop (its own lines above, if any, say why)");
        }
        let e = Event::at(last_tick, last_tick as f64 * s.dt, *id, EventKind::Ended, world::Cause::Ended(how.clone()));
        world::TickSink::event(writer, &e)?;
    }
    if opts.announce && !opts.quiet {
        tracing::info!("{}", ticked.tally.closing_line(&link.dropped, link.late_applied, bad_ends.len()));
        if link.stray_refusals > 0 {
            let n = link.stray_refusals;
            tracing::info!("{n} refusal events came from processes that are no refused agent (not counted)");
        }
    }
    let agents = agent_rows(writer, sup, &r);
    let unplanned_failures = ticked.tally.unplanned() + bad_ends.len() as u64;
    Ok((processes(writer, sup, &r, agents, unplanned_failures), bad_ends))
}

/// One `processes.agents` row per agent.
fn agent_rows(writer: &RunWriter, sup: &AgentSupervisor, r: &RunEnded<'_>) -> Vec<AgentProcess> {
    let ages = writer.command_ages();
    r.agent_ids
        .iter()
        .map(|&id| {
            let st = &r.link.stats[id as usize];
            let home = sup.home(id).unwrap_or(AgentHome::Spawned);
            // An agent the world spawned and did not see end is still running.
            let unseen = if home == AgentHome::Spawned { "running" } else { home.name() };
            let (held_runs, held_ticks) = r.ticked.tally.held_by(id);
            let pss = r.joined.pss.get(&id).copied();
            AgentProcess {
                id,
                pid: st.pid,
                ticks_answered: st.answered,
                late: st.late,
                missed: st.missed,
                restarts: st.restarts,
                dropped: st.dropped,
                extra_wakes: st.extra_wakes,
                bad_values: st.bad_values,
                // How the link saw it end, else how the supervisor did at the stop, else what it
                // is when nobody saw it end.
                ended: st
                    .ended
                    .clone()
                    .or_else(|| r.ended.get(&id).map(ToString::to_string))
                    .unwrap_or_else(|| unseen.into()),
                rss_kib: r.joined.rss.get(&id).copied(),
                pss_kib: pss.map(|p| p.0),
                private_kib: pss.map(|p| p.1),
                program: sup.program_of(id),
                held_runs,
                held_ticks,
                command_age: CommandAge::from_histogram(&ages[id as usize]),
            }
        })
        .collect()
}

/// `summary.json`'s `processes`.
fn processes(
    writer: &RunWriter,
    sup: &AgentSupervisor,
    r: &RunEnded<'_>,
    agents: Vec<AgentProcess>,
    unplanned_failures: u64,
) -> Processes {
    let opts = r.opts;
    let bridges: Vec<BridgeInfo> = opts
        .bridges
        .iter()
        .zip(sup.bridge_restarts())
        .map(|(b, restarts)| BridgeInfo { listen: b.listen.clone(), agents: b.ids.clone(), restarts })
        .collect();
    let all_commands = !r.agent_ids.is_empty()
        && r.agent_ids.iter().all(|&id| sup.home(id) == Some(AgentHome::Spawned) && sup.commands_cover(id));
    let rt = &r.ticked.rt;
    Processes {
        mode: opts.engine().of_processes().name().into(),
        run_id: opts.run_id.clone(),
        wake: r.wake.to_string(),
        agent_executable: if all_commands { "--agent-command".into() } else { sup.agent_executable() },
        command_age: Processes::command_age_of(writer.command_ages()),
        unplanned_failures,
        isolation: r.isolation,
        startup_s: r.joined.startup_s,
        agents,
        dropped: Processes::dropped_by_name(&r.link.dropped),
        refused_publishers: r.link.refused,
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
