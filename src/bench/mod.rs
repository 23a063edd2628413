//! `swarm bench`: measures, on one machine in one run, the in-process engine, lockstep agent
//! processes at several N, the bare transports they are built on, the round trip of each
//! wake-up strategy, real time, and start-up; prints one markdown table.

pub mod baseline;
#[cfg(feature = "foxglove")]
pub mod foxglove;
pub mod hosts;

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};

use model::Scenario;
use world::FaultPlan;

use crate::engine::simulate_ticks;
use crate::mc::study::builtin;
use runtime::launcher::AgentCommand;
use runtime::signals;
use crate::world_run::{WorldOptions, run_world};
use baseline::{Wait, iox_fan_out, uds_fan_out};
use ipc::Wake;

/// The machine the numbers come from.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let kernel =
        std::fs::read_to_string("/proc/sys/kernel/osrelease").map(|s| s.trim().to_string()).unwrap_or_default();
    format!("{cpu}, {cores} cores, Linux {kernel}")
}

fn fig10(n: usize, ticks: u64, extra: &[&str]) -> Result<Scenario> {
    let sigma = 100.0 * (n as f64 / 40.0).sqrt();
    let mut set = vec![
        format!("swarm.count={n}"),
        format!("swarm.position_sigma={sigma}"),
        format!("duration={}", ticks as f64 * 0.4),
        "output.tracks=false".into(),
        "output.recording=false".into(),
        "output.figures=[]".into(),
        "output.every=1000000".into(),
    ];
    set.extend(extra.iter().map(|s| s.to_string()));
    Ok(builtin("fig10", Some("cooperation"), &set)?.remove(0).1)
}

/// Fig. 2's one MRV for `ticks` ticks, without outputs: the N = 1 round trips.
fn fig2(ticks: u64, extra: &[&str]) -> Result<Scenario> {
    let mut set: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    set.extend([
        "output.tracks=false".into(),
        "output.recording=false".into(),
        "output.figures=[]".into(),
        "output.every=1000000".into(),
        format!("duration={}", ticks as f64 * 0.01),
    ]);
    Ok(builtin("fig2", None, &set)?.remove(0).1)
}

/// A lockstep (or real-time) multi-process run; returns (ticks/s, tick p50 µs, tick p99 µs,
/// round-trip p50 µs, round-trip p99 µs, summary).
fn processes(
    s: &Scenario,
    wake: Wake,
    realtime: Option<f64>,
    dir: &Path,
) -> Result<(f64, [f64; 4], crate::output::summary::RunSummary)> {
    processes_with(s, wake, realtime, dir, Vec::new())
}

/// [`processes`] with `--agent-command`s.
fn processes_with(
    s: &Scenario,
    wake: Wake,
    realtime: Option<f64>,
    dir: &Path,
    agent_commands: Vec<AgentCommand>,
) -> Result<(f64, [f64; 4], crate::output::summary::RunSummary)> {
    std::fs::create_dir_all(dir)?;
    let mut opts = WorldOptions::spawned(realtime, wake, true);
    opts.agent_commands = agent_commands;
    let summary = run_world(s, None, "bench", dir, &opts, &FaultPlan::default(), signals::flag())?;
    let lat: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("latency.json"))?)?;
    let us = |stage: &str, q: &str| lat["overall"][stage][q].as_f64().unwrap_or(f64::NAN) / 1e3;
    let q = [us("tick", "p50"), us("tick", "p99"), us("round_trip", "p50"), us("round_trip", "p99")];
    Ok((summary.timing.ticks_per_s, q, summary))
}

fn in_process(s: &Scenario) -> Result<f64> {
    let t = Instant::now();
    let world = simulate_ticks(s, |_| {})?;
    let elapsed = t.elapsed().as_secs_f64();
    let agents = world.status().iter().filter(|st| **st != world::Status::Parked).count();
    Ok((s.ticks() + 1) as f64 * agents as f64 / elapsed)
}

fn mark(ok: bool) -> &'static str {
    if ok { "met" } else { "**missed**" }
}

/// The sections of `swarm bench`, in the order they run (`--only` picks some).
pub const SECTIONS: &[&str] =
    &["engine", "lockstep", "bridge", "roundtrip", "python", "realtime", "startup", "ceiling", "foxglove"];

