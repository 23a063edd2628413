//! The world's and an agent's iceoryx2 ports, each service sized for the run's N.
//!
//! The world creates every service of the run (so a second world with the same run id fails at
//! once) and agents only open them. Each agent's command service admits exactly one publisher:
//! a second agent with the same id, or anyone else speaking for it, is refused by iceoryx2.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeCreateError;

use crate::error::{TransportError, iox};
use crate::msg::{Command, Inbox, SensorSample};
use crate::namespace::Namespace;
use crate::wait::wait_on;

type Svc = ipc::Service;

/// Samples a subscriber keeps before the oldest is overwritten (safe overflow: the world never
/// blocks on a slow agent). Sensors: enough for a stopped agent's backlog. Commands: more than
/// an agent can send in one lockstep tick even when it floods (the hostile test sends 12).
pub const SENSOR_BUFFER: usize = 4;
pub const COMMAND_BUFFER: usize = 16;
/// Extra subscribers/nodes per service beyond the run's own (a bridge, a probe, `iox2`).
pub const SPARE: usize = 4;
/// Event id the world listens for beyond the MRV ids: an agent was refused as a duplicate.
pub const EVENT_REFUSED: usize = 0;
/// How long a refused duplicate holds its [`refused_node`] after telling the world, so that the
/// world can see it is real (a bare notify with id 0 from anybody else is not a refusal).
pub const REFUSAL_HOLD: std::time::Duration = std::time::Duration::from_millis(500);

/// The name of the node a refused duplicate of agent `id` tells the world from.
pub fn refused_node(id: u32) -> String {
    format!("refused-{id}")
}

/// The pid in a node's id (0 if it cannot be read).
fn node_pid(node: &iceoryx2::identifiers::UniqueNodeId) -> u32 {
    node.pid::<Svc>().map_or(0, |p| p.value() as u32)
}

fn service_name(s: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(s).map_err(|e| iox("service name", s, e))
}

/// Event id of MRV `id` on the world's wake event (0 is [`EVENT_REFUSED`]).
#[inline]
pub fn event_of(id: u32) -> EventId {
    EventId::new(id as usize + 1)
}

/// MRV id of a world wake event id.
#[inline]
pub fn mrv_of(event: EventId) -> Option<u32> {
    event.as_value().checked_sub(1).map(|v| v as u32)
}

/// Room for a spec of `len` bytes and for the specs of later runs of the same session, which
/// differ in their seed and starts (a few digits each), never in size by half.
pub fn spec_capacity(len: usize) -> usize {
    2 * len + 4096
}

/// Creates a spec service (1 publisher, history 1) with room for `bytes`; nothing is sent yet.
fn spec_publisher(
    node: &Node<Svc>,
    name: &str,
    n: usize,
    bytes: &[u8],
    taken: &dyn Fn(String) -> TransportError,
) -> Result<Publisher<Svc, [u8], ()>, TransportError> {
    let service = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<[u8]>()
        .max_publishers(1)
        .max_subscribers(n + SPARE)
        .max_nodes(n + 1 + SPARE)
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .create()
        .map_err(|e| match e {
            PublishSubscribeCreateError::AlreadyExists => taken(name.to_string()),
            other => iox("creating", name, other),
        })?;
    let publisher = service
        .publisher_builder()
        .initial_max_slice_len(spec_capacity(bytes.len()))
        .create()
        .map_err(|e| iox("publishing on", name, e))?;
    Ok(publisher)
}

/// Publishes `bytes` once on a spec service (history 1 keeps it for late joiners).
fn send_spec(publisher: &Publisher<Svc, [u8], ()>, name: &str, bytes: &[u8]) -> Result<(), TransportError> {
    let capacity = publisher.initial_max_slice_len();
    if bytes.len() > capacity {
        return Err(TransportError::SpecTooLarge { bytes: bytes.len(), capacity });
    }
    let sample = publisher.loan_slice_uninit(bytes.len()).map_err(|e| iox("loaning on", name, e))?;
    sample.write_from_slice(bytes).send().map_err(|e| iox("sending on", name, e))?;
    Ok(())
}

