//! One agent on one session: what it takes from its [`Endpoint`] (the clock's orders,
//! other agents' envelopes, in order), when it steps its [`Host`], and what it sends.
//! Under the lockstep clock it steps when ordered, once it has the messages the order
//! counts; under the realtime clock when what it holds falls due.
//!
//! Its state is a function of what it took: with a journal ([`crate::journal`]) a process
//! started again reads back what the old one took, hands it to the same [`Core`] in the
//! same order, and so stands where the old one stood, having regenerated (and queued
//! again, for peers that take each frame once) everything it had sent.

use std::path::PathBuf;
use std::time::Duration;

use driftfleet_bus::{Blob, Node};
use driftfleet_mission::agent::{Agent, Host, HostSaved, HostSaving, Phase, Round, Step};
use driftfleet_mission::external::{FixGate, RunEpoch};
use driftfleet_mission::msg::{Body, Envelope};
use driftfleet_ocean::GeoFrame;
use driftfleet_wire::AgentId;
use driftfleet_wire::KeySpace;
use serde::{Deserialize, Serialize};

use crate::device::{Device, DeviceClock, DeviceState};
use crate::endpoint::{Endpoint, Event};
use crate::journal::{Journal, Record, Resume};
use crate::protocol::{ClockMsg, Payload, Report};
use crate::reliable::LinkState;
use crate::timers::{LOST_AFTER, REALTIME_QUIET, instant_at_unix_s};
use crate::{BadMessages, BusStats, RuntimeError, unix_now_s};

/// What an agent task ends with.
pub struct AgentOutcome {
    pub bad: BadMessages,
    pub stats: BusStats,
}

/// How one agent is run, beyond the agent itself.
#[derive(Debug, Clone)]
pub struct AgentOptions {
    /// A real drifter's frame ([`crate::real_drifter_frame`]): its agent then also takes
    /// its device's fixes from `…/drifter/{id}/fix` and publishes its deploy order on
    /// `…/drifter/{id}/deploy`.
    pub real: Option<GeoFrame>,
    /// Where the agent keeps its journal; a process started again with the same folder
    /// takes the run up where the old one was. None: no journal (a process that starts
    /// again starts from nothing).
    pub state_dir: Option<PathBuf>,
    /// How long the clock's token may be gone before the agent gives the run up.
    pub lost_after: Duration,
    /// With a journal: a checkpoint every this many records (0: never), so the journal,
    /// and what a process started again replays, stays within it.
    pub checkpoint_every: u64,
    /// The largest frame the agent takes ([`crate::limits::max_frame_bytes`] of the
    /// mission; unbounded by default).
    pub max_frame_bytes: usize,
}

/// Records between checkpoints by default: a few seconds of a busy agent's steps, a
/// checkpoint of the planner costs one write of its state (its samples, not its GP's
/// factors: see `driftfleet_estimate::Gp`'s serialisation).
pub const CHECKPOINT_EVERY: u64 = 4096;

impl Default for AgentOptions {
    fn default() -> Self {
        Self {
            real: None,
            state_dir: None,
            lost_after: LOST_AFTER,
            checkpoint_every: CHECKPOINT_EVERY,
            max_frame_bytes: usize::MAX,
        }
    }
}

#[derive(Clone, Copy, Serialize, Deserialize)]
enum Clocked {
    NotYet,
    Lockstep,
    Realtime(RunEpoch),
}

/// The agent's side of the protocol, free of I/O but for what it queues on the endpoint:
/// the same calls drive it live and from a journal.
struct Core {
    host: Host,
    me: AgentId,
    digest: u64,
    device: Option<Device>,
    /// Deploy orders to publish (a real drifter's agent), with when they fall.
    deploys: Vec<(f64, driftfleet_mission::msg::Xy)>,
    p: Progress,
}

/// Where the agent is in the protocol: what a checkpoint keeps beside the host.
#[derive(Clone, Serialize, Deserialize)]
struct Progress {
    instance: Option<u64>,
    clocked: Clocked,
    /// A lockstep order that waits for its messages: (step number, step, count).
    order: Option<(u64, Step, u64)>,
    /// The highest lockstep step ordered.
    highest: Option<u64>,
    /// A realtime step asked to settle (the settle is taken [`REALTIME_QUIET`] later).
    settle_wanted: bool,
    finished: bool,
    /// Realtime: it has done its part and said so; it leaves once everything it sent
    /// has arrived.
    leaving: bool,
    envelopes: u64,
}

