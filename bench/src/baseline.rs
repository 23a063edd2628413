//! Baselines for `swarm bench`: the world's fan-out without the framework (no scenario, no
//! agent, no validation), with the same message sizes (a `SensorSample` down, a `Command` up),
//! over bare iceoryx2 (pub-sub + events, as the framework uses it; or pub-sub + the barrier
//! page, `Wait::Barrier`), over Unix domain sockets, and the bound of a barrier: a futex fan-out
//! without payload (peers that only wait on the page and count down). A peer is this executable
//! run as `swarm bench-peer`.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use hdrhistogram::Histogram;

use ::ipc::bare::{BarePeer, BareWorld, Delivery};
pub use ::ipc::bare::{DOWN, UP};
use ::ipc::{Namespace, RunNames};

/// How a baseline waits: [`Wake::Spin`] busy-polls, [`Wake::Barrier`] waits on the barrier
/// page, anything else blocks on the event.
pub use ::ipc::Wake as Wait;

/// Result of a fan-out: per-tick wall time (ns).
pub struct FanOut {
    pub ticks: u64,
    pub wall_s: f64,
    pub tick_ns: Histogram<u64>,
}

impl FanOut {
    pub fn ticks_per_s(&self) -> f64 {
        self.ticks as f64 / self.wall_s.max(1e-9)
    }
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 100_000_000_000, 3).unwrap_or_else(|_| unreachable!())
}

fn spawn_peer(args: &[String]) -> Result<Child> {
    let mut c = Command::new(std::env::current_exe()?);
    c.arg("bench-peer").args(args).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::inherit());
    c.env(runtime::launcher::PARENT_ENV, std::process::id().to_string()).process_group(0);
    Ok(c.spawn()?)
}

