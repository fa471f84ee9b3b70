//! A node: one Zenoh session, opened from a [`NodeConfig`] that says everything explicitly
//! (mode, endpoints to connect to, endpoints to listen on, multicast scouting off unless
//! asked), with puts that block rather than drop under congestion (Zenoh drops silently
//! otherwise), subscribers that hand raw samples to a channel, and liveliness tokens for
//! presence.

use std::sync::Mutex;

use thiserror::Error;
use tokio::sync::mpsc;
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::codec::Format;

/// The session's role.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Talks through a router (what agents in separate processes are).
    Client,
    /// Talks to the peers it connects to or that connect to it.
    Peer,
    /// Routes for clients.
    Router,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Client => "client",
            Mode::Peer => "peer",
            Mode::Router => "router",
        }
    }
}

/// Everything a session is opened with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeConfig {
    pub mode: Mode,
    /// Endpoints to connect to, e.g. `tcp/127.0.0.1:7447`.
    pub connect: Vec<String>,
    /// Endpoints to listen on (never all interfaces by default).
    pub listen: Vec<String>,
    pub multicast_scouting: bool,
    /// A client waits for its router rather than failing when it is not up yet (a peer
    /// keeps trying to reach the endpoints it connects to).
    pub wait_for_router: bool,
    /// Gossip: a router tells the peers connected to it of each other, and a peer that
    /// hears of another connects to it directly, so peers that meet through a router talk
    /// in one hop. Off for clients and for peers dialled explicitly.
    pub gossip: bool,
    /// A Zenoh configuration file (JSON5, as zenohd reads) to start from: a deployment's
    /// router configuration (deploy/zenoh/). The mode is this config's; endpoints given
    /// here replace the file's; scouting is the file's.
    pub file: Option<std::path::PathBuf>,
}

impl NodeConfig {
    /// A session of `mode` that dials and listens nowhere, waits for nobody and gossips
    /// with nobody: what every constructor below starts from.
    fn base(mode: Mode) -> Self {
        Self {
            mode,
            connect: Vec::new(),
            listen: Vec::new(),
            multicast_scouting: false,
            wait_for_router: false,
            gossip: false,
            file: None,
        }
    }

    pub fn client(connect: &str) -> Self {
        Self {
            connect: vec![connect.to_string()],
            wait_for_router: true,
            ..Self::base(Mode::Client)
        }
    }

    pub fn router(listen: &str) -> Self {
        Self {
            listen: vec![listen.to_string()],
            // So that peers of `mesh_peer` meet through it; its clients are unaffected.
            gossip: true,
            ..Self::base(Mode::Router)
        }
    }

    /// A peer that listens nowhere and dials nobody: a session for agents of one process
    /// that share it ([`Node::share`]) and reach nobody else.
    pub fn alone() -> Self {
        Self::base(Mode::Peer)
    }

    /// A peer on this machine that joins through the router on `router`, hears of the
    /// other peers from it (gossip) and connects to each directly: one process per agent
    /// under `launch`, one loopback hop a message instead of two through the router.
    pub fn mesh_peer(router: &str) -> Self {
        Self {
            connect: vec![router.to_string()],
            listen: vec!["tcp/127.0.0.1:0".to_string()],
            wait_for_router: true,
            gossip: true,
            ..Self::base(Mode::Peer)
        }
    }

    /// A peer listening on `listen` and dialling each of `connect` directly (no router
    /// between them: one hop instead of two).
    pub fn peer(listen: &str, connect: &[String]) -> Self {
        Self {
            connect: connect.to_vec(),
            listen: vec![listen.to_string()],
            ..Self::base(Mode::Peer)
        }
    }

    fn zenoh(&self) -> Result<zenoh::Config, BusError> {
        for e in self.connect.iter().chain(&self.listen) {
            validate_endpoint(e)?;
        }
        let mut c = match &self.file {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| BusError::ConfigFile {
                path: path.display().to_string(),
                reason: e.to_string(),
            })?,
            None => zenoh::Config::default(),
        };
        set(&mut c, "mode", &self.mode.name())?;
        if self.file.is_none() || !self.connect.is_empty() {
            set(&mut c, "connect/endpoints", &self.connect)?;
        }
        if self.file.is_none() || !self.listen.is_empty() {
            set(&mut c, "listen/endpoints", &self.listen)?;
        }
        if self.file.is_none() {
            set(&mut c, "scouting/multicast/enabled", &self.multicast_scouting)?;
            set(&mut c, "scouting/gossip/enabled", &self.gossip)?;
            // Routers and peers wait 500 ms before their first routing decision by default.
            set(&mut c, "scouting/delay", &0)?;
        }
        if self.mode != Mode::Router && self.wait_for_router {
            set(&mut c, "connect/timeout_ms", &-1)?;
        }
        Ok(c)
    }
}

