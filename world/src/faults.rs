//! Fault plans: which agent is killed, frozen or restarted at which simulated time.
//!
//! In lockstep every planned fault is applied at a tick boundary (the first tick at or after its
//! time), so a run with faults is as reproducible as one without.

use model::rng::{Stream, stream_rng};
use model::{Failures, InitialConditions, Scenario};

/// What happens to an agent at a tick boundary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FaultAction {
    /// SIGKILL (in-process: the agent is dropped). The MRV freezes at once.
    Kill,
    /// SIGSTOP (in-process: the agent stops answering). Found silent at the deadline.
    Stop,
    /// SIGCONT: the stopped agent resumes and is waited for again.
    Continue,
    /// Respawn a killed agent with a fresh filter.
    Restart,
}

impl FaultAction {
    pub fn name(self) -> &'static str {
        match self {
            Self::Kill => "kill",
            Self::Stop => "stop",
            Self::Continue => "continue",
            Self::Restart => "restart",
        }
    }

    /// The order that carries this fault to a remote agent's host (`ipc::Kind::Order`).
    pub fn order(self) -> ipc::Order {
        match self {
            Self::Kill => ipc::Order::Kill,
            Self::Stop => ipc::Order::Stop,
            Self::Continue => ipc::Order::Continue,
            Self::Restart => ipc::Order::Restart,
        }
    }

    /// The fault an order asks for.
    pub fn from_order(o: ipc::Order) -> Self {
        match o {
            ipc::Order::Kill => Self::Kill,
            ipc::Order::Stop => Self::Stop,
            ipc::Order::Continue => Self::Continue,
            ipc::Order::Restart => Self::Restart,
        }
    }
}

/// One fault at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct PlannedFault {
    pub tick: u64,
    pub id: u32,
    pub action: FaultAction,
}

/// Why a fault flag was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultPlanError {
    #[error("{flag} {spec}: {message}")]
    Spec { flag: String, spec: String, message: String },
}

/// A fault as written on the command line, before random choices and times are resolved.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultSpec {
    /// `I@T`, or `random:K@T`.
    Kill { who: Who, at: f64 },
    /// `I@T1..T2`.
    Freeze { id: u32, from: f64, to: f64 },
}

#[derive(Debug, Clone, PartialEq)]
pub enum Who {
    Id(u32),
    Random(u32),
}

/// The resolved plan of a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultPlan {
    /// Sorted by tick.
    pub faults: Vec<PlannedFault>,
    /// Respawn a killed (or dead) agent this many ticks later.
    pub restart_after_ticks: Option<u64>,
}

fn spec_err(flag: &str, spec: &str, message: impl Into<String>) -> FaultPlanError {
    FaultPlanError::Spec { flag: flag.into(), spec: spec.into(), message: message.into() }
}

fn time(flag: &str, spec: &str, t: &str) -> Result<f64, FaultPlanError> {
    match t.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(spec_err(flag, spec, format!("time `{t}`: expected seconds ≥ 0"))),
    }
}

fn id(flag: &str, spec: &str, s: &str) -> Result<u32, FaultPlanError> {
    s.trim().parse::<u32>().map_err(|_| spec_err(flag, spec, format!("agent `{s}`: expected an MRV id (integer ≥ 0)")))
}

/// Parses a kill spec: `I@T` or `random:K@T`.
pub fn parse_kill(flag: &str, spec: &str) -> Result<FaultSpec, FaultPlanError> {
    let (who, at) = spec.split_once('@').ok_or_else(|| spec_err(flag, spec, "expected I@T or random:K@T"))?;
    if at.contains("..") {
        return Err(spec_err(flag, spec, "a kill takes one time I@T (use --freeze I@T1..T2 for an interval)"));
    }
    let at = time(flag, spec, at)?;
    let who = match who.strip_prefix("random:") {
        Some(k) => Who::Random(
            k.trim()
                .parse::<u32>()
                .ok()
                .filter(|k| *k > 0)
                .ok_or_else(|| spec_err(flag, spec, format!("`{k}`: expected a count ≥ 1")))?,
        ),
        None => Who::Id(id(flag, spec, who)?),
    };
    Ok(FaultSpec::Kill { who, at })
}

