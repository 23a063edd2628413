//! `--ros2-control A..B`: MRVs A..B steered by a ROS 2 node. Each is served here as an
//! ordinary agent of the run (its ports in the world's namespace, its hello, its answers), so
//! the world gives it the same deadlines, drops and faults as any agent process. Per tick it
//! publishes the MRV's sensor sample on `/mrv_I/sensors` and answers with the track rates of
//! the `geometry_msgs/msg/Twist` on `/mrv_I/cmd_vel` (Eq. 1 inverted); the MRV's own estimator
//! still runs, so its estimate, beacon and mode are the report's agent's.
//!
//! Lockstep: the answer to a tick is the first Twist that arrives after that tick's sensors
//! were published (a controller answers each `/mrv_I/sensors`, stamped with the `/clock` time
//! of its tick). A Twist with no tick waiting is dropped. A tick without a Twist at 4/5 of the
//! world's deadline is held here (the MRV keeps its last command, a `held` row with `late`),
//! so that the next Twist answers the next tick: left to the world, a controller late once
//! stood frozen while the world ran the frozen MRV's ticks without waiting (200-530 ticks for
//! one answer 1.2 s late). A second late tick in a row is not held: the world's deadline finds
//! the controller silent, as it does any agent. Real time: each tick is answered at once with
//! the newest Twist (rest until the first).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, anyhow};

use agents::Agent;
use ipc::clock::monotonic_ns;
use ipc::{AgentPorts, Command, Kind, Namespace, RunNames, SensorSample, sensor_flags as sf};
use model::{InitialConditions, Scenario, TrackRates, Vehicle, track_rates_of_twist};
use ros2::graph::Qos;
use ros2::msgs::{Dimension, Float64MultiArray, Twist};
use ros2::types;

use super::node::{Ros2Node, Ros2Publisher, Ros2Subscription};
use runtime::spec::RunSpec;

/// The fixed fields of `/mrv_I/sensors`, in order; the neighbours follow, five values each.
pub const SENSOR_FIELDS: &str =
    "time,tick,flags,odometry_right,odometry_left,fix_x,fix_y,fix_range,fix_heading,truth_x,truth_y,truth_heading";
/// The five values of each neighbour in `/mrv_I/sensors`.
pub const NEIGHBOUR_FIELDS: &str = "id,range,ahead,left,beacon";
const N_FIELDS: usize = 12;
/// Polling stops (short sleeps instead) after this long without traffic.
const IDLE: Duration = Duration::from_millis(20);

/// What the controlled MRVs saw, for the run's summary.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ControlReport {
    pub ids: Vec<u32>,
    /// Ticks answered with a ROS 2 Twist.
    pub answered: u64,
    /// Ticks whose sensors were superseded by the next tick's before a Twist came (the world
    /// dropped them at its deadline).
    pub unanswered: u64,
    /// Twists with no tick waiting (lockstep), dropped.
    pub dropped_twists: u64,
    /// Twists refused: not CDR of a Twist, or a value not finite.
    pub refused_twists: u64,
    /// Ticks held because no Twist came by 4/5 of the deadline (lockstep).
    pub held: u64,
    /// Samples without rmw_zenoh's attachment, dropped.
    pub unattached: u64,
}

/// The `/mrv_I/sensors` message of one sample: [`SENSOR_FIELDS`], then [`NEIGHBOUR_FIELDS`]
/// per neighbour; a value the sample does not carry (no fix this tick, no truth) is NaN.
pub fn sensors_message(s: &SensorSample) -> Float64MultiArray {
    let nb = s.neighbours();
    let has = |f: u32| s.has(f);
    let or_nan = |ok: bool, v: f64| if ok { v } else { f64::NAN };
    let fix = has(sf::FIX);
    let mut data = Vec::with_capacity(N_FIELDS + 5 * nb.len());
    data.extend([
        s.time,
        s.header.tick as f64,
        s.flags as f64,
        or_nan(has(sf::ODOMETRY), s.odometry[0]),
        or_nan(has(sf::ODOMETRY), s.odometry[1]),
        or_nan(fix && has(sf::FIX_POSITION), s.fix_position[0]),
        or_nan(fix && has(sf::FIX_POSITION), s.fix_position[1]),
        or_nan(fix && has(sf::FIX_RANGE), s.fix_range),
        or_nan(fix, s.fix_heading),
        or_nan(has(sf::TRUTH), s.truth[0]),
        or_nan(has(sf::TRUTH), s.truth[1]),
        or_nan(has(sf::TRUTH), s.truth[2]),
    ]);
    for o in nb {
        data.extend([o.id as f64, o.range, o.ahead, o.left, o.beacon as f64]);
    }
    Float64MultiArray {
        dim: vec![
            Dimension { label: SENSOR_FIELDS.into(), size: N_FIELDS as u32, stride: data.len() as u32 },
            Dimension { label: format!("neighbours:{NEIGHBOUR_FIELDS}"), size: nb.len() as u32, stride: 5 },
        ],
        data_offset: 0,
        data,
    }
}

