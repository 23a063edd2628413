//! `swarm bench --only telemetry`: what an agent's own values cost (issue 55): 16 declared
//! values against none, in lockstep at N = 40 and 1,024, the world's record of them in
//! process, and `run.bin`'s bytes per MRV and frame.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use outputs::table::Table;

use super::super::{Bench, Section, fig10, median_spread, processes_configured, say};
use super::controllers::{build_c, controlled};
use ipc::Wake;

/// 16 declared values against none.
pub struct Telemetry;

impl Section for Telemetry {
    fn name(&self) -> &'static str {
        "telemetry"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        let built = build_c(b.work, "plain.c", Some(&controller(false)))
            .and_then(|off| Ok((off, build_c(b.work, "values16.c", Some(&controller(true)))?)));
        let (off, on) = match built {
            Ok(libs) => libs,
            Err(why) => {
                let _ = writeln!(b.out, "telemetry rows skipped: {why}.\n");
                return Ok(());
            }
        };
        lockstep(b, &off, &on)?;
        in_process(&mut b.out, b.quick, b.work)
    }
}

/// A controller that drives straight ahead and, with `values`, declares 16 values and sends them
/// every tick (the sample's time plus the index: finite, different every tick).
fn controller(values: bool) -> String {
    let mut c = String::from(
        "#include <stdio.h>\n#include \"mrv_controller.h\"\nMRV_CONTROLLER_ABI()\n\
         void* mrv_controller_new(const struct mrv_controller_spec* s, char* w, size_t n) { (void)w; (void)n; return (void*)s; }\n\
         int32_t mrv_controller_step(void* c, const struct mrv_sensor_sample* s, const struct mrv_inbox* i, struct mrv_reply* r) {\n\
         (void)c; (void)i; r->track_rates[0] = r->track_rates[1] = 0.5;\n\
         for (uint32_t k = 0; k < r->n_values; k++) r->values[k] = s->time + k;\n return 0; }\n\
         void mrv_controller_free(void* c) { (void)c; }\n",
    );
    if values {
        c += "int32_t mrv_controller_declare(void* c, struct mrv_declaration* d) { (void)c; char name[8];\n\
              for (int k = 0; k < 16; k++) { snprintf(name, sizeof name, \"v%d\", k); mrv_declare_value(d, name, \"m\"); }\n\
              return 0; }\n";
    }
    c
}

fn lockstep(b: &mut Bench<'_>, off: &Path, on: &Path) -> Result<()> {
    let q = b.quick;
    let sizes: &[(usize, u64)] = if q { &[(40, 300)] } else { &[(40, 3000), (1024, 100)] };
    let reps = if q { 1 } else { 3 };
    let mut t = Table::new(format!(
        "telemetry: 16 declared values in lockstep (fig10, `--wake auto`, a C controller), ticks/s, median of {reps} [min–max]"
    ))
    .rights(["no values", "16 values", "16 / none", "run.bin bytes per MRV and frame, none / 16"]);
    for &(n, ticks) in sizes {
        let mut s = fig10(n, ticks, &[])?;
        let (mut none, mut sixteen) = (Vec::new(), Vec::new());
        for r in 0..reps {
            say(&format!("telemetry: lockstep N = {n}, run {} of {reps}", r + 1));
            let dir = b.work.join(format!("tel-off-{n}-{r}"));
            none.push(processes_configured(&s, Wake::Auto, None, &dir, controlled(off))?.0);
            let dir = b.work.join(format!("tel-on-{n}-{r}"));
            sixteen.push(processes_configured(&s, Wake::Auto, None, &dir, controlled(on))?.0);
        }
        // The size of the record: one more run of each with every tick recorded.
        s.output.recording = true;
        s.output.every = 1;
        let frames = (s.ticks() + 1) as f64 * n as f64;
        let mut size = Vec::new();
        for (tag, lib) in [("off", off), ("on", on)] {
            let dir = b.work.join(format!("tel-size-{tag}-{n}"));
            processes_configured(&s, Wake::Auto, None, &dir, controlled(lib))?;
            size.push(std::fs::metadata(dir.join("run.bin"))?.len() as f64 / frames);
        }
        let (om, olo, ohi) = median_spread(&mut none);
        let (vm, vlo, vhi) = median_spread(&mut sixteen);
        t.row([
            format!("N = {n}"),
            format!("{om:.0} [{olo:.0}–{ohi:.0}]"),
            format!("{vm:.0} [{vlo:.0}–{vhi:.0}]"),
            format!("{:.2}", vm / om),
            format!("{:.1} / {:.1}", size[0], size[1]),
        ]);
    }
    b.out.push_str(&t.render());
    b.out.push('\n');
    Ok(())
}

/// The world's record of 16 values per MRV in process (fig10, every tick recorded): the run
/// as `swarm sim` writes it with and without the declarations, the difference per agent-tick.
fn in_process(out: &mut String, q: bool, work: &Path) -> Result<()> {
    use outputs::writer::{RunMeta, RunWriter};
    say("telemetry: the record in process");
    let reps = if q { 1 } else { 3 };
    let ticks = if q { 300 } else { 3000 };
    let mut s = fig10(40, ticks, &[])?;
    s.output.recording = true;
    s.output.every = 1;
    let names: Vec<String> = (0..16).map(|k| format!("v{k}")).collect();
    let values: Vec<(&str, &str)> = names.iter().map(|n| (n.as_str(), "m")).collect();
    let declared = ipc::Declared::new(&values, &[])?;
    let mut per = [Vec::new(), Vec::new()];
    for r in 0..reps {
        for (k, on) in [false, true].into_iter().enumerate() {
            let dir = work.join(format!("tel-sim-{k}-{r}"));
            std::fs::create_dir_all(&dir)?;
            let t = Instant::now();
            let ic = model::InitialConditions::generate(&s);
            let mut world = world::World::new(&s, &ic);
            let mut link = runner::engine::InProcessLink::new(&s, &ic);
            let meta = RunMeta {
                scenario: s.name.clone(),
                variant: None,
                origin: "bench".into(),
                engine: "in-process".into(),
            };
            let mrvs = if on { vec![Some(declared.clone()); 40] } else { vec![None; 40] };
            let mut writer = RunWriter::create_declared(&dir, &s, meta, recording::RunDeclarations { mrvs })?;
            let end = world::run_lockstep(&mut world, s.ticks(), &mut link, &world::FaultPlan::default(), &mut writer)?;
            writer.finish(&world, end, None)?;
            per[k].push(t.elapsed().as_secs_f64() / ((s.ticks() + 1) as f64 * 40.0) * 1e9);
        }
    }
    let (om, olo, ohi) = median_spread(&mut per[0]);
    let (vm, vlo, vhi) = median_spread(&mut per[1]);
    let mut t = Table::new(format!(
        "telemetry: in process, fig10 N = 40, every tick recorded, ns per agent-tick, median of {reps} [min–max]"
    ))
    .rights(["no values", "16 values (recorded, NaN)", "the record adds"]);
    t.row([
        "engine + every output file".to_string(),
        format!("{om:.0} [{olo:.0}–{ohi:.0}]"),
        format!("{vm:.0} [{vlo:.0}–{vhi:.0}]"),
        format!("{:+.0} ns", vm - om),
    ]);
    out.push_str(&t.render());
    out.push('\n');
    Ok(())
}
