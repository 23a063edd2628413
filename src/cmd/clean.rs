//! `swarm clean`: removes what dead runs left in `/dev/shm` (shared memory and iceoryx2 root paths).

use std::process::ExitCode;

use anyhow::Result;

use ipc::namespace::runs_on_disk;
use ipc::{Namespace, RunNames};

use crate::cli::CleanArgs;
use crate::errors::bad_input;

pub fn run(args: &CleanArgs) -> Result<ExitCode> {
    let runs = match &args.run {
        Some(r) => {
            RunNames::new(r).map_err(|e| bad_input(format!("--run: {e}")))?;
            vec![r.clone()]
        }
        None => runs_on_disk(),
    };
    let (mut removed, mut live) = (0, 0);
    for run in runs {
        let ns = Namespace::new(RunNames::new(&run)?)?;
        let (alive, _) = ns.node_counts();
        if alive > 0 {
            println!("run {run}: live ({alive} nodes), left alone");
            live += 1;
            continue;
        }
        let n = ns.remove_files();
        if n > 0 {
            println!("run {run}: removed {n} files");
            removed += 1;
        }
    }
    println!("{removed} dead runs cleaned, {live} live runs left alone");
    Ok(ExitCode::SUCCESS)
}