fn set<T: serde::Serialize>(c: &mut zenoh::Config, key: &'static str, value: &T) -> Result<(), BusError> {
    let value = serde_json::to_string(value).unwrap_or_default();
    c.insert_json5(key, &value).map_err(|e| BusError::Config {
        key,
        value,
        reason: e.to_string(),
    })
}

/// `proto/host:port` with a transport this build has (TCP and UDP).
fn validate_endpoint(e: &str) -> Result<(), BusError> {
    let bad = |reason: &str| BusError::Endpoint {
        endpoint: e.to_string(),
        reason: reason.to_string(),
    };
    let (proto, addr) = e
        .split_once('/')
        .ok_or_else(|| bad("expected proto/host:port, e.g. tcp/127.0.0.1:7447"))?;
    if !matches!(proto, "tcp" | "udp") {
        return Err(bad("this build speaks tcp and udp only"));
    }
    let addr = addr.split('#').next().unwrap_or(addr);
    let (host, port) = addr
        .rsplit_once(':')
        .ok_or_else(|| bad("expected host:port after the protocol"))?;
    if host.is_empty() || port.parse::<u16>().is_err() {
        return Err(bad("expected a host and a port from 0 to 65535"));
    }
    Ok(())
}

#[derive(Debug, Error)]
pub enum BusError {
    #[error("endpoint `{endpoint}`: {reason}")]
    Endpoint { endpoint: String, reason: String },
    #[error("zenoh setting `{key}` = {value}: {reason}")]
    Config {
        key: &'static str,
        value: String,
        reason: String,
    },
    #[error("zenoh configuration {path}: {reason}")]
    ConfigFile { path: String, reason: String },
    #[error("could not open a zenoh session ({mode}, connect {connect:?}, listen {listen:?}): {reason}")]
    Open {
        mode: &'static str,
        connect: Vec<String>,
        listen: Vec<String>,
        reason: String,
    },
    #[error("zenoh {op} on `{key}`: {reason}")]
    Zenoh {
        op: &'static str,
        key: String,
        reason: String,
    },
}

/// A sample as it arrived: its key, how it was encoded, its bytes.
#[derive(Debug, Clone)]
pub struct Incoming {
    pub key: String,
    pub format: Format,
    pub payload: Vec<u8>,
}

/// A liveliness token appearing (`alive`) or going.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Presence {
    pub key: String,
    pub alive: bool,
}

/// The Zenoh encoding a format travels with.
fn encoding(format: Format) -> Encoding {
    match format {
        Format::Postcard => Encoding::APPLICATION_OCTET_STREAM,
        Format::Json => Encoding::APPLICATION_JSON,
    }
}

/// A sample as it arrived, its format told by its encoding.
fn incoming(s: &zenoh::sample::Sample) -> Incoming {
    let json = *s.encoding() == Encoding::APPLICATION_JSON || *s.encoding() == Encoding::TEXT_JSON;
    Incoming {
        key: s.key_expr().as_str().to_string(),
        format: if json { Format::Json } else { Format::Postcard },
        payload: s.payload().to_bytes().into_owned(),
    }
}

/// One Zenoh session (or a share of one, [`Node::share`]) and what it has declared.
pub struct Node {
    session: zenoh::Session,
    /// Whether closing this node closes the session (false for a share).
    owns_session: bool,
    subscribers: Mutex<Vec<zenoh::pubsub::Subscriber<()>>>,
    queryables: Mutex<Vec<zenoh::query::Queryable<()>>>,
    tokens: Mutex<Vec<(String, zenoh::liveliness::LivelinessToken)>>,
}

