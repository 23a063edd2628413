//! The scenario schema. Field docs give units, defaults and the report's values.

use serde::{Deserialize, Serialize};

use crate::vehicle::Vehicle;

/// Largest number of neighbours one sensor sample can carry (fixed so that the sensor message
/// has a fixed size and can be sent zero-copy). `sensing.max_neighbours` may be lower.
pub const MAX_NEIGHBOURS: usize = 64;

/// Largest number of MRVs in one scenario.
pub const MAX_MRVS: usize = 1_000_000;

/// Everything that defines a run. Defaults are the report's Fig. 10 run unless said otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Short name, used for the output folder (`out/<name>-<seed>/`).
    pub name: String,
    /// One line on what the scenario reproduces.
    pub description: String,
    /// Base seed of every random draw (initial states, noise). Overridden by `--seed`.
    pub seed: u64,
    /// Integration step and odometry sample period `dt` (s). Fig. 10: 0.4.
    pub dt: f64,
    /// Simulated time (s). Fig. 10: 250.
    pub duration: f64,
    /// A position fix (and compass reading) arrives every `fix_every` ticks (the report's slow
    /// sensor against fast odometry); the first at tick `fix_every`.
    pub fix_every: u32,
    /// What the MRV measures and what its controller uses.
    pub measurement: Measurement,
    /// Vehicle geometry (Eq. 1, Fig. 7).
    pub vehicle: Vehicle,
    /// Who is where at t = 0.
    pub swarm: Swarm,
    /// Control law (Eqs. 36–45, Fig. 9).
    pub control: Control,
    /// What an MRV can sense of the target and of other MRVs.
    pub sensing: Sensing,
    /// Messages between neighbours (a range-and-bearing device); off by default.
    pub comms: Comms,
    /// Injected noise (world) and the noise model of the filter.
    pub noise: Noise,
    /// Extended Kalman filter settings (Eqs. 2–26).
    pub estimator: Estimator,
    /// When an MRV counts as arrived.
    pub arrival: Arrival,
    /// What the world does with an agent that misbehaves (drops, lateness, `--strict`).
    pub faults: Faults,
    /// What is written.
    pub output: Output,
    /// Named variants run from the same initial states, e.g. with and without cooperation.
    /// Each sets some keys (same syntax as `--set`). Empty: one run.
    pub variants: Vec<Variant>,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "scenario".into(),
            description: String::new(),
            seed: 1,
            dt: 0.4,
            duration: 250.0,
            fix_every: 1,
            measurement: Measurement::Truth,
            vehicle: Vehicle::default(),
            swarm: Swarm::default(),
            control: Control::default(),
            sensing: Sensing::default(),
            comms: Comms::default(),
            noise: Noise::default(),
            estimator: Estimator::default(),
            arrival: Arrival::default(),
            faults: Faults::default(),
            output: Output::default(),
            variants: Vec::new(),
        }
    }
}

impl Scenario {
    /// Number of ticks after t = 0: the run records ticks `0..=ticks()`.
    pub fn ticks(&self) -> u64 {
        (self.duration / self.dt).round() as u64
    }

    /// Commands with a larger track rate than this are dropped as absurd (rad/s): ten times
    /// the fastest rate the scenario's own control law could ask for, and at least 10.
    pub fn max_track_rate(&self) -> f64 {
        let v = &self.vehicle;
        let r = v.track_radius_right.min(v.track_radius_left);
        let gradient = self.control.gamma * (1.0 + v.track_base) / r;
        let c = &self.control;
        let prescribed = (c.prescribed_rates[0].abs() + c.prescribed_slope[0].abs() * self.duration)
            .max(c.prescribed_rates[1].abs() + c.prescribed_slope[1].abs() * self.duration);
        10.0 * gradient.max(prescribed).max(1.0)
    }

    /// Total number of MRVs (listed plus random).
    pub fn mrv_count(&self) -> usize {
        self.swarm.mrvs.len() + self.swarm.count
    }

    /// The filter's reading of `σ_ω` (resolving `same`).
    pub fn filter_process_noise(&self) -> ProcessNoise {
        match self.estimator.process_noise {
            FilterProcessNoise::Same => self.noise.process_noise,
            FilterProcessNoise::Density => ProcessNoise::Density,
            FilterProcessNoise::PerSample => ProcessNoise::PerSample,
        }
    }
}