/// A world → agent service (an agent's sensors, or its inbox) and the world's publisher on it:
/// one publisher, [`SENSOR_BUFFER`] samples, safe overflow. The inbox shares the sensors' buffer,
/// so an agent that has a sample in its buffer has that tick's inbox in its own.
fn to_agent_service<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Svc>,
    name: &str,
) -> Result<ToAgent<T>, TransportError> {
    let svc = node
        .service_builder(&service_name(name)?)
        .publish_subscribe::<T>()
        .max_publishers(1)
        .max_subscribers(1 + SPARE)
        .max_nodes(2 + SPARE)
        .subscriber_max_buffer_size(SENSOR_BUFFER)
        .history_size(0)
        .enable_safe_overflow(true)
        .create()
        .map_err(|e| iox("creating", name, e))?;
    let publisher =
        svc.publisher_builder().max_loaned_samples(1).create().map_err(|e| iox("publishing on", name, e))?;
    Ok((publisher, svc))
}

/// The world's side of a run.
pub struct WorldPorts {
    pub node: Node<Svc>,
    _spec: Publisher<Svc, [u8], ()>,
    _spec_json: Publisher<Svc, [u8], ()>,
    sensors: Vec<Publisher<Svc, SensorSample, ()>>,
    /// One per MRV when messages are on (`comms`), else none.
    inboxes: Vec<Publisher<Svc, Inbox, ()>>,
    inbox_services: Vec<InboxService>,
    wake_agent: Vec<Notifier<Svc>>,
    commands: Vec<Subscriber<Svc, Command, ()>>,
    wake_world: Listener<Svc>,
    /// The services themselves, to see who holds their ports ([`WorldPorts::sensor_readers`]).
    sensor_services: Vec<SensorService>,
    command_services: Vec<CommandService>,
}

type Service<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>;
/// A world → agent service and the world's publisher on it.
type ToAgent<T> = (Publisher<Svc, T, ()>, Service<T>);
type SensorService = Service<SensorSample>;
type CommandService = Service<Command>;
type InboxService = Service<Inbox>;

/// The first half of a world's services: the node and the two spec services, the spec not
/// yet sent ([`WorldPorts::begin`]). Agents may already open the spec services and wait.
pub struct SpecPorts<'a> {
    ns: &'a Namespace,
    n: usize,
    node: Node<Svc>,
    spec: (Publisher<Svc, [u8], ()>, &'a [u8]),
    spec_json: (Publisher<Svc, [u8], ()>, &'a [u8]),
    inboxes: bool,
}

impl WorldPorts {
    /// Creates every service of a run of `n` MRVs and publishes the run spec (bincode, for
    /// `swarm agent`, and JSON, for agents in other languages).
    pub fn create(ns: &Namespace, n: usize, spec: &[u8], spec_json: &[u8]) -> Result<Self, TransportError> {
        Self::begin(ns, n, spec, spec_json)?.finish()
    }

    /// Creates the node and the spec services only (a second world of the same run fails
    /// here), so that the world can spawn its agents while it holds a handful of file
    /// descriptors: every spawn copies the spawner's descriptor table, and once every service
    /// exists the world holds 13 per agent.
    pub fn begin<'a>(
        ns: &'a Namespace,
        n: usize,
        spec: &'a [u8],
        spec_json: &'a [u8],
    ) -> Result<SpecPorts<'a>, TransportError> {
        let names = ns.names();
        let node = ns.node("world")?;
        let taken = |service: String| TransportError::RunTaken { run: names.run().to_string(), service };
        let spec_pub = spec_publisher(&node, &names.spec(), n, spec, &taken)?;
        let spec_json_pub = spec_publisher(&node, &names.spec_json(), n, spec_json, &taken)?;
        Ok(SpecPorts { ns, n, node, spec: (spec_pub, spec), spec_json: (spec_json_pub, spec_json), inboxes: false })
    }
}