/// What `swarm bench` measures and where the table goes.
#[derive(Debug, Clone, Default)]
pub struct BenchOptions {
    /// A short version (CI smoke test): fewer sizes, fewer ticks.
    pub quick: bool,
    /// Also write the table to this file.
    pub out: Option<std::path::PathBuf>,
    /// Only these of [`SECTIONS`] (all when empty).
    pub only: Vec<String>,
    /// The Python interpreter (with iceoryx2) of the Python-agent rows.
    pub python: Option<std::path::PathBuf>,
}

/// Runs the sections asked for and returns the table (markdown).
pub fn run(args: &BenchOptions) -> Result<String> {
    let only: Vec<&str> = args.only.iter().map(String::as_str).collect();
    if let Some(bad) = only.iter().find(|s| !SECTIONS.contains(s)) {
        return Err(crate::errors::bad_input(format!("--only {bad}: expected one of {}", SECTIONS.join(", "))));
    }
    let wanted = |s: &str| only.is_empty() || only.contains(&s);
    let q = args.quick;
    let work = tempfile::Builder::new().prefix("mrv-bench-").tempdir()?;
    let mut out = String::new();
    let _ = writeln!(out, "### `swarm bench{}`\n\nMachine: {}\n", if q { " --quick" } else { "" }, machine());
    let sections = all_sections(&mut out, args, &wanted, work.path());
    if let Err(e) = sections {
        // An error while stopping is the stop's (a terminal's Ctrl-C reaches child processes too).
        if !signals::stopping() {
            return Err(e);
        }
        // Interrupted: the rows that finished are the result, said to be incomplete.
        let _ = writeln!(
            out,
            "**Incomplete**: interrupted (SIGINT / SIGTERM); the sections above are all that finished.\n"
        );
        if let Some(path) = &args.out {
            crate::files::write_whole(path, out.as_bytes())?;
        }
        print!("{out}");
        drop(e);
        let kept = args.out.as_ref().map(|p| format!("; the rows that finished are in {}", p.display()));
        return Err(crate::errors::Interrupted::at(format!("benchmarking{}", kept.unwrap_or_default())));
    }
    if let Some(path) = &args.out {
        crate::files::write_whole(path, out.as_bytes())?;
    }
    Ok(out)
}

fn all_sections(out: &mut String, args: &BenchOptions, wanted: &dyn Fn(&str) -> bool, work: &Path) -> Result<()> {
    let q = args.quick;
    // A wanted section runs unless a signal came: the bench ends between sections.
    let go = |s: &str| -> Result<bool> {
        if !wanted(s) {
            return Ok(false);
        }
        if signals::stopping() {
            return Err(crate::errors::Interrupted::at("benchmarking"));
        }
        Ok(true)
    };
    let mut tick40 = f64::NAN;
    if go("engine")? {
        engine(out, q)?;
    }
    if go("lockstep")? {
        tick40 = lockstep(out, q, work)?;
    }
    if go("bridge")? {
        bridge_section(out, q, work, tick40)?;
    }
    if go("roundtrip")? {
        round_trips(out, q, work)?;
    }
    if go("python")? {
        python_agents(out, q, work, args.python.as_deref())?;
    }
    if go("realtime")? {
        realtime(out, q, work)?;
    }
    if go("startup")? {
        startup(out, q, work)?;
    }
    if go("ceiling")? {
        ceiling(out, q, work)?;
    }
    if go("foxglove")? {
        #[cfg(feature = "foxglove")]
        foxglove::section(out, q, work)?;
        #[cfg(not(feature = "foxglove"))]
        let _ = writeln!(out, "Foxglove rows skipped: this swarm was built without the `foxglove` feature.\n");
    }
    Ok(())
}

fn say(m: &str) {
    tracing::info!("bench: {m}");
}

