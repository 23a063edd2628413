//! Real time: the world ticks on the wall clock every `dt / speedup` and applies each agent's
//! newest valid command, whatever tick it answered (zero-order hold: a robot executes the
//! newest command it has). Ticks without this tick's answer are counted (`missed`), late
//! commands applied too (`late`), and the age of every applied command is recorded; an agent
//! with no valid command for longer than the deadline is frozen as in lockstep.
//!
//! Two rules keep the count about the agents, not about the world or the machine:
//! - The clock starts when every agent has answered tick 0 (exchanged as in lockstep): the
//!   first sample of a fresh process costs page faults and cold caches, which at 250× missed
//!   the first dozen ticks.
//! - When the world itself starts a tick more than half a period late (its core was taken:
//!   measured on this VM, the hypervisor preempts a vCPU for 1-14 ms a few times a second), it
//!   does not squeeze the next ticks to catch up, which made every agent miss them: it shifts
//!   its schedule by the slip and counts an overrun ([`RealtimeStats`]).

use std::time::{Duration, Instant};

use ipc::Command;

use crate::process_link::ProcessLink;
use crate::schedule::{Applied, FailureRecord, ScheduleLog};
use world::World;
use world::faults::FaultPlan;
use world::scheduler::{AgentLink, Asked, Failure, FailureKind, LinkError, RunEnd, TickSink, run_ticks};

/// What real time measured of the world itself.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RealtimeStats {
    /// The wall-clock tick (`dt / speedup`).
    pub period: Duration,
    /// Ticks the world started more than half a period late, so the schedule was shifted.
    pub overruns: u64,
    /// The sum of those shifts.
    pub slip: Duration,
    /// The largest single shift.
    pub max_slip: Duration,
}

/// The wall clock of a real-time run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pace {
    /// The wall-clock tick (`dt / speedup`).
    pub period: Duration,
    /// An agent without a fresh command for this long is silent (`--deadline-ms`).
    pub silent_after: Duration,
}

/// Runs ticks `0..=ticks` with one tick every `pace.period` of wall time; what real time
/// measured of the world itself goes into `stats`.
pub fn run_realtime<'a>(
    world: &mut World,
    ticks: u64,
    link: &mut ProcessLink<'a>,
    plan: &FaultPlan,
    sink: &mut dyn TickSink,
    pace: Pace,
    stats: &mut RealtimeStats,
) -> Result<RunEnd, LinkError> {
    let Pace { period, silent_after } = pace;
    let n = world.len();
    *stats = RealtimeStats { period, ..RealtimeStats::default() };
    // Tick k is due at `anchor + k·period`, and its answers at `anchor + (k+1)·period`.
    let mut anchor = Instant::now();
    let mut fresh = vec![false; n];
    let mut last_fresh = vec![Instant::now(); n];
    let mut was_active = vec![false; n];
    let mut exchange = |link: &mut ProcessLink<'a>,
                        asked: Asked<'_>,
                        commands: &mut [Command],
                        failures: &mut Vec<Failure>|
     -> Result<(), LinkError> {
        let Asked { tick: k, to, samples, inboxes } = asked;
        let now = Instant::now();
        for &id in to {
            // A newly (re)joined agent starts its silence clock now.
            if !was_active[id as usize] {
                last_fresh[id as usize] = now;
            }
        }
        was_active.iter_mut().for_each(|a| *a = false);
        for &id in to {
            was_active[id as usize] = true;
        }
        if k == 0 {
            link.exchange(asked, commands, failures)?;
            let now = Instant::now();
            last_fresh.iter_mut().for_each(|t| *t = now);
            anchor = now - period;
            return Ok(());
        }
        let due = anchor + period.saturating_mul(k.min(u64::from(u32::MAX)) as u32);
        let late_by = now.saturating_duration_since(due);
        if late_by > period / 2 {
            anchor += late_by;
            stats.overruns += 1;
            stats.slip += late_by;
            stats.max_slip = stats.max_slip.max(late_by);
        }
        link.drain_silent(k, commands)?;
        link.publish(k, to, samples, inboxes)?;
        fresh.iter_mut().for_each(|f| *f = false);
        let until = anchor + period.saturating_mul((k + 1).min(u64::from(u32::MAX)) as u32);
        link.collect_until(k, to, until, commands, &mut fresh, failures)?;
        let now = Instant::now();
        for &id in to {
            let i = id as usize;
            if fresh[i] {
                last_fresh[i] = now;
            } else if now.duration_since(last_fresh[i]) > silent_after && !failures.iter().any(|f| f.id == id) {
                link.mark_silent(id);
                failures.push(Failure {
                    id,
                    kind: FailureKind::Silent,
                    detected_by: world::Detector::Deadline,
                    latency: now.duration_since(last_fresh[i]),
                });
            }
        }
        Ok(())
    };
    // Each agent's count of applied commands before the exchange: a hold is one that did not
    // grow (the world's own count; an agent's tick and send time are its claims, and an agent
    // that leaves `sent_ns` zero answers tick 0 with the very header of the command it holds).
    let mut before: Vec<u64> = vec![0; n];
    let mut asked: Vec<(u32, bool)> = Vec::with_capacity(n);
    run_ticks(world, ticks, link, plan, sink, &mut |link, out, commands, failures| {
        let Asked { tick: k, to, .. } = out;
        if link.schedule_log().is_none() {
            return exchange(link, out, commands, failures);
        }
        for &id in to {
            before[id as usize] = link.applied_count(id);
        }
        let result = exchange(link, out, commands, failures);
        asked.clear();
        asked.extend(to.iter().map(|&id| (id, link.applied_count(id) != before[id as usize])));
        if let Some(log) = link.schedule_log() {
            note_schedule(log, k, &asked, commands, failures);
        }
        result
    })
}

/// What the exchange of tick `k` decided, in the schedule: each command applied that is not
/// the answer to `k` (`to`: each MRV asked, and whether a command of its agent was applied in
/// the exchange), and every failure.
fn note_schedule(log: &mut ScheduleLog, k: u64, to: &[(u32, bool)], commands: &[Command], failures: &[Failure]) {
    for &(id, new) in to {
        let h = &commands[id as usize].header;
        let answer = match (new, h.tick == k) {
            (false, _) => None,
            (true, true) => continue,
            (true, false) => Some(h.tick),
        };
        log.schedule.applied.push(Applied { tick: k, mrv: id, answer });
    }
    log.schedule.failures.extend(failures.iter().map(|f| FailureRecord::of(k, f)));
}
