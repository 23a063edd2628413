//! A scenario built in code: the report's Fig. 10 swarm, changed field by field, validated and
//! run in-process. Prints how many MRVs were at the target over time.
//!
//! ```text
//! cargo run --release --example scenario_from_code
//! ```

use anyhow::Result;
use outputs::result::ResultBuilder;
use runner::engine::simulate_ticks;
use runner::scenario_source::{ScenarioRequest, load};

fn main() -> Result<()> {
    // Start from a built-in (the same text `swarm sim fig10` reads) and its cooperation variant.
    let mut s = load(&ScenarioRequest::builtin("fig10", Some("cooperation"), &[]))?.runs.remove(0).1;
    // Any field of the TOML is a field here: a smaller, shorter swarm with its own seed.
    s.swarm.count = 16;
    s.duration = 60.0;
    s.seed = 7;
    // Validation is what a TOML file gets too: a bad value is refused with its field's name.
    s.validate("scenario_from_code")?;

    let mut result = ResultBuilder::new(&s);
    let every = (10.0 / s.dt).round() as u64;
    let world = simulate_ticks(&s, |v| {
        result.record(v);
        if v.tick % every == 0 {
            println!(
                "t = {:5.1} s: {:2} of {} MRVs within {} m",
                v.time,
                v.world.accounting().inside,
                v.world.len(),
                s.arrival.radius
            );
        }
    })?;
    let r = result.finish(&world);
    println!(
        "arrived {} of {} (ever {}), {} contact pairs",
        r.arrived, r.agents, r.ever_arrived, r.collisions.contact_pairs
    );
    Ok(())
}
