//! `swarm bench --only lockstep`: lockstep agent processes at several N and wake-up policies, against the bare transports.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use outputs::table::Table;

use super::super::baseline::{Wait, futex_fan_out, iox_fan_out, uds_fan_out};
use super::super::{Bench, Section};
use super::super::{fig10, mark, median_spread, processes, say};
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

/// One measured cell: the median of its runs with their spread.
fn cell(v: &mut [f64]) -> (String, f64) {
    if v.is_empty() {
        return ("–".to_string(), f64::NAN);
    }
    let (m, lo, hi) = median_spread(v);
    let text = if v.len() == 1 { format!("{m:.0}") } else { format!("{m:.0} [{lo:.0}–{hi:.0}]") };
    (text, m)
}

/// Policies measured at `n` beside `auto` (spin only while every process can have a core or
/// nearly: N spinning processes on 2 cores leave the world one time slice in N).
fn fixed_policies(n: usize) -> Vec<Wake> {
    let mut v = vec![Wake::Block, Wake::Yield(ipc::wake::YIELD_BUDGET)];
    if n <= SPIN_MAX {
        v.push(Wake::Spin);
    }
    v.push(Wake::Barrier(ipc::wake::BARRIER_AUTO));
    v
}

/// Spin is measured up to this N.
const SPIN_MAX: usize = 10;

/// What the runs of one N measured, each column one value per run.
struct Measured {
    auto: Vec<f64>,
    fixed: Vec<Vec<f64>>,
    iox: Vec<f64>,
    iox_barrier: Vec<f64>,
    futex: Vec<f64>,
    uds: Vec<f64>,
    /// What `auto` resolved to.
    resolved: String,
    /// The barrier's tick p50 and p99 (µs) of each run.
    barrier_lat: Vec<(f64, f64)>,
    auto_p50: Vec<f64>,
}

/// `reps` rounds at N = `n`: `auto`, each fixed policy, then the bare fan-outs, interleaved.
fn measure(s: &model::Scenario, n: usize, ticks: u64, policies: &[Wake], reps: usize, work: &Path) -> Result<Measured> {
    let (mut auto, mut fixed) = (Vec::new(), vec![Vec::new(); policies.len()]);
    let (mut iox, mut iox_barrier, mut futex, mut uds) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut resolved, mut barrier_lat) = (String::new(), Vec::new());
    let mut auto_p50 = Vec::new();
    for rep in 0..reps {
        say(&format!("lockstep N = {n}, run {} of {reps}", rep + 1));
        let (tps, lat, summary) = processes(s, Wake::Auto, None, &work.join(format!("l{n}-{rep}")))?;
        resolved = summary.processes.as_ref().map(|p| p.wake.clone()).unwrap_or_default();
        auto.push(tps);
        auto_p50.push(lat[0]);
        for (k, &wake) in policies.iter().enumerate() {
            let dir = work.join(format!("l{n}-{wake}-{rep}").replace(':', "_"));
            let (t, l, _) = processes(s, wake, None, &dir)?;
            fixed[k].push(t);
            if wake.is_barrier() {
                barrier_lat.push((l[0], l[1]));
            }
        }
        say(&format!("bare fan-outs N = {n}, run {} of {reps}", rep + 1));
        iox.push(iox_fan_out(n, ticks, Wait::Block)?.ticks_per_s());
        iox_barrier.push(iox_fan_out(n, ticks, Wait::Barrier(ipc::wake::BARRIER_AUTO))?.ticks_per_s());
        futex.push(futex_fan_out(n, ticks.max(1000))?.ticks_per_s());
        uds.push(uds_fan_out(n, ticks)?.ticks_per_s());
    }
    Ok(Measured { auto, fixed, iox, iox_barrier, futex, uds, resolved, barrier_lat, auto_p50 })
}

/// The lockstep table's columns.
fn lockstep_table(reps: usize) -> Table {
    Table::numbered(format!("lockstep, N agent processes, ticks/s, median of {reps} [min–max]"))
        .left("`auto` is")
        .rights([
            "`auto`",
            "`block`",
            "`yield:20000`",
            "`spin`",
            "`barrier`",
            "tick p50 / p99 `barrier` (µs)",
            "bare iceoryx2 fan-out (events)",
            "bare iceoryx2 + barrier page",
            "bare futex fan-out (no payload)",
            "Unix-socket fan-out",
            "`barrier` / bare iceoryx2",
        ])
}

/// Ticks per run at N = `n`: fewer as N grows, so that each run takes seconds.
fn ticks_at(q: bool, n: usize) -> u64 {
    match (q, n) {
        (true, _) => 300,
        (false, n) if n <= 40 => 3000,
        (false, n) if n <= 128 => 1000,
        (false, n) if n <= 256 => 500,
        _ => 100,
    }
}

