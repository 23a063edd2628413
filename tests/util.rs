//! Shared test helpers: a fresh directory per test, the `swarm` binary, scenario loading.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use model::Scenario;
use mrv_swarm::cli::ScenarioArgs;
use mrv_swarm::scenario_source::load;

/// The `swarm` executable under test.
pub fn swarm_exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_swarm"))
}

/// A fresh temporary directory, removed on drop.
pub fn tmp() -> tempfile::TempDir {
    tempfile::Builder::new().prefix("mrv-test-").tempdir().expect("temp dir")
}

/// Runs `swarm args…` in `cwd` and returns its output.
pub fn swarm(cwd: &Path, args: &[&str]) -> Output {
    Command::new(swarm_exe()).args(args).current_dir(cwd).output().expect("run swarm")
}

/// Runs `swarm args…` and fails the test with its stderr unless it succeeds.
pub fn swarm_ok(cwd: &Path, args: &[&str]) -> Output {
    let out = swarm(cwd, args);
    assert!(
        out.status.success(),
        "swarm {args:?} failed ({:?}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The stderr of a run as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A built-in scenario (one variant, or the base), with `--set` overrides.
pub fn scenario(name: &str, variant: Option<&str>, set: &[&str]) -> Scenario {
    let args = ScenarioArgs {
        scenario: Some(name.to_string()),
        seed: None,
        set: set.iter().map(|s| s.to_string()).collect(),
        noise: None,
        initial: None,
        variant: variant.map(String::from),
    };
    let l = load(&args).unwrap_or_else(|e| panic!("{name}: {e:#}"));
    l.runs[0].1.clone()
}

/// Reads `summary.json` of a run folder.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary parses")
}

/// The files of a run folder that must be identical between engines and repetitions.
pub const DETERMINISTIC_FILES: [&str; 6] = ["arrived", "txy", "est_txy", "diff_txy", "xy", "run.bin"];

/// Asserts that two run folders hold the same deterministic bytes (and the same `result`).
pub fn assert_same_run(a: &Path, b: &Path) {
    for f in DETERMINISTIC_FILES {
        let (x, y) = (std::fs::read(a.join(f)), std::fs::read(b.join(f)));
        let (x, y) = (
            x.unwrap_or_else(|e| panic!("{}: {e}", a.join(f).display())),
            y.unwrap_or_else(|e| panic!("{}: {e}", b.join(f).display())),
        );
        if x != y {
            let first = x.iter().zip(&y).position(|(p, q)| p != q).unwrap_or(x.len().min(y.len()));
            panic!(
                "{f} differs between {} and {} (sizes {} / {}, first difference at byte {first})",
                a.display(),
                b.display(),
                x.len(),
                y.len()
            );
        }
    }
    assert_eq!(summary(a)["result"], summary(b)["result"], "summary.json result differs");
}
