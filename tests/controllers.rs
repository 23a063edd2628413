//! C and C++ controllers (`mrv-agent --controller LIB.so`, `swarm run --controller`): the
//! examples are built here with the system's `cc` and `c++` (and CMake where it is installed),
//! the report's law in C and C++ writes the bytes of `swarm sim` and of the Python report
//! agent, and a library's crash, bad reply, failed step, endless step and refusal are each what
//! they are for any agent. Outside CI a missing compiler is a skip with a message.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::util::*;

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `cc` or `c++` if it runs; in CI its absence fails the test.
fn compiler(name: &str) -> Option<&'static str> {
    let exe: &'static str = if name == "c" { "cc" } else { "c++" };
    if Command::new(exe).arg("--version").output().is_ok_and(|o| o.status.success()) {
        return Some(exe);
    }
    assert!(std::env::var("CI").is_err(), "CI must have `{exe}` for the controller tests");
    eprintln!("skipped: no `{exe}`: the controller tests build their libraries with it");
    None
}

/// Builds `src` (relative to the checkout) as a shared library in `dir`, the way the examples'
/// comments say: `-O2 -ffp-contract=off -shared -fPIC -I ipc/include`, warnings as errors.
pub(crate) fn build(dir: &Path, src: &str, extra: &[&str]) -> Option<PathBuf> {
    let cpp = src.ends_with(".cpp");
    let exe = compiler(if cpp { "c++" } else { "c" })?;
    let name = Path::new(src).file_stem().expect("a file name").to_string_lossy().into_owned();
    let out = dir.join(format!("lib{name}{}.so", extra.join("").replace(['-', '='], "_")));
    let mut c = Command::new(exe);
    if cpp {
        c.args(["-std=c++17", "-fvisibility=hidden"]);
    }
    let o = c
        .args(["-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC", "-I"])
        .arg(repo().join("ipc/include"))
        .args(extra)
        .arg("-o")
        .arg(&out)
        .arg(repo().join(src))
        .arg("-lm")
        .output()
        .expect("run the compiler");
    assert!(o.status.success(), "{exe} {src}:\n{}", String::from_utf8_lossy(&o.stderr));
    Some(out)
}

pub(crate) const C_REPORT: &str = "examples/c/report_controller.c";
const CPP_REPORT: &str = "examples/cpp/report_controller.cpp";
const FAULTY: &str = "tests/c/faulty_controller.c";

/// The report's truth-mode law in C on fig10 (cooperation): the bytes of `swarm sim`, and of
/// examples/python/report_agent.py where Python is here (the reference); then half the
/// swarm in C++ and half in C, one run.
#[test]
fn the_c_and_cpp_report_controllers_write_the_bytes_of_swarm_sim_and_the_python_agent() {
    let libs = tmp();
    let (Some(c), Some(cpp)) = (build(libs.path(), C_REPORT, &[]), build(libs.path(), CPP_REPORT, &[])) else {
        return;
    };
    let fig10 = ["fig10", "--variant", "cooperation"];
    let (d, s) = run_equals_sim(&fig10, &["--controller", &c.display().to_string()], &[]);
    assert_eq!(s["processes"]["agents"][0]["program"], format!("mrv-agent --controller {}", c.display()));
    assert!(s["result"]["arrived"].as_u64().unwrap_or(0) > 20, "{}", s["result"]);
    if let Some(py) = crate::python::python() {
        let g = RunGuard::new();
        let cmd = format!("{} {}", py.display(), repo().join("examples/python/report_agent.py").display());
        let args = [&["run"][..], &fig10[..], &["--run", &g.id, "--out", "py", "-q", "--agent-command", &cmd]].concat();
        swarm_ok(d.path(), &args);
        g.assert_clean();
        assert_same_run(&d.path().join("run"), &d.path().join("py"));
    }
    let halves = [format!("0..19={}", cpp.display()), format!("20..39={}", c.display())];
    run_equals_sim(&fig10, &["--controller", &halves[0], "--controller", &halves[1]], &[]);
}

