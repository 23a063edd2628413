//! `swarm mc`: reproducible whatever the number of jobs, the same statistics from real
//! processes in lockstep, sweeps, outputs, interruption and bad input.

use std::time::Duration;

use crate::util::{Spawned, eventually, stderr, swarm, swarm_ok, tmp};

pub(crate) fn read(p: &std::path::Path) -> String {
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

/// `--sweep realtime=…` runs each condition as real processes at its speed-up and reports the
/// applied-command ages and misses that the runs measured; lockstep conditions report none.
#[test]
fn a_realtime_sweep_measures_command_ages_per_condition() {
    let d = tmp();
    let args =
        ["mc", "fig10", "--variant", "cooperation", "--runs", "1", "--set", "swarm.count=6", "--set", "duration=20"];
    let mut ok = args.to_vec();
    ok.extend(["--processes", "--sweep", "realtime=lockstep,100", "--out", "rt"]);
    let out = swarm_ok(d.path(), &ok);
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("command age mean / p99 (ticks)") && table.contains("miss rate"), "{table}");
    let conds = read(&d.path().join("rt").join("conditions.csv"));
    let head: Vec<&str> = conds.lines().next().unwrap_or("").split(',').collect();
    let col = |row: usize, name: &str| -> String {
        let i = head.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}: {head:?}"));
        conds.lines().nth(row).unwrap_or("").split(',').nth(i).unwrap_or("").to_string()
    };
    assert_eq!(col(1, "realtime"), "lockstep");
    assert_eq!(col(1, "command_age_mean"), "", "lockstep measures no ages");
    assert_eq!(col(2, "realtime"), "100");
    let share: f64 = col(2, "stale_share").parse().expect("stale_share");
    let miss: f64 = col(2, "miss_rate").parse().expect("miss_rate");
    assert!((0.0..=1.0).contains(&share) && (0.0..=1.0).contains(&miss), "{conds}");
    let ages = read(&d.path().join("rt").join("command_ages.csv"));
    let ticks: u64 = ages
        .lines()
        .skip(1)
        .filter(|l| l.starts_with("1,"))
        .filter_map(|l| l.split(',').nth(2)?.parse::<u64>().ok())
        .sum();
    assert_eq!(ticks, 6 * 51, "every active agent-tick of the real-time run has an age: {ages}");

    for (extra, want) in [
        (vec!["--sweep", "realtime=50"], "only with --processes"),
        (vec!["--processes", "--sweep", "realtime=0"], "expected `lockstep` or a speed-up > 0"),
        (vec!["--processes", "--realtime", "50", "--sweep", "realtime=50"], "use one of the two"),
    ] {
        let mut bad = args.to_vec();
        bad.extend(extra);
        let o = swarm(d.path(), &bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
        assert!(stderr(&o).contains("--sweep realtime=") && stderr(&o).contains(want), "{bad:?}: {}", stderr(&o));
    }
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
    assert!((1..800).contains(&rows), "{rows} rows");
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

#[test]
fn shards_merge_into_the_unsharded_study() {
    let d = tmp();
    let common =
        ["mc", "fig10", "--runs", "7", "--set", "duration=40", "--sweep", "sensing.target_range=100,150", "-q"];
    let with = |extra: &[&str]| {
        let mut a = common.to_vec();
        a.extend(extra);
        swarm_ok(d.path(), &a);
    };
    with(&["--out", "whole"]);
    // Three shards, each with its own number of jobs, merged in another order.
    with(&["--shard", "1/3", "--jobs", "1", "--out", "s1"]);
    with(&["--shard", "2/3", "--jobs", "2", "--out", "s2"]);
    with(&["--shard", "3/3", "--out", "s3"]);
    let s2_runs = read(&d.path().join("s2").join("runs.csv"));
    let seeds: Vec<&str> = s2_runs.lines().skip(1).map(|l| l.split(',').nth(4).unwrap_or("")).collect();
    assert_eq!(seeds.len(), 4 * 2, "shard 2/3 of 7 runs: runs 1 and 4 in each of 4 conditions\n{s2_runs}");
    let s2: serde_json::Value =
        serde_json::from_str(&read(&d.path().join("s2").join("conditions.json"))).expect("json");
    assert_eq!(s2["shard"], serde_json::json!({ "index": 2, "count": 3 }));
    swarm_ok(d.path(), &["mc", "merge", "s3", "s1", "s2", "--out", "merged", "-q"]);
    let (w, m) = (d.path().join("whole"), d.path().join("merged"));
    for f in ["runs.csv", "conditions.csv", "arrival_curves.png", "arrivals_hist.png"] {
        let (a, b) = (std::fs::read(w.join(f)).expect(f), std::fs::read(m.join(f)).expect(f));
        assert!(a == b, "{f} differs between the unsharded run and the merge");
    }
    let json = |p: &std::path::Path| -> serde_json::Value {
        let mut v: serde_json::Value = serde_json::from_str(&read(&p.join("conditions.json"))).expect("json");
        let o = v.as_object_mut().expect("object");
        // How long it took and on how many threads is not a result.
        assert!(o.remove("wall_s").is_some_and(|w| w.as_f64().is_some_and(|w| w > 0.0)));
        assert!(o.remove("jobs").is_some());
        v
    };
    assert_eq!(json(&w), json(&m));
    assert!(!m.join("samples.bin").exists() && !w.join("samples.bin").exists());
}

#[test]
fn merge_refuses_what_is_not_one_whole_study() {
    let d = tmp();
    let shard = |i: &str, out: &str, extra: &[&str]| {
        let mut a = vec!["mc", "fig10", "--variant", "cooperation", "--runs", "4", "--set", "duration=10", "-q"];
        a.extend(["--shard", i, "--out", out]);
        a.extend(extra);
        swarm_ok(d.path(), &a);
    };
    shard("1/2", "a1", &[]);
    shard("2/2", "a2", &[]);
    shard("2/2", "seed7", &["--seed", "7"]);
    shard("2/3", "three", &[]);
    shard("2/2", "k1", &["--set", "control.k1=2"]);
    swarm_ok(
        d.path(),
        &["mc", "fig10", "--variant", "cooperation", "--runs", "2", "--set", "duration=10", "-q", "--out", "plain"],
    );
    std::fs::create_dir_all(d.path().join("torn")).expect("dir");
    std::fs::write(d.path().join("torn").join("samples.bin"), b"\x03\xff\xff").expect("write");
    for (args, needle) in [
        (vec!["mc", "merge", "a1"], "missing shard 2/2"),
        (vec!["mc", "merge", "a1", "a2", "a2"], "shard 2/2 is given twice"),
        (vec!["mc", "merge", "a1", "seed7"], "seed7: another study than a1: base seed 1 against 7"),
        (vec!["mc", "merge", "a1", "three"], "another shard count"),
        (vec!["mc", "merge", "a1", "k1"], "the resolved scenario of condition `variant=cooperation`"),
        (vec!["mc", "merge", "a1", "plain"], "plain/samples.bin: cannot read"),
        (vec!["mc", "merge", "a1", "torn"], "torn/samples.bin: not a readable shard file"),
        (vec!["mc", "merge", "a1", "a2", "--out", "a2"], "--out a2: is one of the shard folders"),
        (vec!["mc", "--shard", "0/4"], "--shard 0/4: expected I/N"),
        (vec!["mc", "--shard", "3"], "--shard 3: expected I/N"),
        (vec!["mc", "--runs", "2", "--shard", "3/3"], "--shard 3/3 with --runs 2: this shard has no run"),
    ] {
        let o = swarm(d.path(), &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{args:?}: {}", stderr(&o));
    }
    assert!(!d.path().join("out").exists(), "a refused merge wrote nothing");
    swarm_ok(d.path(), &["mc", "merge", "a2", "a1", "--out", "ok", "-q"]);
    assert_eq!(read(&d.path().join("ok").join("runs.csv")).lines().count(), 1 + 4);
}

/// The arrival-time quantiles say how fast the swarm gathers: half (four fifths) of the final
/// arrivals had first come within the radius by t50 (t80), and not before; unlike the first
/// arrival, which is an MRV that started inside the radius.
#[test]
fn arrival_time_quantiles_are_when_half_and_four_fifths_of_the_final_arrivals_were_in() {
    use mc::report::arrival_time_quantile;
    let s = crate::util::scenario("fig10", Some("cooperation"), &[]);
    let r = mc::run_in_process(&s).expect("run").result;
    let firsts: Vec<f64> =
        r.arrived_ids.iter().map(|&id| r.first_arrival_time[id as usize].expect("arrived")).collect();
    let a = firsts.len();
    assert!(a >= 10, "{a} arrived");
    for (q, need) in [(0.5, a.div_ceil(2)), (0.8, (4 * a).div_ceil(5))] {
        let t = arrival_time_quantile(&r, q).expect("some arrived");
        assert!(firsts.iter().filter(|f| **f <= t).count() >= need, "q {q}: by {t} s fewer than {need} of {a}");
        assert!(firsts.iter().filter(|f| **f < t).count() < need, "q {q}: {t} s is not the earliest such time");
    }
    let first = firsts.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(arrival_time_quantile(&r, 0.5).expect("t50") > first + 10.0, "t50 says more than the first arrival");
    assert!(arrival_time_quantile(&r, 0.5) <= arrival_time_quantile(&r, 0.8));
    // The columns are where docs/monte-carlo.md says.
    let d = tmp();
    swarm_ok(d.path(), &["mc", "fig10", "--runs", "2", "--set", "duration=60", "-q", "--out", "o"]);
    let head = read(&d.path().join("o/conditions.csv")).lines().next().unwrap_or_default().to_string();
    assert!(head.contains(",arrival_t80_mean_s,arrival_t80_ci95_lo,arrival_t80_ci95_hi,"), "{head}");
    assert!(head.ends_with(",stale_share,miss_rate,runs_with_agent_failures"), "{head}");
    let runs = read(&d.path().join("o/runs.csv"));
    let runs_head = runs.lines().next().unwrap_or_default();
    assert!(
        runs_head.ends_with(
            ",arrival_t50,arrival_t80,command_age_mean,miss_rate,program,dropped,held_ticks,faulty,died,silent,restarted,failed_mrvs"
        ),
        "{runs_head}"
    );
}

/// The `--agent-command` value that runs the lean agent as "your own" program.
fn lean_agent() -> String {
    format!("{} --run {{run}} --id {{id}}", env!("CARGO_BIN_EXE_mrv-agent"))
}

/// The cells of one CSV line (quoted cells may hold commas).
pub(crate) fn cells(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted) = (Vec::new(), String::new(), false);
    for ch in line.chars() {
        match ch {
            '"' => quoted = !quoted,
            ',' if !quoted => out.push(std::mem::take(&mut cur)),
            _ => cur.push(ch),
        }
    }
    out.push(cur);
    out
}

/// Column `name` of every data row of a CSV text.
pub(crate) fn column(csv: &str, name: &str) -> Vec<String> {
    let head = cells(csv.lines().next().unwrap_or(""));
    let i = head.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}: {head:?}"));
    csv.lines().skip(1).map(|l| cells(l).get(i).cloned().unwrap_or_default()).collect()
}

