//! `swarm mc`: reproducible whatever the number of jobs, the same statistics from real
//! processes in lockstep, sweeps, outputs, interruption and bad input.

use std::time::Duration;

use crate::util::{Spawned, eventually, stderr, swarm, swarm_ok, tmp};

fn read(p: &std::path::Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn results_do_not_depend_on_the_number_of_jobs() {
    let d = tmp();
    let common = ["mc", "fig10", "--runs", "6", "--set", "duration=60", "-q"];
    let mut a = common.to_vec();
    a.extend(["--jobs", "1", "--out", "a"]);
    let mut b = common.to_vec();
    b.extend(["--jobs", "2", "--out", "b"]);
    swarm_ok(d.path(), &a);
    swarm_ok(d.path(), &b);
    for f in ["runs.csv", "conditions.csv"] {
        assert_eq!(read(&d.path().join("a").join(f)), read(&d.path().join("b").join(f)), "{f}");
    }
    let runs = read(&d.path().join("a").join("runs.csv"));
    assert_eq!(runs.lines().count(), 1 + 12, "two variants × six runs");
    assert!(runs.lines().next().unwrap_or("").starts_with("condition,variant,run,seed,agents,arrived"));
}

#[test]
fn multi_process_lockstep_samples_equal_in_process_ones() {
    let d = tmp();
    let common = ["mc", "fig10", "--variant", "cooperation", "--runs", "2", "--set", "duration=30", "-q"];
    let mut a = common.to_vec();
    a.extend(["--out", "inproc"]);
    let mut b = common.to_vec();
    b.extend(["--out", "procs", "--processes"]);
    swarm_ok(d.path(), &a);
    swarm_ok(d.path(), &b);
    for f in ["runs.csv", "conditions.csv"] {
        assert_eq!(read(&d.path().join("inproc").join(f)), read(&d.path().join("procs").join(f)), "{f}");
    }
    let doc: serde_json::Value =
        serde_json::from_str(&read(&d.path().join("procs").join("conditions.json"))).expect("json");
    assert_eq!(doc["engine"], "lockstep");
}

#[test]
fn sweeps_make_conditions_with_statistics_and_figures() {
    let d = tmp();
    swarm_ok(
        d.path(),
        &[
            "mc",
            "fig10",
            "--variant",
            "cooperation",
            "--runs",
            "5",
            "--set",
            "duration=60",
            "--sweep",
            "control.cooperation=true,false",
            "--sweep",
            "sensing.target_range=100,150",
            "--out",
            "o",
            "-q",
        ],
    );
    let o = d.path().join("o");
    let conds = read(&o.join("conditions.csv"));
    assert_eq!(conds.lines().count(), 1 + 4, "{conds}");
    assert!(conds.lines().next().unwrap_or("").contains("variant,control.cooperation,sensing.target_range,runs"));
    assert_eq!(read(&o.join("runs.csv")).lines().count(), 1 + 20);
    let doc: serde_json::Value = serde_json::from_str(&read(&o.join("conditions.json"))).expect("json");
    assert_eq!(doc["complete"], true);
    let c0 = &doc["conditions"][0];
    for k in ["mean", "sd", "ci95_lo", "ci95_hi", "min", "median", "max"] {
        assert!(c0["arrived"][k].is_number(), "{k}: {c0}");
    }
    assert!(c0["arrived"]["ci95_lo"].as_f64() <= c0["arrived"]["mean"].as_f64());
    assert!(c0["arrival_curve"].as_array().is_some_and(|a| a.len() > 10));
    assert!(o.join("arrival_curves.png").exists() && o.join("arrivals_hist.png").exists());
}

#[test]
fn ctrl_c_keeps_every_finished_run() {
    let d = tmp();
    let mc = Spawned::new(d.path(), &["mc", "fig10", "--runs", "400", "--jobs", "1", "--out", "o"]);
    assert!(eventually(20.0, || d.path().join("o.partial").exists()), "did not start");
    std::thread::sleep(Duration::from_millis(1500));
    let _ = std::process::Command::new("kill").args(["-INT", &mc.pid().to_string()]).status();
    let out = mc.wait();
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    let runs = read(&d.path().join("o").join("runs.csv"));
    let rows = runs.lines().count() - 1;
    assert!(rows >= 1 && rows < 800, "{rows} rows");
    let doc: serde_json::Value =
        serde_json::from_str(&read(&d.path().join("o").join("conditions.json"))).expect("json");
    assert_eq!(doc["complete"], false);
    assert_eq!(doc["finished_runs"], rows);
}

#[test]
fn bad_monte_carlo_flags_are_refused() {
    let d = tmp();
    for (args, needle) in [
        (vec!["mc", "--runs", "0"], "--runs 0"),
        (vec!["mc", "--sweep", "control.k9=1,2"], "unknown key `control.k9`"),
        (vec!["mc", "--sweep", "dt="], "--sweep dt="),
        (vec!["mc", "--sweep", "dt=0.1,-1"], "dt = -1"),
        (vec!["mc", "--realtime", "10"], "only with --processes"),
        (vec!["mc", "--jobs", "0"], "--jobs 0"),
    ] {
        let o = swarm(d.path(), &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
}
