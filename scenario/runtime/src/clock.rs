//! The clock: under lockstep the shared [`Scheduler`] over the bus (each step ordered to
//! the agents in it, the next once every one has reported); under realtime the epoch, and
//! the end once every agent has done its part. It is the run's driver: what the agents send
//! it (their end-of-run reports) it hands back for the results
//! (`driftfleet_mission::assemble`). It is an endpoint like the agents: its
//! orders and their reports travel on reliable streams, so it never orders anything twice
//! and never waits on a timer for a message; the one thing it times is how long an agent's
//! token may stay away before the agent counts as lost (`lost_after`).

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::time::{Duration, Instant};

use driftfleet_bus::{Format, Node};
use driftfleet_mission::agent::Scheduler;
use driftfleet_mission::external::RunEpoch;
use driftfleet_mission::msg::{Body, Envelope};
use driftfleet_wire::AgentId;
use driftfleet_wire::{EpochInfo, KeySpace, rfc3339};

use crate::endpoint::{Endpoint, Event};
use crate::protocol::{ClockMsg, Payload, Report};
use crate::timers::{LOST_AFTER, START_TIMEOUT, WARN_EVERY};
use crate::{BadMessages, BusStats, RuntimeError, record, unix_now_s};

/// How simulated time advances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clock {
    Lockstep,
    /// Simulated seconds per wall second.
    Realtime {
        speed: f64,
    },
}

/// Settings of the clock task.
#[derive(Clone)]
pub struct ClockOptions {
    pub clock: Clock,
    /// How long to wait for every agent's token before giving up.
    pub start_timeout: Duration,
    /// How often to say who a lockstep step is waiting for.
    pub warn_every: Duration,
    /// How long an agent's token may be gone before it counts as lost.
    pub lost_after: Duration,
    /// Called with the simulated time as a lockstep run advances.
    pub progress: Option<Arc<dyn Fn(f64) + Send + Sync>>,
    /// `run_in_process`: record every message of the run into this MCAP file.
    pub record: Option<record::RecordTo>,
    /// The largest frame the clock (and the recorder) takes
    /// ([`crate::limits::max_frame_bytes`] of the mission; unbounded by default).
    pub max_frame_bytes: usize,
}

impl Default for ClockOptions {
    fn default() -> Self {
        Self {
            clock: Clock::Lockstep,
            start_timeout: START_TIMEOUT,
            warn_every: WARN_EVERY,
            lost_after: LOST_AFTER,
            progress: None,
            record: None,
            max_frame_bytes: usize::MAX,
        }
    }
}

/// What the clock saw.
#[derive(Debug, Clone, Default)]
pub struct ClockOutcome {
    pub steps: u64,
    pub lost: Vec<AgentId>,
    /// Every envelope the agents sent the driver (their reports), as received.
    pub to_driver: Vec<Envelope>,
    pub bad: BadMessages,
    pub stats: BusStats,
}

/// The clock's notices to the environment (an agent's process gone or back), numbered.
struct Notices {
    seq: u64,
}

impl Notices {
    fn send(&mut self, ep: &mut Endpoint<'_>, step: u64, t_s: f64, body: Body) -> Result<(), RuntimeError> {
        self.seq += 1;
        let notice = Envelope {
            from: AgentId::Driver,
            to: AgentId::Env,
            seq: self.seq,
            step,
            sent_s: t_s,
            deliver_s: t_s,
            body,
        };
        ep.send(AgentId::Env, &Payload::Envelopes(vec![notice]))
    }
}

/// Tokens gone, since when: an agent whose token stays gone `lost_after` is lost. The one
/// loss rule of both clocks.
struct Absences {
    gone: BTreeMap<AgentId, Instant>,
    lost_after: Duration,
}

impl Absences {
    fn new(lost_after: Duration) -> Self {
        Self {
            gone: BTreeMap::new(),
            lost_after,
        }
    }

    fn went(&mut self, a: AgentId) {
        self.gone.entry(a).or_insert_with(Instant::now);
    }

    /// `a`'s token is back: since when it had gone, if it had.
    fn back(&mut self, a: AgentId) -> Option<Instant> {
        self.gone.remove(&a)
    }

    /// When the next absence runs out.
    fn deadline(&self) -> Option<Instant> {
        self.gone.values().min().map(|&t| t + self.lost_after)
    }

    /// The agents whose absence has run out, taken out of the watch.
    fn take_expired(&mut self) -> Vec<AgentId> {
        let lost_after = self.lost_after;
        let expired: Vec<AgentId> = self
            .gone
            .iter()
            .filter(|(_, t)| t.elapsed() >= lost_after)
            .map(|(a, _)| *a)
            .collect();
        for a in &expired {
            self.gone.remove(a);
        }
        expired
    }
}

/// Keeps the envelopes of `batch` that `from` sent the driver; anything else is counted.
fn take_envelopes(ep: &mut Endpoint<'_>, from: AgentId, batch: Vec<Envelope>, into: &mut Vec<Envelope>) {
    for e in batch {
        if e.to == AgentId::Driver && e.from == from {
            into.push(e);
        } else {
            ep.bad.note_other(
                &from.key(),
                "misaddressed",
                &format!("an envelope from {} to {}", e.from, e.to),
            );
        }
    }
}

