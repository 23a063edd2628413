//! `swarm bench`: measures, on one machine in one run, the in-process engine, lockstep agent
//! processes at several N, the bare transports they are built on, the round trip of each
//! wake-up strategy, real time, and start-up; prints one markdown table.

pub mod baseline;
pub mod hosts;
mod sections;

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Result;

use model::Scenario;

use base::signals;
use ipc::Wake;
use runner::engine::simulate_ticks;
use runner::scenario_source::builtin;
use runner::world_process::{WorldOptions, run_plain};
use runtime::launcher::AgentCommand;

/// The machine the numbers come from.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let kernel =
        std::fs::read_to_string("/proc/sys/kernel/osrelease").map(|s| s.trim().to_string()).unwrap_or_default();
    format!("{cpu}, {cores} cores, Linux {kernel}")
}

fn fig10(n: usize, ticks: u64, extra: &[&str]) -> Result<Scenario> {
    let sigma = 100.0 * (n as f64 / 40.0).sqrt();
    let mut set = vec![
        format!("swarm.count={n}"),
        format!("swarm.position_sigma={sigma}"),
        format!("duration={}", ticks as f64 * 0.4),
        "output.tracks=false".into(),
        "output.recording=false".into(),
        "output.figures=[]".into(),
        "output.every=1000000".into(),
    ];
    set.extend(extra.iter().map(|s| s.to_string()));
    Ok(builtin("fig10", Some("cooperation"), &set)?.remove(0).1)
}

/// Fig. 2's one MRV for `ticks` ticks, without outputs: the N = 1 round trips.
fn fig2(ticks: u64, extra: &[&str]) -> Result<Scenario> {
    let mut set: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    set.extend([
        "output.tracks=false".into(),
        "output.recording=false".into(),
        "output.figures=[]".into(),
        "output.every=1000000".into(),
        format!("duration={}", ticks as f64 * 0.01),
    ]);
    Ok(builtin("fig2", None, &set)?.remove(0).1)
}

/// A lockstep (or real-time) multi-process run; returns (ticks/s, tick p50 µs, tick p99 µs,
/// round-trip p50 µs, round-trip p99 µs, summary).
fn processes(
    s: &Scenario,
    wake: Wake,
    realtime: Option<f64>,
    dir: &Path,
) -> Result<(f64, [f64; 4], outputs::summary::RunSummary)> {
    processes_with(s, wake, realtime, dir, Vec::new())
}

/// [`processes`] with `--agent-command`s.
fn processes_with(
    s: &Scenario,
    wake: Wake,
    realtime: Option<f64>,
    dir: &Path,
    agent_commands: Vec<AgentCommand>,
) -> Result<(f64, [f64; 4], outputs::summary::RunSummary)> {
    processes_configured(s, wake, realtime, dir, |o| o.agent_commands = agent_commands)
}

/// [`processes`] with the world's options set by `configure` (`--controller`, …).
fn processes_configured(
    s: &Scenario,
    wake: Wake,
    realtime: Option<f64>,
    dir: &Path,
    configure: impl FnOnce(&mut WorldOptions),
) -> Result<(f64, [f64; 4], outputs::summary::RunSummary)> {
    go_on()?;
    std::fs::create_dir_all(dir)?;
    let mut opts = WorldOptions::spawned(realtime, wake, true);
    configure(&mut opts);
    let summary = run_plain(s, "bench", dir, &opts, signals::flag())?;
    let lat = outputs::latency::LatencyFile::read(&dir.join("latency.json"))?;
    let us = |stage: &str, q: &str| lat.us(stage, q);
    let q = [us("tick", "p50"), us("tick", "p99"), us("round_trip", "p50"), us("round_trip", "p99")];
    Ok((summary.timing.ticks_per_s, q, summary))
}

