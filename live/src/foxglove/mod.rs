//! Foxglove: MCAP recordings (`run.mcap`: `output.mcap = true`, or `swarm export RUN_DIR
//! --mcap`; feature `mcap`, in the default build), and a live Foxglove WebSocket stream while a
//! run goes (`--foxglove`; feature `foxglove`, which adds the server and its async runtime).
//!
//! Both carry the same topics ([`topics`]), made from the same recorded [`Frame`]s: the
//! stream is what `run.mcap` holds, tick for tick. Nothing here feeds back into the run: the
//! writer sees each frame after the world has stepped, so outputs are byte-identical with or
//! without a client (tested).

pub mod export;
pub mod topics;

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result};
use foxglove::messages::{Log, SceneUpdate};
use foxglove::{Channel, ChannelBuilder, Context, McapWriterHandle, PartialMetadata, RawChannel, Schema};

use recording::{Frame, Header};
use topics::{FrameMessages, FrameTopics, Geometry};

#[cfg(feature = "foxglove")]
mod live;
#[cfg(feature = "foxglove")]
pub use live::{DEFAULT_ADDRESS, DEFAULT_PACE, LiveServer};
#[cfg(not(feature = "foxglove"))]
pub use no_live::LiveServer;

/// Without the `foxglove` feature there is no live server: a type with no values, so every
/// `Option<Arc<LiveServer>>` is `None` and the MCAP path is all that is compiled.
#[cfg(not(feature = "foxglove"))]
mod no_live {
    use std::sync::Arc;
    use std::time::Duration;

    use foxglove::messages::Log;
    use foxglove::{Channel, Context};

    pub enum LiveServer {}

    impl LiveServer {
        pub(super) fn ctx(&self) -> Arc<Context> {
            match *self {}
        }
        pub(super) fn log_channel(&self) -> Arc<Channel<Log>> {
            match *self {}
        }
        pub(super) fn pace(&self) -> f64 {
            match *self {}
        }
        pub(super) fn wait(&self) -> Option<Duration> {
            match *self {}
        }
        pub(super) fn clients(&self) -> usize {
            match *self {}
        }
        pub(super) fn stamp(&self, _: u64, _: bool) {
            match *self {}
        }
        pub(super) fn add_busy(&self, _: u64) {
            match *self {}
        }
    }
}

/// The channels of one run's topics.
struct Channels {
    scene: Channel<SceneUpdate>,
    run: Arc<RawChannel>,
    mrvs: Vec<Arc<RawChannel>>,
    log: Arc<Channel<Log>>,
}

fn json_channel(ctx: &Arc<Context>, topic: &str, schema_name: &str, schema: &'static str) -> Result<Arc<RawChannel>> {
    ChannelBuilder::new(topic)
        .message_encoding("json")
        .schema(Schema::new(schema_name, "jsonschema", schema.as_bytes()))
        .context(ctx)
        .build_raw()
        .with_context(|| format!("creating the Foxglove channel {topic}"))
}

impl Channels {
    fn new(ctx: &Arc<Context>, n: usize, log: Option<Arc<Channel<Log>>>) -> Result<Self> {
        Ok(Self {
            scene: ChannelBuilder::new(topics::SCENE).context(ctx).build::<SceneUpdate>(),
            run: json_channel(ctx, topics::RUN, "mrv.Run", topics::run_state_schema())?,
            mrvs: (0..n)
                .map(|i| json_channel(ctx, &topics::mrv_topic(i), "mrv.State", topics::mrv_state_schema()))
                .collect::<Result<_>>()?,
            log: log.unwrap_or_else(|| Arc::new(ChannelBuilder::new(topics::LOG).context(ctx).build::<Log>())),
        })
    }

    fn log(&self, m: &FrameMessages, buf: &mut Vec<u8>) -> Result<()> {
        let at = PartialMetadata::with_log_time(m.log_time);
        self.scene.log_with_meta(&m.scene, at);
        for (ch, s) in self.mrvs.iter().zip(&m.mrvs) {
            buf.clear();
            serde_json::to_writer(&mut *buf, s).context("encoding an MRV state")?;
            ch.log_with_meta(buf, at);
        }
        buf.clear();
        serde_json::to_writer(&mut *buf, &m.run).context("encoding the run state")?;
        self.run.log_with_meta(buf, at);
        for l in &m.logs {
            self.log.log_with_meta(l, at);
        }
        Ok(())
    }

