//! What `sim` and `run` share: output folders, variants, the comparison of variants, figures,
//! and the lines printed at the end.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};

use model::Scenario;

use crate::cli::OutputArgs;
use outputs::summary::{ComparisonSummary, Difference, RunSummary, SUMMARY_FORMAT};
use outputs::{OutputDir, write_json};
use runner::scenario_source::Loaded;

/// The default output folder `out/<scenario>-<seed>`.
pub fn default_out(base: &Scenario) -> PathBuf {
    PathBuf::from("out").join(format!("{}-{}", base.name, base.seed))
}

/// Runs every variant of `loaded` with `run_one(scenario, variant, folder)` and writes the
/// folder: one sub-folder per variant plus the comparison, or the single run itself.
pub fn run_all(
    loaded: &Loaded,
    out: &OutputArgs,
    engine: &str,
    mut run_one: impl FnMut(&Scenario, Option<&str>, &Path) -> Result<RunSummary>,
) -> Result<(PathBuf, bool)> {
    let started = Instant::now();
    let target = out.out.clone().unwrap_or_else(|| default_out(&loaded.base));
    let dir = OutputDir::prepare(&target)?;
    let result = write_runs(loaded, out, engine, &dir, started, &mut run_one);
    if result.is_err() {
        dir.discard_if_empty();
    }
    let complete = result?;
    let final_dir = dir.commit()?;
    if !out.quiet {
        println!("wrote {}{}", final_dir.display(), if complete { "" } else { " (incomplete: interrupted)" });
    }
    Ok((final_dir, complete))
}

/// The runs of [`run_all`] into `dir`; whether they all completed.
fn write_runs(
    loaded: &Loaded,
    out: &OutputArgs,
    engine: &str,
    dir: &OutputDir,
    started: Instant,
    run_one: &mut impl FnMut(&Scenario, Option<&str>, &Path) -> Result<RunSummary>,
) -> Result<bool> {
    let mut complete = true;
    if !loaded.has_variants() {
        let (variant, s) = &loaded.runs[0];
        let summary = run_one(s, variant.as_deref(), dir.path())?;
        complete = summary.complete;
        report(out, variant.as_deref(), &summary);
        figures(dir.path(), true, out.quiet);
    } else {
        let mut results = BTreeMap::new();
        let mut folders = Vec::new();
        for (variant, s) in &loaded.runs {
            let name = variant.clone().unwrap_or_default();
            let sub = dir.path().join(&name);
            std::fs::create_dir_all(&sub).with_context(|| format!("creating {}", sub.display()))?;
            let summary = run_one(s, Some(&name), &sub)?;
            report(out, Some(&name), &summary);
            // The swarm's figures of a scenario with variants compare them (drawn below); a
            // variant stopped by a signal is the last, so it gets its own.
            figures(&sub, loaded.runs.len() == 1 || !summary.complete, out.quiet);
            complete &= summary.complete;
            results.insert(name.clone(), summary.result.clone());
            folders.push((name, sub));
            if !summary.complete {
                break;
            }
        }
        let difference = match (folders.first(), folders.get(1)) {
            (Some((a, _)), Some((b, _))) => Some(Difference::between((a, &results[a]), (b, &results[b]))),
            _ => None,
        };
        if let Some(d) = &difference
            && !out.quiet
        {
            println!(
                "{} vs {}: arrived only with `{}`: {:?}; only with `{}`: {:?}",
                d.with, d.without, d.with, d.arrived_only_with, d.without, d.arrived_only_without
            );
        }
        let top = ComparisonSummary {
            format: SUMMARY_FORMAT,
            complete,
            scenario: loaded.base.name.clone(),
            seed: loaded.base.seed,
            build: base::build_info::build_string(),
            engine: engine.to_string(),
            variants: results,
            difference,
            wall_s: started.elapsed().as_secs_f64(),
        };
        write_json(&dir.path().join("summary.json"), &top)?;
        if folders.len() > 1 {
            match outputs::figures::draw_comparison(dir.path(), &folders) {
                Ok(paths) => print_figures(&paths, out.quiet),
                Err(e) => tracing::warn!("figures not drawn: {e:#}"),
            }
        }
    }
    Ok(complete)
}

fn figures(dir: &Path, swarm_figures: bool, quiet: bool) {
    match outputs::figures::draw_run(dir, swarm_figures) {
        Ok(paths) => print_figures(&paths, quiet),
        Err(e) => tracing::warn!("figures not drawn: {e:#}"),
    }
}

fn print_figures(paths: &[PathBuf], quiet: bool) {
    if !quiet && !paths.is_empty() {
        let names: Vec<String> =
            paths.iter().filter_map(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned()).collect();
        println!("  figures: {}", names.join(", "));
    }
}

fn report(out: &OutputArgs, variant: Option<&str>, s: &RunSummary) {
    if out.quiet {
        return;
    }
    let r = &s.result;
    let label = variant.map(|v| format!("{v}: ")).unwrap_or_default();
    let sep = r.min_separation.as_ref().map(|m| format!("{:.2} m", m.distance)).unwrap_or_else(|| "n/a".into());
    println!(
        "{label}{}/{} arrived at t = {} s ({} ever), {} contact pairs, min separation {sep}, {:.2} s wall ({:.0} agent-ticks/s){}",
        r.arrived,
        r.agents,
        r.end_time,
        r.ever_arrived,
        r.collisions.contact_pairs,
        s.timing.wall_s,
        s.timing.agent_ticks_per_s,
        if s.complete { "" } else { " [interrupted]" }
    );
    if let Some(nees) = r.estimation.mean_nees {
        let last = r.estimation.windows.last();
        println!(
            "  estimator: mean NEES {nees:.2} (3 if consistent), last-window RMS x {:.3} y {:.3} θ {:.4} r {:.3}",
            last.map_or(0.0, |w| w.x),
            last.map_or(0.0, |w| w.y),
            last.map_or(0.0, |w| w.theta),
            last.map_or(0.0, |w| w.range)
        );
    }
}

pub use runner::world_process::check_realtime;
