//! `swarm study`: the filter's consistency when world and filter read σ_ω alike or not.

use std::fmt::Write as _;

use anyhow::Result;
use outputs::table::Table;

use super::{Part, Study, StudySection, nees_consistency};

/// The filter's consistency (NEES) when world and filter read σ_ω alike or not.
pub struct Consistency;

impl StudySection for Consistency {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("estimator consistency");
        let nees_seeds = u64::from(st.o.runs.max(10));
        let mut rows = Vec::new();
        for (world, filter) in
            [("density", "same"), ("per_sample", "same"), ("per_sample", "density"), ("density", "per_sample")]
        {
            let set = vec![
                format!("noise.process_noise={world}"),
                format!("estimator.process_noise={filter}"),
                "duration=20".into(),
            ];
            rows.push((world, filter, nees_consistency(&set, nees_seeds)?));
        }
        let nees_rows = &rows[..];
        let mut m = String::new();
        let _ = writeln!(m, "## Estimator consistency (Fig. 2 filter, {nees_seeds} seeds × 20 s)\n");
        let mut t = Table::new("world reads σ_ω as")
            .left("filter reads σ_ω as")
            .rights(["mean NEES (3 if consistent)", "posterior ticks inside the two-sided 95 % bounds"]);
        for (w, f, c) in nees_rows {
            let f = if *f == "same" { *w } else { *f };
            t.row([
                w.to_string(),
                f.to_string(),
                format!("{:.2}", c.mean_nees),
                format!("{:.1} % of [{:.2}, {:.2}]", c.inside * 100.0, c.bounds.0, c.bounds.1),
            ]);
        }
        m.push_str(&t.render());
        let _ = writeln!(
            m,
            "\nThe filter is consistent when world and filter read σ_ω alike, under either reading; a mismatch (the report's Eq. 12 \
             with per-sample noise, or the reverse) is inconsistent by a factor of about 1/dt in the process noise.\n"
        );
        Ok(Part { markdown: m, figures: Vec::new() })
    }
}
