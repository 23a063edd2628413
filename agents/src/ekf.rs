//! Extended Kalman filter of the report: pure `predict` and `update`.
//!
//! Matrices and shapes (report notation):
//! - `p̂` 3×1 state estimate `(x, y, θ)`; `P` 3×3 covariance;
//! - `F` 3×3 (Eq. 8), `G` 3×2 (Eq. 9), `Q` 2×2 process noise of the track rates (Eq. 10);
//! - `H` m×3 measurement Jacobian (Eq. 25), `Λ_vv` m×m measurement noise (Eq. 22),
//!   `K` 3×m gain (Eq. 24), m = 1, 2 or 3.

use nalgebra::{Matrix3, SMatrix, SVector};

use model::kinematics::{euler_step, f12_block, g1_block, g2_block};

use model::{Cov2, Cov3, Pose, TrackRates, Vehicle};

/// Estimate and covariance of one MRV's filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterState {
    /// `p̂`, the state estimate. θ is not wrapped (it is integrated); innovations are.
    pub x: Pose,
    /// `P`, the state covariance.
    pub p: Cov3,
}

/// Why an update was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EkfError {
    /// `S = H P Hᵀ + Λ_vv` is not symmetric positive definite (Cholesky failed), so Eq. 24 has
    /// no inverse; the prior is kept.
    #[error("innovation covariance S is not positive definite ({dim}-dimensional update)")]
    InnovationNotSpd { dim: usize },
    /// The measurement or the state holds a non-finite number.
    #[error("non-finite value in the {what}")]
    NonFinite { what: &'static str },
}

/// Result of an update: what the filter saw, for consistency checks (NIS) and the record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Innovation<const M: usize> {
    /// `ν = Ỹ − Ŷ` (Eq. 23), heading entries wrapped to (−π, π].
    pub nu: SVector<f64, M>,
    /// `S = H P Hᵀ + Λ_vv`.
    pub s: SMatrix<f64, M, M>,
    /// Normalised innovation squared `νᵀ S⁻¹ ν`, χ²(M) distributed when the filter is consistent.
    pub nis: f64,
}

/// Eq. 12: `Ṗ = F P + P Fᵀ + G Q Gᵀ`, the full (unpartitioned) Lyapunov rate.
pub fn covariance_rate(p: &Cov3, theta: f64, w_m: &TrackRates, q: &Cov2, v: &Vehicle) -> Cov3 {
    let f = model::f_jacobian(theta, w_m, v);
    let g = model::g_jacobian(theta, v);
    f * p + p * f.transpose() + g * q * g.transpose()
}

/// Eq. 19: the same rate from the partitions of Eqs. 13–18, skipping the zero blocks of `F`.
pub fn covariance_rate_partitioned(p: &Cov3, theta: f64, w_m: &TrackRates, q: &Cov2, v: &Vehicle) -> Cov3 {
    let f12 = f12_block(theta, w_m, v);
    let g1 = g1_block(theta, v);
    let g2 = g2_block(v);
    let p12 = p.fixed_view::<2, 1>(0, 2).into_owned();
    let p22 = p[(2, 2)];
    let g1q = g1 * q;
    // Eq. 19a
    let p11_dot = p12 * f12.transpose() + f12 * p12.transpose() + g1q * g1.transpose();
    // Eq. 19b
    let p12_dot = f12 * p22 + g1q * g2.transpose();
    // Eq. 19c
    let p22_dot = (g2 * q * g2.transpose())[(0, 0)];
    Matrix3::new(
        p11_dot[(0, 0)],
        p11_dot[(0, 1)],
        p12_dot.x,
        p11_dot[(1, 0)],
        p11_dot[(1, 1)],
        p12_dot.y,
        p12_dot.x,
        p12_dot.y,
        p22_dot,
    )
}

/// How the covariance is carried over one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Propagation {
    /// Eq. 11 by explicit Euler: `P + dt·Ṗ` with `Ṗ` of Eq. 12 (via Eq. 19), as the report
    /// integrates it. It drops `dt²·F P Fᵀ` and can lose positive definiteness when `dt·‖F‖` is
    /// not small (measured: the Fig. 10 step, 0.4 s, with MRVs turning back and forth at the
    /// target).
    Euler,
    /// The covariance of the Euler state step itself: `Φ P Φᵀ + dt·G Q Gᵀ` with `Φ = I + dt·F`,
    /// i.e. the Euler form plus `dt²·F₁₂F₁₂ᵀ·P₂₂` in the position block. Positive
    /// semi-definite for any step.
    Discrete,
}