/// 1. The in-process engine.
fn engine(out: &mut String, q: bool) -> Result<()> {
    say("in-process engine");
    // Three runs each of the default (`control.atan2 = "batched"`) and of libm's, interleaved.
    let (mut p40s, mut p40_libm) = (Vec::new(), Vec::new());
    for _ in 0..if q { 1 } else { 3 } {
        p40s.push(in_process(&fig10(40, 626, &["measurement=partial"])?)?);
        p40_libm.push(in_process(&fig10(40, 626, &["measurement=partial", "control.atan2=libm"])?)?);
    }
    let ((p40, p40_lo, p40_hi), (pl, pl_lo, pl_hi)) = (median_spread(&mut p40s), median_spread(&mut p40_libm));
    let (_, mut s10k) =
        builtin("swarm10k", None, &["measurement=partial".into(), format!("duration={}", if q { 8 } else { 100 })])?
            .remove(0);
    s10k.output.figures.clear();
    let _ = writeln!(out, "| in-process engine | agent-ticks/s | target |\n|---|---:|---:|");
    let _ = writeln!(
        out,
        "| fig10, N = 40, range + compass estimators, one thread | {:.2} M ({:.2}–{:.2}) | ≥ 3 M: {} |",
        p40 / 1e6,
        p40_lo / 1e6,
        p40_hi / 1e6,
        mark(p40 >= 3e6)
    );
    let _ = writeln!(
        out,
        "| the same with `control.atan2 = \"libm\"` | {:.2} M ({:.2}–{:.2}) | |",
        pl / 1e6,
        pl_lo / 1e6,
        pl_hi / 1e6
    );
    // N = 10,000 on one thread and on every core (agents stepped in parallel from
    // `engine::PARALLEL_MIN_AGENTS` on); three runs each, interleaved, median and spread.
    let cores = ipc::wake::cores().max(1);
    let runs = if q { 1 } else { 3 };
    let mut rates: Vec<(usize, Vec<f64>)> = vec![(1, Vec::new()), (cores, Vec::new())];
    for _ in 0..runs {
        for (threads, v) in rates.iter_mut() {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(*threads)
                .build()
                .map_err(|e| anyhow::anyhow!("thread pool: {e}"))?;
            v.push(pool.install(|| in_process(&s10k))?);
        }
    }
    for (threads, v) in rates.iter_mut() {
        let (med, lo, hi) = median_spread(v);
        let factor = |r: f64| r / 10_000.0 * s10k.dt;
        let target = if *threads == cores {
            format!("≥ 100× real time: {}", mark(factor(med) >= 100.0))
        } else {
            String::new()
        };
        let _ = writeln!(
            out,
            "| N = 10,000, range + compass estimators, {threads} thread{} | {:.2} M ({:.0}× real time; {:.0}–{:.0}×) | {target} |",
            if *threads == 1 { "" } else { "s" },
            med / 1e6,
            factor(med),
            factor(lo),
            factor(hi)
        );
    }
    // Monte Carlo: what `swarm mc fig10 --variant cooperation --runs 1000` runs, on every core.
    let runs_mc: u32 = if q { 50 } else { 1000 };
    let conds = crate::mc::conditions(&builtin("fig10", Some("cooperation"), &[])?, &[])?;
    let indices: Vec<u32> = (0..runs_mc).collect();
    let never = std::sync::atomic::AtomicBool::new(false);
    let mut walls = Vec::new();
    for _ in 0..runs {
        let t = std::time::Instant::now();
        let samples = crate::mc::run_all(
            &conds,
            &indices,
            conds[0].scenario.seed,
            cores,
            &never,
            &indicatif::ProgressBar::hidden(),
            &|s, _, _| crate::mc::run_in_process(s),
        )?;
        walls.push(t.elapsed().as_secs_f64());
        anyhow::ensure!(samples.len() == runs_mc as usize, "Monte Carlo: {} of {runs_mc} runs", samples.len());
    }
    let (wall, lo, hi) = median_spread(&mut walls);
    let target = if q { String::new() } else { format!("≤ 7 s: {}", mark(wall <= 7.0)) };
    let _ = writeln!(
        out,
        "| {runs_mc} fig10 cooperation runs (`swarm mc`), {cores} threads | {wall:.1} s ({lo:.1}–{hi:.1}) | {target} |"
    );
    let _ = writeln!(out);
    atan2_rows(out, q);
    safety_rows(out, q)?;
    estimator_rows(out, q)
}

/// Rates of fig10 variants on one thread: each sample is `seeds` seeds back to back (one run
/// is too short to time on a shared machine), three samples of each variant interleaved
/// (one with `q`); per variant the median and spread of the agent-ticks/s.
fn variant_rates(variants: &[(&str, &[&str])], seeds: u64, q: bool) -> Result<Vec<(f64, f64, f64)>> {
    let mut rates: Vec<Vec<f64>> = vec![Vec::new(); variants.len()];
    for _ in 0..if q { 1 } else { 3 } {
        for ((_, set), v) in variants.iter().zip(rates.iter_mut()) {
            let mut s = fig10(40, 626, set)?;
            let (mut ticks, mut wall) = (0.0, 0.0);
            for seed in 1..=seeds {
                s.seed = seed;
                let rate = in_process(&s)?;
                let n = (s.ticks() + 1) as f64 * 40.0;
                ticks += n;
                wall += n / rate;
            }
            v.push(ticks / wall);
        }
    }
    Ok(rates.iter_mut().map(|v| median_spread(v)).collect())
}

