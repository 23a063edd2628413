//! Fig. 9: how an MRV builds its potential gradient from what it senses, with the can-see /
//! can't-see beacon.
//!
//! - Sees the target: attracted to the target (Eq. 43), repelled by every MRV inside the
//!   standoff (Eq. 45); all other MRVs are ignored.
//! - Blind, cooperation on, hears beacons in MRV range: attracted to the beaconing MRVs (the sum
//!   of their attractive potentials, or the nearest only), repelled by MRVs inside the standoff.
//! - Otherwise: stands still (report: "the MRVs that could not see the target or other MRV who
//!   can see the target simply remain stationary").

use nalgebra::Vector3;

use ipc::{Mode, NeighbourObs};
use model::scenario::{BeaconRule, Control, RepulsionModel};
use model::{Atan2, Pose, wrap_angle};

use crate::potential::{Repulsion, attractive_gradient, repulsive_gradient};

/// Constant inputs of the gradient construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    pub k1: f64,
    pub k2: f64,
    pub repulsion: Option<Repulsion>,
    pub cooperation: bool,
    pub beacon_rule: BeaconRule,
    pub stop_radius: f64,
    /// The `atan2` of the bearings (`control.atan2`).
    pub atan2: Atan2,
}

impl Gains {
    pub fn from_control(c: &Control, body_radius: f64) -> Self {
        Self {
            k1: c.k1,
            k2: c.k2,
            repulsion: c.repulsion.then_some(Repulsion {
                k3: c.k3,
                k4: c.k4,
                // `control.repulsion_model = contact` measures r̂ from surface to surface.
                rb: match c.repulsion_model {
                    RepulsionModel::Report => body_radius,
                    RepulsionModel::Contact => 2.0 * body_radius,
                },
                r0: c.r0,
                rhat_min: c.rhat_min,
            }),
            cooperation: c.cooperation.hears_beacons(),
            beacon_rule: c.beacon_rule,
            stop_radius: c.stop_radius,
            atan2: c.atan2,
        }
    }
}

/// Offset from the MRV to a neighbour in the target frame, from range and body-frame bearing:
/// `(ρ cos(θ + b), ρ sin(θ + b))`, the body-frame offset rotated by the believed heading θ
/// (`(sin θ, cos θ)` computed once per tick).
#[inline]
fn offset(heading_sc: (f64, f64), ahead: f64, left: f64) -> (f64, f64) {
    let (s, c) = heading_sc;
    (c * ahead - s * left, s * ahead + c * left)
}

/// Bearings are formed in batches of this many neighbours (`model::atan::atan2_batch`): wide
/// enough for the vector lanes, small enough that the buffers cost nothing per tick.
const BATCH: usize = 8;

/// Calls `f(neighbour, bearing)` for each neighbour of `chosen`, in order, with its body-frame
/// bearing in (−π, π] (as `NeighbourObs::bearing`), the bearings formed a batch at a time.
fn with_bearings<'a>(
    chosen: impl Iterator<Item = &'a NeighbourObs>,
    atan2: Atan2,
    mut f: impl FnMut(&NeighbourObs, f64),
) {
    let mut chosen = chosen.peekable();
    while chosen.peek().is_some() {
        let mut batch: [Option<&NeighbourObs>; BATCH] = [None; BATCH];
        let (mut left, mut ahead, mut bearing) = ([0.0; BATCH], [0.0; BATCH], [0.0; BATCH]);
        let mut k = 0;
        for n in chosen.by_ref().take(BATCH) {
            (batch[k], left[k], ahead[k]) = (Some(n), n.left, n.ahead);
            k += 1;
        }
        atan2.eval_batch(&left[..k], &ahead[..k], &mut bearing[..k]);
        for (n, b) in batch[..k].iter().flatten().zip(bearing) {
            f(n, if b == -std::f64::consts::PI { std::f64::consts::PI } else { b });
        }
    }
}

/// `(sin θ, cos θ)` of the believed heading, computed once per tick and only if a neighbour
/// enters the potential.
struct Heading<'a> {
    p: &'a Pose,
    sc: Option<(f64, f64)>,
}

impl Heading<'_> {
    fn sin_cos(&mut self) -> (f64, f64) {
        let z = self.p.z;
        *self.sc.get_or_insert_with(|| z.sin_cos())
    }
}

/// Eq. 43 around `goal` (the target at the origin, or a search waypoint), with Eq. 42's bearing.
fn attraction_to(p: &Pose, goal: [f64; 2], g: &Gains) -> Vector3<f64> {
    let (dx, dy) = (goal[0] - p.x, goal[1] - p.y);
    let alpha = wrap_angle(g.atan2.eval(dy, dx) - p.z);
    attractive_gradient(dx, dy, alpha, g.k1, g.k2)
}

