//! Foxglove: a live Foxglove WebSocket stream while a run goes (`--foxglove`), and MCAP
//! recordings (`run.mcap`: `output.mcap = true`, or `swarm export RUN_DIR --mcap`).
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
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result};
use foxglove::messages::{Log, SceneUpdate, log};
use foxglove::websocket::Capability;
use foxglove::{Channel, ChannelBuilder, Context, McapWriterHandle, PartialMetadata, RawChannel, Schema};

use crate::errors::bad_input;
use crate::recording::{Frame, Header};
use topics::{FrameMessages, FrameTopics, Geometry};

/// `--foxglove` without an address.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";
/// `--pace` when a client watches a lockstep or in-process run: ten simulated seconds per
/// second of wall time (fig10's 250 s in 25 s).
pub const DEFAULT_PACE: f64 = 10.0;

/// The Foxglove WebSocket server of one `swarm` command (all its runs).
pub struct LiveServer {
    handle: foxglove::WebSocketServerHandle,
    ctx: Arc<Context>,
    log: Arc<Channel<Log>>,
    /// Simulated time of the latest frame (ns): log lines are stamped with it.
    now: Arc<AtomicU64>,
    /// Wall time the runs spent handing frames to this server (ns; `swarm bench` reads it).
    busy_ns: AtomicU64,
    pace: f64,
    wait: Option<Duration>,
    address: String,
    // One worker thread: the server must not compete with the run for the machine's cores.
    _runtime: tokio::runtime::Runtime,
}

impl LiveServer {
    /// Listens on `address` (`HOST:PORT`; port 0 picks a free one). `pace`: simulated seconds
    /// per wall second while a client is connected (0: as fast as possible).
    /// `wait`: how long a paced run waits for a client before its first tick.
    pub fn start(address: &str, pace: f64, wait: Option<Duration>) -> Result<Arc<Self>> {
        let (host, port) = parse_address(address)?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("foxglove")
            .enable_all()
            .build()
            .context("starting the Foxglove server's runtime")?;
        let ctx = Context::new();
        let handle = foxglove::WebSocketServer::new()
            .name("mrv-swarm")
            .bind(host.clone(), port)
            .capabilities([Capability::Time])
            .context(&ctx)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|e| bad_input(format!("--foxglove {address}: cannot listen on {host}:{port}: {e}")))?;
        let log = Arc::new(ChannelBuilder::new(topics::LOG).context(&ctx).build::<Log>());
        let address = format!("{host}:{}", handle.port());
        let now = Arc::new(AtomicU64::new(0));
        let tap_log = log.clone();
        let tap_now = now.clone();
        // Refusals, faults and every other warning the world prints reach the stream too.
        crate::logging::set_tap(Some(Box::new(move |level, message| {
            let stamp = tap_now.load(Ordering::Relaxed);
            tap_log.log_with_time(&log_line(stamp, level, message), stamp);
        })));
        tracing::info!("Foxglove: ws://{address} (open it in Foxglove: Open connection → Foxglove WebSocket)");
        Ok(Arc::new(Self { handle, ctx, log, now, busy_ns: AtomicU64::new(0), pace, wait, address, _runtime: runtime }))
    }

    /// `HOST:PORT` it listens on (the port resolved).
    pub fn address(&self) -> &str {
        &self.address
    }

    pub fn clients(&self) -> usize {
        self.handle.client_count()
    }

    /// Seconds the runs have spent in [`FoxgloveOut::frame`] for this server, pacing aside.
    pub fn busy_seconds(&self) -> f64 {
        self.busy_ns.load(Ordering::Relaxed) as f64 / 1e9
    }

    /// CPU seconds of the server's own threads so far (Linux; 0 elsewhere).
    pub fn thread_cpu_seconds(&self) -> f64 {
        thread_cpu_seconds("foxglove")
    }
}

/// CPU time (user + system) of this process's threads whose name starts with `prefix`.
fn thread_cpu_seconds(prefix: &str) -> f64 {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else { return 0.0 };
    let tick = nix::unistd::sysconf(nix::unistd::SysconfVar::CLK_TCK).ok().flatten().unwrap_or(100) as f64;
    let mut total = 0.0;
    for t in tasks.flatten() {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if !comm.starts_with(prefix) {
            continue;
        }
        let stat = std::fs::read_to_string(t.path().join("stat")).unwrap_or_default();
        // Fields after the parenthesised name: state is field 3, utime 14, stime 15.
        let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else { continue };
        let f: Vec<&str> = rest.split_whitespace().collect();
        let ticks: f64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0)
            + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
        total += ticks / tick;
    }
    total
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        crate::logging::set_tap(None);
    }
}

