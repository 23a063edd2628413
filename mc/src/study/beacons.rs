//! `swarm study`: the beacon rule and beacon loss

use std::fmt::Write as _;

use anyhow::Result;

use super::{Part, Study, StudySection, sweep, table};
use runner::scenario_source::builtin;

/// The beacon rule and beacon loss
pub struct Beacons;

impl StudySection for Beacons {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("beacon rule and beacon loss");
        let all = st.mc(
            "Beacon rule and beacon loss",
            builtin("fig10", Some("cooperation"), &[])?,
            &[sweep("control.beacon_rule", &["sum", "nearest"]), sweep("sensing.beacon_loss", &["0", "0.5"])],
        )?;
        let beacons = &all[..];
        let mut m = String::new();
        let _ = writeln!(m, "## Beacon rule and beacon loss (cooperation, true states)\n");
        let _ = writeln!(m, "{}", table(beacons, false));
        Ok(Part { markdown: m, figures: Vec::new() })
    }
}