/// One table row per variant: its rate and, after the first, its cost per agent tick against
/// the first (the difference of the medians' time per agent tick); `floor` adds a column.
fn cost_rows(out: &mut String, variants: &[(&str, &[&str])], spreads: &[(f64, f64, f64)], floor: Option<f64>) {
    let base = spreads[0].0;
    for (k, ((label, _), &(med, lo, hi))) in variants.iter().zip(spreads).enumerate() {
        let cost = if k == 0 { String::new() } else { format!("{:+.0} ns", (1.0 / med - 1.0 / base) * 1e9) };
        let _ = write!(out, "| {label} | {:.2} M ({:.2}–{:.2}) | {cost} |", med / 1e6, lo / 1e6, hi / 1e6);
        if let Some(f) = floor {
            let _ = write!(out, " {} |", if med >= f { "met" } else { "**missed**" });
        }
        let _ = writeln!(out);
    }
    let _ = writeln!(out);
}

/// The estimators' cost (`estimator.kind`, `agents/src/gsf.rs`): fig10 cooperation under range +
/// compass, the EKF against the Gaussian sum, five seeds per sample. The floor:
/// 100,000 agent-ticks/s with `gsf` on one thread.
fn estimator_rows(out: &mut String, q: bool) -> Result<()> {
    say("estimators");
    let variants: [(&str, &[&str]); 2] = [
        ("`estimator.kind = \"ekf\"` (the report's)", &["measurement=partial"]),
        ("`estimator.kind = \"gsf\"`, 16 hypotheses at most", &["measurement=partial", "estimator.kind=gsf"]),
    ];
    let spreads = variant_rates(&variants, 5, q)?;
    let _ = writeln!(
        out,
        "| estimator, fig10 cooperation, N = 40, range + compass, one thread | agent-ticks/s | cost per agent tick | floor 100 k/s |\n|---|---:|---:|---|"
    );
    cost_rows(out, &variants, &spreads, Some(1e5));
    Ok(())
}

/// The safety filter's cost (`control.safety = "barrier"`, `agents/src/safety.rs`): fig10 in
/// truth mode (the study's condition), with and without it, ten seeds per sample.
fn safety_rows(out: &mut String, q: bool) -> Result<()> {
    say("safety filter");
    let variants: [(&str, &[&str]); 3] = [
        ("the report's law (`control.safety = \"none\"`)", &[]),
        ("`control.safety = \"barrier\"`", &["control.safety=barrier"]),
        (
            "`control.safety = \"barrier\"`, `control.repulsion_model = \"contact\"`",
            &["control.safety=barrier", "control.repulsion_model=contact"],
        ),
    ];
    let spreads = variant_rates(&variants, 10, q)?;
    let _ = writeln!(
        out,
        "| safety filter, fig10, N = 40, true states, one thread | agent-ticks/s | cost per agent tick |\n|---|---:|---:|"
    );
    cost_rows(out, &variants, &spreads, None);
    Ok(())
}

