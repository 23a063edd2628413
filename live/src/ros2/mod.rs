//! `--ros2[=ENDPOINT]` and `--ros2-control A..B`: the run as the ROS 2 node `mrv_swarm` over
//! rmw_zenoh (feature `ros2`). Without the feature, asking is an error that says how to get it.
//!
//! Topics (every stamp is simulated time; frames are `map` and `mrv_I`):
//! `/clock` (`rosgraph_msgs/msg/Clock`), `/tf` (`tf2_msgs/msg/TFMessage`, `map` → `mrv_I`, true
//! poses), `/swarm/markers` (`visualization_msgs/msg/MarkerArray`), and per MRV `/mrv_I/pose`
//! (`geometry_msgs/msg/PoseStamped`, true), `/mrv_I/estimate`
//! (`geometry_msgs/msg/PoseWithCovarianceStamped`), `/mrv_I/mode` (`std_msgs/msg/String`); with
//! `--ros2-control`, `/mrv_I/sensors` out and `/mrv_I/cmd_vel` in (`remote::ros2::control`).
//! One message of each per recorded frame (`output.every`), after the world stepped: nothing
//! feeds back, so outputs are the same bytes with or without `--ros2`.

//!
//! Files: this one (what was asked, and `summary.json`'s `ros2`), [`topics`] (the messages of a
//! frame), [`publish`] (the node's publishers, feature `ros2`), [`export`] (the rosbag2 MCAP of
//! `swarm export --mcap --profile ros2`, feature `mcap`). The session and the control of MRVs
//! by `Twist` are the `remote` crate's (`remote::ros2`).

#[cfg(feature = "mcap")]
pub mod export;
#[cfg(feature = "ros2")]
pub mod publish;
pub mod topics;

use std::sync::{Arc, Mutex};

use anyhow::Result;
use serde::Serialize;

use crate::LiveOptions;
use base::errors::bad_input;
use outputs::writer::RunWriter;

/// What `summary.json`'s `ros2` says of a run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Ros2Info {
    /// The Zenoh endpoint the node connected to (a router, or a peer listening there).
    pub endpoint: String,
    pub domain: u32,
    pub node: String,
    /// A router or peer answered within 1.5 s of the start.
    pub linked: bool,
    /// Liveliness tokens the node declared: 1 for the node, 3 for the swarm's topics, 3 per
    /// MRV, 2 more per `--ros2-control` MRV.
    pub tokens: usize,
    /// Wall seconds declaring the run's publishers and their tokens, before the first tick.
    pub declare_s: f64,
    /// Frames published, and messages in them.
    pub frames: u64,
    pub messages: u64,
    /// Wall seconds spent encoding and publishing them (the world waits for it).
    pub publish_s: f64,
    /// `--ros2-control`: how the ROS 2 controlled MRVs were answered.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub control: Option<serde_json::Value>,
}

/// The command's ROS 2 node, shared by its runs.
#[derive(Clone, Default)]
pub struct Ros2Request {
    #[cfg(feature = "ros2")]
    node: Option<Arc<remote::ros2::Ros2Node>>,
    info: Arc<Mutex<Ros2Info>>,
}

impl std::fmt::Debug for Ros2Request {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ros2Request").field("on", &self.on()).finish()
    }
}

#[cfg(not(feature = "ros2"))]
const MISSING: &str =
    "this swarm was built without the `ros2` feature; rebuild with `cargo build --release --features ros2`";

impl Ros2Request {
    /// Checks the flags and opens the node for `--ros2`.
    pub fn start(out: &LiveOptions) -> Result<Self> {
        if out.ros2_domain.is_some() && out.ros2.is_none() {
            return Err(bad_input("--ros2-domain: only with --ros2 (the node it names the domain of)"));
        }
        if let Some(d) = out.ros2_domain
            && d > 232
        {
            return Err(bad_input(format!("--ros2-domain {d}: expected a ROS domain id 0..=232")));
        }
        let Some(endpoint) = &out.ros2 else { return Ok(Self::default()) };
        #[cfg(feature = "ros2")]
        {
            let domain = match out.ros2_domain {
                Some(d) => d,
                None => remote::ros2::domain_from_env()?,
            };
            let r = Self::open(endpoint, domain)?;
            if !out.quiet {
                let linked = r.info.lock().is_ok_and(|i| i.linked);
                tracing::info!(
                    "ROS 2: node /mrv_swarm in domain {domain} on {endpoint}{}",
                    if linked { "" } else { " (not linked yet)" }
                );
            }
            Ok(r)
        }
        #[cfg(not(feature = "ros2"))]
        {
            Err(bad_input(format!("--ros2={endpoint}: {MISSING}")))
        }
    }

    /// The node `/mrv_swarm` on `endpoint` in `domain`, once it is linked or has said it is not.
    #[cfg(feature = "ros2")]
    pub fn open(endpoint: &str, domain: u32) -> Result<Self> {
        let node = remote::ros2::Ros2Node::open("mrv_swarm", endpoint, domain, None)?;
        let linked = node.wait_for_link();
        let info =
            Ros2Info { endpoint: endpoint.into(), domain, node: "/mrv_swarm".into(), linked, ..Default::default() };
        Ok(Self { node: Some(Arc::new(node)), info: Arc::new(Mutex::new(info)) })
    }

    pub fn on(&self) -> bool {
        #[cfg(feature = "ros2")]
        {
            self.node.is_some()
        }
        #[cfg(not(feature = "ros2"))]
        {
            false
        }
    }

    #[cfg(feature = "ros2")]
    pub fn node(&self) -> Option<&Arc<remote::ros2::Ros2Node>> {
        self.node.as_ref()
    }

    /// Publishes `writer`'s frames, and puts the node's account into the run's `summary.json`.
    pub fn attach(&self, writer: &mut RunWriter, s: &model::Scenario) -> Result<()> {
        #[cfg(feature = "ros2")]
        if let Some(node) = &self.node {
            let out =
                publish::Ros2Out::new(node.clone(), writer.header(), writer.declarations(), s, self.info.clone())?;
            writer.observe(Box::new(out));
            let info = self.info.clone();
            writer.annotate_ros2(Box::new(move || {
                let i = info.lock().map(|i| i.clone()).unwrap_or_default();
                serde_json::to_value(i).unwrap_or_default()
            }));
        }
        let _ = (writer, s);
        Ok(())
    }

    /// Closes the node once its last run is written (its tokens leave the graph).
    pub fn close(self) {
        #[cfg(feature = "ros2")]
        if let Some(n) = self.node
            && let Ok(n) = Arc::try_unwrap(n)
        {
            n.close();
        }
    }

    /// Records the `--ros2-control` account of the run being written.
    pub fn set_control(&self, v: serde_json::Value) {
        if let Ok(mut i) = self.info.lock() {
            i.control = Some(v);
        }
    }
}
