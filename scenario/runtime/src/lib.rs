//! The Zenoh runtime: drives the mission's agents over the bus, each agent a tokio task
//! (or a process) with its own Zenoh session, exchanging the same envelopes the in-memory
//! driver routes by hand, on the documented keys (docs/keys.md).
//!
//! Two clocks:
//! * **lockstep**: the clock task runs the shared [`Scheduler`]; every step it publishes
//!   who acts, at which instant, and how many messages each must have received first;
//!   each agent waits for that count, steps its [`Host`] and reports what it sent (where
//!   and when, not what). Results are those of the in-memory driver, bit for bit, however
//!   the transport interleaves messages.
//! * **realtime**: simulated time is wall time since a shared epoch times a speed factor;
//!   each agent handles what is due when it is due, with no barrier; late is late.
//!
//! An agent's liveliness token says its process is up; when one goes during a run, the
//! clock takes the agent out of the schedule and tells the environment, and the run goes
//! on without it.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::{Duration, Instant};

use driftfleet_bus::{CodecError, Format, Incoming, KeySpace, Node, NodeConfig, decode, encode_postcard};
use driftfleet_mission::agent::{Agent, Host, Phase, Scheduler, Step};
use driftfleet_mission::external::{DeployOrder, FixGate, RunEpoch, gate_published, rfc3339};
use driftfleet_mission::msg::{AgentId, Body, Envelope, Xy};
use driftfleet_mission::{MissionConfig, MissionError, MissionResult, Stopwatch, build_agents, sim};
use driftfleet_ocean::{FlowField, GeoFrame, Point};
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub mod record;
pub mod stats;

pub use stats::{BadMessages, BusStats};

/// How simulated time advances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clock {
    Lockstep,
    /// Simulated seconds per wall second.
    Realtime {
        speed: f64,
    },
}

/// The clock's orders, on `…/clock/step`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum ClockMsg {
    /// Lockstep step number `n`.
    Step { n: u64, digest: u64, step: Step },
    /// Realtime: simulated time is (wall − epoch) × speed.
    Start { digest: u64, epoch_unix_s: f64, speed: f64 },
    /// Realtime: `agent`'s token is back after it had gone. A process that started again
    /// (it has no epoch yet) joins the run under way from now; one that only lost its link
    /// for a while goes on as it was.
    Rejoin {
        agent: AgentId,
        digest: u64,
        epoch_unix_s: f64,
        speed: f64,
    },
    /// The run is over.
    Finish,
}

/// What a realtime clock serves on `…/clock/epoch` (JSON): mission time t is
/// (UTC − `epoch_unix_s`) × `speed`. A replayed track stamps its fixes by it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct EpochInfo {
    pub epoch_unix_s: f64,
    pub speed: f64,
    /// The same instant in RFC 3339.
    pub epoch: String,
}