/// `swarm mc` runs your own program over seeds, as a condition beside the built-in agent and
/// paired with it on the seeds, in parallel; each run's arrivals are those of `swarm run` with
/// the same seed and program.
#[test]
fn your_own_agent_runs_in_monte_carlo_paired_with_the_builtin_one() {
    let d = tmp();
    let lean = lean_agent();
    let named = format!("lean={lean}");
    let common = ["mc", "fig10", "--variant", "cooperation", "--runs", "2", "--set", "duration=30", "--seed", "5"];
    let mut args = common.to_vec();
    args.extend(["--agent", &named, "--sweep", "agent=builtin,lean", "--jobs", "2", "--out", "m"]);
    let out = swarm_ok(d.path(), &args);
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("paired on the seeds") && table.contains("agent: lean − builtin | 2 | +0.00"), "{table}");
    let runs = read(&d.path().join("m/runs.csv"));
    assert_eq!(column(&runs, "agent"), ["builtin", "builtin", "lean", "lean"], "{runs}");
    let programs = column(&runs, "program");
    assert_eq!(programs[..2], ["builtin", "builtin"], "{runs}");
    assert!(programs[2..].iter().all(|p| p.contains("mrv-agent --run {run} --id {id}")), "{runs}");
    let arrived = column(&runs, "arrived");
    assert_eq!(arrived[..2], arrived[2..], "the same program on the same seeds: {runs}");
    let cmp = read(&d.path().join("m/comparisons.csv"));
    // One row per metric of runs.csv (arrived first), each paired on both seeds and equal.
    let metrics = column(&cmp, "metric");
    assert_eq!(metrics[0], "arrived", "{cmp}");
    assert!(metrics.len() >= 20 && metrics.contains(&"min_separation".to_string()), "{cmp}");
    assert!(column(&cmp, "key").iter().all(|k| k == "agent"));
    assert!(column(&cmp, "pairs").iter().all(|p| p == "2"), "{cmp}");
    assert!(column(&cmp, "mean_difference").iter().all(|m| m == "0"), "{cmp}");
    assert!(column(&cmp, "wilcoxon_p").iter().all(String::is_empty), "no difference, no test: {cmp}");
    let doc: serde_json::Value = serde_json::from_str(&read(&d.path().join("m/conditions.json"))).expect("json");
    assert_eq!(doc["comparisons"][0]["ci95_lo"], 0.0, "{}", doc["comparisons"]);
    assert_eq!(doc["jobs"], 2);

    // `--agent-command` for every run; a run equals `swarm run` of its seed.
    let mut args = common.to_vec();
    args.extend(["--agent-command", &lean, "--out", "own", "-q"]);
    swarm_ok(d.path(), &args);
    let own = read(&d.path().join("own/runs.csv"));
    assert_eq!(column(&own, "seed"), ["5", "6"]);
    let g = crate::util::RunGuard::new();
    swarm_ok(
        d.path(),
        &[
            "run",
            "fig10",
            "--variant",
            "cooperation",
            "--set",
            "duration=30",
            "--seed",
            "6",
            "--agent-command",
            &lean,
            "--run",
            &g.id,
            "--out",
            "single",
            "-q",
        ],
    );
    g.assert_clean();
    let single = crate::util::summary(&d.path().join("single"));
    assert_eq!(column(&own, "arrived")[1], single["result"]["arrived"].to_string(), "{own}");
}

