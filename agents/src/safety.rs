//! Beyond the report: a decentralised safety filter on the commanded track rates
//! (`control.safety = "barrier"`), after the barrier certificates of the Robotarium
//! (Wang, Ames & Egerstedt, "Safety barrier certificates for collisions-free multirobot
//! systems", IEEE T-RO 2017).
//!
//! Each MRV changes its own rates as little as possible so that, for every sensed neighbour,
//! the safety function `h = ‖p̃ − p_j‖² − D²` cannot fall faster than the discrete-time bound
//! `h(k+1) ≥ (1 − κ)·h(k)`:
//!
//! - `p̃` is a virtual point `λ` ahead of the MRV's centre. A two-track MRV cannot move
//!   sideways, its virtual point can: `ṗ̃ = (v, λ·θ̇)` in the body frame, an invertible map
//!   of the track rates (Eq. 1), so the filter works on a single integrator.
//! - `D = 2·r_b + λ + margin`: then `‖p − p_j‖ ≥ ‖p̃ − p_j‖ − λ ≥ 2·r_b + margin`.
//! - Everything is in the body frame, from the neighbour sensor's `(ahead, left)` alone: the
//!   filter needs neither the MRV's own heading nor its position estimate.
//! - Each MRV treats its neighbours as standing still and takes the whole constraint on
//!   itself (it cannot know whether a neighbour filters too, e.g. a blind one), so two moving
//!   MRVs that both filter are safe with room to spare.
//!
//! The linearised bound `−2·d·u ≤ κ·h/dt` (with `d = p̃ − p_j`, `u = ṗ̃`) is conservative for
//! straight motion: `h(k+1) = h + 2·d·u·dt + ‖u‖²dt²`. The Robotarium's continuous-time
//! `ḣ ≥ −γ·h³` is not used: at the report's `dt = 0.4 s` and 1 m/s one tick moves `h` by
//! about 2.4 m², and the cubic bound lets it overshoot the boundary in one step.
//!
//! The minimal change is the quadratic programme `min ‖u − u₀‖²` s.t. `aₖ·u ≤ bₖ` in two
//! variables, solved exactly by the incremental algorithm of 2-D linear programming (as in
//! RVO2's `linearProgram2`): add the constraints one by one; when the optimum so far violates
//! the next, the new optimum lies on that constraint's line, a one-dimensional problem over the
//! constraints before it. Its cost is linear in the neighbours when few bind, quadratic at
//! worst; no iterations to converge, no solver tolerance, the same bits in every process.

use ipc::NeighbourObs;
use model::scenario::{Control, Safety};
use model::{TrackRates, Vehicle};

/// The constants of the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Barrier {
    /// `λ`: how far ahead of the centre the virtual point is (m).
    pub lookahead: f64,
    /// `D`: distance kept between the virtual point and a neighbour's centre (m).
    pub distance: f64,
    /// `κ/dt` (1/s).
    pub rate: f64,
}

impl Barrier {
    /// The filter of `control.safety`, or `None` for the report's law.
    pub fn from_control(c: &Control, body_radius: f64, dt: f64) -> Option<Self> {
        (c.safety == Safety::Barrier).then(|| Self {
            lookahead: c.safety_lookahead,
            distance: 2.0 * body_radius + c.safety_lookahead + c.safety_margin,
            rate: c.safety_rate / dt,
        })
    }
}

/// What the filter did to one tick's rates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Filtered {
    /// The nominal rates satisfy every constraint: returned bit for bit.
    Unchanged,
    /// The nominal rates were changed to the nearest safe ones.
    Changed,
    /// No rates satisfy every constraint (neighbours already inside `D`, on opposite sides):
    /// the MRV takes the nearest rates that bring it no closer to any of them (always
    /// possible: standing still does that).
    Relaxed,
}

/// One constraint `a·u ≤ b` on the virtual point's body-frame velocity `u`.
#[derive(Debug, Clone, Copy)]
struct HalfPlane {
    a: [f64; 2],
    b: f64,
}

