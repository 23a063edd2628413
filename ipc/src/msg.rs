//! Message types. Each doc names the sender, the receivers and the rate. The layout is the wire
//! protocol: `docs/protocol.md` documents it, `ipc/include/mrv_protocol.h` is its C twin.

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;
pub use model::scenario::{MAX_MESSAGE_BYTES, MAX_NEIGHBOURS};

use crate::layout::{wire_enum, wire_flags, wire_struct};

/// The wire protocol's version, carried in every [`Header`] and in the run spec. A world
/// accepts an agent of any build or language that speaks this version (`docs/protocol.md`);
/// bumped with any change to a layout, a rule or the spec's fields.
pub const PROTOCOL_VERSION: u32 = 9;

/// Sender id used by the world in [`Header::sender`].
pub const WORLD_ID: u32 = u32::MAX;
/// [`SensorSample::wake_after`] when the world polls for answers and needs no wake-up.
pub const NO_WAKE: u32 = u32::MAX - 1;

wire_enum! {
    doc = "What a message is; [`Header::kind`].";
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum Kind: u32, from_u32 {
        /// World → agent: one tick's sensor sample.
        Sensors = 1,
        /// World → agent: the run is over (or the world refuses this agent); exit.
        Stop = 2,
        /// World → an agent whose hello set [`header_flags::SERVES_RUNS`]: this run is over and
        /// another follows on the same ports (Monte Carlo's warm agents). Read the next run spec
        /// (a new `run_token`) from the spec service, build the agent anew for it, say hello.
        /// Sent with the ending run's token.
        Next = 4,
        /// World → a Zenoh bridge, on a remote agent's sensor service: carry out a planned fault
        /// on that agent's host ([`SensorSample::flags`] holds an [`Order`]). Bridges consume it;
        /// agents never receive it.
        Order = 3,
        /// Agent → world: one tick's command.
        Command = 16,
        /// Agent → world: announces an agent (pid, build, scenario hash) before tick 0 or after a
        /// restart.
        Hello = 17,
        /// A Zenoh bridge → world, on a remote agent's command service: that agent's process ended
        /// on its host. Accepted only for agents behind a bridge.
        Gone = 18,
        /// Agent → world, just before a hello that sets [`header_flags::DECLARES`]: the agent's
        /// named values and modes. A command-sized sample whose bytes are a [`Declaration`].
        Declare = 19,
    }
}

wire_enum! {
    doc = "What a [`Kind::Order`] asks of the far host, in [`SensorSample::flags`].";
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum Order: u32, from_u32 {
        /// SIGKILL the agent (a planned `--kill`).
        Kill = 1,
        /// SIGSTOP the agent (the start of a planned `--freeze`).
        Stop = 2,
        /// SIGCONT the agent (the end of a planned `--freeze`).
        Continue = 3,
        /// Start the agent again (`--restart-after`); its hello comes back through the bridge.
        Restart = 4,
    }
}

impl Order {
    /// The sample that carries this order to agent `id` at `tick`.
    pub fn sample(self, id: u32, tick: u64, run_token: u64, protocol: u32) -> SensorSample {
        SensorSample {
            header: Header {
                run_token,
                protocol,
                tick,
                sender: WORLD_ID,
                kind: Kind::Order as u32,
                ..Header::default()
            },
            recipient: id,
            flags: self as u32,
            ..SensorSample::default()
        }
    }
}

wire_flags! {
/// Bits of [`Header::flags`].
pub mod header_flags {
    /// In a hello: this agent serves run after run on the same ports ([`Kind::Next`]); without
    /// it the world ends the agent with [`Kind::Stop`] after each run and starts a fresh one.
    pub const SERVES_RUNS: u32 = 1;
    /// In a hello: a [`Kind::Declare`] message came just before it on the same service, and
    /// this agent's commands carry the values it declares ([`Command::values`]).
    pub const DECLARES: u32 = 1 << 1;
}
}