/// What the MRV measures; the compass heading is always measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Measurement {
    /// The controller is handed the true state (reproduces the report's swarm figures); no
    /// estimator runs.
    Truth,
    /// Full-state fixes `(x, y, θ)` while the target is in range (Eq. 27, Fig. 2).
    Full,
    /// Range to target plus compass heading (Eqs. 32–33, Figs. 3–4).
    Partial,
}

/// How the report's `σ_ω` is read. The report feeds `Q = diag(σ_ω²)` (Eq. 10) into the
/// continuous Lyapunov equation (Eq. 12) but calls `σ_ω` the standard deviation of sampled
/// rates; the filter is consistent under one reading only, so world and filter share it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProcessNoise {
    /// `σ_ω` is a continuous white-noise density (rad/s/√Hz): the filter uses `Q = diag(σ_ω²)` in
    /// Eq. 12 exactly as printed, and the world draws each odometry sample with standard
    /// deviation `σ_ω/√dt`. Results do not depend on the odometry rate. Default.
    Density,
    /// `σ_ω` is the standard deviation of each odometry sample (rad/s): the world draws
    /// `N(0, σ_ω²)` per sample and the filter uses `Q = diag(σ_ω²)·dt` in Eq. 12.
    PerSample,
}

/// The filter's reading of `σ_ω`; `same` follows `noise.process_noise`, anything else creates a
/// deliberate mismatch between world and filter (for consistency studies).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterProcessNoise {
    Same,
    Density,
    PerSample,
}

/// Starting states.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Swarm {
    /// MRVs placed by hand; they get ids `0..mrvs.len()` in order.
    pub mrvs: Vec<MrvSpec>,
    /// Further MRVs drawn at random (ids after the listed ones). Fig. 10: 40.
    pub count: usize,
    /// Standard deviation of each position coordinate of a random MRV around the target (m).
    /// Fig. 10: 100.
    pub position_sigma: f64,
    /// Random MRVs get a heading uniform in (−π, π] (the report does not say; default), or
    /// `heading` when false.
    pub random_heading: bool,
    /// Heading of random MRVs when `random_heading = false` (rad).
    pub heading: f64,
}

impl Default for Swarm {
    fn default() -> Self {
        Self { mrvs: Vec::new(), count: 40, position_sigma: 100.0, random_heading: true, heading: 0.0 }
    }
}

/// One MRV placed by hand.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MrvSpec {
    /// Position (m).
    pub x: f64,
    /// Position (m).
    pub y: f64,
    /// Heading (rad).
    #[serde(default)]
    pub theta: f64,
    /// A parked MRV never moves and runs no agent: the stationary MRV of Fig. 8. It is sensed
    /// by others (and repels them) but never beacons.
    #[serde(default)]
    pub parked: bool,
}

