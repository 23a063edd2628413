//! What the link knows of one agent, and the transitions of its presence.

use std::time::Instant;

/// Per-agent process figures.
#[derive(Debug, Clone, Default)]
pub struct AgentStats {
    pub pid: Option<u32>,
    pub answered: u64,
    pub late: u64,
    pub missed: u64,
    pub restarts: u32,
    pub ended: Option<String>,
    /// Answers dropped on receipt (the MRV held its last valid command).
    pub dropped: u64,
    /// Wake events for this MRV beyond the first of each tick (an event names no sender: its
    /// agent's, or another process's in its name).
    pub extra_wakes: u64,
    /// Commands whose declared values were not what it declared (recorded as missing; the
    /// commands applied).
    pub bad_values: u64,
    pub(crate) last_seen: Option<Instant>,
}

/// Where an agent stands in the exchange.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) enum Turn {
    /// Nothing owed: it answered, or it got no sample (not joined, frozen by the plan, retired).
    #[default]
    Idle,
    /// It has this tick's sample and has not answered yet.
    Waiting,
    /// It missed a deadline and its MRV stands frozen; it gets blank samples, and its next
    /// valid answer revives it.
    Silent,
}

/// Where an agent's process stands in the run's life: started, in, or gone.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) enum Presence {
    /// Started (or restarted) and owing a hello.
    #[default]
    Starting,
    /// Said a valid hello since it was (re)started; `serves_runs`: its hello said it serves run
    /// after run ([`ipc::header_flags::SERVES_RUNS`]).
    Joined { serves_runs: bool },
    /// Its process is gone (reaped, found dead, killed, or reported by its bridge). `joined`: it
    /// had said hello; `bridge_report`: its bridge reported the death ([`ipc::Kind::Gone`]) and
    /// no failure has been raised for it yet.
    Dead { joined: bool, bridge_report: bool },
}

/// Whether the world asks an agent for answers: the fault plan may hold it, and what it did may
/// have put it out of the run for good.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) enum Standing {
    #[default]
    InRun,
    /// SIGSTOPped by the fault plan: no samples until its planned continue (so that it works
    /// through exactly the backlog its in-process twin does).
    Stopped,
    /// Its process opened another MRV's port and was killed: never asked again.
    Intruder,
    /// Frozen for the rest of the run (`faults.max_consecutive_drops`): never asked again.
    Retired,
}

/// What the world says about an agent at most once a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Notice {
    /// Its first answer dropped for this reason.
    Drop(ipc::DropReason),
    /// Real time: its first late command.
    Late,
    /// Its wake event flooded a tick.
    Flood,
    /// Its first command whose declared values were not what it declared.
    Values,
    /// Something about its declaration (refused, missing, changed at a restart).
    Declaration,
}

// A bit per drop reason below the four of the other notices.
const _: () = assert!(ipc::DropReason::ALL.len() <= 60);

impl Notice {
    fn bit(self) -> u64 {
        match self {
            Notice::Drop(r) => 1 << (r as u32),
            Notice::Values => 1 << 60,
            Notice::Declaration => 1 << 61,
            Notice::Late => 1 << 62,
            Notice::Flood => 1 << 63,
        }
    }
}

/// The notices already said of one agent.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Said(u64);

impl Said {
    /// True the first time `notice` is asked about (it is to be said now), false after.
    pub(crate) fn first(&mut self, notice: Notice) -> bool {
        let new = self.0 & notice.bit() == 0;
        self.0 |= notice.bit();
        new
    }
}

/// What the link knows of one agent.
#[derive(Debug, Clone, Default)]
pub(crate) struct Slot {
    pub(crate) turn: Turn,
    pub(crate) presence: Presence,
    pub(crate) standing: Standing,
    /// The tick of the last wake event for this MRV, and how many came in that tick.
    pub(crate) wake_tick: u64,
    pub(crate) wakes: u32,
    pub(crate) said: Said,
    /// Why its last hello was refused (protocol or scenario), for the join error.
    pub(crate) refusal: Option<String>,
    /// Real time: a valid command (this tick's or a late one) arrived in the window the world
    /// last looked at (taken by the deadline's check).
    pub(crate) arrived: bool,
    /// Commands of this agent the world put in its MRV's place (its own count: what a command
    /// claims, its tick and send time, cannot tell a new answer from the one it held).
    pub(crate) applied: u64,
    pub(crate) stats: AgentStats,
    pub(crate) telemetry: Telemetry,
}

