//! `schedule.bin`: what real time's concurrency decided in a run, so that `swarm replay` can
//! decide it again in lockstep.
//!
//! The world owns every exchange, so it can write down what the clock chose: which samples each
//! agent answered (an agent behind answers its backlog and skips what its buffer lost), which
//! answer the world applied at every tick (a late one, or none: the zero-order hold), and when
//! an agent died, fell silent, came back or was dropped. Everything else of the run (the
//! scenario, the noise, the planned faults) is a function of the seed, and an agent that is a
//! function of the samples it processed gives the same answers to the same samples. Only the
//! exceptions are kept: an answer applied at its own tick, and a sample answered, cost nothing.
//!
//! Layout: the 8-byte magic `MRVSCHD\x01`, then one bincode record (standard configuration)
//! of [`Schedule`]. Written when the run ends (also on Ctrl-C); a run whose world was killed
//! has none.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use ipc::DropReason;
use world::scheduler::{Failure, FailureKind, Port};

pub const MAGIC: [u8; 8] = *b"MRVSCHD\x01";
/// Bumped whenever a field changes meaning. Format 2: the run's id (`run_id`).
pub const FORMAT_VERSION: u32 = 2;
/// The file beside `run.bin`.
pub const FILE_NAME: &str = "schedule.bin";

/// A real-time run's schedule.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    pub format: u32,
    /// `swarm` build that wrote it.
    pub build: String,
    /// The run's id (its iceoryx2 namespace; `summary.json`'s `processes.run_id`): a schedule
    /// copied beside another run's files is refused as that run's, not blamed on the agents.
    pub run_id: String,
    /// The run's scenario hash (the variant's resolved TOML): a replay of another scenario is
    /// refused.
    pub scenario_hash: u64,
    pub variant: Option<String>,
    pub mrvs: u32,
    /// The wall-clock tick of the run (ns).
    pub period_ns: u64,
    /// The `swarm run` arguments (without the program) and the directory they were given in:
    /// what the replay runs again, with `--realtime` taken out.
    pub argv: Vec<String>,
    pub cwd: PathBuf,
    /// Per tick and MRV asked, where the command applied was not the answer to that tick;
    /// sorted by tick, then MRV.
    pub applied: Vec<Applied>,
    /// Samples sent to an agent that it never answered (a backlog its buffer overwrote, or the
    /// run ended first): `(mrv, tick)`, sorted.
    pub unanswered: Vec<(u32, u64)>,
    /// Blank samples (sent to an agent whose MRV stood frozen because it fell silent) that it
    /// answered: `(mrv, tick)`, sorted.
    pub blank_answers: Vec<(u32, u64)>,
    /// Every failure an exchange found, by tick.
    pub failures: Vec<FailureRecord>,
    /// Frozen MRVs whose agents answered again, reported after tick `tick`'s exchange.
    pub revivals: Vec<(u64, u32)>,
    /// The planned faults as they were carried out, in order.
    pub injections: Vec<Injection>,
    /// The last tick the run recorded (`None`: it never began ticking).
    pub last_tick: Option<u64>,
    /// Agents that ended the run with another status than 0, with it (`events.csv`'s `ended`
    /// rows: one stopped by hand and never continued is killed at the end).
    pub ended: Vec<(u32, String)>,
}

/// What MRV `mrv` executed at tick `tick`, when it was not its answer to `tick`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Applied {
    pub tick: u64,
    pub mrv: u32,
    /// `Some(a)`: the agent's answer to sample `a < tick` arrived this tick and was applied;
    /// `None`: nothing new arrived, the MRV held what it had.
    pub answer: Option<u64>,
}

/// One [`Failure`] as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureRecord {
    pub tick: u64,
    pub mrv: u32,
    pub kind: RecordedKind,
    pub detected_by: String,
    pub latency_ns: u64,
}

/// [`FailureKind`] as written.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum RecordedKind {
    Died,
    Silent,
    Dropped(String),
    Intruder { victim: u32, port: String },
    RestartFailed(String),
    Stranger { port: String, pid: u32 },
}

/// One planned fault as carried out.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Injection {
    pub tick: u64,
    pub mrv: u32,
    pub action: String,
    /// The latency the transport measured (ns), or the cause of a failed restart.
    pub outcome: Result<Option<u64>, String>,
    /// A real-time restart: its MRV stays frozen until the hello (a revival says when).
    pub joins_later: bool,
}

