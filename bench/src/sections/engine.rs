//! `swarm bench --only engine`: the in-process engine: agent-ticks/s at several N, the estimators', the safety filter's and `atan2`'s cost.

use std::fmt::Write as _;

use outputs::table::Table;

use anyhow::Result;

use super::super::{Bench, Section};
use super::super::{fig10, in_process, mark, median_spread, say};
use runner::scenario_source::builtin;

/// The in-process engine: agent-ticks/s at several N, the estimators', the safety filter's and `atan2`'s cost.
pub struct Engine;

impl Section for Engine {
    fn name(&self) -> &'static str {
        "engine"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        engine(&mut b.out, b.quick)
    }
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
    let mut t = Table::new("in-process engine").rights(["agent-ticks/s", "target"]);
    t.row([
        "fig10, N = 40, range + compass estimators, one thread".to_string(),
        format!("{:.2} M ({:.2}–{:.2})", p40 / 1e6, p40_lo / 1e6, p40_hi / 1e6),
        format!("≥ 3 M: {}", mark(p40 >= 3e6)),
    ]);
    t.row([
        "the same with `control.atan2 = \"libm\"`".to_string(),
        format!("{:.2} M ({:.2}–{:.2})", pl / 1e6, pl_lo / 1e6, pl_hi / 1e6),
        String::new(),
    ]);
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
        t.row([
            format!("N = 10,000, range + compass estimators, {threads} thread{}", if *threads == 1 { "" } else { "s" }),
            format!("{:.2} M ({:.0}× real time; {:.0}–{:.0}×)", med / 1e6, factor(med), factor(lo), factor(hi)),
            target,
        ]);
    }
    // Monte Carlo: what `swarm mc fig10 --variant cooperation --runs 1000` runs, on every core.
    let runs_mc: u32 = if q { 50 } else { 1000 };
    let conds = mc::conditions(&builtin("fig10", Some("cooperation"), &[])?, &[], &Default::default())?;
    let indices: Vec<u32> = (0..runs_mc).collect();
    let mut walls = Vec::new();
    for _ in 0..runs {
        let t = std::time::Instant::now();
        let samples = mc::run_all(
            &conds,
            &indices,
            conds[0].scenario.seed,
            cores,
            base::signals::flag(),
            &indicatif::ProgressBar::hidden(),
            &|s, _, _| mc::run_in_process(s),
        )?;
        walls.push(t.elapsed().as_secs_f64());
        anyhow::ensure!(samples.len() == runs_mc as usize, "Monte Carlo: {} of {runs_mc} runs", samples.len());
    }
    let (wall, lo, hi) = median_spread(&mut walls);
    let target = if q { String::new() } else { format!("≤ 7 s: {}", mark(wall <= 7.0)) };
    t.row([
        format!("{runs_mc} fig10 cooperation runs (`swarm mc`), {cores} threads"),
        format!("{wall:.1} s ({lo:.1}–{hi:.1})"),
        target,
    ]);
    let _ = writeln!(out, "{t}");
    atan2_rows(out, q);
    safety_rows(out, q)?;
    estimator_rows(out, q)
}

/// Rates of fig10 variants on one thread: each sample is `seeds` seeds back to back (one run
/// is too short to time on a shared machine), three samples of each variant interleaved
/// (one with `q`); per variant the median and spread of the agent-ticks/s.
pub(super) fn variant_rates(variants: &[(&str, &[&str])], seeds: u64, q: bool) -> Result<Vec<(f64, f64, f64)>> {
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
/// the first (the difference of the medians' time per agent tick); `floor` fills a last column.
pub(super) fn cost_rows(
    out: &mut String,
    mut t: Table,
    variants: &[(&str, &[&str])],
    spreads: &[(f64, f64, f64)],
    floor: Option<f64>,
) {
    let base = spreads[0].0;
    for (k, ((label, _), &(med, lo, hi))) in variants.iter().zip(spreads).enumerate() {
        let cost = if k == 0 { String::new() } else { format!("{:+.0} ns", (1.0 / med - 1.0 / base) * 1e9) };
        let mut cells = vec![label.to_string(), format!("{:.2} M ({:.2}–{:.2})", med / 1e6, lo / 1e6, hi / 1e6), cost];
        if let Some(f) = floor {
            cells.push(mark(med >= f).to_string());
        }
        t.row(cells);
    }
    let _ = writeln!(out, "{t}");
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
    let t = Table::new("estimator, fig10 cooperation, N = 40, range + compass, one thread")
        .rights(["agent-ticks/s", "cost per agent tick"])
        .left("floor 100 k/s");
    cost_rows(out, t, &variants, &spreads, Some(1e5));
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
    let t = Table::new("safety filter, fig10, N = 40, true states, one thread")
        .rights(["agent-ticks/s", "cost per agent tick"]);
    cost_rows(out, t, &variants, &spreads, None);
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
    let mut t = Table::new("potentials' `atan2` (`control.atan2`), batches of 8").rights(["ns per bearing", "target"]);
    t.row([
        "`batched` (`model/src/atan.rs`)".to_string(),
        format!("{b:.1} ({blo:.1}–{bhi:.1}); {:.2}× libm", l / b),
        String::new(),
    ]);
    t.row(["`libm`".to_string(), format!("{l:.1} ({llo:.1}–{lhi:.1})"), String::new()]);
    t.row([
        format!("largest difference from libm over {} random points", if q { "100,000" } else { "a million" }),
        format!("{worst:.1e} rad"),
        format!("≤ 1e-12: {}", mark(worst <= 1e-12)),
    ]);
    let _ = writeln!(out, "{t}");
}
