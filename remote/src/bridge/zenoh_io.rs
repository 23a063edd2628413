//! The Zenoh plumbing both sides share: endpoint checks, peer sessions, the run's key
//! expressions, publishers and subscribers.

use std::path::Path;

use anyhow::{Result, anyhow};
use zenoh::Wait;

use base::errors::bad_input;

pub type Publisher = zenoh::pubsub::Publisher<'static>;
pub type Subscriber = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// Checks a Zenoh endpoint flag (`tcp/ADDR:PORT`, `tls/HOST:PORT`); with `bind`, that this
/// host can listen there (before the world waits for agents that could never reach it).
pub fn check_endpoint(flag: &str, endpoint: &str, bind: bool) -> Result<()> {
    use std::net::ToSocketAddrs;
    let expected = || {
        bad_input(format!("{flag} {endpoint}: expected a Zenoh endpoint such as tcp/10.0.0.1:7447 or tls/host:7447"))
    };
    let e: zenoh::config::EndPoint = endpoint.parse().map_err(|_| expected())?;
    let proto = e.protocol();
    if !matches!(proto.as_str(), "tcp" | "tls") {
        return Err(bad_input(format!(
            "{flag} {endpoint}: protocol `{}` is not built in (tcp or tls)",
            proto.as_str()
        )));
    }
    let addr = e.address();
    let addrs: Vec<std::net::SocketAddr> = addr
        .as_str()
        .to_socket_addrs()
        .map_err(|err| bad_input(format!("{flag} {endpoint}: `{}` is not HOST:PORT ({err})", addr.as_str())))?
        .collect();
    if bind {
        let first = addrs.first().ok_or_else(expected)?;
        std::net::TcpListener::bind(first)
            .map_err(|err| bad_input(format!("{flag} {endpoint}: cannot listen on {first} here ({err})")))?;
    }
    Ok(())
}

/// A peer session on `endpoint`, on top of the user's configuration file if any.
pub fn session(endpoint: &str, listen: bool, config: Option<&Path>) -> Result<zenoh::Session> {
    let mut c = match config {
        Some(path) => {
            zenoh::Config::from_file(path).map_err(|e| bad_input(format!("--zenoh-config {}: {e}", path.display())))?
        }
        None => zenoh::Config::default(),
    };
    let set =
        |c: &mut zenoh::Config, k: &str, v: &str| c.insert_json5(k, v).map_err(|e| anyhow!("zenoh config {k}: {e}"));
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    let key = if listen { "listen/endpoints" } else { "connect/endpoints" };
    set(&mut c, key, &format!("[\"{endpoint}\"]"))?;
    if !listen {
        // Reconnect within a fraction of a second when the far side returns (a restarted bridge);
        // the agents may start before the world (--join-timeout says how long to wait).
        set(&mut c, "connect/retry", "{period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2}")?;
        set(&mut c, "connect/exit_on_failure", "false")?;
    }
    zenoh::open(c).wait().map_err(|e| anyhow!("zenoh session on {endpoint}: {e}"))
}

/// A reliable publisher that blocks rather than drops when the link is congested.
pub fn publisher(s: &zenoh::Session, key: String) -> Result<Publisher> {
    s.declare_publisher(key.clone())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow!("zenoh publisher {key}: {e}"))
}

pub fn subscriber(s: &zenoh::Session, key: String) -> Result<Subscriber> {
    s.declare_subscriber(key.clone()).wait().map_err(|e| anyhow!("zenoh subscriber {key}: {e}"))
}

pub fn put(p: &Publisher, bytes: Vec<u8>) -> Result<()> {
    p.put(bytes).wait().map_err(|e| anyhow!("zenoh put: {e}"))
}

/// The key expression of one channel of the bridge that carries agents `ids` of run `run`:
/// `mrv/<run>/<A>-<B>/{join,spec,down,up}`. A run with several agents hosts has one bridge per
/// range, so the range is part of every key: a peer can only ever hear its own bridge.
pub fn key(run: &str, ids: &[u32], what: &str) -> String {
    let (a, b) = (ids.iter().min().copied().unwrap_or(0), ids.iter().max().copied().unwrap_or(0));
    format!("mrv/{run}/{a}-{b}/{what}")
}
