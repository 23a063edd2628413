//! Sharded Monte Carlo: `swarm mc --shard I/N` runs a deterministic slice of the seeds and keeps
//! its raw samples in `samples.bin`; `swarm mc merge DIR…` joins the slices into the folder the
//! unsharded run would have written.
//!
//! Shard I of N takes the runs r with r mod N = I − 1 in every condition (seed = base + r), so
//! shards are balanced across conditions and each one is a fixed set of seeds on any machine.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Condition, Sample};
use base::errors::bad_input;
use ipc::codec;

/// The file of raw samples a shard leaves for `swarm mc merge`.
pub const SAMPLES_FILE: &str = "samples.bin";

/// Version of `samples.bin`; merge refuses another. Format 2: a run's result has `messages`;
/// format 3: its faults name the MRVs of each failure (`faults.ended`, `faults.mrvs`).
pub const SHARD_FORMAT: u32 = 3;

/// Shard `index` (1-based) of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// The whole study: one shard.
    pub const WHOLE: Shard = Shard { index: 1, count: 1 };

    /// Parses `--shard I/N` (1 ≤ I ≤ N).
    pub fn parse(flag: &str) -> anyhow::Result<Self> {
        let bad = |why: &str| bad_input(format!("--shard {flag}: expected I/N with 1 ≤ I ≤ N (e.g. 2/8){why}"));
        let (i, n) = flag.split_once('/').ok_or_else(|| bad(""))?;
        let index: u32 = i.trim().parse().map_err(|_| bad(""))?;
        let count: u32 = n.trim().parse().map_err(|_| bad(""))?;
        if count == 0 || index == 0 || index > count {
            return Err(bad(if index == 0 { "; shards count from 1" } else { "" }));
        }
        Ok(Self { index, count })
    }

    /// The run indices of this shard out of `runs` per condition.
    pub fn runs(&self, runs: u32) -> Vec<u32> {
        (0..runs).filter(|r| r % self.count == self.index - 1).collect()
    }

    pub fn is_whole(&self) -> bool {
        self.count == 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What makes two shards parts of the same study: merge refuses shards that differ in any field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyIdentity {
    pub scenario: String,
    pub origin: String,
    pub engine: String,
    pub runs_per_condition: u32,
    pub base_seed: u64,
    /// `(key, values)` of every `--sweep`, in order.
    pub sweeps: Vec<(String, Vec<String>)>,
    /// Per condition: label, keys and the resolved scenario as TOML.
    pub conditions: Vec<StoredCondition>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredCondition {
    pub label: String,
    pub keys: Vec<(String, String)>,
    pub scenario_toml: String,
    /// The condition's `--agent-command` values (empty: the built-in agent).
    #[serde(default)]
    pub agent_commands: Vec<String>,
}

impl StudyIdentity {
    /// The conditions again, scenario and all.
    pub fn conditions(&self, file: &Path) -> anyhow::Result<Vec<Condition>> {
        self.conditions
            .iter()
            .map(|c| {
                let scenario = model::scenario::from_toml(&c.scenario_toml).map_err(|e| {
                    bad_input(format!("{}: condition `{}`: its scenario does not parse: {e}", file.display(), c.label))
                })?;
                let realtime = c
                    .keys
                    .iter()
                    .find(|(k, _)| k == crate::REALTIME_KEY)
                    .and_then(|(_, v)| crate::realtime_value(v).ok().flatten());
                Ok(Condition {
                    label: c.label.clone(),
                    keys: c.keys.clone(),
                    scenario,
                    realtime,
                    agent_commands: c.agent_commands.clone(),
                })
            })
            .collect()
    }

    /// The first field in which `self` and `other` differ, in words.
    fn difference(&self, other: &Self) -> Option<String> {
        let field =
            |name: &str, a: &dyn std::fmt::Debug, b: &dyn std::fmt::Debug| format!("{name} {a:?} against {b:?}");
        if self.scenario != other.scenario {
            return Some(field("scenario", &self.scenario, &other.scenario));
        }
        if self.origin != other.origin {
            return Some(field("origin", &self.origin, &other.origin));
        }
        if self.engine != other.engine {
            return Some(field("engine", &self.engine, &other.engine));
        }
        if self.runs_per_condition != other.runs_per_condition {
            return Some(field("--runs", &self.runs_per_condition, &other.runs_per_condition));
        }
        if self.base_seed != other.base_seed {
            return Some(field("base seed", &self.base_seed, &other.base_seed));
        }
        if self.sweeps != other.sweeps {
            return Some(field("--sweep", &self.sweeps, &other.sweeps));
        }
        if self.conditions.len() != other.conditions.len() {
            return Some(field("number of conditions", &self.conditions.len(), &other.conditions.len()));
        }
        for (a, b) in self.conditions.iter().zip(&other.conditions) {
            if a.label != b.label || a.keys != b.keys {
                return Some(field("condition", &a.label, &b.label));
            }
            if a.scenario_toml != b.scenario_toml {
                return Some(format!(
                    "the resolved scenario of condition `{}` (another --set, scenario file or build)",
                    a.label
                ));
            }
        }
        None
    }
}

/// Everything one shard ran.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ShardFile {
    pub format: u32,
    /// `0.1.0+<hash>` of the build that ran it.
    pub build: String,
    pub identity: StudyIdentity,
    pub shard: Shard,
    pub complete: bool,
    pub jobs: usize,
    pub wall_s: f64,
    pub samples: Vec<Sample>,
}

impl ShardFile {
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let mut buf = Vec::new();
        codec::encode_into(self, &mut buf).map_err(|e| anyhow::anyhow!("encoding {SAMPLES_FILE}: {e}"))?;
        let path = dir.join(SAMPLES_FILE);
        outputs::files::write_whole(&path, &buf).map_err(anyhow::Error::from)
    }

    /// Reads the `samples.bin` of a shard folder.
    pub fn read(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join(SAMPLES_FILE);
        let bytes = std::fs::read(&path).map_err(|e| {
            bad_input(format!(
                "{}: cannot read ({e}); expected the folder of a `swarm mc --shard I/N` run",
                path.display()
            ))
        })?;
        // The format field comes first (a varint: one byte below 251), so a file of another
        // layout is named rather than misdecoded.
        if bytes.is_empty() {
            return Err(bad_input(format!(
                "{}: empty (0 bytes); expected the samples of a `swarm mc --shard I/N` run",
                path.display()
            )));
        }
        let format: u32 = bytes.first().copied().map(u32::from).unwrap_or(0);
        if format != SHARD_FORMAT {
            return Err(bad_input(format!(
                "{}: samples format {format}, this build reads format {SHARD_FORMAT}",
                path.display()
            )));
        }
        let file: ShardFile = codec::decode(&bytes)
            .map_err(|e| bad_input(format!("{}: not a readable shard file: {e}", path.display())))?;
        Ok(file)
    }
}

