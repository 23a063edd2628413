//! `swarm replay`'s world side: where a variant's schedule is, the check of every replayed
//! frame against the recorded one (the first agent whose answer differs is named), and the
//! comparison of the replay's files with the run's.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};

use base::errors::bad_input;
use recording::{Frame, FrameObserver, RecordingReader};
use runtime::replay::{ReplayPlan, ReplayStops};
use runtime::schedule::{FILE_NAME, Schedule};

/// What `swarm replay` asks of one run.
#[derive(Debug, Clone)]
pub struct ReplayRequest {
    /// The real-time run's folder (a variant's `schedule.bin` in `RUN/<variant>/`).
    pub source: PathBuf,
    /// `--until TICK`.
    pub until: Option<u64>,
    /// `--on-divergence stop`: end the replay at the first tick whose frame differs.
    pub stop_on_divergence: bool,
    /// Set when a replayed frame differed from the recorded one (for the exit status).
    pub diverged: Arc<AtomicBool>,
}

impl ReplayRequest {
    /// The folder of variant `variant` in the recorded run: its sub-folder when the run had
    /// several, else the run's folder.
    pub fn variant_dir(&self, variant: Option<&str>) -> PathBuf {
        match variant {
            Some(v) if self.source.join(v).join(FILE_NAME).is_file() => self.source.join(v),
            _ => self.source.clone(),
        }
    }

    /// Refuses a schedule that is not this folder's run's: its run id against the one
    /// `summary.json` beside it names (a schedule copied from another run would otherwise be
    /// replayed and its differences blamed on the agents).
    pub fn check_belongs(&self, variant: Option<&str>, schedule: &Schedule) -> Result<()> {
        let dir = self.variant_dir(variant);
        let summary = dir.join("summary.json");
        let text = std::fs::read_to_string(&summary).map_err(|e| {
            bad_input(format!("{}: {e}; a recorded run folder has one beside {FILE_NAME}", summary.display()))
        })?;
        let doc: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| bad_input(format!("{}: not a summary ({e})", summary.display())))?;
        let run = doc["processes"]["run_id"].as_str().unwrap_or_default();
        if run != schedule.run_id {
            return Err(bad_input(format!(
                "{}: the schedule of run `{}`, but {} is run `{run}`'s: another run's schedule, not this one's",
                dir.join(FILE_NAME).display(),
                schedule.run_id,
                summary.display()
            )));
        }
        Ok(())
    }

    /// The schedule of variant `variant`.
    pub fn schedule(&self, variant: Option<&str>) -> Result<Schedule> {
        let path = self.variant_dir(variant).join(FILE_NAME);
        if !path.is_file() {
            return Err(bad_input(format!(
                "{}: not found; a real-time run (`swarm run --realtime S`) writes one per variant",
                path.display()
            )));
        }
        Schedule::read(&path).map_err(|e| bad_input(e.to_string()))
    }
}

/// A replay's schedule, indexed, where it stops, and the check of its frames: what the world
/// process runs a replay under.
pub(crate) struct Replaying {
    pub(crate) plan: ReplayPlan,
    pub(crate) stops: ReplayStops,
    pub(crate) ended: Vec<(u32, String)>,
    pub(crate) divergence: Option<Divergence>,
}

impl Replaying {
    /// The schedule of `variant`, checked against this run's scenario (its hash, its MRVs and
    /// ticks `(mrvs, ticks)`) and the run whose folder it is in, and the recorded frames to
    /// check the replay's against (none when the run kept no `run.bin`).
    pub(crate) fn new(
        r: &ReplayRequest,
        variant: Option<&str>,
        scenario_hash: u64,
        (mrvs, ticks): (usize, u64),
        quiet: bool,
    ) -> Result<Self> {
        let schedule = r.schedule(variant)?;
        let path = r.variant_dir(variant).join(FILE_NAME);
        r.check_belongs(variant, &schedule)?;
        if let Some(last) = schedule.last_tick
            && last > ticks
        {
            return Err(bad_input(format!(
                "{}: damaged schedule: last_tick {last}, after the scenario's last tick {ticks}",
                path.display()
            )));
        }
        if schedule.scenario_hash != scenario_hash {
            return Err(bad_input(format!(
                "{}: recorded for scenario hash {:016x}, this replay's scenario hashes to {scenario_hash:016x} (the scenario file, a --set or the build's defaults changed since the run)",
                path.display(),
                schedule.scenario_hash,
            )));
        }
        if schedule.mrvs != mrvs as u32 {
            return Err(bad_input(format!(
                "{}: {} MRVs recorded, the scenario has {mrvs}",
                path.display(),
                schedule.mrvs
            )));
        }
        let plan = ReplayPlan::new(&schedule).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
        let stops = ReplayStops { until: r.until, halt: Default::default() };
        let dir = r.variant_dir(variant);
        let divergence = Divergence::open(&dir, r.stop_on_divergence, stops.halt.clone(), r.diverged.clone())?;
        if divergence.is_none() && !quiet {
            tracing::info!(
                "replay: the run kept no run.bin, so frames are not checked as they come; the files are compared at the end"
            );
        }
        Ok(Self { plan, stops, ended: schedule.ended, divergence })
    }
}

/// Compares every frame the replay records with the recorded run's frame of the same tick;
/// names, once each, the MRVs whose frames differ, the first of them as the agent whose answer
/// differs.
pub struct Divergence {
    recorded: RecordingReader,
    next: Option<Frame>,
    path: PathBuf,
    named: Vec<bool>,
    first: Option<u64>,
    later: u32,
    stop: bool,
    halt: Arc<AtomicBool>,
    diverged: Arc<AtomicBool>,
}

