//! `mrv-agent --run R --id I [--controller LIB.so]`: the lean agent executable a world spawns,
//! one per MRV (with `--controller`, a C or C++ controller library's instead of the built-in
//! agent; see `native`). It runs
//! what `swarm agent` runs ([`runtime::agent_process`]) without the rest of `swarm`:
//! no clap command line of every mode, no figures, plotters, Zenoh or Foxglove, so each of the
//! hundreds of agent processes maps and touches less.

use std::process::ExitCode;

use base::build_info;
use mrv_swarm::errors;
use mrv_swarm::errors::Exit;
use runtime::agent_process::{AGENT_FLAGS, AgentFlags, parse_flags, run};
use runtime::logging;

/// `mrv-agent exec -- PROG ARGS…`: how a world starts a program of the user's. It asks the
/// kernel for SIGTERM when its parent (the world's run thread) dies, checks that the world is
/// still there, and becomes the program (`PR_SET_PDEATHSIG` survives the exec). The world keeps
/// spawning with `posix_spawn`: a fork of a world that has run for a while (a Monte Carlo
/// study's) cost more than the run's ticks.
fn exec(argv: &[String]) -> ExitCode {
    use std::os::unix::process::CommandExt;
    let argv = argv.strip_prefix(&["--".to_string()]).unwrap_or(argv);
    let Some((prog, args)) = argv.split_first() else {
        eprintln!("mrv-agent exec: expected a program: mrv-agent exec -- PROG ARGS…");
        return Exit::BadInput.into();
    };
    let _ = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM);
    let parent = std::env::var(runtime::launcher::PARENT_ENV).ok().and_then(|v| v.parse::<u32>().ok());
    if parent.is_some_and(|p| p != std::os::unix::process::parent_id()) {
        // The world died before the request took hold: nobody would ever stop the program.
        return Exit::WORLD_GONE.into();
    }
    let e = std::process::Command::new(prog).args(args).exec();
    eprintln!("mrv-agent exec: `{prog}`: {e}");
    Exit::NotStarted.into()
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().is_some_and(|a| a == "exec") {
        return exec(&args[1..]);
    }
    logging::init();
    let opts = match parse_flags(std::env::args().skip(1)) {
        Ok(AgentFlags::Run(o)) => o,
        Ok(AgentFlags::Check(lib)) => {
            return runtime::agent_process::check_controller(&lib).map_or_else(failed, |line| {
                println!("{line}");
                ExitCode::SUCCESS
            });
        }
        Ok(AgentFlags::Version) => {
            println!("mrv-agent {}", build_info::build_string());
            return ExitCode::SUCCESS;
        }
        Ok(AgentFlags::Help) => {
            println!(
                "usage: mrv-agent --run RUN --id ID [--wake POLICY] [--join-timeout S] [--controller LIB]\n       mrv-agent --controller LIB --check\n       mrv-agent exec -- PROG ARGS…\n       mrv-agent --version\n\n{AGENT_FLAGS}"
            );
            return ExitCode::SUCCESS;
        }
        Err(msg) => {
            eprintln!("mrv-agent: {msg}");
            return Exit::BadInput.into();
        }
    };
    run(&opts).unwrap_or_else(failed)
}

/// An error said in one line, and its exit status.
fn failed(e: anyhow::Error) -> ExitCode {
    eprintln!("mrv-agent: {e:#}");
    errors::exit_code(&e).into()
}
