//! A node: one Zenoh session, opened from a [`NodeConfig`] that says everything explicitly
//! (mode, endpoints to connect to, endpoints to listen on, multicast scouting off unless
//! asked, mutual TLS when given a fleet's certificates), with puts that block rather than
//! drop under congestion (Zenoh drops silently otherwise), subscribers that hand raw
//! samples to a channel (those above the subscriber's size cap refused before they are
//! copied or decoded), and liveliness tokens for presence.

use std::path::{Path, PathBuf};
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
    /// Mutual TLS: this node's certificate and key and the fleet's CA. Every endpoint is
    /// then `tls/…`; a peer without a certificate the CA signed cannot open a session.
    pub tls: Option<TlsFiles>,
    /// A router's access-control rules and filters (JSON5, as `driftfleet deploy acl`
    /// writes: `access_control`, `low_pass_filter`), merged into its configuration.
    pub acl: Option<std::path::PathBuf>,
    /// The largest message the session reassembles from fragments (Zenoh's own default is
    /// 1 GiB): what is larger is dropped by Zenoh before any of it reaches a subscriber.
    pub max_message_bytes: Option<usize>,
}

/// One device's TLS identity: its certificate and private key (PEM), and the CA that
/// signed every certificate of the fleet (deploy/certs/make-certs.sh makes them).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
}

impl TlsFiles {
    /// `identity`'s files in a fleet's certificate folder: `ca.pem`, `{identity}.pem` and
    /// `{identity}.key`, each checked to exist.
    pub fn in_folder(dir: &Path, identity: &str) -> Result<Self, BusError> {
        let f = Self {
            ca: dir.join("ca.pem"),
            cert: dir.join(format!("{identity}.pem")),
            key: dir.join(format!("{identity}.key")),
        };
        for (what, path) in [
            ("the fleet's CA", &f.ca),
            ("the certificate", &f.cert),
            ("the key", &f.key),
        ] {
            if !path.is_file() {
                return Err(BusError::Tls {
                    path: path.display().to_string(),
                    reason: format!(
                        "no such file: {what} of `{identity}` (deploy/certs/make-certs.sh {} {identity} makes it)",
                        dir.display()
                    ),
                });
            }
        }
        Ok(f)
    }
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
            tls: None,
            acl: None,
            max_message_bytes: None,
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

    /// The same session over mutual TLS with `tls`: each endpoint's `tcp/` becomes `tls/`
    /// (a configuration file's too).
    pub fn with_tls(self, tls: TlsFiles) -> Self {
        let to_tls = |v: Vec<String>| v.iter().map(|e| tls_endpoint(e)).collect();
        Self {
            connect: to_tls(self.connect),
            listen: to_tls(self.listen),
            tls: Some(tls),
            ..self
        }
    }

