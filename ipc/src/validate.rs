//! Validation of a command on receipt: a pure function, so that the world never trusts what a
//! process (or a stranger on the same machine) wrote into shared memory.

use crate::msg::{Command, Held, Kind, Mode};

/// What the receiving world expects of a command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandExpectation {
    pub run_token: u64,
    /// The run's protocol version ([`crate::PROTOCOL_VERSION`]).
    pub protocol: u32,
    /// The tick the world is waiting for.
    pub tick: u64,
    /// The MRV id whose service this arrived on.
    pub sender: u32,
    /// Number of MRVs; ids are `0..mrv_count`.
    pub mrv_count: u32,
    /// What a reply may say.
    pub limits: ReplyLimits,
}

/// The bounds of a reply's payload, from the scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplyLimits {
    /// Largest plausible track rate magnitude (rad/s).
    pub max_track_rate: f64,
    /// `comms.message_bytes`: the longest message (0: none may be sent).
    pub message_bytes: u32,
    /// Modes of its own the agent declared ([`crate::Declaration`]): the modes
    /// [`crate::FIRST_DECLARED_MODE`]`..+declared_modes` are valid besides the report's.
    pub declared_modes: u8,
}

impl ReplyLimits {
    /// The bounds scenario `s` sets: its vehicle's largest track rate and `comms.message_bytes`
    /// (an agent's own modes are added by the link that took its declaration).
    pub fn of(s: &model::Scenario) -> Self {
        Self { max_track_rate: s.max_track_rate(), message_bytes: s.comms.message_bytes, declared_modes: 0 }
    }

    /// These bounds for an agent that declared `modes` modes of its own.
    pub fn with_declared_modes(self, modes: usize) -> Self {
        Self { declared_modes: modes.min(crate::MAX_DECLARED_MODES) as u8, ..self }
    }

    /// Whether an agent may send mode value `mode`: one of the report's an agent sets, or one of
    /// its own declared modes.
    pub fn mode_ok(&self, mode: u8) -> bool {
        Mode::from_u8(mode).is_some_and(Mode::sent_by_agents)
            || (crate::FIRST_DECLARED_MODE..crate::FIRST_DECLARED_MODE + self.declared_modes).contains(&mode)
    }
}

/// The constants of a run that every agent is told, in whatever language: the numbers of
/// `spec.json`, of the controller ABI's `mrv_controller_spec` and of the native host, all made
/// from this one struct.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunConstants {
    /// MRVs in the run (ids `0..mrv_count`).
    pub mrv_count: u32,
    /// Ticks of the run.
    pub ticks: u64,
    /// Time step (s).
    pub dt: f64,
    /// What a reply may say.
    pub limits: ReplyLimits,
}

impl RunConstants {
    /// The constants of a run of scenario `s` with `mrv_count` MRVs.
    pub fn of(s: &model::Scenario, mrv_count: u32) -> Self {
        Self { mrv_count, ticks: s.ticks(), dt: s.dt, limits: ReplyLimits::of(s) }
    }
}

/// Why a command was dropped; counted by reason in `summary.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DropReason {
    WrongRun,
    WrongProtocol,
    /// A hello for another scenario (its hash is not the run's).
    WrongScenario,
    WrongKind,
    UnknownSender,
    WrongSender,
    StaleTick,
    FutureTick,
    NonFinite,
    AbsurdTrackRate,
    BadMode,
    /// `n_hypotheses` above [`crate::WIRE_HYPOTHESES`], or a hypothesis or the mixture not
    /// finite, or a weight outside `[0, 1]`.
    BadHypotheses,
    /// `message_len` above the run's `comms.message_bytes`.
    MessageTooLong,
}

// Snake-case names: the keys of `summary.json`'s `processes.dropped` and the words of the lines.
model::names!(DropReason {
    WrongRun => "wrong_run",
    WrongProtocol => "wrong_protocol",
    WrongScenario => "wrong_scenario",
    WrongKind => "wrong_kind",
    UnknownSender => "unknown_sender",
    WrongSender => "wrong_sender",
    StaleTick => "stale_tick",
    FutureTick => "future_tick",
    NonFinite => "non_finite",
    AbsurdTrackRate => "absurd_track_rate",
    BadMode => "bad_mode",
    BadHypotheses => "bad_hypotheses",
    MessageTooLong => "message_too_long",
});

