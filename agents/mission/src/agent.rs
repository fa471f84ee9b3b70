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

use crate::msg::{AgentId, Body, Envelope};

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

    /// Lets a driver that owns agents of every kind reach one kind's state at the end
    /// (the environment's results).
    fn as_any(&mut self) -> &mut dyn std::any::Any;
}

/// Which step an agent takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    /// t = 0, every agent, once.
    Start,
    /// Handle the messages due, then wake if due.
    Round,
    /// The instant is quiet.
    Settle,
}

/// A simulated time as a totally ordered key (times are finite and ≥ 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
}

impl Host {
    pub fn new(agent: Box<dyn Agent>) -> Self {
        Self {
            agent,
            inbox: BTreeMap::new(),
            seq: 0,
            received: 0,
        }
    }

    pub fn id(&self) -> AgentId {
        self.agent.id()
    }

    pub fn agent_mut(&mut self) -> &mut dyn Agent {
        self.agent.as_mut()
    }

    /// Accepts a message addressed to this agent (it is handled when due).
    pub fn deliver(&mut self, e: Envelope) {
        self.received += 1;
        self.inbox.insert((Time(e.deliver_s), e.from, e.seq), e);
    }

    /// Messages accepted so far (the lockstep barrier waits for the count it expects).
    pub fn received(&self) -> u64 {
        self.received
    }

    /// The earliest delivery time in the inbox (the realtime driver sleeps until it).
    pub fn next_delivery(&self) -> Option<f64> {
        self.inbox.keys().next().map(|k| k.0.0)
    }

    pub fn next_wake(&self) -> Option<f64> {
        self.agent.next_wake()
    }

    /// Runs one step at `t_s`, the scheduler's step number `round` (the realtime driver,
    /// which has no steps, passes `u64::MAX`): only messages sent in earlier steps are
    /// handled.
    pub fn step(&mut self, t_s: f64, phase: Phase, round: u64) -> StepReport {
        let mut out = Outbox::default();
        match phase {
            Phase::Start => self.agent.start(&mut out),
            Phase::Round => {
                // Due messages, earliest first, then by (sender, sequence number).
                let due: Vec<_> = self
                    .inbox
                    .iter()
                    .take_while(|(k, _)| k.0.0 <= t_s)
                    .filter(|(_, e)| e.round < round)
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
                    round,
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

/// One step the scheduler orders: at `t_s`, this phase, for these agents, each after it
/// has received the given number of messages in all.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
        }
    }

    pub fn t_s(&self) -> f64 {
        self.t_s
    }

    pub fn agents(&self) -> impl Iterator<Item = AgentId> + '_ {
        self.agents.iter().copied()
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

    /// Whether `agent` is still in the run.
    pub fn contains(&self, agent: AgentId) -> bool {
        self.agents.contains(&agent)
    }
}
