//! `summary.json`: what a run produced. The `result` object is a pure function of scenario and
//! seed (identical for `swarm sim` and a lockstep `swarm run`); `timing` and `processes` are
//! measurements of this particular execution.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use world::Accounting;

use crate::analysis::estimation::EstimationSummary;

pub const SUMMARY_FORMAT: u32 = 1;

pub use crate::analysis::time_text;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CollisionSummary {
    /// Distinct pairs whose centres came closer than 2·r_b (bodies touched).
    pub contact_pairs: usize,
    /// Distinct pairs closer than r_b (deep overlap, where Eq. 44's r̂ ≤ 0).
    pub overlap_pairs: usize,
    /// Pair-ticks in contact.
    pub contact_pair_ticks: u64,
    pub first_contact_time: Option<f64>,
    /// The contact pairs `[i, j]`.
    pub pairs: Vec<[u32; 2]>,
    /// Of the contact pairs, those already touching at t = 0 (the initial conditions placed
    /// them so).
    #[serde(default)]
    pub start_contact_pairs: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct MinSeparation {
    /// Smallest centre distance between two MRVs within sensing range of each other (m).
    pub distance: f64,
    pub time: f64,
    pub pair: [u32; 2],
}

#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct FaultCounts {
    pub kill: u64,
    pub stop: u64,
    #[serde(rename = "continue")]
    pub cont: u64,
    pub restart: u64,
    pub died: u64,
    pub silent: u64,
    pub revived: u64,
    /// Answers dropped on receipt (each held its MRV's last valid command for that tick).
    #[serde(default)]
    pub dropped: u64,
    /// MRVs frozen for good after `faults.max_consecutive_drops` dropped or held answers in a row.
    #[serde(default)]
    pub faulty: u64,
    /// Runs of ticks on which an agent's step failed and it sent its last valid reply again
    /// (`events.csv`: `held`, one row per run of ticks).
    #[serde(default)]
    pub held: u64,
    /// Ticks of those runs, over all MRVs.
    #[serde(default)]
    pub held_ticks: u64,
    /// Planned restarts that did not bring the agent back (`events.csv`: `restart_failed`).
    #[serde(default)]
    pub restart_failed: u64,
    /// Agents killed for opening another MRV's port (`events.csv`: `intruder`).
    #[serde(default)]
    pub intruder: u64,
    /// Ports held by a process that is no agent of the run (`events.csv`: `stranger`).
    #[serde(default)]
    pub stranger: u64,
    /// The scenario's byzantine MRVs (`faults.byzantine_count`), ascending: the world played
    /// their lie.
    #[serde(default)]
    pub byzantine_ids: Vec<u32>,
    /// Agents that ended their run with another status than 0 (`events.csv`: `ended`).
    #[serde(default)]
    pub ended: u64,
    /// Which MRVs each of these happened to (each id once, ascending): what `runs.csv` counts.
    #[serde(default)]
    pub mrvs: FailedMrvs,
}

/// The MRVs of a run by what happened to their agents (`summary.json`'s `result.faults.mrvs`):
/// each id once per list, ascending.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct FailedMrvs {
    pub died: Vec<u32>,
    pub silent: Vec<u32>,
    pub faulty: Vec<u32>,
    pub held: Vec<u32>,
    pub dropped: Vec<u32>,
    pub restart_failed: Vec<u32>,
    pub intruder: Vec<u32>,
    pub stranger: Vec<u32>,
    pub ended: Vec<u32>,
    /// Restarted by the plan (`--restart-after`): not a failure, but a fresh agent.
    pub restarted: Vec<u32>,
    /// Every MRV with an unplanned agent failure of any kind above (`--strict` fails the run).
    pub failed: Vec<u32>,
}

