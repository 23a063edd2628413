//! [`World`]: the true states and the two halves of a tick, [`World::sense`] and
//! [`World::apply`], which every driver calls in that order.

use ipc::{Command, Inbox, Kind, NeighbourObs, SensorSample, WORLD_ID, sensor_flags as sf};
use model::rng::uniform;
use model::scenario::{BeaconLie, Measurement, Scenario};
use model::{InitialConditions, Pose, TrackRates, Vehicle, euler_step};

use crate::accounting::Accounting;
use crate::comms::{Comms, MessageCounts};
use crate::delay::{CommandsInFlight, StaleObservations};
use crate::range_gate::RangeGate;
use crate::sensors::{NoiseStreams, SensorModel, fix, neighbour, odometry};

/// What an MRV is doing in the world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    /// Its agent is alive and commands it.
    Active,
    /// Never moves and runs no agent (Fig. 8's stationary MRV).
    Parked,
    /// Its agent is dead or silent: frozen where it stands, still an obstacle, beacon silent.
    Frozen,
}

/// One neighbour candidate: `(distance, id, dx, dy)`.
type Candidate = (f64, u32, f64, f64);

/// The truth of a run.
#[derive(Debug, Clone)]
pub struct World {
    model: SensorModel,
    dt: f64,
    vehicle: Vehicle,
    poses: Vec<Pose>,
    /// Track rates applied over the last interval (what odometry measures).
    applied: Vec<TrackRates>,
    /// Beacons from the last commands.
    beacons: Vec<bool>,
    status: Vec<Status>,
    sees_target: Vec<bool>,
    /// `faults.byzantine_count`: the lie each byzantine MRV's beacon tells (the world plays it).
    lies: Vec<Option<BeaconLie>>,
    /// The target detection each MRV was told this tick (after the sensing delay): what a liar
    /// lies about. Kept only when the run has a liar.
    told_target: Vec<bool>,
    noise: Vec<NoiseStreams>,
    gate: RangeGate,
    gate_radius: f64,
    scratch: Vec<Candidate>,
    /// What each MRV's sensing found for the accounting, merged after the samples are made.
    pairs: Vec<PairNotes>,
    parallel: bool,
    tick: u64,
    accounting: Accounting,
    max_consecutive_drops: u32,
    max_restarts: u32,
    /// `control.delay_ticks` > 0: each MRV's commands in flight (none by default, so that a run
    /// without a delay does no more work).
    in_flight: Option<CommandsInFlight>,
    /// `sensing.delay_ticks` or `delay_jitter_ticks` > 0: each MRV's past observations.
    stale: Option<StaleObservations>,
    /// `comms.message_bytes` > 0: the messages between neighbours.
    comms: Option<Comms>,
}

/// The pairs MRV `i` found while sensing that the accounting must see (each pair once: as the
/// MRV of the lower id, or as the active one of an active–inactive pair).
#[derive(Debug, Clone, Default)]
struct PairNotes {
    /// The nearest, `(distance, j)`: the first found at that distance.
    nearest: Option<(f64, u32)>,
    /// The ones in contact, `(j, distance)`, in the order found.
    contacts: Vec<(u32, f64)>,
}

/// What every MRV's sensing at one tick reads: shared by the threads, written by none.
struct Sensing<'a> {
    k: u64,
    time: f64,
    fix_due: bool,
    m: SensorModel,
    gate: &'a RangeGate,
    gate_radius: f64,
    poses: &'a [Pose],
    applied: &'a [TrackRates],
    beacons: &'a [bool],
    status: &'a [Status],
    /// Centres closer than this touch (`2·r_b`).
    contact: f64,
}

