//! Search for a blind MRV, beyond the report: "some search is better than no search".
//!
//! The report's blind MRV (no target, no beacon in range) stands still. With `control.search`
//! it moves instead, toward a *search waypoint* that the pattern keeps ahead of it, under the
//! report's own law: the attractive gradient of Eq. 43 around the waypoint, the repulsion of
//! Eq. 45 around neighbours, and the track rates of Eq. 40. The moment the MRV sees the target
//! or hears a beacon, [`crate::cooperation::potential_gradient`] takes over again; a new blind
//! spell starts a new search where the MRV then is.
//!
//! - `spiral`: an Archimedean spiral `r = s·φ/2π` around the point where the spell began,
//!   started along the MRV's heading, arms `control.search_spacing` apart. The waypoint walks
//!   along the spiral so that it stays `control.search_lookahead` ahead of the MRV.
//! - `levy`: a Lévy walk: straight legs in uniform random directions, lengths from a Pareto law
//!   `p(l) ∝ l^−μ` on [`levy_min_step`, `levy_max_step`] (`control.levy_mu`); a leg ends when the
//!   MRV is within `search_lookahead` of its end or has taken twice the leg's time at speed γ.
//!   The draws come from the MRV's own ChaCha8 stream (`model::rng::Stream::Search`), so the
//!   engine and an agent process draw the same legs.

use model::Pose;
use model::rng::{SimRng, Stream, stream_rng};
use model::scenario::{Control, SearchPattern};
use rand::RngExt;

/// The constants of a search (from [`Control`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchParams {
    pub pattern: SearchPattern,
    pub spacing: f64,
    pub lookahead: f64,
    pub levy_mu: f64,
    pub levy_min_step: f64,
    pub levy_max_step: f64,
    /// Tick length (s) and speed scale γ: how long a Lévy leg may take.
    pub dt: f64,
    pub gamma: f64,
}

impl SearchParams {
    pub fn from_control(c: &Control, dt: f64) -> Self {
        Self {
            pattern: c.search,
            spacing: c.search_spacing,
            lookahead: c.search_lookahead,
            levy_mu: c.levy_mu,
            levy_min_step: c.levy_min_step,
            levy_max_step: c.levy_max_step,
            dt,
            gamma: c.gamma,
        }
    }
}

/// One blind spell's progress.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Spell {
    Spiral { centre: [f64; 2], start_angle: f64, phi: f64 },
    Levy { goal: [f64; 2], ticks_left: u64 },
}

/// A blind MRV's search: the pattern, its random stream, and the current spell.
#[derive(Debug, Clone)]
pub struct Searcher {
    params: SearchParams,
    rng: SimRng,
    spell: Option<Spell>,
}

/// Arc length (m) by which the spiral's waypoint advances per step of its walk.
const SPIRAL_STEP: f64 = 0.5;
/// The waypoint's walk along the spiral stops after this many steps in one tick.
const SPIRAL_MAX_STEPS: usize = 10_000;

/// Archimedean spiral `r = s·φ/2π` (m) at parameter `φ` (rad).
#[inline]
pub fn spiral_radius(spacing: f64, phi: f64) -> f64 {
    spacing * phi / std::f64::consts::TAU
}

/// A Pareto draw on `[l_min, l_max]` with density `∝ l^−μ` (μ > 1), by inversion of its CDF.
pub fn levy_step(u: f64, mu: f64, l_min: f64, l_max: f64) -> f64 {
    let a = 1.0 - mu;
    let (lo, hi) = (l_min.powf(a), l_max.powf(a));
    (lo + u * (hi - lo)).powf(1.0 / a)
}

impl Searcher {
    /// The search of MRV `id` in a run of seed `seed`.
    pub fn new(params: SearchParams, seed: u64, id: u32) -> Self {
        Self { params, rng: stream_rng(seed, Stream::Search(id)), spell: None }
    }

    pub fn pattern(&self) -> SearchPattern {
        self.params.pattern
    }

    /// The MRV sees the target or a beacon: the spell is over.
    pub fn end_spell(&mut self) {
        self.spell = None;
    }