/// Why a schedule could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ScheduleError {
    #[error("{path}: {cause}")]
    Io { path: PathBuf, cause: std::io::Error },
    #[error("{path}: not an mrv-swarm schedule (bad magic; a real-time run writes one beside run.bin)")]
    Foreign { path: PathBuf },
    #[error("{path}: schedule format {found}, this build reads {FORMAT_VERSION}")]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: corrupt schedule (cut short, or not written by this format): {message}")]
    Corrupt { path: PathBuf, message: String },
    /// The record decodes, but a field of it is out of bounds (an id beyond the run's MRVs, a
    /// tick after its end, an unknown name).
    #[error("{path}: damaged schedule: {message}")]
    Damaged { path: PathBuf, message: String },
}

impl Schedule {
    /// Writes the schedule to `path`.
    pub fn write(&self, path: &Path) -> Result<(), ScheduleError> {
        let io = |cause| ScheduleError::Io { path: path.to_path_buf(), cause };
        let mut bytes = MAGIC.to_vec();
        bincode::serde::encode_into_std_write(self, &mut bytes, bincode::config::standard())
            .map_err(|e| ScheduleError::Corrupt { path: path.to_path_buf(), message: e.to_string() })?;
        std::fs::write(path, bytes).map_err(io)
    }

    /// Reads the schedule at `path`, refusing a file whose record does not decode within
    /// what its size can hold ([`decode_bounded`]) or whose fields are out of bounds
    /// ([`Schedule::check`]): a schedule is input from whoever sent the run folder.
    pub fn read(path: &Path) -> Result<Self, ScheduleError> {
        let bytes = std::fs::read(path).map_err(|cause| ScheduleError::Io { path: path.to_path_buf(), cause })?;
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            return Err(ScheduleError::Foreign { path: path.to_path_buf() });
        }
        let corrupt = |message: String| ScheduleError::Corrupt { path: path.to_path_buf(), message };
        let (s, used) = decode_bounded(&bytes[MAGIC.len()..]).map_err(|e| match e {
            bincode::error::DecodeError::UnexpectedEnd { .. } => corrupt("the file ends inside its record".into()),
            bincode::error::DecodeError::LimitExceeded => {
                corrupt(format!("a length in it claims more than its {} bytes can hold", bytes.len()))
            }
            bincode::error::DecodeError::Utf8 { .. } => corrupt("a text in it is not UTF-8".into()),
            bincode::error::DecodeError::UnexpectedVariant { type_name, found, .. } => {
                corrupt(format!("{found} is no variant of its {type_name}"))
            }
            e => corrupt(e.to_string()),
        })?;
        if s.format != FORMAT_VERSION {
            return Err(ScheduleError::Version { path: path.to_path_buf(), found: s.format });
        }
        if MAGIC.len() + used != bytes.len() {
            return Err(corrupt(format!("{} bytes after the record", bytes.len() - MAGIC.len() - used)));
        }
        s.check().map_err(|message| ScheduleError::Damaged { path: path.to_path_buf(), message })?;
        Ok(s)
    }

    /// Every field within the schedule's own bounds, each error naming its record: ids below
    /// `mrvs`, ticks at most `last_tick` (a late answer before its tick), the names of
    /// failures and planned faults ones this build knows, the lists sorted as written.
    pub fn check(&self) -> Result<(), String> {
        const MAX_MRVS: u32 = 1 << 20;
        if self.mrvs == 0 || self.mrvs > MAX_MRVS {
            return Err(format!("mrvs = {}: expected 1 to {MAX_MRVS}", self.mrvs));
        }
        let last = self.last_tick.unwrap_or(0);
        let any = self.last_tick.is_some();
        let mrv = |what: &str, i: usize, id: u32| -> Result<(), String> {
            if id < self.mrvs {
                Ok(())
            } else {
                Err(format!("{what}[{i}]: MRV {id}, the run has MRVs 0..{}", self.mrvs - 1))
            }
        };
        let tick = |what: &str, i: usize, t: u64| -> Result<(), String> {
            if any && t <= last {
                Ok(())
            } else if !any {
                Err(format!("{what}[{i}]: tick {t}, the run never ticked (last_tick is none)"))
            } else {
                Err(format!("{what}[{i}]: tick {t}, after the run's last tick {last}"))
            }
        };
        for (i, a) in self.applied.iter().enumerate() {
            mrv("applied", i, a.mrv)?;
            tick("applied", i, a.tick)?;
            if a.answer.is_some_and(|t| t >= a.tick) {
                return Err(format!(
                    "applied[{i}]: tick {} applies the answer to tick {:?}, not an earlier one",
                    a.tick, a.answer
                ));
            }
        }
        if !self.applied.windows(2).all(|w| (w[0].tick, w[0].mrv) < (w[1].tick, w[1].mrv)) {
            return Err("applied: not sorted by tick and MRV, each once".into());
        }
        for (what, list) in [("unanswered", &self.unanswered), ("blank_answers", &self.blank_answers)] {
            for (i, &(id, t)) in list.iter().enumerate() {
                mrv(what, i, id)?;
                tick(what, i, t)?;
            }
        }
        for (i, f) in self.failures.iter().enumerate() {
            mrv("failures", i, f.mrv)?;
            tick("failures", i, f.tick)?;
            if let RecordedKind::Intruder { victim, .. } = f.kind {
                mrv("failures (victim)", i, victim)?;
            }
            f.failure().map_err(|e| format!("failures[{i}]: {e}"))?;
        }
        for (i, &(t, id)) in self.revivals.iter().enumerate() {
            mrv("revivals", i, id)?;
            tick("revivals", i, t)?;
        }
        for (i, j) in self.injections.iter().enumerate() {
            mrv("injections", i, j.mrv)?;
            tick("injections", i, j.tick)?;
            if !["kill", "stop", "continue", "restart"].contains(&j.action.as_str()) {
                return Err(format!(
                    "injections[{i}]: action `{}`, expected kill, stop, continue or restart",
                    j.action
                ));
            }
            if let Err(c) = &j.outcome
                && world::RestartCause::from_name(c).is_none()
            {
                return Err(format!("injections[{i}]: unknown failure `{c}`"));
            }
        }
        for (i, (id, _)) in self.ended.iter().enumerate() {
            mrv("ended", i, *id)?;
        }
        Ok(())
    }
}

