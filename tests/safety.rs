//! The safety filter and contact-aware repulsion (`control.safety`, `control.repulsion_model`):
//! lockstep runs and planned faults byte-identical to `swarm sim`, bodies kept apart where the
//! report's law lets them touch, and bad parameters refused by name.

use crate::util::{run_equals_sim, stderr, summary, swarm, swarm_ok, tmp};

const BARRIER: [&str; 4] = ["--set", "control.safety=barrier", "--set", "control.repulsion_model=contact"];

#[test]
fn a_barrier_run_in_lockstep_writes_the_bytes_of_swarm_sim() {
    let mut sc = vec!["fig10", "--variant", "cooperation", "--set", "duration=80"];
    sc.extend(BARRIER);
    let (d, _) = run_equals_sim(&sc, &[], &[]);
    assert!(d.path().join("run/separation.png").exists(), "the separation figure is drawn");
}

#[test]
fn barrier_agents_killed_and_restarted_equal_their_in_process_twin() {
    // Under range + compass, and with the barrier alone (the report's r̂).
    let sc = [
        "fig10",
        "--variant",
        "cooperation",
        "--set",
        "measurement=partial",
        "--set",
        "control.safety=barrier",
        "--set",
        "duration=80",
    ];
    let kills = ["--kill", "3@30", "--kill", "17@40", "--restart-after", "8"];
    let freezes = ["--freeze-mrv", "3@30", "--freeze-mrv", "17@40", "--restart-after", "8"];
    let (_, s) = run_equals_sim(&sc, &kills, &freezes);
    let agents = s["processes"]["agents"].as_array().expect("agents");
    assert_eq!(agents.iter().filter(|a| a["restarts"] == 1).count(), 2, "{agents:?}");
}

/// The whole Fig. 10 run (seed 1): the report's law lets dozens of pairs touch; the barrier
/// with contact-aware repulsion lets none, and as many MRVs arrive within two.
#[test]
fn the_barrier_keeps_apart_the_bodies_the_report_law_lets_touch() {
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--out", "report", "-q"]);
    let mut args = vec!["sim", "fig10", "--variant", "cooperation", "--out", "safe", "-q"];
    args.extend(BARRIER);
    swarm_ok(d.path(), &args);
    let (report, safe) = (summary(&d.path().join("report")), summary(&d.path().join("safe")));
    let touched = |s: &serde_json::Value| s["result"]["collisions"]["contact_pairs"].as_u64().expect("contact_pairs");
    assert_eq!(report["result"]["collisions"]["start_contact_pairs"], 0, "seed 1 starts apart");
    assert!(touched(&report) >= 20, "the report's law: {}", report["result"]["collisions"]);
    assert_eq!(touched(&safe), 0, "the barrier: {}", safe["result"]["collisions"]);
    let closest = safe["result"]["min_separation"]["distance"].as_f64().expect("min_separation");
    assert!(closest >= 2.0, "closest centres {closest} m");
    let arrived = |s: &serde_json::Value| s["result"]["arrived"].as_i64().expect("arrived");
    assert!((arrived(&safe) - arrived(&report)).abs() <= 2, "{} against {}", arrived(&safe), arrived(&report));
    assert!(d.path().join("safe/separation.png").exists());
    assert!(!d.path().join("report/separation.png").exists());
}

#[test]
fn bad_safety_parameters_are_refused_by_name() {
    let d = tmp();
    for (set, field) in [
        ("control.safety=shield", "control.safety"),
        ("control.safety_rate=0", "control.safety_rate"),
        ("control.safety_rate=1.5", "control.safety_rate"),
        ("control.safety_lookahead=0", "control.safety_lookahead"),
        ("control.safety_margin=-1", "control.safety_margin"),
        ("control.repulsion_model=soft", "control.repulsion_model"),
    ] {
        let o = swarm(d.path(), &["sim", "fig10", "--set", set, "--out", "x", "-q"]);
        assert_eq!(o.status.code(), Some(2), "{set}: {}", stderr(&o));
        assert!(stderr(&o).contains(field), "{set}: {}", stderr(&o));
    }
}
