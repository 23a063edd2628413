//! A bare agent loop: one MRV joined to a running world over iceoryx2, written out step by
//! step instead of through `swarm agent` (the same steps `runtime::agent_loop::run` takes):
//! read the run spec, open this MRV's ports, say hello, then answer every sensor sample with
//! a command until the world says Stop. The estimator and controller are the report's
//! ([`Agent`]); replace `agent.tick_with` with your own to drive the MRV your way. In a run with
//! messages (`comms.message_bytes > 0`, e.g. `swarm run relay`) it also reads each tick's
//! inbox (the neighbours' messages) and sends one with `Command::set_message`.
//!
//! ```text
//! swarm run fig10 --variant cooperation --run demo --remote-agents 5..5 &
//! # once it says "world of run `demo` waiting for 1 agents":
//! cargo run --release --example bare_agent -- demo 5
//! ```

use std::time::Duration;

use agents::Agent;
use anyhow::{Context, Result, bail};
use ipc::{AgentPorts, Command, Inbox, Kind, Namespace, RunNames, SpecReader};
use model::{InitialConditions, Scenario};
use runtime::spec::{RunSpec, scenario_hash};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [run, id] = args.as_slice() else { bail!("usage: bare_agent RUN_ID MRV_ID (e.g. bare_agent demo 5)") };
    let id: u32 = id.parse().with_context(|| format!("MRV_ID `{id}`: expected an integer ≥ 0"))?;

    // 1. The run's namespace and its spec: scenario, run token, protocol version.
    let ns = Namespace::new(RunNames::new(run)?)?;
    let reader = SpecReader::open(&ns, &ipc::agent_node(id), Duration::from_secs(30))?;
    let spec = RunSpec::decode(&reader.read(&ns, Duration::from_secs(30))?).map_err(anyhow::Error::msg)?;
    if spec.protocol != ipc::PROTOCOL_VERSION {
        bail!("run `{run}` speaks protocol {}, this example speaks protocol {}", spec.protocol, ipc::PROTOCOL_VERSION);
    }
    let scenario: Scenario = toml::from_str(&spec.scenario_toml)?;
    let start = InitialConditions::generate(&scenario).mrvs.get(id as usize).cloned();
    let Some(start) = start.filter(|m| !m.parked) else { bail!("MRV {id} is not an agent of run `{run}`") };

    // 2. This MRV's ports: sensor samples in, commands out.
    let mut ports = AgentPorts::open(&ns, reader, id)?;
    // With messages, the neighbours' messages come on an inbox service beside the samples.
    let mut inbox = scenario.messages_on().then(|| Box::new(Inbox::default()));
    if inbox.is_some() {
        ports.open_inbox(&ns)?;
    }
    let mut agent = Agent::new(&scenario, id, &start);

    // 3. Hello: who we are, so the world counts us as joined.
    let mut hello = Command::default();
    hello.header.run_token = spec.run_token;
    hello.header.protocol = spec.protocol;
    hello.header.sender = id;
    hello.header.kind = Kind::Hello as u32;
    hello.pid = std::process::id();
    hello.scenario_hash = scenario_hash(&spec.scenario_toml);
    ports.send(&hello)?;

    // 4. One command per sample, until Stop. Waits block on the agent's wake event; every
    //    timeout is a chance to notice that the world is gone.
    let mut ticks = 0u64;
    loop {
        let step = ports.receive(|s| {
            if s.header.run_token != spec.run_token {
                return Step::Ignore; // another run's sample: not ours to answer
            }
            if s.header.kind == Kind::Stop as u32 {
                return Step::Stop;
            }
            // The inbox of this sample's tick: `messages()[k]` is what `neighbours()[k]` sent.
            let heard = match inbox.as_deref_mut() {
                Some(buf) => ports.inbox_for(s.header.tick, buf).unwrap_or(false).then_some(&*buf),
                None => None,
            };
            // ← your estimator and controller go here; a message of your own goes out with
            //   `cmd.set_message(&bytes)` (at most `comms.message_bytes`).
            let mut cmd = agent.tick_with(s, heard);
            cmd.header.run_token = spec.run_token;
            cmd.header.protocol = spec.protocol;
            Step::Answer(cmd, s.wake_after)
        })?;
        match step {
            Some(Step::Answer(cmd, wake)) => {
                ports.send_then_wake(&cmd, wake)?;
                ticks += 1;
            }
            Some(Step::Stop) => break,
            Some(Step::Ignore) => {}
            None => {
                ports.drain_wakeups();
                if !ports.has_sample() {
                    ports.wait(Duration::from_millis(100))?;
                }
                let world = nix::unistd::Pid::from_raw(spec.world_pid as i32);
                if nix::sys::signal::kill(world, None).is_err() {
                    bail!(
                        "the world of run `{run}` (pid {}) is gone after {}",
                        spec.world_pid,
                        model::text::count(ticks, "tick")
                    );
                }
            }
        }
    }
    println!("MRV {id}: answered {} of run `{run}`; the world said Stop", model::text::count(ticks, "tick"));
    Ok(())
}

/// What one sensor sample asks of the agent.
// One step a tick, moved once: no allocation for the 568-byte command.
#[allow(clippy::large_enum_variant)]
enum Step {
    Answer(Command, u32),
    Stop,
    Ignore,
}
