//! ROS 2 over rmw_zenoh (feature `ros2`): the swarm as one ROS 2 node, `mrv_swarm`.
//!
//! - [`node`]: the node's zenoh session, its liveliness tokens (what `ros2 node list` and
//!   `ros2 topic list` read), its publishers and subscriptions with rmw_zenoh's attachment.
//! - [`control`]: `--ros2-control A..B`: MRVs whose track rates come from a ROS 2 node's
//!   `geometry_msgs/msg/Twist` on `/mrv_I/cmd_vel`, served from the world process as ordinary
//!   agents of the run (same deadlines, drops and faults as any agent).
//!
//! The wire formats are the `ros2` crate's; nothing here is linked into the world or agents.

pub mod control;
pub mod node;

pub use control::{Answering, ControlReport, serve_control};
pub use node::{CountingPeer, DEFAULT_ENDPOINT, Ros2Node, Ros2Publisher, Ros2Subscription, domain_from_env};