/// Control law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Control {
    /// `gradient` (Eqs. 36–45) or `prescribed` track rates `ω(t) = a + b·t` (Eqs. 28, 34).
    pub law: ControlLaw,
    /// `γ`: speed scale of the normalised gradient descent (Eq. 36). Fig. 10: 1.
    pub gamma: f64,
    /// `k₁`: attractive position gain (Eq. 41). Fig. 10: 3.
    pub k1: f64,
    /// `k₂`: attractive heading gain (Eq. 41). Fig. 10: 20.
    pub k2: f64,
    /// `k₃`: repulsive range gain (Eq. 44). Fig. 10: 6.
    pub k3: f64,
    /// `k₄`: repulsive heading gain (Eq. 44). Fig. 10: 1.
    pub k4: f64,
    /// `r₀`: width of the repulsive zone outside the body (m); active when `r < r_b + r₀`.
    /// Fig. 10: 5.
    pub r0: f64,
    /// Repulsive potentials on (Fig. 8 runs with and without).
    pub repulsion: bool,
    /// How blind MRVs cooperate: `true` (or `"beacon"`, the report's Fig. 9: a blind MRV follows
    /// MRVs that see the target), `false` (or `"none"`: they stay still), or `"relay"` (beyond
    /// the report: hop counts over `comms` messages, a gradient toward the target over several
    /// hops; needs `comms.message_bytes ≥ 1`). Default `true`.
    pub cooperation: Cooperation,
    /// How a blind MRV follows several seeing MRVs in range: `sum` of the attractive potentials
    /// around all of them (the report's "form attractive potentials around the MRVs that can see
    /// the target"; default) or only the `nearest`.
    pub beacon_rule: BeaconRule,
    /// Singular point `‖∇V‖ → 0`: within this true-to-estimate distance of its attractor the MRV
    /// stops (m). 0 (default): the report's law, which never stops, and `ω = 0` only where
    /// `‖∇V‖ < 1e-12`.
    pub stop_radius: f64,
    /// Singular point `r̂ = r − r_b ≤ 0` (bodies overlap): `r̂` is clamped to at least this (m), so
    /// the repulsion stays finite and points away from the other MRV.
    pub rhat_min: f64,
    /// `a` of the prescribed `ω(t) = a + b·t` (rad/s). Eq. 28: (1, 1).
    pub prescribed_rates: [f64; 2],
    /// `b` of the prescribed `ω(t) = a + b·t` (rad/s²). Eq. 28: (0.7, 0.5).
    pub prescribed_slope: [f64; 2],
    /// The `atan2` of the potentials' bearings (Eqs. 42, 44): `batched` (default, the
    /// vectorised `model::atan`, within 1e-15 rad of libm) or `libm` (for A/B checks).
    pub atan2: crate::atan::Atan2,
    /// What a blind MRV (no target, no beacon in range) does: `none` (the report: it stands
    /// still), `spiral` or `levy` (`agents/src/search.rs`). Beyond the report.
    pub search: SearchPattern,
    /// Distance between the spiral's arms (m).
    pub search_spacing: f64,
    /// How far ahead of the MRV the search waypoint is kept (m); also when a Lévy leg is done.
    pub search_lookahead: f64,
    /// Exponent μ of the Lévy legs' Pareto law `p(l) ∝ l^−μ` (1 < μ ≤ 3; 2 is the optimum of
    /// sparse-target foraging).
    pub levy_mu: f64,
    /// Shortest and longest Lévy leg (m).
    pub levy_min_step: f64,
    pub levy_max_step: f64,
    /// Which `r̂` the repulsion of Eq. 44 uses: `report` (default, `r̂ = r − r_b`, centre to the
    /// other's surface) or `contact` (`r̂ = r − 2·r_b`, surface to surface, so the repulsion
    /// grows without bound as the bodies touch). Beyond the report.
    pub repulsion_model: RepulsionModel,
    /// A safety filter on the commanded rates: `none` (default, the report's law) or `barrier`,
    /// a per-MRV minimal change under one barrier constraint per neighbour
    /// (`agents/src/safety.rs`). Beyond the report.
    pub safety: Safety,
    /// Distance kept between body surfaces by the barrier (m), on top of `2·r_b`.
    pub safety_margin: f64,
    /// How far ahead of its centre the barrier steers the MRV's virtual point (m): the
    /// two-track MRV cannot move sideways, its virtual point can.
    pub safety_lookahead: f64,
    /// κ of the discrete-time barrier `h(k+1) ≥ (1 − κ)·h(k)`: the fraction of the remaining
    /// safety slack an MRV may use up in one tick, in (0, 1].
    pub safety_rate: f64,
    /// Control delay (ticks): a command takes effect this many ticks after the sample it
    /// answers; until then the MRV keeps executing the older ones (at rest before its first).
    /// 0: the report's, applied at once.
    pub delay_ticks: u32,
}

impl Default for Control {
    fn default() -> Self {
        Self {
            law: ControlLaw::Gradient,
            gamma: 1.0,
            k1: 3.0,
            k2: 20.0,
            k3: 6.0,
            k4: 1.0,
            r0: 5.0,
            repulsion: true,
            cooperation: Cooperation::Beacon,
            beacon_rule: BeaconRule::Sum,
            stop_radius: 0.0,
            rhat_min: 0.01,
            prescribed_rates: [1.0, 1.0],
            prescribed_slope: [0.7, 0.5],
            atan2: crate::atan::Atan2::Batched,
            search: SearchPattern::None,
            search_spacing: 40.0,
            search_lookahead: 5.0,
            levy_mu: 2.0,
            levy_min_step: 10.0,
            levy_max_step: 300.0,
            repulsion_model: RepulsionModel::Report,
            safety: Safety::None,
            safety_margin: 0.5,
            safety_lookahead: 0.5,
            safety_rate: 0.2,
            delay_ticks: 0,
        }
    }
}

