//! The Gaussian sum over bearing hypotheses (`estimator.kind = gsf`): lockstep runs and planned
//! faults byte-identical to `swarm sim`, the mixture consistent (NEES against its two-sided χ²
//! bounds), the mirror image of range + compass resolved, its hypotheses recorded, and bad
//! parameters refused by name.

use mc::study::{mirror_fraction, nees_consistency_of};
use recording::RecordingReader;

use crate::util::{run_equals_sim, scenario, stderr, swarm, tmp};

const PARTIAL_GSF: [&str; 4] = ["--set", "measurement=partial", "--set", "estimator.kind=gsf"];

#[test]
fn a_gaussian_sum_run_in_lockstep_writes_the_bytes_of_swarm_sim() {
    let mut sc = vec!["fig10", "--variant", "cooperation", "--set", "duration=80"];
    sc.extend(PARTIAL_GSF);
    let (d, _) = run_equals_sim(&sc, &[], &[]);
    // The recording carries every MRV's hypotheses, weights adding to one.
    let mut r = RecordingReader::open(&d.path().join("run/run.bin")).expect("recording");
    let frames = r.read_all(|| false).expect("frames");
    let last = frames.last().expect("a frame");
    for i in 0..40 {
        let w: f32 = last.hypotheses.iter().filter(|h| h.mrv == i).map(|h| h.weight).sum();
        assert!(w > 0.0 && w <= 1.0 + 1e-5, "MRV {i}: hypothesis weights add to {w}");
    }
    let most = frames.iter().map(|f| f.hypotheses.len()).max().unwrap_or(0);
    assert!(most > 40, "no MRV ever kept more than one hypothesis (largest frame: {most})");
}

#[test]
fn gaussian_sum_agents_killed_and_restarted_equal_their_in_process_twin() {
    let mut sc = vec!["fig10", "--variant", "cooperation", "--set", "duration=80"];
    sc.extend(PARTIAL_GSF);
    let kills = ["--kill", "5@30", "--restart-after", "8"];
    let freezes = ["--freeze-mrv", "5@30", "--restart-after", "8"];
    let (_, s) = run_equals_sim(&sc, &kills, &freezes);
    let agents = s["processes"]["agents"].as_array().expect("agents");
    assert_eq!(agents.iter().filter(|a| a["restarts"] == 1).count(), 1, "{agents:?}");
}

/// Fig. 3 (one MRV, range + compass, the estimate started on the target with P₀ = 100·I, so
/// its bearing is wholly unknown): over 40 runs the mean NEES of the mixture's moments stays
/// inside its two-sided 95 % bounds at most fixes after 10 s.
#[test]
fn the_mixture_is_consistent_on_fig3() {
    let c = nees_consistency_of("fig3", &["estimator.kind=gsf".into()], 40, 10.0).expect("runs");
    eprintln!(
        "gsf on fig3: mean NEES {:.2}, {:.1} % of fixes inside [{:.2}, {:.2}]",
        c.mean_nees,
        100.0 * c.inside,
        c.bounds.0,
        c.bounds.1
    );
    assert!(
        c.inside >= 0.8,
        "only {:.1} % of fixes inside the bounds (mean NEES {:.2})",
        100.0 * c.inside,
        c.mean_nees
    );
}

/// Fig. 10 with cooperation under range + compass, 10 seeds: the EKF ends with many MRVs nearer
/// their mirror image than their position; the Gaussian sum with (almost) none.
#[test]
fn the_gaussian_sum_resolves_the_mirror_the_ekf_falls_into() {
    let ekf = scenario("fig10", Some("cooperation"), &["measurement=partial"]);
    let gsf = scenario("fig10", Some("cooperation"), &["measurement=partial", "estimator.kind=gsf"]);
    let (me, ne) = mirror_fraction(&ekf, 10).expect("ekf runs");
    let (mg, ng) = mirror_fraction(&gsf, 10).expect("gsf runs");
    eprintln!("mirrored: ekf {me} of {ne}, gsf {mg} of {ng}");
    assert!(me * 10 > ne, "the EKF was expected to mirror more than 10 %: {me} of {ne}");
    assert!(mg * 20 < ng.max(1), "the Gaussian sum mirrors {mg} of {ng} (goal below 5 % here, 2 % in the study)");
}

#[test]
fn bad_estimator_parameters_are_refused_by_name() {
    let d = tmp();
    for (set, field, expected) in [
        ("estimator.kind=pf", "estimator.kind", "ekf"),
        ("estimator.hypotheses=0", "estimator.hypotheses", "1 to 64"),
        ("estimator.split_bearing=-0.1", "estimator.split_bearing", "> 0"),
        ("estimator.prune_weight=0.7", "estimator.prune_weight", "[0, 0.5)"),
        ("estimator.merge_distance=nan", "estimator.merge_distance", "≥ 0"),
    ] {
        let o = swarm(d.path(), &["sim", "fig10", "--set", set, "--out", "x", "-q"]);
        assert_eq!(o.status.code(), Some(2), "{set}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(field) && e.contains(expected), "{set}: {e}");
    }
}
