//! [`Agent::tick`]: one MRV's step, called by the in-process engine and by the agent process.

use nalgebra::{Matrix2, Vector2, Vector3};

use ipc::{Command, Inbox, Kind, MAX_NEIGHBOURS, Mode, NeighbourObs, SensorSample, sensor_flags as sf};
use model::scenario::{ControlLaw, Cooperation, Measurement, ProcessNoise, Scenario};
use model::{Cov3, MrvStart, TrackRates, Vehicle};

use crate::controller::{prescribed_track_rates, track_rates};
use crate::cooperation::{Gains, potential_gradient, search_gradient};
use crate::ekf::{FilterState, Propagation};
use crate::estimator::{Estimator, FixNoise, Motion, Reading};
use crate::gsf::GsfParams;
use crate::safety::{Barrier, safe_track_rates};
use crate::search::{SearchParams, Searcher};

/// Everything an agent needs from the scenario, precomputed once.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Config {
    vehicle: Vehicle,
    measurement: Measurement,
    law: ControlLaw,
    gamma: f64,
    prescribed: ([f64; 2], [f64; 2]),
    gains: Gains,
    motion: Motion,
    noise: FixNoise,
    joseph: bool,
    /// `control.safety = barrier`.
    barrier: Option<Barrier>,
    /// `control.cooperation = relay`: hop counts over messages (`relay.rs`).
    relay: bool,
    /// `estimator.kind = gsf` with an estimator in use (not in `truth` mode): the command then
    /// carries the hypotheses and the mixture's moments.
    gsf: Option<GsfParams>,
}

impl Config {
    fn new(s: &Scenario) -> Self {
        let [s1, s2] = s.noise.sigma_omega;
        let q = match s.filter_process_noise() {
            ProcessNoise::Density => Matrix2::new(s1 * s1, 0.0, 0.0, s2 * s2),
            ProcessNoise::PerSample => Matrix2::new(s1 * s1 * s.dt, 0.0, 0.0, s2 * s2 * s.dt),
        };
        let sq = |v: f64| v * v;
        let propagation = match s.estimator.propagation {
            model::scenario::CovariancePropagation::Euler => Propagation::Euler,
            model::scenario::CovariancePropagation::Discrete => Propagation::Discrete,
        };
        Self {
            vehicle: s.vehicle,
            measurement: s.measurement,
            law: s.control.law,
            gamma: s.control.gamma,
            prescribed: (s.control.prescribed_rates, s.control.prescribed_slope),
            gains: Gains::from_control(&s.control, s.vehicle.body_radius),
            motion: Motion { dt: s.dt, q, vehicle: s.vehicle, propagation },
            noise: FixNoise {
                full: Vector3::new(sq(s.noise.sigma_full[0]), sq(s.noise.sigma_full[1]), sq(s.noise.sigma_full[2])),
                partial: Vector2::new(sq(s.noise.sigma_partial[0]), sq(s.noise.sigma_partial[1])),
            },
            joseph: s.estimator.joseph,
            barrier: Barrier::from_control(&s.control, s.vehicle.body_radius, s.dt),
            relay: s.control.cooperation == Cooperation::Relay,
            gsf: (s.estimator.kind == model::scenario::EstimatorKind::Gsf && s.measurement != Measurement::Truth)
                .then(|| GsfParams::from_estimator(&s.estimator)),
        }
    }
}

/// One MRV's estimator and controller.
#[derive(Debug, Clone)]
pub struct Agent {
    id: u32,
    cfg: Config,
    estimator: Estimator,
    /// Updates refused because `S` was not positive definite (should stay 0).
    rejected_updates: u64,
    /// What it does when blind (`control.search`).
    search: Searcher,
}