/// Asks the run's realtime clock for its epoch, waiting up to `timeout` for it to start.
pub async fn fetch_epoch(node: &Node, keys: &KeySpace, timeout: Duration) -> Result<RunEpoch, RuntimeError> {
    let started = Instant::now();
    loop {
        for r in node.get(&keys.epoch(), Duration::from_secs(2)).await? {
            if let Ok(e) = serde_json::from_slice::<EpochInfo>(&r.payload) {
                return Ok(RunEpoch {
                    epoch_unix_s: e.epoch_unix_s,
                    speed: e.speed,
                });
            }
        }
        if started.elapsed() >= timeout {
            return Err(RuntimeError::NoEpoch {
                key: keys.epoch(),
                waited_s: timeout.as_secs(),
            });
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// An agent's report of a lockstep step, on `…/{agent}/done`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Done {
    pub n: u64,
    pub agent: AgentId,
    pub deliveries: Vec<(AgentId, f64)>,
    pub next_wake: Option<f64>,
    pub settle: bool,
    /// The agent cannot take part (started with other settings).
    pub error: Option<String>,
}

#[derive(Debug, Error)]
pub enum RuntimeError {
    #[error(transparent)]
    Bus(#[from] driftfleet_bus::BusError),
    #[error(transparent)]
    Key(#[from] driftfleet_bus::KeyError),
    #[error(transparent)]
    Codec(#[from] CodecError),
    #[error(transparent)]
    Mission(#[from] MissionError),
    #[error("agents {missing:?} did not come up within {waited_s} s (up: {up:?})")]
    NotUp {
        missing: Vec<String>,
        up: Vec<String>,
        waited_s: u64,
    },
    #[error(
        "agent `{agent}` was started with other settings than the clock (digest {theirs:016x}, expected {ours:016x}); start every process with the same flags"
    )]
    Settings { agent: String, theirs: u64, ours: u64 },
    #[error("the environment's process was lost at t = {t_s} s; the run has no results")]
    EnvLost { t_s: f64 },
    #[error("the clock is gone (its process stopped before the run ended)")]
    ClockLost,
    #[error("the bus closed under agent `{0}`")]
    Closed(String),
    #[error(
        "no realtime run answered on `{key}` within {waited_s} s (is the run started with --clock realtime, on this run name?)"
    )]
    NoEpoch { key: String, waited_s: u64 },
    #[error("recording: {0}")]
    Record(String),
    #[error("agent task failed: {0}")]
    Task(String),
}

/// A fingerprint of everything that must agree across processes: the settings and the
/// truth's grid and field.
pub fn digest(cfg: &MissionConfig, truth: &FlowField) -> u64 {
    // FNV-1a: stable across processes and builds, unlike std's hasher.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(format!("{cfg:?}").as_bytes());
    eat(format!("{:?}", truth.grid()).as_bytes());
    for (u, v) in truth.u_mps().iter().zip(truth.v_mps()) {
        eat(&u.to_le_bytes());
        eat(&v.to_le_bytes());
    }
    h
}

/// The wall clock, in seconds since the Unix epoch (UTC).
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// What an agent task ends with.
pub struct AgentOutcome {
    pub host: Host,
    pub bad: BadMessages,
    pub stats: BusStats,
}

/// The frame a real drifter's agent places its device's fixes with; `None` for every
/// other agent. (What `run_agent` needs of the config beyond the agent itself.)
pub fn real_drifter_frame(cfg: &MissionConfig, id: AgentId) -> Option<GeoFrame> {
    match id {
        AgentId::Drifter(n) if cfg.is_external(n) => cfg.frame,
        _ => None,
    }
}

/// Runs one agent on `node` until the clock says the run is over (lockstep) or the agent
/// has done its part (realtime). `real` is the frame of a real drifter's agent
/// ([`real_drifter_frame`]): it then also takes its device's fixes from
/// `…/drifter/{id}/fix` and publishes its deploy order on `…/drifter/{id}/deploy`.
pub async fn run_agent(
    node: &Node,
    keys: &KeySpace,
    agent: Box<dyn Agent>,
    digest: u64,
    real: Option<GeoFrame>,
) -> Result<AgentOutcome, RuntimeError> {
    run_agent_observed(node, keys, agent, digest, real, &mut |_| {}).await
}

/// A real drifter's device as its agent hears it: fixes through the gate, presence.
struct Device {
    id: u32,
    frame: GeoFrame,
    gate: FixGate,
    seq: u64,
    peer: String,
    /// Fixes that came before this agent had the realtime clock's start (a device may
    /// publish as soon as the epoch is served, and the start order travels apart from
    /// it), with when they came (UTC): placed at that time once the start is here.
    early: Vec<(f64, Vec<u8>)>,
}

/// What a real drifter's agent knows of the run's clock when a fix comes.
#[derive(Clone, Copy)]
enum DeviceClock {
    Realtime(RunEpoch),
    /// No order yet.
    NotYet,
    Lockstep,
}

/// How many fixes a real drifter's agent holds before the run's start reaches it.
const EARLY_FIXES: usize = 10_000;

impl Device {
    /// A fix as published → the envelope its agent gets (the fix, or the notice of its
    /// refusal); nothing yet when this agent has not had the realtime start (the fix is
    /// held, [`Device::started`]) or ever, when the run is lockstep.
    fn take(&mut self, m: &Incoming, clock: DeviceClock, bad: &mut BadMessages) -> Option<Envelope> {
        match clock {
            DeviceClock::Realtime(epoch) => Some(self.place(&m.payload, epoch, unix_now_s(), bad)),
            DeviceClock::NotYet if self.early.len() < EARLY_FIXES => {
                self.early.push((unix_now_s(), m.payload.clone()));
                None
            }
            DeviceClock::NotYet => {
                bad.note_other(
                    &self.peer,
                    "not-started",
                    &format!("more than {EARLY_FIXES} fixes before the run's start reached this agent"),
                );
                None
            }
            DeviceClock::Lockstep => {
                bad.note_other(&self.peer, "not-realtime", "a fix outside a realtime run");
                None
            }
        }
    }

    /// The realtime start is here: the fixes held until now, placed when they came (at
    /// mission time 0 when that was before the epoch; a fix stamped before it is refused).
    fn started(&mut self, epoch: RunEpoch, bad: &mut BadMessages) -> Vec<Envelope> {
        std::mem::take(&mut self.early)
            .into_iter()
            .map(|(came_unix_s, payload)| self.place(&payload, epoch, came_unix_s, bad))
            .collect()
    }

    /// The run is lockstep (it has no time to place a fix in): what was held is refused.
    fn not_realtime(&mut self, bad: &mut BadMessages) {
        for _ in self.early.drain(..) {
            bad.note_other(&self.peer, "not-realtime", "a fix outside a realtime run");
        }
    }

    fn place(&mut self, payload: &[u8], epoch: RunEpoch, came_unix_s: f64, bad: &mut BadMessages) -> Envelope {
        self.seq += 1;
        let (e, refused) = gate_published(
            &mut self.gate,
            self.id,
            self.seq,
            payload,
            epoch,
            epoch.elapsed_s(came_unix_s),
        );
        if let Some(r) = refused {
            bad.note_other(&self.peer, r.kind(), &r.to_string());
        }
        e
    }

    fn deploy_order(&self, t_s: f64, at: Xy, epoch: Option<RunEpoch>) -> DeployOrder {
        let (lat, lon) = self.frame.geographic(Point::new(at.x_m, at.y_m));
        DeployOrder {
            drifter: self.id,
            t_s,
            time: epoch.map(|e| rfc3339(e.unix_s(t_s))),
            lat,
            lon,
            x_m: at.x_m,
            y_m: at.y_m,
        }
    }
}

/// Waits on a channel that may not exist (then never).
async fn recv_or_never<T>(rx: &mut Option<tokio::sync::mpsc::UnboundedReceiver<T>>) -> Option<T> {
    match rx {
        Some(rx) => rx.recv().await,
        None => std::future::pending().await,
    }
}

/// [`run_agent`], showing `observe` every message the agent accepts (a process's log).
pub async fn run_agent_observed(
    node: &Node,
    keys: &KeySpace,
    agent: Box<dyn Agent>,
    digest: u64,
    real: Option<GeoFrame>,
    observe: &mut (dyn FnMut(&Envelope) + Send),
) -> Result<AgentOutcome, RuntimeError> {
    let me = agent.id();
    let name = me.key();
    let mut inbox = node.subscribe(&keys.inbox_all(&name)).await?;
    let mut orders = node.subscribe(&keys.clock_step()).await?;
    let mut presence = node.presence(&keys.alive_all()).await?;
    let (mut device, mut fixes, mut device_presence) = match (me, real) {
        (AgentId::Drifter(id), Some(frame)) => (
            Some(Device {
                id,
                frame,
                gate: FixGate::new(frame),
                seq: 0,
                peer: format!("{name}'s device"),
                early: Vec::new(),
            }),
            Some(node.subscribe(&keys.fix(id)).await?),
            Some(node.presence(&keys.peer(id)).await?),
        ),
        _ => (None, None, None),
    };
    // Subscriptions first, then the token: whoever sees the token can reach us.
    node.announce(&keys.alive(&name)).await?;
    let mut host = Host::new(agent);
    let mut bad = BadMessages::new(&name);
    let mut stats = BusStats::default();
    let mut order: Option<(u64, Step, u64)> = None;
    let mut realtime: Option<RunEpoch> = None;
    // The latest lockstep step ordered (none: no lockstep order yet, so a device's fixes
    // may still find a realtime start); an order for it or an earlier one is a repeat.
    let mut highest_order: Option<u64> = None;
    let mut peers = Peers::default();
    let mut joined = Joined::Waiting(Vec::new());
    // When the clock's token went without its Finish: it counts as lost LOST_AFTER later.
    let mut clock_gone: Option<tokio::time::Instant> = None;
    // The last lockstep step's report, put again when the clock asks again.
    let mut last_done: Option<Done> = None;
    // Realtime has no barrier to say an instant is quiet: a settle waits this long.
    let mut settle_at: Option<tokio::time::Instant> = None;
    loop {
        if !peers.back.is_empty() {
            resend_to_returned(node, keys, &name, &mut peers, last_done.as_ref(), realtime.is_some()).await?;
        }
        if let Some((n, step, expected)) = &order
            && host.received() >= *expected
        {
            let (n, t_s, phase) = (*n, step.t_s, step.phase);
            order = None;
            let r = host.step(t_s, phase, n);
            let done = Done {
                n,
                agent: me,
                deliveries: r.deliveries(),
                next_wake: r.next_wake,
                settle: r.settle,
                error: None,
            };
            publish(node, keys, &name, r.sent, &mut stats, &mut peers, &mut presence).await?;
            node.put(&keys.done(&name), encode_postcard(keys.run(), &done)?, Format::Postcard)
                .await?;
            last_done = Some(done);
            continue;
        }
        // Realtime: the next thing due, as a wall-clock deadline.
        let deadline = realtime.and_then(|epoch| {
            let next = [host.next_delivery(), host.next_wake()]
                .into_iter()
                .flatten()
                .reduce(f64::min)?;
            let wall = epoch.unix_s(next);
            Some(tokio::time::Instant::now() + Duration::from_secs_f64((wall - unix_now_s()).max(0.0)))
        });
        let deadline = match (deadline, settle_at) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        tokio::select! {
            biased;
            m = inbox.recv() => {
                let m = m.ok_or_else(|| RuntimeError::Closed(name.clone()))?;
                let mut deploys = Vec::new();
                for e in joined.admit(receive(keys, me, &m, &mut bad)) {
                    observe(&e);
                    if let Body::Deploy { at } = e.body {
                        deploys.push((e.deliver_s, at));
                    }
                    host.deliver(e);
                }
                if let Some(d) = &device {
                    for (t_s, at) in deploys {
                        let order = d.deploy_order(t_s, at, realtime);
                        eprintln!("driftfleet: deploy order for drifter {} at {:.6} N {:.6} E (t = {t_s:.0} s)", d.id, order.lat, order.lon);
                        let json = serde_json::to_vec(&order).map_err(|e| RuntimeError::Task(e.to_string()))?;
                        node.put(&keys.deploy(d.id), json, Format::Json).await?;
                    }
                }
            }
            m = recv_or_never(&mut fixes) => {
                let m = m.ok_or_else(|| RuntimeError::Closed(name.clone()))?;
                let clock = match (realtime, highest_order) {
                    (Some(epoch), _) => DeviceClock::Realtime(epoch),
                    (None, Some(_)) => DeviceClock::Lockstep,
                    (None, None) => DeviceClock::NotYet,
                };
                if let Some(e) = device.as_mut().and_then(|d| d.take(&m, clock, &mut bad)) {
                    observe(&e);
                    host.deliver(e);
                }
            }
            p = recv_or_never(&mut device_presence) => {
                let p = p.ok_or_else(|| RuntimeError::Closed(name.clone()))?;
                eprintln!("driftfleet: {name}'s device {}", if p.alive { "is up" } else { "has gone" });
            }
            m = orders.recv() => {
                let m = m.ok_or_else(|| RuntimeError::Closed(name.clone()))?;
                let msg = match decode::<ClockMsg>(keys.run(), m.format, &m.payload) {
                    Ok(msg) => msg,
                    Err(e) => {
                        bad.note("clock", &e);
                        continue;
                    }
                };
                match msg {
                    ClockMsg::Step { n, digest: theirs, step } => {
                        if highest_order.is_none()
                            && let Some(d) = device.as_mut()
                        {
                            d.not_realtime(&mut bad);
                        }
                        if highest_order.is_some_and(|h| n <= h) {
                            // The clock orders a step again: it is stalled, maybe on something
                            // we put while a router was coming back. Whoever acts in it gets
                            // again what we sent since the outage (each envelope is taken once).
                            let to: BTreeSet<AgentId> = step.agents.iter().map(|(a, _)| *a).filter(|a| *a != me).collect();
                            let again = peers.since_outage(&to);
                            if !again.is_empty() {
                                eprintln!("driftfleet: {name} sends {} envelopes again for stalled step {n}", again.len());
                            }
                            put_again(node, keys, &name, again).await?;
                        }
                        highest_order = Some(highest_order.map_or(n, |h| h.max(n)));
                        let Some(&(_, expected)) = step.agents.iter().find(|(a, _)| *a == me) else { continue };
                        if last_done.is_none() && order.is_none() && !matches!(step.phase, Phase::Start | Phase::Rejoin) {
                            // A new process (started again), ordered as if it were the old one,
                            // whose token the clock saw come back before it called it lost.
                            let joining = Done { n: JOINING, agent: me, deliveries: Vec::new(), next_wake: None, settle: false, error: None };
                            node.put(&keys.done(&name), encode_postcard(keys.run(), &joining)?, Format::Postcard).await?;
                            continue;
                        }
                        if let Some(d) = last_done.as_ref().filter(|d| n <= d.n) {
                            // An order again (the clock lost its way to us for a while):
                            // that step is done; say so again, with what it sent.
                            if n == d.n {
                                let again = peers.log.iter().filter(|(_, e)| e.round == n).map(|(_, e)| e.clone()).collect();
                                put_again(node, keys, &name, again).await?;
                                node.put(&keys.done(&name), encode_postcard(keys.run(), d)?, Format::Postcard).await?;
                            }
                            continue;
                        }
                        for e in joined.open(n) {
                            observe(&e);
                            host.deliver(e);
                        }
                        if theirs != digest {
                            let done = Done { n, agent: me, deliveries: Vec::new(), next_wake: None, settle: false,
                                error: Some(format!("settings digest {digest:016x}, the clock's {theirs:016x}")) };
                            node.put(&keys.done(&name), encode_postcard(keys.run(), &done)?, Format::Postcard).await?;
                            return Err(RuntimeError::Settings { agent: name, theirs: digest, ours: theirs });
                        }
                        order = Some((n, step, expected));
                    }
                    ClockMsg::Rejoin { agent, digest: theirs, epoch_unix_s, speed } => {
                        if agent != me || realtime.is_some() {
                            continue;
                        }
                        if theirs != digest {
                            return Err(RuntimeError::Settings { agent: name, theirs: digest, ours: theirs });
                        }
                        if me != AgentId::Planner {
                            return Err(RuntimeError::Task(format!(
                                "{me} started while its run was under way: only the planner can rejoin a run (the others' state lives with their bodies)"
                            )));
                        }
                        let epoch = RunEpoch { epoch_unix_s, speed };
                        realtime = Some(epoch);
                        for e in joined.open(0) {
                            observe(&e);
                            host.deliver(e);
                        }
                        let t_s = epoch.elapsed_s(unix_now_s());
                        eprintln!("driftfleet: {name} joins the run under way at t = {t_s:.1} s");
                        // Tell the environment, which records how long it was gone.
                        let notice = Envelope {
                            from: me,
                            to: AgentId::Env,
                            seq: 0,
                            round: 0,
                            sent_s: t_s,
                            deliver_s: t_s,
                            body: Body::AgentBack { agent: me },
                        };
                        let r = host.step(t_s, Phase::Rejoin, Host::REALTIME);
                        let mut sent = vec![notice];
                        sent.extend(r.sent);
                        if r.settle {
                            settle_at = Some(tokio::time::Instant::now() + REALTIME_QUIET);
                        }
                        publish(node, keys, &name, sent, &mut stats, &mut peers, &mut presence).await?;
                    }
                    ClockMsg::Start { digest: theirs, epoch_unix_s, speed } => {
                        if theirs != digest {
                            return Err(RuntimeError::Settings { agent: name, theirs: digest, ours: theirs });
                        }
                        let epoch = RunEpoch { epoch_unix_s, speed };
                        realtime = Some(epoch);
                        let held = device.as_mut().map(|d| d.started(epoch, &mut bad)).unwrap_or_default();
                        for e in joined.open(0).into_iter().chain(held) {
                            observe(&e);
                            host.deliver(e);
                        }
                        let r = host.step(0.0, Phase::Start, Host::REALTIME);
                        if r.settle {
                            settle_at = Some(tokio::time::Instant::now() + REALTIME_QUIET);
                        }
                        publish(node, keys, &name, r.sent, &mut stats, &mut peers, &mut presence).await?;
                    }
                    ClockMsg::Finish => break,
                }
            }
            p = presence.recv() => {
                let p = p.ok_or_else(|| RuntimeError::Closed(name.clone()))?;
                if peers.see(keys, &p) == Some(AgentId::Clock) {
                    if p.alive {
                        clock_gone = None;
                        continue;
                    }
                    // The clock withdraws its token as it closes, right after its last
                    // order; the two come through different channels, so the order may
                    // still be on its way.
                    if finish_follows(&mut orders, keys).await {
                        break;
                    }
                    // Or the link to it is down: lost only if it stays away.
                    clock_gone.get_or_insert_with(|| tokio::time::Instant::now() + LOST_AFTER);
                }
            }
            _ = async { tokio::time::sleep_until(clock_gone.unwrap_or_else(tokio::time::Instant::now)).await }, if clock_gone.is_some() => {
                return Err(RuntimeError::ClockLost);
            }
            _ = async { tokio::time::sleep_until(deadline.unwrap_or_else(tokio::time::Instant::now)).await }, if deadline.is_some() => {
                let Some(epoch) = realtime else { continue };
                let t_s = epoch.elapsed_s(unix_now_s());
                let r = host.step(t_s, Phase::Round, Host::REALTIME);
                if r.settle {
                    settle_at.get_or_insert(tokio::time::Instant::now() + REALTIME_QUIET);
                }
                publish(node, keys, &name, r.sent, &mut stats, &mut peers, &mut presence).await?;
                if settle_at.is_some_and(|at| at <= tokio::time::Instant::now()) {
                    settle_at = None;
                    let r = host.step(t_s, Phase::Settle, Host::REALTIME);
                    if r.settle {
                        settle_at = Some(tokio::time::Instant::now() + REALTIME_QUIET);
                    }
                    publish(node, keys, &name, r.sent, &mut stats, &mut peers, &mut presence).await?;
                }
                if host.agent_mut().finished() {
                    break;
                }
            }
        }
        if realtime.is_some() && host.agent_mut().finished() {
            break;
        }
    }
    if realtime.is_some() {
        // Say so before the token goes: an agent that leaves without it is lost.
        let done = Done {
            n: FINISHED,
            agent: me,
            deliveries: Vec::new(),
            next_wake: None,
            settle: false,
            error: None,
        };
        node.put(&keys.done(&name), encode_postcard(keys.run(), &done)?, Format::Postcard)
            .await?;
    }
    Ok(AgentOutcome { host, bad, stats })
}

/// How long a realtime agent waits, after asking to settle, for what is still on its way
/// (many loopback or LAN round trips, and a busy machine's scheduling delays; at speed 1
/// a tenth of a simulated second).
const REALTIME_QUIET: Duration = Duration::from_millis(100);

/// The step number of a realtime agent's last report: it has done its part and leaves.
pub const FINISHED: u64 = u64::MAX;

/// The step number of a lockstep agent's report that it is a new process, ordered into a
/// run under way (its first order is not a `Start` or a `Rejoin`): the clock takes the old
/// one for lost and, for the planner, rejoins the new one.
pub const JOINING: u64 = u64::MAX - 1;

/// How long after a token goes under the lockstep clock the clock decides whether the agent
/// is lost (it still reaches others) or its own router has gone (it reaches nobody).
const HOLD_CONFIRM: Duration = Duration::from_secs(1);

/// How long a token may be gone before its agent counts as lost: under the realtime clock
/// (the clock's view of every agent) and for every agent's view of the clock. Longer
/// than Zenoh's session lease (10 s) and a client's reconnection, so that a link down for
/// a while (a drifter out of WiFi, a cable pulled and put back) is not taken for a dead
/// process.
pub const LOST_AFTER: Duration = Duration::from_secs(30);

/// Whether the clock's `Finish` arrives within a grace period.
async fn finish_follows(orders: &mut tokio::sync::mpsc::UnboundedReceiver<Incoming>, keys: &KeySpace) -> bool {
    let grace = tokio::time::sleep(Duration::from_secs(2));
    tokio::pin!(grace);
    loop {
        tokio::select! {
            m = orders.recv() => match m {
                Some(m) => {
                    if matches!(decode::<ClockMsg>(keys.run(), m.format, &m.payload), Ok(ClockMsg::Finish)) {
                        return true;
                    }
                }
                None => return false,
            },
            _ = &mut grace => return false,
        }
    }
}

/// An inbox sample's envelopes: decoded, addressed to `me`, from the sender its key names
/// (the rest counted as bad).
fn receive(keys: &KeySpace, me: AgentId, m: &Incoming, bad: &mut BadMessages) -> Vec<Envelope> {
    let mut accepted = Vec::new();
    let sender = keys.inbox_sender(&me.key(), &m.key).unwrap_or("?").to_string();
    match decode::<Vec<Envelope>>(keys.run(), m.format, &m.payload) {
        Ok(batch) => {
            for e in batch {
                if e.to != me || e.from.key() != sender {
                    bad.note_other(
                        &sender,
                        "misaddressed",
                        &format!("from {} to {} on {}", e.from, e.to, m.key),
                    );
                    continue;
                }
                if !(e.deliver_s.is_finite() && e.sent_s.is_finite()) {
                    bad.note_other(
                        &sender,
                        "bad-time",
                        &format!("sent {} deliver {}", e.sent_s, e.deliver_s),
                    );
                    continue;
                }
                accepted.push(e);
            }
        }
        Err(e) => bad.note(&sender, &e),
    }
    accepted
}

/// What an agent's process has of the run's messages before its first order: a process
/// that joins a lockstep run mid-way (a planner started again) is counted from its
/// `Rejoin` step, so what was sent to its name before is not its own.
enum Joined {
    /// No order yet: envelopes wait here.
    Waiting(Vec<Envelope>),
    /// Its first step was this one; envelopes from earlier steps are dropped.
    From(u64),
}

impl Joined {
    /// The envelopes to deliver now.
    fn admit(&mut self, batch: Vec<Envelope>) -> Vec<Envelope> {
        match self {
            Joined::Waiting(early) => {
                early.extend(batch);
                Vec::new()
            }
            Joined::From(n) => {
                let n = *n;
                batch.into_iter().filter(|e| e.round >= n).collect()
            }
        }
    }

    /// The first order (step `n`) has come: what waited and belongs to this process.
    fn open(&mut self, n: u64) -> Vec<Envelope> {
        match std::mem::replace(self, Joined::From(n)) {
            Joined::Waiting(early) => early.into_iter().filter(|e| e.round >= n).collect(),
            Joined::From(first) => {
                *self = Joined::From(first);
                Vec::new()
            }
        }
    }
}

/// The agents whose liveliness tokens this agent has seen, and what it sent lately: a put
/// to a peer while the way to it is down (its router restarting, a link cut) is dropped,
/// so when its token comes back what was sent since shortly before it went is sent again
/// (receivers take each envelope once: `Host::deliver`).
#[derive(Default)]
struct Peers {
    seen: BTreeSet<AgentId>,
    gone: BTreeSet<AgentId>,
    gone_since: BTreeMap<AgentId, Instant>,
    /// Peers back since the last look, and since when they had gone.
    back: Vec<(AgentId, Instant)>,
    /// When the latest outage began (a token went while none was gone): what was sent
    /// since may be lost even to peers whose token came back (a put in the moment a
    /// router has a peer's token again but not yet its subscriber).
    outage_began: Option<Instant>,
    /// What was put in the last RESEND_WINDOW, oldest first, with when.
    log: std::collections::VecDeque<(Instant, Envelope)>,
}

/// How far back a peer that comes back is sent again what it may have missed.
const RESEND_WINDOW: Duration = Duration::from_secs(40);

impl Peers {
    /// Takes in one token event; returns whose it was.
    fn see(&mut self, keys: &KeySpace, p: &driftfleet_bus::Presence) -> Option<AgentId> {
        let a = token_agent(keys, p)?;
        if p.alive {
            self.seen.insert(a);
            self.gone.remove(&a);
            if let Some(since) = self.gone_since.remove(&a) {
                self.back.push((a, since));
            }
        } else {
            if self.gone_since.is_empty() {
                self.outage_began = Some(Instant::now());
            }
            self.gone.insert(a);
            self.gone_since.entry(a).or_insert_with(Instant::now);
        }
        Some(a)
    }

    /// What was put to any of `to` since a moment before the latest outage began (nothing
    /// when there was none).
    fn since_outage(&self, to: &BTreeSet<AgentId>) -> Vec<Envelope> {
        self.outage_began
            .map_or_else(Vec::new, |began| self.since(began, |a| to.contains(&a)))
    }

    fn keep(&mut self, sent: &[Envelope]) {
        let now = Instant::now();
        self.log.extend(sent.iter().map(|e| (now, e.clone())));
        while self
            .log
            .front()
            .is_some_and(|(t, _)| now.duration_since(*t) > RESEND_WINDOW)
        {
            self.log.pop_front();
        }
    }

    /// What was put to those `to` picks since a moment before `since` (a put in flight
    /// as the way went down was lost too).
    fn since(&self, since: Instant, to: impl Fn(AgentId) -> bool) -> Vec<Envelope> {
        let from = since.checked_sub(Duration::from_secs(2)).unwrap_or(since);
        self.log
            .iter()
            .filter(|(t, e)| to(e.to) && *t >= from)
            .map(|(_, e)| e.clone())
            .collect()
    }
}

/// Sends again to each peer back since the last look what it may have missed, and to the
/// clock the last step's report. Under the realtime clock the planner's estimates (for the
/// metrics, 250 kB each on the default grid) are not sent again: nothing waits for them,
/// and on a slow link they would hold up what does.
async fn resend_to_returned(
    node: &Node,
    keys: &KeySpace,
    me: &str,
    peers: &mut Peers,
    last_done: Option<&Done>,
    realtime: bool,
) -> Result<(), RuntimeError> {
    for (a, since) in std::mem::take(&mut peers.back) {
        let mut again = peers.since(since, |to| to == a);
        if realtime {
            again.retain(|e| !matches!(e.body, Body::Estimate(_)));
        }
        if !again.is_empty() {
            eprintln!(
                "driftfleet: {me} sends {} envelopes again to {a}, back after an outage",
                again.len()
            );
            put_again(node, keys, me, again).await?;
        }
        if a == AgentId::Clock
            && let Some(d) = last_done
        {
            node.put(&keys.done(me), encode_postcard(keys.run(), d)?, Format::Postcard)
                .await?;
        }
    }
    Ok(())
}

/// The agent whose liveliness token an event is about.
fn token_agent(keys: &KeySpace, p: &driftfleet_bus::Presence) -> Option<AgentId> {
    keys.entity_of(&p.key, "alive").and_then(AgentId::parse)
}

/// Tells the environment, from the clock, that an agent's process is gone or back
/// (`Body::AgentLost`, `Body::AgentBack`).
async fn put_notice(
    node: &Node,
    keys: &KeySpace,
    seq: u64,
    round: u64,
    t_s: f64,
    body: Body,
) -> Result<(), RuntimeError> {
    let notice = Envelope {
        from: AgentId::Clock,
        to: AgentId::Env,
        seq,
        round,
        sent_s: t_s,
        deliver_s: t_s,
        body,
    };
    let bytes = encode_postcard(keys.run(), &vec![notice])?;
    node.put(
        &keys.inbox(&AgentId::Env.key(), &AgentId::Clock.key()),
        bytes,
        Format::Postcard,
    )
    .await?;
    Ok(())
}

/// How long to wait for an addressee's token before putting anyway.
const PEER_WAIT: Duration = Duration::from_secs(10);

/// Puts a step's envelopes, one batch per addressee. A put to a session whose subscription
/// has not reached this one yet is dropped, not queued (DESIGN.md), so the first put to
/// each addressee waits for its token: an agent declares its inbox before its token and
/// declarations travel in order, so whoever has seen the token can reach the inbox. With
/// a router in between this is already true when the clock has seen every token; between
/// peers that dial each other directly it is not.
async fn publish(
    node: &Node,
    keys: &KeySpace,
    me: &str,
    sent: Vec<Envelope>,
    stats: &mut BusStats,
    peers: &mut Peers,
    presence: &mut tokio::sync::mpsc::UnboundedReceiver<driftfleet_bus::Presence>,
) -> Result<(), RuntimeError> {
    peers.keep(&sent);
    for (to, batch) in by_addressee(sent) {
        let waited = Instant::now();
        while !peers.seen.contains(&to) && !peers.gone.contains(&to) {
            let left = PEER_WAIT.saturating_sub(waited.elapsed());
            match tokio::time::timeout(left, presence.recv()).await {
                Ok(Some(p)) => {
                    peers.see(keys, &p);
                }
                Ok(None) => return Err(RuntimeError::Closed(me.to_string())),
                Err(_) => {
                    eprintln!(
                        "driftfleet: {me} has not seen {to} after {} s; sending anyway",
                        PEER_WAIT.as_secs()
                    );
                    peers.gone.insert(to);
                }
            }
        }
        let bytes = encode_postcard(keys.run(), &batch)?;
        stats.envelopes += batch.len() as u64;
        stats.puts += 1;
        stats.bytes += bytes.len() as u64;
        node.put(&keys.inbox(&to.key(), me), bytes, Format::Postcard).await?;
    }
    Ok(())
}

/// Puts envelopes sent before once more, one batch per addressee (receivers take each
/// envelope once). Unlike [`publish`] it neither logs them nor waits for a peer's token.
async fn put_again(node: &Node, keys: &KeySpace, me: &str, envelopes: Vec<Envelope>) -> Result<(), RuntimeError> {
    for (to, batch) in by_addressee(envelopes) {
        node.put(
            &keys.inbox(&to.key(), me),
            encode_postcard(keys.run(), &batch)?,
            Format::Postcard,
        )
        .await?;
    }
    Ok(())
}

/// Envelopes grouped by addressee, in order: one batch (one put) each.
fn by_addressee(envelopes: impl IntoIterator<Item = Envelope>) -> BTreeMap<AgentId, Vec<Envelope>> {
    let mut by_to: BTreeMap<AgentId, Vec<Envelope>> = BTreeMap::new();
    for e in envelopes {
        by_to.entry(e.to).or_default().push(e);
    }
    by_to
}

/// Settings of the clock task.
#[derive(Clone)]
pub struct ClockOptions {
    pub clock: Clock,
    /// How long to wait for every agent's token before giving up.
    pub start_timeout: Duration,
    /// How often to say who a lockstep step is waiting for.
    pub warn_every: Duration,
    /// Called with the simulated time as a lockstep run advances.
    pub progress: Option<Arc<dyn Fn(f64) + Send + Sync>>,
    /// `run_in_process`: record every message of the run into this MCAP file.
    pub record: Option<record::RecordTo>,
}

impl Default for ClockOptions {
    fn default() -> Self {
        Self {
            clock: Clock::Lockstep,
            start_timeout: Duration::from_secs(120),
            warn_every: Duration::from_secs(10),
            progress: None,
            record: None,
        }
    }
}

/// What the clock saw.
#[derive(Debug, Clone, Default)]
pub struct ClockOutcome {
    pub steps: u64,
    pub lost: Vec<AgentId>,
    pub bad: BadMessages,
}

/// Runs the clock for `agents` until the run is over.
pub async fn run_clock(
    node: &Node,
    keys: &KeySpace,
    agents: &[AgentId],
    digest: u64,
    opts: &ClockOptions,
) -> Result<ClockOutcome, RuntimeError> {
    let mut dones = node.subscribe(&keys.done_all()).await?;
    let mut presence = node.presence(&keys.alive_all()).await?;
    node.announce(&keys.alive("clock")).await?;
    let mut bad = BadMessages::new("clock");
    // Every agent's token before time 0: a message published before its subscriber is
    // known is lost.
    let wanted: BTreeSet<AgentId> = agents.iter().copied().collect();
    let mut up: BTreeSet<AgentId> = BTreeSet::new();
    let started = Instant::now();
    while !wanted.is_subset(&up) {
        let left = opts.start_timeout.saturating_sub(started.elapsed());
        match tokio::time::timeout(left, presence.recv()).await {
            Ok(Some(p)) => {
                // The clock's own token is on the same keys.
                if let Some(a) = token_agent(keys, &p).filter(|a| wanted.contains(a)) {
                    if p.alive {
                        up.insert(a);
                    } else {
                        up.remove(&a);
                    }
                }
            }
            Ok(None) => return Err(RuntimeError::Closed("clock".into())),
            Err(_) => {
                return Err(RuntimeError::NotUp {
                    missing: wanted.difference(&up).map(|a| a.key()).collect(),
                    up: up.iter().map(|a| a.key()).collect(),
                    waited_s: opts.start_timeout.as_secs(),
                });
            }
        }
    }
    let put_order = |msg: ClockMsg| async move {
        node.put(&keys.clock_step(), encode_postcard(keys.run(), &msg)?, Format::Postcard)
            .await
            .map_err(RuntimeError::from)
    };
    let mut out = ClockOutcome::default();
    if let Clock::Realtime { speed } = opts.clock {
        // A whole second, so that a replayed track's times map onto mission time exactly.
        let epoch_unix_s = unix_now_s().ceil();
        let epoch = EpochInfo {
            epoch_unix_s,
            speed,
            epoch: rfc3339(epoch_unix_s),
        };
        let json = serde_json::to_vec(&epoch).map_err(|e| RuntimeError::Task(e.to_string()))?;
        node.serve(&keys.epoch(), json, Format::Json).await?;
        put_order(ClockMsg::Start {
            digest,
            epoch_unix_s,
            speed,
        })
        .await?;
        // The run is over when every agent has done its part and gone. An agent that goes
        // before is reported to the environment, which tells the two apart by whether it
        // had reported.
        let mut clock_seq = 0u64;
        let mut finished: BTreeSet<AgentId> = BTreeSet::new();
        // Tokens gone without a last report: lost only when not back within LOST_AFTER (a
        // drifter out of WiFi for a while is not a dead process).
        let mut gone: BTreeMap<AgentId, Instant> = BTreeMap::new();
        let mut lost_for_good: BTreeSet<AgentId> = BTreeSet::new();
        let mut env_lost = false;
        while !(env_lost || up.is_empty() && gone.is_empty()) {
            let lost_at = gone
                .values()
                .min()
                .map(|&t| tokio::time::Instant::from_std(t + LOST_AFTER));
            let p = tokio::select! {
                p = presence.recv() => p,
                m = dones.recv() => {
                    if let Some(m) = m
                        && let Ok(d) = decode::<Done>(keys.run(), m.format, &m.payload)
                        && d.n == FINISHED
                    {
                        finished.insert(d.agent);
                    }
                    continue;
                }
                _ = async { tokio::time::sleep_until(lost_at.unwrap_or_else(tokio::time::Instant::now)).await }, if lost_at.is_some() => {
                    let expired: Vec<AgentId> = gone
                        .iter()
                        .filter(|(_, t)| t.elapsed() >= LOST_AFTER)
                        .map(|(a, _)| *a)
                        .collect();
                    for a in expired {
                        gone.remove(&a);
                        eprintln!("driftfleet: {a} has been gone {} s; it is lost", LOST_AFTER.as_secs());
                        if a == AgentId::Env {
                            // Whether it had finished is for its own process to say (only
                            // it holds the results); nobody is left to end the run.
                            env_lost = true;
                            break;
                        }
                        let t_s = RunEpoch { epoch_unix_s, speed }.elapsed_s(unix_now_s());
                        clock_seq += 1;
                        put_notice(node, keys, clock_seq, 0, t_s, Body::AgentLost { agent: a }).await?;
                        lost_for_good.insert(a);
                    }
                    continue;
                }
            };
            let Some(p) = p else { break };
            let Some(a) = token_agent(keys, &p).filter(|a| wanted.contains(a)) else {
                continue;
            };
            if p.alive {
                up.insert(a);
                let was_gone = gone.remove(&a);
                if let Some(t) = was_gone {
                    eprintln!("driftfleet: {a} is back after {:.1} s", t.elapsed().as_secs_f64());
                }
                if was_gone.is_some() || lost_for_good.contains(&a) {
                    // Its link was down, or its process started again: only a new process
                    // (which has no epoch) acts on this.
                    lost_for_good.remove(&a);
                    put_order(ClockMsg::Rejoin {
                        agent: a,
                        digest,
                        epoch_unix_s,
                        speed,
                    })
                    .await?;
                }
                continue;
            }
            up.remove(&a);
            // Its last report and its token travel by different channels: give the report
            // a moment to arrive.
            let mut left_finished = finished.contains(&a);
            let grace = tokio::time::sleep(Duration::from_secs(2));
            tokio::pin!(grace);
            while !left_finished {
                tokio::select! {
                    m = dones.recv() => {
                        let Some(m) = m else { break };
                        if let Ok(d) = decode::<Done>(keys.run(), m.format, &m.payload)
                            && d.n == FINISHED
                        {
                            finished.insert(d.agent);
                            left_finished = d.agent == a;
                        }
                    }
                    _ = &mut grace => break,
                }
            }
            if left_finished {
                continue;
            }
            eprintln!(
                "driftfleet: {a}'s token has gone; it is lost unless it is back within {} s",
                LOST_AFTER.as_secs()
            );
            gone.insert(a, Instant::now());
        }
        put_order(ClockMsg::Finish).await?;
        out.bad = bad;
        return Ok(out);
    }
    let mut sched = Scheduler::new(agents.iter().copied());
    let mut n = 0u64;
    let mut clock_seq = 0u64;
    let mut last_progress = f64::NEG_INFINITY;
    // Lost agents whose token is back (a planner started again), rejoined between steps.
    let mut back: BTreeSet<AgentId> = BTreeSet::new();
    // Agents whose tokens went while the clock itself reached nobody: lost only if not back
    // within LOST_AFTER.
    let mut held: BTreeMap<AgentId, Instant> = BTreeMap::new();
    let mut next_check = tokio::time::Instant::now();
    let mut reported_cut = false;
    loop {
        for a in std::mem::take(&mut back) {
            let t_s = sched.t_s();
            eprintln!("driftfleet: {a} is back at t = {t_s:.1} s; it takes the run up again");
            sched.rejoin(a);
            out.lost.retain(|l| *l != a);
            clock_seq += 1;
            sched.report(AgentId::Clock, &[(AgentId::Env, t_s)], None, false);
            put_notice(node, keys, clock_seq, n, t_s, Body::AgentBack { agent: a }).await?;
        }
        let Some(step) = sched.next_step() else { break };
        let t_s = step.t_s;
        if let Some(p) = &opts.progress
            && t_s >= last_progress + 60.0
        {
            last_progress = t_s;
            p(t_s);
        }
        let mut pending: BTreeSet<AgentId> = step.agents.iter().map(|(a, _)| *a).collect();
        let current = ClockMsg::Step { n, digest, step };
        put_order(current.clone()).await?;
        let mut last_warn = Instant::now();
        while !pending.is_empty() {
            // Held tokens are looked at HOLD_CONFIRM after they went, and again every
            // HOLD_CONFIRM while the clock reaches nobody.
            let lost_at = held
                .values()
                .min()
                .map(|&t| tokio::time::Instant::from_std(t + HOLD_CONFIRM).max(next_check));
            tokio::select! {
                m = dones.recv() => {
                    let m = m.ok_or_else(|| RuntimeError::Closed("clock".into()))?;
                    let sender = keys.entity_of(&m.key, "done").unwrap_or("?").to_string();
                    let d = match decode::<Done>(keys.run(), m.format, &m.payload) {
                        Ok(d) => d,
                        Err(e) => { bad.note(&sender, &e); continue; }
                    };
                    if d.agent.key() != sender {
                        bad.note_other(&sender, "misaddressed", &format!("a report of {} on {}", d.agent, m.key));
                        continue;
                    }
                    if d.n == JOINING {
                        let a = d.agent;
                        if sched.contains(a) {
                            held.remove(&a);
                            remove_lost(a, &mut sched, &mut pending, &mut out, &mut clock_seq, n, t_s, node, keys).await?;
                        }
                        if a == AgentId::Planner {
                            back.insert(a);
                        } else {
                            eprintln!("driftfleet: {a} is a new process, but only the planner can rejoin a run (its body has stopped); the run goes on without it");
                        }
                        continue;
                    }
                    if d.n != n || !pending.remove(&d.agent) {
                        continue;
                    }
                    if let Some(reason) = d.error {
                        return Err(RuntimeError::Task(format!("{}: {reason}", d.agent)));
                    }
                    sched.report(d.agent, &d.deliveries, d.next_wake, d.settle);
                }
                p = presence.recv() => {
                    let p = p.ok_or_else(|| RuntimeError::Closed("clock".into()))?;
                    let Some(a) = token_agent(keys, &p) else { continue };
                    if p.alive && out.lost.contains(&a) {
                        if a == AgentId::Planner {
                            back.insert(a);
                        } else {
                            eprintln!("driftfleet: {a} is up again, but only the planner can rejoin a run (its body has stopped); the run goes on without it");
                        }
                        continue;
                    }
                    if p.alive {
                        if held.remove(&a).is_some() {
                            // Back after the clock's way to it was down: what it may have
                            // missed of this step, again (agents take an order once).
                            put_order(current.clone()).await?;
                        }
                        continue;
                    }
                    if !sched.contains(a) {
                        continue;
                    }
                    // Lost, unless the clock's own router has gone (then every token goes
                    // with its connection, not with the processes): decided a moment later,
                    // when the session knows whether it still reaches anyone.
                    held.entry(a).or_insert_with(Instant::now);
                }
                _ = async { tokio::time::sleep_until(lost_at.unwrap_or_else(tokio::time::Instant::now)).await }, if lost_at.is_some() => {
                    let connected = node.connected().await;
                    let decided: Vec<AgentId> = held
                        .iter()
                        .filter(|(_, t)| (connected && t.elapsed() >= HOLD_CONFIRM) || t.elapsed() >= LOST_AFTER)
                        .map(|(a, _)| *a)
                        .collect();
                    if !connected && !reported_cut {
                        reported_cut = true;
                        eprintln!("driftfleet: the clock has lost its router at t = {t_s:.1} s; waiting for it");
                    }
                    for a in decided {
                        held.remove(&a);
                        remove_lost(a, &mut sched, &mut pending, &mut out, &mut clock_seq, n, t_s, node, keys).await?;
                    }
                    if connected {
                        reported_cut = false;
                    }
                    next_check = tokio::time::Instant::now() + HOLD_CONFIRM;
                }
                _ = tokio::time::sleep(opts.warn_every.saturating_sub(last_warn.elapsed())) => {
                    last_warn = Instant::now();
                    let names: Vec<String> = pending.iter().map(|a| a.key()).collect();
                    eprintln!("driftfleet: step {n} at t = {t_s:.1} s is waiting for {names:?}; ordering it again");
                    // An order lost on the way (a router restarting) costs a wait, not the run.
                    put_order(current.clone()).await?;
                }
            }
        }
        n += 1;
    }
    put_order(ClockMsg::Finish).await?;
    out.steps = n;
    out.bad = bad;
    Ok(out)
}

/// Takes a lost agent out of a lockstep run and tells the environment (whose own loss ends
/// the run).
#[allow(clippy::too_many_arguments)]
async fn remove_lost(
    a: AgentId,
    sched: &mut Scheduler,
    pending: &mut BTreeSet<AgentId>,
    out: &mut ClockOutcome,
    clock_seq: &mut u64,
    n: u64,
    t_s: f64,
    node: &Node,
    keys: &KeySpace,
) -> Result<(), RuntimeError> {
    if a == AgentId::Env {
        return Err(RuntimeError::EnvLost { t_s });
    }
    eprintln!("driftfleet: {a} is gone at t = {t_s:.1} s; the run goes on without it");
    sched.remove(a);
    pending.remove(&a);
    out.lost.push(a);
    *clock_seq += 1;
    sched.report(AgentId::Clock, &[(AgentId::Env, t_s)], None, false);
    put_notice(node, keys, *clock_seq, n, t_s, Body::AgentLost { agent: a }).await
}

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
    /// A full mesh of peers on free loopback ports, each dialling those opened before it:
    /// every message one hop.
    #[default]
    Mesh,
    /// A router listening on this endpoint and every agent a client of it: two hops a
    /// message, but peers outside the process (a real drifter, a recorder) can join.
    Router(String),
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
    let agents = build_agents(truth, cfg, stopwatch)?;
    let ids: Vec<AgentId> = agents.iter().map(|a| a.id()).collect();
    let free_endpoint = || -> Result<String, RuntimeError> {
        Ok(format!(
            "tcp/127.0.0.1:{}",
            free_port().map_err(|e| RuntimeError::Task(e.to_string()))?
        ))
    };
    let mut router = None;
    let mut nodes = Vec::new();
    // The recorder's session comes first, so that every agent's session knows its
    // subscription before time starts.
    let extra = usize::from(opts.record.is_some());
    match topology {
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
    }
    let recording = match &opts.record {
        Some(to) => Some(record::Recording::start(nodes.remove(0), &keys, to).await?),
        None => None,
    };
    let clock_node = nodes.pop().expect("one node per agent and the clock");
    let mut tasks = Vec::new();
    for (agent, node) in agents.into_iter().zip(nodes) {
        let keys = keys.clone();
        let real = real_drifter_frame(cfg, agent.id());
        tasks.push(tokio::spawn(async move {
            let r = run_agent(&node, &keys, agent, digest, real).await;
            node.close().await;
            r
        }));
    }
    let clock = run_clock(&clock_node, &keys, &ids, digest, opts).await;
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
    if let Some(r) = router {
        r.close().await;
    }
    let clock = clock?;
    let recorded = recorded.transpose()?;
    if let Some(e) = first_err {
        return Err(e);
    }
    let mut stats = BusStats::default();
    let mut bad = vec![clock.bad];
    let mut result = None;
    for mut o in outcomes {
        stats.add(&o.stats);
        bad.push(o.bad);
        if o.host.id() == AgentId::Env {
            result = sim::take_result(o.host.agent_mut());
        }
    }
    let result = result.ok_or_else(|| RuntimeError::Task("the environment ended without results".into()))??;
    Ok(InProcessOutcome {
        result,
        stats,
        bad,
        steps: clock.steps,
        recorded,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device() -> Device {
        let frame = GeoFrame::new(60.4, 5.3, 0.0).unwrap();
        Device {
            id: 7,
            frame,
            gate: FixGate::new(frame),
            seq: 0,
            peer: "drifter/7's device".into(),
            early: Vec::new(),
        }
    }

    fn fix(unix_s: f64) -> Incoming {
        Incoming {
            key: "driftfleet/v1/r/drifter/7/fix".into(),
            format: Format::Json,
            payload: format!(r#"{{"time": {unix_s}, "lat": 60.401, "lon": 5.301}}"#).into_bytes(),
        }
    }

    #[test]
    fn a_fix_before_the_realtime_start_is_held_and_placed_when_it_came() {
        let mut d = device();
        let mut bad = BadMessages::new("drifter/7");
        let now = unix_now_s();
        let epoch = RunEpoch {
            epoch_unix_s: (now - 5.0).floor(),
            speed: 1.0,
        };
        assert!(d.take(&fix(now), DeviceClock::NotYet, &mut bad).is_none());
        let placed = d.started(epoch, &mut bad);
        assert_eq!(placed.len(), 1);
        let Body::Fix(f) = &placed[0].body else {
            panic!("{:?}", placed[0].body)
        };
        // Placed at its own time, delivered at the mission time it came (not when the
        // start came).
        assert_eq!(f.t_s, epoch.mission_s(now));
        assert!(
            (placed[0].deliver_s - epoch.elapsed_s(now)).abs() < 0.5,
            "{:?}",
            placed[0]
        );
        assert_eq!(bad.total(), 0);
        // Once started, fixes go straight through.
        assert!(
            d.take(&fix(now + 1.0), DeviceClock::Realtime(epoch), &mut bad)
                .is_some()
        );
    }

    #[test]
    fn fixes_in_a_lockstep_run_are_refused_as_not_realtime() {
        let mut d = device();
        let mut bad = BadMessages::new("drifter/7");
        let now = unix_now_s();
        assert!(d.take(&fix(now), DeviceClock::NotYet, &mut bad).is_none());
        d.not_realtime(&mut bad);
        assert!(d.take(&fix(now + 1.0), DeviceClock::Lockstep, &mut bad).is_none());
        assert_eq!(
            bad.counts
                .get(&("drifter/7's device".to_string(), "not-realtime".to_string())),
            Some(&2)
        );
        assert!(
            d.started(
                RunEpoch {
                    epoch_unix_s: now,
                    speed: 1.0
                },
                &mut bad
            )
            .is_empty()
        );
    }
}