/// An agent's declaration of its own values and modes ([`ipc::Declaration`]), as the link
/// keeps it through the run.
#[derive(Debug, Clone, Default)]
pub(crate) struct Telemetry {
    /// A declaration that came before its hello, checked (taken by the hello).
    pub(crate) pending: Option<Result<ipc::Declared, ipc::DeclarationError>>,
    /// What its first hello of the run declared: the record's columns for this MRV.
    pub(crate) declared: Option<ipc::Declared>,
    /// Its first hello of the run was taken (what a restart's hello is compared with).
    pub(crate) fixed: bool,
    /// A restarted agent declared something else: its values are recorded as missing.
    pub(crate) values_off: bool,
}

impl Slot {
    pub(crate) fn waiting(&self) -> bool {
        self.turn == Turn::Waiting
    }

    pub(crate) fn silent(&self) -> bool {
        self.turn == Turn::Silent
    }

    /// It said a valid hello since it was (re)started (and may have died since).
    pub(crate) fn has_joined(&self) -> bool {
        matches!(self.presence, Presence::Joined { .. } | Presence::Dead { joined: true, .. })
    }

    /// Its process is gone.
    pub(crate) fn is_dead(&self) -> bool {
        matches!(self.presence, Presence::Dead { .. })
    }

    /// Joined and alive: the agent can be told things (the run's end).
    pub(crate) fn is_in(&self) -> bool {
        matches!(self.presence, Presence::Joined { .. })
    }

    /// Back from silence (or never silent): nothing owed.
    pub(crate) fn end_silence(&mut self) {
        if self.turn == Turn::Silent {
            self.turn = Turn::Idle;
        }
    }

    /// A valid hello from process `pid`: it is in the run.
    pub(crate) fn joined_as(&mut self, pid: u32, serves_runs: bool) {
        self.presence = Presence::Joined { serves_runs };
        self.refusal = None;
        self.stats.pid = Some(pid);
    }

    /// This tick's sample went out: an answer is owed.
    pub(crate) fn sample_sent(&mut self) {
        self.turn = Turn::Waiting;
    }

    /// It answered the tick the world waits for, with a valid or an unusable command.
    pub(crate) fn answered(&mut self, now: Instant) {
        self.turn = Turn::Idle;
        self.stats.last_seen = Some(now);
        self.arrived = true;
    }

    /// A valid command for the open tick.
    pub(crate) fn take_current(&mut self, now: Instant) -> Taken {
        match self.turn {
            Turn::Waiting => {
                self.answered(now);
                self.stats.answered += 1;
                Taken::Applied
            }
            Turn::Silent => {
                // The answer to a sample sent while its MRV stood frozen: it is back.
                self.stats.answered += 1;
                self.stats.last_seen = Some(now);
                self.end_silence();
                Taken::Revived
            }
            Turn::Idle => Taken::Stale,
        }
    }

    /// A valid command for an earlier tick; `newer`: it answers a later tick than the command
    /// the MRV holds. Real time applies the newest command a robot has; lockstep never does.
    pub(crate) fn take_late(&mut self, now: Instant, realtime: bool, newer: bool) -> Late {
        self.stats.late += 1;
        self.stats.last_seen = Some(now);
        let fate = match (realtime && !self.silent(), newer) {
            (true, true) => {
                self.arrived = true;
                LateFate::Applied
            }
            (true, false) => LateFate::Older,
            (false, _) => LateFate::Stale,
        };
        let revived = self.silent();
        self.end_silence();
        Late { fate, revived }
    }

    /// An unusable command (a payload the rules refuse). If it was owed, it counts as the
    /// answer and its MRV holds its last valid command: true.
    pub(crate) fn take_unusable(&mut self, now: Instant) -> bool {
        if !self.waiting() {
            return false;
        }
        self.answered(now);
        self.stats.dropped += 1;
        true
    }

    /// The deadline passed without its answer: its MRV stands frozen until it answers again.
    pub(crate) fn missed(&mut self) {
        if self.waiting() {
            self.turn = Turn::Silent;
        }
    }

    /// Whether its MRV stands frozen by its silence and it is to get a blank sample each tick:
    /// in the run, alive, and not held by the plan.
    pub(crate) fn owes_blank(&self) -> bool {
        self.silent() && self.is_in() && self.standing != Standing::Stopped
    }

    /// Its process is gone (`how`, if known): nothing is owed, and it is never asked again.
    pub(crate) fn died(&mut self, how: Option<String>) {
        self.turn = Turn::Idle;
        self.mark_dead();
        if how.is_some() {
            self.stats.ended = how;
        }
    }

    /// Its process is gone; what is owed is left for the caller to settle.
    pub(crate) fn mark_dead(&mut self) {
        if !self.is_dead() {
            self.presence = Presence::Dead { joined: self.has_joined(), bridge_report: false };
        }
    }

