//! Two-track MRV kinematics (report, Eq. 1) and everything derived from its input matrix `B`:
//! the Jacobians `F` and `G` used by the estimator (Eqs. 8–9, partitioned in Eqs. 14–18), and
//! the constant `BᵀB`, its inverse and the least-squares inverse `(BᵀB)⁻¹Bᵀ` used by the
//! controller (Eqs. 38–40).
//!
//! Symbols: `p = (x, y, θ)` (m, m, rad), `ω = (ω_r, ω_l)` (rad/s), track radii `R_r, R_l` (m),
//! track base `R_w` (m). Tracks do not slip (report, after Eq. 1).

use nalgebra::{Matrix2, Matrix3, RowVector2, Vector2};

use crate::types::{InputMatrix, InverseInputMatrix, Pose, TrackRates};
use crate::vehicle::Vehicle;

/// Eq. 1: the input matrix `B(p)` of `ṗ = B(p) ω`; it depends on the heading only.
pub fn b_matrix(theta: f64, v: &Vehicle) -> InputMatrix {
    let (s, c) = theta.sin_cos();
    let (rr, rl, rw) = (v.track_radius_right, v.track_radius_left, v.track_base);
    InputMatrix::new(0.5 * rr * c, 0.5 * rl * c, 0.5 * rr * s, 0.5 * rl * s, rr / rw, -rl / rw)
}

/// Eq. 1: `f(p, ω) = B(p) ω`, the pose rate of a two-track MRV.
///
/// Forward speed is `(R_r ω_r + R_l ω_l)/2`, turn rate `(R_r ω_r − R_l ω_l)/R_w`.
#[inline]
pub fn pose_rate(p: &Pose, w: &TrackRates, v: &Vehicle) -> Pose {
    let (s, c) = p.z.sin_cos();
    let speed = 0.5 * (v.track_radius_right * w.x + v.track_radius_left * w.y);
    let turn = (v.track_radius_right * w.x - v.track_radius_left * w.y) / v.track_base;
    Pose::new(speed * c, speed * s, turn)
}

/// Eq. 1 inverted: the track rates `(ω_r, ω_l)` that give forward speed `v` (m/s) and turn
/// rate `ω` (rad/s), `ω_r = (v + ω R_w/2)/R_r`, `ω_l = (v − ω R_w/2)/R_l` (a ROS 2 `Twist`'s
/// `linear.x` and `angular.z`).
#[inline]
pub fn track_rates_of_twist(speed: f64, turn: f64, v: &Vehicle) -> TrackRates {
    let half = 0.5 * turn * v.track_base;
    TrackRates::new((speed + half) / v.track_radius_right, (speed - half) / v.track_radius_left)
}

/// Eq. 3 (with Eq. 1): one explicit Euler step `p + dt·f(p, ω)`, the report's integrator for
/// both the truth and the estimate.
#[inline]
pub fn euler_step(p: &Pose, w: &TrackRates, dt: f64, v: &Vehicle) -> Pose {
    p + pose_rate(p, w, v) * dt
}

/// Eq. 8: `F = ∂f/∂p` at heading `θ` and measured track rates `ω_m`; only the θ column is
/// non-zero.
pub fn f_jacobian(theta: f64, w: &TrackRates, v: &Vehicle) -> Matrix3<f64> {
    let f12 = f12_block(theta, w, v);
    Matrix3::new(0.0, 0.0, f12.x, 0.0, 0.0, f12.y, 0.0, 0.0, 0.0)
}

/// Eq. 9: `G = ∂f/∂ω`, which equals `B(p)` of Eq. 1 because `f` is linear in `ω`.
pub fn g_jacobian(theta: f64, v: &Vehicle) -> InputMatrix {
    b_matrix(theta, v)
}

/// Eq. 15: the non-zero 2×1 block `F₁₂` of `F` (Eq. 14).
#[inline]
pub fn f12_block(theta: f64, w: &TrackRates, v: &Vehicle) -> Vector2<f64> {
    let (s, c) = theta.sin_cos();
    let speed = 0.5 * (v.track_radius_right * w.x + v.track_radius_left * w.y);
    Vector2::new(-speed * s, speed * c)
}

/// Eq. 17: the upper 2×2 block `G₁` of `G` (Eq. 16).
#[inline]
pub fn g1_block(theta: f64, v: &Vehicle) -> Matrix2<f64> {
    let (s, c) = theta.sin_cos();
    let (rr, rl) = (v.track_radius_right, v.track_radius_left);
    Matrix2::new(0.5 * rr * c, 0.5 * rl * c, 0.5 * rr * s, 0.5 * rl * s)
}

/// Eq. 18: the lower 1×2 block `G₂ = [R_r/R_w, −R_l/R_w]` of `G` (Eq. 16); constant.
#[inline]
pub fn g2_block(v: &Vehicle) -> RowVector2<f64> {
    RowVector2::new(v.track_radius_right / v.track_base, -v.track_radius_left / v.track_base)
}

/// Eq. 38: `BᵀB`, independent of the state.
pub fn bt_b(v: &Vehicle) -> Matrix2<f64> {
    let (rr, rl, rw) = (v.track_radius_right, v.track_radius_left, v.track_base);
    let a = 4.0 / (rw * rw);
    0.25 * Matrix2::new(rr * rr * (1.0 + a), rr * rl * (1.0 - a), rr * rl * (1.0 - a), rl * rl * (1.0 + a))
}

