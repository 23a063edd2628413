//! `mrv_swarm`: the command line of the `swarm` and `mrv-agent` binaries ([`cli`]), one module
//! per command ([`cmd`]) over the product's crates, and what a failure exits with ([`errors`]).
//!
//! The crates, bottom up: `model` (scenarios, kinematics, potentials), `agents` (the EKF and
//! the controller), `world` (the truth, sensors, faults), `ipc` (the wire), `runtime` (the
//! process transport), `remote` (Zenoh bridge, ROS 2 node), `recording` (`run.bin`), `outputs`
//! (the run folder, figures, viewer), `live` (Foxglove, ROS 2 topics), `runner` (scenario
//! loading, the in-process engine, the world process), `mc` (Monte Carlo, the study), `bench`
//! (`swarm bench`). The README's architecture section maps each to its files.

pub mod cli;
pub mod cmd;
pub mod errors;

// The build's identity and the Zenoh bridge, kept here by name for the scripts and tests that
// import them from `mrv_swarm`.
pub use base::build_info;
#[cfg(feature = "zenoh")]
pub use remote::bridge;