/// Decodes a schedule from `bytes` with bincode's limit on what its lengths may claim set by
/// the size of the input (each bucket 64 × the largest input in it): a string or list whose
/// length is absurd for the file is refused before anything is allocated for it.
fn decode_bounded(bytes: &[u8]) -> Result<(Schedule, usize), bincode::error::DecodeError> {
    use bincode::config::standard;
    use bincode::serde::decode_from_slice;
    match bytes.len() {
        0..=0x4000 => decode_from_slice(bytes, standard().with_limit::<{ 1 << 20 }>()),
        0x4001..=0x40000 => decode_from_slice(bytes, standard().with_limit::<{ 1 << 24 }>()),
        0x40001..=0x400_0000 => decode_from_slice(bytes, standard().with_limit::<{ 1 << 32 }>()),
        _ => decode_from_slice(bytes, standard().with_limit::<{ 1 << 36 }>()),
    }
}

impl FailureRecord {
    pub fn of(tick: u64, f: &Failure) -> Self {
        let kind = match f.kind {
            FailureKind::Died => RecordedKind::Died,
            FailureKind::Silent => RecordedKind::Silent,
            FailureKind::Dropped(r) => RecordedKind::Dropped(r.name().to_string()),
            FailureKind::Intruder { victim, port } => RecordedKind::Intruder { victim, port: port.name().into() },
            FailureKind::RestartFailed(c) => RecordedKind::RestartFailed(c.to_string()),
            FailureKind::Stranger { port, pid } => RecordedKind::Stranger { port: port.name().into(), pid },
        };
        Self {
            tick,
            mrv: f.id,
            kind,
            detected_by: f.detected_by.to_string(),
            latency_ns: u64::try_from(f.latency.as_nanos()).unwrap_or(u64::MAX),
        }
    }

    /// The failure again; `None` names what this build does not know.
    pub fn failure(&self) -> Result<Failure, String> {
        let port = |p: &str| match p {
            "sensors" => Ok(Port::Sensors),
            "commands" => Ok(Port::Commands),
            "inbox" => Ok(Port::Inbox),
            other => Err(format!("unknown port `{other}`")),
        };
        let kind = match &self.kind {
            RecordedKind::Died => FailureKind::Died,
            RecordedKind::Silent => FailureKind::Silent,
            RecordedKind::Dropped(r) => {
                FailureKind::Dropped(DropReason::from_name(r).ok_or_else(|| format!("unknown drop reason `{r}`"))?)
            }
            RecordedKind::Intruder { victim, port: p } => FailureKind::Intruder { victim: *victim, port: port(p)? },
            RecordedKind::RestartFailed(c) => FailureKind::RestartFailed(
                world::RestartCause::from_name(c).ok_or_else(|| format!("unknown restart failure `{c}`"))?,
            ),
            RecordedKind::Stranger { port: p, pid } => FailureKind::Stranger { port: port(p)?, pid: *pid },
        };
        Ok(Failure {
            id: self.mrv,
            kind,
            detected_by: world::Detector::from_name(&self.detected_by)
                .ok_or_else(|| format!("unknown detection `{}`", self.detected_by))?,
            latency: Duration::from_nanos(self.latency_ns),
        })
    }
}

