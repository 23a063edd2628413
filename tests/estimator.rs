//! The report's estimators: Fig. 2 convergence, Fig. 3 learning, NEES consistency.

use model::{InitialConditions, Scenario};
use mrv_swarm::engine::{FnSink, simulate};
use mrv_swarm::output::estimation::{errors, nees};
use mrv_swarm::stats::mean_chi2_bounds;
use world::FaultPlan;

use crate::util::scenario;

/// Posterior samples of MRV 0: `(t, truth, estimate, covariance)` at every update.
fn posterior(s: &Scenario) -> Vec<(f64, [f64; 3], [f64; 3], [f64; 6])> {
    let ic = InitialConditions::generate(s);
    let mut out = Vec::new();
    let mut sink = FnSink(|v: &world::TickView<'_>| {
        let c = &v.commands[0];
        if c.update_dim > 0 {
            let p = v.world.poses()[0];
            out.push((v.time, [p.x, p.y, p.z], c.estimate, c.covariance));
        }
    });
    simulate(s, &ic, &FaultPlan::default(), &mut sink).expect("run");
    out
}

fn rms(v: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0.0);
    for x in v {
        s += x * x;
        n += 1.0;
    }
    (s / n).sqrt()
}

#[test]
fn fig2_filter_converges_from_zero_and_filters_below_the_fix_noise() {
    for seed in 1..=5 {
        let s = scenario("fig2", None, &[&format!("seed={seed}")]);
        let post = posterior(&s);
        assert!(!post.is_empty());
        // The first fix pulls the estimate from the report's zero guess (error ≈ 13.5 m).
        let (_, t0, e0, _) = post[0];
        let first = errors(&t0, &e0);
        assert!(first[0].abs() < 1.0 && first[1].abs() < 1.0, "seed {seed}: first posterior error {first:?}");
        let late: Vec<[f64; 5]> = post.iter().filter(|p| p.0 >= 5.0).map(|p| errors(&p.1, &p.2)).collect();
        let [sx, sy, sth] = s.noise.sigma_full;
        let (ex, ey, eth) =
            (rms(late.iter().map(|e| e[0])), rms(late.iter().map(|e| e[1])), rms(late.iter().map(|e| e[2])));
        assert!(
            ex < sx && ey < sy && eth < sth,
            "seed {seed}: posterior RMS ({ex}, {ey}, {eth}) not below σ_v ({sx}, {sy}, {sth})"
        );
    }
}

#[test]
fn fig3_range_and_relative_heading_are_learnt() {
    for seed in 1..=5 {
        let s = scenario("fig3", None, &[&format!("seed={seed}")]);
        let post = posterior(&s);
        let late: Vec<[f64; 5]> = post.iter().filter(|p| p.0 >= 60.0).map(|p| errors(&p.1, &p.2)).collect();
        let (er, ephi) = (rms(late.iter().map(|e| e[3])), rms(late.iter().map(|e| e[4])));
        assert!(er < s.noise.sigma_partial[0], "seed {seed}: late range RMS {er} not below the range noise");
        assert!(ephi < 0.05, "seed {seed}: late relative-heading RMS {ephi} rad");
        // At the start the heading to the target is unknown: the error is large.
        let early = errors(&post[0].1, &post[0].2);
        assert!(early[4].abs() > 0.1, "seed {seed}: φ known from the start? {early:?}");
    }
}

/// Mean NEES over `seeds` runs at each posterior tick after 1 s; returns (fraction of ticks
/// inside the two-sided 95 % bounds, overall mean).
fn nees_check(set: &[&str], seeds: u64) -> (f64, f64, (f64, f64)) {
    let base = scenario("fig2", None, set);
    let runs: Vec<Vec<f64>> = (1..=seeds)
        .map(|seed| {
            let mut s = base.clone();
            s.seed = seed;
            posterior(&s)
                .iter()
                .filter(|p| p.0 >= 1.0)
                .map(|p| nees(&p.1, &p.2, &p.3).expect("P is positive definite"))
                .collect()
        })
        .collect();
    let ticks = runs.iter().map(Vec::len).min().expect("runs");
    let bounds = mean_chi2_bounds(3.0, seeds as f64);
    let means: Vec<f64> = (0..ticks).map(|k| runs.iter().map(|r| r[k]).sum::<f64>() / seeds as f64).collect();
    let inside = means.iter().filter(|m| **m >= bounds.0 && **m <= bounds.1).count() as f64 / ticks as f64;
    (inside, means.iter().sum::<f64>() / ticks as f64, bounds)
}

#[test]
fn full_state_filter_is_consistent_when_world_and_filter_read_sigma_alike() {
    // 100 seeds, 20 s (200 posterior ticks each): matched readings pass the χ² test…
    for reading in ["density", "per_sample"] {
        let set = [format!("noise.process_noise={reading}"), "duration=20".to_string()];
        let set: Vec<&str> = set.iter().map(String::as_str).collect();
        let (inside, mean, b) = nees_check(&set, 100);
        eprintln!(
            "matched {reading}: mean NEES {mean:.3}, {:.1} % of ticks inside [{:.2}, {:.2}]",
            inside * 100.0,
            b.0,
            b.1
        );
        assert!(
            inside >= 0.90,
            "{reading}: only {:.1} % of ticks inside the 95 % NEES bounds (mean {mean})",
            inside * 100.0
        );
    }
    // …and a mismatch between the world's and the filter's reading of σ_ω fails it.
    for (world, filter) in [("per_sample", "density"), ("density", "per_sample")] {
        let set = [
            format!("noise.process_noise={world}"),
            format!("estimator.process_noise={filter}"),
            "duration=20".to_string(),
        ];
        let set: Vec<&str> = set.iter().map(String::as_str).collect();
        let (inside, mean, b) = nees_check(&set, 100);
        eprintln!(
            "world {world} / filter {filter}: mean NEES {mean:.3}, {:.1} % inside [{:.2}, {:.2}]",
            inside * 100.0,
            b.0,
            b.1
        );
        assert!(
            inside < 0.5,
            "world {world} / filter {filter} should be inconsistent, yet {:.1} % inside",
            inside * 100.0
        );
    }
}
