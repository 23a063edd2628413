//! Monte Carlo: the report's "stochastic model of how many MRVs actually reach the target given
//! different conditions and measurement assumptions".
//!
//! A condition is one variant of the scenario (if it has variants) combined with one value of
//! every `--sweep`; each condition runs the seeds `base, base + 1, …` (the same seeds in every
//! condition, so conditions are compared on the same starting swarms). Runs are independent and
//! collected by (condition, run), so the output does not depend on the number of jobs.

pub mod cluster;
pub mod folder;
pub mod processes;
pub mod report;
pub mod shard;
pub mod stats;
pub mod study;

use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Result;
use serde::{Deserialize, Serialize};

use model::Scenario;
use model::scenario::{Override, apply_overrides, parse_set_flag};

use base::errors::bad_input;
use outputs::result::ResultBuilder;
use outputs::summary::RunResult;
use runner::engine::simulate_ticks;

/// One condition of the study.
#[derive(Debug, Clone)]
pub struct Condition {
    /// `variant=cooperation, sensing.target_range=150`.
    pub label: String,
    /// `(key, value)` of this condition, `variant` first when the scenario has variants.
    pub keys: Vec<(String, String)>,
    pub scenario: Scenario,
    /// `--sweep realtime=…`: this condition's real-time speed-up (`None`: lockstep, or the
    /// in-process engine).
    pub realtime: Option<f64>,
    /// `--agent-command` values (and the `--agent NAME=CMD` of `--sweep agent=NAME`), in the
    /// order they apply (a later one wins for the ids it names); empty: the built-in agent.
    pub agent_commands: Vec<String>,
}

impl Condition {
    /// The agent program of this condition's runs, as `runs.csv` names it: `builtin`, or its
    /// `--agent-command` values joined by `; `.
    pub fn program(&self) -> String {
        if self.agent_commands.is_empty() { BUILTIN_AGENT.to_string() } else { self.agent_commands.join("; ") }
    }
}

/// The sweep key that is the agent program: `--sweep agent=builtin,NAME` (`--agent NAME=CMD`).
pub const AGENT_KEY: &str = "agent";
/// The name of the built-in agent in `--sweep agent=…` and `runs.csv`.
pub const BUILTIN_AGENT: &str = "builtin";

/// The agent programs of a study: `--agent-command` for every condition, `--agent NAME=CMD`
/// for the conditions of `--sweep agent=NAME`.
#[derive(Debug, Clone, Default)]
pub struct AgentPrograms {
    pub every: Vec<String>,
    pub named: std::collections::BTreeMap<String, String>,
}

impl AgentPrograms {
    /// Parses `--agent NAME=CMD` flags beside the `--agent-command` ones; refuses a name given
    /// twice, `builtin` redefined, or a name that is not a plain word.
    pub fn parse(every: &[String], named: &[String]) -> Result<Self> {
        let mut out = Self { every: every.to_vec(), named: Default::default() };
        for flag in named {
            let (name, cmd) = flag.split_once('=').ok_or_else(|| {
                bad_input(format!("--agent {flag}: expected NAME=CMD (e.g. mine='python3 my_agent.py')"))
            })?;
            let name = name.trim();
            if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
                return Err(bad_input(format!(
                    "--agent {flag}: `{name}` is not a name (letters, digits, `_` and `-`)"
                )));
            }
            if name == BUILTIN_AGENT {
                return Err(bad_input(format!(
                    "--agent {flag}: `{BUILTIN_AGENT}` is the built-in agent's name; choose another"
                )));
            }
            if out.named.insert(name.to_string(), cmd.to_string()).is_some() {
                return Err(bad_input(format!("--agent {name}=…: the name `{name}` is defined twice")));
            }
        }
        Ok(out)
    }

    /// The commands of a condition whose `--sweep agent=` value is `name` (`None`: no such sweep).
    fn for_condition(&self, name: Option<&str>) -> Result<Vec<String>> {
        let mut out = self.every.clone();
        match name {
            None | Some(BUILTIN_AGENT) => {}
            Some(n) => match self.named.get(n) {
                Some(cmd) => out.push(cmd.clone()),
                None => {
                    let known: Vec<&str> =
                        std::iter::once(BUILTIN_AGENT).chain(self.named.keys().map(String::as_str)).collect();
                    return Err(bad_input(format!(
                        "--sweep agent={n}: no agent is named `{n}`; define it with --agent {n}=CMD (known: {})",
                        known.join(", ")
                    )));
                }
            },
        }
        Ok(out)
    }
}

/// The sweep key that is not a scenario key: real processes' real-time speed-up.
pub const REALTIME_KEY: &str = "realtime";

/// What a study's `conditions.json` says drove its runs: `in-process`; for agent processes
/// `lockstep`, `realtime` (`--realtime`), or `realtime sweep` (`--sweep realtime=…`).
pub fn study_engine(processes: bool, realtime: Option<f64>, conds: &[Condition]) -> String {
    use world::Engine;
    match (processes, realtime) {
        (false, _) => Engine::InProcess.name().to_string(),
        (true, None) if conds.iter().any(|c| c.realtime.is_some()) => format!("{} sweep", Engine::Realtime),
        (true, None) => Engine::Lockstep.name().to_string(),
        (true, Some(_)) => Engine::Realtime.name().to_string(),
    }
}

