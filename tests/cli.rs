//! `swarm sim` as a user runs it: outputs, determinism, and refusals of bad input.

use std::path::Path;

use crate::util::{assert_same_run, stderr, summary, swarm, swarm_exe, swarm_ok, tmp};

#[test]
fn sim_writes_the_report_files_with_headers() {
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig3", "--out", "o", "-q"]);
    let o = d.path().join("o");
    for (f, header) in [
        ("arrived", "t,arrived,ever_arrived"),
        ("txy", "t,id,x,y,theta"),
        ("est_txy", "t,id,x,y,theta"),
        ("diff_txy", "t,id,dx,dy,dtheta"),
        ("xy", "id,x,y"),
        ("events.csv", "tick,time,agent,fault,detected_by,latency_ms,until_tick"),
    ] {
        let text = std::fs::read_to_string(o.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(text.lines().next(), Some(header), "{f}");
    }
    // One row per tick of the 100 s run at dt = 0.01.
    let rows = std::fs::read_to_string(o.join("txy")).expect("txy").lines().count() - 1;
    assert_eq!(rows, 10_001);
    let s = summary(&o);
    assert_eq!(s["complete"], true);
    assert_eq!(s["seed"], 1);
    assert_eq!(s["parameters"]["measurement"], "partial");
    assert!(o.join("fig3.png").exists() && o.join("fig4.png").exists());
    assert!(!d.path().join("o.partial").exists());
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--seed", "5", "--out", "a", "-q"]);
    swarm_ok(d.path(), &["sim", "fig10", "--seed", "5", "--out", "b", "-q"]);
    swarm_ok(d.path(), &["sim", "fig10", "--seed", "6", "--out", "c", "-q"]);
    for v in ["cooperation", "no_cooperation"] {
        assert_same_run(&d.path().join("a").join(v), &d.path().join("b").join(v));
        let x = std::fs::read(d.path().join("a").join(v).join("txy")).expect("txy");
        let y = std::fs::read(d.path().join("c").join(v).join("txy")).expect("txy");
        assert_ne!(x, y, "{v}: seeds 5 and 6 wrote the same txy");
    }
    let top = summary(&d.path().join("a"));
    assert!(top["difference"]["arrived_only_with"].is_array());
    // The closing line names both directions, as summary.json does.
    let o = swarm_ok(d.path(), &["sim", "fig10", "--seed", "5", "--set", "duration=20", "--out", "e"]);
    let said = String::from_utf8_lossy(&o.stdout);
    let line = said.lines().find(|l| l.starts_with("cooperation vs no_cooperation:")).unwrap_or_default();
    assert!(
        line.contains("arrived only with `cooperation`: [") && line.contains("; only with `no_cooperation`: ["),
        "{said}"
    );
}

fn refused(cwd: &Path, args: &[&str], needle: &str) {
    let o = swarm(cwd, args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: exit {:?}, stderr {err}", o.status);
    assert!(err.contains(needle), "{args:?}: stderr does not name `{needle}`:\n{err}");
    assert_eq!(err.trim().lines().count(), 1, "{args:?}: not a one-line error:\n{err}");
    assert!(err.len() < 400, "{args:?}: a line of {} characters:\n{err}", err.len());
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_input_is_refused_with_one_line_naming_what_and_where() {
    let d = tmp();
    let p = d.path();
    std::fs::write(p.join("bad.toml"), "name = \"x\"\n[control]\nk1 = \"three\"\n").expect("write");
    std::fs::write(p.join("neg.toml"), "[vehicle]\ntrack_radius_right = -0.5\n").expect("write");
    std::fs::write(p.join("start.csv"), "id,x,y,theta\n0,1,2,0\n1,1,oops,0\n").expect("write");
    refused(p, &["sim", "nosuch"], "unknown scenario `nosuch`");
    refused(p, &["sim", "bad.toml"], "bad.toml: line 3");
    refused(p, &["sim", "neg.toml"], "vehicle.track_radius_right");
    refused(p, &["sim", "--set", "control.k9=1"], "unknown key `control.k9`");
    refused(p, &["sim", "--set", "dt=fast"], "--set dt=fast");
    refused(p, &["sim", "--set", "dt"], "expected key=value");
    refused(p, &["sim", "--set", "dt=0"], "dt = 0");
    refused(p, &["sim", "--set", "noise.sigma_omega=[0.1,-1]"], "noise.sigma_omega[1]");
    refused(p, &["sim", "--set", "duration=nan"], "duration");
    refused(p, &["sim", "--initial", "start.csv"], "start.csv: line 3");
    refused(p, &["sim", "--initial", "missing.csv"], "missing.csv");
    refused(p, &["sim", "--variant", "nope"], "no variant `nope`");
    refused(p, &["sim", "--freeze-mrv", "99@10"], "agent 99 does not exist");
    // Issue 13: a tick of 4e8 s, a seed past TOML's integers, more agents than any machine
    // carries (16 M descriptors, 3 TB), an unknown bench section.
    refused(p, &["run", "--realtime", "1e-9"], "one tick an hour");
    refused(p, &["run", "--realtime", "inf"], "expected a speed-up > 0");
    refused(p, &["sim", "--seed", "18446744073709551615"], "seeds are 0 to 9223372036854775807");
    refused(p, &["run", "--set", "swarm.count=1000000"], "this machine runs at most");
    refused(p, &["bench", "--only", "nosuch"], "--only nosuch");
    // Issue 52: an absurd number is said short (not 309 digits), and a wait of 1e308 s is as long
    // as a wait can be, not a panic.
    refused(p, &["sim", "--set", "duration=1e308"], "duration = 1e308: expected at most");
    refused(p, &["run", "--realtime", "1e308"], "--realtime 1e308: a tick of dt = ");
    refused(p, &["run", "--join-timeout", "-1e308"], "--join-timeout -1e308: expected seconds > 0");
    let o = swarm(p, &["run", "fig2", "-q", "--join-timeout", "1e308", "--out", "long-wait"]);
    assert!(o.status.success(), "--join-timeout 1e308: {:?}\n{}", o.status, stderr(&o));
    // Issue 14: --agent-command values that cannot run.
    refused(p, &["run", "--agent-command", ""], "--agent-command : no program given");
    refused(p, &["run", "--agent-command", "5..3=true"], "`5..3`: the range is empty");
    refused(p, &["run", "--agent-command", "3..99=true"], "agent 99 does not exist");
    refused(p, &["run", "--agent-command", "python3 'agent.py"], "unbalanced quotes");
    refused(p, &["run", "--remote-agents", "0..3", "--agent-command", "2..5=true"], "agent 2 is in --remote-agents");
    refused(p, &["world", "--agent-command", "true"], "`swarm world` does not start agents");
    refused(p, &["study", "--realtime-speeds", "10,fast"], "`fast` is not a speed-up");
    refused(p, &["study", "--realtime-budget", "0"], "--realtime-budget 0");
    refused(p, &["sim", "--set", "faults.hang_seconds=[0.0, 5.0]"], "faults.hang_seconds");
    refused(
        p,
        &["run", "fig2", "-q", "--agent-command", "./no-such-agent --id {id}"],
        "--agent-command ./no-such-agent --id {id}: `./no-such-agent`: no such executable program",
    );
    // Issue 52: a program's control characters are escaped in the line that names it.
    let o = swarm(p, &["run", "fig2", "-q", "--agent-command", "./evil\x1b[2J\x07 --id {id}"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains('\x1b') && !err.contains('\x07'), "raw escape codes reached the terminal: {err:?}");
    assert!(err.contains("no such executable program"), "{err}");
    // An unwritable output folder: a regular file where the parent should be.
    std::fs::write(p.join("file"), "x").expect("write");
    refused(p, &["sim", "fig2", "--out", "file/sub"], "file/sub");
    // A folder that is not ours is not replaced.
    std::fs::create_dir(p.join("mine")).expect("mkdir");
    std::fs::write(p.join("mine").join("thesis.tex"), "precious").expect("write");
    refused(p, &["sim", "fig2", "--out", "mine"], "not an mrv-swarm output folder");
    assert!(p.join("mine").join("thesis.tex").exists());
    // Nothing was presented as a result.
    assert!(!p.join("out").exists());
}

#[test]
fn initial_csv_replaces_the_swarm() {
    let d = tmp();
    std::fs::write(d.path().join("start.csv"), "0,120,0,3.14159\n1,40,40,0\n2,-300,0,0\n").expect("write");
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "no_cooperation", "--initial", "start.csv", "--out", "o", "-q"]);
    let s = summary(&d.path().join("o"));
    assert_eq!(s["result"]["mrvs"], 3);
    let txy = std::fs::read_to_string(d.path().join("o").join("txy")).expect("txy");
    assert!(txy.lines().nth(1).expect("row").starts_with("0.0,0,120.0,0.0,"));
    // MRV 2 starts blind without cooperation and never moves.
    let last = txy.lines().rev().find(|l| l.split(',').nth(1) == Some("2")).expect("row of MRV 2");
    assert!(last.contains(",-300.0,0.0,0.0"), "{last}");
}

#[test]
fn plot_redraws_from_the_recording_and_refuses_corrupt_ones() {
    let d = tmp();
    let p = d.path();
    swarm_ok(p, &["sim", "fig8", "--out", "o", "-q"]);
    let fig = p.join("o").join("fig8.png");
    std::fs::remove_file(&fig).expect("rm");
    let out = swarm_ok(p, &["plot", "o"]);
    assert!(fig.exists(), "fig8.png redrawn: {}", String::from_utf8_lossy(&out.stdout));

    // Truncated (the run was killed): drawn from the whole ticks, with a note.
    let bin = p.join("o").join("repulsion").join("run.bin");
    let bytes = std::fs::read(&bin).expect("run.bin");
    std::fs::write(&bin, &bytes[..bytes.len() * 2 / 3]).expect("cut");
    let out = swarm_ok(p, &["plot", "o"]);
    assert!(stderr(&out).contains("truncated"), "{}", stderr(&out));

    // Corrupt: one flipped byte in the middle is refused, naming the file.
    let mut bad = bytes.clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 0x40;
    std::fs::write(&bin, &bad).expect("corrupt");
    refused(p, &["plot", "o"], "run.bin: corrupt record");
    std::fs::write(&bin, b"not a recording at all").expect("foreign");
    refused(p, &["plot", "o"], "not an mrv-swarm recording");
    refused(p, &["plot", "nowhere"], "not a run folder");
}

#[test]
fn bench_quick_is_a_smoke_test_of_every_section() {
    let d = tmp();
    // A page with the markers keeps its prose; the tables go between them.
    let page = format!("# My page\n\nprose\n\n{}\nold tables\n{}\n\nafter\n", bench::BEGIN, bench::END);
    std::fs::write(d.path().join("page.md"), &page).expect("page");
    let out = swarm_ok(d.path(), &["bench", "--quick", "--markdown", "bench.md"]);
    let table = String::from_utf8_lossy(&out.stdout).into_owned();
    for section in [
        "Machine:",
        "Calibration: fixed CPU loop",
        "bare futex fan-out N = 40",
        "in-process engine",
        "lockstep, N agent processes",
        "bare iceoryx2",
        "round trip",
        "Python agent",
        "real time, N = 40",
        "start-up",
        "agent ceiling",
    ] {
        assert!(table.contains(section), "missing `{section}`:\n{table}");
    }
    assert_eq!(std::fs::read_to_string(d.path().join("bench.md")).expect("bench.md"), table);
    // The deprecated `--out` still writes, and says so; into a page, between its markers.
    let o = swarm(d.path(), &["bench", "--only", "ceiling", "--out", "page.md"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("--out is deprecated"), "{}", stderr(&o));
    let written = std::fs::read_to_string(d.path().join("page.md")).expect("page.md");
    assert!(written.starts_with("# My page\n\nprose\n\n") && written.ends_with("\n\nafter\n"), "{written}");
    assert!(!written.contains("old tables"), "{written}");
    assert_eq!(bench::between_markers(&written), Some(String::from_utf8_lossy(&o.stdout).trim()));
    // A page with one marker is refused, not cut.
    std::fs::write(d.path().join("cut.md"), format!("text\n{}\n", bench::BEGIN)).expect("cut");
    refused(d.path(), &["bench", "--only", "ceiling", "--markdown", "cut.md"], "--markdown cut.md: expected");
    // No thresholds here: a loaded CI machine measures whatever it measures.
}

#[test]
fn bench_help_names_every_section() {
    let d = tmp();
    let help = String::from_utf8_lossy(&swarm_ok(d.path(), &["bench", "--help"]).stdout).into_owned();
    let listed = help.split("--only <SECTION>").nth(1).and_then(|s| s.split("--").next()).unwrap_or_default();
    for name in bench::section_names() {
        assert!(listed.contains(name), "`swarm bench --help` does not name section `{name}` under --only:\n{listed}");
    }
}

#[test]
fn the_lean_agent_names_its_bad_flags() {
    let d = tmp();
    let lean = std::path::PathBuf::from(env!("CARGO_BIN_EXE_mrv-agent"));
    let run =
        |args: &[&str]| std::process::Command::new(&lean).args(args).current_dir(d.path()).output().expect("mrv-agent");
    let v = run(&["--version"]);
    assert!(v.status.success());
    // The world takes a lean agent only when this line names its own build.
    assert_eq!(
        String::from_utf8_lossy(&v.stdout).trim(),
        format!("mrv-agent {}", mrv_swarm::build_info::build_string())
    );
    for (args, needle) in [
        (vec![], "--run: required"),
        (vec!["--run", "x"], "--id: required"),
        (vec!["--run", "x", "--id", "minus"], "--id minus: expected an MRV id"),
        (vec!["--run", "x", "--id", "1", "--wake", "sometimes"], "--wake sometimes"),
        (vec!["--run", "x", "--id", "1", "--join-timeout", "-1"], "--join-timeout -1: expected seconds"),
        (vec!["--run", "x", "--id", "1", "--frobnicate"], "unexpected argument `--frobnicate`"),
        (vec!["--run"], "--run: expected a value"),
        (vec!["--run", "bad/id", "--id", "1"], "--run: "),
    ] {
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle) && stderr(&o).starts_with("mrv-agent: "), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn large_swarms_step_their_agents_on_every_thread_count_to_the_same_bytes() {
    // 300 MRVs: above `engine::PARALLEL_MIN_AGENTS`, so the agents are stepped on rayon's threads.
    const { assert!(300 >= runner::engine::PARALLEL_MIN_AGENTS) };
    let d = tmp();
    let args = ["sim", "fig10", "--variant", "cooperation", "--set", "swarm.count=300", "--set", "duration=20", "-q"];
    for threads in ["1", "2", "3"] {
        let mut a = args.to_vec();
        let out = format!("t{threads}");
        a.extend(["--out", &out]);
        let o = std::process::Command::new(crate::util::swarm_exe())
            .args(&a)
            .env("RAYON_NUM_THREADS", threads)
            .current_dir(d.path())
            .output()
            .expect("swarm");
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert_same_run(&d.path().join("t1"), &d.path().join("t2"));
    assert_same_run(&d.path().join("t1"), &d.path().join("t3"));
}

/// Truncations and byte flips of a real `run.bin`: `swarm plot` and `swarm view` either draw
/// (exit 0, a truncation said as a warning) or refuse with exit 2 and one line naming the file;
/// never a panic, never a debug-formatted error. Bounded: 24 cuts and 24 flips.
#[test]
fn damaged_recordings_get_exit_2_and_one_line_never_a_panic() {
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig10", "--variant", "cooperation", "--set", "duration=4", "--out", "o", "-q"]);
    let good = std::fs::read(d.path().join("o/run.bin")).expect("run.bin");
    let n = good.len();
    let mut damaged: Vec<(String, Vec<u8>)> = Vec::new();
    for k in 0..24 {
        // Dense over the header and the first frames, where the panics were, then spread out.
        let cut = if k < 12 { 8 + k * 250 } else { (n / 12) * (k - 11) - 3 };
        damaged.push((format!("cut at {cut}"), good[..cut.min(n - 1)].to_vec()));
    }
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    for _ in 0..24 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let at = (x % n as u64) as usize;
        let mut b = good.clone();
        b[at] ^= 0xA5;
        damaged.push((format!("byte {at} flipped"), b));
    }
    for (i, (what, bytes)) in damaged.iter().enumerate() {
        let dir = d.path().join(format!("d{i}"));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("run.bin"), bytes).unwrap();
        for cmd in ["plot", "view"] {
            let o = swarm(d.path(), &[cmd, dir.to_str().unwrap()]);
            let err = stderr(&o);
            assert!(!err.contains("panicked"), "swarm {cmd} on a recording with {what} panicked:\n{err}");
            match o.status.code() {
                Some(0) => {}
                Some(2) => {
                    let lines: Vec<&str> = err.lines().filter(|l| !l.starts_with("warning:")).collect();
                    assert_eq!(lines.len(), 1, "swarm {cmd}, {what}: one line expected:\n{err}");
                    assert!(lines[0].contains("run.bin"), "swarm {cmd}, {what}: the file is named: {err}");
                    assert!(!lines[0].contains(" { "), "swarm {cmd}, {what}: a debug-formatted error: {err}");
                }
                other => panic!("swarm {cmd}, {what}: exit {other:?} (0 or 2 expected):\n{err}"),
            }
        }
    }
}

/// Every exit status has one home, `ipc::Exit`: no source gives a status as a number, the kit's
/// `EXIT_*` are the generated `Exit`'s, and the guide's table lists exactly its variants.
#[test]
fn every_exit_code_is_documented() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let known: Vec<u8> = mrv_swarm::errors::exit_codes().iter().map(|(c, _)| *c).collect();
    let mut stack = vec![root.join("src"), root.join("runtime/src")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                let text = std::fs::read_to_string(&p).unwrap();
                for part in text.split("ExitCode::from(").skip(1) {
                    let arg = part.split(')').next().unwrap_or("");
                    assert!(
                        arg.trim().parse::<u8>().is_err(),
                        "{}: ExitCode::from({arg}): give an exit status as an ipc::Exit",
                        p.display()
                    );
                }
            }
        }
    }
    let kit = std::fs::read_to_string(root.join("python/mrv_agent/kit.py")).unwrap();
    let kit_codes: Vec<&str> = kit.lines().filter(|l| l.starts_with("EXIT_")).collect();
    assert!(kit_codes.len() >= 6, "{kit_codes:?}");
    for line in kit_codes {
        assert!(line.split('=').nth(1).unwrap().trim().starts_with("p.Exit."), "kit.py: {line}: expected p.Exit.*");
    }
    let readme = std::fs::read_to_string(root.join("docs/getting-started.md")).unwrap();
    let table: Vec<u8> = readme
        .split("Exit status (")
        .nth(1)
        .expect("docs/getting-started.md: the exit status table")
        .lines()
        .skip(4)
        .take_while(|l| l.starts_with('|'))
        .map(|l| l.split('|').nth(1).unwrap().trim().parse().expect("a status"))
        .collect();
    assert_eq!(table, known, "docs/getting-started.md's exit status table and ipc::Exit");
}