wire_struct! {
    doc = "Carried by every message.";
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, Pod, Zeroable)]
    #[type_name("mrv::Header")]
    pub struct Header {
        /// Random token of this run; a message with another token is dropped.
        pub run_token: u64,
        /// [`PROTOCOL_VERSION`] of the sender; a message of another version is dropped.
        pub protocol: u32,
        /// [`header_flags`] bits (in a hello: what the agent can do); zero in every other message.
        pub flags: u32,
        /// Tick the message belongs to.
        pub tick: u64,
        /// MRV id of the sending agent, or [`WORLD_ID`].
        pub sender: u32,
        /// A [`Kind`] as `u32`.
        pub kind: u32,
        /// `CLOCK_MONOTONIC` (ns) when the message was published; 0 in-process.
        pub sent_ns: u64,
    }
}

wire_struct! {
    doc = "One neighbour as the MRV's own sensor sees it: relative range and bearing (body frame), \
         and the neighbour's beacon. The bearing `b` travels as the neighbour's offset in the MRV's \
         body frame, `range·(cos b, sin b)`: exact, and it spares the world an `atan2` and a division \
         per neighbour (the receiver forms the angle only for the few neighbours whose angle enters \
         its potential, see [`NeighbourObs::bearing`]).";
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Pod, Zeroable)]
    #[type_name("mrv::NeighbourObs")]
    pub struct NeighbourObs {
        /// Distance between the two centres (m), with sensor noise.
        pub range: f64,
        /// `range·cos b`: the neighbour's offset ahead of the MRV (m), `b` its bearing relative to
        /// the MRV's own heading; with noise.
        pub ahead: f64,
        /// `range·sin b`: the neighbour's offset to the MRV's left (m).
        pub left: f64,
        /// Neighbour's MRV id (diagnostics only; the controller does not use it).
        pub id: u32,
        /// 1 if the neighbour's can-see beacon was heard this tick.
        pub beacon: u8,
        pub _pad: [u8; 3],
    }
}

impl NeighbourObs {
    /// An observation at `range` and body-frame bearing `b` (rad).
    pub fn at(range: f64, b: f64, id: u32, beacon: bool) -> Self {
        let (s, c) = b.sin_cos();
        Self { range, ahead: range * c, left: range * s, id, beacon: beacon as u8, _pad: [0; 3] }
    }

    /// The bearing `b` in (−π, π].
    #[inline]
    pub fn bearing(&self) -> f64 {
        let b = self.left.atan2(self.ahead);
        if b == -std::f64::consts::PI { std::f64::consts::PI } else { b }
    }
}

wire_flags! {
/// Bits of [`SensorSample::flags`].
pub mod sensor_flags {
    /// `odometry` holds the measured track rates of the interval that ended at this tick.
    pub const ODOMETRY: u32 = 1;
    /// A fix arrived this tick; `fix_heading` holds the compass heading.
    pub const FIX: u32 = 1 << 1;
    /// The fix has the full-state position `fix_position` (target in range, Eq. 27).
    pub const FIX_POSITION: u32 = 1 << 2;
    /// The fix has the range to target `fix_range` (target in range, Eq. 32).
    pub const FIX_RANGE: u32 = 1 << 3;
    /// The target is within sensing range now (the MRV's target detector).
    pub const TARGET_IN_RANGE: u32 = 1 << 4;
    /// `truth` holds the true pose (`measurement = "truth"`).
    pub const TRUTH: u32 = 1 << 5;
}
}

