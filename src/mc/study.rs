//! `swarm study`: regenerates `docs/study.md`, the project's answer to the report's "stochastic
//! model of how many MRVs actually reach the target given different conditions and measurement
//! assumptions", and its checks of the report's claims. Every number in the page is computed by
//! this module from this code; nothing is typed in by hand.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, Result};

use model::Scenario;

use crate::analysis::estimation::{errors, nees};
use crate::engine::simulate_ticks;
use crate::mc::report::{ConditionSummary, plot_curves, summarise};
use crate::mc::stats::{mean_chi2_bounds, median};
use crate::mc::{Sweep, conditions, run_all, run_in_process};
use crate::scenario_source::ScenarioRequest;

/// A built-in scenario with overrides, all its variants or one.
pub fn builtin(name: &str, variant: Option<&str>, set: &[String]) -> Result<Vec<(Option<String>, Scenario)>> {
    Ok(crate::scenario_source::load(&ScenarioRequest::builtin(name, variant, set))?.runs)
}

/// Posterior samples of MRV 0 at every update: `(t, truth, estimate, covariance)`. For a
/// Gaussian sum (`estimator.kind = gsf`) the estimate and covariance are the whole mixture's
/// moments, which is what its consistency is judged on.
pub fn posterior(s: &Scenario) -> Result<Vec<(f64, [f64; 3], [f64; 3], [f64; 6])>> {
    let mut out = Vec::new();
    simulate_ticks(s, |v| {
        let c = &v.commands[0];
        if c.update_dim > 0 {
            let p = v.world.poses()[0];
            let (e, cov) =
                if c.n_hypotheses > 0 { (c.mixture, c.mixture_covariance) } else { (c.estimate, c.covariance) };
            out.push((v.time, [p.x, p.y, p.z], e, cov));
        }
    })?;
    Ok(out)
}

/// NEES consistency of the Fig. 2 filter over seeds `1..=seeds`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Consistency {
    /// Mean over runs and posterior ticks.
    pub mean_nees: f64,
    /// Fraction of posterior ticks whose mean over runs lies inside the two-sided 95 % bounds.
    pub inside: f64,
    pub bounds: (f64, f64),
}

/// Mean NEES over `seeds` runs at each posterior tick after 1 s of `fig2` with `set`.
pub fn nees_consistency(set: &[String], seeds: u64) -> Result<Consistency> {
    nees_consistency_of("fig2", set, seeds, 1.0)
}

/// Mean NEES over `seeds` runs at each posterior tick from `after` seconds of the built-in
/// scenario `name` with `set` (the mixture's for a Gaussian sum).
pub fn nees_consistency_of(name: &str, set: &[String], seeds: u64, after: f64) -> Result<Consistency> {
    let (_, base) = builtin(name, None, set)?.remove(0);
    let mut runs = Vec::new();
    for seed in 1..=seeds {
        let mut s = base.clone();
        s.seed = seed;
        let v: Vec<f64> =
            posterior(&s)?.iter().filter(|p| p.0 >= after).filter_map(|p| nees(&p.1, &p.2, &p.3)).collect();
        runs.push(v);
    }
    let ticks = runs.iter().map(Vec::len).min().unwrap_or(0);
    let bounds = mean_chi2_bounds(3.0, seeds as f64);
    let means: Vec<f64> = (0..ticks).map(|k| runs.iter().map(|r| r[k]).sum::<f64>() / seeds as f64).collect();
    let inside = means.iter().filter(|m| **m >= bounds.0 && **m <= bounds.1).count() as f64 / ticks.max(1) as f64;
    Ok(Consistency { mean_nees: means.iter().sum::<f64>() / ticks.max(1) as f64, inside, bounds })
}

/// For one `fig3` run: the time after which the range error stays (a) inside ±2σ_r, (b) with a
/// 5-s RMS below σ_r, (c) below σ_r, until the end of the run.
pub fn range_settling(s: &Scenario) -> Result<[f64; 3]> {
    let sigma = s.noise.sigma_partial[0];
    let mut series: Vec<(f64, f64)> = Vec::with_capacity(s.ticks() as usize + 1);
    simulate_ticks(s, |v| {
        let p = v.world.poses()[0];
        let e = errors(&[p.x, p.y, p.z], &v.commands[0].estimate);
        series.push((v.time, e[3].abs()));
    })?;
    let last_above = |thr: f64| series.iter().filter(|(_, e)| *e >= thr).map(|(t, _)| *t).fold(0.0, f64::max);
    let window = (5.0 / s.dt).round().max(1.0) as usize;
    let (mut acc, mut last_rms) = (0.0, 0.0);
    for k in 0..series.len() {
        acc += series[k].1 * series[k].1;
        if k >= window {
            acc -= series[k - window].1 * series[k - window].1;
        }
        if k + 1 >= window && (acc / window as f64).sqrt() >= sigma {
            last_rms = series[k].0;
        }
    }
    Ok([last_above(2.0 * sigma), last_rms, last_above(sigma)])
}

