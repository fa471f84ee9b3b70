//! The agent contract every driver runs, and the two pieces of driving that both drivers
//! share so that they cannot disagree: the [`Host`] that owns one agent's inbox and
//! sequence numbers, and the lockstep [`Scheduler`] that decides which agents act at which
//! instant.
//!
//! An agent is a deterministic state machine: it handles the messages delivered to it at
//! an instant, wakes at a time it asked for, and settles when an instant has no more
//! messages in flight. It does no I/O, reads no clock and knows no transport: what it sends
//! goes into an [`Outbox`], which the host stamps.
//!
//! At one instant t the scheduler runs rounds: in each, every agent with messages due at t
//! or a wake-up due is stepped; the host hands it the due messages sorted by (sender,
//! sequence number), then wakes it. Messages sent for delivery at t start another round.
//! When no round has work, the agents that asked to settle are stepped once more; what
//! they send at t starts rounds again. Agents see nothing of one another within a round,
//! so the order in which a driver steps them, and the order in which a transport delivers
//! their messages, do not matter: the in-memory driver and the Zenoh runtime give the same
//! results.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use crate::msg::{Body, Envelope};
use driftfleet_wire::AgentId;

/// What an agent sends at one step.
#[derive(Debug, Default)]
pub struct Outbox {
    sent: Vec<(AgentId, Body, Option<f64>)>,
    settle: bool,
}

impl Outbox {
    /// Sends `body` to `to`, delivered at once (physics, instrumentation, and the radio's
    /// hop to the medium).
    pub fn send(&mut self, to: AgentId, body: Body) {
        self.sent.push((to, body, None));
    }

    /// Sends `body` to `to` for delivery at `deliver_s` (the medium's forwarding).
    pub fn send_at(&mut self, to: AgentId, body: Body, deliver_s: f64) {
        self.sent.push((to, body, Some(deliver_s)));
    }

    /// Asks to be settled at the end of the current instant.
    pub fn settle(&mut self) {
        self.settle = true;
    }
}

/// A deterministic agent.
pub trait Agent: Send {
    fn id(&self) -> AgentId;

    /// Called once at t = 0, before anything else.
    fn start(&mut self, _out: &mut Outbox) {}

    /// Called once, instead of `start`, on an agent whose process started again at `t_s`
    /// after its first one was lost: it has none of its old state and gets it back from
    /// the others. Only the planner can rejoin a run (the others' state lives in bodies
    /// the environment has stopped).
    fn rejoin(&mut self, _t_s: f64, out: &mut Outbox) {
        self.start(out)
    }

    /// One message delivered at `t_s`.
    fn handle(&mut self, t_s: f64, msg: &Envelope, out: &mut Outbox);

    /// The wake-up it asked for, at `t_s`.
    fn wake(&mut self, _t_s: f64, _out: &mut Outbox) {}

    /// The instant `t_s` has no more messages in flight (only when it asked).
    fn settle(&mut self, _t_s: f64, _out: &mut Outbox) {}

    /// Its pending wake-up, if any (the agent keeps it; `wake` moves it on).
    fn next_wake(&self) -> Option<f64>;

    /// It has done its part of the run (the realtime driver, which has no scheduler to
    /// say the run is over, stops it then).
    fn finished(&self) -> bool;

    /// Its state, for a checkpoint (every field beyond its settings: an agent built from
    /// the same settings that loads it stands where this one stands).
    fn save(&self) -> Saving<'_>;

    /// Takes up what [`Agent::save`] gave, on an agent fresh from the same settings.
    fn load(&mut self, saved: Saved) -> Result<(), crate::MissionError>;
}

