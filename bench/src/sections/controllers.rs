//! `swarm bench --only controllers`: C controllers (`mrv-agent --controller`) against the
//! built-in agent: the call alone and the report's law in process, the N = 1 round trip, and
//! lockstep ticks/s at N = 40 and 1,024.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Result;
use outputs::table::Table;

use super::super::{Bench, Section};
use super::super::{fig2, fig10, mark, median_spread, processes, processes_configured, round_trip_against, say};
use ipc::Wake;
use runtime::launcher::ControllerLib;

/// C controllers against the built-in agent.
pub struct Controllers;

impl Section for Controllers {
    fn name(&self) -> &'static str {
        "controllers"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        let built = build_c(b.work, "examples/c/report_controller.c", None)
            .and_then(|lib| Ok((lib, build_c(b.work, "still.c", Some(STILL))?)));
        let (lib, still) = match built {
            Ok(libs) => libs,
            Err(why) => {
                let _ = writeln!(b.out, "C controller rows skipped: {why}.\n");
                return Ok(());
            }
        };
        in_process(&mut b.out, b.quick, &lib, &still)?;
        round_trip(&mut b.out, b.quick, b.work, &lib)?;
        lockstep(&mut b.out, b.quick, b.work, &lib)
    }
}

/// A controller that returns at once: what the call itself costs.
const STILL: &str = "#include \"mrv_controller.h\"\nMRV_CONTROLLER_ABI()\n\
void* mrv_controller_new(const struct mrv_controller_spec* s, char* w, size_t n) { (void)w; (void)n; return (void*)s; }\n\
int32_t mrv_controller_step(void* c, const struct mrv_sensor_sample* s, const struct mrv_inbox* i, struct mrv_reply* r) { (void)c; (void)s; (void)i; (void)r; return 0; }\n\
void mrv_controller_free(void* c) { (void)c; }\n";

/// `src` of the checkout (or `text`, written to the work folder as `src`) built as the
/// examples' comments say, or why not.
pub(crate) fn build_c(work: &Path, src: &str, text: Option<&str>) -> Result<PathBuf, String> {
    // This crate sits one below the checkout's root.
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap_or(Path::new("."));
    let src = match text {
        Some(t) => {
            let p = work.join(src);
            std::fs::write(&p, t).map_err(|e| format!("{}: {e}", p.display()))?;
            p
        }
        None => repo.join(src),
    };
    if !src.exists() {
        return Err(format!("{} is not there (run from a checkout)", src.display()));
    }
    let stem = src.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let out = work.join(format!("lib{stem}.so"));
    let o = std::process::Command::new("cc")
        .args(["-O2", "-ffp-contract=off", "-shared", "-fPIC", "-I"])
        .arg(repo.join("ipc/include"))
        .arg("-o")
        .arg(&out)
        .arg(&src)
        .arg("-lm")
        .output()
        .map_err(|e| format!("cc: {e}"))?;
    if !o.status.success() {
        return Err(format!("cc {}: {}", src.display(), String::from_utf8_lossy(&o.stderr).trim()));
    }
    Ok(out)
}

/// fig10's 40 MRVs in one process, the world moved by the built-in agents' commands: per
/// agent-tick, the built-in agent (`Agent::tick`), the C report law (`NativeAgent::tick_with`,
/// its commands checked equal to the built-in agent's) and a C controller that returns at once
/// (the call, the reply's check and the command, nothing else).
fn in_process(out: &mut String, q: bool, report: &Path, still: &Path) -> Result<()> {
    say("C controllers: in process");
    let ticks = if q { 200 } else { 1500 };
    let runs = if q { 1 } else { 3 };
    let s = fig10(40, ticks, &[])?;
    let ic = model::InitialConditions::generate(&s);
    let json = serde_json::to_value(&s)?;
    let libs = [report, still].map(|p| native::Library::load(p).map(std::sync::Arc::new));
    let [Ok(report), Ok(still)] = libs else { anyhow::bail!("loading the C controllers") };
    let natives = |lib: &std::sync::Arc<native::Library>| -> Result<Vec<native::NativeAgent>> {
        (0..ic.mrvs.len())
            .map(|i| {
                let input = native::SpecInput::of_mrv("bench", &s, &json, i as u32, &ic.mrvs[i], ic.mrvs.len() as u32);
                native::NativeAgent::new(lib.clone(), &input).map_err(anyhow::Error::from)
            })
            .collect()
    };
    let (mut rust_ns, mut c_ns, mut call_ns) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..runs {
        let mut world = world::World::new(&s, &ic);
        let mut rust: Vec<agents::Agent> =
            ic.mrvs.iter().enumerate().map(|(i, m)| agents::Agent::new(&s, i as u32, m)).collect();
        let (mut c, mut calls) = (natives(&report)?, natives(&still)?);
        let n = rust.len();
        let mut samples = vec![ipc::SensorSample::default(); n];
        let mut cmds = vec![ipc::Command::default(); n];
        let (mut tr, mut tc, mut tq) = (Duration::ZERO, Duration::ZERO, Duration::ZERO);
        for _ in 0..ticks {
            world.sense(&mut samples);
            let t = Instant::now();
            for (cmd, (a, smp)) in cmds.iter_mut().zip(rust.iter_mut().zip(&samples)) {
                *cmd = a.tick(smp);
            }
            tr += t.elapsed();
            let t = Instant::now();
            for (i, a) in c.iter_mut().enumerate() {
                let got = a.tick_with(&samples[i], None);
                anyhow::ensure!(got == cmds[i], "MRV {i}: the C law's command differs from the built-in agent's");
            }
            tc += t.elapsed();
            let t = Instant::now();
            for (a, smp) in calls.iter_mut().zip(&samples) {
                std::hint::black_box(a.tick_with(smp, None));
            }
            tq += t.elapsed();
            world.apply(&cmds);
        }
        let per = |d: Duration| d.as_nanos() as f64 / (ticks as f64 * n as f64);
        rust_ns.push(per(tr));
        c_ns.push(per(tc));
        call_ns.push(per(tq));
    }
    let mut t = Table::new(format!(
        "C controllers in process (fig10, N = 40, {ticks} ticks, {runs} runs), ns per agent-tick, median [min–max]"
    ))
    .rights(["ns"]);
    let mut call = f64::NAN;
    for (label, v) in [
        ("built-in agent, `Agent::tick`", &mut rust_ns),
        ("C report law, `NativeAgent::tick_with` (commands equal to the built-in agent's)", &mut c_ns),
        ("C controller that returns at once: the call, the reply's check, the command", &mut call_ns),
    ] {
        let (m, lo, hi) = median_spread(v);
        if label.starts_with("C controller that") {
            call = m;
        }
        t.row([label.to_string(), format!("{m:.0} [{lo:.0}–{hi:.0}]")]);
    }
    out.push_str(&t.render());
    let _ = writeln!(out, "\nTarget: the library call adds < 1 µs per tick ({call:.0} ns, {}).\n", mark(call < 1000.0));
    Ok(())
}