/// Issue 55: the C++ example built with `-DREPORT_TELEMETRY` declares `nearest` [m] through the
/// wrapper's `declare`; its MRVs move as `swarm sim`'s and the values reach `telemetry.csv`.
#[test]
fn the_cpp_example_declares_a_value_of_its_own() {
    let libs = tmp();
    let Some(cpp) = build(libs.path(), CPP_REPORT, &["-DREPORT_TELEMETRY"]) else { return };
    let d = tmp();
    let g = RunGuard::new();
    let lib = cpp.display().to_string();
    let run =
        ["run", "fig10", "--variant", "cooperation", "--set", "duration=40", "--run", &g.id, "--out", "run", "-q"];
    swarm_ok(d.path(), &[&run[..], &["--controller", &lib]].concat());
    g.assert_clean();
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--set", "duration=40", "--out", "sim", "-q"]);
    for f in ["txy", "est_txy", "arrived"] {
        let (a, b) = (std::fs::read(d.path().join("run").join(f)), std::fs::read(d.path().join("sim").join(f)));
        assert!(a.expect(f) == b.expect(f), "{f} differs from swarm sim's");
    }
    let s = crate::util::summary(&d.path().join("run"));
    assert_eq!(s["telemetry"]["declarations"][0]["values"], serde_json::json!([{"name": "nearest", "unit": "m"}]));
    swarm_ok(d.path(), &["export", "run", "--telemetry", "-q"]);
    let csv = std::fs::read_to_string(d.path().join("run/telemetry.csv")).expect("telemetry.csv");
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("tick,time,id,nearest"));
    let first: Vec<&str> = lines.next().expect("a row").split(',').collect();
    assert_eq!(first[..3], ["0", "0.0", "0"]);
    let nearest: f64 = first[3].parse().expect("a range");
    assert!(nearest > 0.0 && nearest < 100.0, "{nearest}");
    assert_eq!(csv.lines().count(), 1 + 40 * 101, "a row per tick and MRV");
}

/// `control.cooperation = "relay"`: the C library reads its neighbours' hop counts from the
/// inbox and sends its own, as the Rust agent does.
#[test]
fn the_c_report_controller_relays_as_the_rust_agent_does() {
    let libs = tmp();
    let Some(c) = build(libs.path(), C_REPORT, &[]) else { return };
    let (_, s) = run_equals_sim(&["relay", "--variant", "relay"], &["--controller", &c.display().to_string()], &[]);
    assert!(s["result"]["messages"]["sent"].as_u64().unwrap_or(0) > 10_000, "{}", s["result"]["messages"]);
}

/// examples/cpp/CMakeLists.txt builds the library a user would (where CMake is installed;
/// `.ci/run` installs it).
#[test]
fn the_cmake_example_builds_a_library_mrv_agent_loads() {
    if Command::new("cmake").arg("--version").output().is_err() {
        assert!(std::env::var("CI").is_err(), "CI must have cmake for the CMake example");
        eprintln!("skipped: no cmake (examples/cpp/CMakeLists.txt is built with c++ directly in the other tests)");
        return;
    }
    let d = tmp();
    let build_dir = d.path().join("build");
    let configure = Command::new("cmake")
        .arg("-S")
        .arg(repo().join("examples/cpp"))
        .arg("-B")
        .arg(&build_dir)
        .output()
        .expect("cmake");
    assert!(configure.status.success(), "cmake -S examples/cpp:\n{}", String::from_utf8_lossy(&configure.stderr));
    let b = Command::new("cmake").arg("--build").arg(&build_dir).output().expect("cmake --build");
    assert!(
        b.status.success(),
        "cmake --build:\n{}{}",
        String::from_utf8_lossy(&b.stdout),
        String::from_utf8_lossy(&b.stderr)
    );
    let lib = build_dir.join("libreport_controller.so");
    let o =
        Command::new(env!("CARGO_BIN_EXE_mrv-agent")).arg("--controller").arg(&lib).arg("--check").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("a controller library (ABI 2"), "{o:?}");
}

/// fig10 (cooperation) with 3 MRVs for `duration` s, every MRV run by the faulty library and
/// MRV 1 making the mistake `fault`.
fn run_faulty(lib: &Path, fault: &str, flags: &[&str], duration: &str) -> (std::process::Output, tempfile::TempDir) {
    let d = tmp();
    let g = RunGuard::new();
    let duration = format!("duration={duration}");
    let lib = lib.display().to_string();
    let mut args = vec!["run", "fig10", "--variant", "cooperation", "--set", "swarm.count=3", "--set", &duration];
    args.extend_from_slice(&["--set", "comms.message_bytes=4", "--run", &g.id, "--out", "out", "--controller", &lib]);
    args.extend_from_slice(flags);
    let mut c = Command::new(swarm_exe());
    c.current_dir(d.path()).args(&args).env("MRV_FAULT", fault).env("MRV_FAULT_MRV", "1");
    let o = c.output().expect("run swarm");
    g.assert_clean();
    (o, d)
}