/// Fig. 9: the gradient `∇V` of the MRV's potential and what the MRV is doing.
///
/// `p` is what the controller believes (estimate, or truth in `truth` mode); `sees_target` is
/// the target detector; `neighbours` are the sensed MRVs with their beacons.
pub fn potential_gradient(p: &Pose, sees_target: bool, neighbours: &[NeighbourObs], g: &Gains) -> (Vector3<f64>, Mode) {
    let mut grad = Vector3::zeros();
    let mut heading = Heading { p, sc: None };
    let mode = if sees_target {
        if g.stop_radius > 0.0 && p.x.hypot(p.y) < g.stop_radius {
            Mode::Stopped
        } else {
            grad += attraction_to(p, [0.0, 0.0], g);
            Mode::SeesTarget
        }
    } else if g.cooperation && neighbours.iter().any(|n| n.beacon != 0) {
        let beacons = neighbours.iter().filter(|n| n.beacon != 0);
        let mut attract = |n: &NeighbourObs, bearing: f64| {
            let (dx, dy) = offset(heading.sin_cos(), n.ahead, n.left);
            grad += attractive_gradient(dx, dy, bearing, g.k1, g.k2);
        };
        match g.beacon_rule {
            BeaconRule::Sum => with_bearings(beacons, g.atan2, &mut attract),
            // Neighbours arrive in the range gate's order (sorted only when truncated): find the nearest here.
            BeaconRule::Nearest => {
                with_bearings(beacons.min_by(|a, b| a.range.total_cmp(&b.range)).into_iter(), g.atan2, &mut attract)
            }
        }
        Mode::FollowsBeacon
    } else {
        return (Vector3::zeros(), Mode::Blind);
    };
    add_repulsion(&mut grad, &mut heading, neighbours, g);
    (grad, mode)
}

/// Eq. 45 for each neighbour inside the repulsive zone, added to `grad` one by one (in this
/// order, so that every caller sums the same floats in the same order; nothing with repulsion
/// off).
fn add_repulsion(grad: &mut Vector3<f64>, heading: &mut Heading, neighbours: &[NeighbourObs], g: &Gains) {
    let Some(rep) = &g.repulsion else { return };
    with_bearings(neighbours.iter().filter(|n| rep.active(n.range)), g.atan2, |n, bearing| {
        let (dx, dy) = offset(heading.sin_cos(), n.ahead, n.left);
        let beta = wrap_angle(bearing - std::f64::consts::PI);
        *grad += repulsive_gradient(dx, dy, n.range, beta, rep);
    });
}

/// A searching MRV (`control.search`, beyond the report): Eq. 43 around its search waypoint
/// plus the repulsion of Eq. 45, so that it searches under the report's law.
pub fn search_gradient(p: &Pose, waypoint: [f64; 2], neighbours: &[NeighbourObs], g: &Gains) -> Vector3<f64> {
    let mut grad = attraction_to(p, waypoint, g);
    add_repulsion(&mut grad, &mut Heading { p, sc: None }, neighbours, g);
    grad
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> Gains {
        Gains::from_control(&Control::default(), 1.0)
    }

    fn obs(range: f64, bearing: f64, beacon: bool) -> NeighbourObs {
        NeighbourObs::at(range, bearing, 0, beacon)
    }

    #[test]
    fn blind_without_beacons_stands_still() {
        let (g, m) = potential_gradient(&Pose::new(200.0, 0.0, 0.0), false, &[obs(3.0, 0.0, false)], &gains());
        assert_eq!(m, Mode::Blind);
        assert_eq!(g, Vector3::zeros());
    }

    #[test]
    fn blind_with_a_beacon_is_drawn_to_it_unless_cooperation_is_off() {
        let p = Pose::new(200.0, 0.0, 0.0);
        let ahead = [obs(50.0, 0.0, true)];
        let (g, m) = potential_gradient(&p, false, &ahead, &gains());
        assert_eq!(m, Mode::FollowsBeacon);
        assert!(g.x < 0.0, "descending the gradient moves toward +x, where the beacon is");
        let mut off = gains();
        off.cooperation = false;
        assert_eq!(potential_gradient(&p, false, &ahead, &off).1, Mode::Blind);
    }

    #[test]
    fn nearest_rule_ignores_farther_beacons() {
        let p = Pose::new(0.0, 0.0, 0.0);
        let ns = [obs(60.0, std::f64::consts::PI, true), obs(20.0, 0.0, true)];
        let mut g = gains();
        g.beacon_rule = BeaconRule::Nearest;
        let (grad, _) = potential_gradient(&p, false, &ns, &g);
        assert!(grad.x < 0.0);
    }

    #[test]
    fn seeing_mrv_ignores_beacons_but_not_close_neighbours() {
        let p = Pose::new(100.0, 0.0, std::f64::consts::PI);
        let far = [obs(40.0, 0.0, true)];
        let (g1, m) = potential_gradient(&p, true, &far, &gains());
        assert_eq!(m, Mode::SeesTarget);
        let (g0, _) = potential_gradient(&p, true, &[], &gains());
        assert_eq!(g0, g1);
        let near = [obs(3.0, 0.0, false)];
        let (g2, _) = potential_gradient(&p, true, &near, &gains());
        assert_ne!(g0, g2);
    }
}
