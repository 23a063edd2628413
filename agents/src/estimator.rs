//! [`Estimator`]: what one MRV believes about its own pose, fed one decoded [`Reading`] a tick.
//!
//! There is one estimate path. A sensor sample is decoded once ([`Reading::decode`]) into its
//! odometry, its true pose (`truth` mode) and its fix ([`Fix`]); the estimator then either copies
//! the truth or runs a Gaussian sum ([`crate::gsf`]). The report's EKF is the sum held to one
//! hypothesis that never splits ([`GsfParams::single`]): every step of such a sum is the EKF's
//! (Eqs. 3, 11–12 and 23–26), bit for bit, which `agents/src/gsf.rs` and the byte-identity tests
//! check.

use nalgebra::{Vector2, Vector3};

use ipc::{SensorSample, sensor_flags as sf};
use model::scenario::Measurement;
use model::{Cov2, Cov3, Pose, TrackRates, Vehicle};

use crate::ekf::{EkfError, FilterState, Propagation, predict};
use crate::gsf::{GaussianSum, GsfParams, SumUpdate};

/// One fix of the MRV's own pose, as the measurement model that explains it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fix {
    /// Eq. 27: position and compass heading.
    Full { position: [f64; 2], heading: f64 },
    /// Eqs. 32–33: range to the target and compass heading.
    RangeHeading { range: f64, heading: f64 },
    /// The compass alone (the target out of sensing range), with the heading's variance.
    Heading { heading: f64, variance: f64 },
}

/// `Λ_vv` diagonals (Eq. 22) of a full fix and of a range + heading fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixNoise {
    pub full: Vector3<f64>,
    pub partial: Vector2<f64>,
}

/// What one sample says about the MRV itself, decoded once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// The measured track rates `ω_m`, when sent and finite (a non-finite one is no odometry).
    pub odometry: Option<TrackRates>,
    /// The true pose (`truth` mode).
    pub truth: Option<Pose>,
    pub fix: Option<Fix>,
}

impl Reading {
    /// The odometry, truth and fix of `s` under the scenario's `measurement`: a full fix needs
    /// its position, a range + heading fix its range; without them the fix is the compass alone
    /// with the heading variance of the measurement in use.
    pub fn decode(s: &SensorSample, measurement: Measurement, noise: &FixNoise) -> Self {
        let odometry = s
            .has(sf::ODOMETRY)
            .then(|| TrackRates::new(s.odometry[0], s.odometry[1]))
            .filter(|w| w.iter().all(|v| v.is_finite()));
        let truth = s.has(sf::TRUTH).then(|| Pose::from(s.truth));
        let fix = s.has(sf::FIX).then(|| match measurement {
            Measurement::Full if s.has(sf::FIX_POSITION) => {
                Fix::Full { position: s.fix_position, heading: s.fix_heading }
            }
            Measurement::Partial if s.has(sf::FIX_RANGE) => {
                Fix::RangeHeading { range: s.fix_range, heading: s.fix_heading }
            }
            Measurement::Full => Fix::Heading { heading: s.fix_heading, variance: noise.full.z },
            _ => Fix::Heading { heading: s.fix_heading, variance: noise.partial.y },
        });
        Self { odometry, truth, fix }
    }
}

/// What the propagation of Eqs. 3 and 11–12 needs besides the state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub dt: f64,
    /// `Q` as it enters Eq. 12.
    pub q: Cov2,
    pub vehicle: Vehicle,
    pub propagation: Propagation,
}

/// One MRV's estimator.
#[derive(Debug, Clone)]
pub enum Estimator {
    /// `measurement = truth`: the true pose when the sample carries it, dead reckoning on the
    /// odometry when it does not.
    Truth(FilterState),
    /// A Gaussian sum over bearing hypotheses; of one hypothesis, the report's EKF.
    Sum(GaussianSum),
}

impl Estimator {
    /// The estimator of `measurement` starting at `initial`: the truth, or a sum with `params`
    /// (`estimator.kind = gsf`) or of one hypothesis (`ekf`).
    pub fn new(measurement: Measurement, initial: FilterState, params: Option<GsfParams>) -> Self {
        match measurement {
            Measurement::Truth => Self::Truth(initial),
            _ => Self::Sum(GaussianSum::new(initial, params.unwrap_or_else(GsfParams::single))),
        }
    }