/// An agent's state as it saves it (borrowed: a checkpoint copies nothing but bytes).
/// The same shape as [`Saved`], which reads it back.
#[derive(Serialize)]
pub enum Saving<'a> {
    Planner {
        state: &'a crate::planner::PlannerState,
        /// The strategy's own state for each vehicle, by index (JSON: a strategy keeps
        /// what it likes).
        surveys: Vec<String>,
    },
    Asv(&'a crate::asv::AsvState),
    Drifter(&'a crate::drifter::DrifterState),
    Env(&'a crate::env::EnvState),
}

/// A saved agent's state, read back.
#[derive(Deserialize)]
pub enum Saved {
    Planner {
        state: Box<crate::planner::PlannerState>,
        surveys: Vec<String>,
    },
    Asv(Box<crate::asv::AsvState>),
    Drifter(Box<crate::drifter::DrifterState>),
    Env(Box<crate::env::EnvState>),
}

impl Saved {
    /// Which kind of agent saved it (for an error that says what was found).
    pub fn kind(&self) -> &'static str {
        match self {
            Saved::Planner { .. } => "planner",
            Saved::Asv(_) => "asv",
            Saved::Drifter(_) => "drifter",
            Saved::Env(_) => "env",
        }
    }

    /// The error for a state saved by another kind of agent than `me`.
    pub fn mismatch(&self, me: AgentId) -> crate::MissionError {
        crate::MissionError::Load {
            agent: me.key(),
            reason: format!("the state was saved by a {} agent", self.kind()),
        }
    }
}

/// A [`Host`]'s state: its agent's, and the inbox and numbering around it.
#[derive(Serialize)]
pub struct HostSaving<'a> {
    agent: Saving<'a>,
    inbox: Vec<&'a Envelope>,
    seq: u64,
    received: u64,
    seen: Vec<(AgentId, u64, u64)>,
}

/// A [`Host`]'s state, read back.
#[derive(Deserialize)]
pub struct HostSaved {
    agent: Saved,
    inbox: Vec<Envelope>,
    seq: u64,
    received: u64,
    seen: Vec<(AgentId, u64, u64)>,
}

/// Which step an agent takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum Phase {
    /// t = 0, every agent, once.
    Start,
    /// Handle the messages due, then wake if due.
    Round,
    /// The instant is quiet.
    Settle,
    /// The agent's process started again mid-run: once, instead of `Start`.
    Rejoin,
}

/// A simulated time as a totally ordered key (times are finite and ≥ 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Time(pub f64);

impl Eq for Time {}

impl PartialOrd for Time {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Time {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// What a step produced: the messages to route, and what the scheduler must know.
#[derive(Debug)]
pub struct StepReport {
    pub sent: Vec<Envelope>,
    pub next_wake: Option<f64>,
    pub settle: bool,
}

impl StepReport {
    /// Where and when each message goes: all the scheduler needs of them.
    pub fn deliveries(&self) -> Vec<(AgentId, f64)> {
        self.sent.iter().map(|e| (e.to, e.deliver_s)).collect()
    }
}

/// One agent, its inbox and its sequence numbers: the part of driving an agent that must
/// be the same in every driver.
pub struct Host {
    agent: Box<dyn Agent>,
    inbox: BTreeMap<(Time, AgentId, u64), Envelope>,
    seq: u64,
    received: u64,
    /// Every envelope accepted, by sender, sequence number and send time (a sender's
    /// process started again numbers from 1 again, later): a transport that sends one
    /// again after an outage delivers it once.
    seen: std::collections::HashSet<(AgentId, u64, u64)>,
}

impl Host {
    pub fn new(agent: Box<dyn Agent>) -> Self {
        Self {
            agent,
            inbox: BTreeMap::new(),
            seq: 0,
            received: 0,
            seen: std::collections::HashSet::new(),
        }
    }

    pub fn id(&self) -> AgentId {
        self.agent.id()
    }

    /// Its state for a checkpoint.
    pub fn save(&self) -> HostSaving<'_> {
        let mut seen: Vec<_> = self.seen.iter().copied().collect();
        // A set's order is not the run's: sorted, the same state saves the same bytes.
        seen.sort_unstable();
        HostSaving {
            agent: self.agent.save(),
            inbox: self.inbox.values().collect(),
            seq: self.seq,
            received: self.received,
            seen,
        }
    }

    /// Takes up a state [`Host::save`] gave, on a host fresh from the same settings.
    pub fn load(&mut self, saved: HostSaved) -> Result<(), crate::MissionError> {
        self.agent.load(saved.agent)?;
        self.inbox = saved
            .inbox
            .into_iter()
            .map(|e| ((Time(e.deliver_s), e.from, e.seq), e))
            .collect();
        self.seq = saved.seq;
        self.received = saved.received;
        self.seen = saved.seen.into_iter().collect();
        Ok(())
    }