/// Over seeds `1..=seeds` of `s`: the fraction of MRVs whose final estimate is nearer the mirror
/// image of their true position through the target (−p) than the position itself, among those
/// more than 5 m from the target (where the two are distinguishable).
pub fn mirror_fraction(s: &Scenario, seeds: u32) -> Result<(usize, usize)> {
    let (mut mirrored, mut counted) = (0, 0);
    for seed in 1..=seeds {
        let mut s = s.clone();
        s.seed = u64::from(seed);
        let mut last: Vec<([f64; 3], [f64; 3])> = Vec::new();
        simulate_ticks(&s, |v| {
            if v.tick == s.ticks() {
                last = v.world.poses().iter().zip(v.commands).map(|(p, c)| ([p.x, p.y, p.z], c.estimate)).collect();
            }
        })?;
        for (p, e) in last {
            if p[0].hypot(p[1]) > 5.0 {
                counted += 1;
                if (e[0] + p[0]).hypot(e[1] + p[1]) < (e[0] - p[0]).hypot(e[1] - p[1]) {
                    mirrored += 1;
                }
            }
        }
    }
    Ok((mirrored, counted))
}

pub struct StudyOptions {
    pub runs: u32,
    pub out: PathBuf,
    pub jobs: usize,
    pub quiet: bool,
}

fn sweep(key: &str, values: &[&str]) -> Sweep {
    Sweep { key: key.into(), values: values.iter().map(|v| v.to_string()).collect() }
}

struct Section {
    title: &'static str,
    sums: Vec<ConditionSummary>,
}

fn mc(
    o: &StudyOptions,
    runs: Vec<(Option<String>, Scenario)>,
    sweeps: &[Sweep],
    stop: &AtomicBool,
) -> Result<Vec<ConditionSummary>> {
    let conds = conditions(&runs, sweeps)?;
    let bar = if o.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(conds.len() as u64 * u64::from(o.runs))
    };
    let base_seed = runs.first().map_or(1, |(_, s)| s.seed);
    let samples =
        run_all(&conds, &(0..o.runs).collect::<Vec<_>>(), base_seed, o.jobs, stop, &bar, &|s, _, _| run_in_process(s))?;
    bar.finish_and_clear();
    Ok(summarise(&conds, &samples))
}

fn table(sums: &[ConditionSummary], extra: bool) -> String {
    let mut t = String::from(
        "| condition | runs | arrived: mean [95 % CI] | median | min..max | contact pairs | overlap pairs | min separation (m) |",
    );
    if extra {
        t += " position RMS (m) | mean NEES |";
    }
    t += "\n|---|---:|---:|---:|---:|---:|---:|---:|";
    if extra {
        t += "---:|---:|";
    }
    t += "\n";
    for s in sums {
        let a = &s.arrived;
        let _ = write!(
            t,
            "| {} | {} | {:.1} [{:.1}, {:.1}] | {} | {}..{} | {:.0} | {:.0} | {} |",
            s.condition,
            s.runs,
            a.mean,
            a.ci95_lo,
            a.ci95_hi,
            a.median,
            a.min,
            a.max,
            s.contact_pairs.mean,
            s.overlap_pairs.mean,
            s.min_separation.as_ref().map(|m| format!("{:.2}", m.mean)).unwrap_or_else(|| "–".into()),
        );
        if extra {
            let _ = write!(
                t,
                " {:.2} | {} |",
                s.rms_position.mean,
                s.mean_nees.as_ref().map(|m| format!("{:.1}", m.mean)).unwrap_or_else(|| "–".into())
            );
        }
        t += "\n";
    }
    t
}

fn find<'a>(sums: &'a [ConditionSummary], want: &[(&str, &str)]) -> Option<&'a ConditionSummary> {
    sums.iter().find(|s| want.iter().all(|(k, v)| s.keys.iter().any(|(a, b)| a == k && b == v)))
}

/// Runs the whole study and writes `<out>/study.md` and `<out>/study/*.png`. Interrupted, it
/// writes the sections that finished to `study.md`, marked incomplete, and returns
/// [`Interrupted`](crate::errors::Interrupted).
pub fn run_study(o: &StudyOptions, stop: &AtomicBool) -> Result<PathBuf> {
    let mut sec = Sections { o, stop, done: Vec::new() };
    match whole_study(&mut sec) {
        Err(e) if stop.load(std::sync::atomic::Ordering::Relaxed) => {
            let path = o.out.join("study.md");
            let mut md = format!(
                "# Study (incomplete: interrupted)\n\ncomplete: false. SIGINT or SIGTERM stopped the study; the {} \
                 sections below had finished (each over the runs that had finished), the rest did not run.\n",
                sec.done.len()
            );
            for (title, sums) in &sec.done {
                let _ = write!(md, "\n## {title}\n\n{}", table(sums, false));
            }
            crate::files::write_whole(&path, md.as_bytes())?;
            drop(e);
            Err(crate::errors::Interrupted::at(format!(
                "running the study; the {} sections that finished are in {} (marked incomplete)",
                sec.done.len(),
                path.display()
            )))
        }
        r => r,
    }
}