/// A value of `--sweep realtime=…`: `lockstep`, or a speed-up > 0.
pub fn realtime_value(v: &str) -> Result<Option<f64>> {
    if v == world::Engine::Lockstep.name() {
        return Ok(None);
    }
    match v.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(Some(x)),
        _ => Err(bad_input(format!(
            "--sweep realtime={v}: expected `lockstep` or a speed-up > 0 (times faster than the simulated clock)"
        ))),
    }
}

/// Splits `v1,v2,…` at top-level commas (not inside `[]`, `{}` or quotes).
pub fn split_values(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth, mut quoted) = (Vec::new(), String::new(), 0i32, false);
    for ch in s.chars() {
        match ch {
            '"' => quoted = !quoted,
            '[' | '{' if !quoted => depth += 1,
            ']' | '}' if !quoted => depth -= 1,
            ',' if depth == 0 && !quoted => {
                out.push(std::mem::take(&mut cur).trim().to_string());
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    out.push(cur.trim().to_string());
    out
}

/// One `--sweep key=v1,v2,…`.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub key: String,
    pub values: Vec<String>,
}

pub fn parse_sweep(flag: &str) -> Result<Sweep> {
    let (key, values) =
        flag.split_once('=').ok_or_else(|| bad_input(format!("--sweep {flag}: expected KEY=V1,V2,...")))?;
    let values = split_values(values);
    if key.trim().is_empty() || values.iter().any(String::is_empty) {
        return Err(bad_input(format!("--sweep {flag}: expected KEY=V1,V2,... with no empty value")));
    }
    Ok(Sweep { key: key.trim().to_string(), values })
}

/// Every condition: variants (unless one is chosen) × every combination of the sweeps.
pub fn conditions(
    runs: &[(Option<String>, Scenario)],
    sweeps: &[Sweep],
    agents: &AgentPrograms,
) -> Result<Vec<Condition>> {
    let mut out = Vec::new();
    let mut combos: Vec<Vec<(String, String)>> = vec![Vec::new()];
    for sw in sweeps {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                sw.values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push((sw.key.clone(), v.clone()));
                    c
                })
            })
            .collect();
    }
    for (variant, base) in runs {
        for combo in &combos {
            let mut realtime = None;
            for (_, v) in combo.iter().filter(|(k, _)| k == REALTIME_KEY) {
                realtime = realtime_value(v)?;
            }
            let agent = combo.iter().find(|(k, _)| k == AGENT_KEY).map(|(_, v)| v.as_str());
            let agent_commands = agents.for_condition(agent)?;
            let overrides: Vec<Override> = combo
                .iter()
                .filter(|(k, _)| k != REALTIME_KEY && k != AGENT_KEY)
                .map(|(k, v)| {
                    parse_set_flag(&format!("{k}={v}")).map(|mut o| {
                        o.origin = format!("--sweep {k}={v}");
                        o
                    })
                })
                .collect::<Result<_, _>>()?;
            let scenario = apply_overrides(base, &overrides)?;
            scenario.validate(&format!(
                "--sweep {}",
                combo.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ")
            ))?;
            let mut keys = Vec::new();
            if let Some(v) = variant {
                keys.push(("variant".to_string(), v.clone()));
            }
            keys.extend(combo.iter().cloned());
            let label = if keys.is_empty() {
                "base".to_string()
            } else {
                keys.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(", ")
            };
            out.push(Condition { label, keys, scenario, realtime, agent_commands });
        }
    }
    Ok(out)
}

/// What one run contributes: its result and its arrival curve.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Sample {
    pub condition: usize,
    pub run: u32,
    pub seed: u64,
    pub result: RunResult,
    /// MRVs within the arrival radius at each tick.
    pub curve: Vec<u32>,
    /// What real processes measured (`None` in-process).
    #[serde(default)]
    pub timing: Option<ProcessTiming>,
    /// The values the agents declared of their own, each summarised over the run (empty for
    /// the built-in agent): `runs.csv`'s `value_*` columns.
    #[serde(default)]
    pub values: Vec<outputs::summary::ValueSummary>,
}

impl Sample {
    /// Whether an agent of this run failed (`result.faults.mrvs.failed`): what `--strict`
    /// fails a study for.
    pub fn had_agent_failure(&self) -> bool {
        !self.result.faults.mrvs.failed.is_empty()
    }
}

/// What the world measured of one run's agent processes.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct ProcessTiming {
    /// Active agent-ticks by the age (ticks) of the command applied (index = age, the last
    /// entry counts 255 and older): 0 is a command that answered the tick it was applied in.
    pub command_ages: Vec<u64>,
    /// Agent-ticks without that tick's answer (real time: the newest older command applied).
    pub missed: u64,
}

/// One finished run.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub result: RunResult,
    pub curve: Vec<u32>,
    pub timing: Option<ProcessTiming>,
    /// Its agents' declared values over the run ([`Sample::values`]).
    pub values: Vec<outputs::summary::ValueSummary>,
}