impl Agent {
    /// A fresh agent for MRV `id`, its filter at the start's initial estimate and covariance.
    pub fn new(s: &Scenario, id: u32, start: &MrvStart) -> Self {
        let [a, b, c] = start.covariance;
        let cfg = Config::new(s);
        let initial = FilterState { x: start.estimate, p: Cov3::from_diagonal(&Vector3::new(a, b, c)) };
        Self {
            id,
            cfg,
            estimator: Estimator::new(cfg.measurement, initial, cfg.gsf),
            rejected_updates: 0,
            search: Searcher::new(SearchParams::from_control(&s.control, s.dt), s.seed, id),
        }
    }

    pub fn id(&self) -> u32 {
        self.id
    }

    /// The estimate the MRV steers on and its covariance.
    pub fn filter(&self) -> &FilterState {
        self.estimator.best()
    }

    pub fn rejected_updates(&self) -> u64 {
        self.rejected_updates
    }

    /// One tick without messages (`comms` off): [`Agent::tick_with`] and no inbox.
    pub fn tick(&mut self, s: &SensorSample) -> Command {
        self.tick_with(s, None)
    }

    /// One tick: propagate the filter with this tick's odometry (Eqs. 3, 11–12), update it
    /// with this tick's fix (Eqs. 23–26), then choose track rates (Eqs. 36–40 with the Fig. 9
    /// rule, or the prescribed `ω(t)`), through the safety filter if `control.safety` is on.
    /// `inbox` holds the neighbours' messages of this tick when `comms` is on.
    pub fn tick_with(&mut self, s: &SensorSample, inbox: Option<&Inbox>) -> Command {
        let mut cmd = Command::default();
        cmd.header.tick = s.header.tick;
        cmd.header.sender = self.id;
        cmd.header.kind = Kind::Command as u32;

        let c = &self.cfg;
        let reading = Reading::decode(s, c.measurement, &c.noise);
        match self.estimator.step(&reading, &c.motion, &c.noise, c.joseph) {
            Some(Ok(u)) => {
                cmd.nis = u.nis;
                cmd.update_dim = u.dim;
            }
            Some(Err(_)) => self.rejected_updates += 1,
            None => {}
        }
        let believed = self.estimator.best().x;

        let sees_target = s.has(sf::TARGET_IN_RANGE);
        let (w, mode) = match self.cfg.law {
            ControlLaw::Prescribed => {
                let (a, b) = self.cfg.prescribed;
                (prescribed_track_rates(s.time, a, b), Mode::Prescribed)
            }
            ControlLaw::Gradient => {
                // Relay: Fig. 9 over the neighbours that announced the least hop count.
                let mut view = [NeighbourObs::default(); MAX_NEIGHBOURS];
                let mut followed = s.neighbours();
                if self.cfg.relay {
                    let least = crate::relay::least_hops(s.neighbours(), inbox);
                    if let Some(hops) = crate::relay::hop_count(sees_target, least) {
                        cmd.set_message(&[hops]);
                    }
                    if let (false, Some(least)) = (sees_target, least) {
                        let n = crate::relay::leaders_view(s.neighbours(), inbox, least, &mut view);
                        followed = &view[..n];
                    }
                }
                let (mut grad, mut mode) = potential_gradient(&believed, sees_target, followed, &self.cfg.gains);
                if mode != Mode::Blind {
                    self.search.end_spell();
                } else if let Some(w) = self.search.waypoint(&believed) {
                    grad = search_gradient(&believed, w, s.neighbours(), &self.cfg.gains);
                    mode = Mode::Searching;
                }
                let w = if mode == Mode::Blind {
                    TrackRates::zeros()
                } else {
                    track_rates(believed.z, &grad, self.cfg.gamma, &self.cfg.vehicle)
                };
                let w = match &self.cfg.barrier {
                    // Every mode of the gradient law: a blind or stopped MRV still backs away
                    // from one that is inside its distance.
                    Some(b) => safe_track_rates(w, s.neighbours(), b, &self.cfg.vehicle).0,
                    None => w,
                };
                (w, mode)
            }
        };
        cmd.track_rates = [w.x, w.y];
        // Honest whatever `faults.byzantine_count` says: the world plays a byzantine MRV's
        // lie on what its neighbours hear (`World::relay`), for every agent program alike.
        cmd.beacon = sees_target as u8;
        cmd.mode = mode as u8;
        let best = self.estimator.best();
        let (x, p) = (&best.x, &best.p);
        cmd.estimate = [x.x, x.y, x.z];
        cmd.covariance = upper_triangle(p);
        if let Some(sum) = self.estimator.sum().filter(|_| self.cfg.gsf.is_some()) {
            let hs = sum.hypotheses();
            let n = hs.len().min(ipc::WIRE_HYPOTHESES);
            cmd.n_hypotheses = n as u32;
            for (w, h) in cmd.hypotheses.iter_mut().zip(&hs[..n]) {
                *w = ipc::Hypothesis { estimate: [h.filter.x.x, h.filter.x.y, h.filter.x.z], weight: h.weight };
            }
            let m = sum.moments();
            cmd.mixture = [m.x.x, m.x.y, m.x.z];
            cmd.mixture_covariance = upper_triangle(&m.p);
        }
        cmd
    }
}