    pub fn agent_mut(&mut self) -> &mut dyn Agent {
        self.agent.as_mut()
    }

    /// Accepts a message addressed to this agent (it is handled when due); one it has
    /// accepted before is dropped.
    pub fn deliver(&mut self, e: Envelope) {
        if !self.seen.insert((e.from, e.seq, e.sent_s.to_bits())) {
            return;
        }
        self.received += 1;
        self.inbox.insert((Time(e.deliver_s), e.from, e.seq), e);
    }

    /// Messages accepted so far.
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Messages accepted so far that were sent before step `n`: what a transport's
    /// lockstep barrier for step n counts against the scheduler's expectation. An agent
    /// stepped alongside may send in step n, and its message may arrive before one of step
    /// n − 1 still on its way; counted, it would stand in for that one, and the step would
    /// be taken without it. (Messages of step n or later are all still in the inbox: a
    /// lockstep step handles only those of earlier steps.)
    pub fn received_before(&self, n: u64) -> u64 {
        self.received - self.inbox.values().filter(|e| e.step >= n).count() as u64
    }

    /// The earliest delivery time in the inbox (the realtime driver sleeps until it).
    pub fn next_delivery(&self) -> Option<f64> {
        self.inbox.keys().next().map(|k| k.0.0)
    }

    pub fn next_wake(&self) -> Option<f64> {
        self.agent.next_wake()
    }

    /// Runs one step at `t_s`: under lockstep the scheduler's step `n`, which handles only
    /// messages sent in earlier steps; under realtime every due message.
    pub fn step(&mut self, t_s: f64, phase: Phase, round: Round) -> StepReport {
        let (stamp, before) = match round {
            Round::Lockstep(n) => (n, n),
            // What a realtime agent sends is stamped step 0, and it takes everything due.
            Round::Realtime => (0, u64::MAX),
        };
        let mut out = Outbox::default();
        match phase {
            Phase::Start => self.agent.start(&mut out),
            Phase::Round => {
                // Due messages, earliest first, then by (sender, sequence number).
                let due: Vec<_> = self
                    .inbox
                    .iter()
                    .take_while(|(k, _)| k.0.0 <= t_s)
                    .filter(|(_, e)| e.step < before)
                    .map(|(k, _)| *k)
                    .collect();
                for k in due {
                    if let Some(e) = self.inbox.remove(&k) {
                        self.agent.handle(t_s, &e, &mut out);
                    }
                }
                if self.agent.next_wake().is_some_and(|w| w <= t_s) {
                    self.agent.wake(t_s, &mut out);
                }
            }
            Phase::Settle => self.agent.settle(t_s, &mut out),
            Phase::Rejoin => self.agent.rejoin(t_s, &mut out),
        }
        let from = self.agent.id();
        let sent = out
            .sent
            .drain(..)
            .map(|(to, body, at)| {
                self.seq += 1;
                Envelope {
                    from,
                    to,
                    seq: self.seq,
                    step: stamp,
                    sent_s: t_s,
                    // Nothing is delivered in the past.
                    deliver_s: at.map_or(t_s, |d| d.max(t_s)),
                    body,
                }
            })
            .collect();
        StepReport {
            sent,
            next_wake: self.agent.next_wake(),
            settle: out.settle,
        }
    }
}

/// Which kind of step a host takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Round {
    /// The lockstep scheduler's step number.
    Lockstep(u64),
    /// The realtime driver's, which has no step numbers.
    Realtime,
}

/// One step the scheduler orders: at `t_s`, this phase, for these agents, each after it
/// has received the given number of messages in all.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Step {
    pub t_s: f64,
    pub phase: Phase,
    pub agents: Vec<(AgentId, u64)>,
}

/// The conservative discrete-event barrier: knows, from each step's report, every
/// message in flight (destination and delivery time, not content), every wake-up and
/// every settle request, and so which agents act next and when. Idle time is skipped.
#[derive(Debug, Clone)]
pub struct Scheduler {
    t_s: f64,
    agents: BTreeSet<AgentId>,
    started: bool,
    /// Messages sent to each agent so far.
    sent_to: BTreeMap<AgentId, u64>,
    /// Deliveries not yet due, by time and destination.
    future: BTreeMap<(Time, AgentId), u32>,
    wakes: BTreeMap<AgentId, f64>,
    settle: BTreeSet<AgentId>,
    /// Agents back in the run, to be stepped `Rejoin` before anything else.
    rejoining: BTreeSet<AgentId>,
}

