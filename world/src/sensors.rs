//! Sensor models: what MRV `i` measures at tick `k`, from the truth and its own noise streams.
//!
//! - Odometry (every tick after the first): the track rates applied over the last interval plus
//!   white noise (Eq. 2), with standard deviation `σ_ω` per sample (`per_sample`) or `σ_ω/√dt`
//!   (`density`).
//! - Fix (every `fix_every` ticks): the compass heading always; the position (`full`, Eq. 27) or
//!   the range to target (`partial`, Eq. 32) only while the target is within `target_range`.
//! - Target detector (every tick): whether the target is within `target_range`, noiseless.
//! - Neighbours (every tick): range and body-frame bearing of every MRV within `mrv_range`,
//!   in the range gate's order (the nearest `max_neighbours`, sorted, when more are in range), with the neighbour's beacon (lost with
//!   probability `beacon_loss`); each one tracked is missed with probability `neighbour_loss`.

use model::rng::{SimRng, Stream, gaussian, stream_rng, uniform};
use model::scenario::{Measurement, ProcessNoise, Scenario};
use model::{Pose, TrackRates, wrap_angle};

/// Constant sensor settings of a run (noise already scaled by `noise.enabled`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorModel {
    pub measurement: Measurement,
    pub fix_every: u64,
    pub target_range: f64,
    pub mrv_range: f64,
    pub max_neighbours: usize,
    /// Per-sample odometry standard deviation of each track (rad/s).
    pub odometry_sigma: [f64; 2],
    /// Compass standard deviation (rad).
    pub heading_sigma: f64,
    /// Position fix standard deviation (m), full mode.
    pub position_sigma: [f64; 2],
    /// Range fix standard deviation (m), partial mode.
    pub range_sigma: f64,
    pub neighbour_range_sigma: f64,
    pub neighbour_bearing_sigma: f64,
    pub beacon_loss: f64,
    pub neighbour_loss: f64,
    /// `control.cooperation`: whether the radio carries beacons at all. Off, every neighbour is
    /// heard silent whatever its agent claims (the report's no-cooperation case, for any
    /// agent program).
    pub relays_beacons: bool,
}

impl SensorModel {
    pub fn new(s: &Scenario) -> Self {
        let on = if s.noise.enabled { 1.0 } else { 0.0 };
        let per_sample = match s.noise.process_noise {
            ProcessNoise::PerSample => 1.0,
            ProcessNoise::Density => 1.0 / s.dt.sqrt(),
        };
        let n = &s.noise;
        let heading_sigma = match s.measurement {
            Measurement::Partial => n.sigma_partial[1],
            _ => n.sigma_full[2],
        };
        Self {
            measurement: s.measurement,
            fix_every: u64::from(s.fix_every),
            target_range: s.sensing.target_range,
            mrv_range: s.sensing.mrv_range,
            max_neighbours: s.sensing.max_neighbours,
            odometry_sigma: [n.sigma_omega[0] * per_sample * on, n.sigma_omega[1] * per_sample * on],
            heading_sigma: heading_sigma * on,
            position_sigma: [n.sigma_full[0] * on, n.sigma_full[1] * on],
            range_sigma: n.sigma_partial[0] * on,
            neighbour_range_sigma: s.sensing.range_sigma * on,
            neighbour_bearing_sigma: s.sensing.bearing_sigma * on,
            beacon_loss: s.sensing.beacon_loss * on,
            neighbour_loss: s.sensing.neighbour_loss * on,
            relays_beacons: s.control.cooperation.hears_beacons(),
        }
    }

    /// True when tick `k` brings a fix.
    #[inline]
    pub fn fix_due(&self, tick: u64) -> bool {
        self.measurement != Measurement::Truth && tick > 0 && tick.is_multiple_of(self.fix_every)
    }
}

/// The noise streams of one MRV.
#[derive(Debug, Clone)]
pub struct NoiseStreams {
    pub odometry: SimRng,
    pub fix: SimRng,
    pub neighbours: SimRng,
}

impl NoiseStreams {
    pub fn new(seed: u64, id: u32) -> Self {
        Self {
            odometry: stream_rng(seed, Stream::Odometry(id)),
            fix: stream_rng(seed, Stream::Fix(id)),
            neighbours: stream_rng(seed, Stream::Neighbours(id)),
        }
    }
}

/// A zero σ draws nothing: each source has its own stream, so others are not shifted.
#[inline]
pub fn noisy(rng: &mut SimRng, sigma: f64) -> f64 {
    if sigma > 0.0 { gaussian(rng, sigma) } else { 0.0 }
}

/// Eq. 2 read backwards: measured rates `ω_m = ω + w`.
#[inline]
pub fn odometry(applied: &TrackRates, m: &SensorModel, rng: &mut SimRng) -> [f64; 2] {
    [applied.x + noisy(rng, m.odometry_sigma[0]), applied.y + noisy(rng, m.odometry_sigma[1])]
}

/// Eq. 21: a fix `Ỹ = h(p) + v`. Returns (compass heading, position if full and in range,
/// range if partial and in range).
#[inline]
pub fn fix(p: &Pose, in_range: bool, m: &SensorModel, rng: &mut SimRng) -> (f64, Option<[f64; 2]>, Option<f64>) {
    let heading = wrap_angle(p.z + noisy(rng, m.heading_sigma));
    if !in_range {
        return (heading, None, None);
    }
    match m.measurement {
        Measurement::Full => {
            let pos = [p.x + noisy(rng, m.position_sigma[0]), p.y + noisy(rng, m.position_sigma[1])];
            (heading, Some(pos), None)
        }
        Measurement::Partial => {
            let r = p.x.hypot(p.y) + noisy(rng, m.range_sigma);
            (heading, None, Some(r))
        }
        Measurement::Truth => (heading, None, None),
    }
}

/// The neighbour sensor: range and body-frame bearing (as the body-frame offset
/// `range·(cos b, sin b)`) with noise, and whether the beacon was heard. `heading_sc` is
/// `(sin θ, cos θ)` of the observer. Without noise the offset is a rotation of the true offset:
/// no trigonometry and no division per neighbour. Range noise is clamped at zero.
#[inline]
pub fn neighbour(
    heading_sc: (f64, f64),
    dx: f64,
    dy: f64,
    d: f64,
    beacon_on: bool,
    m: &SensorModel,
    rng: &mut SimRng,
) -> (f64, f64, f64, bool) {
    let (s, c) = heading_sc;
    let (mut ahead, mut left) = (dx * c + dy * s, dy * c - dx * s);
    let mut range = d;
    if m.neighbour_range_sigma > 0.0 || m.neighbour_bearing_sigma > 0.0 {
        range = (d + noisy(rng, m.neighbour_range_sigma)).max(0.0);
        let b = left.atan2(ahead) + noisy(rng, m.neighbour_bearing_sigma);
        let (sb, cb) = b.sin_cos();
        (ahead, left) = (range * cb, range * sb);
    }
    let heard = beacon_on && !(m.beacon_loss > 0.0 && uniform(rng) < m.beacon_loss);
    (range, ahead, left, heard)
}