wire_struct! {
    doc = "World → agent `i`, once per tick: everything MRV `i` senses at tick `k`.";
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
    #[type_name("mrv::SensorSample")]
    pub struct SensorSample {
        pub header: Header,
        /// Simulated time of this tick, `k·dt` (s).
        pub time: f64,
        /// Measured track rates `ω_m` (rad/s) of the interval `[t_{k−1}, t_k]` (Eq. 2).
        pub odometry: [f64; 2],
        /// Full-state fix position `(x, y)` (m), with noise.
        pub fix_position: [f64; 2],
        /// Range to target (m), with noise.
        pub fix_range: f64,
        /// Compass heading (rad, (−π, π]), with noise.
        pub fix_heading: f64,
        /// True pose, only in `truth` measurement mode.
        pub truth: [f64; 3],
        /// [`sensor_flags`] bits.
        pub flags: u32,
        /// Valid entries at the front of `neighbours`.
        pub n_neighbours: u32,
        /// Whether the agent notifies the world after answering: [`WORLD_ID`] (lockstep with a
        /// world that blocks on its event) or [`NO_WAKE`] (the world polls: polling policies and
        /// real time); see `runtime/src/process_link/`.
        pub wake_after: u32,
        /// The MRV this sample is for (a bridge carries samples of many agents in one batch).
        pub recipient: u32,
        /// Tick at which the fix (`fix_*`, or `truth`) was observed: `header.tick` minus the
        /// sensing delay (`sensing.delay_ticks`, `delay_jitter_ticks`) this sample carries.
        pub fix_tick: u64,
        /// Tick at which `neighbours` (their ranges, bearings and beacons) were observed.
        pub neighbours_tick: u64,
        /// Tick at which the target detection ([`sensor_flags::TARGET_IN_RANGE`]) was made.
        pub target_tick: u64,
        /// Neighbours within sensing range, in the range gate's order (not sorted); when more are in
        /// range than `sensing.max_neighbours`, the nearest of them, nearest first.
        pub neighbours: [NeighbourObs; MAX_NEIGHBOURS],
    }
}

impl Default for SensorSample {
    fn default() -> Self {
        Self {
            header: Header::default(),
            time: 0.0,
            odometry: [0.0; 2],
            fix_position: [0.0; 2],
            fix_range: 0.0,
            fix_heading: 0.0,
            truth: [0.0; 3],
            flags: 0,
            n_neighbours: 0,
            wake_after: WORLD_ID,
            recipient: 0,
            fix_tick: 0,
            neighbours_tick: 0,
            target_tick: 0,
            neighbours: [NeighbourObs::default(); MAX_NEIGHBOURS],
        }
    }
}

impl SensorSample {
    /// World → agent `id`: the run is over (kind [`Kind::Stop`]).
    pub fn stop(id: u32, run_token: u64, protocol: u32) -> Self {
        Self::order_of(Kind::Stop, id, run_token, protocol)
    }

    /// World → agent `id`: the run of `run_token` is over and the next follows (kind
    /// [`Kind::Next`]).
    pub fn next_run(id: u32, run_token: u64, protocol: u32) -> Self {
        Self::order_of(Kind::Next, id, run_token, protocol)
    }

    fn order_of(kind: Kind, id: u32, run_token: u64, protocol: u32) -> Self {
        Self {
            header: Header { run_token, protocol, sender: WORLD_ID, kind: kind as u32, ..Header::default() },
            recipient: id,
            ..Self::default()
        }
    }

    /// World → an agent whose MRV stands frozen because the agent fell silent: a sample of
    /// time `time` with nothing sensed (no flag, no neighbour); the world stamps the rest.
    pub fn blank(time: f64) -> Self {
        Self {
            header: Header { sender: WORLD_ID, kind: Kind::Sensors as u32, ..Header::default() },
            time,
            ..Self::default()
        }
    }

    #[inline]
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }

    /// The valid neighbour observations (clamped to the array, whatever `n_neighbours` says).
    #[inline]
    pub fn neighbours(&self) -> &[NeighbourObs] {
        &self.neighbours[..(self.n_neighbours as usize).min(MAX_NEIGHBOURS)]
    }
}

wire_enum! {
    doc = "What the MRV's controller did this tick ([`Command::mode`]).";
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum Mode: u8, from_u8 {
        /// Sees the target and heads for it.
        SeesTarget = 0,
        /// Blind, follows MRVs that see the target (cooperation).
        FollowsBeacon = 1,
        /// Blind and no beacon in range: stays still.
        Blind = 2,
        /// Prescribed track rates (Figs. 2–4).
        Prescribed = 3,
        /// Reached `stop_radius` of its attractor.
        Stopped = 4,
        /// Set by the world: the agent is dead or silent and its MRV is frozen where it stands.
        Frozen = 5,
        /// Set by the world: a parked MRV (no agent).
        Parked = 6,
        /// Blind, no beacon in range, searching (`control.search`; beyond the report).
        Searching = 7,
    }
}