/// What the link writes down while a real-time run goes on.
#[derive(Debug, Default)]
pub struct ScheduleLog {
    pub schedule: Schedule,
    /// Per agent: the samples sent and not answered yet, `(tick, blank)`, oldest first.
    pending: Vec<VecDeque<(u64, bool)>>,
}

impl ScheduleLog {
    pub fn new(schedule: Schedule) -> Self {
        let n = schedule.mrvs as usize;
        Self { schedule, pending: vec![VecDeque::new(); n] }
    }

    /// Sample `tick` (a blank one: `blank`) went to agent `id`.
    pub fn sent(&mut self, id: u32, tick: u64, blank: bool) {
        if let Some(p) = self.pending.get_mut(id as usize) {
            p.push_back((tick, blank));
        }
    }

    /// Agent `id` answered sample `tick`: what it was sent before is unanswered (an agent
    /// answers in order, so it will not come back to them).
    pub fn answered(&mut self, id: u32, tick: u64) {
        let Some(p) = self.pending.get_mut(id as usize) else { return };
        while let Some(&(t, blank)) = p.front().filter(|(t, _)| *t <= tick) {
            p.pop_front();
            if t < tick && !blank {
                self.schedule.unanswered.push((id, t));
            } else if t == tick && blank {
                self.schedule.blank_answers.push((id, t));
            }
        }
    }

    /// The run ended after tick `last_tick`: the rest is unanswered, and the lists are sorted.
    pub fn finish(mut self, last_tick: Option<u64>) -> Schedule {
        let s = &mut self.schedule;
        for (id, p) in self.pending.iter().enumerate() {
            s.unanswered.extend(p.iter().filter(|(_, blank)| !blank).map(|&(t, _)| (id as u32, t)));
        }
        s.last_tick = last_tick;
        s.unanswered.sort_unstable();
        s.unanswered.dedup();
        s.blank_answers.sort_unstable();
        s.applied.sort_by_key(|a| (a.tick, a.mrv));
        self.schedule
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_skipped_sample_is_unanswered_and_an_answered_blank_is_kept() {
        let mut log = ScheduleLog::new(Schedule { mrvs: 2, ..Schedule::default() });
        for t in 0..4 {
            log.sent(0, t, false);
        }
        log.answered(0, 0);
        log.answered(0, 3); // 1 and 2 were overwritten in its buffer
        log.sent(1, 5, true);
        log.sent(1, 6, true);
        log.answered(1, 6);
        log.sent(1, 7, false);
        let s = log.finish(Some(7));
        assert_eq!(s.unanswered, vec![(0, 1), (0, 2), (1, 7)]);
        assert_eq!(s.blank_answers, vec![(1, 6)]);
    }

    #[test]
    fn the_file_round_trips_and_a_cut_one_is_refused_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let s = Schedule {
            format: FORMAT_VERSION,
            mrvs: 3,
            argv: vec!["fig10".into(), "--realtime".into(), "250".into()],
            applied: vec![Applied { tick: 4, mrv: 1, answer: Some(3) }, Applied { tick: 5, mrv: 2, answer: None }],
            failures: vec![FailureRecord {
                tick: 9,
                mrv: 2,
                kind: RecordedKind::Dropped("non_finite".into()),
                detected_by: "receipt".into(),
                latency_ns: 0,
            }],
            injections: vec![Injection {
                tick: 2,
                mrv: 0,
                action: "kill".into(),
                outcome: Ok(Some(1234)),
                joins_later: false,
            }],
            last_tick: Some(10),
            ..Schedule::default()
        };
        s.check().expect("a sound schedule");
        s.write(&path).unwrap();
        assert_eq!(Schedule::read(&path).unwrap(), s);
        let f = s.failures[0].failure().unwrap();
        assert_eq!(f.kind, FailureKind::Dropped(DropReason::NonFinite));
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        let e = Schedule::read(&path).unwrap_err().to_string();
        assert!(e.contains(FILE_NAME) && e.contains("corrupt"), "{e}");
        std::fs::write(&path, b"not a schedule").unwrap();
        assert!(Schedule::read(&path).unwrap_err().to_string().contains("bad magic"));
    }

