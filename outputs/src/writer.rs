//! [`RunWriter`]: the [`TickSink`] that writes a run folder: the report's files (`arrived`,
//! `txy`, `est_txy`, `diff_txy`, `xy`) as CSV, `events.csv`, `run.bin` and, at the end,
//! `summary.json`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;

use ipc::{Command, sensor_flags as sf};
use model::{Scenario, wrap_angle};
use world::{Event, LinkError, RunEnd, Status, TickSink, TickView, World};

use super::result::ResultBuilder;
use super::summary::{Processes, RunSummary, SUMMARY_FORMAT, Timing, time_text};
use recording::{
    DeliveredMessage, FaultRecord, Footer, Frame, FrameMessages, FrameTelemetry, Header, HypothesisRecord, MrvFrame,
    RecordingWriter, RunDeclarations, SentMessage, TelemetryRow,
};

/// Who is writing.
#[derive(Debug, Clone)]
pub struct RunMeta {
    pub scenario: String,
    pub variant: Option<String>,
    pub origin: String,
    /// `in-process`, `lockstep` or `realtime`.
    pub engine: String,
}

struct Tracks {
    txy: CsvOut,
    est: CsvOut,
    diff: CsvOut,
    xy: CsvOut,
}

/// A buffered output file whose write errors name it (a full disk says which file filled it).
struct CsvOut {
    path: PathBuf,
    w: BufWriter<File>,
}

impl CsvOut {
    fn named(&self, e: std::io::Error) -> std::io::Error {
        std::io::Error::new(e.kind(), crate::files::WriteError::new(&self.path, e))
    }
}

impl Write for CsvOut {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.w.write(buf).map_err(|e| self.named(e))
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.w.write_all(buf).map_err(|e| self.named(e))
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.w.flush().map_err(|e| self.named(e))
    }
}

pub use recording::FrameObserver;

/// Writes one run's folder as the run goes.
pub struct RunWriter {
    dir: PathBuf,
    scenario: Scenario,
    meta: RunMeta,
    every: u64,
    ticks: u64,
    arrived: CsvOut,
    tracks: Option<Tracks>,
    events: CsvOut,
    recording: Option<RecordingWriter>,
    header: Header,
    observers: Vec<Box<dyn FrameObserver>>,
    /// `summary.json`'s `ros2`, asked for after the observers finished.
    ros2_info: Option<Box<dyn FnOnce() -> serde_json::Value + Send>>,
    /// The frame buffer when there is no recording to lend one.
    spare: Option<Box<Frame>>,
    /// Faults since the last recorded frame.
    faults_pending: Vec<FaultRecord>,
    result: ResultBuilder,
    started: Instant,
    line: String,
    /// Per MRV, ticks applied with each command age (index = age, capped at [`AGE_CAP`]).
    ages: Vec<Vec<u64>>,
    /// What the agents declared (empty for the report's agents): `run.bin`'s format 4 and the
    /// summary's `telemetry`.
    declarations: RunDeclarations,
    /// Per MRV, per declared value, its running figures (every tick, recorded or not).
    value_acc: Vec<Vec<super::summary::ValueAcc>>,
    /// Whether any agent declared anything, kept so that a run without declarations pays one
    /// test per tick, not a walk over every MRV.
    declaring: bool,
    /// Whether any agent declared a value (a declaration may name only modes).
    valued: bool,
}

/// Ages from this many ticks on share the last bin.
pub const AGE_CAP: usize = 255;

fn create(dir: &Path, name: &str, header: &str) -> Result<CsvOut> {
    let path = dir.join(name);
    let f = File::create(&path).map_err(|e| crate::files::WriteError::new(&path, e))?;
    let mut w = CsvOut { w: BufWriter::with_capacity(1 << 18, f), path };
    writeln!(w, "{header}")?;
    Ok(w)
}

fn io_err(e: impl std::error::Error + Send + Sync + 'static) -> LinkError {
    LinkError::Output(Box::new(e))
}

impl RunWriter {
    pub fn create(dir: &Path, scenario: &Scenario, meta: RunMeta) -> Result<Self> {
        Self::create_declared(dir, scenario, meta, RunDeclarations::default())
    }

