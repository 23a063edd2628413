//! `swarm bench --only lockstep`: lockstep agent processes at several N and wake-up policies, against the bare transports.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;

use super::super::baseline::{Wait, iox_fan_out, uds_fan_out};
use super::super::{Bench, Section};
use super::super::{fig10, mark, processes, say};
use ipc::Wake;

/// Lockstep agent processes at several N and wake-up policies, against the bare transports.
pub struct Lockstep;

impl Section for Lockstep {
    fn name(&self) -> &'static str {
        "lockstep"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        {
            b.tick40 = lockstep(&mut b.out, b.quick, b.work)?;
            Ok(())
        }
    }
}

/// 2.–3. Lockstep at several N and wake-up policies, against the bare transports. Returns the
/// tick p50 (µs) at N = 40 with `auto`.
fn lockstep(out: &mut String, q: bool, work: &Path) -> Result<f64> {
    let sizes: Vec<usize> = if q { vec![1, 10, 40] } else { vec![1, 10, 40, 128, 256, 512, 1024] };
    let _ = writeln!(
        out,
        "| lockstep, N agent processes | `auto` is | ticks/s `auto` | `block` | `yield:20000` | tick p50 / p99 `auto` (µs) | bare iceoryx2 fan-out ticks/s | Unix-socket fan-out ticks/s | framework / bare iceoryx2 |\n|---:|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    let mut at40 = (0.0, 0.0);
    let mut tick40 = f64::NAN;
    let mut at256 = None;
    let mut auto_behind = Vec::new();
    let mut at1024 = None;
    for &n in &sizes {
        let ticks: u64 = match (q, n) {
            (true, _) => 300,
            (false, n) if n <= 40 => 3000,
            (false, n) if n <= 128 => 1000,
            (false, n) if n <= 256 => 500,
            _ => 100,
        };
        let s = fig10(n, ticks, &[])?;
        say(&format!("lockstep N = {n}"));
        let (tps, lat, summary) = processes(&s, Wake::Auto, None, &work.join(format!("l{n}")))?;
        let resolved = summary.processes.as_ref().map(|p| p.wake.clone()).unwrap_or_default();
        // The fixed policies `auto` chooses between (N = 1: spin, which it picks, is measured).
        let mut fixed = Vec::new();
        for wake in [Wake::Block, Wake::Yield(ipc::wake::YIELD_BUDGET)] {
            let (t, _, _) = if wake.to_string() == resolved {
                (tps, lat, ())
            } else {
                let (t, l, _) = processes(&s, wake, None, &work.join(format!("l{n}-{wake}").replace(':', "_")))?;
                (t, l, ())
            };
            fixed.push(t);
        }
        let best = fixed.iter().copied().fold(tps, f64::max);
        // Within 5 % is noise on this VM (three runs of one policy spread by that much).
        if tps < 0.95 * best {
            auto_behind.push(format!("N = {n}: {tps:.0} vs {best:.0}"));
        }
        say(&format!("bare fan-out N = {n}"));
        let iox = iox_fan_out(n, ticks, Wait::Block)?;
        let uds = uds_fan_out(n, ticks)?;
        let ratio = tps / iox.ticks_per_s();
        if n == 40 {
            at40 = (tps, ratio);
            tick40 = lat[0];
        }
        if n == 256 {
            at256 = Some(tps);
        }
        if n == 1024 {
            at1024 = Some(tps);
        }
        let _ = writeln!(
            out,
            "| {n} | `{resolved}` | {tps:.0} | {:.0} | {:.0} | {:.0} / {:.0} | {:.0} | {:.0} | {ratio:.2} |",
            fixed[0],
            fixed[1],
            lat[0],
            lat[1],
            iox.ticks_per_s(),
            uds.ticks_per_s()
        );
    }
    let _ = writeln!(
        out,
        "\nTargets: N = 40 ≥ 4,000 ticks/s ({:.0}: {}) and ≥ 1.5× bare iceoryx2 ({:.2}×: {}){}{}; `auto` never slower than the best fixed policy ({})\n",
        at40.0,
        mark(at40.0 >= 4000.0),
        at40.1,
        mark(at40.1 >= 1.5),
        match at256 {
            Some(t) => format!("; N = 256 ≥ 400 ticks/s ({t:.0}: {})", mark(t >= 400.0)),
            None => String::new(),
        },
        match at1024 {
            Some(t) => format!("; N = 1,024 ≥ 50 ticks/s ({t:.0}: {})", mark(t >= 50.0)),
            None => String::new(),
        },
        if auto_behind.is_empty() { "met".to_string() } else { format!("**missed** at {}", auto_behind.join(", ")) }
    );
    Ok(tick40)
}