/// Which control law drives the tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlLaw {
    Gradient,
    Prescribed,
}

/// How blind MRVs cooperate (`control.cooperation`). Written `false`, `true` and `"relay"`, so
/// that a scenario (and a spec read by an agent in another language) that says `true` means what
/// it always meant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Cooperation {
    /// `false` / `"none"`: a blind MRV stays still (or searches); no beacon is heard.
    None,
    /// `true` / `"beacon"`: the report's can-see beacon (Fig. 9).
    Beacon,
    /// `"relay"`: hop counts over messages. An MRV that sees the target sends hop count 0; a
    /// blind one that hears hop counts sends the least plus one and follows the neighbour that
    /// sent the least (`agents/src/relay.rs`). Beacons are heard as with `beacon`.
    Relay,
}

impl Cooperation {
    /// Whether neighbours' beacons are heard at all (any cooperation).
    pub fn hears_beacons(self) -> bool {
        self != Cooperation::None
    }

    /// Its name in the outputs: `none`, `beacon`, `relay`.
    pub fn name(self) -> &'static str {
        match self {
            Cooperation::None => "none",
            Cooperation::Beacon => "beacon",
            Cooperation::Relay => "relay",
        }
    }
}

impl Serialize for Cooperation {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Cooperation::None => s.serialize_bool(false),
            Cooperation::Beacon => s.serialize_bool(true),
            Cooperation::Relay => s.serialize_str("relay"),
        }
    }
}

impl<'de> Deserialize<'de> for Cooperation {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl serde::de::Visitor<'_> for Visit {
            type Value = Cooperation;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("true, false, \"none\", \"beacon\" or \"relay\"")
            }
            fn visit_bool<E: serde::de::Error>(self, v: bool) -> Result<Cooperation, E> {
                Ok(if v { Cooperation::Beacon } else { Cooperation::None })
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Cooperation, E> {
                match v {
                    "none" | "false" => Ok(Cooperation::None),
                    "beacon" | "true" => Ok(Cooperation::Beacon),
                    "relay" => Ok(Cooperation::Relay),
                    other => Err(E::invalid_value(serde::de::Unexpected::Str(other), &self)),
                }
            }
        }
        d.deserialize_any(Visit)
    }
}

/// A blind MRV's search pattern (`control.search`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchPattern {
    None,
    Spiral,
    Levy,
}

/// The `r̂` of the repulsion (`control.repulsion_model`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RepulsionModel {
    Report,
    Contact,
}

/// The safety filter on the commanded rates (`control.safety`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Safety {
    None,
    Barrier,
}

/// How a blind MRV combines the beacons of several seeing MRVs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BeaconRule {
    Sum,
    Nearest,
}

/// Sensing limits and the neighbour sensor's noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sensing {
    /// Range within which an MRV senses the target (m): its beacon is on and the
    /// target-relative part of a fix exists. Fig. 10: 150.
    pub target_range: f64,
    /// Range within which an MRV senses other MRVs and hears their beacon (m). Fig. 10: 75.
    pub mrv_range: f64,
    /// At most this many neighbours per sample (≤ 64); with more in range, the nearest, sorted by range.
    pub max_neighbours: usize,
    /// Standard deviation of the sensed range to a neighbour (m). Default 0.
    pub range_sigma: f64,
    /// Standard deviation of the sensed bearing to a neighbour (rad). Default 0.
    pub bearing_sigma: f64,
    /// Probability that a neighbour's beacon is not heard in one tick. Default 0.
    pub beacon_loss: f64,
    /// Probability that a neighbour in range is not observed at all in one tick (range, bearing
    /// and beacon lost together). Default 0.
    pub neighbour_loss: f64,
    /// The neighbour, beacon, target-detector and fix observations an agent receives are this
    /// many ticks old (odometry stays current). Before tick `d` they are tick 0's. Default 0.
    pub delay_ticks: u32,
    /// Each tick, each MRV's observation age is `delay_ticks` plus a whole number of ticks drawn
    /// uniformly from `0..=delay_jitter_ticks` (its own seeded stream; none drawn when 0), so
    /// observations may arrive out of order. Default 0.
    pub delay_jitter_ticks: u32,
}

