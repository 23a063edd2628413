//! `--ros2`: each recorded frame published on the node's topics ([`super::topics`]).

use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::Result;

use remote::ros2::{Ros2Node, Ros2Publisher};

use super::Ros2Info;
use super::topics::Ros2Topics;
use recording::{Frame, FrameObserver, Header};

pub struct Ros2Out {
    topics: Ros2Topics,
    publishers: Vec<Ros2Publisher>,
    info: Arc<Mutex<Ros2Info>>,
    node: Arc<Ros2Node>,
    frames: u64,
    messages: u64,
    busy_s: f64,
}

impl Ros2Out {
    /// Declares the run's publishers (their tokens appear in `ros2 topic list` now).
    pub fn new(
        node: Arc<Ros2Node>,
        header: &Header,
        declarations: &recording::RunDeclarations,
        s: &model::Scenario,
        info: Arc<Mutex<Ros2Info>>,
    ) -> Result<Self> {
        let t = Instant::now();
        let topics = Ros2Topics::new(header, s.vehicle.body_radius).with_declarations(declarations.clone());
        let publishers =
            topics.topics().iter().map(|t| node.publisher_of(&t.name, &t.ty, t.qos, true)).collect::<Result<_>>()?;
        if let Ok(mut i) = info.lock() {
            // A command's runs share the node; each run's account starts afresh.
            i.tokens = node.tokens();
            i.control = None;
            i.declare_s = t.elapsed().as_secs_f64();
        }
        Ok(Self { topics, publishers, info, node, frames: 0, messages: 0, busy_s: 0.0 })
    }

    fn account(&self) {
        if let Ok(mut i) = self.info.lock() {
            // The most alive at once: `--ros2-control`'s endpoints go before the run's end.
            i.tokens = i.tokens.max(self.node.tokens());
            i.frames = self.frames;
            i.messages = self.messages;
            i.publish_s = self.busy_s;
        }
    }
}

impl FrameObserver for Ros2Out {
    fn frame(&mut self, f: &Frame) -> Result<()> {
        let t = Instant::now();
        let pubs = &mut self.publishers;
        let mut sent = 0;
        self.topics.frame(f, |k, bytes| {
            sent += 1;
            pubs[k].publish_cdr(bytes)
        })?;
        self.messages += sent;
        self.frames += 1;
        self.busy_s += t.elapsed().as_secs_f64();
        if self.frames == 1 {
            // While `--ros2-control`'s endpoints are alive (they go before the run's end).
            self.account();
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<()> {
        self.account();
        Ok(())
    }
}