/// Runs `s` in-process and returns its result and arrival curve (no files).
pub fn run_in_process(s: &Scenario) -> Result<Outcome> {
    let mut builder = ResultBuilder::new(s);
    let mut curve = Vec::with_capacity(s.ticks() as usize + 1);
    let world = simulate_ticks(s, |v| {
        builder.record(v);
        curve.push(v.world.accounting().inside as u32);
    })?;
    Ok(Outcome { result: builder.finish(&world), curve, timing: None, values: Vec::new() })
}

/// How one worker thread runs its samples: a plain function of the sample, or a runner that
/// keeps state between samples (the warm agent processes of [`processes::ProcessRunner`]).
pub trait RunSample {
    /// Runs scenario `s` (its seed set) as run `r` of condition `c`.
    fn run(&mut self, s: &Scenario, c: usize, r: u32) -> Result<Outcome>;
}

/// A [`RunSample`] of a function that keeps nothing between samples.
struct EachOnItsOwn<'f>(&'f (dyn Fn(&Scenario, usize, u32) -> Result<Outcome> + Sync));

impl RunSample for EachOnItsOwn<'_> {
    fn run(&mut self, s: &Scenario, c: usize, r: u32) -> Result<Outcome> {
        (self.0)(s, c, r)
    }
}

/// Runs the runs `runs` (indices, seed = base + index) of every condition with `run_one`, on
/// `jobs` threads, skipping what is left once `stop` is set. Returns the finished samples sorted
/// by (condition, run).
pub fn run_all(
    conds: &[Condition],
    runs: &[u32],
    base_seed: u64,
    jobs: usize,
    stop: &AtomicBool,
    progress: &indicatif::ProgressBar,
    run_one: &(dyn Fn(&Scenario, usize, u32) -> Result<Outcome> + Sync),
) -> Result<Vec<Sample>> {
    run_all_with(conds, runs, base_seed, jobs, stop, progress, &|| Box::new(EachOnItsOwn(run_one)))
}

/// [`run_all`] with a runner per worker thread, made by `runner`: each worker takes the next
/// sample in (condition, run) order as it becomes free, so a worker's runner sees the runs of
/// one condition one after the other (its warm agents serve them all) and the output does not
/// depend on the number of jobs. A runner is dropped on its own thread when the work is done.
pub fn run_all_with<'r>(
    conds: &[Condition],
    runs: &[u32],
    base_seed: u64,
    jobs: usize,
    stop: &AtomicBool,
    progress: &indicatif::ProgressBar,
    runner: &(dyn Fn() -> Box<dyn RunSample + 'r> + Sync),
) -> Result<Vec<Sample>> {
    let tasks: Vec<(usize, u32)> = (0..conds.len()).flat_map(|c| runs.iter().map(move |&r| (c, r))).collect();
    let jobs = jobs.clamp(1, tasks.len().max(1));
    // A run that fails (an agent program that cannot start, say) stops the study: the runs
    // not begun are skipped, so one cause is said once and not by every run after it.
    let failed = AtomicBool::new(false);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: std::sync::Mutex<Vec<Result<Sample>>> = std::sync::Mutex::new(Vec::with_capacity(tasks.len()));
    let work = || {
        let mut run = runner();
        loop {
            if stop.load(Ordering::Relaxed) || failed.load(Ordering::Relaxed) {
                break;
            }
            let k = next.fetch_add(1, Ordering::Relaxed);
            let Some(&(c, r)) = tasks.get(k) else { break };
            let mut s = conds[c].scenario.clone();
            s.seed = base_seed.wrapping_add(u64::from(r));
            let out = run.run(&s, c, r).map(|o| Sample {
                condition: c,
                run: r,
                seed: s.seed,
                result: o.result,
                curve: o.curve,
                timing: o.timing,
                values: o.values,
            });
            progress.inc(1);
            let out = out.map_err(|e| {
                failed.store(true, Ordering::Relaxed);
                e.context(format!("condition `{}`, run {r} (seed {})", conds[c].label, s.seed))
            });
            results.lock().unwrap_or_else(|e| e.into_inner()).push(out);
        }
    };
    std::thread::scope(|scope| {
        for j in 1..jobs {
            let work = &work;
            std::thread::Builder::new()
                .name(format!("mc-{j}"))
                .spawn_scoped(scope, work)
                .map(|_| ())
                .unwrap_or_else(|e| tracing::warn!("Monte Carlo: cannot start worker {j} ({e}); fewer jobs run"));
        }
        work();
    });
    let mut samples = Vec::new();
    for r in results.into_inner().unwrap_or_else(|e| e.into_inner()) {
        match r {
            Ok(s) => samples.push(s),
            // A run cut short by the signal is no sample, nor one that failed because of it (a
            // terminal's Ctrl-C reaches a run's agents too); the caller writes what finished.
            Err(_) if stop.load(Ordering::Relaxed) => {}
            Err(e) => return Err(e),
        }
    }
    samples.sort_by_key(|s| (s.condition, s.run));
    Ok(samples)
}
