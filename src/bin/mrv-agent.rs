//! `mrv-agent --run R --id I`: the lean agent executable a world spawns, one per MRV. It runs
//! what `swarm agent` runs ([`runtime::agent_process`]) without the rest of `swarm`:
//! no clap command line of every mode, no figures, plotters, Zenoh or Foxglove, so each of the
//! hundreds of agent processes maps and touches less.

use std::process::ExitCode;

use mrv_swarm::errors::Exit;
use mrv_swarm::errors;
use runtime::{build_info, logging};
use runtime::agent_process::{AgentOptions, run};

const USAGE: &str = "usage: mrv-agent --run RUN --id ID [--wake auto|block|spin|hybrid:US|yield:US] [--join-timeout S]\n       mrv-agent exec -- PROG ARGS…\n       mrv-agent --version";

/// The flags, or `None` when `--version` or `--help` answered.
fn parse(mut args: impl Iterator<Item = String>) -> Result<Option<AgentOptions>, String> {
    let (mut run, mut id) = (None, None);
    let mut opts = AgentOptions { run: String::new(), id: 0, wake: ipc::Wake::Auto, join_timeout: 30.0 };
    while let Some(flag) = args.next() {
        let (name, inline) = match flag.split_once('=') {
            Some((n, v)) if n.starts_with("--") => (n.to_string(), Some(v.to_string())),
            _ => (flag.clone(), None),
        };
        let mut value =
            || inline.clone().or_else(|| args.next()).ok_or_else(|| format!("{name}: expected a value\n{USAGE}"));
        match name.as_str() {
            "--run" => run = Some(value()?),
            "--id" => {
                let v = value()?;
                id = Some(v.parse::<u32>().map_err(|_| format!("--id {v}: expected an MRV id (an integer ≥ 0)"))?);
            }
            "--wake" => {
                let v = value()?;
                opts.wake = v.parse().map_err(|e| format!("--wake {v}: {e}"))?;
            }
            "--join-timeout" => {
                let v = value()?;
                opts.join_timeout = v
                    .parse::<f64>()
                    .ok()
                    .filter(|s| s.is_finite() && *s >= 0.0)
                    .ok_or_else(|| format!("--join-timeout {v}: expected seconds ≥ 0"))?;
            }
            "--version" | "-V" => {
                println!("mrv-agent {}", build_info::build_string());
                return Ok(None);
            }
            "--help" | "-h" => {
                println!("{USAGE}");
                return Ok(None);
            }
            other => return Err(format!("unexpected argument `{other}`\n{USAGE}")),
        }
    }
    opts.run = run.ok_or_else(|| format!("--run: required\n{USAGE}"))?;
    opts.id = id.ok_or_else(|| format!("--id: required\n{USAGE}"))?;
    Ok(Some(opts))
}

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
    logging::init_lean();
    let opts = match parse(std::env::args().skip(1)) {
        Ok(Some(o)) => o,
        Ok(None) => return ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("mrv-agent: {msg}");
            return Exit::BadInput.into();
        }
    };
    match run(&opts) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("mrv-agent: {e:#}");
            errors::exit_code(&e).into()
        }
    }
}
