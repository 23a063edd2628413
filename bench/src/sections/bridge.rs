//! `swarm bench --only bridge`: agents on other hosts through Zenoh bridges.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
#[cfg(feature = "zenoh")]
use outputs::table::Table;

use super::super::{Bench, Section};
#[cfg(feature = "zenoh")]
use super::super::{mark, median_spread, say};

/// Agents on other hosts through Zenoh bridges.
pub struct Bridge;

impl Section for Bridge {
    fn name(&self) -> &'static str {
        "bridge"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        bridge_section(&mut b.out, b.quick, b.work, b.tick40)
    }
}

/// 3b. Agents on other "hosts" through Zenoh bridges: half of them on one agents host, then
/// spread over two (three hosts with the world's); three runs each, interleaved.
#[allow(unused_variables)]
fn bridge_section(out: &mut String, q: bool, work: &Path, tick40: f64) -> Result<()> {
    #[cfg(feature = "zenoh")]
    {
        say("lockstep N = 40 through Zenoh bridges (two and three hosts)");
        let ticks = if q { 300 } else { 3000 };
        let layouts: [(&str, &[(&str, u32)]); 2] = [
            ("agents 20..39 on a second host", &[("20..39", 0)]),
            ("agents 10..19 and 20..39 on two more hosts", &[("10..19", 0), ("20..39", 1)]),
        ];
        let mut runs: Vec<Vec<Bridged>> = vec![Vec::new(), Vec::new()];
        for r in 0..3 {
            for (k, (_, hosts)) in layouts.iter().enumerate() {
                runs[k].push(bridged(ticks, &work.join(format!("bridged-{k}-{r}")), hosts)?);
            }
        }
        let label = runs[0][0].hosts;
        let mut t = Table::new(format!("N = 40 through Zenoh bridges ({label}), median of 3 [min–max]")).rights([
            "ticks/s",
            "tick p50 (µs)",
            "tick p99 (µs)",
            "added p50 vs one host (µs)",
        ]);
        let mut added_two = f64::NAN;
        let mut tps_two = f64::NAN;
        for (k, (what, _)) in layouts.iter().enumerate() {
            let (tps, tps_lo, tps_hi) = median_spread(&mut runs[k].iter().map(|b| b.ticks_per_s).collect::<Vec<_>>());
            let (p50, p50_lo, p50_hi) = median_spread(&mut runs[k].iter().map(|b| b.tick_p50_us).collect::<Vec<_>>());
            let (p99, ..) = median_spread(&mut runs[k].iter().map(|b| b.tick_p99_us).collect::<Vec<_>>());
            let added = p50 - tick40;
            if k == 0 {
                (added_two, tps_two) = (added, tps);
            }
            t.row([
                what.to_string(),
                format!("{tps:.0} [{tps_lo:.0}–{tps_hi:.0}]"),
                format!("{p50:.0} [{p50_lo:.0}–{p50_hi:.0}]"),
                format!("{p99:.0}"),
                format!("{added:.0}"),
            ]);
        }
        t.row([
            "all on one host (lockstep table)".to_string(),
            "—".into(),
            format!("{tick40:.0}"),
            "—".into(),
            "—".into(),
        ]);
        out.push_str(&t.render());
        let _ = writeln!(
            out,
            "\nTargets (two hosts): ≤ 1 ms added per tick at p50 ({:.2} ms: {}), ≥ 500 ticks/s ({:.0}: {}). Three hosts: measured, no target (each bridge takes a core of the world's host; this machine has two)\n",
            added_two / 1e3,
            mark(added_two <= 1000.0),
            tps_two,
            mark(tps_two >= 500.0)
        );
    }
    #[cfg(not(feature = "zenoh"))]
    let _ = writeln!(out, "The Zenoh bridge row needs `--features zenoh`.\n");
    Ok(())
}

/// A lockstep run with half of the agents behind the bridge.
#[cfg(feature = "zenoh")]
struct Bridged {
    hosts: &'static str,
    ticks_per_s: f64,
    tick_p50_us: f64,
    tick_p99_us: f64,
}

/// N = 40 with the agents of each `(range, host)` of `remote` in agents host `host`'s network
/// namespace behind a bridge of its own (the loopback interface where namespaces cannot be
/// made), the world, its bridges and the other agents in the first; `swarm run` and `swarm
/// agents` as a user starts them.
#[cfg(feature = "zenoh")]
fn bridged(ticks: u64, dir: &Path, remote: &[(&str, u32)]) -> Result<Bridged> {
    use crate::hosts::{self, Child, Hosts};
    use anyhow::Context as _;
    std::fs::create_dir_all(dir)?;
    let exe = std::env::current_exe()?;
    let k = remote.iter().map(|(_, h)| *h as usize + 1).max().unwrap_or(1);
    let (set, endpoints, label) = match Hosts::with_agents_hosts(k) {
        Ok(h) => {
            let eps: Vec<String> = (0..k).map(|j| format!("tcp/{}:7447", hosts::world_ip(j))).collect();
            (Some(h), eps, "network namespaces joined to the world's by veth pairs")
        }
        Err(why) => {
            tracing::warn!("bench: {why}; measuring the bridges on the loopback interface instead");
            let mut eps = Vec::new();
            for _ in 0..k {
                let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
                eps.push(format!("tcp/127.0.0.1:{port}"));
            }
            (None, eps, "the loopback interface (no network namespaces here)")
        }
    };
    let run = ipc::namespace::fresh_run_id();
    let out = dir.join("run");
    let duration = format!("duration={}", ticks as f64 * 0.4);
    let mut world_args: Vec<&str> = vec!["run", "fig10", "--variant", "cooperation", "--run", &run, "--profile", "-q"];
    for s in
        [&duration[..], "output.tracks=false", "output.recording=false", "output.figures=[]", "output.every=1000000"]
    {
        world_args.extend(["--set", s]);
    }
    let out_s = out.display().to_string();
    for (range, host) in remote {
        world_args.extend(["--remote-agents", range, "--listen", &endpoints[*host as usize]]);
    }
    world_args.extend(["--out", &out_s]);
    let on = |ns: Option<&str>, args: &[&str]| -> Result<Child> {
        let c = match ns {
            Some(ns) => Hosts::command(ns, &exe, args, dir),
            None => {
                let mut c = std::process::Command::new(&exe);
                c.args(args).current_dir(dir);
                c
            }
        };
        Child::spawn(c).context("starting swarm")
    };
    let world = on(set.as_ref().map(|h| h.a.as_str()), &world_args)?;
    let mut sides = Vec::new();
    for (range, host) in remote {
        let args = ["agents", "--run", &run, "--ids", range, "--connect", &endpoints[*host as usize]];
        sides.push(on(set.as_ref().map(|h| h.agents_host(*host as usize)), &args)?);
    }
    for side in sides {
        let a = side.wait()?;
        if !a.status.success() {
            anyhow::bail!("swarm agents failed ({}): {}", a.status, String::from_utf8_lossy(&a.stderr));
        }
    }
    let w = world.wait()?;
    if !w.status.success() {
        anyhow::bail!("swarm run --listen failed ({}): {}", w.status, String::from_utf8_lossy(&w.stderr));
    }
    let lat = outputs::latency::LatencyFile::read(&out.join("latency.json"))?;
    let us = |q: &str| lat.us("tick", q);
    Ok(Bridged {
        hosts: label,
        ticks_per_s: outputs::summary::read_timing(&out.join("summary.json"))?.ticks_per_s,
        tick_p50_us: us("p50"),
        tick_p99_us: us("p99"),
    })
}
