//! A whole run in one process: every agent and the clock on one shared Zenoh session, or
//! each on its own session in a full mesh of loopback peers or as clients of one router.

use std::sync::Arc;

use driftfleet_bus::{Node, NodeConfig};
use driftfleet_mission::{MissionConfig, MissionResult, Stopwatch, build_agents};
use driftfleet_ocean::FlowField;
use driftfleet_wire::AgentId;
use driftfleet_wire::KeySpace;

use crate::agent::{AgentOptions, run_agent};
use crate::clock::{ClockOptions, run_clock};
use crate::{BadMessages, BusStats, RuntimeError, digest, real_drifter_frame, record};

/// How many free ports an in-process mesh tries for one session before giving up.
const PORT_ATTEMPTS: usize = 10;

/// A free TCP port on 127.0.0.1 (for an in-process router).
pub fn free_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// What a whole run in one process produced.
pub struct InProcessOutcome {
    pub result: MissionResult,
    pub stats: BusStats,
    pub bad: Vec<BadMessages>,
    pub steps: u64,
    /// Messages written to the recording, when there was one.
    pub recorded: Option<u64>,
}

/// How the sessions of a run in one process reach each other.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Topology {
    /// One session that every agent, the clock and the recorder share: no socket between
    /// them (Zenoh delivers within a session), the same frames, keys and reliability
    /// layer as over a network. Nobody outside the process can join.
    #[default]
    Shared,
    /// A full mesh of peers on free loopback ports, each dialling those opened before it:
    /// every message one hop.
    Mesh,
    /// A router listening on this endpoint and every agent a client of it: two hops a
    /// message, but peers outside the process (a real drifter, a recorder) can join.
    Router(String),
    /// The same over mutual TLS, every session presenting its identity's certificate from
    /// the fleet's folder `certs`, the router enforcing the access control in `rules`
    /// (`acl::router_rules`; docs/security.md).
    SecureRouter {
        listen: String,
        certs: std::path::PathBuf,
        rules: std::path::PathBuf,
    },
}

/// Where this process's own sessions dial a router listening on `listen`: the same
/// address, or 127.0.0.1 for one listening on every interface (a certificate names
/// 127.0.0.1, never 0.0.0.0).
fn local_dial(listen: &str) -> String {
    for any in ["/0.0.0.0:", "/[::]:"] {
        if let Some(i) = listen.find(any) {
            return format!("{}/127.0.0.1:{}", &listen[..i], &listen[i + any.len()..]);
        }
    }
    listen.to_string()
}

