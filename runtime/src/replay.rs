//! `swarm replay`: a real-time run again, in lockstep, under the schedule it recorded
//! ([`crate::schedule`]).
//!
//! Tick `k`: every agent gets exactly the samples it answered in the recording (the real ones
//! of its active MRV, the blank ones it answered while its MRV stood frozen), and the world
//! waits for each answer as lockstep does; then every MRV executes the command the recording
//! says it executed (its answer to `k`, a late answer to an earlier tick, or what it held), and
//! every failure, revival and planned fault comes at its recorded tick with its recorded
//! latency. The replayed agents' own failures are not the run's: one that dies or stays silent
//! where the recording has its answer ends the replay with a line that says so.

use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use ipc::Command;
use world::faults::FaultAction;
use world::scheduler::{AgentLink, Asked, Failure, FailureKind, LinkError};

use crate::process_link::ProcessLink;
use crate::schedule::Schedule;

/// A planned fault as the recorded run carried it out.
#[derive(Debug)]
struct Planned {
    tick: u64,
    mrv: u32,
    action: String,
    /// The latency measured, or the cause of a failed restart.
    outcome: Result<Option<Duration>, world::RestartCause>,
    joins_later: bool,
}

/// A [`Schedule`] indexed by tick; each entry is taken when its tick is replayed.
#[derive(Debug, Default)]
pub struct ReplayPlan {
    applied: HashMap<(u64, u32), Option<u64>>,
    unanswered: HashSet<(u32, u64)>,
    blanks: BTreeMap<u64, Vec<u32>>,
    failures: BTreeMap<u64, Vec<Failure>>,
    revivals: BTreeMap<u64, Vec<u32>>,
    injections: VecDeque<Planned>,
    /// The recorded run ended (Ctrl-C) after this tick, before its last.
    pub last_tick: Option<u64>,
}

impl ReplayPlan {
    /// Indexes `s`; an entry this build cannot read is refused with what it is.
    pub fn new(s: &Schedule) -> Result<Self, String> {
        let mut p = ReplayPlan {
            applied: s.applied.iter().map(|a| ((a.tick, a.mrv), a.answer)).collect(),
            unanswered: s.unanswered.iter().copied().collect(),
            last_tick: s.last_tick,
            ..ReplayPlan::default()
        };
        for &(id, t) in &s.blank_answers {
            p.blanks.entry(t).or_default().push(id);
        }
        for f in &s.failures {
            let failure = f.failure().map_err(|e| format!("failure of MRV {} at tick {}: {e}", f.mrv, f.tick))?;
            p.failures.entry(f.tick).or_default().push(failure);
        }
        for &(t, id) in &s.revivals {
            p.revivals.entry(t).or_default().push(id);
        }
        for j in &s.injections {
            let outcome = match &j.outcome {
                Ok(ns) => Ok(ns.map(Duration::from_nanos)),
                Err(c) => Err(world::RestartCause::from_name(c)
                    .ok_or_else(|| format!("restart of MRV {} at tick {}: unknown failure `{c}`", j.mrv, j.tick))?),
            };
            let (tick, mrv, action, joins_later) = (j.tick, j.mrv, j.action.clone(), j.joins_later);
            p.injections.push_back(Planned { tick, mrv, action, outcome, joins_later });
        }
        Ok(p)
    }
}

/// How the replay stops before its end: at a tick (`--until`), or at the first divergence.
#[derive(Debug, Clone, Default)]
pub struct ReplayStops {
    /// `--until TICK`: pause after this tick's exchange, every agent alive, until Ctrl-C.
    pub until: Option<u64>,
    /// Set (by the divergence check) when the replay is to end after the current tick.
    pub halt: Arc<AtomicBool>,
}

/// The [`AgentLink`] of a replay: a lockstep [`ProcessLink`] driven by the recorded schedule.
pub struct ReplayLink<'l, 'a> {
    inner: &'l mut ProcessLink<'a>,
    plan: ReplayPlan,
    stops: ReplayStops,
    /// Per agent: the answers the replay got, by the tick they answer (pruned below the
    /// newest one applied).
    answers: Vec<BTreeMap<u64, Command>>,
    scratch: Vec<Command>,
    fed: Vec<u32>,
    found: Vec<Failure>,
    /// Agents whose recorded process is gone (died, killed, an intruder): never fed again.
    gone: Vec<bool>,
    tick: Option<u64>,
    joins_later: Vec<bool>,
    discard: Vec<u32>,
}

