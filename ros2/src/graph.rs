//! rmw_zenoh's names for the ROS 2 graph (rmw_zenoh_cpp, the `jazzy` and `kilted` branches:
//! `docs/design.md` and `src/detail/liveliness_utils.cpp`, `attachment_helpers.cpp`):
//!
//! - data on `<domain>/<topic without its outer '/'>/<pkg::msg::dds_::Name_>/<RIHS01 hash>`;
//! - an entity's liveliness token
//!   `@ros2_lv/<domain>/<zid>/<nid>/<eid>/<NN|MP|MS>/<enclave>/<namespace>/<node>` and, for a
//!   publisher or subscription, `/<topic>/<type>/<hash>/<qos>`, every name with its `/` as `%`;
//! - every sample with a 33-byte attachment: sequence number, source timestamp, GID.

use xxhash_rust::xxh3::xxh3_128;

use crate::types::TypeInfo;

/// The key expressions of every liveliness token begin with this.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// The kind of a graph entity, as its token says it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    Node,
    Publisher,
    Subscription,
}

impl EntityKind {
    pub fn code(self) -> &'static str {
        match self {
            Self::Node => "NN",
            Self::Publisher => "MP",
            Self::Subscription => "MS",
        }
    }
}

/// `/` → `%`, as rmw_zenoh writes names into tokens (an empty namespace `/` is `%`).
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// The data key expression of `topic` (a fully qualified name, `/mrv_3/pose`) of type `ty`.
pub fn topic_key(domain: u32, topic: &str, ty: &TypeInfo) -> String {
    let t = topic.strip_prefix('/').unwrap_or(topic);
    let t = t.strip_suffix('/').unwrap_or(t);
    format!("{domain}/{t}/{}/{}", ty.dds_name(), ty.hash)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    Reliable,
    BestEffort,
}

/// The QoS a publisher offers or a subscription requests: keep-last history of `depth`,
/// volatile durability, infinite deadline, lifespan and lease, automatic liveliness.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub reliability: Reliability,
    pub depth: u32,
}

/// rmw_zenoh's defaults: a token leaves out every policy equal to them.
const DEFAULT_DEPTH: u32 = 42;
/// `RMW_DURATION_INFINITE` as rosbag2 writes it.
const INFINITE: (i64, i64) = (9_223_372_036, 854_775_807);

impl Qos {
    pub const fn reliable(depth: u32) -> Self {
        Self { reliability: Reliability::Reliable, depth }
    }
    pub const fn best_effort(depth: u32) -> Self {
        Self { reliability: Reliability::BestEffort, depth }
    }

    /// The token's QoS part,
    /// `<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:<liveliness>,<lease s>,<ns>`,
    /// each left empty where it is rmw_zenoh's default (reliable, volatile, keep-last 42,
    /// infinite, automatic).
    pub fn token_part(&self) -> String {
        let rel = match self.reliability {
            Reliability::Reliable => String::new(),
            Reliability::BestEffort => "2".into(),
        };
        let depth = if self.depth == DEFAULT_DEPTH { String::new() } else { self.depth.to_string() };
        format!("{rel}::,{depth}:,:,:,,")
    }

    /// One entry of rosbag2's `offered_qos_profiles` (metadata version 9, Jazzy on).
    pub fn rosbag2_yaml(&self) -> String {
        let rel = match self.reliability {
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
        };
        let (s, ns) = INFINITE;
        let d = |name: &str| format!("  {name}:\n    sec: {s}\n    nsec: {ns}\n");
        format!(
            "- history: keep_last\n  depth: {}\n  reliability: {rel}\n  durability: volatile\n{}{}  liveliness: automatic\n{}  avoid_ros_namespace_conventions: false\n",
            self.depth,
            d("deadline"),
            d("lifespan"),
            d("liveliness_lease_duration")
        )
    }
}

/// Who owns an entity: the session, the node and the entity's number in the session.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeName {
    pub domain: u32,
    /// The zenoh session id as zenoh prints it.
    pub zid: String,
    /// The node's entity number (rmw_zenoh numbers nodes and endpoints from one counter).
    pub nid: u64,
    /// `/` unless the node runs in a security enclave.
    pub enclave: String,
    /// `/` or `/ns`.
    pub namespace: String,
    pub name: String,
}

impl NodeName {
    fn prefix(&self, eid: u64, kind: EntityKind) -> String {
        format!(
            "{ADMIN_SPACE}/{}/{}/{}/{eid}/{}/{}/{}/{}",
            self.domain,
            self.zid,
            self.nid,
            kind.code(),
            mangle(&self.enclave),
            mangle(&self.namespace),
            mangle(&self.name)
        )
    }

