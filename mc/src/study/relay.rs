//! `swarm study`: the report's one-hop beacon against relayed hop counts over messages
//! (`control.cooperation = "relay"`, `comms`), over the two sensing ranges, and under message
//! loss, delay and liars

use std::fmt::Write as _;

use anyhow::Result;

use super::{Part, Study, StudySection, find, sweep, table};
use crate::report::ConditionSummary;
use runner::scenario_source::builtin;

/// The beacon against relay
pub struct Relay;

const TARGET_RANGES: [&str; 3] = ["50", "80", "150"];
const MRV_RANGES: [&str; 2] = ["40", "75"];

impl StudySection for Relay {
    fn run(&self, st: &mut Study<'_>) -> Result<Part> {
        st.say("relay against the beacon");
        let ranges = st.mc(
            "Relay against the beacon × target range × MRV range",
            builtin("relay", None, &[])?,
            &[sweep("sensing.target_range", &TARGET_RANGES), sweep("sensing.mrv_range", &MRV_RANGES)],
        )?;
        let loss = st.mc(
            "Relay under message loss",
            builtin("relay", Some("relay"), &[])?,
            &[sweep("comms.loss", &["0.25", "0.5", "0.9"])],
        )?;
        let delay = st.mc(
            "Relay under message delay",
            builtin("relay", Some("relay"), &[])?,
            &[sweep("comms.delay_ticks", &["5", "25"])],
        )?;
        let relay_liars = st.mc(
            "Relay with liars",
            builtin("relay", Some("relay"), &[])?,
            &[sweep("faults.byzantine_lie", &["garbage", "replay"]), sweep("faults.byzantine_count", &["2", "8"])],
        )?;
        let beacon_liars = st.mc(
            "The beacon with liars",
            builtin("relay", Some("beacon"), &[])?,
            &[sweep("faults.byzantine_lie", &["always_on"]), sweep("faults.byzantine_count", &["2", "8"])],
        )?;
        let mut m = ranges_text(&ranges);
        degraded_text(&mut m, &ranges, &loss, &delay, &relay_liars, &beacon_liars);
        Ok(Part { markdown: m, figures: vec![("relay", ranges)] })
    }
}

/// The beacon against relay over the two sensing ranges: the table and what it shows.
fn ranges_text(ranges: &[ConditionSummary]) -> String {
    let mut m = String::new();
    let _ = writeln!(
        m,
        "## Messages: the beacon relayed over several hops (`control.cooperation = \"relay\"`, beyond the report)\n"
    );
    let _ = writeln!(
        m,
        "The `relay` scenario: Fig. 10's swarm with one-byte messages (`comms.message_bytes = 1`). Under `relay` an MRV \
             that sees the target sends hop count 0, a blind one that hears hop counts sends the least plus one and follows \
             the neighbours that sent the least, with the report's attraction (`agents/src/relay.rs`); a heard beacon counts \
             as hop 0, so relay knows everything the beacon tells. Messages reach neighbours within the MRV range \
             (`comms.range` unset).\n"
    );
    let _ = writeln!(m, "{}", table(ranges, false));
    let get = |want: &[(&str, &str)]| find(ranges, want).map(|s| s.arrived.mean).unwrap_or(f64::NAN);
    let _ = writeln!(m, "What this shows:\n");
    for mr in MRV_RANGES {
        for tr in TARGET_RANGES {
            let key = |v| [("variant", v), ("sensing.target_range", tr), ("sensing.mrv_range", mr)];
            let (r, b) = (get(&key("relay")), get(&key("beacon")));
            let _ = writeln!(
                m,
                "- MRV range {mr}, target range {tr}: {r:.1} MRVs arrive with relay, {b:.1} with the beacon ({:+.1}).",
                r - b
            );
        }
    }
    let gain = |mr: &str, tr: &str| {
        get(&[("variant", "relay"), ("sensing.target_range", tr), ("sensing.mrv_range", mr)])
            - get(&[("variant", "beacon"), ("sensing.target_range", tr), ("sensing.mrv_range", mr)])
    };
    let (best_tr, best) =
        TARGET_RANGES.iter().map(|tr| (*tr, gain("75", tr))).fold(("", f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
    let _ = writeln!(
        m,
        "- Relay pays most where one hop is not enough and the swarm is still connected: at MRV range 75 the largest \
             gain is {best:+.1} MRVs (target range {best_tr}). It stops paying where the beacon already reaches most blind \
             MRVs (target range 150: {:+.1}), and pays little where the swarm is too sparse for a hop count to travel \
             far (MRV range 40: {:+.1} at target range 80, {:+.1} at 50): it needs a chain of neighbours.\n",
        gain("75", "150"),
        gain("40", "80"),
        gain("40", "50")
    );
    m
}

/// Relay at target range 80 under loss, delay and liars, against the beacon.
fn degraded_text(
    m: &mut String,
    ranges: &[ConditionSummary],
    loss: &[ConditionSummary],
    delay: &[ConditionSummary],
    relay_liars: &[ConditionSummary],
    beacon_liars: &[ConditionSummary],
) {
    let get = |want: &[(&str, &str)]| find(ranges, want).map(|s| s.arrived.mean).unwrap_or(f64::NAN);
    let base = get(&[("variant", "relay"), ("sensing.target_range", "80"), ("sensing.mrv_range", "75")]);
    let beacon = get(&[("variant", "beacon"), ("sensing.target_range", "80"), ("sensing.mrv_range", "75")]);
    let mut degraded = loss.to_vec();
    degraded.extend(delay.iter().cloned());
    degraded.extend(relay_liars.iter().cloned());
    degraded.extend(beacon_liars.iter().cloned());
    let _ = writeln!(m, "Target range 80, MRV range 75, under message loss, delay and liars:\n");
    let _ = writeln!(m, "{}", table(&degraded, false));
    let pick =
        |sums: &[ConditionSummary], k: &str, v: &str| find(sums, &[(k, v)]).map(|s| s.arrived.mean).unwrap_or(f64::NAN);
    let liar = |lie: &str, n: &str| {
        let sums = if lie == "always_on" { beacon_liars } else { relay_liars };
        find(sums, &[("faults.byzantine_lie", lie), ("faults.byzantine_count", n)])
            .map(|s| s.arrived.mean)
            .unwrap_or(f64::NAN)
    };
    let _ = writeln!(
        m,
        "- Loss: relay without loss {base:.1}; with a quarter of the messages lost {:.1}, half {:.1}, 90 % {:.1} \
             (the beacon alone: {beacon:.1}; a hop count is sent again every tick).\n\
             - Delay: {:.1} with messages 5 ticks (2 s) late, {:.1} with 25 ticks (10 s).\n\
             - Liars: garbage from 2 liars {:.1}, from 8 {:.1}; replaying liars {:.1} and {:.1}; against the beacon with \
             `always_on` liars {:.1} and {:.1}. A garbage liar's byte is a random hop count (0 one time in 256); a \
             replaying liar announces a neighbour's count as its own, one hop short.\n",
        pick(loss, "comms.loss", "0.25"),
        pick(loss, "comms.loss", "0.5"),
        pick(loss, "comms.loss", "0.9"),
        pick(delay, "comms.delay_ticks", "5"),
        pick(delay, "comms.delay_ticks", "25"),
        liar("garbage", "2"),
        liar("garbage", "8"),
        liar("replay", "2"),
        liar("replay", "8"),
        liar("always_on", "2"),
        liar("always_on", "8"),
    );
}