/// A checkpoint as written: the host, the protocol's progress and the links, borrowed.
#[derive(Serialize)]
struct Saving<'a> {
    progress: &'a Progress,
    host: HostSaving<'a>,
    links: Vec<(AgentId, LinkState<Blob>)>,
    device: Option<DeviceState>,
}

/// A checkpoint read back.
#[derive(Deserialize)]
struct Loaded {
    progress: Progress,
    host: HostSaved,
    links: Vec<(AgentId, LinkState<Blob>)>,
    device: Option<DeviceState>,
}

impl Core {
    fn send_all(&mut self, ep: &mut Endpoint<'_>, sent: Vec<Envelope>) -> Result<(), RuntimeError> {
        self.p.envelopes += sent.len() as u64;
        for (to, batch) in by_addressee(sent) {
            ep.send(to, &Payload::Envelopes(batch))?;
        }
        Ok(())
    }

    fn take(
        &mut self,
        ep: &mut Endpoint<'_>,
        from: AgentId,
        payload: Payload,
        observe: &mut (dyn FnMut(&Envelope) + Send),
    ) -> Result<(), RuntimeError> {
        match payload {
            Payload::Envelopes(batch) => {
                for e in batch {
                    if e.to != self.me || e.from != from {
                        ep.bad.note_other(
                            &from.key(),
                            "misaddressed",
                            &format!("an envelope from {} to {}", e.from, e.to),
                        );
                        continue;
                    }
                    if !(e.deliver_s.is_finite() && e.sent_s.is_finite()) {
                        ep.bad.note_other(
                            &from.key(),
                            "bad-time",
                            &format!("sent {} deliver {}", e.sent_s, e.deliver_s),
                        );
                        continue;
                    }
                    observe(&e);
                    if let (Body::Deploy { at }, Some(_)) = (&e.body, &self.device) {
                        self.deploys.push((e.deliver_s, *at));
                    }
                    self.host.deliver(e);
                }
            }
            Payload::Clock(msg) if from == AgentId::Driver => self.order(ep, msg)?,
            Payload::Clock(_) | Payload::Report(_) => {
                ep.bad
                    .note_other(&from.key(), "misaddressed", "a clock message from an agent");
            }
        }
        Ok(())
    }

    fn check(&mut self, ep: &mut Endpoint<'_>, digest: u64, instance: u64) -> Result<(), RuntimeError> {
        if digest != self.digest {
            let reason = format!("settings digest {:016x}, the clock's {digest:016x}", self.digest);
            ep.send(AgentId::Driver, &Payload::Report(Report::Refused { reason }))?;
            return Err(RuntimeError::Settings {
                agent: self.me.key(),
                theirs: self.digest,
                ours: digest,
            });
        }
        match self.p.instance {
            None => self.p.instance = Some(instance),
            Some(i) if i != instance => {
                return Err(RuntimeError::Task(format!(
                    "{}: the clock is another than the one this agent's journal was written under (instance {i:016x}, now {instance:016x}); the clock's process cannot be started again mid-run",
                    self.me
                )));
            }
            Some(_) => {}
        }
        Ok(())
    }

