//! The report's estimators: Fig. 2 convergence, Fig. 3 learning, NEES consistency.

use mc::study::{nees_consistency, posterior as study_posterior};
use model::Scenario;
use outputs::analysis::estimation::errors;

use crate::util::scenario;

/// Posterior samples of MRV 0: `(t, truth, estimate, covariance)` at every update.
fn posterior(s: &Scenario) -> Vec<mc::study::Posterior> {
    study_posterior(s).expect("run")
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

#[test]
fn full_state_filter_is_consistent_when_world_and_filter_read_sigma_alike() {
    // 100 seeds, 20 s (200 posterior ticks each): matched readings pass the χ² test…
    for reading in ["density", "per_sample"] {
        let set = vec![format!("noise.process_noise={reading}"), "duration=20".to_string()];
        let c = nees_consistency(&set, 100).expect("runs");
        let (inside, mean, b) = (c.inside, c.mean_nees, c.bounds);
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
        let set = vec![
            format!("noise.process_noise={world}"),
            format!("estimator.process_noise={filter}"),
            "duration=20".to_string(),
        ];
        let c = nees_consistency(&set, 100).expect("runs");
        let (inside, mean, b) = (c.inside, c.mean_nees, c.bounds);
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

#[test]
fn swarm_filters_stay_consistent_with_full_state_fixes_at_the_fig10_step() {
    // The Euler form of Eq. 12 loses positive definiteness at dt = 0.4 s (see the agents unit
    // test); with the discrete form the full-state swarm filters are consistent.
    let s = scenario("fig10", Some("cooperation"), &["measurement=full", "duration=100"]);
    let r = mc::run_in_process(&s).expect("run").result;
    let nees = r.estimation.mean_nees.expect("NEES");
    assert!((2.5..3.5).contains(&nees), "mean NEES {nees}");
}

#[test]
fn study_smoke_writes_the_page() {
    let d = crate::util::tmp();
    let o = mc::study::StudyOptions {
        runs: 2,
        out: d.path().to_path_buf(),
        jobs: 2,
        quiet: true,
        // Real processes need the `mrv-agent` beside the running executable, which a test
        // binary is not: `swarm mc --sweep realtime=…` is tested in tests/mc.rs.
        realtime_speeds: Vec::new(),
        realtime_budget_s: 1.0,
    };
    let stop = std::sync::atomic::AtomicBool::new(false);
    let page = mc::study::run_study(&o, &stop).expect("study");
    let text = std::fs::read_to_string(page).expect("study.md");
    for needle in [
        "## Arrivals",
        "## Estimator consistency",
        "## Fig. 3",
        "mirror image",
        "| 0.10 s |",
        "## Robustness",
        "| crashed fraction | 0.25 |",
        "Where cooperation stops paying",
    ] {
        assert!(text.contains(needle), "{needle}");
    }
    assert!(d.path().join("study").join("arrivals_truth.png").exists());
    assert!(d.path().join("study").join("robustness.png").exists());
}