impl Node {
    pub async fn open(cfg: &NodeConfig) -> Result<Self, BusError> {
        let session = zenoh::open(cfg.zenoh()?).await.map_err(|e| BusError::Open {
            mode: cfg.mode.name(),
            connect: cfg.connect.clone(),
            listen: cfg.listen.clone(),
            reason: e.to_string(),
        })?;
        Ok(Self {
            session,
            owns_session: true,
            subscribers: Mutex::new(Vec::new()),
            queryables: Mutex::new(Vec::new()),
            tokens: Mutex::new(Vec::new()),
        })
    }

    /// Another node on this node's session, with declarations of its own: several agents
    /// of one process on one session reach each other without a socket (Zenoh delivers
    /// to a session's own subscribers and tokens locally). Closing a share undeclares what
    /// it declared; the session closes with the node it was opened as.
    pub fn share(&self) -> Self {
        Self {
            session: self.session.clone(),
            owns_session: false,
            subscribers: Mutex::new(Vec::new()),
            queryables: Mutex::new(Vec::new()),
            tokens: Mutex::new(Vec::new()),
        }
    }

    /// Whether this session reaches a router or a peer now (a client whose router has gone
    /// reaches nobody until it reconnects).
    pub async fn connected(&self) -> bool {
        let info = self.session.info();
        info.routers_zid().await.next().is_some() || info.peers_zid().await.next().is_some()
    }

    /// Puts `payload` on `key`, blocking under congestion rather than dropping, and at once
    /// (express: not held back to be batched with what follows; a lockstep step is one
    /// round trip of small messages, whose latency is the runtime's cost).
    pub async fn put(&self, key: &str, payload: Vec<u8>, format: Format) -> Result<(), BusError> {
        self.session
            .put(key, payload)
            .encoding(encoding(format))
            .congestion_control(CongestionControl::Block)
            .express(true)
            .await
            .map_err(|e| BusError::Zenoh {
                op: "put",
                key: key.to_string(),
                reason: e.to_string(),
            })
    }

    /// Every sample on `key_expr`, into an unbounded channel (the callback never blocks
    /// Zenoh's threads).
    pub async fn subscribe(&self, key_expr: &str) -> Result<mpsc::UnboundedReceiver<Incoming>, BusError> {
        let (tx, rx) = mpsc::unbounded_channel();
        let sub = self
            .session
            .declare_subscriber(key_expr)
            .callback(move |s: zenoh::sample::Sample| {
                if s.kind() != SampleKind::Put {
                    return;
                }
                let _ = tx.send(incoming(&s));
            })
            .await
            .map_err(|e| BusError::Zenoh {
                op: "subscribe",
                key: key_expr.to_string(),
                reason: e.to_string(),
            })?;
        self.subscribers.lock().map(|mut v| v.push(sub)).ok();
        Ok(rx)
    }

    /// Declares a liveliness token on `key` for as long as the node lives.
    pub async fn announce(&self, key: &str) -> Result<(), BusError> {
        let token = self
            .session
            .liveliness()
            .declare_token(key)
            .await
            .map_err(|e| BusError::Zenoh {
                op: "liveliness token",
                key: key.to_string(),
                reason: e.to_string(),
            })?;
        self.tokens.lock().map(|mut v| v.push((key.to_string(), token))).ok();
        Ok(())
    }

    /// Tokens on `key_expr` appearing and going, those already present first.
    pub async fn presence(&self, key_expr: &str) -> Result<mpsc::UnboundedReceiver<Presence>, BusError> {
        let (tx, rx) = mpsc::unbounded_channel();
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(key_expr)
            .history(true)
            .callback(move |s: zenoh::sample::Sample| {
                let _ = tx.send(Presence {
                    key: s.key_expr().as_str().to_string(),
                    alive: s.kind() == SampleKind::Put,
                });
            })
            .await
            .map_err(|e| BusError::Zenoh {
                op: "liveliness subscribe",
                key: key_expr.to_string(),
                reason: e.to_string(),
            })?;
        self.subscribers.lock().map(|mut v| v.push(sub)).ok();
        Ok(rx)
    }