impl Default for Sensing {
    fn default() -> Self {
        Self {
            target_range: 150.0,
            mrv_range: 75.0,
            max_neighbours: MAX_NEIGHBOURS,
            range_sigma: 0.0,
            bearing_sigma: 0.0,
            beacon_loss: 0.0,
            neighbour_loss: 0.0,
            delay_ticks: 0,
            delay_jitter_ticks: 0,
        }
    }
}

/// The largest message an agent may send in one tick (`comms.message_bytes`).
pub const MAX_MESSAGE_BYTES: usize = 64;

/// Messages between neighbours, the way ARGoS's range-and-bearing device carries them: each
/// agent's reply may carry a payload, which the world delivers in the next sample to every MRV
/// whose neighbour list holds the sender within `range`. The world never reads a payload.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Comms {
    /// The longest payload a reply may carry (bytes, at most 64); a longer one is dropped as a
    /// bad answer. 0 (default): messages off, and the samples are what they were without them.
    pub message_bytes: u32,
    /// Messages reach neighbours closer than this (m, at most `sensing.mrv_range`: a payload
    /// rides on the receiver's neighbour entry). Unset: `sensing.mrv_range`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range: Option<f64>,
    /// Probability that one message to one neighbour is lost, on top of `sensing.neighbour_loss`
    /// (drawn from the receiver's own stream; none drawn when 0). Default 0.
    pub loss: f64,
    /// A message arrives this many ticks after the tick it was sent at, on top of the next
    /// sample and of the sensing delay. Default 0.
    pub delay_ticks: u32,
}

impl Default for Comms {
    fn default() -> Self {
        Self { message_bytes: 0, range: None, loss: 0.0, delay_ticks: 0 }
    }
}

impl Scenario {
    /// Whether replies may carry messages (`comms.message_bytes > 0`).
    pub fn messages_on(&self) -> bool {
        self.comms.message_bytes > 0
    }

    /// `comms.range`, or `sensing.mrv_range` when unset (m).
    pub fn comms_range(&self) -> f64 {
        self.comms.range.unwrap_or(self.sensing.mrv_range)
    }
}

/// Noise: what the world injects, and the `σ` values the filter models it with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    /// Master switch of injected noise (`--noise off`). The filter keeps its model.
    pub enabled: bool,
    /// How `sigma_omega` is read, by the world and (unless overridden) the filter.
    pub process_noise: ProcessNoise,
    /// `σ_ω` of the right and left track-rate measurements (Eq. 31: 0.1, 0.1).
    pub sigma_omega: [f64; 2],
    /// `σ_v` of a full-state fix `(x, y, θ)` (Eq. 30: 0.1 m, 0.1 m, 0.01 rad).
    pub sigma_full: [f64; 3],
    /// `σ_v` of a partial fix (range, compass heading) (Eq. 35: 0.5 m, 0.01 rad).
    pub sigma_partial: [f64; 2],
}

impl Default for Noise {
    fn default() -> Self {
        Self {
            enabled: true,
            process_noise: ProcessNoise::Density,
            sigma_omega: [0.1, 0.1],
            sigma_full: [0.1, 0.1, 0.01],
            sigma_partial: [0.5, 0.01],
        }
    }
}

/// Extended Kalman filter settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Estimator {
    /// Initial estimate: `zero` (the report's Figs. 2–3), `truth`, or `perturbed` (truth plus
    /// `N(0, initial_sigma²)`).
    pub initial: InitialEstimate,
    /// Standard deviation of the perturbed initial estimate (m, m, rad).
    pub initial_sigma: [f64; 3],
    /// Diagonal of the initial covariance `P₀` (report: 100 each).
    pub p0: [f64; 3],
    /// Use the Joseph form `(I−KH)P(I−KH)ᵀ + KΛKᵀ` instead of Eq. 26 `(I−KH)P`.
    pub joseph: bool,
    /// The filter's reading of `σ_ω`; `same` (default) follows `noise.process_noise`.
    pub process_noise: FilterProcessNoise,
    /// How the covariance is carried over a step: `discrete` (default), the covariance of the
    /// Euler state step, positive semi-definite for any `dt`; or `euler`, Eq. 12 integrated by
    /// Euler as the report does, which loses positive definiteness at the Fig. 10 step.
    pub propagation: CovariancePropagation,
    /// The filter: `ekf` (default), the report's extended Kalman filter; or `gsf`, a
    /// Gaussian sum of such filters over bearing hypotheses, which keeps the mirror image of a
    /// range + compass fix as a hypothesis of its own instead of linearising across it.
    pub kind: EstimatorKind,
    /// `gsf`: the most hypotheses (Gaussian components) an MRV keeps, 1 to 64.
    pub hypotheses: u32,
    /// `gsf`: a hypothesis whose bearing from the target is less certain than this (rad, the
    /// tangential standard deviation over the estimated range) is split into bearing
    /// hypotheses at the next range fix, each at most half as uncertain.
    pub split_bearing: f64,
    /// `gsf`: hypotheses whose weight falls below this are dropped (in [0, 0.5)).
    pub prune_weight: f64,
    /// `gsf`: two hypotheses whose positions are closer than this (squared Mahalanobis
    /// distance under the sum of their position covariances) are merged into one.
    pub merge_distance: f64,
    /// `gsf`: when no hypothesis explains a range fix (every NIS above this) three fixes in a
    /// row, the sum starts again over the whole measured range circle; 0 never. Default 13.8,
    /// the 99.9 % point of χ²(2).
    pub reseed_nis: f64,
}