/// Eqs. 3 and 11–12: propagates state and covariance over one odometry period `dt` by
/// explicit Euler, with the measured track rates `ω_m` as the reference input (Eq. 7).
///
/// `q` is the `Q` that enters Eq. 12 (a density, rad²/s); `F` and `G` are evaluated at the
/// estimate at the start of the step, which is what the Euler step linearises about.
pub fn predict(s: &FilterState, w_m: &TrackRates, dt: f64, q: &Cov2, v: &Vehicle, how: Propagation) -> FilterState {
    let theta = s.x.z;
    let p_dot = covariance_rate_partitioned(&s.p, theta, w_m, q, v);
    let mut p = s.p + p_dot * dt;
    if how == Propagation::Discrete {
        let a = f12_block(theta, w_m, v) * dt;
        let extra = a * a.transpose() * s.p[(2, 2)];
        for i in 0..2 {
            for j in 0..2 {
                p[(i, j)] += extra[(i, j)];
            }
        }
    }
    FilterState { x: euler_step(&s.x, w_m, dt, v), p: symmetrise(&p) }
}

/// Eqs. 23–26: the discrete update with innovation `ν` (computed by the measurement model,
/// heading wrapped), Jacobian `H` (Eq. 25) and measurement noise diagonal `Λ_vv` (Eq. 22).
///
/// `joseph = false` applies Eq. 26, `P⁺ = (I − K H) P`, as in the report. `joseph = true` uses
/// `(I − K H) P (I − K H)ᵀ + K Λ Kᵀ`, which is algebraically the same for the optimal gain but
/// stays symmetric positive semi-definite under rounding: use it when `P` is very large against
/// `Λ_vv` (the report's `P₀ = 100·I` against σ = 0.01 rad is such a case).
pub fn update<const M: usize>(
    s: &FilterState,
    nu: SVector<f64, M>,
    h: &SMatrix<f64, M, 3>,
    lambda_diag: &SVector<f64, M>,
    joseph: bool,
) -> Result<(FilterState, Innovation<M>), EkfError> {
    if !nu.iter().all(|v| v.is_finite()) {
        return Err(EkfError::NonFinite { what: "innovation" });
    }
    let lambda = SMatrix::<f64, M, M>::from_diagonal(lambda_diag);
    let pht = s.p * h.transpose();
    let smat = h * pht + lambda;
    let chol = smat.cholesky().ok_or(EkfError::InnovationNotSpd { dim: M })?;
    let s_inv_nu = chol.solve(&nu);
    let nis = nu.dot(&s_inv_nu);
    // Eq. 24: K = P Hᵀ S⁻¹, from S Kᵀ = H P (S and P symmetric).
    let k = chol.solve(&pht.transpose()).transpose();
    let x = s.x + k * nu; // Eq. 23
    let i_kh = Matrix3::identity() - k * h;
    let p = if joseph { i_kh * s.p * i_kh.transpose() + k * lambda * k.transpose() } else { i_kh * s.p }; // Eq. 26
    if !x.iter().chain(p.iter()).all(|v| v.is_finite()) {
        return Err(EkfError::NonFinite { what: "posterior" });
    }
    Ok((FilterState { x, p: symmetrise(&p) }, Innovation { nu, s: smat, nis }))
}

