//! `mrv_swarm`: the glue behind the `swarm` command: scenario loading, the in-process engine,
//! the output folder (CSV, `summary.json`, `events.csv`), the `run.bin` recording and the
//! figures. The math lives in `model`, `agents` and `world`; the process contract in `ipc`.

pub mod analysis;
pub mod bench;
#[cfg(feature = "zenoh")]
pub mod bridge;
pub mod build_info;
pub mod cli;
pub mod cmd;
pub mod engine;
pub mod errors;
pub mod figures;
pub mod files;
#[cfg(feature = "mcap")]
pub mod foxglove;
pub mod logging;
pub mod mc;
pub mod output;
pub mod recording;
pub mod runtime;
pub mod scenario_source;
pub mod view;