impl Mode {
    /// Whether an agent may send this mode: the world alone sets `Frozen` and `Parked`.
    pub fn sent_by_agents(self) -> bool {
        !matches!(self, Mode::Frozen | Mode::Parked)
    }

    /// The modes an agent may send, by value: what the validation accepts and the kits check
    /// before sending (`AGENT_MODES` of the Python layout and the C header).
    pub fn agent_values() -> Vec<u8> {
        Mode::VARIANTS
            .iter()
            .filter_map(|v| Mode::from_u8(v.value as u8))
            .filter(|m| m.sent_by_agents())
            .map(|m| m as u8)
            .collect()
    }
}

wire_enum! {
    doc = "Why an agent sent its last valid reply again instead of this tick's ([`Command::held`]); \
         the world counts each episode, and `faults.max_consecutive_drops` freezes an MRV that holds \
         that many ticks in a row, as it does for dropped answers.";
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum Held: u8, from_u8 {
        /// Not held: this tick's own reply.
        No = 0,
        /// The agent's step raised (an exception, a panic caught by the kit).
        StepError = 1,
        /// The step's reply had a number that is not finite.
        NonFinite = 2,
        /// The step's reply had a track rate above the run's `max_track_rate`.
        AbsurdTrackRate = 3,
        /// The step's reply had a mode or beacon out of range.
        BadMode = 4,
        /// The step's reply could not be encoded (a wrong type).
        WrongType = 5,
        /// A `--ros2-control` MRV's controller sent no Twist in time for this tick: its serving
        /// thread held the tick before the world's deadline so the next Twist answers the next
        /// tick (held only once in a row; a controller late again is the world's to find silent).
        Late = 6,
        /// The step's reply had a message longer than the run's `comms.message_bytes`.
        MessageTooLong = 7,
    }
}

impl Held {
    /// Its name in `events.csv` (`detected_by` of a `held` row) and `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            Held::No => "none",
            Held::StepError => "step_error",
            Held::NonFinite => "non_finite",
            Held::AbsurdTrackRate => "absurd_track_rate",
            Held::BadMode => "bad_mode",
            Held::WrongType => "wrong_type",
            Held::Late => "late",
            Held::MessageTooLong => "message_too_long",
        }
    }

    /// The reason named by `name` (an `events.csv` `held` row's `detected_by`).
    pub fn from_name(name: &str) -> Option<Held> {
        Held::VARIANTS.iter().filter_map(|v| Held::from_u8(v.value as u8)).find(|h| h.name() == name)
    }

    /// Why the reply was held, as the world's warning says it.
    pub fn cause(self) -> &'static str {
        match self {
            Held::No => "it was not held",
            Held::Late => "its ROS 2 controller sent no Twist in time",
            _ => "its step failed",
        }
    }
}

/// How many of an agent's hypotheses a [`Command`] carries (`estimator.kind = gsf`).
pub const WIRE_HYPOTHESES: usize = 8;

wire_struct! {
    doc = "One hypothesis of a Gaussian-sum estimator, for the record and the viewer's ghosts.";
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Pod, Zeroable)]
    #[type_name("mrv::Hypothesis")]
    pub struct Hypothesis {
        /// Its mean `(x̂, ŷ, θ̂)`.
        pub estimate: [f64; 3],
        /// Its weight in `[0, 1]`.
        pub weight: f64,
    }
}

