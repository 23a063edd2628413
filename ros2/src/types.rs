//! The ROS 2 types on the swarm's topics: names, RIHS01 hashes (REP 2011) and the `ros2msg`
//! definitions rosbag2 stores in an MCAP schema (the type first, then each type it uses after a
//! line of 80 `=` and `MSG: pkg/Type`).

pub use crate::types_table::*;

/// One message type, as ROS 2 Jazzy and Kilted define it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TypeInfo {
    /// `pkg/msg/Name`, as `ros2 topic list -t` prints it.
    pub name: &'static str,
    /// `RIHS01_` and the SHA-256 of the type's description, in hex.
    pub hash: &'static str,
    /// The `ros2msg` text: the type and every type it refers to, without comments.
    pub definition: &'static str,
}

impl TypeInfo {
    /// The name as rmw_zenoh puts it in key expressions and tokens:
    /// `geometry_msgs/msg/Twist` → `geometry_msgs::msg::dds_::Twist_`.
    pub fn dds_name(&self) -> String {
        let (pkg, rest) = self.name.split_once("/msg/").expect("a pkg/msg/Name type");
        format!("{pkg}::msg::dds_::{rest}_")
    }
}

/// Every type this crate writes or reads.
pub const ALL: [TypeInfo; 8] =
    [POSE_STAMPED, POSE_WITH_COVARIANCE_STAMPED, STRING, TF_MESSAGE, MARKER_ARRAY, CLOCK, TWIST, FLOAT64_MULTI_ARRAY];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_hashes_and_definitions_are_well_formed() {
        for t in ALL {
            assert!(t.hash.starts_with("RIHS01_") && t.hash.len() == 7 + 64, "{}", t.name);
            assert!(t.hash[7..].chars().all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()));
            assert!(!t.definition.contains("MSG: ") || t.definition.contains(&"=".repeat(80)));
        }
        assert_eq!(TWIST.dds_name(), "geometry_msgs::msg::dds_::Twist_");
        // The one hash rmw_zenoh's design document prints.
        assert_eq!(STRING.hash, "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18");
    }
}
