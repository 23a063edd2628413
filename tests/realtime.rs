//! Real-time soak: many short real-time runs at several speed-ups, each under a watchdog. A run
//! that does not end in time fails the test with the kernel stack and the current syscall of
//! every process of the run (the hang of issue 13 showed as the world and all agents asleep in
//! `recvfrom`), then the guard kills what is left. No timing is asserted: the watchdog allows
//! minutes for seconds of work, so only a hang trips it.

use std::time::{Duration, Instant};

use crate::util::{RunGuard, Spawned, stderr, summary, tmp};

/// What the kernel says each process of the run is doing: its threads' kernel stacks (root
/// only), wait channels and current syscalls.
fn stacks(guard: &RunGuard) -> String {
    let mut out = String::new();
    for pid in guard.processes() {
        let cmd = std::fs::read(format!("/proc/{pid}/cmdline"))
            .map(|c| String::from_utf8_lossy(&c).replace('\0', " "))
            .unwrap_or_default();
        out.push_str(&format!("--- pid {pid}: {cmd}\n"));
        let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { continue };
        for t in tasks.flatten() {
            let p = t.path();
            let read = |f: &str| std::fs::read_to_string(p.join(f)).unwrap_or_else(|e| format!("({f}: {e})"));
            out.push_str(&format!(
                "  thread {} {}: wchan {} | syscall {}\n{}",
                t.file_name().to_string_lossy(),
                read("comm").trim(),
                read("wchan").trim(),
                read("syscall").trim(),
                read("stack").lines().map(|l| format!("    {l}\n")).collect::<String>()
            ));
        }
    }
    out
}

/// Runs fig10 in real time at `speedup` for `ticks` ticks; fails with the stacks of the run's
/// processes if it has not ended after `watchdog`.
fn soak_run(speedup: f64, ticks: u64, watchdog: Duration) {
    let dir = tmp();
    let guard = RunGuard::new();
    let out = dir.path().join("out");
    let duration = format!("duration={}", ticks as f64 * 0.4);
    let speed = speedup.to_string();
    let out_s = out.display().to_string();
    let args = [
        "run",
        "fig10",
        "--variant",
        "cooperation",
        "--realtime",
        &speed,
        "--run",
        &guard.id,
        "--set",
        &duration,
        "--set",
        "output.figures=[]",
        "--out",
        &out_s,
        "-q",
    ];
    let mut child = Spawned::new(dir.path(), &args);
    let started = Instant::now();
    while started.elapsed() < watchdog {
        if let Some(status) = child.try_wait() {
            let o = child.wait();
            assert!(status.success(), "real time at {speedup}× failed ({status}):\n{}", stderr(&o));
            let s = summary(&out);
            assert_eq!(s["result"]["last_tick"], ticks, "real time at {speedup}× did not run every tick");
            guard.assert_clean();
            return;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let stacks = stacks(&guard);
    panic!("real time at {speedup}× ({ticks} ticks) still running after {watchdog:?}: a hang. Stacks:\n{stacks}");
}

#[test]
fn real_time_runs_at_every_speedup_end() {
    // 10× to 500×, several short runs each: the hang struck once per few hundred ticks.
    for (speedup, ticks, runs) in
        [(10.0, 40, 2), (25.0, 100, 2), (50.0, 150, 3), (100.0, 250, 3), (250.0, 400, 3), (500.0, 400, 3)]
    {
        for _ in 0..runs {
            // Wall time per run: ticks · 0.4 / speed-up (4 s at most); the watchdog gives 120 s.
            soak_run(speedup, ticks, Duration::from_secs(120));
        }
    }
}
