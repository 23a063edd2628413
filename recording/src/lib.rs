//! `run.bin`: the binary recording of a run, written streaming and read back incrementally.
//!
//! Layout: the 8-byte magic `MRVREC\0\x01`, then records `[u32 length][u32 CRC-32][payload]`
//! (little endian). The first record is the [`Header`]; then one [`Frame`] per recorded tick;
//! the last is a [`Footer`] when the run ended normally. A file cut short (the run was killed)
//! reads up to its last whole frame; a bad magic, a failed CRC or a malformed record is refused.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use ipc::codec;

pub mod modes;
pub use modes::{mode_name, mode_rgba};

pub const MAGIC: [u8; 8] = *b"MRVREC\x00\x01";
/// Bumped whenever a record type or the random streams change. Format 2 added
/// [`Frame::hypotheses`]; format 1 files are still read (with none). Format 3 adds the
/// [`FrameMessages`] record before each frame; only runs with messages (`comms`) write it
/// ([`format_for`]), so a run without messages writes format 2, byte for byte as before.
/// Format 4 adds the agents' own values: a [`RunDeclarations`] record right after the header
/// and a [`FrameTelemetry`] record before each frame; only runs where an agent declared values
/// or modes write it.
pub const FORMAT_VERSION: u32 = 4;

/// The format a run writes: 4 when an agent declared values or modes of its own, else 3 with
/// messages, else 2.
pub fn format_for(messages: bool, telemetry: bool) -> u32 {
    match (telemetry, messages) {
        (true, _) => 4,
        (false, true) => 3,
        (false, false) => 2,
    }
}
/// The oldest format this build reads.
pub const OLDEST_FORMAT: u32 = 1;

/// What is known before the first tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub format_version: u32,
    /// `swarm` build that wrote it.
    pub build: String,
    /// The resolved scenario as TOML (variant applied).
    pub scenario_toml: String,
    pub scenario: String,
    pub variant: Option<String>,
    pub seed: u64,
    pub mrvs: u32,
    pub dt: f64,
    pub ticks: u64,
    /// Frames are written every `every` ticks (and at the last tick).
    pub every: u32,
    pub parked: Vec<bool>,
}

/// One MRV in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct MrvFrame {
    /// True pose.
    pub truth: [f64; 3],
    /// Estimate (truth in `truth` mode).
    pub estimate: [f64; 3],
    /// Upper triangle of `P`: xx, xy, xθ, yy, yθ, θθ.
    pub covariance: [f32; 6],
    /// Commanded track rates.
    pub track_rates: [f32; 2],
    /// Fix error this tick (`fix − truth`): x, y, θ (full) or range, θ (partial, third 0).
    pub fix_error: [f32; 3],
    /// Bit 0: a fix arrived; bit 1: it had the position; bit 2: it had the range.
    pub fix_flags: u8,
    /// `ipc::Mode` as u8.
    pub mode: u8,
    pub beacon: u8,
    pub sees_target: u8,
    /// NIS of this tick's update (0 when none) and its dimension.
    pub nis: f32,
    pub update_dim: u8,
}

/// A fault event (only the deterministic part: detection latencies go to `events.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRecord {
    pub tick: u64,
    pub agent: u32,
    pub fault: String,
}

/// One recorded tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Frame {
    pub tick: u64,
    pub time: f64,
    pub mrvs: Vec<MrvFrame>,
    /// Faults since the previous frame.
    pub faults: Vec<FaultRecord>,
    /// The bearing hypotheses of the MRVs that keep several (`estimator.kind = gsf`), the
    /// heaviest of each first; empty for the EKF.
    pub hypotheses: Vec<HypothesisRecord>,
    /// The messages of this tick (format 3; `None` without messages). Written as a record of
    /// its own before the frame's, so a frame of a run without messages encodes as in format 2.
    #[serde(skip)]
    pub messages: Option<Box<FrameMessages>>,
    /// The agents' declared values of this tick (format 4; `None` when no agent declared any).
    /// A record of its own before the frame's, as the messages are.
    #[serde(skip)]
    pub telemetry: Option<Box<FrameTelemetry>>,
}

/// What each MRV's agent declared for the run (format 4), by MRV id: `None` for an MRV whose
/// agent declared nothing (or whose declaration the world refused).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct RunDeclarations {
    pub mrvs: Vec<Option<ipc::Declared>>,
}