/// SIGINT or SIGTERM stops `swarm sim` at the next tick: what was computed is written, marked
/// incomplete, and the exit status is 130.
#[test]
fn sim_stops_on_sigint_and_sigterm_and_writes_what_it_has() {
    // Without `--variant` the signal stops the first of fig10's two variants: its own figures.
    for (sig, variant) in [("-INT", "cooperation"), ("-TERM", "cooperation"), ("-INT", "")] {
        let d = tmp();
        let mut args = vec!["sim", "fig10", "--set", "duration=1000000", "--out", "o", "-q"];
        if !variant.is_empty() {
            args.extend(["--variant", variant]);
        }
        let mut child = std::process::Command::new(crate::util::swarm_exe())
            .args(&args)
            .current_dir(d.path())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("swarm sim");
        let folder = if variant.is_empty() { "o/cooperation" } else { "o" };
        let started = d.path().join(folder.replacen('o', "o.partial", 1)).join("run.bin");
        assert!(crate::util::eventually(60.0, || started.metadata().is_ok_and(|m| m.len() > 100_000)), "never started");
        let _ = std::process::Command::new("kill").args([sig, &child.id().to_string()]).status();
        let t = std::time::Instant::now();
        let status = child.wait().expect("wait");
        eprintln!("swarm sim stopped {:.3} s after kill {sig}", t.elapsed().as_secs_f64());
        assert_eq!(status.code(), Some(130), "kill {sig}");
        let s = summary(&d.path().join(folder));
        assert_eq!(s["complete"], false, "kill {sig}");
        // The first signal stops the computing, not the writing: the figures of what was run.
        assert!(d.path().join(folder).join("fig10.png").is_file(), "kill {sig} ({args:?}): the figures are drawn");
        assert!(s["result"]["last_tick"].as_u64().unwrap() > 0);
    }
}

