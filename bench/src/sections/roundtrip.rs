//! `swarm bench --only roundtrip`: the N = 1 round trip of each wake-up policy.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use outputs::table::Table;

use super::super::baseline::{Wait, iox_fan_out, uds_fan_out};
use super::super::{Bench, Section};
use super::super::{fig2, mark, processes, say};
use ipc::Wake;

/// The N = 1 round trip of each wake-up policy.
pub struct RoundTrip;

impl Section for RoundTrip {
    fn name(&self) -> &'static str {
        "roundtrip"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        round_trips(&mut b.out, b.quick, b.work)
    }
}

/// 4. Round trip at N = 1 for each wake-up strategy.
fn round_trips(out: &mut String, q: bool, work: &Path) -> Result<()> {
    say("round trips");
    let ticks = if q { 500 } else { 5000 };
    let s1 = fig2(ticks, &[])?;
    let mut t = Table::new("round trip world → agent → world, N = 1").rights(["p50 µs", "p99 µs"]);
    let mut best_p50 = f64::INFINITY;
    let mut best_p99 = f64::INFINITY;
    for wake in [Wake::Block, Wake::Hybrid(std::time::Duration::from_micros(50)), Wake::Spin, Wake::Auto] {
        let (_, lat, _) = processes(&s1, wake, None, &work.join(format!("rt-{wake}").replace(':', "_")))?;
        best_p50 = best_p50.min(lat[2]);
        best_p99 = best_p99.min(lat[3]);
        t.row([format!("framework, `--wake {wake}`"), format!("{:.1}", lat[2]), format!("{:.1}", lat[3])]);
    }
    let bare_block = iox_fan_out(1, ticks, Wait::Block)?;
    let bare_spin = iox_fan_out(1, ticks, Wait::Spin)?;
    let uds = uds_fan_out(1, ticks)?;
    let us = |f: &crate::baseline::FanOut, q: f64| f.tick_ns.value_at_quantile(q) as f64 / 1e3;
    for (what, f) in [
        ("bare iceoryx2, events", &bare_block),
        ("bare iceoryx2, busy-polling", &bare_spin),
        ("Unix stream socket", &uds),
    ] {
        t.row([what.to_string(), format!("{:.1}", us(f, 0.5)), format!("{:.1}", us(f, 0.99))]);
    }
    out.push_str(&t.render());
    let uds50 = us(&uds, 0.5);
    let _ = writeln!(
        out,
        "\nTargets: p50 ≤ 5 µs ({best_p50:.1}: {}), p99 ≤ 15 µs ({best_p99:.1}: {}), ≥ 2× better than the socket ({:.1}×: {})\n",
        mark(best_p50 <= 5.0),
        mark(best_p99 <= 15.0),
        uds50 / best_p50,
        mark(uds50 / best_p50 >= 2.0)
    );
    Ok(())
}