    fn order(&mut self, ep: &mut Endpoint<'_>, msg: ClockMsg) -> Result<(), RuntimeError> {
        match msg {
            ClockMsg::Step {
                n,
                digest,
                instance,
                step,
            } => {
                self.check(ep, digest, instance)?;
                if matches!(self.p.clocked, Clocked::NotYet)
                    && let Some(d) = self.device.as_mut()
                {
                    d.not_realtime(&mut ep.bad);
                }
                self.p.clocked = Clocked::Lockstep;
                if self.p.highest.is_some_and(|h| n <= h) {
                    return Ok(());
                }
                self.p.highest = Some(n);
                if let Some(&(_, expected)) = step.agents.iter().find(|(a, _)| *a == self.me) {
                    self.p.order = Some((n, step, expected));
                }
            }
            ClockMsg::Start {
                digest,
                instance,
                epoch_unix_s,
                speed,
            } => {
                self.check(ep, digest, instance)?;
                let epoch = RunEpoch { epoch_unix_s, speed };
                self.p.clocked = Clocked::Realtime(epoch);
                // Fixes held until now are placed (and written down) as they are taken.
                let held = match self.device.as_mut() {
                    Some(d) => d.started(epoch, &mut ep.bad),
                    None => Vec::new(),
                };
                for e in held {
                    ep.note(&Record::External(e.clone()))?;
                    self.host.deliver(e);
                }
                let r = self.host.step(0.0, Phase::Start, Round::Realtime);
                self.p.settle_wanted |= r.settle;
                self.send_all(ep, r.sent)?;
            }
            ClockMsg::Finish => self.p.finished = true,
        }
        Ok(())
    }

    /// Takes the lockstep step ordered, once its messages are in.
    fn try_step(&mut self, ep: &mut Endpoint<'_>) -> Result<bool, RuntimeError> {
        let Some((n, step, expected)) = &self.p.order else {
            return Ok(false);
        };
        if self.host.received_before(*n) < *expected {
            return Ok(false);
        }
        let (n, t_s, phase) = (*n, step.t_s, step.phase);
        self.p.order = None;
        let r = self.host.step(t_s, phase, Round::Lockstep(n));
        let report = Report::Stepped {
            n,
            deliveries: r.deliveries(),
            next_wake: r.next_wake,
            settle: r.settle,
        };
        self.send_all(ep, r.sent)?;
        ep.send(AgentId::Driver, &Payload::Report(report))?;
        Ok(true)
    }

    /// A realtime step on the agent's own deadline (written down before it is taken).
    fn local_step(&mut self, ep: &mut Endpoint<'_>, t_s: f64, phase: Phase) -> Result<(), RuntimeError> {
        ep.note(&Record::Local { t_s, phase })?;
        let r = self.host.step(t_s, phase, Round::Realtime);
        if phase == Phase::Settle {
            self.p.settle_wanted = false;
        }
        self.p.settle_wanted |= r.settle;
        self.send_all(ep, r.sent)
    }

    /// Keeps the agent's state, its progress, its links and a real drifter's device as
    /// its checkpoint; the journal starts afresh after it. Taken between loop turns, when
    /// every record written has been handled and every deploy order published.
    fn checkpoint(&mut self, ep: &mut Endpoint<'_>) -> Result<(), RuntimeError> {
        debug_assert!(
            self.deploys.is_empty(),
            "deploy orders are published before a checkpoint"
        );
        let state = Blob::encode(&Saving {
            progress: &self.p,
            host: self.host.save(),
            links: ep.save_links(),
            device: self.device.as_ref().map(Device::save),
        })?;
        ep.checkpoint(state)
    }

    /// Takes the run up from a checkpoint (before its journal's records).
    fn load(&mut self, ep: &mut Endpoint<'_>, state: &Blob) -> Result<(), RuntimeError> {
        let loaded: Loaded = state.decode()?;
        self.host
            .load(loaded.host)
            .map_err(|e| RuntimeError::Task(e.to_string()))?;
        self.p = loaded.progress;
        ep.restore_links(loaded.links);
        if let (Some(d), Some(s)) = (self.device.as_mut(), loaded.device) {
            d.load(s);
        }
        Ok(())
    }

    fn replay(
        &mut self,
        ep: &mut Endpoint<'_>,
        records: Vec<Record>,
        from_checkpoint: bool,
        observe: &mut (dyn FnMut(&Envelope) + Send),
    ) -> Result<(), RuntimeError> {
        ep.set_replaying(true);
        let n = records.len();
        for r in records {
            match r {
                Record::Taken { from, seq, payload } => {
                    let p = ep.replay_taken(from, seq, &payload)?;
                    self.take(ep, from, p, observe)?;
                    while self.try_step(ep)? {}
                }
                Record::External(e) => {
                    if let Some(d) = self.device.as_mut() {
                        d.replayed(&e);
                    }
                    self.host.deliver(e)
                }
                Record::Local { t_s, phase } => self.local_step(ep, t_s, phase)?,
                Record::Opened { .. } => {}
            }
        }
        self.deploys.clear();
        ep.set_replaying(false);
        if n > 0 || from_checkpoint {
            let at = match self.p.highest {
                Some(step) => format!("lockstep step {step}"),
                None => "where it was".to_string(),
            };
            let checkpoint = if from_checkpoint { "its checkpoint and " } else { "" };
            eprintln!(
                "driftfleet: {} read back {checkpoint}{n} records of its journal; it takes the run up at {at}",
                self.me
            );
        }
        Ok(())
    }
}