impl FailedMrvs {
    /// Notes event `e` of MRV `e.agent`.
    fn note(&mut self, e: &world::Event) {
        use world::{EventKind as K, FaultAction as A};
        let list = match e.kind {
            K::Died => &mut self.died,
            K::Silent => &mut self.silent,
            K::Faulty => &mut self.faulty,
            K::Held => &mut self.held,
            K::Dropped => &mut self.dropped,
            K::RestartFailed => &mut self.restart_failed,
            K::Intruder => &mut self.intruder,
            K::Stranger => &mut self.stranger,
            K::Ended => &mut self.ended,
            K::Planned(A::Restart) => &mut self.restarted,
            K::Planned(_) | K::Byzantine(_) | K::Revived => return,
        };
        insert_sorted(list, e.agent);
        if e.kind.is_agent_failure() {
            insert_sorted(&mut self.failed, e.agent);
        }
    }
}

fn insert_sorted(v: &mut Vec<u32>, id: u32) {
    if let Err(at) = v.binary_search(&id) {
        v.insert(at, id);
    }
}

impl FaultCounts {
    pub fn count(&mut self, e: &world::Event) {
        use world::{EventKind as K, FaultAction as A};
        match e.kind {
            K::Held => {
                self.held += 1;
                self.held_ticks += e.ticks();
            }
            K::Byzantine(_) => self.byzantine_ids.push(e.agent),
            K::RestartFailed => self.restart_failed += 1,
            K::Intruder => self.intruder += 1,
            K::Stranger => self.stranger += 1,
            K::Planned(A::Kill) => self.kill += 1,
            K::Planned(A::Stop) => self.stop += 1,
            K::Planned(A::Continue) => self.cont += 1,
            K::Planned(A::Restart) => self.restart += 1,
            K::Died => self.died += 1,
            K::Silent => self.silent += 1,
            K::Revived => self.revived += 1,
            K::Dropped => self.dropped += 1,
            K::Faulty => self.faulty += 1,
            K::Ended => self.ended += 1,
        }
        self.mrvs.note(e);
    }
}

/// The deterministic result of a run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunResult {
    pub mrvs: usize,
    /// MRVs with an agent (not parked).
    pub agents: usize,
    /// Last tick simulated and its time.
    pub last_tick: u64,
    pub end_time: f64,
    /// MRVs within `arrival.radius` of the target at the end.
    pub arrived: usize,
    /// MRVs that were within the radius at some tick.
    pub ever_arrived: usize,
    pub arrived_ids: Vec<u32>,
    /// First time each MRV was within the radius (`null`: never).
    pub first_arrival_time: Vec<Option<f64>>,
    pub collisions: CollisionSummary,
    pub min_separation: Option<MinSeparation>,
    pub estimation: EstimationSummary,
    pub faults: FaultCounts,
    /// MRVs frozen (dead or silent agent) at the end.
    pub frozen_at_end: Vec<u32>,
    /// Messages between neighbours (`comms`); `null` when messages are off. (Always written:
    /// the Monte Carlo shards encode results with bincode, which cannot skip a field.)
    #[serde(default)]
    pub messages: Option<MessageSummary>,
}

/// `summary.json`'s `result.messages`: totals, then one entry per MRV id.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq, Default)]
pub struct MessageSummary {
    /// Messages put on the air (one per applied command that carried one).
    pub sent: u64,
    /// Deliveries (one per receiving neighbour and tick).
    pub delivered: u64,
    /// Deliveries lost to `comms.loss`.
    pub lost: u64,
    /// Per MRV: messages it sent, deliveries of its messages, of those lost, and messages it
    /// received.
    pub sent_by: Vec<u64>,
    pub delivered_from: Vec<u64>,
    pub lost_from: Vec<u64>,
    pub received_by: Vec<u64>,
}

impl MessageSummary {
    /// From the world's counts (`None` without messages).
    pub fn of(counts: &[world::MessageCounts]) -> Option<Self> {
        if counts.is_empty() {
            return None;
        }
        let col = |f: fn(&world::MessageCounts) -> u64| counts.iter().map(f).collect::<Vec<u64>>();
        let (sent_by, delivered_from, lost_from, received_by) =
            (col(|c| c.sent), col(|c| c.delivered), col(|c| c.lost), col(|c| c.received));
        Some(Self {
            sent: sent_by.iter().sum(),
            delivered: delivered_from.iter().sum(),
            lost: lost_from.iter().sum(),
            sent_by,
            delivered_from,
            lost_from,
            received_by,
        })
    }
}