    fn close(&self, keep_log: bool) {
        self.scene.close();
        self.run.close();
        for c in &self.mrvs {
            c.close();
        }
        if !keep_log {
            self.log.close();
        }
    }
}

/// Keeps a watched run at `pace` simulated seconds per wall second, from the frame a client
/// came in.
struct Pacer {
    pace: f64,
    anchor: Option<(Instant, f64)>,
}

impl Pacer {
    fn wait(&mut self, watched: bool, time: f64) {
        // A pace of 0 (or NaN) is unpaced.
        if !watched || self.pace.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            self.anchor = None;
            return;
        }
        let (wall, sim) = *self.anchor.get_or_insert((Instant::now(), time));
        let due = wall + model::text::duration_s((time - sim) / self.pace);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

/// The MCAP file's writer, keeping the first error of its writes: the SDK answers every write
/// after a failed one with `AttemptedWriteAfterFailure`, which would hide a full disk.
struct FirstError<W> {
    inner: W,
    first: Arc<Mutex<Option<std::io::Error>>>,
}

impl<W> FirstError<W> {
    fn keep<T>(&self, r: std::io::Result<T>) -> std::io::Result<T> {
        if let Err(e) = &r
            && let Ok(mut first) = self.first.lock()
            && first.is_none()
        {
            *first = Some(std::io::Error::new(e.kind(), e.to_string()));
        }
        r
    }
}

impl<W: std::io::Write> std::io::Write for FirstError<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let r = self.inner.write(buf);
        self.keep(r)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        let r = self.inner.flush();
        self.keep(r)
    }
}

impl<W: std::io::Seek> std::io::Seek for FirstError<W> {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        let r = self.inner.seek(pos);
        self.keep(r)
    }
}

/// Where one run's frames go in Foxglove: the live server, `run.mcap`, or both.
/// `run.mcap` being written: the SDK's writer, the file, and the first write error it met.
type McapSink = (McapWriterHandle<FirstError<BufWriter<File>>>, PathBuf, Arc<Mutex<Option<std::io::Error>>>);

pub struct FoxgloveOut {
    // Channels close when their context goes: it lives as long as they do.
    _ctx: Arc<Context>,
    topics: FrameTopics,
    channels: Channels,
    mcap: Option<McapSink>,
    live: Option<Arc<LiveServer>>,
    pacer: Pacer,
    /// Before the first frame: wait this long for a client.
    wait: Option<Duration>,
    buf: Vec<u8>,
}

impl FoxgloveOut {
    /// `mcap`: where to write `run.mcap`; `live`: the command's server; `paced`: the run may be
    /// slowed to `--pace` while watched (lockstep and in-process; a real-time run keeps its clock).
    /// `scenario` is the run's, parsed once by its caller (the writer's own, or a recording's
    /// through [`recording::recorded_scenario`]).
    pub fn new(
        header: &Header,
        declarations: &recording::RunDeclarations,
        scenario: &model::Scenario,
        mcap: Option<&Path>,
        live: Option<Arc<LiveServer>>,
        paced: bool,
    ) -> Result<Self> {
        let n = header.mrvs as usize;
        let ctx = live.as_ref().map(|l| l.ctx()).unwrap_or_else(Context::new);
        let channels = Channels::new(&ctx, n, live.as_ref().map(|l| l.log_channel()))?;
        let mcap = match mcap {
            Some(path) => {
                // lz4: about a fifth of the size, at a small C build (measured in docs/performance.md).
                let options = foxglove::McapWriteOptions::new().compression(Some(foxglove::McapCompression::Lz4));
                let file = File::create_new(path).with_context(|| format!("creating {}", path.display()))?;
                let first = Arc::new(Mutex::new(None));
                let w = ctx
                    .mcap_writer_with_options(options)
                    .create(FirstError { inner: BufWriter::new(file), first: first.clone() })
                    .with_context(|| format!("creating {}", path.display()))?;
                Some((w, path.to_path_buf(), first))
            }
            None => None,
        };
        let pace = if paced { live.as_ref().map_or(0.0, |l| l.pace()) } else { 0.0 };
        let wait = if paced { live.as_ref().and_then(|l| l.wait()) } else { None };
        Ok(Self {
            _ctx: ctx,
            topics: FrameTopics::new(Geometry::of(scenario), header.parked.clone())
                .with_declarations(declarations.clone()),
            channels,
            mcap,
            live,
            pacer: Pacer { pace, anchor: None },
            wait,
            buf: Vec::with_capacity(1024),
        })
    }