/// 2.–3. Lockstep at several N and wake-up policies, against the bare transports: every cell
/// the median of three runs (one with `q`), interleaved so that load from elsewhere spreads over
/// all columns alike. Returns the tick p50 (µs) at N = 40 with `auto`.
fn lockstep(out: &mut String, q: bool, work: &Path) -> Result<f64> {
    let sizes: Vec<usize> = if q { vec![1, 10, 40] } else { vec![1, 10, 40, 128, 256, 512, 1024] };
    let reps = if q { 1 } else { 3 };
    let mut t = lockstep_table(reps);
    let mut tick40 = f64::NAN;
    let mut goals = Vec::new();
    let mut auto_behind = Vec::new();
    for &n in &sizes {
        let ticks = ticks_at(q, n);
        let s = fig10(n, ticks, &[])?;
        let policies = fixed_policies(n);
        let Measured {
            mut auto,
            mut fixed,
            mut iox,
            mut iox_barrier,
            mut futex,
            mut uds,
            resolved,
            mut barrier_lat,
            mut auto_p50,
        } = measure(&s, n, ticks, &policies, reps, work)?;
        let (auto_text, auto_m) = cell(&mut auto);
        let mut texts = Vec::new();
        let mut medians = Vec::new();
        for v in &mut fixed {
            let (t, m) = cell(v);
            texts.push(t);
            medians.push(m);
        }
        let by = |w: Wake| policies.iter().position(|&p| p == w).map(|k| (texts[k].clone(), medians[k]));
        let dash = || ("–".to_string(), f64::NAN);
        let (block, yld, spin, barrier) = (
            by(Wake::Block).unwrap_or_else(dash),
            by(Wake::Yield(ipc::wake::YIELD_BUDGET)).unwrap_or_else(dash),
            by(Wake::Spin).unwrap_or_else(dash),
            by(Wake::Barrier(ipc::wake::BARRIER_AUTO)).unwrap_or_else(dash),
        );
        let best = medians.iter().copied().filter(|m| m.is_finite()).fold(auto_m, f64::max);
        // Within 5 % is noise on this VM (three runs of one policy spread by that much).
        if auto_m < 0.95 * best {
            auto_behind.push(format!("N = {n}: {auto_m:.0} vs {best:.0}"));
        }
        barrier_lat.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (bp50, bp99) = barrier_lat.get(barrier_lat.len() / 2).copied().unwrap_or((f64::NAN, f64::NAN));
        let (iox_text, iox_m) = cell(&mut iox);
        // The barrier against the bare fan-out of each run, so the ratio of every run is known.
        let ratios: Vec<f64> = fixed[policies.iter().position(|p| p.is_barrier()).unwrap_or(0)]
            .iter()
            .zip(&iox)
            .map(|(b, i)| b / i)
            .collect();
        let min_ratio = ratios.iter().copied().fold(f64::INFINITY, f64::min);
        if n == 40 {
            tick40 = median_spread(&mut auto_p50).0;
            goals.push(format!(
                "N = 40 `barrier` ≥ 2× the bare iceoryx2 fan-out in every run ({} of {}: {})",
                ratios.iter().map(|r| format!("{r:.2}×")).collect::<Vec<_>>().join(", "),
                ratios.len(),
                mark(min_ratio >= 2.0)
            ));
        }
        if n == 1024 {
            // Issue 54's: at least the transport's own floor, and near the wake-up's bound.
            let (iox_b, fx) = (cell(&mut iox_barrier).1, cell(&mut futex).1);
            goals.push(format!(
                "N = 1,024 `barrier` ≥ the bare iceoryx2 + barrier page ({:.2}×: {}) and within 2× of the bare futex fan-out (1 / {:.1}: {})",
                barrier.1 / iox_b,
                mark(barrier.1 >= iox_b),
                fx / barrier.1,
                mark(2.0 * barrier.1 >= fx)
            ));
        }
        t.row([
            n.to_string(),
            format!("`{resolved}`"),
            auto_text,
            block.0,
            yld.0,
            spin.0,
            barrier.0,
            format!("{bp50:.0} / {bp99:.0}"),
            iox_text,
            cell(&mut iox_barrier).0,
            cell(&mut futex).0,
            cell(&mut uds).0,
            format!("{:.2}", barrier.1 / iox_m),
        ]);
    }
    out.push_str(&t.render());
    let _ = writeln!(
        out,
        "\n`spin` is measured up to N = {SPIN_MAX} (beyond it N spinning processes share 2 cores). Goals: {}; `auto` within 5 % of the best fixed policy ({})\n",
        if goals.is_empty() { "none at these N".to_string() } else { goals.join("; ") },
        if auto_behind.is_empty() { "met".to_string() } else { format!("**missed** at {}", auto_behind.join(", ")) }
    );
    Ok(tick40)
}
