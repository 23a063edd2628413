//! `swarm export RUN_DIR --mcap --profile ros2`: `run.bin` → `run.ros2.mcap`, a rosbag2 MCAP:
//! profile `ros2`, one `ros2msg` schema per type (its full definition), `cdr` messages,
//! channels with the metadata rosbag2's MCAP storage reads (`offered_qos_profiles`,
//! `topic_type_hash`), log and publish times in simulated nanoseconds, and a summary with
//! statistics. The topics and bytes are `--ros2`'s ([`super::topics`]).

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context as _, Result};

use super::topics::Ros2Topics;
use base::errors::Interrupted;
use base::signals;
use outputs::files::Staged;
use recording::RecordingReader;

/// The file an export writes next to `run.bin`.
pub const FILE: &str = "run.ros2.mcap";

/// What an export wrote.
#[derive(Debug)]
pub struct Exported {
    pub path: std::path::PathBuf,
    pub frames: u64,
    pub messages: u64,
    pub truncated: bool,
}

/// Writes `dir/run.ros2.mcap` from `dir/run.bin` (to a temporary name first).
pub fn export_ros2_mcap(dir: &Path) -> Result<Exported> {
    let bin = dir.join("run.bin");
    let mut r = RecordingReader::open(&bin)?;
    let s = recording::recorded_scenario(&bin, &r.header)?;
    let mut topics = Ros2Topics::new(&r.header, s.vehicle.body_radius).with_declarations(r.declarations.clone());
    let staged = Staged::new(&dir.join(FILE))?;
    let path = staged.tmp().to_path_buf();
    let file = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .library(format!("mrv-swarm {}", base::build_info::build_string()))
        .compression(None)
        .create(BufWriter::new(file))
        .with_context(|| format!("writing {}", path.display()))?;
    let mut channels = Vec::with_capacity(topics.topics().len());
    for t in topics.topics() {
        let schema = w.add_schema(t.ty.name, "ros2msg", t.ty.definition.as_bytes())?;
        let meta = BTreeMap::from([
            ("offered_qos_profiles".to_string(), t.qos.rosbag2_yaml()),
            ("topic_type_hash".to_string(), t.ty.hash.to_string()),
        ]);
        channels.push(w.add_channel(schema, &t.name, "cdr", &meta)?);
    }
    let mut sequence = vec![0u32; channels.len()];
    let (mut frames, mut messages) = (0u64, 0u64);
    while let Some(f) = r.next_frame()? {
        if signals::abandon_writing() {
            return Err(Interrupted::at(format!("exporting {} (not written)", staged.path().display())));
        }
        let ns = (f.time.max(0.0) * 1e9).round() as u64;
        topics.frame(&f, |k, bytes| {
            sequence[k] += 1;
            let h = mcap::records::MessageHeader {
                channel_id: channels[k],
                sequence: sequence[k],
                log_time: ns,
                publish_time: ns,
            };
            w.write_to_known_channel(&h, bytes)?;
            messages += 1;
            Ok(())
        })?;
        frames += 1;
    }
    w.finish().with_context(|| format!("finishing {}", path.display()))?;
    drop(w);
    let path = staged.commit()?;
    Ok(Exported { path, frames, messages, truncated: r.truncated })
}
