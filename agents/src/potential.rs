//! Attractive and repulsive potentials and their gradients (Eqs. 41–45).
//!
//! Both are written in terms of the offset `(Δx, Δy)` from the MRV to the other point (target,
//! beacon or neighbour) and the bearing angle, which is how the controller gets them from its
//! sensors: `Δx = ρ cos(θ + b)`, `Δy = ρ sin(θ + b)`, `φ − θ = b` for a neighbour at range `ρ`
//! and body-frame bearing `b`.

use nalgebra::Vector3;

use model::{Pose, atan, wrap_angle};

/// Below this squared distance (m²) the bearing to the attractor is undefined: the heading
/// terms of Eq. 43 are dropped.
pub const ATTRACTOR_SINGULAR_SQ: f64 = 1e-12;

/// Eq. 41: `Vᵃ = ½k₁(Δx² + Δy²) + ½k₂α²`, with `Δ = goal − p`, `φ = atan2(Δy, Δx)` (Eq. 42) and
/// `α = φ − θ` wrapped to (−π, π].
pub fn attractive_potential(p: &Pose, goal: [f64; 2], k1: f64, k2: f64) -> f64 {
    let (dx, dy) = (goal[0] - p.x, goal[1] - p.y);
    let alpha = wrap_angle(atan::atan2(dy, dx) - p.z);
    0.5 * k1 * (dx * dx + dy * dy) + 0.5 * k2 * alpha * alpha
}

/// Eq. 43: `∇Vᵃ = (−k₁Δx + k₂αΔy/ρ², −k₁Δy − k₂αΔx/ρ², −k₂α)` with `ρ² = Δx² + Δy²`.
///
/// At the attractor itself (`ρ² < ATTRACTOR_SINGULAR_SQ`) `α` is undefined and the heading
/// terms are dropped, so the gradient vanishes there.
#[inline]
pub fn attractive_gradient(dx: f64, dy: f64, alpha: f64, k1: f64, k2: f64) -> Vector3<f64> {
    let rho2 = dx * dx + dy * dy;
    if rho2 < ATTRACTOR_SINGULAR_SQ {
        return Vector3::new(-k1 * dx, -k1 * dy, 0.0);
    }
    let a = k2 * alpha / rho2;
    Vector3::new(-k1 * dx + a * dy, -k1 * dy - a * dx, -k2 * alpha)
}

/// Eq. 43 at a pose: the gradient of Eq. 41 for an attractor at `goal`.
pub fn attractive_gradient_at(p: &Pose, goal: [f64; 2], k1: f64, k2: f64) -> Vector3<f64> {
    let (dx, dy) = (goal[0] - p.x, goal[1] - p.y);
    let alpha = wrap_angle(atan::atan2(dy, dx) - p.z);
    attractive_gradient(dx, dy, alpha, k1, k2)
}

/// Parameters of the repulsive potential (Eq. 44).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Repulsion {
    /// `k₃` (range gain).
    pub k3: f64,
    /// `k₄` (heading gain).
    pub k4: f64,
    /// What `r̂` subtracts from the centre distance (m): the body radius `r_b` (the report), or
    /// `2·r_b` (`control.repulsion_model = contact`, surface to surface).
    pub rb: f64,
    /// `r₀`: width of the repulsive zone (m).
    pub r0: f64,
    /// Smallest `r̂` used (m): where bodies overlap (`r ≤ r_b`) the report's `1/r̂` is infinite.
    pub rhat_min: f64,
}

impl Repulsion {
    /// Eq. 44 is active only inside `r < r_b + r₀`.
    #[inline]
    pub fn active(&self, r: f64) -> bool {
        r < self.rb + self.r0
    }

    /// `r̂ = r − r_b`, clamped to `rhat_min`.
    #[inline]
    pub fn rhat(&self, r: f64) -> f64 {
        (r - self.rb).max(self.rhat_min)
    }
}

/// Below this distance (m) two MRVs are at the same place and no direction to flee exists:
/// the repulsive term is skipped.
pub const COINCIDENT: f64 = 1e-9;

/// Eq. 44 (with the stray bracket removed): `Vʳ = ½k₃(1/r̂ − 1/r₀)² + ½k₄β²` for `r < r_b + r₀`,
/// zero outside, with `Δ = other − p`, `r̂ = r − r_b` and `β = φ − θ − π` wrapped.
pub fn repulsive_potential(p: &Pose, other: [f64; 2], rep: &Repulsion) -> f64 {
    let (dx, dy) = (other[0] - p.x, other[1] - p.y);
    let r = dx.hypot(dy);
    if !rep.active(r) {
        return 0.0;
    }
    let beta = wrap_angle(atan::atan2(dy, dx) - p.z - std::f64::consts::PI);
    let u = 1.0 / rep.rhat(r) - 1.0 / rep.r0;
    0.5 * rep.k3 * u * u + 0.5 * rep.k4 * beta * beta
}