wire_struct! {
    doc = "Agent `i` → world, once per tick: the track rates to apply over `[t_k, t_{k+1}]`, the \
         beacon, and the agent's estimate for the record.";
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
    #[type_name("mrv::Command")]
    pub struct Command {
        pub header: Header,
        /// Commanded track rates `ω = (ω_r, ω_l)` (rad/s).
        pub track_rates: [f64; 2],
        /// Estimate `p̂ = (x̂, ŷ, θ̂)` after this tick's update (the truth in `truth` mode).
        pub estimate: [f64; 3],
        /// Upper triangle of `P`: `xx, xy, xθ, yy, yθ, θθ`.
        pub covariance: [f64; 6],
        /// Normalised innovation squared of this tick's update; 0 when there was none.
        pub nis: f64,
        /// Dimension of this tick's measurement (0: no update).
        pub update_dim: u32,
        /// 1 if the MRV sees the target: its can-see beacon.
        pub beacon: u8,
        /// A [`Mode`] as `u8`.
        pub mode: u8,
        /// A [`Held`] as `u8`: 0 for a reply of this tick's step; otherwise the agent's step
        /// failed this tick and this is its last valid reply sent again, and why.
        pub held: u8,
        pub _pad: u8,
        /// Agent's `CLOCK_MONOTONIC` (ns) when it took the sample; 0 in-process.
        pub received_ns: u64,
        /// Process id of the agent (Hello), 0 otherwise.
        pub pid: u32,
        /// Length of the payload in `message` (bytes; 0: no message this tick). At most the
        /// run's `comms.message_bytes`: a longer one is dropped as a bad answer (a kit writes the
        /// true length of a payload longer than `message` holds, so the drop names it).
        pub message_len: u32,
        /// Hash of the scenario the agent runs (Hello).
        pub scenario_hash: u64,
        /// Valid entries at the front of `hypotheses`, heaviest first; 0 for a single-Gaussian
        /// filter (the EKF), whose mixture is `estimate` and `covariance`.
        pub n_hypotheses: u32,
        pub _pad3: u32,
        /// Mean of the whole mixture (moment matched); read only when `n_hypotheses ≥ 1`.
        pub mixture: [f64; 3],
        /// Upper triangle of the mixture's covariance; read only when `n_hypotheses ≥ 1`.
        pub mixture_covariance: [f64; 6],
        /// The heaviest hypotheses (at most [`WIRE_HYPOTHESES`] of however many the agent keeps).
        pub hypotheses: [Hypothesis; WIRE_HYPOTHESES],
        /// The payload for the MRV's neighbours (`comms`): its first `message_len` bytes; the
        /// world delivers it in the next sample's [`Inbox`] and never reads it.
        pub message: [u8; MAX_MESSAGE_BYTES],
        /// Entries of `values` this command carries: the declared count (0 for an agent that
        /// declared none); another count records the tick's values as missing.
        pub n_values: u32,
        pub _pad4: u32,
        /// The agent's declared values this tick, in the order of its [`Declaration`]; NaN for
        /// none this tick. Recorded, never read by the world's dynamics: a value that is not
        /// finite or NaN is recorded as missing and said once, and the command stands.
        pub values: [f64; MAX_VALUES],
    }
}

impl Default for Command {
    #[inline]
    fn default() -> Self {
        Self {
            header: Header::default(),
            track_rates: [0.0; 2],
            estimate: [0.0; 3],
            covariance: [0.0; 6],
            nis: 0.0,
            update_dim: 0,
            beacon: 0,
            mode: Mode::Blind as u8,
            held: 0,
            _pad: 0,
            received_ns: 0,
            pid: 0,
            message_len: 0,
            scenario_hash: 0,
            n_hypotheses: 0,
            _pad3: 0,
            mixture: [0.0; 3],
            mixture_covariance: [0.0; 6],
            hypotheses: [Hypothesis::default(); WIRE_HYPOTHESES],
            message: [0; MAX_MESSAGE_BYTES],
            n_values: 0,
            _pad4: 0,
            values: [0.0; MAX_VALUES],
        }
    }
}

impl Command {
    /// The payload this command carries for the neighbours (empty: none).
    #[inline]
    pub fn message(&self) -> &[u8] {
        &self.message[..(self.message_len as usize).min(MAX_MESSAGE_BYTES)]
    }