/// Sleeps until `at`, or forever when there is none.
async fn until(at: Option<Instant>) {
    match at {
        Some(at) => tokio::time::sleep_until(tokio::time::Instant::from_std(at)).await,
        None => std::future::pending().await,
    }
}

/// Runs the clock for `agents` until the run is over.
pub async fn run_clock(
    node: &Node,
    keys: &KeySpace,
    agents: &[AgentId],
    digest: u64,
    opts: &ClockOptions,
) -> Result<ClockOutcome, RuntimeError> {
    let mut ep = Endpoint::open(node, keys, AgentId::Driver, None, opts.max_frame_bytes).await?;
    // This clock's run, told apart from any other a journal may have been written under.
    let instance = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let wanted: BTreeSet<AgentId> = agents.iter().copied().collect();
    // Every agent's token before time 0: whoever has a token has its inbox declared.
    let mut up: BTreeSet<AgentId> = BTreeSet::new();
    let started = Instant::now();
    while !wanted.is_subset(&up) {
        ep.pump().await?;
        tokio::select! {
            raw = ep.wait() => {
                for ev in ep.handle(raw?)? {
                    match ev {
                        Event::Up(a) => { up.insert(a); }
                        Event::Gone(a) => { up.remove(&a); }
                        Event::Payload { from, .. } => ep.bad.note_other(&from.key(), "early", "a message before the run started"),
                    }
                }
            }
            _ = until(Some(started + opts.start_timeout)) => {
                return Err(RuntimeError::NotUp {
                    missing: wanted.difference(&up).map(|a| a.key()).collect(),
                    up: up.iter().filter(|a| wanted.contains(a)).map(|a| a.key()).collect(),
                    waited_s: opts.start_timeout.as_secs(),
                });
            }
        }
    }
    let mut out = match opts.clock {
        Clock::Realtime { speed } => realtime(&mut ep, &wanted, digest, instance, speed, opts).await?,
        Clock::Lockstep => lockstep(&mut ep, &wanted, digest, instance, opts).await?,
    };
    // The end: every agent still up has it before the clock goes.
    for &a in &wanted {
        if !out.lost.contains(&a) {
            ep.send(a, &Payload::Clock(ClockMsg::Finish))?;
        }
    }
    loop {
        ep.pump().await?;
        if wanted.iter().all(|&a| ep.unacked(a) == 0 || !ep.is_up(a)) {
            break;
        }
        let raw = ep.wait().await?;
        for ev in ep.handle(raw)? {
            if let Event::Payload {
                from,
                payload: Payload::Envelopes(batch),
            } = ev
            {
                take_envelopes(&mut ep, from, batch, &mut out.to_driver);
            }
        }
    }
    (out.bad, out.stats) = ep.into_parts();
    Ok(out)
}

async fn lockstep(
    ep: &mut Endpoint<'_>,
    wanted: &BTreeSet<AgentId>,
    digest: u64,
    instance: u64,
    opts: &ClockOptions,
) -> Result<ClockOutcome, RuntimeError> {
    let mut out = ClockOutcome::default();
    let mut sched = Scheduler::new(wanted.iter().copied());
    let mut notices = Notices { seq: 0 };
    let mut n = 0u64;
    let mut last_progress = f64::NEG_INFINITY;
    let mut gone = Absences::new(opts.lost_after);
    while let Some(step) = sched.next_step() {
        let t_s = step.t_s;
        if let Some(p) = &opts.progress
            && t_s >= last_progress + 60.0
        {
            last_progress = t_s;
            p(t_s);
        }
        let mut pending: BTreeSet<AgentId> = step.agents.iter().map(|(a, _)| *a).collect();
        let order = Payload::Clock(ClockMsg::Step {
            n,
            digest,
            instance,
            step,
        });
        for &a in &pending {
            ep.send(a, &order)?;
        }
        let mut next_warn = Instant::now() + opts.warn_every;
        while !pending.is_empty() {
            ep.pump().await?;
            let lost_at = gone.deadline();
            tokio::select! {
                raw = ep.wait() => {
                    for ev in ep.handle(raw?)? {
                        match ev {
                            Event::Payload { from, payload: Payload::Report(Report::Stepped { n: m, deliveries, next_wake, settle }) } => {
                                if m == n && pending.remove(&from) {
                                    sched.report(from, &deliveries, next_wake, settle);
                                }
                            }
                            Event::Payload { from, payload: Payload::Report(Report::Refused { reason }) } => {
                                return Err(RuntimeError::Task(format!("{from}: {reason}")));
                            }
                            Event::Payload { from, payload: Payload::Envelopes(batch) } => {
                                take_envelopes(ep, from, batch, &mut out.to_driver);
                            }
                            Event::Payload { from, .. } => {
                                ep.bad.note_other(&from.key(), "misaddressed", "not a report");
                            }
                            Event::Up(a) => {
                                if let Some(since) = gone.back(a) {
                                    eprintln!("driftfleet: {a} is back after {:.1} s", since.elapsed().as_secs_f64());
                                }
                            }
                            Event::Gone(a) if sched.contains(a) => {
                                eprintln!("driftfleet: {a}'s token has gone at t = {t_s:.1} s; it is lost unless it is back within {} s", opts.lost_after.as_secs());
                                gone.went(a);
                            }
                            Event::Gone(_) => {}
                        }
                    }
                }
                _ = until(lost_at) => {
                    for a in gone.take_expired() {
                        if a == AgentId::Env {
                            return Err(RuntimeError::EnvLost { t_s });
                        }
                        eprintln!("driftfleet: {a} is gone at t = {t_s:.1} s; the run goes on without it");
                        sched.remove(a);
                        pending.remove(&a);
                        out.lost.push(a);
                        sched.report(AgentId::Driver, &[(AgentId::Env, t_s)], None, false);
                        notices.send(ep, n, t_s, Body::AgentLost { agent: a })?;
                    }
                }
                _ = until(Some(next_warn)) => {
                    next_warn = Instant::now() + opts.warn_every;
                    let names: Vec<String> = pending.iter().map(|a| a.key()).collect();
                    eprintln!("driftfleet: step {n} at t = {t_s:.1} s is waiting for {names:?}");
                }
            }
        }
        n += 1;
    }
    out.steps = n;
    Ok(out)
}