fn events(d: &tempfile::TempDir) -> String {
    std::fs::read_to_string(d.path().join("out/events.csv")).expect("events.csv")
}

/// A reply the world would drop and a step that returns an error are held by mrv-agent, as the
/// Python kit holds them: said with the MRV, the tick and the field, counted in the results,
/// and the agent ends with 4.
#[test]
fn a_bad_reply_or_a_failed_step_is_held_said_and_counted() {
    let libs = tmp();
    let Some(lib) = build(libs.path(), FAULTY, &[]) else { return };
    for (fault, why, line) in [
        (
            "nan@100",
            "non_finite",
            "mrv-agent: MRV 1, tick 100: reply.track_rates[0] = NaN: non_finite; holding the last valid reply",
        ),
        ("mode@100", "bad_mode", "mrv-agent: MRV 1, tick 100: reply.mode = 9: bad_mode"),
        ("long@100", "message_too_long", "reply.message_len = 10 (comms.message_bytes = 4): message_too_long"),
        ("error@100", "step_error", "mrv-agent: MRV 1, tick 100: mrv_controller_step returned 7: step_error"),
    ] {
        let (o, d) = run_faulty(&lib, fault, &["--strict"], "60");
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(3), "{fault}: --strict counts the hold: {err}");
        assert!(err.contains(line), "{fault}: expected `{line}` in:\n{err}");
        assert!(
            err.contains(&format!("mrv-agent: MRV 1: 1 tick held the last valid reply (1 {why}) (exit 4)")),
            "{err}"
        );
        let s = summary(&d.path().join("out"));
        let a = &s["processes"]["agents"][1];
        assert_eq!((a["ended"].as_str(), a["held_ticks"].as_u64()), (Some("exit 4"), Some(1)), "{fault}: {a}");
        assert_eq!(a["ticks_answered"], 151, "{fault}: the held reply answered tick 100");
        assert_eq!(s["result"]["faults"]["held"], 1, "{fault}");
        let ev = events(&d);
        assert!(ev.contains(&format!("100,40.0,1,held,{why},,100\n")), "{fault}: {ev}");
        assert!(ev.contains(",1,ended,exit 4,,\n"), "{fault}: {ev}");
    }
}

/// A SIGSEGV in the library is its MRV's death, found and recorded as any; the others run on.
#[test]
fn a_crash_in_the_library_is_the_mrvs_death() {
    let libs = tmp();
    let Some(lib) = build(libs.path(), FAULTY, &[]) else { return };
    let (o, d) = run_faulty(&lib, "segv@50", &[], "60");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("agent 1: tick 50 (t = 20.0 s): died: signal 11"), "{err}");
    let s = summary(&d.path().join("out"));
    assert_eq!(s["result"]["faults"]["died"], 1);
    assert_eq!(s["processes"]["agents"][1]["ticks_answered"], 50);
    assert_eq!(s["processes"]["agents"][0]["ticks_answered"], 151, "the others run on");
    assert!(events(&d).contains("50,20.0,1,died,waitpid,"), "{}", events(&d));
}

/// A step that never returns is silence: the deadline finds it, the MRV is frozen, and the
/// stuck process (which cannot act on SIGTERM inside the library) is killed at the end.
#[test]
fn a_controller_that_never_returns_is_silent() {
    let libs = tmp();
    let Some(lib) = build(libs.path(), FAULTY, &[]) else { return };
    let (o, d) = run_faulty(&lib, "hang@50", &["--deadline-ms", "200"], "60");
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("agent 1: tick 50 (t = 20.0 s): silent"), "{err}");
    let s = summary(&d.path().join("out"));
    assert_eq!(s["result"]["faults"]["silent"], 1);
    assert_eq!(s["result"]["frozen_at_end"], serde_json::json!([1]));
    assert_eq!(s["processes"]["agents"][1]["ended"], "signal 9 (killed at shutdown)");
}

