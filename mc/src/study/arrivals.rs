//! `swarm study`: arrivals against cooperation, measurement and the target sensing range

use std::fmt::Write as _;

use anyhow::Result;

use super::{Part, Study, StudySection, find, keep, sweep, table};
use runner::scenario_source::builtin;

/// Arrivals against cooperation, measurement and the target sensing range
pub struct Arrivals;

impl StudySection for Arrivals {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("arrivals × cooperation × measurement × target range");
        let all = st.mc(
            "Arrivals × cooperation × measurement × target range",
            builtin("fig10", None, &[])?,
            &[
                sweep("measurement", &["truth", "full", "partial"]),
                sweep("sensing.target_range", &["100", "150", "200"]),
            ],
        )?;
        let mirror = st.mirror_ekf()?;
        let (o, arrivals) = (st.o, &all[..]);
        let mut m = String::new();
        let _ = writeln!(m, "## Arrivals: cooperation × measurement × target sensing range\n");
        let _ = writeln!(m, "{}", table(arrivals, true));
        let get = |want: &[(&str, &str)]| find(arrivals, want).map(|s| s.arrived.mean).unwrap_or(f64::NAN);
        let _ = writeln!(m, "![truth](study/arrivals_truth.png)\n\n![partial](study/arrivals_partial.png)\n");
        let _ = writeln!(m, "What this shows:\n");
        for range in ["100", "150", "200"] {
            let (w, wo) = (
                get(&[("variant", "cooperation"), ("measurement", "truth"), ("sensing.target_range", range)]),
                get(&[("variant", "no_cooperation"), ("measurement", "truth"), ("sensing.target_range", range)]),
            );
            let _ = writeln!(
                m,
                "- Target range {range}, true states: {w:.1} MRVs arrive with cooperation, {wo:.1} without ({:+.1}).",
                w - wo
            );
        }
        let (t, f, p) = (
            get(&[("variant", "cooperation"), ("measurement", "truth"), ("sensing.target_range", "150")]),
            get(&[("variant", "cooperation"), ("measurement", "full"), ("sensing.target_range", "150")]),
            get(&[("variant", "cooperation"), ("measurement", "partial"), ("sensing.target_range", "150")]),
        );
        let gain = |r: &str| {
            get(&[("variant", "cooperation"), ("measurement", "truth"), ("sensing.target_range", r)])
                - get(&[("variant", "no_cooperation"), ("measurement", "truth"), ("sensing.target_range", r)])
        };
        let verdict = if ["100", "150", "200"].iter().all(|r| gain(r) > 0.0) {
            "holds at every target range tried"
        } else {
            "does not hold at every range"
        };
        let shortest =
            if gain("100") > gain("200") { "most when the target range is short" } else { "not most at short range" };
        let _ = writeln!(
            m,
            "- The report's claim that the beacon \"greatly extend[s] the range of convergence\" {verdict}; it matters {shortest}. \
                 Steering on the estimators instead of the truth (range 150, cooperation): {t:.1} (truth), {f:.1} (full-state fixes), \
                 {p:.1} (range + compass). Full-state fixes cost almost nothing (mean NEES about 3: the filters are consistent). \
                 Range + compass is another matter, and the report never closed that loop (its Fig. 3 drives prescribed rates): \
                 {:.0} % of the MRVs more than 5 m from the target end with an estimate nearer the *mirror image* of their position \
                 through the target than the position itself ({} of {} over {} runs, range 150, cooperation). A range never says \
                 in which direction the target lies, and driving in radially never observes it; passing close to the target, the \
                 linearised update can settle on the far side and then holds there against every fix, and an MRV that believes it \
                 is at −p, heading for the target, is really heading away from it. That is why fewer arrive, why the position RMS is tens of metres and why the mean NEES is enormous.\n",
            100.0 * mirror.0 as f64 / mirror.1.max(1) as f64,
            mirror.0,
            mirror.1,
            o.runs
        );
        Ok(Part {
            markdown: m,
            figures: vec![
                ("arrivals_truth", keep(arrivals, "measurement", "truth")),
                ("arrivals_partial", keep(arrivals, "measurement", "partial")),
            ],
        })
    }
}
