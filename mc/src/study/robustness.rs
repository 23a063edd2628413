//! `swarm study`: what latency, loss, failures and real concurrency do to cooperation.
//!
//! In-process (200 runs per condition at the page's default): one variable at a time from the
//! report's Fig. 10 run, three arms (cooperation, no cooperation, cooperation with the Gaussian
//! sum under range + compass). Real processes: the cooperation run in real time at each
//! speed-up of [`StudyOptions::realtime_speeds`](super::StudyOptions), as many runs as fit in
//! the budget, with the in-process control delay that matches the measured command ages.

use std::fmt::Write as _;
use std::time::Instant;

use anyhow::Result;
use outputs::table::Table;

use super::{Part, Study, StudySection};
use crate::processes::run_realtime_and_replay;
use crate::report::{ConditionSummary, Stat, summarise};
use crate::{Condition, run_all};
use outputs::figures::charts::{Band, Degradation, degradation};
use runner::scenario_source::builtin;

/// What latency, loss, failures and real concurrency do to cooperation.
pub struct Robustness;

/// One swept variable: its key, the values beyond the shared base (where the key is at its
/// default), extra keys set with it, and its unit.
struct Variable {
    key: &'static str,
    label: &'static str,
    values: &'static [&'static str],
    with: &'static [&'static str],
    unit: &'static str,
}

const VARIABLES: &[Variable] = &[
    Variable {
        key: "sensing.delay_ticks",
        label: "sensing delay",
        values: &["2", "5", "10", "25"],
        with: &[],
        unit: "ticks of 0.4 s",
    },
    Variable {
        key: "control.delay_ticks",
        label: "control delay",
        values: &["2", "5", "10", "25"],
        with: &[],
        unit: "ticks of 0.4 s",
    },
    Variable {
        key: "sensing.neighbour_loss",
        label: "neighbour loss",
        values: &["0.25", "0.5", "0.75", "0.9"],
        with: &[],
        unit: "probability per neighbour and tick",
    },
    Variable {
        key: "faults.crash_fraction",
        label: "crashed fraction",
        values: &["0.1", "0.25", "0.5"],
        with: &[],
        unit: "of the agents, at uniform times",
    },
    Variable {
        key: "faults.hang_fraction",
        label: "frozen fraction",
        values: &["0.1", "0.25", "0.5"],
        with: &[],
        unit: "of the agents, 10-60 s each",
    },
    Variable {
        key: "faults.byzantine_count",
        label: "byzantine, always on",
        values: &["1", "2", "5", "10"],
        with: &[],
        unit: "agents",
    },
    Variable {
        key: "faults.byzantine_count",
        label: "byzantine, on when blind",
        values: &["1", "2", "5", "10"],
        with: &["faults.byzantine_lie=\"blind_on\""],
        unit: "agents",
    },
];

/// The three in-process arms: name, fig10 variant, extra keys.
const ARMS: &[(&str, &str, &[&str])] = &[
    ("cooperation", "cooperation", &[]),
    ("no cooperation", "no_cooperation", &[]),
    ("cooperation, gsf, range + compass", "cooperation", &["measurement=partial", "estimator.kind=gsf"]),
];

/// The condition label of variable `v` at `value`.
fn point_label(v: &Variable, value: &str) -> String {
    let mut l = format!("{}={value}", v.key);
    for w in v.with {
        let _ = write!(l, " {w}");
    }
    l
}

fn interval(s: &Stat) -> String {
    format!("{:.1} [{:.1}, {:.1}]", s.mean, s.ci95_lo, s.ci95_hi)
}

/// Arrivals with their interval, and the mean time by which half the final arrivals had come.
fn cell(s: &ConditionSummary) -> String {
    match &s.arrival_t50 {
        Some(t) => format!("{} · {:.0} s", interval(&s.arrived), t.mean),
        None => interval(&s.arrived),
    }
}

impl StudySection for Robustness {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        let arms = run_arms(st)?;
        let realtime = real_concurrency(st)?;
        let mut m = robustness_table(st, &arms);
        let points = where_cooperation_stops(&mut m, &arms);
        where_the_sum_falls_below(&mut m, &arms);
        draw_degradation(st, &arms, &points);
        m += &realtime;
        Ok(Part { markdown: m, figures: Vec::new() })
    }
}