/// The merged study: identity, conditions, every sample in (condition, run) order, and what the
/// shards took together.
#[derive(Debug)]
pub struct Merged {
    pub identity: StudyIdentity,
    pub conditions: Vec<Condition>,
    pub samples: Vec<Sample>,
    pub shard_count: u32,
    pub jobs: usize,
    pub wall_s: f64,
    pub builds: Vec<String>,
}

/// Reads the shard folders and checks that they are every shard of one study, once each, each
/// complete; the samples must then be exactly the study's (condition, run) pairs.
pub fn merge(dirs: &[PathBuf]) -> anyhow::Result<Merged> {
    let mut files: Vec<(PathBuf, ShardFile)> = Vec::new();
    for d in dirs {
        files.push((d.clone(), ShardFile::read(d)?));
    }
    let Some((first_dir, first)) = files.first() else {
        return Err(bad_input("swarm mc merge: expected at least one shard folder"));
    };
    let count = first.shard.count;
    let mut seen: Vec<Option<&Path>> = vec![None; count as usize];
    for (d, f) in &files {
        if let Some(diff) = first.identity.difference(&f.identity) {
            return Err(bad_input(format!("{}: another study than {}: {diff}", d.display(), first_dir.display())));
        }
        if f.shard.count != count {
            return Err(bad_input(format!(
                "{}: shard {} but {} is shard {} (another shard count)",
                d.display(),
                f.shard,
                first_dir.display(),
                first.shard
            )));
        }
        if !f.complete {
            return Err(bad_input(format!(
                "{}: shard {} is incomplete (interrupted after {} runs); run it again",
                d.display(),
                f.shard,
                f.samples.len()
            )));
        }
        let slot = &mut seen[(f.shard.index - 1) as usize];
        if let Some(other) = slot {
            return Err(bad_input(format!(
                "{}: shard {} is given twice (also {})",
                d.display(),
                f.shard,
                other.display()
            )));
        }
        *slot = Some(d);
    }
    let missing: Vec<String> =
        seen.iter().enumerate().filter(|(_, s)| s.is_none()).map(|(i, _)| format!("{}/{count}", i + 1)).collect();
    if !missing.is_empty() {
        return Err(bad_input(format!("swarm mc merge: missing shard {} of this study", missing.join(", "))));
    }
    let identity = first.identity.clone();
    let conditions = identity.conditions(&first_dir.join(SAMPLES_FILE))?;
    let mut builds: Vec<String> = files.iter().map(|(_, f)| f.build.clone()).collect();
    builds.sort();
    builds.dedup();
    let jobs = files.iter().map(|(_, f)| f.jobs).max().unwrap_or(1);
    let wall_s = files.iter().map(|(_, f)| f.wall_s).sum();
    let mut samples: Vec<Sample> = files.into_iter().flat_map(|(_, f)| f.samples).collect();
    samples.sort_by_key(|s| (s.condition, s.run));
    let expected = conditions.len() * identity.runs_per_condition as usize;
    let exact = samples.len() == expected
        && samples.iter().enumerate().all(|(k, s)| {
            s.condition == k / identity.runs_per_condition as usize
                && s.run as usize == k % identity.runs_per_condition as usize
                && s.seed == identity.base_seed.wrapping_add(u64::from(s.run))
        });
    if !exact {
        return Err(bad_input(format!(
            "swarm mc merge: the shards hold {} samples, not the {expected} (condition, run) pairs of the study",
            samples.len()
        )));
    }
    Ok(Merged { identity, conditions, samples, shard_count: count, jobs, wall_s, builds })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_runs() {
        for n in 1..=7u32 {
            let mut all: Vec<u32> = (1..=n).flat_map(|i| Shard { index: i, count: n }.runs(20)).collect();
            all.sort_unstable();
            assert_eq!(all, (0..20).collect::<Vec<_>>(), "N = {n}");
        }
        assert_eq!(Shard { index: 2, count: 3 }.runs(10), vec![1, 4, 7]);
    }

    #[test]
    fn bad_shard_flags_are_named() {
        for bad in ["", "1", "0/4", "5/4", "1/0", "a/b", "1/4/2", "-1/4"] {
            let e = Shard::parse(bad).expect_err(bad).to_string();
            assert!(e.contains(&format!("--shard {bad}")) && e.contains("expected I/N"), "{e}");
        }
        assert_eq!(Shard::parse(" 3 / 8").ok(), Some(Shard { index: 3, count: 8 }));
    }
}
