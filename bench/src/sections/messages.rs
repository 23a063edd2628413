//! `swarm bench --only messages`: what messages between neighbours (`comms`) cost.

use std::fmt::Write as _;

use anyhow::Result;
use outputs::table::Table;

use super::super::{Bench, Section, fig10, in_process, median_spread, processes, say};
use ipc::{Command, SensorSample, Wake};

/// The world's delivery at payloads of 0, 16 and 64 bytes, the engine and lockstep processes
/// with messages off against relay, at N = 40 and 1,024.
pub struct Messages;

impl Section for Messages {
    fn name(&self) -> &'static str {
        "messages"
    }

    fn run(&self, b: &mut Bench<'_>) -> Result<()> {
        world_rows(&mut b.out, b.quick)?;
        agent_rows(b)
    }
}

/// World ticks/s (sense + apply, no agents) with every MRV sending a payload of `bytes` each
/// tick (`None`: messages off); MRVs stand still so that the neighbour lists are the start's.
fn world_rate(n: usize, bytes: Option<usize>, ticks: u64) -> Result<f64> {
    let set: Vec<String> = bytes.map(|b| format!("comms.message_bytes={}", b.max(1))).into_iter().collect();
    let s = fig10(n, ticks, &set.iter().map(String::as_str).collect::<Vec<_>>())?;
    let ic = model::InitialConditions::generate(&s);
    let mut w = world::World::new(&s, &ic);
    let mut samples = vec![SensorSample::default(); n];
    let payload = vec![0x5a_u8; bytes.unwrap_or(0)];
    let mut cmds = vec![Command::default(); n];
    for c in &mut cmds {
        c.set_message(&payload);
    }
    let t = std::time::Instant::now();
    for k in 0..ticks {
        w.sense(&mut samples);
        for c in &mut cmds {
            c.header.tick = k;
        }
        w.apply(&cmds);
    }
    Ok(ticks as f64 / t.elapsed().as_secs_f64())
}

fn world_rows(out: &mut String, q: bool) -> Result<()> {
    say("messages: the world's delivery");
    let sizes: [(&str, Option<usize>); 3] = [
        ("messages off", None),
        ("16-byte message from every MRV", Some(16)),
        ("64-byte message from every MRV", Some(64)),
    ];
    let reps = if q { 1 } else { 3 };
    let mut t = Table::new(format!(
        "messages: the world alone (sense + apply, MRVs still), ticks/s, median of {reps} [min–max]"
    ))
    .rights(["N = 40", "N = 1,024", "cost per MRV and tick at N = 1,024"]);
    let mut base = f64::NAN;
    for (label, bytes) in sizes {
        let mut cells = vec![label.to_string()];
        let mut at1024 = f64::NAN;
        for (n, ticks) in [(40, if q { 500 } else { 5000 }), (1024, if q { 20 } else { 200 })] {
            let mut v: Vec<f64> = (0..reps).map(|_| world_rate(n, bytes, ticks)).collect::<Result<_>>()?;
            let (m, lo, hi) = median_spread(&mut v);
            cells.push(format!("{m:.0} [{lo:.0}–{hi:.0}]"));
            at1024 = m;
        }
        if bytes.is_none() {
            base = at1024;
            cells.push(String::new());
        } else {
            cells.push(format!("{:+.0} ns", (1.0 / at1024 - 1.0 / base) / 1024.0 * 1e9));
        }
        t.row(cells);
    }
    let _ = writeln!(out, "{t}");
    Ok(())
}

/// The built-in agent with messages off (the report's beacon) and with relay (a one-byte hop
/// count from every MRV that has one, `comms.message_bytes = 64`): in process on one thread, and
/// as lockstep agent processes.
fn agent_rows(b: &mut Bench<'_>) -> Result<()> {
    let q = b.quick;
    let modes: [(&str, &[&str]); 2] = [
        ("messages off (the report's beacon)", &[]),
        ("relay, `comms.message_bytes = 64`", &["comms.message_bytes=64"]),
    ];
    let reps = if q { 1 } else { 3 };
    // A world holds 5 more descriptors per agent with inboxes: where RLIMIT_NOFILE cannot be
    // raised, 1,024 agent processes with messages may not fit (20,000 fit 940).
    let ceiling = runtime::limits::Limits::here().max_agents_with(true);
    let big = 1024.min(ceiling.n / 64 * 64);
    let mut t = Table::new(format!("messages: the built-in agent, median of {reps} [min–max]")).rights([
        "in process N = 40, agent-ticks/s".to_string(),
        "in process N = 1,024".to_string(),
        "lockstep N = 40, ticks/s".to_string(),
        format!("lockstep N = {big}"),
    ]);
    for (k, (label, set)) in modes.iter().enumerate() {
        say(&format!("messages: {label}"));
        let mut cells = vec![label.to_string()];
        // fig10's `cooperation` variant sets the beacon; relay is set on the scenario itself.
        let scenario = |n: usize, ticks: u64| -> Result<model::Scenario> {
            let mut s = fig10(n, ticks, set)?;
            if k == 1 {
                s.control.cooperation = model::scenario::Cooperation::Relay;
            }
            Ok(s)
        };
        for n in [40, 1024] {
            let s = scenario(n, if n == 40 { 626 } else { 100 })?;
            let mut v: Vec<f64> = (0..reps).map(|_| in_process(&s)).collect::<Result<_>>()?;
            let (m, lo, hi) = median_spread(&mut v);
            cells.push(format!("{:.2} M [{:.2}–{:.2}]", m / 1e6, lo / 1e6, hi / 1e6));
        }
        for n in [40, big] {
            let s = scenario(
                n,
                if q {
                    100
                } else if n == 40 {
                    1500
                } else {
                    100
                },
            )?;
            let mut v = Vec::new();
            for rep in 0..reps {
                let dir = b.work.join(format!("msg{k}-{n}-{rep}"));
                v.push(processes(&s, Wake::Auto, None, &dir)?.0);
            }
            let (m, lo, hi) = median_spread(&mut v);
            cells.push(format!("{m:.0} [{lo:.0}–{hi:.0}]"));
        }
        t.row(cells);
    }
    let _ = writeln!(
        b.out,
        "{t}\nThe sample is {} bytes with or without messages; with them each MRV also gets a {}-byte `Inbox` per tick.{}\n",
        std::mem::size_of::<SensorSample>(),
        std::mem::size_of::<ipc::Inbox>(),
        if big < 1024 {
            format!(
                " Lockstep ran at N = {big}: with messages this machine runs at most {} agent processes ({}).",
                ceiling.n, ceiling.bound_by
            )
        } else {
            String::new()
        }
    );
    Ok(())
}
