//! Section 9, Foxglove: what a `--foxglove` server costs a run that nobody watches (target
//! ≤ 2 % of wall time), and what `output.mcap = true` costs.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use outputs::table::Table;

use model::Scenario;

use super::super::{fig10, mark, median_spread, say, sim_timed};
use base::signals;
use live::FoxgloveRequest;
use runner::world_process::{WorldOptions, run_plain};

/// What `swarm sim` does for one run, timed: the engine and every output file.
fn sim_wall(s: &Scenario, dir: &Path, fox: &FoxgloveRequest) -> Result<f64> {
    sim_timed(s, dir, |w| fox.attach(w, dir, s, true))
}

fn lockstep_wall(s: &Scenario, dir: &Path, fox: &FoxgloveRequest) -> Result<f64> {
    std::fs::create_dir_all(dir)?;
    let mut opts = WorldOptions::spawned(None, ipc::Wake::Auto, false);
    opts.foxglove = fox.clone();
    let t = Instant::now();
    run_plain(s, "bench", dir, &opts, signals::flag())?;
    Ok(t.elapsed().as_secs_f64())
}

/// Runs `f` on the served request and returns (its result, seconds the frame calls took, CPU
/// seconds of the server's threads) over that call alone.
fn costed<T>(live: &FoxgloveRequest, f: impl FnOnce() -> Result<T>) -> Result<(T, f64)> {
    let (b0, c0) = live.live_cost();
    let v = f()?;
    let (b1, c1) = live.live_cost();
    Ok((v, (b1 - b0) + (c1 - c0)))
}

pub fn section(out: &mut String, q: bool, work: &Path) -> Result<()> {
    say("Foxglove");
    let runs = if q { 1 } else { 3 };
    // fig10 with every file a user gets from `swarm sim` (figures aside), four times as long.
    let ticks = if q { 626 } else { 2500 };
    let full = ["output.tracks=true", "output.recording=true", "output.every=1"];
    let s = fig10(40, ticks, &full)?;
    let mut mcap = s.clone();
    mcap.output.mcap = true;
    let none = FoxgloveRequest::default();
    let live = FoxgloveRequest::serve("127.0.0.1:0")?;
    let (mut plain, mut served, mut recorded, mut cost) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for k in 0..runs {
        // Interleaved, so a noisy neighbour hits all three alike.
        let p = sim_wall(&s, &work.join(format!("fox-plain-{k}")), &none)?;
        let (w, c) = costed(&live, || sim_wall(&s, &work.join(format!("fox-served-{k}")), &live))?;
        plain.push(p);
        served.push(w);
        cost.push(c / w * 100.0);
        recorded.push(sim_wall(&mcap, &work.join(format!("fox-mcap-{k}")), &none)?);
    }
    let (p, p_lo, p_hi) = median_spread(&mut plain);
    let (sv, s_lo, s_hi) = median_spread(&mut served);
    let (c, c_lo, c_hi) = median_spread(&mut cost);
    let (m, m_lo, m_hi) = median_spread(&mut recorded);
    let lockstep = fig10(40, if q { 100 } else { 626 }, &full)?;
    let (mut lp, mut ls, mut lc) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..runs {
        lp.push(lockstep_wall(&lockstep, &work.join(format!("fox-lock-plain-{k}")), &none)?);
        let (w, c) = costed(&live, || lockstep_wall(&lockstep, &work.join(format!("fox-lock-served-{k}")), &live))?;
        ls.push(w);
        lc.push(c / w * 100.0);
    }
    let (lpm, lp_lo, lp_hi) = median_spread(&mut lp);
    let (lsm, ls_lo, ls_hi) = median_spread(&mut ls);
    let (lcm, lc_lo, lc_hi) = median_spread(&mut lc);
    let pct = |a: f64, b: f64| (a / b - 1.0) * 100.0;
    let mcap_bytes = std::fs::metadata(work.join("fox-mcap-0/run.mcap")).map(|m| m.len()).unwrap_or(0);
    let mut t = Table::new(format!("Foxglove, {runs} runs each, median (spread)")).rights([
        "wall s",
        "wall against no Foxglove",
        "measured cost: frame calls + server threads, % of wall",
        "target",
    ]);
    let none = String::new;
    t.row([
        format!("`swarm sim`, fig10 N = 40, {ticks} ticks, all files"),
        format!("{p:.3} ({p_lo:.3}–{p_hi:.3})"),
        none(),
        none(),
        none(),
    ]);
    t.row([
        "… with `--foxglove`, no client".to_string(),
        format!("{sv:.3} ({s_lo:.3}–{s_hi:.3})"),
        format!("{:+.1} %", pct(sv, p)),
        format!("{c:.3} % ({c_lo:.3}–{c_hi:.3})"),
        format!("≤ 2 %: {}", mark(c <= 2.0)),
    ]);
    t.row([
        format!("… with `output.mcap = true` ({:.1} MB)", mcap_bytes as f64 / 1e6),
        format!("{m:.3} ({m_lo:.3}–{m_hi:.3})"),
        format!("{:+.1} %", pct(m, p)),
        none(),
        none(),
    ]);
    t.row([
        format!("lockstep `swarm run`, fig10 N = 40, {} ticks", lockstep.ticks()),
        format!("{lpm:.3} ({lp_lo:.3}–{lp_hi:.3})"),
        none(),
        none(),
        none(),
    ]);
    t.row([
        "… with `--foxglove`, no client".to_string(),
        format!("{lsm:.3} ({ls_lo:.3}–{ls_hi:.3})"),
        format!("{:+.1} %", pct(lsm, lpm)),
        format!("{lcm:.3} % ({lc_lo:.3}–{lc_hi:.3})"),
        format!("≤ 2 %: {}", mark(lcm <= 2.0)),
    ]);
    let _ = writeln!(out, "{t}");
    let _ = writeln!(
        out,
        "The target is judged on the measured cost (time inside the Foxglove frame calls plus the CPU time of the server's threads): on this shared machine the wall time of the same run varies by more than 2 % from run to run.\n"
    );
    Ok(())
}
