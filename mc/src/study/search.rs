//! `swarm study`: search for blind MRVs (beyond the report)

use std::fmt::Write as _;

use anyhow::Result;
use outputs::table::Table;

use super::{Part, Study, StudySection, find, keep, sweep};
use crate::report::ConditionSummary;
use runner::scenario_source::builtin;

/// Search for blind MRVs (beyond the report)
pub struct Search;

impl StudySection for Search {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("search for blind MRVs");
        let all = st.mc(
            "Search for blind MRVs",
            builtin("fig10", None, &[])?,
            &[
                sweep("control.search", &["none", "spiral", "levy"]),
                sweep("sensing.target_range", &["100", "150", "200"]),
            ],
        )?;
        let reach = reach_bound(st.o.runs)?;
        let search = &all[..];
        let mut m = String::new();
        search_section(&mut m, search, reach);
        Ok(Part { markdown: m, figures: vec![("search", keep(search, "sensing.target_range", "150"))] })
    }
}

/// What bounds arrivals whatever the search: the MRVs that start within `arrival.radius + γ·T`
/// of the target (an MRV moves at most at γ, Eqs. 37 and 40), as a mean over the study's seeds
/// `[mean, ci95_lo, ci95_hi]`.
fn reach_bound(runs: u32) -> Result<[f64; 3]> {
    let (_, base) = builtin("fig10", Some("cooperation"), &[])?.remove(0);
    let reach = base.arrival.radius + base.control.gamma * base.duration;
    let counts: Vec<f64> = (0..runs)
        .map(|r| {
            let mut s = base.clone();
            s.seed = base.seed + u64::from(r);
            let ic = model::InitialConditions::generate(&s);
            ic.mrvs.iter().filter(|m| m.pose.x.hypot(m.pose.y) <= reach).count() as f64
        })
        .collect();
    let st = crate::report::stat(&counts);
    Ok([st.mean, st.ci95_lo, st.ci95_hi])
}

fn search_section(m: &mut String, search: &[ConditionSummary], reach: [f64; 3]) {
    let _ = writeln!(m, "## Search for blind MRVs (`control.search`, beyond the report)\n");
    let mut t = Table::new("condition").rights([
        "runs",
        "arrived: mean [95 % CI]",
        "min..max",
        "50 % of arrivals by (s)",
        "80 % of arrivals by (s)",
        "contact pairs",
    ]);
    for s in search {
        let a = &s.arrived;
        t.row([
            s.condition.clone(),
            s.runs.to_string(),
            format!("{:.1} [{:.1}, {:.1}]", a.mean, a.ci95_lo, a.ci95_hi),
            format!("{}..{}", a.min, a.max),
            interval(s.arrival_t50.as_ref()),
            interval(s.arrival_t80.as_ref()),
            format!("{:.0}", s.contact_pairs.mean),
        ]);
    }
    m.push_str(&t.render());
    let _ = writeln!(
        m,
        "\n\"50 % of arrivals by\": the time by which half of a run's final arrivals had first come within the \
         arrival radius (80 %: four fifths), mean [95 % CI] over the runs with an arrival.\n"
    );
    let _ = writeln!(m, "\n![search](study/search.png)\n");
    let get = |variant: &str, pattern: &str, range: &str| {
        find(search, &[("variant", variant), ("control.search", pattern), ("sensing.target_range", range)])
    };
    let _ = writeln!(m, "What this shows:\n");
    for range in ["100", "150", "200"] {
        let Some(none) = get("cooperation", "none", range) else { continue };
        let best = ["spiral", "levy"]
            .iter()
            .filter_map(|p| get("cooperation", p, range).map(|s| (*p, s)))
            .max_by(|a, b| a.1.arrived.mean.total_cmp(&b.1.arrived.mean));
        if let Some((p, b)) = best {
            let better = b.arrived.ci95_lo > none.arrived.ci95_hi;
            let _ = writeln!(
                m,
                "- Target range {range}, cooperation: the best pattern is `{p}` with {:.1} [{:.1}, {:.1}] against {:.1} [{:.1}, {:.1}] \
                 standing still ({}).",
                b.arrived.mean,
                b.arrived.ci95_lo,
                b.arrived.ci95_hi,
                none.arrived.mean,
                none.arrived.ci95_lo,
                none.arrived.ci95_hi,
                if better { "the intervals do not overlap: search is better" } else { "the intervals overlap" }
            );
        }
    }
    if let Some(best) = ["spiral", "levy"]
        .iter()
        .filter_map(|p| get("cooperation", p, "150"))
        .max_by(|a, b| a.arrived.mean.total_cmp(&b.arrived.mean))
    {
        let goal = best.arrived.mean >= 38.0;
        let _ = writeln!(
            m,
            "- The goal, at least 38 of 40 on average with the best pattern and cooperation (range 150), is {}: {:.1}. \
             What bounds any search: an MRV moves at most at γ (Eqs. 37 and 40), so only the MRVs that start within \
             `arrival.radius + γ·T` = 270 m of the target can arrive by 250 s: {:.1} [{:.1}, {:.1}] of 40 over the same seeds. \
             Below that bound, a blind MRV does not know where the target is: every metre it searches in a wrong \
             direction is a metre it must drive back, and one that finds the target late (after about T − ρ/γ) cannot \
             reach it in time. {}\n",
            if goal { "met" } else { "**missed**" },
            best.arrived.mean,
            reach[0],
            reach[1],
            reach[2],
            gathering_verdict(best, get("cooperation", "none", "150"))
        );
    }
}

/// `mean [lo, hi]` of a time statistic, or `–`.
fn interval(s: Option<&crate::report::Stat>) -> String {
    s.map(|f| format!("{:.1} [{:.1}, {:.1}]", f.mean, f.ci95_lo, f.ci95_hi)).unwrap_or_else(|| "–".into())
}

/// Whether searching changes how fast the swarm gathers: the time by which 80 % of the final
/// arrivals had arrived, from the two conditions' intervals.
fn gathering_verdict(searching: &ConditionSummary, still: Option<&ConditionSummary>) -> String {
    let (Some(a), Some(b)) = (searching.arrival_t80.as_ref(), still.and_then(|s| s.arrival_t80.as_ref())) else {
        return String::new();
    };
    let verdict = if a.ci95_lo > b.ci95_hi {
        "search **delays** the swarm's gathering (the final arrivals include the late finds)"
    } else if a.ci95_hi < b.ci95_lo {
        "search gathers the swarm sooner"
    } else {
        "search does not change how fast the swarm gathers (the intervals overlap)"
    };
    format!(
        "80 % of the final arrivals were in by {:.1} s [{:.1}, {:.1}] searching against {:.1} s [{:.1}, {:.1}] standing still: {verdict}.",
        a.mean, a.ci95_lo, a.ci95_hi, b.mean, b.ci95_lo, b.ci95_hi
    )
}