/// The conditions of every arm: its base and each variable's values.
fn run_arms(st: &mut Study<'_>) -> Result<Vec<Vec<ConditionSummary>>> {
    let mut arms: Vec<Vec<ConditionSummary>> = Vec::new();
    for (name, variant, extra) in ARMS {
        st.say(&format!("robustness: {name}"));
        let arm: Vec<String> = extra.iter().map(|k| k.to_string()).collect();
        let (_, base) = builtin("fig10", Some(variant), &arm)?.remove(0);
        let mut runs = vec![(Some("base".to_string()), base)];
        for v in VARIABLES {
            for value in v.values {
                let mut set = arm.clone();
                set.extend(v.with.iter().map(|w| w.to_string()));
                set.push(format!("{}={value}", v.key));
                runs.push((Some(point_label(v, value)), builtin("fig10", Some(variant), &set)?.remove(0).1));
            }
        }
        arms.push(st.mc("Robustness", runs, &[])?);
    }
    Ok(arms)
}

/// The arm whose condition is `label`.
fn find<'a>(arms: &'a [Vec<ConditionSummary>], arm: usize, label: &str) -> Option<&'a ConditionSummary> {
    arms[arm].iter().find(|s| s.condition == format!("variant={label}"))
}

/// The section's heading, its prose and the table of arrivals per variable and arm.
fn robustness_table(st: &Study<'_>, arms: &[Vec<ConditionSummary>]) -> String {
    let mut m = String::new();
    let _ = writeln!(m, "## Robustness: latency, loss, failures and real concurrency (beyond the report)\n");
    let _ = writeln!(
        m,
        "The report's cooperation assumes every observation is fresh, every command takes effect at once, every \
         neighbour is seen and every MRV works and tells the truth. Here each of those is broken, one at a time, from \
         the Fig. 10 run (true states unless the arm says otherwise; {} runs per condition, the same seeds in every \
         condition). The variables are scenario keys (`docs/scenarios.md`), so every row is one `swarm mc fig10 \
         --variant … --sweep KEY=…` away; crashes and hangs are planned kills and freezes drawn from the seed, a \
         byzantine MRV's beacon lies for the whole run. Each cell: arrivals, mean [95 % CI] · the mean time by which half \
         of a run's final arrivals had come within the radius (`arrival_t50`).\n",
        st.o.runs
    );
    let mut t = Table::new("variable").right("value").left("unit").rights(ARMS.iter().map(|(name, _, _)| *name));
    let mut row = |var: &str, value: &str, unit: &str, label: &str| {
        let mut cells = vec![var.to_string(), value.to_string(), unit.to_string()];
        cells.extend((0..ARMS.len()).map(|arm| find(arms, arm, label).map(cell).unwrap_or_else(|| "–".into())));
        t.row(cells);
    };
    row("none (the report)", "–", "", "base");
    for v in VARIABLES {
        for value in v.values {
            row(v.label, value, v.unit, &point_label(v, value));
        }
    }
    m.push_str(&t.render());

    m
}