/// See [`Estimator::kind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    Ekf,
    Gsf,
}

/// See [`Estimator::propagation`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CovariancePropagation {
    Discrete,
    Euler,
}

impl Default for Estimator {
    fn default() -> Self {
        Self {
            initial: InitialEstimate::Perturbed,
            initial_sigma: [5.0, 5.0, 0.1],
            p0: [25.0, 25.0, 0.01],
            joseph: false,
            process_noise: FilterProcessNoise::Same,
            propagation: CovariancePropagation::Discrete,
            kind: EstimatorKind::Ekf,
            hypotheses: 16,
            split_bearing: 0.25,
            prune_weight: 1e-3,
            merge_distance: 0.5,
            reseed_nis: 13.8,
        }
    }
}

/// Initial estimate of each MRV's filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialEstimate {
    Zero,
    Truth,
    Perturbed,
}

/// Arrival accounting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Arrival {
    /// An MRV has arrived while its true distance to the target is below this (m). The report
    /// gives none; default 20.
    pub radius: f64,
}

impl Default for Arrival {
    fn default() -> Self {
        Self { radius: 20.0 }
    }
}

/// The world's rules for agents that misbehave (`docs/agents.md`, "What the world does").
/// World-side only: an agent reads these keys in the spec but need not honour them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Faults {
    /// An MRV whose agent sent this many dropped answers in a row (each held its last valid
    /// command) is frozen for the rest of the run (`events.csv`: `faulty`). 0: never. Default
    /// 25 (10 s at the report's dt).
    pub max_consecutive_drops: u32,
    /// Restarts (`--restart-after`) the world attempts per MRV over a run, whether they join or
    /// fail; an MRV whose agent needs more stays frozen. Default 3.
    pub max_restarts: u32,
    /// Seconds of wall time a restarted agent has to say hello (`restart_failed`,
    /// `join_timeout`, after it). Lockstep waits this long at the restart's tick; real time
    /// goes on meanwhile, the MRV frozen. Default 10.
    pub restart_join_s: f64,
    /// Any unplanned agent failure (died, silent, faulty) or dropped answer makes the run exit
    /// with status 3 after writing its folder (`--strict` sets it).
    pub strict: bool,
    /// Real time: the world says so on stderr the first time an MRV's applied command is at
    /// least this many ticks old. Default 1 (any late answer).
    pub late_warn_ticks: u32,
    /// Fraction of the agents killed, each at a time drawn uniformly in `[0, duration)` from the
    /// seed (a crash: the MRV freezes where it stands and stays an obstacle; `swarm run` sends
    /// SIGKILL). The count is rounded to the nearest whole agent. Default 0.
    pub crash_fraction: f64,
    /// Fraction of the agents, none of them crashed, frozen (SIGSTOP in `swarm run`) from a time
    /// drawn uniformly in `[0, duration)` for a span drawn from `hang_seconds`. Default 0.
    pub hang_fraction: f64,
    /// `[shortest, longest]` span of a hang (s), drawn uniformly. A hang that would end after the
    /// run lasts to the end. Default `[10, 60]`.
    pub hang_seconds: [f64; 2],
    /// Agents whose beacon lies for the whole run (drawn from the seed, independently of the
    /// crashes and hangs). The world plays the lie: what the liar's neighbours hear is the lie,
    /// whatever program runs the liar. Default 0.
    pub byzantine_count: u32,
    /// How a byzantine agent lies. Its beacon: `always_on`, or `blind_on` (on exactly while it
    /// does not sense the target). Its messages (`comms`; its beacon then stays honest):
    /// `garbage` (each payload replaced by as many random bytes) or `replay` (each payload
    /// replaced by the first message in its inbox, in its neighbour list's order). Default
    /// `always_on`.
    pub byzantine_lie: BeaconLie,
}

