//! A run's frames as ROS 2 messages: the one conversion behind `--ros2` (live, over rmw_zenoh)
//! and `swarm export --mcap --profile ros2` (a rosbag2 MCAP), so both carry the same topics
//! with the same bytes.

use anyhow::Result;

use ros2::cdr::CdrWriter;
use ros2::graph::Qos;
use ros2::msgs::{
    Clock, Color, Dimension, Float64MultiArray, Header, Marker, MarkerArray, Message, Pose, PoseStamped,
    PoseWithCovarianceStamped, StringMsg, TfMessage, Time, TransformStamped, Vector3,
};
use ros2::types::{self, TypeInfo};

use recording::{self, Frame};

/// The fixed frame every pose is in.
pub const WORLD_FRAME: &str = "map";

/// One topic: its name, type and the QoS it is offered with.
#[derive(Debug, Clone)]
pub struct TopicSpec {
    pub name: String,
    pub ty: TypeInfo,
    pub qos: Qos,
}

/// What each topic index is.
#[derive(Debug, Clone, Copy)]
enum Role {
    Clock,
    Tf,
    Markers,
    Pose(usize),
    Estimate(usize),
    Mode(usize),
    /// The values MRV `i`'s agent declared of its own, as a `Float64MultiArray` whose one
    /// dimension's label names them (`hops,following,nearest`).
    Values(usize),
}

/// The topics of one run and the conversion of its frames.
pub struct Ros2Topics {
    topics: Vec<TopicSpec>,
    roles: Vec<Role>,
    /// The MRVs with topics (parked ones have none).
    live: Vec<usize>,
    body_radius: f64,
    buf: Vec<u8>,
    /// What the agents declared of their own: the names of their modes on `mode` topics.
    declarations: recording::RunDeclarations,
    /// Per MRV, the label of its `values` topic's one dimension (the declared names, joined once).
    value_labels: Vec<String>,
    /// Per MRV, its row in the frame's telemetry (`usize::MAX`: none), rebuilt each frame so
    /// that N declaring MRVs cost N steps, not N².
    row_of: Vec<usize>,
}

fn spec(name: String, ty: TypeInfo, qos: Qos) -> TopicSpec {
    TopicSpec { name, ty, qos }
}

/// The frame of MRV `i` in `/tf`.
pub fn mrv_frame(i: usize) -> String {
    format!("mrv_{i}")
}

impl Ros2Topics {
    pub fn new(header: &recording::Header, body_radius: f64) -> Self {
        let live: Vec<usize> =
            (0..header.mrvs as usize).filter(|&i| !header.parked.get(i).copied().unwrap_or(false)).collect();
        let mut topics = vec![
            spec("/clock".into(), types::CLOCK, Qos::reliable(10)),
            // tf2's broadcaster offers depth 100.
            spec("/tf".into(), types::TF_MESSAGE, Qos::reliable(100)),
            spec("/swarm/markers".into(), types::MARKER_ARRAY, Qos::reliable(10)),
        ];
        let mut roles = vec![Role::Clock, Role::Tf, Role::Markers];
        for &i in &live {
            topics.push(spec(format!("/mrv_{i}/pose"), types::POSE_STAMPED, Qos::reliable(10)));
            roles.push(Role::Pose(i));
            topics.push(spec(format!("/mrv_{i}/estimate"), types::POSE_WITH_COVARIANCE_STAMPED, Qos::reliable(10)));
            roles.push(Role::Estimate(i));
            topics.push(spec(format!("/mrv_{i}/mode"), types::STRING, Qos::reliable(10)));
            roles.push(Role::Mode(i));
        }
        Self {
            topics,
            roles,
            live,
            body_radius,
            buf: Vec::new(),
            declarations: recording::RunDeclarations::default(),
            value_labels: Vec::new(),
            row_of: Vec::new(),
        }
    }

    /// The same, for a run whose agents declared values or modes of their own: their modes
    /// named on `mode` topics, and a `/mrv_i/values` topic for each MRV that declared values.
    pub fn with_declarations(mut self, d: recording::RunDeclarations) -> Self {
        for &i in &self.live {
            if d.mrvs.get(i).and_then(Option::as_ref).is_some_and(|d| !d.values.is_empty()) {
                self.topics.push(spec(format!("/mrv_{i}/values"), types::FLOAT64_MULTI_ARRAY, Qos::reliable(10)));
                self.roles.push(Role::Values(i));
            }
        }
        self.value_labels = d
            .mrvs
            .iter()
            .map(|m| {
                m.as_ref().map_or_else(String::new, |m| {
                    m.values.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(",")
                })
            })
            .collect();
        self.declarations = d;
        self
    }

