//! `swarm study`: the barrier safety filter and contact-aware repulsion (beyond the report)

use std::fmt::Write as _;

use anyhow::Result;
use outputs::table::Table;

use super::{Part, Study, StudySection, find, keep, sweep};
use crate::report::ConditionSummary;
use runner::scenario_source::builtin;

/// The barrier safety filter and contact-aware repulsion (beyond the report)
pub struct Safety;

impl StudySection for Safety {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("safety: barrier filter and contact-aware repulsion");
        let all = st.mc(
            "Safety",
            builtin("fig10", Some("cooperation"), &[])?,
            &[
                sweep("measurement", &["truth", "partial"]),
                sweep("control.safety", &["none", "barrier"]),
                sweep("control.repulsion_model", &["report", "contact"]),
            ],
        )?;
        let safety = &all[..];
        let mut m = String::new();
        safety_section(&mut m, safety);
        Ok(Part { markdown: m, figures: vec![("safety", keep(safety, "measurement", "truth"))] })
    }
}

/// `control.safety` × `control.repulsion_model`: contacts against the report law's arrivals.
fn safety_section(m: &mut String, safety: &[ConditionSummary]) {
    let _ = writeln!(
        m,
        "## Safety: a barrier filter and contact-aware repulsion (beyond the report)
"
    );
    let _ = writeln!(
        m,
        "Cooperation, target range 150. *Contact pairs* are the distinct pairs whose bodies touched (centres closer than \
         2·r_b) at some tick; *formed* leaves out the pairs the initial conditions placed touching at t = 0, which no \
         controller can prevent.\n"
    );
    let mut t = Table::new("condition").rights([
        "runs",
        "arrived: mean [95 % CI]",
        "contact pairs: mean (max)",
        "formed: mean (max)",
        "overlap pairs",
        "min separation (m)",
    ]);
    for s in safety {
        let a = &s.arrived;
        t.row([
            s.condition.clone(),
            s.runs.to_string(),
            format!("{:.1} [{:.1}, {:.1}]", a.mean, a.ci95_lo, a.ci95_hi),
            format!("{:.2} ({})", s.contact_pairs.mean, s.contact_pairs.max),
            format!("{:.2} ({})", s.new_contact_pairs.mean, s.new_contact_pairs.max),
            format!("{:.2}", s.overlap_pairs.mean),
            s.min_separation.as_ref().map(|x| format!("{:.2}", x.mean)).unwrap_or_else(|| "–".into()),
        ]);
    }
    m.push_str(&t.render());
    let _ = writeln!(m, "\n![safety](study/safety.png)\n");
    let _ = writeln!(m, "What this shows:\n");
    for meas in ["truth", "partial"] {
        let pick = |sf: &str, model: &str| {
            find(safety, &[("measurement", meas), ("control.safety", sf), ("control.repulsion_model", model)])
        };
        let Some(report) = pick("none", "report") else { continue };
        let ra = &report.arrived;
        for (sf, model) in [("none", "contact"), ("barrier", "report"), ("barrier", "contact")] {
            let Some(c) = pick(sf, model) else { continue };
            let formed = (c.new_contact_pairs.mean * c.runs as f64).round();
            let at_start = ((c.contact_pairs.mean - c.new_contact_pairs.mean) * c.runs as f64).round();
            let inside = c.arrived.mean >= ra.ci95_lo && c.arrived.mean <= ra.ci95_hi;
            let above = c.arrived.mean > ra.ci95_hi;
            let _ = writeln!(
                m,
                "- {meas}, `safety = {sf}`, `repulsion_model = {model}`: {formed:.0} contact pairs formed in {} runs \
                 (goal 0: {}; {at_start:.0} more touched from t = 0); {:.1} arrive, {} the report law's [{:.1}, {:.1}].",
                c.runs,
                if formed == 0.0 { "met" } else { "**missed**" },
                c.arrived.mean,
                if inside {
                    "inside"
                } else if above {
                    "**above**"
                } else {
                    "**below**"
                },
                ra.ci95_lo,
                ra.ci95_hi
            );
        }
    }
    let _ = writeln!(
        m,
        "\nThe barrier changes an MRV's rates only when a neighbour's constraint binds; it needs nothing but the \
         neighbour sensor's body-frame offsets, so it works the same under range + compass, where the MRVs do not know \
         where they are. The cost per agent tick is in `swarm bench --only engine` (docs/performance.md).\n"
    );
}
