//! Warm agents (docs/monte-carlo.md, "Warm agents"): a study's agent processes serve run after
//! run of a condition, built anew from each run's spec, and each run writes the bytes of the
//! same seed run with fresh processes; an agent that fails in a run is replaced for the next;
//! one that keeps state across runs differs warm and cold; several MRVs per process.

use std::path::Path;

use crate::mc::{column, read};
use crate::python::python;
use crate::util::{eventually, stderr, swarm, swarm_ok, tmp};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

const FAULTY: &str = "tests/python/faulty_agent.py";
const REPORT: &str = "examples/python/report_agent.py";

/// `swarm mc fig10 --variant cooperation` over `runs` seeds of a 40 s run, with `extra`, into
/// `out`; its runs.csv.
fn study(dir: &Path, out: &str, runs: &str, extra: &[&str]) -> String {
    let mut args = vec!["mc", "fig10", "--variant", "cooperation", "--runs", runs, "--set", "duration=40"];
    args.extend(["--out", out, "-q"]);
    args.extend_from_slice(extra);
    swarm_ok(dir, &args);
    read(&dir.join(out).join("runs.csv"))
}

/// The `--agent-command` of `script` (repo-relative) under the test venv's Python.
fn python_command(py: &Path, script: &str, extra: &str) -> String {
    format!("{} {} {extra}", py.display(), repo().join(script).display())
}

/// The faulty agent with `fault`, tagged `tag` (what [`none_left`] looks for).
fn faulty(py: &Path, fault: &str, tag: &str) -> String {
    python_command(py, FAULTY, &format!("{fault} --tag {tag}"))
}

/// No process of the test's programs outlives its study (`marker` is in their command lines).
fn none_left(marker: &str) {
    let alive = || {
        std::fs::read_dir("/proc").into_iter().flatten().flatten().any(|e| {
            std::fs::read(e.path().join("cmdline")).is_ok_and(|c| String::from_utf8_lossy(&c).contains(marker))
        })
    };
    assert!(eventually(5.0, || !alive()), "a process of `{marker}` outlived its study");
}

/// The built-in agent: warm studies with one and two jobs (each worker's agents see the seeds
/// in another order) write the bytes of a cold one, and of the in-process engine.
#[test]
fn warm_studies_of_the_builtin_agent_write_the_bytes_of_cold_ones() {
    let d = tmp();
    let cold = study(d.path(), "cold", "5", &["--processes", "--cold"]);
    let warm = study(d.path(), "warm", "5", &["--processes"]);
    let jobs = study(d.path(), "jobs", "5", &["--processes", "--jobs", "2"]);
    let many = study(d.path(), "many", "5", &["--processes", "--agents-per-process", "20"]);
    let inproc = study(d.path(), "inproc", "5", &[]);
    assert_eq!(warm, cold);
    assert_eq!(jobs, cold, "another order of the seeds on each worker's agents");
    assert_eq!(many, cold, "20 MRVs per process");
    assert_eq!(inproc, cold, "lockstep processes are the in-process engine");
}

/// The Python report agent (forked from one fork server) and the C report controller: warm,
/// cold and 20 MRVs per process write the same bytes.
#[test]
fn warm_studies_of_the_python_agent_and_the_c_controller_write_the_bytes_of_cold_ones() {
    if let Some(py) = python() {
        let cmd = python_command(py, REPORT, "");
        let d = tmp();
        let cold = study(d.path(), "cold", "3", &["--agent-command", &cmd, "--cold"]);
        let warm = study(d.path(), "warm", "3", &["--agent-command", &cmd, "--jobs", "2"]);
        let many = study(d.path(), "many", "3", &["--agent-command", &cmd, "--agents-per-process", "20"]);
        let unforked = study(d.path(), "unforked", "3", &["--agent-command", &cmd, "--no-fork-server"]);
        assert_eq!(column(&warm, "arrived"), column(&cold, "arrived"), "{warm}\n{cold}");
        assert_eq!(warm, cold);
        assert_eq!(many, cold);
        assert_eq!(unforked, cold);
        none_left(REPORT);
    }
    let libs = tmp();
    let Some(lib) = crate::controllers::build(libs.path(), crate::controllers::C_REPORT, &[]) else { return };
    let d = tmp();
    let c = format!("--controller {}", lib.display());
    let cmd = format!("mrv-agent {c}");
    let cold = study(d.path(), "cold", "3", &["--agent-command", &cmd, "--cold"]);
    let warm = study(d.path(), "warm", "3", &["--agent-command", &cmd]);
    let inproc = study(d.path(), "inproc", "3", &[]);
    assert_eq!(column(&warm, "arrived"), column(&inproc, "arrived"), "the C law is the report's");
    assert_eq!(warm, cold);
}