#[test]
fn bad_agent_flags_of_monte_carlo_are_refused() {
    let d = tmp();
    let lean = lean_agent();
    let a = format!("a={lean}");
    for (args, needle) in [
        (vec!["--sweep", "agent=builtin,nope"], "--sweep agent=nope: no agent is named `nope`"),
        (vec!["--agent", &a, "--agent", &a, "--sweep", "agent=a"], "the name `a` is defined twice"),
        (vec!["--agent", &a], "--agent a=…: defined but not in --sweep agent="),
        (vec!["--agent", "builtin=x", "--sweep", "agent=builtin"], "`builtin` is the built-in agent's name"),
        (
            vec!["--agent-command", "/no/such/agent"],
            "--agent-command /no/such/agent: `/no/such/agent`: no such executable program",
        ),
        (
            vec!["--agent-command", "/no/such/agent", "--shard", "1/2"],
            "every machine that runs a shard needs the program",
        ),
        (vec!["--agent-command", "40..41=/bin/true"], "agent 41 does not exist"),
    ] {
        let mut all = vec!["mc", "fig10", "--runs", "2"];
        all.extend(args.iter().copied());
        let o = swarm(d.path(), &all);
        assert_eq!(o.status.code(), Some(2), "{all:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{all:?}: {}", stderr(&o));
    }
    // A program that cannot be an agent stops the study at its first run, with the cause.
    let o = swarm(
        d.path(),
        &["mc", "fig10", "--variant", "cooperation", "--runs", "50", "--agent-command", "/bin/false", "-q"],
    );
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("condition `variant=cooperation`, run 0 (seed 1)"), "{err}");
    assert_eq!(err.matches("condition `").count(), 1, "one run's failure, said once: {err}");
}
