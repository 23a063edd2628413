//! `swarm clean`: removes what dead runs left in `/dev/shm` (shared memory and iceoryx2 root paths).

use std::process::ExitCode;

use anyhow::Result;

use ipc::namespace::runs_on_disk;
use ipc::{Namespace, RunNames};

use crate::cli::CleanArgs;
use crate::errors::bad_input;

pub fn run(args: &CleanArgs) -> Result<ExitCode> {
    let runs = if args.run.is_empty() {
        runs_on_disk()
    } else {
        for r in &args.run {
            RunNames::new(r).map_err(|e| bad_input(format!("--run: {e}")))?;
        }
        args.run.clone()
    };
    let (mut removed, mut live) = (0, 0);
    for run in runs {
        if base::signals::stopping() {
            println!("{removed} dead runs cleaned, {live} live runs left alone (interrupted)");
            return Err(crate::errors::Interrupted::at("cleaning"));
        }
        let ns = Namespace::new(RunNames::new(&run)?)?;
        // Held from here to the last removal: a run that starts meanwhile waits for it.
        let Some(lock) = ns.try_exclusive()? else {
            println!("run {run}: live or starting (a process holds its lock), left alone");
            live += 1;
            continue;
        };
        // Agents in other languages may not take the lock: their live nodes count too.
        let (alive, _) = ns.node_counts();
        if alive > 0 {
            println!("run {run}: live ({alive} nodes), left alone");
            live += 1;
            continue;
        }
        let n = lock.remove_run_files(&ns);
        if n > 0 {
            println!("run {run}: removed {n} files");
            removed += 1;
        }
    }
    println!("{removed} dead runs cleaned, {live} live runs left alone");
    Ok(ExitCode::SUCCESS)
}