impl HalfPlane {
    /// Feasible within a rounding tolerance, so that a point projected onto the line counts as
    /// on it.
    #[inline]
    fn holds(&self, u: [f64; 2]) -> bool {
        let lhs = self.a[0] * u[0] + self.a[1] * u[1];
        lhs <= self.b + 1e-9 * (1.0 + self.b.abs() + (self.a[0] * u[0]).abs() + (self.a[1] * u[1]).abs())
    }
}

/// Discrete-time barrier: the nearest safe track rates to `nominal` under one constraint
/// `−2·d·u ≤ κ·h/dt` per neighbour, solved exactly (see the module).
pub fn safe_track_rates(
    nominal: TrackRates,
    neighbours: &[NeighbourObs],
    b: &Barrier,
    v: &Vehicle,
) -> (TrackRates, Filtered) {
    let lambda = b.lookahead;
    // Eq. 1 in the body frame: forward speed and turn rate, then the virtual point's velocity.
    let speed = 0.5 * (v.track_radius_right * nominal.x + v.track_radius_left * nominal.y);
    let turn = (v.track_radius_right * nominal.x - v.track_radius_left * nominal.y) / v.track_base;
    let u0 = [speed, lambda * turn];
    if !(u0[0].is_finite() && u0[1].is_finite()) {
        return (nominal, Filtered::Unchanged);
    }
    let u0_sq = u0[0] * u0[0] + u0[1] * u0[1];
    let d2 = b.distance * b.distance;

    // (d, ‖d‖², h): no square root, as this runs for every neighbour on every tick.
    let slack = |n: &NeighbourObs| {
        let d = [lambda - n.ahead, -n.left];
        let dd = d[0] * d[0] + d[1] * d[1];
        (d, dd, dd - d2)
    };
    // The common tick, in one pass and without building the programme: nobody inside `D` and
    // the nominal velocity within every constraint (pruned or not, the answer is the same).
    let (mut inside, mut holds) = (false, true);
    for n in neighbours.iter().take(ipc::MAX_NEIGHBOURS) {
        let (d, dd, h) = slack(n);
        inside |= h < 0.0;
        // At coincidence (d = 0) there is no direction to flee: no constraint, as below.
        holds &= dd == 0.0 || HalfPlane { a: [-2.0 * d[0], -2.0 * d[1]], b: b.rate * h }.holds(u0);
    }
    if holds {
        return (nominal, Filtered::Unchanged);
    }
    let mut planes = [HalfPlane { a: [0.0; 2], b: 0.0 }; ipc::MAX_NEIGHBOURS];
    let mut m = 0;
    for n in neighbours.iter().take(ipc::MAX_NEIGHBOURS) {
        let (d, dd, h) = slack(n);
        let rhs = b.rate * h;
        // With every h ≥ 0, u = 0 is safe, so the optimum is within ‖u₀‖ of u₀ and ‖u‖ ≤ 2‖u₀‖:
        // a constraint that holds on that whole disc (2‖d‖·2‖u₀‖ ≤ b, squared) cannot bind.
        if (!inside && 16.0 * dd * u0_sq <= rhs * rhs) || dd == 0.0 {
            continue;
        }
        planes[m] = HalfPlane { a: [-2.0 * d[0], -2.0 * d[1]], b: rhs };
        m += 1;
    }
    let planes = &mut planes[..m];
    let (u, filtered) = match nearest_feasible(u0, planes) {
        Some(u) => (u, Filtered::Changed),
        None => {
            for p in planes.iter_mut() {
                p.b = p.b.max(0.0);
            }
            (nearest_feasible(u0, planes).unwrap_or([0.0, 0.0]), Filtered::Relaxed)
        }
    };
    // Back to track rates: the inverse of Eq. 1's body-frame map (exact, so Eq. 40's least
    // squares reduces to it).
    let (speed, turn) = (u[0], u[1] / lambda);
    let half_turn = 0.5 * v.track_base * turn;
    (TrackRates::new((speed + half_turn) / v.track_radius_right, (speed - half_turn) / v.track_radius_left), filtered)
}