/// The degradation figure's link, and where cooperation's interval meets no cooperation's;
/// the figure's points per variable and arm.
fn where_cooperation_stops(m: &mut String, arms: &[Vec<ConditionSummary>]) -> Vec<Vec<Vec<[f64; 4]>>> {
    // The degradation figure, and where cooperation stops paying.
    let mut points: Vec<Vec<Vec<[f64; 4]>>> = Vec::new();
    let _ = writeln!(m, "\n![robustness](study/robustness.png)\n");
    let _ = writeln!(m, "Where cooperation stops paying (its interval meets the no-cooperation one, true states):\n");
    for v in VARIABLES {
        let labels: Vec<(f64, String)> = std::iter::once((0.0, "base".to_string()))
            .chain(v.values.iter().map(|x| (x.parse().unwrap_or(0.0), point_label(v, x))))
            .collect();
        let per_arm: Vec<Vec<[f64; 4]>> = (0..ARMS.len())
            .map(|arm| {
                labels
                    .iter()
                    .filter_map(|(x, l)| {
                        find(arms, arm, l).map(|s| [*x, s.arrived.mean, s.arrived.ci95_lo, s.arrived.ci95_hi])
                    })
                    .collect()
            })
            .collect();
        let meets = labels.iter().find(|(_, l)| match (find(arms, 0, l), find(arms, 1, l)) {
            (Some(c), Some(n)) => c.arrived.ci95_lo <= n.arrived.ci95_hi,
            _ => false,
        });
        let base_gain = match (find(arms, 0, "base"), find(arms, 1, "base")) {
            (Some(c), Some(n)) => c.arrived.mean - n.arrived.mean,
            _ => 0.0,
        };
        let last = labels.last().and_then(|(_, l)| Some((find(arms, 0, l)?, find(arms, 1, l)?)));
        let _ = match (meets, last) {
            (Some((x, _)), _) => writeln!(m, "- {}: at {x} ({}).", v.label, v.unit),
            (None, Some((c, n))) => writeln!(
                m,
                "- {}: not within the values swept; at {} ({}) cooperation still brings {:.1} more arrivals (of {:.1} at no fault).",
                v.label,
                v.values.last().unwrap_or(&""),
                v.unit,
                c.arrived.mean - n.arrived.mean,
                base_gain
            ),
            (None, None) => Ok(()),
        };
        points.push(per_arm);
    }
    points
}

/// Where the Gaussian sum under range + compass falls below no cooperation with true states.
fn where_the_sum_falls_below(m: &mut String, arms: &[Vec<ConditionSummary>]) {
    let _ = writeln!(
        m,
        "\nWhere the Gaussian sum under range + compass (cooperation) falls below no cooperation with true states (its \
         mean under the other's interval):\n"
    );
    for v in VARIABLES {
        let below = v.values.iter().find(|x| {
            let l = point_label(v, x);
            matches!((find(arms, 2, &l), find(arms, 1, &l)), (Some(g), Some(n)) if g.arrived.mean < n.arrived.ci95_lo)
        });
        let _ = match below {
            Some(x) => {
                let l = point_label(v, x);
                let (g, n) = (find(arms, 2, &l).map(|s| s.arrived.mean), find(arms, 1, &l).map(|s| s.arrived.mean));
                writeln!(
                    m,
                    "- {}: at {x} ({}): {:.1} against {:.1}.",
                    v.label,
                    v.unit,
                    g.unwrap_or(0.0),
                    n.unwrap_or(0.0)
                )
            }
            None => writeln!(m, "- {}: not within the values swept.", v.label),
        };
    }
    let _ = writeln!(m);
}

/// `study/robustness.png`: arrivals against each variable, one band per arm.
fn draw_degradation(st: &Study<'_>, arms: &[Vec<ConditionSummary>], points: &[Vec<Vec<[f64; 4]>>]) {
    let panels: Vec<Degradation<'_>> = VARIABLES
        .iter()
        .zip(points)
        .map(|(v, per_arm)| Degradation {
            variable: format!("{} ({})", v.label, v.unit),
            arms: ARMS
                .iter()
                .zip(per_arm)
                .map(|((name, _, _), pts)| Band { label: name.to_string(), points: pts })
                .collect(),
        })
        .collect();
    let agents = arms.iter().flatten().map(|s| s.agents).fold(1.0, f64::max);
    if let Err(e) = degradation(&st.o.out.join("study").join("robustness.png"), &panels, agents) {
        tracing::warn!("robustness.png not drawn: {e}");
    }
}

/// One speed-up of the real-concurrency table: the real runs, their command ages, and the
/// models beside them.
struct Concurrency {
    speed: f64,
    n: u32,
    wall: f64,
    real: ConditionSummary,
    ages: crate::report::AgeSummary,
    /// The constant control delay of the matched model (the ages' median).
    delay: u64,
    model: Option<ConditionSummary>,
    /// The model that applies every command as late as the measured p99.
    tail: Option<ConditionSummary>,
    /// Real runs whose exact replay (lockstep under their recorded schedule) gave the same
    /// arrivals at every tick and the same result, of `replayed`.
    replays_equal: u32,
    replayed: u32,
}

