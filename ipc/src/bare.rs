//! The bare iceoryx2 fan-out that `swarm bench` measures the run's transport against: per peer
//! a sample publisher, a wake event and a reply subscriber, and the world's own wake event, as
//! [`crate::ports`] uses them, carrying a [`SensorSample`] down and a [`Command`] up, and nothing
//! of the framework (no validation, no spec, no sizing for N, the messages' contents never
//! read). The bench times and spawns; the services live here, beside the run's own and of the
//! same payload types, so that iceoryx2's generic service code is compiled once in the
//! workspace and not again for the bench (docs/development.md).

use std::time::Duration;

use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::error::iox;
use crate::{Command, SensorSample, TransportError};

type Svc = ipc::Service;

/// A sample's size: what the world sends an agent each tick.
pub const DOWN: usize = std::mem::size_of::<SensorSample>();
/// A reply's size: what an agent answers.
pub const UP: usize = std::mem::size_of::<Command>();
/// The tick of a sample that tells a peer to stop.
const STOP: u64 = u64::MAX;

fn name(s: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(s).map_err(|e| iox("naming", s, e))
}

/// The world side: per peer a sample publisher, a wake notifier and a reply subscriber, and the
/// world's own wake event.
pub struct BareWorld {
    down: Vec<Publisher<Svc, SensorSample, ()>>,
    wake: Vec<Notifier<Svc>>,
    up: Vec<Subscriber<Svc, Command, ()>>,
    world_wake: Listener<Svc>,
}

impl BareWorld {
    /// Creates the services of `n` peers on `node`.
    pub fn open(node: &Node<Svc>, n: usize) -> Result<Self, TransportError> {
        let (mut down, mut wake, mut up) = (Vec::new(), Vec::new(), Vec::new());
        for i in 0..n {
            let s = format!("b/{i}/down");
            let d = node
                .service_builder(&name(&s)?)
                .publish_subscribe::<SensorSample>()
                .max_publishers(1)
                .max_subscribers(2)
                .subscriber_max_buffer_size(2)
                .create()
                .map_err(|e| iox("creating", &s, e))?;
            down.push(d.publisher_builder().create().map_err(|e| iox("publishing on", &s, e))?);
            let s = format!("b/{i}/wake");
            let w = node.service_builder(&name(&s)?).event().create().map_err(|e| iox("creating", &s, e))?;
            wake.push(w.notifier_builder().create().map_err(|e| iox("notifying on", &s, e))?);
            let s = format!("b/{i}/up");
            let u = node
                .service_builder(&name(&s)?)
                .publish_subscribe::<Command>()
                .max_publishers(1)
                .max_subscribers(2)
                .subscriber_max_buffer_size(4)
                .create()
                .map_err(|e| iox("creating", &s, e))?;
            up.push(u.subscriber_builder().create().map_err(|e| iox("subscribing to", &s, e))?);
        }
        let ww = node
            .service_builder(&name("b/world")?)
            .event()
            .max_notifiers(n + 2)
            .max_nodes(n + 4)
            .create()
            .map_err(|e| iox("creating", "b/world", e))?;
        let world_wake = ww.listener_builder().create().map_err(|e| iox("listening on", "b/world", e))?;
        Ok(Self { down, wake, up, world_wake })
    }

    pub fn len(&self) -> usize {
        self.down.len()
    }

    pub fn is_empty(&self) -> bool {
        self.down.is_empty()
    }

    /// Sends every peer a sample (the stop sample if `stop`), each followed by its wake event
    /// if `events`.
    pub fn send_all(&mut self, stop: bool, events: bool) -> Result<(), TransportError> {
        let mut payload = SensorSample::default();
        payload.header.tick = if stop { STOP } else { 7 };
        for (down, wake) in self.down.iter().zip(&self.wake) {
            let sample = down.loan_uninit().map_err(|e| iox("loaning on", "b/down", e))?;
            sample.write_payload(payload).send().map_err(|e| iox("sending on", "b/down", e))?;
            if events {
                wake.notify().map_err(|e| iox("notifying on", "b/wake", e))?;
            }
        }
        Ok(())
    }

    /// Takes the replies of the peers not yet marked in `got` (one reply per peer and round):
    /// marks those that answered and returns how many they are.
    pub fn take_replies(&self, got: &mut [bool]) -> Result<usize, TransportError> {
        let mut new = 0;
        for (got, up) in got.iter_mut().zip(&self.up) {
            if !*got && up.receive().map_err(|e| iox("receiving on", "b/up", e))?.is_some() {
                *got = true;
                new += 1;
            }
        }
        Ok(new)
    }

    /// Waits up to `timeout` for the world's wake event.
    pub fn wait(&self, timeout: Duration) {
        let _ = crate::wait::wait_on(&self.world_wake, timeout, |_| {});
    }
}

/// What a peer found on its sample service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    Nothing,
    Sample,
    Stop,
}

/// The peer side of peer `id`: its sample subscriber, wake listener, reply publisher and the
/// world's wake notifier.
pub struct BarePeer {
    down: Subscriber<Svc, SensorSample, ()>,
    me: Listener<Svc>,
    up: Publisher<Svc, Command, ()>,
    world: Notifier<Svc>,
}

impl BarePeer {
    /// Opens peer `id`'s services (they fail until the world has created them).
    pub fn open(node: &Node<Svc>, id: usize) -> Result<Self, TransportError> {
        let s = format!("b/{id}/down");
        let d = node
            .service_builder(&name(&s)?)
            .publish_subscribe::<SensorSample>()
            .open()
            .map_err(|e| iox("opening", &s, e))?;
        let s = format!("b/{id}/wake");
        let w = node.service_builder(&name(&s)?).event().open().map_err(|e| iox("opening", &s, e))?;
        let s = format!("b/{id}/up");
        let u = node
            .service_builder(&name(&s)?)
            .publish_subscribe::<Command>()
            .open()
            .map_err(|e| iox("opening", &s, e))?;
        let ww = node.service_builder(&name("b/world")?).event().open().map_err(|e| iox("opening", "b/world", e))?;
        Ok(Self {
            down: d.subscriber_builder().create().map_err(|e| iox("subscribing to", "b/down", e))?,
            me: w.listener_builder().create().map_err(|e| iox("listening on", "b/wake", e))?,
            up: u.publisher_builder().create().map_err(|e| iox("publishing on", "b/up", e))?,
            world: ww.notifier_builder().create().map_err(|e| iox("notifying on", "b/world", e))?,
        })
    }

    /// Takes the next sample, if one is there.
    pub fn receive(&self) -> Result<Delivery, TransportError> {
        Ok(match self.down.receive().map_err(|e| iox("receiving on", "b/down", e))? {
            None => Delivery::Nothing,
            Some(s) if s.header.tick == STOP => Delivery::Stop,
            Some(_) => Delivery::Sample,
        })
    }

    /// Answers, and wakes the world if `notify`.
    pub fn reply(&self, notify: bool) -> Result<(), TransportError> {
        let sample = self.up.loan_uninit().map_err(|e| iox("loaning on", "b/up", e))?;
        sample.write_payload(Command::default()).send().map_err(|e| iox("sending on", "b/up", e))?;
        if notify {
            self.world.notify().map_err(|e| iox("notifying on", "b/world", e))?;
        }
        Ok(())
    }

    /// Waits up to `timeout` for this peer's wake event.
    pub fn wait(&self, timeout: Duration) {
        let _ = crate::wait::wait_on(&self.me, timeout, |_| {});
    }
}