/// The point of `∩ planes` nearest `u0`, or `None` if the planes do not intersect: the
/// incremental algorithm (see the module). The optimum is unique (the objective is strictly
/// convex), so it is the enumeration's of the tests.
fn nearest_feasible(u0: [f64; 2], planes: &[HalfPlane]) -> Option<[f64; 2]> {
    let mut u = u0;
    for (i, p) in planes.iter().enumerate() {
        if p.holds(u) {
            continue;
        }
        let aa = p.a[0] * p.a[0] + p.a[1] * p.a[1];
        if aa == 0.0 {
            return None; // 0 ≤ b < 0
        }
        // The line a·u = b as u(s) = base + s·dir, dir a unit vector along it.
        let norm = aa.sqrt();
        let base = [p.a[0] * p.b / aa, p.a[1] * p.b / aa];
        let dir = [-p.a[1] / norm, p.a[0] / norm];
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for q in &planes[..i] {
            // q.a·(base + s·dir) ≤ q.b
            let slope = q.a[0] * dir[0] + q.a[1] * dir[1];
            let room = q.b - (q.a[0] * base[0] + q.a[1] * base[1]);
            let scale = 1e-12 * (q.a[0].hypot(q.a[1]));
            if slope.abs() <= scale {
                if room < -1e-9 * (1.0 + q.b.abs()) {
                    return None; // parallel and on the wrong side
                }
            } else if slope > 0.0 {
                hi = hi.min(room / slope);
            } else {
                lo = lo.max(room / slope);
            }
        }
        if lo > hi + 1e-12 * (1.0 + lo.abs().max(hi.abs())) {
            return None;
        }
        let s = ((u0[0] - base[0]) * dir[0] + (u0[1] - base[1]) * dir[1]).clamp(lo, hi.max(lo));
        u = [base[0] + s * dir[0], base[1] + s * dir[1]];
    }
    Some(u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::{Pose, euler_step};
    use proptest::prelude::*;

    fn barrier() -> Barrier {
        let c = Control { safety: Safety::Barrier, ..Control::default() };
        Barrier::from_control(&c, 1.0, 0.4).expect("barrier")
    }

    fn obs(ahead: f64, left: f64) -> NeighbourObs {
        NeighbourObs::at(ahead.hypot(left), left.atan2(ahead), 0, false)
    }

    /// Full speed ahead: both tracks at 2 rad/s (1 m/s with the report's 0.5 m radii).
    fn ahead() -> TrackRates {
        TrackRates::new(2.0, 2.0)
    }

    #[test]
    fn far_neighbours_leave_the_rates_untouched_bit_for_bit() {
        let v = Vehicle::default();
        let w = TrackRates::new(1.7, -0.3);
        assert_eq!(safe_track_rates(w, &[obs(30.0, 2.0), obs(-8.0, 1.0)], &barrier(), &v), (w, Filtered::Unchanged));
        assert_eq!(safe_track_rates(w, &[], &barrier(), &v), (w, Filtered::Unchanged));
    }

    #[test]
    fn a_neighbour_dead_ahead_slows_the_mrv_and_one_behind_does_not() {
        let v = Vehicle::default();
        let b = barrier();
        let (w, f) = safe_track_rates(ahead(), &[obs(b.lookahead + b.distance + 0.6, 0.0)], &b, &v);
        assert_eq!(f, Filtered::Changed);
        let speed = 0.5 * (v.track_radius_right * w.x + v.track_radius_left * w.y);
        assert!((0.0..1.0).contains(&speed), "speed {speed}");
        assert_eq!(safe_track_rates(ahead(), &[obs(-(b.distance + 0.6), 0.0)], &b, &v).1, Filtered::Unchanged);
    }

    #[test]
    fn a_standing_mrv_moves_only_when_a_neighbour_is_already_inside_its_distance() {
        let v = Vehicle::default();
        let b = barrier();
        let zero = TrackRates::zeros();
        let at = |gap: f64| [obs(b.lookahead + b.distance + gap, 0.0)];
        assert_eq!(safe_track_rates(zero, &at(0.01), &b, &v), (zero, Filtered::Unchanged));
        let (w, f) = safe_track_rates(zero, &at(-0.5), &b, &v);
        assert_eq!(f, Filtered::Changed);
        assert!(w.x + w.y < 0.0, "backs away from the neighbour ahead: {w}");
    }

    #[test]
    fn boxed_in_inside_the_distance_it_moves_closer_to_none_of_them() {
        let v = Vehicle::default();
        let b = barrier();
        let lam = b.lookahead;
        // Ahead and behind the virtual point, inside D: no velocity opens both gaps at the
        // barrier's rate; the relaxed programme keeps both and slides sideways.
        let ns = [obs(lam + 1.0, 0.0), obs(lam - 1.0, 0.0)];
        let (w, f) = safe_track_rates(TrackRates::new(2.0, 1.0), &ns, &b, &v);
        assert_eq!(f, Filtered::Relaxed);
        let speed = 0.5 * (v.track_radius_right * w.x + v.track_radius_left * w.y);
        assert!(speed.abs() < 1e-9, "neither forward nor back: {w}");
        // Boxed in on four sides: it stands still.
        let ns = [obs(lam + 1.0, 0.0), obs(lam - 1.0, 0.0), obs(lam, 1.0), obs(lam, -1.0)];
        let (w, f) = safe_track_rates(ahead(), &ns, &b, &v);
        assert_eq!(f, Filtered::Relaxed);
        assert!(w.x.abs() < 1e-9 && w.y.abs() < 1e-9, "{w}");
    }

    /// The neighbours need not come nearest first: a close one behind many far ones binds.
    #[test]
    fn a_close_neighbour_after_many_far_ones_still_binds() {
        let v = Vehicle::default();
        let b = barrier();
        let mut ns: Vec<_> = (0..40).map(|k| obs(-30.0 - k as f64, 20.0)).collect();
        ns.push(obs(b.lookahead + b.distance + 0.3, 0.0));
        assert_eq!(safe_track_rates(ahead(), &ns, &b, &v).1, Filtered::Changed);
        // Even with one of them already inside D (no pruning).
        ns.insert(0, obs(-(b.distance - 0.4), 0.0));
        let (w, _) = safe_track_rates(ahead(), &ns, &b, &v);
        let speed = 0.5 * (v.track_radius_right * w.x + v.track_radius_left * w.y);
        assert!(speed < 0.9, "slowed for the one ahead: {w}");
    }

    /// The reference: the best feasible candidate among `u0`, the projections onto each line
    /// and the vertices of each pair (the optimum is one of them).
    fn by_enumeration(u0: [f64; 2], planes: &[HalfPlane]) -> Option<[f64; 2]> {
        let mut best: Option<([f64; 2], f64)> = None;
        let mut consider = |u: [f64; 2]| {
            if !(u[0].is_finite() && u[1].is_finite() && planes.iter().all(|p| p.holds(u))) {
                return;
            }
            let cost = (u[0] - u0[0]).powi(2) + (u[1] - u0[1]).powi(2);
            if best.is_none_or(|(_, c)| cost < c) {
                best = Some((u, cost));
            }
        };
        consider(u0);
        for p in planes {
            let aa = p.a[0] * p.a[0] + p.a[1] * p.a[1];
            let excess = (p.a[0] * u0[0] + p.a[1] * u0[1] - p.b) / aa;
            consider([u0[0] - excess * p.a[0], u0[1] - excess * p.a[1]]);
        }
        for (i, p) in planes.iter().enumerate() {
            for q in &planes[i + 1..] {
                let det = p.a[0] * q.a[1] - p.a[1] * q.a[0];
                if det != 0.0 {
                    consider([(p.b * q.a[1] - p.a[1] * q.b) / det, (p.a[0] * q.b - p.b * q.a[0]) / det]);
                }
            }
        }
        best.map(|(u, _)| u)
    }

    proptest! {
        /// The incremental algorithm finds the enumeration's optimum, or that there is none.
        #[test]
        fn the_incremental_programme_equals_the_enumeration(
            u0 in prop::array::uniform2(-3.0f64..3.0),
            planes in prop::collection::vec((-5.0f64..5.0, -5.0f64..5.0, -4.0f64..4.0), 0..12),
        ) {
            let planes: Vec<HalfPlane> = planes.into_iter()
                .filter(|(x, y, _)| x.hypot(*y) > 0.05)
                .map(|(x, y, b)| HalfPlane { a: [x, y], b })
                .collect();
            match (nearest_feasible(u0, &planes), by_enumeration(u0, &planes)) {
                (Some(a), Some(b)) => prop_assert!((a[0] - b[0]).abs() + (a[1] - b[1]).abs() < 1e-6, "{a:?} vs {b:?}"),
                (None, None) => {}
                (a, b) => prop_assert!(false, "{a:?} vs {b:?}"),
            }
        }

        /// The filtered rates satisfy every constraint, and no feasible candidate on a fine grid
        /// is nearer the nominal rates (the enumeration finds the optimum).
        #[test]
        fn the_filter_is_the_nearest_safe_velocity(
            wr in -3.0f64..3.0, wl in -3.0f64..3.0,
            ns in prop::collection::vec((-4.0f64..6.0, -4.0f64..4.0), 1..5),
        ) {
            let v = Vehicle::default();
            let b = barrier();
            let ns: Vec<_> = ns.into_iter().map(|(a, l)| obs(a, l)).filter(|n| n.range > 0.1).collect();
            let nominal = TrackRates::new(wr, wl);
            let (w, f) = safe_track_rates(nominal, &ns, &b, &v);
            let lam = b.lookahead;
            let to_u = |w: &TrackRates| {
                let s = 0.5 * (v.track_radius_right * w.x + v.track_radius_left * w.y);
                let t = (v.track_radius_right * w.x - v.track_radius_left * w.y) / v.track_base;
                [s, lam * t]
            };
            let ok = |u: [f64; 2]| ns.iter().all(|n| {
                let d = [lam - n.ahead, -n.left];
                let h = d[0] * d[0] + d[1] * d[1] - b.distance * b.distance;
                -2.0 * (d[0] * u[0] + d[1] * u[1]) <= b.rate * h + 1e-6
            });
            let (u0, u) = (to_u(&nominal), to_u(&w));
            let cost = |x: [f64; 2]| (x[0] - u0[0]).powi(2) + (x[1] - u0[1]).powi(2);
            match f {
                Filtered::Unchanged => prop_assert!(ok(u0) && w == nominal),
                Filtered::Changed => {
                    prop_assert!(ok(u), "{u:?} violates a constraint");
                    for i in -60..=60 {
                        for j in -60..=60 {
                            let g = [u0[0] + 0.1 * i as f64, u0[1] + 0.1 * j as f64];
                            prop_assert!(!ok(g) || cost(g) >= cost(u) - 1e-9, "{g:?} is nearer than {u:?}");
                        }
                    }
                }
                Filtered::Relaxed => {
                    let keeps = ns.iter().all(|n| {
                        let d = [lam - n.ahead, -n.left];
                        let h = d[0] * d[0] + d[1] * d[1] - b.distance * b.distance;
                        -2.0 * (d[0] * u[0] + d[1] * u[1]) <= (b.rate * h).max(0.0) + 1e-6
                    });
                    prop_assert!(keeps, "{u:?} moves closer to a neighbour inside D");
                }
            }
        }
    }

    /// Two MRVs driving head-on at full speed, both filtered, never come closer than the
    /// contact distance `2·r_b` (Euler steps of the report's dt, as the world integrates).
    #[test]
    fn two_mrvs_head_on_never_touch() {
        let v = Vehicle::default();
        let b = barrier();
        let mut p = [Pose::new(-10.0, 0.05, 0.0), Pose::new(10.0, -0.05, std::f64::consts::PI)];
        let mut closest = f64::INFINITY;
        for _ in 0..200 {
            let mut next = p;
            for i in 0..2 {
                let (me, other) = (p[i], p[1 - i]);
                let (dx, dy) = (other.x - me.x, other.y - me.y);
                let (s, c) = me.z.sin_cos();
                let n = obs(c * dx + s * dy, -s * dx + c * dy);
                let (w, _) = safe_track_rates(ahead(), &[n], &b, &v);
                next[i] = euler_step(&me, &w, 0.4, &v);
            }
            p = next;
            closest = closest.min((p[0].x - p[1].x).hypot(p[0].y - p[1].y));
        }
        assert!(closest >= 2.0, "closest approach {closest}");
    }
}