    /// Answers every query on `key` with `payload` for as long as the node lives: a value
    /// that peers joining at any time can ask for (a put reaches only those already there).
    pub async fn serve(&self, key: &str, payload: Vec<u8>, format: Format) -> Result<(), BusError> {
        let encoding = encoding(format);
        let reply_key = key.to_string();
        let q = self
            .session
            .declare_queryable(key)
            .callback(move |q: zenoh::query::Query| {
                let _ = q
                    .reply(reply_key.as_str(), payload.clone())
                    .encoding(encoding.clone())
                    .wait();
            })
            .await
            .map_err(|e| BusError::Zenoh {
                op: "queryable",
                key: key.to_string(),
                reason: e.to_string(),
            })?;
        self.queryables.lock().map(|mut v| v.push(q)).ok();
        Ok(())
    }

    /// Asks whoever serves `key` ([`Node::serve`]); the replies that came within `timeout`.
    pub async fn get(&self, key: &str, timeout: std::time::Duration) -> Result<Vec<Incoming>, BusError> {
        let replies = self
            .session
            .get(key)
            .timeout(timeout)
            .await
            .map_err(|e| BusError::Zenoh {
                op: "get",
                key: key.to_string(),
                reason: e.to_string(),
            })?;
        let mut out = Vec::new();
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(s) = reply.result() {
                out.push(incoming(s));
            }
        }
        Ok(out)
    }

    /// Undeclares everything and closes the session (a share: only undeclares).
    pub async fn close(self) {
        if let Ok(mut v) = self.queryables.lock() {
            v.clear();
        }
        if let Ok(mut v) = self.tokens.lock() {
            v.clear();
        }
        if let Ok(mut v) = self.subscribers.lock() {
            v.clear();
        }
        if self.owns_session {
            let _ = self.session.close().await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_checked_before_zenoh_sees_them() {
        for (e, want) in [
            ("127.0.0.1:7447", "expected proto/host:port"),
            ("quic/127.0.0.1:7447", "tcp and udp only"),
            ("tcp/127.0.0.1", "expected host:port"),
            ("tcp/127.0.0.1:99999", "a port from 0 to 65535"),
        ] {
            let err = validate_endpoint(e).unwrap_err().to_string();
            assert!(err.contains(e) && err.contains(want), "{e}: {err}");
        }
        assert!(validate_endpoint("tcp/127.0.0.1:7447").is_ok());
        assert!(validate_endpoint("tcp/[::1]:7447#iface=lo").is_ok());
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_router_carries_puts_and_presence_between_clients() {
        carries(NodeConfig::client).await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn peers_that_meet_through_a_router_carry_puts_and_presence() {
        carries(NodeConfig::mesh_peer).await;
    }

    async fn carries(session: fn(&str) -> NodeConfig) {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let ep = format!("tcp/127.0.0.1:{port}");
        let router = Node::open(&NodeConfig::router(&ep)).await.unwrap();
        let a = Node::open(&session(&ep)).await.unwrap();
        let b = Node::open(&session(&ep)).await.unwrap();
        let mut rx = b.subscribe("t/**").await.unwrap();
        let mut who = b.presence("t/*/alive").await.unwrap();
        a.announce("t/a/alive").await.unwrap();
        let p = tokio::time::timeout(std::time::Duration::from_secs(10), who.recv())
            .await
            .unwrap()
            .unwrap();
        assert_eq!(
            p,
            Presence {
                key: "t/a/alive".into(),
                alive: true
            }
        );
        // The subscription has reached the router once presence has come back through it.
        a.put("t/x", vec![1, 2, 3], Format::Postcard).await.unwrap();
        a.put("t/y", b"{}".to_vec(), Format::Json).await.unwrap();
        let m = tokio::time::timeout(std::time::Duration::from_secs(10), rx.recv())
            .await
            .unwrap()
            .unwrap();
        assert_eq!(
            (m.key.as_str(), m.format, m.payload.as_slice()),
            ("t/x", Format::Postcard, &[1u8, 2, 3][..])
        );
        let m = tokio::time::timeout(std::time::Duration::from_secs(10), rx.recv())
            .await
            .unwrap()
            .unwrap();
        assert_eq!((m.key.as_str(), m.format), ("t/y", Format::Json));
        a.close().await;
        let p = tokio::time::timeout(std::time::Duration::from_secs(10), who.recv())
            .await
            .unwrap()
            .unwrap();
        assert_eq!(
            p,
            Presence {
                key: "t/a/alive".into(),
                alive: false
            }
        );
        b.close().await;
        router.close().await;
    }
}