/// A small tmpfs mounted for one test (needs root, as CI has); unmounted on drop.
struct SmallDisk(std::path::PathBuf);

impl SmallDisk {
    fn mount(at: &Path, size: &str) -> Option<Self> {
        std::fs::create_dir_all(at).ok()?;
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Self(at.to_path_buf()))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

/// A full disk: `swarm plot` and `swarm view` say which file and why in one line, exit 1, and
/// leave no 0-byte or half figure or page under its real name.
#[test]
fn a_full_disk_is_one_line_and_leaves_no_half_file() {
    let d = tmp();
    swarm_ok(d.path(), &["sim", "fig8", "--variant", "repulsion", "--out", "o", "-q"]);
    let Some(disk) = SmallDisk::mount(&d.path().join("small"), "600k") else {
        assert!(std::env::var("CI").is_err(), "CI runs as root and can mount a tmpfs");
        eprintln!("skipped: mounting a tmpfs needs root");
        return;
    };
    let run = disk.0.join("o");
    std::fs::create_dir_all(&run).unwrap();
    for f in ["run.bin", "summary.json", "events.csv"] {
        std::fs::copy(d.path().join("o").join(f), run.join(f)).unwrap();
    }
    // Fill the rest but 16 KiB: neither the figure (55 KB) nor the page fits.
    let free = nix::sys::statvfs::statvfs(&disk.0).map(|s| s.blocks_available() * s.fragment_size()).unwrap();
    std::fs::write(disk.0.join("fill"), vec![0u8; (free as usize).saturating_sub(16 * 1024)]).unwrap();
    let mut modes = vec![("plot", "fig8.png"), ("view", "view.html")];
    if cfg!(feature = "mcap") {
        // The MCAP writer's failures were 16,000-26,000 lines of the Foxglove SDK's warnings.
        modes.push(("export", "run.mcap"));
    }
    for (cmd, file) in modes {
        let mut args = vec![cmd, run.to_str().unwrap()];
        if cmd == "export" {
            args.push("--mcap");
        }
        let o = swarm(d.path(), &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "swarm {cmd}: {err}");
        assert_eq!(err.lines().count(), 1, "swarm {cmd}: one line:\n{err}");
        assert!(err.contains(file) && err.contains("No space left on device"), "swarm {cmd}: {err}");
        assert_eq!(err.matches("No space left").count(), 1, "the cause once: {err}");
        let left: Vec<String> = std::fs::read_dir(&run)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(if cmd == "export" { "mcap" } else { file.split('.').next().unwrap() }))
            .collect();
        assert!(left.is_empty(), "swarm {cmd} left {left:?}");
    }
    // A run that fills the disk as it goes: one line naming the file it was writing, the cause
    // once, exit 1; the folder keeps its `.partial` name (never the name of a whole run).
    std::fs::remove_file(disk.0.join("fill")).unwrap();
    let free = nix::sys::statvfs::statvfs(&disk.0).map(|s| s.blocks_available() * s.fragment_size()).unwrap();
    std::fs::write(disk.0.join("fill"), vec![0u8; (free as usize).saturating_sub(200 * 1024)]).unwrap();
    let out = disk.0.join("r");
    let o = swarm(d.path(), &["sim", "fig10", "--variant", "cooperation", "--out", out.to_str().unwrap(), "-q"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "swarm sim on a full disk: {err}");
    assert_eq!(err.lines().count(), 1, "swarm sim: one line:\n{err}");
    assert!(err.contains("r.partial/") && err.contains("No space left on device"), "swarm sim: {err}");
    assert_eq!(err.matches("No space left").count(), 1, "the cause once: {err}");
    assert!(!out.exists(), "a run folder under its final name");
    if cfg!(feature = "mcap") {
        // The same with the run's MCAP written as it goes (676 lines of warnings once).
        let o = swarm(
            d.path(),
            &[
                "sim",
                "fig10",
                "--variant",
                "cooperation",
                "--set",
                "output.mcap=true",
                "--out",
                out.to_str().unwrap(),
                "-q",
            ],
        );
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "swarm sim with output.mcap on a full disk: {err}");
        assert_eq!(err.lines().count(), 1, "one line:\n{err}");
        assert_eq!(err.matches("No space left").count(), 1, "the cause once: {err}");
        assert!(!out.exists(), "a run folder under its final name");
    }
    // A folder where a file goes is foreign: exit 2, one line.
    std::fs::remove_file(disk.0.join("fill")).unwrap();
    std::fs::create_dir(run.join("view.html")).unwrap();
    let o = swarm(d.path(), &["view", run.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "a folder at view.html: {err}");
    assert!(err.lines().count() == 1 && err.contains("view.html: a folder stands where this file goes"), "{err}");
    drop(disk);
}

/// Cuts and flips of `n` bytes: dense cuts near the start, spread cuts, and `flips` single-byte
/// flips from a fixed xorshift (the same cases on every machine).
fn damaged_copies(good: &[u8], cuts: usize, flips: usize) -> Vec<(String, Vec<u8>)> {
    let n = good.len();
    let mut out: Vec<(String, Vec<u8>)> = Vec::new();
    for k in 0..cuts {
        let cut = if k < cuts / 2 { (k * 7) % n } else { n * (k - cuts / 2) / (cuts - cuts / 2) };
        out.push((format!("cut at {cut}"), good[..cut.min(n - 1)].to_vec()));
    }
    let mut x: u64 = 0x2545_F491_4F6C_DD1D;
    for _ in 0..flips {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let at = (x % n as u64) as usize;
        let mut b = good.to_vec();
        b[at] ^= [0x01, 0x20, 0x80, 0xA5][(x >> 40) as usize % 4];
        out.push((format!("byte {at} flipped"), b));
    }
    out
}

/// exit 0, or exit 2 with one `swarm:` line that names `file`; never a panic or a debug form.
fn refused_in_one_line_or_run(o: &std::process::Output, what: &str, file: &str) {
    let err = stderr(o);
    assert!(!err.contains("panicked"), "{what}: panicked:\n{err}");
    match o.status.code() {
        Some(0) => {}
        Some(2) => {
            let lines: Vec<&str> = err.lines().filter(|l| !l.contains("WARN") && !l.starts_with("warning:")).collect();
            assert_eq!(lines.len(), 1, "{what}: one line expected:\n{err}");
            assert!(lines[0].contains(file), "{what}: the file is named: {err}");
            assert!(!lines[0].contains(" { ") && !lines[0].contains("Error("), "{what}: a debug form: {err}");
        }
        other => panic!("{what}: exit {other:?} (0 or 2 expected):\n{err}"),
    }
}

/// Damaged scenarios, `--initial` CSVs and shard `samples.bin` files: each runs or is refused
/// with exit 2 in one line naming the file. Bounded: 16 + 16 scenarios, 12 + 12 CSVs,
/// 8 + 8 shard files.
#[test]
fn damaged_scenarios_csvs_and_shards_get_exit_2_and_one_line() {
    let d = tmp();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let quick = ["--set", "duration=0.8", "--set", "dt=0.4", "--set", "swarm.count=4", "--set", "output.figures=[]"];
    let toml = std::fs::read(root.join("scenarios/fig10.toml")).expect("fig10.toml");
    for (i, (what, bytes)) in damaged_copies(&toml, 16, 16).iter().enumerate() {
        let name = format!("s{i}.toml");
        std::fs::write(d.path().join(&name), bytes).unwrap();
        let out = format!("o{i}");
        let args: Vec<&str> = ["sim", &name, "--out", &out, "-q"].into_iter().chain(quick).collect();
        refused_in_one_line_or_run(&swarm(d.path(), &args), &format!("scenario with {what}"), &name);
    }
    let csv = b"id,x,y,theta,parked\n0,10.5,-3,0.25,0\n1,-20,40.125,3.0,0\n2,5,5,-1.5,1\n3,0,-60,0,0\n";
    for (i, (what, bytes)) in damaged_copies(csv, 12, 12).iter().enumerate() {
        let name = format!("i{i}.csv");
        std::fs::write(d.path().join(&name), bytes).unwrap();
        let out = format!("c{i}");
        let args: Vec<&str> = ["sim", "fig10", "--initial", &name, "--out", &out, "-q"]
            .into_iter()
            .chain(["--set", "duration=0.8", "--set", "output.figures=[]"])
            .collect();
        refused_in_one_line_or_run(&swarm(d.path(), &args), &format!("--initial CSV with {what}"), &name);
    }
    for shard in ["1/2", "2/2"] {
        let out = format!("m{}", &shard[..1]);
        swarm_ok(
            d.path(),
            &["mc", "fig10", "--runs", "2", "--shard", shard, "--out", &out, "-q", "--set", "duration=2"],
        );
    }
    let good = std::fs::read(d.path().join("m1/samples.bin")).expect("samples.bin");
    for (i, (what, bytes)) in damaged_copies(&good, 8, 8).iter().enumerate() {
        let dir = d.path().join(format!("x{i}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("samples.bin"), bytes).unwrap();
        let out = format!("merged{i}");
        let o = swarm(d.path(), &["mc", "merge", dir.to_str().unwrap(), "m2", "--out", &out]);
        refused_in_one_line_or_run(&o, &format!("samples.bin with {what}"), &format!("x{i}"));
    }
}

/// `bench/scripts/compare.sh` (docs/performance.md) runs two builds alternately and puts their
/// rows side by side; here the same build twice, so every row has both sides.
#[test]
fn the_bench_compare_script_puts_two_builds_side_by_side() {
    let d = tmp();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/scripts/compare.sh");
    let exe = swarm_exe();
    let o = std::process::Command::new("bash")
        .arg(&script)
        .arg(&exe)
        .arg(&exe)
        .args(["-n", "1", "-o", "cmp", "--", "--only", "engine", "--quick"])
        .current_dir(d.path())
        .output()
        .expect("bash");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(d.path().join("cmp/A-1.md").is_file() && d.path().join("cmp/B-1.md").is_file());
    assert!(out.contains("A-1: fixed CPU loop") && out.contains("B-1: fixed CPU loop"), "{out}");
    assert!(out.lines().any(|l| l.starts_with("in-process engine | fig10, N = 40")), "{out}");
    let bad = std::process::Command::new("bash").arg(&script).arg(&exe).arg("/nonexistent").output().expect("bash");
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("/nonexistent: not an executable swarm"));
}