    /// [`Self::create`] for a run whose agents declared values or modes of their own (by MRV
    /// id, as the join took them).
    pub fn create_declared(
        dir: &Path,
        scenario: &Scenario,
        meta: RunMeta,
        declarations: RunDeclarations,
    ) -> Result<Self> {
        let tracks = if scenario.output.tracks {
            Some(Tracks {
                txy: create(dir, "txy", "t,id,x,y,theta")?,
                est: create(dir, "est_txy", "t,id,x,y,theta")?,
                diff: create(dir, "diff_txy", "t,id,dx,dy,dtheta")?,
                xy: create(dir, "xy", "id,x,y")?,
            })
        } else {
            None
        };
        let n = scenario.mrv_count();
        let header = Header {
            format_version: recording::format_for(scenario.messages_on(), declarations.any()),
            build: base::build_info::build_string(),
            scenario_toml: model::scenario::to_toml(scenario)?,
            scenario: meta.scenario.clone(),
            variant: meta.variant.clone(),
            seed: scenario.seed,
            mrvs: n as u32,
            dt: scenario.dt,
            ticks: scenario.ticks(),
            every: scenario.output.every,
            parked: model::InitialConditions::generate(scenario).mrvs.iter().map(|m| m.parked).collect(),
        };
        let recording = if scenario.output.recording {
            Some(RecordingWriter::create(&dir.join("run.bin"), &header, &declarations)?)
        } else {
            None
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            scenario: scenario.clone(),
            meta,
            every: u64::from(scenario.output.every),
            ticks: scenario.ticks(),
            arrived: create(dir, "arrived", "t,arrived,ever_arrived")?,
            tracks,
            events: create(dir, "events.csv", "tick,time,agent,fault,detected_by,latency_ms,until_tick")?,
            recording,
            header,
            observers: Vec::new(),
            ros2_info: None,
            spare: None,
            faults_pending: Vec::new(),
            result: ResultBuilder::new(scenario),
            started: Instant::now(),
            line: String::with_capacity(256),
            ages: vec![Vec::new(); n],
            value_acc: declarations
                .mrvs
                .iter()
                .map(|d| vec![super::summary::ValueAcc::default(); d.as_ref().map_or(0, |d| d.values.len())])
                .collect(),
            declaring: declarations.any(),
            valued: declarations.mrvs.iter().flatten().any(|d| !d.values.is_empty()),
            declarations,
        })
    }

    /// What the agents declared for this run.
    pub fn declarations(&self) -> &RunDeclarations {
        &self.declarations
    }

    /// Per MRV, how many ticks its applied command had each age (index = age in ticks).
    pub fn command_ages(&self) -> &[Vec<u64>] {
        &self.ages
    }

    /// Every active declaring MRV's values of this tick into its running figures.
    fn accumulate_values(&mut self, v: &TickView<'_>) {
        if !self.valued {
            return;
        }
        for (i, acc) in self.value_acc.iter_mut().enumerate() {
            if acc.is_empty() || v.world.status()[i] != Status::Active {
                continue;
            }
            let values = v.commands[i].values();
            if values.len() == acc.len() {
                for (a, &x) in acc.iter_mut().zip(values) {
                    a.add(x);
                }
            }
        }
    }

    fn count_ages(&mut self, v: &TickView<'_>) {
        for (i, (st, c)) in v.world.status().iter().zip(v.commands).enumerate() {
            if *st != world::Status::Active {
                continue;
            }
            let age = (v.tick.saturating_sub(c.header.tick) as usize).min(AGE_CAP);
            let h = &mut self.ages[i];
            if h.len() <= age {
                h.resize(age + 1, 0);
            }
            h[age] += 1;
        }
    }

    /// What `run.bin` starts with (also without a recording).
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Shows every recorded frame to `o` too.
    pub fn observe(&mut self, o: Box<dyn FrameObserver>) {
        self.observers.push(o);
    }

    /// What `summary.json`'s `ros2` will say (`--ros2`), asked once the observers finished.
    pub fn annotate_ros2(&mut self, f: Box<dyn FnOnce() -> serde_json::Value + Send>) {
        self.ros2_info = Some(f);
    }

    fn write_rows(&mut self, v: &TickView<'_>) -> std::io::Result<()> {
        use std::fmt::Write as _;
        let t = time_text(v.time);
        let acc = v.world.accounting();
        writeln!(self.arrived, "{t:?},{},{}", acc.inside, acc.ever)?;
        let Some(tr) = self.tracks.as_mut() else { return Ok(()) };
        for (i, p) in v.world.poses().iter().enumerate() {
            let line = &mut self.line;
            line.clear();
            let _ = writeln!(line, "{t:?},{i},{:?},{:?},{:?}", p.x, p.y, p.z);
            tr.txy.write_all(line.as_bytes())?;
            line.clear();
            let _ = writeln!(line, "{i},{:?},{:?}", p.x, p.y);
            tr.xy.write_all(line.as_bytes())?;
            if v.world.status()[i] == Status::Parked {
                continue;
            }
            let e = &v.commands[i].estimate;
            line.clear();
            let _ = writeln!(line, "{t:?},{i},{:?},{:?},{:?}", e[0], e[1], e[2]);
            tr.est.write_all(line.as_bytes())?;
            line.clear();
            let _ = writeln!(line, "{t:?},{i},{:?},{:?},{:?}", e[0] - p.x, e[1] - p.y, wrap_angle(e[2] - p.z));
            tr.diff.write_all(line.as_bytes())?;
        }
        Ok(())
    }

    /// What was sent this tick (the commands as the world transmits them) and what each
    /// active MRV's inbox holds.
    fn fill_messages(frame: &mut Frame, v: &TickView<'_>) {
        let w = v.world;
        if w.inboxes().is_empty() {
            frame.messages = None;
            return;
        }
        let m = frame.messages.get_or_insert_with(|| Box::new(FrameMessages::default()));
        m.sent.clear();
        m.delivered.clear();
        for (i, c) in v.commands.iter().enumerate() {
            if w.status()[i] == Status::Active && !c.message().is_empty() {
                m.sent.push(SentMessage { mrv: i as u32, bytes: c.message().to_vec() });
            }
        }
        for (i, inbox) in w.inboxes().iter().enumerate() {
            if w.status()[i] != Status::Active || inbox.header.tick != v.tick {
                continue;
            }
            m.delivered.extend(inbox.messages().iter().filter(|x| x.len > 0).map(|x| DeliveredMessage {
                to: i as u32,
                from: x.from,
                sent_tick: x.sent_tick,
                bytes: x.payload().to_vec(),
            }));
        }
    }

    /// The declared values of the active MRVs this tick (`d` is `None` when no agent declared
    /// anything).
    fn fill_telemetry(frame: &mut Frame, v: &TickView<'_>, d: Option<&RunDeclarations>) {
        let Some(d) = d else {
            frame.telemetry = None;
            return;
        };
        let t = frame.telemetry.get_or_insert_with(|| Box::new(FrameTelemetry::default()));
        // The rows (and their value buffers) of the frame buffer's last use are reused: no
        // allocation per tick once the buffers have grown.
        let mut used = 0;
        for (i, decl) in d.mrvs.iter().enumerate() {
            let Some(decl) = decl else { continue };
            if decl.values.is_empty() || v.world.status()[i] != Status::Active {
                continue;
            }
            if used == t.rows.len() {
                t.rows.push(TelemetryRow::default());
            }
            let row = &mut t.rows[used];
            used += 1;
            row.mrv = i as u32;
            row.values.clear();
            let n = decl.values.len();
            let c = &v.commands[i];
            // The link made each applied command carry exactly the declared count; a frozen
            // MRV's command is the world's, so anything else is missing.
            if c.values().len() == n {
                row.values.extend_from_slice(c.values());
            } else {
                row.values.resize(n, f64::NAN);
            }
        }
        t.rows.truncate(used);
    }

    fn fill_frame(frame: &mut Frame, v: &TickView<'_>, d: Option<&RunDeclarations>) {
        frame.tick = v.tick;
        frame.time = v.time;
        Self::fill_messages(frame, v);
        Self::fill_telemetry(frame, v, d);
        let w = v.world;
        frame.mrvs.resize(w.len(), MrvFrame::default());
        frame.hypotheses.clear();
        for (i, m) in frame.mrvs.iter_mut().enumerate() {
            let p = w.poses()[i];
            let c: &Command = &v.commands[i];
            let n = (c.n_hypotheses as usize).min(ipc::WIRE_HYPOTHESES);
            frame.hypotheses.extend(c.hypotheses[..n].iter().map(|h| HypothesisRecord {
                mrv: i as u32,
                x: h.estimate[0] as f32,
                y: h.estimate[1] as f32,
                weight: h.weight as f32,
            }));
            let s = &v.samples[i];
            *m = MrvFrame {
                truth: [p.x, p.y, p.z],
                estimate: c.estimate,
                covariance: c.covariance.map(|x| x as f32),
                track_rates: c.track_rates.map(|x| x as f32),
                fix_error: [0.0; 3],
                fix_flags: 0,
                mode: c.mode,
                beacon: c.beacon,
                sees_target: w.sees_target()[i] as u8,
                nis: c.nis as f32,
                update_dim: c.update_dim as u8,
            };
            if w.status()[i] == Status::Active && s.header.tick == v.tick && s.has(sf::FIX) {
                m.fix_flags = 1;
                m.fix_error[2] = wrap_angle(s.fix_heading - p.z) as f32;
                if s.has(sf::FIX_POSITION) {
                    m.fix_flags |= 2;
                    m.fix_error[0] = (s.fix_position[0] - p.x) as f32;
                    m.fix_error[1] = (s.fix_position[1] - p.y) as f32;
                }
                if s.has(sf::FIX_RANGE) {
                    m.fix_flags |= 4;
                    m.fix_error[0] = (s.fix_range - p.x.hypot(p.y)) as f32;
                }
            }
        }
    }

    /// Ends the run: footer, flushes, `summary.json`.
    pub fn finish(mut self, world: &World, end: RunEnd, processes: Option<Processes>) -> Result<RunSummary> {
        let wall = self.started.elapsed().as_secs_f64();
        let last_tick = self.result.last_tick();
        let complete = end == RunEnd::Completed;
        if let Some(r) = self.recording.take() {
            r.finish(&Footer { complete, last_tick })?;
        }
        for o in std::mem::take(&mut self.observers) {
            o.finish()?;
        }
        self.arrived.flush()?;
        self.events.flush()?;
        if let Some(t) = self.tracks.as_mut() {
            for w in [&mut t.txy, &mut t.est, &mut t.diff, &mut t.xy] {
                w.flush()?;
            }
        }
        let result = self.result.finish(world);
        let agents = result.agents;
        let ticks_done = (last_tick + 1) as f64;
        let summary = RunSummary {
            format: SUMMARY_FORMAT,
            complete,
            scenario: self.meta.scenario.clone(),
            variant: self.meta.variant.clone(),
            origin: self.meta.origin.clone(),
            seed: self.scenario.seed,
            build: base::build_info::build_string(),
            engine: self.meta.engine.clone(),
            result,
            parameters: serde_json::to_value(&self.scenario).unwrap_or(serde_json::Value::Null),
            timing: Timing {
                wall_s: wall,
                ticks_per_s: ticks_done / wall.max(1e-9),
                agent_ticks_per_s: ticks_done * agents as f64 / wall.max(1e-9),
            },
            processes,
            ros2: self.ros2_info.take().map(|f| f()),
            telemetry: super::summary::Telemetry::of(&self.declarations, &self.value_acc),
        };
        super::write_json(&self.dir.join("summary.json"), &summary)?;
        Ok(summary)
    }
}

