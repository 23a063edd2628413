//! `mrv_swarm`: the glue behind the `swarm` command: scenario loading, the in-process engine,
//! the output folder (CSV, `summary.json`, `events.csv`), the `run.bin` recording and the
//! figures, and the tools (`bench`, `mc`, `study`). The math lives in `model`, `agents` and `world`;
//! the process contract in `ipc`, the process transport in `runtime`.

pub mod analysis;
pub mod bench;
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
#[cfg(feature = "mcap")]
pub mod ros2_export;
#[cfg(feature = "ros2")]
pub mod ros2_out;
pub mod ros2_topics;
pub mod scenario_source;
pub mod view;
pub mod world_run;

// The build's identity and the Zenoh bridge live in the `runtime` crate; kept here by name for
// the scripts and tests that import them from `mrv_swarm`.
#[cfg(feature = "zenoh")]
pub use runtime::bridge;
pub use runtime::build_info;
