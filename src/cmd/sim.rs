//! `swarm sim`: the in-process engine.

use std::process::ExitCode;

use anyhow::Result;

use model::InitialConditions;
use world::faults::{FaultSpec, parse_freeze, resolve};

use super::common::run_all;
use crate::cli::SimArgs;
use live::FoxgloveRequest;
use outputs::writer::{RunMeta, RunWriter};
use runner::engine::simulate_until;

pub fn run(args: &SimArgs) -> Result<ExitCode> {
    // Ctrl-C or SIGTERM ends the run at the next tick: what was computed is written and marked
    // incomplete, and the exit status is 130.
    let stop = base::signals::flag();
    base::signals::write_after_first_signal();
    let loaded = runner::scenario_source::load(&args.scenario.request())?;
    let specs: Vec<(String, FaultSpec)> = args
        .freeze_mrv
        .iter()
        .map(|s| parse_freeze("--freeze-mrv", s).map(|f| ("--freeze-mrv".to_string(), f)))
        .collect::<Result<_, _>>()?;
    // Check the fault plan and the memory against every run before anything is written.
    for (_, s) in &loaded.runs {
        runtime::limits::check_sim_memory(s.mrv_count())?;
        resolve(&specs, args.restart_after, s, &InitialConditions::generate(s))?;
    }
    let runs: Vec<&model::Scenario> = loaded.runs.iter().map(|(_, s)| s).collect();
    let foxglove = FoxgloveRequest::start(&args.output.live(), &runs)?;
    let ros2 = live::Ros2Request::start(&args.output.live())?;
    let origin = loaded.origin.clone();
    let (_, complete) = run_all(&loaded, &args.output, world::Engine::InProcess.name(), |s, variant, dir| {
        let ic = InitialConditions::generate(s);
        let plan = resolve(&specs, args.restart_after, s, &ic)?;
        let meta = RunMeta {
            scenario: s.name.clone(),
            variant: variant.map(String::from),
            origin: origin.clone(),
            engine: world::Engine::InProcess.name().into(),
        };
        let mut writer = RunWriter::create(dir, s, meta)?;
        foxglove.attach(&mut writer, dir, s, true)?;
        ros2.attach(&mut writer, s)?;
        let label = variant.unwrap_or(&s.name).to_string();
        let mut shown = Progress::new(&mut writer, s.ticks(), ic.mrvs.len(), &label, args.output.quiet);
        let ran = simulate_until(s, &ic, &plan, &mut shown, Some(stop));
        shown.bar.finish_and_clear();
        let (world, end) = ran?;
        writer.finish(&world, end, None)
    })?;
    ros2.close();
    Ok(if complete { ExitCode::SUCCESS } else { crate::errors::Exit::Interrupted.into() })
}

/// The run's writer, and a progress bar on a terminal for runs long enough to wait for (ticks,
/// rate, ETA), as `swarm mc` has.
struct Progress<'w> {
    writer: &'w mut RunWriter,
    bar: indicatif::ProgressBar,
}

/// Runs of fewer agent-ticks than this end before a bar would help (about a second).
const PROGRESS_MIN_AGENT_TICKS: u64 = 2_000_000;

impl<'w> Progress<'w> {
    fn new(writer: &'w mut RunWriter, ticks: u64, mrvs: usize, label: &str, quiet: bool) -> Self {
        let long = ticks.saturating_mul(mrvs as u64) >= PROGRESS_MIN_AGENT_TICKS;
        let bar = if quiet || !long {
            indicatif::ProgressBar::hidden()
        } else {
            // Drawn only when stderr is a terminal.
            indicatif::ProgressBar::with_draw_target(Some(ticks + 1), indicatif::ProgressDrawTarget::stderr())
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} {bar:30} tick {pos}/{len}  {per_sec}  {elapsed_precise} elapsed, ETA {eta_precise}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_message(format!("{label}: {mrvs} MRVs"));
        Self { writer, bar }
    }
}

impl world::TickSink for Progress<'_> {
    fn record(&mut self, view: &world::TickView<'_>) -> Result<(), world::LinkError> {
        if view.tick.is_multiple_of(8) {
            self.bar.set_position(view.tick + 1);
        }
        world::TickSink::record(self.writer, view)
    }

    fn event(&mut self, event: &world::Event) -> Result<(), world::LinkError> {
        world::TickSink::event(self.writer, event)
    }
}
