//! `swarm study`: regenerates `docs/study.md`, the project's answer to the report's "stochastic
//! model of how many MRVs actually reach the target given different conditions and measurement
//! assumptions", and its checks of the report's claims. Every number in the page is computed by
//! this module from this code; nothing is typed in by hand.
//!
//! One file per section of the page, each a [`StudySection`] that runs its conditions through
//! [`Study::mc`] and returns its markdown and figures; [`SECTIONS`] is the page's order.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, Result};
use outputs::table::Table;

use model::Scenario;

use crate::report::{ConditionSummary, plot_curves, summarise};
use crate::stats::mean_chi2_bounds;
use crate::{Sweep, conditions, run_all, run_in_process};
use outputs::analysis::estimation::{errors, nees};
use runner::engine::simulate_ticks;
use runner::scenario_source::builtin;

mod arrivals;
mod atan2;
mod beacons;
mod consistency;
mod estimator;
mod gains;
mod relay;
mod robustness;
mod safety;
mod search;
mod settling;
mod size;

/// One posterior sample: `(t, truth, estimate, covariance's upper triangle)`.
pub type Posterior = (f64, [f64; 3], [f64; 3], [f64; 6]);

/// Posterior samples of MRV 0 at every update. For a Gaussian sum (`estimator.kind = gsf`) the
/// estimate and covariance are the whole mixture's moments, which is what its consistency is
/// judged on.
pub fn posterior(s: &Scenario) -> Result<Vec<Posterior>> {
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
    /// Real-time speed-ups of the robustness section's real-process runs (empty: none).
    pub realtime_speeds: Vec<f64>,
    /// Wall-clock seconds those runs may take together (split evenly over the speed-ups).
    pub realtime_budget_s: f64,
}

/// The page's real-time speed-ups (`swarm study --realtime-speeds`).
pub const REALTIME_SPEEDS: [f64; 5] = [10.0, 50.0, 100.0, 250.0, 500.0];

fn sweep(key: &str, values: &[&str]) -> Sweep {
    Sweep { key: key.into(), values: values.iter().map(|v| v.to_string()).collect() }
}

/// What one section of the page gives: its markdown and its figures (`study/<name>.png`, the
/// arrivals curves of those conditions).
struct Part {
    markdown: String,
    figures: Vec<(&'static str, Vec<ConditionSummary>)>,
}

/// One section of `study.md`.
trait StudySection {
    fn run(&self, st: &mut Study<'_>) -> Result<Part>;
}

/// The sections, in the page's order.
const SECTIONS: &[&dyn StudySection] = &[
    &arrivals::Arrivals,
    &size::Size,
    &gains::Gains,
    &beacons::Beacons,
    &relay::Relay,
    &search::Search,
    &safety::Safety,
    &estimator::Estimator,
    &atan2::Atan2,
    &consistency::Consistency,
    &settling::Settling,
    &robustness::Robustness,
];

fn mc(
    o: &StudyOptions,
    runs: Vec<(Option<String>, Scenario)>,
    sweeps: &[Sweep],
    stop: &AtomicBool,
) -> Result<Vec<ConditionSummary>> {
    let conds = conditions(&runs, sweeps, &Default::default())?;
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
    let mut t = Table::new("condition").rights([
        "runs",
        "arrived: mean [95 % CI]",
        "median",
        "min..max",
        "contact pairs",
        "overlap pairs",
        "min separation (m)",
    ]);
    if extra {
        t = t.rights(["position RMS (m)", "mean NEES"]);
    }
    for s in sums {
        let a = &s.arrived;
        let mut cells = vec![
            s.condition.clone(),
            s.runs.to_string(),
            format!("{:.1} [{:.1}, {:.1}]", a.mean, a.ci95_lo, a.ci95_hi),
            a.median.to_string(),
            format!("{}..{}", a.min, a.max),
            format!("{:.0}", s.contact_pairs.mean),
            format!("{:.0}", s.overlap_pairs.mean),
            s.min_separation.as_ref().map(|m| format!("{:.2}", m.mean)).unwrap_or_else(|| "–".into()),
        ];
        if extra {
            cells.push(format!("{:.2}", s.rms_position.mean));
            cells.push(s.mean_nees.as_ref().map(|m| format!("{:.1}", m.mean)).unwrap_or_else(|| "–".into()));
        }
        t.row(cells);
    }
    t.render()
}

/// The conditions of `sums` whose key `key` is `value`.
fn keep(sums: &[ConditionSummary], key: &str, value: &str) -> Vec<ConditionSummary> {
    sums.iter().filter(|s| s.keys.iter().any(|(k, v)| k == key && v == value)).cloned().collect()
}

fn find<'a>(sums: &'a [ConditionSummary], want: &[(&str, &str)]) -> Option<&'a ConditionSummary> {
    sums.iter().find(|s| want.iter().all(|(k, v)| s.keys.iter().any(|(a, b)| a == k && b == v)))
}

