//! `swarm export RUN_DIR --messages`: the messages of a run (`comms`) from its `run.bin`, as
//! `messages.csv` (columns in docs/outputs.md).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Result;

use base::errors::bad_input;
use recording::RecordingReader;

/// What an export wrote.
pub struct MessagesExport {
    pub path: PathBuf,
    pub frames: usize,
    pub rows: usize,
    pub truncated: bool,
}

/// Writes `dir/messages.csv`: one row per message sent (`kind = sent`, `to` empty) and per
/// delivery (`kind = delivered`), tick by tick, the payload in hex after `0x` (so that every CSV
/// reader keeps it as text: `00` would be read as the number 0).
pub fn export_messages(dir: &Path) -> Result<MessagesExport> {
    let path = dir.join("run.bin");
    let mut r = RecordingReader::open(&path)?;
    let scenario = recording::recorded_scenario(&path, &r.header)?;
    if !scenario.messages_on() {
        return Err(bad_input(format!(
            "{}: the run had no messages (comms.message_bytes = 0), so there is nothing to export",
            path.display()
        )));
    }
    let mut csv = String::from("tick,time,kind,from,to,sent_tick,len,bytes\n");
    let (mut frames, mut rows) = (0, 0);
    let hex = |b: &[u8]| {
        b.iter().fold(String::from("0x"), |mut s, x| {
            let _ = write!(s, "{x:02x}");
            s
        })
    };
    while let Some(f) = r.next_frame()? {
        if frames % 64 == 0 && base::signals::abandon_writing() {
            return Err(recording::RecordingError::Interrupted { path }.into());
        }
        frames += 1;
        let Some(m) = &f.messages else { continue };
        let t = crate::analysis::time_text(f.time);
        for s in &m.sent {
            let _ = writeln!(csv, "{},{t:?},sent,{},,{},{},{}", f.tick, s.mrv, f.tick, s.bytes.len(), hex(&s.bytes));
        }
        for d in &m.delivered {
            let _ = writeln!(
                csv,
                "{},{t:?},delivered,{},{},{},{},{}",
                f.tick,
                d.from,
                d.to,
                d.sent_tick,
                d.bytes.len(),
                hex(&d.bytes)
            );
        }
        rows += m.sent.len() + m.delivered.len();
    }
    let out = dir.join("messages.csv");
    crate::files::write_whole(&out, csv.as_bytes())?;
    Ok(MessagesExport { path: out, frames, rows, truncated: r.truncated })
}
