//! `swarm study`: the potentials' `atan2`, batched against libm

use std::fmt::Write as _;

use anyhow::Result;

use super::{Part, Study, StudySection, find, sweep, table};
use runner::scenario_source::builtin;

/// The potentials' `atan2`, batched against libm
pub struct Atan2;

impl StudySection for Atan2 {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("the potentials' atan2: batched against libm");
        let all = st.mc(
            "atan2: batched against libm",
            builtin("fig10", Some("cooperation"), &[])?,
            &[sweep("measurement", &["truth", "partial"]), sweep("control.atan2", &["libm", "batched"])],
        )?;
        let atan2_err = model::atan::largest_libm_difference(1_000_000);
        let atan2 = &all[..];
        let mut m = String::new();
        let _ = writeln!(m, "## The potentials' `atan2`: batched against libm (cooperation, target range 150)\n");
        let _ = writeln!(m, "{}", table(atan2, false));
        let mut verdicts = Vec::new();
        for meas in ["truth", "partial"] {
            let pick = |a: &str| find(atan2, &[("measurement", meas), ("control.atan2", a)]).map(|s| &s.arrived);
            if let (Some(l), Some(b)) = (pick("libm"), pick("batched")) {
                let inside = b.mean >= l.ci95_lo && b.mean <= l.ci95_hi;
                verdicts.push(format!(
                    "{meas}: {:.1} with `batched` against {:.1} [{:.1}, {:.1}] with libm, {} its interval",
                    b.mean,
                    l.mean,
                    l.ci95_lo,
                    l.ci95_hi,
                    if inside { "inside" } else { "**outside**" }
                ));
            }
        }
        let _ = writeln!(
            m,
            "`control.atan2 = \"batched\"` (the default) forms the potentials' bearings with `model/src/atan.rs`, vectorised; \
                 its largest difference from libm over a million random points is {atan2_err:.1e} rad. A bearing that differs in the last \
                 bits changes a run's trajectories after enough ticks (the swarm is chaotic), so the check is statistical: arrivals \
                 with the same seeds, {}.\n",
            verdicts.join("; ")
        );
        Ok(Part { markdown: m, figures: Vec::new() })
    }
}
