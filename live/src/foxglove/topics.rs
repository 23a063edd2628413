//! What a recorded frame looks like in Foxglove: the scene, one state message per MRV, the
//! run's counts and the fault log. Pure conversion from [`Frame`]s; the live stream and
//! `run.mcap` both come from here, so a live run and its export carry the same messages.

use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, LinePrimitive, Log, Point3, Pose, Quaternion, SceneEntity,
    SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector3, line_primitive, log,
};
use serde::Serialize;

use ipc::Mode;
/// The world's pose type (the scene's `Pose` is Foxglove's).
use model::Pose as TruePose;
use model::Scenario;
use world::RangeGate;

use outputs::analysis::time_text;
use recording::{Frame, HypothesisRecord, MrvFrame, mode_name};

/// The topics, by name (documented in docs/watching.md).
pub const SCENE: &str = "/scene";
pub const RUN: &str = "/run";
pub const LOG: &str = "/log";
/// `/mrv/I` for MRV `I`.
pub fn mrv_topic(i: usize) -> String {
    format!("/mrv/{i}")
}

/// Points on each circle and ellipse drawn (the ellipses are most of a scene's bytes).
const CIRCLE_POINTS: usize = 32;
/// The ghost's uncertainty ellipse: 2σ of the position block of `P`.
const ELLIPSE_SIGMAS: f64 = 2.0;

/// One MRV at one frame (`/mrv/I`, JSON).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MrvState {
    /// Simulated time (s), as the CSV files write it.
    pub t: f64,
    pub tick: u64,
    /// True pose (the same numbers as `txy`).
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub est_x: f64,
    pub est_y: f64,
    pub est_theta: f64,
    /// Estimate error `p̂ − p` (heading wrapped to (−π, π]) and its position norm.
    pub err_x: f64,
    pub err_y: f64,
    pub err_theta: f64,
    pub err_position: f64,
    /// `√P_xx`, `√P_yy`, `√P_θθ`.
    pub sigma_x: f64,
    pub sigma_y: f64,
    pub sigma_theta: f64,
    /// NEES `eᵀP⁻¹e` of the 3-state error (null when `P` is singular: truth mode, parked).
    pub nees: Option<f64>,
    /// NIS of this tick's update (null when there was none) and its dimension.
    pub nis: Option<f64>,
    pub update_dim: u8,
    /// Commanded track rates `ω_r`, `ω_l` (rad/s).
    pub omega_r: f64,
    pub omega_l: f64,
    /// `ipc::Mode` as its number and its name (an agent's own declared mode by its name).
    pub mode: u8,
    pub mode_name: std::borrow::Cow<'static, str>,
    /// Its can-see beacon is on / it sees the target.
    pub beacon: bool,
    pub sees_target: bool,
    /// A fix arrived this tick.
    pub fix: bool,
    /// With messages (`comms`): the bytes this MRV sent this tick, in hex (absent: none), and
    /// how many messages it received.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub received: Option<u32>,
    /// The values its agent declared of its own, by name (null: none this tick); absent for an
    /// agent that declared none. A Foxglove plot panel plots `/mrv/3.values.hops`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub values: Option<std::collections::BTreeMap<String, Option<f64>>>,
}

/// The run at one frame (`/run`, JSON).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RunState {
    pub t: f64,
    pub tick: u64,
    /// MRVs inside the arrival radius now, and that have been inside at some recorded frame.
    pub arrived: usize,
    pub ever_arrived: usize,
    /// Pairs whose centres are closer than `2·r_b` (bodies touch) and `r_b` (overlap) now.
    pub contacts: usize,
    pub overlaps: usize,
    /// Smallest centre distance between two MRVs within `mrv_range` of each other now.
    pub min_separation: Option<f64>,
    /// MRVs per mode.
    pub sees_target: usize,
    pub follows_beacon: usize,
    pub blind: usize,
    pub searching: usize,
    pub stopped: usize,
    pub frozen: usize,
    pub parked: usize,
}

