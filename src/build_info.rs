//! Identity of this build, shared by world and agents.

/// Hash of every workspace source at build time (see `build.rs`).
pub const BUILD_HEX: &str = env!("MRV_BUILD_ID");

pub fn build_id() -> u64 {
    u64::from_str_radix(BUILD_HEX, 16).unwrap_or(0)
}

/// `0.1.0+<hash>`
pub fn build_string() -> String {
    format!("{}+{}", env!("CARGO_PKG_VERSION"), BUILD_HEX)
}