/// Eq. 39 (corrected): `(BᵀB)⁻¹`. The report prints `R_w^w` in the off-diagonal and the
/// second diagonal entry; the correct exponent is 2, which is what inverting Eq. 38 gives.
pub fn bt_b_inverse(v: &Vehicle) -> Matrix2<f64> {
    let (rr, rl, rw) = (v.track_radius_right, v.track_radius_left, v.track_base);
    let rw2 = rw * rw;
    0.25 * Matrix2::new(
        (4.0 + rw2) / (rr * rr),
        (4.0 - rw2) / (rr * rl),
        (4.0 - rw2) / (rr * rl),
        (4.0 + rw2) / (rl * rl),
    )
}

/// Eq. 40: the least-squares inverse `(BᵀB)⁻¹Bᵀ` in closed form,
/// `[[cos θ/R_r, sin θ/R_r, R_w/(2R_r)], [cos θ/R_l, sin θ/R_l, −R_w/(2R_l)]]`.
pub fn track_rates_least_squares(theta: f64, v: &Vehicle) -> InverseInputMatrix {
    let (s, c) = theta.sin_cos();
    let (rr, rl, rw) = (v.track_radius_right, v.track_radius_left, v.track_base);
    InverseInputMatrix::new(c / rr, s / rr, rw / (2.0 * rr), c / rl, s / rl, -rw / (2.0 * rl))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn vehicle() -> Vehicle {
        Vehicle { track_radius_right: 0.45, track_radius_left: 0.6, track_base: 2.3, body_radius: 1.0 }
    }

    #[test]
    fn b_times_omega_is_pose_rate() {
        let v = vehicle();
        let p = Pose::new(3.0, -2.0, 0.7);
        let w = TrackRates::new(1.3, -0.4);
        assert_relative_eq!(b_matrix(p.z, &v) * w, pose_rate(&p, &w, &v), epsilon = 1e-14);
    }

    #[test]
    fn equal_track_rates_drive_straight_and_opposite_rates_spin_in_place() {
        let v = Vehicle::default();
        let p = Pose::new(0.0, 0.0, 0.0);
        let straight = pose_rate(&p, &TrackRates::new(2.0, 2.0), &v);
        assert_relative_eq!(straight, Pose::new(1.0, 0.0, 0.0), epsilon = 1e-15);
        let spin = pose_rate(&p, &TrackRates::new(1.0, -1.0), &v);
        assert_relative_eq!(spin, Pose::new(0.0, 0.0, 0.5), epsilon = 1e-15);
    }

    proptest! {
        #[test]
        fn twist_rates_give_back_the_twist(speed in -5.0f64..5.0, turn in -3.0f64..3.0, th in -7.0f64..7.0) {
            let v = vehicle();
            let w = track_rates_of_twist(speed, turn, &v);
            let r = pose_rate(&Pose::new(0.0, 0.0, th), &w, &v);
            prop_assert!((r.x.hypot(r.y) - speed.abs()).abs() < 1e-12);
            prop_assert!((r.z - turn).abs() < 1e-12);
        }
    }

    proptest! {
        #[test]
        fn jacobians_match_finite_differences(
            x in -50.0f64..50.0, y in -50.0f64..50.0, th in -7.0f64..7.0,
            wr in -5.0f64..5.0, wl in -5.0f64..5.0,
        ) {
            let v = vehicle();
            let p = Pose::new(x, y, th);
            let w = TrackRates::new(wr, wl);
            let f = f_jacobian(th, &w, &v);
            let g = g_jacobian(th, &v);
            let h = 1e-6;
            for j in 0..3 {
                let mut dp = Pose::zeros();
                dp[j] = h;
                let col = (pose_rate(&(p + dp), &w, &v) - pose_rate(&(p - dp), &w, &v)) / (2.0 * h);
                for i in 0..3 {
                    prop_assert!((col[i] - f[(i, j)]).abs() < 1e-6, "F[{i},{j}]");
                }
            }
            for j in 0..2 {
                let mut dw = TrackRates::zeros();
                dw[j] = h;
                let col = (pose_rate(&p, &(w + dw), &v) - pose_rate(&p, &(w - dw), &v)) / (2.0 * h);
                for i in 0..3 {
                    prop_assert!((col[i] - g[(i, j)]).abs() < 1e-6, "G[{i},{j}]");
                }
            }
        }

        #[test]
        fn eq40_equals_numerical_pseudo_inverse(th in -7.0f64..7.0, rr in 0.1f64..3.0, rl in 0.1f64..3.0, rw in 0.2f64..6.0) {
            let v = Vehicle { track_radius_right: rr, track_radius_left: rl, track_base: rw, body_radius: 1.0 };
            let b = b_matrix(th, &v);
            let pinv = b.pseudo_inverse(1e-12).expect("B has full column rank");
            let closed = track_rates_least_squares(th, &v);
            prop_assert!((pinv - closed).abs().max() < 1e-9 * (1.0 + closed.abs().max()));
            // Eqs. 38 and 39 are the Gram matrix and its inverse.
            prop_assert!((b.transpose() * b - bt_b(&v)).abs().max() < 1e-12);
            prop_assert!((bt_b(&v) * bt_b_inverse(&v) - Matrix2::identity()).abs().max() < 1e-9);
        }
    }

    #[test]
    fn partition_blocks_assemble_f_and_g() {
        let v = vehicle();
        let w = TrackRates::new(0.8, 1.7);
        let th = -2.1;
        let f = f_jacobian(th, &w, &v);
        let f12 = f12_block(th, &w, &v);
        assert_relative_eq!(f[(0, 2)], f12.x);
        assert_relative_eq!(f[(1, 2)], f12.y);
        let g = g_jacobian(th, &v);
        let g1 = g1_block(th, &v);
        let g2 = g2_block(&v);
        for i in 0..2 {
            for j in 0..2 {
                assert_relative_eq!(g[(i, j)], g1[(i, j)]);
            }
            assert_relative_eq!(g[(2, i)], g2[i]);
        }
    }
}