    /// Its bridge reported it ended on its host ([`ipc::Kind::Gone`]); the failure is raised
    /// when the world next waits for it.
    pub(crate) fn gone_on_its_host(&mut self) {
        if !self.is_dead() {
            self.presence = Presence::Dead { joined: self.has_joined(), bridge_report: true };
            self.stats.ended = Some("ended on its host (reported by its bridge)".into());
        }
    }

    /// Whether its death was reported by its bridge and not yet raised; taking it clears it.
    pub(crate) fn take_bridge_report(&mut self) -> bool {
        match &mut self.presence {
            Presence::Dead { bridge_report, .. } => std::mem::take(bridge_report),
            _ => false,
        }
    }

    /// The plan stopped it (`true`) or let it go on (`false`: continued, killed, restarted).
    pub(crate) fn set_planned_stop(&mut self, stopped: bool) {
        match (stopped, self.standing) {
            (true, Standing::InRun) => self.standing = Standing::Stopped,
            (false, Standing::Stopped) => self.standing = Standing::InRun,
            _ => {}
        }
    }

    /// Out of the run for good because it opened another MRV's port.
    pub(crate) fn caught_intruding(&mut self) {
        self.standing = Standing::Intruder;
        self.turn = Turn::Idle;
    }

    /// Out of the run for good: too many dropped answers in a row. Not silent: it gets no
    /// samples and is never revived.
    pub(crate) fn retire(&mut self) {
        self.turn = Turn::Idle;
        if self.standing != Standing::Intruder {
            self.standing = Standing::Retired;
        }
    }

    /// Whether its agent ended this run able to serve the next on the same ports: it said so,
    /// it is alive and in the run, nothing is owed, and it is neither stopped by the plan, nor
    /// an intruder, nor frozen as faulty.
    pub(crate) fn can_serve_next(&self) -> bool {
        self.presence == Presence::Joined { serves_runs: true }
            && self.turn == Turn::Idle
            && self.standing == Standing::InRun
    }

    /// A fresh process was started for it: it owes a hello before anything else.
    pub(crate) fn restarted(&mut self) {
        self.presence = Presence::Starting;
        self.end_silence();
        self.stats.restarts += 1;
        self.stats.ended = None;
        self.stats.last_seen = None;
    }
}

/// What a valid command for the open tick did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Taken {
    /// The answer owed: the world applies it.
    Applied,
    /// An answer from a silent agent: its MRV moves again from the next tick.
    Revived,
    /// Nothing was owed (a second answer): dropped as stale.
    Stale,
}

