//! The contract between mrv-swarm processes.
//!
//! Role: message types that cross process boundaries (`#[repr(C)]`, `Copy`, `ZeroCopySend`,
//! fixed size, so no serialisation on the per-tick path), their validation on receipt, the
//! iceoryx2 service names of a run, and builders that size every service for the run's N.
//! The same message structs are the inputs and outputs of the world's and the agents' step
//! functions, so the in-process engine and the process loops exchange exactly the same data.
//!
//! Limits: no math. Flags are integers, never `bool`, because a foreign writer could put an
//! invalid bit pattern into shared memory.

pub mod bare;
pub mod barrier;
pub mod clock;
pub mod codec;
pub mod controller;
pub mod error;
pub mod exit;
pub mod layout;
pub mod msg;
pub mod names;
pub mod namespace;
pub mod port_files;
pub mod ports;
pub mod telemetry;
pub mod validate;
pub mod wait;
pub mod wake;

pub use barrier::TickBarrier;
pub use error::TransportError;
pub use exit::Exit;
pub use msg::*;
pub use names::{AGENT_NODE_PREFIX, RunIdError, RunNames, agent_node};
pub use namespace::Namespace;
pub use port_files::{FileKind, Port};
pub use ports::{AgentPorts, SpecPorts, SpecReader, WorldPorts};
pub use telemetry::{Channel, DeclarationError, Declared, ValueDefect, sanitise_values};
pub use validate::{
    CommandExpectation, DropReason, ReplyLimits, RunConstants, drop_detail, validate_command, validate_hello,
    validate_payload,
};
pub use wake::Wake;