impl SpecPorts<'_> {
    /// Creates an inbox service per MRV too (`comms.message_bytes > 0`).
    pub fn with_inboxes(mut self, on: bool) -> Self {
        self.inboxes = on;
        self
    }

    /// Creates the rest of the services and sends the spec last: an agent that has read it
    /// may open its ports at once.
    pub fn finish(self) -> Result<WorldPorts, TransportError> {
        self.finish_then(&mut |_| {})
    }

    /// [`Self::finish`], calling `before_spec` with the services once they all exist and before
    /// the spec goes out (the world guards each MRV's files there: no agent has opened them).
    /// `before_spec` is a trait object so that the iceoryx2 builders below are compiled here
    /// once, not again in every crate that calls this (docs/development.md, the build).
    pub fn finish_then(self, before_spec: &mut dyn FnMut(&WorldPorts)) -> Result<WorldPorts, TransportError> {
        let Self { ns, n, node, spec: (spec_pub, spec), spec_json: (spec_json_pub, spec_json), inboxes: with_inboxes } =
            self;
        let names = ns.names();

        let wake_name = names.world_wake();
        let wake_service = node
            .service_builder(&service_name(&wake_name)?)
            .event()
            .max_notifiers(n + SPARE)
            .max_listeners(2)
            .max_nodes(n + 1 + SPARE)
            .event_id_max_value(n + 1)
            .create()
            .map_err(|e| iox("creating", &wake_name, e))?;
        let wake_world = wake_service.listener_builder().create().map_err(|e| iox("listening on", &wake_name, e))?;

        let mut sensors = Vec::with_capacity(n);
        let mut wake_agent = Vec::with_capacity(n);
        let mut commands = Vec::with_capacity(n);
        let mut sensor_services = Vec::with_capacity(n);
        let mut command_services = Vec::with_capacity(n);
        let (mut inboxes, mut inbox_services) = (Vec::new(), Vec::new());
        for id in 0..n as u32 {
            if with_inboxes {
                let (publisher, svc) = to_agent_service::<Inbox>(&node, &names.inbox(id))?;
                inboxes.push(publisher);
                inbox_services.push(svc);
            }
            let (publisher, svc) = to_agent_service::<SensorSample>(&node, &names.sensors(id))?;
            sensors.push(publisher);
            sensor_services.push(svc);

            let w = names.agent_wake(id);
            let svc = node
                .service_builder(&service_name(&w)?)
                .event()
                .max_notifiers(1 + SPARE)
                .max_listeners(1 + SPARE)
                .max_nodes(2 + SPARE)
                .event_id_max_value(1)
                .create()
                .map_err(|e| iox("creating", &w, e))?;
            wake_agent.push(svc.notifier_builder().create().map_err(|e| iox("notifying on", &w, e))?);

            let c = names.command(id);
            let svc = node
                .service_builder(&service_name(&c)?)
                .publish_subscribe::<Command>()
                .max_publishers(1)
                .max_subscribers(1 + SPARE)
                .max_nodes(2 + SPARE)
                .subscriber_max_buffer_size(COMMAND_BUFFER)
                .history_size(0)
                .enable_safe_overflow(true)
                .create()
                .map_err(|e| iox("creating", &c, e))?;
            commands.push(
                svc.subscriber_builder()
                    .buffer_size(COMMAND_BUFFER)
                    .create()
                    .map_err(|e| iox("subscribing to", &c, e))?,
            );
            command_services.push(svc);
        }
        let ports = WorldPorts {
            node,
            _spec: spec_pub,
            _spec_json: spec_json_pub,
            sensors,
            inboxes,
            inbox_services,
            wake_agent,
            commands,
            wake_world,
            sensor_services,
            command_services,
        };
        before_spec(&ports);
        send_spec(&ports._spec, &names.spec(), spec)?;
        send_spec(&ports._spec_json, &names.spec_json(), spec_json)?;
        Ok(ports)
    }
}

impl WorldPorts {
    pub fn len(&self) -> usize {
        self.sensors.len()
    }

    /// Delivers the run spec to agents that subscribed since the last call (iceoryx2 hands
    /// history to new subscribers only when the publisher updates its connections); call it
    /// while agents are joining.
    pub fn offer_spec(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self._spec.update_connections();
        let _ = self._spec_json.update_connections();
    }

    pub fn is_empty(&self) -> bool {
        self.sensors.is_empty()
    }

    /// Publishes the spec of the next run of this session (its bincode and JSON forms): agents
    /// told [`crate::Kind::Next`] read it on the spec subscriber they joined with, and late
    /// joiners get it as history.
    pub fn publish_spec(&self, spec: &[u8], spec_json: &[u8], names: &crate::RunNames) -> Result<(), TransportError> {
        send_spec(&self._spec, &names.spec(), spec)?;
        send_spec(&self._spec_json, &names.spec_json(), spec_json)
    }