/// An agent that dies at tick 10 in the runs of seeds 2 and 4: those runs alone say so
/// (`died`, `failed_mrvs`), a fresh process serves the run after each, the study equals its
/// cold twin, the closing line names the seeds, and `--strict` exits 3 with every file written.
#[test]
fn an_agent_that_dies_is_in_its_run_alone_and_replaced_for_the_next() {
    let Some(py) = python() else { return };
    let cmd = faulty(py, "--fault exit@10 --mrv 3 --seeds 2,4", "dies-in-its-run");
    let d = tmp();
    let base = ["mc", "fig10", "--variant", "cooperation", "--runs", "6", "--set", "duration=40"];
    let warm = swarm_ok(d.path(), &[&base[..], &["--agent-command", &cmd, "--out", "warm"]].concat());
    let runs = read(&d.path().join("warm/runs.csv"));
    assert_eq!(column(&runs, "died"), ["0", "1", "0", "1", "0", "0"], "{runs}");
    assert_eq!(column(&runs, "failed_mrvs"), ["0", "1", "0", "1", "0", "0"], "{runs}");
    let said = stderr(&warm);
    assert!(
        said.contains("2 of 6 runs of `variant=cooperation`") && said.contains("seeds 2, 4; see runs.csv"),
        "{said}"
    );
    let table = String::from_utf8_lossy(&warm.stdout);
    assert!(table.contains("| agent failures |") && table.contains("| 2 runs |"), "{table}");
    let conditions = read(&d.path().join("warm/conditions.csv"));
    assert_eq!(column(&conditions, "runs_with_agent_failures"), ["2"]);
    let cold = study(d.path(), "cold", "6", &["--agent-command", &cmd, "--cold"]);
    assert_eq!(runs, cold, "each run as with fresh processes");
    let strict =
        swarm(d.path(), &[&base[..], &["--agent-command", &cmd, "--out", "strict", "-q", "--strict"]].concat());
    assert_eq!(strict.status.code(), Some(3), "{}", stderr(&strict));
    assert!(stderr(&strict).contains("--strict: 2 runs had agent failures"), "{}", stderr(&strict));
    assert_eq!(read(&d.path().join("strict/runs.csv")), runs, "--strict writes every file first");
    let key = swarm(
        d.path(),
        &[&base[..], &["--agent-command", &cmd, "--out", "key", "-q"], &["--set", "faults.strict=true"]].concat(),
    );
    assert_eq!(key.status.code(), Some(3), "faults.strict = true is --strict: {}", stderr(&key));
    none_left("dies-in-its-run");
}

/// An agent whose module keeps state from one run to the next (a counter of the runs its
/// process served) gives other results warm than cold: comparing the two catches it.
#[test]
fn an_agent_that_keeps_state_across_runs_is_caught_by_cold() {
    let Some(py) = python() else { return };
    let cmd = faulty(py, "--fault leak@0", "keeps-state");
    let d = tmp();
    let warm = study(d.path(), "warm", "3", &["--agent-command", &cmd]);
    let cold = study(d.path(), "cold", "3", &["--agent-command", &cmd, "--cold"]);
    let (w, c) = (column(&warm, "rms_position"), column(&cold, "rms_position"));
    assert_ne!(warm, cold, "the leak shows");
    let lines = |s: &str| s.lines().map(String::from).collect::<Vec<_>>();
    assert_eq!(lines(&warm)[..2], lines(&cold)[..2], "the first run is the same ({w:?} {c:?})");
    assert_ne!(lines(&warm)[2..], lines(&cold)[2..], "later runs differ");
    none_left("keeps-state");
}