/// Runs the whole study and writes `<out>/study.md` and `<out>/study/*.png`. Interrupted, it
/// writes the sections that finished to `study.md`, marked incomplete, and returns
/// [`Interrupted`](base::errors::Interrupted).
pub fn run_study(o: &StudyOptions, stop: &AtomicBool) -> Result<PathBuf> {
    let mut sec = Study { o, stop, done: Vec::new(), mirror_ekf: None };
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
            outputs::files::write_whole(&path, md.as_bytes())?;
            drop(e);
            Err(base::errors::Interrupted::at(format!(
                "running the study; the {} sections that finished are in {} (marked incomplete)",
                sec.done.len(),
                path.display()
            )))
        }
        r => r,
    }
}

/// The study as it runs: its options, the Monte Carlo sections that finished (kept for the
/// page an interrupted study writes), and what two sections share.
struct Study<'a> {
    o: &'a StudyOptions,
    stop: &'a AtomicBool,
    done: Vec<(&'static str, Vec<ConditionSummary>)>,
    /// `(mirrored, counted)` of the EKF under range + compass (cooperation), once computed.
    mirror_ekf: Option<(usize, usize)>,
}

impl Study<'_> {
    /// Runs one Monte Carlo section, keeps its summaries, and ends the study here once a signal came.
    fn mc(
        &mut self,
        title: &'static str,
        runs: Vec<(Option<String>, Scenario)>,
        sweeps: &[Sweep],
    ) -> Result<Vec<ConditionSummary>> {
        let sums = mc(self.o, runs, sweeps, self.stop)?;
        self.done.push((title, sums.clone()));
        self.interrupted()?;
        Ok(sums)
    }

    /// Ends the study here once a signal came.
    fn interrupted(&self) -> Result<()> {
        if self.stop.load(std::sync::atomic::Ordering::Relaxed) {
            return Err(base::errors::Interrupted::at("running the study"));
        }
        Ok(())
    }

    fn say(&self, m: &str) {
        if !self.o.quiet {
            tracing::info!("study: {m}");
        }
    }

    /// The EKF's mirror estimates under range + compass, over the study's seeds.
    fn mirror_ekf(&mut self) -> Result<(usize, usize)> {
        if let Some(m) = self.mirror_ekf {
            return Ok(m);
        }
        self.say("mirror estimates under range + compass");
        let (_, partial) = builtin("fig10", Some("cooperation"), &["measurement=partial".into()])?.remove(0);
        let m = mirror_fraction(&partial, self.o.runs)?;
        self.mirror_ekf = Some(m);
        Ok(m)
    }
}

fn whole_study(st: &mut Study<'_>) -> Result<PathBuf> {
    let o = st.o;
    let started = Instant::now();
    let fig_dir = o.out.join("study");
    std::fs::create_dir_all(&fig_dir).with_context(|| format!("creating {}", fig_dir.display()))?;
    let mut parts = Vec::with_capacity(SECTIONS.len());
    for section in SECTIONS {
        parts.push(section.run(st)?);
    }
    for (name, sums) in parts.iter().flat_map(|p| &p.figures) {
        if let Err(e) = plot_curves(&fig_dir.join(format!("{name}.png")), sums) {
            tracing::warn!("{name} not drawn: {e}");
        }
    }
    let wall = started.elapsed().as_secs_f64();
    let mut m = String::new();
    let _ = writeln!(m, "# Study: how many MRVs reach the target\n");
    let _ = writeln!(
        m,
        "Regenerate with `cargo run --release -- study --runs {}` ({} runs per condition, seeds 1..={}, {:.0} s on this machine). \
         Every number below is computed by `mc/src/study/` from this code. The swarm is the report's Fig. 10 run (40 MRVs, \
         positions N(0, 100²), dt 0.4 s, 250 s, the report's gains), unless a row says otherwise; \"arrived\" = within 20 of the \
         target at t = 250 s. Confidence intervals are for the mean (Student t).\n",
        o.runs, o.runs, o.runs, wall
    );

    for p in &parts {
        m += &p.markdown;
    }
    let path = o.out.join("study.md");
    outputs::files::write_whole(&path, m.as_bytes())?;
    Ok(path)
}