impl<'l, 'a> ReplayLink<'l, 'a> {
    pub fn new(inner: &'l mut ProcessLink<'a>, plan: ReplayPlan, stops: ReplayStops) -> Self {
        let n = inner.mrvs() as usize;
        Self {
            inner,
            plan,
            stops,
            answers: vec![BTreeMap::new(); n],
            scratch: vec![Command::default(); n],
            fed: Vec::with_capacity(n),
            found: Vec::new(),
            gone: vec![false; n],
            tick: None,
            joins_later: vec![false; n],
            discard: Vec::new(),
        }
    }

    /// The replayed agent of `id` is not the run's any more: end its process.
    fn end_agent(&mut self, id: u32, tick: u64) {
        if !std::mem::replace(&mut self.gone[id as usize], true) {
            let _ = self.inner.inject(FaultAction::Kill, id, tick);
        }
    }

    /// `--until`: every agent waits for its next sample until Ctrl-C.
    fn pause(&mut self, tick: u64) {
        let pids: Vec<String> = (0..self.inner.mrvs())
            .filter(|&id| !self.gone[id as usize])
            .filter_map(|id| self.inner.stats(id).pid.map(|p| format!("{id}:{p}")))
            .collect();
        eprintln!(
            "replay paused after tick {tick} (t = {:.1} s): every agent process is alive and waits for its next sample. \
             Attach a debugger to the one you study (`gdb -p PID`; a Python agent: `py-spy dump --pid PID`, or $MRV_PDB, \
             docs/replay.md); Enter goes on (and the world then waits for every answer as long as it takes), Ctrl-C ends \
             the replay and writes its folder up to this tick.",
            tick as f64 * self.inner.config().dt
        );
        eprintln!("agent:pid {}", pids.join(" "));
        // A line on stdin (Enter) goes on, and so does a stdin that ends (no terminal: nobody
        // could press Enter); the thread is left blocked on stdin if nothing comes.
        let resume = Arc::new(AtomicBool::new(false));
        let flag = resume.clone();
        let _ = std::thread::Builder::new().name("replay-resume".into()).spawn(move || {
            let mut line = String::new();
            match std::io::stdin().read_line(&mut line) {
                Ok(0) => {
                    eprintln!("replay: stdin is closed (no terminal to press Enter in): going on");
                    flag.store(true, Ordering::Relaxed);
                }
                Ok(_) => flag.store(true, Ordering::Relaxed),
                Err(e) => eprintln!("replay: stdin cannot be read ({e}); Ctrl-C ends the replay here"),
            }
        });
        while !self.inner.stopping() && !resume.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(20));
        }
        if resume.load(Ordering::Relaxed) {
            // A debugger may hold an agent in the ticks that follow: the world waits for it.
            self.inner.wait_without_deadline();
            eprintln!(
                "replay goes on from tick {} (the world now waits for every answer as long as it takes)",
                tick + 1
            );
        }
    }
}