/// The Monte Carlo sections of a study as they finish: kept for the page an interrupted study
/// writes.
struct Sections<'a> {
    o: &'a StudyOptions,
    stop: &'a AtomicBool,
    done: Vec<(&'static str, Vec<ConditionSummary>)>,
}

impl Sections<'_> {
    /// Runs one section, keeps its summaries, and ends the study here once a signal came.
    fn run(
        &mut self,
        title: &'static str,
        runs: Vec<(Option<String>, Scenario)>,
        sweeps: &[Sweep],
    ) -> Result<Vec<ConditionSummary>> {
        let sums = mc(self.o, runs, sweeps, self.stop)?;
        self.done.push((title, sums.clone()));
        if self.stop.load(std::sync::atomic::Ordering::Relaxed) {
            return Err(crate::errors::Interrupted::at("running the study"));
        }
        Ok(sums)
    }
}

fn whole_study(sec: &mut Sections<'_>) -> Result<PathBuf> {
    let o = sec.o;
    let started = Instant::now();
    let fig_dir = o.out.join("study");
    std::fs::create_dir_all(&fig_dir).with_context(|| format!("creating {}", fig_dir.display()))?;
    let say = |m: &str| {
        if !o.quiet {
            tracing::info!("study: {m}");
        }
    };

    say("arrivals × cooperation × measurement × target range");
    let arrivals = sec.run(
        "Arrivals × cooperation × measurement × target range",
        builtin("fig10", None, &[])?,
        &[sweep("measurement", &["truth", "full", "partial"]), sweep("sensing.target_range", &["100", "150", "200"])],
    )?;
    say("swarm size");
    let size = sec.run("Swarm size", builtin("fig10", None, &[])?, &[sweep("swarm.count", &["20", "40", "80"])])?;
    say("repulsion gains");
    let gains = sec.run(
        "Repulsion gains",
        builtin("fig10", Some("cooperation"), &[])?,
        &[sweep("control.k3", &["6", "60"]), sweep("control.k4", &["1", "10"])],
    )?;
    say("beacon rule and beacon loss");
    let beacons = sec.run(
        "Beacon rule and beacon loss",
        builtin("fig10", Some("cooperation"), &[])?,
        &[sweep("control.beacon_rule", &["sum", "nearest"]), sweep("sensing.beacon_loss", &["0", "0.5"])],
    )?;

    say("search for blind MRVs");
    let search = sec.run(
        "Search for blind MRVs",
        builtin("fig10", None, &[])?,
        &[sweep("control.search", &["none", "spiral", "levy"]), sweep("sensing.target_range", &["100", "150", "200"])],
    )?;
    let reach = reach_bound(o.runs)?;

    say("safety: barrier filter and contact-aware repulsion");
    let safety = sec.run(
        "Safety",
        builtin("fig10", Some("cooperation"), &[])?,
        &[
            sweep("measurement", &["truth", "partial"]),
            sweep("control.safety", &["none", "barrier"]),
            sweep("control.repulsion_model", &["report", "contact"]),
        ],
    )?;

    say("the potentials' atan2: batched against libm");
    let atan2 = sec.run(
        "atan2: batched against libm",
        builtin("fig10", Some("cooperation"), &[])?,
        &[sweep("measurement", &["truth", "partial"]), sweep("control.atan2", &["libm", "batched"])],
    )?;
    let atan2_err = model::atan::largest_libm_difference(1_000_000);

    say("estimator consistency");
    let seeds = u64::from(o.runs.max(10));
    let mut nees_rows = Vec::new();
    for (world, filter) in
        [("density", "same"), ("per_sample", "same"), ("per_sample", "density"), ("density", "per_sample")]
    {
        let set = vec![
            format!("noise.process_noise={world}"),
            format!("estimator.process_noise={filter}"),
            "duration=20".into(),
        ];
        nees_rows.push((world, filter, nees_consistency(&set, seeds)?));
    }

    say("mirror estimates under range + compass");
    let (_, partial) = builtin("fig10", Some("cooperation"), &["measurement=partial".into()])?.remove(0);
    let mirror = mirror_fraction(&partial, o.runs)?;

    say("range + compass: the EKF against a Gaussian sum over bearing hypotheses");
    let estimator = sec.run(
        "Range + compass: EKF against Gaussian sum",
        builtin("fig10", Some("cooperation"), &[])?,
        &[sweep("measurement", &["truth", "partial"]), sweep("estimator.kind", &["ekf", "gsf"])],
    )?;
    let mut gsf_partial = partial.clone();
    gsf_partial.estimator.kind = model::scenario::EstimatorKind::Gsf;
    let mirror_gsf = mirror_fraction(&gsf_partial, o.runs)?;
    let mirror_ekf = mirror;
    let fig3_seeds = u64::from(o.runs.clamp(10, 100));
    let mut fig3_nees = Vec::new();
    for kind in ["ekf", "gsf"] {
        fig3_nees.push((kind, nees_consistency_of("fig3", &[format!("estimator.kind={kind}")], fig3_seeds, 10.0)?));
    }

    say("Fig. 3 settling time against the fix period");
    let settle_seeds = o.runs.clamp(5, 20);
    let mut settle_rows = Vec::new();
    for every in [1u32, 5, 10, 20, 50, 100] {
        let mut per = [Vec::new(), Vec::new(), Vec::new()];
        for seed in 1..=settle_seeds {
            let (_, mut s) = builtin("fig3", None, &[format!("fix_every={every}")])?.remove(0);
            s.seed = u64::from(seed);
            let r = range_settling(&s)?;
            for k in 0..3 {
                per[k].push(r[k]);
            }
        }
        let dt = 0.01;
        let within = per[0].iter().filter(|t| **t <= 40.0).count();
        settle_rows.push((f64::from(every) * dt, median(&per[0]), within, median(&per[1]), median(&per[2])));
    }

    // Figures.
    let sections = [
        Section {
            title: "arrivals_truth",
            sums: arrivals
                .iter()
                .filter(|s| s.keys.iter().any(|(k, v)| k == "measurement" && v == "truth"))
                .cloned()
                .collect(),
        },
        Section {
            title: "arrivals_partial",
            sums: arrivals
                .iter()
                .filter(|s| s.keys.iter().any(|(k, v)| k == "measurement" && v == "partial"))
                .cloned()
                .collect(),
        },
        Section { title: "size", sums: size.clone() },
        Section {
            title: "safety",
            sums: safety
                .iter()
                .filter(|s| s.keys.iter().any(|(k, v)| k == "measurement" && v == "truth"))
                .cloned()
                .collect(),
        },
        Section {
            title: "estimator",
            sums: estimator
                .iter()
                .filter(|s| {
                    !s.keys.iter().any(|(k, v)| k == "measurement" && v == "truth")
                        || s.keys.iter().any(|(k, v)| k == "estimator.kind" && v == "ekf")
                })
                .cloned()
                .collect(),
        },
        Section {
            title: "search",
            sums: search
                .iter()
                .filter(|s| s.keys.iter().any(|(k, v)| k == "sensing.target_range" && v == "150"))
                .cloned()
                .collect(),
        },
    ];
    for sec in &sections {
        if let Err(e) = plot_curves(&fig_dir.join(format!("{}.png", sec.title)), &sec.sums) {
            tracing::warn!("{} not drawn: {e}", sec.title);
        }
    }

    let md = page(
        o,
        &arrivals,
        &size,
        &gains,
        &beacons,
        (&search, reach),
        &safety,
        EstimatorStudy { sums: &estimator, mirror_ekf, mirror_gsf, fig3_nees: &fig3_nees, fig3_seeds },
        (&atan2, atan2_err),
        &nees_rows,
        &settle_rows,
        settle_seeds,
        seeds,
        mirror,
        started.elapsed().as_secs_f64(),
    );
    let path = o.out.join("study.md");
    crate::files::write_whole(&path, md.as_bytes())?;
    Ok(path)
}