    /// The waypoint for this tick, starting a spell if none is running.
    pub fn waypoint(&mut self, p: &Pose) -> Option<[f64; 2]> {
        let sp = self.params;
        let spell = match self.spell {
            Some(s) => s,
            None => match sp.pattern {
                SearchPattern::None => return None,
                SearchPattern::Spiral => Spell::Spiral { centre: [p.x, p.y], start_angle: p.z, phi: 0.0 },
                SearchPattern::Levy => {
                    let (goal, ticks_left) = self.new_leg(p);
                    Spell::Levy { goal, ticks_left }
                }
            },
        };
        let (spell, goal) = match spell {
            Spell::Spiral { centre, start_angle, mut phi } => {
                let at = |phi: f64| {
                    let r = spiral_radius(sp.spacing, phi);
                    let (s, c) = (start_angle + phi).sin_cos();
                    [centre[0] + r * c, centre[1] + r * s]
                };
                let mut w = at(phi);
                let mut steps = 0;
                while (w[0] - p.x).hypot(w[1] - p.y) < sp.lookahead && steps < SPIRAL_MAX_STEPS {
                    // dφ = ds/√(r² + (s/2π)²): a step of SPIRAL_STEP along the curve.
                    let r = spiral_radius(sp.spacing, phi);
                    phi += SPIRAL_STEP / r.hypot(sp.spacing / std::f64::consts::TAU);
                    w = at(phi);
                    steps += 1;
                }
                (Spell::Spiral { centre, start_angle, phi }, w)
            }
            Spell::Levy { goal, ticks_left } => {
                let near = (goal[0] - p.x).hypot(goal[1] - p.y) < sp.lookahead;
                let (goal, ticks_left) = if near || ticks_left == 0 { self.new_leg(p) } else { (goal, ticks_left - 1) };
                (Spell::Levy { goal, ticks_left }, goal)
            }
        };
        self.spell = Some(spell);
        Some(goal)
    }

    /// A new Lévy leg from `p`: its end and the ticks it may take.
    fn new_leg(&mut self, p: &Pose) -> ([f64; 2], u64) {
        let sp = self.params;
        let heading: f64 = self.rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let u: f64 = self.rng.random_range(0.0..1.0);
        let l = levy_step(u, sp.levy_mu, sp.levy_min_step, sp.levy_max_step);
        let (s, c) = heading.sin_cos();
        let ticks = (2.0 * l / (sp.gamma * sp.dt)).ceil() as u64;
        ([p.x + l * c, p.y + l * s], ticks)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(pattern: SearchPattern) -> SearchParams {
        let c = Control { search: pattern, ..Control::default() };
        SearchParams::from_control(&c, 0.4)
    }

    #[test]
    fn no_pattern_no_waypoint() {
        let mut s = Searcher::new(params(SearchPattern::None), 1, 0);
        assert_eq!(s.waypoint(&Pose::new(100.0, 0.0, 0.0)), None);
    }

    #[test]
    fn the_spiral_waypoint_starts_ahead_and_widens_with_each_turn() {
        let sp = params(SearchPattern::Spiral);
        let mut s = Searcher::new(sp, 1, 0);
        // Follow the waypoint exactly a lookahead behind: the MRV sits on the spiral.
        let mut p = Pose::new(200.0, 50.0, 0.3);
        let w = s.waypoint(&p).unwrap();
        assert!((w[0] - p.x).hypot(w[1] - p.y) >= sp.lookahead - 1e-9);
        let mut far = 0.0f64;
        for _ in 0..4000 {
            let w = s.waypoint(&p).unwrap();
            p = Pose::new(p.x + 0.1 * (w[0] - p.x), p.y + 0.1 * (w[1] - p.y), (w[1] - p.y).atan2(w[0] - p.x));
            far = far.max((p.x - 200.0).hypot(p.y - 50.0));
        }
        let Some(Spell::Spiral { phi, .. }) = s.spell else { panic!("a spiral spell") };
        assert!(phi > 4.0 * std::f64::consts::TAU, "several turns: φ = {phi}");
        assert!(far > 2.0 * sp.spacing, "reached {far} m from the start");
    }

    #[test]
    fn levy_legs_are_reproducible_per_mrv_and_seed_and_within_their_bounds() {
        let sp = params(SearchPattern::Levy);
        let legs = |seed, id| {
            let mut s = Searcher::new(sp, seed, id);
            let p = Pose::new(0.0, 0.0, 0.0);
            (0..50)
                .map(|_| {
                    s.end_spell();
                    s.waypoint(&p).unwrap()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(legs(1, 3), legs(1, 3));
        assert_ne!(legs(1, 3), legs(1, 4));
        assert_ne!(legs(1, 3), legs(2, 3));
        for w in legs(1, 3) {
            let l = w[0].hypot(w[1]);
            assert!(l >= sp.levy_min_step - 1e-9 && l <= sp.levy_max_step + 1e-9, "leg {l}");
        }
    }

    #[test]
    fn levy_step_inverts_the_pareto_cdf() {
        let (mu, lo, hi) = (2.0, 1.0, 100.0);
        assert!((levy_step(0.0, mu, lo, hi) - lo).abs() < 1e-12);
        assert!((levy_step(1.0, mu, lo, hi) - hi).abs() < 1e-9);
        // μ = 2: CDF F(l) = (1 − 1/l)/(1 − 1/100); the median solves F = ½.
        let med = levy_step(0.5, mu, lo, hi);
        let f = (1.0 - 1.0 / med) / (1.0 - 1.0 / hi);
        assert!((f - 0.5).abs() < 1e-12);
    }
}