    /// Publishes one sensor sample to agent `id` (a copy into the loaned shared-memory chunk;
    /// the agent reads it in place) and wakes the agent. Returns false when the agent's wake
    /// listener is gone (its process died or has not started).
    pub fn send_sensors(&self, id: u32, sample: &SensorSample) -> Result<bool, TransportError> {
        self.publish_sensors(id, sample)?;
        self.wake(id)
    }

    /// Publishes one sensor sample to agent `id` without waking it: the world wakes every agent
    /// once all samples of the tick are out, or nobody when the agents poll.
    pub fn publish_sensors(&self, id: u32, sample: &SensorSample) -> Result<(), TransportError> {
        let chunk =
            self.sensors[id as usize].loan_uninit().map_err(|e| iox("loaning sensors for", &id.to_string(), e))?;
        chunk.write_payload(*sample).send().map_err(|e| iox("sending sensors to", &id.to_string(), e))?;
        Ok(())
    }

    /// [`Self::publish_sensors`] of a sample that `stamp` completes in the loaned chunk: one
    /// copy of its 2.7 kB, where stamping a copy first made two (3 % of the world's time at
    /// N = 1,024).
    pub fn publish_sensors_stamped(
        &self,
        id: u32,
        sample: &SensorSample,
        stamp: impl FnOnce(&mut SensorSample),
    ) -> Result<(), TransportError> {
        let chunk =
            self.sensors[id as usize].loan_uninit().map_err(|e| iox("loaning sensors for", &id.to_string(), e))?;
        let mut s = chunk.write_payload(*sample);
        stamp(s.payload_mut());
        s.send().map_err(|e| iox("sending sensors to", &id.to_string(), e))?;
        Ok(())
    }

    /// Publishes agent `id`'s inbox under `header` (its sample's: run token, protocol, tick),
    /// before its sample of the same tick; one copy, into the loaned chunk.
    pub fn publish_inbox(&self, id: u32, inbox: &Inbox, header: crate::msg::Header) -> Result<(), TransportError> {
        let Some(publisher) = self.inboxes.get(id as usize) else { return Ok(()) };
        let chunk = publisher.loan_uninit().map_err(|e| iox("loaning an inbox for", &id.to_string(), e))?;
        let mut sample = chunk.write_payload(*inbox);
        sample.payload_mut().header = header;
        sample.send().map_err(|e| iox("sending the inbox to", &id.to_string(), e))?;
        Ok(())
    }

    /// The processes (pids) that subscribe to agent `id`'s inbox (none without messages).
    pub fn inbox_readers(&self, id: u32, out: &mut Vec<u32>) {
        out.clear();
        if let Some(svc) = self.inbox_services.get(id as usize) {
            svc.dynamic_config().list_subscribers(|d| {
                out.push(node_pid(&d.node_id));
                CallbackProgression::Continue
            });
        }
    }

    /// Wakes agent `id`; false when its wake listener is gone.
    pub fn wake(&self, id: u32) -> Result<bool, TransportError> {
        let woken = self.wake_agent[id as usize].notify().map_err(|e| iox("waking agent", &id.to_string(), e))?;
        Ok(woken > 0)
    }

    /// Hands every command waiting from agent `id` to `f`, oldest first.
    pub fn receive_commands(&self, id: u32, mut f: impl FnMut(&Command)) -> Result<usize, TransportError> {
        let mut n = 0;
        while let Some(s) =
            self.commands[id as usize].receive().map_err(|e| iox("receiving from agent", &id.to_string(), e))?
        {
            f(&s);
            n += 1;
        }
        Ok(n)
    }

    /// The processes (pids) that subscribe to agent `id`'s sensors: its own agent, and anyone
    /// else who opened them. iceoryx2 names each port's node, and a node's id carries the pid
    /// of the process that created it.
    pub fn sensor_readers(&self, id: u32, out: &mut Vec<u32>) {
        out.clear();
        self.sensor_services[id as usize].dynamic_config().list_subscribers(|d| {
            out.push(node_pid(&d.node_id));
            CallbackProgression::Continue
        });
    }

    /// The ids of the publishers on agent `id`'s services (the world's on its sensors and inbox,
    /// its agent's on its command service), which name their shared-memory files
    /// ([`crate::port_files`]).
    pub fn publisher_ids(&self, id: u32, out: &mut Vec<(u128, crate::Port)>) {
        out.clear();
        let i = id as usize;
        out.push((self.sensors[i].id().value(), crate::Port::Sensors));
        if let Some(p) = self.inboxes.get(i) {
            out.push((p.id().value(), crate::Port::Inbox));
        }
        self.command_services[i].dynamic_config().list_publishers(|d| {
            out.push((d.publisher_id.value(), crate::Port::Commands));
            CallbackProgression::Continue
        });
    }