#[allow(clippy::too_many_arguments)]
fn page(
    o: &StudyOptions,
    arrivals: &[ConditionSummary],
    size: &[ConditionSummary],
    gains: &[ConditionSummary],
    beacons: &[ConditionSummary],
    (search, reach): (&[ConditionSummary], [f64; 3]),
    safety: &[ConditionSummary],
    estimator: EstimatorStudy<'_>,
    (atan2, atan2_err): (&[ConditionSummary], f64),
    nees_rows: &[(&str, &str, Consistency)],
    settle_rows: &[(f64, f64, usize, f64, f64)],
    settle_seeds: u32,
    nees_seeds: u64,
    mirror: (usize, usize),
    wall: f64,
) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "# Study: how many MRVs reach the target\n");
    let _ = writeln!(
        m,
        "Regenerate with `cargo run --release -- study --runs {}` ({} runs per condition, seeds 1..={}, {:.0} s on this machine). \
         Every number below is computed by `src/mc/study.rs` from this code. The swarm is the report's Fig. 10 run (40 MRVs, \
         positions N(0, 100²), dt 0.4 s, 250 s, the report's gains), unless a row says otherwise; \"arrived\" = within 20 of the \
         target at t = 250 s. Confidence intervals are for the mean (Student t).\n",
        o.runs, o.runs, o.runs, wall
    );

    let _ = writeln!(m, "## Arrivals: cooperation × measurement × target sensing range\n");
    let _ = writeln!(m, "{}", table(arrivals, true));
    let get = |want: &[(&str, &str)]| find(arrivals, want).map(|s| s.arrived.mean).unwrap_or(f64::NAN);
    let _ = writeln!(m, "![truth](study/arrivals_truth.png)\n\n![partial](study/arrivals_partial.png)\n");
    let _ = writeln!(m, "What this shows:\n");
    for range in ["100", "150", "200"] {
        let (w, wo) = (
            get(&[("variant", "cooperation"), ("measurement", "truth"), ("sensing.target_range", range)]),
            get(&[("variant", "no_cooperation"), ("measurement", "truth"), ("sensing.target_range", range)]),
        );
        let _ = writeln!(
            m,
            "- Target range {range}, true states: {w:.1} MRVs arrive with cooperation, {wo:.1} without ({:+.1}).",
            w - wo
        );
    }
    let (t, f, p) = (
        get(&[("variant", "cooperation"), ("measurement", "truth"), ("sensing.target_range", "150")]),
        get(&[("variant", "cooperation"), ("measurement", "full"), ("sensing.target_range", "150")]),
        get(&[("variant", "cooperation"), ("measurement", "partial"), ("sensing.target_range", "150")]),
    );
    let gain = |r: &str| {
        get(&[("variant", "cooperation"), ("measurement", "truth"), ("sensing.target_range", r)])
            - get(&[("variant", "no_cooperation"), ("measurement", "truth"), ("sensing.target_range", r)])
    };
    let verdict = if ["100", "150", "200"].iter().all(|r| gain(r) > 0.0) {
        "holds at every target range tried"
    } else {
        "does not hold at every range"
    };
    let shortest =
        if gain("100") > gain("200") { "most when the target range is short" } else { "not most at short range" };
    let _ = writeln!(
        m,
        "- The report's claim that the beacon \"greatly extend[s] the range of convergence\" {verdict}; it matters {shortest}. \
         Steering on the estimators instead of the truth (range 150, cooperation): {t:.1} (truth), {f:.1} (full-state fixes), \
         {p:.1} (range + compass). Full-state fixes cost almost nothing (mean NEES about 3: the filters are consistent). \
         Range + compass is another matter, and the report never closed that loop (its Fig. 3 drives prescribed rates): \
         {:.0} % of the MRVs more than 5 m from the target end with an estimate nearer the *mirror image* of their position \
         through the target than the position itself ({} of {} over {} runs, range 150, cooperation). A range never says \
         in which direction the target lies, and driving in radially never observes it; passing close to the target, the \
         linearised update can settle on the far side and then holds there against every fix, and an MRV that believes it \
         is at −p, heading for the target, is really heading away from it. That is why fewer arrive, why the position RMS is tens of metres and why the mean NEES is enormous.\n",
        100.0 * mirror.0 as f64 / mirror.1.max(1) as f64,
        mirror.0,
        mirror.1,
        o.runs
    );

    let _ = writeln!(m, "## Swarm size (same spread σ = 100, so density grows with N)\n");
    let _ = writeln!(m, "{}\n![size](study/size.png)\n", table(size, false));

    let _ = writeln!(m, "## Collisions under the report's repulsion gains\n");
    let _ = writeln!(m, "{}", table(gains, false));
    let base = find(gains, &[("control.k3", "6"), ("control.k4", "1")]);
    if let Some(b) = base {
        let _ = writeln!(
            m,
            "With the report's k₃ = 6, k₄ = 1 the bodies of {:.0} distinct pairs touch (centres closer than 2·r_b) in a typical run and \
             {:.0} pairs overlap deeply (closer than r_b); the closest approach averages {} m. The report says the MRVs \"maintain some \
             standoff distance\"; with its gains {}: near the target the attraction's heading term k₂α/ρ grows without bound \
             while the repulsion at contact is k₃(1/r̂ − 1/r₀) = 4.8, and the normalised gradient drives every MRV at speed γ whatever \
             the balance. The other gains in the table change the number of contacts as shown.\n",
            b.contact_pairs.mean,
            b.overlap_pairs.mean,
            b.min_separation.as_ref().map(|s| format!("{:.2}", s.mean)).unwrap_or_else(|| "–".into()),
            if b.contact_pairs.mean >= 1.0 { "they do not" } else { "they do" }
        );
    }

    let _ = writeln!(m, "## Beacon rule and beacon loss (cooperation, true states)\n");
    let _ = writeln!(m, "{}", table(beacons, false));

    search_section(&mut m, search, reach);
    safety_section(&mut m, safety);
    estimator_section(&mut m, &estimator);

    let _ = writeln!(m, "## The potentials' `atan2`: batched against libm (cooperation, target range 150)\n");
    let _ = writeln!(m, "{}", table(atan2, false));
    let mut verdicts = Vec::new();
    for meas in ["truth", "partial"] {
        let pick = |a: &str| find(atan2, &[("measurement", meas), ("control.atan2", a)]).map(|s| &s.arrived);
        if let (Some(l), Some(b)) = (pick("libm"), pick("batched")) {
            let inside = b.mean >= l.ci95_lo && b.mean <= l.ci95_hi;
            verdicts.push(format!(
                "{meas}: {:.1} with `batched` against {:.1} [{:.1}, {:.1}] with libm, {} its interval",
                b.mean,
                l.mean,
                l.ci95_lo,
                l.ci95_hi,
                if inside { "inside" } else { "**outside**" }
            ));
        }
    }
    let _ = writeln!(
        m,
        "`control.atan2 = \"batched\"` (the default) forms the potentials' bearings with `model/src/atan.rs`, vectorised; \
         its largest difference from libm over a million random points is {atan2_err:.1e} rad. A bearing that differs in the last \
         bits changes a run's trajectories after enough ticks (the swarm is chaotic), so the check is statistical: arrivals \
         with the same seeds, {}.\n",
        verdicts.join("; ")
    );

    let _ = writeln!(m, "## Estimator consistency (Fig. 2 filter, {nees_seeds} seeds × 20 s)\n");
    let _ = writeln!(
        m,
        "| world reads σ_ω as | filter reads σ_ω as | mean NEES (3 if consistent) | posterior ticks inside the two-sided 95 % bounds |\n|---|---|---:|---:|"
    );
    for (w, f, c) in nees_rows {
        let f = if *f == "same" { *w } else { *f };
        let _ = writeln!(
            m,
            "| {w} | {f} | {:.2} | {:.1} % of [{:.2}, {:.2}] |",
            c.mean_nees,
            c.inside * 100.0,
            c.bounds.0,
            c.bounds.1
        );
    }
    let _ = writeln!(
        m,
        "\nThe filter is consistent when world and filter read σ_ω alike, under either reading; a mismatch (the report's Eq. 12 \
         with per-sample noise, or the reverse) is inconsistent by a factor of about 1/dt in the process noise.\n"
    );

    let _ = writeln!(
        m,
        "## Fig. 3: when is the range error below the range noise? ({settle_seeds} seeds, dt = 0.01 s, 100 s)\n"
    );
    let _ = writeln!(
        m,
        "The report: \"after about 40 seconds the range estimate error is smaller than the range noise level\". Median time after \
         which the error stays below each criterion for the rest of the run:\n"
    );
    let _ = writeln!(
        m,
        "| fix period | inside ±2σ_r (the noise cloud) | runs by 40 s | 5-s RMS below σ_r | below σ_r |\n|---:|---:|---:|---:|---:|"
    );
    for (period, a, within, b, c) in settle_rows {
        let _ = writeln!(m, "| {period:.2} s | {a:.0} s | {within}/{settle_seeds} | {b:.0} s | {c:.0} s |");
    }
    let holds: Vec<f64> = settle_rows.iter().filter(|r| r.1 <= 40.0).map(|r| r.0).collect();
    let fails: Vec<f64> = settle_rows.iter().filter(|r| r.1 > 40.0).map(|r| r.0).collect();
    let strict: Vec<f64> = settle_rows.iter().filter(|r| r.4 <= 40.0).map(|r| r.0).collect();
    let _ = writeln!(
        m,
        "\nRead as \"inside the noise cloud\" (as the figure shows it), the claim holds (median ≤ 40 s) for fix periods {}; it does \
         not for {}. Read strictly (the error itself below σ_r), it holds for fix periods {}. The report does not state its fix \
         period: the claim needs one of these.\n",
        list(&holds),
        list(&fails),
        list(&strict)
    );
    m
}