/// The JSON Schemas of the two JSON topics (`jsonschema` encoding in MCAP and on the wire).
pub fn mrv_state_schema() -> &'static str {
    r#"{"title":"mrv.State","type":"object","properties":{
"t":{"type":"number"},"tick":{"type":"integer"},
"x":{"type":"number"},"y":{"type":"number"},"theta":{"type":"number"},
"est_x":{"type":"number"},"est_y":{"type":"number"},"est_theta":{"type":"number"},
"err_x":{"type":"number"},"err_y":{"type":"number"},"err_theta":{"type":"number"},"err_position":{"type":"number"},
"sigma_x":{"type":"number"},"sigma_y":{"type":"number"},"sigma_theta":{"type":"number"},
"nees":{"type":["number","null"]},"nis":{"type":["number","null"]},"update_dim":{"type":"integer"},
"omega_r":{"type":"number"},"omega_l":{"type":"number"},
"mode":{"type":"integer"},"mode_name":{"type":"string"},
"beacon":{"type":"boolean"},"sees_target":{"type":"boolean"},"fix":{"type":"boolean"},
"message":{"type":"string"},"received":{"type":"integer"},
"values":{"type":"object","additionalProperties":{"type":["number","null"]}}}}"#
}

pub fn run_state_schema() -> &'static str {
    r#"{"title":"mrv.Run","type":"object","properties":{
"t":{"type":"number"},"tick":{"type":"integer"},
"arrived":{"type":"integer"},"ever_arrived":{"type":"integer"},
"contacts":{"type":"integer"},"overlaps":{"type":"integer"},"min_separation":{"type":["number","null"]},
"sees_target":{"type":"integer"},"follows_beacon":{"type":"integer"},"blind":{"type":"integer"},"searching":{"type":"integer"},
"stopped":{"type":"integer"},"frozen":{"type":"integer"},"parked":{"type":"integer"}}}"#
}

/// Everything one frame becomes.
pub struct FrameMessages {
    pub log_time: u64,
    pub scene: SceneUpdate,
    pub mrvs: Vec<MrvState>,
    pub run: RunState,
    pub logs: Vec<Log>,
}

/// The geometry a frame is drawn with, from the run's scenario.
#[derive(Debug, Clone, Copy)]
pub struct Geometry {
    pub body_radius: f64,
    pub target_range: f64,
    pub mrv_range: f64,
    pub arrive_radius: f64,
}

impl Geometry {
    /// How far apart a pair may be and still matter: sensing range, or touching bodies (as the
    /// world's own gate).
    fn pair_range(&self) -> f64 {
        self.mrv_range.max(2.0 * self.body_radius)
    }

    pub fn of(s: &Scenario) -> Self {
        Self {
            body_radius: s.vehicle.body_radius,
            target_range: s.sensing.target_range,
            mrv_range: s.sensing.mrv_range,
            arrive_radius: s.arrival.radius,
        }
    }
}

/// Turns frames into messages; keeps what spans frames (who has arrived).
pub struct FrameTopics {
    geometry: Geometry,
    parked: Vec<bool>,
    arrived_once: Vec<bool>,
    /// This frame's true positions, their grid, and the pairs within `pair_range` (each once):
    /// found once per frame for the run's counts and the beacon links alike.
    poses: Vec<TruePose>,
    gate: RangeGate,
    pairs: Vec<(usize, usize, f64)>,
    /// What the agents declared of their own: their values' names and their modes' names.
    declarations: recording::RunDeclarations,
}

impl FrameTopics {
    pub fn new(geometry: Geometry, parked: Vec<bool>) -> Self {
        let n = parked.len();
        Self {
            geometry,
            parked,
            arrived_once: vec![false; n],
            poses: Vec::with_capacity(n),
            gate: RangeGate::new(geometry.pair_range()),
            pairs: Vec::new(),
            declarations: recording::RunDeclarations::default(),
        }
    }

    /// The same, for a run whose agents declared values or modes of their own.
    pub fn with_declarations(mut self, d: recording::RunDeclarations) -> Self {
        self.declarations = d;
        self
    }

    pub fn mrv_count(&self) -> usize {
        self.parked.len()
    }

