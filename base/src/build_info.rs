//! Identity of this build, shared by world and agents.

/// Hash of every workspace source at build time (see `base/build.rs`).
pub const BUILD_HEX: &str = env!("MRV_BUILD_ID");

/// Environment variable that makes a process pose as another build (to test the bridge's
/// refusals: its two halves must be one build).
pub const BUILD_OVERRIDE_ENV: &str = "MRV_BUILD_ID_OVERRIDE";

/// Environment variable that makes a world or agent speak another protocol version (to test
/// the refusals).
pub const PROTOCOL_OVERRIDE_ENV: &str = "MRV_PROTOCOL_OVERRIDE";

/// The protocol version this process speaks: [`ipc::PROTOCOL_VERSION`] unless overridden.
pub fn protocol() -> u32 {
    std::env::var(PROTOCOL_OVERRIDE_ENV).ok().and_then(|v| v.parse().ok()).unwrap_or(ipc::PROTOCOL_VERSION)
}

fn hex() -> String {
    std::env::var(BUILD_OVERRIDE_ENV)
        .ok()
        .filter(|v| u64::from_str_radix(v, 16).is_ok())
        .unwrap_or_else(|| BUILD_HEX.to_string())
}

pub fn build_id() -> u64 {
    u64::from_str_radix(&hex(), 16).unwrap_or(0)
}

/// `0.1.0+<hash>`
pub fn build_string() -> String {
    format!("{}+{}", env!("CARGO_PKG_VERSION"), hex())
}