impl Scheduler {
    pub fn new(agents: impl IntoIterator<Item = AgentId>) -> Self {
        Self {
            t_s: 0.0,
            agents: agents.into_iter().collect(),
            started: false,
            sent_to: BTreeMap::new(),
            future: BTreeMap::new(),
            wakes: BTreeMap::new(),
            settle: BTreeSet::new(),
            rejoining: BTreeSet::new(),
        }
    }

    pub fn t_s(&self) -> f64 {
        self.t_s
    }

    fn expect(&self, a: AgentId) -> (AgentId, u64) {
        (a, self.sent_to.get(&a).copied().unwrap_or(0))
    }

    /// The next step, or None when nothing is left to happen.
    pub fn next_step(&mut self) -> Option<Step> {
        if !self.started {
            self.started = true;
            return Some(Step {
                t_s: 0.0,
                phase: Phase::Start,
                agents: self.agents.iter().map(|&a| self.expect(a)).collect(),
            });
        }
        if !self.rejoining.is_empty() {
            let back = std::mem::take(&mut self.rejoining);
            return Some(Step {
                t_s: self.t_s,
                phase: Phase::Rejoin,
                agents: back.into_iter().map(|a| self.expect(a)).collect(),
            });
        }
        loop {
            let t = Time(self.t_s);
            let mut due: BTreeSet<AgentId> = BTreeSet::new();
            while let Some(entry) = self.future.first_entry() {
                if entry.key().0 > t {
                    break;
                }
                due.insert(entry.key().1);
                entry.remove();
            }
            due.extend(self.wakes.iter().filter(|(_, w)| **w <= self.t_s).map(|(a, _)| *a));
            due.retain(|a| self.agents.contains(a));
            if !due.is_empty() {
                return Some(Step {
                    t_s: self.t_s,
                    phase: Phase::Round,
                    agents: due.into_iter().map(|a| self.expect(a)).collect(),
                });
            }
            let settle: Vec<AgentId> = std::mem::take(&mut self.settle).into_iter().collect();
            if !settle.is_empty() {
                return Some(Step {
                    t_s: self.t_s,
                    phase: Phase::Settle,
                    agents: settle.into_iter().map(|a| self.expect(a)).collect(),
                });
            }
            let next_delivery = self.future.keys().next().map(|k| k.0.0);
            let next_wake = self.wakes.values().copied().reduce(f64::min);
            let next = match (next_delivery, next_wake) {
                (Some(a), Some(b)) => a.min(b),
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => return None,
            };
            self.t_s = next.max(self.t_s);
        }
    }

    /// What `agent`'s step produced.
    pub fn report(&mut self, agent: AgentId, deliveries: &[(AgentId, f64)], next_wake: Option<f64>, settle: bool) {
        for &(to, at) in deliveries {
            if !self.agents.contains(&to) {
                continue;
            }
            *self.sent_to.entry(to).or_default() += 1;
            *self.future.entry((Time(at.max(self.t_s)), to)).or_default() += 1;
        }
        if !self.agents.contains(&agent) {
            return;
        }
        match next_wake {
            Some(w) => {
                self.wakes.insert(agent, w.max(self.t_s));
            }
            None => {
                self.wakes.remove(&agent);
            }
        }
        if settle {
            self.settle.insert(agent);
        }
    }

    /// Takes an agent out of the run (its process died): nothing more is delivered to it
    /// or expected of it.
    pub fn remove(&mut self, agent: AgentId) {
        self.agents.remove(&agent);
        self.wakes.remove(&agent);
        self.settle.remove(&agent);
        self.future.retain(|k, _| k.1 != agent);
    }

    /// When the next step will be, if anything is left to happen (without taking it).
    pub fn next_event_s(&self) -> Option<f64> {
        if !self.started || !self.rejoining.is_empty() || !self.settle.is_empty() {
            return Some(self.t_s);
        }
        let next_delivery = self.future.keys().next().map(|k| k.0.0);
        let next_wake = self.wakes.values().copied().reduce(f64::min);
        [next_delivery, next_wake]
            .into_iter()
            .flatten()
            .reduce(f64::min)
            .map(|t| t.max(self.t_s))
    }