/// One controlled MRV.
struct Controlled {
    id: u32,
    ports: AgentPorts,
    agent: Agent,
    sensors: Ros2Publisher,
    cmd_vel: Ros2Subscription,
    last_tick: Option<u64>,
    /// The command of the tick waiting for its Twist, whom its answer wakes, and since when
    /// (None for the world's blank sample to a frozen MRV: its ticks are not waited for, and
    /// a held answer would revive it with no Twist).
    pending: Option<(Command, u32, Option<Instant>)>,
    latest: Option<TrackRates>,
    /// The last tick was held: the next late one is left to the world's deadline.
    held_last: bool,
    stopped: bool,
}

/// How the controlled MRVs' ticks are answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Answering {
    /// Each tick by the first Twist after its sensors; a tick still without one when the
    /// world's `deadline` is 4/5 gone is held.
    Lockstep { deadline: Duration },
    /// Each tick at once with the newest Twist.
    Realtime,
}

impl Controlled {
    /// The MRV's hello, as its agent would say it.
    fn say_hello(&self, spec: &RunSpec) -> Result<()> {
        let mut hello = Command::default();
        hello.header.run_token = spec.run_token;
        hello.header.protocol = spec.protocol;
        hello.header.sender = self.id;
        hello.header.kind = Kind::Hello as u32;
        hello.header.sent_ns = monotonic_ns();
        hello.pid = std::process::id();
        hello.scenario_hash = spec.scenario_hash;
        self.ports.send(&hello).with_context(|| format!("MRV {}: hello", self.id))
    }

    /// The world's samples: each goes out on `/mrv_I/sensors`, and its tick waits for a Twist
    /// (lockstep) or is answered at once with the newest one (real time). True if any came.
    fn take_samples(&mut self, spec: &RunSpec, realtime: bool, report: &mut ControlReport) -> Result<bool> {
        let mut busy = false;
        while let Some(s) = self.ports.receive(|s| *s)? {
            busy = true;
            let h = &s.header;
            if h.run_token != spec.run_token || h.protocol != spec.protocol {
                continue;
            }
            if h.kind == Kind::Stop as u32 {
                self.stopped = true;
                break;
            }
            if h.kind != Kind::Sensors as u32 || self.last_tick.is_some_and(|t| h.tick <= t) {
                continue;
            }
            self.last_tick = Some(h.tick);
            let mut cmd = self.agent.tick(&s);
            cmd.header.run_token = spec.run_token;
            cmd.header.protocol = spec.protocol;
            cmd.received_ns = monotonic_ns();
            self.sensors.publish(&sensors_message(&s))?;
            if realtime {
                let w = self.latest.unwrap_or_else(TrackRates::zeros);
                cmd.track_rates = [w.x, w.y];
                cmd.header.sent_ns = monotonic_ns();
                self.ports.send_then_wake(&cmd, s.wake_after)?;
                report.answered += self.latest.is_some() as u64;
            } else if self.pending.replace((cmd, s.wake_after, (s.flags != 0).then(Instant::now))).is_some() {
                report.unanswered += 1;
            }
        }
        Ok(busy)
    }

    /// The controller's Twists on `/mrv_I/cmd_vel`: each a pair of track rates (Eq. 1
    /// inverted), the answer of the waiting tick in lockstep. True if any came.
    fn take_twists(&mut self, vehicle: &Vehicle, realtime: bool, report: &mut ControlReport) -> Result<bool> {
        let mut busy = false;
        while let Some((payload, _)) = self.cmd_vel.try_take() {
            busy = true;
            let t = match Twist::from_cdr(&payload) {
                Ok(t) if t.linear.x.is_finite() && t.angular.z.is_finite() => t,
                Ok(t) => {
                    if report.refused_twists == 0 {
                        tracing::warn!(
                            "ros2: /mrv_{}/cmd_vel: refused a Twist with linear.x = {}, angular.z = {} (expected finite values); the tick waits for another Twist until the deadline",
                            self.id,
                            t.linear.x,
                            t.angular.z
                        );
                    }
                    report.refused_twists += 1;
                    continue;
                }
                Err(e) => {
                    if report.refused_twists == 0 {
                        tracing::warn!("ros2: /mrv_{}/cmd_vel: refused a sample that is not a Twist: {e}", self.id);
                    }
                    report.refused_twists += 1;
                    continue;
                }
            };
            let w = track_rates_of_twist(t.linear.x, t.angular.z, vehicle);
            self.latest = Some(w);
            if realtime {
                continue;
            }
            if self.pending.is_some() {
                self.answer(Some(w))?;
                self.held_last = false;
                report.answered += 1;
            } else {
                report.dropped_twists += 1;
            }
        }
        Ok(busy)
    }

