//! Track rates from a potential gradient (Eqs. 36–40), and the prescribed rates of the
//! estimator runs (Eqs. 28, 34).

use nalgebra::Vector3;

use model::{TrackRates, Vehicle};

/// Below this `‖∇V‖` the MRV is at a critical point of its potential (the goal, or a balance of
/// attraction and repulsion): Eq. 37 is undefined and the MRV stands still.
pub const GRADIENT_SINGULAR: f64 = 1e-12;

/// Eqs. 37 and 40: `ω = −γ/‖∇V‖ · (BᵀB)⁻¹Bᵀ ∇V` in the closed form of Eq. 40,
/// `ω_r = −γ/‖∇V‖ (cos θ ∂ₓV + sin θ ∂ᵧV + R_w/2 ∂θV)/R_r`,
/// `ω_l = −γ/‖∇V‖ (cos θ ∂ₓV + sin θ ∂ᵧV − R_w/2 ∂θV)/R_l`.
///
/// Returns zero rates where `‖∇V‖ < GRADIENT_SINGULAR` or the gradient is not finite, so that
/// no NaN ever leaves the controller.
#[inline]
pub fn track_rates(theta: f64, grad: &Vector3<f64>, gamma: f64, v: &Vehicle) -> TrackRates {
    let norm = grad.norm();
    if norm < GRADIENT_SINGULAR || !norm.is_finite() || !theta.is_finite() {
        return TrackRates::zeros();
    }
    let (s, c) = theta.sin_cos();
    let along = c * grad.x + s * grad.y;
    let turn = 0.5 * v.track_base * grad.z;
    let scale = -gamma / norm;
    TrackRates::new(scale * (along + turn) / v.track_radius_right, scale * (along - turn) / v.track_radius_left)
}

/// Eqs. 28 and 34: prescribed track rates `ω(t) = a + b·t`.
#[inline]
pub fn prescribed_track_rates(t: f64, a: [f64; 2], b: [f64; 2]) -> TrackRates {
    TrackRates::new(a[0] + b[0] * t, a[1] + b[1] * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::{Pose, track_rates_least_squares};
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn closed_form_equals_eq40_matrix(th in -7.0f64..7.0, g in prop::array::uniform3(-100.0f64..100.0)) {
            let v = Vehicle { track_radius_right: 0.5, track_radius_left: 0.7, track_base: 2.0, body_radius: 1.0 };
            let grad = Vector3::from(g);
            prop_assume!(grad.norm() > 1e-6);
            let m = track_rates_least_squares(th, &v);
            let expect = -m * grad / grad.norm();
            let got = track_rates(th, &grad, 1.0, &v);
            prop_assert!((expect - got).abs().max() < 1e-9 * (1.0 + expect.abs().max()));
        }
    }

    #[test]
    fn motion_goes_down_the_gradient() {
        let v = Vehicle::default();
        let p = Pose::new(0.0, 0.0, 0.0);
        // V increases with x: the MRV (facing +x) must back up.
        let w = track_rates(p.z, &Vector3::new(1.0, 0.0, 0.0), 1.0, &v);
        let rate = model::pose_rate(&p, &w, &v);
        assert!(rate.x < 0.0);
        assert_eq!(track_rates(0.0, &Vector3::zeros(), 1.0, &v), TrackRates::zeros());
        assert_eq!(track_rates(0.0, &Vector3::new(f64::NAN, 0.0, 0.0), 1.0, &v), TrackRates::zeros());
    }
}
