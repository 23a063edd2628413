//! Fixed-size nalgebra aliases, so that shape errors fail at compile time.

use nalgebra::{Matrix2, Matrix3, Matrix3x2, SMatrix, Vector2, Vector3};

/// MRV state `p = (x, y, θ)`: position in the target frame (m) and heading (rad).
/// The target is the origin (report, Problem statement).
pub type Pose = Vector3<f64>;

/// Track angular rates `ω = (ω_r, ω_l)` (rad/s).
pub type TrackRates = Vector2<f64>;

/// 3×3 state covariance `P`.
pub type Cov3 = Matrix3<f64>;

/// 2×2 process-noise covariance `Q` of the track rates (Eq. 10).
pub type Cov2 = Matrix2<f64>;

/// The 3×2 input matrix `B(p)` of Eq. 1, also `G` of Eq. 9.
pub type InputMatrix = Matrix3x2<f64>;

/// The 2×3 least-squares inverse `(BᵀB)⁻¹Bᵀ` of Eq. 40.
pub type InverseInputMatrix = SMatrix<f64, 2, 3>;
