//! `swarm bench --only controllers`: C controllers (`mrv-agent --controller`) against the
//! built-in agent: lockstep ticks/s at N = 40 and 1,024, and the N = 1 round trip.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Result;
use outputs::table::Table;

use super::super::{Bench, Section};
use super::super::{fig2, fig10, mark, median_spread, processes, processes_configured, say};
use ipc::Wake;
use runtime::launcher::ControllerLib;

/// C controllers against the built-in agent.
pub struct Controllers;

impl Section for Controllers {
    fn name(&self) -> &'static str {
        "controllers"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        let lib = match build_report_controller(b.work) {
            Ok(lib) => lib,
            Err(why) => {
                let _ = writeln!(b.out, "C controller rows skipped: {why}.\n");
                return Ok(());
            }
        };
        round_trip(&mut b.out, b.quick, b.work, &lib)?;
        lockstep(&mut b.out, b.quick, b.work, &lib)
    }
}

/// examples/c/report_controller.c built as its comment says, or why not.
fn build_report_controller(work: &Path) -> Result<PathBuf, String> {
    // This crate sits one below the checkout's root.
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap_or(Path::new("."));
    let src = repo.join("examples/c/report_controller.c");
    if !src.exists() {
        return Err(format!("{} is not there (run from a checkout)", src.display()));
    }
    let out = work.join("libreport_controller.so");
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

fn controlled(lib: &Path) -> impl FnOnce(&mut runner::world_run::WorldOptions) + '_ {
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
    let mut worst = f64::NEG_INFINITY;
    for wake in [Wake::Block, Wake::Auto] {
        let (mut rust, mut c) = (Vec::new(), Vec::new());
        for r in 0..runs {
            let tag = format!("{wake}-{r}").replace(':', "_");
            let (_, a, _) = processes(&s1, wake, None, &work.join(format!("c-rust-{tag}")))?;
            let (_, b, _) = processes_configured(&s1, wake, None, &work.join(format!("c-lib-{tag}")), controlled(lib))?;
            rust.push((a[2], a[3]));
            c.push((b[2], b[3]));
        }
        let mut adds: Vec<f64> = rust.iter().zip(&c).map(|(a, b)| b.0 - a.0).collect();
        let (add, lo, hi) = median_spread(&mut adds);
        worst = worst.max(add);
        let cells = |v: &[(f64, f64)]| v.iter().map(|(p, q)| format!("{p:.1} / {q:.1}")).collect::<Vec<_>>().join(", ");
        t.row([format!("`--wake {wake}`"), cells(&rust), cells(&c), format!("{add:+.2} µs ({lo:+.2}…{hi:+.2})")]);
    }
    out.push_str(&t.render());
    let _ = writeln!(
        out,
        "\nTarget: the library call adds < 1 µs per tick over `mrv-agent` itself (worst median {worst:+.2} µs, {}). The difference includes the law itself: the C port computes what the built-in agent computes in truth mode (`examples/c/report_controller.c`, `cc -O2 -ffp-contract=off`).\n",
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
