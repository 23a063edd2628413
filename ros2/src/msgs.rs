//! The messages on the swarm's topics, field for field as ROS 2 Jazzy defines them (the
//! definitions are in [`crate::types`]). Each writes itself as CDR; [`Twist`] (what a ROS 2
//! controller sends) and the ones a test reads back also read.

use crate::cdr::{CdrError, CdrReader, CdrWriter};
use crate::types::{self, TypeInfo};

/// A message with a ROS 2 type.
pub trait Message {
    const TYPE: TypeInfo;
    fn write(&self, w: &mut CdrWriter);

    /// The whole payload: encapsulation header and body.
    fn to_cdr(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.write(&mut w);
        w.finish()
    }
}

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// Simulated seconds as ROS time (rounded to the nanosecond; negative times clamp to 0).
    pub fn from_seconds(t: f64) -> Self {
        let ns = (t.max(0.0) * 1e9).round() as u64;
        Self { sec: (ns / 1_000_000_000) as i32, nanosec: (ns % 1_000_000_000) as u32 }
    }
    pub fn nanoseconds(&self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }
    fn write(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
    fn read(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self { sec: r.i32()?, nanosec: r.u32()? })
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }
    fn read(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self { stamp: Time::read(r)?, frame_id: r.string()? })
    }
}

/// `geometry_msgs/Point` and `geometry_msgs/Vector3` (the same three `float64`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vector3 {
    fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
    }
    fn read(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self { x: r.f64()?, y: r.f64()?, z: r.f64()? })
    }
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    /// A rotation by `theta` about `z`: a planar MRV's heading.
    pub fn yaw(theta: f64) -> Self {
        let (s, c) = (0.5 * theta).sin_cos();
        Self { x: 0.0, y: 0.0, z: s, w: c }
    }
    /// The heading back, in (−π, π].
    pub fn to_yaw(&self) -> f64 {
        2.0 * self.z.atan2(self.w)
    }
    fn write(&self, w: &mut CdrWriter) {
        w.f64(self.x);
        w.f64(self.y);
        w.f64(self.z);
        w.f64(self.w);
    }
    fn read(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self { x: r.f64()?, y: r.f64()?, z: r.f64()?, w: r.f64()? })
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

impl Pose {
    /// A planar pose `(x, y, θ)` at height 0.
    pub fn planar(x: f64, y: f64, theta: f64) -> Self {
        Self { position: Vector3 { x, y, z: 0.0 }, orientation: Quaternion::yaw(theta) }
    }
    fn write(&self, w: &mut CdrWriter) {
        self.position.write(w);
        self.orientation.write(w);
    }
    fn read(r: &mut CdrReader) -> Result<Self, CdrError> {
        Ok(Self { position: Vector3::read(r)?, orientation: Quaternion::read(r)? })
    }
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

impl Message for PoseStamped {
    const TYPE: TypeInfo = types::POSE_STAMPED;
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }
}

impl PoseStamped {
    pub fn from_cdr(b: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(b)?;
        Ok(Self { header: Header::read(&mut r)?, pose: Pose::read(&mut r)? })
    }
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`: the row-major 6×6 covariance of
/// `(x, y, z, roll, pitch, yaw)`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseWithCovarianceStamped {
    pub header: Header,
    pub pose: Pose,
    pub covariance: [f64; 36],
}

impl PoseWithCovarianceStamped {
    /// The covariance of a planar estimate, from the upper triangle `xx, xy, xθ, yy, yθ, θθ`:
    /// `θ` is the yaw (index 5); `z`, roll and pitch are not estimated and stay 0.
    pub fn planar_covariance(p: [f64; 6]) -> [f64; 36] {
        let [xx, xy, xt, yy, yt, tt] = p;
        let mut c = [0.0; 36];
        let mut set = |i: usize, j: usize, v: f64| {
            c[i * 6 + j] = v;
            c[j * 6 + i] = v;
        };
        set(0, 0, xx);
        set(0, 1, xy);
        set(0, 5, xt);
        set(1, 1, yy);
        set(1, 5, yt);
        set(5, 5, tt);
        c
    }
    pub fn from_cdr(b: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(b)?;
        let header = Header::read(&mut r)?;
        let pose = Pose::read(&mut r)?;
        let mut covariance = [0.0; 36];
        for c in &mut covariance {
            *c = r.f64()?;
        }
        Ok(Self { header, pose, covariance })
    }
}

impl Message for PoseWithCovarianceStamped {
    const TYPE: TypeInfo = types::POSE_WITH_COVARIANCE_STAMPED;
    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
        for c in self.covariance {
            w.f64(c);
        }
    }
}

/// `std_msgs/msg/String`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StringMsg {
    pub data: String,
}

impl Message for StringMsg {
    const TYPE: TypeInfo = types::STRING;
    fn write(&self, w: &mut CdrWriter) {
        w.string(&self.data);
    }
}

impl StringMsg {
    pub fn from_cdr(b: &[u8]) -> Result<Self, CdrError> {
        Ok(Self { data: CdrReader::new(b)?.string()? })
    }
}

/// `geometry_msgs/TransformStamped`: the pose of `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, PartialEq)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl Message for TfMessage {
    const TYPE: TypeInfo = types::TF_MESSAGE;
    fn write(&self, w: &mut CdrWriter) {
        w.len(self.transforms.len());
        for t in &self.transforms {
            t.header.write(w);
            w.string(&t.child_frame_id);
            t.translation.write(w);
            t.rotation.write(w);
        }
    }
}

/// `std_msgs/ColorRGBA`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Color {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