/// What a run's result holds besides the world's accounting: who arrived, where the run
/// stopped, the estimation errors and the agents' faults.
#[derive(Debug, Clone)]
pub struct RunEnding {
    pub arrived_ids: Vec<u32>,
    pub last_tick: u64,
    pub dt: f64,
    pub agents: usize,
    pub estimation: EstimationSummary,
    pub faults: FaultCounts,
    pub frozen_at_end: Vec<u32>,
}

impl RunResult {
    pub fn new(acc: &Accounting, end: RunEnding) -> Self {
        let RunEnding { arrived_ids, last_tick, dt, agents, estimation, faults, frozen_at_end } = end;
        let t = |k: u64| time_text(k as f64 * dt);
        Self {
            mrvs: acc.first_arrival.len(),
            agents,
            last_tick,
            end_time: t(last_tick),
            arrived: arrived_ids.len(),
            ever_arrived: acc.ever,
            arrived_ids,
            first_arrival_time: acc.first_arrival.iter().map(|a| a.map(t)).collect(),
            collisions: CollisionSummary {
                contact_pairs: acc.collisions.contact_pairs.len(),
                overlap_pairs: acc.collisions.overlap_pairs.len(),
                contact_pair_ticks: acc.collisions.contact_pair_ticks,
                first_contact_time: acc.collisions.first_contact_tick.map(t),
                pairs: world::sorted_pairs(&acc.collisions.contact_pairs).into_iter().map(|(i, j)| [i, j]).collect(),
                start_contact_pairs: acc.collisions.start_contact_pairs.len(),
            },
            min_separation: acc.min_separation.map(|(d, k, i, j)| MinSeparation {
                distance: d,
                time: t(k),
                pair: [i, j],
            }),
            estimation,
            faults,
            frozen_at_end,
            messages: None,
        }
    }
}

/// Measurements of this execution (not reproducible).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Timing {
    pub wall_s: f64,
    pub ticks_per_s: f64,
    pub agent_ticks_per_s: f64,
}

/// The `timing` of a `summary.json`, read back; a file without it is refused naming it.
pub fn read_timing(path: &std::path::Path) -> anyhow::Result<Timing> {
    #[derive(Deserialize)]
    struct WithTiming {
        timing: Timing,
    }
    let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    let s: WithTiming = serde_json::from_str(&text)
        .map_err(|e| base::errors::bad_input(format!("{}: no `timing` of a summary.json ({e})", path.display())))?;
    Ok(s.timing)
}

/// Per-agent process figures of a multi-process run.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct AgentProcess {
    pub id: u32,
    pub pid: Option<u32>,
    pub ticks_answered: u64,
    /// Answers that came after the deadline (lockstep) or after their tick (real time).
    pub late: u64,
    /// Real time: ticks without a fresh command (the previous one was held).
    pub missed: u64,
    pub restarts: u32,
    /// How the process ended: `exit 0`, `signal 9`, `running`, `remote`.
    pub ended: String,
    /// Resident memory of the agent process once it had joined (KiB; `null` if unreadable).
    /// Most of it is the executable's text and libc, shared by every agent.
    pub rss_kib: Option<u64>,
    /// Proportional set size: the agent's fair share of the shared pages plus its own (KiB).
    pub pss_kib: Option<u64>,
    /// Pages only this agent holds (KiB).
    pub private_kib: Option<u64>,
    /// What ran it: `mrv-agent`, `swarm agent`, the `--agent-command` text, `external` (started
    /// by hand) or `remote` (on an agents host).
    pub program: String,
    /// Answers dropped on receipt (the MRV held its last valid command).
    pub dropped: u64,
    /// Wake events for this MRV beyond the first of each tick (a flood: see docs/faults.md).
    pub extra_wakes: u64,
    /// Commands whose declared values were not what the agent declared: recorded as missing,
    /// the commands applied (docs/your-agent.md, "Values and modes of your own"). Absent at 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub bad_values: u64,
    /// Ticks on which the agent said its step failed and sent its last valid reply again
    /// (`Command.held`; the MRV held its last valid command), and the runs of them.
    pub held_ticks: u64,
    pub held_runs: u64,
    /// How old the command applied to its MRV was, in ticks, over the ticks it was active.
    pub command_age: CommandAge,
}

