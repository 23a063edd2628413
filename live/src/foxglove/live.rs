//! The live Foxglove WebSocket server of one `swarm` command (`--foxglove`; feature `foxglove`).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use anyhow::{Context as _, Result};
use foxglove::messages::{Log, log};
use foxglove::websocket::Capability;
use foxglove::{Channel, ChannelBuilder, Context};

use super::topics;
use base::errors::bad_input;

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
        runtime::logging::set_tap(Some(Box::new(move |level, message| {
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
        runtime::logging::set_tap(None);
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

impl LiveServer {
    pub(super) fn ctx(&self) -> Arc<Context> {
        self.ctx.clone()
    }

    pub(super) fn log_channel(&self) -> Arc<Channel<Log>> {
        self.log.clone()
    }

    pub(super) fn pace(&self) -> f64 {
        self.pace
    }

    pub(super) fn wait(&self) -> Option<Duration> {
        self.wait
    }

    /// The simulated time of the latest frame (log lines are stamped with it), sent to the
    /// clients as the time when one watches.
    pub(super) fn stamp(&self, log_time: u64, watched: bool) {
        self.now.store(log_time, Ordering::Relaxed);
        if watched {
            self.handle.broadcast_time(log_time);
        }
    }

    pub(super) fn add_busy(&self, ns: u64) {
        self.busy_ns.fetch_add(ns, Ordering::Relaxed);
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
}