    /// The node's own token (its entity number is its node number).
    pub fn node_token(&self) -> String {
        self.prefix(self.nid, EntityKind::Node)
    }

    /// The token of publisher or subscription `eid` of this node on `topic`.
    pub fn endpoint_token(&self, eid: u64, kind: EntityKind, topic: &str, ty: &TypeInfo, qos: &Qos) -> String {
        format!("{}/{}/{}/{}/{}", self.prefix(eid, kind), mangle(topic), ty.dds_name(), ty.hash, qos.token_part())
    }
}

/// An entity's GID: the XXH3-128 of its token, low 64 bits then high, each little endian.
pub fn gid(token: &str) -> [u8; 16] {
    let h = xxh3_128(token.as_bytes());
    let mut g = [0u8; 16];
    g[..8].copy_from_slice(&(h as u64).to_le_bytes());
    g[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
    g
}

/// The attachment of every sample (a subscriber drops a sample without one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// Per publisher, from 1.
    pub sequence: i64,
    /// Wall-clock nanoseconds since the Unix epoch when it was published.
    pub timestamp_ns: i64,
    pub gid: [u8; 16],
}

/// Its length on the wire: two `i64`, the GID's length as one byte (16), the GID.
pub const ATTACHMENT_LEN: usize = 8 + 8 + 1 + 16;

impl Attachment {
    pub fn encode(&self) -> [u8; ATTACHMENT_LEN] {
        let mut b = [0u8; ATTACHMENT_LEN];
        b[..8].copy_from_slice(&self.sequence.to_le_bytes());
        b[8..16].copy_from_slice(&self.timestamp_ns.to_le_bytes());
        b[16] = 16;
        b[17..].copy_from_slice(&self.gid);
        b
    }

    /// `None` unless `b` is an attachment of this layout.
    pub fn decode(b: &[u8]) -> Option<Self> {
        if b.len() != ATTACHMENT_LEN || b[16] != 16 {
            return None;
        }
        Some(Self {
            sequence: i64::from_le_bytes(b[..8].try_into().ok()?),
            timestamp_ns: i64::from_le_bytes(b[8..16].try_into().ok()?),
            gid: b[17..].try_into().ok()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types;

    fn node() -> NodeName {
        NodeName {
            domain: 0,
            zid: "1234567890abcdef1234567890abcdef".into(),
            nid: 0,
            enclave: "/".into(),
            namespace: "/".into(),
            name: "mrv_swarm".into(),
        }
    }

    #[test]
    fn keys_and_tokens_have_rmw_zenohs_form() {
        // The design document's example: `chatter` of std_msgs/String in domain 0.
        assert_eq!(
            topic_key(0, "/chatter", &types::STRING),
            "0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
        );
        assert_eq!(
            topic_key(2, "/robot1/chatter", &types::STRING),
            format!("2/robot1/chatter/std_msgs::msg::dds_::String_/{}", types::STRING.hash)
        );
        let n = node();
        assert_eq!(n.node_token(), "@ros2_lv/0/1234567890abcdef1234567890abcdef/0/0/NN/%/%/mrv_swarm");
        assert_eq!(
            n.endpoint_token(3, EntityKind::Publisher, "/mrv_0/pose", &types::POSE_STAMPED, &Qos::reliable(10)),
            format!(
                "@ros2_lv/0/1234567890abcdef1234567890abcdef/0/3/MP/%/%/mrv_swarm/%mrv_0%pose/geometry_msgs::msg::dds_::PoseStamped_/{}/::,10:,:,:,,",
                types::POSE_STAMPED.hash
            )
        );
        assert_eq!(Qos::best_effort(1).token_part(), "2::,1:,:,:,,");
        assert_eq!(Qos::reliable(42).token_part(), "::,:,:,:,,");
    }

    #[test]
    fn attachment_round_trips_and_refuses_other_layouts() {
        let a = Attachment { sequence: 7, timestamp_ns: 1_700_000_000_000_000_000, gid: gid("x") };
        let b = a.encode();
        assert_eq!(b.len(), 33);
        assert_eq!(Attachment::decode(&b), Some(a));
        assert_eq!(Attachment::decode(&b[..32]), None);
        let mut bad = b;
        bad[16] = 24;
        assert_eq!(Attachment::decode(&bad), None);
    }

    #[test]
    fn gid_is_xxh3_128_low_then_high() {
        // XXH3-128 of the empty input (the reference implementation's test vector).
        let g = gid("");
        assert_eq!(u64::from_le_bytes(g[..8].try_into().unwrap()), 0x6001c324468d497f);
        assert_eq!(u64::from_le_bytes(g[8..].try_into().unwrap()), 0x99aa06d3014798d8);
    }
}