    /// Simulated time as the messages' timestamp (ns from 0).
    pub fn log_time(time: f64) -> u64 {
        (time.max(0.0) * 1e9).round() as u64
    }

    pub fn convert(&mut self, f: &Frame) -> FrameMessages {
        let log_time = Self::log_time(f.time);
        let mut mrvs: Vec<MrvState> = f.mrvs.iter().map(|m| mrv_state(f, m)).collect();
        for (i, s) in mrvs.iter_mut().enumerate() {
            if s.mode >= ipc::FIRST_DECLARED_MODE {
                s.mode_name = self.declarations.mode_name(i, s.mode).to_string().into();
            }
        }
        for row in f.telemetry.iter().flat_map(|t| &t.rows) {
            let Some(decl) = self.declarations.mrvs.get(row.mrv as usize).and_then(Option::as_ref) else { continue };
            if let Some(s) = mrvs.get_mut(row.mrv as usize) {
                s.values = Some(
                    decl.values
                        .iter()
                        .zip(&row.values)
                        .map(|(c, v)| (c.name.clone(), Some(*v).filter(|v| v.is_finite())))
                        .collect(),
                );
            }
        }
        if let Some(m) = &f.messages {
            mrvs.iter_mut().for_each(|s| s.received = Some(0));
            for s in &m.sent {
                if let Some(state) = mrvs.get_mut(s.mrv as usize) {
                    state.message = Some(s.bytes.iter().map(|b| format!("{b:02x}")).collect());
                }
            }
            for d in &m.delivered {
                if let Some(n) = mrvs.get_mut(d.to as usize).and_then(|s| s.received.as_mut()) {
                    *n += 1;
                }
            }
        }
        self.poses.clear();
        self.poses.extend(f.mrvs.iter().map(|m| TruePose::new(m.truth[0], m.truth[1], m.truth[2])));
        close_pairs(&mut self.gate, &self.poses, self.geometry.pair_range(), &mut self.pairs);
        let run = self.run_state(f);
        let scene = self.scene(f, log_time);
        let logs = f
            .faults
            .iter()
            .map(|e| Log {
                timestamp: Some(timestamp(log_time)),
                level: log::Level::Warning as i32,
                message: format!("tick {}: agent {}: {}", e.tick, e.agent, e.fault),
                name: "world".into(),
                file: String::new(),
                line: 0,
            })
            .collect();
        FrameMessages { log_time, scene, mrvs, run, logs }
    }

    fn run_state(&mut self, f: &Frame) -> RunState {
        let g = self.geometry;
        let r2 = g.arrive_radius * g.arrive_radius;
        let mut s = RunState {
            t: time_text(f.time),
            tick: f.tick,
            arrived: 0,
            ever_arrived: 0,
            contacts: 0,
            overlaps: 0,
            min_separation: None,
            sees_target: 0,
            follows_beacon: 0,
            blind: 0,
            searching: 0,
            stopped: 0,
            frozen: 0,
            parked: 0,
        };
        for (i, m) in f.mrvs.iter().enumerate() {
            // The same rule as the world's accounting: parked MRVs never count.
            let [x, y, _] = m.truth;
            if !self.parked[i] && x * x + y * y < r2 {
                s.arrived += 1;
                self.arrived_once[i] = true;
            }
            match Mode::from_u8(m.mode) {
                Some(Mode::SeesTarget) => s.sees_target += 1,
                Some(Mode::FollowsBeacon) => s.follows_beacon += 1,
                Some(Mode::Blind) => s.blind += 1,
                Some(Mode::Searching) => s.searching += 1,
                Some(Mode::Stopped) => s.stopped += 1,
                Some(Mode::Frozen) => s.frozen += 1,
                Some(Mode::Parked) => s.parked += 1,
                _ => {}
            }
        }
        s.ever_arrived = self.arrived_once.iter().filter(|&&a| a).count();
        let (contact, overlap) = (2.0 * g.body_radius, g.body_radius);
        s.contacts = self.pairs.iter().filter(|p| p.2 < contact).count();
        s.overlaps = self.pairs.iter().filter(|p| p.2 < overlap).count();
        s.min_separation = self.pairs.iter().map(|p| p.2).filter(|&d| d < g.mrv_range).reduce(f64::min);
        s
    }