async fn realtime(
    ep: &mut Endpoint<'_>,
    wanted: &BTreeSet<AgentId>,
    digest: u64,
    instance: u64,
    speed: f64,
    opts: &ClockOptions,
) -> Result<ClockOutcome, RuntimeError> {
    let mut out = ClockOutcome::default();
    // A whole second, so that a replayed track's times map onto mission time exactly.
    let epoch_unix_s = unix_now_s().ceil();
    let epoch = EpochInfo {
        epoch_unix_s,
        speed,
        epoch: rfc3339(epoch_unix_s),
    };
    let json = serde_json::to_vec(&epoch).map_err(|e| RuntimeError::Task(e.to_string()))?;
    ep.node().serve(&ep.keys().epoch(), json, Format::Json).await?;
    let start = Payload::Clock(ClockMsg::Start {
        digest,
        instance,
        epoch_unix_s,
        speed,
    });
    for &a in wanted {
        ep.send(a, &start)?;
    }
    let run_epoch = RunEpoch { epoch_unix_s, speed };
    let mut notices = Notices { seq: 0 };
    let mut finished: BTreeSet<AgentId> = BTreeSet::new();
    let mut gone = Absences::new(opts.lost_after);
    // The run is over when every agent has done its part or is lost.
    while !wanted.iter().all(|a| finished.contains(a) || out.lost.contains(a)) {
        ep.pump().await?;
        let lost_at = gone.deadline();
        tokio::select! {
            raw = ep.wait() => {
                for ev in ep.handle(raw?)? {
                    match ev {
                        Event::Payload { from, payload: Payload::Report(Report::Finished) } => {
                            finished.insert(from);
                        }
                        Event::Payload { from, payload: Payload::Report(Report::Refused { reason }) } => {
                            return Err(RuntimeError::Task(format!("{from}: {reason}")));
                        }
                        Event::Payload { from, payload: Payload::Envelopes(batch) } => {
                            take_envelopes(ep, from, batch, &mut out.to_driver);
                        }
                        Event::Payload { from, .. } => ep.bad.note_other(&from.key(), "misaddressed", "not a report"),
                        Event::Up(a) if wanted.contains(&a) => {
                            if let Some(since) = gone.back(a) {
                                eprintln!("driftfleet: {a} is back after {:.1} s", since.elapsed().as_secs_f64());
                            }
                            if out.lost.contains(&a) {
                                out.lost.retain(|l| *l != a);
                                let t_s = run_epoch.elapsed_s(unix_now_s());
                                eprintln!("driftfleet: {a} was lost and is back at t = {t_s:.1} s; it takes the run up again");
                                notices.send(ep, 0, t_s, Body::AgentBack { agent: a })?;
                            }
                        }
                        Event::Gone(a) if wanted.contains(&a) && !finished.contains(&a) => {
                            eprintln!("driftfleet: {a}'s token has gone; it is lost unless it is back within {} s", opts.lost_after.as_secs());
                            gone.went(a);
                        }
                        Event::Up(_) | Event::Gone(_) => {}
                    }
                }
            }
            _ = until(lost_at) => {
                for a in gone.take_expired() {
                    eprintln!("driftfleet: {a} has been gone {} s; it is lost", opts.lost_after.as_secs());
                    if a == AgentId::Env {
                        // Nobody is left to end the run; without its report there are no
                        // results, and the assembly says so.
                        return Ok(out);
                    }
                    let t_s = run_epoch.elapsed_s(unix_now_s());
                    notices.send(ep, 0, t_s, Body::AgentLost { agent: a })?;
                    out.lost.push(a);
                }
            }
        }
    }
    Ok(out)
}
