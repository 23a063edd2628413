//! One ROS 2 node on a zenoh session, as rmw_zenoh_cpp makes one: a peer session connected to
//! a router (`tcp/localhost:7447` unless told), a liveliness token for the node and one per
//! publisher and subscription, data on rmw_zenoh's key expressions with its attachment.

use std::path::Path;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Result, anyhow};
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;

use ros2::cdr::CdrWriter;
use ros2::graph::{self, Attachment, EntityKind, NodeName, Qos};
use ros2::msgs::Message;
use ros2::types::TypeInfo;

use base::errors::bad_input;

/// Where rmw_zenoh expects its router.
pub const DEFAULT_ENDPOINT: &str = "tcp/localhost:7447";
/// How long closing waits for the send queue to drain.
const CLOSE_LINGER: Duration = Duration::from_millis(150);
/// How long opening waits to see a router or peer before it warns (and goes on).
const LINK_WAIT: Duration = Duration::from_millis(1500);

/// `ROS_DOMAIN_ID` if set (0 to 232), else 0.
pub fn domain_from_env() -> Result<u32> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if !v.trim().is_empty() => v
            .trim()
            .parse::<u32>()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or_else(|| bad_input(format!("ROS_DOMAIN_ID={v}: expected a domain id 0..=232"))),
        _ => Ok(0),
    }
}

/// The node `mrv_swarm` (or another name) and everything it declared.
pub struct Ros2Node {
    session: zenoh::Session,
    name: NodeName,
    /// rmw_zenoh numbers the node and its endpoints from one counter; the node is 0.
    next_eid: AtomicU64,
    /// The node's own token (each endpoint holds its own, undeclared when it goes).
    token: Mutex<Option<LivelinessToken>>,
    /// Tokens alive: the node's and its endpoints'.
    live: Arc<AtomicUsize>,
    endpoint: String,
}

fn now_ns() -> i64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64)
}

impl Ros2Node {
    /// Opens the session on `endpoint` (connects, retrying: a router started later is found),
    /// on top of `config` if given, and declares the node.
    pub fn open(name: &str, endpoint: &str, domain: u32, config: Option<&Path>) -> Result<Self> {
        let e: zenoh::config::EndPoint = endpoint.parse().map_err(|_| {
            bad_input(format!("--ros2={endpoint}: expected a Zenoh endpoint such as tcp/localhost:7447"))
        })?;
        if !matches!(e.protocol().as_str(), "tcp" | "tls") {
            return Err(bad_input(format!(
                "--ros2={endpoint}: protocol `{}` is not built in (tcp or tls)",
                e.protocol()
            )));
        }
        let mut c = match config {
            Some(p) => {
                zenoh::Config::from_file(p).map_err(|e| bad_input(format!("--zenoh-config {}: {e}", p.display())))?
            }
            None => zenoh::Config::default(),
        };
        let set = |c: &mut zenoh::Config, k: &str, v: &str| {
            c.insert_json5(k, v).map_err(|e| anyhow!("zenoh config {k}: {e}"))
        };
        // rmw_zenoh's session defaults: a peer, no multicast scouting, the router to connect to.
        set(&mut c, "mode", "\"peer\"")?;
        set(&mut c, "scouting/multicast/enabled", "false")?;
        set(&mut c, "connect/endpoints", &format!("[\"{endpoint}\"]"))?;
        set(&mut c, "connect/retry", "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}")?;
        set(&mut c, "connect/exit_on_failure", "false")?;
        set(&mut c, "connect/timeout_ms", "-1")?;
        if config.is_none() {
            // zenoh's peer listens on every interface; rmw_zenoh's session on localhost only.
            // A `--zenoh-config` that says where to listen is the user asking.
            set(&mut c, "listen/endpoints", "[\"tcp/localhost:0\"]")?;
        }
        let session = zenoh::open(c).wait().map_err(|e| anyhow!("ros2: zenoh session on {endpoint}: {e}"))?;
        let name = NodeName {
            domain,
            zid: session.zid().to_string(),
            nid: 0,
            enclave: "/".into(),
            namespace: "/".into(),
            name: name.into(),
        };
        let node = Self {
            session,
            name,
            next_eid: AtomicU64::new(1),
            token: Mutex::new(None),
            live: Arc::new(AtomicUsize::new(0)),
            endpoint: endpoint.into(),
        };
        let t = node.declare_token(node.name.node_token())?;
        *node.token.lock().expect("token") = Some(t);
        Ok(node)
    }

