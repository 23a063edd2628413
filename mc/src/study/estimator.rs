//! `swarm study`: range + compass: the EKF against a Gaussian sum over bearing hypotheses (beyond the report)

use std::fmt::Write as _;

use anyhow::Result;

use super::{Consistency, mirror_fraction, nees_consistency_of};
use super::{Part, Study, StudySection, find, sweep, table};
use crate::report::ConditionSummary;
use runner::scenario_source::builtin;

/// Range + compass: the EKF against a Gaussian sum over bearing hypotheses (beyond the report)
pub struct Estimator;

impl StudySection for Estimator {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("range + compass: the EKF against a Gaussian sum over bearing hypotheses");
        let all = st.mc(
            "Range + compass: EKF against Gaussian sum",
            builtin("fig10", Some("cooperation"), &[])?,
            &[sweep("measurement", &["truth", "partial"]), sweep("estimator.kind", &["ekf", "gsf"])],
        )?;
        let mirror_ekf = st.mirror_ekf()?;
        let (_, mut gsf_partial) = builtin("fig10", Some("cooperation"), &["measurement=partial".into()])?.remove(0);
        gsf_partial.estimator.kind = model::scenario::EstimatorKind::Gsf;
        let mirror_gsf = mirror_fraction(&gsf_partial, st.o.runs)?;
        let fig3_seeds = u64::from(st.o.runs.clamp(10, 100));
        let mut fig3_nees = Vec::new();
        for kind in ["ekf", "gsf"] {
            fig3_nees.push((kind, nees_consistency_of("fig3", &[format!("estimator.kind={kind}")], fig3_seeds, 10.0)?));
        }
        let kept: Vec<ConditionSummary> = all
            .iter()
            .filter(|s| {
                !s.keys.iter().any(|(k, v)| k == "measurement" && v == "truth")
                    || s.keys.iter().any(|(k, v)| k == "estimator.kind" && v == "ekf")
            })
            .cloned()
            .collect();
        let estimator = EstimatorStudy { sums: &all, mirror_ekf, mirror_gsf, fig3_nees: &fig3_nees, fig3_seeds };
        let mut m = String::new();
        estimator_section(&mut m, &estimator);
        Ok(Part { markdown: m, figures: vec![("estimator", kept)] })
    }
}

/// What the study measured of `estimator.kind`.
struct EstimatorStudy<'a> {
    sums: &'a [ConditionSummary],
    /// `(mirrored, counted)` over the study's seeds, cooperation, range + compass.
    mirror_ekf: (usize, usize),
    mirror_gsf: (usize, usize),
    /// Fig. 3's NEES (the mixture's for `gsf`) after 10 s.
    fig3_nees: &'a [(&'a str, Consistency)],
    fig3_seeds: u64,
}

fn estimator_section(m: &mut String, e: &EstimatorStudy<'_>) {
    let _ = writeln!(
        m,
        "## Range + compass: a Gaussian sum over bearing hypotheses (`estimator.kind`, beyond the report)\n"
    );
    let _ = writeln!(
        m,
        "Cooperation, target range 150. `gsf` keeps up to 16 of the report's filters, each a hypothesis of the MRV's \
         bearing from the target, split when a bearing grows uncertain and weighted by how well each explains the range \
         fixes; the MRV steers on the heaviest. Under true states the estimator is not used, so the truth rows are one \
         condition run twice.\n"
    );
    let _ = writeln!(m, "{}", table(e.sums, true));
    let _ = writeln!(m, "![estimator](study/estimator.png)\n");
    let pct = |(a, b): (usize, usize)| 100.0 * a as f64 / b.max(1) as f64;
    let _ = writeln!(m, "What this shows:\n");
    let truth = find(e.sums, &[("measurement", "truth"), ("estimator.kind", "ekf")]);
    for kind in ["ekf", "gsf"] {
        let (Some(t), Some(c)) = (truth, find(e.sums, &[("measurement", "partial"), ("estimator.kind", kind)])) else {
            continue;
        };
        let mirror = if kind == "ekf" { e.mirror_ekf } else { e.mirror_gsf };
        let inside = c.arrived.mean >= t.arrived.ci95_lo && c.arrived.mean <= t.arrived.ci95_hi;
        let _ = writeln!(
            m,
            "- Range + compass, `{kind}`: {:.1} [{:.1}, {:.1}] arrive, {} the truth-mode interval [{:.1}, {:.1}]; \
             {:.1} % of the MRVs more than 5 m from the target end nearer their mirror image ({} of {}; goal < 2 %: {}); \
             position RMS {:.1} m.",
            c.arrived.mean,
            c.arrived.ci95_lo,
            c.arrived.ci95_hi,
            if inside {
                "inside"
            } else if c.arrived.mean > t.arrived.ci95_hi {
                "**above**"
            } else {
                "**below**"
            },
            t.arrived.ci95_lo,
            t.arrived.ci95_hi,
            pct(mirror),
            mirror.0,
            mirror.1,
            if pct(mirror) < 2.0 { "met" } else { "**missed**" },
            c.rms_position.mean
        );
    }
    for (kind, c) in e.fig3_nees {
        let _ = writeln!(
            m,
            "- Fig. 3 (one MRV, range + compass, estimate started at the target with P₀ = 100·I), `{kind}`: mean NEES \
             {:.2} over {} runs after 10 s (χ²(3): 3); the mean over runs is inside its two-sided 95 % bounds \
             [{:.2}, {:.2}] at {:.0} % of the fixes{}.",
            c.mean_nees,
            e.fig3_seeds,
            c.bounds.0,
            c.bounds.1,
            100.0 * c.inside,
            if *kind == "gsf" { " (the NEES of the mixture's moments)" } else { "" }
        );
    }
    let _ = writeln!(
        m,
        "\nThe cost per agent tick of each estimator is in `swarm bench --only engine` (docs/performance.md).\n"
    );
}