    /// Moves the current instant on to `t_s` when nothing happens before it (a driver's own
    /// event, such as a process starting again, falls in idle time).
    pub fn skip_to(&mut self, t_s: f64) {
        if self.next_event_s().is_none_or(|next| t_s <= next) {
            self.t_s = self.t_s.max(t_s);
        }
    }

    /// Puts an agent taken out back into the run (its process started again): a new
    /// process that has received nothing, stepped `Rejoin` at the current instant before
    /// anything else. Call it between steps: what was sent to it before is not counted.
    pub fn rejoin(&mut self, agent: AgentId) {
        self.agents.insert(agent);
        self.sent_to.insert(agent, 0);
        self.wakes.remove(&agent);
        self.settle.remove(&agent);
        self.rejoining.insert(agent);
    }

    /// Whether `agent` is still in the run.
    pub fn contains(&self, agent: AgentId) -> bool {
        self.agents.contains(&agent)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Records what it handles; wakes when told; sends one reply per message to `reply_to`.
    struct Recorder {
        id: AgentId,
        handled: Handled,
        wake: Option<f64>,
        reply_to: Option<AgentId>,
    }

    /// What a recorder handled, read by the test that holds the other end.
    type Handled = std::sync::Arc<std::sync::Mutex<Vec<(f64, AgentId, u64)>>>;

    impl Recorder {
        fn boxed(id: AgentId, wake: Option<f64>, reply_to: Option<AgentId>) -> (Box<dyn Agent>, Handled) {
            let handled = Handled::default();
            let agent = Box::new(Recorder {
                id,
                handled: handled.clone(),
                wake,
                reply_to,
            });
            (agent, handled)
        }
    }

    impl Agent for Recorder {
        fn id(&self) -> AgentId {
            self.id
        }
        fn handle(&mut self, t_s: f64, msg: &Envelope, out: &mut Outbox) {
            self.handled.lock().unwrap().push((t_s, msg.from, msg.seq));
            if let Some(to) = self.reply_to {
                out.send(to, Body::Stopped);
            }
        }
        fn wake(&mut self, t_s: f64, out: &mut Outbox) {
            self.wake = None;
            out.send_at(AgentId::Env, Body::Stopped, t_s + 5.0);
            out.settle();
        }
        fn next_wake(&self) -> Option<f64> {
            self.wake
        }
        fn finished(&self) -> bool {
            false
        }
        fn save(&self) -> Saving<'_> {
            unreachable!("the scheduler's tests take no checkpoints")
        }
        fn load(&mut self, saved: Saved) -> Result<(), crate::MissionError> {
            Err(saved.mismatch(self.id))
        }
    }

    fn envelope(from: AgentId, seq: u64, step: u64, deliver_s: f64) -> Envelope {
        Envelope {
            from,
            to: AgentId::Planner(0),
            seq,
            step,
            sent_s: 0.0,
            deliver_s,
            body: Body::Stopped,
        }
    }

    #[test]
    fn a_host_handles_what_is_due_by_sender_and_sequence_whatever_the_arrival_order() {
        let mail = [
            envelope(AgentId::Drifter(1), 4, 0, 2.0),
            envelope(AgentId::Asv(0), 9, 1, 2.0),
            envelope(AgentId::Drifter(0), 2, 0, 2.0),
            envelope(AgentId::Asv(0), 3, 1, 2.0),
            // Sent in the step being run: not seen until the next one.
            envelope(AgentId::Env, 1, 5, 2.0),
            // Not due yet.
            envelope(AgentId::Env, 7, 0, 3.0),
        ];
        let mut orders = Vec::new();
        for order in [[0, 1, 2, 3, 4, 5], [5, 4, 3, 2, 1, 0], [2, 5, 0, 4, 1, 3]] {
            let (agent, handled) = Recorder::boxed(AgentId::Planner(0), None, None);
            let mut host = Host::new(agent);
            for k in order {
                host.deliver(mail[k].clone());
            }
            assert_eq!(host.received(), 6);
            // Step 5's barrier does not count what was sent in step 5 itself.
            assert_eq!(host.received_before(5), 5);
            assert_eq!(host.received_before(6), 6);
            host.step(2.0, Phase::Round, Round::Lockstep(5));
            orders.push(handled.lock().unwrap().clone());
            host.step(2.0, Phase::Round, Round::Lockstep(6));
            host.step(3.0, Phase::Round, Round::Lockstep(7));
            orders.push(handled.lock().unwrap().clone());
        }
        let first_step = vec![
            (2.0, AgentId::Asv(0), 3),
            (2.0, AgentId::Asv(0), 9),
            (2.0, AgentId::Drifter(0), 2),
            (2.0, AgentId::Drifter(1), 4),
        ];
        assert_eq!(orders[0], first_step);
        let mut all = first_step.clone();
        all.extend([(2.0, AgentId::Env, 1), (3.0, AgentId::Env, 7)]);
        assert_eq!(orders[1], all);
        for k in (2..orders.len()).step_by(2) {
            assert_eq!((&orders[k], &orders[k + 1]), (&orders[0], &orders[1]));
        }
    }