impl RunDeclarations {
    /// Whether any MRV declared anything (so the run writes format 4).
    pub fn any(&self) -> bool {
        self.mrvs.iter().flatten().next().is_some()
    }

    /// The value names of every MRV, each once, in the order first declared (the columns of
    /// `telemetry.csv`), with their units.
    pub fn columns(&self) -> Vec<ipc::Channel> {
        let mut out: Vec<ipc::Channel> = Vec::new();
        for c in self.mrvs.iter().flatten().flat_map(|d| &d.values) {
            if !out.iter().any(|o| o.name == c.name) {
                out.push(c.clone());
            }
        }
        out
    }

    /// Per MRV, the position in [`Self::columns`] of each of its values, in its order.
    pub fn column_of_each(&self) -> Vec<Vec<usize>> {
        let columns = self.columns();
        self.mrvs
            .iter()
            .map(|d| {
                d.iter()
                    .flat_map(|d| &d.values)
                    .map(|c| columns.iter().position(|o| o.name == c.name).unwrap_or_default())
                    .collect()
            })
            .collect()
    }

    /// The name of mode value `mode` of MRV `mrv`: its own declared mode, else the report's.
    pub fn mode_name(&self, mrv: usize, mode: u8) -> &str {
        self.mrvs.get(mrv).and_then(Option::as_ref).and_then(|d| d.mode_name(mode)).unwrap_or(modes::mode_name(mode))
    }
}

/// The declared values of one recorded tick: one row per active MRV whose agent declared
/// values, in the order of its declaration (NaN: none this tick, or a bad value).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct FrameTelemetry {
    pub rows: Vec<TelemetryRow>,
}

/// One MRV's values in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TelemetryRow {
    pub mrv: u32,
    pub values: Vec<f64>,
}

/// The messages of one recorded tick: what each MRV sent (after a liar's lie: what the world
/// put on the air) and every delivery.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct FrameMessages {
    pub sent: Vec<SentMessage>,
    pub delivered: Vec<DeliveredMessage>,
}

/// One MRV's message of this tick.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct SentMessage {
    pub mrv: u32,
    pub bytes: Vec<u8>,
}

/// One message in one MRV's inbox this tick.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct DeliveredMessage {
    pub to: u32,
    pub from: u32,
    /// The tick its sender sent it at (earlier than the frame's under `comms.delay_ticks` or a
    /// sensing delay).
    pub sent_tick: u64,
    pub bytes: Vec<u8>,
}

/// One hypothesis of one MRV's Gaussian sum in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct HypothesisRecord {
    pub mrv: u32,
    /// Its mean position.
    pub x: f32,
    pub y: f32,
    /// Its weight in the MRV's sum.
    pub weight: f32,
}

/// Format 1's frame, before [`Frame::hypotheses`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct FrameV1 {
    tick: u64,
    time: f64,
    mrvs: Vec<MrvFrame>,
    faults: Vec<FaultRecord>,
}

/// Format 1's records (the same variant order as [`Record`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum RecordV1 {
    Header(Header),
    Frame(FrameV1),
    Footer(Footer),
}

impl From<RecordV1> for Record {
    fn from(r: RecordV1) -> Self {
        match r {
            RecordV1::Header(h) => Record::Header(h),
            RecordV1::Frame(f) => Record::Frame(Frame {
                tick: f.tick,
                time: f.time,
                mrvs: f.mrvs,
                faults: f.faults,
                hypotheses: Vec::new(),
                messages: None,
                telemetry: None,
            }),
            RecordV1::Footer(f) => Record::Footer(f),
        }
    }
}

/// Written when the run ends normally.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Footer {
    pub complete: bool,
    pub last_tick: u64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
enum Record {
    Header(Header),
    Frame(Frame),
    Footer(Footer),
    /// Format 3: the messages of the frame that follows.
    Messages(FrameMessages),
    /// Format 4: right after the header, what the agents declared.
    Declarations(RunDeclarations),
    /// Format 4: the declared values of the frame that follows.
    Telemetry(FrameTelemetry),
}

