//! `swarm bench --only latency`: what the latency and loss keys cost an agent tick.

use anyhow::Result;
use outputs::table::Table;

use super::super::{Bench, Section, say};
use super::engine::{cost_rows, variant_rates};

/// What `sensing.delay_ticks`, `control.delay_ticks` and `sensing.neighbour_loss` cost.
pub struct Latency;

impl Section for Latency {
    fn name(&self) -> &'static str {
        "latency"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        latency_rows(&mut b.out, b.quick)
    }
}

/// What the latency keys cost (`world/src/delay.rs`): fig10 cooperation in truth mode with
/// none, with a sensing delay and jitter, with a control delay, and with neighbour loss; ten
/// seeds per sample. The default run keeps no ring at all.
fn latency_rows(out: &mut String, q: bool) -> Result<()> {
    say("latency keys");
    let variants: [(&str, &[&str]); 4] = [
        ("no delay, no loss (the default)", &["control.cooperation=true"]),
        (
            "`sensing.delay_ticks = 5`, `delay_jitter_ticks = 2`",
            &["control.cooperation=true", "sensing.delay_ticks=5", "sensing.delay_jitter_ticks=2"],
        ),
        ("`control.delay_ticks = 5`", &["control.cooperation=true", "control.delay_ticks=5"]),
        ("`sensing.neighbour_loss = 0.25`", &["control.cooperation=true", "sensing.neighbour_loss=0.25"]),
    ];
    let spreads = variant_rates(&variants, 10, q)?;
    let t = Table::new("latency and loss, fig10 cooperation, N = 40, true states, one thread")
        .rights(["agent-ticks/s", "cost per agent tick"]);
    cost_rows(out, t, &variants, &spreads, None);
    Ok(())
}