/// Peer processes, killed and reaped when dropped.
pub struct Peers(Vec<Child>);
impl Drop for Peers {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The world side of the bare iceoryx2 fan-out ([`BareWorld`]'s services), timed.
struct Fan(BareWorld);

impl Fan {
    /// Waits until each peer said it is ready with one reply.
    fn await_ready(&self) -> Result<()> {
        let start = Instant::now();
        let mut ready = vec![false; self.0.len()];
        let mut left = ready.len();
        while left > 0 {
            left -= self.0.take_replies(&mut ready)?;
            if start.elapsed() > Duration::from_secs(120) {
                return Err(anyhow!("bench peers did not start"));
            }
            if left > 0 {
                self.0.wait(Duration::from_millis(5));
            }
        }
        Ok(())
    }

    /// `ticks` rounds: a sample to every peer (woken by its event, or by the barrier's
    /// release), then every reply; each round's time into the histogram.
    fn rounds(
        &mut self,
        ticks: u64,
        barrier: Option<&::ipc::TickBarrier>,
        events: bool,
        poll_budget: Duration,
    ) -> Result<FanOut> {
        let n = self.0.len();
        let mut hist = histogram();
        let mut got = vec![false; n];
        let t0 = Instant::now();
        for _ in 0..ticks {
            let t = Instant::now();
            if let Some(b) = barrier {
                b.expect(n as u32);
            }
            self.0.send_all(false, events)?;
            if let Some(b) = barrier {
                b.wake_all();
            }
            let mut left = n;
            got.fill(false);
            while left > 0 {
                if let Some(b) = barrier {
                    b.wait_answers(Duration::from_millis(5), poll_budget);
                } else if events {
                    self.0.wait(Duration::from_millis(5));
                }
                left -= self.0.take_replies(&mut got)?;
            }
            let _ = hist.record(t.elapsed().as_nanos().max(1) as u64);
        }
        Ok(FanOut { ticks, wall_s: t0.elapsed().as_secs_f64(), tick_ns: hist })
    }

    /// Tells every peer to stop.
    fn stop(&mut self, barrier: Option<&::ipc::TickBarrier>) {
        let _ = self.0.send_all(true, true);
        if let Some(b) = barrier {
            b.wake_all();
        }
    }
}

/// Bare iceoryx2 fan-out to `n` peers for `ticks` rounds.
pub fn iox_fan_out(n: usize, ticks: u64, wait: Wait) -> Result<FanOut> {
    super::go_on()?;
    let run = format!("b{}", std::process::id() % 100_000_000);
    let ns = Namespace::new(RunNames::new(&run)?)?;
    let result = (|| -> Result<FanOut> {
        let node = ns.node("bench-world")?;
        let mut world = Fan(BareWorld::open(&node, n)?);
        let poll = ::ipc::barrier::Poll::for_processes(n + 1, ::ipc::wake::cores());
        let barrier = if wait.is_barrier() { Some(::ipc::TickBarrier::create(&ns, poll, n as u32)?) } else { None };
        let events = wait != Wait::Spin && barrier.is_none();
        // The barrier's poll budget as a run of n agents would have it.
        let wait = wait.resolve(n + 1, ::ipc::wake::cores());
        let poll_budget = if wait.is_barrier() { wait.poll_budget().unwrap_or_default() } else { Duration::ZERO };
        let mode = match wait {
            Wait::Spin | Wait::Barrier(_) => wait,
            _ => Wait::Block,
        }
        .to_string();
        let peers = Peers(
            (0..n)
                .map(|i| {
                    let args = ["--transport", "iox", "--run", &run, "--id", &i.to_string(), "--wait", &mode];
                    spawn_peer(&args.map(String::from))
                })
                .collect::<Result<_>>()?,
        );
        world.await_ready()?;
        let fan_out = world.rounds(ticks, barrier.as_ref(), events, poll_budget)?;
        world.stop(barrier.as_ref());
        drop(peers);
        Ok(fan_out)
    })();
    ns.remove_files();
    result
}

/// The bare iceoryx2 peer.
pub fn iox_peer(run: &str, id: usize, wait: Wait) -> Result<()> {
    let ns = Namespace::new(RunNames::new(run)?)?;
    let node = ns.node(&format!("bench-peer-{id}"))?;
    let t = Instant::now();
    let peer = loop {
        match BarePeer::open(&node, id) {
            Ok(p) => break p,
            Err(_) if t.elapsed() < Duration::from_secs(30) => std::thread::sleep(Duration::from_millis(5)),
            Err(e) => return Err(e.into()),
        }
    };
    let barrier = if wait.is_barrier() { Some(::ipc::TickBarrier::open(&ns)?) } else { None };
    let events = wait != Wait::Spin && barrier.is_none();
    let poll = if wait.is_barrier() { wait.poll_budget().unwrap_or_default() } else { Duration::ZERO };
    let mut last = Instant::now();
    peer.reply(true)?;
    loop {
        let seen = barrier.as_ref().map(::ipc::TickBarrier::tick_word);
        match peer.receive()? {
            Delivery::Stop => return Ok(()),
            Delivery::Sample => {
                peer.reply(events)?;
                if let Some(b) = &barrier {
                    b.answered();
                    last = Instant::now();
                }
            }
            Delivery::Nothing => {
                if let (Some(b), Some(seen)) = (&barrier, seen) {
                    b.wait_tick(seen, Duration::from_millis(100), poll.saturating_sub(last.elapsed()));
                } else if events {
                    peer.wait(Duration::from_millis(100));
                } else {
                    std::hint::spin_loop();
                }
            }
        }
    }
}

/// The bound of a barrier: `n` peers that only wait on the barrier page and count down, no
/// payload (one `FUTEX_WAKE` per tick, the last answer wakes this process).
pub fn futex_fan_out(n: usize, ticks: u64) -> Result<FanOut> {
    super::go_on()?;
    let run = format!("f{}", std::process::id() % 100_000_000);
    let ns = Namespace::new(RunNames::new(&run)?)?;
    let result = (|| -> Result<FanOut> {
        let b = ::ipc::TickBarrier::create(&ns, ::ipc::barrier::Poll::Yield, n as u32)?;
        // Each peer counts down once when it is ready.
        b.expect(n as u32);
        let peers = Peers(
            (0..n)
                .map(|i| {
                    spawn_peer(&[
                        "--transport".into(),
                        "futex".into(),
                        "--run".into(),
                        run.clone(),
                        "--id".into(),
                        i.to_string(),
                    ])
                })
                .collect::<Result<_>>()?,
        );
        let start = Instant::now();
        while !b.wait_answers(Duration::from_millis(50), Duration::ZERO) {
            if start.elapsed() > Duration::from_secs(120) {
                return Err(anyhow!("bench peers did not start ({} of {n} not ready)", b.pending()));
            }
        }
        let mut hist = histogram();
        let t0 = Instant::now();
        for _ in 0..ticks {
            let t = Instant::now();
            b.expect(n as u32);
            b.wake_all();
            while !b.wait_answers(Duration::from_secs(5), Duration::ZERO) {
                if t.elapsed() > Duration::from_secs(60) {
                    return Err(anyhow!("futex fan-out: {} of {n} peers did not answer", b.pending()));
                }
            }
            let _ = hist.record(t.elapsed().as_nanos().max(1) as u64);
        }
        let wall_s = t0.elapsed().as_secs_f64();
        drop(peers);
        Ok(FanOut { ticks, wall_s, tick_ns: hist })
    })();
    ns.remove_files();
    result
}

/// `n` busy processes (a CPU hog, `swarm bench-peer --transport hog`), killed when dropped.
pub fn spawn_hogs(n: usize) -> Result<Peers> {
    Ok(Peers(
        (0..n)
            .map(|i| spawn_peer(&["--transport".into(), "hog".into(), "--id".into(), i.to_string()]))
            .collect::<Result<_>>()?,
    ))
}

/// The hog: burns its core until killed (its parent's death ends it too, by `PR_SET_PDEATHSIG`).
pub fn hog() -> ! {
    let mut x: u64 = 1;
    loop {
        x = std::hint::black_box(x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1));
    }
}

/// The futex peer: waits for the tick word to move, counts down, until killed.
pub fn futex_peer(run: &str) -> Result<()> {
    let ns = Namespace::new(RunNames::new(run)?)?;
    let b = ::ipc::TickBarrier::open(&ns)?;
    let mut seen = b.tick_word();
    b.answered();
    loop {
        while b.tick_word() == seen {
            b.wait_tick(seen, Duration::from_millis(100), Duration::ZERO);
        }
        seen = b.tick_word();
        b.answered();
    }
}

/// Fan-out over Unix stream sockets.
pub fn uds_fan_out(n: usize, ticks: u64) -> Result<FanOut> {
    super::go_on()?;
    let path = std::env::temp_dir().join(format!("mrv-bench-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path).with_context(|| format!("binding {}", path.display()))?;
    let result = (|| -> Result<FanOut> {
        let peers = Peers(
            (0..n)
                .map(|i| {
                    spawn_peer(&[
                        "--transport".into(),
                        "uds".into(),
                        "--socket".into(),
                        path.display().to_string(),
                        "--id".into(),
                        i.to_string(),
                    ])
                })
                .collect::<Result<_>>()?,
        );
        let mut socks: Vec<Option<UnixStream>> = (0..n).map(|_| None).collect();
        for _ in 0..n {
            let (mut s, _) = listener.accept()?;
            let mut id = [0u8; 4];
            s.read_exact(&mut id)?;
            socks[u32::from_le_bytes(id) as usize] = Some(s);
        }
        let mut socks: Vec<UnixStream> =
            socks.into_iter().map(|s| s.ok_or_else(|| anyhow!("a peer did not connect"))).collect::<Result<_>>()?;
        let down = [7u8; DOWN];
        let mut up = [0u8; UP];
        let mut hist = histogram();
        let t0 = Instant::now();
        for _ in 0..ticks {
            let t = Instant::now();
            for s in socks.iter_mut() {
                s.write_all(&down)?;
            }
            for s in socks.iter_mut() {
                s.read_exact(&mut up)?;
            }
            let _ = hist.record(t.elapsed().as_nanos().max(1) as u64);
        }
        let wall_s = t0.elapsed().as_secs_f64();
        drop(socks);
        drop(peers);
        Ok(FanOut { ticks, wall_s, tick_ns: hist })
    })();
    let _ = std::fs::remove_file(&path);
    result
}

/// The Unix-socket peer.
pub fn uds_peer(socket: &str, id: u32) -> Result<()> {
    let mut s = UnixStream::connect(socket).with_context(|| format!("connecting {socket}"))?;
    s.write_all(&id.to_le_bytes())?;
    let mut down = [0u8; DOWN];
    let up = [3u8; UP];
    while s.read_exact(&mut down).is_ok() {
        s.write_all(&up)?;
    }
    Ok(())
}
