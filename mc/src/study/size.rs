//! `swarm study`: swarm size at the same spread (density grows with N)

use std::fmt::Write as _;

use anyhow::Result;

use super::{Part, Study, StudySection, sweep, table};
use runner::scenario_source::builtin;

/// Swarm size at the same spread (density grows with N)
pub struct Size;

impl StudySection for Size {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("swarm size");
        let all = st.mc("Swarm size", builtin("fig10", None, &[])?, &[sweep("swarm.count", &["20", "40", "80"])])?;
        let size = &all[..];
        let mut m = String::new();
        let _ = writeln!(m, "## Swarm size (same spread σ = 100, so density grows with N)\n");
        let _ = writeln!(m, "{}\n![size](study/size.png)\n", table(size, false));
        Ok(Part { markdown: m, figures: vec![("size", all.clone())] })
    }
}