/// Parses a freeze spec: `I@T1..T2`, or `I@T` / `random:K@T` for a freeze that never ends
/// (in-process, the twin of a kill).
pub fn parse_freeze(flag: &str, spec: &str) -> Result<FaultSpec, FaultPlanError> {
    if spec.starts_with("random:") && !spec.contains("..") {
        return parse_kill(flag, spec);
    }
    let (who, range) = spec.split_once('@').ok_or_else(|| spec_err(flag, spec, "expected I@T1..T2"))?;
    let who = id(flag, spec, who)?;
    match range.split_once("..") {
        Some((a, b)) => {
            let (from, to) = (time(flag, spec, a)?, time(flag, spec, b)?);
            if to <= from {
                return Err(spec_err(flag, spec, format!("the freeze must end after it starts ({to} ≤ {from})")));
            }
            Ok(FaultSpec::Freeze { id: who, from, to })
        }
        None => Ok(FaultSpec::Kill { who: Who::Id(who), at: time(flag, spec, range)? }),
    }
}

/// The first tick at or after simulated time `t`.
pub fn tick_at(t: f64, dt: f64) -> u64 {
    ((t / dt) - 1e-9).ceil().max(0.0) as u64
}

/// The crashes and hangs the scenario's `faults.crash_fraction` and `hang_fraction` draw, as
/// planned kills, stops and continues (none when both are 0).
fn drawn_faults(s: &Scenario, agent_ids: &[u32]) -> Vec<PlannedFault> {
    let drawn = Failures::draw(s, agent_ids);
    let mut out = Vec::with_capacity(drawn.crashes.len() + 2 * drawn.hangs.len());
    for c in &drawn.crashes {
        out.push(PlannedFault { tick: tick_at(c.at, s.dt), id: c.id, action: FaultAction::Kill });
    }
    for h in &drawn.hangs {
        let from = tick_at(h.from, s.dt);
        out.push(PlannedFault { tick: from, id: h.id, action: FaultAction::Stop });
        if let Some(to) = h.to {
            out.push(PlannedFault { tick: tick_at(to, s.dt).max(from + 1), id: h.id, action: FaultAction::Continue });
        }
    }
    out
}

/// The plan of a run given no fault flags: the failures its scenario draws.
pub fn scenario_plan(s: &Scenario, ic: &InitialConditions) -> FaultPlan {
    resolve(&[], None, s, ic).expect("a plan without specs or restarts cannot be refused")
}