fn parse_address(address: &str) -> Result<(String, u16)> {
    let bad = || bad_input(format!("--foxglove {address}: expected HOST:PORT, e.g. {DEFAULT_ADDRESS}"));
    let (host, port) = address.rsplit_once(':').ok_or_else(bad)?;
    let port: u16 = port.parse().map_err(|_| bad())?;
    let host = host.trim_start_matches('[').trim_end_matches(']');
    if host.is_empty() {
        return Err(bad());
    }
    Ok((host.to_string(), port))
}

fn log_line(stamp: u64, level: tracing::Level, message: &str) -> Log {
    let level = match level {
        tracing::Level::ERROR => log::Level::Error,
        tracing::Level::WARN => log::Level::Warning,
        tracing::Level::INFO => log::Level::Info,
        _ => log::Level::Debug,
    };
    Log {
        timestamp: Some(topics::timestamp(stamp)),
        level: level as i32,
        message: message.to_string(),
        name: "swarm".into(),
        file: String::new(),
        line: 0,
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
        if !watched || !(self.pace > 0.0) {
            self.anchor = None;
            return;
        }
        let (wall, sim) = *self.anchor.get_or_insert((Instant::now(), time));
        let due = wall + Duration::from_secs_f64(((time - sim) / self.pace).max(0.0));
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

/// Where one run's frames go in Foxglove: the live server, `run.mcap`, or both.
pub struct FoxgloveOut {
    // Channels close when their context goes: it lives as long as they do.
    _ctx: Arc<Context>,
    topics: FrameTopics,
    channels: Channels,
    mcap: Option<(McapWriterHandle<BufWriter<File>>, PathBuf)>,
    live: Option<Arc<LiveServer>>,
    pacer: Pacer,
    /// Before the first frame: wait this long for a client.
    wait: Option<Duration>,
    buf: Vec<u8>,
}

impl FoxgloveOut {
    /// `mcap`: where to write `run.mcap`; `live`: the command's server; `paced`: the run may be
    /// slowed to `--pace` while watched (lockstep and in-process; a real-time run keeps its clock).
    pub fn new(header: &Header, mcap: Option<&Path>, live: Option<Arc<LiveServer>>, paced: bool) -> Result<Self> {
        let scenario: model::Scenario =
            toml::from_str(&header.scenario_toml).context("reading the run's scenario from its recording header")?;
        let n = header.mrvs as usize;
        let ctx = live.as_ref().map(|l| l.ctx.clone()).unwrap_or_else(Context::new);
        let channels = Channels::new(&ctx, n, live.as_ref().map(|l| l.log.clone()))?;
        let mcap = match mcap {
            Some(path) => {
                // lz4: about a fifth of the size, at a small C build (measured in docs/performance.md).
                let options = foxglove::McapWriteOptions::new().compression(Some(foxglove::McapCompression::Lz4));
                let w = ctx
                    .mcap_writer_with_options(options)
                    .create_new_buffered_file(path)
                    .with_context(|| format!("creating {}", path.display()))?;
                Some((w, path.to_path_buf()))
            }
            None => None,
        };
        let pace = if paced { live.as_ref().map_or(0.0, |l| l.pace) } else { 0.0 };
        let wait = if paced { live.as_ref().and_then(|l| l.wait) } else { None };
        Ok(Self {
            _ctx: ctx,
            topics: FrameTopics::new(Geometry::of(&scenario), header.parked.clone()),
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
                l.now.store(m.log_time, Ordering::Relaxed);
                if watched {
                    l.handle.broadcast_time(m.log_time);
                }
            }
            self.channels.log(&m, &mut self.buf)?;
        }
        if let Some(l) = &self.live {
            l.busy_ns.fetch_add(started.elapsed().as_nanos() as u64, Ordering::Relaxed);
        }
        self.pacer.wait(watched, f.time);
        Ok(())
    }

    /// Closes this run's channels and finishes `run.mcap`.
    pub fn finish(self) -> Result<()> {
        self.channels.close(self.live.is_some());
        if let Some((w, path)) = self.mcap {
            w.close().with_context(|| format!("finishing {}", path.display()))?;
        }
        Ok(())
    }
}

impl crate::recording::FrameObserver for FoxgloveOut {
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
    fn addresses_are_host_and_port() {
        assert_eq!(parse_address("127.0.0.1:8765").expect("ok"), ("127.0.0.1".into(), 8765));
        assert_eq!(parse_address("[::1]:0").expect("ok"), ("::1".into(), 0));
        for bad in ["8765", "host:", ":8765", "host:99999", "host:x"] {
            let e = parse_address(bad).expect_err(bad).to_string();
            assert!(e.contains(&format!("--foxglove {bad}")) && e.contains("HOST:PORT"), "{e}");
        }
    }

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