/// Real processes in real time at each speed-up, the model that matches each, and the verdict.
fn real_concurrency(st: &mut Study<'_>) -> Result<String> {
    let o = st.o;
    let mut m = String::new();
    let _ = writeln!(m, "\n### Real concurrency: real time on this machine, and the model that matches it\n");
    if o.realtime_speeds.is_empty() {
        let _ = writeln!(m, "Not run (`--realtime-speeds` was empty).\n");
        return Ok(m);
    }
    let (_, base) = builtin("fig10", Some("cooperation"), &[])?.remove(0);
    let share = o.realtime_budget_s / o.realtime_speeds.len() as f64;
    let work = std::env::temp_dir().join(format!("mrv-study-realtime-{}", std::process::id()));
    let mut rows = Vec::new();
    for &speed in &o.realtime_speeds {
        if let Some(row) = concurrency_at(st, &base, speed, share, &work)? {
            rows.push(row);
        }
    }
    concurrency_prose(&mut m, share, o.runs);
    let mut t = Table::numbered("speed-up")
        .rights([
            "runs",
            "wall (s)",
            "command age mean / p50 / p90 / p99 / max (ticks)",
            "stale",
            "missed",
            "arrived, real",
            "model: control delay",
            "arrived, model",
        ])
        .left("model inside the real interval")
        .right("arrived, delay = p99")
        .right("exact replay: runs equal");
    for Concurrency { speed, n, wall, real, ages: a, delay: c, model: modelled, tail, replays_equal, replayed } in &rows
    {
        let model = modelled.as_ref().map(|s| interval(&s.arrived)).unwrap_or_else(|| "–".into());
        let inside = modelled
            .as_ref()
            .map(|s| {
                if s.arrived.mean >= real.arrived.ci95_lo && s.arrived.mean <= real.arrived.ci95_hi {
                    "yes"
                } else {
                    "**no**"
                }
            })
            .unwrap_or("–");
        t.row([
            format!("{speed}×"),
            n.to_string(),
            format!("{wall:.0}"),
            format!("{:.3} / {} / {} / {} / {}", a.mean, a.p50, a.p90, a.p99, a.max),
            format!("{:.2} %", 100.0 * a.stale_share),
            format!("{:.2} %", 100.0 * a.miss_rate),
            interval(&real.arrived),
            c.to_string(),
            model,
            inside.to_string(),
            tail.as_ref().map(|s| interval(&s.arrived)).unwrap_or_else(|| "–".into()),
            format!("{replays_equal} / {replayed}"),
        ]);
    }
    let _ = writeln!(m, "{t}");
    let inside = |r: &ConditionSummary, s: &Option<ConditionSummary>| {
        s.as_ref().is_some_and(|s| s.arrived.mean >= r.arrived.ci95_lo && s.arrived.mean <= r.arrived.ci95_hi)
    };
    let agree = rows.iter().filter(|r| inside(&r.real, &r.model)).count();
    let tail_agree = rows.iter().filter(|r| inside(&r.real, &r.tail)).count();
    let (equal, replayed) = rows.iter().fold((0, 0), |(e, n), r| (e + r.replays_equal, n + r.replayed));
    let _ = write!(
        m,
        "What this shows: the exact replay reproduced the arrivals (every tick's count) and the result of {equal} of the \
         {replayed} real runs{}, so what real time did to them is what their recorded timing explains, a measurement and \
         not a fit. The matched model's arrivals fall inside the real runs' interval at {agree} of {} speed-ups, the p99 \
         model's at {tail_agree}.",
        if equal == replayed {
            ", every one"
        } else {
            " (**not all**: docs/replay.md says what a replay cannot reproduce)"
        },
        rows.len()
    );
    if let Some(r) = rows.iter().max_by(|a, b| a.ages.stale_share.total_cmp(&b.ages.stale_share)) {
        let _ = write!(
            m,
            " The most loaded condition, {}×, applied {:.2} % of its commands late (p99 {} ticks, the longest {}), yet its \
             median age is {}: a constant delay cannot be a spread, and a constant delay of the median is the lockstep run \
             where the median is 0.",
            r.speed,
            100.0 * r.ages.stale_share,
            r.ages.p99,
            r.ages.max,
            r.ages.p50
        );
    }
    if rows.iter().all(|r| r.delay == 0) {
        let _ = write!(
            m,
            " On this machine the late answers stay a tail at every speed-up swept, and arrivals do not show it; the \
             control-delay rows of the first table say how large a systematic lateness must grow before they do."
        );
    }
    let _ = writeln!(m, "\n");
    Ok(m)
}