/// The N = 1 round trip of the built-in agent against another (`other` sets it up in the
/// world's options), `runs` interleaved runs per policy (`block`, `auto`), a row of `t` each:
/// every run's p50 / p99 µs of both, and what the other adds to the p50 (median over the runs,
/// with the spread). Returns those medians, `block`'s first.
fn round_trip_against(
    t: &mut outputs::table::Table,
    s1: &Scenario,
    runs: usize,
    dir: &Path,
    other: impl Fn(&mut WorldOptions),
) -> Result<Vec<f64>> {
    let mut added = Vec::new();
    for wake in [Wake::Block, Wake::Auto] {
        let (mut builtin, mut theirs) = (Vec::new(), Vec::new());
        for r in 0..runs {
            let tag = format!("{wake}-{r}").replace(':', "_");
            let (_, a, _) = processes(s1, wake, None, &dir.join(format!("builtin-{tag}")))?;
            let (_, b, _) = processes_configured(s1, wake, None, &dir.join(format!("other-{tag}")), &other)?;
            builtin.push((a[2], a[3]));
            theirs.push((b[2], b[3]));
        }
        let mut adds: Vec<f64> = builtin.iter().zip(&theirs).map(|(a, b)| b.0 - a.0).collect();
        let (add, lo, hi) = median_spread(&mut adds);
        added.push(add);
        let cells = |v: &[(f64, f64)]| v.iter().map(|(p, q)| format!("{p:.1} / {q:.1}")).collect::<Vec<_>>().join(", ");
        t.row([
            format!("`--wake {wake}`"),
            cells(&builtin),
            cells(&theirs),
            format!("{add:+.2} µs ({lo:+.2}…{hi:+.2})"),
        ]);
    }
    Ok(added)
}

fn in_process(s: &Scenario) -> Result<f64> {
    let t = Instant::now();
    let world = simulate_ticks(s, |_| {})?;
    let elapsed = t.elapsed().as_secs_f64();
    let agents = world.status().iter().filter(|st| **st != world::Status::Parked).count();
    Ok((s.ticks() + 1) as f64 * agents as f64 / elapsed)
}

/// One in-process run as `swarm sim` does it, engine and every output file, with `attach`
/// given the writer first (a sink under test); its wall seconds.
#[cfg(any(feature = "foxglove", feature = "ros2"))]
fn sim_timed(
    s: &Scenario,
    dir: &std::path::Path,
    attach: impl FnOnce(&mut outputs::writer::RunWriter) -> Result<()>,
) -> Result<f64> {
    use outputs::writer::{RunMeta, RunWriter};
    std::fs::create_dir_all(dir)?;
    let t = Instant::now();
    let ic = model::InitialConditions::generate(s);
    let mut world = world::World::new(s, &ic);
    let mut link = runner::engine::InProcessLink::new(s, &ic);
    let meta = RunMeta {
        scenario: s.name.clone(),
        variant: None,
        origin: "bench".into(),
        engine: world::Engine::InProcess.name().into(),
    };
    let mut writer = RunWriter::create(dir, s, meta)?;
    attach(&mut writer)?;
    let end = world::run_lockstep(&mut world, s.ticks(), &mut link, &world::FaultPlan::default(), &mut writer)?;
    writer.finish(&world, end, None)?;
    Ok(t.elapsed().as_secs_f64())
}

fn mark(ok: bool) -> &'static str {
    if ok { "met" } else { "**missed**" }
}

/// One section of the table (a file of `sections/`), under the name `--only` takes.
trait Section {
    fn name(&self) -> &'static str;
    /// Measures and appends its rows to `b.out`.
    fn run(&self, b: &mut Bench<'_>) -> Result<()>;
}

/// What the sections share: the table so far, the options, a scratch folder, and what one
/// section measured for a later one (lockstep's tick at N = 40, the bridge rows' reference).
struct Bench<'a> {
    out: String,
    quick: bool,
    work: &'a Path,
    python: Option<&'a Path>,
    tick40: f64,
}

/// The sections of `swarm bench`, in the order they run.
const ALL: &[&dyn Section] = &[
    &sections::engine::Engine,
    &sections::latency::Latency,
    &sections::messages::Messages,
    &sections::telemetry::Telemetry,
    &sections::lockstep::Lockstep,
    &sections::loaded::Loaded,
    &sections::bridge::Bridge,
    &sections::roundtrip::RoundTrip,
    &sections::python::Python,
    &sections::controllers::Controllers,
    &sections::realtime::Realtime,
    &sections::startup::Startup,
    &sections::study::Study,
    &sections::ceiling::Ceiling,
    &sections::Foxglove,
    &sections::Ros2,
];

/// The names of the sections, in the order they run (`--only` picks some).
pub fn section_names() -> Vec<&'static str> {
    ALL.iter().map(|s| s.name()).collect()
}

