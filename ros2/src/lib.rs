//! The ROS 2 wire of mrv-swarm, without ROS and without I/O.
//!
//! - [`cdr`]: little-endian CDR (XCDR1) with its 4-byte encapsulation header, the payload of
//!   every ROS 2 message on rmw_zenoh and in a rosbag2 MCAP.
//! - [`msgs`]: the standard messages the swarm publishes (`PoseStamped`,
//!   `PoseWithCovarianceStamped`, `TFMessage`, `MarkerArray`, `Clock`, `String`,
//!   `Float64MultiArray`) and reads (`Twist`), field for field as ROS 2 Jazzy defines them.
//! - [`types`]: their type names, RIHS01 hashes and `ros2msg` definitions.
//! - [`graph`]: rmw_zenoh's names: data key expressions, liveliness tokens, the QoS string, the
//!   33-byte attachment and the entity GID.
//!
//! The zenoh session that carries these lives in `remote::ros2`; the world and the agents
//! never see this crate.

pub mod cdr;
pub mod graph;
pub mod msgs;
pub mod types;
mod types_table;

pub use cdr::{CdrError, CdrReader, CdrWriter};
pub use graph::{Attachment, EntityKind, Qos, Reliability};
pub use types::TypeInfo;