impl TickSink for RunWriter {
    fn record(&mut self, v: &TickView<'_>) -> Result<(), LinkError> {
        self.result.record(v);
        self.count_ages(v);
        self.accumulate_values(v);
        if !v.tick.is_multiple_of(self.every) && v.tick != self.ticks {
            return Ok(());
        }
        self.write_rows(v).map_err(io_err)?;
        if self.recording.is_some() || !self.observers.is_empty() {
            let mut frame = match self.recording.as_mut() {
                Some(r) => r.buffer(),
                None => self.spare.take().unwrap_or_default(),
            };
            Self::fill_frame(&mut frame, v, self.declaring.then_some(&self.declarations));
            frame.faults.clear();
            frame.faults.append(&mut self.faults_pending);
            for o in &mut self.observers {
                o.frame(&frame).map_err(|e| LinkError::Output(e.into()))?;
            }
            match self.recording.as_mut() {
                Some(r) => r.send(frame).map_err(io_err)?,
                None => self.spare = Some(frame),
            }
        }
        self.faults_pending.clear();
        Ok(())
    }

    fn event(&mut self, e: &Event) -> Result<(), LinkError> {
        self.result.event(e);
        let latency = e.latency.map(|d| format!("{:.3}", d.as_secs_f64() * 1e3)).unwrap_or_default();
        let until = e.until.map(|t| t.to_string()).unwrap_or_default();
        writeln!(
            self.events,
            "{},{:?},{},{},{},{},{}",
            e.tick,
            time_text(e.time),
            e.agent,
            e.kind,
            e.detected_by,
            latency,
            until
        )
        .map_err(io_err)?;
        self.faults_pending.push(FaultRecord { tick: e.tick, agent: e.agent, fault: e.kind.name().to_string() });
        Ok(())
    }
}