/// What the real-concurrency table holds, and how its model is chosen.
fn concurrency_prose(m: &mut String, share: f64, runs: u32) {
    let _ = writeln!(
        m,
        "The cooperation run with every MRV its own process, in real time at each speed-up (the world ticks every dt / \
         speed-up of wall time and applies each MRV's newest command: a late answer is applied late, a missing one is \
         held), as many runs as fit in {:.0} s of this 2-core machine's time per speed-up. The ages are of the commands \
         applied, over all agent-ticks of the runs (0: the command answered the tick it was applied in); *missed*: the \
         agent-ticks without that tick's answer. The model is the in-process run with the constant control delay nearest \
         the measured ages (their median: the constant whose mean absolute difference from them is least), {} runs on \
         the same first seeds; beside it, a pessimistic model that applies every command as late as the measured p99. \
         The third arm is the exact replay (`swarm replay`, docs/replay.md): each real run again, in lockstep, under the \
         schedule it recorded (which answer each MRV executed at every tick, the samples each agent answered, every \
         failure at its tick); its arrivals must equal the real run's, tick for tick.\n",
        share, runs
    );
}

/// The real runs at `speed` (as many as fit in `share` seconds), and the in-process models
/// of their command ages.
fn concurrency_at(
    st: &mut Study<'_>,
    base: &model::Scenario,
    speed: f64,
    share: f64,
    work: &std::path::Path,
) -> Result<Option<Concurrency>> {
    let o = st.o;
    // A run lasts its simulated time over the speed-up, plus about a second to start 40 agents.
    let per_run = base.duration / speed + 1.5;
    let n = ((share / per_run).floor() as u32).clamp(2, o.runs.max(2));
    st.say(&format!("robustness: real time at {speed}× ({n} runs of 40 agent processes)"));
    let cond = Condition {
        label: format!("realtime={speed}"),
        keys: vec![("realtime".into(), speed.to_string())],
        scenario: base.clone(),
        realtime: Some(speed),
        agent_commands: Vec::new(),
    };
    let started = Instant::now();
    let runs: Vec<u32> = (0..n).collect();
    let bar = indicatif::ProgressBar::hidden();
    // Each real run is replayed at once under the schedule it recorded (`swarm replay`).
    let replays = std::sync::Mutex::new((0u32, 0u32));
    let samples = run_all(std::slice::from_ref(&cond), &runs, base.seed, 1, st.stop, &bar, &|s, c, r| {
        let (outcome, equal) = run_realtime_and_replay(s, speed, work, c, r)?;
        let mut tally = replays.lock().unwrap_or_else(|e| e.into_inner());
        tally.0 += u32::from(equal);
        tally.1 += 1;
        Ok(outcome)
    })?;
    let (replays_equal, replayed) = replays.into_inner().unwrap_or_else(|e| e.into_inner());
    let wall = started.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(work);
    st.interrupted()?;
    let Some(real) = summarise(std::slice::from_ref(&cond), &samples).pop() else { return Ok(None) };
    let Some(ages) = real.command_age.clone() else { return Ok(None) };
    // The constant delay nearest the measured ages in mean absolute difference: their median.
    let c = ages.p50;
    let mut model = base.clone();
    model.control.delay_ticks = c as u32;
    let mut tail = base.clone();
    tail.control.delay_ticks = ages.p99 as u32;
    let modelled = st.mc(
        "Robustness: the model of real time",
        vec![
            (Some(format!("control.delay_ticks={c}")), model),
            (Some(format!("control.delay_ticks={} (p99)", ages.p99)), tail),
        ],
        &[],
    )?;
    let mut modelled = modelled.into_iter();
    Ok(Some(Concurrency {
        speed,
        n,
        wall,
        real,
        ages,
        delay: c,
        model: modelled.next(),
        tail: modelled.next(),
        replays_equal,
        replayed,
    }))
}