/// The potentials' `atan2` (`model::atan`) against libm: time per bearing over batches of the
/// size an MRV forms (8 neighbours) and the largest difference over a million random points.
fn atan2_rows(out: &mut String, q: bool) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let n = if q { 100_000 } else { 1_000_000 };
    let (ys, xs): (Vec<f64>, Vec<f64>) =
        (0..n).map(|_| (rng.random_range(-1e3..1e3), rng.random_range(-1e3..1e3))).unzip();
    let worst = model::atan::largest_libm_difference(n);
    // Three runs of each, interleaved: median and spread.
    let once = |choice: model::Atan2| {
        let mut buf = [0.0; 8];
        let t = std::time::Instant::now();
        for (y, x) in ys.chunks_exact(8).zip(xs.chunks_exact(8)) {
            choice.eval_batch(std::hint::black_box(y), std::hint::black_box(x), &mut buf);
            std::hint::black_box(&buf);
        }
        t.elapsed().as_secs_f64() / (n / 8 * 8) as f64 * 1e9
    };
    let (mut batched, mut libm) = (Vec::new(), Vec::new());
    for _ in 0..3 {
        batched.push(once(model::Atan2::Batched));
        libm.push(once(model::Atan2::Libm));
    }
    let ((b, blo, bhi), (l, llo, lhi)) = (median_spread(&mut batched), median_spread(&mut libm));
    let _ = writeln!(
        out,
        "| potentials' `atan2` (`control.atan2`), batches of 8 | ns per bearing | target |\n|---|---:|---:|"
    );
    let _ = writeln!(out, "| `batched` (`model/src/atan.rs`) | {b:.1} ({blo:.1}–{bhi:.1}); {:.2}× libm | |", l / b);
    let _ = writeln!(out, "| `libm` | {l:.1} ({llo:.1}–{lhi:.1}) | |");
    let _ = writeln!(
        out,
        "| largest difference from libm over {} random points | {worst:.1e} rad | ≤ 1e-12: {} |\n",
        if q { "100,000" } else { "a million" },
        mark(worst <= 1e-12)
    );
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
        let _ = writeln!(
            out,
            "| N = 40 through Zenoh bridges ({label}), median of 3 [min–max] | ticks/s | tick p50 (µs) | tick p99 (µs) | added p50 vs one host (µs) |\n|---|---:|---:|---:|---:|"
        );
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
            let _ = writeln!(
                out,
                "| {what} | {tps:.0} [{tps_lo:.0}–{tps_hi:.0}] | {p50:.0} [{p50_lo:.0}–{p50_hi:.0}] | {p99:.0} | {added:.0} |"
            );
        }
        let _ = writeln!(out, "| all on one host (lockstep table) | — | {tick40:.0} | — | — |");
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

/// 4. Round trip at N = 1 for each wake-up strategy.
fn round_trips(out: &mut String, q: bool, work: &Path) -> Result<()> {
    say("round trips");
    let ticks = if q { 500 } else { 5000 };
    let s1 = fig2(ticks, &[])?;
    let _ = writeln!(out, "| round trip world → agent → world, N = 1 | p50 µs | p99 µs |\n|---|---:|---:|");
    let mut best_p50 = f64::INFINITY;
    let mut best_p99 = f64::INFINITY;
    for wake in [Wake::Block, Wake::Hybrid(std::time::Duration::from_micros(50)), Wake::Spin, Wake::Auto] {
        let (_, lat, _) = processes(&s1, wake, None, &work.join(format!("rt-{wake}").replace(':', "_")))?;
        best_p50 = best_p50.min(lat[2]);
        best_p99 = best_p99.min(lat[3]);
        let _ = writeln!(out, "| framework, `--wake {wake}` | {:.1} | {:.1} |", lat[2], lat[3]);
    }
    let bare_block = iox_fan_out(1, ticks, Wait::Block)?;
    let bare_spin = iox_fan_out(1, ticks, Wait::Spin)?;
    let uds = uds_fan_out(1, ticks)?;
    let us = |f: &baseline::FanOut, q: f64| f.tick_ns.value_at_quantile(q) as f64 / 1e3;
    let _ = writeln!(out, "| bare iceoryx2, events | {:.1} | {:.1} |", us(&bare_block, 0.5), us(&bare_block, 0.99));
    let _ = writeln!(out, "| bare iceoryx2, busy-polling | {:.1} | {:.1} |", us(&bare_spin, 0.5), us(&bare_spin, 0.99));
    let _ = writeln!(out, "| Unix stream socket | {:.1} | {:.1} |", us(&uds, 0.5), us(&uds, 0.99));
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

/// The report agent in Python and an interpreter that can run it, or why not.
fn python_agent(python: Option<&Path>) -> Result<(String, String), String> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/python/report_agent.py");
    if !script.exists() {
        return Err(format!("{} is not there (run from a checkout)", script.display()));
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/python-venv-2/bin/python");
    let py = match python {
        Some(p) => p.to_path_buf(),
        None if venv.exists() => venv,
        None => "python3".into(),
    };
    let ok = std::process::Command::new(&py).args(["-c", "import iceoryx2"]).output();
    match ok {
        Ok(o) if o.status.success() => Ok((py.display().to_string(), script.display().to_string())),
        Ok(_) => Err(format!("{} cannot import iceoryx2 (pip install iceoryx2==0.10.0, or --python)", py.display())),
        Err(e) => Err(format!("{}: {e}", py.display())),
    }
}

/// Median, min and max of the runs of one row.
fn median_spread(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0], v[v.len() - 1])
}