    fn scene(&mut self, f: &Frame, log_time: u64) -> SceneUpdate {
        let g = self.geometry;
        let stamp = Some(timestamp(log_time));
        let mut entities = Vec::with_capacity(f.mrvs.len() + 2);
        entities.push(SceneEntity {
            timestamp: stamp,
            frame_id: "world".into(),
            id: "target".into(),
            cylinders: vec![CylinderPrimitive {
                pose: Some(pose(0.0, 0.0, 0.0)),
                size: Some(Vector3 { x: 2.0 * g.body_radius, y: 2.0 * g.body_radius, z: 0.2 }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: Some(rgba(0.85, 0.1, 0.1, 1.0)),
            }],
            lines: vec![
                circle(0.0, 0.0, g.target_range, rgba(0.85, 0.1, 0.1, 0.5), 0.3),
                circle(0.0, 0.0, g.arrive_radius, rgba(0.1, 0.6, 0.1, 0.8), 0.3),
            ],
            ..Default::default()
        });
        // A Gaussian sum's hypotheses, recorded MRV by MRV in id order.
        let mut rest: &[HypothesisRecord] = &f.hypotheses;
        for (i, m) in f.mrvs.iter().enumerate() {
            let n = rest.iter().take_while(|h| h.mrv as usize == i).count();
            let (mine, after) = rest.split_at(n);
            rest = after;
            entities.push(self.mrv_entity(i, m, mine, stamp));
        }
        entities.push(SceneEntity {
            timestamp: stamp,
            frame_id: "world".into(),
            id: "beacon_links".into(),
            lines: vec![self.beacon_links(f)],
            ..Default::default()
        });
        if let Some(m) = &f.messages {
            entities.push(SceneEntity {
                timestamp: stamp,
                frame_id: "world".into(),
                id: "message_links".into(),
                lines: vec![message_links(f, m)],
                ..Default::default()
            });
        }
        SceneUpdate { deletions: Vec::new(), entities }
    }

    fn mrv_entity(
        &self,
        i: usize,
        m: &MrvFrame,
        hypotheses: &[HypothesisRecord],
        stamp: Option<Timestamp>,
    ) -> SceneEntity {
        let rb = self.geometry.body_radius;
        let mode = Mode::from_u8(m.mode);
        let c = mode_color(mode);
        let [x, y, th] = m.truth;
        let body = Vector3 { x: 2.0 * rb, y: 1.4 * rb, z: 0.5 * rb };
        let mut e = SceneEntity {
            timestamp: stamp,
            frame_id: "world".into(),
            id: format!("mrv/{i}"),
            cubes: vec![CubePrimitive { pose: Some(pose(x, y, th)), size: Some(body), color: Some(c) }],
            arrows: vec![ArrowPrimitive {
                pose: Some(pose(x, y, th)),
                shaft_length: 1.5 * rb,
                shaft_diameter: 0.25 * rb,
                head_length: 0.8 * rb,
                head_diameter: 0.6 * rb,
                color: Some(c),
            }],
            texts: vec![TextPrimitive {
                pose: Some(pose(x, y + 1.8 * rb, 0.0)),
                billboard: true,
                font_size: 12.0,
                scale_invariant: true,
                color: Some(rgba(0.1, 0.1, 0.1, 1.0)),
                text: i.to_string(),
            }],
            ..Default::default()
        };
        let has_estimate = !matches!(mode, Some(Mode::Parked));
        if has_estimate {
            let [ex, ey, eth] = m.estimate;
            let ghost = Color { a: 0.35, ..c };
            e.cubes.push(CubePrimitive { pose: Some(pose(ex, ey, eth)), size: Some(body), color: Some(ghost) });
            let [pxx, pxy, _, pyy, _, _] = m.covariance.map(f64::from);
            if pxx > 0.0 || pyy > 0.0 {
                e.lines.push(ellipse(ex, ey, pxx, pxy, pyy, ghost));
            }
        }
        // Each bearing hypothesis (`estimator.kind = "gsf"`) as an orange sphere, as opaque as
        // it is heavy (the viewer's ghosts).
        for h in hypotheses {
            let d = 1.6 * rb;
            e.spheres.push(SpherePrimitive {
                pose: Some(pose(f64::from(h.x), f64::from(h.y), 0.0)),
                size: Some(Vector3 { x: d, y: d, z: d }),
                color: Some(rgba(0.9, 0.38, 0.0, 0.15 + 0.85 * f64::from(h.weight).clamp(0.0, 1.0))),
            });
        }
        e
    }

    /// A line from each MRV that follows beacons to every beaconing MRV it can hear.
    fn beacon_links(&self, f: &Frame) -> LinePrimitive {
        let mut line = LinePrimitive {
            r#type: line_primitive::Type::LineList as i32,
            pose: Some(pose(0.0, 0.0, 0.0)),
            thickness: 0.2,
            scale_invariant: false,
            color: Some(rgba(0.2, 0.4, 0.9, 0.5)),
            ..Default::default()
        };
        let follows = |m: &MrvFrame| m.mode == Mode::FollowsBeacon as u8;
        for &(i, j, d) in &self.pairs {
            if d >= self.geometry.mrv_range {
                continue;
            }
            let (a, b) = (&f.mrvs[i], &f.mrvs[j]);
            if (follows(a) && b.beacon != 0) || (follows(b) && a.beacon != 0) {
                line.points.push(point(a.truth[0], a.truth[1]));
                line.points.push(point(b.truth[0], b.truth[1]));
            }
        }
        line
    }
}

/// A green line from the sender to the receiver of each message delivered this tick.
fn message_links(f: &Frame, m: &recording::FrameMessages) -> LinePrimitive {
    let mut line = LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: Some(pose(0.0, 0.0, 0.0)),
        thickness: 0.15,
        scale_invariant: false,
        color: Some(rgba(0.1, 0.59, 0.25, 0.6)),
        ..Default::default()
    };
    for d in &m.delivered {
        if let (Some(a), Some(b)) = (f.mrvs.get(d.from as usize), f.mrvs.get(d.to as usize)) {
            line.points.push(point(a.truth[0], a.truth[1]));
            line.points.push(point(b.truth[0], b.truth[1]));
        }
    }
    line
}

