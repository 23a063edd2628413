//! The controller and cooperation in the swarm: Figs. 8 and 10, and scale.

use model::{InitialConditions, Scenario};
use runner::engine::{FnSink, simulate};
use world::FaultPlan;

use crate::util::scenario;

struct Outcome {
    ever_arrived: Vec<bool>,
    min_distance_to: Vec<f64>,
    start: Vec<[f64; 3]>,
    end: Vec<[f64; 3]>,
}

/// Runs in-process; records who arrived and each MRV's closest approach to MRV `watch`.
fn run(s: &Scenario, watch: usize) -> Outcome {
    let ic = InitialConditions::generate(s);
    let n = ic.mrvs.len();
    let r2 = s.arrival.radius.powi(2);
    let mut ever = vec![false; n];
    let mut closest = vec![f64::INFINITY; n];
    let mut sink = FnSink(|v: &world::TickView<'_>| {
        let p = v.world.poses();
        for i in 0..n {
            if p[i].x * p[i].x + p[i].y * p[i].y < r2 {
                ever[i] = true;
            }
            closest[i] = closest[i].min((p[i].xy() - p[watch].xy()).norm());
        }
    });
    let (w, _) = simulate(s, &ic, &FaultPlan::default(), &mut sink).expect("run");
    Outcome {
        ever_arrived: ever,
        min_distance_to: closest,
        start: ic.mrvs.iter().map(|m| [m.pose.x, m.pose.y, m.pose.z]).collect(),
        end: w.poses().iter().map(|p| [p.x, p.y, p.z]).collect(),
    }
}

#[test]
fn fig8_both_paths_reach_the_target_and_repulsion_keeps_further_away() {
    let with = run(&scenario("fig8", Some("repulsion"), &[]), 1);
    let without = run(&scenario("fig8", Some("no_repulsion"), &[]), 1);
    assert!(with.ever_arrived[0] && without.ever_arrived[0], "both paths reach the target");
    let (a, b) = (with.min_distance_to[0], without.min_distance_to[0]);
    assert!(a > b + 1.0, "closest approach to the parked MRV: {a:.2} m with repulsion, {b:.2} m without");
    // The parked MRV never moves.
    assert_eq!(with.start[1], with.end[1]);
}

#[test]
fn fig10_cooperation_brings_more_mrvs_and_blind_loners_stay_put() {
    let seeds = 20;
    let (mut with_total, mut without_total) = (0usize, 0usize);
    for seed in 1..=seeds {
        let set = [format!("seed={seed}")];
        let set: Vec<&str> = set.iter().map(String::as_str).collect();
        let s_with = scenario("fig10", Some("cooperation"), &set);
        let s_without = scenario("fig10", Some("no_cooperation"), &set);
        let with = run(&s_with, 0);
        let without = run(&s_without, 0);
        with_total += with.ever_arrived.iter().filter(|a| **a).count();
        without_total += without.ever_arrived.iter().filter(|a| **a).count();
        // Without cooperation an MRV that starts blind never moves (it can never come to see
        // the target): it ends exactly where it started.
        let range = s_without.sensing.target_range;
        for (i, st) in without.start.iter().enumerate() {
            if st[0].hypot(st[1]) >= range {
                assert_eq!(&without.end[i], st, "seed {seed}: blind MRV {i} moved without cooperation");
                assert!(!without.ever_arrived[i]);
            }
        }
    }
    eprintln!(
        "fig10 over {seeds} seeds: mean arrivals {:.2} with cooperation, {:.2} without",
        with_total as f64 / seeds as f64,
        without_total as f64 / seeds as f64
    );
    assert!(with_total > without_total, "cooperation {with_total} vs none {without_total}");
}

#[test]
fn ten_thousand_mrvs_run_to_completion() {
    let s = scenario("swarm10k", None, &["duration=8"]);
    let ic = InitialConditions::generate(&s);
    assert_eq!(ic.mrvs.len(), 10_000);
    let mut ticks = 0;
    let mut sink = FnSink(|_: &world::TickView<'_>| ticks += 1);
    let (w, end) = simulate(&s, &ic, &FaultPlan::default(), &mut sink).expect("run");
    assert_eq!(end, world::RunEnd::Completed);
    assert_eq!(ticks, s.ticks() + 1);
    // MRVs near the target moved.
    let moved = w.poses().iter().zip(&ic.mrvs).filter(|(p, m)| **p != m.pose).count();
    assert!(moved > 0);
}