/// Checks a command against what the world expects. Checks run from the cheapest and most
/// telling (wrong run) to the payload, so a stranger's message is named for what it is.
pub fn validate_command(c: &Command, e: &CommandExpectation) -> Result<(), DropReason> {
    let h = &c.header;
    if h.run_token != e.run_token {
        return Err(DropReason::WrongRun);
    }
    if h.protocol != e.protocol {
        return Err(DropReason::WrongProtocol);
    }
    if h.kind != Kind::Command as u32 {
        return Err(DropReason::WrongKind);
    }
    if h.sender >= e.mrv_count {
        return Err(DropReason::UnknownSender);
    }
    if h.sender != e.sender {
        return Err(DropReason::WrongSender);
    }
    if h.tick < e.tick {
        return Err(DropReason::StaleTick);
    }
    if h.tick > e.tick {
        return Err(DropReason::FutureTick);
    }
    validate_payload(c, &e.limits)
}

/// Checks what an agent said, once its header is known to be right: the numbers, the mode and
/// the hypotheses. The in-process engine runs the same check on its agents' commands, so a
/// drop and its hold are the same in every mode.
pub fn validate_payload(c: &Command, limits: &ReplyLimits) -> Result<(), DropReason> {
    drop_detail(c, limits).map_or(Ok(()), |(r, _)| Err(r))
}

impl DropReason {
    /// Whether the agent's answer came (right run, sender and tick) but what it said is
    /// unusable: the MRV then holds its last valid command for that tick.
    pub fn is_payload(self) -> bool {
        matches!(
            self,
            Self::NonFinite | Self::AbsurdTrackRate | Self::BadMode | Self::BadHypotheses | Self::MessageTooLong
        )
    }

    /// The hold an agent's own check makes of a reply this drops (`Command::held`, as the
    /// Python kit and `mrv-agent --controller` hold them); `None` for what is not a payload's
    /// defect, or one a reply without hypotheses cannot have.
    pub fn as_held(self) -> Option<Held> {
        match self {
            Self::NonFinite => Some(Held::NonFinite),
            Self::AbsurdTrackRate => Some(Held::AbsurdTrackRate),
            Self::BadMode => Some(Held::BadMode),
            Self::MessageTooLong => Some(Held::MessageTooLong),
            _ => None,
        }
    }

    /// What the rule demands, in words (for the world's log and `docs/agents.md`).
    pub fn rule(self) -> &'static str {
        match self {
            Self::WrongRun => "header.run_token must be the run's",
            Self::WrongProtocol => "header.protocol must be the run's protocol version",
            Self::WrongScenario => "a hello's scenario_hash must be the run's",
            Self::WrongKind => "header.kind must be 16 (command)",
            Self::UnknownSender => "header.sender must be an MRV id of the run",
            Self::WrongSender => "header.sender must be the MRV whose service it came on",
            Self::StaleTick => "header.tick must be the tick the world waits for (this one is older)",
            Self::FutureTick => "header.tick must be the tick the world waits for (this one is newer)",
            Self::NonFinite => "every number must be finite",
            Self::AbsurdTrackRate => "|track rate| must not exceed the run's max_track_rate",
            Self::BadMode => "mode must be 0-4, 7 or one the agent declared, beacon 0 or 1 and held 0-7",
            Self::BadHypotheses => "n_hypotheses <= 8, finite hypotheses and mixture, weights in [0, 1]",
            Self::MessageTooLong => "message_len <= the run's comms.message_bytes",
        }
    }
}