/// What `swarm bench` measures and where the table goes.
#[derive(Debug, Clone, Default)]
pub struct BenchOptions {
    /// A short version (CI smoke test): fewer sizes, fewer ticks.
    pub quick: bool,
    /// Also write the tables to this markdown file (between its markers, see [`splice`]).
    pub markdown: Option<std::path::PathBuf>,
    /// Only these of [`section_names`] (all when empty).
    pub only: Vec<String>,
    /// The Python interpreter (with iceoryx2) of the Python-agent rows.
    pub python: Option<std::path::PathBuf>,
}

/// Runs the sections asked for and returns the table (markdown).
pub fn run(args: &BenchOptions) -> Result<String> {
    let names = section_names();
    if let Some(bad) = args.only.iter().find(|s| !names.contains(&s.as_str())) {
        return Err(base::errors::bad_input(format!("--only {bad}: expected one of {}", names.join(", "))));
    }
    if let Some(path) = &args.markdown {
        // A page that would lose text is refused before anything runs, not after.
        write_markdown(path, "", true)?;
    }
    let wanted = |s: &dyn Section| args.only.is_empty() || args.only.iter().any(|o| o == s.name());
    let q = args.quick;
    let work = tempfile::Builder::new().prefix("mrv-bench-").tempdir()?;
    let mut b =
        Bench { out: String::new(), quick: q, work: work.path(), python: args.python.as_deref(), tick40: f64::NAN };
    let _ = writeln!(b.out, "### `swarm bench{}`\n\nMachine: {}\n", if q { " --quick" } else { "" }, machine());
    // The calibration is stopped by a signal as a section is: the rows so far (none) are the
    // result, marked incomplete.
    let sections = calibration(q).and_then(|line| {
        let _ = writeln!(b.out, "{line}\n");
        // A wanted section runs unless a signal came: the bench ends between sections.
        ALL.iter().filter(|s| wanted(**s)).try_for_each(|s| {
            go_on()?;
            s.run(&mut b)
        })
    });
    let mut out = b.out;
    if let Err(e) = sections {
        // An error while stopping is the stop's (a terminal's Ctrl-C reaches child processes too).
        if !signals::stopping() {
            return Err(e);
        }
        // Interrupted: the rows that finished are the result, said to be incomplete.
        let _ = writeln!(
            out,
            "**Incomplete**: interrupted (SIGINT / SIGTERM); the sections above are all that finished.\n"
        );
        if let Some(path) = &args.markdown {
            write_markdown(path, &out, false)?;
        }
        print!("{out}");
        drop(e);
        let kept = args.markdown.as_ref().map(|p| format!("; the rows that finished are in {}", p.display()));
        return Err(base::errors::Interrupted::at(format!("benchmarking{}", kept.unwrap_or_default())));
    }
    if let Some(path) = &args.markdown {
        write_markdown(path, &out, false)?;
    }
    Ok(out)
}

/// Iterations of [`cpu_loop`] per sample: about 37 ms here (9.0–9.3 ns an iteration).
const CPU_LOOP_ITERATIONS: u64 = 4_000_000;

/// A fixed, dependent chain of multiplies, adds and a square root (what the filter and the
/// potentials do most), which no compiler can fold: its time is the machine's scalar speed.
fn cpu_loop(iterations: u64) -> f64 {
    let (mut x, mut acc) = (0.5f64, 0.0f64);
    for i in 0..iterations {
        x = (x * 1.000_000_1 + 1e-9 * i as f64).sqrt() + 0.25;
        acc += x;
    }
    std::hint::black_box(acc)
}

