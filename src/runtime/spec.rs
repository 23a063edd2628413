//! The run spec: everything an agent needs besides its id, published once by the world on
//! `mrv/<run>/spec` (bincode, through [`crate::recording::codec`]).

use serde::{Deserialize, Serialize};

/// Bumped when the spec's fields change.
pub const SPEC_FORMAT: u32 = 3;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    pub format: u32,
    /// `swarm` build of the world (`0.1.0+hash`) and its numeric id.
    pub build: String,
    pub build_id: u64,
    /// Random per run: messages with another token are dropped.
    pub run_token: u64,
    /// The world's process id (agents exit when it is gone).
    pub world_pid: u32,
    /// The resolved scenario (variant applied) as TOML.
    pub scenario_toml: String,
    pub scenario_hash: u64,
    /// The world's resolved wake-up policy, for agents started with `--wake auto`.
    pub wake: ipc::Wake,
    /// How many runs follow this one under the same run id (a scenario's variants run one
    /// after the other): agents on another host join each of them.
    pub runs_after: u32,
}

impl RunSpec {
    /// The spec's bytes. An error rather than a short buffer: agents would read a truncated
    /// spec as a foreign build.
    pub fn encode(&self) -> anyhow::Result<Vec<u8>> {
        let mut buf = Vec::new();
        crate::recording::codec::encode_into(self, &mut buf)
            .map_err(|e| anyhow::anyhow!("encoding the run spec: {e}"))?;
        Ok(buf)
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, String> {
        let spec: Self = crate::recording::codec::decode(bytes)?;
        if spec.format != SPEC_FORMAT {
            return Err(format!("spec format {} (this build reads {SPEC_FORMAT})", spec.format));
        }
        Ok(spec)
    }
}

/// FNV-1a of the scenario text: world and agents compare it in the hello.
pub fn scenario_hash(toml: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in toml.as_bytes() {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    h
}

/// A random run token from the clock, the pid and an address (no cryptographic claim: it
/// keeps runs from accepting each other's messages).
pub fn fresh_token() -> u64 {
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
    let local = 0u8;
    let addr = &local as *const u8 as usize as u64;
    scenario_hash(&format!("{t}-{}-{addr}", std::process::id())) | 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spec_round_trips_and_another_format_is_refused() {
        let spec = RunSpec {
            format: SPEC_FORMAT,
            build: "0.1.0+test".into(),
            build_id: 7,
            run_token: fresh_token(),
            world_pid: 42,
            scenario_toml: "name = \"t\"".into(),
            scenario_hash: scenario_hash("name = \"t\""),
            wake: ipc::Wake::Block,
            runs_after: 1,
        };
        let bytes = spec.encode().expect("encode");
        assert_eq!(RunSpec::decode(&bytes).expect("decode"), spec);
        let old = RunSpec { format: SPEC_FORMAT - 1, ..spec };
        let e = RunSpec::decode(&old.encode().expect("encode")).unwrap_err();
        assert!(e.contains(&format!("this build reads {SPEC_FORMAT}")), "{e}");
        assert!(RunSpec::decode(&bytes[..bytes.len() / 2]).is_err());
    }
}