/// [`Record`] by reference, for writing without copies; encodes identically (same variant order).
#[derive(Serialize)]
enum RecordRef<'a> {
    Header(&'a Header),
    Frame(&'a Frame),
    Footer(&'a Footer),
    Messages(&'a FrameMessages),
    Declarations(&'a RunDeclarations),
    Telemetry(&'a FrameTelemetry),
}

/// Sees every recorded frame, the one `run.bin` gets: the Foxglove stream and `run.mcap`.
pub trait FrameObserver: Send {
    fn frame(&mut self, f: &Frame) -> anyhow::Result<()>;
    /// The run ended: close what is open.
    fn finish(self: Box<Self>) -> anyhow::Result<()>;
}

/// Why a recording could not be read (or written).
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: {cause}")]
    /// The cause is part of the message, not a `source`: a printed chain says it once.
    Io { path: PathBuf, cause: std::io::Error },
    #[error("{path}: not an mrv-swarm recording (bad magic)")]
    Foreign { path: PathBuf },
    #[error("{path}: recording format {found}, this build reads {OLDEST_FORMAT} to {FORMAT_VERSION}")]
    Version { path: PathBuf, found: u32 },
    #[error("{path}: corrupt record at byte {offset}: {message}")]
    Corrupt { path: PathBuf, offset: u64, message: String },
    #[error("{path}: the recorded scenario does not parse (line {line} of its TOML: {message})")]
    Scenario { path: PathBuf, line: usize, message: String },
    #[error(
        "{path}: no whole frame to draw (the file ends at byte {len}, within the first frame or right after the header)"
    )]
    Empty { path: PathBuf, len: u64 },
    /// SIGINT or SIGTERM while it was read (exit 130).
    #[error("{path}: interrupted while reading it")]
    Interrupted { path: PathBuf },
}

/// The scenario embedded in a recording's header; the error names the file, the line of the
/// embedded TOML and what is wrong, in one line.
pub fn recorded_scenario(path: &Path, header: &Header) -> Result<model::Scenario, RecordingError> {
    model::scenario::from_toml(&header.scenario_toml).map_err(|e| RecordingError::Scenario {
        path: path.to_path_buf(),
        line: e
            .span()
            .map_or(1, |s| header.scenario_toml[..s.start.min(header.scenario_toml.len())].lines().count().max(1)),
        message: e.message().trim().replace('\n', "; "),
    })
}

/// Encodes records into a buffered file.
struct Encoder {
    out: BufWriter<File>,
    path: PathBuf,
    buf: Vec<u8>,
}

impl Encoder {
    fn write(&mut self, r: &RecordRef<'_>) -> Result<(), RecordingError> {
        self.buf.clear();
        codec::encode_into(r, &mut self.buf).map_err(|message| RecordingError::Corrupt {
            path: self.path.clone(),
            offset: 0,
            message,
        })?;
        let crc = crc32fast::hash(&self.buf);
        let io = |source| RecordingError::Io { path: self.path.clone(), cause: source };
        self.out.write_all(&(self.buf.len() as u32).to_le_bytes()).map_err(io)?;
        self.out.write_all(&crc.to_le_bytes()).map_err(io)?;
        self.out.write_all(&self.buf).map_err(io)
    }
}

/// Frames waiting for the writer thread; more would only hold memory.
const QUEUE: usize = 4;

/// Streams a recording: the caller hands over frames; a writer thread encodes, checksums and
/// writes them, so a 10,000-MRV run pays for a copy, not for the encoding (measured in
/// docs/performance.md). Frame buffers come back for reuse.
pub struct RecordingWriter {
    to_writer: Option<std::sync::mpsc::SyncSender<Box<Frame>>>,
    recycled: std::sync::mpsc::Receiver<Box<Frame>>,
    thread: Option<std::thread::JoinHandle<Result<Encoder, RecordingError>>>,
    /// Frames back from the writer thread, boxed as the channels carry them (a frame moves
    /// between the threads as a pointer, never copied).
    #[allow(clippy::vec_box)]
    spare: Vec<Box<Frame>>,
}

impl RecordingWriter {
    /// Starts `path` with `header` and, in format 4, what the agents declared.
    pub fn create(path: &Path, header: &Header, declarations: &RunDeclarations) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io { path: path.to_path_buf(), cause: source };
        let file = File::create(path).map_err(io)?;
        let mut enc =
            Encoder { out: BufWriter::with_capacity(1 << 20, file), path: path.to_path_buf(), buf: Vec::new() };
        enc.out.write_all(&MAGIC).map_err(io)?;
        enc.write(&RecordRef::Header(header))?;
        if header.format_version >= 4 {
            enc.write(&RecordRef::Declarations(declarations))?;
        }
        let (tx, rx) = std::sync::mpsc::sync_channel::<Box<Frame>>(QUEUE);
        let (back_tx, back_rx) = std::sync::mpsc::channel::<Box<Frame>>();
        let thread = std::thread::Builder::new()
            .name("recording".into())
            .spawn(move || {
                for f in rx {
                    if let Some(m) = &f.messages {
                        enc.write(&RecordRef::Messages(m))?;
                    }
                    if let Some(t) = &f.telemetry {
                        enc.write(&RecordRef::Telemetry(t))?;
                    }
                    enc.write(&RecordRef::Frame(&f))?;
                    let _ = back_tx.send(f);
                }
                Ok(enc)
            })
            .map_err(io)?;
        Ok(Self { to_writer: Some(tx), recycled: back_rx, thread: Some(thread), spare: Vec::new() })
    }

    /// A frame buffer to fill (recycled when possible).
    pub fn buffer(&mut self) -> Box<Frame> {
        while let Ok(f) = self.recycled.try_recv() {
            self.spare.push(f);
        }
        self.spare.pop().unwrap_or_else(|| Box::new(Frame::default()))
    }

    /// Queues a frame for writing.
    pub fn send(&mut self, f: Box<Frame>) -> Result<(), RecordingError> {
        let tx = self.to_writer.as_ref().ok_or_else(|| self.stopped())?;
        if tx.send(f).is_err() {
            // The writer thread stopped on an error: report it.
            return Err(self.join().err().unwrap_or_else(|| self.stopped()));
        }
        Ok(())
    }

    /// Queues a copy of `f`.
    pub fn frame(&mut self, f: &Frame) -> Result<(), RecordingError> {
        let mut b = self.buffer();
        b.tick = f.tick;
        b.time = f.time;
        b.mrvs.clone_from(&f.mrvs);
        b.faults.clone_from(&f.faults);
        b.hypotheses.clone_from(&f.hypotheses);
        b.messages.clone_from(&f.messages);
        b.telemetry.clone_from(&f.telemetry);
        self.send(b)
    }

    fn stopped(&self) -> RecordingError {
        RecordingError::Io { path: PathBuf::from("run.bin"), cause: std::io::Error::other("recording writer stopped") }
    }

    fn join(&mut self) -> Result<Encoder, RecordingError> {
        self.to_writer = None;
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            _ => Err(self.stopped()),
        }
    }

    /// Writes everything queued, the footer, and flushes.
    pub fn finish(mut self, footer: &Footer) -> Result<(), RecordingError> {
        let mut enc = self.join()?;
        enc.write(&RecordRef::Footer(footer))?;
        enc.out.flush().map_err(|source| RecordingError::Io { path: enc.path.clone(), cause: source })
    }
}