    #[test]
    fn a_host_numbers_what_it_sends_and_never_delivers_in_the_past() {
        let mut host = Host::new(Recorder::boxed(AgentId::Asv(0), Some(1.0), Some(AgentId::Env)).0);
        host.deliver(envelope(AgentId::Planner(0), 1, 0, 1.0));
        let r = host.step(1.0, Phase::Round, Round::Lockstep(3));
        // The reply to the message, then the wake-up's delayed send.
        let seqs: Vec<(u64, u64, f64, f64)> = r.sent.iter().map(|e| (e.seq, e.step, e.sent_s, e.deliver_s)).collect();
        assert_eq!(seqs, vec![(1, 3, 1.0, 1.0), (2, 3, 1.0, 6.0)]);
        assert!(r.settle);
        assert_eq!(r.next_wake, None);
        assert_eq!(r.deliveries(), vec![(AgentId::Env, 1.0), (AgentId::Env, 6.0)]);
    }

    #[test]
    fn the_scheduler_runs_rounds_then_settles_then_skips_idle_time() {
        let (a, b) = (AgentId::Planner(0), AgentId::Asv(0));
        let mut s = Scheduler::new([a, b]);
        let start = s.next_step().unwrap();
        assert_eq!(
            (start.phase, start.agents.clone()),
            (Phase::Start, vec![(a, 0), (b, 0)])
        );
        // a sends b a message for now and asks to wake at 100 s; b asks to settle.
        s.report(a, &[(b, 0.0)], Some(100.0), false);
        s.report(b, &[], None, true);
        let round = s.next_step().unwrap();
        assert_eq!(
            (round.t_s, round.phase, round.agents.clone()),
            (0.0, Phase::Round, vec![(b, 1)])
        );
        s.report(b, &[(a, 40.0)], None, false);
        // Nothing more at 0 s: the settle step, then straight to the next event at 40 s.
        let settle = s.next_step().unwrap();
        assert_eq!(
            (settle.t_s, settle.phase, settle.agents.clone()),
            (0.0, Phase::Settle, vec![(b, 1)])
        );
        s.report(b, &[], None, false);
        let next = s.next_step().unwrap();
        assert_eq!(
            (next.t_s, next.phase, next.agents.clone()),
            (40.0, Phase::Round, vec![(a, 1)])
        );
        s.report(a, &[], Some(100.0), false);
        let wake = s.next_step().unwrap();
        assert_eq!((wake.t_s, wake.agents.clone()), (100.0, vec![(a, 1)]));
        s.report(a, &[], None, false);
        assert_eq!(s.next_step(), None);
    }

    #[test]
    fn a_removed_agent_is_neither_waited_for_nor_sent_to() {
        let (a, b) = (AgentId::Env, AgentId::Drifter(2));
        let mut s = Scheduler::new([a, b]);
        s.next_step().unwrap();
        s.report(a, &[(b, 5.0)], Some(10.0), false);
        s.report(b, &[], Some(7.0), false);
        s.remove(b);
        assert!(!s.contains(b));
        s.report(a, &[(b, 8.0)], Some(10.0), false);
        let next = s.next_step().unwrap();
        assert_eq!((next.t_s, next.agents.clone()), (10.0, vec![(a, 0)]));
    }
}
