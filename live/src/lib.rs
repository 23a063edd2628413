//! The run seen by other tools, from the frames the run's writer records.
//!
//! - [`foxglove`] (feature `mcap`; the live server with feature `foxglove`): `run.mcap` and the
//!   Foxglove WebSocket stream, the same topics tick for tick; [`FoxgloveRequest`] is what a
//!   command asked for, checked before anything is written.
//! - [`ros2`]: `--ros2`, the run as the ROS 2 node `mrv_swarm` over rmw_zenoh (feature `ros2`),
//!   its topics, and `swarm export --mcap --profile ros2` (a rosbag2 MCAP, feature `mcap`).
//!
//! Limits: nothing here feeds back into a run. Each sink is an observer of the `outputs`
//! crate's writer and sees a frame after the world stepped, so a run's files are the same bytes
//! with or without it. Callers pass [`LiveOptions`], never the command line.

#[cfg(feature = "mcap")]
pub mod foxglove;
pub mod foxglove_request;
pub mod ros2;

pub use foxglove_request::FoxgloveRequest;
pub use ros2::{Ros2Info, Ros2Request};

/// What a command asked of the live sinks (the `swarm` flags of the same names).
#[derive(Debug, Clone, Default)]
pub struct LiveOptions {
    /// `--foxglove[=HOST:PORT]`: serve the run live at this address.
    pub foxglove: Option<String>,
    /// `--pace`: simulated seconds per wall second while a client watches.
    pub pace: Option<f64>,
    /// `--foxglove-wait`: seconds to wait for a client before the first tick.
    pub foxglove_wait: Option<f64>,
    /// `--ros2[=ENDPOINT]`: publish the run to ROS 2 through this Zenoh endpoint.
    pub ros2: Option<String>,
    /// `--ros2-domain`: the ROS domain id.
    pub ros2_domain: Option<u32>,
    /// `--quiet`: print nothing but errors.
    pub quiet: bool,
}