/// 4b. Agents in Python: the N = 1 round trip against the Rust agent's, and fig10 with 40
/// Python agents; three runs each (one with `--quick`), median and spread.
fn python_agents(out: &mut String, q: bool, work: &Path, python: Option<&Path>) -> Result<()> {
    say("Python agents");
    let (py, script) = match python_agent(python) {
        Ok(v) => v,
        Err(why) => {
            let _ = writeln!(out, "Python agent rows skipped: {why}.\n");
            return Ok(());
        }
    };
    let commands = vec![AgentCommand { ids: None, argv: vec![py, script] }];
    let runs = if q { 1 } else { 3 };
    let ticks = if q { 500 } else { 3000 };
    let s1 = fig2(ticks, &["measurement=truth"])?;
    let _ = writeln!(
        out,
        "| round trip, N = 1, {runs} runs of {ticks} ticks | Rust agent p50 / p99 µs | Python agent p50 / p99 µs | Python adds (p50, median) |\n|---|---:|---:|---:|"
    );
    let mut added_block = f64::NAN;
    for wake in [Wake::Block, Wake::Auto] {
        let (mut rust, mut pyt) = (Vec::new(), Vec::new());
        for r in 0..runs {
            let tag = format!("{wake}-{r}").replace(':', "_");
            let (_, a, _) = processes(&s1, wake, None, &work.join(format!("py-rust-{tag}")))?;
            let (_, b, _) = processes_with(&s1, wake, None, &work.join(format!("py-py-{tag}")), commands.clone())?;
            rust.push((a[2], a[3]));
            pyt.push((b[2], b[3]));
        }
        let mut adds: Vec<f64> = rust.iter().zip(&pyt).map(|(a, b)| b.0 - a.0).collect();
        let (add, lo, hi) = median_spread(&mut adds);
        if wake == Wake::Block {
            added_block = add;
        }
        let cell = |v: &[(f64, f64)]| v.iter().map(|(p, q)| format!("{p:.1} / {q:.1}")).collect::<Vec<_>>().join(", ");
        let _ = writeln!(out, "| `--wake {wake}` | {} | {} | {add:.1} µs ({lo:.1}…{hi:.1}) |", cell(&rust), cell(&pyt));
    }
    let _ = writeln!(
        out,
        "\nTarget: a Python agent adds ≤ 30 µs p50 (`block`: {added_block:.1} µs, {})\n",
        mark(added_block <= 30.0)
    );

    let s40 = {
        let mut s =
            builtin("fig10", Some("cooperation"), &["output.recording=false".into(), "output.figures=[]".into()])?
                .remove(0)
                .1;
        s.output.tracks = false;
        s
    };
    let _ = writeln!(
        out,
        "| fig10, N = 40, lockstep, {} ticks, {runs} runs | wall s (start + join + ticks), median (spread) | of which ticks s | ticks/s |\n|---|---:|---:|---:|",
        s40.ticks() + 1
    );
    let mut py_wall = f64::NAN;
    for (label, cmds) in [("40 Rust agents", Vec::new()), ("40 Python agents", commands.clone())] {
        let (mut wall, mut loop_s, mut tps) = (Vec::new(), Vec::new(), Vec::new());
        for r in 0..runs {
            let dir = work.join(format!("py40-{}-{r}", cmds.len()));
            let t = Instant::now();
            let (t_s, _, summary) = processes_with(&s40, Wake::Auto, None, &dir, cmds.clone())?;
            wall.push(t.elapsed().as_secs_f64());
            loop_s.push(summary.timing.wall_s);
            tps.push(t_s);
        }
        let (w, wlo, whi) = median_spread(&mut wall);
        let (l, _, _) = median_spread(&mut loop_s);
        let (t, _, _) = median_spread(&mut tps);
        if !cmds.is_empty() {
            py_wall = w;
        }
        let _ = writeln!(out, "| {label} | {w:.2} ({wlo:.2}…{whi:.2}) | {l:.2} | {t:.0} |");
    }
    let _ = writeln!(
        out,
        "\nTarget: fig10 with 40 Python agents in ≤ 5 s wall ({py_wall:.2} s, {})\n",
        mark(py_wall <= 5.0)
    );
    Ok(())
}

