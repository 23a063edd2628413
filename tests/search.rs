//! Search for blind MRVs (`control.search`): lockstep runs byte-identical to `swarm sim`, the
//! search moves MRVs the report's law leaves standing, and bad parameters are refused by name.

use crate::util::{run_equals_sim, stderr, swarm, swarm_ok, tmp};

/// Final true position of every MRV from `txy` (`t,id,x,y,theta`), and the first.
/// Every MRV's `(x, y)` at the first and the last tick.
type Ends = (Vec<(f64, f64)>, Vec<(f64, f64)>);

fn first_and_last(dir: &std::path::Path) -> Ends {
    let text = std::fs::read_to_string(dir.join("txy")).expect("txy");
    let rows: Vec<Vec<f64>> =
        text.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().expect("number")).collect()).collect();
    let n = rows.iter().map(|r| r[1] as usize).max().expect("rows") + 1;
    let first = rows[..n].iter().map(|r| (r[2], r[3])).collect();
    let last = rows[rows.len() - n..].iter().map(|r| (r[2], r[3])).collect();
    (first, last)
}

#[test]
fn a_spiral_search_in_lockstep_writes_the_bytes_of_swarm_sim() {
    let sc = ["fig10", "--variant", "cooperation", "--set", "control.search=spiral", "--set", "duration=60"];
    let (d, _) = run_equals_sim(&sc, &[], &[]);
    assert!(d.path().join("run/search.png").exists(), "the search figure is drawn");
}

#[test]
fn levy_searchers_killed_and_restarted_equal_their_in_process_twin() {
    // A restarted agent draws its Lévy legs from the start of its stream again, in both.
    let sc = ["fig10", "--variant", "no_cooperation", "--set", "control.search=levy", "--set", "duration=60"];
    let kills = ["--kill", "3@10", "--kill", "17@20", "--restart-after", "8"];
    let freezes = ["--freeze-mrv", "3@10", "--freeze-mrv", "17@20", "--restart-after", "8"];
    let (_, s) = run_equals_sim(&sc, &kills, &freezes);
    let agents = s["processes"]["agents"].as_array().expect("agents");
    assert_eq!(agents.iter().filter(|a| a["restarts"] == 1).count(), 2, "{agents:?}");
}

#[test]
fn searching_moves_the_mrvs_that_the_report_leaves_standing() {
    let d = tmp();
    for pattern in ["none", "spiral", "levy"] {
        swarm_ok(
            d.path(),
            &[
                "sim",
                "fig10",
                "--variant",
                "no_cooperation",
                "--set",
                &format!("control.search={pattern}"),
                "--set",
                "duration=40",
                "--out",
                pattern,
                "-q",
            ],
        );
    }
    let range = 150.0;
    let moved = |pattern: &str| {
        let (first, last) = first_and_last(&d.path().join(pattern));
        let far: Vec<usize> = (0..first.len()).filter(|&i| first[i].0.hypot(first[i].1) > range + 10.0).collect();
        assert!(far.len() >= 5, "seed 1 has MRVs beyond the target range: {far:?}");
        far.iter().filter(|&&i| (last[i].0 - first[i].0).hypot(last[i].1 - first[i].1) > 5.0).count() as f64
            / far.len() as f64
    };
    assert_eq!(moved("none"), 0.0, "the report's blind MRVs stand still");
    assert_eq!(moved("spiral"), 1.0, "every blind MRV spirals");
    assert_eq!(moved("levy"), 1.0, "every blind MRV walks");
    assert!(!d.path().join("none/search.png").exists());
    assert!(d.path().join("levy/search.png").exists());
}

#[test]
fn bad_search_parameters_are_refused_by_name() {
    let d = tmp();
    for (set, field) in [
        ("control.search=zigzag", "control.search"),
        ("control.levy_mu=1", "control.levy_mu"),
        ("control.levy_max_step=1", "control.levy_max_step"),
        ("control.search_spacing=0", "control.search_spacing"),
        ("control.atan2=fast", "control.atan2"),
    ] {
        let o = swarm(d.path(), &["sim", "fig10", "--set", set, "--out", "x", "-q"]);
        assert_eq!(o.status.code(), Some(2), "{set}: {}", stderr(&o));
        assert!(stderr(&o).contains(field), "{set}: {}", stderr(&o));
    }
}
