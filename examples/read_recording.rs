//! Reading `run.bin`, the binary recording every run writes: the header (scenario, seed, MRVs),
//! then one frame per recorded tick, read one at a time. Prints each MRV's final position error
//! and the ticks at which faults were applied.
//!
//! ```text
//! swarm sim fig10 --out out/demo -q
//! cargo run --release --example read_recording -- out/demo/cooperation/run.bin
//! ```

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use recording::RecordingReader;

fn main() -> Result<()> {
    let Some(path) = std::env::args_os().nth(1).map(PathBuf::from) else {
        bail!("usage: read_recording RUN.bin (a run folder's run.bin, e.g. out/demo/cooperation/run.bin)");
    };
    let mut r = RecordingReader::open(&path).with_context(|| format!("opening {}", path.display()))?;
    let h = r.header.clone();
    println!(
        "{}: scenario {} (variant {:?}), seed {}, {} MRVs, dt {} s",
        path.display(),
        h.scenario,
        h.variant,
        h.seed,
        h.mrvs,
        h.dt
    );
    let mut last = None;
    let mut frames = 0;
    // Frames come one at a time: a recording of any length is read in constant memory.
    while let Some(f) = r.next_frame()? {
        for fault in &f.faults {
            println!("tick {}: {} of agent {}", fault.tick, fault.fault, fault.agent);
        }
        frames += 1;
        last = Some(f);
    }
    let Some(f) = last else { bail!("{}: no frames", path.display()) };
    println!(
        "{frames} frames, last at t = {} s{}",
        f.time,
        if r.truncated { " (the file is cut: the run was killed)" } else { "" }
    );
    for (i, m) in f.mrvs.iter().enumerate() {
        let err = (m.estimate[0] - m.truth[0]).hypot(m.estimate[1] - m.truth[1]);
        println!("MRV {i:3}: at ({:8.2}, {:8.2}), estimate off by {err:6.3} m", m.truth[0], m.truth[1]);
    }
    Ok(())
}