/// The CPU time the hypervisor took from this VM (the `steal` column of `/proc/stat`, s).
fn steal_s() -> f64 {
    std::fs::read_to_string("/proc/stat")
        .ok()
        .and_then(|s| s.lines().next()?.split_whitespace().nth(8)?.parse::<f64>().ok())
        .map(|jiffies| jiffies / 100.0)
        .unwrap_or(f64::NAN)
}

/// 5. Real time at N = 40: missed answers per speed-up, three runs each.
fn realtime(out: &mut String, q: bool, work: &Path) -> Result<()> {
    say("real time");
    let speeds: &[f64] = &[10.0, 25.0, 50.0, 100.0, 250.0, 500.0];
    let runs = if q { 1 } else { 3 };
    let _ = writeln!(
        out,
        "| real time, N = 40, speed-up | tick (ms) | ticks per run | missed answers, each run | miss rate | late | world overruns (max slip ms) | hypervisor steal |\n|---:|---:|---:|---|---:|---:|---|---:|"
    );
    // The largest speed-up up to which every run of every speed-up missed nothing.
    let (mut clean_to, mut dirty) = (None, false);
    for &speed in speeds {
        let period = 0.4 / speed;
        // About 4 s of wall time per run (1 s with --quick), at least 100 ticks.
        let ticks = ((if q { 1.0 } else { 4.0 }) / period).clamp(100.0, 2000.0) as u64;
        let (mut missed, mut late, mut overruns, mut max_slip) = (Vec::new(), 0u64, 0u64, 0.0f64);
        let (steal0, t0) = (steal_s(), Instant::now());
        for r in 0..runs {
            let (_, _, summary) =
                processes(&fig10(40, ticks, &[])?, Wake::Auto, Some(speed), &work.join(format!("rt{speed}-{r}")))?;
            let p = summary.processes.as_ref().context("processes")?;
            missed.push(p.agents.iter().map(|a| a.missed).sum::<u64>());
            late += p.agents.iter().map(|a| a.late).sum::<u64>();
            if let Some(rt) = &p.realtime {
                overruns += rt.overruns;
                max_slip = max_slip.max(rt.max_slip_ms);
            }
        }
        let steal = (steal_s() - steal0) / (t0.elapsed().as_secs_f64() * ipc::wake::cores() as f64);
        let total: u64 = missed.iter().sum();
        let rate = total as f64 / (runs as f64 * (ticks + 1) as f64 * 40.0);
        let each: Vec<String> = missed.iter().map(u64::to_string).collect();
        let _ = writeln!(
            out,
            "| {speed:.0}× | {:.1} | {} | {} | {:.4} % | {late} | {overruns} ({max_slip:.1}) | {:.1} % |",
            period * 1e3,
            ticks + 1,
            each.join(" / "),
            rate * 100.0,
            steal * 100.0
        );
        if total > 0 {
            dirty = true;
        } else if !dirty {
            clean_to = Some(speed);
        }
    }
    let clean_100 = clean_to.is_some_and(|c| c >= 100.0);
    let _ = writeln!(
        out,
        "\nMissed answers are agents that had not answered a tick when it ended; an overrun is a tick the world itself started more than half a period late (its schedule then shifts). Largest speed-up with zero missed in every run: {} (target: 0 missed up to 100× in every run: {})\n",
        clean_to.map(|b| format!("{b:.0}×")).unwrap_or_else(|| "none".into()),
        mark(clean_100)
    );
    Ok(())
}