    fn zenoh(&self) -> Result<zenoh::Config, BusError> {
        for e in self.connect.iter().chain(&self.listen) {
            validate_endpoint(e, self.tls.is_some())?;
        }
        let mut c = match &self.file {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| config_file(path)(e.to_string()))?,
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
        if let Some(t) = &self.tls {
            // A deployment's file names its endpoints as tcp/…: with certificates they are
            // the same addresses over TLS.
            if let Some(path) = &self.file {
                for key in ["listen/endpoints", "connect/endpoints"] {
                    let endpoints = file_endpoints(&c, key, path)?;
                    let endpoints: Vec<String> = endpoints.into_iter().map(|e| tls_endpoint(&e)).collect();
                    for e in &endpoints {
                        validate_endpoint(e, true)?;
                    }
                    set(&mut c, key, &endpoints)?;
                }
            }
            let path = |p: &PathBuf| p.display().to_string();
            set(&mut c, "transport/link/tls/root_ca_certificate", &path(&t.ca))?;
            set(&mut c, "transport/link/tls/listen_certificate", &path(&t.cert))?;
            set(&mut c, "transport/link/tls/listen_private_key", &path(&t.key))?;
            set(&mut c, "transport/link/tls/connect_certificate", &path(&t.cert))?;
            set(&mut c, "transport/link/tls/connect_private_key", &path(&t.key))?;
            set(&mut c, "transport/link/tls/enable_mtls", &true)?;
            // A certificate past its end closes the link (so a rotated-out device leaves).
            set(&mut c, "transport/link/tls/close_link_on_expiration", &true)?;
        }
        if let Some(path) = &self.acl {
            merge_file(&mut c, path)?;
        }
        if let Some(n) = self.max_message_bytes {
            set(&mut c, "transport/link/rx/max_message_size", &n)?;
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

/// What is wrong with the configuration file `path`, as an error naming it.
fn config_file(path: &Path) -> impl Fn(String) -> BusError + '_ {
    move |reason| BusError::ConfigFile {
        path: path.display().to_string(),
        reason,
    }
}

/// `tcp/host:port` as `tls/host:port`; any other endpoint as it is.
fn tls_endpoint(e: &str) -> String {
    match e.strip_prefix("tcp/") {
        Some(rest) => format!("tls/{rest}"),
        None => e.to_string(),
    }
}

/// The endpoints a configuration file gives under `key` (a list, or a list by mode).
fn file_endpoints(c: &zenoh::Config, key: &str, path: &Path) -> Result<Vec<String>, BusError> {
    let bad = config_file(path);
    let json = c.get_json(key).map_err(|e| bad(format!("`{key}`: {e}")))?;
    match serde_json::from_str::<serde_json::Value>(&json).map_err(|e| bad(e.to_string()))? {
        serde_json::Value::Array(v) => Ok(v.iter().filter_map(|e| e.as_str().map(String::from)).collect()),
        serde_json::Value::Null => Ok(Vec::new()),
        other => Err(bad(format!(
            "`{key}` = {other}: expected a list of endpoints (a list by mode is not taken with --certs)"
        ))),
    }
}

/// The sections of a router's rules file (`driftfleet deploy acl`'s: access control and
/// the size filter; a zenoh configuration file, read as zenoh reads one) put into `c`,
/// each replacing the configuration's own (the rest of the configuration is kept).
const RULE_SECTIONS: [&str; 2] = ["access_control", "low_pass_filter"];

fn merge_file(c: &mut zenoh::Config, path: &Path) -> Result<(), BusError> {
    let bad = config_file(path);
    let rules = zenoh::Config::from_file(path).map_err(|e| bad(e.to_string()))?;
    for key in RULE_SECTIONS {
        let value = rules.get_json(key).map_err(|e| bad(format!("section `{key}`: {e}")))?;
        c.insert_json5(key, &value)
            .map_err(|e| bad(format!("section `{key}`: {e}")))?;
    }
    Ok(())
}

/// `proto/host:port` with a transport this build has: TCP and UDP, or TLS when the node
/// has its certificates (and then TLS only: one plain endpoint would let a stranger in).
fn validate_endpoint(e: &str, tls: bool) -> Result<(), BusError> {
    let bad = |reason: &str| BusError::Endpoint {
        endpoint: e.to_string(),
        reason: reason.to_string(),
    };
    let (proto, addr) = e
        .split_once('/')
        .ok_or_else(|| bad("expected proto/host:port, e.g. tcp/127.0.0.1:7447"))?;
    match (proto, tls) {
        ("tls", true) | ("tcp" | "udp", false) => {}
        ("tls", false) => return Err(bad("a TLS endpoint needs the fleet's certificates (--certs DIR)")),
        (_, true) => {
            return Err(bad(
                "with certificates every endpoint is tls/… (a plain one would let anyone in)",
            ));
        }
        _ => return Err(bad("this build speaks tcp, udp and tls only")),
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
    #[error("TLS file {path}: {reason}")]
    Tls { path: String, reason: String },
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

/// A sample refused by its size before it was copied or decoded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("{bytes} bytes on `{key}`, above the cap of {max_bytes} bytes")]
pub struct TooLarge {
    pub key: String,
    pub bytes: usize,
    pub max_bytes: usize,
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
    /// Zenoh's threads); one above `max_bytes` arrives as [`TooLarge`], its payload
    /// neither copied nor decoded.
    pub async fn subscribe(
        &self,
        key_expr: &str,
        max_bytes: usize,
    ) -> Result<mpsc::UnboundedReceiver<Result<Incoming, TooLarge>>, BusError> {
        let (tx, rx) = mpsc::unbounded_channel();
        let sub = self
            .session
            .declare_subscriber(key_expr)
            .callback(move |s: zenoh::sample::Sample| {
                if s.kind() != SampleKind::Put {
                    return;
                }
                let bytes = s.payload().len();
                let _ = tx.send(if bytes > max_bytes {
                    Err(TooLarge {
                        key: s.key_expr().as_str().to_string(),
                        bytes,
                        max_bytes,
                    })
                } else {
                    Ok(incoming(&s))
                });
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
            ("quic/127.0.0.1:7447", "tcp, udp and tls only"),
            ("tcp/127.0.0.1", "expected host:port"),
            ("tcp/127.0.0.1:99999", "a port from 0 to 65535"),
        ] {
            let err = validate_endpoint(e, false).unwrap_err().to_string();
            assert!(err.contains(e) && err.contains(want), "{e}: {err}");
        }
        assert!(validate_endpoint("tcp/127.0.0.1:7447", false).is_ok());
        assert!(validate_endpoint("tcp/[::1]:7447#iface=lo", false).is_ok());
        assert!(validate_endpoint("tls/127.0.0.1:7447", true).is_ok());
        let e = validate_endpoint("tls/127.0.0.1:7447", false).unwrap_err().to_string();
        assert!(e.contains("needs the fleet's certificates"), "{e}");
        let e = validate_endpoint("tcp/127.0.0.1:7447", true).unwrap_err().to_string();
        assert!(e.contains("every endpoint is tls"), "{e}");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_router_carries_puts_and_presence_between_clients() {
        carries(NodeConfig::client).await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn peers_that_meet_through_a_router_carry_puts_and_presence() {
        carries(NodeConfig::mesh_peer).await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_sample_over_the_cap_is_refused_unread_and_one_at_the_cap_arrives() {
        let node = Node::open(&NodeConfig::alone()).await.unwrap();
        let cap = 1000;
        let mut rx = node.subscribe("s/**", cap).await.unwrap();
        for (bytes, fits) in [(cap, true), (cap + 1, false), (64 << 20, false), (3, true)] {
            node.put("s/x", vec![7; bytes], Format::Postcard).await.unwrap();
            let got = tokio::time::timeout(std::time::Duration::from_secs(10), rx.recv())
                .await
                .unwrap()
                .unwrap();
            match got {
                Ok(m) => assert!(fits && m.payload.len() == bytes, "{bytes} arrived"),
                Err(big) => {
                    assert!(!fits, "{bytes} refused: {big}");
                    assert_eq!(
                        big,
                        TooLarge {
                            key: "s/x".into(),
                            bytes,
                            max_bytes: cap
                        }
                    );
                }
            }
        }
        node.close().await;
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
        let mut rx = b.subscribe("t/**", usize::MAX).await.unwrap();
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
            .unwrap()
            .unwrap();
        assert_eq!(
            (m.key.as_str(), m.format, m.payload.as_slice()),
            ("t/x", Format::Postcard, &[1u8, 2, 3][..])
        );
        let m = tokio::time::timeout(std::time::Duration::from_secs(10), rx.recv())
            .await
            .unwrap()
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