    /// The processes (pids) that hold a publisher on agent `id`'s command service (at most one:
    /// the service admits one publisher).
    pub fn command_writers(&self, id: u32, out: &mut Vec<u32>) {
        out.clear();
        self.command_services[id as usize].dynamic_config().list_publishers(|d| {
            out.push(node_pid(&d.node_id));
            CallbackProgression::Continue
        });
    }

    /// Waits up to `timeout` for agents to signal; calls `f` with each event id (see
    /// [`mrv_of`]). Zero polls; any other timeout is honoured (see [`crate::wait`]).
    pub fn wait(&self, timeout: Duration, mut f: impl FnMut(EventId)) -> Result<(), TransportError> {
        wait_on(&self.wake_world, timeout, |a: EventActivation| f(a.id))
            .map(|_| ())
            .map_err(|e| iox("waiting on", "world wake", e))
    }
}

/// An agent's side of a run.
pub struct AgentPorts {
    pub node: Node<Svc>,
    pub id: u32,
    _spec: Subscriber<Svc, [u8], ()>,
    sensors: Subscriber<Svc, SensorSample, ()>,
    wake_me: Listener<Svc>,
    command: Publisher<Svc, Command, ()>,
    wake_world: Notifier<Svc>,
    /// The inbox (`comms`), once opened ([`AgentPorts::open_inbox`]), and an inbox of a later
    /// tick than the sample in hand, kept for its own sample.
    inbox: Option<Subscriber<Svc, Inbox, ()>>,
    inbox_ahead: std::cell::RefCell<Option<Box<Inbox>>>,
}

/// Reads the run spec that the world publishes (history 1).
pub struct SpecReader {
    node: Node<Svc>,
    sub: Subscriber<Svc, [u8], ()>,
}

impl SpecReader {
    /// Opens the spec service, waiting up to `timeout` for a world to create it.
    pub fn open(ns: &Namespace, node_name: &str, timeout: Duration) -> Result<Self, TransportError> {
        Self::open_unless(ns, node_name, timeout, &|| false)
    }

    /// [`Self::open`], giving up early (`TransportError::GaveUp`) as soon as `give_up()` holds
    /// (a signal, a parent that died while the world was still starting).
    pub fn open_unless(
        ns: &Namespace,
        node_name: &str,
        timeout: Duration,
        give_up: &dyn Fn() -> bool,
    ) -> Result<Self, TransportError> {
        let node = ns.node(node_name)?;
        let spec_name = ns.names().spec();
        let started = Instant::now();
        let mut pause = Duration::from_millis(5);
        let service = loop {
            match node.service_builder(&service_name(&spec_name)?).publish_subscribe::<[u8]>().open() {
                Ok(s) => break s,
                Err(_) if give_up() => return Err(TransportError::GaveUp { run: ns.names().run().to_string() }),
                Err(_) if started.elapsed() < timeout => {
                    std::thread::sleep(pause);
                    pause = (pause * 2).min(Duration::from_millis(50));
                }
                Err(_) => {
                    return Err(TransportError::NoWorld {
                        run: ns.names().run().to_string(),
                        service: spec_name,
                        waited_ms: started.elapsed().as_millis() as u64,
                    });
                }
            }
        };
        let sub = service.subscriber_builder().create().map_err(|e| iox("subscribing to", &spec_name, e))?;
        Ok(Self { node, sub })
    }

    /// The newest spec if one has arrived.
    pub fn try_read(&self) -> Result<Option<Vec<u8>>, TransportError> {
        Ok(self.sub.receive().map_err(|e| iox("receiving", "spec", e))?.map(|s| s.payload().to_vec()))
    }

    /// Waits up to `timeout` for the spec, polling with exponential back-off (2 → 50 ms):
    /// a thousand agents polling every 2 ms while the world is still spawning starved it.
    pub fn read(&self, ns: &Namespace, timeout: Duration) -> Result<Vec<u8>, TransportError> {
        self.read_unless(ns, timeout, &|| false)
    }