/// 6. Start-up and memory, for the lean `mrv-agent` and for `swarm agent`: three runs of each
/// (one with `--quick`), interleaved so that both meet the same machine; median and spread.
fn startup(out: &mut String, q: bool, work: &Path) -> Result<()> {
    use runtime::launcher::AgentExe;
    let _ = writeln!(
        out,
        "| start-up, N agent processes | agent executable | all joined (s), median (min–max) | RSS per agent, mean / max (MiB) | PSS / private per agent, mean (MiB) |\n|---:|---|---:|---:|---:|"
    );
    let startups: &[usize] = if q { &[40] } else { &[256, 1024] };
    let runs = if q { 1 } else { 3 };
    let mut lean_seen = false;
    for &n in startups {
        // Per executable: start-up times, and the memory figures of every run's agents.
        let mut joined: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        let mut memory: [Vec<crate::output::summary::AgentProcess>; 2] = [Vec::new(), Vec::new()];
        let mut names = [String::new(), String::new()];
        for r in 0..runs {
            for (k, exe) in [AgentExe::Lean, AgentExe::Swarm].into_iter().enumerate() {
                say(&format!("start-up N = {n}, {exe:?}, run {}", r + 1));
                let dir = work.join(format!("s{n}-{exe:?}-{r}"));
                std::fs::create_dir_all(&dir)?;
                let mut opts = WorldOptions::spawned(None, Wake::Auto, true);
                opts.agent_exe = exe;
                let summary =
                    run_world(&fig10(n, 10, &[])?, None, "bench", &dir, &opts, &FaultPlan::default(), signals::flag())?;
                let p = summary.processes.context("processes")?;
                lean_seen |= p.agent_executable == runtime::launcher::LEAN_AGENT;
                joined[k].push(p.startup_s);
                memory[k].extend(p.agents);
                names[k] = p.agent_executable;
            }
        }
        for k in 0..2 {
            let (med, lo, hi) = median_spread(&mut joined[k]);
            let rss: Vec<f64> = memory[k].iter().filter_map(|a| a.rss_kib).map(|k| k as f64 / 1024.0).collect();
            let mean = rss.iter().sum::<f64>() / rss.len().max(1) as f64;
            let max = rss.iter().copied().fold(0.0, f64::max);
            let avg = |f: &dyn Fn(&crate::output::summary::AgentProcess) -> Option<u64>| {
                let v: Vec<f64> = memory[k].iter().filter_map(f).map(|k| k as f64 / 1024.0).collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            };
            let (pss, private) = (avg(&|a| a.pss_kib), avg(&|a| a.private_kib));
            // The targets are the lean executable's: ≤ 3 s for 1,024 agents, ≤ 4 MiB each.
            let (t_start, t_rss) = if n == 1024 && k == 0 {
                (format!(" (≤ 3 s: {})", mark(med <= 3.0)), format!(" (≤ 4 MiB: {})", mark(max <= 4.0)))
            } else {
                (String::new(), String::new())
            };
            let _ = writeln!(
                out,
                "| {n} | {} | {med:.2} ({lo:.2}–{hi:.2}){t_start} | {mean:.1} / {max:.1}{t_rss} | {pss:.1} / {private:.1} |",
                names[k]
            );
        }
    }
    if !lean_seen {
        let _ = writeln!(out, "\n(No `mrv-agent` of this build beside `swarm`: every row ran `swarm agent`.)");
    }
    let _ = writeln!(
        out,
        "\n`all joined` is the same figure a plain `swarm run` prints and writes to `summary.json` (`processes.startup_s`): from the first spawn to the last hello. The `mrv-agent` rows are what `swarm run` spawns; the `swarm agent` rows the whole executable, for comparison.\n"
    );
    Ok(())
}

/// 7. The agent ceiling: the largest N this machine's limits admit, and a run at it.
fn ceiling(out: &mut String, q: bool, work: &Path) -> Result<()> {
    let limits = runtime::limits::Limits::here();
    let max = limits.max_agents();
    let _ = writeln!(out, "| agent ceiling | N | set by |\n|---|---:|---|");
    let _ = writeln!(out, "| largest N this machine's limits admit | {} | {} |", max.n, max.bound_by);
    if q {
        let _ = writeln!(out, "\n(`--quick` does not run it.)\n");
        return Ok(());
    }
    say(&format!("ceiling: N = {}", max.n));
    let (tps, _, summary) = processes(&fig10(max.n, 5, &[])?, Wake::Auto, None, &work.join("ceiling"))?;
    let p = summary.processes.as_ref().context("processes")?;
    let _ = writeln!(
        out,
        "| largest N that ran here (fig10, 6 ticks) | {} | joined in {:.1} s, {tps:.1} ticks/s |\n",
        p.agents.len(),
        p.startup_s
    );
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
    use hosts::{Child, Hosts};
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
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let lat: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("latency.json"))?)?;
    let us = |q: &str| lat["overall"]["tick"][q].as_f64().unwrap_or(f64::NAN) / 1e3;
    Ok(Bridged {
        hosts: label,
        ticks_per_s: summary["timing"]["ticks_per_s"].as_f64().unwrap_or(f64::NAN),
        tick_p50_us: us("p50"),
        tick_p99_us: us("p99"),
    })
}