    /// Sets the payload; one longer than the wire holds keeps its true length in `message_len`
    /// (so that the world's drop names it) and its first [`MAX_MESSAGE_BYTES`] bytes.
    pub fn set_message(&mut self, payload: &[u8]) {
        let n = payload.len().min(MAX_MESSAGE_BYTES);
        self.message = [0; MAX_MESSAGE_BYTES];
        self.message[..n].copy_from_slice(&payload[..n]);
        self.message_len = payload.len().min(u32::MAX as usize) as u32;
    }

    /// The values this command carries (clamped to the array, whatever `n_values` says).
    #[inline]
    pub fn values(&self) -> &[f64] {
        &self.values[..(self.n_values as usize).min(MAX_VALUES)]
    }

    /// Sets declared value `k` (0-based, in the order of the declaration) for this tick; the
    /// command then carries at least `k + 1` values, those not set NaN (none this tick).
    /// An index past [`MAX_VALUES`] is ignored (a declaration cannot name it).
    pub fn set_value(&mut self, k: usize, v: f64) {
        if k >= MAX_VALUES {
            return;
        }
        let n = self.values().len();
        if k >= n {
            self.values[n..=k].fill(f64::NAN);
            self.n_values = k as u32 + 1;
        }
        self.values[k] = v;
    }

    /// Carries `n` values, all NaN (none this tick): what an agent that declared `n` values
    /// starts each tick's command with before [`Self::set_value`].
    pub fn clear_values(&mut self, n: usize) {
        let n = n.min(MAX_VALUES);
        self.values = [0.0; MAX_VALUES];
        self.values[..n].fill(f64::NAN);
        self.n_values = n as u32;
    }

    /// A frozen MRV's command: no motion, beacon silent.
    pub fn halt(sender: u32, tick: u64) -> Self {
        let mut c = Self::default();
        c.header.sender = sender;
        c.header.tick = tick;
        c.header.kind = Kind::Command as u32;
        c
    }
}

/// How many named values an agent may declare ([`Declaration`]).
pub const MAX_VALUES: usize = 16;
/// Bytes of a value's name in a [`Declaration`] (UTF-8, NUL-padded; a name fills it at most).
pub const VALUE_NAME_BYTES: usize = 24;
/// Bytes of a value's unit in a [`Declaration`] (NUL-padded; may be empty).
pub const UNIT_BYTES: usize = 8;
/// How many modes of its own an agent may declare.
pub const MAX_DECLARED_MODES: usize = 8;
/// Bytes of a declared mode's name (NUL-padded).
pub const MODE_NAME_BYTES: usize = 16;
/// The [`Command::mode`] of an agent's first declared mode; the k-th is this plus k.
pub const FIRST_DECLARED_MODE: u8 = 8;

wire_struct! {
    doc = "One named value of a [`Declaration`]: its name and unit.";
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, Pod, Zeroable)]
    #[type_name("mrv::ValueName")]
    pub struct ValueName {
        /// `[a-z][a-z0-9_]*`, NUL-padded: a column of `telemetry.csv`.
        pub name: [u8; VALUE_NAME_BYTES],
        /// Printable ASCII without `,` or `"` (`m`, `rad/s`), NUL-padded; all NUL for none.
        pub unit: [u8; UNIT_BYTES],
    }
}

wire_struct! {
    doc = "One mode of an agent's own ([`Declaration`]).";
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, Pod, Zeroable)]
    #[type_name("mrv::ModeName")]
    pub struct ModeName {
        /// `[a-z][a-z0-9_]*`, NUL-padded, not a built-in mode's name.
        pub name: [u8; MODE_NAME_BYTES],
    }
}

