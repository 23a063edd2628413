//! Hellos: every agent at the start, and a restarted one (lockstep waits; real time tends it).

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use ipc::Command;
use world::faults::FaultAction;
use world::scheduler::{Failure, FailureKind, LinkError};

use super::{ProcessLink, SLICE};

impl ProcessLink<'_> {
    /// Waits until every agent in `ids` has said hello. Hellos are taken from the agents whose
    /// wake events fire; a full sweep (and the check for agents that died early) runs every
    /// 50 ms, so joining stays O(N) for a thousand agents.
    pub fn join(&mut self, ids: &[u32]) -> Result<(), LinkError> {
        self.join_within(ids, self.cfg.join_timeout)
    }

    /// [`Self::join`] with a deadline of its own (a restart's, `faults.restart_join_s`).
    pub(super) fn join_within(&mut self, ids: &[u32], timeout: Duration) -> Result<(), LinkError> {
        self.join_until(ids, timeout, false).map(|_| ())
    }

    /// The hellos of warm agents told the next run begins ([`ipc::Kind::Next`]): waits up to
    /// `timeout` and returns the agents that did not say hello in time or ended meanwhile, for
    /// the caller to replace with fresh processes (an agent that does not serve the boundary
    /// costs its run nothing but this wait).
    pub fn join_warm(&mut self, ids: &[u32], timeout: Duration) -> Result<Vec<u32>, LinkError> {
        self.join_until(ids, timeout, true)
    }

    /// Ends the processes of the agents `ids` that still run and starts fresh ones for this
    /// run, which owe their hellos like any other (warm agents that failed the boundary, or
    /// whose last run ended with a failure).
    pub fn replace(&mut self, ids: &[u32]) -> Result<(), LinkError> {
        for &id in ids {
            if !self.agents[id as usize].is_dead() {
                let _ = self.sup.apply(id, FaultAction::Kill);
            }
            self.agents[id as usize] = super::Slot::default();
        }
        self.forget_owners(ids);
        self.sup.spawn_fresh(ids)
    }

    /// Waits until every agent in `ids` has said hello or `timeout` passed. `lenient`: an agent
    /// that ends or misses the deadline is returned, not an error. The files of the agents that
    /// joined are guarded from then on.
    fn join_until(&mut self, ids: &[u32], timeout: Duration, lenient: bool) -> Result<Vec<u32>, LinkError> {
        let ended = self.wait_for_hellos(ids, timeout, lenient)?;
        self.refresh_guard();
        Ok(ended)
    }

    fn wait_for_hellos(&mut self, ids: &[u32], timeout: Duration, lenient: bool) -> Result<Vec<u32>, LinkError> {
        let started = Instant::now();
        let mut scratch = vec![Command::default(); self.cfg.mrvs as usize];
        let mut last_sweep = Instant::now();
        let mut ended: Vec<u32> = Vec::new();
        let missing = |link: &Self, ended: &[u32]| -> Vec<u32> {
            ids.iter().copied().filter(|&id| !link.agents[id as usize].has_joined() && !ended.contains(&id)).collect()
        };
        let all_in = |link: &Self, ended: &[u32]| {
            ids.iter().all(|&id| link.agents[id as usize].has_joined() || ended.contains(&id))
        };
        if all_in(self, &ended) {
            return Ok(ended);
        }
        loop {
            self.ports.offer_spec();
            // Fork servers answer and fork while agents join: their answer is looked for each
            // millisecond until it comes.
            self.sup.tend();
            let slice = if self.sup.expects_word() { Duration::from_millis(1) } else { SLICE };
            let woke = self.wait_once(slice, 0, &mut scratch)?;
            if woke && all_in(self, &ended) {
                return Ok(ended);
            }
            if last_sweep.elapsed() < Duration::from_millis(50) {
                continue;
            }
            last_sweep = Instant::now();
            for &id in ids {
                if !self.agents[id as usize].has_joined() {
                    self.drain(id, 0, &mut scratch)?;
                }
            }
            if missing(self, &ended).is_empty() {
                return Ok(ended);
            }
            self.scratch.reaped.clear();
            self.sup.reap(&mut self.scratch.reaped);
            let gone: Vec<(u32, crate::launcher::End)> = self
                .scratch
                .reaped
                .iter()
                .filter(|(id, _)| ids.contains(id) && !self.agents[*id as usize].has_joined())
                .cloned()
                .collect();
            for (id, how) in gone {
                if lenient {
                    self.agents[id as usize].died(Some(how.to_string()));
                    ended.push(id);
                    continue;
                }
                let said = match &self.agents[id as usize].refusal {
                    Some(why) => format!("agent {id} was refused ({why}) and ended ({how})"),
                    None => format!("agent {id} ended ({how}) before it joined the run; its message is above"),
                };
                return Err(if how.refused_the_run() { LinkError::Refused(said) } else { LinkError::Agents(said) });
            }
            if self.stop.load(Ordering::Relaxed) {
                return Err(LinkError::Interrupted("agents were joining"));
            }
            if started.elapsed() > timeout {
                let missing = missing(self, &ended);
                if lenient {
                    ended.extend(missing);
                    return Ok(ended);
                }
                let refused: Vec<String> = missing
                    .iter()
                    .filter_map(|&id| self.agents[id as usize].refusal.as_ref().map(|why| format!("agent {id}: {why}")))
                    .collect();
                let hints: Vec<String> = missing.iter().filter_map(|&id| self.sup.join_hint(id)).take(4).collect();
                let mut why =
                    if refused.is_empty() { String::new() } else { format!(" (refused: {})", refused.join("; ")) };
                if !hints.is_empty() {
                    why = format!("{why}; {}", hints.join("; "));
                }
                return Err(LinkError::Agents(format!(
                    "agents {missing:?} did not join within {} s{why}",
                    timeout.as_secs_f64()
                )));
            }
        }
    }

    /// Real time: takes the hellos of restarted agents; one that joined is back (its MRV moves
    /// again, `revived`), one that ended or missed its deadline is a failed restart.
    pub(super) fn tend_joining(&mut self, tick: u64) -> Result<(), LinkError> {
        if self.joining.is_empty() {
            return Ok(());
        }
        let mut scratch = vec![Command::default(); self.cfg.mrvs as usize];
        let now = Instant::now();
        let mut k = 0;
        while k < self.joining.len() {
            let (id, deadline) = self.joining[k];
            let i = id as usize;
            self.drain(id, tick, &mut scratch)?;
            let failed = if self.agents[i].has_joined() {
                self.pending.revived.push(id);
                self.refresh_guard();
                None
            } else if self.agents[i].is_dead() {
                Some((world::RestartCause::Exit, "it ended before it joined"))
            } else if now > deadline {
                let _ = self.sup.apply(id, FaultAction::Kill);
                self.agents[i].mark_dead();
                Some((world::RestartCause::JoinTimeout, "no hello within faults.restart_join_s"))
            } else {
                k += 1;
                continue;
            };
            self.joining.swap_remove(k);
            if let Some((cause, why)) = failed {
                tracing::warn!(
                    "agent {id}: tick {tick}: the restarted agent did not join ({why}); its MRV stays frozen"
                );
                self.agents[i].stats.ended = Some(format!("restart failed: {why}"));
                self.pending.failures.push(Failure {
                    id,
                    kind: FailureKind::RestartFailed(cause),
                    detected_by: world::Detector::Restart,
                    latency: Duration::ZERO,
                });
            }
        }
        Ok(())
    }
}