    /// Waits up to 1.5 s for a router or peer; says so when none answered (the run goes on and
    /// the session keeps trying).
    pub fn wait_for_link(&self) -> bool {
        let t = Instant::now();
        while t.elapsed() < LINK_WAIT {
            let info = self.session.info();
            if info.routers_zid().wait().next().is_some() || info.peers_zid().wait().next().is_some() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        tracing::warn!(
            "--ros2: nothing answered at {} within {:.1} s (start a router there: `ros2 run rmw_zenoh_cpp rmw_zenohd` or `zenohd`); publishing anyway, the session keeps trying",
            self.endpoint,
            LINK_WAIT.as_secs_f64()
        );
        false
    }

    pub fn node_name(&self) -> &NodeName {
        &self.name
    }

    pub fn domain(&self) -> u32 {
        self.name.domain
    }

    /// Liveliness tokens alive: the node's and one per endpoint not dropped.
    pub fn tokens(&self) -> usize {
        self.live.load(Ordering::Relaxed)
    }

    fn declare_token(&self, key: String) -> Result<LivelinessToken> {
        let t = self
            .session
            .liveliness()
            .declare_token(key.clone())
            .wait()
            .map_err(|e| anyhow!("ros2: liveliness token {key}: {e}"))?;
        self.live.fetch_add(1, Ordering::Relaxed);
        Ok(t)
    }

    fn endpoint(&self, kind: EntityKind, topic: &str, ty: &TypeInfo, qos: &Qos) -> Result<(String, String, Token)> {
        let eid = self.next_eid.fetch_add(1, Ordering::Relaxed);
        let token = self.name.endpoint_token(eid, kind, topic, ty, qos);
        let t = self.declare_token(token.clone())?;
        Ok((graph::topic_key(self.name.domain, topic, ty), token, Token { _token: t, live: self.live.clone() }))
    }

    /// A publisher of `M` on `topic` (zenoh's links are reliable whatever `qos` says: the QoS
    /// is what the token offers). `block`: wait rather than drop when the link is
    /// congested (what a lockstep controller's sensors need; views drop instead).
    pub fn publisher<M: Message>(&self, topic: &str, qos: Qos, block: bool) -> Result<Ros2Publisher> {
        self.publisher_of(topic, &M::TYPE, qos, block)
    }

    /// A publisher of type `ty` on `topic` (payloads given as CDR).
    pub fn publisher_of(&self, topic: &str, ty: &TypeInfo, qos: Qos, block: bool) -> Result<Ros2Publisher> {
        let (key, token, held) = self.endpoint(EntityKind::Publisher, topic, ty, &qos)?;
        let cc = if block { zenoh::qos::CongestionControl::Block } else { zenoh::qos::CongestionControl::Drop };
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .congestion_control(cc)
            .wait()
            .map_err(|e| anyhow!("ros2: publisher {key}: {e}"))?;
        Ok(Ros2Publisher {
            publisher,
            gid: graph::gid(&token),
            sequence: 0,
            buf: Vec::new(),
            topic: topic.into(),
            _token: held,
        })
    }

    /// A subscription to `topic` of type `ty`.
    pub fn subscription(&self, topic: &str, ty: &TypeInfo, qos: Qos) -> Result<Ros2Subscription> {
        let (key, _, held) = self.endpoint(EntityKind::Subscription, topic, ty, &qos)?;
        let sub = self
            .session
            .declare_subscriber(key.clone())
            .wait()
            .map_err(|e| anyhow!("ros2: subscription {key}: {e}"))?;
        Ok(Ros2Subscription { sub, topic: topic.into(), unattached: 0, _token: held })
    }

    /// Undeclares everything (the tokens go first, so `ros2 node list` forgets the node),
    /// after a moment for the last samples to leave: zenoh sends from a queue, and closing the
    /// session drops what is still in it (measured: the last second of a fast fig2 run).
    pub fn close(self) {
        std::thread::sleep(CLOSE_LINGER);
        if let Some(t) = self.token.into_inner().ok().flatten() {
            let _ = t.undeclare().wait();
        }
        let _ = self.session.close().wait();
    }
}

/// An endpoint's liveliness token: undeclared (it leaves `ros2 topic list`) when the endpoint
/// is dropped, as when a ROS 2 node destroys a publisher.
struct Token {
    _token: LivelinessToken,
    live: Arc<AtomicUsize>,
}

impl Drop for Token {
    fn drop(&mut self) {
        self.live.fetch_sub(1, Ordering::Relaxed);
    }
}

/// One publisher: its GID and sequence number go into every sample's attachment.
pub struct Ros2Publisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    gid: [u8; 16],
    sequence: i64,
    buf: Vec<u8>,
    topic: String,
    _token: Token,
}

