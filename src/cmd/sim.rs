//! `swarm sim`: the in-process engine.

use std::process::ExitCode;

use anyhow::Result;

use model::InitialConditions;
use world::faults::{FaultSpec, parse_freeze, resolve};
use world::{World, run_lockstep};

use super::common::run_all;
use crate::cli::SimArgs;
use crate::engine::InProcessLink;
use crate::output::foxglove::FoxgloveRequest;
use crate::output::writer::{RunMeta, RunWriter};

pub fn run(args: &SimArgs) -> Result<ExitCode> {
    // Ctrl-C or SIGTERM ends the run at the next tick: what was computed is written and marked
    // incomplete, and the exit status is 130.
    let stop = crate::runtime::signals::install();
    let loaded = crate::scenario_source::load(&args.scenario.request())?;
    let specs: Vec<(String, FaultSpec)> = args
        .freeze_mrv
        .iter()
        .map(|s| parse_freeze("--freeze-mrv", s).map(|f| ("--freeze-mrv".to_string(), f)))
        .collect::<Result<_, _>>()?;
    // Check the fault plan against every run before anything is written.
    for (_, s) in &loaded.runs {
        resolve(&specs, args.restart_after, s, &InitialConditions::generate(s))?;
    }
    let runs: Vec<&model::Scenario> = loaded.runs.iter().map(|(_, s)| s).collect();
    let foxglove = FoxgloveRequest::start(&args.output, &runs)?;
    let origin = loaded.origin.clone();
    let (_, complete) = run_all(&loaded, &args.output, "in-process", |s, variant, dir| {
        let ic = InitialConditions::generate(s);
        let plan = resolve(&specs, args.restart_after, s, &ic)?;
        let mut world = World::new(s, &ic);
        world.set_parallel_sensing(ic.mrvs.len() >= crate::engine::PARALLEL_MIN_AGENTS);
        let mut link = InProcessLink::new(s, &ic);
        link.stop_on(stop);
        let meta = RunMeta {
            scenario: s.name.clone(),
            variant: variant.map(String::from),
            origin: origin.clone(),
            engine: "in-process".into(),
        };
        let mut writer = RunWriter::create(dir, s, meta)?;
        foxglove.attach(&mut writer, dir, s, true)?;
        let end = run_lockstep(&mut world, s.ticks(), &mut link, &plan, &mut writer)?;
        writer.finish(&world, end, None)
    })?;
    Ok(if complete { ExitCode::SUCCESS } else { ExitCode::from(130) })
}