wire_struct! {
    doc = "Agent `i` → world, once, just before a hello that sets [`header_flags::DECLARES`] (and \
         again before the hello of a restart): the values its commands carry and the modes of its \
         own. Sent on the command service as a [`Command`]-sized sample whose bytes are this \
         struct (`header.kind` [`Kind::Declare`]), so that it needs no service of its own.";
    #[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
    #[type_name("mrv::Declaration")]
    pub struct Declaration {
        /// `kind` is [`Kind::Declare`]; `tick` 0; `run_token`, `protocol` and `sender` as in
        /// the hello.
        pub header: Header,
        /// Entries at the front of `values` (at most [`MAX_VALUES`]).
        pub n_values: u32,
        /// Entries at the front of `modes` (at most [`MAX_DECLARED_MODES`]): mode
        /// [`FIRST_DECLARED_MODE`] + k is `modes[k]`.
        pub n_modes: u32,
        pub values: [ValueName; MAX_VALUES],
        pub modes: [ModeName; MAX_DECLARED_MODES],
        pub _reserved: [u8; 16],
    }
}

impl Default for Declaration {
    fn default() -> Self {
        Self {
            header: Header { kind: Kind::Declare as u32, ..Header::default() },
            n_values: 0,
            n_modes: 0,
            values: [ValueName::default(); MAX_VALUES],
            modes: [ModeName::default(); MAX_DECLARED_MODES],
            _reserved: [0; 16],
        }
    }
}

impl Declaration {
    /// The command-sized sample that carries it on the command service.
    pub fn as_command(&self) -> Command {
        bytemuck::cast(*self)
    }

    /// The declaration a [`Kind::Declare`] sample carries.
    pub fn of_command(c: &Command) -> Self {
        bytemuck::cast(*c)
    }
}

wire_struct! {
    doc = "One neighbour's message as delivered: the payload its agent sent (`comms`), on the \
         receiver's neighbour entry of the same index.";
    #[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
    #[type_name("mrv::Message")]
    pub struct Message {
        /// The sender's MRV id (the id of the neighbour entry of the same index).
        pub from: u32,
        /// Bytes of `bytes` that are the payload; 0: nothing from this neighbour this tick (it
        /// sent none, or it was lost, or it is beyond `comms.range`).
        pub len: u32,
        /// The tick the sender's agent sent it at (its command's tick).
        pub sent_tick: u64,
        /// The payload; bytes past `len` are zero.
        pub bytes: [u8; MAX_MESSAGE_BYTES],
    }
}

impl Default for Message {
    fn default() -> Self {
        Self { from: 0, len: 0, sent_tick: 0, bytes: [0; MAX_MESSAGE_BYTES] }
    }
}

impl Message {
    /// The payload (empty when nothing came).
    #[inline]
    pub fn payload(&self) -> &[u8] {
        &self.bytes[..(self.len as usize).min(MAX_MESSAGE_BYTES)]
    }
}

wire_struct! {
    doc = "World → agent `i`, once per tick and only when `comms.message_bytes > 0`, published just \
         before the tick's [`SensorSample`] on its own service: the neighbours' messages, \
         `messages[k]` on `neighbours[k]` of the sample of the same tick.";
    #[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
    #[type_name("mrv::Inbox")]
    pub struct Inbox {
        /// `tick` is the sample's; `kind` is [`Kind::Sensors`].
        pub header: Header,
        /// Entries at the front of `messages`: the sample's `n_neighbours`.
        pub n_messages: u32,
        /// Entries of the first `n_messages` with `len > 0`.
        pub delivered: u32,
        pub messages: [Message; MAX_NEIGHBOURS],
    }
}

impl Default for Inbox {
    fn default() -> Self {
        Self { header: Header::default(), n_messages: 0, delivered: 0, messages: [Message::default(); MAX_NEIGHBOURS] }
    }
}

impl Inbox {
    /// The entries beside the sample's neighbours (clamped to the array).
    #[inline]
    pub fn messages(&self) -> &[Message] {
        &self.messages[..(self.n_messages as usize).min(MAX_NEIGHBOURS)]
    }
}