    /// [`Self::read`], giving up early as soon as `give_up()` holds.
    pub fn read_unless(
        &self,
        ns: &Namespace,
        timeout: Duration,
        give_up: &dyn Fn() -> bool,
    ) -> Result<Vec<u8>, TransportError> {
        let started = Instant::now();
        let mut pause = Duration::from_millis(2);
        loop {
            if let Some(b) = self.try_read()? {
                return Ok(b);
            }
            if give_up() {
                return Err(TransportError::GaveUp { run: ns.names().run().to_string() });
            }
            if started.elapsed() > timeout {
                return Err(TransportError::NoWorld {
                    run: ns.names().run().to_string(),
                    service: ns.names().spec(),
                    waited_ms: started.elapsed().as_millis() as u64,
                });
            }
            std::thread::sleep(pause);
            pause = (pause * 2).min(Duration::from_millis(50));
        }
    }

    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }
}

impl AgentPorts {
    /// Opens agent `id`'s services on the node that read the spec.
    pub fn open(ns: &Namespace, reader: SpecReader, id: u32) -> Result<Self, TransportError> {
        let names = ns.names();
        let SpecReader { node, sub: spec } = reader;
        let c = names.command(id);
        let svc = node
            .service_builder(&service_name(&c)?)
            .publish_subscribe::<Command>()
            .open()
            .map_err(|e| iox("opening", &c, e))?;
        let command = svc.publisher_builder().max_loaned_samples(1).create().map_err(|e| match e {
            PublisherCreateError::ExceedsMaxSupportedPublishers => {
                TransportError::AgentTaken { run: names.run().to_string(), id }
            }
            other => iox("publishing on", &c, other),
        })?;
        let s = names.sensors(id);
        let svc = node
            .service_builder(&service_name(&s)?)
            .publish_subscribe::<SensorSample>()
            .open()
            .map_err(|e| iox("opening", &s, e))?;
        let sensors =
            svc.subscriber_builder().buffer_size(SENSOR_BUFFER).create().map_err(|e| iox("subscribing to", &s, e))?;
        let w = names.agent_wake(id);
        let svc = node.service_builder(&service_name(&w)?).event().open().map_err(|e| iox("opening", &w, e))?;
        let wake_me = svc.listener_builder().create().map_err(|e| iox("listening on", &w, e))?;
        let ww = names.world_wake();
        let svc = node.service_builder(&service_name(&ww)?).event().open().map_err(|e| iox("opening", &ww, e))?;
        let wake_world = svc.notifier_builder().create().map_err(|e| iox("notifying on", &ww, e))?;
        Ok(Self {
            node,
            id,
            _spec: spec,
            sensors,
            wake_me,
            command,
            wake_world,
            inbox: None,
            inbox_ahead: Default::default(),
        })
    }

    /// The run spec published since this agent last read one (the next run's, after
    /// [`crate::Kind::Next`]), if any.
    pub fn next_spec(&self) -> Result<Option<Vec<u8>>, TransportError> {
        let mut newest = None;
        while let Some(s) = self._spec.receive().map_err(|e| iox("receiving", "spec", e))? {
            newest = Some(s.payload().to_vec());
        }
        Ok(newest)
    }

    /// Whether this agent reads an inbox ([`AgentPorts::open_inbox`]).
    pub fn has_inbox(&self) -> bool {
        self.inbox.is_some()
    }

    /// Subscribes to this agent's inbox of neighbour messages (a run with `comms`).
    pub fn open_inbox(&mut self, ns: &Namespace) -> Result<(), TransportError> {
        let name = ns.names().inbox(self.id);
        let svc = self
            .node
            .service_builder(&service_name(&name)?)
            .publish_subscribe::<Inbox>()
            .open()
            .map_err(|e| iox("opening", &name, e))?;
        let sub = svc
            .subscriber_builder()
            .buffer_size(SENSOR_BUFFER)
            .create()
            .map_err(|e| iox("subscribing to", &name, e))?;
        self.inbox = Some(sub);
        Ok(())
    }