/// Resolves specs against a scenario (and adds the failures its `faults` keys draw): checks ids and times, draws random victims from the
/// seed, and converts times to ticks.
pub fn resolve(
    specs: &[(String, FaultSpec)],
    restart_after: Option<f64>,
    s: &Scenario,
    ic: &InitialConditions,
) -> Result<FaultPlan, FaultPlanError> {
    let n = ic.mrvs.len() as u32;
    let agent_ids: Vec<u32> = (0..n).filter(|&i| !ic.mrvs[i as usize].parked).collect();
    let check_id = |flag: &str, spec: &str, i: u32| -> Result<(), FaultPlanError> {
        if i >= n {
            return Err(spec_err(
                flag,
                spec,
                format!("agent {i} does not exist: this run has MRVs 0..{}", n.saturating_sub(1)),
            ));
        }
        if ic.mrvs[i as usize].parked {
            return Err(spec_err(flag, spec, format!("MRV {i} is parked and has no agent")));
        }
        Ok(())
    };
    let check_time = |flag: &str, spec: &str, t: f64| -> Result<(), FaultPlanError> {
        if t > s.duration {
            return Err(spec_err(flag, spec, format!("time {t} is after the end of the run ({} s)", s.duration)));
        }
        Ok(())
    };
    let mut rng = stream_rng(s.seed, Stream::FaultPlan);
    let mut faults = Vec::new();
    for (flag, spec) in specs {
        let text = format!("{spec:?}");
        match spec {
            FaultSpec::Kill { who, at } => {
                check_time(flag, &text, *at)?;
                let tick = tick_at(*at, s.dt);
                match who {
                    Who::Id(i) => {
                        check_id(flag, &text, *i)?;
                        faults.push(PlannedFault { tick, id: *i, action: FaultAction::Kill });
                    }
                    Who::Random(k) => {
                        if *k as usize > agent_ids.len() {
                            return Err(spec_err(
                                flag,
                                &text,
                                format!("cannot choose {k} of {} agents", agent_ids.len()),
                            ));
                        }
                        for id in model::failures::choose(&mut agent_ids.clone(), *k as usize, &mut rng) {
                            faults.push(PlannedFault { tick, id, action: FaultAction::Kill });
                        }
                    }
                }
            }
            FaultSpec::Freeze { id, from, to } => {
                check_id(flag, &text, *id)?;
                check_time(flag, &text, *from)?;
                check_time(flag, &text, *to)?;
                let (a, b) = (tick_at(*from, s.dt), tick_at(*to, s.dt));
                if b <= a {
                    return Err(spec_err(flag, &text, format!("the freeze is shorter than one step dt = {}", s.dt)));
                }
                faults.push(PlannedFault { tick: a, id: *id, action: FaultAction::Stop });
                faults.push(PlannedFault { tick: b, id: *id, action: FaultAction::Continue });
            }
        }
    }
    faults.extend(drawn_faults(s, &agent_ids));
    faults.sort();
    faults.dedup();
    let restart_after_ticks = match restart_after {
        None => None,
        Some(t) if t.is_finite() && t > 0.0 => Some(tick_at(t, s.dt).max(1)),
        Some(t) => {
            return Err(spec_err("--restart-after", &t.to_string(), "expected seconds > 0"));
        }
    };
    Ok(FaultPlan { faults, restart_after_ticks })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(specs: &[(&str, &str)]) -> Result<FaultPlan, FaultPlanError> {
        let s = Scenario::default();
        let ic = InitialConditions::generate(&s);
        let parsed: Vec<(String, FaultSpec)> = specs
            .iter()
            .map(|(f, v)| {
                let spec = if *f == "--kill" { parse_kill(f, v) } else { parse_freeze(f, v) };
                spec.map(|sp| (f.to_string(), sp))
            })
            .collect::<Result<_, _>>()?;
        resolve(&parsed, None, &s, &ic)
    }

    #[test]
    fn bad_specs_are_refused_by_name() {
        let e = plan(&[("--kill", "99@10")]).unwrap_err().to_string();
        assert!(e.contains("--kill") && e.contains("agent 99 does not exist"), "{e}");
        let e = plan(&[("--kill", "3@-1")]).unwrap_err().to_string();
        assert!(e.contains("time `-1`"), "{e}");
        let e = plan(&[("--freeze", "2@50..40")]).unwrap_err().to_string();
        assert!(e.contains("must end after it starts"), "{e}");
        let e = plan(&[("--kill", "3@1000")]).unwrap_err().to_string();
        assert!(e.contains("after the end"), "{e}");
        assert!(plan(&[("--kill", "3")]).is_err());
        assert!(plan(&[("--kill", "random:0@3")]).is_err());
    }

    #[test]
    fn random_kills_are_distinct_and_seeded() {
        let a = plan(&[("--kill", "random:10@20")]).expect("valid");
        assert_eq!(a.faults.len(), 10);
        let mut ids: Vec<u32> = a.faults.iter().map(|f| f.id).collect();
        ids.dedup();
        assert_eq!(ids.len(), 10);
        assert_eq!(a, plan(&[("--kill", "random:10@20")]).expect("valid"));
        assert!(a.faults.iter().all(|f| f.tick == 50));
    }

    #[test]
    fn drawn_crashes_and_hangs_become_planned_faults() {
        let mut s = Scenario::default();
        s.faults.crash_fraction = 0.1;
        s.faults.hang_fraction = 0.1;
        s.faults.hang_seconds = [5.0, 5.0];
        let ic = InitialConditions::generate(&s);
        let p = scenario_plan(&s, &ic);
        let of = |a| p.faults.iter().filter(|f| f.action == a).count();
        assert_eq!((of(FaultAction::Kill), of(FaultAction::Stop)), (4, 4));
        for stop in p.faults.iter().filter(|f| f.action == FaultAction::Stop) {
            if let Some(c) = p.faults.iter().find(|f| f.action == FaultAction::Continue && f.id == stop.id) {
                assert!(c.tick >= stop.tick + 12 && c.tick <= stop.tick + 13, "a 5 s hang at dt 0.4: {stop:?} {c:?}");
            }
        }
        assert_eq!(p, scenario_plan(&s, &ic), "drawn from the seed");
        assert!(scenario_plan(&Scenario::default(), &ic).faults.is_empty());
    }

    #[test]
    fn times_map_to_the_first_tick_at_or_after() {
        assert_eq!(tick_at(0.0, 0.4), 0);
        assert_eq!(tick_at(0.4, 0.4), 1);
        assert_eq!(tick_at(0.41, 0.4), 2);
        assert_eq!(tick_at(100.0, 0.4), 250);
    }
}
