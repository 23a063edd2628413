//! Agents and controllers on other hosts, on top of the `runtime` transport.
//!
//! - [`bridge`] (feature `zenoh`): the Zenoh bridge. Its world side (`swarm bridge`) opens the
//!   remote agents' ports in the world's iceoryx2 run; its agent side (`swarm agents`) plays the
//!   world for the agents of another host.
//! - [`ros2`] (feature `ros2`): the run as the ROS 2 node `mrv_swarm` over rmw_zenoh, and
//!   `--ros2-control`, MRVs steered by a ROS 2 node's `Twist`.
//!
//! Limits: no math and no outputs; what crosses the wire is `ipc`'s and the `ros2` crate's.

#[cfg(feature = "zenoh")]
pub mod bridge;
#[cfg(feature = "ros2")]
pub mod ros2;
