//! Measurement models `h(p)` and their Jacobians `H = ∂h/∂p` (Eqs. 20, 25), each returning the
//! innovation `ν = Ỹ − h(p̂)` with heading entries wrapped to (−π, π].

use nalgebra::{Matrix3, RowVector3, SMatrix, Vector1, Vector2, Vector3};

use model::{Pose, wrap_angle};

/// Eq. 27: full-state fix, `h(p) = p`, `H = I`.
pub fn full_state(x_hat: &Pose, position: [f64; 2], heading: f64) -> (Vector3<f64>, Matrix3<f64>) {
    let nu = Vector3::new(position[0] - x_hat.x, position[1] - x_hat.y, wrap_angle(heading - x_hat.z));
    (nu, Matrix3::identity())
}

/// Below this estimated range (m) Eq. 33's `x/r, y/r` is undefined: the range row is skipped
/// and only the compass heading updates the filter.
pub const RANGE_SINGULAR: f64 = 1e-9;

/// Eqs. 32–33: range to target and compass heading, `h(p) = (√(x²+y²), θ)`,
/// `H = [[x/r, y/r, 0], [0, 0, 1]]`. `None` when the estimate sits on the target
/// (`r̂ < RANGE_SINGULAR`), where `H` is undefined.
pub fn range_heading(x_hat: &Pose, range: f64, heading: f64) -> Option<(Vector2<f64>, SMatrix<f64, 2, 3>)> {
    let r_hat = x_hat.x.hypot(x_hat.y);
    if r_hat.is_nan() || r_hat < RANGE_SINGULAR {
        return None;
    }
    let nu = Vector2::new(range - r_hat, wrap_angle(heading - x_hat.z));
    let h = SMatrix::<f64, 2, 3>::new(x_hat.x / r_hat, x_hat.y / r_hat, 0.0, 0.0, 0.0, 1.0);
    Some((nu, h))
}

/// Compass heading alone (the target is out of range, or the range row is singular):
/// `h(p) = θ`, `H = [0, 0, 1]`.
pub fn heading_only(x_hat: &Pose, heading: f64) -> (Vector1<f64>, SMatrix<f64, 1, 3>) {
    (Vector1::new(wrap_angle(heading - x_hat.z)), RowVector3::new(0.0, 0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn range(p: &Pose) -> f64 {
        p.x.hypot(p.y)
    }

    proptest! {
        #[test]
        fn range_jacobian_matches_finite_differences(x in -100.0f64..100.0, y in -100.0f64..100.0, th in -4.0f64..4.0) {
            prop_assume!(x.hypot(y) > 1e-3);
            let p = Pose::new(x, y, th);
            let (_, h) = range_heading(&p, 0.0, 0.0).expect("regular");
            let e = 1e-6;
            for j in 0..3 {
                let mut d = Pose::zeros();
                d[j] = e;
                let dr = (range(&(p + d)) - range(&(p - d))) / (2.0 * e);
                prop_assert!((dr - h[(0, j)]).abs() < 1e-6);
                let dth = ((p + d).z - (p - d).z) / (2.0 * e);
                prop_assert!((dth - h[(1, j)]).abs() < 1e-6);
            }
            // Eq. 33: H p = h(p) because the range is homogeneous of degree one.
            let hp = h * p;
            prop_assert!((hp[0] - range(&p)).abs() < 1e-9);
        }
    }

    #[test]
    fn heading_innovation_wraps_across_pi() {
        let p = Pose::new(1.0, 0.0, 3.1);
        let (nu, _) = heading_only(&p, -3.1);
        assert!((nu[0] - (2.0 * std::f64::consts::PI - 6.2)).abs() < 1e-12);
        let (nu, _) = full_state(&p, [1.0, 0.0], -3.1);
        assert!(nu[2] > 0.0 && nu[2] < 0.1);
    }

    #[test]
    fn estimate_on_the_target_has_no_range_row() {
        assert!(range_heading(&Pose::zeros(), 5.0, 0.0).is_none());
    }
}
