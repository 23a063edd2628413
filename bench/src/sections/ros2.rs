//! Section 12, ROS 2: what `--ros2` costs a run whose every topic a subscriber takes (a zenoh
//! peer here, subscribed to everything, as `ros2 topic echo` of each topic would be): fig10
//! in-process and lockstep, and N = 1,024.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use outputs::table::Table;

use model::Scenario;

use super::super::{fig10, median_spread, say, sim_timed};
use base::signals;
use live::Ros2Request;
use runner::world_process::{WorldOptions, run_plain};

fn sim_wall(s: &Scenario, dir: &Path, ros2: &Ros2Request) -> Result<(f64, std::path::PathBuf)> {
    Ok((sim_timed(s, dir, |w| ros2.attach(w, s))?, dir.to_path_buf()))
}

fn lockstep_wall(s: &Scenario, dir: &Path, ros2: &Ros2Request) -> Result<(f64, std::path::PathBuf)> {
    std::fs::create_dir_all(dir)?;
    let mut opts = WorldOptions::spawned(None, ipc::Wake::Auto, false);
    opts.ros2 = ros2.clone();
    let t = Instant::now();
    run_plain(s, "bench", dir, &opts, signals::flag())?;
    Ok((t.elapsed().as_secs_f64(), dir.to_path_buf()))
}

/// One row: `runs` interleaved pairs of the run without and with `--ros2`.
struct Row {
    label: String,
    frames: u64,
    plain: (f64, f64, f64),
    with: (f64, f64, f64),
    /// Seconds in the frame calls, per run, and messages per run.
    publish: (f64, f64, f64),
    declare: (f64, f64, f64),
    messages: u64,
    received: u64,
    bytes: u64,
}

fn row(
    label: String,
    frames: u64,
    runs: usize,
    peer: &remote::ros2::CountingPeer,
    mut wall: impl FnMut(usize, bool) -> Result<(f64, std::path::PathBuf)>,
) -> Result<Row> {
    let (mut p, mut w, mut c, mut dc) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut messages, mut received, mut bytes) = (0, 0, 0);
    for k in 0..runs {
        p.push(wall(k, false)?.0);
        let (r0, b0) = peer.received();
        let (t, dir) = wall(k, true)?;
        w.push(t);
        // The run's own account, as its summary.json says it.
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json"))?)?;
        c.push(s["ros2"]["publish_s"].as_f64().unwrap_or(f64::NAN));
        dc.push(s["ros2"]["declare_s"].as_f64().unwrap_or(f64::NAN));
        messages = s["ros2"]["messages"].as_u64().unwrap_or(0);
        // Let the last frames arrive before they are counted.
        std::thread::sleep(std::time::Duration::from_millis(300));
        let (r1, b1) = peer.received();
        (received, bytes) = (r1 - r0, b1 - b0);
    }
    Ok(Row {
        label,
        frames,
        plain: median_spread(&mut p),
        with: median_spread(&mut w),
        publish: median_spread(&mut c),
        declare: median_spread(&mut dc),
        messages,
        received,
        bytes,
    })
}

pub fn section(out: &mut String, q: bool, work: &Path) -> Result<()> {
    say("ROS 2");
    let runs = if q { 1 } else { 3 };
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let peer = remote::ros2::CountingPeer::listen(&endpoint)?;
    let ros2 = Ros2Request::open(&endpoint, 0)?;
    let none = Ros2Request::default();
    let pick = |on: bool| if on { &ros2 } else { &none };
    let every = ["output.every=1"];
    let mut rows = Vec::new();
    let ticks = if q { 100 } else { 626 };
    let s = fig10(40, ticks, &every)?;
    rows.push(row(format!("`swarm sim`, fig10 N = 40, {} ticks", s.ticks()), s.ticks() + 1, runs, &peer, |k, on| {
        sim_wall(&s, &work.join(format!("ros2-sim-{on}-{k}")), pick(on))
    })?);
    rows.push(row(
        format!("lockstep `swarm run`, fig10 N = 40, {} ticks", s.ticks()),
        s.ticks() + 1,
        runs,
        &peer,
        |k, on| lockstep_wall(&s, &work.join(format!("ros2-run-{on}-{k}")), pick(on)),
    )?);
    let big = fig10(1024, if q { 10 } else { 50 }, &every)?;
    rows.push(row(format!("`swarm sim`, N = 1,024, {} ticks", big.ticks()), big.ticks() + 1, runs, &peer, |k, on| {
        sim_wall(&big, &work.join(format!("ros2-big-{on}-{k}")), pick(on))
    })?);
    let mut t =
        Table::new(format!("`--ros2`, a subscriber to every topic, {runs} runs each, median (spread)")).rights([
            "wall s without",
            "wall s with",
            "declaring the topics, s",
            "in the frame calls, s",
            "messages per run (received)",
            "MB per run",
            "per frame",
        ]);
    let spread = |v: (f64, f64, f64)| format!("{:.3} ({:.3}–{:.3})", v.0, v.1, v.2);
    for r in &rows {
        let frames = r.frames as f64;
        t.row([
            r.label.clone(),
            spread(r.plain),
            spread(r.with),
            spread(r.declare),
            spread(r.publish),
            format!("{} ({})", r.messages, r.received),
            format!("{:.1}", r.bytes as f64 / 1e6),
            format!("{:.2} ms", r.publish.0 / frames * 1e3),
        ]);
    }
    out.push_str(&t.render());
    let _ = writeln!(
        out,
        "\nEvery recorded frame (`output.every = 1` here) is one message per topic: `/clock`, `/tf`, `/swarm/markers` and 3 per MRV. Publishers block rather than drop, so the run waits for a slow subscriber; `received` counts what reached the peer.\n"
    );
    ros2.close();
    peer.close();
    Ok(())
}