/// Runs every agent of the mission in this process, each on its own Zenoh session, with
/// the given clock.
pub async fn run_in_process(
    truth: Arc<FlowField>,
    cfg: &MissionConfig,
    run: &str,
    opts: &ClockOptions,
    topology: &Topology,
    stopwatch: Stopwatch,
) -> Result<InProcessOutcome, RuntimeError> {
    let keys = KeySpace::new(run)?;
    let digest = digest(cfg, &truth);
    let max_frame_bytes = crate::limits::frame_cap(cfg, &truth);
    let agents = build_agents(truth.clone(), cfg, stopwatch)?;
    let ids: Vec<AgentId> = agents.iter().map(|a| a.id()).collect();
    let free_endpoint = || -> Result<String, RuntimeError> {
        Ok(format!(
            "tcp/127.0.0.1:{}",
            free_port().map_err(|e| RuntimeError::Task(e.to_string()))?
        ))
    };
    let mut router = None;
    let mut shared = None;
    let mut nodes = Vec::new();
    // The recorder's session comes first, so that every agent's session knows its
    // subscription before time starts.
    let extra = usize::from(opts.record.is_some());
    match topology {
        Topology::Shared => {
            let session = Node::open(&NodeConfig::alone()).await?;
            nodes.extend((0..=agents.len() + extra).map(|_| session.share()));
            shared = Some(session);
        }
        Topology::Mesh => {
            let mut endpoints: Vec<String> = Vec::new();
            for _ in 0..=agents.len() + extra {
                // A port found free can be taken before Zenoh binds it (by an outgoing
                // connection of this mesh or of another run on the machine, which get
                // their ports from the same range): then another port is tried.
                let mut attempt = 0;
                let (node, endpoint) = loop {
                    let endpoint = free_endpoint()?;
                    match Node::open(&NodeConfig::peer(&endpoint, &endpoints)).await {
                        Ok(node) => break (node, endpoint),
                        Err(e) if attempt + 1 < PORT_ATTEMPTS && e.to_string().contains("Address already in use") => {
                            attempt += 1;
                        }
                        Err(e) => return Err(e.into()),
                    }
                };
                nodes.push(node);
                endpoints.push(endpoint);
            }
        }
        Topology::Router(endpoint) => {
            router = Some(Node::open(&NodeConfig::router(endpoint)).await?);
            for _ in 0..=agents.len() + extra {
                nodes.push(Node::open(&NodeConfig::client(endpoint)).await?);
            }
        }
        Topology::SecureRouter { listen, certs, rules } => {
            let tls = |identity: &str| driftfleet_bus::TlsFiles::in_folder(certs, identity);
            let cfg = NodeConfig {
                acl: Some(rules.clone()),
                ..NodeConfig::router(listen)
            };
            router = Some(Node::open(&cfg.with_tls(tls(crate::acl::ROUTERS[0])?)).await?);
            // In the order they are handed out below: the recorder, the agents, the clock.
            let identities = (0..extra)
                .map(|_| crate::acl::RECORDER.to_string())
                .chain(ids.iter().map(|&a| crate::acl::agent_identity(Some(a))))
                .chain([crate::acl::agent_identity(None)]);
            let dial = local_dial(listen);
            for identity in identities {
                let client = NodeConfig {
                    max_message_bytes: Some(max_frame_bytes),
                    ..NodeConfig::client(&dial)
                };
                nodes.push(Node::open(&client.with_tls(tls(&identity)?)).await?);
            }
        }
    }
    let recording = match &opts.record {
        Some(to) => Some(record::Recording::start(nodes.remove(0), &keys, to, max_frame_bytes).await?),
        None => None,
    };
    let clock_node = nodes.pop().expect("one node per agent and the clock");
    let mut tasks = Vec::new();
    let lost_after = opts.lost_after;
    for (agent, node) in agents.into_iter().zip(nodes) {
        let keys = keys.clone();
        let real = real_drifter_frame(cfg, agent.id());
        tasks.push(tokio::spawn(async move {
            let opts = AgentOptions {
                real,
                lost_after,
                max_frame_bytes,
                ..AgentOptions::default()
            };
            let r = run_agent(&node, &keys, agent, digest, &opts).await;
            node.close().await;
            r
        }));
    }
    let clock_opts = ClockOptions {
        max_frame_bytes,
        ..opts.clone()
    };
    let clock = run_clock(&clock_node, &keys, &ids, digest, &clock_opts).await;
    let mut outcomes = Vec::new();
    let mut first_err = None;
    for t in tasks {
        match t.await {
            Ok(Ok(o)) => outcomes.push(o),
            Ok(Err(e)) => {
                first_err.get_or_insert(e);
            }
            Err(e) => {
                first_err.get_or_insert(RuntimeError::Task(e.to_string()));
            }
        }
    }
    clock_node.close().await;
    let recorded = match recording {
        Some(r) => Some(r.finish().await),
        None => None,
    };
    for session in [shared, router].into_iter().flatten() {
        session.close().await;
    }
    let clock = clock?;
    let recorded = recorded.transpose()?;
    if let Some(e) = first_err {
        return Err(e);
    }
    let mut stats = clock.stats;
    let mut bad = vec![clock.bad];
    for o in outcomes {
        stats.add(&o.stats);
        bad.push(o.bad);
    }
    let result = driftfleet_mission::assemble(&truth, cfg, clock.to_driver)?;
    Ok(InProcessOutcome {
        result,
        stats,
        bad,
        steps: clock.steps,
        recorded,
    })
}