impl Divergence {
    /// The check against `dir/run.bin`; `None` when the run kept no recording (`output.recording
    /// = false`: then only the files are compared, at the end).
    pub fn open(dir: &Path, stop: bool, halt: Arc<AtomicBool>, diverged: Arc<AtomicBool>) -> Result<Option<Self>> {
        let path = dir.join("run.bin");
        if !path.is_file() {
            return Ok(None);
        }
        let recorded =
            RecordingReader::open(&path).with_context(|| "reading the recorded run to check the replay against")?;
        let n = recorded.header.mrvs as usize;
        Ok(Some(Self {
            recorded,
            next: None,
            path,
            named: vec![false; n],
            first: None,
            later: 0,
            stop,
            halt,
            diverged,
        }))
    }

    /// The recorded frame of tick `tick`, if the recording has one.
    fn recorded(&mut self, tick: u64) -> Result<Option<Frame>> {
        loop {
            if self.next.as_ref().is_some_and(|f| f.tick >= tick) {
                break;
            }
            match self.recorded.next_frame()? {
                Some(f) => self.next = Some(f),
                None => {
                    self.next = None;
                    return Ok(None);
                }
            }
        }
        Ok(self.next.take_if(|f| f.tick == tick))
    }
}

impl FrameObserver for Divergence {
    fn frame(&mut self, f: &Frame) -> Result<()> {
        let Some(r) = self.recorded(f.tick)? else { return Ok(()) };
        let mut differ: Vec<(u32, bool)> = Vec::new();
        for (i, (a, b)) in f.mrvs.iter().zip(r.mrvs.iter()).enumerate() {
            if a != b {
                // Its own answer (estimate, rates, mode, beacon), or only its pose.
                let answer = a.estimate != b.estimate
                    || a.track_rates != b.track_rates
                    || a.mode != b.mode
                    || a.beacon != b.beacon
                    || a.covariance != b.covariance;
                differ.push((i as u32, answer));
            }
        }
        let messages_differ = f.messages != r.messages;
        if differ.is_empty() && !messages_differ {
            return Ok(());
        }
        self.diverged.store(true, Ordering::Relaxed);
        let tick = f.tick;
        let t = f.time;
        if self.first.is_none() {
            self.first = Some(tick);
            let agents: Vec<String> = differ.iter().filter(|d| d.1).map(|d| d.0.to_string()).collect();
            // The MRV shown: the first whose agent's answer differs, else the first that differs.
            let (i, _) = differ.iter().copied().find(|d| d.1).or(differ.first().copied()).unwrap_or((0, false));
            let (a, b) = (&f.mrvs[i as usize], &r.mrvs[i as usize]);
            if agents.is_empty() {
                tracing::warn!(
                    "replay: tick {tick} (t = {t:.1} s): MRV {i}'s pose differs from {} (the world's state, not an agent's answer{})",
                    self.path.display(),
                    if messages_differ { "; the messages differ too" } else { "" }
                );
            } else {
                tracing::warn!(
                    "replay: tick {tick} (t = {t:.1} s): the answer of agent{} {} differs from the recording {} (MRV {i}: estimate {:?} vs {:?}, track rates {:?} vs {:?}): not a function of its samples alone (a clock, its own random source, or a changed program); {}",
                    if agents.len() == 1 { "" } else { "s" },
                    agents.join(", "),
                    self.path.display(),
                    a.estimate,
                    b.estimate,
                    a.track_rates,
                    b.track_rates,
                    if self.stop {
                        "the replay stops here (--on-divergence stop)"
                    } else {
                        "the replay goes on with the new answers"
                    }
                );
            }
            if self.stop {
                self.halt.store(true, Ordering::Relaxed);
            }
        }
        for (i, _) in differ {
            if !std::mem::replace(&mut self.named[i as usize], true) && Some(tick) != self.first {
                self.later += 1;
            }
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<()> {
        if self.later > 0 {
            tracing::warn!(
                "replay: {} more MRVs differ after tick {} (their samples changed with the swarm's)",
                self.later,
                self.first.unwrap_or_default()
            );
        }
        Ok(())
    }
}

/// The files a replay must reproduce byte for byte.
pub const REPRODUCED: [&str; 4] = ["txy", "est_txy", "arrived", "events.csv"];

/// What differs between the recorded variant folder `recorded` and the replay's `replayed`:
/// the files of [`REPRODUCED`] byte for byte and `summary.json`'s `result`; empty when
/// nothing does.
pub fn differences(recorded: &Path, replayed: &Path) -> Result<Vec<String>> {
    let mut out = Vec::new();
    for name in REPRODUCED {
        let (a, b) = (recorded.join(name), replayed.join(name));
        if !a.exists() && !b.exists() {
            continue; // not written by this scenario (`output.tracks = false`)
        }
        let a = std::fs::read(&a).with_context(|| format!("reading {}", a.display()))?;
        let b = std::fs::read(&b).with_context(|| format!("reading {}", b.display()))?;
        if a != b {
            let line = first_differing_line(&a, &b);
            out.push(format!("{name} (from line {line})"));
        }
    }
    let result = |dir: &Path| -> Result<serde_json::Value> {
        let p = dir.join("summary.json");
        let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
        Ok(v.get("result").cloned().unwrap_or_default())
    };
    if result(recorded)? != result(replayed)? {
        out.push("summary.json's result".into());
    }
    Ok(out)
}

/// The 1-based number of the first line where `a` and `b` differ.
fn first_differing_line(a: &[u8], b: &[u8]) -> usize {
    let at = a.iter().zip(b).position(|(x, y)| x != y).unwrap_or(a.len().min(b.len()));
    1 + a[..at].iter().filter(|&&c| c == b'\n').count()
}