    /// Lockstep: a tick with no Twist `hold_after` its sensors is held (once in a row), so
    /// that the next Twist answers the next tick. True if it held one.
    fn hold_if_late(&mut self, hold_after: Duration, report: &mut ControlReport) -> Result<bool> {
        let late = self.pending.as_ref().and_then(|p| p.2).is_some_and(|t| t.elapsed() >= hold_after);
        if self.held_last || !late {
            return Ok(false);
        }
        if report.held == 0 {
            tracing::warn!(
                "ros2: /mrv_{}/cmd_vel: no Twist {:.0} ms after tick {}'s sensors; the tick is held (the MRV keeps its last command) and the next Twist answers the next tick",
                self.id,
                hold_after.as_secs_f64() * 1e3,
                self.last_tick.unwrap_or_default()
            );
        }
        self.answer(None)?;
        self.held_last = true;
        report.held += 1;
        Ok(true)
    }

    /// Answers the waiting tick with track rates `w`, or as held (`w` None: the world keeps
    /// the MRV's last command).
    fn answer(&mut self, w: Option<TrackRates>) -> Result<()> {
        if let Some((mut cmd, wake, _)) = self.pending.take() {
            match w {
                Some(w) => cmd.track_rates = [w.x, w.y],
                None => cmd.held = ipc::Held::Late as u8,
            }
            cmd.header.sent_ns = monotonic_ns();
            self.ports.send_then_wake(&cmd, wake)?;
        }
        Ok(())
    }
}

/// Serves MRVs `ids` of run `run` from `node` until the world stops them, or `stop` (a
/// signal) or `done` (the world is finished with them) is set.
pub fn serve_control(
    node: &Ros2Node,
    run: &str,
    ids: &[u32],
    scenario: &Scenario,
    answering: Answering,
    stop: &AtomicBool,
    done: &AtomicBool,
) -> Result<ControlReport> {
    let realtime = answering == Answering::Realtime;
    let hold_after = match answering {
        Answering::Lockstep { deadline } => deadline.mul_f64(0.8),
        Answering::Realtime => Duration::MAX,
    };
    let ns = Namespace::new(RunNames::new(run)?)?;
    let Some((ports, spec_bytes)) = crate::bridge::open_ports(&ns, ids, stop)? else {
        return Ok(ControlReport { ids: ids.to_vec(), ..Default::default() });
    };
    let spec = RunSpec::decode(&spec_bytes).map_err(|e| anyhow!("run spec: {e}"))?;
    let ic = InitialConditions::generate(scenario);
    let mut mrvs = Vec::with_capacity(ports.len());
    for (id, p) in ports {
        let start = ic.mrvs.get(id as usize).ok_or_else(|| anyhow!("--ros2-control: MRV {id} is not in the run"))?;
        mrvs.push(Controlled {
            id,
            ports: p,
            agent: Agent::new(scenario, id, start),
            sensors: node.publisher::<Float64MultiArray>(&format!("/mrv_{id}/sensors"), Qos::reliable(10), true)?,
            cmd_vel: node.subscription(&format!("/mrv_{id}/cmd_vel"), &types::TWIST, Qos::reliable(10))?,
            last_tick: None,
            pending: None,
            latest: None,
            held_last: false,
            stopped: false,
        });
    }
    for m in &mrvs {
        m.say_hello(&spec)?;
    }
    let mut report = ControlReport { ids: ids.to_vec(), ..Default::default() };
    let vehicle = scenario.vehicle;
    let mut idle = Instant::now();
    while !stop.load(Ordering::Relaxed) && !done.load(Ordering::Relaxed) && mrvs.iter().any(|m| !m.stopped) {
        let mut busy = false;
        for m in mrvs.iter_mut().filter(|m| !m.stopped) {
            busy |= m.take_samples(&spec, realtime, &mut report)?;
            busy |= m.take_twists(&vehicle, realtime, &mut report)?;
            busy |= m.hold_if_late(hold_after, &mut report)?;
        }
        if busy {
            idle = Instant::now();
        }
        if idle.elapsed() > IDLE {
            std::thread::sleep(Duration::from_micros(200));
        } else {
            std::thread::yield_now();
        }
    }
    report.unattached = mrvs.iter().map(|m| m.cmd_vel.unattached).sum();
    Ok(report)
}