    pub fn topics(&self) -> &[TopicSpec] {
        &self.topics
    }

    fn encode<M: Message>(&mut self, m: &M) -> &[u8] {
        let mut w = CdrWriter::with_buffer(std::mem::take(&mut self.buf));
        m.write(&mut w);
        self.buf = w.finish();
        &self.buf
    }

    /// Calls `out(topic index, CDR payload)` for every message of frame `f`, in topic order.
    pub fn frame(&mut self, f: &Frame, mut out: impl FnMut(usize, &[u8]) -> Result<()>) -> Result<()> {
        let stamp = Time::from_seconds(f.time);
        let header = || Header { stamp, frame_id: WORLD_FRAME.into() };
        self.row_of.clear();
        self.row_of.resize(self.value_labels.len(), usize::MAX);
        for (k, r) in f.telemetry.iter().flat_map(|t| t.rows.iter()).enumerate() {
            if let Some(slot) = self.row_of.get_mut(r.mrv as usize) {
                *slot = k;
            }
        }
        for k in 0..self.roles.len() {
            let bytes: &[u8] = match self.roles[k] {
                Role::Clock => self.encode(&Clock { clock: stamp }),
                Role::Tf => {
                    let transforms = self
                        .live
                        .iter()
                        .filter_map(|&i| f.mrvs.get(i).map(|m| (i, m)))
                        .map(|(i, m)| TransformStamped {
                            header: header(),
                            child_frame_id: mrv_frame(i),
                            translation: Vector3 { x: m.truth[0], y: m.truth[1], z: 0.0 },
                            rotation: ros2::msgs::Quaternion::yaw(m.truth[2]),
                        })
                        .collect();
                    self.encode(&TfMessage { transforms })
                }
                Role::Markers => {
                    let r = self.body_radius;
                    let markers = self
                        .live
                        .iter()
                        .filter_map(|&i| f.mrvs.get(i).map(|m| (i, m)))
                        .map(|(i, m)| {
                            let [cr, cg, cb, ca] = recording::mode_rgba(m.mode);
                            Marker {
                                header: header(),
                                ns: "mrvs".into(),
                                id: i as i32,
                                kind: Marker::CYLINDER,
                                action: Marker::ADD,
                                pose: Pose::planar(m.truth[0], m.truth[1], m.truth[2]),
                                scale: Vector3 { x: 2.0 * r, y: 2.0 * r, z: 0.2 * r.max(0.1) },
                                color: Color { r: cr as f32, g: cg as f32, b: cb as f32, a: ca as f32 },
                                lifetime: Time::default(),
                                frame_locked: false,
                                text: String::new(),
                            }
                        })
                        .collect();
                    self.encode(&MarkerArray { markers })
                }
                Role::Pose(i) => {
                    let Some(m) = f.mrvs.get(i) else { continue };
                    let p = PoseStamped { header: header(), pose: Pose::planar(m.truth[0], m.truth[1], m.truth[2]) };
                    self.encode(&p)
                }
                Role::Estimate(i) => {
                    let Some(m) = f.mrvs.get(i) else { continue };
                    let c = m.covariance.map(f64::from);
                    let p = PoseWithCovarianceStamped {
                        header: header(),
                        pose: Pose::planar(m.estimate[0], m.estimate[1], m.estimate[2]),
                        covariance: PoseWithCovarianceStamped::planar_covariance(c),
                    };
                    self.encode(&p)
                }
                Role::Mode(i) => {
                    let Some(m) = f.mrvs.get(i) else { continue };
                    let data = self.declarations.mode_name(i, m.mode).to_string();
                    self.encode(&StringMsg { data })
                }
                Role::Values(i) => {
                    let Some(decl) = self.declarations.mrvs.get(i).and_then(Option::as_ref) else { continue };
                    let n = decl.values.len();
                    let label = self.value_labels[i].clone();
                    // A frozen MRV has no row: its values are missing (NaN), as in telemetry.csv.
                    let row = f.telemetry.as_ref().and_then(|t| t.rows.get(*self.row_of.get(i)?));
                    let data = row.map_or_else(|| vec![f64::NAN; n], |r| r.values.clone());
                    let dim = vec![Dimension { label, size: n as u32, stride: n as u32 }];
                    self.encode(&Float64MultiArray { dim, data_offset: 0, data })
                }
            };
            out(k, bytes)?;
        }
        Ok(())
    }
}