impl Drop for RecordingWriter {
    fn drop(&mut self) {
        // A writer dropped without finish (an error elsewhere) still writes what it has.
        let _ = self.join().map(|mut e| e.out.flush());
    }
}

/// Reads a recording frame by frame.
pub struct RecordingReader {
    input: BufReader<File>,
    path: PathBuf,
    offset: u64,
    /// The file's length when last looked at (a recording still being written grows).
    file_len: u64,
    /// The payload of the record being read, reused from record to record.
    body: Vec<u8>,
    pub header: Header,
    /// Set once the footer has been read.
    pub footer: Option<Footer>,
    /// Set when the file ended inside a record (the writer was killed).
    pub truncated: bool,
    /// What the agents declared (format 4; empty before).
    pub declarations: RunDeclarations,
}

enum Next {
    Record(Record),
    Eof,
    Truncated,
}

impl RecordingReader {
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        let io = |source| RecordingError::Io { path: path.to_path_buf(), cause: source };
        let file = File::open(path).map_err(io)?;
        let file_len = file.metadata().map_err(io)?.len();
        let mut input = BufReader::with_capacity(1 << 20, file);
        let mut magic = [0u8; 8];
        if input.read_exact(&mut magic).is_err() || magic != MAGIC {
            return Err(RecordingError::Foreign { path: path.to_path_buf() });
        }
        let mut r = Self {
            input,
            path: path.to_path_buf(),
            offset: 8,
            file_len,
            body: Vec::new(),
            header: Header {
                format_version: 0,
                build: String::new(),
                scenario_toml: String::new(),
                scenario: String::new(),
                variant: None,
                seed: 0,
                mrvs: 0,
                dt: 0.0,
                ticks: 0,
                every: 1,
                parked: Vec::new(),
            },
            footer: None,
            truncated: false,
            declarations: RunDeclarations::default(),
        };
        match r.next_record()? {
            Next::Record(Record::Header(h)) => {
                if !(OLDEST_FORMAT..=FORMAT_VERSION).contains(&h.format_version) {
                    return Err(RecordingError::Version { path: path.to_path_buf(), found: h.format_version });
                }
                r.header = h;
            }
            _ => return Err(r.corrupt("the first record is not a header")),
        }
        if r.header.format_version >= 4 {
            match r.next_record()? {
                Next::Record(Record::Declarations(d)) if d.mrvs.len() == r.header.mrvs as usize => r.declarations = d,
                Next::Record(Record::Declarations(d)) => {
                    return Err(r.corrupt(format!(
                        "declarations of {} MRVs in a run of {}",
                        d.mrvs.len(),
                        r.header.mrvs
                    )));
                }
                Next::Eof | Next::Truncated => r.truncated = true,
                _ => return Err(r.corrupt("a format-4 recording whose header is not followed by the declarations")),
            }
        }
        Ok(r)
    }

    /// Whether `len` bytes follow the current record's 8-byte head. The file is looked at again
    /// only when the length known says too few (a recording still being written grows).
    fn file_holds(&mut self, len: u64) -> Result<bool, RecordingError> {
        let end = self.offset + 8 + len;
        if self.file_len < end {
            let meta = self.input.get_ref().metadata();
            self.file_len = meta.map_err(|source| RecordingError::Io { path: self.path.clone(), cause: source })?.len();
        }
        Ok(self.file_len >= end)
    }

    /// Capacity of the reused record buffer (bytes): never more than the largest record read.
    pub fn buffer_capacity(&self) -> usize {
        self.body.capacity()
    }

    fn corrupt(&self, message: impl Into<String>) -> RecordingError {
        RecordingError::Corrupt { path: self.path.clone(), offset: self.offset, message: message.into() }
    }

    fn next_record(&mut self) -> Result<Next, RecordingError> {
        let mut head = [0u8; 8];
        match read_full(&mut self.input, &mut head) {
            Ok(0) => return Ok(Next::Eof),
            Ok(8) => {}
            Ok(_) => return Ok(Next::Truncated),
            Err(source) => return Err(RecordingError::Io { path: self.path.clone(), cause: source }),
        }
        let len = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
        let crc = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
        if len > codec::MAX_RECORD {
            return Err(self.corrupt(format!("record length {len} is absurd")));
        }
        // A length field is trusted only as far as the file reaches: a corrupt one must not
        // allocate up to MAX_RECORD before the CRC can refuse it. Past the end it reads as a
        // file cut inside a record, as the truncated file it most likely is.
        if !self.file_holds(len as u64)? {
            return Ok(Next::Truncated);
        }
        let mut body = std::mem::take(&mut self.body);
        body.clear();
        body.resize(len, 0);
        let read = read_full(&mut self.input, &mut body);
        let next = match read {
            Ok(n) if n == len => {
                if crc32fast::hash(&body) != crc {
                    Err(self.corrupt("checksum mismatch"))
                } else {
                    // The header record is the same in every format; frames of format 1 lack
                    // the hypotheses.
                    let decoded = match self.header.format_version {
                        1 => codec::decode::<RecordV1>(&body).map(Record::from),
                        _ => codec::decode::<Record>(&body),
                    };
                    decoded.map(Next::Record).map_err(|m| self.corrupt(m))
                }
            }
            Ok(_) => Ok(Next::Truncated),
            Err(source) => Err(RecordingError::Io { path: self.path.clone(), cause: source }),
        };
        self.body = body;
        let next = next?;
        if matches!(next, Next::Truncated) {
            return Ok(next);
        }
        self.offset += 8 + len as u64;
        Ok(next)
    }

    /// The next frame; `None` at the footer or at the end of a truncated file.
    pub fn next_frame(&mut self) -> Result<Option<Frame>, RecordingError> {
        if self.footer.is_some() || self.truncated {
            return Ok(None);
        }
        let (mut messages, mut telemetry) = (None, None);
        loop {
            match self.next_record()? {
                Next::Record(Record::Messages(m)) if messages.is_none() && telemetry.is_none() => {
                    messages = Some(Box::new(m))
                }
                Next::Record(Record::Messages(_)) => {
                    return Err(self.corrupt("a message record where a frame or its values belong"));
                }
                Next::Record(Record::Telemetry(t)) if telemetry.is_none() => telemetry = Some(Box::new(t)),
                Next::Record(Record::Telemetry(_)) => return Err(self.corrupt("two value records before a frame")),
                Next::Record(Record::Frame(mut f)) => {
                    f.messages = messages;
                    f.telemetry = telemetry;
                    return self.checked(f);
                }
                other => return self.end(other),
            }
        }
    }

    fn checked(&self, f: Frame) -> Result<Option<Frame>, RecordingError> {
        if f.mrvs.len() != self.header.mrvs as usize {
            return Err(self.corrupt(format!("frame with {} MRVs in a run of {}", f.mrvs.len(), self.header.mrvs)));
        }
        // A row's values are read by the declaration of its MRV: they must match it.
        for row in f.telemetry.iter().flat_map(|t| &t.rows) {
            let declared = self.declarations.mrvs.get(row.mrv as usize).and_then(Option::as_ref);
            if declared.is_none_or(|d| d.values.len() != row.values.len()) {
                return Err(self.corrupt(format!(
                    "tick {}: {} values of MRV {}, which declared {}",
                    f.tick,
                    row.values.len(),
                    row.mrv,
                    declared.map_or(0, |d| d.values.len())
                )));
            }
        }
        Ok(Some(f))
    }

    /// What follows the last frame.
    fn end(&mut self, next: Next) -> Result<Option<Frame>, RecordingError> {
        match next {
            Next::Record(Record::Frame(f)) => self.checked(f),
            Next::Record(Record::Messages(_)) => Err(self.corrupt("two message records before a frame")),
            Next::Record(Record::Telemetry(_)) => Err(self.corrupt("two value records before a frame")),
            Next::Record(Record::Declarations(_)) => Err(self.corrupt("declarations after the first frame")),
            Next::Record(Record::Footer(f)) => {
                self.footer = Some(f);
                Ok(None)
            }
            Next::Record(Record::Header(_)) => Err(self.corrupt("a second header")),
            Next::Eof | Next::Truncated => {
                self.truncated = true;
                Ok(None)
            }
        }
    }

    /// Every remaining whole frame; stops early with [`RecordingError::Interrupted`] once `stop`
    /// says so (asked every 64 frames; a command passes its SIGINT / SIGTERM check).
    pub fn read_all(&mut self, stop: impl Fn() -> bool) -> Result<Vec<Frame>, RecordingError> {
        let mut frames = Vec::new();
        while let Some(f) = self.next_frame()? {
            frames.push(f);
            if frames.len() % 64 == 0 && stop() {
                return Err(RecordingError::Interrupted { path: self.path.clone() });
            }
        }
        Ok(frames)
    }
}