/// `xx, xy, xθ, yy, yθ, θθ`, the order of [`Command::covariance`].
fn upper_triangle(p: &Cov3) -> [f64; 6] {
    [p[(0, 0)], p[(0, 1)], p[(0, 2)], p[(1, 1)], p[(1, 2)], p[(2, 2)]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc::NeighbourObs;
    use model::{InitialConditions, Pose};
    use proptest::prelude::*;

    fn sample_from(p: &Pose, sees: bool) -> SensorSample {
        SensorSample {
            flags: sf::TRUTH | if sees { sf::TARGET_IN_RANGE } else { 0 },
            truth: [p.x, p.y, p.z],
            ..SensorSample::default()
        }
    }

    #[test]
    fn truth_mode_heads_for_the_target() {
        let sc = Scenario::default();
        let ic = InitialConditions::generate(&sc);
        let mut a = Agent::new(&sc, 0, &ic.mrvs[0]);
        let mut p = Pose::new(50.0, 30.0, 1.0);
        let d0 = p.x.hypot(p.y);
        for _ in 0..200 {
            let c = a.tick(&sample_from(&p, true));
            p = model::euler_step(&p, &TrackRates::new(c.track_rates[0], c.track_rates[1]), 0.4, &sc.vehicle);
        }
        assert!(p.x.hypot(p.y) < d0 * 0.5, "moved from {d0} to {}", p.x.hypot(p.y));
    }

    proptest! {
        // No NaN may leave the controller, whatever the state and the neighbours (including
        // coincident ones, overlapping bodies and huge coordinates).
        #[test]
        fn controller_never_emits_nan(
            x in prop_oneof![-1e7f64..1e7, -1e-9f64..1e-9], y in prop_oneof![-1e7f64..1e7, -1e-9f64..1e-9],
            th in -1e3f64..1e3, sees in any::<bool>(), coop in any::<bool>(),
            ns in prop::collection::vec((prop_oneof![0.0f64..80.0, Just(0.0), Just(1.0)], -10.0f64..10.0, any::<bool>()), 0..10),
        ) {
            let mut sc = Scenario::default();
            sc.control.cooperation = if coop { Cooperation::Beacon } else { Cooperation::None };
            let ic = InitialConditions::generate(&sc);
            let mut a = Agent::new(&sc, 0, &ic.mrvs[0]);
            let mut s = sample_from(&Pose::new(x, y, th), sees);
            for (i, (r, b, beacon)) in ns.iter().enumerate() {
                s.neighbours[i] = NeighbourObs::at(*r, *b, i as u32, *beacon);
            }
            s.n_neighbours = ns.len() as u32;
            let c = a.tick(&s);
            prop_assert!(c.track_rates.iter().all(|w| w.is_finite()), "{:?}", c.track_rates);
        }
    }
}