/// Told a next run follows, an agent that never says hello again is killed after
/// `faults.restart_join_s` and replaced: the study goes on and writes the cold bytes.
#[test]
fn an_agent_that_never_answers_the_boundary_is_replaced() {
    let Some(py) = python() else { return };
    let cmd = faulty(py, "--fault hang-next@0", "hangs-at-next");
    let d = tmp();
    let set = ["--set", "faults.restart_join_s=1"];
    let mut args = vec!["mc", "fig10", "--variant", "cooperation", "--runs", "3", "--set", "duration=20"];
    args.extend(["--agent-command", &cmd, "--out", "warm", "-q"]);
    args.extend(set);
    let o = swarm_ok(d.path(), &args);
    let said = stderr(&o);
    assert!(said.contains("did not say hello for the next run within faults.restart_join_s"), "{said}");
    let warm = read(&d.path().join("warm/runs.csv"));
    let mut cold_args = args.clone();
    cold_args.extend(["--cold"]);
    *cold_args.iter_mut().find(|a| **a == "warm").expect("out") = "cold";
    swarm_ok(d.path(), &cold_args);
    assert_eq!(warm, read(&d.path().join("cold/runs.csv")));
    assert_eq!(column(&warm, "failed_mrvs"), ["0", "0", "0"], "a replaced agent fails no run: {warm}");
    none_left("hangs-at-next");
}

/// What an agent prints under `swarm mc` names the run's condition and seed; `--deadline-ms`
/// is the world's deadline, as for `swarm run`; and the flags of processes need processes.
#[test]
fn agent_lines_name_their_run_and_the_deadline_is_a_flag() {
    let Some(py) = python() else { return };
    let d = tmp();
    let raise = faulty(py, "--fault raise@5 --mrv 3 --seeds 2", "says-its-run");
    let mut args = vec!["mc", "fig10", "--variant", "cooperation", "--runs", "2", "--set", "duration=10"];
    args.extend(["--agent-command", &raise, "--out", "said", "-q", "--jobs", "2"]);
    let said = stderr(&swarm_ok(d.path(), &args));
    let line = said.lines().find(|l| l.contains("step raised RuntimeError")).unwrap_or_else(|| panic!("{said}"));
    assert!(line.starts_with("[variant=cooperation seed 2, agent 3] "), "{line}");
    // A 2 s step against a 200 ms deadline: silent, and the run does not wait it out.
    let slow = faulty(py, "--fault slow:2000@3 --mrv 1", "says-its-run");
    let mut args = vec!["mc", "fig10", "--variant", "cooperation", "--runs", "1", "--set", "duration=4"];
    args.extend(["--agent-command", &slow, "--out", "slow", "-q", "--deadline-ms", "200"]);
    let t = std::time::Instant::now();
    swarm_ok(d.path(), &args);
    let runs = read(&d.path().join("slow/runs.csv"));
    assert_eq!(column(&runs, "silent"), ["1"], "{runs}");
    assert!(t.elapsed().as_secs_f64() < 60.0, "the 30 s default deadline was not used");
    for flag in ["--cold", "--no-fork-server"] {
        let o = swarm(d.path(), &["mc", "fig10", "--runs", "2", flag]);
        assert_eq!(o.status.code(), Some(2));
        assert!(stderr(&o).contains(&format!("{flag}: only with --processes")), "{}", stderr(&o));
    }
    let o = swarm(
        d.path(),
        &[
            "mc",
            "fig10",
            "--runs",
            "2",
            "--processes",
            "--agents-per-process",
            "4",
            "--set",
            "faults.crash_fraction=0.1",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("--agents-per-process 4: condition `variant=cooperation` draws crashes"),
        "{}",
        stderr(&o)
    );
    none_left("says-its-run");
}

/// Every per-run number is compared on the seeds, with its Wilcoxon p-value, and
/// `--table latex` writes the paper's table.
#[test]
fn every_metric_is_compared_and_the_table_is_latex_on_request() {
    let d = tmp();
    swarm_ok(d.path(), &["mc", "fig10", "--runs", "6", "--out", "m", "-q", "--table", "latex"]);
    let cmp = read(&d.path().join("m/comparisons.csv"));
    let metrics = column(&cmp, "metric");
    for m in ["arrived", "arrival_t50", "contact_pairs", "min_separation", "held_ticks", "failed_mrvs"] {
        assert!(metrics.iter().any(|x| x == m), "{m}: {cmp}");
    }
    let arrived = cmp.lines().nth(1).expect("a row");
    let p: f64 = column(&cmp, "wilcoxon_p")[0].parse().expect("a p-value for arrived");
    assert!(p > 0.0 && p <= 1.0, "{arrived}");
    let tex = read(&d.path().join("m/comparisons.tex"));
    assert!(tex.contains("\\begin{tabular}") && tex.contains("arrival\\_t50") && tex.contains("\\bottomrule"), "{tex}");
    assert!(!d.path().join("m/comparisons.md").exists());
}