    /// The inbox of tick `tick` (the sample in hand), into `out`; false when none came (no inbox
    /// service, or it was overwritten in a backlog). Older inboxes are dropped on the way, and a
    /// newer one is kept for its sample.
    pub fn inbox_for(&self, tick: u64, out: &mut Inbox) -> Result<bool, TransportError> {
        let Some(sub) = &self.inbox else { return Ok(false) };
        let mut ahead_slot = self.inbox_ahead.borrow_mut();
        if let Some(ahead) = ahead_slot.as_deref() {
            if ahead.header.tick > tick {
                return Ok(false);
            }
            let found = ahead.header.tick == tick;
            if found {
                *out = *ahead;
            }
            *ahead_slot = None;
            if found {
                return Ok(true);
            }
        }
        while let Some(s) = sub.receive().map_err(|e| iox("receiving", "inbox", e))? {
            let t = s.payload().header.tick;
            if t == tick {
                *out = *s.payload();
                return Ok(true);
            }
            if t > tick {
                *ahead_slot = Some(Box::new(*s.payload()));
                return Ok(false);
            }
        }
        Ok(false)
    }

    /// Tells the world that a duplicate agent was refused (best effort). `node` must be named
    /// [`refused_node`]: the world counts a refusal only while such a node is alive, so the
    /// node is held for [`REFUSAL_HOLD`] after the notify.
    pub fn notify_refused(ns: &Namespace, node: &Node<Svc>) {
        let ww = ns.names().world_wake();
        if let Ok(name) = service_name(&ww)
            && let Ok(svc) = node.service_builder(&name).event().open()
            && let Ok(n) = svc.notifier_builder().create()
        {
            let _ = n.notify_with_custom_event_id(EventId::new(EVENT_REFUSED));
            std::thread::sleep(REFUSAL_HOLD);
        }
    }

    /// The next sensor sample, read in place from shared memory, handed to `f`.
    pub fn receive<R>(&self, f: impl FnOnce(&SensorSample) -> R) -> Result<Option<R>, TransportError> {
        match self.sensors.receive().map_err(|e| iox("receiving", "sensors", e))? {
            Some(s) => Ok(Some(f(&s))),
            None => Ok(None),
        }
    }

    /// Whether a sample is waiting (cheap; used while spinning).
    #[inline]
    pub fn has_sample(&self) -> bool {
        self.sensors.has_samples().unwrap_or(false)
    }

    /// Blocks up to `timeout` for the world's wake-up (see [`crate::wait`]).
    pub fn wait(&self, timeout: Duration) -> Result<(), TransportError> {
        wait_on(&self.wake_me, timeout, |_| {}).map(|_| ()).map_err(|e| iox("waiting on", "agent wake", e))
    }

    /// The file descriptor the world's wake-ups of this agent arrive on ([`wait_any`]).
    fn wake_fd(&self) -> std::os::fd::BorrowedFd<'_> {
        use iceoryx2::prelude::FileDescriptorBased;
        // SAFETY: the descriptor is the listener's, open for as long as `self` (and so the
        // borrow) lives.
        unsafe { std::os::fd::BorrowedFd::borrow_raw(self.wake_me.file_descriptor().native_handle()) }
    }

    /// Drains pending wake-ups without blocking.
    pub fn drain_wakeups(&self) {
        let _ = wait_on(&self.wake_me, Duration::ZERO, |_| {});
    }

    /// Publishes a command (or hello) and wakes the world.
    pub fn send(&self, cmd: &Command) -> Result<(), TransportError> {
        self.send_then_wake(cmd, crate::msg::WORLD_ID)
    }

    /// Publishes a command and, unless `next` is [`crate::msg::NO_WAKE`] (everyone polls),
    /// wakes the world.
    pub fn send_then_wake(&self, cmd: &Command, next: u32) -> Result<(), TransportError> {
        let chunk = self.command.loan_uninit().map_err(|e| iox("loaning", "command", e))?;
        chunk.write_payload(*cmd).send().map_err(|e| iox("sending", "command", e))?;
        if next != crate::msg::NO_WAKE {
            self.wake_world.notify_with_custom_event_id(event_of(self.id)).map_err(|e| iox("waking", "world", e))?;
        }
        Ok(())
    }
}