fn mrv_state(f: &Frame, m: &MrvFrame) -> MrvState {
    let [x, y, theta] = m.truth;
    let [ex, ey, eth] = m.estimate;
    let parked = m.mode == Mode::Parked as u8;
    let (dx, dy, dth) = if parked { (0.0, 0.0, 0.0) } else { (ex - x, ey - y, model::wrap_angle(eth - theta)) };
    let c = m.covariance.map(f64::from);
    MrvState {
        t: time_text(f.time),
        tick: f.tick,
        x,
        y,
        theta,
        est_x: ex,
        est_y: ey,
        est_theta: eth,
        err_x: dx,
        err_y: dy,
        err_theta: dth,
        err_position: dx.hypot(dy),
        sigma_x: c[0].max(0.0).sqrt(),
        sigma_y: c[3].max(0.0).sqrt(),
        sigma_theta: c[5].max(0.0).sqrt(),
        nees: if parked { None } else { nees([dx, dy, dth], c) },
        nis: (m.update_dim > 0).then_some(f64::from(m.nis)),
        update_dim: m.update_dim,
        omega_r: f64::from(m.track_rates[0]),
        omega_l: f64::from(m.track_rates[1]),
        mode: m.mode,
        mode_name: mode_name(m.mode).into(),
        beacon: m.beacon != 0,
        sees_target: m.sees_target != 0,
        fix: m.fix_flags & 1 != 0,
        message: None,
        received: None,
        values: None,
    }
}