/// The first defect of a command's payload, with the field and its value as the world's log
/// names them (`track_rates[0] = NaN`); `None` if the payload is valid.
pub fn drop_detail(c: &Command, limits: &ReplyLimits) -> Option<(DropReason, String)> {
    let max_track_rate = limits.max_track_rate;
    let numbered =
        |name: &str, v: &[f64]| v.iter().position(|x| !x.is_finite()).map(|i| format!("{name}[{i}] = {}", v[i]));
    let non_finite = numbered("track_rates", &c.track_rates)
        .or_else(|| numbered("estimate", &c.estimate))
        .or_else(|| numbered("covariance", &c.covariance))
        .or_else(|| (!c.nis.is_finite()).then(|| format!("nis = {}", c.nis)));
    if let Some(field) = non_finite {
        return Some((DropReason::NonFinite, field));
    }
    if let Some(i) = c.track_rates.iter().position(|w| w.abs() > max_track_rate) {
        return Some((
            DropReason::AbsurdTrackRate,
            format!("track_rates[{i}] = {} (|ω| at most {max_track_rate})", c.track_rates[i]),
        ));
    }
    // Frozen and parked are the world's to set.
    if !limits.mode_ok(c.mode) {
        return Some((DropReason::BadMode, format!("mode = {}", c.mode)));
    }
    if c.beacon > 1 {
        return Some((DropReason::BadMode, format!("beacon = {}", c.beacon)));
    }
    if Held::from_u8(c.held).is_none() {
        return Some((DropReason::BadMode, format!("held = {}", c.held)));
    }
    let n = c.n_hypotheses as usize;
    if n > crate::WIRE_HYPOTHESES {
        return Some((DropReason::BadHypotheses, format!("n_hypotheses = {n} (at most {})", crate::WIRE_HYPOTHESES)));
    }
    if n > 0 {
        let bad = numbered("mixture", &c.mixture).or_else(|| numbered("mixture_covariance", &c.mixture_covariance));
        let bad = bad.or_else(|| {
            c.hypotheses[..n].iter().enumerate().find_map(|(k, h)| {
                numbered(&format!("hypotheses[{k}].estimate"), &h.estimate).or_else(|| {
                    (!(0.0..=1.0).contains(&h.weight)).then(|| format!("hypotheses[{k}].weight = {}", h.weight))
                })
            })
        });
        if let Some(field) = bad {
            return Some((DropReason::BadHypotheses, field));
        }
    }
    if c.message_len > limits.message_bytes {
        return Some((
            DropReason::MessageTooLong,
            format!("message_len = {} (comms.message_bytes = {})", c.message_len, limits.message_bytes),
        ));
    }
    None
}