/// What a valid command for an earlier tick did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Late {
    pub(crate) fate: LateFate,
    /// It came from a silent agent, which is back.
    pub(crate) revived: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LateFate {
    /// Real time: newer than the command its MRV holds, so applied.
    Applied,
    /// Real time: older than the command its MRV holds; kept, not counted as a drop.
    Older,
    /// Lockstep (or a silent agent): counted as a stale drop.
    Stale,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn joined() -> Slot {
        let mut s = Slot::default();
        s.joined_as(41, false);
        s
    }

    #[test]
    fn a_hello_joins_and_clears_an_earlier_refusal() {
        let mut s = Slot { refusal: Some("wrong protocol".into()), ..Slot::default() };
        assert!(!s.has_joined());
        s.joined_as(7, true);
        assert_eq!(s.presence, Presence::Joined { serves_runs: true });
        assert_eq!(s.refusal, None);
        assert_eq!(s.stats.pid, Some(7));
        assert_eq!(s.turn, Turn::Idle, "joining owes nothing");
    }

    #[test]
    fn a_sample_owes_one_answer_and_a_second_is_stale() {
        let mut s = joined();
        s.sample_sent();
        assert!(s.waiting());
        assert_eq!(s.take_current(Instant::now()), Taken::Applied);
        assert_eq!(s.turn, Turn::Idle);
        assert!(s.arrived);
        assert_eq!(s.take_current(Instant::now()), Taken::Stale);
        assert_eq!(s.stats.answered, 1);
    }

    #[test]
    fn an_unusable_answer_is_the_answer_only_when_owed() {
        let mut s = joined();
        assert!(!s.take_unusable(Instant::now()), "nothing owed: not an answer");
        s.sample_sent();
        assert!(s.take_unusable(Instant::now()));
        assert_eq!((s.turn, s.stats.dropped, s.stats.answered), (Turn::Idle, 1, 0));
    }

    #[test]
    fn a_missed_deadline_silences_and_the_next_valid_answer_revives() {
        let mut s = joined();
        s.sample_sent();
        s.missed();
        assert!(s.silent());
        s.missed();
        assert!(s.silent(), "silence stays silence");
        assert_eq!(s.take_current(Instant::now()), Taken::Revived);
        assert_eq!(s.turn, Turn::Idle);
        assert_eq!(s.stats.answered, 1);
        // Missing is only for an answer owed.
        s.missed();
        assert_eq!(s.turn, Turn::Idle);
    }

    #[test]
    fn a_late_answer_revives_in_both_modes_and_applies_only_in_real_time() {
        let mut s = joined();
        s.sample_sent();
        s.missed();
        let late = s.take_late(Instant::now(), false, true);
        assert_eq!(late, Late { fate: LateFate::Stale, revived: true });
        assert_eq!(s.turn, Turn::Idle);

        let mut rt = joined();
        assert_eq!(rt.take_late(Instant::now(), true, true), Late { fate: LateFate::Applied, revived: false });
        assert!(rt.arrived);
        assert_eq!(rt.take_late(Instant::now(), true, false), Late { fate: LateFate::Older, revived: false });
        assert_eq!(rt.stats.late, 2);
        // A silent agent's late answer revives it but is not applied, even in real time.
        rt.sample_sent();
        rt.missed();
        assert_eq!(rt.take_late(Instant::now(), true, true), Late { fate: LateFate::Stale, revived: true });
    }

    #[test]
    fn only_a_clean_agent_that_said_so_serves_the_next_run() {
        let mut s = Slot::default();
        s.joined_as(5, true);
        assert!(s.can_serve_next());
        s.sample_sent();
        assert!(!s.can_serve_next(), "an answer is owed");
        s.missed();
        assert!(!s.can_serve_next(), "silent");
        let mut cold = Slot::default();
        cold.joined_as(6, false);
        assert!(!cold.can_serve_next(), "its hello did not say it serves runs");
        for spoil in [
            |s: &mut Slot| s.set_planned_stop(true),
            |s: &mut Slot| s.retire(),
            |s: &mut Slot| s.caught_intruding(),
            |s: &mut Slot| s.died(None),
        ] {
            let mut t = Slot::default();
            t.joined_as(7, true);
            spoil(&mut t);
            assert!(!t.can_serve_next());
        }
    }

    #[test]
    fn death_owes_nothing_and_a_restart_owes_a_hello() {
        let mut s = joined();
        s.sample_sent();
        s.died(Some("signal 9".into()));
        assert!(s.is_dead() && !s.waiting());
        assert!(s.has_joined(), "a joined agent that died had joined");
        assert_eq!(s.stats.ended.as_deref(), Some("signal 9"));
        s.died(None);
        assert_eq!(s.stats.ended.as_deref(), Some("signal 9"), "a later death without a cause keeps the first");
        s.restarted();
        assert_eq!(s.presence, Presence::Starting);
        assert_eq!((s.stats.restarts, s.stats.ended.clone(), s.stats.last_seen), (1, None, None));
        s.joined_as(99, false);
        assert_eq!(s.stats.pid, Some(99));
    }

    #[test]
    fn a_death_reported_by_the_bridge_is_said_once() {
        let mut s = joined();
        s.gone_on_its_host();
        assert_eq!(s.presence, Presence::Dead { joined: true, bridge_report: true });
        assert!(s.take_bridge_report());
        assert!(!s.take_bridge_report(), "taken once");
        s.gone_on_its_host();
        assert!(!s.take_bridge_report(), "already dead: no second report");
    }

    #[test]
    fn a_plan_stop_is_lifted_by_any_other_action_but_never_lifts_an_intruder() {
        let mut s = joined();
        s.set_planned_stop(true);
        assert_eq!(s.standing, Standing::Stopped);
        s.set_planned_stop(false);
        assert_eq!(s.standing, Standing::InRun);
        s.caught_intruding();
        s.set_planned_stop(false);
        s.retire();
        assert_eq!(s.standing, Standing::Intruder, "an intruder stays one");
    }

    #[test]
    fn a_silent_agent_gets_blanks_only_while_in_the_run_and_not_held() {
        let mut s = joined();
        s.sample_sent();
        s.missed();
        assert!(s.owes_blank());
        s.set_planned_stop(true);
        assert!(!s.owes_blank(), "stopped by the plan");
        s.set_planned_stop(false);
        s.mark_dead();
        assert!(!s.owes_blank(), "dead");
    }

    #[test]
    fn each_notice_is_said_once() {
        let mut said = Said::default();
        assert!(said.first(Notice::Late));
        assert!(!said.first(Notice::Late));
        assert!(said.first(Notice::Flood));
        assert!(said.first(Notice::Drop(ipc::DropReason::NonFinite)));
        assert!(said.first(Notice::Drop(ipc::DropReason::BadMode)));
        assert!(!said.first(Notice::Drop(ipc::DropReason::NonFinite)));
    }
}