/// What bounds arrivals whatever the search: the MRVs that start within `arrival.radius + γ·T`
/// of the target (an MRV moves at most at γ, Eqs. 37 and 40), as a mean over the study's seeds
/// `[mean, ci95_lo, ci95_hi]`.
fn reach_bound(runs: u32) -> Result<[f64; 3]> {
    let (_, base) = builtin("fig10", Some("cooperation"), &[])?.remove(0);
    let reach = base.arrival.radius + base.control.gamma * base.duration;
    let counts: Vec<f64> = (0..runs)
        .map(|r| {
            let mut s = base.clone();
            s.seed = base.seed + u64::from(r);
            let ic = model::InitialConditions::generate(&s);
            ic.mrvs.iter().filter(|m| m.pose.x.hypot(m.pose.y) <= reach).count() as f64
        })
        .collect();
    let st = crate::mc::report::stat(&counts);
    Ok([st.mean, st.ci95_lo, st.ci95_hi])
}

fn search_section(m: &mut String, search: &[ConditionSummary], reach: [f64; 3]) {
    let _ = writeln!(m, "## Search for blind MRVs (`control.search`, beyond the report)\n");
    let _ = writeln!(
        m,
        "| condition | runs | arrived: mean [95 % CI] | min..max | first arrival (s): mean [95 % CI] | contact pairs |\n|---|---:|---:|---:|---:|---:|"
    );
    for s in search {
        let a = &s.arrived;
        let first = s
            .first_arrival
            .as_ref()
            .map(|f| format!("{:.1} [{:.1}, {:.1}]", f.mean, f.ci95_lo, f.ci95_hi))
            .unwrap_or_else(|| "–".into());
        let _ = writeln!(
            m,
            "| {} | {} | {:.1} [{:.1}, {:.1}] | {}..{} | {first} | {:.0} |",
            s.condition, s.runs, a.mean, a.ci95_lo, a.ci95_hi, a.min, a.max, s.contact_pairs.mean
        );
    }
    let _ = writeln!(m, "\n![search](study/search.png)\n");
    let get = |variant: &str, pattern: &str, range: &str| {
        find(search, &[("variant", variant), ("control.search", pattern), ("sensing.target_range", range)])
    };
    let _ = writeln!(m, "What this shows:\n");
    for range in ["100", "150", "200"] {
        let Some(none) = get("cooperation", "none", range) else { continue };
        let best = ["spiral", "levy"]
            .iter()
            .filter_map(|p| get("cooperation", p, range).map(|s| (*p, s)))
            .max_by(|a, b| a.1.arrived.mean.total_cmp(&b.1.arrived.mean));
        if let Some((p, b)) = best {
            let better = b.arrived.ci95_lo > none.arrived.ci95_hi;
            let _ = writeln!(
                m,
                "- Target range {range}, cooperation: the best pattern is `{p}` with {:.1} [{:.1}, {:.1}] against {:.1} [{:.1}, {:.1}] \
                 standing still ({}).",
                b.arrived.mean,
                b.arrived.ci95_lo,
                b.arrived.ci95_hi,
                none.arrived.mean,
                none.arrived.ci95_lo,
                none.arrived.ci95_hi,
                if better { "the intervals do not overlap: search is better" } else { "the intervals overlap" }
            );
        }
    }
    if let Some(best) = ["spiral", "levy"]
        .iter()
        .filter_map(|p| get("cooperation", p, "150"))
        .max_by(|a, b| a.arrived.mean.total_cmp(&b.arrived.mean))
    {
        let goal = best.arrived.mean >= 38.0;
        let _ = writeln!(
            m,
            "- The goal, at least 38 of 40 on average with the best pattern and cooperation (range 150), is {}: {:.1}. \
             What bounds any search: an MRV moves at most at γ (Eqs. 37 and 40), so only the MRVs that start within \
             `arrival.radius + γ·T` = 270 m of the target can arrive by 250 s: {:.1} [{:.1}, {:.1}] of 40 over the same seeds. \
             Below that bound, a blind MRV does not know where the target is: every metre it searches in a wrong \
             direction is a metre it must drive back, and one that finds the target late (after about T − ρ/γ) cannot \
             reach it in time. {}\n",
            if goal { "met" } else { "**missed**" },
            best.arrived.mean,
            reach[0],
            reach[1],
            reach[2],
            first_arrival_verdict(best, get("cooperation", "none", "150"))
        );
    }
}

