//! `swarm study`: collisions under the report's repulsion gains

use std::fmt::Write as _;

use anyhow::Result;

use super::{Part, Study, StudySection, find, sweep, table};
use runner::scenario_source::builtin;

/// Collisions under the report's repulsion gains
pub struct Gains;

impl StudySection for Gains {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("repulsion gains");
        let all = st.mc(
            "Repulsion gains",
            builtin("fig10", Some("cooperation"), &[])?,
            &[sweep("control.k3", &["6", "60"]), sweep("control.k4", &["1", "10"])],
        )?;
        let gains = &all[..];
        let mut m = String::new();
        let _ = writeln!(m, "## Collisions under the report's repulsion gains\n");
        let _ = writeln!(m, "{}", table(gains, false));
        let base = find(gains, &[("control.k3", "6"), ("control.k4", "1")]);
        if let Some(b) = base {
            let _ = writeln!(
                m,
                "With the report's k₃ = 6, k₄ = 1 the bodies of {:.0} distinct pairs touch (centres closer than 2·r_b) in a typical run and \
                     {:.0} pairs overlap deeply (closer than r_b); the closest approach averages {} m. The report says the MRVs \"maintain some \
                     standoff distance\"; with its gains {}: near the target the attraction's heading term k₂α/ρ grows without bound \
                     while the repulsion at contact is k₃(1/r̂ − 1/r₀) = 4.8, and the normalised gradient drives every MRV at speed γ whatever \
                     the balance. The other gains in the table change the number of contacts as shown.\n",
                b.contact_pairs.mean,
                b.overlap_pairs.mean,
                b.min_separation.as_ref().map(|s| format!("{:.2}", s.mean)).unwrap_or_else(|| "–".into()),
                if b.contact_pairs.mean >= 1.0 { "they do not" } else { "they do" }
            );
        }
        Ok(Part { markdown: m, figures: Vec::new() })
    }
}