/// Blocks up to `timeout` until the world wakes any of `agents` (the MRVs one process hosts):
/// one `poll(2)` over their wake-up descriptors, so a process of K agents wakes once per tick,
/// not K times. The wake-ups stay pending for [`AgentPorts::drain_wakeups`]; a signal ends the
/// wait early, as for one agent.
pub fn wait_any(agents: &[&AgentPorts], timeout: Duration) -> Result<(), TransportError> {
    use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
    let mut fds: Vec<PollFd<'_>> = agents.iter().map(|a| PollFd::new(a.wake_fd(), PollFlags::POLLIN)).collect();
    let ms = u16::try_from(timeout.as_millis().max(1)).unwrap_or(u16::MAX);
    match poll(&mut fds, PollTimeout::from(ms)) {
        Ok(_) | Err(nix::errno::Errno::EINTR) => Ok(()),
        Err(e) => Err(iox("waiting on", "the agents' wake-ups", e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Kind;
    use crate::names::RunNames;
    use std::sync::atomic::{AtomicBool, Ordering};

    /// Removes the run's files even when the test fails.
    struct Cleanup(Namespace);
    impl Drop for Cleanup {
        fn drop(&mut self) {
            self.0.remove_files();
        }
    }

    /// iceoryx2 0.10 truncates a timeout below 1 µs to `{0, 0}`, which the kernel reads as "no
    /// timeout": without [`crate::wait`] this wait never returns. A watchdog thread fails the
    /// test binary after 10 s (removing the run's files) instead of letting it hang.
    #[test]
    fn a_sub_microsecond_wait_returns() {
        let run = format!("us-{}", std::process::id());
        let ns = Namespace::new(RunNames::new(&run).expect("run id")).expect("namespace");
        let guard = Cleanup(ns.clone());
        {
            let world = WorldPorts::create(&ns, 1, b"spec", b"{}").expect("world");
            let done = std::sync::Arc::new(AtomicBool::new(false));
            let watchdog = {
                let (ns, done) = (ns.clone(), done.clone());
                std::thread::spawn(move || {
                    let t = Instant::now();
                    while !done.load(Ordering::SeqCst) {
                        if t.elapsed() > Duration::from_secs(10) {
                            eprintln!(
                                "a_sub_microsecond_wait_returns: a 500 ns wait blocked for 10 s (iceoryx2 read it as 'forever')"
                            );
                            ns.remove_files();
                            std::process::exit(101);
                        }
                        std::thread::sleep(Duration::from_millis(10));
                    }
                })
            };
            for ns_wait in [1u64, 300, 500, 999] {
                world.wait(Duration::from_nanos(ns_wait), |_| {}).expect("wait");
            }
            done.store(true, Ordering::SeqCst);
            watchdog.join().expect("watchdog");
        }
        drop(guard);
    }

    #[test]
    fn world_and_agent_exchange_and_duplicates_are_refused() {
        let run = format!("ut-{}", std::process::id());
        let ns = Namespace::new(RunNames::new(&run).expect("run id")).expect("namespace");
        let guard = Cleanup(ns.clone());
        {
            let world = WorldPorts::create(&ns, 2, b"spec-bytes", b"{}").expect("world");
            assert!(matches!(WorldPorts::create(&ns, 2, b"x", b"{}"), Err(TransportError::RunTaken { .. })));
            let join = |name: &str| {
                let reader = SpecReader::open(&ns, name, Duration::from_secs(2)).expect("open spec");
                for _ in 0..1000 {
                    world.offer_spec();
                    if let Some(b) = reader.try_read().expect("read") {
                        return (reader, b);
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                panic!("no spec");
            };
            let (reader, spec) = join("agent-1");
            assert_eq!(spec, b"spec-bytes");
            let agent = AgentPorts::open(&ns, reader, 1).expect("agent");
            let (reader2, _) = join("agent-1b");
            assert!(matches!(AgentPorts::open(&ns, reader2, 1), Err(TransportError::AgentTaken { id: 1, .. })));

            let mut s = SensorSample::default();
            s.header.tick = 7;
            s.header.kind = Kind::Sensors as u32;
            assert!(world.send_sensors(1, &s).expect("send"));
            agent.wait(Duration::from_secs(1)).expect("wake");
            let tick = agent.receive(|x| x.header.tick).expect("receive");
            assert_eq!(tick, Some(7));
            let mut c = Command::default();
            c.header.tick = 7;
            agent.send(&c).expect("command");
            let mut ids = Vec::new();
            world.wait(Duration::from_secs(1), |e| ids.push(mrv_of(e))).expect("wait");
            assert_eq!(ids, vec![Some(1)]);
            let mut got = Vec::new();
            world.receive_commands(1, |c| got.push(c.header.tick)).expect("receive");
            assert_eq!(got, vec![7]);
        }
        drop(guard);
        assert!(ns.files().is_empty(), "left behind: {:?}", ns.files());
    }
}
