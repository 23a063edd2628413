//! Shared mathematics of the micro-robotic vehicle (MRV) after Schaub & Junkins,
//! *Dynamics and control of micro-robot swarms: planar motion and state estimation*.
//!
//! Role: the one crate that both the truth (`world`) and the mind (`agents`) depend on.
//! It holds the two-track kinematics of Eq. 1, its Jacobians (Eqs. 8–9), the closed-form
//! least-squares inverse of `B` (Eqs. 38–40), angle wrapping, vehicle parameters, and the
//! scenario types with their validation.
//!
//! Limits: no I/O. Functions that need randomness take the generator as an argument;
//! scenario parsing takes text, never a path.

pub mod angles;
pub mod atan;
pub mod failures;
pub mod initial;
pub mod kinematics;
pub mod rng;
pub mod scenario;
pub mod text;
pub mod types;
pub mod vehicle;

pub use angles::wrap_angle;
pub use atan::Atan2;
pub use failures::Failures;
pub use initial::{InitialConditions, MrvStart};
pub use kinematics::{
    b_matrix, euler_step, f_jacobian, g_jacobian, pose_rate, track_rates_least_squares, track_rates_of_twist,
};
pub use scenario::{Scenario, ScenarioError};
pub use types::{Cov2, Cov3, Pose, TrackRates};
pub use vehicle::Vehicle;