impl Sensing<'_> {
    /// Writes MRV `i`'s sample into `s` if it is active, drawing from its own noise streams;
    /// notes its pairs for the accounting. Returns whether it senses the target.
    fn sense_one(
        &self,
        i: usize,
        s: &mut SensorSample,
        noise: &mut NoiseStreams,
        scratch: &mut Vec<Candidate>,
        notes: &mut PairNotes,
    ) -> bool {
        let (m, k) = (&self.m, self.k);
        let p = self.poses[i];
        let in_range = p.x * p.x + p.y * p.y < m.target_range * m.target_range;
        notes.nearest = None;
        notes.contacts.clear();
        if self.status[i] != Status::Active {
            return false;
        }
        s.header.tick = k;
        (s.fix_tick, s.neighbours_tick, s.target_tick) = (k, k, k);
        s.header.sender = WORLD_ID;
        s.header.kind = Kind::Sensors as u32;
        s.time = self.time;
        s.flags = 0;
        if in_range {
            s.flags |= sf::TARGET_IN_RANGE;
        }
        if k > 0 {
            s.odometry = odometry(&self.applied[i], m, &mut noise.odometry);
            s.flags |= sf::ODOMETRY;
        }
        if m.measurement == Measurement::Truth {
            s.truth = [p.x, p.y, p.z];
            s.flags |= sf::TRUTH;
        } else if self.fix_due {
            let (heading, position, range) = fix(&p, in_range, m, &mut noise.fix);
            s.flags |= sf::FIX;
            s.fix_heading = heading;
            if let Some(pos) = position {
                s.fix_position = pos;
                s.flags |= sf::FIX_POSITION;
            }
            if let Some(r) = range {
                s.fix_range = r;
                s.flags |= sf::FIX_RANGE;
            }
        }

        // Neighbours: every candidate counts for the accounting, the nearest reach the MRV.
        scratch.clear();
        let (status, contact) = (self.status, self.contact);
        self.gate.for_each_within(self.poses, i, self.gate_radius, |j, dx, dy, d| {
            if j as usize > i || status[j as usize] != Status::Active {
                if notes.nearest.is_none_or(|(n, _)| d < n) {
                    notes.nearest = Some((d, j));
                }
                if d < contact {
                    notes.contacts.push((j, d));
                }
            }
            if d < m.mrv_range {
                scratch.push((d, j, dx, dy));
            }
        });
        // More in range than the sensor tracks: keep the nearest (ties by id).
        if scratch.len() > m.max_neighbours {
            let by_range = |a: &Candidate, b: &Candidate| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
            if m.max_neighbours == 0 {
                scratch.clear();
            } else {
                scratch.select_nth_unstable_by(m.max_neighbours - 1, by_range);
                scratch.truncate(m.max_neighbours);
                scratch.sort_unstable_by(by_range);
            }
        }
        let heading_sc = p.z.sin_cos();
        let mut seen = 0;
        for &(d, j, dx, dy) in scratch.iter().take(s.neighbours.len()) {
            // `sensing.neighbour_loss`: no draw at all when 0, so the default streams are the report's.
            if m.neighbour_loss > 0.0 && uniform(&mut noise.neighbours) < m.neighbour_loss {
                continue;
            }
            let on = self.beacons[j as usize] && self.status[j as usize] == Status::Active;
            let (range, ahead, left, heard) = neighbour(heading_sc, dx, dy, d, on, m, &mut noise.neighbours);
            // Muted after the loss draw, so the noise streams are those of a run with beacons.
            let heard = heard && m.relays_beacons;
            s.neighbours[seen] = NeighbourObs { range, ahead, left, id: j, beacon: heard as u8, _pad: [0; 3] };
            seen += 1;
        }
        s.n_neighbours = seen as u32;
        in_range
    }
}

/// Asks the memory for what sensing MRV `i + AHEAD` will touch while MRV `i` is sensed: in a
/// large swarm the samples (2.7 kB apart) and the noise streams (one ChaCha block buffer each)
/// no longer fit a core's cache, and sensing waited on them more than it computed (measured at
/// N = 10,000: a quarter of `sense_one` on the first write to the sample, a sixth on the
/// streams' buffers).
struct Ahead {
    samples: usize,
    noise: usize,
    n: usize,
}

impl Ahead {
    const AHEAD: usize = 4;
    /// The lines of a sample that sensing writes first (its header, and neighbours up to 3).
    const SAMPLE_LINES: usize = 4;

    fn new(samples: &[SensorSample], noise: &[NoiseStreams]) -> Self {
        Self { samples: samples.as_ptr() as usize, noise: noise.as_ptr() as usize, n: samples.len() }
    }

