//! One MRV's mind.
//!
//! Role: the extended Kalman filter of the report (propagation Eqs. 2–19, update Eqs. 20–26,
//! measurement models Eq. 27 and Eqs. 32–33), the potential-gradient controller (Eqs. 36–45),
//! the can-see / can't-see beacon cooperation rule (Fig. 9), and [`Agent::tick`], the pure step
//! that turns one tick's [`ipc::SensorSample`] into one [`ipc::Command`]. The in-process engine
//! and the agent process both call `Agent::tick`.
//!
//! Limits: the agent sees only what its sensors give it: its own fixes and odometry, the
//! relative range and bearing of neighbours with their beacon, and (in `truth` mode only) its own
//! true pose. It never reads another MRV's true state.

pub mod agent;
pub mod controller;
pub mod cooperation;
pub mod ekf;
pub mod estimator;
pub mod gsf;
pub mod measurement;
pub mod potential;
pub mod relay;
pub mod safety;
pub mod search;

pub use agent::Agent;
pub use ekf::{EkfError, FilterState, Innovation, Propagation};
pub use estimator::{Estimator, Fix, FixNoise, Reading};