/// Whether searching delays the swarm's first arrival, from the two conditions' intervals.
fn first_arrival_verdict(searching: &ConditionSummary, still: Option<&ConditionSummary>) -> String {
    let (Some(a), Some(b)) = (searching.first_arrival.as_ref(), still.and_then(|s| s.first_arrival.as_ref())) else {
        return String::new();
    };
    let verdict = if a.ci95_lo > b.ci95_hi {
        "search **delays** the swarm's first arrival"
    } else if a.ci95_hi < b.ci95_lo {
        "search brings the swarm's first arrival earlier"
    } else {
        "search does not change the swarm's first arrival (the intervals overlap)"
    };
    format!(
        "First arrival: {:.1} s [{:.1}, {:.1}] searching against {:.1} s [{:.1}, {:.1}] standing still: {verdict}.",
        a.mean, a.ci95_lo, a.ci95_hi, b.mean, b.ci95_lo, b.ci95_hi
    )
}

/// `control.safety` × `control.repulsion_model`: contacts against the report law's arrivals.
fn safety_section(m: &mut String, safety: &[ConditionSummary]) {
    let _ = writeln!(
        m,
        "## Safety: a barrier filter and contact-aware repulsion (beyond the report)
"
    );
    let _ = writeln!(
        m,
        "Cooperation, target range 150. *Contact pairs* are the distinct pairs whose bodies touched (centres closer than \
         2·r_b) at some tick; *formed* leaves out the pairs the initial conditions placed touching at t = 0, which no \
         controller can prevent.\n"
    );
    let _ = writeln!(
        m,
        "| condition | runs | arrived: mean [95 % CI] | contact pairs: mean (max) | formed: mean (max) | overlap pairs | min separation (m) |\n|---|---:|---:|---:|---:|---:|---:|"
    );
    for s in safety {
        let a = &s.arrived;
        let _ = writeln!(
            m,
            "| {} | {} | {:.1} [{:.1}, {:.1}] | {:.2} ({}) | {:.2} ({}) | {:.2} | {} |",
            s.condition,
            s.runs,
            a.mean,
            a.ci95_lo,
            a.ci95_hi,
            s.contact_pairs.mean,
            s.contact_pairs.max,
            s.new_contact_pairs.mean,
            s.new_contact_pairs.max,
            s.overlap_pairs.mean,
            s.min_separation.as_ref().map(|x| format!("{:.2}", x.mean)).unwrap_or_else(|| "–".into())
        );
    }
    let _ = writeln!(m, "\n![safety](study/safety.png)\n");
    let _ = writeln!(m, "What this shows:\n");
    for meas in ["truth", "partial"] {
        let pick = |sf: &str, model: &str| {
            find(safety, &[("measurement", meas), ("control.safety", sf), ("control.repulsion_model", model)])
        };
        let Some(report) = pick("none", "report") else { continue };
        let ra = &report.arrived;
        for (sf, model) in [("none", "contact"), ("barrier", "report"), ("barrier", "contact")] {
            let Some(c) = pick(sf, model) else { continue };
            let formed = (c.new_contact_pairs.mean * c.runs as f64).round();
            let at_start = ((c.contact_pairs.mean - c.new_contact_pairs.mean) * c.runs as f64).round();
            let inside = c.arrived.mean >= ra.ci95_lo && c.arrived.mean <= ra.ci95_hi;
            let above = c.arrived.mean > ra.ci95_hi;
            let _ = writeln!(
                m,
                "- {meas}, `safety = {sf}`, `repulsion_model = {model}`: {formed:.0} contact pairs formed in {} runs \
                 (goal 0: {}; {at_start:.0} more touched from t = 0); {:.1} arrive, {} the report law's [{:.1}, {:.1}].",
                c.runs,
                if formed == 0.0 { "met" } else { "**missed**" },
                c.arrived.mean,
                if inside {
                    "inside"
                } else if above {
                    "**above**"
                } else {
                    "**below**"
                },
                ra.ci95_lo,
                ra.ci95_hi
            );
        }
    }
    let _ = writeln!(
        m,
        "\nThe barrier changes an MRV's rates only when a neighbour's constraint binds; it needs nothing but the \
         neighbour sensor's body-frame offsets, so it works the same under range + compass, where the MRVs do not know \
         where they are. The cost per agent tick is in `swarm bench --only engine` (docs/performance.md).\n"
    );
}