    /// A schedule with a record of every kind, as a loaded real-time run with faults writes.
    fn rich() -> Schedule {
        Schedule {
            format: FORMAT_VERSION,
            build: "0.1.0+test".into(),
            run_id: "abc".into(),
            scenario_hash: 7,
            variant: Some("cooperation".into()),
            mrvs: 40,
            period_ns: 1_600_000,
            argv: vec!["run".into(), "fig10".into(), "--realtime".into(), "250".into()],
            cwd: "/tmp".into(),
            applied: (1..60)
                .map(|t| Applied { tick: t, mrv: (t % 40) as u32, answer: (t % 3 == 0).then(|| t - 1) })
                .collect(),
            unanswered: (0..20).map(|i| (i % 40, 10 + u64::from(i))).collect(),
            blank_answers: vec![(5, 30), (5, 31)],
            failures: vec![
                FailureRecord {
                    tick: 12,
                    mrv: 5,
                    kind: RecordedKind::Silent,
                    detected_by: "deadline".into(),
                    latency_ns: 9,
                },
                FailureRecord {
                    tick: 20,
                    mrv: 6,
                    kind: RecordedKind::Died,
                    detected_by: "waitpid".into(),
                    latency_ns: 1,
                },
                FailureRecord {
                    tick: 21,
                    mrv: 7,
                    kind: RecordedKind::Intruder { victim: 8, port: "sensors".into() },
                    detected_by: "port-owner".into(),
                    latency_ns: 0,
                },
            ],
            revivals: vec![(33, 5)],
            injections: vec![
                Injection { tick: 40, mrv: 9, action: "stop".into(), outcome: Ok(None), joins_later: false },
                Injection { tick: 50, mrv: 9, action: "continue".into(), outcome: Ok(None), joins_later: false },
                Injection {
                    tick: 55,
                    mrv: 6,
                    action: "restart".into(),
                    outcome: Err("join_timeout".into()),
                    joins_later: true,
                },
            ],
            last_tick: Some(100),
            ended: vec![(9, "exit 4".into())],
        }
    }

    /// A few hundred damaged files: bytes flipped, cut, overwritten with lengths of 2^62, and
    /// records edited out of bounds. None panics, none allocates what its size cannot justify
    /// (a claimed 2^62-byte string is refused before anything is allocated), and what reads is
    /// sound enough to index a replay by.
    #[test]
    fn damaged_schedules_are_refused_never_panic() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let good = rich();
        good.check().expect("sound");
        good.write(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(Schedule::read(&path).unwrap(), good);
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = move |n: usize| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % n as u64) as usize
        };
        let (mut refused, mut read) = (0, 0);
        for round in 0..400 {
            let mut b = bytes.clone();
            match round % 5 {
                0 => {
                    for _ in 0..=next(4) {
                        let i = 8 + next(b.len() - 8);
                        b[i] ^= 1 << next(8);
                    }
                }
                1 => b.truncate(next(b.len())),
                2 => {
                    // A varint of 2^62 where a length may be.
                    let i = 8 + next(b.len() - 8);
                    let huge = [0xfd, 0, 0, 0, 0, 0, 0, 0, 0x40];
                    for (k, x) in huge.iter().enumerate() {
                        if i + k < b.len() {
                            b[i + k] = *x;
                        }
                    }
                }
                3 => {
                    b.truncate(8);
                    b.extend((0..next(64)).map(|_| next(256) as u8));
                }
                _ => {
                    let mut s = good.clone();
                    match next(7) {
                        0 => {
                            let i = next(s.applied.len());
                            s.applied[i].mrv = 999;
                        }
                        1 => s.revivals[0].1 = 40 + next(1000) as u32,
                        2 => s.failures[next(3)].tick = 101 + next(1000) as u64,
                        3 => s.injections[next(3)].action = "explode".into(),
                        4 => s.applied[0].answer = Some(s.applied[0].tick),
                        5 => s.mrvs = 0,
                        _ => s.ended[0].0 = 40,
                    }
                    s.write(&path).unwrap();
                    b = std::fs::read(&path).unwrap();
                }
            }
            std::fs::write(&path, &b).unwrap();
            match std::panic::catch_unwind(|| Schedule::read(&path)) {
                Err(_) => panic!("round {round}: reading a damaged schedule panicked"),
                Ok(Err(e)) => {
                    let e = e.to_string();
                    assert!(
                        e.starts_with(&path.display().to_string()) && !e.contains('\n'),
                        "one line naming the file: {e}"
                    );
                    refused += 1;
                }
                Ok(Ok(s)) => {
                    // What reads is within its bounds: it indexes a replay without panicking.
                    s.check().expect("read means checked");
                    let _ = crate::replay::ReplayPlan::new(&s);
                    read += 1;
                }
            }
        }
        assert!(refused > 300, "{refused} refused, {read} read");
    }
}
