//! One function per mode.

pub mod agent;
pub mod clean;
pub mod common;
pub mod mc;
pub mod plot;
pub mod run;
pub mod sim;

use std::process::ExitCode;

use anyhow::Result;

use crate::cli::{Cli, Command};

pub fn dispatch(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Sim(a) => sim::run(&a),
        Command::Run(a) => run::run(&a, true),
        Command::World(a) => run::run(&a, false),
        Command::Agent(a) => agent::run(&a),
        Command::Clean(a) => clean::run(&a),
        Command::Plot(a) => plot::run(&a),
        Command::Mc(a) => mc::run(&a),
        Command::Bench(a) => {
            print!("{}", crate::bench::run(&a)?);
            Ok(ExitCode::SUCCESS)
        }
        Command::Bridge(a) => {
            #[cfg(feature = "zenoh")]
            {
                let _ = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM);
                let ids = run::id_range("--ids", &a.ids)?;
                crate::bridge::check_endpoint("--listen", &a.listen, false)?;
                crate::bridge::world_side(
                    &a.run,
                    &ids,
                    &a.listen,
                    a.zenoh_config.as_deref(),
                    crate::runtime::signals::install(),
                )?;
                Ok(ExitCode::SUCCESS)
            }
            #[cfg(not(feature = "zenoh"))]
            {
                let _ = a;
                Err(crate::errors::bad_input(
                    "swarm bridge: built without the `zenoh` feature (cargo build --release --features zenoh)",
                ))
            }
        }
        Command::Agents(a) => {
            #[cfg(feature = "zenoh")]
            {
                ipc::RunNames::new(&a.run).map_err(|e| crate::errors::bad_input(format!("--run: {e}")))?;
                let ids = run::id_range("--ids", &a.ids)?;
                crate::bridge::check_endpoint("--connect", &a.connect, false)?;
                let local = a.local_run.clone().unwrap_or_else(|| format!("{}-r", a.run));
                ipc::RunNames::new(&local).map_err(|e| crate::errors::bad_input(format!("--local-run: {e}")))?;
                let secs = |flag: &str, v: f64| {
                    if v.is_finite() && v > 0.0 {
                        Ok(std::time::Duration::from_secs_f64(v))
                    } else {
                        Err(crate::errors::bad_input(format!("{flag} {v}: expected seconds > 0")))
                    }
                };
                let expect_scenario = match &a.expect_scenario {
                    Some(h) => Some(u64::from_str_radix(h.trim_start_matches("0x"), 16).map_err(|_| {
                        crate::errors::bad_input(format!(
                            "--expect-scenario {h}: expected the 16-digit hex hash the world prints"
                        ))
                    })?),
                    None => None,
                };
                let side = crate::bridge::AgentSide {
                    run: &a.run,
                    ids: &ids,
                    connect: &a.connect,
                    local_run: &local,
                    join_timeout: secs("--join-timeout", a.join_timeout)?,
                    link_timeout: secs("--link-timeout", a.link_timeout)?,
                    expect_scenario,
                    zenoh_config: a.zenoh_config.as_deref(),
                };
                crate::bridge::agent_side(&side, crate::runtime::signals::install())?;
                Ok(ExitCode::SUCCESS)
            }
            #[cfg(not(feature = "zenoh"))]
            {
                let _ = a;
                Err(crate::errors::bad_input(
                    "swarm agents: built without the `zenoh` feature (cargo build --release --features zenoh)",
                ))
            }
        }
        Command::BenchPeer(a) => {
            let _ = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM);
            match a.transport.as_str() {
                "iox" => crate::bench::baseline::iox_peer(&a.run, a.id as usize, a.wait)?,
                "uds" => crate::bench::baseline::uds_peer(&a.socket, a.id)?,
                other => return Err(crate::errors::bad_input(format!("--transport {other}: expected iox or uds"))),
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Study(a) => {
            if a.runs == 0 || a.jobs == Some(0) {
                return Err(crate::errors::bad_input("--runs and --jobs must be at least 1"));
            }
            let o = crate::mc::study::StudyOptions {
                runs: a.runs,
                out: a.out.clone(),
                jobs: a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)),
                quiet: a.quiet,
            };
            let path = crate::mc::study::run_study(&o, crate::runtime::signals::install())?;
            println!("{}", path.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::View(a) => {
            let path = crate::view::write_view(&a.dir)?;
            println!("{}", path.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Scenarios => {
            for (name, text) in crate::scenario_source::BUILTIN {
                let s: model::Scenario = toml::from_str(text)?;
                println!("{name:14} {}", s.description);
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