#[inline]
fn symmetrise(p: &Cov3) -> Cov3 {
    (p + p.transpose()) * 0.5
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Matrix2, Vector3};
    use proptest::prelude::*;

    fn vehicle() -> Vehicle {
        Vehicle { track_radius_right: 0.5, track_radius_left: 0.4, track_base: 2.0, body_radius: 1.0 }
    }

    proptest! {
        #[test]
        fn eq19_partitioned_rate_equals_eq12(
            th in -7.0f64..7.0, wr in -5.0f64..5.0, wl in -5.0f64..5.0,
            a in prop::array::uniform6(-3.0f64..3.0), q1 in 0.0f64..2.0, q2 in 0.0f64..2.0,
        ) {
            let l = Matrix3::new(a[0], 0.0, 0.0, a[1], a[2], 0.0, a[3], a[4], a[5]);
            let p = l * l.transpose() + Matrix3::identity() * 0.1;
            let q = Matrix2::new(q1, 0.0, 0.0, q2);
            let w = TrackRates::new(wr, wl);
            let full = covariance_rate(&p, th, &w, &q, &vehicle());
            let part = covariance_rate_partitioned(&p, th, &w, &q, &vehicle());
            prop_assert!((full - part).abs().max() < 1e-10);
        }
    }

    #[test]
    fn discrete_propagation_is_the_exact_covariance_of_the_euler_step() {
        let p = Matrix3::new(0.004, 0.0, 0.0030, 0.0, 0.004, 0.0, 0.0030, 0.0, 0.0025);
        let s = FilterState { x: Pose::new(0.3, -1.2, 0.4), p };
        let v = Vehicle::default();
        let w = TrackRates::new(-3.2, -2.9);
        let q = Matrix2::identity() * 0.01;
        let discrete = predict(&s, &w, 0.4, &q, &v, Propagation::Discrete);
        let mut phi = Matrix3::identity();
        let f12 = f12_block(s.x.z, &w, &v);
        phi[(0, 2)] = 0.4 * f12.x;
        phi[(1, 2)] = 0.4 * f12.y;
        let g = model::g_jacobian(s.x.z, &v);
        let direct = phi * p * phi.transpose() + g * q * g.transpose() * 0.4;
        assert_relative_eq!(discrete.p, direct, epsilon = 1e-12);
    }

    /// What happened to MRV 25 of fig10 (seed 1) at the target: it drives back and forth at
    /// 0.8 m/s, dt = 0.4 s, with a full-state fix every tick. Euler of Eq. 12 loses positive
    /// definiteness; the covariance of the Euler step never does.
    #[test]
    fn euler_of_eq12_breaks_at_the_fig10_step_and_the_discrete_form_does_not() {
        let v = Vehicle::default();
        let q = Matrix2::identity() * 0.01;
        let lam = Vector3::new(0.01, 0.01, 1e-4);
        let lost = |how: Propagation| -> Option<usize> {
            let mut s = FilterState { x: Pose::new(0.0, 0.0, 1.7), p: Cov3::identity() * 25.0 };
            for k in 0..400 {
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                let w = TrackRates::new(3.2 * sign, 3.0 * sign);
                s = predict(&s, &w, 0.4, &q, &v, how);
                if s.p.cholesky().is_none() {
                    return Some(k);
                }
                let nu = Vector3::new(0.0, 0.0, 0.0);
                s = update(&s, nu, &Matrix3::identity(), &lam, false).ok()?.0;
                s.x.z += 0.05 * sign; // the heading swings as in the cluster
            }
            None
        };
        assert!(lost(Propagation::Euler).is_some(), "Euler kept P positive definite");
        assert_eq!(lost(Propagation::Discrete), None);
    }

    #[test]
    fn full_state_update_with_huge_prior_jumps_to_the_measurement() {
        let s = FilterState { x: Pose::zeros(), p: Cov3::identity() * 100.0 };
        let z = Vector3::new(-10.0, 9.0, 0.3);
        let nu = z - s.x;
        let lam = Vector3::new(0.01, 0.01, 1e-4);
        let (post, inn) = update(&s, nu, &Matrix3::identity(), &lam, false).expect("spd");
        assert_relative_eq!(post.x, z, epsilon = 1e-3);
        assert!(post.p[(0, 0)] < 0.0101 && post.p[(2, 2)] < 1.01e-4);
        assert!(inn.nis > 0.0);
        let (pj, _) = update(&s, nu, &Matrix3::identity(), &lam, true).expect("spd");
        assert_relative_eq!(pj.p, post.p, epsilon = 1e-9);
    }

    #[test]
    fn non_spd_innovation_is_a_typed_error() {
        let s = FilterState { x: Pose::zeros(), p: -Cov3::identity() };
        let r = update(&s, Vector3::new(1.0, 1.0, 1.0), &Matrix3::identity(), &Vector3::new(0.1, 0.1, 0.1), false);
        assert_eq!(r.unwrap_err(), EkfError::InnovationNotSpd { dim: 3 });
        let s = FilterState { x: Pose::zeros(), p: Cov3::identity() };
        let r = update(&s, Vector3::new(f64::NAN, 1.0, 1.0), &Matrix3::identity(), &Vector3::new(0.1, 0.1, 0.1), false);
        assert!(matches!(r, Err(EkfError::NonFinite { .. })));
    }

    #[test]
    fn propagation_grows_covariance_along_the_track() {
        let v = vehicle();
        let s = FilterState { x: Pose::zeros(), p: Cov3::identity() * 1e-6 };
        let q = Matrix2::identity() * 0.01;
        let mut st = s;
        for _ in 0..100 {
            st = predict(&st, &TrackRates::new(2.0, 2.5), 0.01, &q, &v, Propagation::Euler);
        }
        assert!(st.p[(2, 2)] > s.p[(2, 2)]);
        assert!(st.p[(0, 0)] > s.p[(0, 0)]);
        assert!(st.p.cholesky().is_some());
        assert!(st.x.x > 0.0);
    }
}