/// `visualization_msgs/Marker`, the fields a swarm view uses; the rest are written empty
/// (no points, colours, texture, UV coordinates, text or mesh).
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    /// `ARROW` 0, `CUBE` 1, `SPHERE` 2, `CYLINDER` 3, …
    pub kind: i32,
    /// `ADD` 0, `DELETE` 2, `DELETEALL` 3.
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: Color,
    /// Seconds until the viewer drops it (0: never).
    pub lifetime: Time,
    pub frame_locked: bool,
    pub text: String,
}

impl Marker {
    pub const ARROW: i32 = 0;
    pub const CYLINDER: i32 = 3;
    pub const ADD: i32 = 0;

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.string(&self.ns);
        w.i32(self.id);
        w.i32(self.kind);
        w.i32(self.action);
        self.pose.write(w);
        self.scale.write(w);
        for c in [self.color.r, self.color.g, self.color.b, self.color.a] {
            w.f32(c);
        }
        self.lifetime.write(w);
        w.bool(self.frame_locked);
        w.len(0); // points
        w.len(0); // colors
        w.string(""); // texture_resource
        Header::default().write(w); // texture: sensor_msgs/CompressedImage
        w.string(""); // texture.format
        w.len(0); // texture.data
        w.len(0); // uv_coordinates
        w.string(&self.text);
        w.string(""); // mesh_resource
        w.string(""); // mesh_file.filename
        w.len(0); // mesh_file.data
        w.bool(false); // mesh_use_embedded_materials
    }
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

impl Message for MarkerArray {
    const TYPE: TypeInfo = types::MARKER_ARRAY;
    fn write(&self, w: &mut CdrWriter) {
        w.len(self.markers.len());
        for m in &self.markers {
            m.write(w);
        }
    }
}

/// `rosgraph_msgs/msg/Clock`: the simulated time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Clock {
    pub clock: Time,
}

impl Message for Clock {
    const TYPE: TypeInfo = types::CLOCK;
    fn write(&self, w: &mut CdrWriter) {
        self.clock.write(w);
    }
}

impl Clock {
    pub fn from_cdr(b: &[u8]) -> Result<Self, CdrError> {
        Ok(Self { clock: Time::read(&mut CdrReader::new(b)?)? })
    }
}

/// `geometry_msgs/msg/Twist`: for a planar MRV, `linear.x` is its forward speed (m/s) and
/// `angular.z` its turn rate (rad/s); the other four are ignored.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

impl Message for Twist {
    const TYPE: TypeInfo = types::TWIST;
    fn write(&self, w: &mut CdrWriter) {
        self.linear.write(w);
        self.angular.write(w);
    }
}

impl Twist {
    pub fn from_cdr(b: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(b)?;
        Ok(Self { linear: Vector3::read(&mut r)?, angular: Vector3::read(&mut r)? })
    }
}

/// `std_msgs/MultiArrayDimension`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Dimension {
    pub label: String,
    pub size: u32,
    pub stride: u32,
}

/// `std_msgs/msg/Float64MultiArray`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Float64MultiArray {
    pub dim: Vec<Dimension>,
    pub data_offset: u32,
    pub data: Vec<f64>,
}

impl Message for Float64MultiArray {
    const TYPE: TypeInfo = types::FLOAT64_MULTI_ARRAY;
    fn write(&self, w: &mut CdrWriter) {
        w.len(self.dim.len());
        for d in &self.dim {
            w.string(&d.label);
            w.u32(d.size);
            w.u32(d.stride);
        }
        w.u32(self.data_offset);
        w.len(self.data.len());
        for &v in &self.data {
            w.f64(v);
        }
    }
}

impl Float64MultiArray {
    pub fn from_cdr(b: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(b)?;
        let n = r.len(12)?;
        let mut dim = Vec::with_capacity(n);
        for _ in 0..n {
            dim.push(Dimension { label: r.string()?, size: r.u32()?, stride: r.u32()? });
        }
        let data_offset = r.u32()?;
        let n = r.len(8)?;
        let data = (0..n).map(|_| r.f64()).collect::<Result<_, _>>()?;
        Ok(Self { dim, data_offset, data })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_twist_is_52_bytes_of_six_doubles() {
        let t = Twist { linear: Vector3 { x: 0.5, y: 0.0, z: 0.0 }, angular: Vector3 { x: 0.0, y: 0.0, z: -0.25 } };
        let b = t.to_cdr();
        assert_eq!(b.len(), 4 + 48);
        assert_eq!(Twist::from_cdr(&b).unwrap(), t);
        assert!(Twist::from_cdr(&b[..40]).is_err());
    }

    #[test]
    fn pose_stamped_layout() {
        let p = PoseStamped {
            header: Header { stamp: Time { sec: 3, nanosec: 4 }, frame_id: "map".into() },
            pose: Pose::planar(1.0, 2.0, 0.5),
        };
        let b = p.to_cdr();
        // stamp (8), frame_id (4 + 4), padding to 8 (0), 7 doubles.
        assert_eq!(b.len(), 4 + 8 + 8 + 56);
        assert_eq!(PoseStamped::from_cdr(&b).unwrap(), p);
    }

    proptest! {
        #[test]
        fn yaw_survives_the_quaternion(theta in -3.0f64..3.0) {
            prop_assert!((Quaternion::yaw(theta).to_yaw() - theta).abs() < 1e-12);
        }

        #[test]
        fn time_from_seconds_rounds_to_the_nanosecond(t in 0.0f64..1e6) {
            let ts = Time::from_seconds(t);
            prop_assert!(ts.nanosec < 1_000_000_000);
            prop_assert!((ts.nanoseconds() as f64 * 1e-9 - t).abs() <= 1e-9 + t * 1e-15);
        }
    }
}
