//! The run spec: everything an agent needs besides its id, published once by the world on
//! `mrv/<run>/spec` (bincode, through [`ipc::codec`], for `swarm agent`) and on
//! `mrv/<run>/spec.json` ([`RunSpec::to_json`], for agents in any language: it adds each MRV's
//! initial state, estimate and `P₀`, so that no foreign agent re-implements the seeded draws).

use serde::{Deserialize, Serialize};

/// Bumped when the spec's fields change.
pub const SPEC_FORMAT: u32 = 4;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    pub format: u32,
    /// [`ipc::PROTOCOL_VERSION`] of the world; agents of another version refuse to join.
    pub protocol: u32,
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
    /// The run's scenario, parsed and validated as a scenario file is (one parser and one
    /// error style for every reader of a spec: the agent, the bridge, `spec.json`).
    pub fn scenario(&self) -> Result<model::Scenario, model::ScenarioError> {
        model::scenario::parse(&self.scenario_toml, "the run spec's scenario", &[])
    }

    /// The spec's bytes. An error rather than a short buffer: agents would read a truncated
    /// spec as a foreign build.
    pub fn encode(&self) -> anyhow::Result<Vec<u8>> {
        let mut buf = Vec::new();
        ipc::codec::encode_into(self, &mut buf).map_err(|e| anyhow::anyhow!("encoding the run spec: {e}"))?;
        Ok(buf)
    }

    /// The spec as JSON (`docs/protocol.md`, "The run spec"): the fields of the bincode spec,
    /// the scenario as a JSON object, and every MRV's start. Built from `scenario_toml`, the
    /// same text an agent parses, so the starts are the ones `swarm agent` draws.
    pub fn to_json(&self) -> anyhow::Result<Vec<u8>> {
        use anyhow::Context;
        let scenario = self.scenario()?;
        let ic = model::InitialConditions::generate(&scenario);
        let mrvs: Vec<JsonMrv> = ic
            .mrvs
            .iter()
            .enumerate()
            .map(|(id, m)| JsonMrv {
                id: id as u32,
                parked: m.parked,
                pose: [m.pose.x, m.pose.y, m.pose.z],
                estimate: [m.estimate.x, m.estimate.y, m.estimate.z],
                covariance_diagonal: m.covariance,
            })
            .collect();
        let constants = ipc::RunConstants::of(&scenario, mrvs.len() as u32);
        let json = JsonSpec {
            protocol: self.protocol,
            format: self.format,
            build: &self.build,
            build_id: self.build_id,
            run_token: self.run_token,
            world_pid: self.world_pid,
            scenario_hash: self.scenario_hash,
            wake: self.wake.to_string(),
            runs_after: self.runs_after,
            dt: constants.dt,
            ticks: constants.ticks,
            mrv_count: constants.mrv_count,
            max_neighbours: ipc::MAX_NEIGHBOURS as u32,
            max_track_rate: constants.limits.max_track_rate,
            message_bytes: constants.limits.message_bytes,
            scenario: &scenario,
            scenario_toml: &self.scenario_toml,
            mrvs,
        };
        serde_json::to_vec_pretty(&json).context("encoding the JSON run spec")
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, String> {
        let spec: Self = ipc::codec::decode(bytes)?;
        if spec.format != SPEC_FORMAT {
            return Err(format!("spec format {} (this build reads {SPEC_FORMAT})", spec.format));
        }
        Ok(spec)
    }
}

/// The JSON spec (see [`RunSpec::to_json`]); field order is the document's.
#[derive(Serialize)]
struct JsonSpec<'a> {
    protocol: u32,
    format: u32,
    build: &'a str,
    build_id: u64,
    run_token: u64,
    world_pid: u32,
    scenario_hash: u64,
    wake: String,
    runs_after: u32,
    dt: f64,
    ticks: u64,
    mrv_count: u32,
    max_neighbours: u32,
    /// A command with a larger `|ω|` is dropped as `absurd_track_rate` (rad/s).
    max_track_rate: f64,
    /// `comms.message_bytes`: the longest message a command may carry; 0: messages are off
    /// and there is no inbox service.
    message_bytes: u32,
    scenario: &'a model::Scenario,
    scenario_toml: &'a str,
    mrvs: Vec<JsonMrv>,
}

/// One MRV's start in the JSON spec.
#[derive(Serialize)]
struct JsonMrv {
    id: u32,
    parked: bool,
    /// True pose `p(0)` `(x, y, θ)`.
    pose: [f64; 3],
    /// The filter's initial estimate `p̂(0)`.
    estimate: [f64; 3],
    /// Diagonal of `P₀`.
    covariance_diagonal: [f64; 3],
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
            protocol: ipc::PROTOCOL_VERSION,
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

    #[test]
    fn the_json_spec_carries_every_start_exactly() {
        let sc = model::Scenario::default();
        let toml_text = model::scenario::to_toml(&sc).expect("toml");
        let spec = RunSpec {
            format: SPEC_FORMAT,
            protocol: ipc::PROTOCOL_VERSION,
            build: "0.1.0+test".into(),
            build_id: 7,
            run_token: u64::MAX - 2,
            world_pid: 42,
            scenario_hash: scenario_hash(&toml_text),
            scenario_toml: toml_text,
            wake: ipc::Wake::Yield(std::time::Duration::from_millis(20)),
            runs_after: 0,
        };
        let v: serde_json::Value = serde_json::from_slice(&spec.to_json().expect("json")).expect("parse");
        assert_eq!(v["protocol"], ipc::PROTOCOL_VERSION);
        assert_eq!(v["run_token"].as_u64(), Some(u64::MAX - 2), "u64 fields are exact integers");
        assert_eq!(v["wake"], "yield:20000");
        let ic = model::InitialConditions::generate(&sc);
        let mrvs = v["mrvs"].as_array().expect("mrvs");
        assert_eq!(mrvs.len(), ic.mrvs.len());
        // Shortest round-trip numbers: parsed correctly rounded (Python's json, Rust's
        // `str::parse`), each is the f64 drawn. (serde_json's own parser may be 1 ulp off, so
        // the numbers are read from the text here.)
        let text = String::from_utf8(spec.to_json().expect("json")).expect("utf-8");
        let mut poses: Vec<Vec<f64>> = Vec::new();
        let mut lines = text.lines();
        while let Some(line) = lines.next() {
            if line.trim() == "\"pose\": [" {
                let p = lines.by_ref().take(3).map(|l| l.trim().trim_end_matches(',').parse::<f64>().expect("f64"));
                poses.push(p.collect());
            }
        }
        let want: Vec<Vec<f64>> = ic.mrvs.iter().map(|m| vec![m.pose.x, m.pose.y, m.pose.z]).collect();
        assert_eq!(poses, want);
        assert!(mrvs.iter().zip(&ic.mrvs).all(|(j, m)| j["parked"] == m.parked));
        assert_eq!(v["scenario"]["dt"].as_f64(), Some(sc.dt));
    }
}