pub(crate) fn controlled(lib: &Path) -> impl Fn(&mut runner::world_process::WorldOptions) + '_ {
    move |o| o.controllers = vec![ControllerLib { ids: None, path: lib.to_path_buf() }]
}

/// The N = 1 round trip (truth-mode fig2) with the built-in agent and with the C controller,
/// interleaved; what the controller adds is the median over runs of the p50 difference.
fn round_trip(out: &mut String, q: bool, work: &Path, lib: &Path) -> Result<()> {
    say("C controllers: round trip");
    let runs = if q { 1 } else { 3 };
    let ticks = if q { 500 } else { 5000 };
    let s1 = fig2(ticks, &["measurement=truth"])?;
    let mut t = Table::new(format!("C controller, round trip N = 1, {runs} runs of {ticks} ticks")).rights([
        "built-in agent p50 / p99 µs",
        "C controller p50 / p99 µs",
        "C adds (p50, median)",
    ]);
    let dir = work.join("c-round-trip");
    let worst =
        round_trip_against(&mut t, &s1, runs, &dir, controlled(lib))?.into_iter().fold(f64::NEG_INFINITY, f64::max);
    out.push_str(&t.render());
    let _ = writeln!(
        out,
        "\nTarget: the C controller adds < 1 µs per tick over `mrv-agent`'s built-in agent (worst median {worst:+.2} µs, {}); the difference includes the law itself, which the C port computes as the built-in agent does (`examples/c/report_controller.c`, `cc -O2 -ffp-contract=off`).\n",
        mark(worst < 1.0)
    );
    Ok(())
}

/// fig10 in lockstep (`auto`: the barrier) with N built-in agents and N C controllers.
fn lockstep(out: &mut String, q: bool, work: &Path, lib: &Path) -> Result<()> {
    let sizes: &[(usize, u64)] = if q { &[(40, 300)] } else { &[(40, 3000), (1024, 100)] };
    let reps = if q { 1 } else { 3 };
    let mut t =
        Table::new(format!("C controllers in lockstep (fig10, `--wake auto`), ticks/s, median of {reps} [min–max]"))
            .rights(["built-in agent", "C controller", "C / built-in"]);
    for &(n, ticks) in sizes {
        let s = fig10(n, ticks, &[])?;
        let (mut rust, mut c) = (Vec::new(), Vec::new());
        for r in 0..reps {
            say(&format!("C controllers: lockstep N = {n}, run {} of {reps}", r + 1));
            rust.push(processes(&s, Wake::Auto, None, &work.join(format!("cl-rust-{n}-{r}")))?.0);
            let dir = work.join(format!("cl-lib-{n}-{r}"));
            c.push(processes_configured(&s, Wake::Auto, None, &dir, controlled(lib))?.0);
        }
        let (rm, rlo, rhi) = median_spread(&mut rust);
        let (cm, clo, chi) = median_spread(&mut c);
        t.row([
            format!("N = {n}"),
            format!("{rm:.0} [{rlo:.0}–{rhi:.0}]"),
            format!("{cm:.0} [{clo:.0}–{chi:.0}]"),
            format!("{:.2}", cm / rm),
        ]);
    }
    out.push_str(&t.render());
    out.push('\n');
    Ok(())
}