/// The distribution of applied-command ages (`processes.command_age`, and per agent): 0 is a
/// command that answered the tick it was applied in; a held command (after a drop, or a late
/// answer in real time) is older.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct CommandAge {
    /// Ticks applied with each age (`"0"`, `"1"`, …; ages of 255 and more count as `"255"`).
    pub counts: BTreeMap<String, u64>,
    pub mean: f64,
    pub max: u64,
    /// Share of active ticks on a command older than 0.
    pub stale_share: f64,
    /// `counts` indexed by age (what `swarm mc` adds up over runs); not written.
    #[serde(skip)]
    pub histogram: Vec<u64>,
}

impl Processes {
    /// The run's command ages: every agent's added up.
    pub fn command_age_of(ages: &[Vec<u64>]) -> CommandAge {
        let mut all = vec![0u64; crate::writer::AGE_CAP + 1];
        for h in ages {
            for (a, c) in h.iter().enumerate() {
                all[a] += c;
            }
        }
        CommandAge::from_histogram(&all)
    }

    /// The drop reasons that happened, by name (`processes.dropped`).
    pub fn dropped_by_name(dropped: &BTreeMap<ipc::DropReason, u64>) -> BTreeMap<String, u64> {
        dropped.iter().filter(|(_, c)| **c > 0).map(|(r, c)| (r.name().to_string(), *c)).collect()
    }
}

impl CommandAge {
    /// From a histogram indexed by age.
    pub fn from_histogram(h: &[u64]) -> Self {
        let total: u64 = h.iter().sum();
        let weighted: u64 = h.iter().enumerate().map(|(a, c)| a as u64 * c).sum();
        Self {
            counts: h.iter().enumerate().filter(|(_, c)| **c > 0).map(|(a, c)| (a.to_string(), *c)).collect(),
            mean: if total > 0 { weighted as f64 / total as f64 } else { 0.0 },
            max: h.iter().rposition(|c| *c > 0).unwrap_or(0) as u64,
            stale_share: if total > 0 { (total - h.first().copied().unwrap_or(0)) as f64 / total as f64 } else { 0.0 },
            histogram: h.to_vec(),
        }
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Processes {
    pub mode: String,
    pub run_id: String,
    pub wake: String,
    /// What ran the spawned agents without an `--agent-command`: `mrv-agent` (the lean
    /// executable) or `swarm agent`; `--agent-command` when every agent came from one (each
    /// agent's `program` says which).
    pub agent_executable: String,
    /// The applied-command ages of every agent together.
    pub command_age: CommandAge,
    /// Agent events that a script can fail on (`--strict`): unplanned deaths, silences,
    /// faulty agents and dropped answers.
    pub unplanned_failures: u64,
    /// How the agents' processes are kept apart from each other's memory (docs/faults.md).
    pub isolation: Isolation,
    pub startup_s: f64,
    pub agents: Vec<AgentProcess>,
    /// Commands dropped on receipt, by reason.
    pub dropped: BTreeMap<String, u64>,
    /// Second publishers that tried to speak for an agent and were refused.
    pub refused_publishers: u64,
    /// The first of `bridges` (kept for scripts written when a run had at most one).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bridge: Option<BridgeInfo>,
    /// The Zenoh bridges to agents on other hosts, one per `--remote-agents … --listen …`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub bridges: Vec<BridgeInfo>,
    /// Real time only: how well the world itself kept its clock.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub realtime: Option<RealtimeInfo>,
}

/// `processes.isolation` of `summary.json`: what keeps one agent out of another MRV's shared
/// memory.
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Isolation {
    /// Every agent runs as the world's user: the world finds and kills a process that opens
    /// another MRV's iceoryx2 port, but one that maps another MRV's shared-memory file by its
    /// name, with no port, can read and rewrite that MRV's samples and commands unseen.
    SharedUser,
    /// As [`Isolation::SharedUser`], and the world guards each MRV's shared-memory files
    /// (fanotify, a world run as root): an open of one by any process but the world and the
    /// MRV's own agent is refused, and the opener named (an agent is killed as an intruder).
    Guarded,
}

impl Isolation {
    /// The line the world says once at the start of a run whose agents it spawned, if any.
    pub fn notice(self) -> Option<&'static str> {
        match self {
            Isolation::SharedUser => Some(
                "agents share one user: an agent can map another's shared memory; see docs/faults.md#what-remains-possible",
            ),
            Isolation::Guarded => None,
        }
    }
}

/// `processes.realtime` of `summary.json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RealtimeInfo {
    /// `--realtime`.
    pub speedup: f64,
    /// The wall-clock tick, `dt / speedup` (ms).
    pub period_ms: f64,
    /// Ticks the world started more than half a period late (its own core was taken), after
    /// which it shifted its schedule instead of shortening the next ticks.
    pub overruns: u64,
    /// The total and the largest of those shifts (ms).
    pub slip_ms: f64,
    pub max_slip_ms: f64,
}