/// How a byzantine MRV's beacon lies (`faults.byzantine_lie`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BeaconLie {
    /// On at every tick, target or not.
    AlwaysOn,
    /// On exactly while the MRV does not sense the target: the beacon says the opposite.
    BlindOn,
    /// Its messages are random bytes of the length it sent; its beacon is honest.
    Garbage,
    /// Its messages are the first message in its inbox (its neighbour list's order), sent again as
    /// its own (a replay attack); its beacon is honest.
    Replay,
}

impl BeaconLie {
    /// Fig. 9's beacon as the liar's neighbours hear it, given whether it senses the target.
    pub fn beacon(self, sees_target: bool) -> bool {
        match self {
            BeaconLie::AlwaysOn => true,
            BeaconLie::BlindOn => !sees_target,
            BeaconLie::Garbage | BeaconLie::Replay => sees_target,
        }
    }

    /// Whether the lie is told in messages (it needs `comms.message_bytes > 0`).
    pub fn in_messages(self) -> bool {
        matches!(self, BeaconLie::Garbage | BeaconLie::Replay)
    }

    /// What the world does for a liar, as the run's line says it.
    pub fn said(self) -> &'static str {
        match self {
            BeaconLie::AlwaysOn => "the world relays its beacon as always on",
            BeaconLie::BlindOn => "the world relays its beacon as on exactly while it does not sense the target",
            BeaconLie::Garbage => {
                "the world replaces each message it sends with random bytes of the same length (its beacon is honest)"
            }
            BeaconLie::Replay => {
                "the world replaces each message it sends with the first message in its inbox (its beacon is honest)"
            }
        }
    }
}

// Its names in the scenario and the outputs, in the order of the docs.
crate::names!(BeaconLie { AlwaysOn => "always_on", BlindOn => "blind_on", Garbage => "garbage", Replay => "replay" });

impl Default for Faults {
    fn default() -> Self {
        Self {
            max_consecutive_drops: 25,
            max_restarts: 3,
            restart_join_s: 10.0,
            strict: false,
            late_warn_ticks: 1,
            crash_fraction: 0.0,
            hang_fraction: 0.0,
            hang_seconds: [10.0, 60.0],
            byzantine_count: 0,
            byzantine_lie: BeaconLie::AlwaysOn,
        }
    }
}

/// What is written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Output {
    /// Write the per-tick files every this many ticks (1 = every tick).
    pub every: u32,
    /// Write the per-MRV track files `txy`, `est_txy`, `diff_txy`, `xy` (off for huge swarms).
    pub tracks: bool,
    /// Write the binary recording `run.bin` (figures, `swarm plot` and `swarm view` read it).
    pub recording: bool,
    /// Write `run.mcap` during the run: the Foxglove topics of every recorded frame (needs the
    /// `foxglove` feature; `swarm export RUN_DIR --mcap` makes it from `run.bin` afterwards).
    pub mcap: bool,
    /// Figures to draw: any of `fig2`, `fig3`, `fig4`, `fig8`, `fig10`, `fig11`, or `auto`
    /// (chosen from the control law and measurement); `[]` draws none.
    pub figures: Vec<String>,
}

/// Names accepted in `output.figures`.
pub const FIGURE_NAMES: [&str; 10] =
    ["auto", "fig2", "fig3", "fig4", "fig8", "fig10", "fig11", "search", "separation", "hypotheses"];

impl Default for Output {
    fn default() -> Self {
        Self { every: 1, tracks: true, recording: true, mcap: false, figures: vec!["auto".into()] }
    }
}

/// A named variant: keys set on top of the scenario, e.g. `{ "control.cooperation" = false }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// Folder-safe name (`[A-Za-z0-9_-]+`).
    pub name: String,
    /// Keys to set, by their dotted path.
    #[serde(default)]
    pub set: toml::Table,
}