/// `Calibration: …`: the fixed CPU loop (ns per iteration) and the bare futex fan-out at N = 40
/// (ticks/s), each the median of 5 (3) samples with its spread, so that two runs on two
/// machines of one kind can be put side by side: their rows compare after dividing by these.
fn calibration(quick: bool) -> Result<String> {
    let mut ns: Vec<f64> = (0..5)
        .map(|_| {
            let t = Instant::now();
            cpu_loop(CPU_LOOP_ITERATIONS);
            t.elapsed().as_secs_f64() * 1e9 / CPU_LOOP_ITERATIONS as f64
        })
        .collect();
    let (cpu, cpu_lo, cpu_hi) = median_spread(&mut ns);
    let ticks = if quick { 300 } else { 3000 };
    let mut futex = Vec::new();
    for _ in 0..3 {
        futex.push(baseline::futex_fan_out(40, ticks)?.ticks_per_s());
    }
    let (f, f_lo, f_hi) = median_spread(&mut futex);
    Ok(format!(
        "Calibration: fixed CPU loop {cpu:.2} ns per iteration ({cpu_lo:.2}–{cpu_hi:.2}, 5 samples); \
         bare futex fan-out N = 40 {f:.0} ticks/s ({f_lo:.0}–{f_hi:.0}, 3 samples of {ticks} ticks). \
         Rows of two machines compare after dividing by these."
    ))
}

/// The markers between which `--markdown` writes into a page that has them.
pub const BEGIN: &str = "<!-- swarm bench: begin (generated by `swarm bench --markdown`; edit outside) -->";
pub const END: &str = "<!-- swarm bench: end -->";

/// `page` with `tables` between its markers; `None` if it has none. A page with one marker
/// but not the other, or them in the wrong order, is refused: it would lose text.
pub fn splice(page: &str, tables: &str) -> Result<Option<String>, String> {
    let (b, e) = (page.find(BEGIN), page.find(END));
    match (b, e) {
        (None, None) => Ok(None),
        (Some(b), Some(e)) if b < e => {
            let head = &page[..b + BEGIN.len()];
            let tail = &page[e..];
            Ok(Some(format!("{head}\n\n{}\n\n{tail}", tables.trim())))
        }
        _ => Err(format!("expected `{BEGIN}` and then `{END}`, each once")),
    }
}

/// The tables between the markers of `page`, if it has them.
pub fn between_markers(page: &str) -> Option<&str> {
    let b = page.find(BEGIN)? + BEGIN.len();
    let e = page[b..].find(END)? + b;
    Some(page[b..e].trim())
}

/// Writes `tables` to `path`: between the markers of a page that has them, else the whole file
/// (`check`: only says whether it could).
fn write_markdown(path: &Path, tables: &str, check: bool) -> Result<()> {
    let page = match std::fs::read_to_string(path) {
        Ok(p) => Some(p),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(base::errors::bad_input(format!("--markdown {}: {e}", path.display()))),
    };
    let spliced = match page.as_deref().map(|p| splice(p, tables)) {
        Some(Ok(Some(text))) => text,
        Some(Err(why)) => return Err(base::errors::bad_input(format!("--markdown {}: {why}", path.display()))),
        _ => tables.to_string(),
    };
    if check {
        return Ok(());
    }
    outputs::files::write_whole(path, spliced.as_bytes())?;
    Ok(())
}

/// Ends a section between two of its runs once a signal came (a section of the full bench
/// runs for minutes; the docs promise a stop within a second).
pub(crate) fn go_on() -> Result<()> {
    if signals::stopping() {
        return Err(base::errors::Interrupted::at("benchmarking"));
    }
    Ok(())
}

fn say(m: &str) {
    tracing::info!("bench: {m}");
}

/// Median, min and max of the runs of one row.
fn median_spread(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0], v[v.len() - 1])
}

#[cfg(test)]
mod tests {
    use super::{BEGIN, END, between_markers, splice};

    #[test]
    fn tables_go_between_the_markers_and_nothing_else_changes() {
        let page = format!("# Perf\n\nprose\n\n{BEGIN}\nold\n{END}\n\nmore prose\n");
        let new = splice(&page, "| a | b |\n|---|---:|\n| x | 1 |\n").unwrap().unwrap();
        assert!(new.starts_with("# Perf\n\nprose\n\n"));
        assert!(new.ends_with(&format!("{END}\n\nmore prose\n")));
        assert!(!new.contains("old"));
        assert_eq!(between_markers(&new), Some("| a | b |\n|---|---:|\n| x | 1 |"));
        assert_eq!(splice("no markers", "t").unwrap(), None);
        assert!(splice(&format!("{END} {BEGIN}"), "t").is_err(), "wrong order");
        assert!(splice(&format!("{BEGIN} only"), "t").is_err(), "one marker");
    }

    #[test]
    fn every_section_has_its_own_name() {
        let mut names = super::section_names();
        let n = names.len();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), n, "{names:?}");
    }
}
