//! The truth of a run.
//!
//! Role: true states integrated with Eq. 1 (Euler at `dt`) under the commanded track rates;
//! noise injected from per-MRV seeded streams; the sensor models (`truth`, `full`, `partial`)
//! with the target-relative part of a fix gated by the target range; neighbours gated by the MRV
//! range through a spatial grid (O(N) per tick); accounting of arrivals, collisions and
//! separations; and the scheduler that drives any [`scheduler::AgentLink`] (the in-process
//! agents, or agent processes through the `runtime` crate's link) with the same fault plan.
//!
//! Limits: the world never runs an agent's filter or controller; it only moves messages between
//! the truth and the agents.

pub mod accounting;
pub mod comms;
pub mod delay;
pub mod event;
pub mod faults;
pub mod range_gate;
pub mod scheduler;
pub mod sensors;
pub mod world;

pub use accounting::{Accounting, Collisions, PairSet, sorted_pairs};
pub use comms::MessageCounts;
pub use event::{Cause, Event, EventKind};
pub use faults::{FaultAction, FaultPlan, FaultPlanError, PlannedFault, scenario_plan};
pub use range_gate::RangeGate;
pub use scheduler::{
    AgentLink, Asked, Detector, Engine, Failure, FailureKind, LinkError, RestartCause, RunEnd, TickSink, TickView,
    run_lockstep,
};
pub use world::{Status, World};
