//! `swarm study`: Fig. 3, when the range error falls below the range noise, against the fix period.

use std::fmt::Write as _;

use anyhow::Result;
use outputs::table::Table;

use super::{Part, Study, StudySection, range_settling};
use crate::stats::median;
use runner::scenario_source::builtin;

/// Fig. 3: when the range error falls below the range noise, against the fix period.
pub struct Settling;

impl StudySection for Settling {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("Fig. 3 settling time against the fix period");
        let settle_seeds = st.o.runs.clamp(5, 20);
        let mut rows = Vec::new();
        for every in [1u32, 5, 10, 20, 50, 100] {
            let mut per = [Vec::new(), Vec::new(), Vec::new()];
            for seed in 1..=settle_seeds {
                let (_, mut s) = builtin("fig3", None, &[format!("fix_every={every}")])?.remove(0);
                s.seed = u64::from(seed);
                let r = range_settling(&s)?;
                for k in 0..3 {
                    per[k].push(r[k]);
                }
            }
            let dt = 0.01;
            let within = per[0].iter().filter(|t| **t <= 40.0).count();
            rows.push((f64::from(every) * dt, median(&per[0]), within, median(&per[1]), median(&per[2])));
        }
        let settle_rows = &rows[..];
        let mut m = String::new();
        let _ = writeln!(
            m,
            "## Fig. 3: when is the range error below the range noise? ({settle_seeds} seeds, dt = 0.01 s, 100 s)\n"
        );
        let _ = writeln!(
            m,
            "The report: \"after about 40 seconds the range estimate error is smaller than the range noise level\". Median time after \
             which the error stays below each criterion for the rest of the run:\n"
        );
        let mut t = Table::numbered("fix period").rights([
            "inside ±2σ_r (the noise cloud)",
            "runs by 40 s",
            "5-s RMS below σ_r",
            "below σ_r",
        ]);
        for (period, a, within, b, c) in settle_rows {
            t.row([
                format!("{period:.2} s"),
                format!("{a:.0} s"),
                format!("{within}/{settle_seeds}"),
                format!("{b:.0} s"),
                format!("{c:.0} s"),
            ]);
        }
        m.push_str(&t.render());
        let holds: Vec<f64> = settle_rows.iter().filter(|r| r.1 <= 40.0).map(|r| r.0).collect();
        let fails: Vec<f64> = settle_rows.iter().filter(|r| r.1 > 40.0).map(|r| r.0).collect();
        let strict: Vec<f64> = settle_rows.iter().filter(|r| r.4 <= 40.0).map(|r| r.0).collect();
        let _ = writeln!(
            m,
            "\nRead as \"inside the noise cloud\" (as the figure shows it), the claim holds (median ≤ 40 s) for fix periods {}; it does \
             not for {}. Read strictly (the error itself below σ_r), it holds for fix periods {}. The report does not state its fix \
             period: the claim needs one of these.\n",
            list(&holds),
            list(&fails),
            list(&strict)
        );
        Ok(Part { markdown: m, figures: Vec::new() })
    }
}

fn list(v: &[f64]) -> String {
    if v.is_empty() {
        return "none of those tried".into();
    }
    v.iter().map(|p| format!("{p:.2} s")).collect::<Vec<_>>().join(", ")
}