/// One of `processes.bridges` of `summary.json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct BridgeInfo {
    /// The endpoint the bridge listened on.
    pub listen: String,
    /// The agents behind it.
    pub agents: Vec<u32>,
    /// How often it ended and was restarted during the run.
    pub restarts: u32,
}

/// One run's `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub format: u32,
    /// False when the run was interrupted: what is here is what had been computed.
    pub complete: bool,
    pub scenario: String,
    pub variant: Option<String>,
    pub origin: String,
    pub seed: u64,
    pub build: String,
    pub engine: String,
    pub result: RunResult,
    pub parameters: serde_json::Value,
    pub timing: Timing,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub processes: Option<Processes>,
    /// `--ros2`: the node, its tokens and what publishing cost (`output::ros2::Ros2Info`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ros2: Option<serde_json::Value>,
    /// What the agents declared of their own (values and modes); absent when none did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub telemetry: Option<Telemetry>,
}

/// `summary.json`'s `telemetry`: each distinct declaration once, with the MRVs that made it,
/// and each declared value summarised over the run.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Telemetry {
    pub declarations: Vec<DeclarationGroup>,
    pub values: Vec<ValueSummary>,
}

/// One declared value over a run (the columns `value_<name>_last`, `_mean` and `_max` of Monte
/// Carlo's `runs.csv`): per MRV that gave it at some tick, its last value, its mean over the
/// ticks it gave one and its largest, each averaged over those MRVs (`null`: no MRV gave one).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ValueSummary {
    pub name: String,
    pub unit: String,
    /// MRVs that gave it at some tick.
    pub mrvs: usize,
    pub last: Option<f64>,
    pub mean: Option<f64>,
    pub max: Option<f64>,
}

/// One MRV's running figures of one value (NaN: not given that tick, not counted).
#[derive(Debug, Clone, Copy, Default)]
pub struct ValueAcc {
    n: u64,
    sum: f64,
    last: f64,
    max: f64,
}

impl ValueAcc {
    pub fn add(&mut self, v: f64) {
        if v.is_nan() {
            return;
        }
        self.max = if self.n == 0 { v } else { self.max.max(v) };
        self.n += 1;
        self.sum += v;
        self.last = v;
    }
}

impl ValueSummary {
    /// The value `name` from each MRV's running figures (`None` where it does not declare it).
    pub fn of<'a>(name: &str, unit: &str, per_mrv: impl Iterator<Item = Option<&'a ValueAcc>>) -> Self {
        let given: Vec<&ValueAcc> = per_mrv.flatten().filter(|a| a.n > 0).collect();
        let avg = |f: &dyn Fn(&ValueAcc) -> f64| {
            (!given.is_empty()).then(|| given.iter().map(|a| f(a)).sum::<f64>() / given.len() as f64)
        };
        Self {
            name: name.to_string(),
            unit: unit.to_string(),
            mrvs: given.len(),
            last: avg(&|a| a.last),
            mean: avg(&|a| a.sum / a.n as f64),
            max: avg(&|a| a.max),
        }
    }
}

