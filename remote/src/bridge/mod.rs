//! Agents on other hosts: a thin bridge between a host's iceoryx2 run namespace and Zenoh.
//!
//! - **World side** (`swarm bridge`, spawned by `swarm run --remote-agents A..B --listen EP`):
//!   opens the remote agents' ports in the world's namespace, so the world sees them as ordinary
//!   agents; every tick it sends the samples the world published for them as one Zenoh sample
//!   (`mrv/<run>/down`) and publishes the commands that come back (`mrv/<run>/up`) as theirs.
//! - **Agent side** (`swarm agents --run R --ids A..B --connect EP`): joins (its build must be the
//!   world's), receives the run spec, plays the world for the local agents in a namespace of its
//!   own (`<run>-r`: the hosts may share `/dev/shm`, as network namespaces on one machine do),
//!   spawns them, relays samples down and sends their commands up, one Zenoh sample per tick.
//!
//! Every frame carries the run token and the build; a frame of another run or build is dropped.
//! Delivery is reliable with blocking congestion control. A link that drops frames is repaired by
//! resending the last batch until it is answered; the agent side forwards each tick once. While a
//! link is down the world sees the remote agents silent (deadline) and freezes them; their
//! answers to the resent batch revive them when it returns. The service list is fixed by the
//! scenario (no discovery).
//!
//! Files: `frame.rs` (the frames and their codec), `zenoh_io.rs` (sessions, keys, endpoint
//! checks), `world_side.rs` and `agent_side.rs` (one struct each, one loop over its methods).

mod agent_side;
mod frame;
mod world_side;
mod zenoh_io;

use anyhow::Result;

pub use agent_side::{AgentSide, agent_side};
pub use frame::{FrameHeader, FrameKind, decode, encode, items};
#[cfg(feature = "ros2")]
pub(crate) use world_side::open_ports;
pub use world_side::world_side;
pub use zenoh_io::check_endpoint;

use runtime::spec::RunSpec;

/// The number of MRVs of the run a spec describes.
fn spec_mrvs(spec: &RunSpec) -> Result<usize> {
    Ok(spec.scenario()?.mrv_count())
}