/// Eq. 45 (second row corrected to `Δy/(r̂² r)`):
/// `∇Vʳ = (k₃(1/r̂ − 1/r₀)Δx/(r̂²r) + k₄βΔy/r², k₃(1/r̂ − 1/r₀)Δy/(r̂²r) − k₄βΔx/r², −k₄β)`.
///
/// Zero outside `r < r_b + r₀` and at coincidence (`r < COINCIDENT`).
#[inline]
pub fn repulsive_gradient(dx: f64, dy: f64, r: f64, beta: f64, rep: &Repulsion) -> Vector3<f64> {
    if !rep.active(r) || r < COINCIDENT {
        return Vector3::zeros();
    }
    let inv_rhat = 1.0 / rep.rhat(r);
    let inv_r = 1.0 / r;
    let radial = rep.k3 * (inv_rhat - 1.0 / rep.r0) * inv_rhat * inv_rhat * inv_r;
    let tangential = rep.k4 * beta * inv_r * inv_r;
    Vector3::new(radial * dx + tangential * dy, radial * dy - tangential * dx, -rep.k4 * beta)
}

/// Eq. 45 at a pose, for another MRV at `other`.
pub fn repulsive_gradient_at(p: &Pose, other: [f64; 2], rep: &Repulsion) -> Vector3<f64> {
    let (dx, dy) = (other[0] - p.x, other[1] - p.y);
    let r = dx.hypot(dy);
    let beta = wrap_angle(atan::atan2(dy, dx) - p.z - std::f64::consts::PI);
    repulsive_gradient(dx, dy, r, beta, rep)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn num_grad(f: impl Fn(&Pose) -> f64, p: &Pose) -> Vector3<f64> {
        let e = 1e-6;
        let mut g = Vector3::zeros();
        for j in 0..3 {
            let mut d = Pose::zeros();
            d[j] = e;
            g[j] = (f(&(p + d)) - f(&(p - d))) / (2.0 * e);
        }
        g
    }

    /// True when the wrapped angle is not near its ±π cut (where V jumps) at `p`.
    fn away_from_cut(angle: f64) -> bool {
        (angle.abs() - std::f64::consts::PI).abs() > 1e-3
    }

    proptest! {
        #[test]
        fn eq43_is_the_gradient_of_eq41(
            x in -100.0f64..100.0, y in -100.0f64..100.0, th in -3.1f64..3.1,
            gx in -50.0f64..50.0, gy in -50.0f64..50.0,
        ) {
            let p = Pose::new(x, y, th);
            let (dx, dy) = (gx - x, gy - y);
            prop_assume!(dx.hypot(dy) > 0.5);
            prop_assume!(away_from_cut(wrap_angle(dy.atan2(dx) - th)));
            let g = attractive_gradient_at(&p, [gx, gy], 3.0, 20.0);
            let n = num_grad(|q| attractive_potential(q, [gx, gy], 3.0, 20.0), &p);
            prop_assert!((g - n).abs().max() < 1e-4 * (1.0 + g.abs().max()), "{g} vs {n}");
        }

        #[test]
        fn eq45_is_the_gradient_of_eq44(
            x in -5.0f64..5.0, y in -5.0f64..5.0, th in -3.1f64..3.1, ox in -5.0f64..5.0, oy in -5.0f64..5.0,
        ) {
            let rep = Repulsion { k3: 6.0, k4: 1.0, rb: 1.0, r0: 5.0, rhat_min: 0.01 };
            let p = Pose::new(x, y, th);
            let (dx, dy) = (ox - x, oy - y);
            let r = dx.hypot(dy);
            // Inside the zone, outside the clamped core, away from the zone's edge and the β cut.
            prop_assume!(r > rep.rb + 0.2 && r < rep.rb + rep.r0 - 1e-3);
            prop_assume!(away_from_cut(wrap_angle(dy.atan2(dx) - th - std::f64::consts::PI)));
            let g = repulsive_gradient_at(&p, [ox, oy], &rep);
            let n = num_grad(|q| repulsive_potential(q, [ox, oy], &rep), &p);
            prop_assert!((g - n).abs().max() < 1e-4 * (1.0 + g.abs().max()), "{g} vs {n}");
        }
    }

    #[test]
    fn repulsion_pushes_away_and_vanishes_outside_the_zone() {
        let rep = Repulsion { k3: 6.0, k4: 1.0, rb: 1.0, r0: 5.0, rhat_min: 0.01 };
        let p = Pose::new(0.0, 0.0, 0.0);
        let g = repulsive_gradient_at(&p, [3.0, 0.0], &rep);
        // Moving down the gradient (−∇V) goes away from the other MRV.
        assert!(g.x > 0.0);
        assert_eq!(repulsive_gradient_at(&p, [6.5, 0.0], &rep), Vector3::zeros());
        assert_eq!(repulsive_gradient_at(&p, [0.0, 0.0], &rep), Vector3::zeros());
        let deep = repulsive_gradient_at(&p, [0.5, 0.0], &rep);
        assert!(deep.x.is_finite() && deep.x > g.x);
    }
}