/// Runs one agent on `node` until the clock says the run is over (lockstep) or the agent
/// has done its part (realtime).
pub async fn run_agent(
    node: &Node,
    keys: &KeySpace,
    agent: Box<dyn Agent>,
    digest: u64,
    opts: &AgentOptions,
) -> Result<AgentOutcome, RuntimeError> {
    run_agent_observed(node, keys, agent, digest, opts, &mut |_| {}).await
}

/// Waits on a channel that may not exist (then never).
async fn recv_or_never<T>(rx: &mut Option<tokio::sync::mpsc::UnboundedReceiver<T>>) -> Option<T> {
    match rx {
        Some(rx) => rx.recv().await,
        None => std::future::pending().await,
    }
}

/// [`run_agent`], showing `observe` every envelope the agent accepts (a process's log).
pub async fn run_agent_observed(
    node: &Node,
    keys: &KeySpace,
    agent: Box<dyn Agent>,
    digest: u64,
    opts: &AgentOptions,
    observe: &mut (dyn FnMut(&Envelope) + Send),
) -> Result<AgentOutcome, RuntimeError> {
    let me = agent.id();
    let name = me.key();
    let (journal, resume) = match &opts.state_dir {
        Some(dir) => {
            let (j, r) = Journal::open(dir, me, keys.run(), digest)?;
            (Some(j), r)
        }
        None => (None, Resume::default()),
    };
    let (device, mut fixes, mut device_presence) = match (me, opts.real) {
        (AgentId::Drifter(id), Some(frame)) => (
            Some(Device::new(id, frame, FixGate::new(frame), format!("{name}'s device"))),
            Some(node.subscribe(&keys.fix(id), crate::limits::FIX_MAX_BYTES).await?),
            Some(node.presence(&keys.peer(id)).await?),
        ),
        _ => (None, None, None),
    };
    let mut ep = Endpoint::open(node, keys, me, journal, opts.max_frame_bytes).await?;
    let mut core = Core {
        host: Host::new(agent),
        me,
        digest,
        device,
        deploys: Vec::new(),
        p: Progress {
            instance: None,
            clocked: Clocked::NotYet,
            order: None,
            highest: None,
            settle_wanted: false,
            finished: false,
            leaving: false,
            envelopes: 0,
        },
    };
    let from_checkpoint = resume.state.is_some();
    if let Some(state) = resume.state {
        core.load(&mut ep, &state)?;
    }
    core.replay(&mut ep, resume.records, from_checkpoint, observe)?;
    // When the clock's token went: it counts as lost LOST_AFTER later.
    let mut clock_gone: Option<tokio::time::Instant> = None;
    let mut settle_at: Option<tokio::time::Instant> = core
        .p
        .settle_wanted
        .then(|| tokio::time::Instant::now() + REALTIME_QUIET);
    loop {
        while core.try_step(&mut ep)? {}
        if let Some(d) = &core.device {
            let epoch = match core.p.clocked {
                Clocked::Realtime(epoch) => Some(epoch),
                _ => None,
            };
            for (t_s, at) in std::mem::take(&mut core.deploys) {
                d.publish_order(node, keys, t_s, at, epoch).await?;
            }
        }
        if ep.checkpoint_due(opts.checkpoint_every) {
            core.checkpoint(&mut ep)?;
        }
        if core.p.finished {
            // The clock waits for this acknowledgement (or for the token to go).
            ep.ack_now(AgentId::Driver);
            ep.pump().await?;
            break;
        }
        if let Clocked::Realtime(_) = core.p.clocked
            && !core.p.leaving
            && core.host.agent_mut().finished()
        {
            core.p.leaving = true;
            ep.send(AgentId::Driver, &Payload::Report(Report::Finished))?;
        }
        // It leaves once every peer has what it sent (its report to the clock may still be
        // crossing a slow link) and the clock its Finished.
        if core.p.leaving && ep.all_acked() {
            break;
        }
        ep.pump().await?;
        if core.p.settle_wanted && settle_at.is_none() {
            settle_at = Some(tokio::time::Instant::now() + REALTIME_QUIET);
        }
        // Realtime: the next thing due (mission time), as a wall-clock deadline.
        let due_s = match core.p.clocked {
            Clocked::Realtime(_) if !core.p.leaving => [core.host.next_delivery(), core.host.next_wake()]
                .into_iter()
                .flatten()
                .reduce(f64::min),
            _ => None,
        };
        let deadline = match core.p.clocked {
            Clocked::Realtime(epoch) => due_s.map(|next| instant_at_unix_s(epoch.unix_s(next))),
            _ => None,
        };
        let deadline = match (deadline, settle_at) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        tokio::select! {
            raw = ep.wait() => {
                for ev in ep.handle(raw?)? {
                    match ev {
                        Event::Payload { from, payload } => core.take(&mut ep, from, payload, observe)?,
                        Event::Up(AgentId::Driver) => clock_gone = None,
                        Event::Gone(AgentId::Driver) => {
                            clock_gone.get_or_insert_with(|| tokio::time::Instant::now() + opts.lost_after);
                        }
                        Event::Up(_) | Event::Gone(_) => {}
                    }
                }
            }
            m = recv_or_never(&mut fixes) => {
                let m = m.ok_or_else(|| RuntimeError::Closed(name.clone()))?;
                let clock = match (core.p.clocked, core.p.highest) {
                    (Clocked::Realtime(epoch), _) => DeviceClock::Realtime(epoch),
                    (_, Some(_)) | (Clocked::Lockstep, _) => DeviceClock::Lockstep,
                    (Clocked::NotYet, None) => DeviceClock::NotYet,
                };
                if let Some(e) = core.device.as_mut().and_then(|d| d.take(&m, clock, &mut ep.bad)) {
                    ep.note(&Record::External(e.clone()))?;
                    observe(&e);
                    core.host.deliver(e);
                }
            }
            p = recv_or_never(&mut device_presence) => {
                let p = p.ok_or_else(|| RuntimeError::Closed(name.clone()))?;
                eprintln!("driftfleet: {name}'s device {}", if p.alive { "is up" } else { "has gone" });
            }
            _ = async { tokio::time::sleep_until(clock_gone.unwrap_or_else(tokio::time::Instant::now)).await }, if clock_gone.is_some() => {
                return Err(RuntimeError::ClockLost);
            }
            _ = async { tokio::time::sleep_until(deadline.unwrap_or_else(tokio::time::Instant::now)).await }, if deadline.is_some() => {
                let Clocked::Realtime(epoch) = core.p.clocked else { continue };
                let t_s = epoch.elapsed_s(unix_now_s());
                // How far behind wall × speed the run's steps fall (a flood's cost).
                if let Some(due_s) = due_s.filter(|&d| d <= t_s) {
                    ep.stats.late(t_s - due_s);
                }
                core.local_step(&mut ep, t_s, Phase::Round)?;
                if settle_at.is_some_and(|at| at <= tokio::time::Instant::now()) {
                    settle_at = None;
                    core.local_step(&mut ep, t_s, Phase::Settle)?;
                }
            }
        }
    }
    let (bad, mut stats) = ep.into_parts();
    stats.envelopes = core.p.envelopes;
    Ok(AgentOutcome { bad, stats })
}

/// Envelopes grouped by addressee, in order: one frame each.
fn by_addressee(envelopes: impl IntoIterator<Item = Envelope>) -> std::collections::BTreeMap<AgentId, Vec<Envelope>> {
    let mut by_to: std::collections::BTreeMap<AgentId, Vec<Envelope>> = std::collections::BTreeMap::new();
    for e in envelopes {
        by_to.entry(e.to).or_default().push(e);
    }
    by_to
}
