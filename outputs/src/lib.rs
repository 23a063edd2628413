//! What a run leaves behind, written from what it recorded.
//!
//! - [`folder`]: the output folder (`<dir>.partial/` renamed when whole) and its JSON.
//! - [`writer`]: the run's writer, the observer of every tick: `run.bin`, the CSVs,
//!   `events.csv`, `summary.json` (its types in [`summary`], the runs' rows in [`result`]).
//! - [`latency`]: `latency.json`, `latency.csv` and the CDF figure of a process run.
//! - [`figures`]: the report's figures redrawn from `run.bin`; [`view`]: `view.html`.
//! - [`analysis`]: the estimation errors and consistency the figures and summaries report.
//! - [`files`]: whole-or-nothing file writes; [`table`]: the one markdown table writer.
//! - [`messages`]: `messages.csv`, the messages of a run (`swarm export --messages`).
//!
//! Limits: no command line (callers pass plain options) and no processes; the live sinks
//! (Foxglove, ROS 2) are the `live` crate's, attached to the writer as observers.

pub mod analysis;
pub mod figures;
pub mod files;
pub mod folder;
pub mod latency;
pub mod messages;
pub mod result;
pub mod summary;
pub mod table;
pub mod telemetry;
pub mod view;
pub mod writer;

pub use folder::{OutputDir, variant_dirs, write_json};