/// What cannot run is refused before any agent starts, exit 2, in one line naming the file:
/// no such file, not a library, a library without the ABI, one of another ABI version; a
/// controller's own refusal (from `mrv_controller_new`) names the MRV and its reason.
#[test]
fn a_library_that_cannot_run_is_refused_naming_the_file() {
    let libs = tmp();
    let (Some(other_abi), Some(faulty)) =
        (build(libs.path(), FAULTY, &["-DFAULTY_ABI=99"]), build(libs.path(), FAULTY, &[]))
    else {
        return;
    };
    let text = libs.path().join("text.so");
    std::fs::write(&text, "not a library\n").unwrap();
    let libm = ["/lib/x86_64-linux-gnu/libm.so.6", "/lib/aarch64-linux-gnu/libm.so.6", "/lib64/libm.so.6"]
        .into_iter()
        .find(|p| Path::new(p).exists());
    let mut cases = vec![
        (libs.path().join("missing.so"), "missing.so: No such file or directory".to_string()),
        (text.clone(), format!("--controller {}: cannot load it:", text.display())),
        (
            other_abi.clone(),
            format!(
                "--controller {}: built against controller ABI 99; this mrv-agent calls ABI 2",
                other_abi.display()
            ),
        ),
    ];
    if let Some(m) = libm {
        cases.push((m.into(), "does not export `mrv_controller_abi_version`".into()));
    }
    for (lib, needle) in &cases {
        let d = tmp();
        let o = swarm(d.path(), &["run", "fig10", "--out", "x", "-q", "--controller", &lib.display().to_string()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{}: {err}", lib.display());
        assert!(
            err.contains(needle.as_str()) && err.lines().count() == 1,
            "{}: expected `{needle}` in one line:\n{err}",
            lib.display()
        );
        assert!(!d.path().join("x").exists(), "nothing written");
        let o =
            Command::new(env!("CARGO_BIN_EXE_mrv-agent")).arg("--controller").arg(lib).arg("--check").output().unwrap();
        assert_eq!(o.status.code(), Some(2), "mrv-agent --check {}", lib.display());
        assert!(stderr(&o).contains(needle.as_str()), "{}", stderr(&o));
    }
    let (o, _d) = run_faulty(&faulty, "declare", &[], "10");
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "a declaration the rules refuse is bad input: {err}");
    let needle = format!(
        "--controller {}: MRV 1: mrv_controller_declare: values[0].name \"Hops\": expected 1 to 24 bytes of a-z, 0-9 and _, starting with a letter",
        faulty.display()
    );
    assert!(err.contains(&needle), "{needle}\n{err}");
    let (o, _d) = run_faulty(&faulty, "refuse", &[], "10");
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "a refusal by mrv_controller_new is bad input: {err}");
    assert!(
        err.contains(&format!(
            "--controller {}: refused MRV 1: this controller refuses MRV 1 (MRV_FAULT=refuse)",
            faulty.display()
        )),
        "{err}"
    );
}

/// `--agent-command 'mrv-agent --controller LIB'` runs too (the lean agent found beside
/// `swarm`, its run and id from MRV_RUN and MRV_ID), and gives the same bytes.
#[test]
fn mrv_agent_with_a_controller_runs_as_an_agent_command() {
    let libs = tmp();
    let Some(c) = build(libs.path(), C_REPORT, &[]) else { return };
    let cmd = format!("20..39=mrv-agent --controller {}", c.display());
    let (_, s) = run_equals_sim(&["fig10", "--variant", "cooperation"], &["--agent-command", &cmd], &[]);
    let program = s["processes"]["agents"][20]["program"].as_str().unwrap_or_default().to_string();
    assert!(program.ends_with(&format!("mrv-agent --controller {}", c.display())), "{program}");
}

/// In Monte Carlo a controller library is a condition like any agent program: paired with the
/// built-in agent on the same seeds, the report's law in C differs by nothing.
#[test]
fn a_controller_library_is_a_monte_carlo_condition() {
    let libs = tmp();
    let Some(c) = build(libs.path(), C_REPORT, &[]) else { return };
    let d = tmp();
    let agent = format!("c=mrv-agent --controller {}", c.display());
    let args =
        ["mc", "fig10", "--variant", "cooperation", "--runs", "2", "--agent", &agent, "--sweep", "agent=builtin,c"];
    swarm_ok(d.path(), &[&args[..], &["--out", "mc", "-q"]].concat());
    let csv = std::fs::read_to_string(d.path().join("mc/comparisons.csv")).expect("comparisons.csv");
    let row = csv.lines().nth(1).expect("one comparison");
    assert!(row.ends_with(",agent,builtin,c,2,0,0,0.0,0.0,arrived,32,32,,0"), "{csv}");
}

/// Live (not zombie) processes whose command line names `part`.
fn live_with(part: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").expect("/proc").flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else { continue };
        if let Ok(cmd) = std::fs::read(e.path().join("cmdline"))
            && String::from_utf8_lossy(&cmd).contains(part)
        {
            out.push(pid);
        }
    }
    out
}