/// One declaration and the MRVs whose agents made it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DeclarationGroup {
    pub mrvs: Vec<u32>,
    /// Name and unit of each value, in the order the commands carry them (and `telemetry.csv`'s
    /// columns).
    pub values: Vec<ipc::Channel>,
    /// The agent's own modes with the `Command.mode` value each has.
    pub modes: Vec<DeclaredMode>,
}

/// A mode of an agent's own.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DeclaredMode {
    pub name: String,
    pub value: u8,
}

impl Telemetry {
    /// The summary of `d` with each value's figures from `acc` (per MRV, per declared value);
    /// `None` when no agent declared anything.
    pub fn of(d: &recording::RunDeclarations, acc: &[Vec<ValueAcc>]) -> Option<Self> {
        let values =
            d.columns()
                .iter()
                .map(|c| {
                    let per_mrv = d.mrvs.iter().zip(acc).map(|(decl, a)| {
                        decl.as_ref().and_then(|decl| decl.value_index(&c.name)).and_then(|k| a.get(k))
                    });
                    ValueSummary::of(&c.name, &c.unit, per_mrv)
                })
                .collect();
        let mut groups: Vec<(ipc::Declared, Vec<u32>)> = Vec::new();
        for (i, decl) in d.mrvs.iter().enumerate() {
            let Some(decl) = decl else { continue };
            match groups.iter_mut().find(|(g, _)| g == decl) {
                Some((_, ids)) => ids.push(i as u32),
                None => groups.push((decl.clone(), vec![i as u32])),
            }
        }
        (!groups.is_empty()).then(|| Self {
            values,
            declarations: groups
                .into_iter()
                .map(|(decl, mrvs)| DeclarationGroup {
                    mrvs,
                    modes: decl
                        .modes
                        .iter()
                        .map(|m| DeclaredMode { name: m.clone(), value: decl.mode(m).unwrap_or_default() })
                        .collect(),
                    values: decl.values,
                })
                .collect(),
        })
    }
}

/// Which MRVs one variant brought to the target and the other did not.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Difference {
    pub with: String,
    pub without: String,
    /// Arrived (at some tick) in `with` but never in `without`: for Fig. 10, the MRVs for which
    /// cooperation made the difference.
    pub arrived_only_with: Vec<u32>,
    pub arrived_only_without: Vec<u32>,
    pub arrived_in_both: Vec<u32>,
}

impl Difference {
    pub fn between(with: (&str, &RunResult), without: (&str, &RunResult)) -> Self {
        let ever = |r: &RunResult| -> Vec<bool> { r.first_arrival_time.iter().map(Option::is_some).collect() };
        let (a, b) = (ever(with.1), ever(without.1));
        let pick = |f: &dyn Fn(bool, bool) -> bool| -> Vec<u32> {
            (0..a.len().min(b.len())).filter(|&i| f(a[i], b[i])).map(|i| i as u32).collect()
        };
        Self {
            with: with.0.to_string(),
            without: without.0.to_string(),
            arrived_only_with: pick(&|x, y| x && !y),
            arrived_only_without: pick(&|x, y| !x && y),
            arrived_in_both: pick(&|x, y| x && y),
        }
    }
}

/// The top-level `summary.json` of a scenario with variants.
#[derive(Debug, Clone, Serialize)]
pub struct ComparisonSummary {
    pub format: u32,
    pub complete: bool,
    pub scenario: String,
    pub seed: u64,
    pub build: String,
    pub engine: String,
    pub variants: BTreeMap<String, RunResult>,
    /// First variant against second (e.g. cooperation against no cooperation).
    pub difference: Option<Difference>,
    pub wall_s: f64,
}

/// Serde's test for a count left out of `summary.json` while it is 0.
fn is_zero(n: &u64) -> bool {
    *n == 0
}