/// Checks a hello: this run, the MRV of the service it came on, the run's protocol version and
/// scenario (`scenario_hash`). The expectation's tick and track-rate bound do not apply.
pub fn validate_hello(c: &Command, e: &CommandExpectation, scenario_hash: u64) -> Result<(), DropReason> {
    let h = &c.header;
    if h.run_token != e.run_token {
        return Err(DropReason::WrongRun);
    }
    if h.sender != e.sender {
        return Err(DropReason::WrongSender);
    }
    if h.protocol != e.protocol {
        return Err(DropReason::WrongProtocol);
    }
    if c.scenario_hash != scenario_hash {
        return Err(DropReason::WrongScenario);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Header;
    use proptest::prelude::*;

    const LIMITS: ReplyLimits = ReplyLimits { max_track_rate: 1e3, message_bytes: 16, declared_modes: 0 };

    /// A change that spoils a good command, and the reason it is dropped for.
    type Defect = (fn(&mut Command), DropReason);

    fn expectation() -> CommandExpectation {
        CommandExpectation { run_token: 42, protocol: 7, tick: 10, sender: 3, mrv_count: 40, limits: LIMITS }
    }

    fn good() -> Command {
        Command {
            header: Header {
                run_token: 42,
                protocol: 7,
                flags: 0,
                tick: 10,
                sender: 3,
                kind: Kind::Command as u32,
                sent_ns: 1,
            },
            track_rates: [1.0, -2.0],
            ..Command::default()
        }
    }

    #[test]
    fn each_defect_has_its_reason() {
        let e = expectation();
        assert_eq!(validate_command(&good(), &e), Ok(()));
        let cases: [Defect; 14] = [
            (|c| c.header.run_token = 1, DropReason::WrongRun),
            (|c| c.header.protocol = 1, DropReason::WrongProtocol),
            (|c| c.header.kind = 99, DropReason::WrongKind),
            (|c| c.header.sender = 40, DropReason::UnknownSender),
            (|c| c.header.sender = 4, DropReason::WrongSender),
            (|c| c.header.tick = 9, DropReason::StaleTick),
            (|c| c.header.tick = 11, DropReason::FutureTick),
            (|c| c.estimate[1] = f64::NAN, DropReason::NonFinite),
            (|c| c.track_rates[0] = 1e9, DropReason::AbsurdTrackRate),
            (|c| c.n_hypotheses = 9, DropReason::BadHypotheses),
            (|c| (c.n_hypotheses, c.hypotheses[0].weight) = (1, 1.5), DropReason::BadHypotheses),
            (|c| (c.n_hypotheses, c.hypotheses[0].estimate[2]) = (1, f64::INFINITY), DropReason::BadHypotheses),
            (|c| (c.n_hypotheses, c.mixture_covariance[5]) = (2, f64::NAN), DropReason::BadHypotheses),
            (|c| c.set_message(&[7; 17]), DropReason::MessageTooLong),
        ];
        for (mutate, reason) in cases {
            let mut c = good();
            mutate(&mut c);
            assert_eq!(validate_command(&c, &e), Err(reason));
            if reason.is_payload() {
                // The detail names the same reason, and a field.
                let (r, field) = drop_detail(&c, &e.limits).unwrap();
                assert_eq!(r, reason);
                assert!(field.contains(" = "), "{field}");
            }
        }
        let mut c = good();
        c.track_rates[1] = f64::NAN;
        assert_eq!(drop_detail(&c, &LIMITS), Some((DropReason::NonFinite, "track_rates[1] = NaN".into())));
        c = good();
        c.mode = 9;
        assert_eq!(drop_detail(&c, &LIMITS), Some((DropReason::BadMode, "mode = 9".into())));
        // An agent that declared two modes of its own may send 8 and 9, not 10.
        let own = LIMITS.with_declared_modes(2);
        assert_eq!(drop_detail(&c, &own), None);
        c.mode = 10;
        assert_eq!(drop_detail(&c, &own), Some((DropReason::BadMode, "mode = 10".into())));
        c.mode = Mode::Frozen as u8;
        assert!(drop_detail(&c, &own).is_some(), "frozen stays the world's");
        // A payload longer than the wire holds is named by its true length.
        let mut c = good();
        c.set_message(&[1; 100]);
        assert_eq!((c.message_len, c.message().len()), (100, 64));
        let detail = drop_detail(&c, &LIMITS).map(|d| d.1);
        assert_eq!(detail.as_deref(), Some("message_len = 100 (comms.message_bytes = 16)"));
        c.set_message(&[1; 16]);
        assert_eq!(validate_command(&c, &e), Ok(()), "16 bytes is the limit");
        let mut c = good();
        c.mode = 200;
        assert_eq!(validate_command(&c, &e), Err(DropReason::BadMode));
        // Beyond `n_hypotheses` nothing is read.
        let mut c = good();
        c.hypotheses[3].weight = f64::NAN;
        c.mixture[0] = f64::NAN;
        assert_eq!(validate_command(&c, &e), Ok(()));
    }

    #[test]
    fn each_defect_of_a_hello_has_its_reason() {
        let e = expectation();
        let mut hello = good();
        hello.header.kind = Kind::Hello as u32;
        hello.scenario_hash = 99;
        assert_eq!(validate_hello(&hello, &e, 99), Ok(()));
        let cases: [Defect; 4] = [
            (|c| c.header.run_token = 1, DropReason::WrongRun),
            (|c| c.header.sender = 4, DropReason::WrongSender),
            (|c| c.header.protocol = 2, DropReason::WrongProtocol),
            (|c| c.scenario_hash = 98, DropReason::WrongScenario),
        ];
        for (mutate, reason) in cases {
            let mut c = hello;
            mutate(&mut c);
            assert_eq!(validate_hello(&c, &e, 99), Err(reason));
        }
    }

    proptest! {
        // Whatever bytes a stranger writes, validation answers without panicking, and accepts
        // only commands that are finite, in range and addressed to this run and tick.
        #[test]
        fn arbitrary_commands_never_panic_and_accepted_ones_are_sane(
            token in prop_oneof![Just(42u64), any::<u64>()],
            tick in 8u64..13, sender in 0u32..50, kind in prop_oneof![Just(16u32), any::<u32>()],
            w in prop::array::uniform2(prop_oneof![any::<f64>(), -10.0f64..10.0]),
            est in prop::array::uniform3(prop_oneof![any::<f64>(), -10.0f64..10.0]),
            mode in any::<u8>(), beacon in any::<u8>(),
        ) {
            let mut c = good();
            c.header.run_token = token;
            c.header.tick = tick;
            c.header.sender = sender;
            c.header.kind = kind;
            c.track_rates = w;
            c.estimate = est;
            c.mode = mode;
            c.beacon = beacon;
            if validate_command(&c, &expectation()).is_ok() {
                prop_assert_eq!(c.header.run_token, 42);
                prop_assert_eq!(c.header.tick, 10);
                prop_assert_eq!(c.header.sender, 3);
                prop_assert!(c.track_rates.iter().all(|v| v.is_finite() && v.abs() <= 1e3));
                prop_assert!(c.estimate.iter().all(|v| v.is_finite()));
            }
        }
    }
}
