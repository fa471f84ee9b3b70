//! `driftfleet replay`: a lockstep recording's envelopes and clock orders handed again to
//! fresh agents built from its scenario, and every answer (each envelope an agent sent,
//! each report to the clock) checked against the recording. An agent's state is a
//! function of what it was told: this checks it from outside, on any recording, without
//! running the transport. (`driftfleet rerun` runs a recording's mission again instead.)

use std::collections::BTreeMap;

use driftfleet_mission::agent::{Agent, Host, Round};
use driftfleet_mission::msg::{Body, Envelope};
use driftfleet_wire::AgentId;

use crate::RuntimeError;
use crate::protocol::Report;
use crate::record::Replay;

/// What a replay checked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Checked {
    pub agents: usize,
    pub steps: u64,
    /// Envelopes the agents sent again, each equal to the recorded one.
    pub envelopes: u64,
}

/// An envelope as compared: everything but the planner's stage wall times (which no run
/// repeats).
fn comparable(e: &Envelope) -> Result<serde_json::Value, RuntimeError> {
    let mut e = e.clone();
    if let Body::Estimate(m) = &mut e.body {
        m.wall = [None; 4];
    }
    serde_json::to_value(&e).map_err(|x| RuntimeError::Replay(format!("envelope {} of {}: {x}", e.seq, e.from)))
}

/// Hands each of `agents` the envelopes `recording` holds for it and steps it as the clock
/// ordered; the first answer that differs from the recording is the error.
pub fn check_answers(recording: &Replay, agents: Vec<Box<dyn Agent>>) -> Result<Checked, RuntimeError> {
    if recording.orders.is_empty() {
        return Err(RuntimeError::Replay(
            "the recording holds no lockstep orders (a realtime run's answers depend on when messages arrived): `driftfleet rerun` runs its mission again".into(),
        ));
    }
    let mismatch = |agent: AgentId, what: String| RuntimeError::Replay(format!("{agent} answered otherwise: {what}"));
    let mut recorded: BTreeMap<AgentId, Vec<&Envelope>> = BTreeMap::new();
    for e in &recording.envelopes {
        recorded.entry(e.from).or_default().push(e);
    }
    let mut checked = Checked {
        agents: 0,
        steps: 0,
        envelopes: 0,
    };
    for agent in agents {
        let id = agent.id();
        let mut host = Host::new(agent);
        for e in recording.envelopes.iter().filter(|e| e.to == id) {
            host.deliver(e.clone());
        }
        let mut sent = Vec::new();
        let reports = recording.reports.get(&id).map_or(&[][..], Vec::as_slice);
        for (k, (n, step)) in recording.orders.get(&id).into_iter().flatten().enumerate() {
            let r = host.step(step.t_s, step.phase, Round::Lockstep(*n));
            let answer = Report::Stepped {
                n: *n,
                deliveries: r.deliveries(),
                next_wake: r.next_wake,
                settle: r.settle,
            };
            match reports.get(k) {
                Some(rec) if *rec == answer => {}
                Some(rec) => return Err(mismatch(id, format!("step {n}: reported {answer:?}, recorded {rec:?}"))),
                None => return Err(mismatch(id, format!("step {n}: reported {answer:?}, none recorded"))),
            }
            sent.extend(r.sent);
            checked.steps += 1;
        }
        let mut theirs = recorded.remove(&id).unwrap_or_default();
        theirs.sort_by_key(|e| e.seq);
        if sent.len() != theirs.len() {
            return Err(mismatch(
                id,
                format!("sent {} envelopes, {} recorded", sent.len(), theirs.len()),
            ));
        }
        for (ours, rec) in sent.iter().zip(theirs) {
            let (a, b) = (comparable(ours)?, comparable(rec)?);
            if a != b {
                return Err(mismatch(id, format!("envelope {} is {a}, recorded {b}", ours.seq)));
            }
            checked.envelopes += 1;
        }
        checked.agents += 1;
    }
    if let Some((id, _)) = recorded.iter().find(|(id, _)| **id != AgentId::Driver) {
        return Err(RuntimeError::Replay(format!(
            "the recording holds envelopes from {id}, which the scenario does not build"
        )));
    }
    Ok(checked)
}