impl Ros2Publisher {
    pub fn publish<M: Message>(&mut self, m: &M) -> Result<()> {
        let mut w = CdrWriter::with_buffer(std::mem::take(&mut self.buf));
        m.write(&mut w);
        let payload = w.finish();
        let r = self.publish_cdr(&payload);
        self.buf = payload;
        r
    }

    /// Publishes a payload already in CDR (encapsulation header included).
    pub fn publish_cdr(&mut self, payload: &[u8]) -> Result<()> {
        self.sequence += 1;
        let a = Attachment { sequence: self.sequence, timestamp_ns: now_ns(), gid: self.gid };
        self.publisher
            .put(payload.to_vec())
            .attachment(a.encode().to_vec())
            .wait()
            .map_err(|e| anyhow!("ros2: publishing on {}: {e}", self.topic))
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// One subscription; samples without rmw_zenoh's attachment are dropped, as rmw_zenoh does.
pub struct Ros2Subscription {
    sub: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    topic: String,
    /// Samples dropped for want of an attachment.
    pub unattached: u64,
    _token: Token,
}

impl Ros2Subscription {
    /// The next sample's payload and attachment, if one is waiting.
    pub fn try_take(&mut self) -> Option<(Vec<u8>, Attachment)> {
        loop {
            let s = self.sub.try_recv().ok()??;
            match s.attachment().and_then(|a| Attachment::decode(&a.to_bytes())) {
                Some(a) => return Some((s.payload().to_bytes().into_owned(), a)),
                None => {
                    if self.unattached == 0 {
                        tracing::warn!(
                            "ros2: {}: dropped a sample without rmw_zenoh's 33-byte attachment (as rmw_zenoh does); is the publisher an rmw_zenoh node?",
                            self.topic
                        );
                    }
                    self.unattached += 1;
                }
            }
        }
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// A peer that listens on `endpoint` and counts every sample of every topic: the subscriber of
/// `swarm bench`'s ROS 2 rows (what `ros2 topic echo` of every topic would receive).
pub struct CountingPeer {
    session: zenoh::Session,
    _sub: zenoh::pubsub::Subscriber<()>,
    counts: std::sync::Arc<(AtomicU64, AtomicU64)>,
}

impl CountingPeer {
    pub fn listen(endpoint: &str) -> Result<Self> {
        let mut c = zenoh::Config::default();
        let set = |c: &mut zenoh::Config, k: &str, v: &str| {
            c.insert_json5(k, v).map_err(|e| anyhow!("zenoh config {k}: {e}"))
        };
        set(&mut c, "mode", "\"peer\"")?;
        set(&mut c, "scouting/multicast/enabled", "false")?;
        set(&mut c, "listen/endpoints", &format!("[\"{endpoint}\"]"))?;
        let session = zenoh::open(c).wait().map_err(|e| anyhow!("zenoh peer on {endpoint}: {e}"))?;
        let counts = std::sync::Arc::new((AtomicU64::new(0), AtomicU64::new(0)));
        let k = counts.clone();
        let sub = session
            .declare_subscriber("*/**")
            .callback(move |s| {
                k.0.fetch_add(1, Ordering::Relaxed);
                k.1.fetch_add(s.payload().len() as u64, Ordering::Relaxed);
            })
            .wait()
            .map_err(|e| anyhow!("zenoh subscriber: {e}"))?;
        Ok(Self { session, _sub: sub, counts })
    }

    /// Samples and payload bytes received so far.
    pub fn received(&self) -> (u64, u64) {
        (self.counts.0.load(Ordering::Relaxed), self.counts.1.load(Ordering::Relaxed))
    }

    pub fn close(self) {
        let _ = self.session.close().wait();
    }
}