/// NEES `eᵀP⁻¹e` with `P` from its upper triangle `xx, xy, xθ, yy, yθ, θθ`; `None` when `P` is
/// not positive definite (truth mode carries a zero `P`).
pub fn nees(e: [f64; 3], p: [f64; 6]) -> Option<f64> {
    let m = nalgebra::Matrix3::new(p[0], p[1], p[2], p[1], p[3], p[4], p[2], p[4], p[5]);
    let chol = m.cholesky()?;
    let v = nalgebra::Vector3::from(e);
    Some(v.dot(&chol.solve(&v)))
}

/// A colour per mode.
fn mode_color(mode: Option<Mode>) -> Color {
    let [r, g, b, a] = recording::mode_rgba(mode.map_or(u8::MAX, |m| m as u8));
    rgba(r, g, b, a)
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

/// A message timestamp from nanoseconds of simulated time.
pub fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn point(x: f64, y: f64) -> Point3 {
    Point3 { x, y, z: 0.0 }
}

/// A planar pose: position and a yaw quaternion.
fn pose(x: f64, y: f64, yaw: f64) -> Pose {
    let (s, c) = (0.5 * yaw).sin_cos();
    Pose { position: Some(Vector3 { x, y, z: 0.0 }), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: s, w: c }) }
}

fn circle(cx: f64, cy: f64, r: f64, color: Color, thickness: f64) -> LinePrimitive {
    let points = (0..CIRCLE_POINTS)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / CIRCLE_POINTS as f64;
            point(cx + r * a.cos(), cy + r * a.sin())
        })
        .collect();
    LinePrimitive {
        r#type: line_primitive::Type::LineLoop as i32,
        pose: Some(pose(0.0, 0.0, 0.0)),
        thickness,
        scale_invariant: false,
        points,
        color: Some(color),
        ..Default::default()
    }
}

/// The 2σ ellipse of the position covariance `[[xx, xy], [xy, yy]]` around `(cx, cy)`.
fn ellipse(cx: f64, cy: f64, xx: f64, xy: f64, yy: f64, color: Color) -> LinePrimitive {
    // Eigen-decomposition of a symmetric 2×2 in closed form.
    let mean = 0.5 * (xx + yy);
    let d = (0.25 * (xx - yy).powi(2) + xy * xy).sqrt();
    let (l1, l2) = ((mean + d).max(0.0), (mean - d).max(0.0));
    let angle = 0.5 * (2.0 * xy).atan2(xx - yy);
    let (a, b) = (ELLIPSE_SIGMAS * l1.sqrt(), ELLIPSE_SIGMAS * l2.sqrt());
    let (s, c) = angle.sin_cos();
    let points = (0..CIRCLE_POINTS)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / CIRCLE_POINTS as f64;
            let (u, v) = (a * t.cos(), b * t.sin());
            point(cx + c * u - s * v, cy + s * u + c * v)
        })
        .collect();
    LinePrimitive {
        r#type: line_primitive::Type::LineLoop as i32,
        pose: Some(pose(0.0, 0.0, 0.0)),
        thickness: 0.15,
        scale_invariant: false,
        points,
        color: Some(color),
        ..Default::default()
    }
}