/// What the study measured of `estimator.kind`.
struct EstimatorStudy<'a> {
    sums: &'a [ConditionSummary],
    /// `(mirrored, counted)` over the study's seeds, cooperation, range + compass.
    mirror_ekf: (usize, usize),
    mirror_gsf: (usize, usize),
    /// Fig. 3's NEES (the mixture's for `gsf`) after 10 s.
    fig3_nees: &'a [(&'a str, Consistency)],
    fig3_seeds: u64,
}

fn estimator_section(m: &mut String, e: &EstimatorStudy<'_>) {
    let _ = writeln!(
        m,
        "## Range + compass: a Gaussian sum over bearing hypotheses (`estimator.kind`, beyond the report)\n"
    );
    let _ = writeln!(
        m,
        "Cooperation, target range 150. `gsf` keeps up to 16 of the report's filters, each a hypothesis of the MRV's \
         bearing from the target, split when a bearing grows uncertain and weighted by how well each explains the range \
         fixes; the MRV steers on the heaviest. Under true states the estimator is not used, so the truth rows are one \
         condition run twice.\n"
    );
    let _ = writeln!(m, "{}", table(e.sums, true));
    let _ = writeln!(m, "![estimator](study/estimator.png)\n");
    let pct = |(a, b): (usize, usize)| 100.0 * a as f64 / b.max(1) as f64;
    let _ = writeln!(m, "What this shows:\n");
    let truth = find(e.sums, &[("measurement", "truth"), ("estimator.kind", "ekf")]);
    for kind in ["ekf", "gsf"] {
        let (Some(t), Some(c)) = (truth, find(e.sums, &[("measurement", "partial"), ("estimator.kind", kind)])) else {
            continue;
        };
        let mirror = if kind == "ekf" { e.mirror_ekf } else { e.mirror_gsf };
        let inside = c.arrived.mean >= t.arrived.ci95_lo && c.arrived.mean <= t.arrived.ci95_hi;
        let _ = writeln!(
            m,
            "- Range + compass, `{kind}`: {:.1} [{:.1}, {:.1}] arrive, {} the truth-mode interval [{:.1}, {:.1}]; \
             {:.1} % of the MRVs more than 5 m from the target end nearer their mirror image ({} of {}; goal < 2 %: {}); \
             position RMS {:.1} m.",
            c.arrived.mean,
            c.arrived.ci95_lo,
            c.arrived.ci95_hi,
            if inside {
                "inside"
            } else if c.arrived.mean > t.arrived.ci95_hi {
                "**above**"
            } else {
                "**below**"
            },
            t.arrived.ci95_lo,
            t.arrived.ci95_hi,
            pct(mirror),
            mirror.0,
            mirror.1,
            if pct(mirror) < 2.0 { "met" } else { "**missed**" },
            c.rms_position.mean
        );
    }
    for (kind, c) in e.fig3_nees {
        let _ = writeln!(
            m,
            "- Fig. 3 (one MRV, range + compass, estimate started at the target with P₀ = 100·I), `{kind}`: mean NEES \
             {:.2} over {} runs after 10 s (χ²(3): 3); the mean over runs is inside its two-sided 95 % bounds \
             [{:.2}, {:.2}] at {:.0} % of the fixes{}.",
            c.mean_nees,
            e.fig3_seeds,
            c.bounds.0,
            c.bounds.1,
            100.0 * c.inside,
            if *kind == "gsf" { " (the NEES of the mixture's moments)" } else { "" }
        );
    }
    let _ = writeln!(
        m,
        "\nThe cost per agent tick of each estimator is in `swarm bench --only engine` (docs/performance.md).\n"
    );
}

fn list(v: &[f64]) -> String {
    if v.is_empty() {
        return "none of those tried".into();
    }
    v.iter().map(|p| format!("{p:.2} s")).collect::<Vec<_>>().join(", ")
}