fn read_full(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(n: u32) -> Header {
        Header {
            format_version: format_for(true, false),
            build: "test".into(),
            scenario_toml: "name = \"t\"".into(),
            scenario: "t".into(),
            variant: None,
            seed: 3,
            mrvs: n,
            dt: 0.4,
            ticks: 10,
            every: 1,
            parked: vec![false; n as usize],
        }
    }

    fn frame(tick: u64, n: usize) -> Frame {
        let m = MrvFrame {
            truth: [tick as f64, -1.5, 0.25],
            estimate: [1.0, f64::MIN_POSITIVE, -0.0],
            ..MrvFrame::default()
        };
        Frame {
            tick,
            time: tick as f64 * 0.4,
            mrvs: vec![m; n],
            faults: vec![],
            hypotheses: vec![],
            messages: None,
            telemetry: None,
        }
    }

    #[test]
    fn a_format_1_recording_reads_with_no_hypotheses() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("v1.bin");
        let mut bytes = MAGIC.to_vec();
        let mut h = header(2);
        h.format_version = 1;
        let f = frame(0, 2);
        let v1 = FrameV1 { tick: f.tick, time: f.time, mrvs: f.mrvs.clone(), faults: vec![] };
        for r in [
            RecordV1::Header(h.clone()),
            RecordV1::Frame(v1),
            RecordV1::Footer(Footer { complete: true, last_tick: 0 }),
        ] {
            let mut body = Vec::new();
            codec::encode_into(&r, &mut body).expect("encode");
            bytes.extend((body.len() as u32).to_le_bytes());
            bytes.extend(crc32fast::hash(&body).to_le_bytes());
            bytes.extend(body);
        }
        std::fs::write(&path, &bytes).expect("write");
        let mut r = RecordingReader::open(&path).expect("open v1");
        assert_eq!(r.header, h);
        assert_eq!(r.read_all(|| false).expect("frames"), vec![f]);
        assert!(r.footer.is_some());
        // A format from the future is refused, naming both.
        let mut h = header(2);
        h.format_version = FORMAT_VERSION + 1;
        let w = RecordingWriter::create(&dir.path().join("v9.bin"), &h, &RunDeclarations::default()).expect("create");
        w.finish(&Footer { complete: true, last_tick: 0 }).expect("finish");
        let e = RecordingReader::open(&dir.path().join("v9.bin")).err().expect("refused").to_string();
        assert!(
            e.contains(&format!("recording format {}, this build reads 1 to {FORMAT_VERSION}", FORMAT_VERSION + 1)),
            "{e}"
        );
    }

    #[test]
    fn round_trip_truncation_and_corruption() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("run.bin");
        let mut w = RecordingWriter::create(&path, &header(3), &RunDeclarations::default()).expect("create");
        for k in 0..5 {
            w.frame(&frame(k, 3)).expect("frame");
        }
        w.finish(&Footer { complete: true, last_tick: 4 }).expect("finish");
        let mut r = RecordingReader::open(&path).expect("open");
        assert_eq!(r.header, header(3));
        let frames = r.read_all(|| false).expect("frames");
        assert_eq!(frames, (0..5).map(|k| frame(k, 3)).collect::<Vec<_>>());
        assert_eq!(r.footer, Some(Footer { complete: true, last_tick: 4 }));

        // Cut inside the fourth frame: three whole frames remain readable.
        let bytes = std::fs::read(&path).expect("read");
        let cut = dir.path().join("cut.bin");
        let frame_len = (bytes.len() - 8) / 7; // roughly; any cut inside the file works
        std::fs::write(&cut, &bytes[..bytes.len() - frame_len * 2 - 3]).expect("write");
        let mut r = RecordingReader::open(&cut).expect("open truncated");
        let got = r.read_all(|| false).expect("whole frames");
        assert!(r.truncated && !got.is_empty() && got.len() < 5);
        assert_eq!(got[0], frame(0, 3));

        // One flipped byte in a payload is refused.
        let mut bad = bytes.clone();
        let at = bad.len() - 20;
        bad[at] ^= 0x55;
        let badp = dir.path().join("bad.bin");
        std::fs::write(&badp, &bad).expect("write");
        let mut r = RecordingReader::open(&badp).expect("header intact");
        let e = r.read_all(|| false).unwrap_err();
        assert!(e.to_string().contains("corrupt"), "{e}");

        // A length field beyond the end of the file: read as a cut, nothing allocated for it.
        let mut long = bytes[..bytes.len() - 3].to_vec();
        let first_frame = 8 + 8 + u32::from_le_bytes(bytes[8..12].try_into().expect("len")) as usize;
        long[first_frame..first_frame + 4].copy_from_slice(&0x3000_0000u32.to_le_bytes()); // 768 MiB
        let longp = dir.path().join("long.bin");
        std::fs::write(&longp, &long).expect("write");
        let mut r = RecordingReader::open(&longp).expect("header intact");
        let got = r.read_all(|| false).expect("no frame before the bad length");
        assert!(r.truncated && got.is_empty());
        assert!(
            r.buffer_capacity() <= long.len(),
            "allocated {} bytes for a {}-byte file",
            r.buffer_capacity(),
            long.len()
        );
        // And one past MAX_RECORD is corrupt, whatever the file holds.
        long[first_frame..first_frame + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&longp, &long).expect("write");
        let e = RecordingReader::open(&longp).expect("header intact").read_all(|| false).unwrap_err();
        assert!(e.to_string().contains("absurd"), "{e}");

        std::fs::write(&badp, b"hello world, not a recording").expect("write");
        assert!(matches!(RecordingReader::open(&badp), Err(RecordingError::Foreign { .. })));
    }
}