// The layout is the wire protocol (docs/protocol.md, include/mrv_protocol.h): a change to any
// size or offset must be deliberate, so it fails the build here first.
const _: () = {
    use std::mem::{offset_of, size_of};
    assert!(size_of::<Header>() == 40);
    assert!(offset_of!(Header, protocol) == 8 && offset_of!(Header, flags) == 12 && offset_of!(Header, tick) == 16);
    assert!(offset_of!(Header, sender) == 24 && offset_of!(Header, kind) == 28 && offset_of!(Header, sent_ns) == 32);
    assert!(size_of::<NeighbourObs>() == 32);
    assert!(offset_of!(NeighbourObs, ahead) == 8 && offset_of!(NeighbourObs, left) == 16);
    assert!(offset_of!(NeighbourObs, id) == 24 && offset_of!(NeighbourObs, beacon) == 28);
    assert!(size_of::<SensorSample>() == 2_208);
    assert!(size_of::<SensorSample>() == 160 + MAX_NEIGHBOURS * size_of::<NeighbourObs>());
    assert!(offset_of!(SensorSample, time) == 40 && offset_of!(SensorSample, odometry) == 48);
    assert!(offset_of!(SensorSample, fix_position) == 64 && offset_of!(SensorSample, fix_range) == 80);
    assert!(offset_of!(SensorSample, fix_heading) == 88 && offset_of!(SensorSample, truth) == 96);
    assert!(offset_of!(SensorSample, flags) == 120 && offset_of!(SensorSample, n_neighbours) == 124);
    assert!(offset_of!(SensorSample, wake_after) == 128 && offset_of!(SensorSample, recipient) == 132);
    assert!(offset_of!(SensorSample, fix_tick) == 136 && offset_of!(SensorSample, neighbours_tick) == 144);
    assert!(offset_of!(SensorSample, target_tick) == 152 && offset_of!(SensorSample, neighbours) == 160);
    assert!(size_of::<Command>() == 704);
    assert!(offset_of!(Command, message_len) == 156 && offset_of!(Command, message) == 504);
    assert!(offset_of!(Command, n_values) == 568 && offset_of!(Command, values) == 576);
    assert!(size_of::<Declaration>() == size_of::<Command>() && size_of::<ValueName>() == 32);
    assert!(offset_of!(Declaration, n_values) == 40 && offset_of!(Declaration, values) == 48);
    assert!(offset_of!(Declaration, modes) == 560 && offset_of!(Declaration, _reserved) == 688);
    assert!(size_of::<Message>() == 80 && offset_of!(Message, sent_tick) == 8 && offset_of!(Message, bytes) == 16);
    assert!(size_of::<Inbox>() == 48 + MAX_NEIGHBOURS * size_of::<Message>());
    assert!(offset_of!(Inbox, n_messages) == 40 && offset_of!(Inbox, messages) == 48);
    assert!(size_of::<Hypothesis>() == 32 && offset_of!(Hypothesis, weight) == 24);
    assert!(offset_of!(Command, n_hypotheses) == 168 && offset_of!(Command, mixture) == 176);
    assert!(offset_of!(Command, mixture_covariance) == 200 && offset_of!(Command, hypotheses) == 248);
    assert!(offset_of!(Command, track_rates) == 40 && offset_of!(Command, estimate) == 56);
    assert!(offset_of!(Command, covariance) == 80 && offset_of!(Command, nis) == 128);
    assert!(offset_of!(Command, update_dim) == 136 && offset_of!(Command, beacon) == 140);
    assert!(offset_of!(Command, mode) == 141 && offset_of!(Command, held) == 142);
    assert!(offset_of!(Command, received_ns) == 144);
    assert!(offset_of!(Command, pid) == 152 && offset_of!(Command, scenario_hash) == 160);
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_held_reason_is_found_by_its_name_and_says_its_cause() {
        for v in Held::VARIANTS {
            let h = Held::from_u8(v.value as u8).expect("a variant");
            assert_eq!(Held::from_name(h.name()), Some(h));
            assert!(!h.cause().is_empty());
        }
        assert_eq!(Held::from_name("nosuch"), None);
        assert_eq!(Held::Late.cause(), "its ROS 2 controller sent no Twist in time");
        assert_eq!(Mode::agent_values(), vec![0, 1, 2, 3, 4, 7]);
    }
}