/// `swarm run` of 3 MRVs with the faulty library for every MRV, its load making `load` and
/// MRV 1 making `fault`.
fn run_loading(lib: &Path, load: &str, fault: &str, flags: &[&str]) -> (std::process::Output, tempfile::TempDir) {
    let d = tmp();
    let g = RunGuard::new();
    let lib = lib.display().to_string();
    let mut args = vec!["run", "fig10", "--set", "swarm.count=3", "--set", "duration=20", "--run", &g.id];
    args.extend_from_slice(&["--out", "out", "-q", "--controller", &lib]);
    args.extend_from_slice(flags);
    let o = Command::new(swarm_exe())
        .current_dir(d.path())
        .args(&args)
        .env("MRV_LOAD_FAULT", load)
        .env("MRV_FAULT", fault)
        .env("MRV_FAULT_MRV", "1")
        .output()
        .expect("run swarm");
    g.assert_clean();
    (o, d)
}

/// Issue 52: a controller library is a stranger's code from its first instruction. A load that
/// never returns is killed at the join timeout (in `--check`, before any agent starts) with one
/// line naming the library, and SIGTERM stops the world during it; a load or a step that forks
/// neither stalls the start nor leaves a process behind: the child is killed with its agent and
/// the agent's end says so (an `ended` row, `--strict` 3); a load that prints megabytes without
/// a newline is no reason to fail; an endless `mrv_controller_new` is named at the join timeout.
#[test]
fn a_controller_library_is_bounded_from_its_first_call() {
    let libs = tmp();
    let Some(lib) = build(libs.path(), FAULTY, &[]) else { return };
    let path = lib.display().to_string();
    let none_left = |what: &str| {
        let t = std::time::Instant::now();
        while !live_with(&path).is_empty() && t.elapsed() < std::time::Duration::from_secs(3) {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        assert_eq!(live_with(&path), Vec::<u32>::new(), "{what}: processes of the library remain");
    };

    let (o, d) = run_loading(&lib, "loop", "", &["--join-timeout", "2"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("--controller {path}: loading the library did not return within 2 s")), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!d.path().join("out").exists());
    none_left("a load that never returns");

    // SIGTERM during the check: the world stops (130) and the check goes with it.
    let d = tmp();
    let g = RunGuard::new();
    let child = Command::new(swarm_exe())
        .current_dir(d.path())
        .args(["run", "fig10", "-q", "--out", "out", "--run", &g.id, "--controller", &path])
        .env("MRV_LOAD_FAULT", "loop")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn swarm");
    let t = std::time::Instant::now();
    while live_with(&format!("{path}\0--check")).is_empty() && t.elapsed() < std::time::Duration::from_secs(20) {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
    let o = child.wait_with_output().expect("wait");
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(stderr(&o).contains(&format!("interrupted while checking --controller {path}")), "{}", stderr(&o));
    g.assert_clean();
    none_left("SIGTERM during the check");

    // A load that forks: the run is not held, and every agent's child is killed and said.
    let (o, d) = run_loading(&lib, "fork", "", &["--strict"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(err.contains("agent 1: ended with exit 0; left 1 process behind (killed) after the run's stop"), "{err}");
    let ev = std::fs::read_to_string(d.path().join("out/cooperation/events.csv")).expect("events.csv");
    for id in 0..3 {
        assert!(ev.contains(&format!(",{id},ended,exit 0; left 1 process behind (killed),,")), "{ev}");
    }
    none_left("a load that forks");

    // A step that forks at tick 20: MRV 1's agent alone is said.
    let (o, d) = run_loading(&lib, "", "fork@20", &["--strict"]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let ev = std::fs::read_to_string(d.path().join("out/cooperation/events.csv")).expect("events.csv");
    assert_eq!(ev.matches(",ended,").count(), 1, "{ev}");
    assert!(ev.contains(",1,ended,exit 0; left 1 process behind (killed),,"), "{ev}");
    none_left("a step that forks");

    // 8 MB on each stream without a newline, at load: the run is what it is.
    let (o, _d) = run_loading(&lib, "spew", "", &[]);
    assert!(o.status.success(), "{:?}", o.status);
    none_left("a load that prints");

    // An endless mrv_controller_new: the join timeout names the library.
    let (o, _d) = run_loading(&lib, "", "loop-new", &["--join-timeout", "2"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "agents [1] did not join within 2 s; agent 1 runs --controller {path}: its load or mrv_controller_new did not return"
        )),
        "{err}"
    );
    none_left("an endless mrv_controller_new");
}
