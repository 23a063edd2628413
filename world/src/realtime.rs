//! Real time: the world ticks on the wall clock every `dt / speedup` and applies each agent's
//! newest command (zero-order hold). Answers that miss their tick are counted (`late`,
//! `missed`) per agent; an agent silent for longer than the deadline is frozen as in lockstep.

use std::time::{Duration, Instant};

use crate::faults::FaultPlan;
use crate::process::ProcessLink;
use crate::scheduler::{FailureKind, LinkError, RunEnd, TickSink, run_ticks};
use crate::world::World;

/// Runs ticks `0..=ticks` with one tick every `period` of wall time.
pub fn run_realtime(
    world: &mut World,
    ticks: u64,
    link: &mut ProcessLink<'_>,
    plan: &FaultPlan,
    sink: &mut dyn TickSink,
    period: Duration,
    silent_after: Duration,
) -> Result<RunEnd, LinkError> {
    let n = world.len();
    let start = Instant::now();
    let mut fresh = vec![false; n];
    let mut last_fresh = vec![Instant::now(); n];
    let mut was_active = vec![false; n];
    run_ticks(world, ticks, link, plan, sink, &mut |link, k, to, samples, commands, failures| {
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
        link.drain_silent(k, commands)?;
        link.publish(k, to, samples)?;
        fresh.iter_mut().for_each(|f| *f = false);
        let until = start + period * (k as u32 + 1).min(u32::MAX);
        link.collect_until(k, to, until, commands, &mut fresh, failures)?;
        let now = Instant::now();
        for &id in to {
            let i = id as usize;
            if fresh[i] {
                last_fresh[i] = now;
            } else if now.duration_since(last_fresh[i]) > silent_after && !failures.iter().any(|f| f.id == id) {
                link.mark_silent(id);
                failures.push(crate::scheduler::Failure {
                    id,
                    kind: FailureKind::Silent,
                    detected_by: "deadline",
                    latency: now.duration_since(last_fresh[i]),
                });
            }
        }
        Ok(())
    })
}
