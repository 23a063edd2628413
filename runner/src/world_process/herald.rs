//! The world process's tick sink: every event recorded by the run's writer, counted, and said
//! on stderr as it happens.

use std::collections::BTreeMap;

use outputs::writer::RunWriter;

/// The tick sink of a world process: the run's writer, and each agent event said on stderr as
/// it happens (deaths and drops are said by the link, which knows how and why).
pub(super) struct Herald<'w> {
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
    /// Per MRV: anything happened to its agent this run (every event but the scenario's lie).
    touched: Vec<bool>,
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

    /// Whether anything happened to MRV `id`'s agent this run.
    pub fn touched(&self, id: u32) -> bool {
        self.touched[id as usize]
    }

    /// Per MRV: `(runs, ticks)` of held replies.
    pub(super) fn held_by(&self, id: u32) -> (u64, u64) {
        self.held_by[id as usize]
    }

    pub(super) fn closing_line(&self, dropped: &BTreeMap<ipc::DropReason, u64>, late: u64, bad_ends: usize) -> String {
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
            parts.push(format!(
                "{} of held replies ({}: the agent's step failed or its controller was late)",
                model::text::count(self.held, "run"),
                model::text::count(self.held_ticks, "tick")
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
    pub(super) fn new(writer: &'w mut RunWriter, n: usize, dt: f64, announce: bool) -> Self {
        Self {
            writer,
            tally: Tally {
                stopped: vec![false; n],
                held_by: vec![(0, 0); n],
                touched: vec![false; n],
                ..Tally::default()
            },
            dt,
            announce,
        }
    }

    pub(super) fn into_tally(self) -> Tally {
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
        t.held_ticks += e.ticks();
        t.held_by[i].0 += 1;
        t.held_by[i].1 += e.ticks();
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
        use world::EventKind as K;
        let t = &mut self.tally;
        let i = e.agent as usize;
        if e.kind != K::Byzantine {
            t.touched[i] = true;
        }
        let at = format!("tick {} (t = {:.1} s)", e.tick, e.tick as f64 * self.dt);
        match e.kind {
            K::Died => t.died += 1,
            K::Silent if t.stopped[i] => {}
            K::Silent => {
                t.silent += 1;
                if self.announce {
                    tracing::warn!(
                        "agent {}: {at}: silent: no answer within the deadline; its MRV stands frozen until it answers again",
                        e.agent
                    );
                }
            }
            K::Revived => {
                t.revived += 1;
                if self.announce {
                    tracing::warn!("agent {}: {at}: revived: it answers again and its MRV moves on", e.agent);
                }
            }
            K::Faulty => t.faulty += 1,
            K::Dropped => t.dropped += 1,
            K::Held => self.held(e, &at),
            K::RestartFailed => t.restart_failed += 1,
            K::Intruder => t.intruder += 1,
            K::Stranger => t.stranger += 1,
            K::Ended => {}
            K::Byzantine => {
                if self.announce {
                    let lie = model::scenario::BeaconLie::from_name(&e.detected_by);
                    tracing::info!(
                        "agent {}: byzantine (`{}`): {} for the whole run",
                        e.agent,
                        e.detected_by,
                        lie.map_or("the world plays its lie", |l| l.said())
                    );
                }
            }
            K::Planned(action) => {
                t.planned += 1;
                t.stopped[i] = action == world::FaultAction::Stop;
                if self.announce {
                    tracing::info!("agent {}: {at}: {} (planned)", e.agent, action.name());
                }
            }
        }
        self.writer.event(e)
    }
}