    /// Eqs. 3 and 11–12 with the reading's odometry, then its fix (Eqs. 23–26): `None` when
    /// there was no fix, else what the update did or why it was refused (the prior is then kept).
    pub fn step(
        &mut self,
        r: &Reading,
        m: &Motion,
        noise: &FixNoise,
        joseph: bool,
    ) -> Option<Result<SumUpdate, EkfError>> {
        match self {
            Self::Truth(f) => {
                *f = match (r.truth, r.odometry) {
                    (Some(t), _) => FilterState { x: t, p: Cov3::zeros() },
                    (None, Some(w)) => predict(f, &w, m.dt, &m.q, &m.vehicle, m.propagation),
                    (None, None) => *f,
                };
                None
            }
            Self::Sum(sum) => {
                if let Some(w) = r.odometry {
                    sum.predict(&w, m.dt, &m.q, &m.vehicle, m.propagation);
                }
                r.fix.map(|fix| sum.update(&fix, noise, joseph))
            }
        }
    }

    /// The estimate the MRV steers on: the truth, or the heaviest hypothesis.
    pub fn best(&self) -> &FilterState {
        match self {
            Self::Truth(f) => f,
            Self::Sum(sum) => sum.best(),
        }
    }

    /// The Gaussian sum, unless in `truth` mode.
    pub fn sum(&self) -> Option<&GaussianSum> {
        match self {
            Self::Truth(_) => None,
            Self::Sum(sum) => Some(sum),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise() -> FixNoise {
        FixNoise { full: Vector3::new(1.0, 2.0, 3.0), partial: Vector2::new(4.0, 5.0) }
    }

    #[test]
    fn a_sample_decodes_into_the_fix_its_measurement_explains() {
        let mut s = SensorSample {
            flags: sf::FIX | sf::FIX_RANGE | sf::ODOMETRY,
            fix_range: 7.0,
            fix_heading: 0.5,
            odometry: [1.0, f64::NAN],
            ..SensorSample::default()
        };
        let r = Reading::decode(&s, Measurement::Partial, &noise());
        assert_eq!(r.fix, Some(Fix::RangeHeading { range: 7.0, heading: 0.5 }));
        assert_eq!(r.odometry, None, "a non-finite odometry is no odometry");
        // A full-state scenario given no position falls back on the compass, with its variance.
        let r = Reading::decode(&s, Measurement::Full, &noise());
        assert_eq!(r.fix, Some(Fix::Heading { heading: 0.5, variance: 3.0 }));
        s.flags = sf::FIX;
        let r = Reading::decode(&s, Measurement::Partial, &noise());
        assert_eq!(r.fix, Some(Fix::Heading { heading: 0.5, variance: 5.0 }));
        s.flags = 0;
        assert_eq!(Reading::decode(&s, Measurement::Partial, &noise()).fix, None);
    }

    #[test]
    fn truth_mode_copies_the_truth_and_dead_reckons_without_it() {
        let v = Vehicle::default();
        let m = Motion { dt: 0.4, q: Cov2::identity() * 1e-4, vehicle: v, propagation: Propagation::Euler };
        let start = FilterState { x: Pose::new(1.0, 2.0, 0.0), p: Cov3::identity() };
        let mut e = Estimator::new(Measurement::Truth, start, None);
        let truth = Pose::new(3.0, 4.0, 0.1);
        let r = Reading { odometry: Some(TrackRates::new(1.0, 1.0)), truth: Some(truth), fix: None };
        assert!(e.step(&r, &m, &noise(), false).is_none());
        assert_eq!(e.best(), &FilterState { x: truth, p: Cov3::zeros() });
        let r = Reading { truth: None, ..r };
        e.step(&r, &m, &noise(), false);
        let moved = predict(
            &FilterState { x: truth, p: Cov3::zeros() },
            &TrackRates::new(1.0, 1.0),
            0.4,
            &m.q,
            &v,
            m.propagation,
        );
        assert_eq!(e.best(), &moved);
        assert!(e.sum().is_none());
    }
}