/// Every pair `(i, j)`, `i < j`, of `poses` closer than `range` (the gate's cell), with its
/// distance: the world's own range gate, so distances are computed as the world computes them.
fn close_pairs(gate: &mut RangeGate, poses: &[TruePose], range: f64, out: &mut Vec<(usize, usize, f64)>) {
    out.clear();
    gate.rebuild(poses);
    for i in 0..poses.len() {
        gate.for_each_within(poses, i, range, |j, _, _, d| {
            if j as usize > i {
                out.push((i, j as usize, d));
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_mrvs_hypotheses_are_spheres_of_its_own_entity() {
        let mut topics = FrameTopics::new(Geometry::of(&Scenario::default()), vec![false; 3]);
        let h = |mrv, weight| HypothesisRecord { mrv, x: 1.0, y: 2.0, weight };
        let f = Frame {
            mrvs: vec![MrvFrame::default(); 3],
            hypotheses: vec![h(0, 1.0), h(2, 0.75), h(2, 0.25)],
            ..Frame::default()
        };
        let scene = topics.convert(&f).scene;
        let spheres = |id: &str| scene.entities.iter().find(|e| e.id == id).map(|e| e.spheres.clone()).expect(id);
        assert_eq!((spheres("mrv/0").len(), spheres("mrv/1").len(), spheres("mrv/2").len()), (1, 0, 2));
        let alpha = |s: &SpherePrimitive| s.color.as_ref().map(|c| c.a).unwrap_or(0.0);
        assert!(alpha(&spheres("mrv/2")[0]) > alpha(&spheres("mrv/2")[1]));
    }

    #[test]
    fn messages_are_links_from_sender_to_receiver_and_each_mrvs_bytes() {
        use recording::{DeliveredMessage, FrameMessages, SentMessage};
        let mut topics = FrameTopics::new(Geometry::of(&Scenario::default()), vec![false; 3]);
        let mut f = Frame { mrvs: vec![MrvFrame::default(); 3], ..Frame::default() };
        f.mrvs[2].truth = [5.0, 6.0, 0.0];
        let d = |from, to| DeliveredMessage { from, to, sent_tick: 0, bytes: vec![1] };
        f.messages = Some(Box::new(FrameMessages {
            sent: vec![SentMessage { mrv: 1, bytes: vec![0xab, 0x01] }],
            delivered: vec![d(2, 0), d(2, 1), d(1, 0)],
        }));
        let out = topics.convert(&f);
        let links = out.scene.entities.iter().find(|e| e.id == "message_links").expect("message_links");
        assert_eq!(links.lines[0].points.len(), 6, "two points per delivery");
        assert_eq!(links.lines[0].points[0].x, 5.0, "from the sender");
        assert_eq!(out.mrvs[1].message.as_deref(), Some("ab01"));
        assert_eq!((out.mrvs[0].received, out.mrvs[1].received, out.mrvs[2].received), (Some(2), Some(1), Some(0)));
        // Without messages the topics are what they were.
        f.messages = None;
        let out = topics.convert(&f);
        assert!(out.scene.entities.iter().all(|e| e.id != "message_links"));
        assert!(!serde_json::to_string(&out.mrvs[1]).expect("json").contains("message"));
    }

    #[test]
    fn nees_of_a_diagonal_covariance_is_the_sum_of_squared_sigmas() {
        let n = nees([1.0, -2.0, 0.1], [4.0, 0.0, 0.0, 1.0, 0.0, 0.01]).expect("pd");
        assert!((n - (0.25 + 4.0 + 1.0)).abs() < 1e-12, "{n}");
        assert!(nees([1.0, 0.0, 0.0], [0.0; 6]).is_none(), "truth mode has no NEES");
    }

    #[test]
    fn close_pairs_are_the_brute_force_pairs() {
        let mut rng = 12345u64;
        let mut next = || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64 * 200.0 - 100.0
        };
        let points: Vec<TruePose> = (0..300).map(|_| TruePose::new(next(), next(), 0.0)).collect();
        for range in [5.0, 17.5, 75.0] {
            let mut got = Vec::new();
            close_pairs(&mut RangeGate::new(range), &points, range, &mut got);
            got.sort_by_key(|a| (a.0, a.1));
            let mut want = Vec::new();
            for i in 0..points.len() {
                for j in i + 1..points.len() {
                    let (dx, dy) = (points[j].x - points[i].x, points[j].y - points[i].y);
                    let d = (dx * dx + dy * dy).sqrt();
                    if d < range {
                        want.push((i, j, d));
                    }
                }
            }
            assert_eq!(got, want, "range {range}");
        }
    }

    #[test]
    fn the_ellipse_of_an_isotropic_covariance_is_a_circle_of_two_sigma() {
        let l = ellipse(3.0, 4.0, 9.0, 0.0, 9.0, rgba(0.0, 0.0, 0.0, 1.0));
        for p in &l.points {
            let r = (p.x - 3.0).hypot(p.y - 4.0);
            assert!((r - 6.0).abs() < 1e-9, "{r}");
        }
    }
}