    #[inline(always)]
    fn fetch(&self, i: usize) {
        let j = i + Self::AHEAD;
        if j >= self.n {
            return;
        }
        let sample = self.samples + j * size_of::<SensorSample>();
        let streams = self.noise + j * size_of::<NoiseStreams>();
        for line in 0..Self::SAMPLE_LINES {
            prefetch(sample + 64 * line);
        }
        for line in 0..size_of::<NoiseStreams>().div_ceil(64) {
            prefetch(streams + 64 * line);
        }
    }
}

/// A hint, never a read: the address need not be valid.
#[inline(always)]
fn prefetch(address: usize) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch does not access memory as far as the program is concerned; it cannot
    // fault, whatever the address, and SSE (which has it) is part of every x86-64.
    unsafe {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        _mm_prefetch::<_MM_HINT_T0>(address as *const i8);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = address;
}

impl World {
    pub fn new(s: &Scenario, ic: &InitialConditions) -> Self {
        let n = ic.mrvs.len();
        let lies: Vec<_> = ic.mrvs.iter().map(|m| m.lie).collect();
        let gate_radius = s.sensing.mrv_range.max(2.0 * s.vehicle.body_radius);
        Self {
            model: SensorModel::new(s),
            dt: s.dt,
            vehicle: s.vehicle,
            poses: ic.mrvs.iter().map(|m| m.pose).collect(),
            applied: vec![TrackRates::zeros(); n],
            beacons: vec![false; n],
            status: ic.mrvs.iter().map(|m| if m.parked { Status::Parked } else { Status::Active }).collect(),
            sees_target: vec![false; n],
            comms: Comms::new(s, &lies),
            lies,
            told_target: if ic.mrvs.iter().any(|m| m.lie.is_some()) { vec![false; n] } else { Vec::new() },
            noise: (0..n as u32).map(|i| NoiseStreams::new(s.seed, i)).collect(),
            gate: RangeGate::new(gate_radius),
            gate_radius,
            scratch: Vec::with_capacity(64),
            pairs: Vec::new(),
            parallel: false,
            tick: 0,
            accounting: Accounting::new(
                s.arrival.radius,
                s.vehicle.body_radius,
                ic.mrvs.iter().map(|m| !m.parked).collect(),
            ),
            max_consecutive_drops: s.faults.max_consecutive_drops,
            max_restarts: s.faults.max_restarts,
            in_flight: CommandsInFlight::new(s.control.delay_ticks, n),
            stale: StaleObservations::new(s.sensing.delay_ticks, s.sensing.delay_jitter_ticks, n, s.seed),
        }
    }

    /// `faults.max_consecutive_drops` of the scenario (0: never).
    pub fn max_consecutive_drops(&self) -> u32 {
        self.max_consecutive_drops
    }

    /// `faults.max_restarts` of the scenario.
    pub fn max_restarts(&self) -> u32 {
        self.max_restarts
    }

    pub fn len(&self) -> usize {
        self.poses.len()
    }

    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The tick that the next [`World::sense`] describes.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time of the current tick (s).
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    pub fn status(&self) -> &[Status] {
        &self.status
    }

    /// Whether each MRV sensed the target at the current tick.
    pub fn sees_target(&self) -> &[bool] {
        &self.sees_target
    }