#[cfg(test)]
mod proptests {
    use super::*;
    use proptest::prelude::*;

    fn mrv() -> impl Strategy<Value = MrvFrame> {
        (
            prop::array::uniform3(any::<f64>()),
            prop::array::uniform3(-1e6f64..1e6),
            prop::array::uniform6(any::<f32>()),
            any::<u8>(),
            any::<u8>(),
        )
            .prop_map(|(truth, estimate, covariance, mode, beacon)| MrvFrame {
                truth,
                estimate,
                covariance,
                mode,
                beacon,
                ..MrvFrame::default()
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn any_recording_reads_back_bit_for_bit(frames in prop::collection::vec((any::<u64>(), prop::collection::vec(mrv(), 3)), 0..12)) {
            let dir = tempfile::tempdir().expect("tmp");
            let path = dir.path().join("run.bin");
            let mut h = Header {
                format_version: FORMAT_VERSION, build: "b".into(), scenario_toml: String::new(), scenario: "p".into(),
                variant: Some("v".into()), seed: 9, mrvs: 3, dt: 0.1, ticks: 12, every: 1, parked: vec![false, true, false],
            };
            h.ticks = frames.len() as u64;
            // MRV 2 declares two values and a mode of its own; the others nothing.
            let declared = ipc::Declared::new(&[("hops", ""), ("target_x", "m")], &["follows_relay"]).expect("declared");
            let decl = RunDeclarations { mrvs: vec![None, None, Some(declared)] };
            let mut w = RecordingWriter::create(&path, &h, &decl).expect("create");
            let written: Vec<Frame> = frames
                .iter()
                .map(|(tick, mrvs)| Frame { tick: *tick, time: *tick as f64, mrvs: mrvs.clone(), faults: vec![FaultRecord { tick: *tick, agent: 1, fault: "kill".into() }], hypotheses: vec![HypothesisRecord { mrv: 0, x: 1.0, y: -2.0, weight: 0.75 }], messages: (*tick % 2 == 0).then(|| Box::new(FrameMessages { sent: vec![SentMessage { mrv: 1, bytes: vec![*tick as u8, 7] }], delivered: vec![DeliveredMessage { to: 0, from: 1, sent_tick: *tick, bytes: vec![9] }] })), telemetry: (*tick % 3 != 0).then(|| Box::new(FrameTelemetry { rows: vec![TelemetryRow { mrv: 2, values: vec![*tick as f64, f64::NAN] }] })) })
                .collect();
            for f in &written {
                w.frame(f).expect("frame");
            }
            w.finish(&Footer { complete: true, last_tick: 7 }).expect("finish");
            let mut r = RecordingReader::open(&path).expect("open");
            prop_assert_eq!(&r.header, &h);
            prop_assert_eq!(&r.declarations, &decl);
            let back = r.read_all(|| false).expect("read");
            prop_assert_eq!(back.len(), written.len());
            for (a, b) in back.iter().zip(&written) {
                // Compare bits: NaN payloads must survive too.
                for (x, y) in a.mrvs.iter().zip(&b.mrvs) {
                    prop_assert!(x.truth.iter().zip(&y.truth).all(|(p, q)| p.to_bits() == q.to_bits()));
                    prop_assert!(x.covariance.iter().zip(&y.covariance).all(|(p, q)| p.to_bits() == q.to_bits()));
                }
                prop_assert_eq!(a.tick, b.tick);
                prop_assert_eq!(&a.messages, &b.messages);
                let bits = |f: &Frame| f.telemetry.as_ref().map(|t| t.rows.iter().map(|r| (r.mrv, r.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>())).collect::<Vec<_>>());
                prop_assert_eq!(bits(a), bits(b));
            }
            prop_assert!(!r.truncated && r.footer.is_some());
        }
    }
}