impl AgentLink for ReplayLink<'_, '_> {
    fn exchange(
        &mut self,
        asked: Asked<'_>,
        commands: &mut [Command],
        failures: &mut Vec<Failure>,
    ) -> Result<(), LinkError> {
        let Asked { tick: k, to, samples, inboxes } = asked;
        self.tick = Some(k);
        self.fed.clear();
        for &id in to {
            if !self.plan.unanswered.remove(&(id, k)) && !self.gone[id as usize] {
                self.fed.push(id);
            }
        }
        let mut blanks = self.plan.blanks.remove(&k).unwrap_or_default();
        blanks.retain(|&id| !self.gone[id as usize]);
        let mut all = self.fed.clone();
        all.extend(&blanks);
        for &id in &all {
            self.scratch[id as usize].header.tick = u64::MAX;
        }
        if !blanks.is_empty() {
            self.inner.blank_next_publish(blanks);
        }
        self.inner.publish(k, &self.fed, samples, inboxes)?;
        self.found.clear();
        self.inner.gather(k, &all, &mut self.scratch, &mut self.found)?;
        self.inner.take_drops(&mut self.found);
        if self.inner.stopping() {
            // Cut short: the tick is not recorded (its answers are not all in), so the frames
            // compared are only whole ones, and a Ctrl-C is no divergence.
            return Err(LinkError::Interrupted("replaying a tick"));
        }
        for f in &self.found {
            let what = match f.kind {
                // It answered, with what the world drops; the recording says what followed. An
                // intruder or a stranger the replay's own sweep found is the recording's to say
                // (at its tick); only an agent that does not answer stops the replay.
                FailureKind::Dropped(_) | FailureKind::Intruder { .. } | FailureKind::Stranger { .. } => continue,
                FailureKind::Died => "died",
                FailureKind::Silent => "stayed silent past --deadline-ms",
                _ => "failed",
            };
            return Err(LinkError::Agents(format!(
                "replay: agent {} {what} at tick {k} (detected by {}), where the recording has its answer; the replay cannot go on as recorded",
                f.id, f.detected_by
            )));
        }
        for &id in &all {
            let c = self.scratch[id as usize];
            if c.header.tick == k {
                self.answers[id as usize].insert(k, c);
            }
        }
        for &id in to {
            let i = id as usize;
            let answer = match self.plan.applied.remove(&(k, id)) {
                None => k,
                Some(None) => continue,
                Some(Some(a)) => a,
            };
            let Some(c) = self.answers[i].get(&answer) else {
                return Err(LinkError::Agents(format!(
                    "replay: MRV {id} at tick {k}: the recording applies its agent's answer to tick {answer}, which the replayed agent did not give (its answer was dropped, or it never got that sample)"
                )));
            };
            commands[i] = *c;
            // Commands only move forward: older answers are never applied again.
            self.answers[i].retain(|&t, _| t >= answer);
        }
        if let Some(recorded) = self.plan.failures.remove(&k) {
            for f in recorded {
                if matches!(f.kind, FailureKind::Died | FailureKind::Intruder { .. }) {
                    self.end_agent(f.id, k);
                }
                let what = match f.kind {
                    FailureKind::Died => Some("died"),
                    FailureKind::Silent => Some("fell silent"),
                    _ => None,
                };
                if let Some(what) = what
                    && self.inner.config().announce
                {
                    tracing::warn!(
                        "agent {}: tick {k} (t = {:.1} s): {what} in the recorded run (detected by {}): replayed here, its MRV stands frozen",
                        f.id,
                        k as f64 * self.inner.config().dt,
                        f.detected_by
                    );
                }
                failures.push(f);
            }
        }
        if self.stops.until == Some(k) {
            self.pause(k);
        }
        Ok(())
    }

    fn inject(&mut self, action: FaultAction, id: u32, tick: u64) -> Result<Option<Duration>, LinkError> {
        let at = self.plan.injections.iter().position(|j| j.tick == tick && j.mrv == id && j.action == action.name());
        let Some(j) = at.and_then(|at| self.plan.injections.remove(at)) else {
            return Err(LinkError::Agents(format!(
                "replay: the run plans `{}` of agent {id} at tick {tick}, which the recording does not have (was the scenario or a fault flag changed?)",
                action.name()
            )));
        };
        self.joins_later[id as usize] = j.joins_later;
        let latency =
            j.outcome.map_err(|cause| LinkError::RestartFailed { cause, detail: "as in the recorded run".into() })?;
        match action {
            FaultAction::Kill => self.end_agent(id, tick),
            FaultAction::Restart => {
                self.inner.inject(FaultAction::Restart, id, tick)?;
                self.gone[id as usize] = false;
            }
            // A stopped agent's answers (its backlog after the continue) are in the schedule.
            FaultAction::Stop | FaultAction::Continue => {}
        }
        Ok(latency)
    }

    fn revived(&mut self, out: &mut Vec<u32>) {
        // The replayed agents' own revivals are not the run's: the recorded ones are.
        self.discard.clear();
        self.inner.revived(&mut self.discard);
        if let Some(ids) = self.tick.and_then(|k| self.plan.revivals.remove(&k)) {
            out.extend(ids);
        }
    }

    fn interrupted(&self) -> bool {
        let ended = matches!((self.tick, self.plan.last_tick), (Some(k), Some(last)) if k >= last);
        self.inner.stopping() || self.stops.halt.load(Ordering::Relaxed) || ended
    }

    fn retire(&mut self, id: u32, in_row: u32, tick: u64) {
        self.inner.retire(id, in_row, tick);
    }

    fn joins_later(&self, id: u32) -> bool {
        self.joins_later[id as usize]
    }
}