    /// The byzantine MRVs' ids (`faults.byzantine_count`), ascending, with their lie.
    pub fn liars(&self) -> impl Iterator<Item = (u32, BeaconLie)> + '_ {
        self.lies.iter().enumerate().filter_map(|(i, l)| l.map(|l| (i as u32, l)))
    }

    /// Fig. 9's beacon and the message as the world transmits them for MRV `i`'s command `c` of
    /// this tick: the agent's own, or for a byzantine MRV its lie (about the detection it was
    /// told, or in its message: `world/src/comms.rs`).
    pub fn relay(&mut self, i: usize, c: &mut Command) {
        match self.lies[i] {
            Some(lie) if lie.in_messages() => {
                if let Some(comms) = &mut self.comms {
                    comms.play_lie(i, c);
                }
            }
            Some(lie) => c.beacon = lie.beacon(self.told_target[i]) as u8,
            None => {}
        }
    }

    /// This tick's inboxes, index = MRV id (only active MRVs' are this tick's); empty when
    /// messages are off.
    pub fn inboxes(&self) -> &[Inbox] {
        self.comms.as_ref().map_or(&[], Comms::inboxes)
    }

    /// Messages sent, delivered and lost per MRV so far; empty when messages are off.
    pub fn message_counts(&self) -> &[MessageCounts] {
        self.comms.as_ref().map_or(&[], Comms::counts)
    }

    pub fn accounting(&self) -> &Accounting {
        &self.accounting
    }

    pub fn measurement(&self) -> Measurement {
        self.model.measurement
    }

    /// Freezes MRV `i` where it stands (its agent died or fell silent): no motion, no beacon.
    pub fn freeze(&mut self, i: usize) {
        if self.status[i] == Status::Active {
            self.status[i] = Status::Frozen;
            self.applied[i] = TrackRates::zeros();
            self.beacons[i] = false;
        }
    }

    /// Gives a frozen MRV back to its (restarted or resumed) agent.
    pub fn resume(&mut self, i: usize) {
        if self.status[i] == Status::Frozen {
            self.status[i] = Status::Active;
        }
    }

    /// Ids of the MRVs whose agents are expected to answer this tick.
    pub fn active_ids(&self, out: &mut Vec<u32>) {
        out.clear();
        out.extend((0..self.len() as u32).filter(|&i| self.status[i as usize] == Status::Active));
    }

    /// Senses on rayon's threads from now on (`true`) or on the calling thread. The samples and
    /// the accounting are the same, bit for bit, either way: each MRV draws from its own noise
    /// streams, and the pairs each MRV found are accounted in id order afterwards.
    pub fn set_parallel_sensing(&mut self, on: bool) {
        self.parallel = on;
    }

    /// First half of tick `k`: bins the truth, accounts arrivals and close pairs, and writes the
    /// sensor sample of every active MRV into `out[i]` (other entries are left untouched).
    pub fn sense(&mut self, out: &mut [SensorSample]) {
        let k = self.tick;
        self.gate.rebuild(&self.poses);
        self.accounting.observe_arrivals(&self.poses, k);
        let at = Sensing {
            k,
            time: self.time(),
            fix_due: self.model.fix_due(k),
            m: self.model,
            gate: &self.gate,
            gate_radius: self.gate_radius,
            poses: &self.poses,
            applied: &self.applied,
            beacons: &self.beacons,
            status: &self.status,
            contact: self.accounting.contact_distance(),
        };
        let n = self.poses.len();
        self.pairs.resize_with(n, PairNotes::default);
        let (noise, sees, pairs) = (&mut self.noise[..n], &mut self.sees_target[..n], &mut self.pairs[..n]);
        let ahead = Ahead::new(&out[..n], noise);
        if self.parallel && rayon::current_num_threads() > 1 {
            use rayon::prelude::*;
            out[..n]
                .par_iter_mut()
                .zip(noise.par_iter_mut())
                .zip(sees.par_iter_mut())
                .zip(pairs.par_iter_mut())
                .enumerate()
                .for_each_init(
                    || Vec::with_capacity(64),
                    |scratch, (i, (((s, noise), sees), notes))| {
                        ahead.fetch(i);
                        *sees = at.sense_one(i, s, noise, scratch, notes)
                    },
                );
        } else {
            let scratch = &mut self.scratch;
            for (i, (((s, noise), sees), notes)) in
                out[..n].iter_mut().zip(noise.iter_mut()).zip(sees.iter_mut()).zip(pairs.iter_mut()).enumerate()
            {
                ahead.fetch(i);
                *sees = at.sense_one(i, s, noise, scratch, notes);
            }
        }
        if let Some(comms) = &mut self.comms {
            for (i, s) in out[..n].iter().enumerate() {
                if self.status[i] == Status::Active {
                    comms.deliver(i, s, &self.poses);
                }
            }
        }
        if let Some(stale) = &mut self.stale {
            for (i, s) in out[..n].iter_mut().enumerate() {
                if self.status[i] == Status::Active {
                    stale.age(i, s, self.comms.as_mut().map(|c| c.inbox_mut(i)));
                } else {
                    stale.forget(i);
                }
            }
        }
        if let Some(comms) = &mut self.comms {
            (0..n).filter(|&i| self.status[i] == Status::Active).for_each(|i| comms.count_delivered(i));
        }
        if !self.told_target.is_empty() {
            for (i, s) in out[..n].iter().enumerate() {
                self.told_target[i] = self.status[i] == Status::Active && s.has(sf::TARGET_IN_RANGE);
            }
        }
        // In id order, as a single pass over the pairs would have seen them.
        for (i, notes) in self.pairs.iter().enumerate() {
            if let Some((d, j)) = notes.nearest {
                self.accounting.observe_separation(i as u32, j, d, k);
            }
            for &(j, d) in &notes.contacts {
                self.accounting.observe_contact(i as u32, j, d, k);
            }
        }
    }

    /// Second half of tick `k`: applies the commanded track rates of active MRVs over
    /// `[t_k, t_{k+1}]` by one Euler step of Eq. 1 and advances to tick `k + 1`.
    // One index walks the world's parallel per-MRV arrays (status, poses, applied, beacons).
    #[allow(clippy::needless_range_loop)]
    pub fn apply(&mut self, commands: &[Command]) {
        for i in 0..self.len() {
            if self.status[i] != Status::Active {
                self.applied[i] = TrackRates::zeros();
                self.beacons[i] = false;
                if let Some(f) = &mut self.in_flight {
                    f.forget(i);
                }
                if let Some(comms) = &mut self.comms {
                    comms.silence(i);
                }
                continue;
            }
            let c = &commands[i];
            if let Some(comms) = &mut self.comms {
                comms.transmit(i, c);
            }
            let (w, beacon) = (TrackRates::new(c.track_rates[0], c.track_rates[1]), c.beacon != 0);
            let (w, beacon) = match &mut self.in_flight {
                Some(f) => f.take_effect(i, w, beacon),
                None => (w, beacon),
            };
            self.applied[i] = w;
            self.beacons[i] = beacon;
            self.poses[i] = euler_step(&self.poses[i], &w, self.dt, &self.vehicle);
        }
        self.tick += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::scenario::MrvSpec;

    fn two_mrvs(d: f64) -> (Scenario, InitialConditions) {
        let mut s = Scenario::default();
        s.swarm.count = 0;
        s.swarm.mrvs = vec![
            MrvSpec { x: 10.0, y: 0.0, theta: 0.0, parked: false },
            MrvSpec { x: 10.0 + d, y: 0.0, theta: 0.0, parked: false },
        ];
        let ic = InitialConditions::generate(&s);
        (s, ic)
    }

    #[test]
    fn neighbours_are_sensed_in_the_body_frame_within_range_only() {
        let (s, ic) = two_mrvs(30.0);
        let mut w = World::new(&s, &ic);
        let mut out = vec![SensorSample::default(); 2];
        w.sense(&mut out);
        assert_eq!(out[0].n_neighbours, 1);
        assert!((out[0].neighbours[0].range - 30.0).abs() < 1e-12);
        assert!(out[0].neighbours[0].bearing().abs() < 1e-12);
        assert!((out[1].neighbours[0].bearing().abs() - std::f64::consts::PI).abs() < 1e-12);
        let (s, ic) = two_mrvs(80.0);
        let mut w = World::new(&s, &ic);
        w.sense(&mut out);
        assert_eq!(out[0].n_neighbours, 0);
    }

    #[test]
    fn a_lost_neighbour_is_not_observed_and_no_loss_draws_nothing() {
        let (mut s, ic) = two_mrvs(30.0);
        let mut out = vec![SensorSample::default(); 2];
        s.sensing.neighbour_loss = 1.0;
        let mut w = World::new(&s, &ic);
        w.sense(&mut out);
        assert_eq!((out[0].n_neighbours, out[1].n_neighbours), (0, 0), "always lost");
        s.sensing.neighbour_loss = 0.5;
        let mut w = World::new(&s, &ic);
        let mut seen = 0;
        for _ in 0..400 {
            w.sense(&mut out);
            seen += out[0].n_neighbours;
        }
        assert!((150..250).contains(&seen), "{seen} of 400 seen at p = 0.5");
    }

    #[test]
    fn a_control_delay_executes_each_command_that_many_ticks_later() {
        let (mut s, ic) = two_mrvs(30.0);
        s.control.delay_ticks = 3;
        let mut w = World::new(&s, &ic);
        let mut undelayed = World::new(&two_mrvs(30.0).0, &ic);
        let mut out = vec![SensorSample::default(); 2];
        let command = |k: usize| {
            let mut c = vec![Command::default(); 2];
            c[0].track_rates = [1.0 + k as f64 * 0.1, 0.5];
            c[0].beacon = (k % 2) as u8;
            c
        };
        for k in 0..3 {
            w.sense(&mut out);
            w.apply(&command(k));
            assert_eq!(w.applied[0], TrackRates::zeros(), "tick {k}: at rest until the first command takes effect");
            assert!(!w.beacons[0]);
        }
        for k in 3..12 {
            w.sense(&mut out);
            w.apply(&command(k));
            undelayed.apply(&command(k - 3));
            assert_eq!((w.applied[0], w.beacons[0]), (undelayed.applied[0], undelayed.beacons[0]), "tick {k}");
        }
        // A frozen MRV's commands in flight are dropped: back, it waits for three new ones.
        w.freeze(0);
        w.apply(&command(12));
        assert_eq!(w.in_flight.as_ref().map(|f| f.pending(0)), Some(0));
    }

    #[test]
    fn a_sensing_delay_delivers_the_observations_of_d_ticks_ago_and_current_odometry() {
        let (mut s, ic) = two_mrvs(30.0);
        s.sensing.range_sigma = 0.5;
        s.sensing.delay_ticks = 4;
        let mut w = World::new(&s, &ic);
        let mut undelayed = s.clone();
        undelayed.sensing.delay_ticks = 0;
        let mut now = World::new(&undelayed, &ic);
        let (mut out, mut fresh) = (vec![SensorSample::default(); 2], vec![SensorSample::default(); 2]);
        let mut history = Vec::new();
        for k in 0..15usize {
            w.sense(&mut out);
            now.sense(&mut fresh);
            history.push(fresh[0]);
            let old = &history[k.saturating_sub(4)];
            assert_eq!(out[0].n_neighbours, old.n_neighbours, "tick {k}");
            assert_eq!(out[0].neighbours[0].range, old.neighbours[0].range, "tick {k}: the range of tick k − 4");
            assert_eq!(out[0].flags & sf::FIX, old.flags & sf::FIX);
            assert_eq!(out[0].odometry, fresh[0].odometry, "tick {k}: odometry is current");
            assert_eq!(out[0].header.tick, k as u64);
            let mut c = vec![Command::default(); 2];
            c[1].track_rates = [1.0, 1.0];
            w.apply(&c);
            now.apply(&c);
        }
    }

    #[test]
    fn beacons_follow_the_last_command_and_frozen_mrvs_fall_silent() {
        let (s, ic) = two_mrvs(30.0);
        let mut w = World::new(&s, &ic);
        let mut out = vec![SensorSample::default(); 2];
        let mut cmds = vec![Command::default(); 2];
        cmds[1].beacon = 1;
        w.sense(&mut out);
        w.apply(&cmds);
        w.sense(&mut out);
        assert_eq!(out[0].neighbours[0].beacon, 1);
        w.freeze(1);
        w.apply(&cmds);
        w.sense(&mut out);
        assert_eq!(out[0].neighbours[0].beacon, 0);
        assert_eq!(out[0].n_neighbours, 1, "a frozen MRV is still an obstacle");
    }

    /// The world owns what neighbours hear: a byzantine MRV's beacon is its lie about the
    /// detection it was told, whatever its agent claims, and without cooperation no beacon is
    /// heard at all.
    #[test]
    fn the_world_plays_the_liars_and_mutes_beacons_without_cooperation() {
        let heard = |s: &Scenario, lie: Option<BeaconLie>, claim: u8| {
            let mut ic = InitialConditions::generate(s);
            ic.mrvs[1].lie = lie;
            let mut w = World::new(s, &ic);
            assert_eq!(w.liars().collect::<Vec<_>>(), lie.map(|l| (1, l)).into_iter().collect::<Vec<_>>());
            let mut out = vec![SensorSample::default(); 2];
            let mut cmds = vec![Command::default(); 2];
            cmds[1].beacon = claim;
            w.sense(&mut out);
            w.relay(1, &mut cmds[1]);
            let relayed = cmds[1].beacon;
            w.apply(&cmds);
            w.sense(&mut out);
            (relayed, out[0].neighbours[0].beacon)
        };
        let (mut s, _) = two_mrvs(30.0);
        // MRV 1 at 40 m: it sees the target within 100 m, not within 20 m.
        s.sensing.target_range = 100.0;
        assert_eq!(heard(&s, None, 1), (1, 1), "an honest claim is relayed");
        assert_eq!(heard(&s, None, 0), (0, 0));
        assert_eq!(heard(&s, Some(BeaconLie::AlwaysOn), 0), (1, 1));
        assert_eq!(heard(&s, Some(BeaconLie::BlindOn), 1), (0, 0), "it sees the target, so its lie is off");
        s.sensing.target_range = 20.0;
        assert_eq!(heard(&s, Some(BeaconLie::BlindOn), 0), (1, 1), "blind, its lie is on");
        s.control.cooperation = model::scenario::Cooperation::None;
        assert_eq!(heard(&s, None, 1), (1, 0), "no cooperation: nothing is heard");
        assert_eq!(heard(&s, Some(BeaconLie::AlwaysOn), 0), (1, 0));
    }

    #[test]
    fn fixes_arrive_every_fix_every_ticks_and_gate_on_target_range() {
        let (mut s, _) = two_mrvs(30.0);
        s.measurement = Measurement::Partial;
        s.fix_every = 3;
        s.sensing.target_range = 10.5;
        let ic = InitialConditions::generate(&s);
        let mut w = World::new(&s, &ic);
        let mut out = vec![SensorSample::default(); 2];
        let cmds = vec![Command::default(); 2];
        let mut seen = Vec::new();
        for _ in 0..7 {
            w.sense(&mut out);
            seen.push((out[0].has(sf::FIX), out[0].has(sf::FIX_RANGE), out[1].has(sf::FIX), out[1].has(sf::FIX_RANGE)));
            w.apply(&cmds);
        }
        let fix_ticks: Vec<usize> = seen.iter().enumerate().filter(|(_, f)| f.0).map(|(k, _)| k).collect();
        assert_eq!(fix_ticks, vec![3, 6]);
        assert!(seen[3].1, "MRV 0 at r = 10 sees the target");
        assert!(seen[3].2 && !seen[3].3, "MRV 1 at r = 40 gets a compass reading only");
    }

    #[test]
    fn parallel_sensing_writes_the_samples_and_the_accounting_of_sequential_sensing() {
        // 400 MRVs packed tightly: many neighbours, contacts and overlaps every tick.
        let mut s = Scenario::default();
        s.swarm.count = 400;
        s.swarm.position_sigma = 30.0;
        s.measurement = Measurement::Partial;
        let ic = InitialConditions::generate(&s);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().expect("pool");
        let (mut one, mut par) = (World::new(&s, &ic), World::new(&s, &ic));
        par.set_parallel_sensing(true);
        let mut cmds = vec![Command::default(); 400];
        for (i, c) in cmds.iter_mut().enumerate() {
            c.track_rates = [0.3 + 0.001 * i as f64, 0.2];
            c.beacon = (i % 3 == 0) as u8;
        }
        if let Some(c) = cmds.get_mut(7) {
            c.track_rates = [0.0; 2];
        }
        one.freeze(7);
        par.freeze(7);
        let (mut a, mut b) = (vec![SensorSample::default(); 400], vec![SensorSample::default(); 400]);
        for _ in 0..30 {
            one.sense(&mut a);
            pool.install(|| par.sense(&mut b));
            assert_eq!(a, b);
            assert_eq!(one.sees_target(), par.sees_target());
            assert_eq!(one.accounting(), par.accounting());
            one.apply(&cmds);
            par.apply(&cmds);
        }
        let acc = one.accounting();
        assert!(acc.collisions.contact_pair_ticks > 0 && !acc.collisions.overlap_pairs.is_empty(), "{acc:?}");
    }
}