    /// Whether a frame must be converted at all: nothing is built for nobody.
    fn watched(&self) -> bool {
        self.live.as_ref().is_some_and(|l| l.clients() > 0)
    }

    pub fn frame(&mut self, f: &Frame) -> Result<()> {
        if let (Some(wait), Some(live)) = (self.wait.take(), &self.live) {
            let until = Instant::now() + wait;
            while live.clients() == 0 && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(20));
            }
            if live.clients() == 0 {
                tracing::warn!(
                    "no Foxglove client came within {:.0} s (--foxglove-wait); running on",
                    wait.as_secs_f64()
                );
            } else {
                // The client subscribes right after it connects: give it that moment.
                std::thread::sleep(Duration::from_millis(200));
            }
        }
        let started = Instant::now();
        let watched = self.watched();
        if watched || self.mcap.is_some() {
            let m = self.topics.convert(f);
            if let Some(l) = &self.live {
                l.stamp(m.log_time, watched);
            }
            self.channels.log(&m, &mut self.buf)?;
        }
        if let Some(l) = &self.live {
            l.add_busy(started.elapsed().as_nanos() as u64);
        }
        self.pacer.wait(watched, f.time);
        Ok(())
    }

    /// Closes this run's channels and finishes `run.mcap`.
    pub fn finish(mut self) -> Result<()> {
        self.channels.close(self.live.is_some());
        if let Some((w, path, first)) = self.mcap.take() {
            // Each frame's failed write was the SDK's (`foxglove::log_sink_set`, off by default),
            // and every write after the first failure is refused as such: the first cause (a
            // full disk) is said here, once, with the file the user asked for.
            let closed = w.close();
            let name = outputs::files::staged_name(&path);
            if let Some(e) = first.lock().ok().and_then(|mut f| f.take()) {
                return Err(anyhow::Error::new(e).context(format!("writing {}", name.display())));
            }
            closed.with_context(|| format!("writing {}", name.display()))?;
        }
        Ok(())
    }
}

impl Drop for FoxgloveOut {
    /// A run that failed for another cause (a full disk under `txy.csv`) drops its MCAP
    /// unfinished: that cause is the one said, not the SDK's warning that it cannot close.
    fn drop(&mut self) {
        if let Some((w, ..)) = self.mcap.take() {
            let _ = w.close();
        }
    }
}

impl recording::FrameObserver for FoxgloveOut {
    fn frame(&mut self, f: &Frame) -> Result<()> {
        FoxgloveOut::frame(self, f)
    }
    fn finish(self: Box<Self>) -> Result<()> {
        FoxgloveOut::finish(*self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_watched_run_is_never_faster_than_its_pace_and_an_unwatched_one_never_waits() {
        let mut p = Pacer { pace: 50.0, anchor: None };
        let t = Instant::now();
        p.wait(true, 10.0);
        p.wait(true, 10.5);
        assert!(t.elapsed() >= Duration::from_millis(10), "0.5 s at 50× is at least 10 ms");
        // Without a watcher the anchor goes: a later watcher paces from its own first frame.
        p.wait(false, 11.0);
        assert!(p.anchor.is_none());
        let mut unpaced = Pacer { pace: 0.0, anchor: None };
        unpaced.wait(true, 0.0);
        unpaced.wait(true, 1e6);
        assert!(unpaced.anchor.is_none());
    }
}
